"""Heightmap.window_around: the square window a physics probe drives on."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.terrain.heightmap import Heightmap


@pytest.fixture(scope="module")
def ramp() -> Heightmap:
    # 41 x 61 posts, 0.5 m cells: height = x, so a window's heights tell its columns
    cols = np.arange(61, dtype=np.float32) * 0.5
    return Heightmap.from_array(np.tile(cols, (41, 1)), 0.5)


def test_window_is_centred_on_the_nearest_post_and_keeps_world_positions(ramp):
    w = ramp.window_around(15.1, 10.0, 4.0)  # nearest post col 30, row 20; 4 posts either side
    assert w.shape == (9, 9)
    assert w.extent_m == (13.0, 8.0, 17.0, 12.0)
    assert float(w.elevation_at(15.1, 10.0)) == pytest.approx(15.1, abs=1e-5)


def test_window_is_clipped_to_the_map(ramp):
    w = ramp.window_around(0.0, 0.0, 4.0)  # the south-west corner
    assert w.shape == (5, 5)
    assert w.extent_m[:2] == (0.0, 0.0)
