"""The live bridge's core over the real lockstep protocol, with a stand-in ROS stack.

Only the rclpy shell (``bridge/ros2/mjtestbed_bridge``) is not run here: this drives the exact
object the node wraps, served by :func:`mjtestbed.sut.serve.serve` to a testbed that binds a
real ZeroMQ socket, while another thread plays the ROS stack: it reads the published
odometry (CDR), decides, and publishes ``/cmd_vel`` (CDR) back, as a node would.
"""

from __future__ import annotations

import itertools
import queue
import threading

import pytest

from mjtestbed.kernel import load_config, run_episode
from mjtestbed.ros2 import mapping as m
from mjtestbed.ros2.live import CommandInbox, RosBridgeSut
from mjtestbed.ros2.types import CLOCK, typestore
from mjtestbed.sut.remote import RemoteSut, SutLink
from mjtestbed.sut.serve import serve

TICKS = 25
DT_NS = 100_000_000


def _law(stamp_ns: int) -> tuple[float, float]:
    """The stand-in stack's control law: a function of the state's time it saw."""
    k = stamp_ns // DT_NS
    return 0.5 + 0.02 * k, 0.05 * (-1) ** k


@pytest.fixture(scope="module")
def run():
    cfg = load_config(None).override(
        {"backend": "kinematic", "mission.max_ticks": TICKS, "entities": 2}
    )
    inbox = CommandInbox()
    seen: queue.Queue = queue.Queue()
    published: list[tuple[str, str, bytes, bool]] = []

    def publish(topic, msgtype, cdr, latched):
        published.append((topic, msgtype, cdr, latched))
        if topic == "/vehicle_0/odom":
            seen.put(cdr)

    def stack():  # another thread, as a ROS 2 node's callbacks are
        while (cdr := seen.get()) is not None:
            odom = m.odometry_from_cdr(cdr)
            fwd, yaw = _law(odom.stamp_ns)
            if odom.stamp_ns // DT_NS == 10:
                inbox.put_request("vehicle_0", True)
            inbox.put_twist("vehicle_0", m.twist_cdr(m.TwistState(fwd, yaw)))

    sut = RosBridgeSut(publish, inbox, cmd_timeout_s=2.0)
    applied: dict[int, tuple[float, float, bool]] = {}

    def on_tick(rec):
        c = rec.command
        applied[rec.tick] = (c.forward_mps, c.yaw_rate_rps, c.request_resupply)

    worker = threading.Thread(target=stack, daemon=True)
    worker.start()
    with RemoteSut(SutLink(endpoint="tcp://127.0.0.1:*", deadline_s=5.0)) as remote:
        server = threading.Thread(target=serve, args=(sut, remote.endpoint), daemon=True)
        server.start()
        summary = run_episode(cfg, 3, sut=remote, on_tick=on_tick)
        remote.close()  # sends shutdown: serve returns
        server.join(10)
    seen.put(None)
    worker.join(10)
    return {"sut": sut, "published": published, "applied": applied, "summary": summary,
            "server_alive": server.is_alive()}  # fmt: skip


def test_every_tick_runs_the_stacks_command(run):
    assert not run["server_alive"]
    assert run["summary"].sut == "ros2_bridge" and run["summary"].sut_fault is None
    applied = run["applied"]
    assert sorted(applied) == list(range(1, TICKS + 1))
    for tick, (fwd, yaw, _) in applied.items():
        # the command of tick k answers the state of tick k - 1
        assert (fwd, yaw) == _law((tick - 1) * DT_NS)
    assert run["sut"].stale == 0  # every answer was fresh: lockstep
    assert [t for t, (_, _, req) in applied.items() if req] == list(range(11, TICKS + 1))


def test_clock_and_topics_follow_the_ticks(run):
    pub = run["published"]
    clocks = [typestore().deserialize_cdr(c, CLOCK).clock for t, _, c, _ in pub if t == "/clock"]
    assert [c.sec * 10**9 + c.nanosec for c in clocks] == [k * DT_NS for k in range(TICKS)]
    topics = {t for t, *_ in pub}
    assert {"/vehicle_0/odom", "/vehicle_1/odom", "/fleet/status", "/tf"} <= topics
    assert not any(t.endswith("gps/fix") for t in topics)  # not georeferenced
    latched = {t for t, _, _, is_latched in pub if is_latched}
    assert latched == {"/map", "/grid_map", "/tf_static"}
    # between two /clock messages: the state of that time, every vehicle once
    at = [i for i, (t, *_) in enumerate(pub) if t == "/clock"]
    for a, b in itertools.pairwise(at):
        odom = [m.odometry_from_cdr(c) for t, _, c, _ in pub[a:b] if t.endswith("/odom")]
        assert [o.frame_id for o in odom] == ["vehicle_0/odom", "vehicle_1/odom"]
        clock = typestore().deserialize_cdr(pub[a][2], CLOCK).clock
        assert {o.stamp_ns for o in odom} == {clock.sec * 10**9 + clock.nanosec}


def test_a_georeference_gives_fixes():
    from mjtestbed.sut.protocol import Command
    from mjtestbed.terrain.geo import GeoReference

    out = []
    sut = RosBridgeSut(lambda *a: out.append(a), CommandInbox(), cmd_timeout_s=0.0,
                       geo=GeoReference.at(10.0, 20.0))  # fmt: skip
    man = load_config(None)  # any manifest: the spawn manifest of a kinematic episode
    from mjtestbed.kernel import EnvironmentLogicKernel

    kernel = EnvironmentLogicKernel(man.override({"backend": "kinematic"}), 1)
    try:
        manifest = kernel.reset()
    finally:
        kernel.close()
    assert sut.observe(manifest, None) == Command(0.0, 0.0, False)  # no /cmd_vel yet: stop
    fix = next(m.fix_from_cdr(c) for t, _, c, _ in out if t == "/vehicle_0/gps/fix")
    assert fix.lat_deg == pytest.approx(10.0, abs=0.01) and fix.frame_id == "vehicle_0/base_link"
    assert sut.stale == 1
