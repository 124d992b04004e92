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
from machine import python_loop_s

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


class _Case:
    """One way of driving the episodes: in process (``link`` None) or over a lockstep link."""

    def __init__(self, link: SutLink | None) -> None:
        self.sut = RemoteSut(link) if link is not None else None
        if self.sut is not None:
            self.sut.prepare()  # launch and connect outside the timed episodes
        self.ticks: list[float] = []
        self.walls: list[float] = []
        self.summaries: list[dict[str, Any]] = []

    def episode(self, cfg: Any, seed: int) -> None:
        ticks, wall, summary = _episode(cfg, seed, self.sut)
        self.ticks += ticks
        self.walls.append(wall)
        self.summaries.append(summary)

    def result(self) -> dict[str, Any]:
        arr = np.array(self.ticks) * 1e6
        return {
            "tick_median_us": float(np.median(arr)),
            "tick_p99_us": float(np.percentile(arr, 99)),
            "episode_wall_s": float(statistics.mean(self.walls)),
            "ticks": len(self.ticks),
        }

    def close(self) -> None:
        if self.sut is not None:
            self.sut.close()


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


class _Echo:
    """A plain pyzmq echo process: its round trip is the transport floor of the machine now."""

    def __init__(self) -> None:
        import subprocess

        import zmq

        self._zmq = zmq
        self._ctx = zmq.Context()
        self._sock = self._ctx.socket(zmq.ROUTER)
        self._sock.bind("tcp://127.0.0.1:*")
        endpoint = self._sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self._proc = subprocess.Popen([sys.executable, "-c", _ECHO, endpoint])
        self._ident, _ = self._sock.recv_multipart()
        self.rtts: list[float] = []

    def measure(self, n: int, size: int = 1700) -> None:
        """``n`` round trips of a ``size``-byte frame."""
        payload = b"x" * size
        for _ in range(n):
            t0 = time.perf_counter()
            self._sock.send_multipart([self._ident, payload])
            self._sock.recv_multipart()
            self.rtts.append(time.perf_counter() - t0)

    def result(self) -> dict[str, float]:
        arr = np.array(self.rtts) * 1e6
        return {"rtt_median_us": float(np.median(arr)), "rtt_p99_us": float(np.percentile(arr, 99))}

    def close(self) -> None:
        self._sock.send_multipart([self._ident, b"bye"])
        self._proc.wait(10)
        self._sock.close(0)
        self._ctx.term()


def main() -> None:
    """Run the cases, interleaved episode by episode, and print a table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes per case")
    parser.add_argument("--seed", type=int, default=1, help="first episode seed")
    parser.add_argument(
        "--spin-us", type=float, default=1e6 * SutLink.spin_s,
        help="SutLink.spin_s of the remote cases, µs (a C++ case without spin is run beside)",
    )  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    cfg = load_config(None).override({"backend": "kinematic", "sut": "direct"})
    seeds = list(range(args.seed, args.seed + args.episodes))
    spin_s = args.spin_us / 1e6
    links: dict[str, SutLink | None] = {"in_process": None}
    for name, cmd in CLIENTS.items():
        if name == "cpp" and not Path(cmd.split()[0]).is_file():
            print(f"skipping the C++ client: build it with `make cpp` ({cmd.split()[0]})")
            continue
        links[name] = SutLink(cmd=cmd, spin_s=spin_s)
        if name == "cpp" and spin_s > 0:
            links["cpp_no_spin"] = SutLink(cmd=cmd, spin_s=0.0)
    speed_before = python_loop_s()
    cases = {name: _Case(link) for name, link in links.items()}
    echo = _Echo()
    try:  # every case runs each seed in turn, so a change of the machine's speed hits them all
        for seed in seeds:
            for case in cases.values():
                case.episode(cfg, seed)
            echo.measure(300)
    finally:
        for case in cases.values():
            case.close()
        echo.close()
    expected = cases["in_process"].summaries
    for name, case in cases.items():
        if case.summaries != expected:
            raise SystemExit(f"{name}: the remote summaries differ from the in-process ones")
    ref = cases["in_process"].result()
    out: dict[str, Any] = {
        "episodes": len(seeds),
        "spin_us": args.spin_us,
        "python_loop_s": [speed_before, python_loop_s()],
        "cases": {},
        "encoding": _encoding(),
        "zmq_echo_floor": echo.result(),
    }
    for name, case in cases.items():
        res = case.result()
        res["overhead_us"] = res["tick_median_us"] - ref["tick_median_us"]
        res["speed_vs_in_process"] = ref["episode_wall_s"] / res["episode_wall_s"]
        out["cases"][name] = res
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"lockstep benchmark: {len(seeds)} kinematic `direct` episodes per case ({ref['ticks']} "
          "ticks), interleaved; reference = the built-in direct SUT in this process; remote "
          f"cases spin {args.spin_us:g} µs before sleeping")  # fmt: skip
    print(f"{'case':<13}{'tick median':>14}{'tick p99':>12}{'overhead':>12}{'episode':>11}"
          f"{'speed':>9}")  # fmt: skip
    for name, r in out["cases"].items():
        print(
            f"{name:<13}{r['tick_median_us']:>11.1f} µs{r['tick_p99_us']:>9.1f} µs"
            f"{r['overhead_us']:>9.1f} µs{r['episode_wall_s']:>9.3f} s"
            f"{100 * r['speed_vs_in_process']:>8.0f}%"
        )
    floor = out["zmq_echo_floor"]
    print(
        f"transport floor (plain pyzmq echo of 1.7 kB, sleeping in recv, interleaved): median "
        f"{floor['rtt_median_us']:.1f} µs, p99 {floor['rtt_p99_us']:.1f} µs"
    )
    before, after = out["python_loop_s"]
    print(f"speed: 10^7 Python additions in {before:.2f} s before, {after:.2f} s after")
    print("frame encoding (µs, lower is better):")
    for key, value in out["encoding"].items():
        print(f"  {key:<42}{value:>10.1f}")


if __name__ == "__main__":
    main()
