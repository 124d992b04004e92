"""Run independent seeded tasks on a local process pool or Ray, saving each one as it finishes.

A *task* is a picklable module-level function ``fn(params: dict, seed: int) -> dict`` applied to
one :class:`Task`. Seeds come from a ``numpy.random.SeedSequence`` tree
(:func:`task_seed`), so a task's result depends only on its params and its node in the tree,
never on the worker count, the backend or the completion order. Every finished task is appended
to a JSON-lines file with ``fsync`` before the next one is collected: an interrupted sweep keeps
everything that finished, and ``resume=True`` runs only what is missing.

Faults are isolated here, once, for every sweep: a task that raises becomes an *ERROR row* (its
result is :func:`error_result`'s dict, stored like any other), its traceback goes to the run's
``errors.log``, and the sweep goes on. Callers count and exclude these rows (:func:`is_error`,
:func:`error_rows`); ``resume=True`` keeps them unless ``retry_errors=True`` reruns them.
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
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures.process import BrokenProcessPool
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

from mjtestbed.errors import ConfigError, ResourceError, WorkerError
from mjtestbed.experiments.fingerprint import (
    RESULTS_VERSION,
    fingerprint,
    model_versions,
    resume_mismatch,
)
from mjtestbed.runtime.procs import Reaper, tie_to
from mjtestbed.runtime.resources import check_writable_dir, resource_error

log = logging.getLogger(__name__)

TaskFn = Callable[[dict[str, Any], int], dict[str, Any]]
"""A task function: ``(params, seed) -> JSON-serialisable dict``; module level, so it pickles."""

BACKENDS = ("local", "ray")
EPISODES_FILE = "episodes.jsonl"
ERRORS_LOG = "errors.log"
"""The run's log of ERROR rows (key, seed, exception and traceback), beside ``episodes.jsonl``."""
ERROR = "ERROR"
"""``status`` of a task that raised (an ERROR row)."""
PLANT_FAULT_ENV = "MJTESTBED_TEST_RAISE"
"""Test hook: a comma-separated list of task keys (``fnmatch`` patterns) that raise a
:class:`PlantedFault` instead of running. Only for testing fault isolation; unset in normal use."""
_SEED_MASK = (1 << 53) - 1  # JSON-safe integers (IEEE doubles hold 53 bits exactly)
INCOMPLETE = "incomplete last line: the run stopped while writing it"
REPEATS = "repeats episode"
_NOT_JSON = "not valid JSON"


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
        """SHA-256 (first 16 hex digits) of what decides the result: the non-default params, the
        seed and the results version (:func:`mjtestbed.experiments.fingerprint.fingerprint`)."""
        return fingerprint(self.params, self.seed)


class PlantedFault(RuntimeError):
    """The exception :data:`PLANT_FAULT_ENV` plants in a task (tests of fault isolation)."""


def error_result(exc: BaseException) -> dict[str, Any]:
    """The result of a task that raised: ``{"status": "ERROR", "error", "traceback"}``."""
    return {
        "status": ERROR,
        "error": f"{type(exc).__name__}: {exc}",
        "traceback": "".join(traceback.format_exception(exc)),
    }


def is_error(result: dict[str, Any] | None) -> bool:
    """The result is an ERROR row (its task raised)."""
    return isinstance(result, dict) and result.get("status") == ERROR


def error_rows(tasks: Sequence[Task], results: Sequence[dict[str, Any] | None]) -> list[dict]:
    """``{"key", "seed", "error"}`` of every ERROR row, in task order (for summaries)."""
    return [
        {"key": t.key, "seed": t.seed, "error": r["error"]}
        for t, r in zip(tasks, results, strict=True)
        if is_error(r)
    ]


def planted_fault(key: str) -> None:
    """Raise :class:`PlantedFault` when :data:`PLANT_FAULT_ENV` names the task ``key``."""
    import fnmatch

    patterns = [p.strip() for p in os.environ.get(PLANT_FAULT_ENV, "").split(",") if p.strip()]
    if any(fnmatch.fnmatchcase(key, p) for p in patterns):
        raise PlantedFault(f"fault planted by ${PLANT_FAULT_ENV} in episode {key!r}")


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


@dataclass(frozen=True)
class CorruptLine:
    """A line of ``episodes.jsonl`` that holds no usable record; its episode is rerun.

    Attributes:
        line: 1-based line number in the file.
        reason: why it was refused (torn write, not JSON, not a record, checksum mismatch,
            repeat of an earlier line).
        text: the line's bytes (decoded leniently), kept in ``episodes.jsonl.corrupt``.
    """

    line: int
    reason: str
    text: str

    @property
    def repeat(self) -> bool:
        """The line repeats an episode stored earlier in the file (which is kept)."""
        return self.reason.startswith(REPEATS)


def record_digest(record: dict[str, Any]) -> str:
    """SHA-256 (first 16 hex digits) of a record's canonical JSON without its ``digest``."""
    body = {k: v for k, v in record.items() if k != "digest"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]


class EpisodeStore:
    """Append-only JSON-lines store of finished tasks (one record a line, fsync'd).

    A record is ``{"key", "fingerprint", "results_version", "seed", "params", "result", "wall_s",
    "digest"}`` (an ERROR row adds ``"status": "ERROR"``);
    ``digest`` (:func:`record_digest`) catches a line altered in place. :meth:`load` sets aside
    every line that holds no usable record (a torn write from a killed run, bytes that are not
    JSON, a checksum mismatch, a repeat of an episode already stored) in :attr:`corrupt`, by line
    number, so its episode runs again; :meth:`open` then rewrites the file without them (moved to
    ``episodes.jsonl.corrupt``), so each finished episode is stored exactly once.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.corrupt: list[CorruptLine] = []
        self._fh: Any = None

    @property
    def quarantine_path(self) -> Path:
        """Where :meth:`open` moves the corrupt lines (``episodes.jsonl.corrupt``)."""
        return self.path.with_name(self.path.name + ".corrupt")

    def load(self) -> dict[str, dict[str, Any]]:
        """Records by key (the first good record of a key); an absent file gives ``{}``.

        Lines without a usable record are listed in :attr:`corrupt`, not raised.
        """
        records: dict[str, dict[str, Any]] = {}
        first_line: dict[str, int] = {}
        self.corrupt = []
        if not self.path.is_file():
            return records
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        for i, raw in enumerate(lines):
            if not raw.strip():
                continue
            torn = i == len(lines) - 1  # no newline after it: the write never finished
            rec, reason = _parse_record(raw)
            if torn and (rec is not None or reason == _NOT_JSON):
                rec, reason = None, INCOMPLETE
            if rec is not None and rec["key"] in records:
                key = rec["key"]
                rec, reason = None, f"{REPEATS} {key!r} of line {first_line[key]}"
            if rec is None:
                text = raw.decode("utf-8", errors="replace")
                self.corrupt.append(CorruptLine(i + 1, reason, text))
                continue
            records[rec["key"]] = rec
            first_line[rec["key"]] = i + 1
        return records

    def report(self) -> None:
        """Log one warning per corrupt line (file, line number, reason, consequence)."""
        for c in self.corrupt:
            then = "dropped, the episode stays stored once" if c.repeat else "its episode reruns"
            log.warning("%s line %d: corrupt record (%s); %s", self.path, c.line, c.reason, then)

    def open(self) -> None:
        """Prepare for appending: rewrite the file without its corrupt lines, if it has any.

        Raises:
            ResourceError: the folder cannot be written (read-only, no permission, disk full).
        """
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.path.is_file():
                self.load()
                if self.corrupt:
                    self._rewrite_without_corrupt()
            self._fh = self.path.open("ab")
        except OSError as exc:
            raise self._resource_error(exc, "opening") from None

    def _rewrite_without_corrupt(self) -> None:
        bad = {c.line for c in self.corrupt}
        lines = self.path.read_bytes().split(b"\n")
        kept = b"".join(ln + b"\n" for i, ln in enumerate(lines) if ln.strip() and i + 1 not in bad)
        with self.quarantine_path.open("ab") as q:
            for c in self.corrupt:
                entry = {"file": self.path.name, "line": c.line, "reason": c.reason, "text": c.text}
                q.write(json.dumps(entry, sort_keys=True).encode() + b"\n")
            q.flush()
            os.fsync(q.fileno())
        self._replace(kept)

    def drop(self, keys: set[str]) -> None:
        """Rewrite the file without the records of ``keys`` (ERROR rows about to be retried), so
        each episode stays stored once. Call it before :meth:`open`."""
        lines = self.path.read_bytes().split(b"\n")
        kept = []
        for ln in lines:
            if not ln.strip():
                continue
            rec, _ = _parse_record(ln)
            if rec is None or rec["key"] not in keys:
                kept.append(ln + b"\n")
        self._replace(b"".join(kept))

    def _replace(self, data: bytes) -> None:
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with tmp.open("wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)  # atomic: the file is the old one or the new one
        dir_fd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)

    def append(self, record: dict[str, Any]) -> None:
        """Write one record (with its digest) and flush it to disk before returning.

        Raises:
            ResourceError: disk full, or the file cannot be written; what was written before
                stays (a torn line is set aside on the next :meth:`open`).
        """
        line = json.dumps({**record, "digest": record_digest(record)}, sort_keys=True)
        try:
            self._fh.write(line.encode() + b"\n")
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise self._resource_error(exc, "writing") from None

    def _resource_error(self, exc: OSError, doing: str) -> Exception:
        err = resource_error(exc, path=self.path.parent, what=f"{doing} {self.path.name}")
        return err if err is not None else exc

    def close(self) -> None:
        """Close the file if it is open (a close that fails on a full disk is not raised)."""
        fh, self._fh = self._fh, None
        if fh is not None:
            try:
                fh.close()
            except OSError:
                log.warning("closing %s failed", self.path, exc_info=True)


def _parse_record(raw: bytes) -> tuple[dict[str, Any] | None, str]:
    """One stored line as a record, or None and why it is not one."""
    try:
        rec = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None, _NOT_JSON
    if not isinstance(rec, dict):
        return None, "not a JSON object"
    if not isinstance(rec.get("key"), str):
        return None, "field 'key' missing or not a string"
    if "result" not in rec:
        return None, "field 'result' missing"
    digest = rec.get("digest")
    if digest is not None and digest != record_digest(rec):
        return None, "checksum mismatch (the line was altered after it was written)"
    return rec, ""


def default_workers() -> int:
    """The number of CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _init_worker(main_pid: int) -> None:
    # Workers leave Ctrl-C to the parent, which saves what finished and stops the pool.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # ...and die with the forkserver (their kernel parent) and with the run's main process.
    tie_to(main_pid)


def _call(
    fn: TaskFn, params: dict[str, Any], seed: int, key: str = ""
) -> tuple[dict[str, Any], float]:
    t0 = time.perf_counter()
    try:
        planted_fault(key)
        result = fn(params, seed)
    except ResourceError:
        raise  # the machine's fault (disk, files, port), not the episode's: the sweep stops
    except Exception as exc:
        if resource_error(exc) is not None:
            raise
        result = error_result(exc)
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
    retry_errors: bool = False,
) -> list[dict[str, Any] | None]:
    """Run every task and return the results in task order.

    A task that raises becomes an ERROR row (:func:`error_result`): it is stored, its traceback
    is appended to ``out_dir/errors.log`` and logged, and the other tasks go on. A resource
    fault (disk full, too many open files) still stops the sweep.

    Args:
        fn: the task function (module level, picklable).
        tasks: the tasks; keys must be unique.
        out_dir: folder holding ``episodes.jsonl``; None keeps results in memory only.
        resume: reuse the records already in ``out_dir`` and run only the missing tasks.
            Without it, an ``out_dir`` that already holds records is an error (nothing finished
            is ever overwritten). A record is reused when what decides its result is unchanged
            (:func:`mjtestbed.experiments.fingerprint.resume_mismatch`).
        workers: worker processes (default: the CPUs available). 1 runs in this process.
        backend: ``"local"`` (process pool) or ``"ray"``.
        ray_address: Ray cluster address; default ``$RAY_ADDRESS``, else a local Ray.
        progress: show a progress bar on stderr.
        description: label of the progress bar.
        limit: run at most this many of the missing tasks, then stop (for partial runs); the
            results of tasks not run are None.
        retry_errors: with ``resume``, run the stored ERROR rows again (they are kept
            otherwise).

    Returns:
        One result dict per task, in the order of ``tasks`` (None only for tasks skipped by
        ``limit``; an ERROR row's dict satisfies :func:`is_error`).

    Raises:
        ConfigError: on a bad backend or worker count, an ``out_dir`` holding records without
            ``resume``, or a stored record whose deciding params or seed differ from its task's.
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
    retry: set[str] = set()
    if store is not None:
        check_writable_dir(store.path.parent)
        existing = store.load()
        if (existing or store.corrupt) and not resume:
            raise ConfigError(
                f"{store.path} already holds {len(existing)} finished episode(s) "
                f"and {len(store.corrupt)} corrupt line(s); pass --resume "
                "to finish that run, or choose another --out"
            )
        by_key = {t.key: t for t in tasks}
        for key, rec in existing.items():
            task = by_key.get(key)
            if task is None:
                continue
            why = resume_mismatch(rec, task.params, task.seed)
            if why is not None:
                raise ConfigError(
                    f"{store.path}: episode {key!r} was run with other params or seed ({why}); "
                    "the config changed, so use a fresh --out"
                )
            if is_error(rec["result"]) and retry_errors:
                retry.add(key)
                continue
            results[key] = rec["result"]
        store.report()
        kept = sum(1 for r in results.values() if is_error(r))
        if kept:
            log.warning(
                "%s: %d ERROR row(s) kept from the earlier run; pass --retry-errors to rerun them",
                store.path,
                kept,
            )
    pending = [t for t in tasks if t.key not in results]
    if limit is not None:
        pending = pending[: max(0, limit)]
    errors_log = Path(out_dir) / ERRORS_LOG if out_dir is not None else None

    def finish(task: Task, result: dict[str, Any], wall_s: float) -> None:
        results[task.key] = result
        if is_error(result):
            _log_error(errors_log, task, result)
        if store is not None:
            record = {
                "key": task.key,
                "fingerprint": task.fingerprint,
                "results_version": RESULTS_VERSION,
                "seed": task.seed,
                "params": task.params,
                "result": result,
                "wall_s": round(wall_s, 4),
            }
            versions = model_versions(task.params)
            if versions:
                record["model_versions"] = versions
            if is_error(result):
                record["status"] = ERROR
            store.append(record)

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
        if retry:
            store.drop(retry)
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
                    finish(task, *_call(fn, task.params, task.seed, task.key))
                    bar.advance(bar_id)
            else:
                _run_pool(fn, pending, workers, finish, lambda: bar.advance(bar_id))
    finally:
        if store is not None:
            store.close()
    return [results.get(t.key) for t in tasks]


def _log_error(path: Path | None, task: Task, result: dict[str, Any]) -> None:
    """One warning line, and the traceback appended to the run's ``errors.log``."""
    where = f"; traceback in {path}" if path is not None else ""
    log.warning("episode %s (seed %d) raised %s%s", task.key, task.seed, result["error"], where)
    if path is None:
        log.info("%s", result["traceback"])
        return
    text = f"=== {task.key} (seed {task.seed}): ERROR\n{result['traceback'].rstrip()}\n\n"
    try:
        with path.open("a") as fh:
            fh.write(text)
    except OSError as exc:
        err = resource_error(exc, path=path.parent, what=f"writing {path.name}")
        raise err if err is not None else exc from None


def _run_pool(
    fn: TaskFn,
    pending: list[Task],
    workers: int,
    finish: Callable[[Task, dict[str, Any], float], None],
    tick: Callable[[], None],
) -> None:
    # forkserver: MuJoCo, OpenMP and threads do not survive fork() reliably. Its preload ties
    # the forkserver to this process, and each worker to the forkserver and to this process, so
    # nothing of the pool outlives the run however it ends (kill -9 included).
    ctx = multiprocessing.get_context("forkserver")
    # The task's module is imported once there too: workers fork with it loaded.
    ctx.set_forkserver_preload(["__main__", "mjtestbed.runtime.forkserver_guard", fn.__module__])
    pool = cf.ProcessPoolExecutor(
        max_workers=min(workers, len(pending)),
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(os.getpid(),),
    )
    futures = {pool.submit(_call, fn, t.params, t.seed, t.key): t for t in pending}
    done = 0
    try:
        for fut in cf.as_completed(futures):
            result, wall_s = fut.result()
            finish(futures[fut], result, wall_s)
            done += 1
            tick()
    except BaseException as exc:
        # Ctrl-C, a failing task, a dead worker or a full disk: keep what finished (already on
        # disk), stop the rest now.
        codes = [p.exitcode for p in list(getattr(pool, "_processes", {}).values())]
        for fut in futures:
            fut.cancel()
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        if isinstance(exc, BrokenProcessPool):
            raise WorkerError(_worker_died(codes, done, len(pending))) from None
        raise
    pool.shutdown(wait=True)


def _worker_died(exit_codes: list[int | None], done: int, pending: int) -> str:
    signals = sorted({-c for c in exit_codes if c is not None and c < 0})
    how = ", ".join(signal.Signals(n).name for n in signals if n in signal.valid_signals())
    cause = f"killed by {how}" if how else "it crashed or was killed"
    return (
        f"a worker process died ({cause}) after {done} of {pending} episodes of this run; "
        "the finished ones are saved: rerun the same command with --resume"
    )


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
    reaper: Reaper | None = None
    if not ray.is_initialized():
        if address:  # a cluster someone else runs: leave its processes alone
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            # The local instance's processes (GCS, raylet, agents) are children of this one;
            # its agents would outlive a killed driver, so a guard kills them should it die.
            import psutil

            reaper = Reaper([p.pid for p in psutil.Process().children(recursive=True)])
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(_call)
    refs = {remote.remote(fn, t.params, t.seed, t.key): t for t in pending}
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
        if reaper is not None:
            reaper.close()


def ordered_records(out_dir: Path | str) -> list[dict[str, Any]]:
    """The records of ``out_dir/episodes.jsonl`` sorted by key (for inspection and reports)."""
    recs = EpisodeStore(Path(out_dir) / EPISODES_FILE).load()
    return [recs[k] for k in sorted(recs)]


def corrupt_lines(path: Path | str) -> list[CorruptLine]:
    """The lines of a JSON-lines file that are not a JSON object (torn, garbled); [] if absent.

    For derived files such as a campaign's ``cases.jsonl``, which are rewritten whole from the
    episode store: the caller reports these lines, then rewrites the file.
    """
    path = Path(path)
    if not path.is_file():
        return []
    lines = path.read_bytes().split(b"\n")
    bad = []
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        try:
            ok = isinstance(json.loads(raw), dict)
        except (json.JSONDecodeError, UnicodeDecodeError):
            ok = False
        if not ok or i == len(lines) - 1:
            why = INCOMPLETE if i == len(lines) - 1 else "not a JSON object"
            bad.append(CorruptLine(i + 1, why, raw.decode("utf-8", errors="replace")))
    return bad


def write_jsonl_atomic(path: Path | str, rows: Iterable[dict[str, Any]]) -> None:
    """Write one JSON object a line to ``path`` atomically: the old file or the whole new one.

    Raises:
        ResourceError: disk full or the folder cannot be written.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("wb") as fh:
            for row in rows:
                fh.write(json.dumps(row, sort_keys=True).encode() + b"\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        err = resource_error(exc, path=path.parent, what=f"writing {path.name}")
        if err is None:
            raise
        raise err from None
