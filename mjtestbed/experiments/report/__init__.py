"""Experiment outputs: results JSON, CSV, markdown tables (paper beside ours), PNG figures
and ``manifest.json`` (config, seed, versions, command).

One module per experiment (:mod:`~mjtestbed.experiments.report.a`,
:mod:`~mjtestbed.experiments.report.b`, :mod:`~mjtestbed.experiments.report.c`,
:mod:`~mjtestbed.experiments.report.sensitivity`);
what they share is in :mod:`~mjtestbed.experiments.report.common`. The names of every module
are re-exported here.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mjtestbed.experiments.report.a import CLASS_RGB, class_rgb, figures_a, tables_a, write_a
from mjtestbed.experiments.report.b import figures_b, tables_b, write_b
from mjtestbed.experiments.report.c import figures_c, tables_c, write_c
from mjtestbed.experiments.report.common import (
    checks_md,
    errors_md,
    manifest,
    md_table,
    num,
    pct,
    public,
    versions,
    write_csv,
    write_json,
)
from mjtestbed.experiments.report.sensitivity import (
    figures_sensitivity,
    tables_sensitivity,
    write_sensitivity,
)

__all__ = [
    "CLASS_RGB",
    "checks_md",
    "class_rgb",
    "errors_md",
    "figures_a",
    "figures_b",
    "figures_c",
    "figures_sensitivity",
    "manifest",
    "md_table",
    "num",
    "pct",
    "public",
    "tables_a",
    "tables_b",
    "tables_c",
    "tables_sensitivity",
    "versions",
    "write_a",
    "write_b",
    "write_c",
    "write_csv",
    "write_json",
    "write_outputs",
    "write_sensitivity",
]

_WRITERS = {"a": write_a, "b": write_b, "c": write_c, "sensitivity": write_sensitivity}


def write_outputs(
    name: str,
    res: dict[str, Any],
    out_dir: Path,
    *,
    config: dict[str, Any],
    run: dict[str, Any],
    command: Sequence[str] | None = None,
) -> list[str]:
    """Write everything an experiment produces into ``out_dir``.

    Args:
        name: ``a``, ``b``, ``c`` or ``sensitivity``.
        res: the experiment's result (with its private ``_`` parts).
        out_dir: the output folder (created).
        config: the effective config (``model_dump(mode="json")``).
        run: how it ran (workers, backend, physics, resume, wall_s).
        command: the command line (default: this process's).

    Returns:
        The files written, relative to ``out_dir``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "results.json", public(res))
    files = ["results.json", *_WRITERS[name](res, out_dir)]
    write_json(out_dir / "manifest.json", manifest(name, config, run=run, command=command))
    return [*files, "manifest.json"]
