"""PurePursuit's compiled search (the window's closest point, the look-ahead target) gives the
numpy search's commands bit for bit, ties and repeated points included."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.sut import planning
from mjtestbed.sut.planning import PurePursuit


def _drive(route, poses, compiled, monkeypatch):
    with monkeypatch.context() as m:
        if not compiled:
            m.setattr(planning, "_SEARCH", [None])
        follower = PurePursuit(route, 4.0, 0.8, goal_radius_m=3.0)
        out = []
        for x, y, yaw in poses:
            out.append((follower.command(x, y, yaw), follower._idx))
        return out


@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_search_commands_as_numpy_does(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 200))
    steps = rng.normal(0.0, 1.5, (n, 2))
    steps[rng.random(n) < 0.1] = 0.0  # repeated points: equal distances, zero segments
    route = np.cumsum(steps, axis=0).round(int(rng.integers(0, 3)))  # ties on a grid
    poses = [
        (*(route[min(int(i), n - 1)] + rng.normal(0.0, 2.0, 2)), float(rng.uniform(-4, 4)))
        for i in np.linspace(0, n + 5, 80)
    ]
    got = _drive(route, poses, True, monkeypatch)
    want = _drive(route, poses, False, monkeypatch)
    assert repr(got) == repr(want)  # the same bits, signed zeros included
