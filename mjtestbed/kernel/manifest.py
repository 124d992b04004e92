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
from typing import Any

import msgspec
import numpy as np
from pydantic import BaseModel

from mjtestbed.enums import OperationalStatus
from mjtestbed.icd import SCHEMA_VERSION, EntityKind, EntityState, ScenarioManifest, WorldBounds
from mjtestbed.icd import fast as icd_fast
from mjtestbed.kernel.backends import VehicleState
from mjtestbed.kernel.convoy import FleetStates, heading_deg
from mjtestbed.logistics import LogisticsManager

__all__ = [
    "EntityColumns",
    "entity_columns",
    "fast_manifest",
    "heading_deg",
    "manifest_struct",
    "pydantic_manifest",
]


COLUMN_CHECK_MIN_ENTITIES = 50
"""From this many entities on, :func:`fast_manifest` checks the columns instead of decoding the
entities (on a 2-core VM the checks cost about 0.06 ms plus 0.1 µs an entity; decoding 50
entities costs as much, 100 entities 0.1-0.15 ms, 1000 about 1 ms)."""


@dataclass
class EntityColumns:
    """The manifest's vehicle entities as columns, in manifest order: ids and statuses as
    lists, the numbers as arrays (float64; ammo int64; vectors one row per entity).

    :func:`entity_columns` also keeps the quaternions and headings as the Python values they
    came from (``quat_rows``, ``heading_rows``: a follower's are its trail segment's, one
    tuple and one float per segment, not one per entity), which :meth:`rows` hands out instead
    of converting those arrays again; they equal the arrays' rows. A copy made with
    ``dataclasses.replace`` has none (its arrays may be new), so its rows come from its arrays.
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

    def fields(self) -> dict[str, Any]:
        """The columns by ``EntityState`` field name (what ``icd_fast.items_valid`` checks)."""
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
        quat, heading = self.quat_rows, self.heading_rows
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


def _clamp(v: np.ndarray, lo: float | np.ndarray, hi: float | np.ndarray) -> np.ndarray:
    w = np.where(lo > v, lo, v)  # max(v, lo)
    return np.where(hi < w, hi, w)  # min(w, hi)


def _one(st: VehicleState, b: WorldBounds) -> tuple[Any, ...]:
    p = st.position_m
    pos = (
        min(max(float(p[0]), b.x_min_m), b.x_max_m),
        min(max(float(p[1]), b.y_min_m), b.y_max_m),
        min(max(float(p[2]), b.z_min_m), b.z_max_m),
    )
    return (
        pos,
        st.quat_wxyz,
        st.velocity_mps,
        float(abs(st.speed_mps)),
        float(min(max(st.slope_deg, 0.0), 90.0)),
        heading_deg(st.yaw_rad),
    )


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
    position, quat, velocity = np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3))
    speed, slope, heading = np.empty(n), np.empty(n), np.empty(n)
    for i, eid in enumerate(ids[:n_phys]):
        position[i], quat[i], velocity[i], speed[i], slope[i], heading[i] = _one(
            physical[eid], bounds
        )
    quat_rows = heading_rows = None
    if follow is not None and len(follow):
        trail = states.trail  # type: ignore[union-attr]
        b = bounds
        pos = position[n_phys:]
        pos[:, 0], pos[:, 1], pos[:, 2] = follow.x, follow.y, follow.z
        pos[:] = _clamp(
            pos,
            np.array((b.x_min_m, b.y_min_m, b.z_min_m)),
            np.array((b.x_max_m, b.y_max_m, b.z_max_m)),
        )
        # the quaternion and the heading of each follower's trail segment (made once per
        # segment), as arrays and as the segment's own Python values
        quat[n_phys:], heading[n_phys:] = trail.segment_arrays(follow.seg)
        quats, headings = trail.segment_values(follow.seg)
        quat_rows = [*_tuples(quat[:n_phys]), *quats]
        heading_rows = [*heading[:n_phys].tolist(), *headings]
        velocity[n_phys:, 0] = follow.vx
        velocity[n_phys:, 1] = follow.vy
        velocity[n_phys:, 2] = 0.0
        speed[n_phys:] = np.abs(follow.speed)
        slope[n_phys:] = _clamp(follow.slope, 0.0, 90.0)
    cols = logistics.columns()
    fuel, ammo, status = cols.fuel_pct, cols.ammo, cols.status
    if cols.entity_ids != ids:
        at_id = {eid: i for i, eid in enumerate(cols.entity_ids)}
        order = [at_id[eid] for eid in ids]
        fuel, ammo, status = fuel[order], ammo[order], [status[i] for i in order]
    out = EntityColumns(
        ids=ids,
        position=position,
        quat=quat,
        velocity=velocity,
        fuel=fuel,
        ammo=ammo,
        status=status,
        speed=speed,
        slope=slope,
        heading=heading,
    )
    out.quat_rows, out.heading_rows = quat_rows, heading_rows
    return out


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
    validated where they were built: the columns, by :func:`mjtestbed.icd.fast.items_valid`
    (every per-entity rule, read from the decoder's own struct), then the rest of the message
    from its bytes and every rule across entities (on the columns, with ``extra``'s) by
    :func:`mjtestbed.icd.fast.seal_items`.
    Anything not surely valid is decoded from the very bytes that will be sent, as a receiver
    does (:func:`mjtestbed.icd.fast.seal`), which names the rule. The bytes are the same
    either way.

    Raises:
        mjtestbed.icd.IcdParseError: a value breaks a rule (the reason and field named).
    """
    manifest = manifest_struct(columns, extra, **fields)
    if len(columns.ids) >= COLUMN_CHECK_MIN_ENTITIES and icd_fast.items_valid(
        ScenarioManifest, "entities", columns.fields()
    ):
        every = {  # the columns of the rules across entities, with the extra ones
            "id": [*columns.ids, *(e.id for e in extra)],
            "quat_wxyz": _rows_with(columns.quat, [e.quat_wxyz for e in extra]),
            "position_m": _rows_with(columns.position, [e.position_m for e in extra]),
        }
        return icd_fast.seal_items(manifest, "entities", every)
    return icd_fast.seal(manifest)


def _rows_with(rows: np.ndarray, more: list[tuple[float, ...]]) -> np.ndarray:
    return np.concatenate([rows, np.array(more, dtype=np.float64)]) if more else rows


def manifest_struct(columns: EntityColumns, extra: tuple[EntityState, ...], **fields: Any) -> Any:
    """The fast-codec struct of the manifest, made with its constructors: not validated."""
    entities = list(starmap(icd_fast.struct_type(EntityState), columns.rows()))
    entities += [_struct(e) for e in extra]
    parts = {k: _struct(v) if isinstance(v, BaseModel) else v for k, v in fields.items()}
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
