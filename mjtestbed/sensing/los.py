"""Entity-to-entity line of sight: who sees whom, vectorised (numba or numpy).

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
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.sensing.grid import Grid, as_xy, bilinear, grid_for, to_rc
from mjtestbed.sensing.sensor import SensorParams, effective_range_m
from mjtestbed.terrain.heightmap import Heightmap

__all__ = ["los_reference", "visibility_matrix", "visible_entities"]


def _fused():
    """The numba kernels module, imported on first use, or None without numba (the numpy
    path then answers with the same result, several times slower)."""
    global _KERNELS
    if _KERNELS is None:
        try:
            from mjtestbed.sensing import kernels
        except ImportError:  # pragma: no cover - numba is a dependency
            _KERNELS = False
        else:
            _KERNELS = kernels
    return _KERNELS or None


_KERNELS: Any = None


@lru_cache(maxsize=8)
def _sample_plan(k: int) -> tuple[np.ndarray, np.ndarray]:
    """``t_all`` (k + 1,) float32 (``t_all[i] = i / (k + 1)``) and the coarse-to-fine order."""
    t_all = np.arange(0, k + 1, dtype=np.float32) / np.float32(k + 1)
    kern = _fused()
    order = kern.coarse_to_fine(k) if kern else np.arange(1, k + 1)
    return t_all, order


@lru_cache(maxsize=16)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.triu_indices(n, 1)
    return a.astype(np.intp), b.astype(np.intp)


def _profile_clear(
    g: Grid,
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
    g: Grid,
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
    g: Grid,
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
    xy = as_xy(positions, "positions")
    n = len(xy)
    out = np.zeros((n, n), bool)
    np.fill_diagonal(out, True)
    if n < 2:
        return out
    g = grid_for(hm)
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
    row, col = to_rc(g, xy)
    ground = bilinear(g, row, col)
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
    obs = as_xy(observer_xyz, "observer_xyz")
    if len(obs) != 1:
        raise ConfigError(f"observer_xyz must be one point, got {len(obs)}")
    tgt = as_xy(targets_xyz, "targets_xyz")
    m = len(tgt)
    out = np.zeros(m, bool)
    if m == 0:
        return out
    g = grid_for(hm)
    rng = effective_range_m(params, visibility_m)
    d2 = ((tgt - obs) ** 2).sum(axis=1)
    inside = hm.contains(tgt[:, 0], tgt[:, 1]) & bool(hm.contains(obs[0, 0], obs[0, 1]))
    keep = (d2 <= rng * rng) & inside
    sel = np.flatnonzero(keep)
    if sel.size == 0:
        return out
    row, col = to_rc(g, np.concatenate([obs, tgt[sel]]))
    ground = bilinear(g, row, col)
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


def _n_samples(g: Grid, params: SensorParams, range_m: float) -> int:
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
