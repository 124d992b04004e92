"""Compiled loops of the SIL hot path (numba, cached on disk, no fast-math).

Each replaces a dozen or more numpy calls on arrays of about a hundred values (where a call
costs more than its arithmetic) by one pass. They copy, compare, and do the numpy code's
arithmetic operation by operation in its order (IEEE double), so every value has the same
bits (``tests/kernel/test_kernel_sil_wire_fixture.py`` pins the manifests' bytes,
``tests/transport/test_wire_scale.py`` the followers against their one-at-a-time reference).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mjtestbed.kernel._kinematic import elevation


@njit(cache=True, inline="always")
def _clamp(v, lo, hi):  # pragma: no cover - compiled
    """``max(v, lo)`` then ``min(., hi)``, by comparisons: a NaN stays NaN."""
    if lo > v:
        v = lo
    if hi < v:
        v = hi
    return v


@njit(cache=True)
def heading_deg(yaw_rad):  # pragma: no cover - compiled
    """Compass heading of a yaw (0 = east, counter-clockwise), degrees clockwise from north
    (Python's ``math.degrees`` and float ``%``: the same bits called from Python or here)."""
    return ((90.0 - math.degrees(yaw_rad)) % 360.0) % 360.0


@njit(cache=True)
def physical_block(block, rows, lo, hi):  # pragma: no cover - compiled
    """The manifest rows of the physical vehicles, into the first columns of the manifest's
    ``(14, n)`` block (``manifest.BLOCK_ROWS``; the fuel row is left as it is), from their
    state rows (``backends.STATE_ROWS``).

    Vehicle ``k``: its position clamped to ``[lo, hi]`` (``max(v, lo)`` then ``min(., hi)``,
    per axis), its quaternion and velocity, ``|speed|``, its slope clamped to [0, 90] the same
    way, and its compass heading (:func:`heading_deg` of the quaternion's yaw, as
    ``VehicleState.yaw_rad`` computes it).
    """
    for k in range(rows.shape[0]):
        r = rows[k]
        block[0, k] = _clamp(r[0], lo[0], hi[0])
        block[1, k] = _clamp(r[1], lo[1], hi[1])
        block[2, k] = _clamp(r[2], lo[2], hi[2])
        for part in range(7):
            block[3 + part, k] = r[3 + part]
        block[11, k] = abs(r[10])
        block[12, k] = _clamp(r[11], 0.0, 90.0)
        w, x, y, z = r[3], r[4], r[5], r[6]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        block[13, k] = heading_deg(yaw)


@njit(cache=True)
def follower_block(
    block, first, x, y, z, seg, seg_quat, seg_heading, vx, vy, speed, slope, lo, hi
):  # pragma: no cover - compiled (its Python body is not what runs)
    """The manifest rows of the kinematic followers, into the columns ``first..`` of the
    manifest's ``(14, n)`` block (``manifest.BLOCK_ROWS``; the fuel row is left as it is).

    Follower ``k``: its position clamped to ``[lo, hi]`` (``max(v, lo)`` then ``min(., hi)``,
    per axis), its trail segment's quaternion and heading (``seg_quat[seg[k]]``,
    ``seg_heading[seg[k]]``), its velocity ``(vx, vy, 0)``, ``|speed|`` and its slope
    clamped to [0, 90] the same way. A NaN stays NaN (every comparison with it is false).
    """
    for k in range(x.shape[0]):
        c = first + k
        block[0, c] = _clamp(x[k], lo[0], hi[0])
        block[1, c] = _clamp(y[k], lo[1], hi[1])
        block[2, c] = _clamp(z[k], lo[2], hi[2])
        j = seg[k]
        for part in range(4):
            block[3 + part, c] = seg_quat[j, part]
        block[7, c] = vx[k]
        block[8, c] = vy[k]
        block[9, c] = 0.0
        block[11, c] = abs(speed[k])
        block[12, c] = _clamp(slope[k], 0.0, 90.0)
        block[13, c] = seg_heading[j]


@njit(cache=True)
def follower_speeds(head, back, last_s, dt, cos, sin, out):  # pragma: no cover - compiled
    """Each kinematic follower's trail distance now, its speed and its velocity, into the rows
    of ``out`` (``(4, n)``: s, speed, vx, vy).

    Follower ``k`` is ``back[k]`` behind the trail's end ``head`` (never before its start):
    ``s = max(head - back[k], 0)``; it moved ``s - last_s[k]`` since, so its speed is
    ``max(that, 0) / dt`` and its velocity that times its segment's ``cos[k]``, ``sin[k]``.
    """
    for k in range(back.shape[0]):
        at = head - back[k]
        if not at > 0.0:
            at = 0.0
        out[0, k] = at
        moved = at - last_s[k]
        if not moved > 0.0:
            moved = 0.0
        v = moved / dt
        out[1, k] = v
        out[2, k] = v * cos[k]
        out[3, k] = v * sin[k]


@njit(cache=True)
def place_followers(
    s, s_arr, ax, ay, cos_at, sin_at, rows, cols, x0, y0, dx, dy, elev, slopes, out, seg
):  # pragma: no cover - compiled
    """The kinematic followers at trail distances ``s`` on the trail's points ``(ax, ay)``
    (cumulative arc length ``s_arr``, at least two points): ``ConvoyTrail._at`` and the
    surface grid's clamped cell and bilinear elevation (``SurfaceGrid.rc_clamped``,
    ``.elevation``: the kinematic kernel's :func:`~mjtestbed.kernel._kinematic.elevation`).

    ``out`` (``(6, n)``) gets x, y, z (``elev``: the grid's ``(rows, cols)`` elevations), the
    slope of the nearest cell (``slopes``, the analysis' grid) and the segment's cos and sin
    (``cos_at``, ``sin_at`` by segment); ``seg`` each follower's segment (its end point's
    index).
    """
    n = s_arr.shape[0]
    for k in range(s.shape[0]):
        sk = s[k]
        lo, hi = 0, n  # bisect_left: the first point at or past sk (np.searchsorted, left)
        while lo < hi:
            mid = (lo + hi) // 2
            if s_arr[mid] < sk:
                lo = mid + 1
            else:
                hi = mid
        j = max(lo, 1)
        j = min(j, n - 1)
        s0 = s_arr[j - 1]
        length = s_arr[j] - s0
        f = 0.0
        if not length <= 0:
            f = _clamp((sk - s0) / length, 0.0, 1.0)
        px = ax[j - 1]
        py = ay[j - 1]
        x = px + f * (ax[j] - px)
        y = py + f * (ay[j] - py)
        ri = min(max(np.rint((rows - 1) - (y - y0) / dy), 0), rows - 1)
        ci = min(max(np.rint((x - x0) / dx), 0), cols - 1)
        out[0, k] = x
        out[1, k] = y
        out[2, k] = elevation(elev, rows, cols, x0, y0, dx, dy, x, y)
        out[3, k] = slopes[np.int64(ri), np.int64(ci)]
        out[4, k] = cos_at[j]
        out[5, k] = sin_at[j]
        seg[k] = j
