"""Partial observability: with [sensing] on, the SUT observes only what its sensor sees (range,
terrain masking, visibility); the published manifests stay complete and unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
from kernel_scenarios import designed, flat

from mjtestbed.kernel.config import EpisodeConfig, load_config
from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.sut.planners import make_sut

CONVOY = [f"vehicle-{i}" for i in range(5)]


class RecordingSut:
    """The built-in greedy SUT, recording the entity ids of every observation it gets."""

    name = "greedy"

    def __init__(self) -> None:
        self.inner = make_sut("greedy")
        self.seen: list[tuple[str, ...]] = []

    def reset(self, context):
        self.inner.reset(context)

    def observe(self, manifest, telemetry):
        self.seen.append(tuple(e.id for e in manifest.entities))
        return self.inner.observe(manifest, telemetry)


def _run(cfg: EpisodeConfig, sc, ticks: int) -> tuple[list[bytes], list[tuple[str, ...]]]:
    sut = RecordingSut()
    k = EnvironmentLogicKernel(cfg, 0, scenario=sc, sut=sut)
    out = [k.reset().to_json_bytes()]
    while not k.done and k.tick < ticks:
        out.append(k.step().manifest.to_json_bytes())
    k.close()
    return out, sut.seen


def _on(cfg: EpisodeConfig, **sensing) -> EpisodeConfig:
    return cfg.override(
        {"sensing.partial_observability": True, **{f"sensing.{k}": v for k, v in sensing.items()}}
    )


def _hill(n: int = 201, col: int = 100, height_m: float = 8.0, slope_deg: float = 15.0):
    """A flat map with a traversable north-south ridge (``slope_deg`` flanks) at ``col``."""
    x = np.arange(n, dtype=np.float64)
    profile = np.clip(height_m - np.abs(x - col) * math.tan(math.radians(slope_deg)), 0.0, None)
    return 100.0 + np.tile(profile, (n, 1))


@pytest.fixture
def convoy(base_config) -> EpisodeConfig:
    return base_config.override({"entities": 5, "logistics.r_base": 0.01})


def test_off_is_the_default_and_changes_nothing(convoy):
    sc = designed(flat(201), (60.0, 100.0), (190.0, 100.0))
    default, seen = _run(convoy, sc, 60)
    off, seen_off = _run(convoy.override({"sensing.partial_observability": False}), sc, 60)
    assert off == default and seen_off == seen
    assert all(ids == (*CONVOY, "goal") for ids in seen)  # the SUT sees the whole manifest
    assert load_config(None).sensing.partial_observability is False
    # A default [sensing] section leaves the config hash as it was before the section existed.
    assert convoy.override({"sensing.max_range_m": 2000.0}).config_hash() == convoy.config_hash()
    assert _on(convoy).config_hash() != convoy.config_hash()


def test_range_hides_the_far_followers_from_the_sut_only(convoy):
    sc = designed(flat(201), (60.0, 100.0), (190.0, 100.0))
    full, seen_full = _run(convoy, sc, 60)
    part, seen = _run(_on(convoy, max_range_m=30.0), sc, 60)
    # Followers trail 12 m apart: within 30 m only the first two are seen; the goal is always.
    assert all(ids == ("vehicle-0", "vehicle-1", "vehicle-2", "goal") for ids in seen)
    assert all(len(ids) == 6 for ids in seen_full)
    # Published manifests stay complete, and the greedy SUT (it reads only its own entry)
    # behaves exactly as with the switch off.
    assert part == full


def test_a_ridge_hides_the_followers_behind_the_crest(convoy):
    sc = designed(_hill(), (20.0, 100.0), (190.0, 100.0))
    _, seen_flat = _run(_on(convoy), designed(flat(201), (20.0, 100.0), (190.0, 100.0)), 400)
    full, seen_full = _run(convoy, sc, 400)
    part, seen = _run(_on(convoy), sc, 400)
    assert part == full
    assert all(len(ids) == 6 for ids in seen_flat)  # flat ground: everyone in sight
    assert all(len(ids) == 6 for ids in seen_full)
    counts = [len(ids) for ids in seen]
    assert max(counts) == 6 and min(counts) <= 3  # fewer while the crest is between them
    hidden_at = counts.index(min(counts))
    assert "vehicle-4" not in seen[hidden_at] and "goal" in seen[hidden_at]
    assert counts[-1] == 6  # everyone has crossed: in sight again


def test_weather_degradation_shortens_what_the_sut_sees(convoy):
    sc = designed(flat(201), (60.0, 100.0), (190.0, 100.0))
    cfg = _on(convoy).override(
        {
            "events": [
                {
                    "tick": 30,
                    "topic": "ENVIRONMENT_UPDATE",
                    "event_type": "WEATHER_DEGRADATION",
                    "payload": {"visibility_m": 15.0},
                }
            ]
        }
    )
    _, seen = _run(cfg, sc, 60)
    # seen[k-1] is what the SUT observed at tick k: the manifest of tick k-1.
    assert all(len(ids) == 6 for ids in seen[:30])
    assert all(ids == ("vehicle-0", "vehicle-1", "goal") for ids in seen[31:])
