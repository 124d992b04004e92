"""Real-scale benchmark (issue 19): AO reads, paged physics on 1/10/50 km AOs, real-scale episodes.

Stages (all by default; pick with ``--stage``):

* ``read``: a 10 km AO cut (lon/lat bbox, windowed read) and analysed from a full 1-arc-second
  SRTM ``.hgt`` tile (3601 x 3601 posts, written here from fractal noise: no download), against
  the plain reference of reading the whole tile and cropping it.
* ``paging``: a tracked vehicle driving for ``--drive-s`` simulated seconds on a paged 256² hfield
  window (0.4 m) over 1, 10 and 50 km AOs (30 m analysis posts), against the fixed-map scene of
  the same cell size (the whole AO in one hfield), buildable only for the 1 km AO. Prints
  steps/s, pages, the MuJoCo model + data bytes and the AO's own bytes.
* ``episode``: ticks/s of the shipped real-scale supply run (5 km AO, kinematic) against the
  shipped 160 m supply run, in the same process.
* ``mujoco``: the same real-scale run to its end in MuJoCo on the paged heightfield (minutes).

Usage: ``MUJOCO_GL=disable python benchmarks/real_scale.py [--stage read|paging|episode|mujoco]``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CELL_M = 0.4
WINDOW_POSTS = 256


def _fractal(n: int, seed: int = 0) -> np.ndarray:
    """Fractal noise in [-1, 1] on an n x n grid, coarsest octave a sixth of the side."""
    from mjtestbed.terrain.noise import fractal_perlin

    return fractal_perlin((n, n), scale_m=n / 6.0, octaves=6, rng=seed)


def stage_read() -> None:
    from mjtestbed.terrain.ao import read_area
    from mjtestbed.terrain.io import read_heightmap
    from mjtestbed.terrain.mobility import mobility_analysis

    n = 3601
    tile = (800 + 600 * _fractal(n)).astype(">i2")
    tile[100:140, 200:260] = -32768  # a void
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "N36W085.hgt"  # SW corner 36 N, 85 W; GDAL's SRTMHGT driver
        tile.tofile(path)
        lat0, lon0 = 36.45, -84.55
        dlat = 10_000 / 111_195.0
        dlon = 10_000 / (111_195.0 * math.cos(math.radians(lat0 + dlat / 2)))
        bbox = (lon0, lat0, lon0 + dlon, lat0 + dlat)
        mobility_analysis(read_area(path, bbox=bbox), 30.0, 80.0)  # warm: numba kernels compile
        t0 = time.perf_counter()
        ao = read_area(path, bbox=bbox)
        t_read = time.perf_counter() - t0
        an = mobility_analysis(ao, 30.0, 80.0)
        t_ao = time.perf_counter() - t0
        t0 = time.perf_counter()
        full = read_heightmap(path)
        t_full = time.perf_counter() - t0
    w, h = ao.size_m
    print(f"[read] 10 km AO {ao.shape} posts ({w / 1e3:.2f} x {h / 1e3:.2f} km) of a {n}² tile")
    print(f"  windowed read        {t_read * 1e3:8.1f} ms")
    print(f"  read + analysis      {t_ao * 1e3:8.1f} ms  (traversable {an.traversable.mean():.1%})")
    print(f"  full-tile read (ref) {t_full * 1e3:8.1f} ms  ratio windowed/full "
          f"{t_read / t_full:.3f}; arrays {full.elevation_m.nbytes / 1e6:.0f} MB vs "
          f"{ao.elevation_m.nbytes / 1e6:.1f} MB")  # fmt: skip


def _ao(km: float):
    """A km-sized AO on 30 m posts: one 1.5 km fractal patch mirrored out to the size, so the
    ground the vehicle drives on (near the south-west corner) is the same in every AO."""
    from mjtestbed.terrain.heightmap import Heightmap
    from mjtestbed.terrain.noise import fractal_perlin

    cell = 30.0
    patch = fractal_perlin((51, 51), cell_size_m=cell, scale_m=2000.0, octaves=5, rng=3)
    n = round(km * 1000 / cell) + 1
    south_up = np.pad(patch, ((0, max(0, n - 51)), (0, max(0, n - 51))), mode="symmetric")
    elev = south_up[:n, :n][::-1]  # row 0 north: the patch's row 0 is the AO's southern row
    return Heightmap.from_array((300 + 150 * elev).astype(np.float32), cell)


def _drive(world, drive_s: float) -> tuple[float, int]:
    """Drive east at 5 m/s; steps/s is the median of three equal segments (a shared machine)."""
    seg = max(20, round(drive_s / 3 / world.timestep_s) // 20 * 20)
    rates = []
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(seg // 20):
            world.set_twist(0, 5.0, 0.02)
            world.step(20)
        rates.append(seg / (time.perf_counter() - t0))
    return float(np.median(rates)), 3 * seg


def _bytes(world) -> int:
    return int(world.model.nbuffer + world.data.nbuffer + world.data.narena)


def stage_paging(drive_s: float) -> None:
    from mjtestbed.physics import PhysicsConfig, PhysicsWorld
    from mjtestbed.physics.paging import HeightfieldPager

    cfg = PhysicsConfig(physics_cell_size_m=CELL_M, boundary_walls=False)
    print(f"[paging] {WINDOW_POSTS}² window at {CELL_M} m, {drive_s:g} s of driving at 5 m/s")
    ref_rate = None
    for km in (1.0, 10.0, 50.0):
        ao = _ao(km)
        x0, y0, _, _ = ao.extent_m
        spawn = [(x0 + 450.0, y0 + 500.0, 0.0)]  # drives east ~100 m, inside the first patch
        pager = HeightfieldPager(ao, CELL_M, WINDOW_POSTS)
        world = PhysicsWorld(pager.initial_field(np.array([spawn[0][:2]])), spawn, config=cfg,
                             pager=pager)  # fmt: skip
        rate, _ = _drive(world, drive_s)
        ao_mb = (ao.elevation_m.nbytes + ao.nodata.nbytes + 4 * ao.elevation_m.size) / 1e6
        line = (f"  {km:4.0f} km AO paged: {rate:7.0f} steps/s, {len(pager.events):2d} pages, "
                f"physics {_bytes(world) / 1e6:6.1f} MB, AO map+slope {ao_mb:6.1f} MB")  # fmt: skip
        if km == 1.0:
            n_posts = round(ao.size_m[0] / CELL_M) + 1
            whole = HeightfieldPager(ao, CELL_M, n_posts).window_field((0, 0))
            fixed = PhysicsWorld(whole, spawn, config=cfg)
            ref_rate, _ = _drive(fixed, drive_s)
            line += (f"\n  {km:4.0f} km AO fixed map ({n_posts}²): {ref_rate:7.0f} steps/s, "
                     f"physics {_bytes(fixed) / 1e6:6.1f} MB; ratio paged/fixed "
                     f"{rate / ref_rate:.2f}")  # fmt: skip
        else:
            n_posts = round(ao.size_m[0] / CELL_M) + 1
            line += (f"\n        fixed map would need {n_posts:,}² posts = "
                     f"{n_posts**2 * 4 / 1e9:,.1f} GB of hfield alone; ratio to the 1 km fixed "
                     f"map {rate / ref_rate:.2f}")  # fmt: skip
        print(line)


def stage_episode() -> None:
    from mjtestbed.kernel import load_config, run_episode

    def rate(cfg, seed):
        run_episode(cfg, seed)  # warm (terrain analysis caches, imports)
        t0 = time.perf_counter()
        s = run_episode(cfg, seed)
        return s, s.ticks / (time.perf_counter() - t0)

    base, base_rate = rate(load_config().override({"backend": "kinematic"}), 0)
    real_cfg = load_config(ROOT / "experiments" / "supply_run_real_scale.toml")
    real, real_rate = rate(real_cfg, 2)
    print("[episode] kinematic backend, greedy SUT")
    print(f"  160 m supply run (ref): {base.ticks:6d} ticks {base.distance_m:7.0f} m  "
          f"{base_rate:7.0f} ticks/s")  # fmt: skip
    burnt = real_cfg.logistics.litres(real.burn_total_pct)
    print(f"  5 km real-scale AO:     {real.ticks:6d} ticks {real.distance_m:7.0f} m  "
          f"{real_rate:7.0f} ticks/s  ratio {real_rate / base_rate:.2f}; {real.outcome.value}, "
          f"{burnt:.2f} L burnt ({burnt / real.distance_m * 1000:.2f} L/km)")  # fmt: skip


def stage_mujoco() -> None:
    from mjtestbed.kernel import load_config, run_episode

    cfg = load_config(ROOT / "experiments" / "supply_run_real_scale.toml")
    cfg = cfg.override({"backend": "mujoco"})
    t0 = time.perf_counter()
    s = run_episode(cfg, 2)
    wall = time.perf_counter() - t0
    burnt = cfg.logistics.litres(s.burn_total_pct)
    print("[mujoco] the 5 km real-scale AO, seed 2, paged 256² window")
    print(f"  {s.outcome.value}: {s.ticks} ticks ({s.sim_time_s:.0f} s simulated), "
          f"{s.distance_m:.0f} m, {burnt:.2f} L burnt, {s.hull_collisions} hull collisions; "
          f"{wall:.0f} s wall = {s.ticks / wall:.0f} ticks/s "
          f"({s.sim_time_s / wall:.1f}x real time)")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", choices=("read", "paging", "episode", "mujoco"), default=None)
    p.add_argument("--drive-s", type=float, default=20.0, help="simulated seconds per AO")
    args = p.parse_args()
    if args.stage in (None, "read"):
        stage_read()
    if args.stage in (None, "paging"):
        stage_paging(args.drive_s)
    if args.stage in (None, "episode"):
        stage_episode()
    if args.stage in (None, "mujoco"):
        stage_mujoco()


if __name__ == "__main__":
    main()
