"""The terrain as ROS 2 grids: ``nav_msgs/OccupancyGrid`` (classes), ``grid_map_msgs/GridMap``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.ros2.cdr import deserialize, header, msg_type, pose, ros_time, serialize, stamp_of
from mjtestbed.ros2.frames import MAP_FRAME
from mjtestbed.ros2.types import GRID_MAP, OCCUPANCY_GRID

__all__ = [
    "FREE",
    "GRID_LAYERS",
    "OCCUPIED",
    "UNKNOWN",
    "GridState",
    "grid_map_cdr",
    "grid_map_from_cdr",
    "grid_state",
    "occupancy_from_cdr",
    "occupancy_grid_cdr",
]

OCCUPIED, FREE, UNKNOWN = 100, 0, -1
"""OccupancyGrid cell values: NO_GO is occupied, other classes free, nodata unknown."""
GRID_LAYERS = ("elevation", "terrain_class")
"""GridMap layers: elevation (m, NaN where nodata) and the TerrainClass code (0, 1, 2)."""


@dataclass(frozen=True, eq=False)
class GridState:
    """A terrain grid: square cells centred on the heightmap's posts.

    Attributes:
        stamp_ns: stamp of the message.
        origin_m: world ``(x, y)`` of the south-west post (a cell centre), m.
        resolution_m: cell size, m.
        elevation_m: ``(rows, cols)`` float32, row 0 north, NaN where there is no data.
        classes: ``(rows, cols)`` uint8 TerrainClass codes, row 0 north.
    """

    stamp_ns: int
    origin_m: tuple[float, float]
    resolution_m: float
    elevation_m: np.ndarray
    classes: np.ndarray

    @property
    def occupancy(self) -> np.ndarray:
        """``(rows, cols)`` int8 OccupancyGrid values, row 0 north."""
        occ = np.where(self.classes == int(TerrainClass.NO_GO), OCCUPIED, FREE).astype(np.int8)
        occ[np.isnan(self.elevation_m)] = UNKNOWN
        return occ


def grid_state(hm: Any, classes: np.ndarray, stamp_ns: int = 0) -> tuple[GridState, str]:
    """The grid of a heightmap and its classes, and a note on how it was made.

    One square cell per post; where the posts' dx and dy differ (a geographic DEM), the posts
    nearest to square cells of the smaller spacing.

    Args:
        hm: a :class:`~mjtestbed.terrain.heightmap.Heightmap`.
        classes: ``(rows, cols)`` uint8 TerrainClass codes, row 0 north.
        stamp_ns: the messages' stamp.
    """
    elev = np.where(hm.nodata, np.nan, hm.elevation_m).astype(np.float32)
    dx, dy = (float(v) for v in hm.cell_size_m)
    note = f"one cell per heightmap post, {dx:g} m"
    if abs(dx - dy) > 1e-6 * max(dx, dy):
        res = min(dx, dy)
        rows, cols = elev.shape
        nr, nc = round((rows - 1) * dy / res) + 1, round((cols - 1) * dx / res) + 1
        # row 0 stays the north edge: new row i lies (nr - 1 - i) * res north of the origin
        ri = np.clip(np.rint((rows - 1) - (nr - 1 - np.arange(nr)) * res / dy), 0, rows - 1)
        ci = np.clip(np.rint(np.arange(nc) * res / dx), 0, cols - 1)
        ri, ci = ri.astype(int), ci.astype(int)
        elev, classes = elev[np.ix_(ri, ci)], np.asarray(classes)[np.ix_(ri, ci)]
        note = f"posts {dx:g} m x {dy:g} m resampled (nearest) to square {res:g} m cells"
        dx = res
    origin = (float(hm.origin_m[0]), float(hm.origin_m[1]))
    return GridState(stamp_ns, origin, dx, elev, np.asarray(classes, np.uint8)), note


def occupancy_grid_cdr(g: GridState) -> bytes:
    """The classes as a ``nav_msgs/OccupancyGrid`` in ``map`` (NO_GO occupied, nodata unknown).

    OccupancyGrid rows run from its origin (the south-west corner of cell (0, 0)) northward,
    so the rows are flipped from the heightmap's north-up order.
    """
    rows, cols = g.classes.shape
    res = g.resolution_m
    info = msg_type("nav_msgs/msg/MapMetaData")(
        map_load_time=ros_time(g.stamp_ns),
        resolution=float(res),
        width=cols,
        height=rows,
        origin=pose((g.origin_m[0] - res / 2, g.origin_m[1] - res / 2, 0.0)),
    )
    msg = msg_type(OCCUPANCY_GRID)(
        header=header(g.stamp_ns, MAP_FRAME), info=info, data=g.occupancy[::-1].ravel()
    )
    return serialize(msg, OCCUPANCY_GRID)


def occupancy_from_cdr(
    data: bytes | memoryview,
) -> tuple[int, tuple[float, float], float, np.ndarray]:
    """Decode an OccupancyGrid: ``(stamp_ns, origin of cell (0, 0)'s corner, resolution, cells)``.

    ``cells`` is ``(rows, cols)`` int8, row 0 north (as :attr:`GridState.occupancy`).
    """
    m = deserialize(data, OCCUPANCY_GRID)
    info = m.info
    cells = np.asarray(m.data, np.int8).reshape(info.height, info.width)[::-1]
    o = info.origin.position
    return stamp_of(m.header.stamp), (o.x, o.y), float(info.resolution), cells


def _layer_array(values: np.ndarray) -> Any:
    """A north-up ``(rows, cols)`` layer as grid_map's column-major Float32MultiArray.

    grid_map's index (i, j) counts cells from the map's +x, +y corner along -x (i) and -y (j),
    stored with i fastest: for heightmap post (r, c) that is j = r, i = cols - 1 - c.
    """
    rows, cols = values.shape
    dim = msg_type("std_msgs/msg/MultiArrayDimension")
    layout = msg_type("std_msgs/msg/MultiArrayLayout")(
        dim=[dim("column_index", rows, rows * cols), dim("row_index", cols, cols)], data_offset=0
    )
    data = np.ascontiguousarray(values[:, ::-1], np.float32).ravel()
    return msg_type("std_msgs/msg/Float32MultiArray")(layout=layout, data=data)


def grid_map_cdr(g: GridState) -> bytes:
    """Elevation and classes as a ``grid_map_msgs/GridMap`` in ``map``."""
    rows, cols = g.classes.shape
    res = g.resolution_m
    centre = (g.origin_m[0] + (cols - 1) * res / 2, g.origin_m[1] + (rows - 1) * res / 2, 0.0)
    info = msg_type("grid_map_msgs/msg/GridMapInfo")(
        resolution=float(res), length_x=cols * res, length_y=rows * res, pose=pose(centre)
    )
    msg = msg_type(GRID_MAP)(
        header=header(g.stamp_ns, MAP_FRAME),
        info=info,
        layers=list(GRID_LAYERS),
        basic_layers=["elevation"],
        data=[_layer_array(g.elevation_m), _layer_array(g.classes.astype(np.float32))],
        outer_start_index=0,
        inner_start_index=0,
    )
    return serialize(msg, GRID_MAP)


def grid_map_from_cdr(data: bytes | memoryview) -> GridState:
    """Decode a GridMap written by :func:`grid_map_cdr`."""
    m = deserialize(data, GRID_MAP)
    res = float(m.info.resolution)
    layers = {}
    for name, arr in zip(m.layers, m.data, strict=True):
        rows, cols = arr.layout.dim[0].size, arr.layout.dim[1].size
        layers[name] = np.asarray(arr.data, np.float32).reshape(rows, cols)[:, ::-1]
    rows, cols = layers["elevation"].shape
    c = m.info.pose.position
    origin = (c.x - (cols - 1) * res / 2, c.y - (rows - 1) * res / 2)
    return GridState(
        stamp_of(m.header.stamp),
        origin,
        res,
        layers["elevation"],
        layers["terrain_class"].astype(np.uint8),
    )
