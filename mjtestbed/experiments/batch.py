"""Experiment tasks (B, sensitivity) run as batches on MuJoCo Warp instead of a process pool.

Each supply-run task of :mod:`mjtestbed.experiments.episodes` becomes one world of a
:class:`~mjtestbed.kernel.batch.BatchKernel`. Every episode keeps its own map: the batch model
holds one hfield per distinct (terrain, seed), and paired conditions (run ``i`` of every
condition shares its seed) share theirs. Worlds run until all have an outcome, so a batch lasts
as long as its longest episode. ``MJTESTBED_BATCH_SIZE`` caps the worlds per batch (default:
all tasks in one batch).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from typing import Any

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.episodes import supply_run
from mjtestbed.experiments.runner import Task, run_tasks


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
    episode summary plus ``service_sequence``). The device is ``$MJTESTBED_DEVICE`` (set by
    ``--device``), else cuda when present, else cpu.

    Raises:
        ConfigError: ``resume`` (batches are not stored episode by episode) or an external SUT.
    """
    from mjtestbed.kernel.batch import BatchKernel
    from mjtestbed.kernel.config import parse_config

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
        chunk = todo[start : start + size]
        configs = [parse_config(tasks[i].params["episode"], source="task") for i in chunk]
        kernel = BatchKernel(configs, [tasks[i].seed for i in chunk], physics="warp")
        kernel.reset()
        while not kernel.done:
            kernel.step()
            if progress and kernel.tick % 100 == 0:
                print(
                    f"{description}: batch {start // size + 1}, {len(chunk)} worlds, tick "
                    f"{kernel.tick}, {int((~kernel.running).sum())} done, "
                    f"{time.monotonic() - t0:.0f} s",
                    file=sys.stderr,
                )
        world = getattr(kernel.physics, "world", None)
        bad = 0 if world is None else int((world.overflow() != 0).sum())
        if bad:
            print(
                f"note: {bad} of {len(chunk)} worlds overflowed MuJoCo Warp's contact buffers "
                "(a hull on the terrain meets more hfield prisms than a pair holds)",
                file=sys.stderr,
            )
        for j, i in enumerate(chunk):
            d = kernel.summary(j).to_dict()
            d["service_sequence"] = list(kernel.service_sequence[j])
            results[i] = d
    return results
