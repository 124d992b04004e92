"""Experiment tasks (B, sensitivity) run as batches on MuJoCo Warp instead of a process pool.

Each supply-run task of :mod:`mjtestbed.experiments.episodes` becomes one world of a
:class:`~mjtestbed.kernel.worlds.Worlds` batch on one
:class:`~mjtestbed.kernel.warp_backend.WarpWorlds`. Every episode keeps its own map: the batch model
holds one hfield per distinct (terrain, seed), and paired conditions (run ``i`` of every
condition shares its seed) share theirs. Worlds run until all have an outcome, so a batch lasts
as long as its longest episode. ``MJTESTBED_BATCH_SIZE`` caps the worlds per batch (default:
all tasks in one batch).
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

from mjtestbed.errors import ConfigError, TestbedError
from mjtestbed.experiments.episodes import supply_run
from mjtestbed.experiments.runner import (
    Task,
    error_result,
    is_error,
    planted_fault,
    run_tasks,
)

log = logging.getLogger(__name__)


def batch_size_from_env(default: int) -> int:
    """``MJTESTBED_BATCH_SIZE`` (worlds per batch), or ``default``.

    Raises:
        ConfigError: the variable is not a whole number ≥ 1.
    """
    raw = os.environ.get("MJTESTBED_BATCH_SIZE")
    if raw is None:
        return default
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ConfigError(f"MJTESTBED_BATCH_SIZE={raw!r} must be a whole number >= 1")
    return n


def run_supply_tasks(
    tasks: Sequence[Task],
    physics: str,
    *,
    description: str,
    out_dir: Any = None,
    resume: bool = False,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    limit: int | None = None,
    retry_errors: bool = False,
) -> list[dict[str, Any] | None]:
    """Supply-run tasks on the experiments runner, or as MuJoCo Warp batches for ``warp``.

    The arguments are :func:`mjtestbed.experiments.runner.run_tasks`'s; see
    :func:`run_tasks_warp` for what a batch refuses.
    """
    if physics == "warp":
        return run_tasks_warp(
            tasks, resume=resume, progress=progress, limit=limit, description=description
        )
    return run_tasks(
        supply_run,
        tasks,
        out_dir=out_dir,
        resume=resume,
        workers=workers,
        backend=backend,
        ray_address=ray_address,
        progress=progress,
        description=description,
        limit=limit,
        retry_errors=retry_errors,
    )


def run_tasks_warp(
    tasks: Sequence[Task],
    *,
    resume: bool = False,
    progress: bool = True,
    limit: int | None = None,
    description: str = "episodes",
) -> list[dict[str, Any] | None]:
    """Run supply-run tasks in batches on MuJoCo Warp; results in task order.

    The result dicts are those of :func:`mjtestbed.experiments.episodes.supply_run` (the
    episode summary plus ``service_sequence``), or ERROR rows (``runner.error_result``), as in
    the runner: a world whose config or summary raises is one; a batch that raises anything
    but a :class:`~mjtestbed.errors.TestbedError` (a device, memory or config refusal of the
    whole batch, which stops the sweep in one line) makes each of its worlds one, and the next
    batch goes on. The device is ``$MJTESTBED_DEVICE`` (set by ``--device``), else cuda when
    present, else cpu.

    Raises:
        ConfigError: ``resume`` (batches are not stored episode by episode) or an external SUT.
    """
    from mjtestbed.kernel.config import parse_config
    from mjtestbed.kernel.worlds import Worlds

    if resume:
        raise ConfigError("--resume is not supported with --physics warp (batches run whole)")
    if any("sut_link" in t.params for t in tasks):
        raise ConfigError(
            "--physics warp drives the built-in SUTs only; an external SUT needs --physics "
            "mujoco or kinematic"
        )
    todo = list(range(len(tasks)))[: limit if limit is not None else None]
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    size = batch_size_from_env(max(1, len(todo)))
    t0 = time.monotonic()
    for start in range(0, len(todo), size):
        chunk, configs = [], []
        for i in todo[start : start + size]:
            try:
                planted_fault(tasks[i].key)
                configs.append(parse_config(tasks[i].params["episode"], source="task"))
                chunk.append(i)
            except Exception as exc:
                results[i] = error_result(exc)
        if not chunk:
            continue

        def report(b: Worlds, number: int = start // size + 1, n: int = len(chunk)) -> None:
            if progress and b.tick % 100 == 0:
                print(
                    f"{description}: batch {number}, {n} worlds, tick {b.tick}, "
                    f"{n - sum(b.running)} done, {time.monotonic() - t0:.0f} s",
                    file=sys.stderr,
                )

        batch = None
        try:
            batch = Worlds(configs, [tasks[i].seed for i in chunk], physics="warp")
            summaries = batch.run(report)
            bad = int((batch.worlds[0].backend.world.overflow() != 0).sum())
        except TestbedError:
            raise
        except Exception as exc:
            for i in chunk:
                results[i] = error_result(exc)
            continue
        finally:
            if batch is not None:
                batch.close()
        if bad:
            print(
                f"note: {bad} of {len(chunk)} worlds overflowed MuJoCo Warp's contact buffers "
                "(a hull on the terrain meets more hfield prisms than a pair holds)",
                file=sys.stderr,
            )
        for i, summary, world in zip(chunk, summaries, batch.worlds, strict=True):
            try:
                results[i] = {**summary.to_dict(), "service_sequence": world.service_sequence()}
            except Exception as exc:
                results[i] = error_result(exc)
    for t, r in zip(tasks, results, strict=True):
        if is_error(r):
            log.warning("episode %s (seed %d) raised %s", t.key, t.seed, r["error"])
    return results
