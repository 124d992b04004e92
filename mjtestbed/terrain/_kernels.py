"""Fused numba kernels for the slope field, the NO_GO test and the exact elevation percentile.

The percentile is an exact order statistic found without sorting the map (Floyd-Rivest style):
a strided sub-sample brackets the wanted rank, and the one pass that computes ``|∇E|``, the slope
in degrees and the NO_GO flag also counts the elevations below the bracket and gathers the few
inside it. Sorting those few gives the exact ``np.percentile(..., method="linear")``; if the
bracket missed (adversarial input), a full ``np.partition`` answers instead. A last pass marks
key terrain. The arithmetic is float32 in the same order as the numpy path, so both classify
identically. Each function is compiled once and cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SUBSAMPLE = 16384

# Abramowitz & Stegun 4.4.49: atan(x) on [0, 1] with |error| <= 2e-8 rad (1.2e-6 deg).
_A2 = -0.3333314528
_A4 = 0.1999355085
_A6 = -0.1420889944
_A8 = 0.1065626393
_A10 = -0.0752896400
_A12 = 0.0429096138
_A14 = -0.0161657367
_A16 = 0.0028662257
_HALF_PI = math.pi / 2.0
_DEG = 180.0 / math.pi


@njit(cache=True, inline="always")
def _atan_pos_deg(t):
    """``atan(t)`` in degrees for float32 ``t >= 0`` (branch-free so the loop vectorises)."""
    one = np.float32(1.0)
    big = t > one
    x = one / t if big else t
    x2 = x * x
    p = np.float32(_A16)
    p = p * x2 + np.float32(_A14)
    p = p * x2 + np.float32(_A12)
    p = p * x2 + np.float32(_A10)
    p = p * x2 + np.float32(_A8)
    p = p * x2 + np.float32(_A6)
    p = p * x2 + np.float32(_A4)
    p = p * x2 + np.float32(_A2)
    a = x + x * x2 * p
    a = np.float32(_HALF_PI) - a if big else a
    return a * np.float32(_DEG)


@njit(cache=True)
def _finish_row(g2_row, e_row, slope_row, cls_row, tan2, hi):
    """Slope in degrees and provisional classes: NO_GO if steep, else KEY above the bracket,
    else CORRIDOR (cells inside the bracket are settled once P_k is known)."""
    no_go = np.uint8(0)
    key = np.uint8(1)
    corridor = np.uint8(2)
    for c in range(g2_row.shape[0]):
        g2 = g2_row[c]
        slope_row[c] = _atan_pos_deg(np.float32(math.sqrt(g2)))
        cls_row[c] = no_go if g2 > tan2 else (key if e_row[c] > hi else corridor)


@njit(cache=True)
def _rank_row(e_row, nd_row, has_nodata, cls_row, lo, hi, offset, buf, idx, state):
    """Count valid elevations below ``lo``; gather those in ``[lo, hi]`` (value and flat index).

    ``state`` is ``[n_below, n_inside]``; values past ``buf``'s end are counted, not stored.
    The count is branch-free; the gather branch is rare (a few % of cells), so well predicted.
    """
    below = 0
    n = state[1]
    cap = buf.shape[0]
    cols = e_row.shape[0]
    if has_nodata:
        for c in range(cols):
            if nd_row[c]:
                cls_row[c] = 0
            else:
                e = e_row[c]
                below += e < lo
                if e >= lo and e <= hi:
                    if n < cap:
                        buf[n] = e
                        idx[n] = offset + c
                    n += 1
    else:
        for c in range(cols):
            below += e_row[c] < lo
        for c in range(cols):
            e = e_row[c]
            if e >= lo and e <= hi:
                if n < cap:
                    buf[n] = e
                    idx[n] = offset + c
                n += 1
    state[0] += below
    state[1] = n


@njit(cache=True)
def slope_classes_central(
    elev, dx, dy, nodata, has_nodata, tan2, lo, hi, slope, cls, buf, idx, state
):
    """Central differences (one-sided at the edges): slope (deg), classes, rank bracket."""
    rows, cols = elev.shape
    g2_row = np.empty(cols, np.float32)
    inv2dy = np.float32(0.5 / dy)
    two = np.float32(2.0)
    for r in range(rows):
        if r == 0:
            rn, rs, sy = 0, 1, two * inv2dy
        elif r == rows - 1:
            rn, rs, sy = rows - 2, rows - 1, two * inv2dy
        else:
            rn, rs, sy = r - 1, r + 1, inv2dy
        sx = np.float32(0.5 / dx[r])
        er = elev[r]
        en = elev[rn]
        es = elev[rs]
        for c in range(1, cols - 1):
            gx = (er[c + 1] - er[c - 1]) * sx
            gy = (en[c] - es[c]) * sy
            g2_row[c] = gx * gx + gy * gy
        for c, c0, c1 in ((0, 0, 1), (cols - 1, cols - 2, cols - 1)):
            gx = (er[c1] - er[c0]) * two * sx
            gy = (en[c] - es[c]) * sy
            g2_row[c] = gx * gx + gy * gy
        _finish_row(g2_row, er, slope[r], cls[r], tan2, hi)
        _rank_row(er, nodata[r], has_nodata, cls[r], lo, hi, r * cols, buf, idx, state)


@njit(cache=True)
def slope_classes_horn(
    padded, dx, dy, nodata, has_nodata, tan2, lo, hi, slope, cls, buf, idx, state
):
    """Horn's 3x3 method on the ``(rows + 2, cols + 2)`` linearly extrapolated map."""
    rows = padded.shape[0] - 2
    cols = padded.shape[1] - 2
    g2_row = np.empty(cols, np.float32)
    sy = np.float32(1.0 / (8.0 * dy))
    two = np.float32(2.0)
    for r in range(rows):
        sx = np.float32(1.0 / (8.0 * dx[r]))
        up = padded[r]
        mid = padded[r + 1]
        dn = padded[r + 2]
        for c in range(cols):
            gx = ((up[c + 2] + two * mid[c + 2]) + dn[c + 2]) - ((up[c] + two * mid[c]) + dn[c])
            gy = ((dn[c] + two * dn[c + 1]) + dn[c + 2]) - ((up[c] + two * up[c + 1]) + up[c + 2])
            gx *= sx
            gy *= sy
            g2_row[c] = gx * gx + gy * gy
        e_row = mid[1:-1]
        _finish_row(g2_row, e_row, slope[r], cls[r], tan2, hi)
        _rank_row(e_row, nodata[r], has_nodata, cls[r], lo, hi, r * cols, buf, idx, state)


@njit(cache=True)
def settle_bracket(elev_flat, cls_flat, idx, threshold):
    """Cells gathered inside the bracket: traversable ones become KEY if ``E >= threshold``."""
    key = np.uint8(1)
    corridor = np.uint8(2)
    for i in range(idx.shape[0]):
        j = idx[i]
        if cls_flat[j] != 0:
            cls_flat[j] = key if elev_flat[j] >= threshold else corridor


@njit(cache=True)
def mark_key(elev, cls, threshold):
    """All traversable cells: KEY_TERRAIN if ``E >= threshold``, else MOBILITY_CORRIDOR."""
    rows, cols = elev.shape
    key = np.uint8(1)
    corridor = np.uint8(2)
    for r in range(rows):
        for c in range(cols):
            if cls[r, c] != 0:
                cls[r, c] = key if elev[r, c] >= threshold else corridor


def _readonly(a: np.ndarray) -> np.ndarray:
    v = np.ascontiguousarray(a).view()
    v.setflags(write=False)
    return v


def _bracket(
    elev: np.ndarray, nodata: np.ndarray, has_nodata: bool, q: float
) -> tuple[float, float, int]:
    """Values bracketing the ``q``-quantile of the valid elevations, from a strided sub-sample,
    with a 6-sigma margin, and a buffer size that holds the cells between them."""
    flat = elev.ravel()
    step = max(1, flat.size // _SUBSAMPLE)
    sub = flat[::step]
    if has_nodata:
        sub = sub[~nodata.ravel()[::step]]
    m = sub.size
    if m < 64:  # (almost) no valid cell on the stride: gather every valid cell instead
        return -np.inf, np.inf, flat.size
    j = q * (m - 1)
    margin = 6.0 * math.sqrt(max(m * q * (1.0 - q), 1.0)) + 2.0
    j_lo = max(0, math.floor(j - margin))
    j_hi = min(m - 1, math.ceil(j + margin))
    part = np.partition(sub, (j_lo, j_hi))
    lo = -np.inf if j_lo == 0 else float(part[j_lo])
    hi = np.inf if j_hi == m - 1 else float(part[j_hi])
    expected = (j_hi - j_lo + 1) / m * flat.size
    cap = min(flat.size, int(2.0 * expected) + 4096)
    return lo, hi, cap


def analyze_fused(
    elev: np.ndarray,
    dx: np.ndarray,
    dy: float,
    nodata: np.ndarray,
    tan2: float,
    key_percentile: float,
    method: str,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Slope (deg, float32), classes (uint8) and P_k (metres) for a ``(rows, cols)`` float32 map.

    P_k is the linear-interpolated ``key_percentile`` of all valid elevations.
    """
    # Read-only views: numba compiles one specialisation per (dtype, layout, writeable) tuple.
    elev, dx, nodata = (_readonly(a) for a in (elev, dx, nodata))
    rows, cols = elev.shape
    has_nodata = bool(nodata.any())
    q = key_percentile / 100.0
    lo, hi, cap = _bracket(elev, nodata, has_nodata, q)
    slope = np.empty((rows, cols), np.float32)
    cls = np.empty((rows, cols), np.uint8)
    buf = np.empty(cap, np.float32)
    idx = np.empty(cap, np.int64)
    state = np.zeros(2, np.int64)
    lo32, hi32 = np.float32(lo), np.float32(hi)
    args = (dx, float(dy), nodata, has_nodata, np.float32(tan2), lo32, hi32, slope, cls, buf, idx)
    if method == "horn":
        padded = _readonly(np.pad(elev, 1, mode="reflect", reflect_type="odd"))
        slope_classes_horn(padded, *args, state)
    else:
        slope_classes_central(elev, *args, state)
    below, inside = int(state[0]), int(state[1])
    n_valid = int(rows * cols - np.count_nonzero(nodata)) if has_nodata else rows * cols
    h = (n_valid - 1) * q
    k_lo = math.floor(h)
    k_hi = min(k_lo + 1, n_valid - 1)
    bracket_ok = below <= k_lo and k_hi < below + inside and inside <= cap
    if bracket_ok:
        part = np.partition(buf[:inside], (k_lo - below, k_hi - below))
        a, b = float(part[k_lo - below]), float(part[k_hi - below])
    else:  # the sub-sample bracket missed: exact full selection
        valid = elev[~nodata] if has_nodata else elev.ravel().copy()
        part = np.partition(valid, (k_lo, k_hi))
        a, b = float(part[k_lo]), float(part[k_hi])
    threshold = a + (h - k_lo) * (b - a)
    t32 = np.float32(threshold)  # smallest float32 >= threshold: e >= t32 iff e >= threshold
    if float(t32) < threshold:
        t32 = np.nextafter(t32, np.float32(np.inf))
    if bracket_ok:  # cells above the bracket are KEY and below it CORRIDOR already
        settle_bracket(elev.reshape(-1), cls.reshape(-1), idx[:inside], t32)
    else:
        mark_key(elev, cls, t32)
    return slope, cls, threshold
