"""Convoy followers: kinematic entities that trail the lead vehicle's path at fixed spacing.

A convoy of N entities is the SUT's lead vehicle (physical under the ``mujoco`` backend) plus
N−1 followers. Follower ``i`` sits on the lead's breadcrumb trail ``i · spacing_m`` metres
behind the lead (arc length), facing along the trail, on the terrain surface. Before the lead
has driven that far, the trail is extended straight backwards from the start (clamped to the
map). Followers are cheap (no physics), so a 100-entity SIL session runs at 60 Hz.
"""

from __future__ import annotations

import bisect
import math

from mjtestbed.kernel.backends import SurfaceGrid, VehicleState, quat_from_ypr
from mjtestbed.terrain.analysis import TerrainAnalysis


class ConvoyTrail:
    """The lead's path as a polyline with cumulative arc length, and followers placed on it.

    Args:
        analysis: terrain (surface height, slope) the followers sit on.
        start_xy: the lead's start, m.
        start_yaw_rad: the lead's start heading, rad.
        n_followers: followers behind the lead (numbered 1..n; follower i keeps i·spacing_m).
        spacing_m: gap between consecutive entities along the trail, m.
        dt_s: tick, s (to report follower speed).
        first_kinematic: the lowest follower number placed kinematically by
            :meth:`followers`; those below it are driven by a backend toward :meth:`slot`.
    """

    def __init__(
        self,
        analysis: TerrainAnalysis,
        start_xy: tuple[float, float],
        start_yaw_rad: float,
        n_followers: int,
        *,
        spacing_m: float = 12.0,
        dt_s: float = 0.1,
        first_kinematic: int = 1,
    ) -> None:
        self.analysis = analysis
        self.hm = analysis.heightmap
        self.n = int(n_followers)
        self.spacing = float(spacing_m)
        self.dt_s = float(dt_s)
        self.grid = SurfaceGrid(analysis)
        self.first_kinematic = int(first_kinematic)
        x0, y0, x1, y1 = self.hm.extent_m
        # Keep the initial tail a vehicle footprint inside the map (physical followers spawn on it).
        m = 4.0
        x0, y0, x1, y1 = x0 + m, y0 + m, x1 - m, y1 - m
        back = self.n * self.spacing + 1.0
        bx = start_xy[0] - back * math.cos(start_yaw_rad)
        by = start_xy[1] - back * math.sin(start_yaw_rad)
        tail = (min(max(bx, x0), x1), min(max(by, y0), y1))
        self._pts: list[tuple[float, float]] = [tail, (float(start_xy[0]), float(start_xy[1]))]
        seg = math.dist(*self._pts)
        self._s: list[float] = [0.0, seg]
        self._last_s = {i: max(0.0, seg - i * self.spacing) for i in range(1, self.n + 1)}
        self._yaw0 = float(start_yaw_rad)

    def update(self, lead_xy: tuple[float, float]) -> None:
        """Append the lead's new position when it moved more than 0.25 m."""
        d = math.dist(self._pts[-1], lead_xy)
        if d > 0.25:
            self._pts.append((float(lead_xy[0]), float(lead_xy[1])))
            self._s.append(self._s[-1] + d)

    def _at(self, s: float) -> tuple[float, float, float]:
        s_arr = self._s
        j = bisect.bisect_left(s_arr, s)
        j = min(max(j, 1), len(s_arr) - 1)
        (ax, ay), (bx, by) = self._pts[j - 1], self._pts[j]
        seg = s_arr[j] - s_arr[j - 1]
        f = 0.0 if seg <= 0 else min(max((s - s_arr[j - 1]) / seg, 0.0), 1.0)
        yaw = math.atan2(by - ay, bx - ax) if seg > 0 else self._yaw0
        return ax + f * (bx - ax), ay + f * (by - ay), yaw

    def slot(self, i: int) -> tuple[float, float, float]:
        """World ``(x, y, yaw)`` of follower ``i``'s place on the trail (i·spacing behind)."""
        return self._at(max(0.0, self._s[-1] - i * self.spacing))

    def followers(self) -> list[VehicleState]:
        """States of the kinematic followers (``first_kinematic`` .. n), nearest the lead first."""
        out = []
        head = self._s[-1]
        grid = self.grid
        for i in range(self.first_kinematic, self.n + 1):
            s = max(0.0, head - i * self.spacing)
            speed = max(0.0, s - self._last_s[i]) / self.dt_s
            self._last_s[i] = s
            x, y, yaw = self._at(s)
            ri, ci = grid.rc_clamped(x, y)
            z = grid.elevation(x, y)
            ch, sh = math.cos(yaw), math.sin(yaw)
            out.append(
                VehicleState(
                    position_m=(x, y, z),
                    quat_wxyz=quat_from_ypr(yaw, 0.0, 0.0),
                    velocity_mps=(speed * ch, speed * sh, 0.0),
                    speed_mps=speed,
                    slope_deg=float(self.analysis.slope_deg[ri, ci]),
                )
            )
        return out
