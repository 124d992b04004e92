"""A paged MuJoCo heightfield: a fixed-size hfield window that follows the vehicles over an AO.

Physics on an area of operations of any size. The scene holds one ``posts × posts`` hfield
whose posts lie on a *global lattice* of ``cell_size_m`` anchored at the AO's south-west post:
lattice post ``(i, j)`` (``i`` northward, MuJoCo row order) sits at world
``(x0 + j·cell, y0 + i·cell)`` and its height is a pure function of ``(i, j)``: the AO's bilinear
elevation there, raised into a wall on nodata and outside the AO. The hfield's normalisation
(``z_min``, ``ez``) is fixed for the whole AO. So when the vehicles near the window's edge, the
window moves by whole cells (the hfield geom's ``pos`` moves, its data is rewritten: MuJoCo
reads ``hfield_data`` every step, and ``hfield_size`` never changes, so no ``mj_setConst``),
and every post both windows share keeps its exact float32 value: the surface under the wheels
is bit-for-bit the same before and after a page.

Memory and step cost are those of the window, whatever the AO's size; the AO itself is only
sampled (bilinearly) where the window lands. Convoys share one window; a convoy spread wider
than the window less its margins is refused with a clear error (use a larger window).

MuJoCo caveat measured here: the world body's static geom BVH is built at compile time, so a
moved hfield only collides when it is the world body's *only* geom. The pager therefore needs
``PhysicsConfig.boundary_walls`` off (the AO's edge is a wall of lattice posts instead) and
checks it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy import ndimage

from mjtestbed.errors import PhysicsError
from mjtestbed.physics.scene import TERRAIN_GEOM, TerrainField
from mjtestbed.terrain.heightmap import Heightmap

DEFAULT_WINDOW_POSTS = 256
"""Posts per side of the paged window (256 × 0.4 m ≈ 102 m; measured in benchmarks/paging.py)."""

AUTO_PAGE_POSTS = 1024
"""Page automatically when the AO at the physics cell size exceeds this many posts a side."""


@dataclass(frozen=True)
class PageEvent:
    """One page: when, and the lattice index of the window's south-west post before and after."""

    time_s: float
    before: tuple[int, int]
    after: tuple[int, int]


def needs_paging(hm: Heightmap, cell_size_m: float, limit_posts: int = AUTO_PAGE_POSTS) -> bool:
    """True when ``hm`` at ``cell_size_m`` would exceed ``limit_posts`` posts on a side."""
    w, h = hm.size_m
    return max(w, h) / cell_size_m + 1 > limit_posts


class HeightfieldPager:
    """The lattice over an AO and the window of it the scene holds.

    Args:
        heightmap: the AO (any cell size; geographic maps use their mean ``dx``).
        cell_size_m: lattice spacing, m (the physics cell size).
        posts: posts per side of the window (>= 16).
        wall_height_m: height added on nodata posts and posts outside the AO, m.
        base_m: hfield base depth ``bz``, m.
        margin_m: page when a vehicle is nearer than this to the window's edge (default a
            quarter of the window).

    Raises:
        PhysicsError: a bad cell size, window or margin.
    """

    def __init__(
        self,
        heightmap: Heightmap,
        cell_size_m: float,
        posts: int = DEFAULT_WINDOW_POSTS,
        *,
        wall_height_m: float = 5.0,
        base_m: float = 1.0,
        margin_m: float | None = None,
    ) -> None:
        if not (math.isfinite(cell_size_m) and cell_size_m > 0):
            raise PhysicsError(f"physics_cell_size_m={cell_size_m!r} must be finite and > 0 m")
        if int(posts) < 16:
            raise PhysicsError(f"physics_window_posts={posts} must be at least 16")
        self.heightmap = heightmap
        self.cell_m = float(cell_size_m)
        self.posts = int(posts)
        self.wall_m = float(wall_height_m)
        self.base_m = float(base_m)
        span = (self.posts - 1) * self.cell_m
        self.margin_m = span / 4.0 if margin_m is None else float(margin_m)
        if not 0.0 < self.margin_m < span / 2.0:
            raise PhysicsError(f"paging margin_m={self.margin_m} must lie in (0, {span / 2:g}) m")
        # One normalisation for the whole AO (nodata cells hold their neighbours' elevation).
        self.z_min_m = float(heightmap.elevation_m.min())
        self.relief_m = float(heightmap.elevation_m.max()) + self.wall_m - self.z_min_m
        self.origin_m = heightmap.origin_m  # lattice post (0, 0): the AO's south-west post
        self.index: tuple[int, int] | None = None  # lattice (i, j) of the window's SW post
        self.field: TerrainField | None = None
        self.events: list[PageEvent] = []
        self._geom_id = -1
        self._hfield_adr = -1

    # lattice --------------------------------------------------------------------------------
    def lattice_index_near(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Lattice ``(i, j)`` of the SW post of the window centred nearest to ``(x, y)``."""
        x0, y0 = self.origin_m
        half = (self.posts - 1) / 2.0
        return (
            math.floor((y_m - y0) / self.cell_m - half + 0.5),
            math.floor((x_m - x0) / self.cell_m - half + 0.5),
        )

    check_every_s: float = 0.05
    """Simulated time between two edge checks, s (17.8 m/s top speed: < 1 m a check)."""

    def window_field(self, index: tuple[int, int]) -> TerrainField:
        """The :class:`TerrainField` of the window whose SW lattice post is ``index``."""
        i0, j0 = index
        n = self.posts
        x0, y0 = self.origin_m
        hm = self.heightmap
        xs = x0 + (j0 + np.arange(n)) * self.cell_m
        ys = y0 + (i0 + np.arange(n)) * self.cell_m  # MuJoCo rows: south first
        gx, gy = np.meshgrid(xs, ys)
        rows, cols = hm.xy_to_rc(gx, gy)
        inside = hm.contains(gx, gy)
        elev = ndimage.map_coordinates(hm.elevation_m, [rows, cols], order=1, mode="nearest")
        r_n = np.clip(np.rint(rows).astype(np.int64), 0, hm.shape[0] - 1)
        c_n = np.clip(np.rint(cols).astype(np.int64), 0, hm.shape[1] - 1)
        nodata = hm.nodata[r_n, c_n] | ~inside
        if nodata.all():
            raise PhysicsError(
                f"paged window at lattice {index} lies wholly outside the AO or on nodata"
            )
        walls = elev.astype(np.float64) + np.where(nodata, self.wall_m, 0.0)
        data = ((walls - self.z_min_m) / self.relief_m).astype(np.float32)
        np.clip(data, 0.0, 1.0, out=data)
        data.setflags(write=False)
        north_up = np.ascontiguousarray(elev[::-1]).astype(np.float32)
        window_hm = Heightmap(
            north_up, np.float64(self.cell_m), self.cell_m, (xs[0], ys[0]), nodata[::-1], hm.crs
        )
        phys = (walls[::-1]).astype(np.float32)
        phys.setflags(write=False)
        span = (n - 1) * self.cell_m
        return TerrainField(
            heightmap=window_hm,
            elevation_m=phys,
            hfield_data=data,
            z_min_m=self.z_min_m,
            relief_m=self.relief_m,
            base_m=self.base_m,
            center_xy_m=(float(xs[0] + span / 2.0), float(ys[0] + span / 2.0)),
            half_size_m=(span / 2.0, span / 2.0),
            source_heightmap=hm,
        )

    def initial_field(self, points_xy: np.ndarray) -> TerrainField:
        """The window centred on the centre of the points (the spawns); remembered as current."""
        pts = np.atleast_2d(np.asarray(points_xy, np.float64))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self._check_spread(lo, hi)
        self.index = self.lattice_index_near(*((lo + hi) / 2.0))
        self.field = self.window_field(self.index)
        return self.field

    def _check_spread(self, lo: np.ndarray, hi: np.ndarray) -> None:
        span = (self.posts - 1) * self.cell_m
        room = span - 2.0 * self.margin_m
        spread = float(np.max(hi - lo))
        if spread > room:
            raise PhysicsError(
                f"vehicles spread over {spread:.1f} m, more than the paged window's "
                f"{span:.1f} m less 2 x {self.margin_m:.1f} m margins; raise "
                "terrain.physics_window_posts or keep the convoy closer"
            )

    # running --------------------------------------------------------------------------------
    def attach(self, model: mujoco.MjModel) -> None:
        """Bind to the compiled model whose hfield holds :attr:`field`.

        Raises:
            PhysicsError: the terrain is not the world body's only geom (see module docstring).
        """
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, TERRAIN_GEOM)
        world_geoms = int(np.count_nonzero(model.geom_bodyid == 0))
        if gid < 0 or world_geoms != 1:
            raise PhysicsError(
                "a paged hfield must be the world body's only geom (MuJoCo's static BVH would "
                f"not follow it); the scene has {world_geoms}: set boundary_walls = false"
            )
        self._geom_id = gid
        self._hfield_adr = int(model.hfield_adr[model.geom_dataid[gid]])
        model.geom_sameframe[gid] = 0  # the pose is read from geom_pos, never assumed identity

    def update(self, model: mujoco.MjModel, positions_xy: np.ndarray, time_s: float) -> bool:
        """Move the window when a vehicle is within the margin of its edge; True if it paged.

        Raises:
            PhysicsError: the vehicles spread wider than the window allows.
        """
        if self.field is None or self._geom_id < 0:
            raise PhysicsError("HeightfieldPager.update before initial_field and attach")
        pts = np.atleast_2d(np.asarray(positions_xy, np.float64))
        cx, cy = self.field.center_xy_m
        half = self.field.half_size_m[0] - self.margin_m
        if np.all(np.abs(pts[:, 0] - cx) <= half) and np.all(np.abs(pts[:, 1] - cy) <= half):
            return False
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self._check_spread(lo, hi)
        new = self.lattice_index_near(*((lo + hi) / 2.0))
        if new == self.index:
            return False
        field = self.window_field(new)
        n = field.hfield_data.size
        model.hfield_data[self._hfield_adr : self._hfield_adr + n] = field.hfield_data.ravel()
        model.geom_pos[self._geom_id] = (*field.center_xy_m, field.z_min_m)
        self.events.append(PageEvent(float(time_s), self.index, new))  # type: ignore[arg-type]
        self.index, self.field = new, field
        return True
