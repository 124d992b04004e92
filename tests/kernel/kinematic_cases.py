"""Kinematic backend episodes whose every state is pinned, bit for bit: today's results.

Each case drives a :class:`~mjtestbed.kernel.backends.KinematicBackend` (or a kernel episode on
one) and returns every state it gave, tick by tick: both models, with and without soil (soft
and bogged cells, ``update_soil`` mid-run, back to no soil), walls at nodata, NO_GO and the
map edge, reverse, zero and clamped commands, pivot turns, the stall and slide back of a steep
plane, the drift of a side slope, geographic cells, several sub-step counts and immobilisation
rules, and a fleet of 50 vehicles under random commands. The fixture holds an 8-byte digest of
every state's bits (every field) and the full values of every tenth tick (to name the field
that moved). ``python tests/kernel/kinematic_cases.py`` rewrites ``fixtures/kinematic_states.npz``
from the code as it is; do that only when a result is meant to move, and say so in the commit.
"""

from __future__ import annotations

import hashlib
import struct
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mjtestbed.kernel.backends import Immobilisation, KinematicBackend, VehicleState
from mjtestbed.physics.climb import ramp_heightmap
from mjtestbed.terrain.analysis import TerrainAnalysis, analyze
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.presets import generate_preset
from mjtestbed.terrain.soil import SoilLayer, analyze_soil, load_soil_table
from mjtestbed.terrain.soil.layer import rci_of

FIXTURE = Path(__file__).with_name("fixtures") / "kinematic_states.npz"
FLOATS = (
    "position_m",
    "quat_wxyz",
    "velocity_mps",
    "speed_mps",
    "slope_deg",
    "pitch_deg",
    "roll_deg",
    "slip_left",
    "slip_right",
    "hull_max_force_n",
)
"""The float fields of a state, in the order of a row of the fixture's float array."""
INTS = ("hull_collision_count", "wheel_contacts", "immobilised")

States = list[list[VehicleState]]
"""Every state of a case: one list per reset or step, one state per vehicle."""

SOILS = load_soil_table()


def _script() -> list[tuple[float, float]]:
    """A single vehicle's commands: straight, turns, the dead band, clamps, reverse, zero
    (and -0.0), pivots both ways."""
    cmds: list[tuple[float, float]] = []
    cmds += [(3.0, 0.0)] * 40
    cmds += [(3.0, 0.1)] * 20  # inside the skid-steering dead band
    cmds += [(4.5, 0.6)] * 25
    cmds += [(9.0, -2.0)] * 15  # clamped to the limits
    cmds += [(0.0, 0.0)] * 15
    cmds += [(-0.0, 0.0)] * 3
    cmds += [(0.0, 0.8)] * 30  # pivot
    cmds += [(0.0, -0.8)] * 10
    cmds += [(-2.0, 0.0)] * 25  # reverse
    cmds += [(-3.0, -0.5)] * 20
    cmds += [(0.15, 0.0)] * 10  # under the "commanded to move" threshold
    cmds += [(1.0, 0.3)] * 30
    cmds += [(5.0, 0.05)] * 40
    return cmds


def _drive(backend: KinematicBackend, spawns, commands) -> States:
    out = [backend.reset(spawns)]
    for cmd in commands:
        out.append(backend.step(cmd if isinstance(cmd[0], tuple) else [cmd]))
    return out


def _patchwork(hm: Heightmap, seed: int, wet_shift: float = 0.0) -> SoilLayer:
    """A soil of 8 m blocks of random type and wetness: firm, soft and bogged cells."""
    rng = np.random.default_rng(seed)
    rows, cols = hm.shape
    br, bc = -(-rows // 8), -(-cols // 8)
    codes = rng.integers(1, 8, (br, bc)).repeat(8, 0).repeat(8, 1)[:rows, :cols]
    wet = rng.uniform(0.0, 1.0, (br, bc)).repeat(8, 0).repeat(8, 1)[:rows, :cols]
    wet = np.clip(wet + wet_shift, 0.0, 1.0)
    codes, wet = codes.astype(np.uint8), wet.astype(np.float32)
    return SoilLayer(codes, wet, rci_of(codes, wet, SOILS), SOILS, "temperate", "patchwork")


def _rolling(seed: int = 3, size: int = 96) -> TerrainAnalysis:
    return analyze(generate_preset("rolling", seed=seed, size=size))


def _walled() -> TerrainAnalysis:
    """Rolling ground with a nodata block in the middle and a steep (NO_GO) wall beside it."""
    hm = generate_preset("rolling", seed=5, size=80)
    elev = hm.elevation_m.copy()
    nodata = np.zeros(hm.shape, bool)
    nodata[30:45, 40:52] = True
    elev[50:54, 10:70] += np.float32(6.0) * np.arange(4, dtype=np.float32)[:, None]
    return analyze(Heightmap.from_array(elev, 1.0, nodata=nodata))


def single(
    model: str, analysis: Callable[[], TerrainAnalysis], spawn, **kw
) -> Callable[[], States]:
    def run() -> States:
        return _drive(KinematicBackend(analysis(), 0.1, model=model, **kw), [spawn], _script())

    return run


def walls(model: str) -> States:
    """Into the nodata block at a slant (it slides along), then off the map's edge."""
    b = KinematicBackend(_walled(), 0.1, model=model)
    cmds = [(4.0, 0.0)] * 60 + [(4.0, 0.3)] * 20 + [(5.0, 0.0)] * 80 + [(-4.0, 0.2)] * 40
    out = _drive(b, [(20.0, 42.0, -0.35)], cmds)
    out += _drive(b, [(70.0, 70.0, 0.6)], [(5.0, 0.0)] * 40 + [(3.0, -0.6)] * 40)
    out += _drive(b, [(44.0, 30.0, 1.2)], [(5.0, 0.1)] * 60)  # toward the steep wall
    out += _drive(b, [(45.0, 40.0, 0.0)], [(3.0, 0.0)] * 30)  # spawned on nodata
    return out


def steep(model: str) -> States:
    """A 33° plane (θ_max 40°): up (the table stalls, slides back, is immobilised), then
    across (side-slope drift)."""
    hm = ramp_heightmap(33.0, length_m=72.0, width_m=72.0, cell_size_m=0.5)
    an = analyze(hm, slope_max_deg=40.0)
    rule = Immobilisation(time_s=5.0, progress_m=2.0, progress_window_s=10.0, progress_samples=20)
    b = KinematicBackend(an, 0.1, model=model, immobilisation=rule)
    out = _drive(b, [(30.0, 36.0, 0.0)], [(3.0, 0.0)] * 150)
    out += _drive(b, [(30.0, 20.0, 1.5707963267948966)], [(2.0, 0.0)] * 80 + [(0.0, 0.0)] * 20)
    out += _drive(b, [(30.0, 36.0, 3.141592653589793)], [(-3.0, 0.1)] * 60)  # reverse uphill
    return out


def geographic(model: str) -> States:
    """Cells of one dx per row (dx != dy), a non-zero origin, 3 sub-steps at 60 Hz."""
    base = generate_preset("high_relief", seed=7, size=64)
    dx = np.linspace(2.2, 2.6, base.shape[0])
    hm = Heightmap(base.elevation_m, dx, 2.9, (1234.5, -678.25))
    b = KinematicBackend(analyze(hm), 1.0 / 60.0, model=model, substeps=3, max_speed_mps=7.0)
    cmds = [(6.0, 0.2)] * 200 + [(-5.0, -0.4)] * 100 + [(0.0, 0.5)] * 60
    return _drive(b, [(1234.5 + 70.0, -678.25 + 90.0, 2.0)], cmds)


def progress(model: str) -> States:
    """The progress rule: commanded to move for a short window with little forward progress."""
    an = analyze(ramp_heightmap(0.0, length_m=60.0, width_m=60.0, cell_size_m=1.0))
    rule = Immobilisation(
        speed_mps=0.05, time_s=30.0, progress_m=3.0, progress_window_s=4.0, progress_samples=8
    )
    b = KinematicBackend(an, 0.1, model=model, immobilisation=rule, substeps=1)
    cmds = [(0.3, 0.8)] * 80 + [(2.0, 0.0)] * 40 + [(0.25, -0.8)] * 60 + [(0.0, 0.0)] * 10
    return _drive(b, [(30.0, 30.0, 0.0)], cmds)


def soil(model: str) -> States:
    """A patchwork soil; the weather wets it mid-run, then the soil is gone, then back."""
    plain = _rolling(4, 96)
    dry = analyze_soil(plain, _patchwork(plain.heightmap, 1))
    wet = analyze_soil(plain, _patchwork(plain.heightmap, 1, wet_shift=0.35))
    b = KinematicBackend(dry, 0.1, model=model)
    rng = np.random.default_rng(11)
    spawns = [(float(x), float(y), float(h)) for x, y, h in rng.uniform(8, 88, (12, 3))]
    cmds = [[(float(f), float(w)) for f, w in rng.uniform(-4, 5, (12, 2)) * [1, 0.25]]]
    out = [b.reset(spawns)]
    for k in range(240):
        if k % 30 == 0:
            cmds = [[(float(f), float(w)) for f, w in rng.uniform(-4, 5, (12, 2)) * [1, 0.25]]]
        if k == 80:
            b.update_soil(wet)
        elif k == 150:
            b.update_soil(plain)
        elif k == 190:
            b.update_soil(dry)
        out.append(b.step(cmds[0]))
    return out


def bog(model: str) -> States:
    """Straight across uniform saturated fat clay (bogged everywhere) and soft silt."""
    hm = ramp_heightmap(6.0, length_m=60.0, width_m=40.0, cell_size_m=1.0)
    plain = analyze(hm)
    codes = np.where(np.arange(hm.shape[1]) < 30, 7, 5).astype(np.uint8)
    codes = np.broadcast_to(codes, hm.shape).copy()
    w = np.ones(hm.shape, np.float32)
    layer = SoilLayer(codes, w, rci_of(codes, w, SOILS), SOILS, "temperate", "bog")
    b = KinematicBackend(analyze_soil(plain, layer), 0.1, model=model)
    out = _drive(b, [(20.0, 20.0, 0.0), (40.0, 20.0, 0.3)], [[(3.0, 0.2), (2.5, -0.1)]] * 60)
    out += _drive(b, [(10.0, 10.0, 0.0), (45.0, 30.0, 3.0)], [[(0.0, 0.8), (-2.0, 0.0)]] * 40)
    return out


def fleet(model: str) -> States:
    """50 vehicles on a patchwork soil, a fresh random command for each every 10 ticks."""
    plain = _rolling(8, 128)
    an = analyze_soil(plain, _patchwork(plain.heightmap, 2))
    b = KinematicBackend(an, 0.1, model=model)
    rng = np.random.default_rng(5)
    n = 50
    spawns = [(float(x), float(y), float(h)) for x, y, h in rng.uniform(4, 124, (n, 3))]
    out = [b.reset(spawns)]
    cmds: list[tuple[float, float]] = []
    for k in range(100):
        if k % 10 == 0:
            f = rng.uniform(-6.0, 6.0, n)
            w = rng.uniform(-1.2, 1.2, n)
            f[rng.random(n) < 0.15] = 0.0
            w[rng.random(n) < 0.3] = 0.0
            cmds = list(zip(f.tolist(), w.tolist(), strict=True))
        out.append(b.step(cmds))
    return out


def kernel_weather() -> States:
    """A kernel episode on the kinematic backend with rain: the backend's states as given."""
    from mjtestbed.kernel import EnvironmentLogicKernel, load_config

    cfg = load_config(None).override(
        {
            "backend": "kinematic",
            "terrain.soil": {"climate": "temperate"},
            "weather": {"update_s": 1.0, "time_scale": 3600.0},
            "mission.max_ticks": 300,
        }
    )
    k = EnvironmentLogicKernel(cfg, 4)
    out: States = []
    reset, step = k.backend.reset, k.backend.step

    def rec_reset(spawns):
        out.append(reset(spawns))
        return out[-1]

    def rec_step(cmds):
        out.append(step(cmds))
        return out[-1]

    k.backend.reset, k.backend.step = rec_reset, rec_step  # type: ignore[method-assign]
    k.reset()
    while not k.done:
        k.step()
    k.close()
    return out


CASES: dict[str, Callable[[], States]] = {
    "table_rolling": single("table", _rolling, (40.0, 40.0, 0.3)),
    "linear_rolling": single("linear", _rolling, (40.0, 40.0, 0.3)),
    "table_high_relief": single(
        "table",
        lambda: analyze(generate_preset("high_relief", seed=2, size=96)),
        (17.0, 84.0, -0.5),
    ),
    "linear_high_relief": single(
        "linear",
        lambda: analyze(generate_preset("high_relief", seed=2, size=96)),
        (17.0, 84.0, -0.5),
    ),
    "table_walls": lambda: walls("table"),
    "linear_walls": lambda: walls("linear"),
    "table_steep": lambda: steep("table"),
    "linear_steep": lambda: steep("linear"),
    "table_geographic": lambda: geographic("table"),
    "linear_geographic": lambda: geographic("linear"),
    "table_progress": lambda: progress("table"),
    "linear_progress": lambda: progress("linear"),
    "table_soil": lambda: soil("table"),
    "linear_soil": lambda: soil("linear"),
    "table_bog": lambda: bog("table"),
    "linear_bog": lambda: bog("linear"),
    "table_fleet": lambda: fleet("table"),
    "linear_fleet": lambda: fleet("linear"),
    "kernel_weather": kernel_weather,
}


EVERY = 10
"""The fixture holds every state's digest, and the full values of every ``EVERY``-th tick."""


def state_bytes(s: VehicleState) -> bytes:
    """The exact bits of every field of a state (17 float64, then 3 int64)."""
    floats = [v for name in FLOATS for v in np.atleast_1d(getattr(s, name)).tolist()]
    return struct.pack("<17d3q", *floats, *(int(getattr(s, name)) for name in INTS))


def digests(states: States) -> np.ndarray:
    """``(ticks, vehicles)`` uint64: an 8-byte BLAKE2b digest of each state's bits."""
    return np.array(
        [
            [int.from_bytes(hashlib.blake2b(state_bytes(s), digest_size=8).digest()) for s in t]
            for t in states
        ],
        np.uint64,
    )


def values(states: States) -> tuple[np.ndarray, np.ndarray]:
    """``(floats, ints)`` of the states of every ``EVERY``-th tick and the last one:
    ``(ticks, vehicles, 17)`` float64 (the :data:`FLOATS` flattened) and
    ``(ticks, vehicles, 3)`` int64 (:data:`INTS`)."""
    rows = [
        np.frombuffer(b"".join(state_bytes(s) for s in states[k]), "<f8") for k in kept(len(states))
    ]
    both = np.stack(rows).reshape(len(rows), len(states[0]), 20)
    return both[..., :17].copy(), both[..., 17:].view("<i8").copy()


def kept(ticks: int) -> list[int]:
    """The ticks whose full values the fixture holds."""
    return sorted({*range(0, ticks, EVERY), ticks - 1})


def record() -> dict[str, np.ndarray]:
    """Every case's arrays: ``<case>.digests`` (:func:`digests`), ``<case>.floats`` and
    ``<case>.ints`` (:func:`values`)."""
    data: dict[str, np.ndarray] = {}
    for name, run in CASES.items():
        states = run()
        data[f"{name}.digests"] = digests(states)
        data[f"{name}.floats"], data[f"{name}.ints"] = values(states)
    return data


if __name__ == "__main__":
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(FIXTURE, **record())
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)", file=sys.stderr)
