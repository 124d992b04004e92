"""How fast this machine is right now, for benchmarks to print beside their figures.

A shared or throttled machine's speed changes from minute to minute at the same load, so two
benchmark runs compare only when this figure is close (or when their cases are interleaved).
"""

from __future__ import annotations

import time


def python_loop_s() -> float:
    """Seconds for 10^7 additions in a Python loop (lower is faster)."""
    t, total = time.perf_counter(), 0
    for i in range(10**7):
        total += i
    return time.perf_counter() - t
