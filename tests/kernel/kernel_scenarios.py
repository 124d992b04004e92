"""Designed scenarios for the kernel tests: small analytic maps with a chosen start and goal."""

from __future__ import annotations

import math

import numpy as np

from mjtestbed.kernel.scenario import Scenario, SeedStreams
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.heightmap import Heightmap


def designed(
    elevation: np.ndarray,
    start: tuple[float, float],
    goal: tuple[float, float],
    seed: int = 0,
    cell_m: float = 1.0,
) -> Scenario:
    """A scenario on a given map with a chosen start and goal (no sampling)."""
    hm = Heightmap.from_array(elevation.astype(np.float32), cell_m)
    an = analyze(hm, 30.0, 80.0)
    yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    return Scenario(hm, an, start, yaw, goal, SeedStreams.from_seed(seed), None)


def flat(n: int = 101) -> np.ndarray:
    """A flat ``n x n`` map at 100 m (1 m cells)."""
    return np.full((n, n), 100.0)


def ridge(n: int = 101, col: int = 50, height_m: float = 30.0) -> np.ndarray:
    """A flat map with a north-south wall of 45° flanks across the middle (NO_GO)."""
    x = np.arange(n, dtype=np.float64)
    profile = np.clip(height_m - np.abs(x - col) * 1.0, 0.0, None)  # 45° flanks
    return 100.0 + np.tile(profile, (n, 1))
