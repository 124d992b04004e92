"""Convoy followers: kinematic entities that trail the lead vehicle's path at fixed spacing.

A convoy of N entities is the SUT's lead vehicle (physical under the ``mujoco`` backend) plus
N−1 followers. Follower ``i`` sits on the lead's breadcrumb trail ``i · spacing_m`` metres
behind the lead (arc length), facing along the trail, on the terrain surface. Before the lead
has driven that far, the trail is extended straight backwards from the start (clamped to the
map). Followers are cheap (no physics): :meth:`ConvoyTrail.follower_columns` places all of them
at once with numpy (the same operations in the same order as the one-at-a-time
:meth:`ConvoyTrail.followers`, so the same bits), and :class:`FleetStates` gives their
:class:`VehicleState` only when one is asked for, so a 1000-entity SIL session keeps 60 Hz.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np

from mjtestbed.kernel.backends import SurfaceGrid, VehicleState, quat_from_ypr
from mjtestbed.kernel.compiled import follower_speeds, heading_deg, place_followers
from mjtestbed.terrain.analysis import TerrainAnalysis


@dataclass(frozen=True)
class FollowerColumns:
    """Kinematic followers of one tick as columns (follower ``first + k`` at index ``k``).

    ``seg`` is each follower's trail segment: its quaternion, yaw and heading are the
    segment's (:attr:`ConvoyTrail.segment_quat`, ...), computed once per segment.
    """

    first: int
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    speed: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    slope: np.ndarray
    seg: np.ndarray

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def stopped(self, mask: np.ndarray, previous: FollowerColumns) -> FollowerColumns:
        """These columns with the followers in ``mask`` left where ``previous`` had them, at
        rest (a follower out of fuel stays where it stopped; the trail moves on)."""
        if not np.logical_or.reduce(mask):  # mask.any(), without its Python wrapper
            return self
        keep = np.asarray(mask, dtype=bool)

        def pick(new: np.ndarray, old: np.ndarray) -> np.ndarray:
            return np.where(keep, old, new)

        return FollowerColumns(
            first=self.first,
            x=pick(self.x, previous.x),
            y=pick(self.y, previous.y),
            z=pick(self.z, previous.z),
            speed=np.where(keep, 0.0, self.speed),
            vx=np.where(keep, 0.0, self.vx),
            vy=np.where(keep, 0.0, self.vy),
            slope=pick(self.slope, previous.slope),
            seg=pick(self.seg, previous.seg),
        )


_GROWN = (
    ("_ax", ()),
    ("_ay", ()),
    ("_as", ()),
    ("_cos", ()),
    ("_sin", ()),
    ("_seg_quat", (4,)),
    ("_seg_heading", ()),
)
"""The trail's arrays (name, shape of a row), grown together by ``ConvoyTrail._grow``."""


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
        # The trail as growing arrays (for follower_columns), and per segment j (points j-1 to
        # j; j = 0 is unused): yaw, cos/sin of it, quaternion, the quaternion's yaw and the
        # manifest's heading of it (as lists, and the quaternion and heading as arrays too).
        self._cap = 0
        self._n_pts = 0
        self.segment_yaw: list[float] = [self._yaw0]
        self.segment_quat: list[tuple[float, float, float, float]] = [(1.0, 0.0, 0.0, 0.0)]
        self.segment_quat_yaw: list[float] = [0.0]
        self.segment_heading: list[float] = [heading_deg(0.0)]
        for _ in range(len(self._s)):
            self._grow()
        k = np.arange(self.first_kinematic, self.n + 1, dtype=np.int64)
        self._col_index = k.astype(np.float64)
        self._col_back = self._col_index * self.spacing  # each follower's arc length behind
        # The places of the last follower_columns and the trail's length then (a trail changes
        # only by a point appended): read again while the trail has not grown.
        self._col_placed: tuple[int, tuple[np.ndarray, ...]] | None = None
        self._seg_values: tuple[np.ndarray, tuple[list, list]] | None = None  # the last call's
        self._col_last_s = np.array([self._last_s[int(i)] for i in k], dtype=np.float64)

    def _grow(self) -> None:
        """Copy the newest trail point into the arrays and cache its segment's geometry."""
        j = self._n_pts
        if j >= self._cap:
            cap = max(64, 2 * self._cap)
            for name, width in _GROWN:
                old = getattr(self, name, np.zeros((0, *width)))
                new = np.zeros((cap, *width))
                new[: old.shape[0]] = old
                setattr(self, name, new)
            self._cap = cap
        self._ax[j], self._ay[j] = self._pts[j]
        self._as[j] = self._s[j]
        self._n_pts = j + 1
        if j == 0:
            self._cos[0], self._sin[0] = 1.0, 0.0  # no segment ends at point 0
            self._seg_quat[0] = self.segment_quat[0]
            self._seg_heading[0] = self.segment_heading[0]
            return
        (ax, ay), (bx, by) = self._pts[j - 1], self._pts[j]
        seg = self._s[j] - self._s[j - 1]
        yaw = math.atan2(by - ay, bx - ax) if seg > 0 else self._yaw0
        q = quat_from_ypr(yaw, 0.0, 0.0)
        self.segment_yaw.append(yaw)
        self.segment_quat.append(q)
        at_rest = VehicleState((0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0), 0.0, 0.0)
        self.segment_quat_yaw.append(at_rest.yaw_rad)
        self.segment_heading.append(heading_deg(at_rest.yaw_rad))
        self._cos[j], self._sin[j] = math.cos(yaw), math.sin(yaw)
        self._seg_quat[j] = q
        self._seg_heading[j] = self.segment_heading[j]

    def update(self, lead_xy: tuple[float, float]) -> None:
        """Append the lead's new position when it moved more than 0.25 m."""
        d = math.dist(self._pts[-1], lead_xy)
        if d > 0.25:
            self._pts.append((float(lead_xy[0]), float(lead_xy[1])))
            self._s.append(self._s[-1] + d)
            self._grow()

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

    def follower_columns(self) -> FollowerColumns:
        """The kinematic followers (``first_kinematic`` .. n) placed at once, as columns.

        The same numbers as :meth:`followers` (each step is the same IEEE operation on each
        follower; the trigonometry is done once per trail segment with :mod:`math`). Use one of
        the two per trail: each keeps its own record of where the followers were. While the
        trail has not grown (the lead has not moved 0.25 m) the places are the last call's: the
        same arrays, with this call's speeds.
        """
        n = self._n_pts
        if self._col_placed is None or self._col_placed[0] != n:
            # the trail grew (or first call): place the followers again
            s = self._s[-1] - self._col_back
            s = np.where(s > 0.0, s, 0.0)  # max(0.0, s)
            self._col_placed = (n, self._place(n, s))
        # else the same places as the last call (a stopped lead)
        x, y, z, slope, j, cos, sin = self._col_placed[1]
        # max(0, s) and the speeds as above, at once (compiled: the same operations)
        out = np.empty((4, self._col_back.shape[0]))  # new arrays: the last tick's are kept
        follower_speeds(self._s[-1], self._col_back, self._col_last_s, self.dt_s, cos, sin, out)
        s, speed, vx, vy = out
        self._col_last_s = s
        return FollowerColumns(
            first=self.first_kinematic,
            x=x,
            y=y,
            z=z,
            speed=speed,
            vx=vx,
            vy=vy,
            slope=slope,
            seg=j,
        )

    def _place(self, n: int, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """The followers at trail distances ``s`` over the first ``n`` trail points: x, y, z,
        slope, segment and the segment's cos and sin (``_at(s)`` and the grid's reads, in
        one compiled pass: :func:`mjtestbed.kernel.compiled.place_followers`)."""
        g = self.grid
        slopes = self.analysis.slope_deg
        out = np.empty((6, s.shape[0]))
        seg = np.empty(s.shape[0], dtype=np.int64)
        place_followers(
            s,
            self._as[:n],
            self._ax,
            self._ay,
            self._cos,
            self._sin,
            g.rows,
            g.cols,
            float(g.x0),
            float(g.y0),
            g.dx,
            g.dy,
            g.elev,
            slopes,
            out,
            seg,
        )
        x, y, z, slope, cos, sin = out
        return x, y, z, slope, seg, cos, sin

    def segment_arrays(self, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The quaternion (``(n, 4)``) and the manifest's heading (``(n,)``, degrees) of each
        trail segment in ``seg`` (float64 arrays of :attr:`segment_quat` and
        :attr:`segment_heading`)."""
        return self._seg_quat[seg], self._seg_heading[seg]

    def segment_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """Every segment's quaternion (``(m, 4)``) and manifest heading (``(m,)``) by segment
        number, as float64 arrays (at least as many rows as segments: index them with a
        follower's ``seg``). The trail's own arrays, replaced as it grows: read them, do not
        change them."""
        return self._seg_quat, self._seg_heading

    def segment_values(self, seg: np.ndarray) -> tuple[list[tuple[float, ...]], list[float]]:
        """:meth:`segment_arrays` as the segments' own Python values (one quaternion tuple and
        one heading float per segment, shared by every follower on it). For the very ``seg``
        array of the last call (the followers' places did not change), the same lists: read
        them, do not change them."""
        last = self._seg_values
        if last is not None and last[0] is seg:  # the same segments as the last call's
            return last[1]
        at = seg.tolist()
        out = (
            list(map(self.segment_quat.__getitem__, at)),
            list(map(self.segment_heading.__getitem__, at)),
        )
        self._seg_values = (seg, out)
        return out

    def follower_state(self, cols: FollowerColumns, k: int) -> VehicleState:
        """The :class:`VehicleState` of the ``k``-th follower of ``cols``."""
        j = int(cols.seg[k])
        return VehicleState(
            position_m=(float(cols.x[k]), float(cols.y[k]), float(cols.z[k])),
            quat_wxyz=self.segment_quat[j],
            velocity_mps=(float(cols.vx[k]), float(cols.vy[k]), 0.0),
            speed_mps=float(cols.speed[k]),
            slope_deg=float(cols.slope[k]),
        )

    def followers(self) -> list[VehicleState]:
        """States of the kinematic followers (``first_kinematic`` .. n), nearest the lead first.

        The one-at-a-time reference of :meth:`follower_columns`.
        """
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


class FleetStates(Mapping[str, VehicleState]):
    """Every entity's :class:`VehicleState` of one tick: the physical ones as given, the
    kinematic followers as columns, each follower's state made only when asked for.

    Args:
        physical: the backend's states, ids in order.
        follower_ids: ids of the followers in ``columns``, in order.
        columns: the followers' columns (or None without followers).
        trail: the trail the columns came from (its per-segment quaternions).
        rows: the physical states' numbers as rows, in their order
            (:func:`~mjtestbed.kernel.backends.state_rows`), or None.
    """

    def __init__(
        self,
        physical: Mapping[str, VehicleState],
        follower_ids: Sequence[str] = (),
        columns: FollowerColumns | None = None,
        trail: ConvoyTrail | None = None,
        rows: np.ndarray | None = None,
    ) -> None:
        self.physical = dict(physical)
        self.rows = rows
        self.follower_ids = tuple(follower_ids)  # a tuple given is kept (the kernel's, every tick)
        self.columns = columns
        self.trail = trail
        self._pos: dict[str, int] | None = None  # follower id -> row, made when first needed
        self._made: dict[str, VehicleState] = {}

    def __getitem__(self, entity_id: str) -> VehicleState:
        st = self.physical.get(entity_id)
        if st is not None:
            return st
        st = self._made.get(entity_id)
        if st is None:
            if self._pos is None:
                self._pos = {eid: k for k, eid in enumerate(self.follower_ids)}
            k = self._pos[entity_id]  # KeyError for an unknown id, as a dict
            assert self.trail is not None and self.columns is not None
            st = self._made[entity_id] = self.trail.follower_state(self.columns, k)
        return st

    def __iter__(self) -> Iterator[str]:
        return chain(self.physical, self.follower_ids)

    def __len__(self) -> int:
        return len(self.physical) + len(self.follower_ids)

    def __repr__(self) -> str:
        return f"FleetStates({dict(self.items())!r})"
