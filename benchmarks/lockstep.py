"""Lockstep SUT benchmark: the price of driving an episode from another process.

Run: ``.venv/bin/python benchmarks/lockstep.py [--episodes N] [--json]``.

The plain reference, in the same process: the built-in ``direct`` SUT on the kinematic backend.
The same episodes (same config and seeds) are then driven by the reference clients over
ZeroMQ (``tcp://127.0.0.1``, the testbed's ROUTER and the client's DEALER): the C++ client,
the Python client (pyzmq and the standard library) and the ``serve`` adapter. Printed:

- per tick: the median and p99 wall time of ``kernel.step()``; the lockstep overhead is the
  remote median minus the in-process median (goal: <= 100 µs);
- per episode: the wall time, and its speed as a share of the in-process speed (goal: >= 50 %);
- frame encoding: encode + decode of one observation and one command, JSON (what the protocol
  uses) against MessagePack, on the testbed side and on a plain-Python client's side.

Every remote summary is also checked equal to the in-process one (the benchmark refuses to
print figures of runs that diverged).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import timeit
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.kernel import load_config
from mjtestbed.kernel.episode import summarise
from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.sut.remote import RemoteSut, SutLink
from mjtestbed.sut.wire import encode_observation, parse_sut_frame

ROOT = Path(__file__).resolve().parents[1]
CLIENTS = {
    "cpp": f"{ROOT}/bridge/clients/cpp/build/sut_client {{endpoint}}",
    "python": f"{sys.executable} {ROOT}/bridge/clients/python/sut_client.py {{endpoint}}",
    "serve": f"{sys.executable} -m mjtestbed.sut.serve direct {{endpoint}}",
}


def _episode(cfg: Any, seed: int, sut: Any) -> tuple[list[float], float, dict[str, Any]]:
    """Per-tick step times (s), the episode wall time (s) and the summary."""
    kernel = EnvironmentLogicKernel(cfg, seed, sut=sut)
    t_start = time.perf_counter()
    kernel.reset()
    ticks = []
    while not kernel.done:
        t0 = time.perf_counter()
        kernel.step()
        ticks.append(time.perf_counter() - t0)
    summary = summarise(kernel).to_dict()
    finish = getattr(kernel.sut, "finish", None)
    if finish is not None:
        finish(summary)
    wall = time.perf_counter() - t_start
    kernel.close()
    return ticks, wall, summary


def _run(cfg: Any, seeds: list[int], link: SutLink | None) -> dict[str, Any]:
    ticks: list[float] = []
    walls: list[float] = []
    summaries = []
    sut = RemoteSut(link) if link is not None else None
    try:
        if sut is not None:
            sut.prepare()  # launch and connect outside the timed episodes
        for seed in seeds:
            t, w, s = _episode(cfg, seed, sut)
            ticks += t
            walls.append(w)
            summaries.append(s)
    finally:
        if sut is not None:
            sut.close()
    arr = np.array(ticks) * 1e6
    return {
        "tick_median_us": float(np.median(arr)),
        "tick_p99_us": float(np.percentile(arr, 99)),
        "episode_wall_s": float(statistics.mean(walls)),
        "ticks": len(ticks),
        "summaries": summaries,
    }


def _encoding() -> dict[str, float]:
    """Encode + decode of one observation and one command: JSON against MessagePack, µs."""
    import msgpack

    cfg = load_config(None).override({"backend": "kinematic", "sut": "direct"})
    kernel = EnvironmentLogicKernel(cfg, 1)
    kernel.reset()
    kernel.step()
    manifest, state = kernel.manifest, kernel.states["vehicle-0"]
    kernel.close()
    obs = encode_observation(0, 2, 0.2, manifest, state)
    obs_dict = json.loads(obs)
    cmd = {
        "type": "command",
        "episode": 0,
        "command": {
            "schema_version": manifest.schema_version,
            "scenario_id": "supply-run",
            "tick": 2,
            "sim_time_s": 0.2,
            "entity_id": "vehicle-0",
            "speed_mps": 3.2831,
            "yaw_rate_rps": -0.1234,
            "request_resupply": False,
        },
    }
    cmd_json, cmd_pack = json.dumps(cmd).encode(), msgpack.packb(cmd)
    obs_pack = msgpack.packb(obs_dict)
    n = 2000

    def us(fn: Any) -> float:
        return min(timeit.repeat(fn, number=n, repeat=5)) / n * 1e6

    return {
        "observation_bytes_json": len(obs),
        "observation_bytes_msgpack": len(obs_pack),
        "testbed_encode_observation_json_us": us(
            lambda: encode_observation(0, 2, 0.2, manifest, state)
        ),
        "testbed_encode_observation_msgpack_us": us(
            lambda: msgpack.packb({**manifest.model_dump(mode="json")})
        ),
        "testbed_decode_command_json_us": us(lambda: parse_sut_frame(cmd_json)),
        "testbed_decode_command_msgpack_us": us(
            lambda: parse_sut_frame(json.dumps(msgpack.unpackb(cmd_pack)).encode())
        ),
        "client_decode_observation_json_us": us(lambda: json.loads(obs)),
        "client_decode_observation_msgpack_us": us(lambda: msgpack.unpackb(obs_pack)),
        "client_encode_command_json_us": us(lambda: json.dumps(cmd)),
        "client_encode_command_msgpack_us": us(lambda: msgpack.packb(cmd)),
    }


_ECHO = """
import sys, zmq
s = zmq.Context().socket(zmq.DEALER)
s.connect(sys.argv[1])
s.send(b"hello")
while True:
    m = s.recv()
    if m == b"bye":
        break
    s.send(m)
"""


def _zmq_floor(n: int = 3000, size: int = 1700) -> dict[str, float]:
    """Round trip of a ``size``-byte frame to a plain pyzmq echo process: the transport floor."""
    import subprocess

    import zmq

    ctx = zmq.Context()
    sock = ctx.socket(zmq.ROUTER)
    sock.bind("tcp://127.0.0.1:*")
    proc = subprocess.Popen(
        [sys.executable, "-c", _ECHO, sock.getsockopt_string(zmq.LAST_ENDPOINT)]
    )
    ident, _ = sock.recv_multipart()
    payload = b"x" * size
    rtts = []
    for _ in range(n):
        t0 = time.perf_counter()
        sock.send_multipart([ident, payload])
        sock.recv_multipart()
        rtts.append(time.perf_counter() - t0)
    sock.send_multipart([ident, b"bye"])
    proc.wait(10)
    sock.close(0)
    ctx.term()
    arr = np.array(rtts) * 1e6
    return {"rtt_median_us": float(np.median(arr)), "rtt_p99_us": float(np.percentile(arr, 99))}


def main() -> None:
    """Run the cases and print a table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes per case")
    parser.add_argument("--seed", type=int, default=1, help="first episode seed")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    cfg = load_config(None).override({"backend": "kinematic", "sut": "direct"})
    seeds = list(range(args.seed, args.seed + args.episodes))
    results: dict[str, Any] = {"in_process": _run(cfg, seeds, None)}
    for name, cmd in CLIENTS.items():
        if name == "cpp" and not Path(cmd.split()[0]).is_file():
            print(f"skipping the C++ client: build it with `make cpp` ({cmd.split()[0]})")
            continue
        results[name] = _run(cfg, seeds, SutLink(cmd=cmd))
    ref = results["in_process"]
    expected = ref["summaries"]
    for name, res in results.items():
        if res.pop("summaries") != expected:
            raise SystemExit(f"{name}: the remote summaries differ from the in-process ones")
    out: dict[str, Any] = {
        "episodes": len(seeds),
        "cases": {},
        "encoding": _encoding(),
        "zmq_echo_floor": _zmq_floor(),
    }
    for name, res in results.items():
        res["overhead_us"] = res["tick_median_us"] - ref["tick_median_us"]
        res["speed_vs_in_process"] = ref["episode_wall_s"] / res["episode_wall_s"]
        out["cases"][name] = res
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"lockstep benchmark: {len(seeds)} kinematic `direct` episodes per case ({ref['ticks']} "
          "ticks); reference = the built-in direct SUT in this process")  # fmt: skip
    print(f"{'case':<12}{'tick median':>14}{'tick p99':>12}{'overhead':>12}{'episode':>11}"
          f"{'speed':>9}")  # fmt: skip
    for name, r in out["cases"].items():
        print(
            f"{name:<12}{r['tick_median_us']:>11.1f} µs{r['tick_p99_us']:>9.1f} µs"
            f"{r['overhead_us']:>9.1f} µs{r['episode_wall_s']:>9.3f} s"
            f"{100 * r['speed_vs_in_process']:>8.0f}%"
        )
    floor = out["zmq_echo_floor"]
    print(
        f"transport floor (plain pyzmq echo of 1.7 kB, same machine now): median "
        f"{floor['rtt_median_us']:.1f} µs, p99 {floor['rtt_p99_us']:.1f} µs"
    )
    print("frame encoding (µs, lower is better):")
    for key, value in out["encoding"].items():
        print(f"  {key:<42}{value:>10.1f}")


if __name__ == "__main__":
    main()
