"""Rerun committed episode rows of an experiment's results folder and compare them as written.

A results folder (``experiments/results/b``, ``…/sensitivity``) holds the config it ran
(``manifest.json``) and one CSV row per episode (``episodes.csv``). :func:`rerun_rows` rebuilds
the sweep's tasks from that config, reruns the chosen rows' episodes with today's code, and
formats them as the report writes them, so a row is reproduced when its CSV text is equal.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.config import ExperimentBConfig, ExperimentCConfig, SensitivityConfig
from mjtestbed.experiments.episodes import episode_rows, supply_run
from mjtestbed.experiments.report.common import write_csv_rows
from mjtestbed.experiments.runner import Task

_SWEEPS = {"b": ExperimentBConfig, "c": ExperimentCConfig, "sensitivity": SensitivityConfig}


def sweep_tasks_of(results_dir: str | Path) -> list[Task]:
    """The episode tasks of the B, C or sensitivity run stored in ``results_dir``.

    Raises:
        ConfigError: the folder holds no manifest, or another experiment.
    """
    return _sweep(results_dir)[1]


def _sweep(results_dir: str | Path) -> tuple[str, list[Task]]:
    """The experiment of ``results_dir`` (``b``, ``c`` or ``sensitivity``) and its tasks."""
    manifest = _manifest(results_dir, *_SWEEPS)
    name = manifest["experiment"]
    cfg = _SWEEPS[name].model_validate(manifest["config"])
    physics = manifest.get("run", {}).get("physics")
    if name == "b":
        from mjtestbed.experiments.b import b_tasks

        return name, b_tasks(cfg, physics)
    if name == "c":
        from mjtestbed.experiments.c import c_tasks

        return name, c_tasks(cfg, physics)
    from mjtestbed.experiments.sensitivity import sweep_tasks

    return name, sweep_tasks(cfg, physics)


def rerun_rows(
    results_dir: str | Path,
    indices: Sequence[int],
    overrides: Mapping[str, Any] | None = None,
) -> list[str]:
    """Rerun the episodes of the rows ``indices`` (in ``episodes.csv`` order); their CSV lines.

    Args:
        results_dir: a B, C or sensitivity results folder.
        indices: row numbers, 0 for the first data line.
        overrides: dotted-key episode settings a folder ran with that its manifest does not
            hold (the defaults of its day, e.g. ``{"vehicle.kinematic_model": "linear"}``).
    """
    name, tasks = _sweep(results_dir)
    chosen = [tasks[i] for i in indices]
    if overrides:
        from mjtestbed.kernel.config import parse_config

        chosen = [
            Task(
                t.key,
                {
                    **t.params,
                    "episode": parse_config(t.params["episode"], source="task")
                    .override(dict(overrides))
                    .model_dump(mode="json"),
                },
                t.seed,
            )
            for t in chosen
        ]
    results: list[dict[str, Any] | None] = [supply_run(t.params, t.seed) for t in chosen]
    if name == "c":
        from mjtestbed.experiments.c import episode_rows_c

        return _csv_lines(episode_rows_c(chosen, results))
    return _csv_lines(episode_rows(chosen, results))


def rerun_spawn_rows(results_dir: str | Path) -> list[str]:
    """Draw Experiment A's spawns of ``results_dir`` again; ``spawns.csv``'s data lines."""
    from mjtestbed.experiments.a import sample_spawns
    from mjtestbed.experiments.config import ExperimentAConfig
    from mjtestbed.experiments.report.a import spawn_rows

    manifest = _manifest(results_dir, "a")
    points = sample_spawns(ExperimentAConfig.model_validate(manifest["config"]))["points"]
    return _csv_lines(spawn_rows(points))


def committed_lines(results_dir: str | Path, table: str) -> list[str]:
    """The data lines of the CSV ``table`` in ``results_dir`` (header excluded)."""
    return (Path(results_dir) / table).read_text().splitlines()[1:]


def _manifest(results_dir: str | Path, *names: str) -> dict[str, Any]:
    path = Path(results_dir) / "manifest.json"
    if not path.is_file():
        raise ConfigError(f"{path} does not exist: not a results folder")
    manifest = json.loads(path.read_text())
    if manifest.get("experiment") not in names:
        raise ConfigError(
            f"{path}: experiment={manifest.get('experiment')!r}; expected one of {list(names)}"
        )
    return manifest


def _csv_lines(rows: list[dict[str, Any]]) -> list[str]:
    buf = io.StringIO(newline="")
    write_csv_rows(buf, rows, header=False)
    return buf.getvalue().splitlines()
