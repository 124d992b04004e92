"""Many worlds on the one tick: world ``w`` of a batch equals world ``w`` run alone, exactly.

A batch mixes what single episodes hold (convoys, scripted events, partial observability,
other planners, both CPU backends); every summary field and every resupply trial of every
world must equal its episode run alone, byte for byte.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.runner import task_seed
from mjtestbed.kernel import run_episode
from mjtestbed.kernel.config import load_config
from mjtestbed.kernel.worlds import Worlds, run_batch
from mjtestbed.sut.remote import RemoteSut, SutLink

ROOT = Path(__file__).resolve().parents[2]


def _configs():
    base = load_config(None).override({"backend": "kinematic"})
    contested = base.override({"logistics.interdiction_rate": 0.4})
    return [
        base.override({"logistics.interdiction_rate": 0.0}),
        contested,
        contested.override({"sut": "risk_aware"}),
        # A scripted pop-up threat at tick 40: HIGH level caps speed at 75 % and leaks fuel.
        base.override({"events": [{"tick": 40, "event_type": "POPUP_THREAT", "payload": {}}]}),
        contested.override({"entities": 3}),  # a convoy: the lead and two trail followers
        base.override({"sensing.partial_observability": True, "entities": 2}),
        base.override({"backend": "mujoco", "mission.max_ticks": 60}),
        # a fleet of three platforms (one of them a follower) under a scripted threat
        contested.override(
            {
                "events": [{"tick": 30, "event_type": "POPUP_THREAT", "payload": {}}],
                "fleet.units": [
                    {"id": "alpha", "platform": "tracked_diesel"},
                    {
                        "id": "bravo",
                        "platform": "wheeled_diesel",
                        "role": "follower",
                        "follow": "alpha",
                    },
                    {
                        "id": "charlie",
                        "platform": "hybrid_electric",
                        "spawn": "sampled",
                        "goal": "sampled",
                        "sut": "risk_aware",
                    },
                ],
            }
        ),
    ]


@pytest.fixture(scope="module")
def paired():
    configs = [c for c in _configs() for _ in range(2)]
    seeds = [task_seed(2026, i % 2) for i in range(len(configs))]
    batch = run_batch(configs, seeds)
    alone = []
    for c, s in zip(configs, seeds, strict=True):
        seq: list[str] = []
        first = c.fleet.units[0].id if c.fleet.active else "vehicle-0"

        def on_tick(rec, seq=seq, first=first):
            seq.extend(
                e.outcome.value.lower()
                for e in rec.services
                if e.kind == "SERVICE" and e.entity_id == first and e.outcome is not None
            )

        alone.append({**run_episode(c, s, on_tick=on_tick).to_dict(), "service_sequence": seq})
    return batch, alone


def test_every_world_of_a_batch_equals_its_episode_run_alone(paired):
    batch, alone = paired
    for b, a in zip(batch, alone, strict=True):
        assert b == a, (a["seed"], a["config_hash"])
    assert {a["outcome"] for a in alone} >= {"COMPLETED", "TIMEOUT"}
    assert alone[-1]["vehicles"] and len(alone[-1]["vehicles"]) == 3
    assert any(a["service"]["denial"] + a["service"]["latency"] for a in alone)


def test_a_scripted_event_changes_its_world_and_no_other(paired):
    batch, _ = paired
    calm, popup = batch[0:2], batch[6:8]
    for c, p in zip(calm, popup, strict=True):
        assert (p["ticks"], p["burn_total_pct"]) != (c["ticks"], c["burn_total_pct"])


def test_a_batch_runs_each_world_until_its_own_outcome():
    cfg = load_config(None).override({"backend": "kinematic"})
    batch = Worlds([cfg, cfg.override({"mission.max_ticks": 5})], [1, 1])
    short, full = batch.run()[1], run_episode(cfg, 1)
    assert short.outcome.value == "TIMEOUT" and short.ticks == 5
    assert batch.worlds[0].tick == full.ticks


def test_an_external_lockstep_sut_drives_its_world_of_a_batch_as_it_drives_it_alone():
    client = ROOT / "bridge" / "clients" / "python" / "sut_client.py"
    link = SutLink(cmd=f"{sys.executable} {client} {{endpoint}}")
    cfg = load_config(None).override({"backend": "kinematic", "sut": "direct"})
    seeds = [task_seed(9, i) for i in range(3)]
    sut = RemoteSut(link)
    try:
        alone = run_episode(cfg, seeds[1], sut=sut).to_dict()
        batch = Worlds(cfg, seeds, suts=[None, sut, None])
        got = [s.to_dict() for s in batch.run()]
        batch.close()
    finally:
        sut.close()
    assert got[1] == {**alone, "sut": got[1]["sut"]} and alone["sut"] == got[1]["sut"]
    assert got[1]["outcome"] == "COMPLETED"
    # the built-in direct SUT drives the same route: the client reproduces it exactly
    assert {k: v for k, v in got[1].items() if k != "sut"} == {
        k: v for k, v in run_episode(cfg, seeds[1]).to_dict().items() if k != "sut"
    }


def test_bad_batches_get_a_clear_error():
    cfg = _configs()[0]
    with pytest.raises(ConfigError, match="physics='bullet' is unknown"):
        Worlds(cfg, [1], physics="bullet")
    with pytest.raises(ConfigError, match="got 2 configs for 1 seeds"):
        Worlds([cfg, cfg], [1])
    with pytest.raises(ConfigError, match="at least one episode"):
        Worlds(cfg, [])
