"""Run a campaign: a method proposes samples, the experiments runner evaluates them as episodes.

Outputs in ``out_dir``: ``episodes.jsonl`` (the runner's resumable store), ``cases.jsonl`` (one
line per evaluated case), ``cases/NNNN.toml`` (each case, replayable), ``summary.json``,
``campaign.json`` (settings and space) and ``report.md`` with its figures.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mjtestbed.campaigns.evaluate import campaign_task, compile_requirements
from mjtestbed.campaigns.methods import Method, _Design, first_violation, make_method, search
from mjtestbed.campaigns.space import ScenarioSpace, base_episode, check_space, episode_dict
from mjtestbed.errors import ConfigError
from mjtestbed.experiments.report.common import git_commit, versions
from mjtestbed.experiments.runner import (
    EPISODES_FILE,
    ERROR,
    EpisodeStore,
    Task,
    corrupt_lines,
    error_rows,
    is_error,
    run_tasks,
    task_seed,
    write_jsonl_atomic,
)

log = logging.getLogger(__name__)

CASES_FILE = "cases.jsonl"
SUMMARY_FILE = "summary.json"


class CampaignSettings(BaseModel):
    """How to run a campaign (the CLI flags)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    method: str = Field("random", description="Search method (see methods.METHODS).")
    budget: int = Field(100, ge=1, description="Episodes to evaluate.")
    seed: int = Field(0, ge=0, description="Root seed of the method and the episode seeds.")
    sut: str | None = Field(None, description="SUT name (default: the space's, else base's).")
    physics: Literal["mujoco", "kinematic", "warp"] | None = Field(
        None, description="Physics backend (default: the space's, else the base config's)."
    )
    require: tuple[str, ...] = Field((), description="Extra STL requirements (formulas).")
    engine: Literal["auto", "numpy", "rtamt"] = Field("auto", description="STL engine.")
    method_options: dict[str, Any] = Field(
        default_factory=dict, description="Method options (batch, level_size, ...)."
    )
    sut_link: dict[str, Any] | None = Field(
        None, description="External SUT link, passed untouched to every case."
    )


def _space_hash(space: ScenarioSpace) -> str:
    blob = json.dumps(space.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def requirements_of(space: ScenarioSpace, settings: CampaignSettings) -> list[dict[str, str]]:
    """The space's requirements plus ``--require`` ones (named ``require-1``, ...), validated."""
    reqs = [r.model_dump() for r in space.requirements]
    reqs += [{"name": f"require-{i}", "formula": f} for i, f in enumerate(settings.require, 1)]
    compile_requirements(reqs, settings.engine)
    return reqs


class Campaign:
    """One campaign over a space: builds tasks, drives the method, writes the outputs.

    Args:
        space: the scenario space.
        space_path: its file (the base episode path is relative to it), or None.
        settings: method, budget, seed, SUT, physics, requirements.
        out_dir: output folder.
    """

    def __init__(
        self,
        space: ScenarioSpace,
        space_path: Path | None,
        settings: CampaignSettings,
        out_dir: Path | str,
    ) -> None:
        self.space, self.settings, self.out_dir = space, settings, Path(out_dir)
        self.base = base_episode(space, space_path)
        fixed: dict[str, Any] = {}
        sut = settings.sut or space.sut
        physics = settings.physics or space.physics
        if sut is not None:
            fixed["sut"] = sut
        if physics is not None:
            fixed["backend"] = physics
        if fixed:
            self.base = episode_dict(self.base, fixed)
        check_space(space, self.base)
        self.requirements = requirements_of(space, settings)
        self.method: Method = make_method(
            settings.method,
            space.dims,
            settings.budget,
            settings.seed,
            **settings.method_options,
        )
        self.cases: list[dict[str, Any]] = []

    # --- tasks ------------------------------------------------------------------------------

    def task(self, index: int, u: np.ndarray) -> tuple[Task, dict[str, Any]]:
        """The runner task of evaluation ``index`` at cube point ``u``, and its overrides."""
        values = self.space.values(u)
        overrides = self.space.overrides_for(values)
        params: dict[str, Any] = {
            "episode": episode_dict(self.base, overrides),
            "params": values,
            "u": [float(x) for x in u],
            "requirements": self.requirements,
            "engine": self.settings.engine,
        }
        if self.settings.sut_link is not None:
            params["sut_link"] = self.settings.sut_link
        fixed = self.space.episode_seed
        seed = fixed if fixed is not None else task_seed(self.settings.seed, index)
        return Task(key=f"{index:06d}", params=params, seed=seed), overrides

    def run(
        self,
        *,
        resume: bool = False,
        workers: int | None = None,
        backend: str = "local",
        ray_address: str | None = None,
        progress: bool = True,
        retry_errors: bool = False,
    ) -> dict[str, Any]:
        """Evaluate the budget, write every output, return the summary.

        A case whose episode raises is an ERROR row: the method is told NaN robustness (it
        excludes the point from its estimate and its adaptation), the summary counts it in
        ``errors``, and ``retry_errors`` reruns it on ``resume``.

        Raises:
            ConfigError: ``out_dir`` holds a campaign and ``resume`` is False, or a stored case
                differs from the one the method proposes now (settings changed).
            KeyboardInterrupt: after the finished episodes are saved (rerun with resume).
        """
        store = EpisodeStore(self.out_dir / EPISODES_FILE)
        if store.load() and not resume:
            raise ConfigError(
                f"{self.out_dir} already holds a campaign; pass --resume to finish it, or "
                "choose another --out"
            )
        self.out_dir.mkdir(parents=True, exist_ok=True)
        design = isinstance(self.method, _Design)
        bar = _Bar(self.settings.budget, enabled=progress and not design)

        def evaluate(u: np.ndarray, start: int) -> np.ndarray:
            pairs = [self.task(start + j, row) for j, row in enumerate(u)]
            tasks = [t for t, _ in pairs]
            results = run_tasks(
                campaign_task,
                tasks,
                out_dir=self.out_dir,
                resume=True,
                workers=workers,
                backend=backend,
                ray_address=ray_address,
                progress=progress and design,
                description=f"campaign {self.space.name} ({self.method.name})",
                retry_errors=retry_errors,
            )
            for (t, ov), r in zip(pairs, results, strict=True):
                self.cases.append({"task": t, "overrides": ov, "result": r})
            return np.array(
                [math.nan if is_error(r) else r["robustness"] for r in results], dtype=float
            )

        with bar:
            search(self.method, evaluate, on_batch=lambda m: bar.update(m.evaluated))
        return self.write()

    # --- outputs ----------------------------------------------------------------------------

    def rows(self) -> list[dict[str, Any]]:
        """One ``cases.jsonl`` row per evaluated case, in evaluation order."""
        h = self.method.history
        rows = []
        for i, c in enumerate(self.cases):
            t, r = c["task"], c["result"]
            if is_error(r):
                rows.append(_error_row(i, t, r, h.stage[i], h.log_weight[i]))
                continue
            rows.append(
                {
                    "index": i,
                    "key": t.key,
                    "seed": t.seed,
                    "params": t.params["params"],
                    "u": t.params["u"],
                    "robustness": r["robustness"],
                    "requirements": r["requirements"],
                    "outcome": r["outcome"],
                    "reason": r["reason"],
                    "violated": r["violated"],
                    "clause": r["clause"],
                    "mode": r["mode"],
                    "ticks": r["ticks"],
                    "stage": h.stage[i],
                    "log_weight": h.log_weight[i],
                    "signals_digest": r["signals_digest"],
                    "case_file": f"cases/{i:04d}.toml",
                }
            )
        return rows

    def summary(self, rows: list[dict[str, Any]]) -> dict[str, Any]:
        """The campaign summary (``--json`` prints it); ERROR rows are counted in ``errors``
        and excluded from every other figure."""
        errors = error_rows([c["task"] for c in self.cases], [c["result"] for c in self.cases])
        rows = [r for r in rows if r["outcome"] != ERROR]
        rob = np.array([r["robustness"] for r in rows], dtype=float)
        est = self.method.estimate()
        modes: dict[str, int] = {}
        for r in rows:
            if r["violated"] is not None:
                modes[r["mode"]] = modes.get(r["mode"], 0) + 1
        first = first_violation(rob)
        return {
            "evaluations": len(rows),
            "errors": len(errors),
            "violations": int(np.sum(rob < 0)),
            "min_robustness": _finite_or_none(float(rob.min())) if rob.size else None,
            "p_violation": est.to_dict(),
            "first_violation": first,
            "method": self.method.name,
            "space": self.space.name,
            "seed": self.settings.seed,
            "budget": self.settings.budget,
            "requirements": self.requirements,
            "modes": dict(sorted(modes.items(), key=lambda kv: (-kv[1], kv[0]))),
            "sut_faults": sum(r["outcome"] == "SUT_FAULT" for r in rows),
            "out": str(self.out_dir),
            "error_rows": errors,
        }

    def write(self) -> dict[str, Any]:
        """Write ``cases.jsonl``, the case files, ``summary.json`` and the report."""
        from mjtestbed.campaigns.cases import write_case
        from mjtestbed.campaigns.report import write_report

        rows = self.rows()
        # written once the search is done, so a refused --resume leaves the old record intact
        (self.out_dir / "campaign.json").write_text(
            json.dumps(
                {
                    "space": self.space.model_dump(mode="json"),
                    "space_hash": _space_hash(self.space),
                    "settings": self.settings.model_dump(mode="json"),
                    "requirements": self.requirements,
                    # the code that ran the episodes: a replay after a kernel change may differ
                    "versions": versions(),
                    "git_commit": git_commit(),
                },
                indent=2,
            )
            + "\n"
        )
        cases = self.out_dir / CASES_FILE
        for bad in corrupt_lines(cases):  # left by a killed or corrupted run: rebuilt below
            log.warning(
                "%s line %d: corrupt record (%s); rewritten from %s", cases, bad.line, bad.reason,
                EPISODES_FILE,
            )  # fmt: skip
        write_jsonl_atomic(cases, rows)
        for row, c in zip(rows, self.cases, strict=True):
            if row["outcome"] == ERROR:
                continue  # nothing was measured; errors.log holds its traceback
            info = {
                "index": row["index"],
                "seed": row["seed"],
                "space": self.space.name,
                "method": self.method.name,
                "robustness": row["robustness"],
                "outcome": row["outcome"],
                "mode": row["mode"],
                "violated": row["violated"],
                "clause": row["clause"],
                "signals_digest": row["signals_digest"],
                "engine": self.settings.engine,
            }
            write_case(
                self.out_dir / row["case_file"],
                info,
                row["params"],
                c["overrides"],
                c["task"].params,
                {p.name: p.key for p in self.space.parameters},
            )
        summary = self.summary(rows)
        extra = getattr(self.method, "levels", None)
        summary_file = {**summary, "levels": extra} if extra is not None else summary
        (self.out_dir / SUMMARY_FILE).write_text(json.dumps(summary_file, indent=2) + "\n")
        write_report(self.out_dir, self.space, summary, [r for r in rows if r["outcome"] != ERROR])
        return summary


def _error_row(i: int, t: Task, r: dict[str, Any], stage: int, lw: float) -> dict[str, Any]:
    """The ``cases.jsonl`` row of a case whose episode raised (no measurement, no case file)."""
    return {
        "index": i,
        "key": t.key,
        "seed": t.seed,
        "params": t.params["params"],
        "u": t.params["u"],
        "robustness": None,
        "requirements": None,
        "outcome": ERROR,
        "reason": r["error"],
        "violated": None,
        "clause": None,
        "mode": None,
        "ticks": None,
        "stage": stage,
        "log_weight": lw,
        "signals_digest": None,
        "case_file": None,
    }


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


class _Bar:
    """A rich progress bar over the whole budget (for adaptive methods' many small batches)."""

    def __init__(self, total: int, *, enabled: bool) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

        self.progress = Progress(
            "[bold]campaign",
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=Console(stderr=True),
            disable=not enabled,
        )
        self.id = self.progress.add_task("campaign", total=total)

    def __enter__(self) -> _Bar:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(*exc)

    def update(self, done: int) -> None:
        self.progress.update(self.id, completed=done)


def run_campaign(
    space_file: str | Path,
    settings: CampaignSettings,
    out_dir: str | Path,
    **run_options: Any,
) -> dict[str, Any]:
    """Load a space file (or a shipped space by name) and run a campaign over it.

    Args:
        space_file: the space TOML, or a shipped space name (``supply_run``).
        settings: the campaign settings.
        out_dir: output folder.
        **run_options: ``resume``, ``workers``, ``backend``, ``ray_address``, ``progress``.

    Returns:
        The summary (see :meth:`Campaign.summary`).
    """
    from mjtestbed.campaigns.space import load_space

    space, path = load_space(space_file)
    return Campaign(space, path, settings, out_dir).run(**run_options)
