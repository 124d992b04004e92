"""Live software-in-the-loop sessions: the kernel in real time, physics over UDP.

Processes and sockets of a session (all loopback unless told otherwise)::

    physics runner ──TelemetryPacket, UDP 3001──► kernel ──ScenarioManifest, UDP 3000──► listeners
    (MuJoCo, or an  ◄──SutCommand, UDP (runner)──┘  ▲   ▲                              (Unreal,
     Unreal Chaos                                    │   └── SutCommand, UDP 3002 (external SUT)
     client)                                         └────── Event, ZeroMQ SUB (injector)

The runner (:func:`run_physics_runner`, started as ``python -m mjtestbed.sil.session``) builds
the same scenario from (config, seed), steps the physical vehicles in real time at the session
rate, publishes one ``TelemetryPacket`` per step and drives them with the ``SutCommand``
datagrams the kernel sends to its command port. The kernel consumes telemetry only from its
socket (:class:`RemoteBackend`), so an Unreal Chaos client that sends the same packets can take
the runner's place: with ``--physics external`` the kernel publishes the spawn manifest (tick 0)
at the session rate until the first ``TelemetryPacket`` arrives, so that a client which places
its vehicles from manifests (and answers each with telemetry) can start. A convoy of
``--entities N`` is the physical lead plus N−1 kinematic followers on the lead's trail (see
:mod:`mjtestbed.kernel.convoy`).
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjtestbed.errors import ConfigError, PhysicsError
from mjtestbed.icd import EntityTelemetry, SutCommand, TelemetryPacket, TelemetrySource
from mjtestbed.kernel.backends import DriveCommand, Pose2D, VehicleState
from mjtestbed.kernel.config import EpisodeConfig, parse_config
from mjtestbed.runtime.procs import die_with_parent
from mjtestbed.runtime.slack_gc import SlackCollector

if TYPE_CHECKING:
    from mjtestbed.transport.dis import DisBridge, DisSettings

log = logging.getLogger(__name__)

READY_PREFIX = "SIL-RUNNER-READY"


# ---------------------------------------------------------------------------- telemetry <-> wire
def to_entity_telemetry(entity_id: str, st: VehicleState) -> EntityTelemetry:
    """A wire ``EntityTelemetry`` from a backend state (values clamped to the ICD ranges)."""
    q = st.quat_wxyz
    n = math.sqrt(sum(v * v for v in q)) or 1.0
    return EntityTelemetry(
        entity_id=entity_id,
        position_m=tuple(float(v) for v in st.position_m),
        quat_wxyz=tuple(float(v) / n for v in q),
        velocity_mps=tuple(float(v) for v in st.velocity_mps),
        speed_mps=abs(float(st.speed_mps)),
        slope_deg=min(max(float(st.slope_deg), 0.0), 90.0),
        pitch_deg=min(max(float(st.pitch_deg), -90.0), 90.0),
        roll_deg=min(max(float(st.roll_deg), -180.0), 180.0),
        slip_left=min(max(float(st.slip_left), 0.0), 1.0),
        slip_right=min(max(float(st.slip_right), 0.0), 1.0),
        hull_collision_count=int(st.hull_collision_count),
        hull_max_force_n=max(0.0, float(st.hull_max_force_n)),
        wheel_contacts=int(st.wheel_contacts),
        immobilised=bool(st.immobilised),
    )


class FirstPacketCancelled(PhysicsError):
    """The wait for the first telemetry packet ended because the session was told to stop."""


@dataclass
class RemoteStats:
    """What the kernel saw of the runner's telemetry."""

    packets: int = 0
    stale_ticks: int = 0
    missing_entities: int = 0


class RemoteBackend:
    """A :class:`PhysicsBackend` whose physics runs elsewhere and arrives over UDP.

    ``step`` sends one speed/yaw-rate ``SutCommand`` per physical vehicle to the runner (when
    ``command_target`` is set), then drains the telemetry socket and uses the newest packet. A
    tick with no new packet reuses the last states (counted as ``stale_ticks``).

    Args:
        receiver: the kernel's :class:`~mjtestbed.transport.udp.TelemetryReceiver`.
        entity_ids: ids of the physical vehicles, in backend order.
        dt_s: control tick, s.
        scenario_id: header of the commands sent.
        command_target: the runner's command address ``(host, port)``, or None.
        first_packet_timeout_s: how long ``reset`` waits for the first packet.
        should_stop: polled while ``reset`` waits for the first packet (at least every 0.2 s);
            when it returns True, ``reset`` raises :class:`FirstPacketCancelled` (the session
            was interrupted or its duration ran out before any telemetry arrived).
        while_waiting: called every ``dt_s`` while ``reset`` waits for the first packet (the
            session publishes the spawn manifest with it, so that an external physics client
            that places its vehicles from manifests can start), or None.
    """

    name = "remote"

    def __init__(
        self,
        receiver: Any,
        entity_ids: Sequence[str],
        dt_s: float,
        *,
        scenario_id: str,
        command_target: tuple[str, int] | None = None,
        first_packet_timeout_s: float = 120.0,
        while_waiting: Callable[[], object] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        from mjtestbed.transport.udp import SutCommandSender

        self.receiver = receiver
        self.ids = list(entity_ids)
        self.dt_s = float(dt_s)
        self.scenario_id = scenario_id
        self.sender = SutCommandSender(command_target) if command_target else None
        self.timeout_s = float(first_packet_timeout_s)
        self.while_waiting = while_waiting
        self.should_stop = should_stop
        self.stats = RemoteStats()
        self._states: list[VehicleState] = []
        self._k = 0

    def _take(self) -> bool:
        pkt = self.receiver.latest()
        if pkt is None:
            return False
        self.stats.packets += 1
        by_id = {e.entity_id: e for e in pkt.entities}
        states = []
        for i, eid in enumerate(self.ids):
            tel = by_id.get(eid)
            if tel is None:
                self.stats.missing_entities += 1
                if i < len(self._states):
                    states.append(self._states[i])
                    continue
                return False
            states.append(VehicleState.from_telemetry(tel))
        self._states = states
        return True

    def reset(self, spawns: Sequence[Pose2D]) -> list[VehicleState]:
        now = time.monotonic()
        deadline = now + self.timeout_s
        due = now  # next while_waiting call
        while not self._take():
            if self.should_stop is not None and self.should_stop():
                raise FirstPacketCancelled(
                    "the session stopped before any telemetry arrived on UDP "
                    f"{self.receiver.address[0]}:{self.receiver.address[1]}"
                )
            now = time.monotonic()
            left = deadline - now
            if left <= 0:
                raise PhysicsError(
                    f"no telemetry from the physics runner within {self.timeout_s:g} s on "
                    f"UDP {self.receiver.address[0]}:{self.receiver.address[1]}"
                )
            if self.while_waiting is not None:
                if now >= due:
                    self.while_waiting()
                    due = max(due + self.dt_s, now)
                left = min(left, max(due - now, 0.0))
            self.receiver.wait(min(left, 0.2))
        return list(self._states)

    def step(self, commands: Sequence[DriveCommand]) -> list[VehicleState]:
        self._k += 1
        if self.sender is not None:
            for eid, (fwd, yaw) in zip(self.ids, commands, strict=False):
                self.sender.send(
                    SutCommand(
                        scenario_id=self.scenario_id,
                        tick=self._k,
                        sim_time_s=self._k * self.dt_s,
                        entity_id=eid,
                        speed_mps=float(max(-30.0, min(30.0, fwd))),
                        yaw_rate_rps=float(max(-10.0, min(10.0, yaw))),
                    )
                )
        if not self._take():
            self.stats.stale_ticks += 1
        return list(self._states)

    def close(self) -> None:
        if self.sender is not None:
            self.sender.close()


# ---------------------------------------------------------------------------- the runner
def run_physics_runner(
    config: EpisodeConfig,
    seed: int,
    *,
    telemetry_to: tuple[str, int],
    rate_hz: float,
    physics: str = "mujoco",
    duration_s: float | None = None,
    command_host: str = "127.0.0.1",
    announce: bool = True,
) -> int:
    """Step the physical vehicles in real time and publish their telemetry (the SIL runner).

    Prints ``SIL-RUNNER-READY <port>`` (its command port) once the scene is built, then runs
    until SIGTERM/SIGINT, ``duration_s``, or its parent process exits.

    Returns:
        The number of telemetry packets sent.
    """
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel
    from mjtestbed.transport.udp import SutCommandReceiver, TelemetrySender

    dt = 1.0 / rate_hz
    cfg = config.override({"mission.control_rate_hz": rate_hz})
    kernel = EnvironmentLogicKernel(cfg, seed, backend=physics)
    backend = kernel.backend
    ids = kernel.physical_ids
    states = backend.reset(kernel.spawn_poses())
    commands = SutCommandReceiver(command_host, 0)
    sender = TelemetrySender(telemetry_to)
    stop = {"flag": False}

    def _stop(*_: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    parent = os.getppid()
    if announce:
        sys.stdout.write(f"{READY_PREFIX} {commands.address[1]}\n")
        sys.stdout.flush()
    drive: dict[str, DriveCommand] = {}
    source = TelemetrySource.MUJOCO
    gc.freeze()  # no full collection walks the scene in the middle of a step
    collector = SlackCollector()  # young garbage collected in the wait, not in the step
    collector.start()
    t0 = time.monotonic()
    k = 0
    try:
        while not stop["flag"]:
            for c in commands.poll():
                if c.mode == "speed_yaw":
                    drive[c.entity_id] = (float(c.speed_mps), float(c.yaw_rate_rps))
            if k > 0:
                states = backend.step([drive.get(i, (0.0, 0.0)) for i in ids])
            sender.send(
                TelemetryPacket(
                    scenario_id=cfg.scenario_id,
                    tick=k,
                    sim_time_s=k * dt,
                    source=source,
                    entities=tuple(
                        to_entity_telemetry(i, s) for i, s in zip(ids, states, strict=True)
                    ),
                )
            )
            k += 1
            if duration_s is not None and k * dt >= duration_s:
                break
            if os.getppid() != parent:
                break  # the kernel went away
            collector.idle(t0 + k * dt - time.monotonic())
            left = t0 + k * dt - time.monotonic()
            if left > 0:
                time.sleep(left)
    finally:
        collector.stop()
        gc.unfreeze()
        commands.close()
        sender.close()
        backend.close()
    return k


def _runner_main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="mjtestbed SIL physics runner")
    ap.add_argument("--config-json", required=True, help="file with the episode config as JSON")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=60.0)
    ap.add_argument("--telemetry-to", required=True, help="HOST:PORT of the kernel")
    ap.add_argument("--physics", default="mujoco", choices=("mujoco", "kinematic"))
    ap.add_argument("--duration", type=float, default=None)
    args = ap.parse_args(argv)
    cfg = parse_config(json.loads(Path(args.config_json).read_text()), source=args.config_json)
    host, _, port = args.telemetry_to.rpartition(":")
    run_physics_runner(
        cfg,
        args.seed,
        telemetry_to=(host, int(port)),
        rate_hz=args.rate,
        physics=args.physics,
        duration_s=args.duration,
    )
    return 0


# ---------------------------------------------------------------------------- the session
@dataclass
class SilStats:
    """End-of-session statistics (``mjtestbed sil`` prints them)."""

    ticks: int = 0
    late_ticks: int = 0
    max_lateness_ms: float = 0.0
    manifests_sent: int = 0
    spawn_manifests: int = 0
    entities: int = 0
    telemetry_packets: int = 0
    stale_telemetry_ticks: int = 0
    dropped: dict[str, dict[str, int]] = field(default_factory=dict)
    events_received: int = 0
    events_applied: int = 0
    external_commands: int = 0
    outcome: str | None = None
    threat_level: str = "LOW"
    wall_s: float = 0.0
    dis: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return dict(self.__dict__)


class SilSession:
    """A real-time session: runner subprocess, kernel, sockets; ``run()`` until done.

    Args:
        config: the episode config (its control rate is replaced by ``rate_hz``).
        seed: scenario seed.
        rate_hz: tick rate (manifests per second), 1-1000 Hz.
        duration_s: stop after this long (None: until SIGINT); it also bounds the wait for the
            first telemetry packet.
        entities: convoy size (the lead + followers on its trail).
        physical_followers: how many followers the runner simulates as vehicles (the rest are
            kinematic in the kernel).
        manifest_to: manifest targets ``host:port``.
        telemetry_port: kernel's telemetry bind port (0 = ephemeral).
        command_port: kernel's external SUT command port (0 = ephemeral).
        events: ZeroMQ endpoint of an event injector, or None.
        physics: the runner's engine: ``mujoco`` or ``kinematic``; ``external`` starts no
            runner (an Unreal Chaos client publishes telemetry instead).
        runner_command_to: with ``physics="external"``, where to send drive commands.
        sut: the built-in SUT driving the lead unless external commands arrive.
        host: bind address of the kernel's sockets.
        dis: DIS identity and rules (:class:`~mjtestbed.transport.dis.DisSettings`); the
            bridge runs when ``dis_to`` or ``dis_listen`` is given.
        dis_to: ``host:port`` targets of our Entity State PDUs.
        dis_listen: ``host:port`` to receive the exercise's PDUs on.
        rerun_url: stream the session to the rerun viewer or relay at this
            ``rerun+http://HOST:PORT/proxy`` URL (the recording of every tick), or None.
    """

    def __init__(
        self,
        config: EpisodeConfig,
        seed: int = 0,
        *,
        rate_hz: float = 60.0,
        duration_s: float | None = None,
        entities: int | None = None,
        physical_followers: int | None = None,
        manifest_to: Sequence[str] = ("127.0.0.1:3000",),
        telemetry_port: int = 3001,
        command_port: int = 3002,
        events: str | None = None,
        physics: str = "mujoco",
        runner_command_to: str | None = None,
        sut: str | None = None,
        host: str = "127.0.0.1",
        dis: DisSettings | None = None,
        dis_to: Sequence[str] = (),
        dis_listen: str | None = None,
        rerun_url: str | None = None,
    ) -> None:
        if not 1.0 <= rate_hz <= 1000.0:
            raise ConfigError(f"rate={rate_hz} Hz is outside [1, 1000]")
        if physics not in ("mujoco", "kinematic", "external"):
            raise ConfigError(f"physics={physics!r} must be mujoco, kinematic or external")
        updates: dict[str, Any] = {
            "mission.control_rate_hz": float(rate_hz),
            "mission.max_ticks": 10**9,
        }
        if entities is not None:
            updates["entities"] = int(entities)
        if physical_followers is not None:
            updates["physical_followers"] = int(physical_followers)
        if sut is not None:
            updates["sut"] = sut
        self.config = config.override(updates)
        self.seed = int(seed)
        self.rate_hz = float(rate_hz)
        self.duration_s = duration_s
        self.manifest_to = list(manifest_to)
        self.telemetry_port = int(telemetry_port)
        self.command_port = int(command_port)
        self.events = events
        self.physics = physics
        self.runner_command_to = runner_command_to
        self.host = host
        self.dis_settings = dis
        self.dis_to = list(dis_to)
        self.dis_listen = dis_listen
        self.rerun_url = rerun_url
        self.stats = SilStats()
        self._stop = False
        self._runner: subprocess.Popen | None = None

    def stop(self, *_: object) -> None:
        """Ask the loop to end after the current tick (signal-handler safe)."""
        self._stop = True

    def _start_runner(self, telemetry_addr: tuple[str, int]) -> tuple[str, int]:
        fd, path = tempfile.mkstemp(prefix="mjtestbed-sil-", suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump(self.config.model_dump(mode="json"), f)
        self._config_file = path
        cmd = [
            sys.executable,
            "-m",
            "mjtestbed.sil.session",
            "--config-json",
            path,
            "--seed",
            str(self.seed),
            "--rate",
            str(self.rate_hz),
            "--telemetry-to",
            f"{telemetry_addr[0]}:{telemetry_addr[1]}",
            "--physics",
            self.physics,
        ]
        env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "disable"))
        # die_with_parent: the runner never outlives this session, however the session ends
        self._runner = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, text=True, env=env, preexec_fn=die_with_parent
        )
        assert self._runner.stdout is not None
        while True:
            line = self._runner.stdout.readline()
            if not line:
                code = self._runner.wait()
                raise PhysicsError(f"the physics runner exited with code {code} before ready")
            if line.startswith(READY_PREFIX):
                return ("127.0.0.1", int(line.split()[1]))

    def _stop_runner(self) -> None:
        r = self._runner
        if r is None:
            return
        if r.poll() is None:
            r.terminate()
            try:
                r.wait(timeout=10)
            except subprocess.TimeoutExpired:
                r.kill()
                r.wait()
        if r.stdout is not None:
            r.stdout.close()
        path = getattr(self, "_config_file", None)
        if path:
            Path(path).unlink(missing_ok=True)

    def _dis_bridge(self, kernel: Any) -> DisBridge | None:
        """The DIS bridge of this session (georeferenced on the kernel's map), or None."""
        if not self.dis_to and self.dis_listen is None:
            return None
        from mjtestbed.terrain.geo import georeference_for
        from mjtestbed.transport.dis import DisBridge, DisSettings

        geo = georeference_for(kernel.scenario.heightmap, self.config.terrain.geo)
        settings = self.dis_settings if self.dis_settings is not None else DisSettings()
        settings = settings.with_tankers(u.id for u in kernel.units if u.role == "tanker")
        return DisBridge(settings, geo, send_to=self.dis_to, listen=self.dis_listen)

    @staticmethod
    def _with_dis(dis: DisBridge | None, manifest: Any) -> Any:
        """Send our PDUs due for ``manifest``; the manifest with georeference and foreign ones."""
        if dis is None:
            return manifest
        dis.publish(manifest)
        return dis.augment(manifest)

    def run(self) -> SilStats:
        """Run the session; returns its statistics. Never leaves the runner behind."""
        from mjtestbed.kernel.kernel import EnvironmentLogicKernel
        from mjtestbed.transport.udp import (
            ManifestPublisher,
            SutCommandReceiver,
            TelemetryReceiver,
        )

        telemetry = TelemetryReceiver(self.host, self.telemetry_port)
        commands = SutCommandReceiver(self.host, self.command_port)
        publisher = ManifestPublisher(self.manifest_to, rate_hz=self.rate_hz)
        subscriber = None
        if self.events:
            from mjtestbed.transport.events import EventSubscriber

            subscriber = EventSubscriber(self.events)
        latest_cmd: dict[str, SutCommand] = {}
        backend = None
        kernel = None
        dis = None  # the DisBridge, once the kernel (and so the map) exists
        recorder = None  # the live rerun stream, with rerun_url
        collector = SlackCollector()
        t_start = time.monotonic()

        def should_stop() -> bool:
            # while waiting for the first packet: a signal, or the whole duration spent waiting
            return self._stop or (
                self.duration_s is not None and time.monotonic() - t_start >= self.duration_s
            )

        try:
            if self.physics == "external":
                target = self.runner_command_to
                cmd_target = None
                if target:
                    h, _, p = target.rpartition(":")
                    cmd_target = (h, int(p))
            else:
                cmd_target = self._start_runner(telemetry.address)
            n_phys = 1 + min(self.config.physical_followers, self.config.entities - 1)
            backend = RemoteBackend(
                telemetry,
                [f"vehicle-{i}" for i in range(n_phys)],
                1.0 / self.rate_hz,
                scenario_id=self.config.scenario_id,
                command_target=cmd_target,
                should_stop=should_stop,
            )

            def command_source(_tick: int) -> dict[str, SutCommand]:
                got = commands.poll()
                self.stats.external_commands += len(got)
                for c in got:
                    latest_cmd[c.entity_id] = c
                return latest_cmd

            def event_source(_tick: int):
                evs = subscriber.poll() if subscriber is not None else []
                if dis is not None:
                    evs.extend(dis.events(_tick, self.config.scenario_id, _tick / self.rate_hz))
                self.stats.events_received += len(evs)
                return evs

            # Without DIS (which edits each manifest), the kernel builds the fast-codec struct
            # and its validated wire bytes: the same message at a fraction of the cost.
            fast = not self.dis_to and self.dis_listen is None
            kernel = EnvironmentLogicKernel(
                self.config,
                self.seed,
                backend=backend,
                event_source=event_source,
                command_source=command_source,
                stop_at_outcome=False,
                fast_manifest=fast,
            )
            dis = self._dis_bridge(kernel)
            if self.physics == "external":
                # An external engine learns the spawn poses only from a manifest: publish tick 0
                # (the spawn state) at the session rate until its first telemetry arrives.
                spawn = kernel.spawn_manifest()

                def publish_spawn() -> None:
                    publisher.send(spawn)
                    self.stats.spawn_manifests += 1

                backend.while_waiting = publish_spawn
            # The wait for the first telemetry starts now that the kernel is built (building the
            # scenario takes seconds on a busy machine; a short --duration must not pass first).
            t_start = time.monotonic()
            try:
                manifest = kernel.reset()
            except FirstPacketCancelled as exc:
                log.warning("%s: no ticks were run", exc)
                return self.stats
            self.stats.entities = len(manifest.entities)
            if self.rerun_url is not None:
                from mjtestbed.kernel.record import manifest_json, open_recorder

                recorder = open_recorder(kernel, grpc_url=self.rerun_url)
            if fast:
                publisher.send_bytes(kernel.manifest_bytes, manifest)
            else:
                publisher.send(self._with_dis(dis, manifest))
            # What is alive now lives for the session: keep the collector from walking it on
            # every full collection (a 1000-entity tick would stall for milliseconds).
            gc.freeze()
            collector.start()  # a tick's young garbage is collected before its wait, not in it
            t_start = time.monotonic()
            n_ticks = None if self.duration_s is None else round(self.duration_s * self.rate_hz)
            while not self._stop and (n_ticks is None or kernel.tick < n_ticks):
                rec = kernel.step()
                self.stats.events_applied += sum(1 for e in rec.events if e.result == "APPLIED")
                collector.idle(publisher.next_deadline() - time.monotonic())
                if fast:
                    publisher.publish_bytes(kernel.manifest_bytes, rec.manifest)
                else:
                    publisher.publish(self._with_dis(dis, rec.manifest))
                if recorder is not None:
                    recorder.log_tick(rec, manifest_json(kernel, rec.manifest))
                if self._runner is not None and self._runner.poll() is not None:
                    log.warning("the physics runner exited (code %s)", self._runner.returncode)
                    break
        finally:
            collector.stop()
            gc.unfreeze()
            self.stats.wall_s = time.monotonic() - t_start
            if kernel is not None:
                self.stats.ticks = kernel.tick
                self.stats.outcome = kernel.outcome.value if kernel.outcome else None
                self.stats.threat_level = kernel.constraints.threat_level.value
            self.stats.late_ticks = publisher.stats.late_ticks
            self.stats.max_lateness_ms = publisher.stats.max_lateness_s * 1000.0
            self.stats.manifests_sent = publisher.stats.messages  # per target; parts not counted
            if backend is not None:
                self.stats.telemetry_packets = backend.stats.packets
                self.stats.stale_telemetry_ticks = backend.stats.stale_ticks
            self.stats.dropped = {
                "telemetry": dict(telemetry.stats.as_dict()["dropped"]),
                "commands": dict(commands.stats.as_dict()["dropped"]),
                "events": dict(subscriber.malformed) if subscriber is not None else {},
            }
            self._stop_runner()
            if recorder is not None:
                recorder.log_summary(self.stats.as_dict())
                recorder.close()
            if dis is not None:
                dis.close()  # tells the exercise our entities left
                self.stats.dis = dis.stats()
            for closable in (backend, telemetry, commands, publisher, subscriber):
                if closable is not None:
                    closable.close()
        return self.stats


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    sys.exit(_runner_main())
