"""TriggerManager: each shipped rule, ordering, unknown/duplicate/late events, rules as data."""

import pytest

from mjtestbed.enums import CommandType, EventTopic, ServiceOutcome, ThreatLevel
from mjtestbed.errors import ConfigError
from mjtestbed.icd import Event, EventPayload
from mjtestbed.logistics import (
    ConstraintManager,
    LogisticsConfig,
    LogisticsManager,
    TriggerManager,
    TriggerRules,
)


def ev(event_id, event_type, tick=0, topic=None, **payload):
    if topic is None:
        threat = {"THREAT_LEVEL_INCREASE", "THREAT_LEVEL_DECREASE", "POPUP_THREAT"}
        topic = EventTopic.THREAT_VECTOR if event_type in threat else EventTopic.ENVIRONMENT_UPDATE
    return Event(
        scenario_id="t",
        tick=tick,
        sim_time_s=tick / 10.0,
        event_id=event_id,
        topic=topic,
        event_type=event_type,
        payload=EventPayload(**payload),
    )


def test_threat_increase_and_decrease_shift_one_level_clamped():
    tm = TriggerManager()
    tm.process([ev(0, "THREAT_LEVEL_INCREASE")], 0)
    assert tm.threat_level is ThreatLevel.ELEVATED
    tm.process([ev(1, "THREAT_LEVEL_INCREASE"), ev(2, "THREAT_LEVEL_INCREASE")], 1)
    assert tm.threat_level is ThreatLevel.HIGH
    rec = tm.process([ev(3, "THREAT_LEVEL_DECREASE")], 2)
    assert tm.threat_level is ThreatLevel.ELEVATED
    assert rec[0].command is CommandType.SET_THREAT and rec[0].detail == "threat HIGH -> ELEVATED"
    tm.process([ev(4, "THREAT_LEVEL_DECREASE"), ev(5, "THREAT_LEVEL_DECREASE")], 3)
    assert tm.threat_level is ThreatLevel.LOW


def test_popup_threat_sets_high():
    tm = TriggerManager()
    tm.process([ev(0, "POPUP_THREAT", position_m=(10.0, 20.0), radius_m=100.0)], 0)
    assert tm.threat_level is ThreatLevel.HIGH
    assert tm.constraints.interdiction_engaged  # HIGH engages interdiction by table


def test_degraded_infrastructure_emits_logistics_friction_and_engages_interdiction():
    cm = ConstraintManager()
    lm = LogisticsManager(LogisticsConfig(), cm, rng=0)
    tm = TriggerManager(constraints=cm)
    lm.add_entity("a")
    assert lm.request_service("a", 0).outcome is ServiceOutcome.SUCCESS  # permissive
    rec = tm.process([ev(0, "DEGRADED_INFRASTRUCTURE", tick=1, interdiction_rate=1.0)], 1)
    assert rec[0].command is CommandType.LOGISTICS_FRICTION
    assert cm.interdiction_engaged and cm.interdiction_p == 1.0
    outcomes = set()
    for i in range(20):
        lm.add_entity(f"b{i}")
        outcomes.add(lm.request_service(f"b{i}", 2).outcome)
    assert outcomes == {ServiceOutcome.DENIAL, ServiceOutcome.LATENCY}  # p = 1: never success
    # Without a payload rate, the threat table's p applies.
    tm.process([ev(1, "INFRASTRUCTURE_RESTORED", tick=3)], 3)
    assert not cm.interdiction_engaged
    tm.process([ev(2, "DEGRADED_INFRASTRUCTURE", tick=4)], 4)
    assert cm.interdiction_p == pytest.approx(0.1)


def test_weather_degradation_changes_visibility_and_fog():
    tm = TriggerManager()
    tm.process([ev(0, "WEATHER_DEGRADATION")], 0)
    assert (tm.environment.visibility_m, tm.environment.fog_density) == (800.0, 0.6)
    tm.process([ev(1, "WEATHER_DEGRADATION", tick=1, visibility_m=350.0, fog_density=0.9)], 1)
    assert (tm.environment.visibility_m, tm.environment.fog_density) == (350.0, 0.9)
    rec = tm.process([ev(2, "WEATHER_CLEARING", tick=2)], 2)
    assert rec[0].command is CommandType.ENVIRONMENT_CHANGE
    assert (tm.environment.visibility_m, tm.environment.fog_density) == (10000.0, 0.0)


def test_unknown_events_are_counted_and_logged_never_raised(caplog):
    tm = TriggerManager()
    recs = tm.process([ev(0, "SOLAR_FLARE"), ev(1, "SOLAR_FLARE"), ev(2, "POPUP_THREAT")], 0)
    assert [r.result for r in recs] == ["UNKNOWN", "UNKNOWN", "APPLIED"]
    assert tm.unknown_counts == {"SOLAR_FLARE": 2} and tm.counts["unknown"] == 2
    assert sum("SOLAR_FLARE" in m for m in caplog.messages) == 1  # logged once per type
    assert tm.threat_level is ThreatLevel.HIGH


def test_ordering_is_by_tick_then_event_id_regardless_of_arrival():
    def final(order):
        tm = TriggerManager()
        events = {
            0: ev(0, "POPUP_THREAT", tick=5),
            1: ev(1, "THREAT_LEVEL_DECREASE", tick=5),
            2: ev(2, "THREAT_LEVEL_INCREASE", tick=3),
        }
        tm.submit([events[i] for i in order])
        for t in range(4):
            tm.step(t)
        assert tm.pending == 2  # tick-5 events wait for their tick
        tm.step(5)
        return tm.threat_level, tuple(r.event_id for r in tm.log)

    results = {final(order) for order in [(0, 1, 2), (2, 1, 0), (1, 0, 2)]}
    # ELEVATED after tick 3, POPUP -> HIGH, then DECREASE -> ELEVATED.
    assert results == {(ThreatLevel.ELEVATED, (2, 0, 1))}


def test_duplicates_ignored_and_late_events_counted():
    tm = TriggerManager()
    tm.step(0)
    tm.step(1)
    tm.submit([ev(0, "THREAT_LEVEL_INCREASE", tick=1)])  # its tick was already stepped
    tm.submit([ev(0, "THREAT_LEVEL_INCREASE", tick=1)])
    recs = tm.step(2)
    assert [r.result for r in recs] == ["APPLIED", "DUPLICATE"]
    assert recs[0].tick == 2 and recs[0].event_tick == 1
    assert tm.counts["late"] == 1 and tm.counts["duplicate"] == 1
    assert tm.threat_level is ThreatLevel.ELEVATED


def test_rules_are_data(tmp_path):
    path = tmp_path / "rules.toml"
    path.write_text(
        '[[rules]]\nevent = "CONVOY_AMBUSH"\ncommand = "SET_THREAT"\nlevel = "HIGH"\n'
        '[[rules]]\nevent = "CONVOY_AMBUSH"\ncommand = "LOGISTICS_FRICTION"\ninterdiction_p = 0.6\n'
    )
    tm = TriggerManager.from_toml(path)
    recs = tm.process([ev(0, "CONVOY_AMBUSH", topic=EventTopic.THREAT_VECTOR)], 0)
    assert [r.command for r in recs] == [CommandType.SET_THREAT, CommandType.LOGISTICS_FRICTION]
    assert tm.threat_level is ThreatLevel.HIGH and tm.constraints.interdiction_p == 0.6
    assert tm.process([ev(1, "THREAT_LEVEL_INCREASE")], 1)[0].result == "UNKNOWN"
    path.write_text('[[rules]]\nevent = "X"\ncommand = "SET_THREAT"\n')
    with pytest.raises(ConfigError, match="exactly one of level, shift"):
        TriggerRules.from_toml(path)
    path.write_text('[[rules]]\nevent = "X"\ncommand = "TELEPORT"\n')
    with pytest.raises(ConfigError, match=r"rules\.0\.command"):
        TriggerRules.from_toml(path)
