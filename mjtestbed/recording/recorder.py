"""rerun recordings of supply-run episodes (``.rrd`` files or a live stream to a viewer).

Same-seed recordings compare equal (``rerun rrd compare``). The recorder knows nothing of the
kernel: it is handed a :class:`RecordingScene` (plain data: the terrain, the start and goal, the
route, the config text) and, each tick, a :class:`TickLike` (the manifest and the telemetry);
``mjtestbed.kernel.record`` builds both from a kernel.

Entity paths (timeline ``tick``, sequence; and ``sim_time``, duration):

* static: ``episode/config`` (TOML-equivalent JSON), ``episode/seed``, ``world/terrain``
  (Mesh3D coloured by class), ``map/elevation`` (DepthImage), ``map/classes``
  (SegmentationImage with an AnnotationContext naming the classes), ``world/start``,
  ``world/goal``, ``world/route/0`` (the SUT's planned route), and for each vehicle ``i``
  ``world/vehicle/i/hull`` (a solid Boxes3D of the hull's real size, in the vehicle's colour);
* per tick: ``world/manifest`` (the manifest JSON as ``TextDocument``,
  ``media_type="application/json"``: the twin reads manifests back from here),
  ``world/vehicle/i`` (Transform3D, quaternion **xyzw**: the box follows it, oriented),
  ``world/trail/i`` (LineStrips3D: the segment driven this tick, in the vehicle's colour; the
  3-D view shows every segment up to the time cursor, so each vehicle's trail grows as the
  episode plays), ``vehicle/0/{fuel_pct,slope_deg,speed_mps,slip_left,slip_right}``
  (Scalars), ``vehicle/command/<entity id>`` (each unit's command of the tick: Scalars
  ``[forward_mps, yaw_rate_rps]``, see :func:`command_path`), ``log/events`` and
  ``log/service`` (TextLog); in a rendezvous episode also ``world/supply_depot/<id>`` and
  ``world/threat/<id>`` (markers), ``supply/<id>/stock_pct`` (each depot's stock),
  ``world/supply_route/<id>`` (each tanker's route, when it changes), ``map/exposure`` (the
  cells a threat sees, when the threats change) and ``supply/<id>/exposure_s`` (each vehicle's
  time seen by a threat);
* at the end: ``episode/summary``, the last entry: a recording without it is incomplete (the
  run was interrupted), and ``mjtestbed replay --check`` says so.

The recording is named ``"<scenario_id>, seed <seed>"`` (what the viewer lists it as).

No wall-clock time enters the data: the recording id derives from the config hash and seed,
``log_time``/``log_tick`` are off and recording properties (start time) are not sent.

Every recording carries a default blueprint (:func:`default_blueprint`): a 3-D view whose camera
frames the terrain and the start, the map, the vehicle's signals and the logs. (The blueprint is
a separate store with its own random id; ``rerun rrd compare`` compares the recording.)
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mjtestbed.enums import TerrainClass

APP_ID = "mjtestbed"
TIMELINE = "tick"
MANIFEST_PATH = "world/manifest"
SUMMARY_PATH = "episode/summary"
"""Where the episode summary is logged, after the last tick: the mark of a complete recording."""
VIEW_3D = "3-D"
"""Name of the default blueprint's 3-D view (the browser test finds it by this name)."""
VIEW_MAP = "map"
"""Name of the default blueprint's map view (elevation with the terrain classes over it)."""
HULL_HALF_SIZES_M = (2.43, 1.345, 0.7)
"""Half sizes of the box drawn for each vehicle: the hull geom of
``models/tracked_vehicle/vehicle.xml`` (4.86 m × 2.69 m × 1.4 m)."""
HULL_CENTER_M = (0.0, 0.0, 0.845)
"""Centre of that box in the vehicle's frame (the geom's ``pos``), m."""
ROUTE_COLOR = (80, 200, 255)
"""The planned route's colour (light blue)."""
TRAIL_WIDTH_UI = 3.0
"""Half width of a drawn trail in screen points (rerun reads a negative radius so): a trail
stays visible however far the camera is."""
TRAIL_LIFT_M = HULL_CENTER_M[2]
"""A trail runs this far above the vehicle's reference point (the hull's centre height), so it
is drawn above the planned route (0.5 m above the ground) that it follows."""
VEHICLE_COLORS: tuple[tuple[int, int, int], ...] = (
    (255, 120, 40),  # orange: the lead (vehicle-0)
    (60, 200, 255),  # sky blue
    (230, 60, 230),  # magenta
    (250, 250, 250),  # white
    (150, 90, 255),  # violet
    (255, 150, 190),  # pink
    (120, 255, 200),  # mint
    (140, 90, 40),  # brown
)
"""Each vehicle's colour (its box and trail), by index; none is a terrain class colour."""


def vehicle_color(index: int) -> tuple[int, int, int]:
    """The colour of vehicle ``index`` (the palette repeats after 8)."""
    return VEHICLE_COLORS[index % len(VEHICLE_COLORS)]


CLASS_COLORS: dict[TerrainClass, tuple[int, int, int]] = {
    TerrainClass.NO_GO: (200, 40, 40),
    TerrainClass.KEY_TERRAIN: (230, 190, 40),
    TerrainClass.MOBILITY_CORRIDOR: (70, 150, 70),
}
_CLASS_OFFSET = 1  # segmentation class ids: 0 is "no class" in rerun, so code + 1


SUPPLY_MARKERS: dict[str, tuple[tuple[int, int, int], float]] = {
    "SUPPLY_DEPOT": ((60, 150, 255), 2.5),
    "THREAT": ((230, 40, 40), 2.0),
}
"""Colour and radius (m) of the markers of depots and threats (``world/supply_depot/<id>``,
``world/threat/<id>``)."""

SUPPLY_ROUTE_COLOR = (255, 150, 30)
"""Colour of the tankers' routes (``world/supply_route/<id>``)."""
EXPOSURE_COLOR = (230, 40, 40, 110)
"""Colour of the cells a threat sees on the map (``map/exposure``)."""


def command_path(entity_id: str) -> str:
    """Where a vehicle's commands are logged: ``vehicle/command/<entity id>`` (the id escaped;
    under the recording's ``vehicle`` root, beside the first vehicle's scalars)."""
    return f"vehicle/command/{rr.escape_entity_path_part(entity_id)}"


def deterministic_batcher() -> rr.ChunkBatcherConfig:
    """A chunk batcher that flushes on row and byte counts only, never on elapsed time.

    The default batcher also flushes every few milliseconds, so chunk boundaries (and what
    ``rerun rrd compare`` sees) would depend on how fast the episode ran.
    """
    return rr.ChunkBatcherConfig(
        flush_tick=timedelta(days=365), flush_num_bytes=8 * 1024 * 1024, flush_num_rows=4096
    )


def recording_id(scenario_id: str, config_hash: str, seed: int) -> str:
    """The deterministic recording id of an episode."""
    return f"{scenario_id}-{config_hash}-{seed}"


def terrain_mesh(
    elevation_m: np.ndarray, classes: np.ndarray, origin_m: tuple[float, float], cell_m: tuple
) -> rr.Mesh3D:
    """A Mesh3D of a ``(rows, cols)`` grid (row 0 north), vertex-coloured by terrain class."""
    rows, cols = elevation_m.shape
    dx, dy = cell_m
    cc, rr_ = np.meshgrid(np.arange(cols), np.arange(rows))
    x = origin_m[0] + cc * dx
    y = origin_m[1] + (rows - 1 - rr_) * dy
    verts = np.column_stack([x.ravel(), y.ravel(), elevation_m.ravel()]).astype(np.float32)
    idx = np.arange(rows * cols, dtype=np.uint32).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    # Counter-clockwise seen from above (+z): row index grows southward.
    tris = np.concatenate([np.column_stack([a, c, b]), np.column_stack([b, c, d])])
    lut = np.zeros((3, 3), np.uint8)
    for cls, rgb in CLASS_COLORS.items():
        lut[int(cls)] = rgb
    return rr.Mesh3D(
        vertex_positions=verts, triangle_indices=tris, vertex_colors=lut[classes.ravel()]
    )


class PoseLike(Protocol):
    """The telemetry of one vehicle the recorder logs (a backend ``VehicleState`` has it)."""

    position_m: Sequence[float]
    quat_wxyz: Sequence[float]
    slope_deg: float
    speed_mps: float
    slip_left: float
    slip_right: float


class TickLike(Protocol):
    """What the recorder logs of one tick (the kernel's ``TickRecord`` has it).

    ``manifest`` needs ``entities`` (each with ``id`` and ``fuel_pct``), and ``to_json()``
    unless its JSON text is passed beside it;
    ``events`` are trigger records (``event_type``, ``event_id``, ``event_tick``, ``result``,
    ``detail``) and ``services`` logistics log entries (``kind``, ``entity_id``, ``reason``,
    ``outcome``).
    """

    tick: int
    manifest: Any
    states: Mapping[str, PoseLike]
    events: Sequence[Any]
    services: Sequence[Any]


@dataclass(frozen=True)
class RecordingScene:
    """Everything static a recording shows, as plain data.

    Attributes:
        scenario_id: scenario id (part of the recording id).
        config_hash: SHA-256 prefix of the canonical config JSON.
        seed: episode seed.
        config_json: the episode config as JSON text (logged at ``episode/config``).
        seed_json: seed, config hash, terrain seed, SUT and backend as JSON text.
        dt_s: control tick, s (the ``sim_time`` timeline).
        elevation_m: ``(rows, cols)`` float elevation in metres, row 0 north.
        classes: ``(rows, cols)`` uint8 terrain classes (:class:`TerrainClass` codes).
        origin_m: world ``(x, y)`` of the south-west sample, m.
        cell_size_m: ``(dx, dy)`` sample spacing, m.
        start_xyz: where the start marker is drawn (world, m).
        goal_xyz: where the goal marker is drawn (world, m).
        goal_radius_m: goal radius, m (the goal marker's radius).
        route_xyz: ``(n, 3)`` the SUT's planned route (world, m), or None.
    """

    scenario_id: str
    config_hash: str
    seed: int
    config_json: str
    seed_json: str
    dt_s: float
    elevation_m: np.ndarray
    classes: np.ndarray
    origin_m: tuple[float, float]
    cell_size_m: tuple[float, float]
    start_xyz: tuple[float, float, float]
    goal_xyz: tuple[float, float, float]
    goal_radius_m: float
    route_xyz: np.ndarray | None = None

    @property
    def recording_id(self) -> str:
        """The deterministic recording id (scenario, config hash, seed)."""
        return recording_id(self.scenario_id, self.config_hash, self.seed)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """World bounds ``(x_min, y_min, x_max, y_max)`` of the terrain's sample posts, m."""
        rows, cols = self.elevation_m.shape
        x0, y0 = self.origin_m
        dx, dy = self.cell_size_m
        return x0, y0, x0 + (cols - 1) * dx, y0 + (rows - 1) * dy


def ground_route(scene: RecordingScene, xy: np.ndarray) -> np.ndarray:
    """``(n, 3)`` points of a route of ``(n, 2)`` world x y, 0.5 m above the nearest post."""
    pts = np.asarray(xy, np.float64)
    z = np.asarray(scene.elevation_m, np.float64)
    rows, cols = z.shape
    x0, y0 = scene.origin_m
    dx, dy = scene.cell_size_m
    c = np.clip(np.rint((pts[:, 0] - x0) / dx), 0, cols - 1).astype(int)
    r = np.clip(rows - 1 - np.rint((pts[:, 1] - y0) / dy), 0, rows - 1).astype(int)
    ground = np.nan_to_num(z[r, c], nan=0.0)
    return np.column_stack([pts, ground + 0.5])


def default_camera(scene: RecordingScene) -> tuple[np.ndarray, np.ndarray]:
    """Eye position and look target of the 3-D view: the whole terrain, the start in front.

    The camera looks at the centre of the terrain from beyond the start (seen from the centre),
    raised 35° above the horizon, 2.4 times the terrain's half-diagonal away (so the whole map
    fits a 50° field of view). So the start, and the vehicle at its first tick,
    lie between the eye and the middle of the map, and nothing of the map is off to one side.

    Returns:
        ``(eye, target)``, each a float64 ``(3,)`` world position, m.
    """
    x0, y0, x1, y1 = scene.extent_m
    z = np.asarray(scene.elevation_m, np.float64)
    finite = z[np.isfinite(z)]
    z_lo, z_hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 0.0)
    target = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (z_lo + z_hi) / 2])
    half_diag = 0.5 * math.hypot(x1 - x0, y1 - y0, z_hi - z_lo)
    away = np.asarray(scene.start_xyz[:2], np.float64) - target[:2]
    norm = float(np.hypot(*away))
    # A start at the very centre gives no direction: look from the south, as a map is read.
    direction = away / norm if norm > 1e-6 * max(half_diag, 1.0) else np.array([0.0, -1.0])
    # every point of the terrain's bounding sphere lies within asin(1 / 2.4) = 24.6° of the
    # view axis: inside any field of view of 50° or more
    distance = 2.4 * max(half_diag, 1.0)
    elevation = math.radians(35.0)
    eye = target + distance * np.array(
        [
            math.cos(elevation) * direction[0],
            math.cos(elevation) * direction[1],
            math.sin(elevation),
        ]
    )
    return eye, target


def default_blueprint(scene: RecordingScene) -> rrb.Blueprint:
    """The layout a recording opens with.

    Left: the 3-D world (terrain, route, each vehicle's box and trail) with the camera of
    :func:`default_camera`. Right: the map (elevation under the terrain classes), the fuel, the
    vehicle's motion signals, and tabs with the event and service logs, the summary, the config
    and the manifests.
    """
    eye, target = default_camera(scene)
    world = rrb.Spatial3DView(
        origin="/world",
        name=VIEW_3D,
        eye_controls=rrb.EyeControls3D(
            position=eye.tolist(), look_target=target.tolist(), eye_up=[0.0, 0.0, 1.0]
        ),
        # Everything from the start to the time cursor: each tick's trail segment stays drawn,
        # so the trails grow as the episode plays (poses are shown at the cursor).
        time_ranges=rrb.VisibleTimeRange(
            TIMELINE,
            start=rrb.TimeRangeBoundary.infinite(),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        ),
    )
    signals = [f"$origin/{n}" for n in ("speed_mps", "slope_deg", "slip_left", "slip_right")]
    right = rrb.Vertical(
        rrb.Spatial2DView(origin="/map", name=VIEW_MAP),
        rrb.TimeSeriesView(origin="/vehicle/0/fuel_pct", name="fuel %"),
        rrb.TimeSeriesView(origin="/vehicle/0", contents=signals, name="speed, slope, slip"),
        rrb.Tabs(
            rrb.TextLogView(origin="/log", name="events and service"),
            rrb.TextDocumentView(origin=f"/{SUMMARY_PATH}", name="summary"),
            rrb.TextDocumentView(origin="/episode/config", name="config"),
            rrb.TextDocumentView(origin=f"/{MANIFEST_PATH}", name="manifest"),
        ),
        row_shares=[3, 2, 2, 2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(world, right, column_shares=[3, 2]),
        rrb.SelectionPanel(state="collapsed"),
    )


class EpisodeRecorder:
    """Writes one episode to a ``.rrd`` file, or streams it to a viewer, as it runs.

    Args:
        scene: what the recording shows that does not change (logged static at once).
        path: write the recording to this file.
        grpc_url: stream it to the viewer or relay at this ``rerun+http://HOST:PORT/proxy``
            URL instead (a live session); its chunks are flushed every few tens of ms.

    Raises:
        ValueError: neither or both of ``path`` and ``grpc_url``.
    """

    def __init__(
        self,
        scene: RecordingScene,
        path: str | Path | None = None,
        *,
        grpc_url: str | None = None,
    ) -> None:
        if (path is None) == (grpc_url is None):
            raise ValueError("give the recorder either a path or a grpc_url")
        self.path = None if path is None else Path(path)
        # A file is batched on row and byte counts only (deterministic chunks); a live stream
        # with rerun's default, time-based batcher, so the viewer sees each tick promptly.
        self.rec = rr.RecordingStream(
            APP_ID,
            recording_id=scene.recording_id,
            send_properties=False,
            batcher_config=deterministic_batcher() if grpc_url is None else None,
        )
        self.rec.set_log_time_enabled(False)
        self.rec.set_log_tick_enabled(False)
        blueprint = default_blueprint(scene)
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(str(self.path), default_blueprint=blueprint)
        else:
            self.rec.connect_grpc(grpc_url, default_blueprint=blueprint)
        self.dt_s = scene.dt_s
        self._last: dict[int, list[float]] = {}  # each vehicle's last logged position
        self._index: dict[str, int] = {}  # entity id -> vehicle index (the lead 0, then in order)
        self._boxed: set[int] = set()  # vehicles whose box is logged
        self._marked: set[str] = set()  # depots and threats whose marker is logged
        self._routes: dict[str, Any] = {}  # each tanker's last logged route (the same array)
        self._threats_mapped = 0  # threats the logged exposure map shows
        self._scene = scene
        # A name the viewer shows instead of "<unknown>" (deterministic: no start time is sent).
        self.rec.send_recording_name(f"{scene.scenario_id}, seed {scene.seed}")
        self._log_static(scene)

    # ------------------------------------------------------------------------------ static
    def _log_static(self, sc: RecordingScene) -> None:
        rec = self.rec
        rec.log(
            "episode/config",
            rr.TextDocument(sc.config_json, media_type="application/json"),
            static=True,
        )
        rec.log(
            "episode/seed",
            rr.TextDocument(sc.seed_json, media_type="application/json"),
            static=True,
        )
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            "world/terrain",
            terrain_mesh(sc.elevation_m, sc.classes, sc.origin_m, sc.cell_size_m),
            static=True,
        )
        rec.log(
            "map/elevation",
            rr.DepthImage(np.asarray(sc.elevation_m).astype(np.float32), meter=1.0),
            static=True,
        )
        rec.log(
            "map",
            rr.AnnotationContext(
                [
                    rr.AnnotationInfo(id=int(c) + _CLASS_OFFSET, label=c.name, color=rgb)
                    for c, rgb in CLASS_COLORS.items()
                ]
            ),
            static=True,
        )
        rec.log(
            "map/classes",
            rr.SegmentationImage((np.asarray(sc.classes) + _CLASS_OFFSET).astype(np.uint8)),
            static=True,
        )
        rec.log(
            "map/exposure",
            rr.AnnotationContext(
                [rr.AnnotationInfo(id=1, label="SEEN_BY_THREAT", color=EXPOSURE_COLOR)]
            ),
            static=True,
        )
        rec.log(
            "world/start",
            rr.Points3D([list(sc.start_xyz)], radii=1.5, colors=[(40, 120, 255)]),
            static=True,
        )
        rec.log(
            "world/goal",
            rr.Points3D(
                [list(sc.goal_xyz)],
                radii=sc.goal_radius_m,
                colors=[(255, 255, 255)],
                labels=["goal"],
            ),
            static=True,
        )
        if sc.route_xyz is not None and len(sc.route_xyz) > 1:
            # Outside world/vehicle/0: a child of the vehicle would move with its pose.
            rec.log(
                "world/route/0",
                rr.LineStrips3D([np.asarray(sc.route_xyz)], colors=[ROUTE_COLOR]),
                static=True,
            )

    # ------------------------------------------------------------------------------ per tick
    def _set_time(self, tick: int) -> None:
        self.rec.set_time(TIMELINE, sequence=int(tick))
        self.rec.set_time("sim_time", duration=float(tick * self.dt_s))

    def _log_manifest(self, text: str) -> None:
        self.rec.log(MANIFEST_PATH, rr.TextDocument(text, media_type="application/json"))

    def _log_pose(self, index: int, st: PoseLike, label: str | None) -> None:
        """Vehicle ``index``'s pose, its box (once its id, ``label``, is known; static) and
        this tick's piece of its trail."""
        rec = self.rec
        w, x, y, z = st.quat_wxyz
        pos = [float(v) for v in st.position_m]
        rec.log(
            f"world/vehicle/{index}",
            rr.Transform3D(translation=pos, quaternion=rr.Quaternion(xyzw=[x, y, z, w])),
        )
        pos[2] += TRAIL_LIFT_M
        color = vehicle_color(index)
        last = self._last.get(index)
        if label is not None and index not in self._boxed:
            self._boxed.add(index)
            rec.log(
                f"world/vehicle/{index}/hull",
                rr.Boxes3D(
                    half_sizes=[list(HULL_HALF_SIZES_M)],
                    centers=[list(HULL_CENTER_M)],
                    colors=[color],
                    fill_mode="solid",
                    labels=[label],
                    show_labels=False,  # on hover: a label over every box hides the map
                ),
                static=True,
            )
        if last is not None and last != pos:
            # One segment a tick; the 3-D view shows all of them up to the time cursor.
            rec.log(
                f"world/trail/{index}",
                rr.LineStrips3D([[last, pos]], colors=[color], radii=-TRAIL_WIDTH_UI),
            )
        self._last[index] = pos

    def _log_supply(self, entities: Sequence[Any]) -> None:
        """The supply assets of a rendezvous episode: each depot (a marker, once, and its
        stock share a tick, under ``supply/<id>/stock_pct``) and each threat (a marker)."""
        for e in entities:
            kind = getattr(e.kind, "value", e.kind)
            if kind not in SUPPLY_MARKERS:
                continue
            part = rr.escape_entity_path_part(e.id)
            if e.id not in self._marked:
                self._marked.add(e.id)
                color, radius = SUPPLY_MARKERS[kind]
                self.rec.log(
                    f"world/{kind.lower()}/{part}",
                    rr.Points3D([list(e.position_m)], radii=radius, colors=[color], labels=[e.id]),
                    static=True,
                )
            if kind == "SUPPLY_DEPOT":
                self.rec.log(f"supply/{part}/stock_pct", rr.Scalars(float(e.fuel_pct)))

    def _log_supply_tick(self, supply: Any) -> None:
        """A rendezvous episode's tick: each tanker's route when it changes (the 3-D view shows
        every route given up to the time cursor), each unit's time seen by a threat
        (``supply/<id>/exposure_s``) and, when the threats change, the cells they see."""
        rec = self.rec
        for tid, route in supply.routes.items():
            if route is self._routes.get(tid, False) or (route is None and tid not in self._routes):
                continue
            self._routes[tid] = route
            path = f"world/supply_route/{rr.escape_entity_path_part(tid)}"
            if route is None:
                rec.log(path, rr.LineStrips3D([]))
            else:
                rec.log(
                    path,
                    rr.LineStrips3D(
                        [ground_route(self._scene, route)],
                        colors=[SUPPLY_ROUTE_COLOR],
                        labels=[tid],
                    ),
                )
        for uid, seconds in supply.exposure_s.items() if supply.threats else ():
            rec.log(f"supply/{rr.escape_entity_path_part(uid)}/exposure_s", rr.Scalars(seconds))
        if supply.threats != self._threats_mapped:
            self._threats_mapped = supply.threats
            seen = supply.exposure_map()
            if seen is not None:
                rec.log("map/exposure", rr.SegmentationImage(np.asarray(seen, np.uint8)))

    def log_start(self, manifest_json: str, lead: PoseLike | None) -> None:
        """Log tick 0: the spawn manifest (JSON text) and the lead's pose (``lead`` may be None)."""
        self._set_time(0)
        self._log_manifest(manifest_json)
        if lead is not None:
            self._log_pose(0, lead, None)  # its id comes with the first tick

    def log_tick(self, record: TickLike, manifest_json: str | None = None) -> None:
        """Log one tick: manifest, every vehicle's pose and trail, scalars, events and services.

        Args:
            record: the tick.
            manifest_json: the manifest's JSON text (default: ``record.manifest.to_json()``).
        """
        rec = self.rec
        self._set_time(record.tick)
        self._log_manifest(record.manifest.to_json() if manifest_json is None else manifest_json)
        lead_id = record.lead_id
        lead = record.states[lead_id]
        self._index.setdefault(lead_id, 0)
        for eid, st in record.states.items():
            self._log_pose(self._index.setdefault(eid, len(self._index)), st, eid)
        fuel = next(e.fuel_pct for e in record.manifest.entities if e.id == lead_id)
        for name, value in (
            ("fuel_pct", fuel),
            ("slope_deg", lead.slope_deg),
            ("speed_mps", lead.speed_mps),
            ("slip_left", lead.slip_left),
            ("slip_right", lead.slip_right),
        ):
            rec.log(f"vehicle/0/{name}", rr.Scalars(float(value)))
        commands = getattr(record, "commands", None) or {}  # every unit's set-points
        if not commands and getattr(record, "command", None) is not None:
            commands = {lead_id: record.command}
        for eid, c in commands.items():
            rec.log(command_path(eid), rr.Scalars([float(c.forward_mps), float(c.yaw_rate_rps)]))
        self._log_supply(record.manifest.entities)
        supply = getattr(record, "supply", None)
        if supply is not None:
            self._log_supply_tick(supply)
        for ev in record.events:
            rec.log(
                "log/events",
                rr.TextLog(
                    f"{ev.event_type} (event {ev.event_id}, tick {ev.event_tick}): "
                    f"{ev.result} {ev.detail}",
                    level="WARN" if ev.result != "APPLIED" else "INFO",
                ),
            )
        for s in record.services:
            if s.kind == "STATUS":
                text = f"{s.entity_id}: {s.reason}"
            else:
                outcome = s.outcome.value if s.outcome is not None else s.kind
                text = f"{s.entity_id}: {s.kind} {outcome}: {s.reason}"
            level = "INFO" if s.outcome is None or s.outcome.value == "SUCCESS" else "WARN"
            rec.log("log/service", rr.TextLog(text, level=level))

    def log_summary(self, summary: dict) -> None:
        """Log the episode summary (at the last tick): the mark of a complete recording."""
        self.rec.log(
            SUMMARY_PATH,
            rr.TextDocument(json.dumps(summary, sort_keys=True), media_type="application/json"),
            static=True,
        )

    def close(self) -> None:
        """Flush and close the file (or the stream)."""
        self.rec.flush()
        self.rec.disconnect()


@dataclass(frozen=True)
class RecordedEpisode:
    """What a ``.rrd`` file holds of an episode.

    Attributes:
        manifests: the manifest JSON texts, in tick order.
        last_tick: the last tick with a manifest (None: no manifest at all).
        summary: the episode summary (None: the run ended before its end, e.g. on Ctrl-C).
    """

    manifests: list[str]
    last_tick: int | None
    summary: dict | None

    @property
    def complete(self) -> bool:
        """The episode ran to its end: the summary, logged after the last tick, is there."""
        return self.summary is not None


def _texts(chunk: Any) -> list[tuple[int | None, str]]:
    batch = chunk.to_record_batch()
    names = batch.schema.names
    ticks = batch.column(TIMELINE).to_pylist() if TIMELINE in names else [None] * batch.num_rows
    col = next(n for n in names if n.endswith("TextDocument:text"))
    return [
        (None if t is None else int(t), text)
        for t, texts in zip(ticks, batch.column(col).to_pylist(), strict=True)
        for text in texts or ()
    ]


def read_recording(path: str | Path) -> RecordedEpisode:
    """Read the manifests and the summary of a recording.

    Raises:
        FileNotFoundError: no such file.
    """
    from rerun.chunk import RrdReader

    manifests: list[tuple[int, str]] = []
    summary = None
    for chunk in RrdReader(str(path)).stream().to_chunks():
        entity = str(chunk.entity_path)
        if entity == f"/{MANIFEST_PATH}":
            manifests += [(t or 0, text) for t, text in _texts(chunk)]
        elif entity == f"/{SUMMARY_PATH}":
            summary = next((json.loads(text) for _, text in _texts(chunk)), summary)
    manifests.sort(key=lambda tt: tt[0])
    last = manifests[-1][0] if manifests else None
    return RecordedEpisode([t for _, t in manifests], last, summary)


def read_manifests(path: str | Path) -> list[str]:
    """The manifest JSON texts of a recording, in tick order (what the twin reads).

    Raises:
        FileNotFoundError: no such file.
    """
    return read_recording(path).manifests
