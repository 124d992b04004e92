"""The Interface Control Document: pydantic v2 wire models of every message mjtestbed exchanges.

Every message carries the header ``schema_version``, ``scenario_id``, ``tick`` and
``sim_time_s``. Models are frozen and strict: unknown fields are rejected, floats must be finite,
integers and booleans are not coerced from other types, enums accept only their listed values.
Construction from Python raises :class:`pydantic.ValidationError` (it names the field location
and the rule); a telemetry packet or command too large for one datagram, or a manifest over
:data:`MAX_MANIFEST_BYTES`, raises :class:`IcdError` naming the entity count; the ``parse_*``
helpers raise :class:`IcdParseError` (an ``IcdError``) whose
``reason`` tells why bytes from the wire were refused. ``bridge/README.md`` is the prose ICD.
"""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Iterable, Mapping
from enum import StrEnum
from itertools import islice, starmap
from operator import attrgetter
from typing import Annotated, Any, ClassVar, Literal, Self, TypeVar

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    GetPydanticSchema,
    StrictBool,
    StrictFloat,
    StrictInt,
    ValidationError,
    ValidationInfo,
    model_validator,
)
from pydantic_core import InitErrorDetails, core_schema

from mjtestbed.enums import EventTopic, EventType, OperationalStatus, ThreatLevel
from mjtestbed.errors import IcdError, format_validation_error

__all__ = [
    "ACCEPTED_SCHEMA_VERSIONS",
    "MAX_DATAGRAM_BYTES",
    "MAX_MANIFEST_BYTES",
    "SCHEMA_VERSION",
    "WIRE_MESSAGES",
    "ActiveConstraints",
    "DropReason",
    "EntityKind",
    "EntityState",
    "EntityTelemetry",
    "EnvironmentState",
    "Event",
    "EventPayload",
    "EventTopic",
    "EventType",
    "GeoOrigin",
    "IcdError",
    "IcdParseError",
    "Message",
    "OperationalStatus",
    "ScenarioManifest",
    "SutCommand",
    "TelemetryPacket",
    "TelemetrySource",
    "ThreatLevel",
    "WorldBounds",
    "example_manifest",
    "example_messages",
    "format_validation_error",
    "json_schema",
    "json_schemas",
    "message_type_of",
    "parse_command",
    "parse_event",
    "parse_manifest",
    "parse_message",
    "parse_telemetry",
    "schema_text",
]

SCHEMA_VERSION = "1.1"
"""Wire schema version (``MAJOR.MINOR``) this code writes.

1.1 added fragmented manifests (numbered parts, :mod:`mjtestbed.transport.fragment`); a 1.0
message is a valid 1.1 message, so receivers accept every version in
:data:`ACCEPTED_SCHEMA_VERSIONS` (see the compatibility policy in ``bridge/README.md``).
"""

ACCEPTED_SCHEMA_VERSIONS = ("1.0", "1.1")
"""Versions a receiver accepts: its own MAJOR, every MINOR up to its own."""

MAX_DATAGRAM_BYTES = 65_507
"""Largest UDP payload over IPv4 (65,535 − 8 UDP header − 20 IP header)."""

MAX_MANIFEST_BYTES = 8 * 1024 * 1024
"""Largest ScenarioManifest (JSON bytes); over one datagram it is sent as numbered parts."""

QUAT_NORM_TOLERANCE = 1e-3
"""A quaternion is accepted when ``|‖q‖ − 1| <= QUAT_NORM_TOLERANCE``."""

_ID_PATTERN = r"^[!-~]+$"  # printable ASCII, no whitespace: trivially safe in C++ and file names
_EVENT_TYPE_PATTERN = r"^[A-Z][A-Z0-9]*(_[A-Z0-9]+)*$"
_MAX_ID_LEN = 64
_MAX_ENTITIES = 10_000  # per message (~160 fit a datagram; larger manifests go in parts)

_CONFIG = ConfigDict(
    extra="forbid",
    frozen=True,
    strict=True,
    allow_inf_nan=False,
    use_enum_values=False,
    validate_default=False,
    ser_json_inf_nan="null",
)


class EntityKind(StrEnum):
    """What an entity of the manifest is (the Unreal plugin picks a mesh by kind)."""

    TRACKED_VEHICLE = "TRACKED_VEHICLE"
    WHEELED_VEHICLE = "WHEELED_VEHICLE"
    SUPPLY_DEPOT = "SUPPLY_DEPOT"
    THREAT = "THREAT"
    OBSTACLE = "OBSTACLE"
    WAYPOINT = "WAYPOINT"
    GOAL = "GOAL"
    FOREIGN_ENTITY = "FOREIGN_ENTITY"
    """An entity of another simulation (DIS), read-only and dead-reckoned by the kernel."""


class TelemetrySource(StrEnum):
    """Which physics engine produced a telemetry packet."""

    MUJOCO = "MUJOCO"
    CHAOS = "CHAOS"


class DropReason(StrEnum):
    """Why a received datagram (or a reassembled manifest) was refused.

    Receivers count drops under these names. The first seven refuse a datagram or a manifest's
    bytes; the last five belong to fragmented manifests (``bridge/README.md``): ``stale``,
    ``duplicate`` and ``bad_part`` refuse one part, ``incomplete`` and ``digest`` one manifest
    whose parts were discarded.
    """

    OVERSIZED = "oversized"
    NON_UTF8 = "non_utf8"
    TRUNCATED = "truncated"
    MALFORMED_JSON = "malformed_json"
    NAN = "nan"
    VERSION = "version"
    SCHEMA_INVALID = "schema_invalid"
    STALE = "stale"
    """A part of a manifest older than one already delivered or abandoned."""
    DUPLICATE = "duplicate"
    """A part already held (or of a manifest just delivered)."""
    BAD_PART = "bad_part"
    """A part whose header is malformed or contradicts the other parts of its manifest."""
    INCOMPLETE = "incomplete"
    """A manifest with a part missing one period after its latest part (or overtaken)."""
    DIGEST = "digest"
    """A manifest whose reassembled bytes do not match the CRC-32 of its parts' header."""


class IcdParseError(IcdError):
    """Bytes from the wire are not a valid message; ``reason`` is a :class:`DropReason`."""

    def __init__(self, reason: DropReason, message: str) -> None:
        super().__init__(message)
        self.reason = reason


# --------------------------------------------------------------------------- field types

Vec3 = Annotated[
    tuple[StrictFloat, StrictFloat, StrictFloat],
    Field(strict=False),  # lists, tuples and numpy arrays of 3 numbers are accepted
]
Vec2 = Annotated[tuple[StrictFloat, StrictFloat], Field(strict=False)]
Identifier = Annotated[str, Field(min_length=1, max_length=_MAX_ID_LEN, pattern=_ID_PATTERN)]


def _enum_field(default: Any, description: str) -> Any:
    # Enums are lax so Python callers may pass the string value; JSON only ever has strings.
    return Field(default, strict=False, description=description)


def _str_enum_schema(source: Any, handler: Any) -> Any:
    # Validation is the enum's own; serialisation is pydantic-core's str serialiser. Every enum
    # of the ICD is a StrEnum, whose members *are* str holding their value, so the JSON is the
    # same, while pydantic's enum serialiser calls the Python ``Enum.value`` property per member
    # (about a quarter of a manifest's serialisation time). Python-mode dumps keep the members.
    return {**handler(source), "serialization": core_schema.simple_ser_schema("str")}


_AS_STR = GetPydanticSchema(_str_enum_schema)


def _unit_quat(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise ValueError(
            f"quaternion {list(q)} has norm {norm:.6g}; a unit quaternion [w, x, y, z] is "
            f"required (|norm - 1| <= {QUAT_NORM_TOLERANCE})"
        )
    return q


UnitQuat = Annotated[
    tuple[StrictFloat, StrictFloat, StrictFloat, StrictFloat],
    Field(strict=False),
    AfterValidator(_unit_quat),
]


# --------------------------------------------------------------------------- base classes


class _Part(BaseModel):
    """A nested part of a message (no header)."""

    model_config = _CONFIG


class Message(BaseModel):
    """Common header of every message and the validated-bytes cache.

    The JSON is serialised once, during validation, and cached: :meth:`to_json_bytes` returns
    it, and the transport refuses any instance that did not pass validation (for example one made
    by ``model_construct``).
    """

    model_config = _CONFIG

    DATAGRAM: ClassVar[bool] = False
    """True for messages sent as one UDP datagram (size-checked at construction)."""

    MAX_WIRE_BYTES: ClassVar[int | None] = None
    """Size limit at construction for messages that are not one datagram (None: no limit)."""

    schema_version: Literal["1.0", "1.1"] = Field(
        SCHEMA_VERSION,
        description="Wire schema version, MAJOR.MINOR: senders write 1.1; receivers accept "
        "1.0 and 1.1 (same MAJOR, MINOR up to their own).",
    )
    scenario_id: Identifier = Field(
        description="Scenario (episode) identifier: 1-64 printable ASCII characters, no spaces."
    )
    tick: StrictInt = Field(
        ge=0, le=2**53, description="Kernel tick counter, starting at 0 (ticks, not seconds)."
    )
    sim_time_s: StrictFloat = Field(ge=0.0, description="Simulated time since episode start (s).")

    # The validated-bytes cache lives in ``__pydantic_private__`` (``_json``, ``_validated``,
    # ``_unbounded``), written by `_finish`; no ``PrivateAttr`` is declared, so pydantic does not
    # fill in defaults after each validation only for `_finish` to replace them.

    @model_validator(mode="after")
    def _finish(self, info: ValidationInfo) -> Self:
        self._check()
        ctx = info.context
        if ctx is not None and ctx.get("wire"):
            # Parsed from bytes already bounded by the receiver: skip re-serialising.
            object.__setattr__(self, "__pydantic_private__", {"_json": None, "_validated": True})
            return self
        data = self.__pydantic_serializer__.to_json(self, exclude_none=True)
        unbounded = bool(ctx is not None and ctx.get("unbounded"))
        limit = MAX_DATAGRAM_BYTES if self.DATAGRAM else self.MAX_WIRE_BYTES
        if limit is not None and len(data) > limit and not unbounded:
            raise IcdError(self._oversize_message(len(data)))
        object.__setattr__(
            self,
            "__pydantic_private__",
            {"_json": data, "_validated": True, "_unbounded": unbounded},
        )
        return self

    def _check(self) -> None:
        """Cross-field rules of the subclass (raise ValueError naming the field and rule)."""

    def _oversize_message(self, n_bytes: int) -> str:
        return (
            f"{type(self).__name__} serialises to {n_bytes:,} bytes, over the UDP datagram limit "
            f"of {MAX_DATAGRAM_BYTES:,} bytes"
        )

    @property
    def validated(self) -> bool:
        """True when this instance passed validation (False for ``model_construct``)."""
        return bool(self.__pydantic_private__ and self.__pydantic_private__.get("_validated"))

    def to_json_bytes(self) -> bytes:
        """The message as compact UTF-8 JSON (``None`` fields omitted), as sent on the wire.

        Raises:
            IcdError: the instance was not validated (built with ``model_construct``).
        """
        private = self.__pydantic_private__
        if not private or not private.get("_validated"):
            raise IcdError(
                f"{type(self).__name__} was not validated (model_construct?); build it with the "
                "constructor or model_validate before sending"
            )
        data = private.get("_json")
        if data is None:
            data = self.__pydantic_serializer__.to_json(self, exclude_none=True)
            private["_json"] = data
        return data

    def __eq__(self, other: object) -> bool:
        # Field values only: the private byte cache and fields_set do not make two messages differ.
        if type(other) is not type(self):
            return NotImplemented
        return self.__dict__ == other.__dict__

    def to_json(self) -> str:
        """The wire JSON as ``str``."""
        return self.to_json_bytes().decode("utf-8")

    def model_copy(self, *, update: dict[str, Any] | None = None, deep: bool = False) -> Self:
        """Copy; with ``update`` the result is validated again (pydantic's default skips that).

        A copy of a message built with :meth:`unbounded` is unbounded too.
        """
        if not update:
            return super().model_copy(deep=deep)
        fields = {name: getattr(self, name) for name in type(self).model_fields}
        fields.update(update)
        private = self.__pydantic_private__ or {}
        context = {"unbounded": True} if private.get("_unbounded") else None
        return type(self).model_validate(fields, context=context)

    @classmethod
    def unbounded(cls, **fields: Any) -> Self:
        """Build and validate without the datagram size limit (files, benchmarks, recordings).

        The transport still refuses to send such a message when it is over the limit.
        """
        return cls.model_validate(fields, context={"unbounded": True})


_M = TypeVar("_M", bound=Message)


def _unique_ids(ids: Iterable[str], field: str) -> None:
    seen: set[str] = set()
    for i, ident in enumerate(ids):
        if ident in seen:
            raise ValueError(f"{field}[{i}] id {ident!r} is a duplicate; ids must be unique")
        seen.add(ident)


# ----------------------------------------------------------- per-item rules checked in one pass
#
# A message validates its list of entities with the entity model's own core schema minus two
# rules (the unit-quaternion check, a Python callback, and the id pattern), which the message
# then applies to all entities at once in `_check_items`: C-level passes over the list, falling
# back to the per-item rule only to name the offending entity. The error is the same one the
# entity model raises (same type, location `entities.<i>.<field>` and message); the entity models
# themselves keep both rules when they are validated on their own.

_ID_FULL_RE = re.compile(_ID_PATTERN[1:-1])
# Norms strictly inside the accepted band pass the fast filter (math.hypot and the sqrt of the
# sum of squares differ by a few ulp); anything else is decided by `_unit_quat` itself.
_QUAT_FAST_LO = 1.0 - QUAT_NORM_TOLERANCE + 1e-12
_QUAT_FAST_HI = 1.0 + QUAT_NORM_TOLERANCE - 1e-12


def _replace_node(node: dict[str, Any], node_type: str, fn: Any) -> dict[str, Any]:
    """Copy of a core schema with the first ``node_type`` node on the ``schema`` chain replaced."""
    if node.get("type") == node_type:
        return fn(node)
    inner = node.get("schema")
    if not isinstance(inner, dict):  # pragma: no cover - a pydantic-core layout change
        raise TypeError(f"no {node_type!r} node in core schema {node.get('type')!r}")
    return {**node, "schema": _replace_node(inner, node_type, fn)}


def _inline_definitions(node: Any, definitions: dict[str, Any]) -> Any:
    """``node`` with every ``definition-ref`` replaced by its definition (less its ``ref``)."""
    if isinstance(node, list):
        return [_inline_definitions(v, definitions) for v in node]
    if not isinstance(node, dict):
        return node
    if node.get("type") == "definition-ref":
        target = {k: v for k, v in definitions[node["schema_ref"]].items() if k != "ref"}
        extra = {k: v for k, v in node.items() if k not in ("type", "schema_ref")}
        return _inline_definitions({**target, **extra}, definitions)
    return {k: _inline_definitions(v, definitions) for k, v in node.items()}


_JUST_DICT = frozenset({dict})


def _entity_list(model: type[BaseModel], quat: str, ident: str, max_length: int) -> Any:
    """``Annotated`` metadata of a message's ``tuple[model, ...]`` field, validated in batch.

    Items are ``model`` instances built by pydantic-core from ``model``'s own schema (its class,
    config and every constraint) less the two rules :func:`_check_items` applies to the whole list
    afterwards. From Python, unknown keys are also refused for the whole list in one pass before
    the items are validated (pydantic-core's per-key ``extra="forbid"`` walk is a sixth of an
    entity's validation time), and the items then skip that walk; JSON input keeps it, as JSON
    objects are walked anyway. The JSON Schema is the field's ordinary one.
    """
    base = model.__pydantic_core_schema__
    node = copy.deepcopy(base)  # pydantic edits schemas in place while it builds a model
    if node["type"] == "definitions":  # the enums: inline them, this schema stands alone
        node = _inline_definitions(node["schema"], {d["ref"]: d for d in node["definitions"]})
    fields = node["schema"]["fields"]

    def drop_quat_check(node: dict[str, Any]) -> dict[str, Any]:
        if node["function"]["function"] is not _unit_quat:  # pragma: no cover - guard
            raise TypeError(f"{model.__name__}.{quat} has an unexpected validator")
        return node["schema"]

    def drop_pattern(node: dict[str, Any]) -> dict[str, Any]:
        if node.get("pattern") != _ID_PATTERN:  # pragma: no cover - guard
            raise TypeError(f"{model.__name__}.{ident} has an unexpected pattern")
        return {k: v for k, v in node.items() if k != "pattern"}

    fields[quat] = _replace_node(fields[quat], "function-after", drop_quat_check)
    fields[ident] = _replace_node(fields[ident], "str", drop_pattern)
    del node["ref"]  # a schema of its own, not the model's definition
    node["metadata"] = {}
    if node["config"].get("extra_fields_behavior") != "forbid":  # pragma: no cover - guard
        raise TypeError(f"{model.__name__} must forbid extra fields")
    keys_checked = copy.deepcopy(node)
    keys_checked["schema"]["extra_behavior"] = "ignore"
    names = frozenset(model.model_fields)

    def refuse_unknown_keys(value: Any) -> Any:
        if type(value) is not list and type(value) is not tuple:
            if isinstance(value, str | bytes | bytearray | Mapping):
                return value  # not a valid tuple; pydantic-core says so
            try:
                value = list(islice(value, max_length + 1))  # any other iterable, as lax tuples
            except TypeError:
                return value
        # The common case, in two C-level passes: every item is a dict, with known keys only.
        if set(map(type, value)) == _JUST_DICT and names.issuperset(set().union(*value)):
            return value
        for i, item in enumerate(value):
            if isinstance(item, dict):
                for key in dict.keys(item):
                    if not isinstance(key, str):
                        loc = key if isinstance(key, int) else str(key)
                        raise _item_error(model.__name__, (i, loc), key, "invalid_key")
                    if key not in names:
                        raise _item_error(
                            model.__name__, (i, key), dict.__getitem__(item, key), "extra_forbidden"
                        )
        return value

    def items(item: dict[str, Any]) -> dict[str, Any]:
        return core_schema.tuple_schema(
            [item], variadic_item_index=0, max_length=max_length, strict=False
        )

    schema = core_schema.json_or_python_schema(
        json_schema=items(node),
        python_schema=core_schema.no_info_before_validator_function(
            refuse_unknown_keys, items(keys_checked)
        ),
    )
    # The JSON Schema: the model as a def (through a `definitions` schema) in a bounded array.
    js_base = base if base["type"] == "definitions" else core_schema.definitions_schema(base, [])
    js_schema = items(js_base)
    return GetPydanticSchema(
        lambda _source, _handler: schema, lambda _cs, handler: handler(js_schema)
    )


def _item_error(title: str, loc: tuple[str | int, ...], value: Any, kind: str, **ctx: Any) -> Any:
    return ValidationError.from_exception_data(
        title, [InitErrorDetails(type=kind, loc=loc, input=value, ctx=ctx)]
    )


_GETTERS = {name: attrgetter(name) for name in ("id", "entity_id", "quat_wxyz", "position_m")}


def _check_items(title: str, items: tuple[Any, ...], field: str, quat: str, ident: str) -> None:
    """The unit-quaternion and id-pattern rules for every item, then unique ids."""
    ids = list(map(_GETTERS[ident], items))
    ids_hold = _ids_hold(ids)
    if not ids_hold:
        for i, value in enumerate(ids):
            if _ID_FULL_RE.fullmatch(value) is None:
                raise _item_error(
                    title, (field, i, ident), value, "string_pattern_mismatch", pattern=_ID_PATTERN
                )
    quats = list(map(_GETTERS[quat], items))
    norms = list(starmap(math.hypot, quats))
    if min(norms) < _QUAT_FAST_LO or max(norms) > _QUAT_FAST_HI:
        for i, q in enumerate(quats):
            try:
                _unit_quat(q)
            except ValueError as exc:
                raise _item_error(title, (field, i, quat), q, "value_error", error=exc) from None
    if not ids_hold and len(set(ids)) != len(ids):
        _unique_ids(ids, field)


_held_ids: list[str] = []
"""The last ids that :func:`_ids_hold` passed (a sender's or receiver's ids rarely change)."""


def _ids_hold(ids: list[str]) -> bool:
    """Whether every id (a string) surely matches the id pattern and no id repeats: C-level
    passes, skipped for the ids of the last list that held. False: not sure."""
    global _held_ids
    if ids == _held_ids:
        return True
    if set(map(type, ids)) != {str}:
        return False
    joined = "".join(ids)
    if (
        joined.isascii()
        and joined.isprintable()
        and " " not in joined
        and len(set(ids)) == len(ids)
    ):
        _held_ids = list(ids)
        return True
    return False


# --------------------------------------------------------------------------- manifest


class WorldBounds(_Part):
    """Axis-aligned box of the world, ENU metres; every entity lies inside it (inclusive)."""

    x_min_m: StrictFloat = Field(description="West edge, x of ENU (m).")
    y_min_m: StrictFloat = Field(description="South edge, y of ENU (m).")
    x_max_m: StrictFloat = Field(description="East edge (m); > x_min_m.")
    y_max_m: StrictFloat = Field(description="North edge (m); > y_min_m.")
    z_min_m: StrictFloat = Field(description="Lowest allowed z (m), below the terrain minimum.")
    z_max_m: StrictFloat = Field(description="Highest allowed z (m); > z_min_m.")

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if (
            self.x_min_m < self.x_max_m
            and self.y_min_m < self.y_max_m
            and self.z_min_m < self.z_max_m
        ):
            return self
        for lo, hi in (("x_min_m", "x_max_m"), ("y_min_m", "y_max_m"), ("z_min_m", "z_max_m")):
            if not getattr(self, lo) < getattr(self, hi):
                raise ValueError(f"{lo}={getattr(self, lo)} must be below {hi}={getattr(self, hi)}")
        return self  # pragma: no cover - unreachable


class GeoOrigin(_Part):
    """Where the world frame is on the Earth (WGS-84): read with ``mjtestbed.terrain.geo``."""

    lat_deg: StrictFloat = Field(
        ge=-90.0, le=90.0, description="Latitude of the world point (0, 0, 0), deg north."
    )
    lon_deg: StrictFloat = Field(
        ge=-180.0, le=180.0, description="Longitude of the world point (0, 0, 0), deg east."
    )
    alt_m: StrictFloat = Field(description="Height above the WGS-84 ellipsoid of world z = 0, m.")
    crs: str = Field(
        min_length=1,
        max_length=4096,
        description="Map projection of world (x, y): a PROJ string, EPSG code or WKT; world z "
        "is height above alt_m.",
    )


def _is_none(value: object) -> bool:
    return value is None


class EnvironmentState(_Part):
    """Environment of the operating area at this tick."""

    time_of_day_h: StrictFloat = Field(
        ge=0.0, lt=24.0, description="Local solar time of day (hours), [0, 24)."
    )
    visibility_m: StrictFloat = Field(gt=0.0, description="Meteorological visibility (m), > 0.")
    fog_density: StrictFloat = Field(
        ge=0.0, le=1.0, description="Fog density, dimensionless [0, 1] (0 clear, 1 opaque)."
    )
    sun_azimuth_deg: StrictFloat = Field(
        ge=0.0, lt=360.0, description="Sun azimuth, degrees clockwise from north, [0, 360)."
    )
    sun_elevation_deg: StrictFloat = Field(
        ge=-90.0, le=90.0, description="Sun elevation above the horizon (deg), [-90, 90]."
    )
    threat_level: Annotated[ThreatLevel, _AS_STR] = _enum_field(
        ..., "Threat level of the operating area."
    )
    # Left out of every dump while None (exclude_if), so a manifest without weather is the
    # same message, in every serialisation, as before these fields existed.
    precipitation_mm_h: StrictFloat | None = Field(
        None,
        ge=0.0,
        le=500.0,
        exclude_if=_is_none,
        description="Optional rain rate (mm/h), [0, 500]; sent by episodes with weather.",
    )
    terrain_revision: StrictInt | None = Field(
        None,
        ge=0,
        exclude_if=_is_none,
        description="Optional terrain revision: 0 at tick 0, +1 each time weather changed the "
        "terrain classes; sent by episodes with weather.",
    )


class ActiveConstraints(_Part):
    """Logistics constraints in force at this tick (defaults: none active, permissive)."""

    interdiction_rate: StrictFloat = Field(
        0.0, ge=0.0, le=1.0, description="Probability p that a resupply is interdicted, [0, 1]."
    )
    latency_ticks: StrictInt = Field(
        0, ge=0, le=1_000_000, description="Delay of a delayed resupply (ticks), >= 0."
    )
    fuel_leak_pct_per_tick: StrictFloat = Field(
        0.0, ge=0.0, le=100.0, description="Extra fuel lost per tick (percentage points / tick)."
    )
    speed_limit_factor: StrictFloat = Field(
        1.0, ge=0.0, le=1.0, description="Multiplier on commanded speed, [0, 1] (1 = no limit)."
    )


class EntityState(_Part):
    """One entity of the manifest: pose, motion and logistics state."""

    id: Identifier = Field(description="Entity id, unique within the manifest.")
    kind: Annotated[EntityKind, _AS_STR] = _enum_field(..., "What the entity is.")
    position_m: Vec3 = Field(description="Position [x, y, z] in the world ENU frame (m).")
    quat_wxyz: UnitQuat = Field(
        (1.0, 0.0, 0.0, 0.0),
        description="Orientation body-to-ENU as a unit quaternion [w, x, y, z] (MuJoCo order).",
    )
    velocity_mps: Vec3 = Field(
        (0.0, 0.0, 0.0), description="Linear velocity [vx, vy, vz] in the ENU frame (m/s)."
    )
    fuel_pct: StrictFloat = Field(100.0, ge=0.0, le=100.0, description="Fuel (%), [0, 100].")
    ammo: StrictInt = Field(0, ge=0, description="Ammunition (rounds), >= 0.")
    status: Annotated[OperationalStatus, _AS_STR] = _enum_field(
        OperationalStatus.NOMINAL, "Operational status."
    )
    speed_mps: StrictFloat | None = Field(
        None, ge=0.0, description="Optional ground speed (m/s), >= 0."
    )
    slope_deg: StrictFloat | None = Field(
        None, ge=0.0, le=90.0, description="Optional terrain slope under the entity (deg)."
    )
    heading_deg: StrictFloat | None = Field(
        None,
        ge=0.0,
        lt=360.0,
        description="Optional heading, degrees clockwise from north (y), [0, 360).",
    )


class ScenarioManifest(Message):
    """One tick of the scenario, broadcast on UDP 3000: environment, entities, constraints.

    A manifest that fits one datagram is sent as one; a larger one (about 160 entities and up)
    as numbered parts that receivers reassemble (:mod:`mjtestbed.transport.fragment`).
    """

    DATAGRAM: ClassVar[bool] = False
    MAX_WIRE_BYTES: ClassVar[int | None] = MAX_MANIFEST_BYTES

    world_bounds: WorldBounds = Field(description="World box; all entities lie inside it.")
    environment: EnvironmentState = Field(description="Environment at this tick.")
    entities: Annotated[
        tuple[EntityState, ...], _entity_list(EntityState, "quat_wxyz", "id", _MAX_ENTITIES)
    ] = Field(
        description="Entities, unique ids, at most 10,000 (about 160 fit one datagram; a larger "
        "manifest is sent as numbered parts, see bridge/README.md).",
    )
    constraints: ActiveConstraints = Field(
        default_factory=ActiveConstraints, description="Constraints in force."
    )
    geo_origin: GeoOrigin | None = Field(
        None, description="Georeference of the world frame (optional; sessions with DIS send it)."
    )

    def _check(self) -> None:
        entities = self.entities
        if not entities:
            return
        _check_items("ScenarioManifest", entities, "entities", "quat_wxyz", "id")
        b = self.world_bounds
        # C-level passes (zip/min/max) first; the per-entity loop runs only to name an error.
        xs, ys, zs = zip(*map(_GETTERS["position_m"], entities), strict=True)
        if not (
            b.x_min_m <= min(xs)
            and max(xs) <= b.x_max_m
            and b.y_min_m <= min(ys)
            and max(ys) <= b.y_max_m
            and b.z_min_m <= min(zs)
            and max(zs) <= b.z_max_m
        ):
            for i, e in enumerate(entities):
                x, y, z = e.position_m
                if not (
                    b.x_min_m <= x <= b.x_max_m
                    and b.y_min_m <= y <= b.y_max_m
                    and b.z_min_m <= z <= b.z_max_m
                ):
                    raise ValueError(
                        f"entities[{i}] ({e.id!r}) position_m={list(e.position_m)} lies outside "
                        f"world_bounds x [{b.x_min_m}, {b.x_max_m}], "
                        f"y [{b.y_min_m}, {b.y_max_m}], z [{b.z_min_m}, {b.z_max_m}]"
                    )

    def _oversize_message(self, n_bytes: int) -> str:
        return (
            f"ScenarioManifest with {len(self.entities)} entities serialises to {n_bytes:,} bytes, "
            f"over the manifest limit of {MAX_MANIFEST_BYTES:,} bytes; send fewer entities "
            "per manifest"
        )


# pydantic-core reuses a complete model's own validator wherever a schema names that model's
# class, which would bring back the per-entity rules (and key walk) that the entity list handles
# in batch; a forced rebuild makes it build the list from `_entity_list`'s schema instead.
# (Were that reuse to happen anyway, validation would be the same, only slower.)
ScenarioManifest.model_rebuild(force=True)


# --------------------------------------------------------------------------- telemetry


class EntityTelemetry(_Part):
    """Physics telemetry of one vehicle at one tick."""

    entity_id: Identifier = Field(description="Id of the entity (as in the manifest).")
    position_m: Vec3 = Field(description="Hull position [x, y, z], ENU (m).")
    quat_wxyz: UnitQuat = Field(description="Hull orientation, unit quaternion [w, x, y, z].")
    velocity_mps: Vec3 = Field(description="Hull linear velocity [vx, vy, vz], ENU (m/s).")
    speed_mps: StrictFloat = Field(ge=0.0, description="Speed, the norm of velocity_mps (m/s).")
    slope_deg: StrictFloat = Field(
        ge=0.0, le=90.0, description="Terrain slope under the vehicle (deg), [0, 90]."
    )
    pitch_deg: StrictFloat = Field(
        ge=-90.0, le=90.0, description="Hull pitch, nose up positive (deg), [-90, 90]."
    )
    roll_deg: StrictFloat = Field(
        ge=-180.0, le=180.0, description="Hull roll, right side down positive (deg)."
    )
    slip_left: StrictFloat = Field(
        ge=0.0,
        le=1.0,
        description="Left track slip magnitude |v_track - v_ground| / max(|v_track|, |v_ground|)"
        ", [0, 1]: 0 free rolling (or both speeds below 0.05 m/s), 1 track spinning on a "
        "stalled hull or a locked track skidding.",
    )
    slip_right: StrictFloat = Field(
        ge=0.0, le=1.0, description="Right track slip ratio, as slip_left, [0, 1]."
    )
    hull_collision_count: StrictInt = Field(
        ge=0, description="Active hull contacts at this tick (count)."
    )
    hull_max_force_n: StrictFloat = Field(
        ge=0.0, description="Largest normal force among hull contacts (N), >= 0."
    )
    hull_collision_geoms: tuple[Annotated[str, Field(max_length=_MAX_ID_LEN)], ...] = Field(
        (),
        max_length=32,
        strict=False,
        description="Names of the geoms the hull touches (at most 32).",
    )
    wheel_contacts: StrictInt = Field(ge=0, description="Road wheels touching the ground (count).")
    immobilised: StrictBool = Field(description="True when the vehicle is stuck (immobilised).")


class TelemetryPacket(Message):
    """Physics telemetry of every vehicle at one tick, sent to the kernel on UDP 3001."""

    DATAGRAM: ClassVar[bool] = True

    source: Annotated[TelemetrySource, _AS_STR] = _enum_field(
        ..., "Physics engine that produced the packet."
    )
    entities: Annotated[
        tuple[EntityTelemetry, ...],
        _entity_list(EntityTelemetry, "quat_wxyz", "entity_id", _MAX_ENTITIES),
    ] = Field(description="Per-entity telemetry, unique entity_id.")

    def _check(self) -> None:
        if self.entities:
            _check_items("TelemetryPacket", self.entities, "entities", "quat_wxyz", "entity_id")

    def _oversize_message(self, n_bytes: int) -> str:
        return (
            f"TelemetryPacket with {len(self.entities)} entities serialises to {n_bytes:,} bytes, "
            f"over the UDP datagram limit of {MAX_DATAGRAM_BYTES:,} bytes"
        )


TelemetryPacket.model_rebuild(force=True)  # see ScenarioManifest


# --------------------------------------------------------------------------- SUT command

_CONTROL_MODES = {
    "tracks": ("left_track_mps", "right_track_mps"),
    "speed_yaw": ("speed_mps", "yaw_rate_rps"),
    "waypoint": ("waypoint_m",),
}


def _command_schema_extra(schema: dict[str, Any]) -> None:
    # JSON Schema form of the exactly-one-mode rule, for external SUTs and the C++ core.
    def present(names: tuple[str, ...]) -> dict[str, Any]:
        return {
            "required": list(names),
            "properties": {n: {"not": {"type": "null"}} for n in names},
        }

    branches = []
    for mode, names in _CONTROL_MODES.items():
        others = [n for m, ns in _CONTROL_MODES.items() if m != mode for n in ns]
        branches.append(
            {
                "title": mode,
                "allOf": [present(names)] + [{"not": present((n,))} for n in others],
            }
        )
    schema["oneOf"] = branches


class SutCommand(Message):
    """A command from the system under test, received on UDP 3002.

    Exactly one control mode: tracks (``left_track_mps`` + ``right_track_mps``), speed and yaw
    rate (``speed_mps`` + ``yaw_rate_rps``) or a waypoint (``waypoint_m``). ``null`` counts as
    absent.
    """

    model_config = ConfigDict(**_CONFIG, json_schema_extra=_command_schema_extra)
    DATAGRAM: ClassVar[bool] = True

    entity_id: Identifier = Field(description="Vehicle the command is for.")
    left_track_mps: StrictFloat | None = Field(
        None, ge=-30.0, le=30.0, description="Left track surface speed (m/s), [-30, 30]."
    )
    right_track_mps: StrictFloat | None = Field(
        None, ge=-30.0, le=30.0, description="Right track surface speed (m/s), [-30, 30]."
    )
    speed_mps: StrictFloat | None = Field(
        None, ge=-30.0, le=30.0, description="Forward speed (m/s, negative = reverse), [-30, 30]."
    )
    yaw_rate_rps: StrictFloat | None = Field(
        None, ge=-10.0, le=10.0, description="Yaw rate, counter-clockwise positive (rad/s)."
    )
    waypoint_m: Vec2 | None = Field(None, description="Goal point [x, y] in the ENU frame (m).")
    request_resupply: StrictBool = Field(False, description="Ask for a resupply this tick.")

    def _check(self) -> None:
        complete = []
        for mode, names in _CONTROL_MODES.items():
            given = [getattr(self, n) is not None for n in names]
            if any(given) and not all(given):
                missing = [n for n, g in zip(names, given, strict=True) if not g]
                raise ValueError(f"control mode {mode!r} is incomplete: {missing} missing")
            if all(given):
                complete.append(mode)
        if len(complete) != 1:
            raise ValueError(
                f"exactly one control mode is required (tracks, speed_yaw or waypoint); "
                f"got {complete or 'none'}"
            )

    @property
    def mode(self) -> str:
        """The control mode: ``"tracks"``, ``"speed_yaw"`` or ``"waypoint"``."""
        for mode, names in _CONTROL_MODES.items():
            if getattr(self, names[0]) is not None:
                return mode
        raise IcdError("SutCommand has no control mode")  # unreachable for validated commands


# --------------------------------------------------------------------------- event


class EventPayload(_Part):
    """Data of an injected event; every field is optional."""

    threat_level: Annotated[ThreatLevel, _AS_STR] | None = _enum_field(None, "New threat level.")
    visibility_m: StrictFloat | None = Field(None, gt=0.0, description="New visibility (m), > 0.")
    fog_density: StrictFloat | None = Field(
        None, ge=0.0, le=1.0, description="New fog density, [0, 1]."
    )
    interdiction_rate: StrictFloat | None = Field(
        None, ge=0.0, le=1.0, description="New interdiction rate p, [0, 1]."
    )
    precipitation_mm_h: StrictFloat | None = Field(
        None,
        ge=0.0,
        le=500.0,
        exclude_if=_is_none,  # events without it dump as before the field existed
        description="New rain rate (mm/h), [0, 500].",
    )
    position_m: Vec2 | None = Field(None, description="Where the event happens [x, y], ENU (m).")
    radius_m: StrictFloat | None = Field(None, gt=0.0, description="Radius of effect (m), > 0.")
    note: str | None = Field(None, max_length=256, description="Free text, at most 256 chars.")


class Event(Message):
    """An event injected over ZeroMQ (topics ``ENVIRONMENT_UPDATE`` and ``THREAT_VECTOR``).

    ``event_type`` is any upper-snake name; the known ones are :class:`EventType`, and unknown
    ones pass validation (TriggerManager counts them).
    """

    event_id: StrictInt = Field(ge=0, le=2**53, description="Event id, unique per injector.")
    topic: Annotated[EventTopic, _AS_STR] = _enum_field(
        ..., "ZeroMQ topic the event is published on."
    )
    event_type: str = Field(
        min_length=1,
        max_length=_MAX_ID_LEN,
        pattern=_EVENT_TYPE_PATTERN,
        strict=False,
        description="Upper-snake event type, e.g. THREAT_LEVEL_INCREASE (see EventType).",
    )
    payload: EventPayload = Field(default_factory=EventPayload, description="Event data.")

    @property
    def known_type(self) -> EventType | None:
        """The :class:`EventType` member, or ``None`` for an unknown type."""
        try:
            return EventType(self.event_type)
        except ValueError:
            return None


# --------------------------------------------------------------------------- parsing

WIRE_MESSAGES: tuple[type[Message], ...] = (
    ScenarioManifest,
    TelemetryPacket,
    SutCommand,
    Event,
)
"""Every top-level message type (one JSON Schema file each in ``bridge/schemas``)."""

_WIRE_CONTEXT = {"wire": True}


def parse_message(cls: type[_M], data: bytes | bytearray | memoryview | str) -> _M:
    """Validate one message received from the wire.

    Args:
        cls: the expected message type.
        data: UTF-8 JSON bytes (or text) of one message.

    Returns:
        The validated message.

    Raises:
        IcdParseError: with ``reason`` set to the :class:`DropReason`.
    """
    if isinstance(data, str):
        text = data
    else:
        try:
            text = bytes(data).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise IcdParseError(
                DropReason.NON_UTF8, f"not UTF-8 at byte {exc.start}: {exc.reason}"
            ) from None
    if not text.strip():
        raise IcdParseError(DropReason.MALFORMED_JSON, f"{cls.__name__}: empty datagram")
    try:
        msg = cls.model_validate_json(text, context=_WIRE_CONTEXT)
    except ValidationError as exc:
        raise IcdParseError(
            _classify(exc), f"{cls.__name__}: {format_validation_error(exc)}"
        ) from None
    except IcdError as exc:  # pragma: no cover - the size check is skipped on the wire path
        raise IcdParseError(DropReason.OVERSIZED, str(exc)) from None
    if "schema_version" not in msg.model_fields_set:
        raise IcdParseError(
            DropReason.VERSION, f"{cls.__name__}: schema_version is missing (required on the wire)"
        )
    return msg


def _classify(exc: ValidationError) -> DropReason:
    errors = exc.errors(include_url=False)
    first = errors[0]
    if first["type"] == "json_invalid":
        msg = first["msg"]
        if "EOF while parsing" in msg:
            return DropReason.TRUNCATED
        if "NaN" in msg or "Infinity" in msg or "nan" in msg.lower().split():
            return DropReason.NAN
        return DropReason.MALFORMED_JSON
    for e in errors:
        value = e.get("input")
        if e["type"] == "finite_number" or (isinstance(value, float) and not math.isfinite(value)):
            return DropReason.NAN
    if any(e["loc"] == ("schema_version",) for e in errors):
        return DropReason.VERSION
    return DropReason.SCHEMA_INVALID


def parse_manifest(data: bytes | str) -> ScenarioManifest:
    """Parse a :class:`ScenarioManifest` from wire JSON (raises :class:`IcdParseError`)."""
    return parse_message(ScenarioManifest, data)


def parse_telemetry(data: bytes | str) -> TelemetryPacket:
    """Parse a :class:`TelemetryPacket` from wire JSON (raises :class:`IcdParseError`)."""
    return parse_message(TelemetryPacket, data)


def parse_command(data: bytes | str) -> SutCommand:
    """Parse a :class:`SutCommand` from wire JSON (raises :class:`IcdParseError`)."""
    return parse_message(SutCommand, data)


def parse_event(data: bytes | str) -> Event:
    """Parse an :class:`Event` from wire JSON (raises :class:`IcdParseError`)."""
    return parse_message(Event, data)


# --------------------------------------------------------------------------- JSON Schema

_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def json_schema(cls: type[Message]) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one top-level message, as committed in ``bridge/``.

    ``schema_version`` is required on the wire (Python callers may omit it and get the default).
    """
    body = cls.model_json_schema(mode="validation")
    required = body.setdefault("required", [])
    if "schema_version" not in required:
        required.insert(0, "schema_version")
    return {
        "$schema": _SCHEMA_DIALECT,
        "$id": f"https://mjtestbed.invalid/bridge/schemas/{cls.__name__}.schema.json",
        "x-schema-version": SCHEMA_VERSION,
        **body,
    }


def json_schemas() -> dict[str, dict[str, Any]]:
    """File name (``<Message>.schema.json``) to schema, for every message in ``WIRE_MESSAGES``."""
    return {f"{cls.__name__}.schema.json": json_schema(cls) for cls in WIRE_MESSAGES}


def schema_text(schema: dict[str, Any]) -> str:
    """Canonical text of a schema file: 2-space indent, trailing newline."""
    return json.dumps(schema, indent=2, ensure_ascii=False) + "\n"


# --------------------------------------------------------------------------- examples


def example_manifest(
    n_entities: int = 3,
    *,
    seed: int = 0,
    scenario_id: str = "example-0001",
    tick: int = 42,
    unbounded: bool = False,
) -> ScenarioManifest:
    """A valid, deterministic manifest with ``n_entities`` entities (examples, tests, benchmarks).

    Entities cycle through tracked vehicles, wheeled vehicles, a supply depot and threats on a
    2 km x 2 km world; values are rounded to millimetres so the example files stay readable.

    Args:
        n_entities: number of entities.
        seed: seed of the value stream.
        scenario_id: header scenario id.
        tick: header tick (``sim_time_s`` is ``tick / 10``).
        unbounded: build without the datagram size limit (for more than ~200 entities).
    """
    import numpy as np

    rng = np.random.default_rng(seed)
    kinds = (
        EntityKind.TRACKED_VEHICLE,
        EntityKind.TRACKED_VEHICLE,
        EntityKind.WHEELED_VEHICLE,
        EntityKind.SUPPLY_DEPOT,
        EntityKind.THREAT,
    )
    entities = []
    for i in range(n_entities):
        kind = kinds[i % len(kinds)]
        mobile = kind in (EntityKind.TRACKED_VEHICLE, EntityKind.WHEELED_VEHICLE)
        yaw = float(rng.uniform(-np.pi, np.pi))
        speed = float(rng.uniform(0.0, 8.0)) if mobile else 0.0
        fuel = round(float(rng.uniform(5.0, 100.0)), 3)
        entities.append(
            EntityState(
                id=f"{kind.value.lower().replace('_', '-')}-{i:04d}",
                kind=kind,
                position_m=(
                    round(float(rng.uniform(-1000.0, 1000.0)), 3),
                    round(float(rng.uniform(-1000.0, 1000.0)), 3),
                    round(float(rng.uniform(0.0, 180.0)), 3),
                ),
                quat_wxyz=(round(np.cos(yaw / 2), 6), 0.0, 0.0, round(np.sin(yaw / 2), 6)),
                velocity_mps=(
                    round(speed * np.cos(yaw), 3),
                    round(speed * np.sin(yaw), 3),
                    0.0,
                ),
                fuel_pct=fuel if mobile else 100.0,
                ammo=int(rng.integers(0, 400)) if kind != EntityKind.SUPPLY_DEPOT else 0,
                status=OperationalStatus.CRITICAL if fuel < 15.0 and mobile else "NOMINAL",
                speed_mps=round(speed, 3) if mobile else None,
                slope_deg=round(float(rng.uniform(0.0, 25.0)), 2) if mobile else None,
                heading_deg=round(float(np.degrees(np.pi / 2 - yaw)) % 360.0, 2)
                if mobile
                else None,
            )
        )
    fields = dict(
        scenario_id=scenario_id,
        tick=tick,
        sim_time_s=tick / 10.0,
        world_bounds=WorldBounds(
            x_min_m=-1000.0,
            y_min_m=-1000.0,
            x_max_m=1000.0,
            y_max_m=1000.0,
            z_min_m=-50.0,
            z_max_m=500.0,
        ),
        environment=EnvironmentState(
            time_of_day_h=14.5,
            visibility_m=6000.0,
            fog_density=0.15,
            sun_azimuth_deg=215.0,
            sun_elevation_deg=38.5,
            threat_level=ThreatLevel.ELEVATED,
        ),
        entities=entities,
        constraints=ActiveConstraints(
            interdiction_rate=0.4,
            latency_ticks=20,
            fuel_leak_pct_per_tick=0.0,
            speed_limit_factor=0.8,
        ),
    )
    if unbounded:
        return ScenarioManifest.unbounded(**fields)
    return ScenarioManifest(**fields)


def example_messages() -> dict[str, Message]:
    """One valid example per message type (and per SUT control mode), keyed by file stem."""
    header = dict(scenario_id="example-0001", tick=42, sim_time_s=4.2)
    telemetry_item = dict(
        position_m=(120.5, -340.25, 61.8),
        quat_wxyz=(0.995004, 0.0, 0.049979, 0.087156),
        velocity_mps=(3.2, 1.1, 0.05),
        speed_mps=3.384,
        slope_deg=11.7,
        pitch_deg=5.73,
        roll_deg=-1.2,
        slip_left=0.08,
        slip_right=0.11,
        hull_collision_count=0,
        hull_max_force_n=0.0,
        hull_collision_geoms=(),
        wheel_contacts=12,
        immobilised=False,
    )
    stuck = dict(
        telemetry_item,
        velocity_mps=(0.0, 0.0, 0.0),
        speed_mps=0.0,
        slip_left=1.0,
        slip_right=0.97,
        hull_collision_count=2,
        hull_max_force_n=18350.0,
        hull_collision_geoms=("terrain",),
        wheel_contacts=4,
        immobilised=True,
    )
    return {
        "scenario_manifest": example_manifest(5),
        "scenario_manifest_100": example_manifest(100),
        "telemetry_packet": TelemetryPacket(
            **header,
            source=TelemetrySource.MUJOCO,
            entities=(
                EntityTelemetry(entity_id="tracked-vehicle-0000", **telemetry_item),
                EntityTelemetry(entity_id="tracked-vehicle-0001", **stuck),
            ),
        ),
        "sut_command_tracks": SutCommand(
            **header, entity_id="tracked-vehicle-0000", left_track_mps=2.0, right_track_mps=2.5
        ),
        "sut_command_speed_yaw": SutCommand(
            **header, entity_id="tracked-vehicle-0000", speed_mps=4.0, yaw_rate_rps=-0.15
        ),
        "sut_command_waypoint": SutCommand(
            **header,
            entity_id="tracked-vehicle-0000",
            waypoint_m=(350.0, 410.0),
            request_resupply=True,
        ),
        "event": Event(
            **header,
            event_id=7,
            topic=EventTopic.THREAT_VECTOR,
            event_type=EventType.POPUP_THREAT,
            payload=EventPayload(
                threat_level=ThreatLevel.HIGH,
                position_m=(250.0, -120.0),
                radius_m=400.0,
                note="ambush reported on the northern corridor",
            ),
        ),
    }


def message_type_of(name: str) -> type[Message]:
    """The message class for a name such as ``manifest``, ``ScenarioManifest`` or a file stem."""
    key = name.lower().replace("-", "_")
    for prefix, cls in (
        ("scenario_manifest", ScenarioManifest),
        ("scenariomanifest", ScenarioManifest),
        ("manifest", ScenarioManifest),
        ("telemetry", TelemetryPacket),
        ("sut_command", SutCommand),
        ("sutcommand", SutCommand),
        ("command", SutCommand),
        ("event", Event),
    ):
        if key.startswith(prefix):
            return cls
    raise IcdError(f"message type {name!r} is unknown; use manifest, telemetry, command or event")
