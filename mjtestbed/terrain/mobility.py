"""Footprint-aware mobility classes: the slope a vehicle meets, not the slope of one cell.

The paper's classifier (eq. 1-4, :func:`mjtestbed.terrain.analysis.analyze`) judges a point: a
cell is NO_GO when its own slope exceeds θ_max. A vehicle stands on a footprint (the M113-class
carrier's tracks span 4.25 m x 2.31 m), and on rough ground the ground under its tracks can be
steeper than the cell under its centre. The *footprint classifier* judges a cell by the slope
the vehicle takes when its centre stands there, at any heading:

* ``max`` (the default): the steepest point slope within ``footprint_radius_m``, so no part of
  the vehicle stands on ground the point classifier calls NO_GO (it equals a clearance of the
  footprint radius from every point NO_GO cell). Measured: a route planned on the plane-fit
  classes ran along a 2 m wide band of 29.7° cells beside NO_GO, and the vehicle, turning hard
  there, lost traction and slid onto the steeper ground;
* ``plane``: the slope of the least-squares plane through the elevations within
  ``footprint_radius_m`` of the cell (the attitude a rigid vehicle settles to).

A cell is NO_GO under the footprint classifier when its point class is NO_GO, when its footprint
slope exceeds θ_max, when the ground inside the footprint departs from its plane by more than the
hull's ground clearance (``max_relief_m``: a crest or a ditch that would high-centre it), or when
the footprint reaches nodata or comes within ``edge_margin_m`` of the map edge (the physics
rings the map with walls). Key terrain is the
same elevation rule as the paper's. ``classifier = "point"`` reproduces the paper exactly.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy import ndimage

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError
from mjtestbed.terrain.analysis import TerrainAnalysis, analyze
from mjtestbed.terrain.heightmap import Heightmap

Classifier = Literal["point", "footprint"]
FootprintMethod = Literal["plane", "max"]

FOOTPRINT_RADIUS_M = 2.45
"""Default footprint radius, metres: the hull's half-length (2.43 m), so the disk holds the
sprocket-to-idler track length of the M113-class carrier at any heading."""

_NO_GO = np.uint8(TerrainClass.NO_GO)


class MobilityConfig(BaseModel):
    """How cells are classified for mobility (which slope is compared with θ_max)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    classifier: Classifier = Field(
        "footprint",
        description=(
            "'footprint' judges the slope over the vehicle's footprint (consistent with the "
            "physics); 'point' is the paper's per-cell classifier (eq. 1-4, Table 1)."
        ),
    )
    footprint_radius_m: float = Field(
        FOOTPRINT_RADIUS_M,
        gt=0.0,
        le=50.0,
        description="Radius of the disk the footprint slope is taken over, metres.",
    )
    footprint_method: FootprintMethod = Field(
        "max",
        description=(
            "'max' (default): the steepest point slope inside the footprint disk, so no part "
            "of the vehicle stands on NO_GO ground and a route keeps its width from it; "
            "'plane': the slope of the least-squares plane over the disk (the static tilt)."
        ),
    )
    edge_margin_m: float = Field(
        5.0,
        ge=0.0,
        le=1000.0,
        description=(
            "Footprint classifier: cells closer than this to the map edge are NO_GO, metres: "
            "the hull's half-diagonal (2.78 m, clear of the boundary walls at any heading) plus "
            "the ~2 m a hard turn on a steep slope slides (measured)."
        ),
    )
    max_relief_m: float | None = Field(
        0.45,
        gt=0.0,
        description=(
            "Footprint classifier: a cell is NO_GO when the ground inside the footprint departs "
            "from its fitted plane by more than this, metres (the hull's 0.45 m ground "
            "clearance: a sharp crest or a pit would high-centre it); None disables."
        ),
    )


def _disk_offsets(radius_m: float, dx: float, dy: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer (row, col) offsets of the posts within ``radius_m`` of a post."""
    hr, hc = int(np.floor(radius_m / dy)), int(np.floor(radius_m / dx))
    r, c = np.mgrid[-hr : hr + 1, -hc : hc + 1]
    inside = (r * dy) ** 2 + (c * dx) ** 2 <= radius_m**2 + 1e-9
    return r[inside], c[inside]


def _disk(radius_m: float, dx: float, dy: float) -> np.ndarray:
    """Boolean disk kernel of the posts within ``radius_m``."""
    r, c = _disk_offsets(radius_m, dx, dy)
    hr, hc = int(np.abs(r).max()), int(np.abs(c).max())
    k = np.zeros((2 * hr + 1, 2 * hc + 1), bool)
    k[r + hr, c + hc] = True
    return k


def footprint_disk(hm: Heightmap, radius_m: float) -> np.ndarray:
    """The boolean disk of the posts within ``radius_m`` on ``hm``'s grid (its mean column
    spacing and its row spacing): the structure a footprint margin is dilated with."""
    return _disk(radius_m, float(np.mean(hm.dx_m)), float(hm.dy_m))


def footprint_slope_deg(
    hm: Heightmap,
    radius_m: float = FOOTPRINT_RADIUS_M,
    method: FootprintMethod = "max",
    slope_method: str = "central",
) -> np.ndarray:
    """Slope over a disk of ``radius_m`` around every post, degrees, ``(rows, cols)`` float32.

    ``plane`` fits ``z = a + b·x + c·y`` by least squares to the posts in the disk (the fitted
    gradient is a correlation with the disk's x and y moments, exact for any plane) and returns
    ``atan(hypot(b, c))``; the map is extended beyond its edge by odd reflection (exact for a
    plane). ``max`` is the largest point slope (``slope_method``) within the disk. Nodata cells
    are filled from their neighbours for the fit (they are NO_GO anyway).

    Args:
        hm: the heightmap (the mean east-west spacing sets the disk; each row's own spacing
            scales its x gradient).
        radius_m: disk radius in metres (> 0; below half a cell it is the point slope).
        method: ``"plane"`` or ``"max"``.
        slope_method: point slope method of ``max`` (``"central"`` or ``"horn"``).

    Raises:
        ConfigError: for a bad radius or method.
    """
    from mjtestbed.terrain.analysis import slope_deg

    if not (np.isfinite(radius_m) and radius_m > 0.0):
        raise ConfigError(f"footprint_radius_m={radius_m!r} must be finite and > 0 m")
    if method not in ("plane", "max"):
        raise ConfigError(f"footprint_method={method!r} is not one of plane, max")
    dx_mean, dy = float(np.mean(hm.dx_m)), float(hm.dy_m)
    if method == "max":
        point = slope_deg(hm, slope_method)
        return ndimage.maximum_filter(point, footprint=_disk(radius_m, dx_mean, dy), mode="nearest")
    r, c = _disk_offsets(radius_m, dx_mean, dy)
    if r.size < 3 or not (np.any(r) and np.any(c)):
        return slope_deg(hm, "central")
    hr, hc = int(np.abs(r).max()), int(np.abs(c).max())
    kx = np.zeros((2 * hr + 1, 2 * hc + 1))
    ky = np.zeros_like(kx)
    # Least squares over a symmetric disk: the x, y and constant columns are orthogonal, so
    # b = Σ c_k E_k / (dx Σ c_k²) and c = Σ (-r_k) E_k / (dy Σ r_k²) (row 0 is north: y = -row).
    kx[r + hr, c + hc] = c / float(np.sum(c * c))
    ky[r + hr, c + hc] = -r / float(np.sum(r * r))
    elev = np.pad(
        np.asarray(hm.elevation_m, np.float64),
        ((hr, hr), (hc, hc)),
        mode="reflect",
        reflect_type="odd",
    )
    rows, cols = hm.shape
    crop = (slice(hr, hr + rows), slice(hc, hc + cols))
    gx = ndimage.correlate(elev, kx, mode="nearest")[crop]
    gy = ndimage.correlate(elev, ky, mode="nearest")[crop]
    gx /= np.asarray(hm.dx_m, np.float64)[:, None]
    gy /= dy
    return np.degrees(np.arctan(np.hypot(gx, gy))).astype(np.float32)


def footprint_relief_m(hm: Heightmap, radius_m: float = FOOTPRINT_RADIUS_M) -> np.ndarray:
    """Largest departure of the ground from its least-squares plane within the footprint disk.

    For each post, fits ``z = a + b·x + c·y`` to the posts within ``radius_m`` and returns
    ``max |E_k − (a + b·x_k + c·y_k)|`` over them, metres, ``(rows, cols)`` float32: 0 on any
    plane, large on a crest, a ditch or a step (what high-centres a vehicle). Edges are
    extended by odd reflection.

    Raises:
        ConfigError: for a bad radius.
    """
    if not (np.isfinite(radius_m) and radius_m > 0.0):
        raise ConfigError(f"footprint_radius_m={radius_m!r} must be finite and > 0 m")
    dx_mean, dy = float(np.mean(hm.dx_m)), float(hm.dy_m)
    r, c = _disk_offsets(radius_m, dx_mean, dy)
    rows, cols = hm.shape
    if r.size < 3:
        return np.zeros((rows, cols), np.float32)
    hr, hc = int(np.abs(r).max()), int(np.abs(c).max())
    elev = np.pad(
        np.asarray(hm.elevation_m, np.float64),
        ((hr, hr), (hc, hc)),
        mode="reflect",
        reflect_type="odd",
    )

    def shifted(dr: int, dc: int) -> np.ndarray:
        return elev[hr + dr : hr + dr + rows, hc + dc : hc + dc + cols]

    # Least squares over a symmetric disk: the columns 1, c, r are orthogonal, so the plane's
    # coefficients are three correlations.
    k1, kc, kr = (np.zeros((2 * hr + 1, 2 * hc + 1)) for _ in range(3))
    k1[r + hr, c + hc] = 1.0 / r.size
    kc[r + hr, c + hc] = c / (float(np.sum(c * c)) or 1.0)
    kr[r + hr, c + hc] = r / (float(np.sum(r * r)) or 1.0)
    crop = (slice(hr, hr + rows), slice(hc, hc + cols))
    mean, bc, br = (ndimage.correlate(elev, k, mode="nearest")[crop] for k in (k1, kc, kr))
    # float32 from here (residuals of a few cm are what matters; half the memory traffic).
    mean, bc, br = (np.asarray(v, np.float32) for v in (mean, bc, br))
    out = np.zeros((rows, cols), np.float32)
    tmp = np.empty_like(out)
    for a, b in zip(r, c, strict=True):
        np.subtract(shifted(a, b), mean, out=tmp, casting="unsafe")
        tmp -= np.float32(b) * bc
        tmp -= np.float32(a) * br
        np.abs(tmp, out=tmp)
        np.maximum(out, tmp, out=out)
    return out


def mobility_analysis(
    hm: Heightmap,
    slope_max_deg: float = 30.0,
    key_percentile: float = 80.0,
    mobility: MobilityConfig | None = None,
    method: str = "central",
) -> TerrainAnalysis:
    """The terrain analysis a planner and a sampler should use: classes consistent with physics.

    With ``mobility.classifier == "point"`` this is exactly
    :func:`~mjtestbed.terrain.analysis.analyze`. With ``"footprint"`` (the default), cells
    whose footprint slope exceeds θ_max, whose footprint relief exceeds ``max_relief_m``, or
    whose footprint reaches nodata or leaves the map, become NO_GO too;
    ``slope_deg`` stays the paper's point slope (fuel, telemetry), and
    :attr:`TerrainAnalysis.mobility_slope_deg` holds the footprint slope the classes judged.

    Raises:
        ConfigError: a threshold, radius or method is out of range.
    """
    mobility = mobility or MobilityConfig()
    base = analyze(hm, slope_max_deg, key_percentile, method)
    if mobility.classifier == "point":
        return base
    fp = footprint_slope_deg(
        hm, mobility.footprint_radius_m, mobility.footprint_method, slope_method=method
    )
    classes = base.classes.copy()
    no_go = fp > np.float32(slope_max_deg)
    if mobility.max_relief_m is not None:
        no_go |= footprint_relief_m(hm, mobility.footprint_radius_m) > mobility.max_relief_m
    disk = footprint_disk(hm, mobility.footprint_radius_m)
    if hm.nodata.any():
        no_go |= ndimage.binary_dilation(hm.nodata, structure=disk)
    # A footprint that leaves the map stands on unknown ground, and the physics rings the map
    # with walls: the border band (the disk's half-width, at least edge_margin_m) is NO_GO.
    # Measured: a greedy route 4 m from the edge on a 28° slope slid 2.3 m in a hard turn and
    # pinned the hull against the wall (Experiment B run 127 with a 2.45 m band).
    rows, cols = hm.shape
    dx_min = float(np.min(hm.dx_m))
    hr = max(disk.shape[0] // 2, int(np.ceil(mobility.edge_margin_m / float(hm.dy_m) - 1e-9)))
    hc = max(disk.shape[1] // 2, int(np.ceil(mobility.edge_margin_m / dx_min - 1e-9)))
    hr, hc = min(hr, (rows + 1) // 2), min(hc, (cols + 1) // 2)
    if hr:
        no_go[:hr] = no_go[-hr:] = True
    if hc:
        no_go[:, :hc] = no_go[:, -hc:] = True
    classes[no_go] = _NO_GO
    return replace(
        base,
        classes=classes,
        classifier="footprint",
        footprint_radius_m=float(mobility.footprint_radius_m),
        footprint_method=mobility.footprint_method,
        footprint_slope_deg=fp,
    )
