"""Convoy followers' fuel: they burn their own and ask for resupply at the lead SUT's threshold."""

from __future__ import annotations

import pytest
from kernel_scenarios import designed, flat

from mjtestbed.enums import OperationalStatus, ServiceOutcome
from mjtestbed.kernel.kernel import EnvironmentLogicKernel


@pytest.mark.parametrize(("sut", "threshold"), [("greedy", 10.0), ("risk_aware", 30.0)])
def test_followers_request_resupply_at_the_lead_suts_threshold(base_config, sut, threshold):
    # 170 m of flat ground with a tank that lasts ~120 m: everyone needs one resupply.
    sc = designed(flat(201), (20.0, 100.0), (190.0, 100.0))
    cfg = base_config.override({"entities": 5, "logistics.r_base": 0.16, "sut": sut})
    k = EnvironmentLogicKernel(cfg, 0, scenario=sc)
    assert k.request_pct == threshold == k.mission_context().request_pct
    prev = k.reset()
    first_request: dict[str, tuple[int, float]] = {}
    statuses: set[OperationalStatus] = set()
    while not k.done:
        rec = k.step()
        fuel_before = {e.id: e.fuel_pct for e in prev.entities}
        for e in rec.services:
            if e.kind == "SERVICE" and e.entity_id not in first_request:
                first_request[e.entity_id] = (rec.tick, fuel_before[e.entity_id])
        statuses.update(e.status for e in rec.manifest.entities if e.id != "goal")
        prev = rec.manifest
        assert k.tick < 2000
    assert k.outcome.value == "COMPLETED"
    assert OperationalStatus.DISABLED not in statuses  # nobody ran dry
    assert set(first_request) == set(k.entity_ids)  # the lead and every follower asked
    for eid in k.entity_ids[1:]:
        _tick, fuel = first_request[eid]
        # Asked on the tick its fuel crossed the threshold (one tick burns < 1 %).
        assert threshold <= fuel < threshold + 1.0, (eid, fuel)
    services = [e for e in k.logistics.log if e.kind == "SERVICE"]
    assert all(e.outcome is ServiceOutcome.SUCCESS for e in services)  # permissive: p = 0
    assert all(k.logistics.state(eid).fuel_pct > threshold for eid in k.entity_ids)


def test_followers_face_the_same_service_trials_as_the_lead(base_config):
    # Contested: every request (lead or follower) is one trial at the interdiction p.
    sc = designed(flat(201), (20.0, 100.0), (190.0, 100.0))
    cfg = base_config.override(
        {
            "entities": 8,
            "logistics.r_base": 0.16,
            "sut": "risk_aware",
            "logistics.interdiction_rate": 0.6,
        }
    )
    k = EnvironmentLogicKernel(cfg, 1, scenario=sc)
    k.reset()
    while not k.done:
        k.step()
    trials = [e for e in k.logistics.log if e.kind == "SERVICE" and e.entity_id != "vehicle-0"]
    assert trials and all(e.interdiction_p == pytest.approx(0.6) for e in trials)
    assert {e.outcome for e in trials} >= {ServiceOutcome.SUCCESS, ServiceOutcome.DENIAL}
