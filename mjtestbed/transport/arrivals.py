"""When the next message of a paced stream is due, learnt from when the last ones arrived.

A receiver that sleeps until a datagram wakes it pays the machine's wake-up: on a virtual
machine whose idle CPUs halt, a few hundred microseconds, and its first steps then run on cold
caches. A receiver that knows when the next message is due can sleep until just before then
and poll without sleeping for the rest (``mjtestbed listen --spin-us``), at the price of that
poll's CPU time. :class:`ArrivalClock` gives that moment.

The stream's period is the slope of arrival time against the arrival's slot (whole periods
from the first, so a lost message skips a slot), and its phase the earliest arrival of the
recent ones against that period: late arrivals (a busy sender, a
backlog) and lost messages make arrivals later, never earlier, so the earliest is the one to
go by. A gap of several periods (a paused or restarted stream) starts the estimate afresh.
"""

from __future__ import annotations

from collections import deque
from itertools import pairwise
from statistics import median

__all__ = ["ArrivalClock"]


class ArrivalClock:
    """Predict the next arrival of a periodic stream from its recent arrivals.

    Args:
        window: how many recent arrivals the estimate uses.
        min_arrivals: arrivals needed before :meth:`next_due` predicts anything.
        restart_periods: a gap longer than this many periods starts the estimate afresh.
    """

    def __init__(self, window: int = 60, min_arrivals: int = 8, restart_periods: float = 4.0):
        if not 3 <= min_arrivals <= window:
            raise ValueError(f"need 3 <= min_arrivals ({min_arrivals}) <= window ({window})")
        self.min_arrivals = min_arrivals
        self.restart_periods = float(restart_periods)
        self._times: deque[float] = deque(maxlen=window)
        self._period: float | None = None
        self._due: float | None = None

    def observe(self, t: float) -> None:
        """One message arrived at monotonic time ``t`` (non-decreasing between calls)."""
        times, period = self._times, self._period
        if times and (
            t < times[-1] or (period is not None and t - times[-1] > self.restart_periods * period)
        ):
            times.clear()
        times.append(t)
        self._period, self._due = self._estimate()

    def reset(self) -> None:
        """Forget every arrival (the stream stopped, or another one began)."""
        self._times.clear()
        self._period = self._due = None

    def next_due(self) -> float | None:
        """The earliest monotonic time the next message can be expected (None: not known yet)."""
        return self._due

    def period_s(self) -> float | None:
        """The stream's period as estimated (None until ``min_arrivals`` arrived)."""
        return self._period

    def _estimate(self) -> tuple[float | None, float | None]:
        """The period and the next due time from the arrivals in the window."""
        times = self._times
        if len(times) < self.min_arrivals:
            return None, None
        rough = median(b - a for a, b in pairwise(times))
        if rough <= 0:
            return None, None
        # Each arrival's slot is its distance from the first in whole periods, so a lost message
        # skips a slot instead of shifting the later ones. The period is then the least-squares
        # slope of arrival time against slot (the median interval alone is off by a jitter's
        # worth, which the distance to the earliest arrival would multiply).
        first = times[0]
        slots = [round((t - first) / rough) for t in times]
        n = len(slots)
        mean_k = sum(slots) / n
        mean_t = sum(times) / n
        var = sum((k - mean_k) ** 2 for k in slots)
        cov = sum((k - mean_k) * (t - mean_t) for k, t in zip(slots, times, strict=True))
        period = cov / var if var > 0 else rough
        if not 0.5 * rough < period < 1.5 * rough:
            period = rough
        phase = min(t - k * period for t, k in zip(times, slots, strict=True))
        return period, phase + (slots[-1] + 1) * period
