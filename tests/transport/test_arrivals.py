"""ArrivalClock predicts a paced stream's next arrival from the recent ones."""

from __future__ import annotations

import random

import pytest

from mjtestbed.transport.arrivals import ArrivalClock

PERIOD = 1 / 60
T0 = 100.0


def _feed(clock, ticks, jitter_s=0.001, seed=1, t0=T0):
    """Arrivals of ``ticks`` of a 60 Hz schedule, each 0.2 ms + up to ``jitter_s`` late."""
    rng = random.Random(seed)
    for k in ticks:
        clock.observe(t0 + k * PERIOD + 0.0002 + rng.random() * jitter_s)


@pytest.mark.parametrize("seed", range(5))
def test_next_due_is_the_schedule_within_a_jitter(seed):
    clock = ArrivalClock()
    _feed(clock, range(100), seed=seed)
    assert clock.period_s() == pytest.approx(PERIOD, rel=0.02)
    due = clock.next_due() - (T0 + 100 * PERIOD)
    assert -0.0005 < due < 0.0012  # the earliest arrivals, not a period off


def test_lost_messages_skip_slots_instead_of_shifting_the_estimate():
    clock = ArrivalClock()
    _feed(clock, [k for k in range(100) if k not in (40, 70, 71, 90)])
    assert abs(clock.next_due() - (T0 + 100 * PERIOD)) < 0.0012


def test_late_arrivals_do_not_pull_the_estimate_later():
    clock = ArrivalClock()
    _feed(clock, range(60))
    clock.observe(T0 + 60 * PERIOD + 0.008)  # a busy sender: half a period late
    assert abs(clock.next_due() - (T0 + 61 * PERIOD)) < 0.0012


def test_nothing_is_predicted_before_enough_arrivals():
    clock = ArrivalClock(min_arrivals=8)
    _feed(clock, range(7))
    assert clock.next_due() is None
    _feed(clock, [7])
    assert clock.next_due() is not None


def test_a_long_gap_or_a_clock_going_back_starts_afresh():
    clock = ArrivalClock()
    _feed(clock, range(20))
    _feed(clock, [25])  # 5 periods of silence: a paused stream
    assert clock.next_due() is None
    _feed(clock, range(26, 40))
    assert abs(clock.next_due() - (T0 + 40 * PERIOD)) < 0.0012
    clock.observe(T0)  # earlier than the last arrival: another stream
    assert clock.next_due() is None


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="min_arrivals"):
        ArrivalClock(window=5, min_arrivals=8)
