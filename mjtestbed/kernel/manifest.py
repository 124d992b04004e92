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
* :func:`fast_manifest`: the :mod:`mjtestbed.icd_fast` struct and its wire bytes, validated
  by decoding the very bytes that will be sent, as a receiver does (live SIL sessions).

Both give the same message: ``fast.to_model() == pydantic``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np
from pydantic import BaseModel

from mjtestbed import icd_fast
from mjtestbed.enums import OperationalStatus
from mjtestbed.icd import SCHEMA_VERSION, EntityKind, EntityState, ScenarioManifest, WorldBounds
from mjtestbed.kernel.backends import VehicleState
from mjtestbed.kernel.convoy import FleetStates
from mjtestbed.logistics import LogisticsManager

__all__ = ["EntityColumns", "entity_columns", "fast_manifest", "heading_deg", "pydantic_manifest"]


def heading_deg(yaw_rad: float) -> float:
    """Compass heading of a yaw (0 = east, counter-clockwise), degrees clockwise from north."""
    return float((90.0 - math.degrees(yaw_rad)) % 360.0) % 360.0


@dataclass
class EntityColumns:
    """The manifest's vehicle entities as columns (Python values, manifest order)."""

    ids: list[str]
    position: list[tuple[float, float, float]]
    quat: list[tuple[float, float, float, float]]
    velocity: list[tuple[float, float, float]]
    fuel: list[float]
    ammo: list[int]
    status: list[OperationalStatus]
    speed: list[float]
    slope: list[float]
    heading: list[float]

    def dicts(self) -> list[dict[str, Any]]:
        """One ``EntityState`` field dict per entity."""
        kind = EntityKind.TRACKED_VEHICLE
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
            for eid, p, q, v, f, a, s, sp, sl, h in zip(
                self.ids,
                self.position,
                self.quat,
                self.velocity,
                self.fuel,
                self.ammo,
                self.status,
                self.speed,
                self.slope,
                self.heading,
                strict=True,
            )
        ]


def _clamp(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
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
    n_phys = len(ids) - (len(follow) if follow is not None else 0)
    rows = [_one(physical[eid], bounds) for eid in ids[:n_phys]]
    position = [r[0] for r in rows]
    quat = [r[1] for r in rows]
    velocity = [r[2] for r in rows]
    speed = [r[3] for r in rows]
    slope = [r[4] for r in rows]
    heading = [r[5] for r in rows]
    if follow is not None and len(follow):
        trail = states.trail  # type: ignore[union-attr]
        b = bounds
        xs = _clamp(follow.x, b.x_min_m, b.x_max_m).tolist()
        ys = _clamp(follow.y, b.y_min_m, b.y_max_m).tolist()
        zs = _clamp(follow.z, b.z_min_m, b.z_max_m).tolist()
        position += zip(xs, ys, zs, strict=True)
        seg = follow.seg.tolist()
        quats = trail.segment_quat
        quat += [quats[j] for j in seg]
        velocity += zip(follow.vx.tolist(), follow.vy.tolist(), [0.0] * len(seg), strict=True)
        speed += np.abs(follow.speed).tolist()
        slope += _clamp(follow.slope, 0.0, 90.0).tolist()
        yaw = trail.segment_quat_yaw
        per_seg = {j: heading_deg(yaw[j]) for j in set(seg)}
        heading += [per_seg[j] for j in seg]
    cols = logistics.columns()
    if cols.entity_ids == ids:
        fuel, ammo, status = cols.fuel_pct, cols.ammo, cols.status
    else:
        at = {eid: i for i, eid in enumerate(cols.entity_ids)}
        order = [at[eid] for eid in ids]
        fuel = [cols.fuel_pct[i] for i in order]
        ammo = [cols.ammo[i] for i in order]
        status = [cols.status[i] for i in order]
    return EntityColumns(
        ids=ids,
        position=position,
        quat=quat,
        velocity=velocity,
        fuel=[float(f) for f in fuel],
        ammo=[int(a) for a in ammo],
        status=list(status),
        speed=speed,
        slope=slope,
        heading=heading,
    )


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

    The struct is made with its constructors (no checks), encoded, and the bytes are decoded
    and checked by :func:`mjtestbed.icd_fast.decode` with every rule of the models: what is
    returned (and sent) is what passed, exactly as a receiver sees it.

    Raises:
        mjtestbed.icd.IcdParseError: a value breaks a rule (the reason and field named).
    """
    ent = icd_fast.struct_type(EntityState)
    kind = EntityKind.TRACKED_VEHICLE
    entities = [
        ent(
            id=eid,
            kind=kind,
            position_m=p,
            quat_wxyz=q,
            velocity_mps=v,
            fuel_pct=f,
            ammo=a,
            status=s,
            speed_mps=sp,
            slope_deg=sl,
            heading_deg=h,
        )
        for eid, p, q, v, f, a, s, sp, sl, h in zip(
            columns.ids,
            columns.position,
            columns.quat,
            columns.velocity,
            columns.fuel,
            columns.ammo,
            columns.status,
            columns.speed,
            columns.slope,
            columns.heading,
            strict=True,
        )
    ]
    entities += [_struct(e) for e in extra]
    parts = {k: _struct(v) if isinstance(v, BaseModel) else v for k, v in fields.items()}
    manifest = icd_fast.struct_type(ScenarioManifest)(
        schema_version=SCHEMA_VERSION, entities=tuple(entities), **parts
    )
    return icd_fast.seal(manifest)


def _struct(model: BaseModel) -> Any:
    """The fast-codec struct of a part (checked when the whole manifest is sealed)."""
    return msgspec.convert(model.model_dump(), icd_fast.struct_type(type(model)), strict=True)
