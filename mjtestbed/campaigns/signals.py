"""Per-tick episode signals for STL requirements, recorded from the kernel's ``TickRecord``.

A :class:`SignalRecorder` is passed to ``run_episode(..., on_tick=recorder)``; afterwards
:meth:`SignalRecorder.arrays` gives one float64 array per signal, sample ``i`` being tick
``i + 1`` (the first tick the SUT acted in). STL time bounds are therefore in ticks.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np

from mjtestbed.enums import OperationalStatus, ThreatLevel

GOAL_ID = "goal"  # the kernel's id of the goal marker in the manifest

STATUS_CODES = {
    OperationalStatus.NOMINAL: 0.0,
    OperationalStatus.CRITICAL: 1.0,
    OperationalStatus.RESUPPLYING: 2.0,
    OperationalStatus.DISABLED: 3.0,
}
THREAT_CODES = {ThreatLevel.LOW: 0.0, ThreatLevel.ELEVATED: 1.0, ThreatLevel.HIGH: 2.0}

SIGNALS: dict[str, str] = {
    "time_s": "simulated time at the end of the tick, s",
    "fuel_pct": "fuel of the SUT's vehicle, % of the tank (0-100)",
    "dist_to_goal_m": "horizontal distance from the SUT's vehicle to the goal, m",
    "slope_deg": "terrain slope under the SUT's vehicle, deg",
    "slip": "track slip ratio, the larger of left and right (0 rolling, 1 spinning)",
    "speed_mps": "ground speed of the SUT's vehicle, m/s",
    "pitch_deg": "hull pitch, nose up positive, deg",
    "roll_deg": "hull roll, deg",
    "status": "operational status code: 0 NOMINAL, 1 CRITICAL, 2 RESUPPLYING, 3 DISABLED",
    "immobilised": "1 while the backend reports the vehicle immobilised, else 0",
    "hull_contact": "1 while the hull touches the terrain, else 0",
    "requests": "resupply requests of the SUT's vehicle so far (cumulative count)",
    "denials": "DENIAL outcomes so far (cumulative count)",
    "latencies": "LATENCY outcomes so far (cumulative count)",
    "successes": "SUCCESS outcomes so far (cumulative count)",
    "threat_level": "threat level code: 0 LOW, 1 ELEVATED, 2 HIGH",
    "visibility_m": "meteorological visibility, m",
    "burn_pct": "fuel burnt by the SUT's vehicle this tick, %",
}
"""Signal names an STL formula may use, with their units."""


def _outcome(entry: Any) -> str | None:
    out = getattr(entry, "outcome", None)
    return None if out is None else str(getattr(out, "value", out)).upper()


class SignalRecorder:
    """Collects :data:`SIGNALS` from each tick (an ``on_tick`` callback of ``run_episode``)."""

    def __init__(self) -> None:
        self._rows: list[tuple[float, ...]] = []
        self._counts = {"requests": 0, "DENIAL": 0, "LATENCY": 0, "SUCCESS": 0}
        self._dt_s: float | None = None

    def __call__(self, rec: Any) -> None:
        """Record one ``TickRecord``."""
        m = rec.manifest
        lead_id = rec.lead_id  # the SUT's vehicle (a fleet's first unit)
        lead = rec.states[lead_id]
        ents = {e.id: e for e in m.entities}
        me, goal = ents[lead_id], ents.get(GOAL_ID)
        x, y = lead.position_m[0], lead.position_m[1]
        dist = math.hypot(goal.position_m[0] - x, goal.position_m[1] - y) if goal else math.nan
        for e in rec.services:
            if e.entity_id != lead_id or e.kind != "SERVICE":
                continue
            self._counts["requests"] += 1
            out = _outcome(e)
            if out in self._counts:
                self._counts[out] += 1
        env = m.environment
        self._rows.append(
            (
                float(m.sim_time_s),
                float(me.fuel_pct),
                dist,
                float(lead.slope_deg),
                max(float(lead.slip_left), float(lead.slip_right)),
                float(lead.speed_mps),
                float(lead.pitch_deg),
                float(lead.roll_deg),
                STATUS_CODES[OperationalStatus(me.status)],
                1.0 if lead.immobilised else 0.0,
                1.0 if lead.hull_collision_count > 0 else 0.0,
                float(self._counts["requests"]),
                float(self._counts["DENIAL"]),
                float(self._counts["LATENCY"]),
                float(self._counts["SUCCESS"]),
                THREAT_CODES[ThreatLevel(env.threat_level)],
                float(env.visibility_m),
                float(rec.burn_pct),
            )
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """One ``(ticks,)`` float64 array per signal name."""
        table = np.array(self._rows, dtype=np.float64).reshape(-1, len(SIGNALS))
        return {name: table[:, i].copy() for i, name in enumerate(SIGNALS)}


def signals_digest(signals: dict[str, np.ndarray]) -> str:
    """SHA-256 (first 16 hex digits) of the signal arrays, in :data:`SIGNALS` order."""
    h = hashlib.sha256()
    for name in SIGNALS:
        h.update(name.encode())
        h.update(np.ascontiguousarray(signals[name], dtype="<f8").tobytes())
    return h.hexdigest()[:16]
