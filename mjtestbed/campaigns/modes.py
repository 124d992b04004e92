"""Failure modes: the cause of a violating case, in words a test engineer files."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

SLOPE_STALL_DEG = 20.0
"""An immobilised vehicle counts as "on a slope" when the ground under it in its last
:data:`STALL_WINDOW_TICKS` ticks reached this slope, deg."""
STALL_WINDOW_TICKS = 50
PASS = "pass"


def failure_mode(
    summary: Mapping[str, Any], signals: Mapping[str, np.ndarray], violated: str | None
) -> str:
    """The cause of a case's violation (:data:`PASS` when no requirement is violated).

    Args:
        summary: the episode summary dict (``outcome``, ``reason``, ...).
        signals: the per-tick signals (:data:`mjtestbed.campaigns.signals.SIGNALS`).
        violated: the name of the violated requirement, or None.
    """
    if violated is None:
        return PASS
    outcome = str(summary.get("outcome", "")).upper()
    reason = str(summary.get("reason", ""))

    def last(name: str) -> float:
        s = signals.get(name)
        return float(s[-1]) if s is not None and len(s) else 0.0

    if "FAULT" in outcome:
        return f"SUT fault: {summary.get('sut_fault') or reason}"
    if outcome == "STARVED":
        if last("denials") > 0:
            return "starved after a DENIAL"
        if last("latencies") > 0:
            return "starved waiting on a LATENCY"
        if last("requests") == 0:
            return "starved without asking for resupply"
        return "starved (fuel plan)"
    if outcome == "IMMOBILIZED":
        if "left the map" in reason:
            return "left the map"
        slope = signals.get("slope_deg")
        if slope is not None and len(slope):
            if float(np.max(slope[-STALL_WINDOW_TICKS:])) >= SLOPE_STALL_DEG:
                return "immobilised on a slope"
        return "immobilised on gentle ground"
    if outcome == "TIMEOUT":
        return "timed out"
    if outcome == "COMPLETED":
        return f"completed, but violated {violated}"
    return f"{outcome.lower() or 'unknown outcome'}: {reason}"
