"""The map a twin draws on: terrain, class colours and a hillshade background."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.terrain.heightmap import Heightmap

__all__ = ["CLASS_COLORS", "TwinTerrain", "background_rgb", "hillshade"]


CLASS_COLORS: dict[int, tuple[int, int, int]] = {
    int(TerrainClass.NO_GO): (190, 60, 50),
    int(TerrainClass.KEY_TERRAIN): (225, 190, 60),
    int(TerrainClass.MOBILITY_CORRIDOR): (95, 160, 85),
}


@dataclass(frozen=True, eq=False)
class TwinTerrain:
    """The map a twin draws on.

    Attributes:
        heightmap: the terrain (LOS and viewsheds are computed on it).
        classes: ``(rows, cols)`` uint8 TerrainClass codes, row 0 north, or None (drawn grey).
    """

    heightmap: Heightmap
    classes: np.ndarray | None = None

    @classmethod
    def from_heightmap(
        cls, hm: Heightmap, slope_max_deg: float = 30.0, key_percentile: float = 80.0
    ) -> TwinTerrain:
        """Classify ``hm`` with the terrain analysis and wrap it."""
        from mjtestbed.terrain.analysis import analyze

        return cls(hm, analyze(hm, slope_max_deg, key_percentile).classes)

    @classmethod
    def from_preset(cls, name: str, seed: int = 0, size: int | None = None) -> TwinTerrain:
        """A shipped terrain preset (``terrain/*.toml``), classified with the defaults."""
        from mjtestbed.terrain.presets import generate_preset

        return cls.from_heightmap(generate_preset(name, seed=seed, size=size))

    @classmethod
    def from_file(cls, path: str | Path) -> TwinTerrain:
        """A heightmap file (PNG + JSON sidecar, .npy, GeoTIFF), classified with the defaults."""
        from mjtestbed.terrain.io import read_heightmap

        return cls.from_heightmap(read_heightmap(path))


def hillshade(hm: Heightmap, azimuth_deg: float = 315.0, altitude_deg: float = 45.0) -> np.ndarray:
    """Lambertian hillshade in [0, 1], ``(rows, cols)`` float32, row 0 north.

    The light comes from ``azimuth_deg`` (clockwise from north) at ``altitude_deg`` above the
    horizon, the usual cartographic convention (GDAL ``gdaldem hillshade``).
    """
    z = hm.elevation_m.astype(np.float32)
    dx, dy = hm.cell_size_m
    dz_drow, dz_dcol = np.gradient(z, dy, dx)
    dzdx, dzdy = dz_dcol, -dz_drow  # east, north
    az, alt = math.radians(azimuth_deg), math.radians(altitude_deg)
    lx, ly, lz = math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)
    shade = (lz - lx * dzdx - ly * dzdy) / np.sqrt(1.0 + dzdx * dzdx + dzdy * dzdy)
    return np.clip(shade, 0.0, 1.0).astype(np.float32)


def background_rgb(terrain: TwinTerrain) -> np.ndarray:
    """``(rows, cols, 3)`` uint8: class colours modulated by the hillshade."""
    hm = terrain.heightmap
    shade = hillshade(hm)
    if terrain.classes is not None:
        lut = np.full((256, 3), 128, np.uint8)
        for code, rgb in CLASS_COLORS.items():
            lut[code] = rgb
        base = lut[terrain.classes].astype(np.float32)
    else:
        base = np.full((*hm.shape, 3), 150.0, np.float32)
    rgb = base * (0.45 + 0.55 * shade)[..., None]
    rgb[hm.nodata] = (30, 30, 30)
    return np.clip(rgb, 0, 255).astype(np.uint8)
