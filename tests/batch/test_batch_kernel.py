"""The vectorised batch kernel against the serial kernel on the same motion (kinematic physics).

``physics="kinematic"`` drives every world with the serial kinematic backend, so both kernels
see the same telemetry; what is compared is the batch kernel's own vectorised work: pure
pursuit, the constraints' speed cap, the burn, deliveries, service trials from each world's
stream, scripted events and the outcome checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjtestbed.experiments.runner import task_seed
from mjtestbed.kernel import run_episode
from mjtestbed.kernel.batch import BatchKernel, BatchPurePursuit, run_batch
from mjtestbed.kernel.config import load_config
from mjtestbed.kernel.scenario import SeedStreams
from mjtestbed.sut.planning import PurePursuit

EXACT = ("outcome", "reason", "ticks", "service", "hull_collisions", "seed", "config_hash")
CLOSE = ("fuel_on_arrival_pct", "final_fuel_pct", "distance_m", "burn_total_pct",
         "refill_total_pct", "mean_slip")  # fmt: skip


def _configs():
    base = load_config(None).override({"backend": "kinematic", "vehicle.kinematic_model": "linear"})
    permissive = base.override({"logistics.interdiction_rate": 0.0})
    contested = base.override({"logistics.interdiction_rate": 0.4})
    risk = contested.override({"sut": "risk_aware"})
    # A scripted pop-up threat at tick 40: HIGH level caps speed at 75 % and leaks fuel.
    popup = base.override({"events": [{"tick": 40, "event_type": "POPUP_THREAT", "payload": {}}]})
    return [permissive, contested, risk, popup]


@pytest.fixture(scope="module")
def paired():
    seeds = [task_seed(2026, i) for i in range(4)]
    configs = [c for c in _configs() for _ in seeds]
    all_seeds = [s for _ in _configs() for s in seeds]
    batch = run_batch(configs, all_seeds, physics="kinematic")
    serial = []
    for c, s in zip(configs, all_seeds, strict=True):
        seq: list[str] = []

        def on_tick(rec, seq=seq):
            seq.extend(
                str(e.outcome.value).lower()
                for e in rec.services
                if e.kind == "SERVICE" and e.outcome is not None
            )

        d = run_episode(c, s, on_tick=on_tick).to_dict()
        d["service_sequence"] = seq
        serial.append(d)
    return batch, serial


def test_batched_logistics_equal_the_serial_kernels_for_the_same_motion(paired):
    batch, serial = paired
    for b, s in zip(batch, serial, strict=True):
        for k in EXACT:
            assert b[k] == s[k], (k, s["seed"])
        assert b["service_sequence"] == s["service_sequence"]
        for k in CLOSE:
            if s[k] is None:
                assert b[k] is None
            else:
                assert b[k] == pytest.approx(s[k], rel=1e-9, abs=1e-9), k
    outcomes = {s["outcome"] for s in serial}
    assert "COMPLETED" in outcomes  # the comparison covers arrivals ...
    assert any(s["service"]["success"] for s in serial)  # ... and resupply trials
    assert any(s["service"]["denial"] + s["service"]["latency"] for s in serial)


def test_a_scripted_event_changes_the_batch_as_it_changes_the_serial_run(paired):
    batch, serial = paired
    n = len(batch) // 4
    calm, popup = batch[:n], batch[3 * n :]
    # The pop-up threat (HIGH: 75 % speed cap, fuel leak, contested trials) changes every run.
    for c, p in zip(calm, popup, strict=True):
        assert (p["ticks"], p["burn_total_pct"]) != (c["ticks"], c["burn_total_pct"])
    assert [p["ticks"] for p in popup] == [s["ticks"] for s in serial[3 * n :]]


def test_service_draws_come_from_each_worlds_own_stream_in_order():
    seeds = [task_seed(7, i) for i in range(3)]
    for s in seeds:
        one_by_one = np.random.default_rng(SeedStreams.from_seed(s).service)
        block = np.random.default_rng(SeedStreams.from_seed(s).service).random(40)
        assert np.array_equal(block, [one_by_one.random() for _ in range(40)])


def test_vectorised_pure_pursuit_steers_as_the_serial_follower():
    rng = np.random.default_rng(5)
    routes = [np.cumsum(rng.normal(1.0, 0.5, (n, 2)), axis=0) for n in (3, 80, 150)]
    serial = [PurePursuit(r, 5.0, 0.8, goal_radius_m=4.0) for r in routes]
    batch = BatchPurePursuit(routes, 5.0, 0.8, 4.0)
    for step in range(60):
        poses = np.array([r[min(step, len(r) - 1)] + rng.normal(0, 1.0, 2) for r in routes])
        yaw = rng.uniform(-math.pi, math.pi, 3)
        mask = np.array([True, step % 2 == 0, True])
        v, w = batch.command(poses[:, 0], poses[:, 1], yaw, mask)
        for i, f in enumerate(serial):
            if mask[i]:
                sv, sw = f.command(float(poses[i, 0]), float(poses[i, 1]), float(yaw[i]))
                assert v[i] == pytest.approx(sv, abs=1e-12) and w[i] == pytest.approx(sw, abs=1e-12)
        assert batch.idx.tolist() == [f._idx for f in serial]


def test_unsupported_episodes_get_a_clear_error():
    from mjtestbed.errors import ConfigError

    cfg = _configs()[0]
    with pytest.raises(ConfigError, match="entities=3: the batch kernel runs one vehicle"):
        BatchKernel(cfg.override({"entities": 3}), [1], physics="kinematic")
    with pytest.raises(ConfigError, match="physics='bullet' is unknown"):
        BatchKernel(cfg, [1], physics="bullet")
