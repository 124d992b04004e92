"""The manifest of a tick, built from the entities' states and logistics as columns.

:func:`entity_columns` turns the tick's :class:`~mjtestbed.kernel.backends.VehicleState` per
entity and the :class:`~mjtestbed.logistics.LogisticsManager`'s state into the manifest's
entity fields, with the kernel's rules (positions clamped to the world bounds, slope to
[0, 90], heading from the yaw). The kinematic followers of a
:class:`~mjtestbed.kernel.convoy.FleetStates` are done at once with numpy (the same IEEE
operations as one at a time, so the same bits; trigonometry once per trail segment).

Two ways to a validated manifest from the columns:

* :func:`pydantic_manifest`: the :class:`~mjtestbed.icd.ScenarioManifest` model, its entities
  validated in one batch from plain dicts (episodes, recordings, the SUT);
* :func:`fast_manifest`: the :mod:`mjtestbed.icd.fast` struct and its wire bytes, its entities
  validated as columns by the decoder's own rules, the rest from the bytes that will be sent
  (live SIL sessions).

Both give the same message: ``fast.to_model() == pydantic``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from itertools import repeat, starmap
from operator import is_
from typing import Any

import msgspec
import msgspec.inspect
import numpy as np
from pydantic import BaseModel

from mjtestbed.enums import OperationalStatus
from mjtestbed.icd import SCHEMA_VERSION, EntityKind, EntityState, ScenarioManifest, WorldBounds
from mjtestbed.icd import fast as icd_fast
from mjtestbed.kernel.backends import VehicleState, state_rows
from mjtestbed.kernel.compiled import follower_block, physical_block
from mjtestbed.kernel.convoy import FleetStates
from mjtestbed.logistics import LogisticsManager

__all__ = [
    "EntityColumns",
    "entity_columns",
    "fast_manifest",
    "manifest_struct",
    "pydantic_manifest",
]


BLOCK_ROWS = (
    "position_m",
    "quat_wxyz",
    "velocity_mps",
    "fuel_pct",
    "speed_mps",
    "slope_deg",
    "heading_deg",
)
"""The float fields of :attr:`EntityColumns.block`, in its row order: 14 rows (x, y, z; w, x,
y, z; vx, vy, vz; fuel, speed, slope, heading), one column per entity."""

COLUMN_CHECK_MIN_ENTITIES = 50
"""From this many entities on, :func:`fast_manifest` checks the columns instead of decoding the
entities (on a 2-core VM the checks cost about 0.06 ms plus 0.1 µs an entity; decoding 50
entities costs as much, 100 entities 0.1-0.15 ms, 1000 about 1 ms)."""


@dataclass
class EntityColumns:
    """The manifest's vehicle entities as columns, in manifest order: ids and statuses as
    lists, the numbers as arrays (float64; ammo int64; vectors one row per entity).

    :func:`entity_columns` makes the float arrays as views of one array, ``block``: a row per
    float (:data:`BLOCK_ROWS`), a column per entity; its rules are checked on it at once and its
    rows converted at once. It also keeps the quaternions and headings as the Python values
    they came from (``quat_rows``, ``heading_rows``: a follower's are its trail segment's, one
    tuple and one float per segment, not one per entity), and the positions and slopes
    (``position_rows``, ``slope_rows``: the followers' those of the last columns while their
    places are the same arrays; ``velocity_rows``, ``speed_rows`` too while they all stand),
    which :meth:`rows` hands out instead of converting those arrays again; they equal the
    arrays' rows. A copy made with ``dataclasses.replace`` has
    none of these (its arrays may be new), so its rows come from its arrays.
    """

    ids: list[str]
    position: np.ndarray
    quat: np.ndarray
    velocity: np.ndarray
    fuel: np.ndarray
    ammo: np.ndarray
    status: list[OperationalStatus]
    speed: np.ndarray
    slope: np.ndarray
    heading: np.ndarray
    quat_rows: list[tuple[float, ...]] | None = field(default=None, init=False, repr=False)
    heading_rows: list[float] | None = field(default=None, init=False, repr=False)
    block: np.ndarray | None = field(default=None, init=False, repr=False)
    position_rows: list[tuple[float, ...]] | None = field(default=None, init=False, repr=False)
    slope_rows: list[float] | None = field(default=None, init=False, repr=False)
    velocity_rows: list[tuple[float, ...]] | None = field(default=None, init=False, repr=False)
    speed_rows: list[float] | None = field(default=None, init=False, repr=False)

    def fields(self) -> dict[Any, Any]:
        """The columns by ``EntityState`` field name (what ``icd_fast.items_valid`` checks); the
        float fields as ``block`` under the tuple of their names, where there is one."""
        if self.block is not None:
            return {
                "id": self.ids,
                "kind": (EntityKind.TRACKED_VEHICLE,),
                BLOCK_ROWS: self.block,
                "ammo": self.ammo,
                "status": self.status,
            }
        return {
            "id": self.ids,
            "kind": (EntityKind.TRACKED_VEHICLE,),
            "position_m": self.position,
            "quat_wxyz": self.quat,
            "velocity_mps": self.velocity,
            "fuel_pct": self.fuel,
            "ammo": self.ammo,
            "status": self.status,
            "speed_mps": self.speed,
            "slope_deg": self.slope,
            "heading_deg": self.heading,
        }

    def rows(self) -> Iterator[tuple[Any, ...]]:
        """Per entity, its Python values in ``EntityState`` field order: id, kind, position,
        quat, velocity (tuples), fuel, ammo, status, speed, slope, heading."""
        quat, heading, block = self.quat_rows, self.heading_rows, self.block
        if block is not None:  # its rows at once (the same values as the arrays' rows)
            n = len(self.ids)
            position, slope = self.position_rows, self.slope_rows
            velocity, speed = self.velocity_rows, self.speed_rows
            return zip(
                self.ids,
                repeat(EntityKind.TRACKED_VEHICLE, n),
                zip(*block[0:3].tolist(), strict=True) if position is None else position,
                zip(*block[3:7].tolist(), strict=True) if quat is None else quat,
                zip(*block[7:10].tolist(), strict=True) if velocity is None else velocity,
                block[10].tolist(),
                self.ammo.tolist(),
                self.status,
                block[11].tolist() if speed is None else speed,
                block[12].tolist() if slope is None else slope,
                block[13].tolist() if heading is None else heading,
                strict=True,
            )
        return zip(
            self.ids,
            repeat(EntityKind.TRACKED_VEHICLE, len(self.ids)),
            _tuples(self.position),
            _tuples(self.quat) if quat is None else quat,
            _tuples(self.velocity),
            self.fuel.tolist(),
            self.ammo.tolist(),
            self.status,
            self.speed.tolist(),
            self.slope.tolist(),
            self.heading.tolist() if heading is None else heading,
            strict=True,
        )

    def dicts(self) -> list[dict[str, Any]]:
        """One ``EntityState`` field dict per entity."""
        return [
            {
                "id": eid,
                "kind": kind,
                "position_m": p,
                "quat_wxyz": q,
                "velocity_mps": v,
                "fuel_pct": f,
                "ammo": a,
                "status": s,
                "speed_mps": sp,
                "slope_deg": sl,
                "heading_deg": h,
            }
            for eid, kind, p, q, v, f, a, s, sp, sl, h in self.rows()
        ]


def _tuples(rows: np.ndarray) -> Iterator[tuple[float, ...]]:
    return zip(*rows.T.tolist(), strict=True)  # one tuple of Python floats per row


def entity_columns(
    states: Mapping[str, VehicleState], logistics: LogisticsManager, bounds: WorldBounds
) -> EntityColumns:
    """The manifest fields of every entity in ``states`` (in its order).

    Positions are clamped to ``bounds`` so that a vehicle that just drove off the map (an
    IMMOBILIZED end) still gives a valid manifest; inside the map this is the identity.
    """
    ids = list(states)
    physical = states.physical if isinstance(states, FleetStates) else states
    follow = states.columns if isinstance(states, FleetStates) else None
    n = len(ids)
    n_phys = n - (len(follow) if follow is not None else 0)
    block = np.empty((14, n))  # the rows of BLOCK_ROWS: 3 + 4 + 3 + 1 + 1 + 1 + 1
    rows = states.rows if isinstance(states, FleetStates) else None
    if rows is None:
        rows = state_rows([physical[eid] for eid in ids[:n_phys]])
    lo, hi = _bounds_columns(bounds)
    # the vehicles' rows at once (compiled): positions clamped to the world, |speed|, the slope
    # clamped to [0, 90], the heading from the quaternion
    physical_block(block, rows, lo, hi)
    quat_rows = heading_rows = position_rows = slope_rows = velocity_rows = speed_rows = None
    if follow is not None and len(follow):
        trail = states.trail  # type: ignore[union-attr]
        p = n_phys
        quat_table, heading_table = trail.segment_tables()
        # the followers' rows at once (compiled): positions clamped to the world, the
        # quaternion and heading of each one's trail segment (made once per segment), ...
        follower_block(
            block,
            p,
            follow.x,
            follow.y,
            follow.z,
            follow.seg,
            quat_table,
            heading_table,
            follow.vx,
            follow.vy,
            follow.speed,
            follow.slope,
            lo,
            hi,
        )
        # ... and the segments' quaternions and headings as their own Python values
        quats, headings = trail.segment_values(follow.seg)
        quat_rows = [*zip(*block[3:7, :p].tolist(), strict=True), *quats]
        heading_rows = [*block[13, :p].tolist(), *headings]
        # the followers' positions and slopes as Python values: the last columns' while the
        # followers' places are the same arrays (the trail did not grow) in the same world;
        # their velocities (0 times the segment's cos and sin, and 0) and speeds too while
        # they all stand (none stopped: a stopped one's columns are new arrays every tick)
        places = (follow.x, follow.y, follow.z, follow.slope, lo, hi)
        last = _LAST_PLACES
        if last[0] is None or not all(map(is_, last[0], places)):
            last[:] = (
                places,
                list(zip(*block[0:3, p:].tolist(), strict=True)),
                block[12, p:].tolist(),
                None,
                None,
            )
        position_rows = [*zip(*block[0:3, :p].tolist(), strict=True), *last[1]]
        slope_rows = [*block[12, :p].tolist(), *last[2]]
        if not np.logical_or.reduce(follow.speed):  # every follower stands
            if last[3] is None:
                last[3] = list(zip(*block[7:10, p:].tolist(), strict=True))
                last[4] = block[11, p:].tolist()
            velocity_rows = [*zip(*block[7:10, :p].tolist(), strict=True), *last[3]]
            speed_rows = [*block[11, :p].tolist(), *last[4]]
    cols = logistics.columns()
    fuel, ammo, status = cols.fuel_pct, cols.ammo, cols.status
    if cols.entity_ids != ids:
        at_id = {eid: i for i, eid in enumerate(cols.entity_ids)}
        order = [at_id[eid] for eid in ids]
        fuel, ammo, status = fuel[order], ammo[order], [status[i] for i in order]
    block[10] = fuel
    out = EntityColumns(
        ids=ids,
        position=block[0:3].T,
        quat=block[3:7].T,
        velocity=block[7:10].T,
        fuel=block[10],
        ammo=ammo,
        status=status,
        speed=block[11],
        slope=block[12],
        heading=block[13],
    )
    out.quat_rows, out.heading_rows, out.block = quat_rows, heading_rows, block
    out.position_rows, out.slope_rows = position_rows, slope_rows
    out.velocity_rows, out.speed_rows = velocity_rows, speed_rows
    return out


_LAST_PLACES: list[Any] = [None, None, None, None, None]
"""The followers' places (their x, y, z and slope arrays and the world's bounds) of the last
columns, and their positions and slopes as Python values (made again once any differs), then
their velocities and speeds standing there (None until they stood)."""

_LAST_BOUNDS: list[Any] = [None, None, None]


def _bounds_columns(b: WorldBounds) -> tuple[np.ndarray, np.ndarray]:
    """The world's smallest and largest x, y, z as arrays (those of the last bounds kept for
    the same, frozen, instance: a kernel's)."""
    if _LAST_BOUNDS[0] is not b:
        lo = np.array((b.x_min_m, b.y_min_m, b.z_min_m))
        hi = np.array((b.x_max_m, b.y_max_m, b.z_max_m))
        _LAST_BOUNDS[:] = b, lo, hi
    return _LAST_BOUNDS[1], _LAST_BOUNDS[2]


def pydantic_manifest(
    columns: EntityColumns, extra: tuple[EntityState, ...], **fields: Any
) -> ScenarioManifest:
    """The validated :class:`ScenarioManifest` (unbounded) of the columns, then ``extra``."""
    entities = (*columns.dicts(), *(e.model_dump() for e in extra))
    return ScenarioManifest.unbounded(entities=entities, **fields)


def fast_manifest(
    columns: EntityColumns, extra: tuple[EntityState, ...], **fields: Any
) -> tuple[Any, bytes]:
    """The validated fast-codec struct of the same manifest, and its wire bytes.

    The struct is made with its constructors (no checks) and encoded. Its entities are
    validated where they were built, by :func:`mjtestbed.icd.fast.seal_columns`: the columns
    by every per-entity rule (read from the decoder's own struct; the floats of ``block`` at
    once), every rule across entities on the columns (reusing the bounds just found) and on
    ``extra``'s, then the rest of the message from its bytes.
    Anything not surely valid is decoded from the very bytes that will be sent, as a receiver
    does (:func:`mjtestbed.icd.fast.seal`), which names the rule. The bytes are the same
    either way.

    Raises:
        mjtestbed.icd.IcdParseError: a value breaks a rule (the reason and field named).
    """
    manifest = manifest_struct(columns, extra, **fields)
    if len(columns.ids) >= COLUMN_CHECK_MIN_ENTITIES:
        return icd_fast.seal_columns(manifest, "entities", columns.fields())
    return icd_fast.seal(manifest)


def manifest_struct(columns: EntityColumns, extra: tuple[EntityState, ...], **fields: Any) -> Any:
    """The fast-codec struct of the manifest, made with its constructors: not validated."""
    entities = list(starmap(icd_fast.struct_type(EntityState), columns.rows()))
    entities += [_struct(e) for e in extra]
    parts = {k: _part(v) if isinstance(v, BaseModel) else v for k, v in fields.items()}
    return icd_fast.struct_type(ScenarioManifest)(
        schema_version=SCHEMA_VERSION, entities=tuple(entities), **parts
    )


_LAST_PART: dict[type[BaseModel], tuple[BaseModel, Any]] = {}


def _struct(model: BaseModel) -> Any:
    """The fast-codec struct of a part (checked when the whole manifest is sealed). The last of
    each type is kept for the same (frozen) instance: a kernel's world bounds and goal."""
    last = _LAST_PART.get(type(model))
    if last is not None and last[0] is model:
        return last[1]
    made = msgspec.convert(model.model_dump(), icd_fast.struct_type(type(model)), strict=True)
    _LAST_PART[type(model)] = (model, made)
    return made


_DIRECT: dict[type[BaseModel], bool] = {}


def _part(model: BaseModel) -> Any:
    """The fast-codec struct of a field of the manifest other than its entities (validated with
    the rest of the message, from its bytes, when the manifest is sealed).

    A flat part whose every default is None (an environment: made anew every tick) is made
    with the struct's constructor from its values, without converting a dump of it: the same
    struct (no value of it can stand for a default by identity, which the encoder would leave
    out). Any other part as :func:`_struct` (the last of each type is kept for the same,
    frozen, instance either way).
    """
    cls = type(model)
    direct = _DIRECT.get(cls)
    if direct is None:
        direct = _DIRECT[cls] = _flat_none_defaults(icd_fast.struct_type(cls))
    last = _LAST_PART.get(cls)
    if not direct or (last is not None and last[0] is model):
        return _struct(model)
    made = icd_fast.struct_type(cls)(**model.__dict__)
    _LAST_PART[cls] = (model, made)
    return made


def _flat_none_defaults(struct: type) -> bool:
    """Whether no field of ``struct`` holds a struct and every field's default is None."""
    mi = msgspec.inspect
    for f in mi.type_info(struct).fields:  # type: ignore[union-attr]
        types = f.type.types if isinstance(f.type, mi.UnionType) else (f.type,)
        if any(
            not isinstance(t, mi.FloatType | mi.IntType | mi.StrType | mi.EnumType | mi.NoneType)
            for t in types
        ):
            return False
        if not f.required and f.default is not None:
            return False
    return True
