"""Rejection-free sampling of spawn points, waypoints and start/goal pairs (paper eq. 4)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, SamplingError, TerrainError
from mjtestbed.terrain.analysis import TerrainAnalysis, analyze
from mjtestbed.terrain.heightmap import Heightmap

TRAVERSABLE_CLASSES: tuple[TerrainClass, ...] = (
    TerrainClass.MOBILITY_CORRIDOR,
    TerrainClass.KEY_TERRAIN,
)
"""The default classes of :meth:`TerrainSampler.sample`: every traversable cell."""

_JITTER = 0.499
"""Jitter half-width in cells: strictly inside the cell, so the nearest post stays the same."""


@dataclass(frozen=True, eq=False)
class SamplePoints:
    """Sampled points.

    Attributes:
        x_m: ``(n,)`` float64 world x (east), metres.
        y_m: ``(n,)`` float64 world y (north), metres.
        row: ``(n,)`` intp row of the cell each point lies in (row 0 north).
        col: ``(n,)`` intp column of that cell.
        cls: ``(n,)`` uint8 TerrainClass code of that cell.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    row: np.ndarray
    col: np.ndarray
    cls: np.ndarray

    def __len__(self) -> int:
        return int(self.x_m.shape[0])

    @property
    def xy_m(self) -> np.ndarray:
        """``(n, 2)`` float64 world ``(x, y)`` in metres."""
        return np.column_stack([self.x_m, self.y_m])

    def to_records(self) -> list[dict]:
        """One dict per point: ``x_m``, ``y_m``, ``row``, ``col``, ``cls`` (class name)."""
        return [
            {
                "x_m": float(x),
                "y_m": float(y),
                "row": int(r),
                "col": int(c),
                "cls": TerrainClass(int(k)).name,
            }
            for x, y, r, c, k in zip(self.x_m, self.y_m, self.row, self.col, self.cls, strict=True)
        ]


def _norm_classes(classes: Iterable[TerrainClass | int | str]) -> tuple[TerrainClass, ...]:
    out = []
    for cls in classes:
        try:
            out.append(TerrainClass[cls.upper()] if isinstance(cls, str) else TerrainClass(cls))
        except (KeyError, ValueError) as exc:
            names = ", ".join(t.name for t in TerrainClass)
            raise ConfigError(f"class {cls!r} is not a TerrainClass ({names})") from exc
    if not out:
        raise ConfigError("classes must name at least one TerrainClass")
    return tuple(sorted(set(out)))


def _names(classes: tuple[TerrainClass, ...]) -> str:
    return "+".join(c.name for c in classes)


class TerrainSampler:
    """Uniform, rejection-free sampling over the admissible cells of an analysis.

    A cell is admissible for a request when its class is one of the requested classes and,
    with ``clearance_m > 0``, its centre lies at least ``clearance_m + r_j`` metres from every
    NO_GO cell centre, where ``r_j`` (half a cell diagonal) covers the jitter inside the cell,
    and the map is treated as ringed by NO_GO one cell outside its edge posts. Every returned
    point is therefore at least ``clearance_m`` from any NO_GO cell centre and at least
    ``clearance_m - dx`` from the map edge.

    Args:
        hm: the heightmap that was analysed.
        analysis: its :class:`TerrainAnalysis`.
        clearance_m: minimum clearance from NO_GO (vehicle footprint radius), metres, >= 0.
    """

    def __init__(self, hm: Heightmap, analysis: TerrainAnalysis, clearance_m: float = 0.0):
        if analysis.shape != hm.shape:
            raise TerrainError(
                f"analysis shape {analysis.shape} differs from heightmap shape {hm.shape}"
            )
        if not (np.isfinite(clearance_m) and clearance_m >= 0.0):
            raise ConfigError(f"clearance_m={clearance_m!r} must be finite and >= 0 m")
        self.hm = hm
        self.analysis = analysis
        self.clearance_m = float(clearance_m)
        dx, dy = hm.cell_size_m
        self._jitter_radius_m = 0.5 * float(np.hypot(dx, dy))
        self._cache: dict[tuple[TerrainClass, ...], np.ndarray] = {}
        self._dist_m: np.ndarray | None = None
        self._labels: np.ndarray | None = None

    # masks ------------------------------------------------------------------------------
    @property
    def clearance_field_m(self) -> np.ndarray:
        """``(rows, cols)`` float64 distance (m) from each cell centre to the nearest NO_GO
        cell centre or to just outside the map border (0 on NO_GO cells)."""
        if self._dist_m is None:
            dx, dy = self.hm.cell_size_m
            free = np.pad(self.analysis.traversable, 1, constant_values=False)
            dist = ndimage.distance_transform_edt(free, sampling=(dy, dx))
            self._dist_m = dist[1:-1, 1:-1]
        return self._dist_m

    def admissible_mask(self, classes: Iterable[TerrainClass | int | str]) -> np.ndarray:
        """``(rows, cols)`` bool: cells a point of ``classes`` may be drawn from."""
        mask = self.analysis.mask(*_norm_classes(classes))
        if self.clearance_m > 0.0:
            mask &= self.clearance_field_m >= self.clearance_m + self._jitter_radius_m
        return mask

    def _flat(self, classes: tuple[TerrainClass, ...]) -> np.ndarray:
        if classes not in self._cache:
            self._cache[classes] = np.flatnonzero(self.admissible_mask(classes))
        return self._cache[classes]

    def n_admissible(
        self, classes: Iterable[TerrainClass | int | str] = TRAVERSABLE_CLASSES
    ) -> int:
        """Number of admissible cells for ``classes``."""
        return int(self._flat(_norm_classes(classes)).size)

    def _describe(self, classes: tuple[TerrainClass, ...]) -> str:
        a = self.analysis
        return (
            f"classes={_names(classes)} with slope_max_deg={a.slope_max_deg:g}, "
            f"key_percentile={a.key_percentile:g} (P_k={a.key_threshold_m:.2f} m), "
            f"clearance_m={self.clearance_m:g}"
        )

    def _empty_error(self, classes: tuple[TerrainClass, ...]) -> SamplingError:
        return SamplingError(f"no admissible cell for {self._describe(classes)}")

    # points -----------------------------------------------------------------------------
    def _points(self, flat: np.ndarray, rng: np.random.Generator) -> SamplePoints:
        cols = self.hm.shape[1]
        row, col = np.divmod(flat.astype(np.intp), cols)
        jr = rng.uniform(-_JITTER, _JITTER, size=flat.shape)
        jc = rng.uniform(-_JITTER, _JITTER, size=flat.shape)
        rows_n, cols_n = self.hm.shape
        fr = np.clip(row + jr, 0.0, rows_n - 1)  # posts on the map edge jitter inwards only
        fc = np.clip(col + jc, 0.0, cols_n - 1)
        x, y = self.hm.rc_to_xy(fr, fc)
        return SamplePoints(
            np.asarray(x, np.float64),
            np.asarray(y, np.float64),
            row,
            col,
            self.analysis.classes[row, col].astype(np.uint8),
        )

    def sample(
        self,
        n: int,
        classes: Iterable[TerrainClass | int | str] = TRAVERSABLE_CLASSES,
        rng: np.random.Generator | int | None = None,
    ) -> SamplePoints:
        """Draw ``n`` points uniformly over the admissible cells, jittered inside the cell.

        Args:
            n: number of points, >= 0.
            classes: TerrainClass members (or codes or names) to draw from.
            rng: the only source of randomness.

        Raises:
            SamplingError: no cell is admissible; the message names classes and thresholds.
        """
        if n < 0:
            raise ConfigError(f"n={n} must be >= 0")
        rng = np.random.default_rng(rng)
        cls = _norm_classes(classes)
        flat = self._flat(cls)
        if flat.size == 0:
            raise self._empty_error(cls)
        pick = flat[rng.integers(0, flat.size, size=int(n))]
        return self._points(pick, rng)

    # start / goal -----------------------------------------------------------------------
    @property
    def component_labels(self) -> np.ndarray:
        """``(rows, cols)`` int32 labels of 4-connected passable regions (0 = not passable).

        Passable: traversable and, with a clearance, at least ``clearance_m`` from NO_GO and
        the border (so the vehicle centre can move between admissible cells).
        """
        if self._labels is None:
            passable = self.analysis.traversable.copy()
            if self.clearance_m > 0.0:
                passable &= self.clearance_field_m >= self.clearance_m
            self._labels, _ = ndimage.label(passable)
        return self._labels

    def start_goal(
        self,
        rng: np.random.Generator | int | None = None,
        start_classes: Iterable[TerrainClass | int | str] = (TerrainClass.MOBILITY_CORRIDOR,),
        goal_classes: Iterable[TerrainClass | int | str] = (TerrainClass.KEY_TERRAIN,),
        min_distance_m: float = 0.0,
    ) -> tuple[tuple[float, float], tuple[float, float]]:
        """A start and a goal in the same connected passable component, rejection-free.

        The start is uniform over the admissible start cells that have at least one admissible
        goal cell in their component at least ``min_distance_m`` away (plus a cell diagonal, so
        the jittered points still are); the goal is uniform over those goal cells.

        Returns:
            ``((x_start, y_start), (x_goal, y_goal))`` world metres.

        Raises:
            SamplingError: no such pair exists; the message names classes and thresholds.
        """
        if not (np.isfinite(min_distance_m) and min_distance_m >= 0.0):
            raise ConfigError(f"min_distance_m={min_distance_m!r} must be finite and >= 0 m")
        rng = np.random.default_rng(rng)
        s_cls = _norm_classes(start_classes)
        g_cls = _norm_classes(goal_classes)
        labels = self.component_labels
        s_flat = self._flat(s_cls)
        g_flat = self._flat(g_cls)
        s_lab = labels.ravel()[s_flat]
        g_lab = labels.ravel()[g_flat]
        shared = np.intersect1d(s_lab[s_lab > 0], g_lab[g_lab > 0])
        what = (
            f"start {self._describe(s_cls)} and goal classes={_names(g_cls)} in one connected "
            f"component"
        )
        if shared.size == 0:
            raise SamplingError(f"no admissible start/goal pair: {what}")
        need_m = float(min_distance_m) + (2.0 * self._jitter_radius_m if min_distance_m else 0.0)
        cols = self.hm.shape[1]
        dx, dy = self.hm.cell_size_m

        def xy(flat: np.ndarray) -> np.ndarray:
            r, c = np.divmod(flat, cols)
            return np.column_stack([c * dx, -r * dy])

        # Feasible starts: the farthest goal of a component from a start lies on the convex hull
        # of that component's goal cells, so the test only needs the hull vertices.
        s_ok = np.zeros(s_flat.size, bool)
        in_shared = np.isin(s_lab, shared)
        if need_m == 0.0:
            s_ok = in_shared
        else:
            for lab in shared:
                g_pts = xy(g_flat[g_lab == lab])
                hull = _hull_points(g_pts)
                s_idx = np.flatnonzero(s_lab == lab)
                s_pts = xy(s_flat[s_idx])
                far2 = np.zeros(s_idx.size)
                for hx, hy in hull:
                    np.maximum(far2, (s_pts[:, 0] - hx) ** 2 + (s_pts[:, 1] - hy) ** 2, out=far2)
                s_ok[s_idx] = far2 >= need_m**2
        candidates = np.flatnonzero(s_ok)
        if candidates.size == 0:
            raise SamplingError(
                f"no admissible start/goal pair at min_distance_m={min_distance_m:g}: {what}"
            )
        s_pick = s_flat[candidates[rng.integers(0, candidates.size)]]
        lab = labels.ravel()[s_pick]
        goals = g_flat[g_lab == lab]
        if need_m > 0.0:
            d2 = ((xy(goals) - xy(np.array([s_pick]))) ** 2).sum(-1)
            goals = goals[d2 >= need_m**2]
        g_pick = goals[rng.integers(0, goals.size)]
        pts = self._points(np.array([s_pick, g_pick]), rng)
        return (
            (float(pts.x_m[0]), float(pts.y_m[0])),
            (float(pts.x_m[1]), float(pts.y_m[1])),
        )


def _hull_points(pts: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull of ``(n, 2)`` points (all points when degenerate)."""
    if pts.shape[0] < 4:
        return pts
    try:
        return pts[ConvexHull(pts).vertices]
    except QhullError:  # collinear points
        return pts[[int(np.argmin(pts[:, 0] + pts[:, 1])), int(np.argmax(pts[:, 0] + pts[:, 1]))]]


def uniform_random(
    hm: Heightmap,
    n: int,
    rng: np.random.Generator | int | None = None,
    *,
    analysis: TerrainAnalysis | None = None,
) -> SamplePoints:
    """The baseline of Experiment A: ``n`` points uniform over the map extent, terrain-blind.

    Args:
        hm: the heightmap.
        n: number of points.
        rng: the only source of randomness.
        analysis: used to fill ``cls``; defaults to ``analyze(hm)`` (θ_max 30°, P80).

    Returns:
        Points with the nearest cell's row, col and class (which may be NO_GO).
    """
    if n < 0:
        raise ConfigError(f"n={n} must be >= 0")
    rng = np.random.default_rng(rng)
    analysis = analyze(hm) if analysis is None else analysis
    x_min, y_min, x_max, y_max = hm.extent_m
    x = rng.uniform(x_min, x_max, size=int(n))
    y = rng.uniform(y_min, y_max, size=int(n))
    row, col = hm.xy_to_rc(x, y)
    rows, cols = hm.shape
    r = np.clip(np.rint(row).astype(np.intp), 0, rows - 1)
    c = np.clip(np.rint(col).astype(np.intp), 0, cols - 1)
    return SamplePoints(x, y, r, c, analysis.classes[r, c].astype(np.uint8))
