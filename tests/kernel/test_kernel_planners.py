"""SUT planners on analytic maps: shortest vs slope-aware routes, NO_GO avoidance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from kernel_scenarios import designed, flat, ridge

from mjtestbed.enums import TerrainClass
from mjtestbed.sut import GreedySut, RiskAwareSut, make_sut
from mjtestbed.sut.planning import PlanningError, plan_route, route_length_m
from mjtestbed.sut.protocol import MissionContext


def _context(sc, request_pct=10.0) -> MissionContext:
    return MissionContext(
        heightmap=sc.heightmap,
        slope_deg=sc.analysis.slope_deg,
        classes=sc.analysis.classes,
        start_xy=sc.start_xy,
        goal_xy=sc.goal_xy,
        goal_radius_m=4.0,
        slope_max_deg=30.0,
        max_speed_mps=5.0,
        max_yaw_rate_rps=0.8,
        request_pct=request_pct,
    )


def _classes_on(sc, route):
    return np.array([sc.analysis.class_at(x, y) for x, y in route])


def test_greedy_takes_the_straight_line_on_flat_ground():
    sc = designed(flat(), (10.0, 50.0), (90.0, 50.0))
    sut = GreedySut()
    sut.reset(_context(sc))
    assert route_length_m(sut.route) == pytest.approx(80.0, abs=0.5)


def test_routes_avoid_no_go_and_risk_aware_pays_for_slope():
    # A north-south ridge (~25° flanks, traversable) with a low saddle 20 m south of the
    # straight line: greedy climbs straight over, risk_aware detours through the saddle.
    n = 101
    yy, xx = np.mgrid[0:n, 0:n]
    y_world = (n - 1) - yy
    saddle = 1.0 - 0.9 * np.exp(-((y_world - 30.0) ** 2) / (2 * 6.0**2))
    hill = 100.0 + 6.0 * saddle * np.exp(-((xx - 50.0) ** 2) / (2 * 8.0**2))
    sc = designed(hill, (10.0, 50.0), (90.0, 50.0))
    assert not (sc.analysis.classes == TerrainClass.NO_GO).any()
    g, r = GreedySut(), RiskAwareSut()
    g.reset(_context(sc))
    r.reset(_context(sc, 30.0))
    slope = lambda route: np.mean([sc.analysis.slope_at(x, y) for x, y in route])  # noqa: E731
    assert route_length_m(g.route) < route_length_m(r.route)
    assert slope(r.route) < slope(g.route)
    # Both avoid a real NO_GO ridge with a gap.
    elev = ridge()
    elev[70:95, :] = 100.0
    sc2 = designed(elev, (20.0, 50.0), (80.0, 50.0))
    for sut in (GreedySut(), RiskAwareSut()):
        sut.reset(_context(sc2))
        assert (_classes_on(sc2, sut.route) != TerrainClass.NO_GO).all()


def test_unreachable_goal_is_a_planning_error():
    sc = designed(ridge(height_m=60.0), (20.0, 50.0), (80.0, 50.0))
    costs = np.where(sc.analysis.classes == TerrainClass.NO_GO, np.inf, 1.0)
    with pytest.raises(PlanningError, match="no route"):
        plan_route(sc.heightmap, costs, sc.start_xy, sc.goal_xy)


def test_resupply_policies():
    sc = designed(flat(), (10.0, 50.0), (90.0, 50.0))

    class _Ent:
        def __init__(self, fuel, status="NOMINAL"):
            self.id, self.fuel_pct, self.status = "vehicle-0", fuel, status

    class _Manifest:
        def __init__(self, fuel, status="NOMINAL"):
            self.entities = (_Ent(fuel, status),)

    class _Tel:
        position_m = (10.0, 50.0, 100.0)
        quat_wxyz = (1.0, 0.0, 0.0, 0.0)
        speed_mps = 0.0
        slope_deg = 0.0

    g = make_sut("greedy")
    g.reset(_context(sc, 10.0))
    r = make_sut("risk_aware")
    r.reset(_context(sc, 30.0))
    assert not g.observe(_Manifest(25.0), _Tel()).request_resupply
    assert g.observe(_Manifest(9.0), _Tel()).request_resupply
    assert r.observe(_Manifest(25.0), _Tel()).request_resupply
    assert not r.observe(_Manifest(25.0, "RESUPPLYING"), _Tel()).request_resupply
    halted = r.observe(_Manifest(10.0, "RESUPPLYING"), _Tel())
    assert halted.forward_mps == 0.0  # station-keeps while waiting on a delivery
    assert g.observe(_Manifest(10.0, "RESUPPLYING"), _Tel()).forward_mps >= 0.0


def _numpy_progress(pts, s, idx, x, y, lookahead):
    """The follower's window search as it was written in numpy (the oracle)."""
    hi = min(len(pts), idx + 60)
    d2 = (pts[idx:hi, 0] - x) ** 2 + (pts[idx:hi, 1] - y) ** 2
    idx += int(np.argmin(d2))
    j = int(np.searchsorted(s, s[idx] + lookahead))
    return idx, min(j, len(pts) - 1)


def test_pure_pursuit_progress_matches_numpy_argmin_and_searchsorted():
    from mjtestbed.sut.planning import PurePursuit, _progress

    rng = np.random.default_rng(5)
    checked = 0
    for n in (2, 3, 59, 60, 61, 400):
        route = np.cumsum(rng.normal(0.0, 2.0, (n, 2)), axis=0)
        route[n // 2] = route[n // 2 - 1]  # a repeated waypoint: equal distances, first wins
        s = PurePursuit(route, 5.0, 0.8)._s
        for _ in range(300):
            idx = int(rng.integers(0, n))
            x, y = route[rng.integers(0, n)] + rng.normal(0.0, 3.0, 2)
            if rng.random() < 0.1:
                x, y = route[idx]  # on a waypoint exactly
            for ahead in (0.0, 4.0, 1e9):
                got = _progress(route, s, idx, float(x), float(y), ahead)
                assert got == _numpy_progress(route, s, idx, float(x), float(y), ahead)
                checked += 1
        nan = _progress(route, s, 0, float("nan"), 0.0, 4.0)
        assert nan == _numpy_progress(route, s, 0, float("nan"), 0.0, 4.0)
    assert checked == 6 * 300 * 3


def test_pure_pursuit_refuses_a_route_that_is_not_waypoints():
    from mjtestbed.sut.planning import PurePursuit

    for bad in (np.zeros((0, 2)), np.zeros(4), np.zeros((3, 3))):
        with pytest.raises(PlanningError, match=r"must be \(n, 2\) waypoints"):
            PurePursuit(bad, 5.0, 0.8)
    follower = PurePursuit(np.asfortranarray([[0.0, 0.0], [10.0, 0.0]]), 5.0, 0.8)
    assert follower.route.flags.c_contiguous  # one compiled search for every route
    assert follower.command(0.0, 0.0, 0.0)[0] > 0.0


def _python_command(f, x, y, yaw):
    """The follower's command as it was written in Python (the oracle), from its own window
    search: Python's math, min, max, % and ** on Python floats."""
    f._idx, j = _numpy_progress(f.route, f._s, f._idx, float(x), float(y), f.lookahead)
    tx, ty = float(f.route[j, 0]), float(f.route[j, 1])
    gx, gy = float(f.route[-1, 0]), float(f.route[-1, 1])
    err = (math.atan2(ty - y, tx - x) - yaw + math.pi) % (2.0 * math.pi) - math.pi
    yaw_rate = max(-f.max_yaw, min(f.max_yaw, f.yaw_gain * err))
    dist_goal = math.sqrt((gx - x) * (gx - x) + (gy - y) * (gy - y))
    speed = f.max_speed * max(0.0, math.cos(err)) ** 2
    if abs(err) > math.radians(35):
        speed = 0.0
    speed = min(speed, f.max_speed * max(0.25, dist_goal / (3.0 * f.goal_radius)))
    return speed, yaw_rate


def test_compiled_pursuit_equals_the_python_follower_bit_for_bit():
    """`PurePursuit.command` (compiled) gives the Python follower's floats exactly: random
    routes, parameters and poses, poses at the goal, NaN; the closest indices advance alike.
    (Python's ``c ** 2`` is the C library's ``pow``, which differs from ``c * c`` in about one
    value in a thousand: the compiled follower calls ``pow`` too.)"""
    from mjtestbed.sut.planning import PurePursuit

    rng = np.random.default_rng(11)
    specs = [
        (np.cumsum(rng.normal(0.0, 3.0, (n, 2)), axis=0), *rng.uniform((0.5, 0.1, 0.5), (12, 2, 8)))
        for n in (1, 2, 5, 61, 300)
    ]
    compiled = [PurePursuit(r, v, w, goal_radius_m=g) for r, v, w, g in specs]
    oracle = [PurePursuit(r, v, w, goal_radius_m=g) for r, v, w, g in specs]
    checked = 0
    for step in range(2000):
        for f, o in zip(compiled, oracle, strict=True):
            x, y = o.route[rng.integers(0, len(o.route))] + rng.normal(0.0, 4.0, 2)
            yaw = float(rng.uniform(-7.0, 7.0))
            if step % 50 == 7:
                x, y = o.route[-1]  # at the goal
            if step == 123:
                x = float("nan")
            want = _python_command(o, float(x), float(y), yaw)
            got = f.command(float(x), float(y), yaw)
            assert np.array_equal(want, got, equal_nan=True), (want, got)
            assert f._idx == o._idx
            checked += 1
    assert checked == 2000 * 5
