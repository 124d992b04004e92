"""Fused numba kernels for entity-to-entity line of sight (the fast path of ``sensing.los``).

The same model as the numpy path: a segment is sampled at ``t = k / (K + 1)``, ``k = 1..K``,
with bilinear heights from the per-cell coefficient table ``z = a + fc b + fr (c + fc d)``, and
a direction is clear when no sample rises above its sight line. The arithmetic is float32 in
the numpy path's order, so both give identical answers; here a pair stops at its first
blocking sample, and samples are visited coarse-to-fine (bit-reversed order) so that blocked
pairs stop early. Compiled once and cached on disk (``cache=True``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


def coarse_to_fine(k: int) -> np.ndarray:
    """The sample indices ``1..k`` in bit-reversed (van der Corput) order, (k,) int64."""
    n = 1
    while n < k + 1:
        n *= 2
    bits = n.bit_length() - 1
    order = [int(format(i, f"0{bits}b")[::-1], 2) for i in range(n)] if bits else [0]
    return np.array([i for i in order if 1 <= i <= k], np.int64)


@njit(cache=True, inline="always")
def _box_max(table, log2, block, r_lo, r_hi, c_lo, c_hi):
    """Terrain maximum over the posts of a fractional box (2-D sparse table over blocks)."""
    nbr = table.shape[2]
    nbc = table.shape[3]
    br1 = np.int64(r_lo) // block
    br2 = min(np.int64(np.ceil(r_hi)) // block, nbr - 1)
    bc1 = np.int64(c_lo) // block
    bc2 = min(np.int64(np.ceil(c_hi)) // block, nbc - 1)
    i = log2[br2 - br1 + 1]
    j = log2[bc2 - bc1 + 1]
    r2 = br2 + 1 - (1 << i)
    c2 = bc2 + 1 - (1 << j)
    return max(
        max(table[i, j, br1, bc1], table[i, j, r2, bc1]),
        max(table[i, j, br1, c2], table[i, j, r2, c2]),
    )


@njit(cache=True, inline="always")
def _clear(coef, cols, ra, ca, dr, dc, a1, s1, a2, s2, t_all, order, q0, q1, ok1, ok2):
    """(clear a->b, clear b->a) of one segment after samples ``order[q0:q1]``, starting from
    the flags given; stops when both are blocked."""
    for q in range(q0, q1):
        t = t_all[order[q]]
        r = ra + dr * t
        c = ca + dc * t
        r0 = np.int32(r)
        c0 = np.int32(c)
        fr = r - np.float32(r0)
        fc = c - np.float32(c0)
        i = r0 * cols + c0
        h = coef[i, 3] * fc
        h += coef[i, 2]
        h *= fr
        h += fc * coef[i, 1]
        h += coef[i, 0]
        if ok1 and h - s1 * t > a1:
            ok1 = False
        if ok2 and h - s2 * t > a2:
            ok2 = False
        if not ok1 and not ok2:
            break
    return ok1, ok2


@njit(cache=True)
def prepare(flat, rows, cols, x0, y0, dx, dy, x, y, row, col, ground, inside):
    """Post coordinates (float32), bilinear ground (float32) and in-extent flags of points.

    The same arithmetic as ``grid.to_rc``, ``grid.bilinear`` and ``Heightmap.contains``.
    """
    x_max = x0 + (cols - 1) * dx
    y_max = y0 + (rows - 1) * dy
    for n in range(x.size):
        inside[n] = x0 <= x[n] <= x_max and y0 <= y[n] <= y_max
        c64 = (x[n] - x0) / dx
        r64 = (rows - 1) - (y[n] - y0) / dy
        row[n] = np.float32(r64)
        col[n] = np.float32(c64)
        r = min(max(r64, 0.0), rows - 1.0)
        c = min(max(c64, 0.0), cols - 1.0)
        r0 = min(np.int64(r), rows - 2)
        c0 = min(np.int64(c), cols - 2)
        fr = np.float32(r - r0)
        fc = np.float32(c - c0)
        i = r0 * cols + c0
        top = flat[i]
        top += fc * (flat[i + 1] - top)
        bot = flat[i + cols]
        bot += fc * (flat[i + cols + 1] - bot)
        top += fr * (bot - top)
        ground[n] = top


@njit(cache=True)
def pair_matrix(
    coef,
    cols,
    table,
    log2,
    block,
    row,
    col,
    ground,
    inside,
    x,
    y,
    range2,
    hs,
    ht,
    t_all,
    order,
    out,
):
    """Fill ``out[i, j]`` (n, n) bool: entity i sees entity j (diagonal left as given).

    ``row``, ``col``, ``ground`` are (n,) float32 post coordinates and ground heights, ``x``,
    ``y`` (n,) float64 world metres (for the range test); ``t_all`` is (K + 1,) float32 with
    ``t_all[k] = k / (K + 1)``; ``order`` the visiting order. A pair whose sight lines' lower
    ends clear the terrain maximum under its bounding box (``table``) is clear without sampling.
    """
    n = row.size
    hs32 = np.float32(hs)
    ht32 = np.float32(ht)
    want2 = hs != ht
    for i in range(n):
        if not inside[i]:
            continue
        for j in range(i + 1, n):
            if not inside[j]:
                continue
            ex = x[i] - x[j]
            ey = y[i] - y[j]
            if ex * ex + ey * ey > range2:
                continue
            ga = ground[i]
            gb = ground[j]
            a1 = ga + hs32
            s1 = (gb + ht32) - a1
            a2 = ga + ht32
            s2 = (gb + hs32) - a2
            ra, ca = row[i], col[i]
            dr, dc = row[j] - ra, col[j] - ca
            # the midpoint first: most blocked pairs end here, before the bound is looked up
            ok1, ok2 = _clear(
                coef, cols, ra, ca, dr, dc, a1, s1, a2, s2, t_all, order, 0, 1, True, want2
            )
            if not ok1 and not ok2:
                continue
            bound = _box_max(
                table,
                log2,
                block,
                min(ra, row[j]),
                max(ra, row[j]),
                min(ca, col[j]),
                max(ca, col[j]),
            )
            if min(a1, a1 + s1) >= bound and min(a2, a2 + s2) >= bound:
                out[i, j] = True
                out[j, i] = True
                continue
            ok1, ok2 = _clear(
                coef, cols, ra, ca, dr, dc, a1, s1, a2, s2, t_all, order, 1, order.size, ok1, ok2
            )
            out[i, j] = ok1
            out[j, i] = ok2 if want2 else ok1


@njit(cache=True)
def one_to_many(coef, cols, r0, c0, g0, row, col, ground, keep, hs, ht, t_all, order, out):
    """Fill ``out[m]`` (m,) bool: the observer at (r0, c0, ground g0) sees target m."""
    a1 = g0 + np.float32(hs)
    for m in range(row.size):
        if not keep[m]:
            continue
        s1 = (ground[m] + np.float32(ht)) - a1
        ok, _ = _clear(
            coef,
            cols,
            r0,
            c0,
            row[m] - r0,
            col[m] - c0,
            a1,
            s1,
            a1,
            s1,
            t_all,
            order,
            0,
            order.size,
            True,
            False,
        )
        out[m] = ok
