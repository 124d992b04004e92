"""Logistics figures: resupply outcome frequencies (10,000 seeded trials per p) and tick cost.

Run: ``.venv/bin/python benchmarks/logistics.py``. Prints, for p in {0, 0.1, 0.2, 0.4, 0.6},
the measured SUCCESS / DENIAL / LATENCY shares through ``LogisticsManager.request_service``
beside the configured 1-p, p/2, p/2, and the cost of ``LogisticsManager.tick`` per entity
against a plain Python loop of eq. 5 in the same process.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.stats import binom

from mjtestbed.enums import ServiceOutcome, ThreatLevel
from mjtestbed.logistics import (
    ConstraintConfig,
    ConstraintManager,
    LogisticsConfig,
    LogisticsManager,
    ThreatConstraints,
    outcome_probabilities,
)

N = 10_000
SEED = 20260514


def _manager(p: float, seed: int) -> LogisticsManager:
    row = ThreatConstraints(interdiction_p=p, latency_ticks=5)
    cfg = ConstraintConfig(
        initial_level=ThreatLevel.HIGH,
        engaged_levels=(ThreatLevel.HIGH,),
        levels={lv: row for lv in ThreatLevel},
    )
    return LogisticsManager(
        LogisticsConfig(denial_cooldown_ticks=0), ConstraintManager(cfg), rng=seed
    )


def frequencies() -> None:
    print(f"Resupply outcomes, {N:,} trials per p through LogisticsManager.request_service")
    print(f"{'p':>5} | {'SUCCESS':>22} | {'DENIAL':>22} | {'LATENCY':>22} | 99.9% binomial")
    for p in (0.0, 0.1, 0.2, 0.4, 0.6):
        child = np.random.SeedSequence(SEED).spawn(1)[0]
        lm = _manager(p, child)
        counts = dict.fromkeys(ServiceOutcome, 0)
        for i in range(N):
            eid = f"e{i}"  # a fresh entity per trial: no pending delivery or cooldown in the way
            lm.add_entity(eid)
            counts[lm.request_service(eid, 0).outcome] += 1
        cells, inside = [], True
        for outcome, q in outcome_probabilities(p).items():
            lo, hi = binom.interval(0.999, N, q)
            inside &= lo <= counts[outcome] <= hi
            cells.append(f"{counts[outcome] / N:6.2%} (cfg {q:6.2%})")
        print(f"{p:5.2f} | " + " | ".join(cells) + f" | {'inside' if inside else 'OUTSIDE'}")


def tick_cost(n_entities: int = 100, n_ticks: int = 1000) -> None:
    rng = np.random.default_rng(1)
    speeds = rng.uniform(0, 10, (n_ticks, n_entities)).tolist()
    slopes = rng.uniform(0, 30, (n_ticks, n_entities)).tolist()
    lm = LogisticsManager(LogisticsConfig(r_base=0.0005))
    ids = [f"e{i}" for i in range(n_entities)]
    for eid in ids:
        lm.add_entity(eid)
    t0 = time.perf_counter()
    for t in range(n_ticks):
        lm.tick(t, {eid: (speeds[t][j], slopes[t][j]) for j, eid in enumerate(ids)})
    ours = time.perf_counter() - t0
    fuel = [100.0] * n_entities
    t0 = time.perf_counter()
    for t in range(n_ticks):
        for j in range(n_entities):
            fuel[j] = max(0.0, fuel[j] - 0.0005 * abs(speeds[t][j]) * (1 + abs(slopes[t][j]) / 30))
    plain = time.perf_counter() - t0
    assert np.allclose([lm.state(e).fuel_pct for e in ids], fuel)
    per = ours / (n_ticks * n_entities) * 1e6
    print(
        f"\nLogisticsManager.tick: {per:.2f} us per entity-tick ({n_entities} entities x "
        f"{n_ticks} ticks); plain eq. 5 loop {plain / (n_ticks * n_entities) * 1e6:.2f} us; "
        f"ratio {ours / plain:.1f}x (validation, status machine, log); same final fuel"
    )


if __name__ == "__main__":
    frequencies()
    tick_cost()
