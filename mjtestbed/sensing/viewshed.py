"""Viewshed: the posts one observer sees, by an R2-style radial sweep.

The map is split into four wedges around
the observer's post by the dominant axis (east, west, north, south). In a wedge of depth ``L``
posts, ``2 L + 1`` rays leave the observer towards the posts at depth ``L``; at step ``k`` a ray
crosses the post line ``k`` at the exact minor offset ``k m / L`` and reads the terrain there by
linear interpolation between the two posts it passes. All rays advance together: the
elevation-angle tangent ``(z - z_obs) / k`` of every ray is one array row, and a running maximum
over the steps (a Python loop over steps, each ``np.maximum`` over all rays; never a loop per
cell or per ray) gives each ray's horizon. A post is visible when the tangent of its own target
point (its height plus ``target_height_m``) reaches the horizon, at step ``k - 1``, of the ray
passing nearest to it. The per-ray distance factor cancels within a ray, so no square roots are
needed. Steps are processed in blocks that drop the rays that left the grid, so the cost is
about twice the cells of the map whatever the observer's position; index templates are cached
per wedge depth (rounded up to 32) and grid stride.

Approximation error of the viewshed: the exact reference (:func:`viewshed_reference`) tests the
straight segment from the observer to every post with bilinear heights sampled four times per
cell. The sweep differs from it only because a post is judged on its nearest ray's profile (at
most half a cell to the side of the exact segment at the post, less nearer the observer), i.e.
on horizon edges. On smooth random terrain it agrees on 98.1-99.9 % of posts (the tests require
>= 97 %), on 121 x 121 windows of the presets on 99.75 % (``benchmarks/sensing.py``).
"""

from __future__ import annotations

import itertools
import math
from functools import lru_cache
from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.sensing.grid import as_xy, bilinear, grid_for, to_rc
from mjtestbed.sensing.sensor import SensorParams, effective_range_m
from mjtestbed.terrain.heightmap import Heightmap

__all__ = ["viewshed", "viewshed_reference"]

_BUCKET = 32
"""Wedge templates are built for depths rounded up to a multiple of this, so a moving observer
reuses them (at most ``_BUCKET / depth`` extra rays)."""


@lru_cache(maxsize=4)
def _ray_template(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays of a wedge cast to depth ``d``: minor offsets, weights and ``1 / k``.

    Returns:
        lo_minor: (d, 2 d + 1) int32, axis 0 = step k - 1, axis 1 = ray m + d: the post at or
            below the ray's exact minor offset ``k m / d``.
        w: (d, 2 d + 1) float32 interpolation weight of the post above.
        inv_k: (d, 1) float32.
    """
    k = np.arange(1, d + 1, dtype=np.int64)[:, None]
    num = k * np.arange(-d, d + 1, dtype=np.int64)[None, :]
    lo = np.floor_divide(num, d)
    w = ((num - lo * d) / d).astype(np.float32)
    inv_k = (1.0 / np.arange(1, d + 1, dtype=np.float32))[:, None]
    out = (lo.astype(np.int32), w, inv_k)
    for arr in out:
        arr.setflags(write=False)
    return out


@lru_cache(maxsize=8)
def _ray_offsets(d: int, s_major: int, s_minor: int) -> np.ndarray:
    """(d, 2 d + 1) int32 flat elevation offsets of the ray samples' lower posts."""
    lo_minor = _ray_template(d)[0]
    k = np.arange(1, d + 1, dtype=np.int32)[:, None]
    off = lo_minor * np.int32(s_minor) + k * np.int32(s_major)
    off.setflags(write=False)
    return off


@lru_cache(maxsize=4)
def _post_template(d: int) -> tuple[np.ndarray, np.ndarray]:
    """Which horizon entry each post of a depth-``d`` wedge is tested against.

    Returns ``(ph, ph_t)``: ``ph[k - 1, j + d]`` (d, 2 d + 1) int32 is the flat index into a
    (depth, 2 d + 1) horizon array of the ray nearest to post (k, j) at step k - 1
    (``m* = round(j d / k)``, exact integer rounding); ``ph_t`` is its transpose, contiguous,
    for the wedges whose major axis is the column axis. Rows with k = 1 point at entry 0
    (those posts are always visible and overwritten).
    """
    k = np.arange(1, d + 1, dtype=np.int64)[:, None]
    j = np.arange(-d, d + 1, dtype=np.int64)[None, :]
    mstar = np.clip(np.floor_divide(2 * j * d + k, 2 * k), -d, d)
    ph = np.maximum(k - 2, 0) * (2 * d + 1) + mstar + d
    ph[0] = 0
    ph = ph.astype(np.int32)
    ph_t = np.ascontiguousarray(ph.T)
    for arr in (ph, ph_t):
        arr.setflags(write=False)
    return ph, ph_t


def viewshed(
    hm: Heightmap,
    observer_xy: np.ndarray | tuple[float, float],
    params: SensorParams | None = None,
    visibility_m: float | Any | None = None,
) -> np.ndarray:
    """Posts visible from one observer (R2 radial sweep; see the module docstring).

    Args:
        hm: the terrain.
        observer_xy: world ``(x, y)`` (or ``(x, y, z)``, ``z`` ignored) in metres, inside the map.
            The sweep starts at the nearest post; the sensor height is added to the bilinear
            ground elevation under the given point.
        params: the sensor; ``target_height_m`` is the height above each post that must be seen.
        visibility_m: visibility distance in metres or an ``EnvironmentState``.

    Returns:
        ``(rows, cols)`` bool raster aligned with ``hm.elevation_m`` (row 0 north): True where
        the point ``target_height_m`` above the post is visible and within the effective range.

    Raises:
        ConfigError: if the observer is outside the map.
    """
    params = params or SensorParams()
    obs = as_xy(observer_xy, "observer_xy")[0]
    if not hm.contains(obs[0], obs[1]):
        raise ConfigError(f"observer_xy={tuple(obs)} lies outside the map extent {hm.extent_m}")
    g = grid_for(hm)
    rows, cols = g.rows, g.cols
    rng = effective_range_m(params, visibility_m)
    rf, cf = to_rc(g, obs[None, :])
    z_obs = np.float32(float(bilinear(g, rf, cf)[0]) + params.sensor_height_m)
    r0 = int(np.clip(np.rint(rf[0]), 0, rows - 1))
    c0 = int(np.clip(np.rint(cf[0]), 0, cols - 1))
    far = rng >= math.hypot(rows * g.dy, cols * g.dx)
    cap_c = cols if far else math.floor(rng / g.dx)
    cap_r = rows if far else math.floor(rng / g.dy)
    cap_c_minor = cols if far else math.ceil(rng / g.dx)
    cap_r_minor = rows if far else math.ceil(rng / g.dy)
    out = np.zeros((rows, cols), bool)
    elev = g.elev
    # Each wedge is seen through an oriented view of the elevation and of the output in which
    # the major axis runs forward from the observer (axis 0 for N/S, axis 1 for E/W) and the
    # minor axis is centred on it: post (k, j) sits at view[k - 1, j + e_lo] (N/S) or
    # view[j + e_lo, k - 1] (E/W).
    wedges = []
    if c0 < cols - 1:  # east: major = +col, minor = row
        e_lo, e_hi = min(r0, cap_r_minor), min(rows - 1 - r0, cap_r_minor)
        sl = (slice(r0 - e_lo, r0 + e_hi + 1), slice(c0 + 1, c0 + 1 + cap_c))
        wedges.append((True, elev[sl], out[sl], e_lo, e_hi, 1, cols))
    if c0 > 0:  # west
        e_lo, e_hi = min(r0, cap_r_minor), min(rows - 1 - r0, cap_r_minor)
        stop = c0 - 1 - cap_c
        sl = (slice(r0 - e_lo, r0 + e_hi + 1), slice(c0 - 1, stop if stop >= 0 else None, -1))
        wedges.append((True, elev[sl], out[sl], e_lo, e_hi, -1, cols))
    if r0 < rows - 1:  # south: major = +row, minor = col
        e_lo, e_hi = min(c0, cap_c_minor), min(cols - 1 - c0, cap_c_minor)
        sl = (slice(r0 + 1, r0 + 1 + cap_r), slice(c0 - e_lo, c0 + e_hi + 1))
        wedges.append((False, elev[sl], out[sl], e_lo, e_hi, cols, 1))
    if r0 > 0:  # north
        e_lo, e_hi = min(c0, cap_c_minor), min(cols - 1 - c0, cap_c_minor)
        stop = r0 - 1 - cap_r
        sl = (slice(r0 - 1, stop if stop >= 0 else None, -1), slice(c0 - e_lo, c0 + e_hi + 1))
        wedges.append((False, elev[sl], out[sl], e_lo, e_hi, -cols, 1))
    ht_rel = np.float32(params.target_height_m) - z_obs
    base = np.int32(r0 * cols + c0)
    for col_major, zv, ov, e_lo, e_hi, s_major, s_minor in wedges:
        depth = zv.shape[1] if col_major else zv.shape[0]
        d = -(-depth // _BUCKET) * _BUCKET
        horizon = np.full((depth, 2 * d + 1), np.inf, np.float32)
        bounds = _blocks(depth)
        _sweep(g.flat, d, s_major, s_minor, base, z_obs, e_lo, e_hi, bounds, horizon)
        ph, ph_t = _post_template(d)
        hflat = horizon.ravel()
        inv_k = _ray_template(d)[2]
        for k1, k2 in itertools.pairwise(bounds):
            # posts of this block: steps k1..k2-1, minor offsets within the wedge |j| <= k
            j_lo, j_hi = max(-e_lo, -(k2 - 1)), min(e_hi, k2 - 1)
            a, b = j_lo + e_lo, j_hi + e_lo + 1
            jj = np.abs(np.arange(j_lo, j_hi + 1))
            kk = np.arange(k1, k2)
            if col_major:
                zt = zv[a:b, k1 - 1 : k2 - 1] + ht_rel
                zt *= inv_k[k1 - 1 : k2 - 1, 0][None, :]
                vis = zt >= hflat[ph_t[j_lo + d : j_hi + d + 1, k1 - 1 : k2 - 1]]
                np.copyto(ov[a:b, k1 - 1 : k2 - 1], vis, where=jj[:, None] <= kk[None, :])
            else:
                zt = zv[k1 - 1 : k2 - 1, a:b] + ht_rel
                zt *= inv_k[k1 - 1 : k2 - 1]
                vis = zt >= hflat[ph[k1 - 1 : k2 - 1, j_lo + d : j_hi + d + 1]]
                np.copyto(ov[k1 - 1 : k2 - 1, a:b], vis, where=jj[None, :] <= kk[:, None])
    # the observer's post and its 8 neighbours are always visible
    out[max(r0 - 1, 0) : r0 + 2, max(c0 - 1, 0) : c0 + 2] = True
    # exact range mask on the post positions; nodata posts are never visible
    if not far:
        rr = ((np.arange(rows) - r0) * g.dy) ** 2
        cc = ((np.arange(cols) - c0) * g.dx) ** 2
        out &= (rr[:, None] + cc[None, :]) <= rng * rng
    if hm.nodata.any():
        out &= ~hm.nodata
    return out


def _blocks(depth: int) -> list[int]:
    """Step-block bounds ``[1, ..., depth + 1]``: geometric near the observer, then linear."""
    b = {1, depth + 1}
    b.update(max(1, depth >> s) for s in (6, 5, 4, 3, 2))
    b.update(range(max(1, depth // 4), depth + 1, max(1, depth // 12)))
    return sorted(b)


def _sweep(
    z: np.ndarray,
    d: int,
    s_major: int,
    s_minor: int,
    base: np.int32,
    z_obs: np.float32,
    e_lo: int,
    e_hi: int,
    bounds: list[int],
    horizon: np.ndarray,
) -> None:
    """Fill ``horizon[k - 1, m + d]``: the running max of the elevation tangent along each ray.

    A block of steps only casts the rays still inside the grid (or the range) at its first
    step (a ray leaving it never re-enters), so an observer near an edge does not pay for the
    rays that left. Entries of rays not cast stay +inf; no post inside the grid selects them.
    Samples read with ``mode="clip"`` past a ray's exit are garbage that only follows the ray's
    in-grid samples, and the horizon only looks backwards.
    """
    lo_all = _ray_offsets(d, s_major, s_minor)
    _, w_all, inv_k = _ray_template(d)
    mx = np.maximum
    for k1, k2 in itertools.pairwise(bounds):
        m_lo = max(-d, math.floor(-(e_lo + 1) * d / k1))
        m_hi = min(d, math.ceil((e_hi + 1) * d / k1))
        a, b = m_lo + d, m_hi + d + 1
        idx = lo_all[k1 - 1 : k2 - 1, a:b] + base
        s = np.take(z, idx, mode="clip")
        idx += np.int32(s_minor)
        hi = np.take(z, idx, mode="clip")
        hi -= s
        hi *= w_all[k1 - 1 : k2 - 1, a:b]
        s += hi
        s -= z_obs
        s *= inv_k[k1 - 1 : k2 - 1]
        blk = horizon[k1 - 1 : k2 - 1, a:b]
        blk[...] = s
        if k1 > 1:
            mx(horizon[k1 - 2, a:b], blk[0], out=blk[0])
        for r in range(1, k2 - k1):
            mx(blk[r - 1], blk[r], out=blk[r])


def viewshed_reference(
    hm: Heightmap,
    observer_xy: tuple[float, float],
    params: SensorParams | None = None,
    visibility_m: float | None = None,
    samples_per_cell: int = 4,
) -> np.ndarray:
    """Brute-force viewshed: the exact segment to every post, one post at a time.

    Slow (a Python loop over posts); for small grids in tests and the benchmark.
    Returns ``(rows, cols)`` bool like :func:`viewshed`.
    """
    params = params or SensorParams()
    g = grid_for(hm)
    rows, cols = hm.shape
    rng = effective_range_m(params, visibility_m)
    rf, cf = hm.xy_to_rc(observer_xy[0], observer_xy[1])
    z_obs = float(bilinear(g, np.atleast_1d(rf), np.atleast_1d(cf))[0]) + params.sensor_height_m
    r0, c0 = int(np.rint(rf)), int(np.rint(cf))
    out = np.zeros((rows, cols), bool)
    dy, dx = g.dy, g.dx
    for r in range(rows):
        for c in range(cols):
            dist = math.hypot((r - r0) * dy, (c - c0) * dx)
            if dist > rng or hm.nodata[r, c]:
                continue
            steps = max(abs(r - r0), abs(c - c0))
            if steps <= 1:
                out[r, c] = True
                continue
            n = steps * samples_per_cell
            t = np.arange(1, n) / n
            h = bilinear(g, r0 + t * (r - r0), c0 + t * (c - c0))
            z_t = float(hm.elevation_m[r, c]) + params.target_height_m
            out[r, c] = bool(np.all(h <= z_obs + t * (z_t - z_obs) + 1e-4))
    return out
