"""ZeroMQ event injection over real loopback sockets, and the `mjtestbed inject` command."""

import itertools
import json
import subprocess
import sys
import time

import pytest
import zmq

from mjtestbed.enums import EventTopic, ThreatLevel
from mjtestbed.errors import ConfigError
from mjtestbed.icd import Event
from mjtestbed.logistics import TriggerManager
from mjtestbed.logistics.shipped import shipped_path
from mjtestbed.transport.events import (
    EventInjector,
    EventSubscriber,
    InjectorConfig,
    RandomProcessConfig,
    TimelineEvent,
    events_from_jsonl,
    events_to_jsonl,
    generate_events,
    random_events,
)

ANY_PORT = "tcp://127.0.0.1:*"


@pytest.fixture
def ctx():
    context = zmq.Context()
    yield context
    context.term()


def _events(n=12, seed=1):
    cfg = RandomProcessConfig(rate_hz=5.0)
    evs = random_events(cfg, n_ticks=400, tick_hz=10.0, scenario_id="zmq", rng=seed)
    assert len(evs) >= n
    return evs[:n]


def test_round_trip_over_loopback_with_ephemeral_port_and_handshake(ctx):
    events = _events()
    with EventInjector(ANY_PORT, context=ctx) as inj:
        assert inj.endpoint.startswith("tcp://127.0.0.1:") and not inj.endpoint.endswith("*")
        with EventSubscriber(inj.endpoint, context=ctx) as sub:
            assert inj.wait_for_subscribers(1, timeout_s=10.0) == 1
            assert inj.run(events, pace="burst") == len(events)
            got = sub.receive(len(events), timeout_s=10.0)
            assert sub.poll() == []  # non-blocking when nothing waits
    assert got == events
    assert {e.topic for e in got} == {EventTopic.ENVIRONMENT_UPDATE, EventTopic.THREAT_VECTOR}
    assert sub.stats["received"] == len(events) and sub.stats["missed"] == 0
    # And into the TriggerManager, tick by tick.
    tm = TriggerManager()
    tm.submit(got)
    for t in range(max(e.tick for e in got) + 1):
        tm.step(t)
    assert tm.counts["applied"] + tm.counts["unknown"] == len(events) and tm.pending == 0


def test_topic_filter_delivers_only_subscribed_topics(ctx):
    events = _events(20)
    with (
        EventInjector(ANY_PORT, context=ctx) as inj,
        EventSubscriber(inj.endpoint, topics=[EventTopic.THREAT_VECTOR], context=ctx) as sub,
    ):
        inj.wait_for_subscribers(1, timeout_s=10.0)
        inj.run(events, pace="burst")
        want = [e for e in events if e.topic is EventTopic.THREAT_VECTOR]
        got = sub.receive(len(want), timeout_s=10.0)
    assert got == want


def test_malformed_messages_are_counted_and_survived(ctx):
    good = _events(2)
    bad_tick = json.loads(good[0].to_json())
    bad_tick["tick"] = -4
    nan = good[0].to_json().replace('"sim_time_s":', '"sim_time_s":NaN,"x":')
    wrong_topic = good[0].model_copy(update={"topic": EventTopic.ENVIRONMENT_UPDATE})
    with (
        EventInjector(ANY_PORT, context=ctx) as inj,
        EventSubscriber(inj.endpoint, context=ctx) as sub,
    ):
        inj.wait_for_subscribers(1, timeout_s=10.0)
        inj.publish(good[0])
        inj.publish_raw([b"THREAT_VECTOR", b"{not json"])
        inj.publish_raw([b"THREAT_VECTOR"])  # one frame
        inj.publish_raw([b"THREAT_VECTOR", b"a", b"b"])  # three frames
        inj.publish_raw([b"THREAT_VECTORX", good[0].to_json_bytes()])
        inj.publish_raw([b"ENVIRONMENT_UPDATE", json.dumps(bad_tick).encode()])
        inj.publish_raw([b"ENVIRONMENT_UPDATE", b"\xff\xfe"])
        inj.publish_raw([b"ENVIRONMENT_UPDATE", nan.encode()])
        inj.publish_raw([b"THREAT_VECTOR", wrong_topic.to_json_bytes()])
        inj.publish(good[1])
        got = sub.receive(2, timeout_s=10.0)
        time.sleep(0.05)
        assert sub.poll() == []
    assert got == good  # the stream survived every bad message
    assert sub.stats["malformed"] == 8
    assert sub.malformed["frame_count"] == 2
    assert sub.malformed["malformed_json"] == 1
    assert sub.malformed["unknown_topic"] == 1
    assert sub.malformed["schema_invalid"] == 1
    assert sub.malformed["non_utf8"] == 1
    assert sub.malformed["nan"] == 1
    assert sub.malformed["topic_mismatch"] == 1


def test_slow_joiner_misses_are_counted_from_event_ids(ctx):
    events = _events(6)
    with EventInjector(ANY_PORT, context=ctx) as inj:
        for e in events[:2]:
            inj.publish(e)  # nobody is connected: PUB drops these
        with EventSubscriber(inj.endpoint, context=ctx) as sub:
            assert inj.wait_for_subscribers(1, timeout_s=10.0) == 1
            for e in events[2:]:
                inj.publish(e)
            got = sub.receive(4, timeout_s=10.0)
    assert got == events[2:]
    assert sub.stats["missed"] == 2


def test_wait_for_subscribers_times_out_honestly(ctx):
    with EventInjector(ANY_PORT, context=ctx) as inj:
        t0 = time.monotonic()
        assert inj.wait_for_subscribers(1, timeout_s=0.2) == 0
        assert time.monotonic() - t0 >= 0.2


def test_bad_endpoint_is_a_config_error(ctx):
    with pytest.raises(ConfigError, match="cannot be bound"):
        EventInjector("tcp://not-an-address", context=ctx)


def test_random_process_is_seeded_and_follows_the_mix():
    cfg = RandomProcessConfig(rate_hz=2.0, mix={"POPUP_THREAT": 1.0, "WEATHER_DEGRADATION": 3.0})
    a = random_events(cfg, n_ticks=5000, tick_hz=10.0, rng=9)
    assert a == random_events(cfg, n_ticks=5000, tick_hz=10.0, rng=9)
    assert a != random_events(cfg, n_ticks=5000, tick_hz=10.0, rng=10)
    assert [e.event_id for e in a] == list(range(len(a)))
    assert all(x.tick <= y.tick for x, y in itertools.pairwise(a))
    assert 900 <= len(a) <= 1100  # Poisson mean 1000
    share = sum(e.event_type == "WEATHER_DEGRADATION" for e in a) / len(a)
    assert 0.70 <= share <= 0.80
    w = next(e for e in a if e.event_type == "WEATHER_DEGRADATION")
    assert 200.0 <= w.payload.visibility_m <= 3000.0
    assert events_from_jsonl(events_to_jsonl(a)) == a


def test_timeline_config_and_shipped_files():
    cfg = InjectorConfig.from_toml(shipped_path("inject_timeline.toml"))
    assert cfg.resolved_mode == "timeline"
    evs = generate_events(cfg)
    assert [e.tick for e in evs] == [100, 200, 300, 450, 700, 900]
    assert evs[1].payload.interdiction_rate == 0.4
    tm = TriggerManager()
    tm.submit(evs)
    tm.step(460)
    assert tm.threat_level is ThreatLevel.HIGH and tm.environment.fog_density == 0.7
    tm.step(1000)
    assert tm.threat_level is ThreatLevel.ELEVATED and tm.environment.fog_density == 0.0
    bad = InjectorConfig(events=(TimelineEvent(tick=1, event_type="MYSTERY"),))
    with pytest.raises(ConfigError, match=r"events\[0\]\.topic is required"):
        generate_events(bad)


def _cli(*args):
    return [sys.executable, "-m", "mjtestbed", "inject", *args]


def test_cli_inject_publishes_the_seeded_events_to_a_real_subscriber(ctx):
    args = ["--seed", "5", "--rate", "4", "--duration", "3", "--burst", "--wait-timeout", "60"]
    expected = generate_events(
        InjectorConfig.from_toml().model_copy(
            update={"seed": 5, "duration_s": 3.0, "random": RandomProcessConfig(rate_hz=4.0)}
        )
    )
    assert expected
    proc = subprocess.Popen(
        _cli("--endpoint", ANY_PORT, *args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        endpoint = None
        for line in proc.stderr:
            if line.startswith("inject: bound "):
                endpoint = line.split()[-1]
                break
        assert endpoint and endpoint.startswith("tcp://127.0.0.1:")
        with EventSubscriber(endpoint, context=ctx) as sub:
            got = sub.receive(len(expected), timeout_s=60.0)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert got == expected  # same seed, another process, same events
    assert events_from_jsonl(out) == expected
    assert f"published {len(expected)} event(s)" in err


def test_cli_inject_dry_run_and_errors(tmp_path):
    out = subprocess.run(
        _cli("--dry-run", "--seed", "5", "--rate", "4", "--duration", "3"),
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    expected = generate_events(
        InjectorConfig(seed=5, duration_s=3.0, random=RandomProcessConfig(rate_hz=4.0))
    )
    assert [Event.model_validate_json(x) for x in out.splitlines()] == expected
    timeline = shipped_path("inject_timeline.toml")
    res = subprocess.run(
        _cli("--config", str(timeline), "--rate", "2", "--dry-run"),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "--rate applies to the random process" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_realtime_pacing_sends_each_event_no_earlier_than_its_tick(ctx):
    base = _events(3)
    events = [e.model_copy(update={"tick": t}) for e, t in zip(base, (0, 2, 6), strict=True)]
    sent: list[float] = []
    with (
        EventInjector(ANY_PORT, context=ctx) as inj,
        EventSubscriber(inj.endpoint, context=ctx) as sub,
    ):
        inj.wait_for_subscribers(1, timeout_s=10.0)
        t0 = time.monotonic()
        inj.run(
            events,
            tick_hz=20.0,
            pace="realtime",
            lead_ticks=2,
            on_publish=lambda e: sent.append(time.monotonic() - t0),
        )
        got = sub.receive(3, timeout_s=10.0)
    assert got == events
    # Due at max(0, tick - lead) / tick_hz: 0, 0, 0.2 s (lower bounds only; the machine is shared).
    assert sent[2] >= 0.2 - 1e-3
