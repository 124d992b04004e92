"""What the kernel hands the recorder: a
:class:`~mjtestbed.recording.recorder.RecordingScene` and ticks.

The recorder (:mod:`mjtestbed.recording.recorder`) sits below the kernel and never sees it;
this module, on the kernel's side, turns a reset kernel into the plain data a recording shows
and opens a recorder on it (a file for an episode, a live stream for a SIL session).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjtestbed.recording.recorder import EpisodeRecorder, RecordingScene

if TYPE_CHECKING:
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel


def recording_scene(kernel: EnvironmentLogicKernel) -> RecordingScene:
    """The static content of a recording of ``kernel`` (after ``reset()``).

    Markers sit 1 m above the terrain at the start and goal, the planned route (when the SUT
    exposes one as ``route``) 0.5 m above it.
    """
    sc, cfg = kernel.scenario, kernel.config
    hm, an = sc.heightmap, sc.analysis
    z = hm.elevation_at
    sx, sy = sc.start_xy
    gx, gy = sc.goal_xy
    route = getattr(kernel.sut, "route", None)
    route_xyz = None
    if route is not None and len(route) > 1:
        pts = np.asarray(route, np.float64)
        zz = z(np.clip(pts[:, 0], *hm.extent_m[0::2]), np.clip(pts[:, 1], *hm.extent_m[1::2]))
        route_xyz = np.column_stack([pts, zz + 0.5])
    seed_doc = {
        "seed": kernel.seed,
        "config_hash": cfg.config_hash(),
        "terrain_seed": sc.terrain_seed,
        "sut": kernel.sut_name,
        "backend": kernel.backend.name,
    }
    return RecordingScene(
        scenario_id=cfg.scenario_id,
        config_hash=cfg.config_hash(),
        seed=kernel.seed,
        config_json=json.dumps(cfg.model_dump(mode="json"), indent=2, sort_keys=True),
        seed_json=json.dumps(seed_doc, sort_keys=True),
        dt_s=kernel.dt_s,
        elevation_m=hm.elevation_m,
        classes=an.classes,
        origin_m=hm.origin_m,
        cell_size_m=hm.cell_size_m,
        start_xyz=(sx, sy, float(z(sx, sy)) + 1.0),
        goal_xyz=(gx, gy, float(z(gx, gy)) + 1.0),
        goal_radius_m=cfg.mission.goal_radius_m,
        route_xyz=route_xyz,
    )


def open_recorder(
    kernel: EnvironmentLogicKernel,
    path: str | Path | None = None,
    *,
    grpc_url: str | None = None,
) -> EpisodeRecorder:
    """A recorder of ``kernel`` (after ``reset()``) with the static scene and tick 0 logged.

    Args:
        kernel: the reset kernel.
        path: write a ``.rrd`` file here, or
        grpc_url: stream to the viewer or relay at this ``rerun+http://…/proxy`` URL.
    """
    recorder = EpisodeRecorder(recording_scene(kernel), path, grpc_url=grpc_url)
    if kernel.manifest is not None:
        first = kernel.units[0].id  # the SUT's vehicle, or a fleet's first unit
        recorder.log_start(manifest_json(kernel, kernel.manifest), kernel.states.get(first))
    return recorder


def manifest_json(kernel: EnvironmentLogicKernel, manifest: Any) -> str:
    """The JSON text of ``manifest``, the kernel's latest.

    A pydantic manifest writes its own; the fast-codec struct of a ``fast_manifest`` kernel has
    none, but the kernel keeps the wire bytes it was validated from.
    """
    to_json = getattr(manifest, "to_json", None)
    if to_json is not None:
        return to_json()
    if kernel.manifest_bytes is None:
        raise ValueError("the kernel holds no wire bytes of its fast-codec manifest")
    return kernel.manifest_bytes.decode()
