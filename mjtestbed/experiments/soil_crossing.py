"""Crossing trials: does a band of wet fat clay that the classes call NO_GO stop the vehicle, and
is the same band crossed when it is dry?

The ground is flat, firm gravel (GW) with a band of fat clay (CH) across the vehicle's way:
``BAND_X`` (15 m, three hull lengths) over the whole width. A trial starts the vehicle at rest at
``START_X`` with a lateral offset, a heading and a commanded speed drawn from the trial's own
stream (``SeedSequence(seed, spawn_key=(i,))``), and drives it straight ahead (pure pursuit to a
point beyond the band, heading held) for twice the time the drive needs at that speed. It is
*crossed* when the hull passes ``BAND_X[1] + CLEAR_M``, *stopped* when the vehicle's own
immobilisation rule fires before that. Each moisture state of the band (dry, soft, saturated)
runs the same trials, and the classes of its cells are printed beside the result: the issue's
goal is a NO_GO band that stops the MuJoCo vehicle in at least 95 % of the trials and a GO band
crossed in all of them.

    python -m mjtestbed.experiments.soil_crossing [--trials 40] [--physics mujoco] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.experiments.soil_gradeability import moisture_label, soil_layer
from mjtestbed.experiments.stats import wilson
from mjtestbed.terrain.analysis import TerrainAnalysis, analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.soil import SoilTable, analyze_soil, load_soil_table

LENGTH_M, WIDTH_M = 100.0, 40.0
BAND_X = (40.0, 55.0)
START_X = 12.0
CLEAR_M = 5.0
"""A trial is crossed once the hull is this far past the band."""
STATES = (0.0, 0.9, 1.0)
"""The band's moisture states: dry (GO), soft (w = 0.9: GO on the flat, slowed), saturated
(RCI below VCI1: NO_GO)."""
DT_S = 0.1
GOAL = {"stopped_min": 0.95, "crossed_min": 1.0}


def band_analysis(table: SoilTable, wetness: float, soil: str = "CH") -> TerrainAnalysis:
    """The soil-aware analysis of the flat map with its band of ``soil`` at ``wetness``."""
    rows, cols = int(WIDTH_M) + 1, int(LENGTH_M) + 1
    hm = Heightmap.from_array(np.zeros((rows, cols), np.float32), 1.0)
    codes = np.full(hm.shape, table.types["GW"].code, np.uint8)
    x = np.arange(cols, dtype=np.float64)
    codes[:, (x >= BAND_X[0]) & (x <= BAND_X[1])] = table.types[soil].code
    wet = np.where(codes == table.types[soil].code, wetness, 0.0)
    return analyze_soil(analyze(hm), soil_layer(codes, wet, table, "crossing band"))


def band_class(analysis: TerrainAnalysis) -> str:
    """The class of the band's cells (one name; ``mixed`` if they differ)."""
    x0, x1 = (int(v) for v in BAND_X)
    found = {TerrainClass(int(c)).name for c in np.unique(analysis.classes[:, x0 : x1 + 1])}
    return found.pop() if len(found) == 1 else "mixed"


def trial_setup(seed: int, i: int) -> tuple[float, float, float]:
    """Trial ``i``'s ``(y offset m, heading rad, speed m/s)``, from its own stream."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
    return (
        float(rng.uniform(-8.0, 8.0)),
        math.radians(float(rng.uniform(-20.0, 20.0))),
        float(rng.uniform(2.0, 5.0)),
    )


def _backend(analysis: TerrainAnalysis, physics: str):
    if physics == "mujoco":
        from mjtestbed.kernel.mujoco_backend import MujocoBackend

        return MujocoBackend(analysis.heightmap, DT_S, soil=analysis)
    from mjtestbed.kernel.backends import KinematicBackend

    return KinematicBackend(analysis, DT_S)


def run_trial(analysis: TerrainAnalysis, setup: tuple[float, float, float], physics: str) -> dict:
    """One trial on ``analysis``: ``{"crossed", "x_m", "ticks"}`` (``x_m`` where it ended)."""
    from mjtestbed.sut.planning import PurePursuit

    dy, yaw, speed = setup
    y0 = WIDTH_M / 2 + dy
    far = (LENGTH_M - 5.0, y0 + (LENGTH_M - 5.0 - START_X) * math.tan(yaw))
    follower = PurePursuit(np.array([(START_X, y0), far]), speed, 0.8)
    be = _backend(analysis, physics)
    try:
        st = be.reset([(START_X, y0, yaw)])[0]
        limit = round(2.0 * (BAND_X[1] + CLEAR_M - START_X) / speed / DT_S)
        for tick in range(1, limit + 1):
            x, y = st.position_m[0], st.position_m[1]
            v, w = follower.command(x, y, st.yaw_rad)
            st = be.step([(min(v, speed), w)])[0]
            if st.position_m[0] >= BAND_X[1] + CLEAR_M:
                return {"crossed": True, "x_m": round(float(st.position_m[0]), 2), "ticks": tick}
            if st.immobilised:
                break
        return {"crossed": False, "x_m": round(float(st.position_m[0]), 2), "ticks": tick}
    finally:
        be.close()


def crossing_trials(
    trials: int, *, physics: str = "mujoco", seed: int = 0, states: Sequence[float] = STATES
) -> list[dict[str, Any]]:
    """Per moisture state of the band: its class, the trials crossed and stopped, and the
    stopped share with its Wilson 95 % interval."""
    table = load_soil_table()
    setups = [trial_setup(seed, i) for i in range(trials)]
    out = []
    for w in states:
        an = band_analysis(table, w)
        runs = [run_trial(an, s, physics) for s in setups]
        stopped = sum(not r["crossed"] for r in runs)
        lo, hi = wilson(stopped, trials)
        out.append(
            {
                "moisture": moisture_label(w),
                "wetness": w,
                "band_class": band_class(an),
                "trials": trials,
                "crossed": trials - stopped,
                "stopped": stopped,
                "stopped_share": stopped / trials,
                "ci_low": lo,
                "ci_high": hi,
                "stopped_at_m": [r["x_m"] for r in runs if not r["crossed"]],
            }
        )
    return out


def judged(rows: Sequence[dict[str, Any]]) -> bool:
    """The goal: every NO_GO band stops ≥ 95 % of the trials, every GO band stops none."""
    for r in rows:
        if r["band_class"] == "NO_GO" and r["stopped_share"] < GOAL["stopped_min"]:
            return False
        if r["band_class"] != "NO_GO" and r["crossed"] < GOAL["crossed_min"] * r["trials"]:
            return False
    return True


def markdown(rows: Sequence[dict[str, Any]], physics: str) -> str:
    """The trials as a Markdown table."""
    lines = [
        f"| band of CH ({physics}) | class | trials | crossed | stopped [95 % Wilson] |",
        "|---" * 5 + "|",
    ]
    for r in rows:
        stop = (
            f"{100 * r['stopped_share']:.0f} % [{100 * r['ci_low']:.0f}, {100 * r['ci_high']:.0f}]"
        )
        lines.append(
            f"| {r['moisture']} | {r['band_class']} | {r['trials']} | {r['crossed']} | {stop} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the trials; exit 1 when the goal is missed."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40, help="trials per moisture state")
    ap.add_argument("--physics", choices=("mujoco", "kinematic"), default="mujoco")
    ap.add_argument("--seed", type=int, default=0, help="seed of the trials' streams")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    a = ap.parse_args(argv)
    if a.trials < 1 or a.seed < 0:
        print(f"error: --trials={a.trials} must be >= 1 and --seed={a.seed} >= 0", file=sys.stderr)
        return 2
    rows = crossing_trials(a.trials, physics=a.physics, seed=a.seed)
    ok = judged(rows)
    if a.json:
        print(json.dumps({"physics": a.physics, "rows": rows, "goal_met": ok}, indent=2))
    else:
        print(markdown(rows, a.physics), end="")
        print("goal met" if ok else "goal missed: see the table")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
