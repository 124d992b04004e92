"""Chaos benchmark: hundreds of faults against the real CLI, tallied as docs/reliability.md shows.

Each *cycle* runs a small kinematic Experiment B (tests/chaos/chaos_b.toml) on 2 workers, hits
it once at a seeded moment (SIGKILL, SIGTERM or SIGINT to the parent, a worker or the
forkserver), then corrupts ``episodes.jsonl`` three ways (a torn last line, a bit flip in a
record, a repeated record) and resumes on 1 or 2 workers. *SUT runs* launch the Python
reference SUT per worker and kill SUT processes every few hundred milliseconds while the
sweep goes on. Optional: a local Ray run killed with SIGKILL, a run on a full tmpfs (root).

After every fault it counts: processes of the run left alive (tree walk and marker search),
finished episodes lost (on disk before the fault, missing or changed after the resume),
episodes stored twice, and whether the resumed outputs are byte-identical to an uninterrupted
run. It prints a table per fault kind and, as the reference, the cost of a plain run.

    .venv/bin/python benchmarks/chaos.py --seed 1 --cycles 25 --sut-runs 2
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "chaos"))

from harness import (
    SUT_CLIENT,
    Fault,
    Run,
    b_args,
    cli_env,
    count_lines,
    hit,
    kill_leftovers,
    mjt_argv,
    results_by_key,
    same_outputs,
    stored_keys,
)

TARGETS = ("parent", "worker", "forkserver")


class Tally:
    """Counts per fault kind."""

    def __init__(self) -> None:
        self.rows: dict[str, dict[str, int]] = defaultdict(
            lambda: {"faults": 0, "runs": 0, "lost": 0, "twice": 0, "orphans": 0, "differ": 0}
        )
        self.cleanup_ms: list[float] = []

    def add(self, kind: str, **counts: int) -> None:
        row = self.rows[kind]
        for k, v in counts.items():
            row[k] += v

    def print(self) -> None:
        head = "| fault | faults | runs | lost episodes | stored twice | orphans | resume differs |"
        print(head)
        print("|---|---:|---:|---:|---:|---:|---:|")
        total = defaultdict(int)
        for kind, r in sorted(self.rows.items()):
            print(
                f"| {kind} | {r['faults']} | {r['runs']} | {r['lost']} | {r['twice']} | "
                f"{r['orphans']} | {r['differ']} |"
            )
            for k, v in r.items():
                total[k] += v
        print(
            f"| **all** | **{total['faults']}** | **{total['runs']}** | **{total['lost']}** | "
            f"**{total['twice']}** | **{total['orphans']}** | **{total['differ']}** |"
        )


def observe(run: Run, tally: Tally) -> tuple[int, str, int]:
    """Wait for a run; exit status, stderr and how many of its processes outlived it."""
    code, _, err = run.wait(600)
    t0 = time.monotonic()
    left = run.leftovers(grace_s=15)
    tally.cleanup_ms.append((time.monotonic() - t0) * 1000)
    kill_leftovers(left)
    return code, err, len(left)


def corrupt(store: Path, rng: random.Random) -> int:
    """Torn last line, a bit flip and a repeated record; returns the faults injected."""
    lines = store.read_bytes().split(b"\n")
    if lines and lines[-1] == b"":
        lines = lines[:-1]
    if len(lines) < 3:
        return 0
    i = rng.randrange(len(lines) - 1)
    flipped = lines[i].replace(b'"ticks": ', b'"ticks": 9', 1)
    n = 0
    if flipped != lines[i]:
        lines[i] = flipped
        n += 1
    j = rng.randrange(len(lines) - 1)
    lines.insert(j + 1, lines[j])
    n += 1
    lines[-1] = lines[-1][: rng.randrange(1, max(2, len(lines[-1]) - 1))]
    store.write_bytes(b"\n".join(lines))
    return n + 1


def cycle(i: int, fault: Fault, ref: Path, work: Path, tally: Tally, rng: random.Random) -> float:
    out = work / f"cycle{i:03d}"
    t0 = time.perf_counter()
    run = Run(mjt_argv(*b_args(out)), cli_env(uuid.uuid4().hex)).start()
    hit(run, fault, out)
    _, _, orphans = observe(run, tally)
    kind = f"{fault.sig} {fault.target}"
    before = (
        {k: v for k, v in results_by_key(out).items()} if (out / "episodes.jsonl").exists() else {}
    )
    keys = stored_keys(out)
    tally.add(kind, faults=1, runs=1, orphans=orphans, twice=len(keys) - len(set(keys)))
    injected = corrupt(out / "episodes.jsonl", rng) if before else 0
    resume = Run(
        mjt_argv(*b_args(out, "--resume", workers=rng.choice((1, 2)))), cli_env(uuid.uuid4().hex)
    ).start()
    code, err, orphans = observe(resume, tally)
    after = results_by_key(out)
    keys = stored_keys(out)
    ref_results = results_by_key(ref)
    lost = sum(1 for k, v in before.items() if v == ref_results.get(k) and after.get(k) != v)
    differ = int(code != 0 or same_outputs(out, ref) != [] or sorted(keys) != sorted(ref_results))
    if code != 0:
        print(f"  resume failed ({code}): {err.strip()[-300:]}", file=sys.stderr)
    tally.add(kind, runs=1, orphans=orphans, lost=lost, twice=len(keys) - len(set(keys)))
    tally.add(kind, differ=differ)
    if injected:
        tally.add("corrupt records (torn, flipped, repeated)", faults=injected, differ=differ)
    shutil.rmtree(out, ignore_errors=True)
    return time.perf_counter() - t0


def sut_run(i: int, ref: Path, work: Path, tally: Tally, rng: random.Random, runs: int) -> None:
    out = work / f"sut{i:02d}"
    sut = f"--sut-cmd={sys.executable} {SUT_CLIENT} {{endpoint}}"
    run = Run(mjt_argv(*b_args(out, sut, "--runs", str(runs))), cli_env(uuid.uuid4().hex)).start()
    kills = 0
    while run.proc.poll() is None:
        time.sleep(rng.uniform(0.05, 0.3))
        if count_lines(out / "episodes.jsonl") < 1:
            continue
        if hit(run, Fault("sut", "SIGKILL", 0, 0.0), out, timeout=1) is not None:
            kills += 1
    code, _, orphans = observe(run, tally)
    got, want = results_by_key(out), results_by_key(ref)
    keys = stored_keys(out)
    faulted = [k for k in got if got[k] != want.get(k)]
    wrong = [k for k in faulted if got[k].get("outcome") != "SUT_FAULT"]
    missing = len(set(want) - set(got))
    tally.add(
        "SIGKILL sut (run goes on)", faults=kills, runs=1, orphans=orphans,
        twice=len(keys) - len(set(keys)), lost=missing + len(wrong), differ=int(code != 0),
    )  # fmt: skip
    print(f"  sut run {i}: {kills} SUT kills, {len(faulted)} SUT_FAULT episodes", file=sys.stderr)


def ray_cycle(ref: Path, work: Path, tally: Tally) -> None:
    out = work / "ray"
    run = Run(mjt_argv(*b_args(out, "--backend", "ray")), cli_env(uuid.uuid4().hex)).start()
    hit(run, Fault("parent", "SIGKILL", 1, 0.05), out, timeout=300)
    _, _, orphans = observe(run, tally)
    resume = Run(mjt_argv(*b_args(out, "--resume", workers=1)), cli_env(uuid.uuid4().hex)).start()
    code, _, orphans2 = observe(resume, tally)
    differ = int(code != 0 or same_outputs(out, ref) != [])
    tally.add(
        "SIGKILL parent, local Ray", faults=1, runs=2, orphans=orphans + orphans2, differ=differ
    )


def disk_cycle(ref: Path, work: Path, tally: Tally) -> None:
    disk = work / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=12k", "tmpfs", str(disk)],
                      capture_output=True, check=False).returncode != 0:  # fmt: skip
        print("  (no tmpfs mount here: disk-full cycle skipped)", file=sys.stderr)
        return
    try:
        out = disk / "run"
        run = Run(mjt_argv(*b_args(out)), cli_env(uuid.uuid4().hex)).start()
        code, _, orphans = observe(run, tally)
        before = results_by_key(out)
        subprocess.run(["mount", "-o", "remount,size=8m", str(disk)], check=True)
        resume = Run(mjt_argv(*b_args(out, "--resume")), cli_env(uuid.uuid4().hex)).start()
        code2, _, orphans2 = observe(resume, tally)
        after = results_by_key(out)
        lost = sum(1 for k, v in before.items() if after.get(k) != v)
        differ = int(code != 74 or code2 != 0 or same_outputs(out, ref) != [])
        tally.add("disk full (tmpfs)", faults=1, runs=2, orphans=orphans + orphans2, lost=lost,
                  differ=differ)  # fmt: skip
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1, help="Seed of the fault schedule.")
    ap.add_argument("--cycles", type=int, default=25, help="Process-fault cycles (4 faults each).")
    ap.add_argument("--sut-runs", type=int, default=2, help="Runs with SUT processes killed.")
    ap.add_argument("--sut-episodes", type=int, default=12, help="Runs per condition, SUT runs.")
    ap.add_argument("--ray", action="store_true", help="Also kill a run on a local Ray.")
    ap.add_argument("--json", type=Path, help="Also write the tally to this JSON file.")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    tally = Tally()
    with tempfile.TemporaryDirectory(prefix="mjtestbed-chaos-") as tmp:
        work = Path(tmp)
        t0 = time.perf_counter()
        ref = work / "reference"
        code, err, _ = observe(Run(mjt_argv(*b_args(ref)), cli_env("ref")).start(), tally)
        assert code == 0, err
        plain_s = time.perf_counter() - t0
        print(f"reference run: {plain_s:.1f} s, {count_lines(ref / 'episodes.jsonl')} episodes",
              file=sys.stderr)  # fmt: skip
        sched = [
            Fault(rng.choice(TARGETS), rng.choice(("SIGKILL", "SIGTERM", "SIGINT")),
                  rng.randint(1, 6), round(rng.uniform(0, 0.3), 3))
            for _ in range(args.cycles)
        ]  # fmt: skip
        cycle_s = []
        for i, fault in enumerate(sched):
            cycle_s.append(cycle(i, fault, ref, work, tally, rng))
            print(f"cycle {i + 1}/{len(sched)}: {fault.label()} ({cycle_s[-1]:.1f} s)",
                  file=sys.stderr)  # fmt: skip
        if args.sut_runs:
            sut_ref = work / "sut-reference"
            sut = f"--sut-cmd={sys.executable} {SUT_CLIENT} {{endpoint}}"
            r = Run(mjt_argv(*b_args(sut_ref, sut, "--runs", str(args.sut_episodes))),
                    cli_env("sutref")).start()  # fmt: skip
            code, err, _ = observe(r, tally)
            assert code == 0, err
            for i in range(args.sut_runs):
                sut_run(i, sut_ref, work, tally, rng, args.sut_episodes)
        disk_cycle(ref, work, tally)
        if args.ray:
            ray_cycle(ref, work, tally)
    tally.print()
    print()
    print(f"plain reference run (8 episodes, 2 workers): {plain_s:.1f} s")
    if cycle_s:
        med = statistics.median(cycle_s)
        print(f"fault cycle (faulted run + corrupt + resume): median {med:.1f} s "
              f"= {med / plain_s:.2f} x the plain run")  # fmt: skip
    cl = sorted(tally.cleanup_ms)
    print(f"time from a run's end to its last process gone: median {statistics.median(cl):.0f} ms,"
          f" max {cl[-1]:.0f} ms over {len(cl)} runs")  # fmt: skip
    if args.json:
        figures = {"rows": tally.rows, "plain_s": plain_s, "cycle_s": cycle_s, "cleanup_ms": cl}
        args.json.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
