"""Georeference: the world ENU frame (metres) <-> WGS-84 geodetic <-> ECEF, through pyproj.

Convention. The world's horizontal coordinates ``(x, y)`` are a map projection (``crs``) and
``z`` is a height: ``h = alt_m + z`` above the WGS-84 ellipsoid. So a vehicle on the terrain
stays on the terrain in an exercise of any size, and a DEM's posts land on their own latitude
and longitude:

* a map without a CRS (the procedural presets, PNG, ``.npy``) uses a transverse Mercator
  centred on the origin (scale 1, false easting/northing 0, WGS-84): the world point
  ``(0, 0, 0)`` is at ``(origin_lat_deg, origin_lon_deg, origin_alt_m)`` of ``[terrain.geo]``
  (default :data:`DEFAULT_ORIGIN`), x points east and y north there;
* a DEM with a projected CRS (UTM, ...) keeps it: world ``(x, y)`` are that CRS's coordinates;
* a DEM with a geographic CRS was turned into metres by :mod:`mjtestbed.terrain.io` with
  ``dy = Δφ·R`` and the mean ``dx = Δλ·R·cos φ`` from its south-west post; the inverse of that
  is an equirectangular projection on the sphere of radius ``R`` (exact for the posts).

Vectors (velocities, body axes) map through the Jacobian of that chain at the point, so
orientations are exact for the conformal projections and the nearest rotation otherwise.
"""

from __future__ import annotations

import math
from typing import Self

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from mjtestbed.errors import ConfigError
from mjtestbed.terrain.heightmap import EARTH_RADIUS_M, Heightmap

__all__ = [
    "DEFAULT_ORIGIN",
    "WGS84_A_M",
    "WGS84_F",
    "GeoConfig",
    "GeoReference",
    "georeference_for",
]

WGS84_A_M = 6_378_137.0
"""WGS-84 semi-major axis, m."""
WGS84_F = 1.0 / 298.257223563
"""WGS-84 flattening."""

DEFAULT_ORIGIN = (0.0, 0.0, 0.0)
"""``(lat_deg, lon_deg, alt_m)`` of the world origin for a map without a CRS and no config."""

_MAX_ABS_LAT_DEG = 89.0  # a transverse Mercator at the pole is fine, but x east / y north is not
_FD_STEP_M = 1.0  # finite-difference step of the Jacobian (error O(step² / R²))


class GeoConfig(BaseModel):
    """``[terrain.geo]``: the map's geodetic origin (for maps without a CRS) and height datum."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    origin_lat_deg: float | None = Field(
        None,
        ge=-_MAX_ABS_LAT_DEG,
        le=_MAX_ABS_LAT_DEG,
        description="WGS-84 latitude of the world point (0, 0, 0), deg north, [-89, 89]; None "
        "takes it from the DEM's CRS, else 0.",
    )
    origin_lon_deg: float | None = Field(
        None,
        ge=-180.0,
        le=180.0,
        description="WGS-84 longitude of the world point (0, 0, 0), deg east, [-180, 180].",
    )
    origin_alt_m: float = Field(
        0.0,
        ge=-12_000.0,
        le=100_000.0,
        description="Height above the WGS-84 ellipsoid of world z = 0, m (for a DEM: the "
        "geoid undulation, if its elevations are above the geoid).",
    )

    @model_validator(mode="after")
    def _both_or_neither(self) -> Self:
        if (self.origin_lat_deg is None) != (self.origin_lon_deg is None):
            raise ValueError("origin_lat_deg and origin_lon_deg go together: give both or neither")
        return self


def _tmerc(lat_deg: float, lon_deg: float) -> str:
    return (
        f"+proj=tmerc +lat_0={lat_deg!r} +lon_0={lon_deg!r} +k_0=1 +x_0=0 +y_0=0 "
        "+datum=WGS84 +units=m +no_defs +type=crs"
    )


class GeoReference:
    """How world coordinates map to WGS-84 (see the module docstring for the convention).

    Every method takes and returns numpy arrays whose last axis has the 3 components, so one
    call converts one point or many.

    Args:
        crs: the horizontal CRS of world ``(x, y)`` (anything ``pyproj.CRS`` accepts).
        alt_m: height above the ellipsoid of world ``z = 0``, m.
        source: where the georeference came from (``config``, ``dem`` or ``default``).

    Raises:
        ConfigError: the CRS is not a projected CRS PROJ knows.
    """

    def __init__(self, crs: str, alt_m: float = 0.0, *, source: str = "config") -> None:
        from pyproj import CRS, Transformer  # pyproj costs ~0.2 s to import: only when used
        from pyproj.exceptions import CRSError

        try:
            parsed = CRS(crs)
        except CRSError as exc:
            raise ConfigError(f"crs={crs!r} is not a CRS PROJ knows: {exc}") from None
        if not parsed.is_projected:
            raise ConfigError(f"crs={crs!r} is not a projected CRS (world x, y are metres)")
        self.crs = crs
        self.alt_m = float(alt_m)
        self.source = source
        self._to_lonlat = Transformer.from_crs(parsed, CRS("EPSG:4326"), always_xy=True)
        self._to_ecef = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
        lat, lon, _ = self.world_to_geodetic(np.zeros(3))
        self.origin_lat_deg, self.origin_lon_deg = float(lat), float(lon)

    @classmethod
    def at(cls, lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> GeoReference:
        """The georeference of a map without a CRS: world (0, 0, 0) at this geodetic point."""
        if not (abs(lat_deg) <= _MAX_ABS_LAT_DEG and abs(lon_deg) <= 180.0):
            raise ConfigError(
                f"origin ({lat_deg}, {lon_deg}) is outside lat [-89, 89], lon [-180, 180] deg"
            )
        return cls(_tmerc(float(lat_deg), float(lon_deg)), alt_m, source="config")

    def __repr__(self) -> str:
        return (
            f"GeoReference(origin=({self.origin_lat_deg:.9f}, {self.origin_lon_deg:.9f}, "
            f"{self.alt_m:g} m), crs={self.crs!r}, source={self.source!r})"
        )

    # ------------------------------------------------------------------------- points
    def world_to_geodetic(self, p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ``[..., (x, y, z)]`` to ``(lat_deg, lon_deg, h_m)`` arrays."""
        p = np.asarray(p_m, dtype=np.float64)
        lon, lat = self._to_lonlat.transform(p[..., 0], p[..., 1])
        return np.asarray(lat), np.asarray(lon), p[..., 2] + self.alt_m

    def geodetic_to_world(self, lat_deg: np.ndarray, lon_deg: np.ndarray, h_m: np.ndarray):
        """``(lat_deg, lon_deg, h_m)`` to world ``[..., (x, y, z)]``."""
        x, y = self._to_lonlat.transform(lon_deg, lat_deg, direction="INVERSE")
        return np.stack(np.broadcast_arrays(x, y, np.asarray(h_m) - self.alt_m), axis=-1)

    def geodetic_to_ecef(self, lat_deg: np.ndarray, lon_deg: np.ndarray, h_m: np.ndarray):
        """``(lat_deg, lon_deg, h_m)`` on WGS-84 to ECEF ``[..., (X, Y, Z)]``, m."""
        x, y, z = self._to_ecef.transform(lon_deg, lat_deg, h_m)
        return np.stack(np.broadcast_arrays(x, y, z), axis=-1)

    def ecef_to_geodetic(self, e_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ECEF ``[..., (X, Y, Z)]`` to ``(lat_deg, lon_deg, h_m)``."""
        e = np.asarray(e_m, dtype=np.float64)
        lon, lat, h = self._to_ecef.transform(e[..., 0], e[..., 1], e[..., 2], direction="INVERSE")
        return np.asarray(lat), np.asarray(lon), np.asarray(h)

    def world_to_ecef(self, p_m: np.ndarray) -> np.ndarray:
        """World ``[..., (x, y, z)]`` to ECEF ``[..., (X, Y, Z)]``, m."""
        return self.geodetic_to_ecef(*self.world_to_geodetic(p_m))

    def ecef_to_world(self, e_m: np.ndarray) -> np.ndarray:
        """ECEF ``[..., (X, Y, Z)]`` to world ``[..., (x, y, z)]``, m."""
        return self.geodetic_to_world(*self.ecef_to_geodetic(e_m))

    # ------------------------------------------------------------------------- vectors
    def jacobian(self, p_m: np.ndarray) -> np.ndarray:
        """``d ECEF / d world`` at world points ``[..., 3]``, ``[..., 3, 3]`` (central diff.)."""
        p = np.asarray(p_m, dtype=np.float64)
        steps = np.eye(3) * _FD_STEP_M
        pts = np.concatenate([p[..., None, :] + steps, p[..., None, :] - steps], axis=-2)
        e = self.world_to_ecef(pts)
        cols = (e[..., :3, :] - e[..., 3:, :]) / (2.0 * _FD_STEP_M)  # [..., axis, ecef]
        return np.swapaxes(cols, -1, -2)

    def rotation_to_ecef(self, p_m: np.ndarray) -> np.ndarray:
        """The rotation that takes world vectors at ``p_m`` to ECEF ``[..., 3, 3]``.

        The nearest rotation to the Jacobian (polar decomposition): exact for the conformal
        projections (transverse Mercator, UTM), where the Jacobian is a rotation times a scale.
        """
        u, _, vt = np.linalg.svd(self.jacobian(p_m))
        return u @ vt

    def world_vector_to_ecef(self, p_m: np.ndarray, v: np.ndarray) -> np.ndarray:
        """A world vector (e.g. a velocity) at world point ``p_m`` in ECEF components."""
        return np.einsum("...ij,...j->...i", self.jacobian(p_m), np.asarray(v, dtype=np.float64))

    def ecef_vector_to_world(self, p_m: np.ndarray, v: np.ndarray) -> np.ndarray:
        """An ECEF vector at world point ``p_m`` in world components (inverse Jacobian)."""
        return np.linalg.solve(self.jacobian(p_m), np.asarray(v, dtype=np.float64)[..., None])[
            ..., 0
        ]


def _dem_georeference(hm: Heightmap, alt_m: float) -> GeoReference:
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        crs = CRS(hm.crs)
    except CRSError as exc:
        raise ConfigError(f"the DEM's CRS {hm.crs!r} is not one PROJ knows: {exc}") from None
    if crs.is_projected:
        return GeoReference(hm.crs, alt_m, source="dem")
    if not crs.is_geographic or hm.transform is None:
        raise ConfigError(
            f"the DEM's CRS {hm.crs!r} is neither projected nor geographic with a transform; "
            "set [terrain.geo] origin_lat_deg and origin_lon_deg"
        )
    x0, px_w, _, y0, _, px_h = hm.transform
    rows = hm.shape[0]
    lat_sw = y0 + (rows - 0.5) * px_h  # the south-west post (pixel centre), as terrain.io reads it
    lon_sw = x0 + 0.5 * px_w
    mean_cos = float(np.mean(hm.dx_m)) / (math.radians(px_w) * EARTH_RADIUS_M)
    lat_ts = math.degrees(math.acos(min(1.0, mean_cos)))
    eqc = (
        f"+proj=eqc +lat_ts={lat_ts!r} +lat_0={lat_sw!r} +lon_0={lon_sw!r} "
        f"+x_0={hm.origin_m[0]!r} +y_0={hm.origin_m[1]!r} +R={EARTH_RADIUS_M!r} +units=m "
        "+no_defs +type=crs"
    )
    return GeoReference(eqc, alt_m, source="dem")


def georeference_for(hm: Heightmap, config: GeoConfig | None = None) -> GeoReference:
    """The georeference of a map: from the DEM's CRS, else ``[terrain.geo]``, else the default.

    Raises:
        ConfigError: a DEM with a CRS and an origin in the config (the CRS fixes the origin).
    """
    cfg = config if config is not None else GeoConfig()
    if hm.crs is not None:
        if cfg.origin_lat_deg is not None:
            raise ConfigError(
                f"terrain.geo.origin_lat_deg/origin_lon_deg: the DEM's CRS ({hm.crs}) already "
                "places the map; remove them (origin_alt_m still applies)"
            )
        return _dem_georeference(hm, cfg.origin_alt_m)
    if cfg.origin_lat_deg is None:
        lat, lon, _ = DEFAULT_ORIGIN
        geo = GeoReference.at(lat, lon, cfg.origin_alt_m)
        geo.source = "default"
        return geo
    return GeoReference.at(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m)
