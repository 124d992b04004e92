"""ICD benchmark: build + validate + serialise manifests, parse them back, and UDP at 60 Hz.

Run: ``.venv/bin/python benchmarks/icd.py [--quick] [--json]``. Prints medians (µs) of the fast
codec (``mjtestbed.icd.fast``: msgspec structs generated from the models) and of our pydantic
models beside a plain pydantic reference in the same process (vanilla models with the same fields
and rules, ``model_validate`` from a dict + ``model_dump_json``), the largest entity count that
fits a datagram, and loss / one-way latency of 60 Hz manifest streams on loopback: 100 entities
(one datagram) and 1000 entities (numbered parts), received by the fast codec and by the models.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import statistics
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import BaseModel, Field, model_validator

from mjtestbed.icd import (
    MAX_DATAGRAM_BYTES,
    EntityKind,
    EntityState,
    OperationalStatus,
    ScenarioManifest,
    ThreatLevel,
    example_manifest,
    parse_manifest,
)
from mjtestbed.icd import fast as icd_fast
from mjtestbed.transport import ManifestPublisher, ManifestReceiver

# --------------------------------------------------------------------------- plain reference


class RefEntity(BaseModel):
    """The obvious pydantic model of an entity (default config, model validator for the quat)."""

    id: str = Field(min_length=1, max_length=64)
    kind: EntityKind
    position_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    velocity_mps: tuple[float, float, float]
    fuel_pct: float = Field(ge=0, le=100)
    ammo: int = Field(ge=0)
    status: OperationalStatus
    speed_mps: float | None = Field(None, ge=0)
    slope_deg: float | None = Field(None, ge=0, le=90)
    heading_deg: float | None = Field(None, ge=0, lt=360)

    @model_validator(mode="after")
    def _quat(self) -> RefEntity:
        if abs(math.sqrt(sum(c * c for c in self.quat_wxyz)) - 1.0) > 1e-3:
            raise ValueError("quat_wxyz is not a unit quaternion")
        return self


class RefBounds(BaseModel):
    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float
    z_min_m: float
    z_max_m: float


class RefEnvironment(BaseModel):
    time_of_day_h: float = Field(ge=0, lt=24)
    visibility_m: float = Field(gt=0)
    fog_density: float = Field(ge=0, le=1)
    sun_azimuth_deg: float = Field(ge=0, lt=360)
    sun_elevation_deg: float = Field(ge=-90, le=90)
    threat_level: ThreatLevel


class RefConstraints(BaseModel):
    interdiction_rate: float = Field(0.0, ge=0, le=1)
    latency_ticks: int = Field(0, ge=0)
    fuel_leak_pct_per_tick: float = Field(0.0, ge=0)
    speed_limit_factor: float = Field(1.0, ge=0, le=1)


class RefManifest(BaseModel):
    schema_version: str = "1.0"
    scenario_id: str = Field(min_length=1, max_length=64)
    tick: int = Field(ge=0)
    sim_time_s: float = Field(ge=0)
    world_bounds: RefBounds
    environment: RefEnvironment
    entities: list[RefEntity]
    constraints: RefConstraints

    @model_validator(mode="after")
    def _inside(self) -> RefManifest:
        b = self.world_bounds
        seen = set()
        for e in self.entities:
            x, y, z = e.position_m
            if not (
                b.x_min_m <= x <= b.x_max_m
                and b.y_min_m <= y <= b.y_max_m
                and b.z_min_m <= z <= b.z_max_m
            ):
                raise ValueError(f"{e.id} outside world bounds")
            if e.id in seen:
                raise ValueError(f"{e.id} duplicate")
            seen.add(e.id)
        return self


# --------------------------------------------------------------------------- inputs


def entity_rows(n: int, seed: int = 0, optional: bool = True) -> list[dict[str, Any]]:
    """``n`` entities as plain Python values, full float64 precision (what physics produces)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        yaw = float(rng.uniform(-np.pi, np.pi))
        row: dict[str, Any] = dict(
            id=f"vehicle-{i:04d}",
            kind="TRACKED_VEHICLE",
            position_m=tuple(
                (rng.uniform(-999.0, 999.0), rng.uniform(-999.0, 999.0), rng.uniform(0, 400))
            ),
            quat_wxyz=(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)),
            velocity_mps=tuple(float(v) for v in rng.normal(size=3)),
            fuel_pct=float(rng.uniform(0.0, 100.0)),
            ammo=int(rng.integers(0, 1000)),
            status="NOMINAL",
        )
        row["position_m"] = tuple(float(v) for v in row["position_m"])
        if optional:
            row.update(
                speed_mps=float(rng.uniform(0.0, 10.0)),
                slope_deg=float(rng.uniform(0.0, 40.0)),
                heading_deg=float(rng.uniform(0.0, 360.0)),
            )
        rows.append(row)
    return rows


def manifest_dict(rows: list[dict[str, Any]], tick: int = 0) -> dict[str, Any]:
    base = json.loads(example_manifest(0).to_json_bytes())
    base.update(tick=tick, entities=rows)
    return base


# --------------------------------------------------------------------------- timing


def median_us(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of ``fn`` in µs (GC paused while timing; best median of 3 rounds)."""
    return _medians(fn, repeat)[0]


def _medians(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """(wall, thread CPU) medians of ``fn`` in µs, best of 3 rounds; CPU time ignores
    preemption by other processes on a shared machine."""
    return _interleaved([fn], repeat)[0]


def _round(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    gc.disable()
    try:
        wall, cpu = [], []
        for _ in range(repeat):
            t = time.perf_counter()
            c = time.thread_time()
            fn()
            cpu.append(time.thread_time() - c)
            wall.append(time.perf_counter() - t)
    finally:
        gc.enable()
    return statistics.median(wall), statistics.median(cpu)


def _interleaved(
    fns: list[Callable[[], object]], repeat: int, rounds: int = 3
) -> list[tuple[float, float]]:
    """:func:`_medians` of several functions, their rounds interleaved (A, B, A, B, ...) so that
    a busy spell on a shared machine hits all of them alike and their ratio stays fair."""
    for fn in fns:
        fn()
    best = [[math.inf, math.inf] for _ in fns]
    for _ in range(rounds):
        for b, fn in zip(best, fns, strict=True):
            wall, cpu = _round(fn, repeat)
            b[0], b[1] = min(b[0], wall), min(b[1], cpu)
    return [(w * 1e6, c * 1e6) for w, c in best]


def bench_build(n: int, repeat: int) -> dict[str, float]:
    rows = entity_rows(n)
    data = manifest_dict(rows)
    unbounded = n > 150
    build = ScenarioManifest.unbounded if unbounded else ScenarioManifest

    def ours_one_call() -> bytes:
        return build(**data).to_json_bytes()

    def ours_typed() -> bytes:
        entities = [EntityState.model_validate(r) for r in rows]
        return build(**dict(data, entities=entities)).to_json_bytes()

    static = [EntityState.model_validate(r) for r in rows]

    def ours_reused_entities() -> bytes:
        return build(**dict(data, entities=static)).to_json_bytes()

    def reference() -> str:
        return RefManifest.model_validate(data).model_dump_json()

    wire = build(**data).to_json_bytes()
    ref_wire = reference().encode()

    def ours_parse() -> ScenarioManifest:
        return parse_manifest(wire)

    def ref_parse() -> RefManifest:
        return RefManifest.model_validate_json(ref_wire)

    def fast_build() -> bytes:
        return icd_fast.build_bytes(ScenarioManifest, data)[1]

    def fast_parse() -> object:
        return icd_fast.decode(ScenarioManifest, wire)

    (ours_wall, ours_cpu), (ref_wall, ref_cpu), (fast_wall, fast_cpu) = _interleaved(
        [ours_one_call, reference, fast_build], repeat
    )
    (fast_parse_wall, _), (ref_parse_wall, _) = _interleaved([fast_parse, ref_parse], repeat)
    return {
        "entities": n,
        "bytes": len(wire),
        "fast_build_us": fast_wall,
        "fast_build_cpu_us": fast_cpu,
        "fast_parse_us": fast_parse_wall,
        "fast_bytes": len(fast_build()),
        "ours_dict_us": ours_wall,
        "ours_dict_cpu_us": ours_cpu,
        "reference_cpu_us": ref_cpu,
        "ours_typed_us": median_us(ours_typed, repeat),
        "ours_reused_entities_us": median_us(ours_reused_entities, repeat),
        "reference_us": ref_wall,
        "ours_parse_us": median_us(ours_parse, repeat),
        "reference_parse_us": ref_parse_wall,
    }


def max_entities(optional: bool) -> int:
    """Largest entity count whose manifest fits one datagram (full-precision floats)."""
    rows = entity_rows(400, seed=1, optional=optional)
    lo, hi = 1, 400
    while lo < hi:
        mid = (lo + hi + 1) // 2
        size = len(ScenarioManifest.unbounded(**manifest_dict(rows[:mid])).to_json_bytes())
        if size <= MAX_DATAGRAM_BYTES:
            lo = mid
        else:
            hi = mid - 1
    return lo


def bench_udp(
    rate_hz: float, duration_s: float, n_entities: int, fast: bool = True
) -> dict[str, float]:
    """Loss and one-way latency (send → reassembled, validated message in the receiver thread)
    on loopback; ``fast`` picks the receiver's codec (msgspec structs or the pydantic models)."""
    n = int(rate_hz * duration_s)
    base = ScenarioManifest(**manifest_dict(entity_rows(n_entities)))
    msgs = [base.model_copy(update={"tick": k}) for k in range(n)]
    sent_at: dict[int, float] = {}
    recv_at: dict[int, float] = {}
    done = threading.Event()
    with ManifestReceiver(port=0, fast=fast) as rx:

        def receive() -> None:
            while not done.is_set():
                if rx.wait(0.05):
                    for m in rx.poll():
                        recv_at[m.tick] = time.monotonic()

        thread = threading.Thread(target=receive, daemon=True)
        thread.start()
        with ManifestPublisher(rx.address, rate_hz=rate_hz) as pub:
            t0 = time.monotonic()
            for m in msgs:
                pub.publish(m)
                sent_at[m.tick] = pub.sent_at  # type: ignore[assignment]  # its first sendto
            elapsed = time.monotonic() - t0
            late = pub.stats.late_ticks
            parts = pub.stats.parts
        time.sleep(0.2)
        done.set()
        thread.join(2.0)
        dropped = rx.stats.dropped_total
    lat_ms = sorted((recv_at[k] - sent_at[k]) * 1e3 for k in recv_at if k in sent_at)
    return {
        "rate_hz": rate_hz,
        "entities": n_entities,
        "codec": "fast" if fast else "pydantic",
        "parts_per_manifest": parts / n,
        "sent": n,
        "received": len(recv_at),
        "loss_pct": 100.0 * (n - len(recv_at)) / n,
        "invalid": dropped,
        "achieved_rate_hz": (n - 1) / elapsed if n > 1 else 0.0,
        "late_ticks": late,
        "latency_p50_ms": float(np.percentile(lat_ms, 50)) if lat_ms else math.nan,
        "latency_p99_ms": float(np.percentile(lat_ms, 99)) if lat_ms else math.nan,
        "latency_max_ms": lat_ms[-1] if lat_ms else math.nan,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, 2 s of UDP")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    repeat = 60 if args.quick else 300
    results: dict[str, Any] = {
        "load_average_1min": os.getloadavg()[0],
        "build_100": bench_build(100, repeat),
        "build_1000": bench_build(1000, max(repeat // 10, 10)),
        "max_entities_per_datagram": {
            "with_optional_fields": max_entities(True),
            "without_optional_fields": max_entities(False),
        },
        "udp_60hz": [
            bench_udp(60.0, 2.0 if args.quick else 5.0, n, fast)
            for n in (100, 1000)
            for fast in (True, False)
        ],
    }
    if args.json:
        print(json.dumps(results, indent=2))
        return
    load = os.getloadavg()[0]
    print(f"machine: {os.cpu_count()} CPUs, load average {load:.2f} (timings are noisy when busy)")
    targets = {100: 300.0, 1000: 3000.0}
    print("build + validate + serialise one manifest (median, µs):")
    hdr = f"  {'entities':>8} {'bytes':>8} {'fast':>7} {'ref/fast':>9} {'models(dict)':>13}"
    print(hdr + f" {'models(typed)':>14} {'reference':>10} {'ref/models':>11} {'target':>7}")
    for key in ("build_100", "build_1000"):
        r = results[key]
        print(
            f"  {r['entities']:>8} {r['bytes']:>8} {r['fast_build_us']:>7.0f} "
            f"{r['reference_us'] / r['fast_build_us']:>8.2f}x {r['ours_dict_us']:>13.0f} "
            f"{r['ours_typed_us']:>14.0f} {r['reference_us']:>10.0f} "
            f"{r['reference_us'] / r['ours_dict_us']:>10.2f}x {targets[r['entities']]:>7.0f}"
        )
    print("same, thread CPU time (median, µs): ", end="")
    print(
        ", ".join(
            f"{results[k]['entities']} entities fast {results[k]['fast_build_cpu_us']:.0f} / "
            f"models {results[k]['ours_dict_cpu_us']:.0f} / "
            f"reference {results[k]['reference_cpu_us']:.0f}"
            for k in ("build_100", "build_1000")
        )
    )
    print("parse + validate one manifest from wire bytes (median, µs; target 250 for 100):")
    for key in ("build_100", "build_1000"):
        r = results[key]
        print(
            f"  {r['entities']:>8} entities: fast {r['fast_parse_us']:.0f} "
            f"({r['reference_parse_us'] / r['fast_parse_us']:.2f}x), models "
            f"{r['ours_parse_us']:.0f}, reference {r['reference_parse_us']:.0f}"
        )
    mx = results["max_entities_per_datagram"]
    print(
        f"largest manifest in one {MAX_DATAGRAM_BYTES:,}-byte datagram: "
        f"{mx['with_optional_fields']} entities with speed/slope/heading, "
        f"{mx['without_optional_fields']} without"
    )
    print(
        "UDP loopback, receiver thread in this process (it shares the GIL with the publisher; "
        "benchmarks/sil.py measures separate processes):"
    )
    goal = {100: 1.0, 1000: 5.0}
    for u in results["udp_60hz"]:
        print(
            f"  {u['rate_hz']:.0f} Hz, {u['entities']} entities "
            f"({u['parts_per_manifest']:.0f} parts), {u['codec']} receiver: sent {u['sent']}, "
            f"received {u['received']} (loss {u['loss_pct']:.2f}%), invalid {u['invalid']}, "
            f"late ticks {u['late_ticks']}, one-way p50 {u['latency_p50_ms']:.3f} ms, "
            f"p99 {u['latency_p99_ms']:.3f} ms (goal < {goal[u['entities']]:g}), "
            f"max {u['latency_max_ms']:.3f} ms"
        )


if __name__ == "__main__":
    main()
