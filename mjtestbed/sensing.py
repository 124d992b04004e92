"""Line of sight over a Heightmap: entity-to-entity visibility and viewsheds, vectorised.

Model (every function):

* Heights are above ground level (AGL): a sensor sits ``sensor_height_m`` above the bilinear
  terrain under the observer's ``(x, y)``, and a target is seen when the point
  ``target_height_m`` above the terrain under it is. The entity's own ``z`` is ignored, so a
  vehicle's body offset or physics jitter never changes what is visible.
* The effective range is ``min(max_range_m, visibility_m)``, ``visibility_m`` from the
  manifest's ``EnvironmentState`` (fog, night). Nothing farther is seen.
* A sight line is clear when no terrain sample between its ends rises above it (grazing counts
  as clear). Nodata cells hold their nearest valid neighbour's height (see
  :class:`~mjtestbed.terrain.heightmap.Heightmap`); in a viewshed they are never visible. The
  Earth's curvature is ignored (8 cm at 1 km).

Entity to entity (:func:`visibility_matrix`, :func:`visible_entities`): a segment is sampled at
``K`` interior fractions ``t = k / (K + 1)`` with bilinear heights, where
``K = ceil(min(range, map diagonal) / step_m)`` (``step_m`` defaults to one cell) capped at
``max_samples`` (64). Until the cap a ray is checked at grid resolution; past it the samples are
``d / (K + 1)`` apart and a blocking feature narrower than that can be missed: the only
approximation (``max_samples`` trades it for time). Both directions of a pair share one terrain
profile; only the sight lines differ (they differ when sensor and target heights differ).
Two implementations give identical answers (same float32 arithmetic and sample fractions):

* a fused numba kernel (default): per pair, the midpoint sample first, then a certainly-clear
  test (the lower end of each sight line at or above the terrain maximum under the pair's
  bounding box, from a 2-D sparse table of block maxima), then the other samples in
  bit-reversed (coarse-to-fine) order, stopping at the first blocking one;
* numpy (``use_numba=False``): all pairs at once as ``(K, pairs)`` arrays in stages — 3
  samples, the bound, 7 samples, all ``K`` — each stage only for the pairs still undecided.
  The coarse samples are a subset of the fine ones, so the stages only skip work.

Viewshed (:func:`viewshed`): an R2-style radial sweep. The map is split into four wedges around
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
from pydantic import BaseModel, ConfigDict, Field

from mjtestbed.errors import ConfigError
from mjtestbed.terrain.heightmap import Heightmap

__all__ = [
    "SensorParams",
    "effective_range_m",
    "los_reference",
    "observed_manifest",
    "viewshed",
    "viewshed_reference",
    "visibility_matrix",
    "visible_entities",
]


def _fused():
    """The numba kernels module, imported on first use, or None without numba (the numpy
    path then answers with the same result, several times slower)."""
    global _KERNELS
    if _KERNELS is None:
        try:
            from mjtestbed import _sensing_kernels
        except ImportError:  # pragma: no cover - numba is a dependency
            _KERNELS = False
        else:
            _KERNELS = _sensing_kernels
    return _KERNELS or None


_KERNELS: Any = None


@lru_cache(maxsize=8)
def _sample_plan(k: int) -> tuple[np.ndarray, np.ndarray]:
    """``t_all`` (k + 1,) float32 (``t_all[i] = i / (k + 1)``) and the coarse-to-fine order."""
    t_all = np.arange(0, k + 1, dtype=np.float32) / np.float32(k + 1)
    kern = _fused()
    order = kern.coarse_to_fine(k) if kern else np.arange(1, k + 1)
    return t_all, order


class SensorParams(BaseModel):
    """Sensor geometry for line of sight (all heights above ground level)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    sensor_height_m: float = Field(
        2.0, ge=0.0, description="Sensor height above the terrain under the observer, metres."
    )
    target_height_m: float = Field(
        1.0, ge=0.0, description="Height above the terrain of the point that must be seen, metres."
    )
    max_range_m: float = Field(
        2000.0, gt=0.0, description="Sensor range in metres; capped further by visibility."
    )
    step_m: float | None = Field(
        None,
        gt=0.0,
        description="Sample spacing along entity-to-entity rays in metres (default: one cell).",
    )
    max_samples: int = Field(
        64, ge=1, le=4096, description="Cap on samples per entity-to-entity ray."
    )


def effective_range_m(params: SensorParams, visibility_m: float | Any | None = None) -> float:
    """``min(max_range_m, visibility_m)``.

    Args:
        params: the sensor.
        visibility_m: a distance in metres, an object with a ``visibility_m`` attribute (the
            ICD's ``EnvironmentState``), or None for no visibility limit.
    """
    vis = getattr(visibility_m, "visibility_m", visibility_m)
    if vis is None:
        return float(params.max_range_m)
    vis = float(vis)
    if not vis >= 0.0:
        raise ConfigError(f"visibility_m={vis!r} must be >= 0 m")
    return min(float(params.max_range_m), vis)


# ------------------------------------------------------------------------------------------
# entity-to-entity line of sight
# ------------------------------------------------------------------------------------------
class _Grid:
    """Flat float32 elevation, the world-to-grid affine map and a block range-max table.

    Cached per Heightmap. The range-max table (a 2-D sparse table over blocks of ``block``
    posts) bounds the terrain under any axis-aligned box in O(1): a sight line whose lower end
    clears the maximum under the segment's bounding box is certainly clear.
    """

    def __init__(self, hm: Heightmap) -> None:
        self.rows, self.cols = hm.shape
        self.elev = hm.elevation_m
        self.flat = np.ascontiguousarray(hm.elevation_m, np.float32).ravel()
        self.dx, self.dy = hm.cell_size_m
        self.x0, self.y0 = hm.origin_m
        self.rmax = self.rows - 1  # row = (rows - 1) - (y - y0) / dy
        self._table: np.ndarray | None = None
        self._coef: np.ndarray | None = None

    @property
    def coef(self) -> np.ndarray:
        """(rows * cols, 4) float32 bilinear coefficients of the cell whose north-west post is i.

        ``z(fr, fc) = a + fc b + fr (c + fc d)`` with ``a = z00, b = z01 - z00, c = z10 - z00,
        d = z11 - z10 - z01 + z00``; one gather of 16 contiguous bytes per sample instead of
        four scattered ones. Cells of the last row/column repeat their edge posts, so a sample
        on the far edge needs no clipping.
        """
        if self._coef is None:
            e = np.asarray(self.elev, np.float32)
            q = np.empty((self.rows, self.cols, 4), np.float32)
            q[..., 0] = e
            q[:, :-1, 1] = e[:, 1:]
            q[:, -1, 1] = e[:, -1]
            q[:-1, :, 2] = e[1:]
            q[-1, :, 2] = e[-1]
            q[:-1, :-1, 3] = e[1:, 1:]
            q[-1, :-1, 3] = e[-1, 1:]
            q[:, -1, 3] = q[:, -1, 2]
            coef = np.empty_like(q)
            coef[..., 0] = q[..., 0]
            coef[..., 1] = q[..., 1] - q[..., 0]
            coef[..., 2] = q[..., 2] - q[..., 0]
            coef[..., 3] = q[..., 3] - q[..., 2] - q[..., 1] + q[..., 0]
            self._coef = coef.reshape(-1, 4)
        return self._coef

    def _build_table(self) -> np.ndarray:
        self.block = max(1, -(-max(self.rows, self.cols) // 128))
        b = self.block
        nbr, nbc = -(-self.rows // b), -(-self.cols // b)
        pad = np.full((nbr * b, nbc * b), -np.inf, np.float32)
        pad[: self.rows, : self.cols] = self.elev
        base = pad.reshape(nbr, b, nbc, b).max(axis=(1, 3))
        li, lj = int(nbr).bit_length(), int(nbc).bit_length()
        table = np.empty((li, lj, nbr, nbc), np.float32)
        table[0, 0] = base
        for i in range(li):
            if i > 0:
                h = 1 << (i - 1)
                prev = table[i - 1, 0]
                table[i, 0] = np.maximum(prev, prev[np.minimum(np.arange(nbr) + h, nbr - 1)])
            for j in range(1, lj):
                h = 1 << (j - 1)
                prev = table[i, j - 1]
                table[i, j] = np.maximum(prev, prev[:, np.minimum(np.arange(nbc) + h, nbc - 1)])
        self.nbr, self.nbc = nbr, nbc
        self.log2 = np.array(
            [0, *(int(n).bit_length() - 1 for n in range(1, 1 + max(nbr, nbc)))], np.int32
        )
        return table

    @property
    def table(self) -> np.ndarray:
        """The (levels_r, levels_c, blocks_r, blocks_c) float32 sparse table of block maxima."""
        if self._table is None:
            self._table = self._build_table()
        return self._table

    def box_max(
        self, r_lo: np.ndarray, r_hi: np.ndarray, c_lo: np.ndarray, c_hi: np.ndarray
    ) -> np.ndarray:
        """Upper bound of the bilinear terrain over fractional-post boxes (any shape), float32."""
        t, b = self.table.ravel(), self.block
        nbr, nbc = self.nbr, self.nbc
        br1 = r_lo.astype(np.int32) // b
        br2 = np.minimum(np.ceil(r_hi).astype(np.int32) // b, nbr - 1)
        bc1 = c_lo.astype(np.int32) // b
        bc2 = np.minimum(np.ceil(c_hi).astype(np.int32) // b, nbc - 1)
        i = np.take(self.log2, br2 - br1 + 1)
        j = np.take(self.log2, bc2 - bc1 + 1)
        r2 = br2 + 1 - np.left_shift(1, i)
        c2 = bc2 + 1 - np.left_shift(1, j)
        lev = (i * self._table.shape[1] + j) * (nbr * nbc)
        r1 = lev + br1 * nbc
        r2 = lev + r2 * nbc
        return np.maximum(
            np.maximum(np.take(t, r1 + bc1), np.take(t, r2 + bc1)),
            np.maximum(np.take(t, r1 + c2), np.take(t, r2 + c2)),
        )


_GRID_CACHE: dict[int, tuple[Heightmap, _Grid]] = {}


def _grid(hm: Heightmap) -> _Grid:
    hit = _GRID_CACHE.get(id(hm))
    if hit is not None and hit[0] is hm:
        return hit[1]
    if len(_GRID_CACHE) > 8:
        _GRID_CACHE.clear()
    g = _Grid(hm)
    _GRID_CACHE[id(hm)] = (hm, g)
    return g


def _rc(g: _Grid, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fractional (row, col) of world points, float64 (n,)."""
    col = (xy[:, 0] - g.x0) / g.dx
    row = g.rmax - (xy[:, 1] - g.y0) / g.dy
    return row, col


def _bilinear(g: _Grid, row: np.ndarray, col: np.ndarray) -> np.ndarray:
    """Bilinear elevation at fractional posts (any shape, clamped to the grid), float32."""
    r = np.clip(row, 0.0, g.rows - 1.0)
    c = np.clip(col, 0.0, g.cols - 1.0)
    r0 = np.minimum(r.astype(np.int32), g.rows - 2)
    c0 = np.minimum(c.astype(np.int32), g.cols - 2)
    fr = (r - r0).astype(np.float32)
    fc = (c - c0).astype(np.float32)
    i = r0 * g.cols + c0
    f = g.flat
    top = f[i]
    top += fc * (f[i + 1] - top)
    bot = f[i + g.cols]
    bot += fc * (f[i + g.cols + 1] - bot)
    top += fr * (bot - top)
    return top


@lru_cache(maxsize=16)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.triu_indices(n, 1)
    return a.astype(np.intp), b.astype(np.intp)


def _as_xy(points: np.ndarray | Any, name: str) -> np.ndarray:
    arr = np.asarray(points, np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ConfigError(f"{name} must have shape (n, 2) or (n, 3), got {arr.shape}")
    if not np.isfinite(arr[:, :2]).all():
        raise ConfigError(f"{name} holds non-finite coordinates")
    return arr[:, :2]


def _profile_clear(
    g: _Grid,
    ra: np.ndarray,
    ca: np.ndarray,
    rb: np.ndarray,
    cb: np.ndarray,
    ga: np.ndarray,
    gb: np.ndarray,
    t: np.ndarray,
    heights: list[tuple[float, float]],
) -> list[np.ndarray]:
    """Sample every segment a->b at fractions ``t`` (K,) at once, bilinear heights.

    ``ra..gb`` are (P,) float32 rows, cols and ground elevations of the ends. Returns one (P,)
    bool per ``(height at a, height at b)`` entry: no sample rises above the sight line.
    """
    # (K, P) layout: reductions run over axis 0, vectorised across pairs.
    t = t[:, None]
    r = ra[None, :] + (rb - ra)[None, :] * t
    c = ca[None, :] + (cb - ca)[None, :] * t
    r0 = r.astype(np.int32)  # samples lie inside the grid: truncation is the floor
    c0 = c.astype(np.int32)
    r -= r0
    c -= c0
    r0 *= g.cols
    r0 += c0
    q = np.take(g.coef, r0, axis=0)  # (K, P, 4)
    h = q[..., 3] * c
    h += q[..., 2]
    h *= r
    c *= q[..., 1]
    h += c
    h += q[..., 0]
    # Clear when h_k <= A + t_k B for all samples k, with the sight line from A = ground_a +
    # height_a to ground_b + height_b; both directions share the terrain samples ``h``.
    out = []
    for h_a, h_b in heights:
        a_ = ga + np.float32(h_a)
        slope = (gb + np.float32(h_b)) - a_
        u = h - slope[None, :] * t
        out.append(u.max(axis=0) <= a_)
    return out


_COARSE = 8
"""Coarse passes sample at ``t = i / 4`` then ``i / 8``; the fine pass's ``K + 1`` is a multiple
of 8, so coarse samples are a subset of the fine ones and the staged answer equals the fine one."""


def _segments_clear(
    g: _Grid,
    ra: np.ndarray,
    ca: np.ndarray,
    rb: np.ndarray,
    cb: np.ndarray,
    ga: np.ndarray,
    gb: np.ndarray,
    k: int,
    heights: list[tuple[float, float]],
) -> list[np.ndarray]:
    """Whether each segment a->b is clear for each ``(height at a, height at b)`` (AGL) pair.

    Exactly the answer of sampling all ``k`` interior fractions, computed in stages so
    that most pairs are decided cheaply:

    * certainly blocked: a coarse sample (3, later 7 of the ``k``) rises above the line;
    * certainly clear: the lower end of the sight line is above the terrain maximum under
      the segment's bounding box (block range-max table);
    * the rest: all ``k`` samples.

    All arrays are (P,) float32. Returns one (P,) bool per entry of ``heights``.
    """
    full_t = np.arange(1, k + 1, dtype=np.float32) / np.float32(k + 1)
    stages: list[np.ndarray | None] = [None, full_t]  # None: the range-max bound
    if k + 1 > _COARSE and (k + 1) % _COARSE == 0 and ra.size > 64:
        # 3 samples at t = 1/4, 1/2, 3/4, the bound, then 7 at t = i/8, then all
        step = (k + 1) // _COARSE
        stages = [full_t[2 * step - 1 :: 2 * step], None, full_t[step - 1 :: step], full_t]
    res = [np.ones(ra.size, bool) for _ in heights]
    certain = [np.zeros(ra.size, bool) for _ in heights]
    todo = np.arange(ra.size)
    ends = (ra, ca, rb, cb, ga, gb)
    for t in stages:
        sub = [np.take(x, todo) for x in ends] if todo.size < ra.size else ends
        if t is None:
            sure = _certainly_clear(g, *sub, heights)
            still = np.zeros(todo.size, bool)
            for r, cert, sr in zip(res, certain, sure, strict=True):
                cert[todo] = sr
                still |= r[todo] & ~sr
        else:
            clear = _profile_clear(g, *sub, t, heights)
            # a blocked sample decides; a clear profile is final only at the last stage (a pair
            # certainly clear is also clear on any samples, so overwriting it changes nothing)
            still = np.zeros(todo.size, bool)
            for r, cert, c in zip(res, certain, clear, strict=True):
                r[todo] = c
                still |= c & ~cert[todo]
        todo = todo[still]
        if todo.size == 0:
            break
    return res


_PIECES = 1
"""Pieces a segment is cut into for the certainly-clear bound. More pieces certify few more
pairs on real terrain (a sight line near the ground rarely clears a box maximum), so one."""


def _certainly_clear(
    g: _Grid,
    ra: np.ndarray,
    ca: np.ndarray,
    rb: np.ndarray,
    cb: np.ndarray,
    ga: np.ndarray,
    gb: np.ndarray,
    heights: list[tuple[float, float]],
) -> list[np.ndarray]:
    """Pairs whose sight line is certainly clear, per ``(height at a, height at b)``.

    The segment is cut into :data:`_PIECES` pieces; a piece is clear when the lower end of the
    sight line over it is at or above the terrain maximum under the piece's bounding box
    (bilinear heights never exceed the posts around them). Exact: never claims a blocked pair.
    """
    t = (np.arange(_PIECES + 1, dtype=np.float32) / np.float32(_PIECES))[:, None]
    r = ra[None, :] + (rb - ra)[None, :] * t
    c = ca[None, :] + (cb - ca)[None, :] * t
    bound = g.box_max(
        np.minimum(r[:-1], r[1:]),
        np.maximum(r[:-1], r[1:]),
        np.minimum(c[:-1], c[1:]),
        np.maximum(c[:-1], c[1:]),
    )
    out = []
    for h_a, h_b in heights:
        line = (ga + np.float32(h_a))[None, :] + ((gb + np.float32(h_b)) - (ga + np.float32(h_a)))[
            None, :
        ] * t
        out.append((np.minimum(line[:-1], line[1:]) >= bound).all(axis=0))
    return out


def visibility_matrix(
    hm: Heightmap,
    positions: np.ndarray,
    params: SensorParams | None = None,
    visibility_m: float | Any | None = None,
    *,
    use_numba: bool = True,
) -> np.ndarray:
    """Who sees whom among ``n`` entities.

    Args:
        hm: the terrain.
        positions: ``(n, 2)`` or ``(n, 3)`` world ENU metres (``z`` is ignored: heights are AGL).
        params: the sensor (the same for every entity); defaults to :class:`SensorParams`.
        visibility_m: visibility distance in metres or an ``EnvironmentState``.
        use_numba: use the fused numba kernel (default); False runs the staged numpy path.
            Both give the same answer.

    Returns:
        ``(n, n)`` bool, ``[i, j]`` True when entity ``i`` sees entity ``j``; the diagonal is
        True. Entities outside the map extent see nothing and are not seen.
    """
    params = params or SensorParams()
    xy = _as_xy(positions, "positions")
    n = len(xy)
    out = np.zeros((n, n), bool)
    np.fill_diagonal(out, True)
    if n < 2:
        return out
    g = _grid(hm)
    rng = effective_range_m(params, visibility_m)
    kern = _fused() if use_numba else None
    if kern is not None:
        x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
        row32, col32, ground = (np.empty(n, np.float32) for _ in range(3))
        inside = np.empty(n, bool)
        kern.prepare(
            g.flat, g.rows, g.cols, g.x0, g.y0, g.dx, g.dy, x, y, row32, col32, ground, inside
        )
        k = _n_samples(g, params, rng)
        t_all, order = _sample_plan(k)
        kern.pair_matrix(
            g.coef,
            g.cols,
            g.table,
            g.log2,
            g.block,
            row32,
            col32,
            ground,
            inside,
            x,
            y,
            rng * rng,
            params.sensor_height_m,
            params.target_height_m,
            t_all,
            order,
            out,
        )
        return out
    a, b = _pairs(n)
    x, y = xy[:, 0], xy[:, 1]
    d2 = np.square(np.take(x, a) - np.take(x, b))
    d2 += np.square(np.take(y, a) - np.take(y, b))
    inside = hm.contains(x, y)
    keep = d2 <= rng * rng
    if not inside.all():
        keep &= np.take(inside, a) & np.take(inside, b)
    if not keep.all():
        sel = np.flatnonzero(keep)
        if sel.size == 0:
            return out
        a, b, d2 = a[sel], b[sel], d2[sel]
    row, col = _rc(g, xy)
    ground = _bilinear(g, row, col)
    hs, ht = params.sensor_height_m, params.target_height_m
    k = _n_samples(g, params, rng)
    heights = [(hs, ht)] if hs == ht else [(hs, ht), (ht, hs)]
    row32, col32 = row.astype(np.float32), col.astype(np.float32)
    res = _segments_clear(
        g,
        np.take(row32, a),
        np.take(col32, a),
        np.take(row32, b),
        np.take(col32, b),
        np.take(ground, a),
        np.take(ground, b),
        k,
        heights,
    )
    flat = out.ravel()
    flat[a * n + b] = res[0]
    flat[b * n + a] = res[-1]
    return out


def visible_entities(
    hm: Heightmap,
    observer_xyz: np.ndarray,
    targets_xyz: np.ndarray,
    params: SensorParams | None = None,
    visibility_m: float | Any | None = None,
    *,
    use_numba: bool = True,
) -> np.ndarray:
    """Which targets one observer sees: the partial-observability hook for the kernel.

    Args:
        hm: the terrain.
        observer_xyz: ``(2,)`` or ``(3,)`` world ENU metres of the observer (``z`` ignored).
        targets_xyz: ``(m, 2)`` or ``(m, 3)`` world ENU metres of the targets (``z`` ignored).
        params: the sensor; defaults to :class:`SensorParams`.
        visibility_m: visibility distance in metres or the manifest's ``EnvironmentState``.
        use_numba: use the fused numba kernel (default) or the numpy path (same answer).

    Returns:
        ``(m,)`` bool, True where the observer sees the target. A target at the observer's
        own position is seen; anything outside the map extent is not.
    """
    params = params or SensorParams()
    obs = _as_xy(observer_xyz, "observer_xyz")
    if len(obs) != 1:
        raise ConfigError(f"observer_xyz must be one point, got {len(obs)}")
    tgt = _as_xy(targets_xyz, "targets_xyz")
    m = len(tgt)
    out = np.zeros(m, bool)
    if m == 0:
        return out
    g = _grid(hm)
    rng = effective_range_m(params, visibility_m)
    d2 = ((tgt - obs) ** 2).sum(axis=1)
    inside = hm.contains(tgt[:, 0], tgt[:, 1]) & bool(hm.contains(obs[0, 0], obs[0, 1]))
    keep = (d2 <= rng * rng) & inside
    sel = np.flatnonzero(keep)
    if sel.size == 0:
        return out
    row, col = _rc(g, np.concatenate([obs, tgt[sel]]))
    ground = _bilinear(g, row, col)
    k = _n_samples(g, params, rng)
    p = sel.size
    row32, col32 = row.astype(np.float32), col.astype(np.float32)
    kern = _fused() if use_numba else None
    if kern is not None:
        t_all, order = _sample_plan(k)
        res = np.zeros(p, bool)
        kern.one_to_many(
            g.coef,
            g.cols,
            row32[0],
            col32[0],
            ground[0],
            row32[1:],
            col32[1:],
            ground[1:],
            np.ones(p, bool),
            params.sensor_height_m,
            params.target_height_m,
            t_all,
            order,
            res,
        )
        out[sel] = res
        return out
    (res,) = _segments_clear(
        g,
        np.repeat(row32[0], p),
        np.repeat(col32[0], p),
        row32[1:],
        col32[1:],
        np.repeat(ground[0], p),
        ground[1:],
        k,
        [(params.sensor_height_m, params.target_height_m)],
    )
    out[sel] = res
    return out


def observed_manifest(
    manifest: Any,
    hm: Heightmap,
    observer_id: str,
    params: SensorParams | None = None,
    *,
    always: tuple[str, ...] = ("GOAL", "WAYPOINT"),
) -> Any:
    """The manifest as the observer's sensors see it: partial observability for the kernel.

    Keeps the observer itself, the entities whose kind is in ``always`` (mission knowledge such
    as the goal marker), and every other entity :func:`visible_entities` says the observer sees
    at the manifest's visibility. The result is validated again like any manifest.

    Args:
        manifest: a :class:`~mjtestbed.icd.ScenarioManifest`.
        hm: the terrain.
        observer_id: the observing entity's id (e.g. the SUT's ``"vehicle-0"``).
        params: the observer's sensor; defaults to :class:`SensorParams`.
        always: entity kinds kept whatever the line of sight.

    Returns:
        A new manifest with the hidden entities removed (the input when all are seen).

    Raises:
        ConfigError: no entity has ``observer_id``.
    """
    ents = manifest.entities
    obs = next((e for e in ents if e.id == observer_id), None)
    if obs is None:
        raise ConfigError(f"observer_id={observer_id!r} is not an entity of the manifest")
    others = [e for e in ents if e.id != observer_id and str(e.kind) not in always]
    if not others:
        return manifest
    seen = visible_entities(
        hm,
        np.asarray(obs.position_m, np.float64),
        np.asarray([e.position_m for e in others], np.float64),
        params,
        manifest.environment,
    )
    hidden = {e.id for e, v in zip(others, seen, strict=True) if not v}
    if not hidden:
        return manifest
    return manifest.model_copy(update={"entities": [e for e in ents if e.id not in hidden]})


def _n_samples(g: _Grid, params: SensorParams, range_m: float) -> int:
    """Samples per ray: ``ceil(min(range, map diagonal) / step)``, capped at ``max_samples``.

    It depends only on the map and the sensor, so every call (matrix or one observer, numba
    or numpy) samples a pair at the same fractions and gives the same answer.
    """
    step = params.step_m if params.step_m is not None else min(g.dx, g.dy)
    diag = math.hypot((g.rows - 1) * g.dy, (g.cols - 1) * g.dx)
    k = int(min(params.max_samples, max(1, math.ceil(min(range_m, diag) / step))))
    if k + 1 > _COARSE:  # make the coarse samples a subset of the fine ones
        k = (k + 1) // _COARSE * _COARSE - 1
    return k


# ------------------------------------------------------------------------------------------
# viewshed
# ------------------------------------------------------------------------------------------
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
    obs = _as_xy(observer_xy, "observer_xy")[0]
    if not hm.contains(obs[0], obs[1]):
        raise ConfigError(f"observer_xy={tuple(obs)} lies outside the map extent {hm.extent_m}")
    g = _grid(hm)
    rows, cols = g.rows, g.cols
    rng = effective_range_m(params, visibility_m)
    rf, cf = _rc(g, obs[None, :])
    z_obs = np.float32(float(_bilinear(g, rf, cf)[0]) + params.sensor_height_m)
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


# ------------------------------------------------------------------------------------------
# straightforward references (tests and benchmarks)
# ------------------------------------------------------------------------------------------
def los_reference(
    hm: Heightmap,
    a_xy: tuple[float, float],
    b_xy: tuple[float, float],
    params: SensorParams | None = None,
    visibility_m: float | None = None,
    samples_per_cell: int = 4,
) -> bool:
    """Whether ``a`` sees ``b``: a plain per-pair loop at ``samples_per_cell`` bilinear samples.

    The reference the vectorised functions are checked and benchmarked against.
    """
    params = params or SensorParams()
    ax, ay = float(a_xy[0]), float(a_xy[1])
    bx, by = float(b_xy[0]), float(b_xy[1])
    d = math.hypot(bx - ax, by - ay)
    if d > effective_range_m(params, visibility_m):
        return False
    if d == 0.0:
        return True
    za = float(hm.elevation_at(ax, ay)) + params.sensor_height_m
    zb = float(hm.elevation_at(bx, by)) + params.target_height_m
    n = max(2, math.ceil(d / min(hm.cell_size_m) * samples_per_cell))
    t = np.arange(1, n) / n
    h = hm.elevation_at(ax + t * (bx - ax), ay + t * (by - ay))
    return bool(np.all(h <= za + t * (zb - za)))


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
    g = _grid(hm)
    rows, cols = hm.shape
    rng = effective_range_m(params, visibility_m)
    rf, cf = hm.xy_to_rc(observer_xy[0], observer_xy[1])
    z_obs = float(_bilinear(g, np.atleast_1d(rf), np.atleast_1d(cf))[0]) + params.sensor_height_m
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
            h = _bilinear(g, r0 + t * (r - r0), c0 + t * (c - c0))
            z_t = float(hm.elevation_m[r, c]) + params.target_height_m
            out[r, c] = bool(np.all(h <= z_obs + t * (z_t - z_obs) + 1e-4))
    return out
