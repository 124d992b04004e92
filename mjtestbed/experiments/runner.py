"""Run independent seeded tasks on a local process pool or Ray, saving each one as it finishes.

A *task* is a picklable module-level function ``fn(params: dict, seed: int) -> dict`` applied to
one :class:`Task`. Seeds come from a ``numpy.random.SeedSequence`` tree
(:func:`task_seed`), so a task's result depends only on its params and its node in the tree,
never on the worker count, the backend or the completion order. Every finished task is appended
to a JSON-lines file with ``fsync`` before the next one is collected: an interrupted sweep keeps
everything that finished, and ``resume=True`` runs only what is missing.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import logging
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from mjtestbed.errors import ConfigError

log = logging.getLogger(__name__)

TaskFn = Callable[[dict[str, Any], int], dict[str, Any]]
"""A task function: ``(params, seed) -> JSON-serialisable dict``; module level, so it pickles."""

BACKENDS = ("local", "ray")
EPISODES_FILE = "episodes.jsonl"
_SEED_MASK = (1 << 53) - 1  # JSON-safe integers (IEEE doubles hold 53 bits exactly)


@dataclass(frozen=True)
class Task:
    """One unit of work.

    Attributes:
        key: unique, stable name of the task inside its sweep (``"contested/0007"``); the
            resume key.
        params: JSON-serialisable parameters passed to the task function.
        seed: the task's seed (see :func:`task_seed`).
    """

    key: str
    params: dict[str, Any]
    seed: int

    @property
    def fingerprint(self) -> str:
        """SHA-256 (first 16 hex digits) of the canonical JSON of params and seed."""
        blob = json.dumps({"params": self.params, "seed": self.seed}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def task_seed(root_seed: int, *path: int) -> int:
    """The seed at node ``path`` of the ``SeedSequence`` tree rooted at ``root_seed``.

    ``task_seed(s, i)`` equals the state of ``SeedSequence(s).spawn(i + 1)[i]``, and deeper paths
    follow ``spawn`` recursively, so a node's seed does not depend on how many siblings exist.

    Args:
        root_seed: the experiment's root seed (>= 0).
        *path: child indices from the root (each >= 0).

    Returns:
        A non-negative integer below 2**53 (exact in JSON).

    Raises:
        ConfigError: if the seed or an index is negative.
    """
    if root_seed < 0:
        raise ConfigError(f"seed={root_seed} is below 0")
    if any(i < 0 for i in path):
        raise ConfigError(f"seed tree path {path} has a negative index")
    ss = np.random.SeedSequence(int(root_seed), spawn_key=tuple(int(i) for i in path))
    words = ss.generate_state(2, np.uint32)
    return ((int(words[0]) << 32) | int(words[1])) & _SEED_MASK


class EpisodeStore:
    """Append-only JSON-lines store of finished tasks (one record a line, fsync'd).

    A record is ``{"key", "fingerprint", "seed", "params", "result", "wall_s"}``. A torn last
    line (the process died mid-write) is ignored on load and overwritten by the next append.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)

    def load(self) -> dict[str, dict[str, Any]]:
        """Records by key (the last record of a key wins); an absent file gives ``{}``."""
        records: dict[str, dict[str, Any]] = {}
        if not self.path.is_file():
            return records
        with self.path.open("rb") as fh:
            data = fh.read()
        lines = data.split(b"\n")
        for i, line in enumerate(lines):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                if i == len(lines) - 1:  # torn final line from an interrupted write
                    log.warning("ignoring a torn last line in %s", self.path)
                    continue
                raise ConfigError(f"{self.path}: line {i + 1} is not valid JSON") from None
            records[rec["key"]] = rec
        return records

    def _truncate_torn_tail(self) -> None:
        if not self.path.is_file():
            return
        with self.path.open("rb+") as fh:
            data = fh.read()
            if data and not data.endswith(b"\n"):
                fh.truncate(data.rfind(b"\n") + 1)

    def open(self) -> None:
        """Prepare for appending (drops a torn last line)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._truncate_torn_tail()
        self._fh = self.path.open("ab")

    def append(self, record: dict[str, Any]) -> None:
        """Write one record and flush it to disk before returning."""
        self._fh.write(json.dumps(record, sort_keys=True).encode() + b"\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file if it is open."""
        fh = getattr(self, "_fh", None)
        if fh is not None:
            fh.close()
            self._fh = None


def default_workers() -> int:
    """The number of CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _ignore_sigint() -> None:
    # Workers leave Ctrl-C to the parent, which saves what finished and stops the pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call(fn: TaskFn, params: dict[str, Any], seed: int) -> tuple[dict[str, Any], float]:
    t0 = time.perf_counter()
    result = fn(params, seed)
    return result, time.perf_counter() - t0


def _check_unique(tasks: Sequence[Task]) -> None:
    seen: set[str] = set()
    for t in tasks:
        if t.key in seen:
            raise ConfigError(f"task key {t.key!r} appears twice; keys must be unique")
        seen.add(t.key)


def run_tasks(
    fn: TaskFn,
    tasks: Iterable[Task],
    *,
    out_dir: Path | str | None = None,
    resume: bool = False,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    description: str = "episodes",
    limit: int | None = None,
) -> list[dict[str, Any] | None]:
    """Run every task and return the results in task order.

    Args:
        fn: the task function (module level, picklable).
        tasks: the tasks; keys must be unique.
        out_dir: folder holding ``episodes.jsonl``; None keeps results in memory only.
        resume: reuse the records already in ``out_dir`` and run only the missing tasks.
            Without it, an ``out_dir`` that already holds records is an error (nothing finished
            is ever overwritten).
        workers: worker processes (default: the CPUs available). 1 runs in this process.
        backend: ``"local"`` (process pool) or ``"ray"``.
        ray_address: Ray cluster address; default ``$RAY_ADDRESS``, else a local Ray.
        progress: show a progress bar on stderr.
        description: label of the progress bar.
        limit: run at most this many of the missing tasks, then stop (for partial runs); the
            results of tasks not run are None.

    Returns:
        One result dict per task, in the order of ``tasks`` (None only for tasks skipped by
        ``limit``).

    Raises:
        ConfigError: on a bad backend or worker count, an ``out_dir`` holding records without
            ``resume``, or a stored record whose params or seed differ from its task's.
        KeyboardInterrupt: re-raised after the finished tasks are saved and the workers stopped.
    """
    tasks = list(tasks)
    _check_unique(tasks)
    if backend not in BACKENDS:
        raise ConfigError(f"backend={backend!r} is not one of {BACKENDS}")
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise ConfigError(f"workers={workers} is below 1")

    results: dict[str, dict[str, Any]] = {}
    store = EpisodeStore(Path(out_dir) / EPISODES_FILE) if out_dir is not None else None
    if store is not None:
        existing = store.load()
        if existing and not resume:
            raise ConfigError(
                f"{store.path} already holds {len(existing)} finished episode(s); pass --resume "
                "to finish that run, or choose another --out"
            )
        by_key = {t.key: t for t in tasks}
        for key, rec in existing.items():
            task = by_key.get(key)
            if task is None:
                continue
            if rec.get("fingerprint") != task.fingerprint:
                raise ConfigError(
                    f"{store.path}: episode {key!r} was run with other params or seed "
                    f"(fingerprint {rec.get('fingerprint')} != {task.fingerprint}); the config "
                    "changed, so use a fresh --out"
                )
            results[key] = rec["result"]
    pending = [t for t in tasks if t.key not in results]
    if limit is not None:
        pending = pending[: max(0, limit)]

    def finish(task: Task, result: dict[str, Any], wall_s: float) -> None:
        results[task.key] = result
        if store is not None:
            store.append(
                {
                    "key": task.key,
                    "fingerprint": task.fingerprint,
                    "seed": task.seed,
                    "params": task.params,
                    "result": result,
                    "wall_s": round(wall_s, 4),
                }
            )

    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        disable=not progress,
        transient=False,
    )
    if store is not None:
        store.open()
    try:
        with bar:
            bar_id = bar.add_task(description, total=len(tasks), completed=len(results))
            if not pending:
                pass
            elif backend == "ray":
                _run_ray(fn, pending, workers, ray_address, finish, lambda: bar.advance(bar_id))
            elif workers == 1 or len(pending) == 1:
                for task in pending:
                    finish(task, *_call(fn, task.params, task.seed))
                    bar.advance(bar_id)
            else:
                _run_pool(fn, pending, workers, finish, lambda: bar.advance(bar_id))
    finally:
        if store is not None:
            store.close()
    return [results.get(t.key) for t in tasks]


def _run_pool(
    fn: TaskFn,
    pending: list[Task],
    workers: int,
    finish: Callable[[Task, dict[str, Any], float], None],
    tick: Callable[[], None],
) -> None:
    # forkserver: MuJoCo, OpenMP and threads do not survive fork() reliably.
    ctx = multiprocessing.get_context("forkserver")
    pool = cf.ProcessPoolExecutor(
        max_workers=min(workers, len(pending)), mp_context=ctx, initializer=_ignore_sigint
    )
    futures = {pool.submit(_call, fn, t.params, t.seed): t for t in pending}
    try:
        for fut in cf.as_completed(futures):
            result, wall_s = fut.result()
            finish(futures[fut], result, wall_s)
            tick()
    except BaseException:
        # Ctrl-C or a failing task: keep what finished (already on disk), stop the rest now.
        for fut in futures:
            fut.cancel()
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_ray(
    fn: TaskFn,
    pending: list[Task],
    workers: int,
    ray_address: str | None,
    finish: Callable[[Task, dict[str, Any], float], None],
    tick: Callable[[], None],
) -> None:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - ray is an optional extra
        raise ConfigError("backend='ray' needs Ray: pip install 'mjtestbed[ray]'") from exc
    address = ray_address or os.environ.get("RAY_ADDRESS") or None
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(_call)
    refs = {remote.remote(fn, t.params, t.seed): t for t in pending}
    try:
        waiting = list(refs)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            for ref in done:
                result, wall_s = ray.get(ref)
                finish(refs[ref], result, wall_s)
                tick()
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def ordered_records(out_dir: Path | str) -> list[dict[str, Any]]:
    """The records of ``out_dir/episodes.jsonl`` sorted by key (for inspection and reports)."""
    recs = EpisodeStore(Path(out_dir) / EPISODES_FILE).load()
    return [recs[k] for k in sorted(recs)]
