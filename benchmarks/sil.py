"""SIL at scale: lost manifests, one-way latency and backpressure of the manifest stream.

Run: ``.venv/bin/python benchmarks/sil.py [--quick] [--entities 100 1000] [--json]``.

Five measurements, every process separate and on loopback:

* **tick**: the kernel's own tick at N entities in this process (kinematic physics, the
  followers, logistics and the manifest), wall and thread CPU time per tick, with the manifest
  built as the fast-codec struct and its validated bytes (what ``mjtestbed sil`` does) beside
  the pydantic models (what a headless episode does);
* **receivers**: the CPU time a separate ``mjtestbed listen`` and ``mjtestbed_mirror`` spend
  per N-entity manifest at 60 Hz (reassembly, CRC-32, decoding, validation, the mirror's
  interpolation buffers), from ``/proc`` (Linux);
* **session**: ``mjtestbed sil --rate 60 --entities N`` publishing to a separate
  ``mjtestbed listen`` and to ``mjtestbed_mirror`` (build it with ``make cpp``): manifests sent
  per listener, received, lost, invalid, and the kernel's late ticks and achieved rate.
* **latency** (with ``listen`` asleep until data comes, and with ``--spin-us``): this process
  publishes the kernel's N-entity manifest at 60 Hz with the ICD's
  ``ManifestPublisher`` (the kernel's own publisher) to a separate ``mjtestbed listen
  --log-arrivals``; one-way latency = the listener's monotonic time once the manifest is
  reassembled and validated, minus the moment ``publish`` began sending (``sent_at``, after
  its wait for the deadline: a late wake-up of the sender is a late tick, not latency; both
  processes read the same ``CLOCK_MONOTONIC``). The fast codec beside the plain pydantic
  reference (``--codec pydantic``).
* **backpressure**: the same ``mjtestbed sil`` run with and without an extra listener that reads
  one datagram every 50 ms from a small socket buffer; the kernel's late-tick count is the figure.
* **budget**: the SIL tick loop of ``mjtestbed sil`` (kinematic kernel, fast manifest,
  ``ManifestPublisher`` to a UDP socket, the young-garbage collector in the wait), in this
  process for ``--budget-duration`` s at each N: the thread CPU of the kernel's tick and of the
  codec (building, encoding and validating the manifest's wire bytes, then fragmenting and
  sending them) as a share of the period, and the late ticks; beside it, as the reference, a
  loop that only sleeps until each deadline at the same rate (its CPU share and late ticks: what
  pacing alone costs and misses on this machine now), and the load average before and after
  (and its range during the run, read every 10 s). ``--budget-duration 600 --entities 1000``
  is the 10-minute late-tick measurement (20 minutes of wall time with its sleep loop).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from machine import python_loop_s

from mjtestbed.errors import ConfigError
from mjtestbed.icd import ScenarioManifest
from mjtestbed.icd import fast as icd_fast
from mjtestbed.transport import ManifestPublisher

REPO = Path(__file__).resolve().parents[1]
MIRROR = REPO / "unreal_plugin" / "core" / "build" / "mjtestbed_mirror"
ENV = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "disable"))


def start_listen(*args: str) -> tuple[subprocess.Popen[str], int]:
    """A separate ``mjtestbed listen --port 0 --summary-json ARGS``; returns it and its port."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjtestbed", "listen", "--port", "0", "--summary-json", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )
    line = proc.stderr.readline()  # type: ignore[union-attr]
    match = re.search(r":(\d+) \(UDP\)", line)
    if not match:
        proc.kill()
        raise RuntimeError(f"mjtestbed listen did not start: {line!r}")
    return proc, int(match.group(1))


def start_mirror(binary: Path = MIRROR) -> tuple[subprocess.Popen[str], int] | None:
    """``mjtestbed_mirror --port 0 --json`` when it is built, else None."""
    if not binary.exists():
        print(f"({binary} not built: run `make cpp`; the mirror is left out)", file=sys.stderr)
        return None
    proc = subprocess.Popen(
        [str(binary), "--port", "0", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stderr.readline()  # type: ignore[union-attr]
    return proc, int(json.loads(line)["listening"]["port"])


def stop(proc: subprocess.Popen[str]) -> str:
    """SIGINT (the listeners print their summary), then the process's stdout."""
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    return out


def run_sil(n: int, rate: float, duration: float, physics: str, targets: list[int]) -> dict:
    """``mjtestbed sil`` for ``duration`` s of simulated time; a kernel that cannot keep the
    rate is stopped with SIGINT (as a user would) after 1.5x that in wall time plus start-up."""
    cmd = [sys.executable, "-m", "mjtestbed", "sil", "--rate", str(rate), "--entities", str(n)]
    cmd += ["--duration", str(duration), "--physics", physics, "--json"]
    cmd += ["--telemetry-port", "0", "--command-port", "0"]
    for port in targets:
        cmd += ["--manifest-to", f"127.0.0.1:{port}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        out, err = proc.communicate(timeout=1.5 * duration + 45.0)
        stopped = False
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
        stopped = True
    if proc.returncode != 0:
        raise RuntimeError(f"mjtestbed sil failed: {err[-2000:]}")
    return {**json.loads(out.strip().splitlines()[-1]), "stopped_early": stopped}


def session(n: int, rate: float, duration: float, physics: str) -> dict[str, Any]:
    """``mjtestbed sil`` watched by ``mjtestbed listen`` and ``mjtestbed_mirror``."""
    listen, lport = start_listen()
    mirror = start_mirror()
    ports = [lport] + ([mirror[1]] if mirror else [])
    try:
        stats = run_sil(n, rate, duration, physics, ports)
        time.sleep(1.0)
    finally:
        summary = json.loads(stop(listen).strip().splitlines()[-1])["summary"]
        mirrored = json.loads(stop(mirror[0])) if mirror else None
    per_target = stats["manifests_sent"] // len(ports)
    out: dict[str, Any] = {
        "entities": stats["entities"],
        "rate_hz": rate,
        "duration_s": duration,
        "ticks": stats["ticks"],
        "stopped_early": stats["stopped_early"],
        "achieved_rate_hz": stats["ticks"] / stats["wall_s"] if stats["wall_s"] else 0.0,
        "late_ticks": stats["late_ticks"],
        "max_lateness_ms": stats["max_lateness_ms"],
        "sent_per_listener": per_target,
        "listen": {
            "received": summary["valid_manifests"],
            "lost": per_target - summary["valid_manifests"],
            "invalid": summary["invalid_total"],
            "parts": summary["parts"],
        },
    }
    if mirrored is not None:
        out["mirror"] = {
            "received": mirrored["manifests_received"],
            "lost": per_target - mirrored["manifests_received"],
            "invalid": mirrored["invalid_packets"],
            "parts": mirrored["parts"],
        }
    return out


def kernel_manifest(n: int) -> ScenarioManifest:
    """The spawn manifest of the default episode with a convoy of ``n`` (plus its goal)."""
    from mjtestbed.kernel import load_config
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel

    cfg = load_config(None).override({"entities": n})
    kernel = EnvironmentLogicKernel(cfg, 0, backend="kinematic")
    try:
        return kernel.reset()
    finally:
        kernel.close()


def tick_cost(n: int, ticks: int = 120) -> dict[str, Any]:
    """Median wall and thread CPU time of ``kernel.step()`` at ``n`` entities, both manifests."""
    import gc

    from mjtestbed.kernel import load_config
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel

    cfg = load_config(None).override(
        {"entities": n, "mission.control_rate_hz": 60.0, "mission.max_ticks": 10**9}
    )
    out: dict[str, Any] = {"entities": n + 1}
    for name, fast in (("fast", True), ("pydantic", False)):
        kernel = EnvironmentLogicKernel(
            cfg, 0, backend="kinematic", stop_at_outcome=False, fast_manifest=fast
        )
        kernel.reset()
        for _ in range(5):
            kernel.step()
        gc.freeze()  # as mjtestbed sil does
        wall, cpu = [], []
        try:
            for _ in range(ticks):
                t, c = time.perf_counter(), time.thread_time()
                kernel.step()
                cpu.append((time.thread_time() - c) * 1e3)
                wall.append((time.perf_counter() - t) * 1e3)
        finally:
            gc.unfreeze()
            kernel.close()
        out[name] = {
            "wall_median_ms": float(np.median(wall)),
            "wall_p99_ms": float(np.percentile(wall, 99)),
            "cpu_median_ms": float(np.median(cpu)),
        }
    return out


def _sleep_loop(rate: float, ticks: int) -> dict[str, float]:
    """A loop that only sleeps until each deadline (the schedule of ``ManifestPublisher``)."""
    period = 1.0 / rate
    late, c0, t0 = 0, time.thread_time(), time.monotonic()
    for k in range(1, ticks + 1):
        now = time.monotonic()
        deadline = t0 + k * period
        if now < deadline:
            time.sleep(deadline - now)
        else:
            late += 1
    wall = time.monotonic() - t0
    return {"cpu_share": (time.thread_time() - c0) / wall, "late_ticks": late, "ticks": ticks}


def budget(n: int, rate: float, duration: float) -> dict[str, Any]:
    """The CPU of the SIL tick loop as a share of the period, its late ticks, and the sleep loop."""
    import gc

    from mjtestbed.kernel import kernel as kernel_module
    from mjtestbed.kernel import load_config
    from mjtestbed.runtime.slack_gc import SlackCollector

    cfg = load_config(None).override(
        {"entities": n, "mission.control_rate_hz": rate, "mission.max_ticks": 10**9}
    )
    encode_cpu = [0.0]
    build = kernel_module.fast_manifest

    def timed_build(*a: Any, **k: Any) -> Any:  # the manifest codec inside kernel.step()
        c = time.thread_time()
        try:
            return build(*a, **k)
        finally:
            encode_cpu[0] += time.thread_time() - c

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # bound, never read: the send is real
    sink.bind(("127.0.0.1", 0))
    publisher = ManifestPublisher([sink.getsockname()[1]], rate_hz=rate)
    kernel_module.fast_manifest = timed_build
    kernel = kernel_module.EnvironmentLogicKernel(
        cfg, 0, backend="kinematic", stop_at_outcome=False, fast_manifest=True
    )
    collector = SlackCollector()
    ticks = max(2, round(duration * rate))
    step_cpu, codec_cpu = [], []
    load_before = os.getloadavg()
    load_during = [load_before[0]]
    every = max(1, round(10.0 * rate))  # the 1-minute load average every 10 s of the run
    try:
        kernel.reset()
        publisher.send_bytes(kernel.manifest_bytes, kernel.manifest)
        gc.freeze()  # as mjtestbed sil does
        collector.start()
        t0 = time.monotonic()
        for _ in range(ticks):
            encode_cpu[0] = 0.0
            c0 = time.thread_time()
            rec = kernel.step()
            c1 = time.thread_time()
            collector.idle(publisher.next_deadline() - time.monotonic())
            c2 = time.thread_time()
            publisher.publish_bytes(kernel.manifest_bytes, rec.manifest)
            c3 = time.thread_time()
            step_cpu.append(c1 - c0 - encode_cpu[0])
            codec_cpu.append(encode_cpu[0] + (c3 - c2))
            if len(step_cpu) % every == 0:  # after the tick's CPU was read: not counted
                load_during.append(os.getloadavg()[0])
        wall = time.monotonic() - t0
    finally:
        collector.stop()
        gc.unfreeze()
        kernel_module.fast_manifest = build
        kernel.close()
        publisher.close()
        sink.close()
    period = 1.0 / rate
    kern, codec = np.array(step_cpu), np.array(codec_cpu)
    total = kern + codec
    return {
        "entities": n + 1,
        "rate_hz": rate,
        "ticks": ticks,
        "wall_s": wall,
        "kernel_cpu_share": float(kern.mean() / period),
        "codec_cpu_share": float(codec.mean() / period),
        "cpu_share": float(total.mean() / period),
        "cpu_share_p99": float(np.percentile(total, 99) / period),
        "late_ticks": publisher.stats.late_ticks,
        "late_share": publisher.stats.late_ticks / ticks,
        "max_lateness_ms": publisher.stats.max_lateness_s * 1e3,
        "sleep_loop": _sleep_loop(rate, ticks),
        "load_average_before": list(load_before),
        "load_average_after": list(os.getloadavg()),
        "load_average_1min_during": {
            "min": min(load_during),
            "mean": float(np.mean(load_during)),
            "max": max(load_during),
        },
    }


def latency(n: int, rate: float, duration: float, codec: str, spin_us: float = 0.0) -> dict:
    """Publish here, reassemble and validate in a separate ``mjtestbed listen`` (which polls
    without sleeping around each manifest's due time with ``spin_us``)."""
    base = icd_fast.decode(ScenarioManifest, kernel_manifest(n).to_json_bytes())
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "arrivals.txt"
        args = ("--codec", codec, "--log-arrivals", str(log), "--spin-us", str(spin_us))
        listen, port = start_listen(*args)
        sent: dict[int, float] = {}
        try:
            with ManifestPublisher(("127.0.0.1", port), rate_hz=rate) as pub:
                for k in range(int(duration * rate)):
                    msg = msgspec.structs.replace(base, tick=k, sim_time_s=k / rate)
                    data = icd_fast.encode(msg)
                    pub.publish_bytes(data, msg)
                    sent[k] = pub.sent_at  # type: ignore[assignment]  # its first sendto
                late, parts = pub.stats.late_ticks, pub.stats.parts
            time.sleep(0.5)
        finally:
            summary = json.loads(stop(listen).strip().splitlines()[-1])["summary"]
        arrived = {
            int(t): float(s) for t, _, s in (ln.split() for ln in log.read_text().split("\n") if ln)
        }
    lat = np.array([(arrived[k] - sent[k]) * 1e3 for k in sent if k in arrived])
    return {
        "entities": len(base.entities),
        "codec": codec,
        "spin_us": spin_us,
        "caught_spinning": summary["caught_spinning"],
        "sent": len(sent),
        "received": len(arrived),
        "lost": len(sent) - len(arrived),
        "invalid": summary["invalid_total"],
        "parts_per_manifest": parts / max(len(sent), 1),
        "publisher_late_ticks": late,
        "p50_ms": float(np.percentile(lat, 50)) if lat.size else float("nan"),
        "p99_ms": float(np.percentile(lat, 99)) if lat.size else float("nan"),
        "max_ms": float(lat.max()) if lat.size else float("nan"),
    }


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process (Linux ``/proc``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def receiver_cost(n: int, who: str, count: int = 300, mirror: Path = MIRROR) -> dict[str, Any]:
    """CPU per manifest of a separate receiver (``listen`` or ``mirror``) at 60 Hz: its CPU
    time over ``count`` manifests of ``n`` entities, start-up excluded (Linux only)."""
    base = icd_fast.decode(ScenarioManifest, kernel_manifest(n).to_json_bytes())
    started = start_listen() if who == "listen" else start_mirror(mirror)
    if started is None:
        return {"entities": len(base.entities), "receiver": who, "cpu_ms_per_manifest": None}
    proc, port = started
    try:
        time.sleep(1.0)  # its start-up is over
        before = _cpu_s(proc.pid)
        with ManifestPublisher(("127.0.0.1", port), rate_hz=60.0) as pub:
            for k in range(1, count + 1):
                msg = msgspec.structs.replace(base, tick=k, sim_time_s=k / 60.0)
                pub.publish_bytes(icd_fast.encode(msg), msg)
        time.sleep(0.5)
        used = _cpu_s(proc.pid) - before
    finally:
        stop(proc)
    return {
        "entities": len(base.entities),
        "receiver": who,
        "cpu_ms_per_manifest": used / count * 1e3,
        "share_of_a_core_at_60hz": used / count * 60.0,
    }


def _slow_reader(port_out: Any, count: Any, stop_flag: Any) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    port_out.value = sock.getsockname()[1]
    while not stop_flag.value:
        try:
            sock.recv(65536)
            count.value += 1
        except TimeoutError:
            continue
        time.sleep(0.05)  # a listener that reads 20 datagrams a second
    sock.close()


def send_cost(n: int, count: int = 300) -> dict[str, Any]:
    """Time spent in ``send`` per manifest: to a listener that never reads (its buffer is full
    after a few manifests) against one that nobody listens to. Equal costs mean the sender
    never waits for a listener."""
    base = icd_fast.decode(ScenarioManifest, kernel_manifest(n).to_json_bytes())
    data = icd_fast.encode(base)
    stuck = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
    stuck.bind(("127.0.0.1", 0))
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(("127.0.0.1", 0))
    nobody = free.getsockname()[1]
    free.close()
    out: dict[str, Any] = {"entities": len(base.entities)}
    try:
        for name, port in (("never_reads", stuck.getsockname()[1]), ("nobody", nobody)):
            with ManifestPublisher(("127.0.0.1", port), rate_hz=1000) as pub:
                cost = []
                for _ in range(count):
                    t = time.perf_counter()
                    pub.send_bytes(data, base)
                    cost.append((time.perf_counter() - t) * 1e3)
                out[name] = {
                    "mean_ms": float(np.mean(cost)),
                    "p99_ms": float(np.percentile(cost, 99)),
                    "send_errors": pub.stats.send_errors,
                }
    finally:
        stuck.close()
    return out


def backpressure(n: int, rate: float, duration: float, physics: str) -> dict[str, Any]:
    """The kernel's late ticks with and without a listener that reads too slowly."""
    listen, lport = start_listen()
    try:
        alone = run_sil(n, rate, duration, physics, [lport])
    finally:
        stop(listen)
    ctx = mp.get_context("spawn")
    port, count, flag = ctx.Value("i", 0), ctx.Value("i", 0), ctx.Value("b", 0)
    slow = ctx.Process(target=_slow_reader, args=(port, count, flag), daemon=True)
    slow.start()
    while port.value == 0:
        time.sleep(0.01)
    listen, lport = start_listen()
    try:
        with_slow = run_sil(n, rate, duration, physics, [lport, port.value])
    finally:
        summary = json.loads(stop(listen).strip().splitlines()[-1])["summary"]
        flag.value = 1
        slow.join(5)
    return {
        "entities": alone["entities"],
        "late_ticks_alone": alone["late_ticks"],
        "late_ticks_with_slow_listener": with_slow["late_ticks"],
        "ticks": with_slow["ticks"],
        "slow_listener_read": count.value,
        "slow_listener_sent": with_slow["manifests_sent"] // 2,
        "normal_listener_lost": with_slow["manifests_sent"] // 2 - summary["valid_manifests"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 s runs instead of 60 s")
    parser.add_argument("--entities", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--rate", type=float, default=60.0)
    parser.add_argument("--physics", default="mujoco", choices=("mujoco", "kinematic"))
    parser.add_argument(
        "--spin-us", type=float, default=2000.0, help="listen --spin-us of the latency's spin rows"
    )
    parser.add_argument(
        "--skip",
        nargs="*",
        default=[],
        choices=("tick", "receivers", "session", "latency", "backpressure", "budget"),
    )
    parser.add_argument(
        "--budget-duration", type=float, default=60.0, help="seconds of each budget run"
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    from mjtestbed.kernel import load_config

    for n in args.entities:  # one line naming the field, not a traceback mid-run
        try:
            load_config(None).override({"entities": n})
        except ConfigError as exc:
            parser.error(f"--entities {n}: {exc}")
    duration = 10.0 if args.quick else 60.0
    results: dict[str, Any] = {
        "load_average_1min": os.getloadavg()[0],
        "cpus": os.cpu_count(),
        "python_loop_s": python_loop_s(),
    }
    if "tick" not in args.skip:
        results["tick"] = [tick_cost(n) for n in args.entities]
    if "receivers" not in args.skip and Path("/proc/self/stat").exists():
        results["receivers"] = [
            receiver_cost(n, who) for n in args.entities for who in ("listen", "mirror")
        ]
    if "session" not in args.skip:
        results["session"] = [session(n, args.rate, duration, args.physics) for n in args.entities]
    if "latency" not in args.skip:
        results["latency"] = [
            latency(n, args.rate, duration, codec, spin)
            for n in args.entities
            for codec, spin in (("fast", 0.0), ("fast", args.spin_us), ("pydantic", 0.0))
        ]
    if "backpressure" not in args.skip:
        results["send_cost"] = [send_cost(n) for n in args.entities]
        results["backpressure"] = backpressure(
            min(args.entities), args.rate, duration / 2, args.physics
        )
    if "budget" not in args.skip:
        results["budget"] = [budget(n, args.rate, args.budget_duration) for n in args.entities]
    results["load_average_1min_after"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(results, indent=2))
        return
    print(
        f"machine: {results['cpus']} CPUs, load average {results['load_average_1min']:.2f} "
        f"before, {results['load_average_1min_after']:.2f} after (timings are noisy when busy); "
        f"speed now: 10^7 Python additions in {results['python_loop_s']:.2f} s"
    )
    for t in results.get("tick", []):
        f, p = t["fast"], t["pydantic"]
        print(
            f"kernel tick, {t['entities']} entities (median ms, wall / thread CPU; p99 wall): "
            f"fast manifest {f['wall_median_ms']:.2f} / {f['cpu_median_ms']:.2f} "
            f"(p99 {f['wall_p99_ms']:.2f}), pydantic models {p['wall_median_ms']:.2f} / "
            f"{p['cpu_median_ms']:.2f} (p99 {p['wall_p99_ms']:.2f}); "
            f"models/fast {p['cpu_median_ms'] / f['cpu_median_ms']:.1f}x; 60 Hz period 16.67"
        )
    for r in results.get("receivers", []):
        if r["cpu_ms_per_manifest"] is not None:
            print(
                f"{r['receiver']:<6} CPU per manifest, {r['entities']} entities: "
                f"{r['cpu_ms_per_manifest']:.2f} ms ({100 * r['share_of_a_core_at_60hz']:.0f} % "
                "of a core at 60 Hz)"
            )
    for s in results.get("session", []):
        line = (
            f"sil {s['entities']} entities at {s['rate_hz']:.0f} Hz for {s['duration_s']:.0f} s: "
            f"{s['ticks']} ticks ({s['achieved_rate_hz']:.1f} Hz"
            f"{', stopped after 1.5x the wall time' if s['stopped_early'] else ''}), "
            f"late ticks {s['late_ticks']} "
            f"(max {s['max_lateness_ms']:.1f} ms), {s['sent_per_listener']} manifests per listener"
        )
        print(line)
        for who in ("listen", "mirror"):
            if who in s:
                r = s[who]
                print(
                    f"    {who:<7} received {r['received']}, lost {r['lost']}, invalid "
                    f"{r['invalid']}, parts {r['parts']}"
                )
    if "latency" in results:
        print(
            "one-way latency, publish -> reassembled and validated in mjtestbed listen (ms; "
            "goal p99 < 1 for 100 entities, < 5 for 1000):"
        )
        print(
            f"  {'entities':>8} {'codec':>9} {'spin µs':>8} {'parts':>5} {'lost':>5} {'p50':>8} "
            f"{'p99':>8}"
        )
        for r in results["latency"]:
            print(
                f"  {r['entities']:>8} {r['codec']:>9} {r['spin_us']:>8g} "
                f"{r['parts_per_manifest']:>5.0f} {r['lost']:>5} {r['p50_ms']:>8.3f} "
                f"{r['p99_ms']:>8.3f}  (max {r['max_ms']:.3f}; {r['caught_spinning']} caught "
                "polling)"
            )
    for c in results.get("send_cost", []):
        print(
            f"send cost per manifest, {c['entities']} entities: to a listener that never reads "
            f"{c['never_reads']['mean_ms']:.3f} ms (p99 {c['never_reads']['p99_ms']:.3f}), to "
            f"nobody {c['nobody']['mean_ms']:.3f} ms (p99 {c['nobody']['p99_ms']:.3f})"
        )
    for b in results.get("budget", []):
        ref, load = b["sleep_loop"], b["load_average_1min_during"]
        print(
            f"budget, {b['entities']} entities at {b['rate_hz']:.0f} Hz for {b['wall_s']:.0f} s "
            f"(load average {b['load_average_before'][0]:.2f} before, "
            f"{b['load_average_after'][0]:.2f} after, {load['min']:.2f}-{load['max']:.2f} "
            f"during): CPU per tick {100 * b['cpu_share']:.1f} % "
            f"of the period (kernel {100 * b['kernel_cpu_share']:.1f} %, codec "
            f"{100 * b['codec_cpu_share']:.1f} %; p99 {100 * b['cpu_share_p99']:.1f} %), late "
            f"ticks {b['late_ticks']} of {b['ticks']} ({100 * b['late_share']:.2f} %, max "
            f"{b['max_lateness_ms']:.1f} ms); a sleep loop alone: CPU {100 * ref['cpu_share']:.2f} "
            f"%, late ticks {ref['late_ticks']} of {ref['ticks']}"
        )
    if "backpressure" in results:
        b = results["backpressure"]
        print(
            f"backpressure ({b['entities']} entities): kernel late ticks {b['late_ticks_alone']} "
            f"alone, {b['late_ticks_with_slow_listener']} with a slow listener that read "
            f"{b['slow_listener_read']} of {b['slow_listener_sent']} manifests (the rest were "
            f"lost in its own socket buffer); the normal listener lost "
            f"{b['normal_listener_lost']}"
        )


if __name__ == "__main__":
    main()
