"""LogisticsManager: burn, status machine, resupply outcomes, determinism."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjtestbed.enums import OperationalStatus, ServiceOutcome, ThreatLevel
from mjtestbed.errors import ConfigError
from mjtestbed.logistics import (
    ConstraintConfig,
    ConstraintManager,
    LogisticsConfig,
    LogisticsManager,
    Motion,
    ThreatConstraints,
)


def _constraints(p=0.4, latency=7, leak=0.0, engaged=(ThreatLevel.HIGH,)):
    row = ThreatConstraints(interdiction_p=p, latency_ticks=latency, fuel_leak_pct_per_tick=leak)
    cfg = ConstraintConfig(
        initial_level=ThreatLevel.HIGH,
        engaged_levels=engaged,
        levels={lv: row for lv in ThreatLevel},
    )
    return ConstraintManager(cfg)


def test_fuel_burns_by_eq5_and_status_goes_critical_then_disabled():
    cfg = LogisticsConfig(r_base=0.5, critical_fuel_pct=20.0)
    lm = LogisticsManager(cfg)
    lm.add_entity("ugv", fuel_pct=22.0)
    lm.tick(0, {"ugv": (2.0, 30.0)})  # 0.5 * 2 * 2 = 2 %
    assert lm.state("ugv").fuel_pct == pytest.approx(20.0)
    assert lm.state("ugv").status is OperationalStatus.NOMINAL
    lm.tick(1, {"ugv": Motion(1.0, 0.0)})
    assert lm.state("ugv").status is OperationalStatus.CRITICAL
    t = 2
    while lm.state("ugv").fuel_pct > 0:
        lm.tick(t, {"ugv": (4.0, 10.0)})
        t += 1
    s = lm.state("ugv")
    assert s.fuel_pct == 0.0
    assert s.status is OperationalStatus.DISABLED
    lm.tick(t, {"ugv": (4.0, 10.0)})
    assert lm.state("ugv").fuel_pct == 0.0  # terminal: no burn, never negative
    rejected = lm.request_service("ugv", t)
    assert rejected.kind == "REJECTED" and "DISABLED" in rejected.reason
    transitions = [e.reason for e in lm.log if e.kind == "STATUS"]
    assert transitions[0].startswith("NOMINAL -> CRITICAL")
    assert transitions[-1].startswith("CRITICAL -> DISABLED")


def test_immobilised_vehicle_is_critical():
    lm = LogisticsManager()
    lm.add_entity("a")
    lm.tick(0, {"a": (0.0, 25.0, True)})
    assert lm.state("a").status is OperationalStatus.CRITICAL
    lm.tick(1, {"a": (1.0, 5.0, False)})
    assert lm.state("a").status is OperationalStatus.NOMINAL


def test_permissive_conditions_always_succeed():
    lm = LogisticsManager(LogisticsConfig(r_base=1.0), ConstraintManager(), rng=1)
    assert not lm.constraints.interdiction_engaged  # shipped table starts LOW, permissive
    ids = [f"u{i}" for i in range(200)]
    for i in ids:
        lm.add_entity(i, fuel_pct=10.0)
    results = [lm.request_service(i, 3) for i in ids]
    assert all(r.kind == "SERVICE" and r.outcome is ServiceOutcome.SUCCESS for r in results)
    assert all(lm.state(i).fuel_pct == 100.0 for i in ids)
    assert "permissive" in results[0].reason
    # Friction engaged at p = 0 is permissive too.
    lm.constraints.engage_friction(0.0)
    lm.add_entity("late", fuel_pct=1.0)
    assert lm.request_service("late", 4).outcome is ServiceOutcome.SUCCESS


def test_latency_delivers_exactly_delta_ticks_later():
    delta = 7
    lm = LogisticsManager(LogisticsConfig(r_base=0.1), _constraints(p=1.0, latency=delta), rng=11)
    ids = [f"u{i}" for i in range(12)]
    for i in ids:
        lm.add_entity(i, fuel_pct=50.0)
    requested_at = 4
    outcomes = {i: lm.request_service(i, requested_at).outcome for i in ids}
    late = [i for i, o in outcomes.items() if o is ServiceOutcome.LATENCY]
    assert late and set(outcomes.values()) <= {ServiceOutcome.LATENCY, ServiceOutcome.DENIAL}
    eid = late[0]
    assert lm.state(eid).status is OperationalStatus.RESUPPLYING
    assert lm.state(eid).pending_delivery_tick == requested_at + delta
    again = lm.request_service(eid, requested_at + 1)
    assert again.kind == "REJECTED" and "already due" in again.reason
    for t in range(requested_at, requested_at + delta):
        lm.tick(t, {eid: (1.0, 0.0)})
        assert lm.state(eid).fuel_pct < 50.0
        assert lm.state(eid).status is OperationalStatus.RESUPPLYING
    fresh = lm.tick(requested_at + delta, {eid: (0.0, 0.0)})
    deliveries = [e for e in fresh if e.kind == "DELIVERY" and e.entity_id == eid]
    assert len(deliveries) == 1 and deliveries[0].tick == requested_at + delta
    assert lm.state(eid).fuel_pct == 100.0
    assert lm.state(eid).status is OperationalStatus.NOMINAL


def test_denial_delivers_nothing_and_starts_the_cooldown():
    cooldown = 30
    lm = LogisticsManager(
        LogisticsConfig(r_base=0.1, denial_cooldown_ticks=cooldown),
        _constraints(p=1.0, latency=5),
        rng=5,
    )
    for i in range(12):
        lm.add_entity(f"u{i}", fuel_pct=40.0)
    denied = [f"u{i}" for i in range(12) if lm.request_service(f"u{i}", 0).outcome == "DENIAL"]
    assert denied
    eid = denied[0]
    assert lm.state(eid).fuel_pct == 40.0
    assert lm.state(eid).cooldown_until_tick == cooldown
    for t in range(1, 60):
        lm.tick(t, {eid: (1.0, 0.0)})
        if t < cooldown:
            r = lm.request_service(eid, t)
            assert r.kind == "REJECTED" and "cooldown" in r.reason
    assert not [e for e in lm.log if e.entity_id == eid and e.kind == "DELIVERY"]
    assert lm.state(eid).fuel_pct == pytest.approx(40.0 - 59 * 0.1)
    assert lm.request_service(eid, cooldown + 40).kind == "SERVICE"


def test_dry_while_waiting_cancels_the_delivery():
    lm = LogisticsManager(LogisticsConfig(r_base=1.0), _constraints(p=1.0, latency=50), rng=2)
    for i in range(12):
        lm.add_entity(f"u{i}", fuel_pct=3.0)
    eid = next(f"u{i}" for i in range(12) if lm.request_service(f"u{i}", 0).outcome == "LATENCY")
    for t in range(0, 60):
        lm.tick(t, {eid: (1.0, 0.0)})
    assert lm.state(eid).status is OperationalStatus.DISABLED
    kinds = [e.kind for e in lm.log if e.entity_id == eid]
    assert "CANCELLED" in kinds and "DELIVERY" not in kinds


def test_fuel_leak_from_the_constraint_table():
    lm = LogisticsManager(LogisticsConfig(r_base=0.0), _constraints(leak=0.25))
    lm.add_entity("a")
    for t in range(4):
        lm.tick(t, {})
    assert lm.state("a").fuel_pct == pytest.approx(99.0)


_motion = st.tuples(
    st.floats(-40.0, 40.0, allow_nan=False),
    st.floats(-90.0, 90.0, allow_nan=False),
    st.booleans(),
)


@settings(max_examples=150, deadline=None)
@given(
    steps=st.lists(_motion, min_size=1, max_size=80),
    r_base=st.floats(0.0, 2.0),
    fuel=st.floats(0.0, 100.0),
    leak=st.floats(0.0, 1.0),
    profile=st.sampled_from(["tracked_diesel", "wheeled_diesel", "hybrid_electric"]),
)
def test_fuel_never_increases_without_resupply_and_stays_in_bounds(
    steps, r_base, fuel, leak, profile
):
    lm = LogisticsManager(
        LogisticsConfig(r_base=r_base, profile=profile, idle_burn_pct_per_tick=0.01),
        _constraints(leak=leak),
    )
    lm.add_entity("a", fuel_pct=fuel)
    prev = fuel
    for t, m in enumerate(steps):
        lm.tick(t, {"a": m})
        now = lm.state("a").fuel_pct
        assert 0.0 <= now <= 100.0
        assert now <= prev
        prev = now
    assert (lm.state("a").status is OperationalStatus.DISABLED) == (prev == 0.0)


def _scripted_run(seed):
    lm = LogisticsManager(
        LogisticsConfig(r_base=0.3, denial_cooldown_ticks=5), _constraints(p=0.4), rng=seed
    )
    for i in range(3):
        lm.add_entity(f"u{i}")
    for t in range(300):
        lm.tick(t, {f"u{i}": (3.0 + i, 10.0 * i) for i in range(3)})
        for i in range(3):
            if lm.state(f"u{i}").fuel_pct < 40.0:
                lm.request_service(f"u{i}", t)
    return lm.log_records()


def test_same_seed_gives_the_same_outcome_log():
    a, b = _scripted_run(123), _scripted_run(123)
    assert a == b
    assert sum(1 for r in a if r["kind"] == "SERVICE") > 10
    assert a != _scripted_run(124)


def test_bad_entities_and_values_are_config_errors():
    lm = LogisticsManager()
    with pytest.raises(ConfigError, match=r"fuel_pct=-3.0 is outside \[0.0, 100.0\]"):
        lm.add_entity("a", fuel_pct=-3.0)
    lm.add_entity("a")
    with pytest.raises(ConfigError, match="already registered"):
        lm.add_entity("a")
    with pytest.raises(ConfigError, match="entity_id='ghost', which is not registered"):
        lm.tick(0, {"ghost": (1.0, 0.0)})
    with pytest.raises(ConfigError, match="ghost"):
        lm.request_service("ghost", 0)
    with pytest.raises(ConfigError, match=r"speed_mps=nan, slope_deg=0.0: both must be finite"):
        lm.tick(0, {"a": (float("nan"), 0.0)})
    assert lm.expend_ammo("a", 30) == 30 and lm.expend_ammo("a", 500) == 70
    assert lm.state("a").ammo == 0


def test_logistics_config_from_toml(tmp_path):
    path = tmp_path / "l.toml"
    path.write_text('[logistics]\nr_base = 0.02\nprofile = "hybrid_electric"\n')
    cfg = LogisticsConfig.from_toml(path)
    assert cfg.r_base == 0.02 and cfg.profile == "hybrid_electric"
    path.write_text('[logistics]\nprofile = "steam"\n')
    with pytest.raises(ConfigError, match="profile"):
        LogisticsConfig.from_toml(path)


def test_disabled_flags_follow_each_entitys_status_in_registration_order():
    lm = LogisticsManager(LogisticsConfig(r_base=0.5, critical_fuel_pct=20.0))
    for eid, fuel in (("a", 50.0), ("b", 1.0), ("c", 0.0), ("d", 3.0)):
        lm.add_entity(eid, fuel_pct=fuel)
    for t in range(3):
        lm.tick(t, {"b": (4.0, 0.0), "d": (0.5, 0.0)})
        flags = lm.disabled().tolist()
        assert flags == [lm.status(e) is OperationalStatus.DISABLED for e in lm.entity_ids]
    assert lm.disabled().tolist() == [False, True, True, False]


def test_may_request_lists_exactly_who_the_rule_lets_ask():
    lm = LogisticsManager(
        LogisticsConfig(r_base=0.5, critical_fuel_pct=20.0, denial_cooldown_ticks=3),
        _constraints(p=0.6, latency=2),
        rng=7,
    )
    for i, fuel in enumerate((50.0, 12.0, 0.0, 9.0, 15.0, 30.0, 4.0)):
        lm.add_entity(f"e{i}", fuel_pct=fuel)
    waiting = (OperationalStatus.DISABLED, OperationalStatus.RESUPPLYING)
    asked = set()
    for t in range(12):
        states = [lm.state(e) for e in lm.entity_ids]
        expected = [
            s.entity_id
            for s in states
            if s.fuel_pct < 25.0
            and s.status not in waiting
            and (s.cooldown_until_tick is None or t >= s.cooldown_until_tick)
        ]
        got = lm.may_request(25.0, t)
        assert got == expected
        for eid in got:
            asked.add(lm.request_service(eid, t).outcome)
        lm.tick(t, {e: (1.0, 5.0) for e in lm.entity_ids})
    assert {ServiceOutcome.SUCCESS, ServiceOutcome.DENIAL} <= asked  # cooldowns were exercised


def test_tick_burns_are_eq5_at_the_fuel_before_the_tick_plus_the_leak():
    from mjtestbed.logistics import consumption

    cfg = LogisticsConfig(r_base=0.5, idle_burn_pct_per_tick=0.01)
    lm = LogisticsManager(cfg, _constraints(p=1.0, latency=1, leak=0.02), rng=11)
    profiles = {"diesel": "tracked_diesel", "hybrid": "hybrid_electric", "dry": "tracked_diesel"}
    profiles |= {f"due{i}": "hybrid_electric" for i in range(6)}  # a SoC curve, a delivery due
    fuel = {"diesel": 50.0, "hybrid": 12.0, "dry": 0.0} | {f"due{i}": 8.0 for i in range(6)}
    for eid, prof in profiles.items():
        lm.add_entity(eid, fuel_pct=fuel[eid], profile=prof)
    lm.tick(0, {})
    assert lm.state("dry").status is OperationalStatus.DISABLED
    outcomes = [lm.request_service(f"due{i}", 0).outcome for i in range(6)]
    assert ServiceOutcome.LATENCY in outcomes  # due at tick 1
    before = lm.fuel_column()
    motion = {eid: (1.0 + 0.5 * i, 4.0 * i) for i, eid in enumerate(profiles)}
    lm.tick(1, motion)
    burns = lm.tick_burns().tolist()
    assert lm.entity_ids == list(profiles)
    for i, eid in enumerate(profiles):
        if eid == "dry":
            assert burns[i] == 0.0
            continue
        v, slope = motion[eid]
        want = consumption(0.5, v, slope, profiles[eid], soc_pct=float(before[i]), idle_burn=0.01)
        assert burns[i] == want + 0.02, eid  # bit for bit: the kernel's burn record reads it
    late = 3 + outcomes.index(ServiceOutcome.LATENCY)  # delivered this tick, then burnt
    assert lm.state(lm.entity_ids[late]).fuel_pct > 90.0
    v, slope = motion[lm.entity_ids[late]]
    at_full = consumption(0.5, v, slope, "hybrid_electric", soc_pct=100.0, idle_burn=0.01)
    assert burns[late] > at_full + 0.02  # charged at the low fuel it had (the curve's 1.25x)
