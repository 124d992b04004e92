"""What a bag is made from: one recorded episode, as columns per vehicle.

The manifests come from the recording's ``world/manifest`` (:func:`mjtestbed.twin.sources.
manifests_from_rrd`), the terrain from its config or logged images
(:func:`mjtestbed.twin.sources.terrain_from_rrd`), each unit's commands from the
``vehicle/command/<entity id>`` scalars (:func:`mjtestbed.recording.recorder.command_path`;
recordings made before they were logged have none).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import msgspec
import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.recording.recorder import TIMELINE, command_path
from mjtestbed.ros2.mapping import STATUS_CODES, GridState, grid_state

__all__ = [
    "Commands",
    "EpisodeSource",
    "VehicleTrack",
    "load_episode",
    "read_scalars",
]

VEHICLE_KINDS = frozenset({"TRACKED_VEHICLE", "WHEELED_VEHICLE"})
"""Entity kinds that get vehicle topics (depots, threats and obstacles do not)."""
_NS = 1_000_000_000


# Only the fields a bag carries, with their types: decoding 6000 manifests of 100 entities
# through the full ICD validation would take longer than the whole export.
class _Entity(msgspec.Struct, gc=False):
    id: str
    kind: str
    position_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    velocity_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fuel_pct: float = 100.0
    ammo: int = 0
    status: Literal["NOMINAL", "CRITICAL", "RESUPPLYING", "DISABLED"] = "NOMINAL"
    speed_mps: float | None = None
    slope_deg: float | None = None


class _Geo(msgspec.Struct, gc=False):
    lat_deg: float
    lon_deg: float
    alt_m: float
    crs: str


class _Manifest(msgspec.Struct, gc=False):
    scenario_id: str
    tick: int
    sim_time_s: float
    entities: list[_Entity]
    geo_origin: _Geo | None = None


@dataclass
class VehicleTrack:
    """One vehicle over the ticks it appears in (arrays share their first axis).

    Attributes:
        entity_id: the testbed id.
        kind: the ICD entity kind.
        index: ``(n,)`` the manifests (positions in the recording) it appears in.
        stamp_ns: ``(n,)`` int64 sim time, ns.
        position_m: ``(n, 3)`` ENU, m.
        quat_wxyz: ``(n, 4)`` body-to-ENU.
        velocity_mps: ``(n, 3)`` ENU, m/s.
        fuel_pct, speed_mps, slope_deg: ``(n,)`` float64 (NaN: not reported).
        ammo: ``(n,)`` int64.
        status_code: ``(n,)`` uint8 (:data:`~mjtestbed.ros2.mapping.STATUS_CODES`).
    """

    entity_id: str
    kind: str
    index: np.ndarray
    stamp_ns: np.ndarray
    position_m: np.ndarray
    quat_wxyz: np.ndarray
    velocity_mps: np.ndarray
    fuel_pct: np.ndarray
    speed_mps: np.ndarray
    slope_deg: np.ndarray
    ammo: np.ndarray
    status_code: np.ndarray


@dataclass
class Commands:
    """The recorded commands of one vehicle: ``(n,)`` stamps (ns) and set-points."""

    stamp_ns: np.ndarray
    forward_mps: np.ndarray
    yaw_rate_rps: np.ndarray


@dataclass
class EpisodeSource:
    """A recorded episode as a bag writer needs it.

    Attributes:
        path: the recording.
        stamps_ns: ``(T,)`` the stamp of every manifest, in tick order.
        vehicles: tracks by entity id, in order of first appearance.
        commands: recorded commands by entity id (every unit's, when recorded).
        grid: the terrain.
        geo: the georeference (``mjtestbed.terrain.geo.GeoReference``) or None.
        geo_note: where the georeference came from, or why there is none.
        info: scenario id, seed, config hash, SUT and backend, as recorded.
        grid_note: how the grid was made from the heightmap.
    """

    path: Path
    stamps_ns: np.ndarray
    vehicles: dict[str, VehicleTrack]
    commands: dict[str, Commands]
    grid: GridState
    geo: object | None
    geo_note: str
    info: dict[str, str] = field(default_factory=dict)
    grid_note: str = ""


def read_scalars(path: str | Path, entity_paths: set[str]) -> dict[str, tuple[np.ndarray, ...]]:
    """``(ticks, values)`` of the Scalars logged at each of ``entity_paths``, in tick order.

    ``ticks`` is ``(n,)`` int64 and ``values`` ``(n, k)`` float64 (``k`` scalars a row).

    (A helper beside :func:`mjtestbed.recording.recorder.read_manifests`; paths absent from the
    recording are absent from the result.)
    """
    from rerun.chunk import RrdReader

    found: dict[str, list[tuple[int, list[float]]]] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        ep = str(chunk.entity_path)
        if ep not in entity_paths:
            continue
        batch = chunk.to_record_batch()
        col = next((n for n in batch.schema.names if n.endswith("Scalars:scalars")), None)
        if col is None or TIMELINE not in batch.schema.names:
            continue
        ticks = batch.column(TIMELINE).to_pylist()
        for t, vals in zip(ticks, batch.column(col).to_pylist(), strict=True):
            if t is not None and vals:
                found.setdefault(ep, []).append((int(t), [float(v) for v in vals]))
    out = {}
    for ep, rows in found.items():
        rows.sort(key=lambda tv: tv[0])
        width = max(len(v) for _, v in rows)
        vals = np.array([v + [np.nan] * (width - len(v)) for _, v in rows], np.float64)
        out[ep] = (np.array([t for t, _ in rows], np.int64), vals)
    return out


def _decode(texts: list[str], path: Path) -> list[_Manifest]:
    dec = msgspec.json.Decoder(_Manifest)
    out = []
    for i, text in enumerate(texts):
        try:
            out.append(dec.decode(text))
        except msgspec.MsgspecError as exc:
            raise ConfigError(f"recording {path}: manifest {i} (world/manifest) {exc}") from None
    return out


def _column(values: list, width: int = 0, dtype: type = float) -> np.ndarray:
    """A numpy column of per-entity values (``width`` > 0: tuples of that length)."""
    if not width:
        return np.fromiter(values, dtype, len(values))
    flat = np.fromiter(itertools.chain.from_iterable(values), dtype, width * len(values))
    return flat.reshape(-1, width)


def _tracks(manifests: list[_Manifest], stamps: np.ndarray) -> dict[str, VehicleTrack]:
    """Every vehicle's columns: all entities of all manifests at once, then split by id."""
    ents = [e for m in manifests for e in m.entities if e.kind in VEHICLE_KINDS]
    if not ents:
        return {}
    where = np.repeat(
        np.arange(len(manifests)),
        [sum(e.kind in VEHICLE_KINDS for e in m.entities) for m in manifests],
    )
    nan = float("nan")
    codes = {s.value: c for s, c in STATUS_CODES.items()}
    cols = {
        "position_m": _column([e.position_m for e in ents], 3),
        "quat_wxyz": _column([e.quat_wxyz for e in ents], 4),
        "velocity_mps": _column([e.velocity_mps for e in ents], 3),
        "fuel_pct": _column([e.fuel_pct for e in ents]),
        "speed_mps": _column([nan if e.speed_mps is None else e.speed_mps for e in ents]),
        "slope_deg": _column([nan if e.slope_deg is None else e.slope_deg for e in ents]),
        "ammo": _column([e.ammo for e in ents], dtype=np.int64),
        "status_code": _column([codes[e.status] for e in ents], dtype=np.uint8),
    }
    ids = [e.id for e in ents]
    first: dict[str, int] = {}
    for i, eid in enumerate(ids):
        first.setdefault(eid, i)
    order_ids = sorted(first, key=first.__getitem__)  # order of first appearance
    code = {eid: n for n, eid in enumerate(order_ids)}
    of = np.fromiter((code[eid] for eid in ids), np.int64, len(ids))
    order = np.argsort(of, kind="stable")
    bounds = np.searchsorted(of[order], np.arange(len(order_ids) + 1))
    tracks = {}
    for n, eid in enumerate(order_ids):
        sel = order[bounds[n] : bounds[n + 1]]
        index = where[sel]
        if np.any(np.diff(index) == 0):
            raise ConfigError(f"entity {eid!r} appears twice in one manifest")
        tracks[eid] = VehicleTrack(
            entity_id=eid,
            kind=ents[sel[0]].kind,
            index=index,
            stamp_ns=stamps[index],
            **{name: col[sel] for name, col in cols.items()},
        )
    return tracks


def _grid(terrain: object) -> tuple[GridState, str]:
    """The terrain grid of a recording (classified here if the recording logged no classes)."""
    hm, classes = terrain.heightmap, terrain.classes  # type: ignore[attr-defined]
    if classes is None:
        from mjtestbed.terrain.analysis import analyze

        classes = analyze(hm).classes
    return grid_state(hm, classes)


def _georeference(config_text: str | None, hm: object, first: _Manifest) -> tuple[object, str]:
    """The recording's georeference, or None and why: a manifest's ``geo_origin`` first, then
    the DEM's CRS or ``[terrain.geo]`` origin of the config."""
    from mjtestbed.terrain.geo import GeoReference, georeference_for

    if first.geo_origin is not None:
        g = first.geo_origin
        return GeoReference(g.crs, g.alt_m, source="manifest"), "the manifests' geo_origin"
    if config_text:
        from mjtestbed.kernel.config import parse_config

        try:
            cfg = parse_config(json.loads(config_text), source="episode/config")
            geo = georeference_for(hm, cfg.terrain.geo)  # type: ignore[arg-type]
        except (ConfigError, ValueError) as exc:
            return None, f"no georeference: the recorded config does not give one ({exc})"
        if geo.source != "default":
            return geo, f"the terrain ({geo.source}: {geo.crs})"
    return None, (
        "no georeference: the terrain has no CRS and the config no [terrain.geo] origin, "
        "so the bag has no NavSatFix topics"
    )


def load_episode(path: str | Path) -> EpisodeSource:
    """Read a recorded episode (``mjtestbed episode run --record``).

    Raises:
        ConfigError: no such file, not a readable recording, no manifests, a manifest that
            does not decode, or ticks out of order.
    """
    from mjtestbed.twin.sources import episode_documents, manifests_from_rrd, terrain_from_rrd

    p = Path(path)
    texts = manifests_from_rrd(p)  # ConfigError for a missing or unreadable file
    if not texts:
        raise ConfigError(f"recording {p} holds no manifests at world/manifest")
    manifests = _decode(texts, p)
    ticks = np.array([m.tick for m in manifests], np.int64)
    if np.any(np.diff(ticks) <= 0):
        raise ConfigError(f"recording {p}: the manifests' ticks are not strictly increasing")
    stamps = np.rint(np.array([m.sim_time_s for m in manifests]) * _NS).astype(np.int64)
    docs = episode_documents(p)
    terrain = terrain_from_rrd(p)
    grid, grid_note = _grid(terrain)
    geo, geo_note = _georeference(docs.get("/episode/config"), terrain.heightmap, manifests[0])
    info = {}
    if docs.get("/episode/seed"):
        seed_doc = json.loads(docs["/episode/seed"])
        info = {k: str(v) for k, v in sorted(seed_doc.items())}
    vehicles = _tracks(manifests, stamps)
    paths = {f"/{command_path(eid)}": eid for eid in vehicles}
    commands = {}
    for ep, (t_cmd, vals) in read_scalars(p, set(paths)).items():
        if vals.shape[1] < 2:
            continue
        # the command of tick k was given on seeing tick k - 1: it is stamped there
        at = np.searchsorted(ticks, t_cmd - 1)
        ok = (at < len(ticks)) & (ticks[np.minimum(at, len(ticks) - 1)] == t_cmd - 1)
        commands[paths[ep]] = Commands(stamps[at[ok]], vals[ok, 0], vals[ok, 1])
    return EpisodeSource(
        path=p,
        stamps_ns=stamps,
        vehicles=vehicles,
        commands=commands,
        grid=grid,
        geo=geo,
        geo_note=geo_note,
        info={"scenario_id": manifests[0].scenario_id, **info},
        grid_note=grid_note,
    )
