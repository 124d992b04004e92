"""A SUT in another process, driven in lockstep over ZeroMQ (the testbed binds, the SUT connects).

:class:`RemoteSut` is one more implementation of the :class:`~mjtestbed.sut.protocol.Sut`
protocol, so every caller of the kernel gets external SUTs: each ``observe`` sends the tick's
observation and waits for the SUT's command. The testbed's socket is a ROUTER and the SUT's a
DEALER: unlike REQ/REP, neither side has a send/receive state machine that a lost or late reply
can wedge, a late reply is simply read and dropped by its episode and tick, and the ROUTER
learns the SUT's identity from its ``hello`` (so a second SUT on the same link is refused).

Whatever the SUT does wrong ends the episode with a :class:`~mjtestbed.sut.protocol.SutFault`,
never a crash: it misses the per-tick deadline, never connects, disconnects or exits, answers
for the wrong tick, or sends something malformed. Every frame it sends is counted in
:attr:`RemoteSut.stats`.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import logging
import multiprocessing.util
import shlex
import subprocess
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import zmq
from zmq.utils.monitor import recv_monitor_message

from mjtestbed.errors import ConfigError, ResourceError
from mjtestbed.runtime.procs import die_with_parent
from mjtestbed.runtime.resources import EXIT_PORT_IN_USE
from mjtestbed.sut.logistics_protocol import LogisticsStart, LogisticsView
from mjtestbed.sut.protocol import (
    STOP,
    Command,
    MissionContext,
    Reclassification,
    SutFault,
    command_from_wire,
)
from mjtestbed.sut.spin import AdaptiveSpin
from mjtestbed.sut.wire import (
    PROTOCOL,
    PROTOCOL_FLEET,
    PROTOCOLS,
    TERRAIN_FRAMES,
    EpisodeEnd,
    EpisodeStart,
    FleetEpisodeStart,
    Hello,
    LockstepError,
    Ready,
    Reclassified,
    Reject,
    Shutdown,
    TerrainHeader,
    UnitStart,
    encode,
    encode_fleet_observation,
    encode_observation,
    parse_sut_frame,
    terrain_frames,
)

log = logging.getLogger(__name__)

ENDPOINT_PLACEHOLDER = "{endpoint}"
_GONE = frozenset({"disconnected", "exited", "protocol"})
_WEDGED = frozenset({"deadline", "start_timeout", "connect_timeout"})
_POLL_CAP_S = 0.05  # how often a wait also checks that a launched SUT process is still alive
_KILL_GRACE_S = 2.0
SIM_TIME_TOLERANCE_S = 1e-6
"""A command's ``sim_time_s`` must be its observation's within this, s (it echoes the value)."""
_EXIT_GRACE_S = 0.5


@dataclass(frozen=True)
class SutLink:
    """How to reach an external SUT (picklable and JSON-ready, so it travels in task params).

    Attributes:
        cmd: launch the SUT with this command line; ``{endpoint}`` is replaced by the endpoint
            the testbed bound (run without a shell; one process per worker).
        endpoint: bind here and wait for an already-running SUT to connect (e.g.
            ``tcp://127.0.0.1:5600``); with ``cmd``, the endpoint to bind (default: an
            ephemeral loopback TCP port).
        deadline_s: wall-clock time a SUT may take to answer one observation, s.
        connect_timeout_s: time to wait for the SUT's ``hello``, s.
        start_timeout_s: time a SUT may take to plan after an ``episode_start``, s.
        spin_s: how long each wait for a command may first poll the socket without sleeping,
            s (0: sleep at once). A process that sleeps is woken late and runs its next steps on
            cold caches, which costs a fast SUT more than its own answer; the spin is bounded,
            so a slow SUT loses at most this much CPU per tick to the testbed, and it adapts
            (:mod:`mjtestbed.sut.spin`): off while the load average is at or above the cores,
            and after a run of spins that rarely caught the reply.
    """

    cmd: str | None = None
    endpoint: str | None = None
    deadline_s: float = 1.0
    connect_timeout_s: float = 10.0
    start_timeout_s: float = 30.0
    spin_s: float = 0.0005

    def __post_init__(self) -> None:
        if self.cmd is None and self.endpoint is None:
            raise ConfigError("an external SUT needs --sut-cmd or --sut-endpoint")
        if self.cmd is not None:
            if ENDPOINT_PLACEHOLDER not in self.cmd:
                raise ConfigError(
                    f"--sut-cmd {self.cmd!r} must contain {ENDPOINT_PLACEHOLDER}, where the "
                    "testbed puts the endpoint the SUT connects to"
                )
            try:
                argv = shlex.split(self.cmd)
            except ValueError as exc:
                raise ConfigError(f"--sut-cmd {self.cmd!r} does not parse: {exc}") from None
            if not argv or argv[0] == ENDPOINT_PLACEHOLDER:
                raise ConfigError(f"--sut-cmd {self.cmd!r} names no program")
        if self.endpoint is not None and "://" not in self.endpoint:
            raise ConfigError(
                f"--sut-endpoint {self.endpoint!r} must be a ZeroMQ endpoint such as "
                "tcp://127.0.0.1:5600 or ipc:///tmp/sut.sock"
            )
        for name in ("deadline_s", "connect_timeout_s", "start_timeout_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0 < value < float("inf")):
                raise ConfigError(f"{name}={value!r} must be a finite number > 0 s")
        if not (isinstance(self.spin_s, int | float) and 0 <= self.spin_s < 1):
            raise ConfigError(f"spin_s={self.spin_s!r} must be a number of s in [0, 1)")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``SutLink(**d)`` rebuilds it)."""
        return asdict(self)


class RemoteSut:
    """The SUT protocol served by an external process over the lockstep wire.

    Args:
        link: how to reach the SUT.
        adaptive_spin: False spins ``link.spin_s`` on every wait, whatever it costs (for
            benchmarks that compare it with the adaptive spin).

    Attributes:
        name: the SUT's name from its ``hello`` (``"remote"`` until it connects).
        endpoint: the endpoint the testbed bound (give it to the SUT).
        stats: counts of frames received (``received``, ``malformed``, ``invalid``, ``stale``,
            ``foreign``) and of faults by kind (``fault:<kind>``).
        spin: the spin policy of the waits for a command (its ``stats`` count the spins).
    """

    def __init__(self, link: SutLink, *, adaptive_spin: bool = True) -> None:
        self.link = link
        self.name = "remote"
        self.spin = AdaptiveSpin(link.spin_s, adaptive=adaptive_spin)
        self.stats: Counter[str] = Counter()
        self._peer: bytes | None = None
        self._peer_fd: int | None = None  # the connection the SUT's hello came on
        self._live_fds: set[int] = set()  # connections the monitor saw accepted and not closed
        self._proc: subprocess.Popen | None = None
        self._episode = -1
        self._in_episode = False
        self._awaiting_command = False
        self._dropped_detail = ""
        self._context: MissionContext | None = None
        self._contexts: dict[str, MissionContext] = {}
        self._reclassified: tuple[Reclassification, np.ndarray] | None = None  # not yet sent
        self.protocol = PROTOCOL
        self._closed = False
        self._last_fd: int | None = None
        self._greeting = False  # waiting for a hello in prepare()
        self._former_peers: set[bytes] = set()  # their late frames are stale, never a bad hello
        # Every attribute is set before the bind, so close() works on a link that failed to bind.
        self._ctx = zmq.Context()
        self._sock = self._ctx.socket(zmq.ROUTER)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.ROUTER_MANDATORY, 1)
        self._monitor = self._sock.get_monitor_socket(zmq.EVENT_ACCEPTED | zmq.EVENT_DISCONNECTED)
        try:
            self._sock.bind(link.endpoint if link.endpoint is not None else "tcp://127.0.0.1:*")
        except zmq.ZMQError as exc:
            self.close()
            where = f"the SUT endpoint {link.endpoint!r}"
            if exc.errno == errno.EADDRINUSE:
                raise ResourceError(
                    f"port already in use: cannot bind {where}; stop the program holding it or "
                    "choose another port (tcp://127.0.0.1:* picks a free one)",
                    EXIT_PORT_IN_USE,
                ) from None
            raise ConfigError(f"cannot bind {where}: {exc}") from None
        self.endpoint: str = self._sock.getsockopt_string(zmq.LAST_ENDPOINT)

    # ------------------------------------------------------------------ connection
    @property
    def pid(self) -> int | None:
        """Process id of the launched SUT (None when it was not launched or has exited)."""
        return self._proc.pid if self._proc is not None and self._proc.poll() is None else None

    def prepare(self) -> None:
        """Make sure a SUT is connected (launch it with ``cmd``); called before each episode.

        Raises:
            SutFault: ``connect_timeout`` (no ``hello`` in time), ``exited`` (the launched SUT
                died before it said hello), ``protocol`` (a wrong protocol version), or
                ``malformed``/``invalid`` (its first frame is not a valid ``hello``); a SUT
                refused for a bad greeting is sent ``reject`` first.
        """
        if self._peer is not None:
            return
        if self.link.cmd is not None and (self._proc is None or self._proc.poll() is not None):
            self._launch()
        deadline = time.monotonic() + self.link.connect_timeout_s
        what = f"no SUT said hello on {self.endpoint} within {self.link.connect_timeout_s:g} s"
        self._greeting = True
        try:
            while self._peer is None:
                frame = self._receive(deadline, "connect_timeout", what)
                if frame is None:
                    continue
                ident, msg = frame
                if isinstance(msg, Hello):
                    self._accept(ident, msg, self._last_fd)
                else:
                    self.stats["stale"] += 1  # a frame of an earlier connection
        finally:
            self._greeting = False

    def _launch(self) -> None:
        argv = [a.replace(ENDPOINT_PLACEHOLDER, self.endpoint) for a in shlex.split(self.link.cmd)]
        try:
            self._proc = subprocess.Popen(
                argv,
                stdin=subprocess.DEVNULL,
                stdout=sys.stderr.fileno(),  # keep the testbed's stdout (--json) clean
                preexec_fn=die_with_parent,  # SIGKILL when this worker dies; own group
            )
        except OSError as exc:
            raise ConfigError(f"--sut-cmd could not start {argv[0]!r}: {exc}") from None
        self.stats["launches"] += 1
        log.info("launched SUT pid %d: %s", self._proc.pid, " ".join(argv))

    def _accept(self, ident: bytes, hello: Hello, fd: int | None) -> None:
        if hello.protocol not in PROTOCOLS:
            raise self._refuse(
                ident,
                "protocol",
                f"protocol {hello.protocol!r} is not {PROTOCOL!r} or {PROTOCOL_FLEET!r}",
                f"the SUT speaks {hello.protocol!r}, not {PROTOCOL!r} or {PROTOCOL_FLEET!r}",
            )
        self.protocol = hello.protocol
        self._peer = ident
        self._peer_fd = fd if fd is not None and fd >= 0 else None
        self.name = hello.sut_name

    def _refuse(self, ident: bytes, kind: str, reason: str, detail: str) -> SutFault:
        """Send a SUT that failed its greeting its ``reject``, then the fault of the episode.

        A launched SUT is given the grace to read the reject and exit before it is stopped (so
        its author sees why), and the next episode launches it afresh.
        """
        self._send(ident, Reject(reason=reason))
        if self._proc is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(_KILL_GRACE_S)
            self._stop_process()
        return self._fault(kind, detail)

    def _drop_peer(self) -> None:
        if self._peer is not None:
            self._former_peers.add(self._peer)
        self._peer = None
        if self._proc is not None and self._proc.poll() is None:
            self._stop_process()

    # ------------------------------------------------------------------ Sut protocol
    def reset(self, context: MissionContext) -> None:
        """Send the ``episode_start`` (with the terrain) and wait for ``ready``.

        Raises:
            SutFault: the SUT did not answer in ``start_timeout_s``, or answered wrongly.
        """
        self.reset_fleet([context])

    def reset_fleet(
        self, contexts: list[MissionContext], logistics: LogisticsStart | None = None
    ) -> None:
        """Send the ``episode_start`` of the units this SUT commands (a ``fleet_episode_start``
        under protocol 2; protocol 1 commands one unit) and wait for ``ready``. With
        ``logistics``, the SUT is also the episode's logistics planner (protocol 2 only).

        Raises:
            SutFault: a protocol-1 SUT given several units or the logistics (``protocol``), or
                the SUT did not answer in ``start_timeout_s``, or answered wrongly.
        """
        self.prepare()
        fleet = self.protocol == PROTOCOL_FLEET
        if not fleet and (len(contexts) != 1 or logistics is not None):
            what = (
                f"{len(contexts)} units to command"
                if len(contexts) != 1
                else "the logistics to plan (resupply.planner = 'external')"
            )
            raise self._fault(
                "protocol",
                f"this episode gives the SUT {what}; {PROTOCOL!r} commands one unit: say "
                f"{PROTOCOL_FLEET!r} in the hello",
            )
        self._episode += 1
        context = contexts[0]
        self._context = context
        self._contexts = {c.entity_id: c for c in contexts}
        self._reclassified = None
        hm = context.heightmap
        fields = dict(
            episode=self._episode,
            scenario_id=context.scenario_id,
            seed=context.seed,
            entity_id=context.entity_id,
            start_xy=tuple(float(v) for v in context.start_xy),
            goal_xy=tuple(float(v) for v in context.goal_xy),
            goal_radius_m=float(context.goal_radius_m),
            slope_max_deg=float(context.slope_max_deg),
            request_pct=float(context.request_pct),
            critical_fuel_pct=float(context.critical_fuel_pct),
            max_speed_mps=float(context.max_speed_mps),
            max_yaw_rate_rps=float(context.max_yaw_rate_rps),
            control_rate_hz=float(1.0 / context.dt_s),
            max_ticks=int(context.max_ticks),
            deadline_s=float(self.link.deadline_s),
            terrain=TerrainHeader(
                rows=hm.shape[0],
                cols=hm.shape[1],
                cell_size_m=tuple(float(v) for v in hm.cell_size_m),
                dy_m=float(hm.dy_m),
                origin_m=tuple(float(v) for v in hm.origin_m),
                frames=TERRAIN_FRAMES,
            ),
        )
        if fleet:
            units = tuple(
                UnitStart(
                    entity_id=c.entity_id,
                    role="manoeuvre",
                    platform=c.platform,
                    start_xy=tuple(float(v) for v in c.start_xy),
                    goal_xy=tuple(float(v) for v in c.goal_xy),
                    request_pct=float(c.request_pct),
                )
                for c in contexts
            )
            start: EpisodeStart = FleetEpisodeStart(**fields, units=units, logistics=logistics)
        else:
            start = EpisodeStart(**fields)
        frames = [encode(start), *terrain_frames(hm, context.slope_deg, context.classes)]
        self.drain()  # what an earlier episode left queued is not this episode's answer
        self._in_episode = True
        self._dropped_detail = ""
        self._send_parts(frames)
        reply = self._await(
            self.link.start_timeout_s,
            "start_timeout",
            f"no ready for episode {self._episode} within {self.link.start_timeout_s:g} s",
        )
        if not isinstance(reply, Ready) or reply.episode != self._episode:
            raise self._fault("protocol", f"expected ready for episode {self._episode}, got "
                              f"{type(reply).__name__}")  # fmt: skip

    def reclassify(self, event: Reclassification) -> None:
        """Weather changed the classes: the next observation carries the changed cells (those
        of every event since the last observation) in its ``reclassified`` field."""
        cells = event.changed
        if self._reclassified is not None:
            cells = np.union1d(self._reclassified[1], cells)
        self._reclassified = (event, cells)

    def _take_reclassified(self) -> Reclassified | None:
        if self._reclassified is None:
            return None
        event, cells = self._reclassified
        self._reclassified = None
        return Reclassified(
            revision=event.revision,
            tick=event.tick,
            no_go_fraction=float(event.no_go_fraction),
            cells=tuple(cells.tolist()),
            classes=tuple(event.classes.ravel()[cells].tolist()),
        )

    def observe(self, manifest: Any, telemetry: Any) -> Command:
        """Send the observation of the next tick and return the SUT's command for it.

        Raises:
            SutFault: ``deadline``, ``disconnected``, ``exited``, ``wrong_tick``, ``malformed``,
                ``invalid`` or ``protocol``.
        """
        ctx = self._context
        if ctx is None:
            return STOP
        if self.protocol == PROTOCOL_FLEET:
            return self.observe_fleet(manifest, {ctx.entity_id: telemetry})[ctx.entity_id]
        tick = int(manifest.tick) + 1
        frame = encode_observation(
            self._episode, tick, tick * ctx.dt_s, manifest, telemetry, self._take_reclassified()
        )
        # a CommandReply (or its fast-path FastCommandReply)
        cmd = self._ask(frame, tick, "command").command
        if cmd.entity_id != ctx.entity_id:
            raise self._fault(
                "invalid", f"the command is for entity {cmd.entity_id!r}, not {ctx.entity_id!r}"
            )
        return self._checked(cmd, tick, ctx)

    def observe_fleet(self, manifest: Any, telemetry: dict[str, Any]) -> dict[str, Command]:
        """Protocol 2: one ``fleet_observation`` of every unit in ``telemetry`` (entity id to
        state) and the SUT's ``fleet_command`` for them, one command per unit.

        Raises:
            SutFault: as :meth:`observe`, and ``invalid`` when the reply does not command each
                unit exactly once.
        """
        return self.observe_logistics(manifest, telemetry, None)[0]

    def observe_logistics(
        self, manifest: Any, telemetry: dict[str, Any], view: LogisticsView | None
    ) -> tuple[dict[str, Command], list[Any]]:
        """:meth:`observe_fleet` with the logistics planner's ``view`` in the observation;
        the commands and the orders of the reply (JSON objects, checked when carried out).

        Raises:
            SutFault: as :meth:`observe_fleet`.
        """
        ctx = self._context
        if ctx is None:
            return {eid: STOP for eid in telemetry}, []
        if self.protocol != PROTOCOL_FLEET:
            (eid, st), *rest = telemetry.items()
            if rest:
                raise self._fault("protocol", f"{PROTOCOL!r} commands one unit")
            return {eid: self.observe(manifest, st)}, []
        tick = int(manifest.tick) + 1
        frame = encode_fleet_observation(
            self._episode, tick, tick * ctx.dt_s, manifest, telemetry, view,
            self._take_reclassified(),
        )  # fmt: skip
        reply = self._ask(frame, tick, "fleet_command")
        got = [c.entity_id for c in reply.commands]
        if sorted(got) != sorted(telemetry) or len(set(got)) != len(got):
            raise self._fault(
                "invalid",
                f"the fleet_command commands {got}; it must command each of {list(telemetry)} once",
            )
        commands = {
            c.entity_id: self._checked(c, tick, self._contexts[c.entity_id]) for c in reply.commands
        }
        return commands, list(reply.orders)

    def _ask(self, frame: bytes, tick: int, answer: str) -> Any:
        """Send one observation frame and wait out the deadline for its ``answer`` frame.

        Raises:
            SutFault: ``deadline`` and the wait's other faults, or ``protocol`` for a frame of
                another type.
        """
        self._send_parts([frame])
        self._awaiting_command = True
        try:
            reply = self._await(
                self.link.deadline_s,
                "deadline",
                f"no {answer} for tick {tick} within {self.link.deadline_s:g} s",
                self.spin.budget(),
            )
        finally:
            self._awaiting_command = False
        if reply.type != answer:
            raise self._fault("protocol", f"expected a {answer} for tick {tick}, got "
                              f"{type(reply).__name__}")  # fmt: skip
        return reply

    def _checked(self, cmd: Any, tick: int, ctx: MissionContext) -> Command:
        """The command of one unit, once its tick, scenario and time echo the observation's."""
        if cmd.tick != tick:
            raise self._fault("wrong_tick", f"the command is for tick {cmd.tick}, not {tick}")
        if cmd.scenario_id != ctx.scenario_id:
            raise self._fault(
                "invalid",
                f"the command is for scenario {cmd.scenario_id!r}, not {ctx.scenario_id!r}",
            )
        if abs(cmd.sim_time_s - tick * ctx.dt_s) > SIM_TIME_TOLERANCE_S:
            raise self._fault(
                "invalid",
                f"the command's sim_time_s={cmd.sim_time_s!r} is not the observation's "
                f"{tick * ctx.dt_s!r}",
            )
        return command_from_wire(cmd)

    def finish(self, summary: dict[str, Any]) -> None:
        """Tell the SUT the episode is over (``episode_end`` with the summary)."""
        if self._in_episode and self._peer is not None:
            self._send(self._peer, EpisodeEnd(episode=self._episode, summary=summary))
        self._in_episode = False
        self._context = None

    # ------------------------------------------------------------------ frames
    def _fault(self, kind: str, detail: str) -> SutFault:
        self.stats[f"fault:{kind}"] += 1
        if self._dropped_detail:
            detail = f"{detail} (dropped meanwhile: {self._dropped_detail})"
        if kind in _GONE or (kind in _WEDGED and self.link.cmd is not None):
            # A vanished SUT is forgotten; a launched one that hangs restarts for the next episode.
            self._in_episode = False
            self._drop_peer()
        return SutFault(kind, detail)

    def _send(self, ident: bytes, frame: Any) -> None:
        with contextlib.suppress(zmq.ZMQError):
            self._sock.send_multipart([ident, encode(frame)])

    def _send_parts(self, parts: list[bytes]) -> None:
        if self._peer is None:
            raise self._fault("disconnected", "the SUT is not connected")
        try:
            self._sock.send_multipart([self._peer, *parts], copy=len(parts) == 1)
        except zmq.ZMQError as exc:  # EHOSTUNREACH: the peer's connection is gone
            raise self._fault("disconnected", f"cannot reach the SUT ({exc})") from None

    def _await(self, timeout_s: float, kind: str, what: str, spin_s: float = 0.0) -> Any:
        """The next frame of the current peer for the current episode (drops the rest).

        The wait first polls without sleeping for up to ``spin_s``, once.
        """
        now = time.monotonic()
        deadline, spin_until = now + timeout_s, now + min(spin_s, timeout_s)
        while True:
            frame = self._receive(deadline, kind, what, spin_until)
            if frame is None:
                continue
            ident, msg = frame
            if ident != self._peer:
                self.stats["foreign"] += 1
                if isinstance(msg, Hello):
                    self._send(ident, Reject(reason="this testbed link already has a SUT"))
                continue
            if isinstance(msg, Hello):
                raise self._fault("protocol", "the SUT said hello again in mid-episode")
            if msg.episode != self._episode:
                self.stats["stale"] += 1  # a late answer to an episode that already ended
                continue
            return msg

    def _receive(
        self, deadline: float, kind: str, what: str, spin_until: float = 0.0
    ) -> tuple[bytes, Any] | None:
        """One parsed frame, or None after a poll slice with nothing to read.

        Until ``spin_until`` (``time.monotonic``, as ``deadline``) it polls without sleeping.

        Raises:
            SutFault: the deadline passed (``kind``), the SUT disconnected or its process
                exited, or a frame from the current peer is malformed.
        """
        try:  # the common case: the answer is already here (no poll, one call)
            parts = self._sock.recv_multipart(zmq.NOBLOCK, copy=False)
        except zmq.Again:
            parts = None
            if spin_until > time.monotonic():
                parts = self._spin(spin_until)
                self.spin.record(parts is not None)
        if parts is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise self._fault(kind, what)
            # Wait on the socket alone; the connection events are read when a slice ends empty.
            if not self._sock.poll(1000.0 * min(left, _POLL_CAP_S)):
                self._check_alive()
                return None
            parts = self._sock.recv_multipart(copy=False)
        self.stats["received"] += 1
        ident = parts[0].bytes
        self._last_fd = parts[-1].get(zmq.SRCFD)
        if len(parts) != 2:
            return self._reject_frame(ident, "malformed", f"{len(parts) - 1} frames, expected 1")
        try:
            return ident, parse_sut_frame(parts[1].bytes)
        except LockstepError as exc:
            return self._reject_frame(ident, exc.kind, str(exc))

    def _spin(self, until: float) -> list[zmq.Frame] | None:
        """Poll for a frame without sleeping until ``until`` (``time.monotonic``)."""
        sock = self._sock
        while time.monotonic() < until:
            try:
                return sock.recv_multipart(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                pass
        return None

    def _check_alive(self) -> None:
        """After an empty wait: fault if the SUT's connection closed or its process exited.

        Only called once every frame it sent before it went away has been read.
        """
        gone = self._peer_gone()
        if gone and self._proc is not None:
            # A launched SUT that hung up is usually exiting: say so, with its exit code.
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(_EXIT_GRACE_S)
        if self._proc is not None and self._proc.poll() is not None:
            raise self._fault("exited", f"the SUT process exited with code {self._proc.returncode}")
        if gone:
            raise self._fault("disconnected", "the SUT closed its connection")

    def _read_monitor(self) -> None:
        """Apply the socket's connection events, in order, to the set of live connections."""
        while self._monitor.poll(0):
            event = recv_monitor_message(self._monitor)
            if event["event"] == zmq.EVENT_ACCEPTED:
                self._live_fds.add(int(event["value"]))
            else:
                self._live_fds.discard(int(event["value"]))

    def _peer_gone(self) -> bool:
        self._read_monitor()
        return (
            self._peer is not None
            and self._peer_fd is not None
            and self._peer_fd not in self._live_fds
        )

    def _reject_frame(self, ident: bytes, kind: str, detail: str) -> None:
        self.stats[kind] += 1
        if ident == self._peer and self._awaiting_command:
            raise self._fault(kind, f"{kind} frame: {detail}")
        if self._greeting and ident not in self._former_peers:
            # A new connection's first frame must be a hello: say so now, not at the timeout.
            why = f"the first frame must be a hello; got a {kind} frame: {detail}"
            raise self._refuse(ident, kind, why, why)
        # Outside a command wait a bad frame cannot be told from the tail of an earlier burst:
        # count it, drop it, and name it if the wait then times out.
        self._dropped_detail = f"{self.stats[kind]} {kind} frame(s), last: {detail}"
        return None

    # ------------------------------------------------------------------ lifetime
    def _stop_process(self) -> None:
        proc = self._proc
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(_KILL_GRACE_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self._proc = None

    def drain(self) -> None:
        """Read and count the frames already waiting (for exact counts at the end of a run).

        A ``hello`` from another SUT is answered with ``reject``; anything else is dropped.
        """
        while self._sock.poll(0):
            parts = self._sock.recv_multipart()
            self.stats["received"] += 1
            if len(parts) != 2:
                self.stats["malformed"] += 1
                continue
            try:
                msg = parse_sut_frame(parts[1])
            except LockstepError as exc:
                self.stats[exc.kind] += 1
                continue
            if parts[0] != self._peer:
                self.stats["foreign"] += 1
                if isinstance(msg, Hello):
                    self._send(parts[0], Reject(reason="this testbed link already has a SUT"))
            else:
                self.stats["stale"] += 1

    def close(self) -> None:
        """Send ``shutdown``, stop a launched SUT (SIGTERM, then SIGKILL) and free the sockets."""
        if self._closed:
            return
        self._closed = True
        self.drain()
        if self._peer is not None:
            self._send(self._peer, Shutdown(reason="the run is over"))
        if self._proc is not None and self._proc.poll() is None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(_KILL_GRACE_S)  # a well-behaved SUT exits on shutdown
        self._stop_process()
        with contextlib.suppress(zmq.ZMQError):
            self._sock.disable_monitor()
        self._monitor.close(0)
        self._sock.close(0)
        self._ctx.term()

    def __enter__(self) -> RemoteSut:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------- one SUT per worker

_WORKER_SUTS: dict[SutLink, RemoteSut] = {}


def worker_sut(link: SutLink) -> RemoteSut:
    """This process's :class:`RemoteSut` for ``link``, created (and its SUT launched) once.

    A sweep's tasks call this in every worker (process pool or Ray), so each worker keeps one
    SUT process for all its episodes; :func:`close_worker_suts` (run at process exit) ends them.
    """
    sut = _WORKER_SUTS.get(link)
    if sut is None:
        sut = _WORKER_SUTS[link] = RemoteSut(link)
    return sut


def close_worker_suts() -> None:
    """Close every :func:`worker_sut` of this process (idempotent)."""
    while _WORKER_SUTS:
        _, sut = _WORKER_SUTS.popitem()
        try:
            sut.close()
        except Exception:
            log.exception("closing the SUT link failed")


atexit.register(close_worker_suts)
# Pool workers leave through multiprocessing's exit path, which skips atexit but runs these.
multiprocessing.util.Finalize(None, close_worker_suts, exitpriority=0)
