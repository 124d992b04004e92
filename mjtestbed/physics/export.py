"""Write a scene to disk: scene.xml (loads alone in MuJoCo), its hfield file and the heightmap."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.errors import PhysicsError
from mjtestbed.physics.config import PhysicsConfig, VehicleConfig
from mjtestbed.physics.scene import TERRAIN_GEOM
from mjtestbed.physics.world import PhysicsWorld, SpawnLike
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.io import write_heightmap

HFIELD_FILE = "terrain.bin"
"""MuJoCo's binary hfield format: int32 nrow, int32 ncol, then nrow*ncol float32, row 0 south."""


def write_hfield_bin(path: Path, data: np.ndarray) -> None:
    """Write ``(nrow, ncol)`` float32 hfield data (MuJoCo row order) in MuJoCo's binary format."""
    data = np.ascontiguousarray(data, dtype="<f4")
    with open(path, "wb") as fh:
        fh.write(np.array(data.shape, dtype="<i4").tobytes())
        fh.write(data.tobytes())


def export_scene(
    heightmap: Heightmap,
    out_dir: str | Path,
    *,
    spawns: list[SpawnLike] | None = None,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    source: str | None = None,
) -> dict[str, Any]:
    """Write ``scene.xml``, ``terrain.bin``, ``heightmap.npy`` and ``heightmap.json`` to a folder.

    ``scene.xml`` loads alone (``python -m mujoco.viewer --mjcf DIR/scene.xml``): its hfield
    references ``terrain.bin`` beside it, and each vehicle sits at rest pose on the surface.
    ``heightmap.npy`` is the elevation the physics uses in metres (float32, row 0 north, NaN at
    nodata; after resampling when asked), with the terrain I/O sidecar ``heightmap.npy.json``.

    Args:
        heightmap: the terrain.
        out_dir: folder to write (created if needed).
        spawns: vehicles to place (default: one at the map centre heading east; ``[]`` for none).
        vehicle: vehicle config (μ = tan θ_max on wheels and terrain).
        config: physics settings (resampling, timestep).
        source: a note of where the terrain came from, stored in the JSON.

    Returns:
        The ``heightmap.json`` content (also the paths written under ``"files"``).
    """
    config = config or PhysicsConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if spawns is None:
        x0, y0, x1, y1 = (
            heightmap.resample(config.physics_cell_size_m).extent_m
            if config.physics_cell_size_m
            else heightmap.extent_m
        )
        spawns = [((x0 + x1) / 2.0, (y0 + y1) / 2.0, 0.0)]
    world = PhysicsWorld(heightmap, spawns, vehicle=vehicle, config=config, settle=False)
    for v, frame in zip(world.vehicles, world.scene.frames, strict=True):
        q = world.data.qpos[v.qpos_adr : v.qpos_adr + 7]
        frame.pos = [float(c) for c in q[:3]]
        frame.quat = [float(c) for c in q[3:7]]
    xml = ET.fromstring(world.scene.to_xml_string())
    hfield = xml.find(f"./asset/hfield[@name='{TERRAIN_GEOM}']")
    if hfield is None:
        raise PhysicsError("scene has no terrain hfield asset")
    hfield.attrib.pop("nrow", None)
    hfield.attrib.pop("ncol", None)
    hfield.set("file", HFIELD_FILE)
    compiler = xml.find("./compiler")
    if compiler is not None:  # asset paths are relative to scene.xml itself
        for key in ("assetdir", "meshdir", "texturedir"):
            compiler.attrib.pop(key, None)
    ET.indent(xml)
    terrain = world.terrain
    write_hfield_bin(out / HFIELD_FILE, terrain.hfield_data)
    (out / "scene.xml").write_bytes(ET.tostring(xml, encoding="utf-8", xml_declaration=False))
    hm = terrain.heightmap
    # float32, row 0 north, NaN at nodata, with the terrain I/O sidecar heightmap.npy.json:
    # `read_heightmap(DIR/heightmap.npy)` reads it back as the same Heightmap.
    write_heightmap(hm, out / "heightmap.npy")
    files = ["scene.xml", HFIELD_FILE, "heightmap.npy", "heightmap.npy.json", "heightmap.json"]
    dx, dy = hm.cell_size_m
    x_min, y_min, x_max, y_max = hm.extent_m
    z_lo, z_hi = hm.valid_range_m
    meta: dict[str, Any] = {
        "rows": hm.shape[0],
        "cols": hm.shape[1],
        "dx_m": dx,
        "dy_m": dy,
        "origin_m": list(hm.origin_m),
        "origin_note": "world (x, y) of the south-west sample; row 0 is the north edge",
        "extent_m": {"x_min": x_min, "y_min": y_min, "x_max": x_max, "y_max": y_max},
        "z_min_m": z_lo,
        "z_max_m": z_hi,
        "nodata_cells": int(hm.nodata.sum()),
        "nodata_note": "NaN in heightmap.npy; a wall nodata_wall_height_m high in the hfield",
        "nodata_wall_height_m": config.nodata_wall_height_m,
        "hfield": {
            "file": HFIELD_FILE,
            "nrow": terrain.shape[0],
            "ncol": terrain.shape[1],
            "size": list(terrain.hfield_size),
            "geom_pos_m": [*terrain.center_xy_m, terrain.z_min_m],
            "row_order": "row 0 south (MuJoCo); heightmap.npy row 0 north",
            "triangulation": "each cell split along its (r, c)-(r+1, c+1) diagonal (MuJoCo rows)",
        },
        "friction": world.vehicle_config.friction,
        "slope_max_deg": world.vehicle_config.slope_max_deg,
        "timestep_s": world.timestep_s,
        "vehicles": world.n_vehicles,
        "source": source,
        "files": files,
    }
    (out / "heightmap.json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta
