"""Serve a Python SUT over the lockstep protocol: ``python -m mjtestbed.sut.serve NAME ENDPOINT``.

``NAME`` is a built-in SUT (``greedy``, ``risk_aware``, ``direct``) or a user class given as
``package.module:Class`` or ``path/to/file.py:Class`` (constructed without arguments; it must
implement the :class:`~mjtestbed.sut.protocol.Sut` protocol). The served SUT sees exactly what it
would see in the testbed's process, so its episodes give the same summaries byte for byte.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any

import zmq

from mjtestbed.errors import ConfigError
from mjtestbed.icd import SutCommand
from mjtestbed.sut.planners import SUTS, make_sut
from mjtestbed.sut.protocol import MissionContext, Sut
from mjtestbed.sut.wire import (
    PROTOCOL,
    CommandReply,
    EpisodeStart,
    Hello,
    Observation,
    Ready,
    encode,
    terrain_arrays,
)
from mjtestbed.terrain.heightmap import Heightmap

_SPEED_LIMIT = 30.0  # SutCommand bounds; the kernel clips to the platform's limits anyway
_YAW_LIMIT = 10.0


def load_sut(name: str) -> Sut:
    """A SUT instance from a built-in name, ``module:Class`` or ``file.py:Class``.

    Raises:
        ConfigError: the name does not resolve to a class with ``reset`` and ``observe``.
    """
    if name in SUTS:
        return make_sut(name)
    target, sep, attr = name.rpartition(":")
    if not sep or not target or not attr:
        raise ConfigError(
            f"sut={name!r} is neither a built-in ({', '.join(SUTS)}) nor module:Class"
        )
    try:
        if target.endswith(".py"):
            spec = importlib.util.spec_from_file_location(Path(target).stem, target)
            if spec is None or spec.loader is None:
                raise ImportError(f"cannot load {target}")
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        else:
            module = importlib.import_module(target)
        cls = getattr(module, attr)
    except (ImportError, AttributeError, OSError) as exc:
        raise ConfigError(f"sut={name!r} cannot be loaded: {exc}") from None
    sut = cls()
    if not (callable(getattr(sut, "reset", None)) and callable(getattr(sut, "observe", None))):
        raise ConfigError(f"sut={name!r} has no reset(context) and observe(manifest, telemetry)")
    return sut


def mission_context(start: EpisodeStart, frames: list[bytes]) -> MissionContext:
    """The :class:`MissionContext` of an ``episode_start`` and its terrain frames."""
    arrays = terrain_arrays(start.terrain, frames)
    hm = Heightmap(
        arrays["elevation_m"],
        arrays["dx_m"],
        start.terrain.dy_m,
        start.terrain.origin_m,
        arrays["nodata"].astype(bool),
    )
    return MissionContext(
        heightmap=hm,
        slope_deg=arrays["slope_deg"],
        classes=arrays["classes"],
        start_xy=start.start_xy,
        goal_xy=start.goal_xy,
        goal_radius_m=start.goal_radius_m,
        slope_max_deg=start.slope_max_deg,
        max_speed_mps=start.max_speed_mps,
        max_yaw_rate_rps=start.max_yaw_rate_rps,
        entity_id=start.entity_id,
        request_pct=start.request_pct,
        critical_fuel_pct=start.critical_fuel_pct,
        scenario_id=start.scenario_id,
        seed=start.seed,
        dt_s=1.0 / start.control_rate_hz,
        max_ticks=start.max_ticks,
    )


def serve(sut: Sut, endpoint: str, *, name: str | None = None) -> int:
    """Connect to a testbed at ``endpoint`` and serve ``sut`` until it says shutdown.

    Returns:
        The process exit code: 0 after ``shutdown``, 2 when the testbed rejected this SUT.
    """
    ctx = zmq.Context()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 1000)
    sock.connect(endpoint)
    sut_name = name or getattr(sut, "name", type(sut).__name__)
    sock.send(encode(Hello(protocol=PROTOCOL, sut_name=sut_name)))
    episode, scenario_id, entity_id = -1, "", ""
    try:
        while True:
            parts = sock.recv_multipart()
            head = parts[0]
            kind = _frame_type(head)
            if kind == "episode_start":
                start = EpisodeStart.model_validate_json(head)
                episode, scenario_id, entity_id = start.episode, start.scenario_id, start.entity_id
                sut.reset(mission_context(start, parts[1:]))
                sock.send(encode(Ready(episode=episode)))
            elif kind == "observation":
                obs = Observation.model_validate_json(head, context={"wire": True})
                cmd = sut.observe(obs.manifest, obs.telemetry)
                sock.send(encode(_reply(episode, obs, scenario_id, entity_id, cmd)))
            elif kind == "shutdown":
                return 0
            elif kind == "reject":
                sys.stderr.write(f"the testbed rejected this SUT: {head.decode()}\n")
                return 2
            # episode_end: nothing to answer
    finally:
        sock.close()
        ctx.term()


def _frame_type(head: bytes) -> str:
    # The type sits first in every testbed frame: read it without parsing the whole frame.
    marker = b'"type":"'
    i = head.find(marker)
    return head[i + len(marker) : head.find(b'"', i + len(marker))].decode() if i >= 0 else ""


def _reply(episode: int, obs: Observation, scenario_id: str, entity_id: str, cmd: Any) -> Any:
    base = {
        "scenario_id": scenario_id,
        "tick": obs.tick,
        "sim_time_s": obs.sim_time_s,
        "entity_id": entity_id,
        "request_resupply": bool(cmd.request_resupply),
    }
    if cmd.waypoint_xy is not None:
        x, y = cmd.waypoint_xy
        command = SutCommand(**base, waypoint_m=(float(x), float(y)))
    else:
        command = SutCommand(
            **base,
            speed_mps=max(-_SPEED_LIMIT, min(_SPEED_LIMIT, float(cmd.forward_mps))),
            yaw_rate_rps=max(-_YAW_LIMIT, min(_YAW_LIMIT, float(cmd.yaw_rate_rps))),
        )
    return CommandReply(episode=episode, command=command)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(
        prog="python -m mjtestbed.sut.serve",
        description="Serve a Python SUT to an mjtestbed run over the lockstep protocol.",
    )
    parser.add_argument(
        "sut", help="greedy, replanning, risk_aware, direct, module:Class or file.py:Class"
    )
    parser.add_argument("endpoint", help="the testbed's endpoint, e.g. tcp://127.0.0.1:5600")
    parser.add_argument("--name", help="the name the SUT announces (default: its own)")
    args = parser.parse_args(argv)
    try:
        sut = load_sut(args.sut)
    except ConfigError as exc:
        parser.exit(2, f"error: {exc}\n")
    return serve(sut, args.endpoint, name=args.name)


if __name__ == "__main__":
    sys.exit(main())
