"""What weather costs an episode: the moisture update and the tick between updates (one core).

Run: ``.venv/bin/python benchmarks/weather.py [--repeat N]``

For maps of 161^2 (the supply run), 400^2 and 1000^2 posts with a temperate procedural soil:

* **update**: one :meth:`~mjtestbed.kernel.weather.SoilWeather.advance` on an update tick under
  rain: ``step_wetness`` over every cell (float64), the new strength (RCI), the soil classes
  rebuilt from the slope-only analysis, and the comparison with the old classes;
* **tick**: ``advance`` on a tick between updates (the rain of the tick added to the window).

Timings are the median and the minimum of ``--repeat`` calls, in milliseconds of wall clock.
With ``update_s = 10`` at 10 Hz an update comes every 100 ticks: its cost per tick is a hundredth.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from mjtestbed.kernel.weather import SoilWeather, WeatherConfig
from mjtestbed.terrain.mobility import mobility_analysis
from mjtestbed.terrain.presets import generate_preset
from mjtestbed.terrain.soil import analyze_soil, build_soil, soil_rng


def _times_ms(fn, repeat: int) -> tuple[float, float]:
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t) * 1e3)
    return statistics.median(out), min(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="Calls timed per figure.")
    args = ap.parse_args()
    cfg = WeatherConfig(update_s=10.0, time_scale=360.0, rain=[])
    print("| map | update: median / min ms | tick between updates: median / min µs |")
    print("|---|---|---|")
    for size in (161, 400, 1000):
        hm = generate_preset("rolling", seed=7, size=size)
        base = mobility_analysis(hm)
        soil = analyze_soil(base, build_soil(hm, "temperate", rng=soil_rng(7)))
        w = SoilWeather(cfg, base, soil, 0.1)
        w.advance(100, 20.0)  # numba compiled, caches warm
        state = {"k": 100}

        def update(state=state, w=w) -> None:
            state["k"] += 100
            w.advance(state["k"], 20.0)

        def tick(w=w) -> None:
            w.advance(1, 20.0)

        up, tk = _times_ms(update, args.repeat), _times_ms(tick, args.repeat * 50)
        print(f"| {size}^2 | {up[0]:.2f} / {up[1]:.2f} | {tk[0] * 1e3:.1f} / {tk[1] * 1e3:.1f} |")


if __name__ == "__main__":
    main()
