"""The kinematic kernel's ports of Python's arithmetic give Python's bits.

The kernel (``mjtestbed.kernel._kinematic``) must give the states the backend's Python gave,
bit for bit. These are the pieces whose C or numba counterparts are not Python's by
construction: ``math.hypot`` (Python 3.11's own algorithm), ``round`` to a cell, ``min``/``max``
with ties and NaN, float ``%``, the map look-ups, the axis intervals; and the C library's
transcendental functions, which numba must call as CPython does (sin and cos of one angle
included, which LLVM may pair into ``sincos``).
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import pytest
from numba import njit

from mjtestbed.kernel import _kinematic as k
from mjtestbed.kernel.backends import KinematicBackend, SurfaceGrid
from mjtestbed.physics.mobility import interval
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.presets import generate_preset


def _same(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Where two float64 arrays hold the same bits (any NaN matching any NaN)."""
    return (got.view(np.uint64) == want.view(np.uint64)) | (np.isnan(got) & np.isnan(want))


@njit
def _hypots(a, b):
    out = np.empty_like(a)
    for i in range(a.size):
        out[i] = k.py_hypot(a[i], b[i])
    return out


def _pairs(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """1.2 million pairs: uniform, log-uniform 1e-6..1e3 (the sub-steps' displacements and the
    heading sums), zeros, near-equal, subnormal to huge, infinities and NaN."""
    n = 200_000
    sign = lambda m: rng.choice([-1.0, 1.0], m)  # noqa: E731
    mag = lambda lo, hi, m: sign(m) * 10.0 ** rng.uniform(lo, hi, m)  # noqa: E731
    a = [rng.uniform(-1e3, 1e3, n), mag(-6, 3, n), mag(-6, 0, n), mag(-310, 308, n)]
    b = [rng.uniform(-1e3, 1e3, n), mag(-6, 3, n), mag(-6, 3, n), mag(-310, 308, n)]
    near = mag(-6, 3, n)
    a.append(near)
    b.append(near * (1.0 + rng.uniform(-1e-6, 1e-6, n)))
    step = rng.uniform(0.0, 0.4, n)  # v·h of a sub-step along a heading
    heading = rng.uniform(-math.pi, math.pi, n)
    a.append(step * np.cos(heading))
    b.append(step * np.sin(heading))
    special = [0.0, -0.0, 5e-324, 1e-300, 1e300, 1.7e308, math.inf, -math.inf, math.nan, 3.0]
    sa, sb = np.meshgrid(special, special)
    a.append(sa.ravel())
    b.append(sb.ravel())
    zeros = rng.random(2000) < 0.5
    a.append(np.where(zeros, 0.0, mag(-6, 3, 2000)))
    b.append(np.where(zeros, mag(-6, 3, 2000), 0.0))
    return np.concatenate(a), np.concatenate(b)


def test_hypot_is_pythons_on_a_million_pairs():
    a, b = _pairs(np.random.default_rng(20260601))
    assert a.size >= 1_000_000
    want = np.array(list(map(math.hypot, a.tolist(), b.tolist())))
    got = _hypots(a, b)
    bad = ~_same(got, want)
    assert not bad.any(), f"hypot{(a[bad][0], b[bad][0])}: {got[bad][0]!r} != {want[bad][0]!r}"
    with np.errstate(over="ignore"):
        libm = np.hypot(a, b)  # the C library's: why the port exists
    assert (libm.view(np.uint64) != want.view(np.uint64)).sum() > 100


@njit
def _libm(x):
    out = np.empty((x.size, 8))
    for i in range(x.size):
        v = x[i]
        out[i, 0], out[i, 1] = math.cos(v), math.sin(v)  # one angle: LLVM may pair them
        out[i, 2] = math.tan(v)
        out[i, 3] = math.atan(v)
        out[i, 4] = math.exp(-abs(v))
        out[i, 5] = math.degrees(v)
        out[i, 6] = math.radians(v)
        out[i, 7] = k.py_mod(v + math.pi, 2 * math.pi) - math.pi
    return out


def test_the_c_library_functions_are_the_ones_python_calls():
    rng = np.random.default_rng(7)
    x = np.concatenate(
        [
            rng.uniform(-10.0, 10.0, 100_000),
            rng.choice([-1.0, 1.0], 50_000) * 10.0 ** rng.uniform(-8, 3, 50_000),
            np.arange(-40, 41) * (math.pi / 4),  # exact multiples near the wrap
            [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi],
        ]
    )
    got = _libm(x)
    fns = (
        math.cos,
        math.sin,
        math.tan,
        math.atan,
        lambda v: math.exp(-abs(v)),
        math.degrees,
        math.radians,
        lambda v: (v + math.pi) % (2 * math.pi) - math.pi,
    )
    for j, fn in enumerate(fns):
        want = np.array([fn(v) for v in x.tolist()])
        assert _same(got[:, j].copy(), want).all(), f"function {j} differs from Python's"


def test_min_max_keep_pythons_first_argument_on_ties_and_nan():
    values = [0.0, -0.0, 1.0, -1.0, math.nan, math.inf]
    for a in values:
        for b in values:
            for mine, py in ((k.py_min, min), (k.py_max, max)):
                got, want = mine(a, b), py(a, b)
                assert math.copysign(1.0, got) == math.copysign(1.0, want)
                assert got == want or (math.isnan(got) and math.isnan(want))


@pytest.fixture(scope="module")
def geographic():
    """A map of one dx per row, dx != dy, a non-zero origin, and its kernel parameters."""
    base = generate_preset("high_relief", seed=7, size=64)
    hm = Heightmap(base.elevation_m, np.linspace(2.2, 2.6, 64), 2.9, (1234.5, -678.25))
    backend = KinematicBackend(analyze(hm), 0.1)
    return SurfaceGrid(backend.analysis), backend


def test_cells_and_elevations_are_the_surface_grids(geographic):
    grid, backend = geographic
    ip, fp, elev = backend._ip, backend._fp, backend._terrain[2]
    rng = np.random.default_rng(3)
    x0, y0, x1, y1 = backend.hm.extent_m
    xs = list(rng.uniform(x0 - 5.0, x1 + 5.0, 3000))
    ys = list(rng.uniform(y0 - 5.0, y1 + 5.0, 3000))
    # exactly half a cell: round() goes to the even cell
    xs += [grid.x0 + (c + 0.5) * grid.dx for c in range(-1, 64)]
    ys += [grid.y0 + (r + 0.5) * grid.dy for r in range(-1, 64)]
    for x, y in zip(xs, ys, strict=True):
        assert k.cell(ip, fp, x, y) == (grid.rc(x, y) or (-1, -1))
        geometry = ip[k.ROWS], ip[k.COLS], fp[k.X0], fp[k.Y0], fp[k.DX], fp[k.DY]
        got, want = k.elevation(elev, *geometry, x, y), grid.elevation(x, y)
        assert got == want and type(want) is float
    for bad, error in ((math.nan, ValueError), (math.inf, OverflowError)):
        with pytest.raises(error):
            grid.rc(bad, 10.0)
        with pytest.raises(error):
            k.cell(ip, fp, bad, 10.0)


def test_interval_is_bisect_right_between_the_axis_ends():
    axis = np.array([-30.0, -10.0, 0.0, 2.5, 15.0, 33.0])
    for x in [*np.linspace(-40, 40, 801).tolist(), *axis.tolist(), -0.0]:
        i, j, t = interval(axis, x)
        if x <= axis[0] or x >= axis[-1]:
            assert (i, j, t) == ((0, 0, 0.0) if x <= axis[0] else (5, 5, 0.0))
            continue
        jj = bisect.bisect_right(axis.tolist(), x)
        assert (i, j) == (jj - 1, jj)
        assert t == (x - axis[jj - 1]) / (axis[jj] - axis[jj - 1])
    assert interval(np.array([3.0]), 7.0) == (0, 0, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        interval(axis, math.nan)
