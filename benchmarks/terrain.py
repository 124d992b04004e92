"""Benchmark: slope field + classes for a 1000 x 1000 float32 map on one core.

Runs, in one process on the same map (``high_relief``, seed 7):

* ours: :func:`mjtestbed.terrain.analysis.analyze` (the fused numba kernel),
* ours without numba (``use_numba=False``: preallocated, in-place numpy),
* the plain numpy reference (``np.gradient``, ``arctan``, ``hypot``, nested ``where``,
  ``np.percentile``), as the paper describes (~200 ms there).

Each prints the median and the minimum over interleaved runs, and the ratio to the reference.

Then the soil layer's cost (issue 29, goal: <= 20 % on top of ``terrain analyze``), timed
interleaved with the work ``terrain analyze DEM.tif`` does before writing files (read the
GeoTIFF, analyze, summary) on the same map written as a 1000 x 1000 GeoTIFF:

* soil (procedural): the temperate procedural layer, the soil-aware classes and the soil summary
  (what ``--soil-climate temperate`` adds),
* soil (class raster): a 250 x 250 class GeoTIFF read, aligned and classified (``--soil-file``).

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
    _soil(hm, args.repeat)


def _soil(hm, repeat: int) -> None:
    """The soil layer's cost as a ratio on top of ``terrain analyze`` (same run, interleaved)."""
    import tempfile
    from pathlib import Path

    import rasterio

    from mjtestbed.terrain.analysis import analyze
    from mjtestbed.terrain.io import read_heightmap, write_heightmap
    from mjtestbed.terrain.soil import analyze_soil, build_soil, load_soil_table, soil_rng
    from mjtestbed.terrain.soil.nrmm import tracked_vehicle_figures
    from mjtestbed.terrain.soil.raster import grid_transform

    table, vehicle = load_soil_table(), tracked_vehicle_figures()
    with tempfile.TemporaryDirectory() as tmp:
        dem_path = write_heightmap(
            hm.__class__.from_array(hm.elevation_m, 1.0, crs="EPSG:32633"), Path(tmp) / "dem.tif"
        )
        dem = read_heightmap(dem_path)
        t = grid_transform(dem)
        procedural_codes = build_soil(dem, "temperate", table=table, rng=soil_rng(7))
        coarse = np.ascontiguousarray(procedural_codes.type_code[::4, ::4])
        soil_path = Path(tmp) / "soil.tif"
        profile = {"driver": "GTiff", "width": coarse.shape[1], "height": coarse.shape[0]}
        profile |= {"count": 1, "dtype": "uint8", "crs": dem.crs}
        profile["transform"] = rasterio.Affine(4 * t.a, 0.0, t.c, 0.0, 4 * t.e, t.f)
        with rasterio.open(soil_path, "w", **profile) as dst:
            dst.write(coarse, 1)

        def command():
            analyze(read_heightmap(dem_path)).summary()

        def procedural():
            layer = build_soil(dem, "temperate", table=table, rng=soil_rng(7))
            analyze_soil(base, layer, vehicle).soil.summary()

        def from_raster():
            layer = build_soil(dem, "temperate", soil_file=soil_path, table=table)
            analyze_soil(base, layer, vehicle).soil.summary()

        base = analyze(dem)
        fns = {
            "terrain analyze DEM.tif": command,
            "analyze() kernel alone": lambda: analyze(dem),
            "soil (procedural)": procedural,
            "soil (class raster)": from_raster,
        }
        res = _time_interleaved(fns, repeat)
    cmd = res["terrain analyze DEM.tif"][0]
    kern = res["analyze() kernel alone"][0]
    print(f"soil layer, {dem.shape[0]} x {dem.shape[1]} (GeoTIFF DEM), one core")
    print(f"{'variant':28s} {'median ms':>10s} {'min ms':>8s} {'/command':>9s} {'/kernel':>8s}")
    for name, (med, best) in res.items():
        print(f"{name:28s} {med:10.2f} {best:8.2f} {med / cmd:8.1%} {med / kern:7.1f}x")
    worst = max(res["soil (procedural)"][0], res["soil (class raster)"][0]) / cmd
    print(
        f"target: soil <= 20 % on top of terrain analyze (in-process work): "
        f"{'MET' if worst <= 0.2 else 'NOT MET'} ({worst:.1%} at worst)"
    )
    _soil_cli(hm, max(3, repeat // 5))


def _soil_cli(hm, repeat: int) -> None:
    """The same ratio as a user meets it: ``mjtestbed terrain analyze DEM.tif --json`` wall time
    with and without ``--soil-climate temperate`` (whole processes, interleaved)."""
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from mjtestbed.terrain.io import write_heightmap

    with tempfile.TemporaryDirectory() as tmp:
        dem = write_heightmap(
            hm.__class__.from_array(hm.elevation_m, 1.0, crs="EPSG:32633"), Path(tmp) / "dem.tif"
        )
        base = [sys.executable, "-m", "mjtestbed", "terrain", "analyze", str(dem), "--json"]

        def run(extra):
            return lambda: subprocess.run(base + extra, check=True, capture_output=True)

        res = _time_interleaved(
            {"terrain analyze": run([]), "+ --soil-climate temperate": run(
                ["--soil-climate", "temperate"])},
            repeat,
        )  # fmt: skip
    plain = res["terrain analyze"][0]
    soil = res["+ --soil-climate temperate"][0]
    print(
        f"the command, whole process ({repeat} runs each): {plain:.0f} ms, with soil {soil:.0f} ms"
    )
    print(
        f"target: soil <= 20 % on top of the terrain analyze command: "
        f"{'MET' if soil / plain - 1 <= 0.2 else 'NOT MET'} (+{soil / plain - 1:.1%})"
    )


if __name__ == "__main__":
    main()
