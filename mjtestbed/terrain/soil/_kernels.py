"""Numba kernels of the soil layer: D8 flow accumulation and TWI, type binning, strength, classes.

Each is compiled once and cached on disk (``cache=True``); they are plain loops over the map in
float32. No fast-math: the same inputs give the same bits on any x86-64 CPU (fast-math lets
LLVM contract to FMA and reorder by the host's vector width), as the terrain kernels do.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_ONE = np.float32(1.0)
_ZERO = np.float32(0.0)
TAN_FLOOR = 1e-3
"""Smallest ``tan β`` in the TWI: flats and pits (no lower neighbour) count as 0.06°."""


@njit(cache=True, inline="always")
def _steepest(elev, nodata, r, c, rows, cols, inv_x, inv_y, inv_d, check):
    """Index of the steepest lower neighbour of (r, c) and ``tan β`` (-1, 0.0 when none)."""
    z = elev[r, c]
    best = np.float32(0.0)
    bi = -1
    for dr in (-1, 0, 1):
        rr = r + dr
        if check and (rr < 0 or rr >= rows):
            continue
        for dc in (-1, 0, 1):
            cc = c + dc
            if check and (cc < 0 or cc >= cols or nodata[rr, cc]):
                continue
            w = inv_d if (dr != 0 and dc != 0) else (inv_y if dc == 0 else inv_x)
            s = (z - elev[rr, cc]) * w
            if s > best:
                best = s
                bi = rr * cols + cc
    return bi, best


@njit(cache=True)
def twi(elev, dx, dy, nodata, any_nodata):  # pragma: no cover - compiled
    """Topographic wetness index ``ln(a / tan β)`` by D8 (O'Callaghan & Mark 1984).

    ``a`` is the upslope area through the cell per unit contour width (m), ``tan β`` the
    steepest descent to a neighbour (floored at ``TAN_FLOOR``). No depression filling: a pit
    keeps what drains into it (it is wet). Nodata cells neither give nor take flow; their TWI is
    NaN. ``elev`` (rows, cols) float32, ``dx`` (rows,) float64, ``nodata`` (rows, cols) bool,
    ``any_nodata`` whether ``nodata`` has a True (the interior then skips the checks).
    """
    rows, cols = elev.shape
    n = rows * cols
    rec = np.full(n, -1, np.int32)
    tanb = np.empty(n, np.float32)
    acc = np.empty(n, np.float32)
    indeg = np.zeros(n, np.uint8)
    floor = np.float32(TAN_FLOOR)
    for r in range(rows):
        dxr = dx[r]
        inv_x = np.float32(1.0 / dxr)
        inv_y = np.float32(1.0 / dy)
        inv_d = np.float32(1.0 / math.sqrt(dxr * dxr + dy * dy))
        area = np.float32(dxr * dy)
        edge_row = r == 0 or r == rows - 1
        for c in range(cols):
            i = r * cols + c
            acc[i] = area
            if any_nodata and nodata[r, c]:
                tanb[i] = floor
                continue
            check = any_nodata or edge_row or c == 0 or c == cols - 1
            bi, best = _steepest(elev, nodata, r, c, rows, cols, inv_x, inv_y, inv_d, check)
            rec[i] = bi
            tanb[i] = best if best > floor else floor
            if bi >= 0:
                indeg[bi] += 1
    stack = np.empty(n, np.int32)
    top = 0
    for i in range(n):
        if indeg[i] == 0:
            stack[top] = i
            top += 1
    while top > 0:
        top -= 1
        i = stack[top]
        j = rec[i]
        if j >= 0:
            acc[j] += acc[i]
            indeg[j] -= 1
            if indeg[j] == 0:
                stack[top] = j
                top += 1
    out = np.empty((rows, cols), np.float32)
    for r in range(rows):
        inv_w = np.float32(1.0 / math.sqrt(dx[r] * dy))
        for c in range(cols):
            i = r * cols + c
            if nodata[r, c]:
                out[r, c] = np.nan
            else:
                out[r, c] = np.log(acc[i] * inv_w / tanb[i])
    return out


@njit(cache=True)
def _axis(n_fine, n_coarse, k):  # pragma: no cover - compiled
    """Interpolation indices and weights along one axis from fine cells to a grid of ``k x k``
    block centres: ``(i0, i1, t)`` with value ``g[i0] (1 - t) + g[i1] t``."""
    off = (k - 1) / 2.0
    i0 = np.empty(n_fine, np.int64)
    i1 = np.empty(n_fine, np.int64)
    t = np.empty(n_fine, np.float32)
    for i in range(n_fine):
        f = (i - off) / k
        f = 0.0 if f < 0.0 else (n_coarse - 1.0 if f > n_coarse - 1.0 else f)
        a = min(int(f), max(n_coarse - 2, 0))
        i0[i] = a
        i1[i] = min(a + 1, n_coarse - 1)
        t[i] = f - a
    return i0, i1, t


@njit(cache=True, inline="always")
def _at(g, r0, r1, tr, c0, c1, tc):
    """Bilinear float32 read of grid ``g`` (weights ``tr``, ``tc`` float32)."""
    return (g[r0, c0] * (_ONE - tr) + g[r1, c0] * tr) * (_ONE - tc) + (
        g[r0, c1] * (_ONE - tr) + g[r1, c1] * tr
    ) * tc


@njit(cache=True, inline="always")
def _row(g, r0, r1, tr, out):
    """``out[j] = g[r0, j] (1 - tr) + g[r1, j] tr``: the grid blended to one fine row."""
    for j in range(g.shape[1]):
        out[j] = g[r0, j] * (_ONE - tr) + g[r1, j] * tr


@njit(cache=True)
def upsample(coarse, rows, cols, k, nodata):  # pragma: no cover - compiled
    """Bilinear ``(rows, cols)`` float32 from a grid of ``k x k`` block centres; NaN on nodata."""
    ra, rb, rt = _axis(rows, coarse.shape[0], k)
    ca, cb, ct = _axis(cols, coarse.shape[1], k)
    out = np.empty((rows, cols), np.float32)
    g = np.empty(coarse.shape[1], np.float32)
    for r in range(rows):
        _row(coarse, ra[r], rb[r], rt[r], g)
        for c in range(cols):
            if nodata[r, c]:
                out[r, c] = np.nan
            else:
                out[r, c] = g[ca[c]] * (_ONE - ct[c]) + g[cb[c]] * ct[c]
    return out


@njit(cache=True)
def score_sample(sc, k, nodata, stride):  # pragma: no cover - compiled
    """The interpolated score at every ``stride``-th valid fine cell (for the type quantiles)."""
    rows, cols = nodata.shape
    ra, rb, rt = _axis(rows, sc.shape[0], k)
    ca, cb, ct = _axis(cols, sc.shape[1], k)
    out = np.empty(((rows + stride - 1) // stride) * ((cols + stride - 1) // stride), np.float32)
    n = 0
    for r in range(0, rows, stride):
        for c in range(0, cols, stride):
            if not nodata[r, c]:
                out[n] = _at(sc, ra[r], rb[r], rt[r], ca[c], cb[c], ct[c])
                n += 1
    return out[:n]


@njit(cache=True)
def procedural(zc, sc, k, nodata, gain, base, edges, codes, ln_dry, ln_sat, ri):  # pragma: no cover
    """Type code (bin of the score among ``edges``), wetness ``clip(base + gain * z, 0, 1)`` and
    RCI of every fine cell in one pass, and the count of cells by code; ``zc`` (TWI z) and ``sc``
    (score) are grids of ``k x k`` block centres read bilinearly. Nodata cells get code 0,
    wetness 0, RCI 0."""
    rows, cols = nodata.shape
    ra, rb, rt = _axis(rows, zc.shape[0], k)
    ca, cb, ct = _axis(cols, zc.shape[1], k)
    code = np.zeros((rows, cols), np.uint8)
    wet = np.zeros((rows, cols), np.float32)
    rci = np.zeros((rows, cols), np.float32)
    zr = np.empty(zc.shape[1], np.float32)
    sr = np.empty(sc.shape[1], np.float32)
    counts = np.zeros(256, np.int64)
    ne = edges.shape[0]
    for r in range(rows):
        _row(zc, ra[r], rb[r], rt[r], zr)
        _row(sc, ra[r], rb[r], rt[r], sr)
        for c in range(cols):
            if nodata[r, c]:
                continue
            c0, c1, tc = ca[c], cb[c], ct[c]
            v = sr[c0] * (_ONE - tc) + sr[c1] * tc
            j = 0
            while j < ne and v >= edges[j]:
                j += 1
            t = codes[j]
            w = base + gain * (zr[c0] * (_ONE - tc) + zr[c1] * tc)
            w = _ZERO if w < _ZERO else (_ONE if w > _ONE else w)
            code[r, c] = t
            counts[t] += 1
            wet[r, c] = w
            rci[r, c] = ri[t] * math.exp((_ONE - w) * ln_dry[t] + w * ln_sat[t])
    counts[0] = rows * cols - counts[1:].sum()
    return code, wet, rci, counts


@njit(cache=True)
def wet_strength(zc, k, codes, gain, base, ln_dry, ln_sat, ri):  # pragma: no cover
    """Wetness ``clip(base + gain * z, 0, 1)`` (``zc`` read bilinearly) and RCI of given type
    codes in one pass, and the count of cells by code; code 0 (no soil) gives 0 and 0."""
    rows, cols = codes.shape
    ra, rb, rt = _axis(rows, zc.shape[0], k)
    ca, cb, ct = _axis(cols, zc.shape[1], k)
    wet = np.zeros((rows, cols), np.float32)
    rci = np.zeros((rows, cols), np.float32)
    zr = np.empty(zc.shape[1], np.float32)
    counts = np.zeros(256, np.int64)
    for r in range(rows):
        _row(zc, ra[r], rb[r], rt[r], zr)
        for c in range(cols):
            t = codes[r, c]
            counts[t] += 1
            if t == 0:
                continue
            w = base + gain * (zr[ca[c]] * (_ONE - ct[c]) + zr[cb[c]] * ct[c])
            w = _ZERO if w < _ZERO else (_ONE if w > _ONE else w)
            wet[r, c] = w
            rci[r, c] = ri[t] * math.exp((_ONE - w) * ln_dry[t] + w * ln_sat[t])
    return wet, rci, counts


@njit(cache=True)
def strength(codes, wetness, ln_dry, ln_sat, ri):  # pragma: no cover - compiled
    """RCI (psi) = RI exp((1 - w) ln CI_dry + w ln CI_sat) per cell; code 0 gives 0."""
    rows, cols = codes.shape
    out = np.zeros((rows, cols), np.float32)
    for r in range(rows):
        for c in range(cols):
            k = codes[r, c]
            if k == 0:
                continue
            w = wetness[r, c]
            out[r, c] = ri[k] * math.exp((_ONE - w) * ln_dry[k] + w * ln_sat[k])
    return out


@njit(cache=True)
def soil_classes(classes, slope_deg, nodata, rci, vci1, a, b, c, x_firm):  # pragma: no cover
    """Soil-aware classes, the NO_GO cause of every cell and the count of cells by cause.

    Cause codes: 0 traversable, 1 nodata, 2 slope above θ_max (today's rule), 3 soil strength
    (RCI < VCI1), 4 slope above the gradeability on the soil (``D/W(x) < tan θ``, i.e. ``x`` below
    ``g (2a - g) / (c - 2 g b)``). ``x_firm`` is that excess at θ_max: a soil at least that
    strong never changes a traversable cell (their slope is at most θ_max).
    """
    rows, cols = classes.shape
    out = classes.copy()
    cause = np.zeros((rows, cols), np.uint8)
    counts = np.zeros(5, np.int64)
    deg = math.pi / 180.0
    for r in range(rows):
        for cc in range(cols):
            if classes[r, cc] == 0:
                k = 1 if nodata[r, cc] else 2
                cause[r, cc] = k
                counts[k] += 1
                continue
            x = rci[r, cc] - vci1
            if x < 0.0:
                out[r, cc] = 0
                cause[r, cc] = 3
                counts[3] += 1
                continue
            if x >= x_firm:  # the soil carries it up θ_max, and a traversable cell is no steeper
                continue
            g = math.tan(slope_deg[r, cc] * deg)
            den = c - 2.0 * g * b
            if den <= 0.0 or x < g * (2.0 * a - g) / den:
                out[r, cc] = 0
                cause[r, cc] = 4
                counts[4] += 1
    counts[0] = rows * cols - counts[1:].sum()
    return out, cause, counts


@njit(cache=True)
def block_mean(elev, nodata, k):  # pragma: no cover - compiled
    """Means of ``k x k`` blocks (edge blocks partial) and the all-nodata mask of each block."""
    rows, cols = elev.shape
    nr = (rows + k - 1) // k
    nc = (cols + k - 1) // k
    out = np.zeros((nr, nc), np.float32)
    cnt = np.zeros((nr, nc), np.int32)
    for r in range(rows):
        br = r // k
        for c in range(cols):
            if not nodata[r, c]:
                bc = c // k
                out[br, bc] += elev[r, c]
                cnt[br, bc] += 1
    empty = cnt == 0
    for i in range(nr):
        for j in range(nc):
            if cnt[i, j] > 0:
                out[i, j] /= cnt[i, j]
    return out, empty
