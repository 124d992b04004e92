"""The moisture model: bounded under any rain sequence, monotone, and at its documented points."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjtestbed.errors import ConfigError
from mjtestbed.terrain.soil.moisture import step_wetness, wetness_after

steps = st.lists(
    st.tuples(
        st.floats(0.0, 1e4, allow_nan=False),  # rain mm/h, including cloudbursts
        st.floats(0.0, 1e3, allow_nan=False),  # hours
    ),
    max_size=60,
)


@settings(max_examples=300, deadline=None)
@given(
    w0=st.floats(0.0, 1.0),
    seq=steps,
    storage=st.floats(1e-3, 1e3),
    tau=st.floats(1e-3, 1e4),
)
def test_wetness_stays_within_dry_and_saturated(w0, seq, storage, tau):
    w = np.array([w0])
    for rain, dt in seq:
        new = step_wetness(w, rain, dt, storage, tau)
        assert np.all((new >= 0.0) & (new <= 1.0))
        if rain > 0:
            assert np.all(new >= w)  # rain never dries
        else:
            assert np.all(new <= w)  # dry hours never wet
        w = new


def test_documented_points():
    # S mm of rain on dry soil gives 1 - 1/e; tau dry hours take w down by 1/e
    assert float(step_wetness(0.0, 10.0, 4.0, 40.0, 72.0)) == pytest.approx(1 - math.exp(-1))
    assert float(step_wetness(0.6, 0.0, 72.0, 40.0, 72.0)) == pytest.approx(0.6 / math.e)
    # rain on saturated soil keeps it saturated; steps compose (4 x 1 h = 1 x 4 h)
    assert float(step_wetness(1.0, 50.0, 10.0, 40.0, 72.0)) == 1.0
    a = wetness_after(0.2, [5.0] * 4, 1.0, 40.0, 72.0)
    assert float(a) == pytest.approx(float(step_wetness(0.2, 5.0, 4.0, 40.0, 72.0)))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"rain_mm_h": -1.0}, "rain_mm_h"),
        ({"rain_mm_h": float("nan")}, "rain_mm_h"),
        ({"dt_h": -0.5}, "dt_h"),
        ({"storage_mm": 0.0}, "storage_mm"),
        ({"wetness": 1.5}, "wetness"),
    ],
)
def test_bad_input_names_the_field(kwargs, field):
    args = {
        "wetness": 0.5,
        "rain_mm_h": 1.0,
        "dt_h": 1.0,
        "storage_mm": 40.0,
        "drying_e_fold_h": 72.0,
    }
    with pytest.raises(ConfigError, match=field):
        step_wetness(**(args | kwargs))
