"""Line-of-sight and viewshed timings beside straightforward references (one core).

Run: ``.venv/bin/python benchmarks/sensing.py [--quick]``

* viewshed of the 1000 x 1000 presets from several observers: the vectorised R2 sweep
  (:func:`mjtestbed.sensing.viewshed`) against the same sweep written the plain way (a Python
  loop over rays, each ray one numpy cumulative max), and the exact brute force
  (:func:`~mjtestbed.sensing.viewshed_reference`, one segment per post) on a 121 x 121 crop;
* visibility among 100 entities: :func:`~mjtestbed.sensing.visibility_matrix` against a plain
  loop over ordered pairs sampling each segment (:func:`~mjtestbed.sensing.los_reference`).

Timings are medians of repeated calls: wall clock and, in brackets, the process's CPU time
(``time.process_time``), which is what one core spends even when other jobs share the machine.
The ratio is the reference's wall median over ours.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from mjtestbed.sensing import (
    SensorParams,
    los_reference,
    viewshed,
    viewshed_reference,
    visibility_matrix,
)
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.presets import generate_preset


def timed(fn, repeat: int) -> tuple[float, float, object]:
    """(median wall ms, median CPU ms, last result) of ``repeat`` calls after one warm-up."""
    out = fn()
    ts, cs = [], []
    for _ in range(repeat):
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = fn()
        ts.append((time.perf_counter() - t0) * 1e3)
        cs.append((time.process_time() - c0) * 1e3)
    return statistics.median(ts), statistics.median(cs), out


def viewshed_per_ray(hm: Heightmap, xy: tuple[float, float], p: SensorParams) -> np.ndarray:
    """The straightforward R2: a Python loop over rays to every perimeter post, each ray
    sampled at the nearest post per step and scanned with one ``np.maximum.accumulate``."""
    rows, cols = hm.shape
    z = hm.elevation_m
    r0f, c0f = hm.xy_to_rc(*xy)
    r0, c0 = int(np.rint(r0f)), int(np.rint(c0f))
    z0 = float(hm.elevation_at(*xy)) + p.sensor_height_m
    out = np.zeros((rows, cols), bool)
    out[r0, c0] = True
    perim = (
        [(0, c) for c in range(cols)]
        + [(rows - 1, c) for c in range(cols)]
        + [(r, 0) for r in range(1, rows - 1)]
        + [(r, cols - 1) for r in range(1, rows - 1)]
    )
    dx, dy = hm.cell_size_m
    for re, ce in perim:
        n = max(abs(re - r0), abs(ce - c0))
        if n == 0:
            continue
        t = np.arange(1, n + 1) / n
        rr = np.rint(r0 + t * (re - r0)).astype(int)
        cc = np.rint(c0 + t * (ce - c0)).astype(int)
        dist = np.hypot((rr - r0) * dy, (cc - c0) * dx)
        tan = (z[rr, cc] - z0) / dist
        horizon = np.maximum.accumulate(tan)
        vis = np.empty(n, bool)
        vis[0] = True
        vis[1:] = (z[rr, cc][1:] + p.target_height_m - z0) / dist[1:] >= horizon[:-1]
        out[rr, cc] |= vis
    return out


def bench_viewshed(quick: bool) -> None:
    print("\n== viewshed, 1000 x 1000 posts, 1 m cells, unlimited range ==")
    print(f"{'terrain':<12} {'observer':<18} {'sweep ms':>16} {'per-ray loop ms':>16} {'ratio':>6}")
    p = SensorParams(sensor_height_m=2.0, target_height_m=1.0, max_range_m=1e6)
    rng = np.random.default_rng(0)
    for name in ("high_relief", "rolling"):
        hm = generate_preset(name, seed=0)
        observers = {"centre": (500.0, 500.0), "corner": (5.0, 5.0), "edge": (999.0, 400.0)}
        for i, (x, y) in enumerate(rng.uniform(0, 999, (1 if quick else 3, 2))):
            observers[f"random {i}"] = (float(x), float(y))
        for label, xy in observers.items():
            med, mn, vs = timed(lambda xy=xy, hm=hm: viewshed(hm, xy, p), 3 if quick else 10)
            if label in ("centre", "corner"):
                ref_ms, _, ref = timed(lambda xy=xy, hm=hm: viewshed_per_ray(hm, xy, p), 1)
                agree = (ref == vs).mean() * 100
                extra = f"{ref_ms:>16.1f} {ref_ms / med:>6.1f}  (agree {agree:.1f} %)"
            else:
                extra = ""
            print(f"{name:<12} {label:<18} {med:>8.1f} (cpu {mn:>4.1f}){extra}")
    print("\n== viewshed vs the exact brute force (one segment per post), 121 x 121 crop ==")
    for name in ("high_relief", "rolling"):
        hm = generate_preset(name, seed=0).window(400, 400, 121, 121)
        xy = tuple(float(v) for v in hm.rc_to_xy(60, 60))
        fast_ms, _, vs = timed(lambda hm=hm, xy=xy: viewshed(hm, xy, p), 20)
        ref_ms, _, ref = timed(lambda hm=hm, xy=xy: viewshed_reference(hm, xy, p), 1)
        print(
            f"{name:<12} sweep {fast_ms:7.2f} ms   brute force {ref_ms:8.0f} ms   "
            f"ratio {ref_ms / fast_ms:7.0f}   agreement {(vs == ref).mean() * 100:.2f} % of posts"
            f"   visible {ref.mean() * 100:.1f} %"
        )


def bench_los(quick: bool) -> None:
    print("\n== visibility among 100 entities (9900 ordered pairs), 1000 x 1000 map ==")
    print(
        f"{'terrain':<12} {'range m':>8} {'numba ms':>18} {'numpy ms':>18} "
        f"{'pair loop ms':>13} {'ratio':>7}"
    )
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 999, (100, 2))
    for name in ("high_relief", "rolling", "flat"):
        hm = (
            Heightmap.from_array(np.zeros((1000, 1000), np.float32), 1.0)
            if name == "flat"
            else generate_preset(name, seed=0)
        )
        for rng_m in (2000.0, 300.0):
            p = SensorParams(max_range_m=rng_m)
            reps = 20 if quick else 100
            med, mn, m = timed(lambda hm=hm, p=p: visibility_matrix(hm, xy, p), reps)
            med_np, mn_np, m_np = timed(
                lambda hm=hm, p=p: visibility_matrix(hm, xy, p, use_numba=False), reps
            )
            if not (m_np == m).all():
                raise SystemExit("numba and numpy paths disagree")
            line = f"{name:<12} {rng_m:>8.0f} {med:>8.3f} (cpu {mn:.3f})"
            line += f" {med_np:>8.3f} (cpu {mn_np:.3f})"
            if not quick and rng_m == 2000.0:
                n_pairs = 300 if name != "flat" else 100
                idx = rng.integers(0, 100, (n_pairs, 2))
                t0 = time.perf_counter()
                ref = [
                    i == j or los_reference(hm, xy[i], xy[j], p, samples_per_cell=1) for i, j in idx
                ]
                per_pair = (time.perf_counter() - t0) / n_pairs
                ref_ms = per_pair * 9900 * 1e3
                agree = np.mean([m[i, j] == r for (i, j), r in zip(idx, ref, strict=True)]) * 100
                line += f" {ref_ms:>13.0f} {ref_ms / med:>7.0f}  (agree {agree:.1f} %)"
            print(line + f"   seen {m.mean() * 100:.1f} % of pairs")
    p = SensorParams(max_range_m=2000.0)
    print("\n== one observer, m targets (the kernel's partial-observability call) ==")
    from mjtestbed.sensing import visible_entities

    hm = generate_preset("high_relief", seed=0)
    for m_t in (10, 100, 1000):
        tgt = rng.uniform(0, 999, (m_t, 2))
        med, mn, _ = timed(lambda tgt=tgt: visible_entities(hm, (500.0, 500.0), tgt, p), 50)
        print(f"high_relief  {m_t:>5} targets   {med:7.3f} ms (cpu {mn:.3f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, no slow references")
    args = ap.parse_args()
    print(f"numpy {np.__version__}, {os.cpu_count()} cores visible, timings on one thread")
    bench_viewshed(args.quick)
    bench_los(args.quick)
    _ = math


if __name__ == "__main__":
    main()
