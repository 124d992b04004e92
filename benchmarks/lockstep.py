"""Lockstep SUT benchmark: the price of driving an episode from another process, as a ratio.

Run: ``.venv/bin/python benchmarks/lockstep.py [--episodes N] [--sut-cmd "CMD {endpoint}"]
[--busy 2] [--json]``.

The plain reference, in the same process: the built-in ``direct`` SUT on the kinematic backend.
The same episodes (same config and seeds) are then driven over ZeroMQ (``tcp://127.0.0.1``, the
testbed's ROUTER and the client's DEALER) by the C++ and the Python reference clients (with the
adaptive spin, a fixed spin and no spin), the ``serve`` adapter and any ``--sut-cmd``. Printed:

- **the echo floor**: the median of ``--echo-trips`` (10^4) round trips on the same sockets (the
  testbed's own ROUTER, connected like a SUT) to a bare echo client, C (built here with ``cc``
  when libzmq is installed) and Python (pyzmq), that answers each observation-sized message
  with a command-sized one and does nothing else; sleeping in ``recv`` and spinning first;
- per tick: the median and p99 wall time of ``kernel.step()``; the lockstep **overhead** is the
  remote median minus the in-process median, and its **ratio** to the echo floor of the same
  language, measured in the same run (goals: C++ <= 2x, Python <= 3x);
- per episode: the wall time, and its speed as a share of the in-process speed (goal: >= 60 %);
- the machine: cores, load average before and after, and the speed of a Python loop;
- frame encoding: encode + decode of one observation and one command, JSON (what the protocol
  uses) against MessagePack, on the testbed side and on a plain-Python client's side.

Cases and echo trips run interleaved, episode by episode, so a change of the machine's speed
hits them all alike. ``--busy N`` runs N busy loops beside the benchmark (a loaded machine).
Every summary of the reference clients is checked equal to the in-process one (the benchmark
refuses to print figures of runs that diverged); a ``--sut-cmd`` SUT is only timed.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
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
from mjtestbed.sut.spin import usable_cores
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

    def __init__(self, link: SutLink | None, adaptive_spin: bool = True) -> None:
        self.sut = RemoteSut(link, adaptive_spin=adaptive_spin) if link is not None else None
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
        out = {
            "tick_median_us": float(np.median(arr)),
            "tick_p99_us": float(np.percentile(arr, 99)),
            "episode_wall_s": float(statistics.mean(self.walls)),
            "ticks": len(self.ticks),
        }
        if self.sut is not None:
            out["spins"] = dict(self.sut.spin.stats)
        return out

    def close(self) -> None:
        if self.sut is not None:
            self.sut.close()


def _frames() -> tuple[Any, Any, bytes, dict[str, Any]]:
    """The manifest and state after tick 1, the observation of tick 2 and its command reply."""
    cfg = load_config(None).override({"backend": "kinematic", "sut": "direct"})
    kernel = EnvironmentLogicKernel(cfg, 1)
    kernel.reset()
    kernel.step()
    manifest, state = kernel.manifest, kernel.states["vehicle-0"]
    kernel.close()
    obs = encode_observation(0, 2, 0.2, manifest, state)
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
    return manifest, state, obs, cmd


def _encoding() -> dict[str, float]:
    """Encode + decode of one observation and one command: JSON against MessagePack, µs."""
    import msgpack

    manifest, state, obs, cmd = _frames()
    obs_dict = json.loads(obs)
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


_PY_ECHO = """
import sys, zmq
s = zmq.Context().socket(zmq.DEALER)
s.connect(sys.argv[1])
reply = b" " * int(sys.argv[2])
s.send(b'{"type":"hello","protocol":"mjtestbed-lockstep/1","sut_name":"py_echo"}')
while True:
    if s.recv_multipart()[0].startswith((b'{"type":"shutdown"', b'{"type":"reject"')):
        break
    s.send(reply)
"""

_C_ECHO = r"""
#include <stdlib.h>
#include <string.h>
#include <zmq.h>
int main(int argc, char **argv) {
    void *ctx = zmq_ctx_new(), *s = zmq_socket(ctx, ZMQ_DEALER);
    size_t n = (size_t)atol(argv[2]);
    char *reply = malloc(n);
    const char *hello = "{\"type\":\"hello\",\"protocol\":\"mjtestbed-lockstep/1\","
                        "\"sut_name\":\"c_echo\"}";
    memset(reply, ' ', n);
    zmq_connect(s, argv[1]);
    zmq_send(s, hello, strlen(hello), 0);
    zmq_msg_t m;
    zmq_msg_init(&m);
    for (;;) {
        int more = 0, stop;
        size_t len = sizeof more;
        if (zmq_msg_recv(&m, s, 0) < 0) break;
        stop = zmq_msg_size(&m) >= 9 && (!strncmp(zmq_msg_data(&m), "{\"type\":\"s", 10) ||
                                          !strncmp(zmq_msg_data(&m), "{\"type\":\"r", 10));
        for (zmq_getsockopt(s, ZMQ_RCVMORE, &more, &len); more;
             zmq_getsockopt(s, ZMQ_RCVMORE, &more, &len))
            zmq_msg_recv(&m, s, 0);
        if (stop) break;
        zmq_send(s, reply, n, 0);
    }
    zmq_msg_close(&m);
    zmq_close(s);
    zmq_ctx_term(ctx);
    return 0;
}
"""


def _py_echo(folder: Path) -> str:
    """The command line of the Python echo client (written to ``folder``)."""
    script = folder / "py_echo.py"
    script.write_text(_PY_ECHO)
    return f"{sys.executable} {script}"


def _build_c_echo(folder: Path) -> Path | None:
    """Compile the C echo client (None without ``cc`` or libzmq)."""
    cc = shutil.which("cc")
    if cc is None:
        return None
    src, exe = folder / "echo.c", folder / "c_echo"
    src.write_text(_C_ECHO)
    res = subprocess.run([cc, "-O2", "-o", exe, src, "-lzmq"], capture_output=True, text=True)
    return exe if res.returncode == 0 else None


class _Echo:
    """A bare echo client on a testbed ROUTER of its own, connected as a SUT would be.

    The round trips use the ROUTER socket of a :class:`RemoteSut` (the same socket type,
    options and transport as the lockstep cases) and do no testbed work: send the observation's
    bytes, read the command-sized reply, unparsed.
    """

    def __init__(self, cmd: str, observation: bytes, reply_size: int, spin_s: float) -> None:
        self.sut = RemoteSut(SutLink(cmd=f"{cmd} {{endpoint}} {reply_size}"))
        self.sut.prepare()  # its hello
        self._sock, self._peer = self.sut._sock, self.sut._peer  # the link's own socket
        self._payload, self._spin_s = observation, spin_s
        self.rtts: dict[str, list[float]] = {"sleep": [], "spin": []}

    def _trip(self, spin: bool) -> float:
        import zmq

        sock = self._sock
        t0 = time.perf_counter()
        sock.send_multipart([self._peer, self._payload])
        if spin:  # poll without sleeping first, as a lockstep wait does
            until = time.monotonic() + self._spin_s
            while time.monotonic() < until:
                try:
                    sock.recv_multipart(zmq.NOBLOCK, copy=False)
                    return time.perf_counter() - t0
                except zmq.Again:
                    pass
        sock.recv_multipart(copy=False)
        return time.perf_counter() - t0

    def measure(self, n: int) -> None:
        """``n`` round trips sleeping in ``recv`` and ``n`` spinning first, alternated."""
        for _ in range(n):
            self.rtts["sleep"].append(self._trip(False))
            self.rtts["spin"].append(self._trip(True))

    def result(self) -> dict[str, float]:
        out: dict[str, float] = {"trips": len(self.rtts["sleep"])}
        for mode, values in self.rtts.items():
            arr = np.array(values) * 1e6
            out[f"{mode}_median_us"] = float(np.median(arr))
            out[f"{mode}_p99_us"] = float(np.percentile(arr, 99))
        return out

    def close(self) -> None:
        self.sut.close()


def _busy_loops(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def _machine() -> dict[str, Any]:
    return {"load_avg": [round(v, 2) for v in os.getloadavg()], "python_loop_s": python_loop_s()}


def _language(name: str) -> str | None:
    return "c" if name.startswith("cpp") else "python" if name.startswith("python") else None


def main() -> None:
    """Run the cases, interleaved episode by episode, and print a table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes per case")
    parser.add_argument("--seed", type=int, default=1, help="first episode seed")
    parser.add_argument(
        "--spin-us", type=float, default=1e6 * SutLink.spin_s,
        help="SutLink.spin_s of the remote cases, µs (cases without spin run beside)",
    )  # fmt: skip
    parser.add_argument(
        "--sut-cmd", action="append", default=[], metavar="CMD",
        help='also time this SUT ("COMMAND {endpoint}", repeatable; its results are not compared)',
    )  # fmt: skip
    parser.add_argument(
        "--clients", default="cpp,python,serve",
        help="reference clients to run, comma-separated (cpp, python, serve; '' for none)",
    )  # fmt: skip
    parser.add_argument("--echo-trips", type=int, default=10_000, help="echo round trips")
    parser.add_argument("--busy", type=int, default=0, help="busy loops to run beside (load)")
    parser.add_argument("--no-encoding", action="store_true", help="skip the encoding figures")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    cfg = load_config(None).override({"backend": "kinematic", "sut": "direct"})
    seeds = list(range(args.seed, args.seed + args.episodes))
    spin_s = args.spin_us / 1e6
    # name -> (link, adaptive spin, compared with in-process)
    plan: dict[str, tuple[SutLink | None, bool, bool]] = {"in_process": (None, True, True)}
    for name in filter(None, args.clients.split(",")):
        cmd = CLIENTS[name]
        if name == "cpp" and not Path(cmd.split()[0]).is_file():
            print(f"skipping the C++ client: build it with `make cpp` ({cmd.split()[0]})")
            continue
        plan[name] = (SutLink(cmd=cmd, spin_s=spin_s), True, True)
        if name in ("cpp", "python") and spin_s > 0:
            plan[f"{name}_fixed_spin"] = (SutLink(cmd=cmd, spin_s=spin_s), False, True)
            plan[f"{name}_no_spin"] = (SutLink(cmd=cmd, spin_s=0.0), True, True)
    for i, cmd in enumerate(args.sut_cmd):
        plan[f"sut_cmd_{i + 1}"] = (SutLink(cmd=cmd, spin_s=spin_s), True, False)
    _, _, observation, command = _frames()
    reply_size = len(json.dumps(command, separators=(",", ":")).encode())
    busy = _busy_loops(args.busy)
    tmp = tempfile.TemporaryDirectory()
    cases: dict[str, _Case] = {}
    echoes: dict[str, _Echo] = {}
    try:
        before = _machine()
        c_echo = _build_c_echo(Path(tmp.name))
        if c_echo is not None:
            echoes["c"] = _Echo(str(c_echo), observation, reply_size, spin_s)
        echoes["python"] = _Echo(_py_echo(Path(tmp.name)), observation, reply_size, spin_s)
        cases = {name: _Case(link, adaptive) for name, (link, adaptive, _) in plan.items()}
        per_seed = max(1, args.echo_trips // len(seeds))
        # every case runs each seed in turn, so a change of the machine's speed hits them all
        for seed in seeds:
            for case in cases.values():
                case.episode(cfg, seed)
            for echo in echoes.values():
                echo.measure(per_seed)
        after = _machine()
    finally:
        for case in cases.values():
            case.close()
        for echo in echoes.values():
            echo.close()
        for proc in busy:
            proc.kill()
            proc.wait()
        tmp.cleanup()
    expected = cases["in_process"].summaries
    for name, case in cases.items():
        if plan[name][2] and case.summaries != expected:
            raise SystemExit(f"{name}: the remote summaries differ from the in-process ones")
    ref = cases["in_process"].result()
    out: dict[str, Any] = {
        "episodes": len(seeds),
        "spin_us": args.spin_us,
        "cores": usable_cores(),
        "busy_loops": args.busy,
        "machine_before": before,
        "machine_after": after,
        "echo_floor": {lang: echo.result() for lang, echo in echoes.items()},
        "cases": {},
    }
    for name, case in cases.items():
        res = case.result()
        res["overhead_us"] = res["tick_median_us"] - ref["tick_median_us"]
        res["speed_vs_in_process"] = ref["episode_wall_s"] / res["episode_wall_s"]
        lang = _language(name)
        floor = out["echo_floor"].get(lang or "", out["echo_floor"].get("python"))
        if name != "in_process" and floor is not None:
            res["floor_language"] = lang if lang in out["echo_floor"] else "python"
            res["overhead_per_floor"] = res["overhead_us"] / floor["sleep_median_us"]
        out["cases"][name] = res
    if not args.no_encoding:
        out["encoding"] = _encoding()
    if args.json:
        print(json.dumps(out, indent=2))
        return
    _print(out, ref, args)


def _print(out: dict[str, Any], ref: dict[str, Any], args: Any) -> None:
    print(
          f"lockstep benchmark: {out['episodes']} kinematic `direct` episodes per case "
          f"({ref['ticks']} ticks), interleaved; reference = the built-in direct SUT in this "
          f"process; remote cases spin up to {args.spin_us:g} µs (adaptive unless named)"
    )  # fmt: skip
    b, a = out["machine_before"], out["machine_after"]
    print(f"machine: {out['cores']} cores, {out['busy_loops']} busy loops beside, load average "
          f"{b['load_avg']} before, {a['load_avg']} after; 10^7 Python additions in "
          f"{b['python_loop_s']:.2f} s before, {a['python_loop_s']:.2f} s after")  # fmt: skip
    for lang, f in out["echo_floor"].items():
        print(f"echo floor ({lang} client, {f['trips']:.0f} round trips of "
              f"{len(_frames()[2])} B out, command-sized back, same ROUTER): median "
              f"{f['sleep_median_us']:.1f} µs sleeping in recv (p99 {f['sleep_p99_us']:.1f}), "
              f"{f['spin_median_us']:.1f} µs spinning first")  # fmt: skip
    print(f"{'case':<18}{'tick median':>14}{'tick p99':>12}{'overhead':>12}{'/floor':>9}"
          f"{'episode':>11}{'speed':>8}  spins caught/missed/skipped")  # fmt: skip
    for name, r in out["cases"].items():
        ratio = f"{r['overhead_per_floor']:.2f}x" if "overhead_per_floor" in r else "-"
        sp = r.get("spins")
        spins = (f"{sp['caught']}/{sp['missed']}/{sp['skipped_load'] + sp['skipped_backoff']}"
                 if sp else "")  # fmt: skip
        print(
            f"{name:<18}{r['tick_median_us']:>11.1f} µs{r['tick_p99_us']:>9.1f} µs"
            f"{r['overhead_us']:>9.1f} µs{ratio:>9}{r['episode_wall_s']:>9.3f} s"
            f"{100 * r['speed_vs_in_process']:>7.0f}%  {spins}"
        )
    print("ratio = overhead / the echo floor (sleeping) of the same language (python for serve "
          "and --sut-cmd); goals: C++ <= 2x, Python <= 3x, speed >= 60 %")  # fmt: skip
    if "encoding" in out:
        print("frame encoding (µs, lower is better):")
        for key, value in out["encoding"].items():
            print(f"  {key:<42}{value:>10.1f}")


if __name__ == "__main__":
    main()
