"""How long a wait for a SUT's command spins before it sleeps: only while spinning pays.

A wait that polls without sleeping (a *spin*) saves a fast SUT the wake-up latency of a sleeping
testbed, but it burns a core. It pays only when the reply comes within the spin and a core is
free for the SUT meanwhile. :class:`AdaptiveSpin` therefore turns the spin off

- while the machine's load average is at or above the cores this process may use (the SUT
  needs the core the spin would burn), checked once a second, and
- after a window of :data:`WINDOW` spins in which fewer than :data:`MIN_CATCH_RATE` caught the
  reply (the SUT answers slower than the spin lasts), for :data:`BACKOFF_FIRST` waits, then
  tries again; each further bad window in a row doubles the back-off, up to
  :data:`BACKOFF_WAITS`, and a good window starts it again from :data:`BACKOFF_FIRST`.

So on a loaded machine, or with a slow SUT, it costs what no spin costs, plus one window of
spins every :data:`BACKOFF_WAITS` waits once the back-off has grown; a burst of late replies (a
SUT that was idle for seconds answers its first ticks late and cold) costs one short back-off.
It changes timing only, never results.
"""

from __future__ import annotations

import os
import time

WINDOW = 32
"""Spins judged together."""
MIN_CATCH_RATE = 0.5
"""Share of a window's spins that must catch the reply for the spin to stay on."""
BACKOFF_FIRST = 32
"""Waits without a spin after a window that caught too few replies (after a good one)."""
BACKOFF_WAITS = 512
"""The longest back-off, waits: it doubles from :data:`BACKOFF_FIRST` with each bad window in
a row."""
LOAD_CHECK_S = 1.0
"""How often the load average is read, s."""


def usable_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def load_average() -> float:
    """The 1-minute load average (0 where the platform has none)."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return 0.0


class AdaptiveSpin:
    """The spin of each wait for a command: ``spin_s`` while it pays, else 0.

    Args:
        spin_s: the longest spin, s (0: never spin).
        adaptive: False spins ``spin_s`` on every wait (the fixed spin, for comparison).

    Attributes:
        stats: ``caught`` (spins the reply ended), ``missed`` (spins that ran out),
            ``skipped_load`` and ``skipped_backoff`` (waits that did not spin, and why).
    """

    def __init__(self, spin_s: float, *, adaptive: bool = True) -> None:
        self.spin_s = float(spin_s)
        self.adaptive = adaptive
        self.stats = {"caught": 0, "missed": 0, "skipped_load": 0, "skipped_backoff": 0}
        self._cores = usable_cores()
        self._loaded = False
        self._load_checked = -float("inf")
        self._window_spins = 0
        self._window_caught = 0
        self._backoff_left = 0
        self._backoff_next = BACKOFF_FIRST

    def budget(self) -> float:
        """How long the next wait may spin, s."""
        if self.spin_s <= 0 or not self.adaptive:
            return self.spin_s
        now = time.monotonic()
        if now - self._load_checked >= LOAD_CHECK_S:
            self._load_checked = now
            self._loaded = load_average() >= self._cores
        if self._loaded:
            self.stats["skipped_load"] += 1
            return 0.0
        if self._backoff_left > 0:
            self._backoff_left -= 1
            self.stats["skipped_backoff"] += 1
            return 0.0
        return self.spin_s

    def record(self, caught: bool) -> None:
        """The outcome of a spin that :meth:`budget` allowed: did it catch the reply?"""
        self.stats["caught" if caught else "missed"] += 1
        if not self.adaptive:
            return
        self._window_spins += 1
        self._window_caught += caught
        if self._window_spins >= WINDOW:
            if self._window_caught < MIN_CATCH_RATE * self._window_spins:
                self._backoff_left = self._backoff_next
                self._backoff_next = min(BACKOFF_WAITS, 2 * self._backoff_next)
            else:
                self._backoff_next = BACKOFF_FIRST
            self._window_spins = self._window_caught = 0
