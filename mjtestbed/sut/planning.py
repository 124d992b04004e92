"""Grid route planning (skimage least-cost paths) and a pure-pursuit path follower."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import ndimage
from skimage.graph import MCP_Geometric

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import TestbedError
from mjtestbed.terrain.heightmap import Heightmap


class PlanningError(TestbedError):
    """No route exists between start and goal on the given cost map."""


def geometric_costs(
    classes: np.ndarray, cell_size_m: tuple[float, float] = (1.0, 1.0), clearance_m: float = 0.0
) -> np.ndarray:
    """Unit cost on traversable cells, +inf on NO_GO: least cost = shortest path.

    Args:
        classes: ``(rows, cols)`` uint8 terrain classes.
        cell_size_m: ``(dx, dy)`` in metres.
        clearance_m: cells nearer NO_GO than this are impassable too, m (keeps diagonal moves
            from squeezing between two NO_GO cells).

    Returns:
        ``(rows, cols)`` float64 cost per metre.
    """
    no_go = classes == TerrainClass.NO_GO
    costs = np.ones(classes.shape, np.float64)
    if clearance_m > 0 and no_go.any():
        dx, dy = cell_size_m
        costs[ndimage.distance_transform_edt(~no_go, sampling=(dy, dx)) <= clearance_m] = np.inf
    costs[no_go] = np.inf
    return costs


def slope_aware_costs(
    classes: np.ndarray,
    slope_deg: np.ndarray,
    cell_size_m: tuple[float, float],
    *,
    clearance_m: float = 3.0,
    margin_m: float = 8.0,
    margin_penalty: float = 1.0,
) -> np.ndarray:
    """Fuel-shaped cost ``1 + θ/30`` (paper eq. 5 per metre), NO_GO and its clearance impassable.

    Cells within ``margin_m`` of NO_GO cost up to ``1 + margin_penalty`` times more, so the
    route keeps away from slopes the vehicle cannot climb.

    Args:
        classes: ``(rows, cols)`` uint8 terrain classes.
        slope_deg: ``(rows, cols)`` slope in degrees.
        cell_size_m: ``(dx, dy)`` in metres.
        clearance_m: cells nearer NO_GO than this are impassable, m.
        margin_m: width of the soft margin beyond the clearance, m.
        margin_penalty: extra cost factor at the NO_GO edge, falling linearly to 0 at margin_m.

    Returns:
        ``(rows, cols)`` float64 cost per metre.
    """
    no_go = classes == TerrainClass.NO_GO
    costs = 1.0 + np.asarray(slope_deg, np.float64) / 30.0
    if no_go.any():
        dx, dy = cell_size_m
        dist = ndimage.distance_transform_edt(~no_go, sampling=(dy, dx))
        if margin_m > 0:
            costs *= 1.0 + margin_penalty * np.clip(1.0 - dist / margin_m, 0.0, 1.0)
        costs[dist <= clearance_m] = np.inf
    costs[no_go] = np.inf
    return costs


def plan_route(
    heightmap: Heightmap,
    costs: np.ndarray,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    *,
    fallback_costs: np.ndarray | None = None,
) -> np.ndarray:
    """Least-cost route between two world points on a cost grid (``MCP_Geometric``).

    The start and goal cells are made passable (a vehicle already there can leave).
    When no route exists on ``costs``, ``fallback_costs`` is tried.

    Args:
        heightmap: gives the grid geometry.
        costs: ``(rows, cols)`` cost per metre; +inf is impassable.
        start_xy: world start (x, y), m.
        goal_xy: world goal (x, y), m.
        fallback_costs: optional second cost grid.

    Returns:
        ``(n, 2)`` float64 world (x, y) waypoints from start to goal, the exact start and goal
        at either end.

    Raises:
        PlanningError: if the goal is unreachable on every cost grid.
    """
    rows, cols = heightmap.shape
    start_rc = _cell(heightmap, start_xy)
    goal_rc = _cell(heightmap, goal_xy)
    dx, dy = heightmap.cell_size_m
    for grid in (costs, fallback_costs):
        if grid is None:
            continue
        grid = np.array(grid, np.float64, copy=True)
        for r, c in (start_rc, goal_rc):
            if not np.isfinite(grid[r, c]):
                grid[r, c] = 1.0
        mcp = MCP_Geometric(grid, sampling=(dy, dx))
        cum, _ = mcp.find_costs([start_rc], [goal_rc])
        if np.isfinite(cum[goal_rc]):
            cells = np.asarray(mcp.traceback(goal_rc), np.float64)
            x, y = heightmap.rc_to_xy(cells[:, 0], cells[:, 1])
            pts = np.column_stack([x, y])
            pts[0] = start_xy
            pts[-1] = goal_xy
            return pts
    raise PlanningError(
        f"no route from {tuple(round(v, 1) for v in start_xy)} to "
        f"{tuple(round(v, 1) for v in goal_xy)} on a {rows} x {cols} cost grid"
    )


def straight_route(start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> np.ndarray:
    """The straight segment start → goal as ``(2, 2)`` world waypoints."""
    return np.array([start_xy, goal_xy], np.float64)


def route_length_m(route: np.ndarray) -> float:
    """Polyline length of ``(n, 2)`` waypoints, m."""
    return float(np.hypot(*np.diff(route, axis=0).T).sum()) if len(route) > 1 else 0.0


def _cell(hm: Heightmap, xy: tuple[float, float]) -> tuple[int, int]:
    rows, cols = hm.shape
    r, c = hm.xy_to_rc(xy[0], xy[1])
    return int(np.clip(np.rint(r), 0, rows - 1)), int(np.clip(np.rint(c), 0, cols - 1))


class PurePursuit:
    """Follow a polyline: steer toward a look-ahead point, slow down for turns and arrival.

    Args:
        route: ``(n, 2)`` world (x, y) waypoints.
        max_speed_mps: cruise speed, m/s.
        max_yaw_rate_rps: yaw-rate limit, rad/s.
        lookahead_m: distance of the steering target ahead along the route, m.
        goal_radius_m: arrival radius (speed tapers inside 3x this radius), m.
    """

    def __init__(
        self,
        route: np.ndarray,
        max_speed_mps: float,
        max_yaw_rate_rps: float,
        *,
        lookahead_m: float = 4.0,
        goal_radius_m: float = 4.0,
        yaw_gain: float = 2.0,
    ) -> None:
        self.route = np.ascontiguousarray(route, np.float64)
        if self.route.ndim != 2 or self.route.shape[1:] != (2,) or len(self.route) == 0:
            raise PlanningError(
                f"route has shape {self.route.shape}; it must be (n, 2) waypoints, n >= 1"
            )
        seg = np.hypot(*np.diff(self.route, axis=0).T) if len(self.route) > 1 else np.zeros(0)
        self._s = np.concatenate([[0.0], np.cumsum(seg)])
        self.max_speed = float(max_speed_mps)
        self.max_yaw = float(max_yaw_rate_rps)
        self.lookahead = float(lookahead_m)
        self.goal_radius = float(goal_radius_m)
        self.yaw_gain = float(yaw_gain)
        self._idx = 0
        if not _PROGRESS_LOADED:  # from numba's cache (or compiled) now, not in a paced tick
            self.command(0.0, 0.0, 0.0)
            self._idx = 0
            _PROGRESS_LOADED.append(True)

    def command(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        """``(forward_mps, yaw_rate_rps)`` toward the route from pose (x, y, yaw)."""
        self._idx, speed, yaw_rate = _pursue(
            self.route, self._s, self._idx, float(x), float(y), float(yaw), self.max_speed,
            self.max_yaw, self.lookahead, self.goal_radius, self.yaw_gain, _SQUARE,
        )  # fmt: skip
        return speed, yaw_rate


PROGRESS_WINDOW = 60
"""Waypoints ahead of the last closest one that :class:`PurePursuit` searches each command."""
_PROGRESS_LOADED: list[bool] = []


@njit(cache=True)
def _progress(pts, s, idx, x, y, lookahead):  # pragma: no cover - compiled
    """``(closest, target)`` route indices: the closest waypoint to (x, y) in the window of
    ``PROGRESS_WINDOW`` waypoints from ``idx`` (progress is monotone; the first of equals), and
    the first waypoint at least ``lookahead`` metres of route beyond it (the last one when the
    route ends sooner)."""
    n = pts.shape[0]
    hi = min(n, idx + PROGRESS_WINDOW)
    best, arg = np.inf, 0
    for i in range(idx, hi):
        dx, dy = pts[i, 0] - x, pts[i, 1] - y
        d2 = dx * dx + dy * dy
        if d2 != d2:  # NaN: np.argmin's answer, the first NaN
            arg = i - idx
            break
        if d2 < best or i == idx:
            best, arg = d2, i - idx
    idx += arg
    target = s[idx] + lookahead
    lo, up = 0, s.shape[0]
    if target != target:
        lo = up  # np.searchsorted puts NaN after every number
    while lo < up:  # np.searchsorted(s, target), side "left"
        mid = (lo + up) // 2
        if s[mid] < target:
            lo = mid + 1
        else:
            up = mid
    return idx, min(lo, n - 1)


_TURN_IN_PLACE_RAD = math.radians(35)
"""Heading error beyond which the follower turns on the spot."""
_SQUARE = np.array([2.0])
"""The exponent of the speed's cos² read at run time, so that the compiled follower calls the C
library's ``pow`` as Python's ``x ** 2`` does (a constant 2 would be folded into ``x * x``)."""


@njit(cache=True)
def _pursue(  # pragma: no cover - compiled
    pts, s, idx, x, y, yaw, max_speed, max_yaw, lookahead, goal_radius, yaw_gain, square
):
    """``(closest index, forward_mps, yaw_rate_rps)`` of :meth:`PurePursuit.command`: Python's
    float arithmetic (its ``min``/``max`` ties, ``%``, ``**``), operation for operation."""
    idx, j = _progress(pts, s, idx, x, y, lookahead)
    tx, ty = pts[j, 0], pts[j, 1]
    gx, gy = pts[pts.shape[0] - 1, 0], pts[pts.shape[0] - 1, 1]
    err = (math.atan2(ty - y, tx - x) - yaw + math.pi) % (2.0 * math.pi) - math.pi
    g = yaw_gain * err
    g = g if g < max_yaw else max_yaw  # min(max_yaw, g)
    yaw_rate = g if g > -max_yaw else -max_yaw  # max(-max_yaw, ...)
    # sqrt of the sum of squares, not hypot: IEEE-exact in every language, so an external
    # client re-implementing this follower reproduces it bit for bit.
    dist_goal = math.sqrt((gx - x) * (gx - x) + (gy - y) * (gy - y))
    c = math.cos(err)
    speed = max_speed * math.pow(c if c > 0.0 else 0.0, square[0])  # max(0, cos)²
    if abs(err) > _TURN_IN_PLACE_RAD:
        speed = 0.0  # turn on the spot rather than drive wide
    r = dist_goal / (3.0 * goal_radius)
    cap = max_speed * (r if r > 0.25 else 0.25)
    return idx, (cap if cap < speed else speed), yaw_rate
