"""rerun recordings of supply-run episodes (``.rrd``); same-seed recordings compare equal.

Entity paths (timeline ``tick``, sequence; and ``sim_time``, duration):

* static: ``episode/config`` (TOML-equivalent JSON), ``episode/seed``, ``world/terrain``
  (Mesh3D coloured by class), ``map/elevation`` (DepthImage), ``map/classes``
  (SegmentationImage with an AnnotationContext naming the classes), ``world/start``,
  ``world/goal``, ``world/vehicle/0/route`` (the SUT's planned route), ``world/vehicle/0/hull``;
* per tick: ``world/manifest`` (the manifest JSON as ``TextDocument``,
  ``media_type="application/json"``: the twin reads manifests back from here),
  ``world/vehicle/0`` (Transform3D, quaternion **xyzw**), ``world/convoy`` (followers, Points3D),
  ``vehicle/0/{fuel_pct,slope_deg,speed_mps,slip_left,slip_right}`` (Scalars),
  ``log/events`` and ``log/service`` (TextLog);
* at the end: ``world/vehicle/0/trajectory`` (LineStrips3D) and ``episode/summary``.

No wall-clock time enters the data: the recording id derives from the config hash and seed,
``log_time``/``log_tick`` are off and recording properties (start time) are not sent.
"""

from __future__ import annotations

import json
from datetime import timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from mjtestbed.enums import TerrainClass

if TYPE_CHECKING:
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel, TickRecord

APP_ID = "mjtestbed"
TIMELINE = "tick"
MANIFEST_PATH = "world/manifest"

CLASS_COLORS: dict[TerrainClass, tuple[int, int, int]] = {
    TerrainClass.NO_GO: (200, 40, 40),
    TerrainClass.KEY_TERRAIN: (230, 190, 40),
    TerrainClass.MOBILITY_CORRIDOR: (70, 150, 70),
}
_CLASS_OFFSET = 1  # segmentation class ids: 0 is "no class" in rerun, so code + 1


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


class EpisodeRecorder:
    """Writes one episode to a ``.rrd`` file as it runs.

    Args:
        path: output file.
        kernel: the kernel after ``reset()`` (its scenario, config, seed and tick-0 manifest).
    """

    def __init__(self, path: str | Path, kernel: EnvironmentLogicKernel) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        cfg = kernel.config
        self.rec = rr.RecordingStream(
            APP_ID,
            recording_id=recording_id(cfg.scenario_id, cfg.config_hash(), kernel.seed),
            send_properties=False,
            batcher_config=deterministic_batcher(),
        )
        self.rec.set_log_time_enabled(False)
        self.rec.set_log_tick_enabled(False)
        self.rec.save(str(self.path))
        self.dt_s = kernel.dt_s
        self._traj: list[tuple[float, float, float]] = []
        self._log_static(kernel)
        if kernel.manifest is not None:
            self._set_time(0)
            self._log_manifest(kernel.manifest)
            st = kernel.states.get("vehicle-0")
            if st is not None:
                self._log_pose(st)

    # ------------------------------------------------------------------------------ static
    def _log_static(self, kernel: EnvironmentLogicKernel) -> None:
        rec, sc, cfg = self.rec, kernel.scenario, kernel.config
        rec.log(
            "episode/config",
            rr.TextDocument(
                json.dumps(cfg.model_dump(mode="json"), indent=2, sort_keys=True),
                media_type="application/json",
            ),
            static=True,
        )
        rec.log(
            "episode/seed",
            rr.TextDocument(
                json.dumps(
                    {
                        "seed": kernel.seed,
                        "config_hash": cfg.config_hash(),
                        "terrain_seed": sc.terrain_seed,
                        "sut": kernel.sut_name,
                        "backend": kernel.backend.name,
                    },
                    sort_keys=True,
                ),
                media_type="application/json",
            ),
            static=True,
        )
        hm, an = sc.heightmap, sc.analysis
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            "world/terrain",
            terrain_mesh(hm.elevation_m, an.classes, hm.origin_m, hm.cell_size_m),
            static=True,
        )
        rec.log(
            "map/elevation",
            rr.DepthImage(hm.elevation_m.astype(np.float32), meter=1.0),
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
            rr.SegmentationImage((an.classes + _CLASS_OFFSET).astype(np.uint8)),
            static=True,
        )
        z = sc.heightmap.elevation_at
        sx, sy = sc.start_xy
        gx, gy = sc.goal_xy
        rec.log(
            "world/start",
            rr.Points3D([[sx, sy, float(z(sx, sy)) + 1.0]], radii=1.5, colors=[(40, 120, 255)]),
            static=True,
        )
        rec.log(
            "world/goal",
            rr.Points3D(
                [[gx, gy, float(z(gx, gy)) + 1.0]],
                radii=kernel.config.mission.goal_radius_m,
                colors=[(255, 255, 255)],
                labels=["goal"],
            ),
            static=True,
        )
        route = getattr(kernel.sut, "route", None)
        if route is not None and len(route) > 1:
            pts = np.asarray(route, np.float64)
            zz = hm.elevation_at(
                np.clip(pts[:, 0], *hm.extent_m[0::2]), np.clip(pts[:, 1], *hm.extent_m[1::2])
            )
            rec.log(
                "world/vehicle/0/route",
                rr.LineStrips3D([np.column_stack([pts, zz + 0.5])], colors=[(80, 200, 255)]),
                static=True,
            )
        rec.log(
            "world/vehicle/0/hull",
            rr.Boxes3D(half_sizes=[[2.45, 1.35, 0.9]], centers=[[0.0, 0.0, 0.6]]),
            static=True,
        )

    # ------------------------------------------------------------------------------ per tick
    def _set_time(self, tick: int) -> None:
        self.rec.set_time(TIMELINE, sequence=int(tick))
        self.rec.set_time("sim_time", duration=float(tick * self.dt_s))

    def _log_manifest(self, manifest: Any) -> None:
        self.rec.log(
            MANIFEST_PATH, rr.TextDocument(manifest.to_json(), media_type="application/json")
        )

    def _log_pose(self, st: Any) -> None:
        w, x, y, z = st.quat_wxyz
        self.rec.log(
            "world/vehicle/0",
            rr.Transform3D(translation=st.position_m, quaternion=rr.Quaternion(xyzw=[x, y, z, w])),
        )
        self._traj.append(tuple(float(v) for v in st.position_m))

    def log_tick(self, record: TickRecord) -> None:
        """Log one tick: manifest, lead pose, convoy, scalars, events and service outcomes."""
        rec = self.rec
        self._set_time(record.tick)
        self._log_manifest(record.manifest)
        lead = record.states["vehicle-0"]
        self._log_pose(lead)
        others = [s.position_m for eid, s in record.states.items() if eid != "vehicle-0"]
        if others:
            rec.log("world/convoy", rr.Points3D(others, radii=1.2, colors=[(180, 180, 255)]))
        fuel = next(e.fuel_pct for e in record.manifest.entities if e.id == "vehicle-0")
        for name, value in (
            ("fuel_pct", fuel),
            ("slope_deg", lead.slope_deg),
            ("speed_mps", lead.speed_mps),
            ("slip_left", lead.slip_left),
            ("slip_right", lead.slip_right),
        ):
            rec.log(f"vehicle/0/{name}", rr.Scalars(float(value)))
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
        """Log the trajectory and the episode summary (at the last tick)."""
        if len(self._traj) > 1:
            self.rec.log(
                "world/vehicle/0/trajectory",
                rr.LineStrips3D([np.asarray(self._traj)], colors=[(255, 120, 40)]),
                static=True,
            )
        self.rec.log(
            "episode/summary",
            rr.TextDocument(json.dumps(summary, sort_keys=True), media_type="application/json"),
            static=True,
        )

    def close(self) -> None:
        """Flush and close the file."""
        self.rec.flush()
        self.rec.disconnect()


def read_manifests(path: str | Path) -> list[str]:
    """The manifest JSON texts of a recording, in tick order (what the twin reads).

    Raises:
        FileNotFoundError: no such file.
    """
    from rerun.chunk import RrdReader

    out: list[tuple[int, str]] = []
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if str(chunk.entity_path) != f"/{MANIFEST_PATH}":
            continue
        batch = chunk.to_record_batch()
        ticks = batch.column(TIMELINE).to_pylist()
        texts_col = next(n for n in batch.schema.names if n.endswith("TextDocument:text"))
        for t, texts in zip(ticks, batch.column(texts_col).to_pylist(), strict=True):
            for text in texts or ():
                out.append((int(t), text))
    out.sort(key=lambda tt: tt[0])
    return [t for _, t in out]
