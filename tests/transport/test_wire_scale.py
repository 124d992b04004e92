"""The kernel's vectorised hot path (issue 16) gives the same bits as one entity at a time.

Followers placed as columns equal ``ConvoyTrail.followers``; the vectorised logistics tick
equals the one-entity-at-a-time loop it replaced (kept here as the reference); the fast-codec
manifests of a kernel equal the pydantic ones of a second kernel on the same seed, tick by tick,
with the same summary and logistics log.
"""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.enums import OperationalStatus, ThreatLevel
from mjtestbed.icd import ScenarioManifest
from mjtestbed.icd import fast as icd_fast
from mjtestbed.kernel import load_config
from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.logistics import (
    ConstraintConfig,
    ConstraintManager,
    LogisticsConfig,
    LogisticsManager,
    ThreatConstraints,
)
from mjtestbed.logistics.energy import burn_unchecked

# Followers that run dry (DISABLED, left behind), wait on deliveries (RESUPPLYING) and are
# denied: every branch of the follower and logistics paths.
STRESS = {
    "entities": 24,
    "logistics.r_base": 0.4,
    "logistics.interdiction_rate": 0.6,
    "logistics.idle_burn_pct_per_tick": 0.05,
}


@pytest.fixture(scope="module")
def kernel_pair():
    cfg = load_config(None).override(STRESS)
    kernels = [
        EnvironmentLogicKernel(cfg, 1, backend="kinematic", stop_at_outcome=False, fast_manifest=f)
        for f in (False, True)
    ]
    yield kernels
    for k in kernels:
        k.close()


def test_fast_manifests_equal_the_models_tick_by_tick(kernel_pair):
    ref, fast = kernel_pair
    pairs = [(ref.reset(), fast.reset())]
    statuses = set()
    for _ in range(260):
        a, b = ref.step(), fast.step()
        assert a.states == b.states and a.services == b.services
        pairs.append((a.manifest, b.manifest))
        statuses.update(e.status for e in a.manifest.entities)
    for model, struct in pairs:
        assert isinstance(model, ScenarioManifest) and not isinstance(struct, ScenarioManifest)
        assert struct.to_model() == model
        assert icd_fast.decode(ScenarioManifest, model.to_json_bytes()) == struct
    assert fast.manifest_bytes == icd_fast.encode(fast.manifest)
    assert ref.summary_fields() == fast.summary_fields()
    assert ref.logistics.log == fast.logistics.log
    assert statuses >= {
        OperationalStatus.NOMINAL,
        OperationalStatus.DISABLED,
        OperationalStatus.RESUPPLYING,
    }


def test_follower_columns_equal_followers_one_at_a_time():
    cfg = load_config(None).override({"entities": 40})
    lead = EnvironmentLogicKernel(cfg, 3, backend="kinematic")
    lead.reset()
    path = [lead.step().states["vehicle-0"].position_m[:2] for _ in range(150)]
    one, cols = lead._new_convoy(), lead._new_convoy()
    assert one.followers() == [
        cols.follower_state(c, k) for c in [cols.follower_columns()] for k in range(len(c))
    ]
    for xy in path:
        one.update(xy)
        cols.update(xy)
        c = cols.follower_columns()
        got = [cols.follower_state(c, k) for k in range(len(c))]
        want = one.followers()
        assert got == want and repr(got) == repr(want)  # same bits, signed zeros included
    lead.close()


class _OneAtATime(LogisticsManager):
    """The loop that ``LogisticsManager.tick`` ran before it was vectorised (the reference)."""

    def tick_arrays(self, tick, speed_mps, slope_deg, immobilised=None):
        start = len(self._log)
        leak = self.constraints.table.fuel_leak_pct_per_tick
        cfg = self.config
        for i, e in enumerate(self._list):
            if e.status is OperationalStatus.DISABLED:
                continue
            if e.pending_due is not None and tick >= e.pending_due:
                self._deliver(e, tick)
            e.immobilised = bool(immobilised[i])
            burn = burn_unchecked(
                cfg.r_base,
                float(speed_mps[i]),
                float(slope_deg[i]),
                e.profile,
                e.fuel_pct,
                cfg.idle_burn_pct_per_tick,
            )
            e.fuel_pct = max(0.0, e.fuel_pct - burn - leak)
            self._update_status(e, tick)
        return self._log[start:]


def test_vectorised_logistics_tick_equals_one_entity_at_a_time():
    row = ThreatConstraints(interdiction_p=0.5, latency_ticks=6, fuel_leak_pct_per_tick=0.02)
    ccfg = ConstraintConfig(
        initial_level=ThreatLevel.HIGH,
        engaged_levels=(ThreatLevel.HIGH,),
        levels={lv: row for lv in ThreatLevel},
    )
    cfg = LogisticsConfig(r_base=0.3, idle_burn_pct_per_tick=0.01, denial_cooldown_ticks=9)
    managers = [cls(cfg, ConstraintManager(ccfg), rng=7) for cls in (LogisticsManager, _OneAtATime)]
    rng = np.random.default_rng(11)
    fuel = rng.uniform(5, 100, 30).tolist()
    for lm in managers:
        for i in range(30):
            profile = "hybrid_electric" if i % 7 == 3 else None  # a SoC curve: the slow path
            lm.add_entity(f"e{i}", fuel_pct=fuel[i], profile=profile)
    for t in range(1, 400):
        speed = rng.uniform(-1.0, 6.0, 30) * (rng.random(30) > 0.2)
        slope = rng.uniform(-5.0, 95.0, 30)
        immob = rng.random(30) < 0.05
        asks = [f"e{i}" for i in np.flatnonzero(rng.random(30) < 0.08)]
        logs = []
        for lm in managers:
            entries = lm.tick_arrays(t, speed, slope, immob)
            entries += [lm.request_service(eid, t) for eid in asks]
            logs.append(entries)
        assert logs[0] == logs[1]
        assert managers[0].states() == managers[1].states()
    kinds = {e.kind for e in managers[0].log}
    assert kinds == {"SERVICE", "DELIVERY", "REJECTED", "CANCELLED", "STATUS"}


def test_mapping_tick_and_array_tick_agree_and_refuse_the_same_input():
    a, b = LogisticsManager(), LogisticsManager()
    for lm in (a, b):
        lm.add_entity("x")
        lm.add_entity("y")
    a.tick(1, {"y": (2.0, 10.0, True)})  # x left out: stood still
    b.tick_arrays(1, np.array([0.0, 2.0]), np.array([0.0, 10.0]), np.array([False, True]))
    assert a.states() == b.states()
    with pytest.raises(Exception, match=r"motion\['y'\] speed_mps=nan"):
        a.tick(2, {"y": (float("nan"), 0.0)})
    with pytest.raises(Exception, match=r"each must be \(2,\)"):
        b.tick_arrays(2, np.zeros(3), np.zeros(3))
