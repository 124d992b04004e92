"""Numba kernel of the kinematic backend: one tick of every vehicle, in one call over arrays.

:class:`~mjtestbed.kernel.backends.KinematicBackend` keeps its vehicles in arrays (poses, speeds,
yaw rates, slips, the immobilisation rule's timers) and calls :func:`step` once a tick for all
of them, both speed models, with or without soil; :func:`states` gives the states at a reset.
The mobility table, the soil calibration and the soil's equivalent grade are read with the
compiled look-ups of :mod:`mjtestbed.physics.mobility`, :mod:`mjtestbed.physics.soil_mobility`
and :mod:`mjtestbed.terrain.soil.traction`.

Compiled once and cached on disk (``cache=True``), without fast-math: every state is the one the
backend's Python arithmetic gave, bit for bit (``tests/kernel/test_kinematic_states_fixture.py``).
That holds because each float operation is written in the Python code's order, the
transcendental functions are the C library's that CPython's ``math`` calls, and the few
built-ins whose semantics differ from C's are ported: ``min``/``max`` (the first argument
wins ties and NaNs), float ``%`` (floor modulo), ``round`` (half to even; NaN and infinities
raise), ``sum`` (left to right from 0, Python 3.11) and ``math.hypot`` (Python 3.11's
``vector_norm``, not the C library's ``hypot``).

Numba's cache follows this file only: after editing one of the compiled look-ups it calls in
another module, touch this file (or delete ``mjtestbed/kernel/__pycache__/_kinematic*.nb*``),
or the kernel keeps the old machine code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mjtestbed.physics.mobility import at_corners, corners, turn_rate
from mjtestbed.physics.soil_mobility import speed_factor_at, yaw_factor_at
from mjtestbed.terrain.soil.traction import equivalent_grade

# Indices of the float parameters (``fp``) of :func:`step` and :func:`states`.
DT, H, MAX_SPEED, MAX_YAW, SLOPE_FACTOR, THETA_MAX = 0, 1, 2, 3, 4, 5
SIDE_SCALE, YAW_SCALE, READING_SCALE = 6, 7, 8
X0, Y0, DX, DY = 9, 10, 11, 12
VCI1, FIRM_EXCESS, FIRM_LIMIT = 13, 14, 15
STUCK_SPEED, STUCK_TIME, COMMAND_MPS, PROGRESS_M, PROGRESS_WINDOW, PROGRESS_INTERVAL = range(16, 22)
GAUGE = 22  # the track gauge, m (the "commanded to move" rule and a pivot's track speed)
N_FP = 23
# Indices of the int parameters (``ip``).
SUBSTEPS, ROWS, COLS, TABLE, SOIL = 0, 1, 2, 3, 4
N_IP = 5
# Columns of the per-vehicle arrays.
V, W, SLIP = 0, 1, 2  # ``dyn``: ground speed, yaw rate, track slip
SLOW_S, COMMANDED_S, CLOCK_S = 0, 1, 2  # ``timers`` of the immobilisation rule
K, FILLED, HAS_LAST, NO_PROGRESS = 0, 1, 2, 3  # ``counters`` of the progress rule
N_OUT = 15
"""Columns of a state row: position (3), quaternion w x y z (4), velocity (3), speed, slope,
pitch, roll (degrees), slip."""

_PI = math.pi
_TAU = 2 * math.pi
_LN10 = 2.302585  # 90 % of a first-order lag after its rise time: exp(-2.302585) = 0.1
_T27 = 134217729.0  # 2**27 + 1: Veltkamp's split of a double into two 26-bit halves


@njit(cache=True)
def py_min(a, b):
    """Python's ``min(a, b)``: ``a`` unless ``b < a``."""
    return b if b < a else a


@njit(cache=True)
def py_max(a, b):
    """Python's ``max(a, b)``: ``a`` unless ``b > a``."""
    return b if b > a else a


@njit(cache=True)
def py_mod(a, b):
    """Python's float ``a % b``: numba's float ``%`` is a port of CPython's (``fmod``, then
    the sign of ``b``)."""
    return a % b


@njit(cache=True)
def py_hypot(a, b):
    """Python 3.11's ``math.hypot(a, b)``: ``vector_norm`` of CPython's ``mathmodule.c``,
    line for line (exact scaling, Veltkamp-Dekker squares, compensated sums and a corrected
    square root). The C library's ``hypot`` differs from it in the last bit."""
    a, b = abs(a), abs(b)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if math.isnan(a) or math.isnan(b):
        return math.nan
    mx = b if b > a else a
    if mx == 0.0:
        return mx
    _, max_e = math.frexp(mx)
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    if max_e >= -1023:
        scale = math.ldexp(1.0, -max_e)
        for v in (a, b):
            x = v * scale
            t = x * _T27
            hi = t - (t - x)
            lo = x - hi
            x = hi * hi
            old = csum
            csum += x
            frac1 += (old - csum) + x
            x = 2.0 * hi * lo
            old = csum
            csum += x
            frac2 += (old - csum) + x
            frac3 += lo * lo
        h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
        x = h
        t = x * _T27
        hi = t - (t - x)
        lo = x - hi
        x = -hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = -2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        x = -lo * lo
        old = csum
        csum += x
        frac3 += (old - csum) + x
        x = csum - 1.0 + (frac1 + frac2 + frac3)
        return (h + x / (2.0 * h)) / scale
    for v in (a, b):  # subnormal: ldexp(1.0, -max_e) would overflow, divide by the largest
        x = v / mx
        x = x * x
        old = csum
        csum += x
        frac1 += (old - csum) + x
    return mx * math.sqrt(csum - 1.0 + frac1)


@njit(cache=True)
def _index(v):
    """Python's ``round(v)`` of a float as an index (half to even), as a float."""
    if math.isnan(v):
        raise ValueError("cannot convert float NaN to integer")
    if math.isinf(v):
        raise OverflowError("cannot convert float infinity to integer")
    return np.rint(v)


@njit(cache=True)
def cell(ip, fp, x, y):
    """``(row, col)`` nearest world (x, y), ``(-1, -1)`` off the grid: ``SurfaceGrid.rc``."""
    rows, cols = ip[ROWS], ip[COLS]
    ri = _index((rows - 1) - (y - fp[Y0]) / fp[DY])
    ci = _index((x - fp[X0]) / fp[DX])
    if 0 <= ri < rows and 0 <= ci < cols:
        return int(ri), int(ci)
    return -1, -1


@njit(cache=True)
def elevation(elev, rows, cols, x0, y0, dx, dy, x, y):
    """Bilinear elevation at world (x, y) of the ``(rows, cols)`` grid ``elev`` (its post
    (0, 0) at ``(x0, y0 + (rows - 1) dy)``), clamped to the grid edge:
    ``SurfaceGrid.elevation``."""
    fr = py_min(py_max((rows - 1) - (y - y0) / dy, 0.0), rows - 1.0)
    fc = py_min(py_max((x - x0) / dx, 0.0), cols - 1.0)
    r0 = min(int(fr), rows - 2)
    c0 = min(int(fc), cols - 2)
    tr, tc = fr - r0, fc - c0
    top = elev[r0, c0] * (1 - tc) + elev[r0, c0 + 1] * tc
    bot = elev[r0 + 1, c0] * (1 - tc) + elev[r0 + 1, c0 + 1] * tc
    return top * (1 - tr) + bot * tr


@njit(cache=True)
def quat_from_ypr(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of yaw about +z, then nose-up pitch, then roll (left side up positive)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    # Nose-up pitch is a negative rotation about the body +y (left) axis in ENU.
    cp, sp = math.cos(-pitch / 2), math.sin(-pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    w = cy * cp * cr + sy * sp * sr
    x = cy * cp * sr - sy * sp * cr
    y = cy * sp * cr + sy * cp * sr
    z = sy * cp * cr - cy * sp * sr
    return (w, x, y, z)


@njit(cache=True)
def _free(blocked, ip, fp, x, y):
    r, c = cell(ip, fp, x, y)
    return r >= 0 and not blocked[r, c]


@njit(cache=True)
def _wall(blocked, ip, fp, x, y, nx, ny):
    """The end of a move that meets a wall: slide along it if one axis is free."""
    if _free(blocked, ip, fp, nx, ny):
        return nx, ny
    if abs(nx - x) >= abs(ny - y):
        ax, ay, bx, by = nx, y, x, ny
    else:
        ax, ay, bx, by = x, ny, nx, y
    if _free(blocked, ip, fp, ax, ay):
        return ax, ay
    if _free(blocked, ip, fp, bx, by):
        return bx, by
    return x, y


@njit(cache=True)
def _state(terrain, ip, fp, x, y, yaw, speed, reading, out):
    """Fill ``out`` (:data:`N_OUT`) with the state at pose (x, y, yaw) moving at ``speed``;
    False when the pose is off the map."""
    grad_x, grad_y, elev, slope, _ = terrain
    r, c = cell(ip, fp, x, y)
    if r < 0:
        return False
    gx, gy = grad_x[r, c], grad_y[r, c]
    ch, sh = math.cos(yaw), math.sin(yaw)
    pitch = math.atan(gx * ch + gy * sh)
    roll = math.atan(-gx * sh + gy * ch)
    z = elevation(elev, ip[ROWS], ip[COLS], fp[X0], fp[Y0], fp[DX], fp[DY], x, y)
    cp = math.cos(pitch)
    # speed is the horizontal ground speed (signed by the direction of travel)
    if ip[TABLE]:
        vx, vy, vz = speed * ch, speed * sh, speed * math.tan(pitch)
        shown = abs(speed) * reading
    else:
        vx, vy, vz = speed * cp * ch, speed * cp * sh, speed * math.sin(pitch)
        shown = abs(speed)
    out[0], out[1], out[2] = x, y, z
    out[3], out[4], out[5], out[6] = quat_from_ypr(yaw, pitch, roll)
    out[7], out[8], out[9] = vx, vy, vz
    out[10] = shown
    out[11] = np.float64(slope[r, c])
    out[12] = math.degrees(pitch)
    out[13] = math.degrees(roll)
    return True


@njit(cache=True)
def states(pose, terrain, ip, fp, out):
    """The states of vehicles at rest at ``pose`` ((n, 3) x, y, yaw) into ``out`` ((n,
    :data:`N_OUT`)); the index of the first vehicle off the map, or -1."""
    for i in range(pose.shape[0]):
        if not _state(terrain, ip, fp, pose[i, 0], pose[i, 1], pose[i, 2], 0.0, 1.0, out[i]):
            return i
        out[i, 14] = 0.0
    return -1


@njit(cache=True)
def _step_linear(terrain, soil, ip, fp, pose, dyn, fwd, yaw_rate):
    """The linear model's sub-steps of one vehicle; the distance driven, m."""
    _, _, _, slope, blocked = terrain
    soft, rci, pull, extra = soil
    h, theta_max = fp[H], fp[THETA_MAX]
    dist = 0.0
    for _ in range(ip[SUBSTEPS]):
        x, y, yaw = pose[0], pose[1], pose[2]
        r, c = cell(ip, fp, x, y)
        if r < 0:
            r, c = 0, 0
        theta = py_min(np.float64(slope[r, c]), theta_max)
        on_soft = ip[SOIL] != 0 and soft[r, c]
        if on_soft:
            grade = equivalent_grade(theta, extra[r, c], pull[r, c], fp[FIRM_LIMIT])
            theta = py_min(grade, theta_max)
        v_lim = fp[MAX_SPEED] * (1.0 - fp[SLOPE_FACTOR] * theta / theta_max)
        w = yaw_rate
        if on_soft and rci[r, c] < fp[VCI1]:  # SoilTraction.bogged
            v_lim, w = 0.0, 0.0  # the tracks spin in place: it neither moves nor turns
        dyn[W] = w
        v = py_max(-v_lim, py_min(v_lim, fwd))
        yaw = py_mod(yaw + w * h + _PI, _TAU) - _PI
        nx, ny = x + v * h * math.cos(yaw), y + v * h * math.sin(yaw)
        nx, ny = _wall(blocked, ip, fp, x, y, nx, ny)
        dist += py_hypot(nx - x, ny - y)
        pose[0], pose[1], pose[2] = nx, ny, yaw
    return dist


@njit(cache=True)
def _step_table(terrain, soil, table, twin, ip, fp, pose, dyn, fwd, yaw_rate):
    """The table model's sub-steps of one vehicle; ``(distance driven m, speed reading)``."""
    grad_x, grad_y, _, _, blocked = terrain
    soft, rci, pull, extra = soil
    g_axis, s_axis, c_axis, ratio, rise_s, drift_mps, reading_ratio, slip_share = table[:8]
    turn_v, turn_w, yaw_ratio, yaw_rise = table[8:]
    twin_s, twin_c, twin_v, twin_w, twin_speed, twin_yaw = twin
    h = fp[H]
    dist = 0.0
    reading = 1.0
    sign = 1.0 if fwd >= 0.0 else -1.0
    for _ in range(ip[SUBSTEPS]):
        x, y, yaw = pose[0], pose[1], pose[2]
        r, c = cell(ip, fp, x, y)
        if r < 0:
            r, c = 0, 0
        gx, gy = grad_x[r, c], grad_y[r, c]
        on_soft = ip[SOIL] != 0 and soft[r, c]
        bogged = on_soft and rci[r, c] < fp[VCI1]  # SoilTraction.bogged
        # Skid steering: the hull turns at the table's share of the commanded yaw rate
        # (a dead band below ~0.2 rad/s), reached with its rise time; bogged, not at all.
        w_target, w_rise = turn_rate(turn_v, turn_w, yaw_ratio, yaw_rise, fwd, yaw_rate)
        w_target = 0.0 if bogged else w_target * fp[YAW_SCALE]
        speed_factor = 1.0  # the twin's soil calibration, on a soft cell that carries it
        if on_soft and not bogged:
            share = (rci[r, c] - fp[VCI1]) / fp[FIRM_EXCESS]  # SoilTraction.excess_share
            speed_factor = speed_factor_at(twin_s, twin_c, twin_speed, share, fwd)
            w_target *= yaw_factor_at(twin_s, twin_v, twin_w, twin_yaw, share, fwd, yaw_rate)
        w = dyn[W]
        w += (w_target - w) * (1.0 - math.exp(-h * _LN10 / py_max(w_rise, h)))
        dyn[W] = w
        yaw = py_mod(yaw + w * h + _PI, _TAU) - _PI
        ch, sh = math.cos(yaw), math.sin(yaw)
        along = gx * ch + gy * sh  # rise per metre along the heading
        across = -gx * sh + gy * ch  # rise per metre to the left
        grade = math.degrees(math.atan(sign * along))
        side = math.degrees(math.atan(abs(across))) * fp[SIDE_SCALE]
        if on_soft:
            grade = equivalent_grade(grade, extra[r, c], pull[r, c], fp[FIRM_LIMIT])
        if fwd != 0.0:
            wts = corners(g_axis, s_axis, c_axis, grade, side, fwd)
            target = abs(fwd) * at_corners(ratio, wts)
            rise = py_max(at_corners(rise_s, wts), h)
            drift = at_corners(drift_mps, wts)
            reading = at_corners(reading_ratio, wts) * fp[READING_SCALE]
            dyn[SLIP] = py_min(1.0, py_max(0.0, at_corners(slip_share, wts)))
            if bogged:  # the tracks spin in place: no ground speed, no drift
                target, drift, dyn[SLIP] = 0.0, 0.0, 1.0
            elif on_soft:
                target *= speed_factor
        else:
            target, drift = 0.0, 0.0
            rise = at_corners(rise_s, corners(g_axis, s_axis, c_axis, 0.0, 0.0, 1.0))
            dyn[SLIP] = 0.0
        # First-order lag toward the table's steady speed (90 % after the rise time).
        v = dyn[V]
        v += (target - v) * (1.0 - math.exp(-h * _LN10 / rise))
        dyn[V] = v
        dx, dy = sign * v * h * ch, sign * v * h * sh
        if drift > 0.0:
            # down-slope, across the heading: against the side slope's rise to the left
            s = -1.0 if across > 0.0 else 1.0
            dx += s * drift * h * -sh
            dy += s * drift * h * ch
        nx, ny = _wall(blocked, ip, fp, x, y, x + dx, y + dy)
        dist += py_hypot(nx - x, ny - y)
        pose[0], pose[1], pose[2] = nx, ny, yaw
    return dist, reading


@njit(cache=True)
def _immobilised(fp, timers, counters, last, inc, commanded, speed, pose, sign):
    """One tick of the :class:`~mjtestbed.kernel.backends.Immobilisation` rule of a vehicle
    (the MuJoCo vehicle's): whether it is immobilised now."""
    dt = fp[DT]
    slow = commanded and speed < fp[STUCK_SPEED]
    timers[SLOW_S] = timers[SLOW_S] + dt if slow else 0.0
    timers[COMMANDED_S] = timers[COMMANDED_S] + dt if commanded else 0.0
    interval = fp[PROGRESS_INTERVAL]
    timers[CLOCK_S] += dt
    if not counters[HAS_LAST] or timers[CLOCK_S] >= interval - 1e-9:
        timers[CLOCK_S] = py_max(0.0, timers[CLOCK_S] - interval)
        x, y, yaw = pose[0], pose[1], pose[2]
        n_inc = inc.shape[0]
        if counters[HAS_LAST]:
            lx, ly, lyaw = last[0], last[1], last[2]
            ux, uy = math.cos(yaw) + math.cos(lyaw), math.sin(yaw) + math.sin(lyaw)
            n = py_hypot(ux, uy)
            if n > 1e-6:
                ux, uy = ux / n, uy / n
            else:
                ux, uy = math.cos(yaw), math.sin(yaw)
            inc[counters[K]] = sign * ((x - lx) * ux + (y - ly) * uy)
            counters[K] = (counters[K] + 1) % n_inc
            counters[FILLED] = min(counters[FILLED] + 1, n_inc)
        last[0], last[1], last[2] = x, y, yaw
        counters[HAS_LAST] = 1
        no_progress = (
            fp[PROGRESS_M] > 0.0
            and counters[FILLED] == n_inc
            and timers[COMMANDED_S] >= fp[PROGRESS_WINDOW] - 1e-9
        )
        if no_progress:
            total = 0.0  # Python 3.11's sum(): left to right
            for k in range(n_inc):
                total += inc[k]
            no_progress = total < fp[PROGRESS_M]
        counters[NO_PROGRESS] = no_progress
    if not commanded:
        counters[NO_PROGRESS] = 0
    return timers[SLOW_S] >= fp[STUCK_TIME] - 1e-9 or counters[NO_PROGRESS] != 0


@njit(cache=True)
def step(commands, vehicles, terrain, soil, table, twin, ip, fp, out, immobilised):
    """One control tick of every vehicle: both models, every sub-step, the immobilisation
    rule, the states.

    Args:
        commands: ``(n, 2)`` float64 ``(forward_mps, yaw_rate_rps)`` per vehicle.
        vehicles: ``(pose, dyn, timers, counters, last, inc)``: ``(n, 3)`` float64 x, y, yaw;
            ``(n, 3)`` float64 :data:`V`, :data:`W`, :data:`SLIP`; ``(n, 3)`` float64
            :data:`SLOW_S`, :data:`COMMANDED_S`, :data:`CLOCK_S`; ``(n, 4)`` int64 :data:`K`,
            :data:`FILLED`, :data:`HAS_LAST`, :data:`NO_PROGRESS`; ``(n, 3)`` float64 the last
            sampled pose; ``(n, progress_samples)`` float64 forward progress per interval.
            Updated in place.
        terrain: ``(grad_x, grad_y, elev, slope, blocked)``, each ``(rows, cols)``: the ground's
            rise per metre east and north (float64), elevation (float64), slope (degrees) and
            the walls (bool).
        soil: ``(soft, rci, pull, extra)`` of the cells (bool, float64 x 3; any shape when
            ``ip[SOIL]`` is 0).
        table: the mobility table's axes and fields (grade, side slope, command axes; speed
            ratio, rise time, drift, speed reading ratio, slip; the turning table's speed and
            yaw command axes, yaw rate ratio and rise time).
        twin: the soil calibration (``SoilMobility``'s shares, commands, turn speeds, yaw
            commands, speed and yaw factors).
        ip, fp: the int and float parameters (the module's indices).
        out: ``(n, N_OUT)`` float64, the states (written).
        immobilised: ``(n,)`` bool (written).

    Returns:
        -1, or the index of a vehicle that ended off the map (the arrays are then partly
        stepped).
    """
    pose, dyn, timers, counters, last, inc = vehicles
    dt, max_speed, max_yaw = fp[DT], fp[MAX_SPEED], fp[MAX_YAW]
    for i in range(commands.shape[0]):
        fwd = py_max(-max_speed, py_min(max_speed, commands[i, 0]))
        yaw_rate = py_max(-max_yaw, py_min(max_yaw, commands[i, 1]))
        if ip[TABLE]:
            dist, reading = _step_table(
                terrain, soil, table, twin, ip, fp, pose[i], dyn[i], fwd, yaw_rate
            )
        else:
            dist, reading = _step_linear(terrain, soil, ip, fp, pose[i], dyn[i], fwd, yaw_rate), 1.0
        speed = math.copysign(dist / dt, fwd) if fwd else 0.0
        half = 0.5 * yaw_rate * fp[GAUGE]
        commanded = py_max(abs(fwd - half), abs(fwd + half)) > fp[COMMAND_MPS]
        moving = py_max(abs(speed), abs(dyn[i, W]) * 0.5 * fp[GAUGE])  # a pivot moves
        sign = 1.0 if fwd >= 0 else -1.0
        immobilised[i] = _immobilised(
            fp, timers[i], counters[i], last[i], inc[i], commanded, moving, pose[i], sign
        )
        if not _state(terrain, ip, fp, pose[i, 0], pose[i, 1], pose[i, 2], speed, reading, out[i]):
            return i
        out[i, 14] = dyn[i, SLIP] if ip[TABLE] else 0.0
    return -1
