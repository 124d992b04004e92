"""The lockstep SUT protocol: pydantic models of its messages and their frame encoding.

An external SUT process connects a ZeroMQ DEALER to the testbed's ROUTER and drives the episodes
the testbed runs, one tick at a time (``bridge/README.md``, "Lockstep SUT protocol"). Every
frame is one UTF-8 JSON object with a ``type``; the episode start carries the terrain as raw
little-endian binary frames after its JSON header.

SUT → testbed: ``hello``, ``ready``, ``command``. Testbed → SUT: ``episode_start``,
``observation``, ``episode_end``, ``shutdown``, ``reject``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import msgspec
import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    TypeAdapter,
    ValidationError,
)

from mjtestbed.icd import IcdParseError, ScenarioManifest, SutCommand, format_validation_error
from mjtestbed.icd import fast as icd_fast
from mjtestbed.sut.logistics_protocol import LogisticsOrder, LogisticsStart, LogisticsView

PROTOCOL = "mjtestbed-lockstep/1"
PROTOCOL_FLEET = "mjtestbed-lockstep/2"
"""The fleet version: one observation holds every unit the SUT commands, one reply commands
them all (``fleet_episode_start``, ``fleet_observation``, ``fleet_command``). Version 1 is
unchanged and stays served: a SUT says in its ``hello`` which it speaks."""
PROTOCOLS = (PROTOCOL, PROTOCOL_FLEET)
"""Protocol name and major version; a SUT's ``hello`` must name exactly this."""

TERRAIN_FRAMES: tuple[tuple[str, str], ...] = (
    ("elevation_m", "<f4"),
    ("slope_deg", "<f4"),
    ("classes", "|u1"),
    ("nodata", "|u1"),
    ("dx_m", "<f8"),
)
"""The binary frames after the ``episode_start`` header, in order, with their numpy dtypes.

The first four are ``(rows, cols)`` row-major, row 0 at the north edge; ``dx_m`` is ``(rows,)``
(one east-west spacing per row: constant on projected grids, ``Δλ·R·cos φ`` on geographic ones).
"""

_CONFIG = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

Vec2 = tuple[StrictFloat, StrictFloat]
Vec3 = tuple[StrictFloat, StrictFloat, StrictFloat]


class _Frame(BaseModel):
    model_config = _CONFIG


class LockstepError(ValueError):
    """A lockstep frame breaks the protocol (``kind`` names the rule, for fault counts)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


# --------------------------------------------------------------------------- SUT -> testbed


class Hello(_Frame):
    """First frame of a SUT after it connects: who it is and which protocol it speaks."""

    type: Literal["hello"] = "hello"
    protocol: StrictStr = Field(
        description=f"Protocol name and version: {PROTOCOL!r}, or {PROTOCOL_FLEET!r} to "
        "command several units."
    )
    sut_name: Annotated[StrictStr, Field(min_length=1, max_length=64, pattern=r"^[!-~]+$")] = Field(
        description="SUT name as it appears in episode summaries (printable ASCII)."
    )


class Ready(_Frame):
    """The SUT has read an ``episode_start`` and planned: the first observation may follow."""

    type: Literal["ready"] = "ready"
    episode: StrictInt = Field(ge=0, description="The episode number of the episode_start.")


class CommandReply(_Frame):
    """The SUT's answer to one observation: the ICD ``SutCommand`` for that tick."""

    type: Literal["command"] = "command"
    episode: StrictInt = Field(ge=0, description="Episode number of the observation answered.")
    command: SutCommand = Field(
        description="The command; its tick must equal the observation's tick."
    )


class FleetCommandReply(_Frame):
    """Protocol 2: the SUT's answer to a ``fleet_observation``, one command per unit."""

    type: Literal["fleet_command"] = "fleet_command"
    episode: StrictInt = Field(ge=0, description="Episode number of the observation answered.")
    commands: tuple[SutCommand, ...] = Field(
        description="One SutCommand per unit of the observation (any order; each names its "
        "entity_id and echoes tick, scenario_id and sim_time_s)."
    )
    orders: tuple[dict[str, Any], ...] = Field(
        (),
        description="The logistics planner's orders (resupply.planner = external): each one "
        "LockstepLogisticsOrder; one that breaks a rule is refused (in the next "
        "observation's logistics.refusals), not a fault.",
    )


SutFrame = Annotated[Hello | Ready | CommandReply | FleetCommandReply, Field(discriminator="type")]
_SUT_FRAME = TypeAdapter(SutFrame)


# --------------------------------------------------------------------------- testbed -> SUT


class TerrainHeader(_Frame):
    """Geometry of the binary terrain frames that follow an ``episode_start``."""

    rows: StrictInt = Field(ge=2, description="Grid rows (north to south).")
    cols: StrictInt = Field(ge=2, description="Grid columns (west to east).")
    cell_size_m: Vec2 = Field(description="(mean dx, dy) post spacing, m.")
    dy_m: StrictFloat = Field(gt=0, description="North-south post spacing, m.")
    origin_m: Vec2 = Field(description="World (x, y) of the south-west post, m (ENU).")
    frames: tuple[tuple[StrictStr, StrictStr], ...] = Field(
        description="(name, numpy dtype) of each binary frame, in order."
    )


class EpisodeStart(_Frame):
    """Everything a planner needs before tick 1 (the terrain follows as binary frames)."""

    type: Literal["episode_start"] = "episode_start"
    episode: StrictInt = Field(ge=0, description="Episode number on this connection (0, 1, ...).")
    scenario_id: StrictStr = Field(description="Scenario id (echoed in every SutCommand).")
    seed: StrictInt = Field(ge=0, description="Episode seed.")
    entity_id: StrictStr = Field(description="Manifest id of the SUT's vehicle.")
    start_xy: Vec2 = Field(description="Start (x, y), m (ENU).")
    goal_xy: Vec2 = Field(description="Goal (x, y), m (ENU).")
    goal_radius_m: StrictFloat = Field(gt=0, description="Arrival radius, m.")
    slope_max_deg: StrictFloat = Field(description="θ_max: cells steeper than this are NO_GO, °.")
    request_pct: StrictFloat = Field(description="Fuel below which to ask for resupply, %.")
    critical_fuel_pct: StrictFloat = Field(description="Fuel below which status is CRITICAL, %.")
    max_speed_mps: StrictFloat = Field(gt=0, description="Platform top speed, m/s.")
    max_yaw_rate_rps: StrictFloat = Field(gt=0, description="Platform top yaw rate, rad/s.")
    control_rate_hz: StrictFloat = Field(gt=0, description="Ticks per simulated second, Hz.")
    max_ticks: StrictInt = Field(ge=1, description="The episode ends in TIMEOUT at this tick.")
    deadline_s: StrictFloat = Field(gt=0, description="Wall-clock time allowed per command, s.")
    terrain: TerrainHeader = Field(description="Geometry of the binary terrain frames.")


class SutTelemetry(_Frame):
    """The SUT's own vehicle after the last physics step (ENU, SI units)."""

    position_m: Vec3 = Field(description="Hull position (x, y, z), m.")
    quat_wxyz: tuple[StrictFloat, StrictFloat, StrictFloat, StrictFloat] = Field(
        description="Hull orientation quaternion (w, x, y, z)."
    )
    velocity_mps: Vec3 = Field(description="Hull velocity (x, y, z), m/s.")
    speed_mps: StrictFloat = Field(description="Signed forward speed, m/s.")
    slope_deg: StrictFloat = Field(description="Terrain slope under the vehicle, °.")
    pitch_deg: StrictFloat = Field(description="Pitch, nose up positive, °.")
    roll_deg: StrictFloat = Field(description="Roll, °.")
    slip_left: StrictFloat = Field(description="Left track slip ratio (0 rolling, 1 spinning).")
    slip_right: StrictFloat = Field(description="Right track slip ratio.")
    hull_collision_count: StrictInt = Field(ge=0, description="Hull contacts this step.")
    immobilised: StrictBool = Field(description="The physics judges the vehicle immobilised.")


class Reclassified(_Frame):
    """Weather changed the terrain classes since the last observation (episodes with
    ``[weather]``): the new class of every cell that changed, and the terrain revision."""

    revision: StrictInt = Field(
        ge=1, description="Terrain revision now (the manifest's environment.terrain_revision)."
    )
    tick: StrictInt = Field(ge=1, description="The tick whose moisture update changed them.")
    no_go_fraction: StrictFloat = Field(ge=0, le=1, description="Share of the map NO_GO now.")
    cells: tuple[StrictInt, ...] = Field(
        description="Flat row-major indices (row * cols + col, row 0 north) of the changed "
        "cells, ascending."
    )
    classes: tuple[StrictInt, ...] = Field(
        description="The new class code of each of those cells (0 NO_GO, 1 KEY_TERRAIN, "
        "2 MOBILITY_CORRIDOR)."
    )


_RECLASSIFIED = Field(
    None,
    description="Only when weather changed the terrain classes since the SUT's last "
    "observation: the changed cells and their new classes; absent otherwise.",
)


class Observation(_Frame):
    """One tick's question to the SUT: answer with a ``command`` for ``tick``."""

    type: Literal["observation"] = "observation"
    episode: StrictInt = Field(ge=0, description="Episode number.")
    tick: StrictInt = Field(ge=1, description="The tick the command is for.")
    sim_time_s: StrictFloat = Field(ge=0, description="Simulated time of that tick, s.")
    manifest: ScenarioManifest = Field(description="The manifest of the previous tick.")
    telemetry: SutTelemetry = Field(description="The SUT's own vehicle telemetry.")
    reclassified: Reclassified | None = _RECLASSIFIED


class UnitStart(_Frame):
    """Protocol 2: one unit the SUT commands, as its ``episode_start`` would describe it."""

    entity_id: StrictStr = Field(description="Manifest id of the unit.")
    role: StrictStr = Field(description="The unit's role (manoeuvre).")
    platform: StrictStr = Field(description="Its powertrain profile.")
    start_xy: Vec2 = Field(description="Its start (x, y), m (ENU).")
    goal_xy: Vec2 = Field(description="Its goal (x, y), m (ENU).")
    request_pct: StrictFloat = Field(description="Fuel below which it asks for resupply, %.")


class FleetEpisodeStart(EpisodeStart):
    """Protocol 2: an ``episode_start`` whose SUT commands ``units`` (the fields it shares with
    version 1 describe the first unit); the same binary terrain frames follow."""

    type: Literal["fleet_episode_start"] = "fleet_episode_start"  # type: ignore[assignment]
    units: tuple[UnitStart, ...] = Field(min_length=1, description="The units, in fleet order.")
    logistics: LogisticsStart | None = Field(
        None, description="The logistics planner's start (resupply.planner = external)."
    )


class UnitTelemetry(_Frame):
    """Protocol 2: one unit's telemetry in a ``fleet_observation``."""

    entity_id: StrictStr = Field(description="Manifest id of the unit.")
    telemetry: SutTelemetry = Field(description="Its telemetry after the last physics step.")


class FleetObservation(_Frame):
    """Protocol 2: one tick's question for every unit: answer with a ``fleet_command``."""

    type: Literal["fleet_observation"] = "fleet_observation"
    episode: StrictInt = Field(ge=0, description="Episode number.")
    tick: StrictInt = Field(ge=1, description="The tick the commands are for.")
    sim_time_s: StrictFloat = Field(ge=0, description="Simulated time of that tick, s.")
    manifest: ScenarioManifest = Field(description="The manifest of the previous tick.")
    units: tuple[UnitTelemetry, ...] = Field(description="Each commanded unit's telemetry.")
    logistics: LogisticsView | None = Field(
        None, description="What the logistics planner sees (resupply.planner = external)."
    )
    reclassified: Reclassified | None = _RECLASSIFIED


class EpisodeEnd(_Frame):
    """The episode is over; no reply is expected."""

    type: Literal["episode_end"] = "episode_end"
    episode: StrictInt = Field(ge=0, description="Episode number.")
    summary: dict[str, Any] = Field(description="The EpisodeSummary (as `episode run --json`).")


class Shutdown(_Frame):
    """The run is over: the SUT should exit (a launched SUT is killed after a grace period)."""

    type: Literal["shutdown"] = "shutdown"
    reason: StrictStr = Field(description="Why, in words.")


class Reject(_Frame):
    """The testbed refuses this SUT (wrong protocol, or the link already has a SUT)."""

    type: Literal["reject"] = "reject"
    reason: StrictStr = Field(description="Why, in words.")


LOCKSTEP_MESSAGES: tuple[type[BaseModel], ...] = (
    Hello,
    Ready,
    CommandReply,
    EpisodeStart,
    Observation,
    EpisodeEnd,
    Shutdown,
    Reject,
    FleetEpisodeStart,
    FleetObservation,
    FleetCommandReply,
)
"""Every lockstep frame type (one ``Lockstep<Name>.schema.json`` each in ``bridge/schemas``)."""
LOCKSTEP_PARTS: dict[str, TypeAdapter[Any]] = {"LogisticsOrder": LogisticsOrder}
"""Parts of frames with a schema of their own (``Lockstep<Name>.schema.json``): what an item
of ``fleet_command.orders`` must be (checked one by one: a bad order is refused, not a fault)."""


def lockstep_schemas() -> dict[str, dict[str, Any]]:
    """File name (``Lockstep<Name>.schema.json``) to JSON Schema of every lockstep frame."""
    out = {}
    parts = [(f"Lockstep{c.__name__}", c.model_json_schema(mode="validation"), c.__name__)
             for c in LOCKSTEP_MESSAGES]  # fmt: skip
    parts += [(f"Lockstep{n}", a.json_schema(mode="validation"), "Fleet")
              for n, a in LOCKSTEP_PARTS.items()]  # fmt: skip
    for name, body, kind in parts:
        for sub in body.get("$defs", {}).values():
            # An ICD message inside a frame (the command, the manifest) is on the wire too.
            required = sub.get("required", [])
            if "schema_version" in sub.get("properties", {}) and "schema_version" not in required:
                sub["required"] = ["schema_version", *required]
        out[f"{name}.schema.json"] = {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": f"https://mjtestbed.invalid/bridge/schemas/{name}.schema.json",
            "x-protocol": PROTOCOL_FLEET if kind.startswith("Fleet") else PROTOCOL,
            **body,
        }
    return out


# --------------------------------------------------------------------------- encoding


class FastCommandReply(msgspec.Struct, frozen=True):
    """A ``command`` frame accepted by the fast path: same fields as :class:`CommandReply`.

    ``command`` is the :mod:`mjtestbed.icd.fast` struct of the ICD ``SutCommand`` (the same
    field names and values as the model).
    """

    episode: int
    command: Any
    type: str = "command"


class _CommandHead(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    type: Literal["command"]
    episode: Annotated[int, msgspec.Meta(ge=0)]
    command: msgspec.Raw


_COMMAND_HEAD = msgspec.json.Decoder(_CommandHead, strict=True)


def parse_sut_frame(data: bytes) -> Hello | Ready | CommandReply | FastCommandReply:
    """Validate one frame from a SUT.

    A valid ``command`` frame (the per-tick hot path) is accepted by msgspec structs generated
    from the same models (:mod:`mjtestbed.icd.fast`) and comes back as a
    :class:`FastCommandReply`; anything else, and everything the fast path refuses, is judged by
    the pydantic models, so the verdict and the message are theirs.

    Raises:
        LockstepError: ``kind`` is ``malformed`` (not JSON, or an unknown ``type``) or
            ``invalid`` (a field breaks its rule); the message names the field.
    """
    try:
        head = _COMMAND_HEAD.decode(data)
        return FastCommandReply(head.episode, icd_fast.decode(SutCommand, head.command))
    except (msgspec.MsgspecError, IcdParseError):
        pass
    try:
        frame = _SUT_FRAME.validate_json(data)
    except ValidationError as exc:
        kinds = {e["type"] for e in exc.errors(include_url=False)}
        kind = "malformed" if kinds & {"json_invalid", "union_tag_not_found"} else "invalid"
        if kinds & {"union_tag_invalid"}:
            kind = "malformed"
        raise LockstepError(kind, format_validation_error(exc)) from None
    if isinstance(frame, CommandReply) and "schema_version" not in frame.command.model_fields_set:
        raise LockstepError("invalid", "command.schema_version is missing (required on the wire)")
    if isinstance(frame, FleetCommandReply):
        for i, c in enumerate(frame.commands):
            if "schema_version" not in c.model_fields_set:
                raise LockstepError(
                    "invalid", f"commands.{i}.schema_version is missing (required on the wire)"
                )
    return frame


def encode(frame: BaseModel) -> bytes:
    """Compact JSON of one frame."""
    return frame.__pydantic_serializer__.to_json(frame)


def encode_observation(
    episode: int,
    tick: int,
    sim_time_s: float,
    manifest: ScenarioManifest,
    telemetry: Any,
    reclassified: Reclassified | None = None,
) -> bytes:
    """The ``observation`` frame, reusing the manifest's cached wire JSON (the hot path).

    Parses to the same :class:`Observation` as ``encode(Observation(...))`` (a test proves it)
    without re-serialising the manifest.
    """
    return b"".join(
        (
            b'{"type":"observation","episode":%d,"tick":%d,"sim_time_s":%s,"manifest":'
            % (episode, tick, _num(sim_time_s)),
            manifest.to_json_bytes(),
            b',"telemetry":',
            telemetry_json(telemetry),
            _reclassified_json(reclassified),
            b"}",
        )
    )


def _reclassified_json(reclassified: Reclassified | None) -> bytes:
    return b"" if reclassified is None else b',"reclassified":' + encode(reclassified)


def encode_fleet_observation(
    episode: int,
    tick: int,
    sim_time_s: float,
    manifest: ScenarioManifest,
    telemetry: dict[str, Any],
    logistics: LogisticsView | None = None,
    reclassified: Reclassified | None = None,
) -> bytes:
    """The ``fleet_observation`` frame (protocol 2): the manifest's cached wire JSON and each
    unit's telemetry, in the order of ``telemetry`` (entity id to kernel ``VehicleState``),
    and the logistics planner's view when it is the SUT."""
    units = b",".join(
        b'{"entity_id":%s,"telemetry":%s}' % (_json_str(eid), telemetry_json(st))
        for eid, st in telemetry.items()
    )
    return b"".join(
        (
            b'{"type":"fleet_observation","episode":%d,"tick":%d,"sim_time_s":%s,"manifest":'
            % (episode, tick, _num(sim_time_s)),
            manifest.to_json_bytes(),
            b',"units":[',
            units,
            b"]",
            b"" if logistics is None else b',"logistics":' + encode(logistics),
            _reclassified_json(reclassified),
            b"}",
        )
    )


def _json_str(text: str) -> bytes:
    return msgspec.json.encode(text)


_TELEMETRY_JSON = (
    b'{"position_m":[%r,%r,%r],"quat_wxyz":[%r,%r,%r,%r],"velocity_mps":[%r,%r,%r],'
    b'"speed_mps":%r,"slope_deg":%r,"pitch_deg":%r,"roll_deg":%r,"slip_left":%r,'
    b'"slip_right":%r,"hull_collision_count":%d,"immobilised":%s}'
)


def _num(value: float) -> bytes:
    # repr is the shortest text that reads back to the same double (what json.dumps writes).
    v = float(value)
    if not math.isfinite(v):
        raise LockstepError("invalid", f"telemetry value {v!r} is not finite")
    return repr(v).encode()


def telemetry_json(state: Any) -> bytes:
    """JSON of a :class:`SutTelemetry` from a kernel ``VehicleState`` (exact float round trip).

    Floats are written with ``repr`` (the shortest text that reads back to the same double,
    what ``json.dumps`` writes).

    Raises:
        LockstepError: ``invalid``, a value is not finite (JSON has no NaN or infinity).
    """
    values = (
        *map(float, state.position_m),
        *map(float, state.quat_wxyz),
        *map(float, state.velocity_mps),
        float(state.speed_mps),
        float(state.slope_deg),
        float(state.pitch_deg),
        float(state.roll_deg),
        float(state.slip_left),
        float(state.slip_right),
    )
    if len(values) != 16 or not all(map(math.isfinite, values)):
        for v in values:
            _num(v)  # names the value that is not finite
        raise LockstepError("invalid", f"telemetry has {len(values)} numbers, expected 16")
    return _TELEMETRY_JSON % (
        *values,
        int(state.hull_collision_count),
        b"true" if state.immobilised else b"false",
    )


def terrain_frames(heightmap: Any, slope_deg: np.ndarray, classes: np.ndarray) -> list[bytes]:
    """The binary frames of :data:`TERRAIN_FRAMES` for one map."""
    arrays = {
        "elevation_m": heightmap.elevation_m,
        "slope_deg": slope_deg,
        "classes": classes,
        "nodata": heightmap.nodata,
        "dx_m": heightmap.dx_m,
    }
    return [np.ascontiguousarray(arrays[name], dtype).tobytes() for name, dtype in TERRAIN_FRAMES]


def terrain_arrays(header: TerrainHeader, frames: list[bytes]) -> dict[str, np.ndarray]:
    """Decode the binary terrain frames of an ``episode_start`` (the inverse of terrain_frames).

    Raises:
        LockstepError: a frame is missing or has the wrong size.
    """
    if len(frames) != len(header.frames):
        raise LockstepError(
            "malformed", f"episode_start has {len(frames)} terrain frames, expected "
            f"{len(header.frames)}"
        )  # fmt: skip
    out = {}
    for (name, dtype), data in zip(header.frames, frames, strict=True):
        shape = (header.rows,) if name == "dx_m" else (header.rows, header.cols)
        dt = np.dtype(dtype)
        if len(data) != dt.itemsize * int(np.prod(shape)):
            raise LockstepError(
                "malformed", f"terrain frame {name!r} has {len(data)} bytes, expected "
                f"{dt.itemsize * int(np.prod(shape))}"
            )  # fmt: skip
        out[name] = np.frombuffer(data, dt).reshape(shape)
    return out
