"""MJCF scene from a Heightmap: hfield terrain, lights and attached vehicles (dm_control.mjcf)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from dm_control import mjcf

from mjtestbed.errors import PhysicsError, TerrainError
from mjtestbed.physics.config import PhysicsConfig, VehicleConfig
from mjtestbed.physics.vehicle import vehicle_mjcf
from mjtestbed.terrain.heightmap import Heightmap

TERRAIN_GEOM = "terrain"
"""Name of the hfield geom (also the other geom of a hull collision with the ground)."""

TERRAIN_CONTYPE = 1
"""Collision bits of the terrain: wheels (contype 2) and hulls (contype 4) both touch it."""


@dataclass(frozen=True, eq=False)
class TerrainField:
    """The physics surface built from a Heightmap.

    MuJoCo triangulates each hfield cell along its (r, c)→(r+1, c+1) diagonal (MuJoCo rows,
    row 0 south): the surface is piecewise planar through the samples. :meth:`height_at` is
    that exact surface; it equals the heightmap's bilinear elevation at every sample post.

    Attributes:
        heightmap: the map the physics uses (resampled when asked), row 0 north.
        elevation_m: ``(rows, cols)`` float32 physics elevation, row 0 north: the heightmap
            with nodata cells raised into walls.
        hfield_data: ``(rows, cols)`` float32 in [0, 1], MuJoCo order (row 0 south).
        z_min_m: world z of hfield value 0 (the hfield geom's z).
        relief_m: ``ez``, world height of hfield value 1 above ``z_min_m``.
        base_m: ``bz``, depth of the solid base below ``z_min_m``.
        center_xy_m: world (x, y) of the hfield geom (the grid centre).
        half_size_m: ``(rx, ry)`` half extents of the grid in metres.
        source_heightmap: the map before physics resampling (its slope is the NO_GO criterion
            the telemetry reports).
    """

    heightmap: Heightmap
    elevation_m: np.ndarray
    hfield_data: np.ndarray
    z_min_m: float
    relief_m: float
    base_m: float
    center_xy_m: tuple[float, float]
    half_size_m: tuple[float, float]
    source_heightmap: Heightmap = field(repr=False, default=None)  # type: ignore[assignment]

    @classmethod
    def from_heightmap(cls, hm: Heightmap, config: PhysicsConfig | None = None) -> TerrainField:
        """Normalise a heightmap into hfield data (rows flipped, nodata raised into walls).

        Args:
            hm: the terrain; resampled to ``config.physics_cell_size_m`` when that is set.
            config: physics settings (cell size, wall height, base depth).

        Raises:
            PhysicsError: if the map has non-uniform ``dx`` and no resampling was asked for.
        """
        config = config or PhysicsConfig()
        source = hm
        if config.physics_cell_size_m is not None:
            _check_fixed_map_fits(hm, config.physics_cell_size_m)
            try:
                hm = hm.resample(config.physics_cell_size_m)
            except TerrainError as exc:
                raise PhysicsError(f"physics_cell_size_m: {exc}") from exc
        if np.ptp(hm.dx_m) > 1e-9 * hm.dx_m.max():
            raise PhysicsError(
                "heightmap has one dx per row (a geographic grid): set physics_cell_size_m to "
                "resample it to a uniform metric grid"
            )
        elev = hm.elevation_m
        if hm.nodata.any():
            # A wall above the nearest valid elevation: impassable, and never a hole to fall in.
            elev = elev.copy()
            elev[hm.nodata] += np.float32(config.nodata_wall_height_m)
            elev.setflags(write=False)
        z_min = float(elev.min())
        relief = float(elev.max()) - z_min
        ez = relief if relief > 1e-6 else 1.0
        # Flip rows (MuJoCo row 0 is south, -y) and normalise in float64, one copy out.
        data = ((elev[::-1].astype(np.float64) - z_min) / ez).astype(np.float32)
        np.clip(data, 0.0, 1.0, out=data)  # MuJoCo clips collision above 1: keep exactly [0, 1]
        data.setflags(write=False)
        x0, y0, x1, y1 = hm.extent_m
        return cls(
            heightmap=hm,
            elevation_m=elev,
            hfield_data=data,
            z_min_m=z_min,
            relief_m=ez,
            base_m=config.hfield_base_m,
            center_xy_m=((x0 + x1) / 2.0, (y0 + y1) / 2.0),
            half_size_m=((x1 - x0) / 2.0, (y1 - y0) / 2.0),
            source_heightmap=source,
        )

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the hfield."""
        return self.hfield_data.shape  # type: ignore[return-value]

    @property
    def hfield_size(self) -> tuple[float, float, float, float]:
        """MuJoCo ``size`` attribute ``(rx, ry, ez, bz)``."""
        return (*self.half_size_m, self.relief_m, self.base_m)

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """World z of the physics surface at world ``(x, y)`` (MuJoCo's triangulation).

        Points outside the grid are clamped to its edge.
        """
        rows, cols = self.shape
        dx, dy = self.heightmap.cell_size_m
        x0, y0 = self.heightmap.origin_m
        u = np.clip((np.asarray(x, np.float64) - x0) / dx, 0.0, cols - 1)
        v = np.clip((np.asarray(y, np.float64) - y0) / dy, 0.0, rows - 1)  # MuJoCo row, south = 0
        c = np.minimum(np.floor(u).astype(np.int64), cols - 2)
        r = np.minimum(np.floor(v).astype(np.int64), rows - 2)
        fx = u - c
        fy = v - r
        d = self.hfield_data  # float32 as MuJoCo stores it; MuJoCo scales it in float64

        def h(rr: np.ndarray, cc: np.ndarray) -> np.ndarray:
            return d[rr, cc].astype(np.float64) * self.relief_m + self.z_min_m

        h00, h01 = h(r, c), h(r, c + 1)
        h10, h11 = h(r + 1, c), h(r + 1, c + 1)
        lower = fx >= fy  # triangle (r,c), (r,c+1), (r+1,c+1)
        z_lower = h00 + fx * (h01 - h00) + fy * (h11 - h01)
        z_upper = h00 + fy * (h10 - h00) + fx * (h11 - h10)
        return np.where(lower, z_lower, z_upper)

    def contains(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        """True where ``(x, y)`` lies at least ``margin_m`` inside the grid."""
        cx, cy = self.center_xy_m
        rx, ry = self.half_size_m
        return abs(x - cx) <= rx - margin_m and abs(y - cy) <= ry - margin_m


FIXED_MAP_MAX_MB = 2048.0
"""Largest estimated memory of a whole-map hfield (resample + data), MB; beyond it, page."""
_FIXED_MAP_BYTES_PER_POST = 30  # resample coordinates (2 x 8 B), elevation, data, nodata


def _check_fixed_map_fits(hm: Heightmap, cell_size_m: float) -> None:
    """Refuse, before allocating, a whole-map hfield that would need over FIXED_MAP_MAX_MB."""
    w, h = hm.size_m
    posts = (round(w / cell_size_m) + 1) * (round(h / cell_size_m) + 1)
    need_mb = posts * _FIXED_MAP_BYTES_PER_POST / 1e6
    if need_mb > FIXED_MAP_MAX_MB:
        raise PhysicsError(
            f"physics_cell_size_m={cell_size_m:g}: the whole {w / 1000:.3g} x {h / 1000:.3g} km "
            f"map in one hfield is {posts:,} posts, about {need_mb:,.0f} MB (over "
            f"{FIXED_MAP_MAX_MB:g}); page it (terrain.physics_window_posts, "
            "mjtestbed.physics.paging) or use a coarser cell"
        )


@dataclass(eq=False)
class Scene:
    """An MJCF scene: the arena root, the terrain it holds and the vehicles' attachment frames.

    Attributes:
        root: the dm_control ``mjcf.RootElement`` (arena with everything attached).
        terrain: the :class:`TerrainField` behind the hfield.
        vehicle_names: model names of the attached vehicles (``vehicle_0`` ...), whose elements
            compile as ``vehicle_0/hull`` and so on.
        frames: the attachment frames (each carries the vehicle's free joint).
    """

    root: mjcf.RootElement
    terrain: TerrainField
    vehicle_names: list[str]
    frames: list[mjcf.Element]

    def to_xml_string(self) -> str:
        """The scene as MJCF text (hfield data not inline: set it or reference a file)."""
        return self.root.to_xml_string()


def build_scene(
    terrain: TerrainField | Heightmap,
    n_vehicles: int = 1,
    *,
    vehicle: VehicleConfig | None = None,
    config: PhysicsConfig | None = None,
    hfield_file: str | None = None,
) -> Scene:
    """Build the MJCF arena: hfield terrain, lights and ``n_vehicles`` attached vehicles.

    Args:
        terrain: the terrain (a Heightmap is converted with ``config``).
        n_vehicles: vehicles to attach (each through a frame carrying a free joint).
        vehicle: vehicle config; its μ = tan(θ_max) is also the terrain's friction.
        config: physics settings (timestep, integrator, cone, resampling).
        hfield_file: when given, the hfield asset references this file name (for a scene
            written to disk); otherwise the data is set on the compiled model.

    Raises:
        PhysicsError: for a negative vehicle count.
    """
    vehicle = vehicle or VehicleConfig()
    config = config or PhysicsConfig()
    if n_vehicles < 0:
        raise PhysicsError(f"n_vehicles={n_vehicles} is below 0")
    field_ = (
        terrain
        if isinstance(terrain, TerrainField)
        else TerrainField.from_heightmap(terrain, config)
    )
    root = mjcf.RootElement(model="mjtestbed_scene")
    root.compiler.angle = "radian"
    root.option.timestep = config.timestep_s
    root.option.integrator = config.integrator
    root.option.cone = config.cone
    root.option.jacobian = config.jacobian
    root.visual.headlight.ambient = [0.3, 0.3, 0.3]
    root.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    root.visual.headlight.specular = [0.0, 0.0, 0.0]
    root.visual.map.zfar = 5000.0
    rows, cols = field_.shape
    kwargs = {"file": hfield_file} if hfield_file else {"nrow": rows, "ncol": cols}
    hfield = root.asset.add("hfield", name=TERRAIN_GEOM, size=list(field_.hfield_size), **kwargs)
    root.asset.add(
        "texture",
        name="terrain",
        type="2d",
        builtin="checker",
        rgb1=[0.42, 0.45, 0.33],
        rgb2=[0.38, 0.41, 0.30],
        width=256,
        height=256,
    )
    root.asset.add("material", name="terrain", texture="terrain", texrepeat=[50, 50])
    mu = vehicle.friction
    cx, cy = field_.center_xy_m
    root.worldbody.add(
        "geom",
        name=TERRAIN_GEOM,
        type="hfield",
        hfield=hfield,
        pos=[cx, cy, field_.z_min_m],
        friction=[mu, 0.005, 0.0001],
        contype=TERRAIN_CONTYPE,
        conaffinity=TERRAIN_CONTYPE,
        condim=3,
        material="terrain",
    )
    top = field_.z_min_m + field_.relief_m
    if config.boundary_walls:
        _add_boundary_walls(root, field_, top + config.nodata_wall_height_m, mu)
    root.worldbody.add(
        "light",
        name="sun",
        directional=True,
        pos=[cx, cy, top + 100.0],
        dir=[0.3, 0.2, -1.0],
        diffuse=[0.7, 0.7, 0.7],
        castshadow=False,
    )
    root.worldbody.add(
        "light", name="fill", directional=True, pos=[cx, cy, top + 100.0], dir=[-0.3, -0.2, -1.0]
    )
    names, frames = [], []
    for i in range(n_vehicles):
        name = f"vehicle_{i}"
        frame = root.attach(vehicle_mjcf(vehicle, name))
        # dm_control: a free joint inside an attached model fails; put it on the frame.
        frame.add("freejoint", name=f"{name}_free")
        frame.pos = [cx, cy, top + 2.0 + 3.0 * i]  # placeholder; spawn() places it
        names.append(name)
        frames.append(frame)
    return Scene(root=root, terrain=field_, vehicle_names=names, frames=frames)


def _add_boundary_walls(root: mjcf.RootElement, field_: TerrainField, top_m: float, mu: float):
    """Four 1 m thick boxes just outside the grid, from the hfield base up to ``top_m``."""
    cx, cy = field_.center_xy_m
    rx, ry = field_.half_size_m
    bottom = field_.z_min_m - field_.base_m
    hz = (top_m - bottom) / 2.0
    zc = bottom + hz
    t = 0.5  # half thickness
    g = 0.01  # gap: the edge posts stay terrain (a ray there sees the hfield, not a wall)
    for name, pos, size in (
        ("boundary_west", [cx - rx - g - t, cy, zc], [t, ry + 2 * t, hz]),
        ("boundary_east", [cx + rx + g + t, cy, zc], [t, ry + 2 * t, hz]),
        ("boundary_south", [cx, cy - ry - g - t, zc], [rx, t, hz]),
        ("boundary_north", [cx, cy + ry + g + t, zc], [rx, t, hz]),
    ):
        root.worldbody.add(
            "geom",
            name=name,
            type="box",
            pos=pos,
            size=size,
            friction=[mu, 0.005, 0.0001],
            contype=TERRAIN_CONTYPE,
            conaffinity=TERRAIN_CONTYPE,
            condim=3,
            rgba=[0.5, 0.5, 0.55, 0.25],
        )
