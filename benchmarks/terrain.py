"""Benchmark: slope field + classes for a 1000 x 1000 float32 map on one core.

Runs, in one process on the same map (``high_relief``, seed 7):

* ours: :func:`mjtestbed.terrain.analysis.analyze` (the fused numba kernel),
* ours without numba (``use_numba=False``: preallocated, in-place numpy),
* the plain numpy reference (``np.gradient``, ``arctan``, ``hypot``, nested ``where``,
  ``np.percentile``), as the paper describes (~200 ms there).

Each prints the median and the minimum over interleaved runs, and the ratio to the reference.
The process is pinned to one CPU. Usage: ``.venv/bin/python benchmarks/terrain.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _time_interleaved(fns: dict, repeat: int) -> dict[str, tuple[float, float]]:
    """Median and minimum (ms) of each function, run in interleaved rounds so that load changes
    on a shared machine hit every variant alike."""
    for fn in fns.values():
        fn()  # warm-up (loads the numba cache, faults pages in)
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {n: (float(np.median(t)) * 1e3, float(np.min(t)) * 1e3) for n, t in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50, help="timed runs per variant")
    parser.add_argument("--size", type=int, default=1000, help="posts per side")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})

    from mjtestbed.terrain.analysis import analyze, analyze_reference
    from mjtestbed.terrain.presets import generate_preset

    t0 = time.perf_counter()
    hm = generate_preset("high_relief", seed=7, size=args.size)
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    analyze(hm)
    t_first = time.perf_counter() - t0
    assert hm.elevation_m.dtype == np.float32

    fns = {
        "ours (numba, fused)": lambda: analyze(hm),
        "ours (numpy, in-place)": lambda: analyze(hm, use_numba=False),
        "ours horn (numba)": lambda: analyze(hm, method="horn"),
        "reference (plain numpy)": lambda: analyze_reference(hm),
    }
    results = _time_interleaved(fns, args.repeat)
    ref = results["reference (plain numpy)"][0]
    print(
        f"terrain analysis, {hm.shape[0]} x {hm.shape[1]} float32, one core "
        f"(generate {t_gen:.2f} s, first analyze incl. JIT/cache load {t_first:.2f} s)"
    )
    print(f"{'variant':28s} {'median ms':>10s} {'min ms':>8s} {'ref/this':>9s}")
    for name, (med, best) in results.items():
        print(f"{name:28s} {med:10.2f} {best:8.2f} {ref / med:8.1f}x")
    ours = results["ours (numba, fused)"][0]
    print(
        f"target: <= 5 ms median and >= 4x the reference: "
        f"{'MET' if ours <= 5.0 and ref / ours >= 4.0 else 'NOT MET'} "
        f"({ours:.2f} ms, {ref / ours:.1f}x)"
    )

    a30, a45, a95 = analyze(hm, 30.0), analyze(hm, 45.0), analyze(hm, key_percentile=95.0)
    print(
        f"high_relief seed 7: C_free(30 deg) {100 * a30.c_free:.1f} %, "
        f"C_free(45 deg) {100 * a45.c_free:.1f} %, key terrain at P95 "
        f"{100 * a95.fraction(1):.2f} % of the map"
    )
    # the same classes as the reference (up to float ties at the thresholds)
    _, ref_classes = analyze_reference(hm)
    print(f"class agreement with the reference: {100 * (a30.classes == ref_classes).mean():.4f} %")


if __name__ == "__main__":
    main()
