"""Supply-run episodes as runner tasks, and the per-condition statistics of Experiment B.

A condition (an interdiction rate, a planner) is a set of episodes with one episode config;
run ``i`` of every condition shares the seed ``task_seed(root, i)`` when the experiment is
*paired*, so conditions see the same starts, goals and random streams and differ only in their
parameters (common random numbers: differences between conditions are not sampling noise).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from mjtestbed.experiments.config import deep_merge
from mjtestbed.experiments.runner import ERROR, Task, is_error, task_seed
from mjtestbed.experiments.stats import judged, service_share_checks, share

OUTCOMES = ("COMPLETED", "STARVED", "IMMOBILIZED", "TIMEOUT", "SUT_FAULT")
SERVICE = ("success", "denial", "latency")
EXTERNAL_SUT = "external"
"""The planner label of conditions an external (lockstep) SUT drives."""
AO_CLEARS = {"preset": None, "procedural": None, "size": None}
"""The episode terrain fields an AO (``file``, ``bbox``) replaces: cleared beside it."""


def base_episode_dict(overrides: dict[str, Any]) -> dict[str, Any]:
    """The shipped supply-run config with the experiment's overrides merged in (validated)."""
    from mjtestbed.kernel.config import load_config, parse_config

    base = load_config(None).model_dump(mode="json")
    merged = deep_merge(base, overrides)
    return parse_config(merged, source="experiment episode overrides").model_dump(mode="json")


def episode_dict(
    base: dict[str, Any], *, interdiction_rate: float, sut: str, physics: str
) -> dict[str, Any]:
    """One condition's episode config as a JSON-ready dict (validated)."""
    from mjtestbed.kernel.config import parse_config

    data = deep_merge(
        base,
        {
            "sut": sut,
            "backend": physics,
            "logistics": {"interdiction_rate": float(interdiction_rate)},
        },
    )
    return parse_config(data, source="experiment condition").model_dump(mode="json")


def condition_tasks(
    prefix: str,
    episode: dict[str, Any],
    runs: int,
    root_seed: int,
    *,
    paired: bool,
    branch: int,
    sut_link: dict[str, Any] | None = None,
) -> list[Task]:
    """``runs`` episode tasks of one condition, keys ``<prefix>/<run:04d>``.

    Args:
        prefix: condition name (unique in the sweep).
        episode: the condition's episode config dict.
        runs: episodes.
        root_seed: the experiment's root seed.
        paired: share run seeds across conditions (``task_seed(root, i)``); otherwise each
            condition has its own branch (``task_seed(root, branch, i)``).
        branch: the condition's index (used when not paired).
        sut_link: an external SUT (:meth:`~mjtestbed.sut.remote.SutLink.to_dict`) that drives
            every run instead of the config's ``sut``.
    """
    extra = {"sut_link": sut_link} if sut_link is not None else {}
    return [
        Task(
            key=f"{prefix}/{i:04d}",
            params={"condition": prefix, "run": i, "episode": episode, **extra},
            seed=task_seed(root_seed, i) if paired else task_seed(root_seed, 1000 + branch, i),
        )
        for i in range(runs)
    ]


def supply_run(params: dict[str, Any], seed: int) -> dict[str, Any]:
    """Task: run one supply-run episode and return its JSON summary.

    Args:
        params: ``{"condition", "run", "episode": EpisodeConfig dict}`` and optionally
            ``"sut_link"`` (an external SUT, see :func:`~mjtestbed.kernel.run_episode`).
        seed: the episode seed.
    """
    from mjtestbed.kernel import run_episode
    from mjtestbed.kernel.config import parse_config

    sequence: list[str] = []

    def on_tick(rec: Any) -> None:
        # The order of the SUT's trial outcomes: the first one is free of optional stopping.
        for e in rec.services:
            if e.kind == "SERVICE" and e.entity_id == rec.lead_id and e.outcome is not None:
                sequence.append(str(getattr(e.outcome, "value", e.outcome)).lower())

    summary = run_episode(
        parse_config(params["episode"], source="task"),
        seed,
        on_tick=on_tick,
        sut_link=params.get("sut_link"),
    )
    out = summary.to_dict()
    out["service_sequence"] = sequence
    return out


def summarise_condition(
    results: Sequence[dict[str, Any]], interdiction_rate: float
) -> dict[str, Any]:
    """The paper's Table 2 / Table 3 figures of one condition.

    Returns:
        ``{"runs", "errors", "completion_rate", "completed", "starvations", "immobilized",
        "timeouts", "sut_faults", "sut_faults_by_kind", "failures", "mttf_ticks",
        "mean_fuel_on_arrival",
        "service": {success, denial, latency}, "service_check", "first_service",
        "first_service_check",
        "interdiction_rate"}``. ``mttf_ticks`` is the mean episode length of the runs that
        failed (STARVED or IMMOBILIZED), None when none failed; ``mean_fuel_on_arrival`` is over
        completed runs, in % of the tank.

        ``service_check`` pools every request (the paper's Figure 4). Pooled shares are biased
        whenever an outcome changes how many requests follow (a DENIAL that starves the vehicle
        ends its requests; a SUCCESS lets it live to ask again): that is optional stopping.
        ``first_service_check`` uses only each run's first request, one independent trial a
        run, so it is the unbiased test of eq. 6.

        ERROR rows (episodes that raised) are counted in ``errors`` and excluded from every
        other figure: ``runs`` counts the episodes that ended with an outcome.
    """
    errors = sum(1 for r in results if is_error(r))
    results = [r for r in results if r is not None and not is_error(r)]
    n = len(results)
    counts = {o: sum(1 for r in results if r["outcome"] == o) for o in OUTCOMES}
    failed = [r for r in results if r["outcome"] in ("STARVED", "IMMOBILIZED")]
    arrived = [
        float(r["fuel_on_arrival_pct"])
        for r in results
        if r["outcome"] == "COMPLETED" and r.get("fuel_on_arrival_pct") is not None
    ]
    service = {k: int(sum(int(r.get("service", {}).get(k, 0)) for r in results)) for k in SERVICE}
    firsts = [r["service_sequence"][0] for r in results if r.get("service_sequence")]
    first = {k: sum(1 for f in firsts if f == k) for k in SERVICE}
    return {
        "runs": n,
        "errors": errors,
        "interdiction_rate": float(interdiction_rate),
        "completion_rate": share(counts["COMPLETED"], n),
        "completed": counts["COMPLETED"],
        "starvations": counts["STARVED"],
        "immobilized": counts["IMMOBILIZED"],
        "timeouts": counts["TIMEOUT"],
        "sut_faults": counts["SUT_FAULT"],
        "sut_faults_by_kind": dict(
            sorted(Counter(r.get("sut_fault") for r in results if r.get("sut_fault")).items())
        ),
        "failures": n - counts["COMPLETED"],
        "mttf_ticks": float(np.mean([r["ticks"] for r in failed])) if failed else None,
        "mean_fuel_on_arrival": float(np.mean(arrived)) if arrived else None,
        "service": service,
        "service_check": service_share_checks(service, interdiction_rate),
        "first_service": first,
        "first_service_check": service_share_checks(first, interdiction_rate),
    }


def episode_rows(tasks: Sequence[Task], results: Sequence[dict[str, Any] | None]) -> list[dict]:
    """One flat row per episode (for CSV and figures); an ERROR row has outcome ``ERROR`` and
    no figures."""
    rows = []
    for t, r in zip(tasks, results, strict=True):
        if r is None:
            continue
        if is_error(r):
            r = {"outcome": ERROR, "ticks": None}
        ep = t.params["episode"]
        svc = r.get("service", {})
        rows.append(
            {
                "condition": t.params["condition"],
                "run": t.params["run"],
                "seed": t.seed,
                "sut": ep["sut"],
                "physics": ep["backend"],
                "interdiction_rate": ep["logistics"]["interdiction_rate"],
                "outcome": r["outcome"],
                "ticks": r["ticks"],
                "fuel_on_arrival_pct": r.get("fuel_on_arrival_pct"),
                "distance_m": r.get("distance_m"),
                "service_success": svc.get("success", 0),
                "service_denial": svc.get("denial", 0),
                "service_latency": svc.get("latency", 0),
                "first_service": (r.get("service_sequence") or [None])[0],
                "hull_collisions": r.get("hull_collisions"),
                "mean_slip": r.get("mean_slip"),
            }
        )
    return rows


def first_service_draws(seeds: Sequence[int]) -> dict[str, Any] | None:
    """Diagnostic: the first uniform draw of each episode's service stream, and its KS test.

    A run's first resupply trial is SUCCESS when this draw ``u < 1 - p`` (paper eq. 6), so the
    first-request success share at every p is the empirical CDF of these draws at ``1 - p``.
    In a paired design every rate and planner reuses the same draws: one unlucky sample of
    seeds moves all first-request checks together. This names that case instead of hiding it.

    Returns:
        ``{"n", "ks_p_value", "ecdf": {"0.4": share of u < 0.4, ...}}``, or None when the kernel
        does not expose its seed streams.
    """
    from scipy import stats

    try:
        from mjtestbed.kernel.scenario import SeedStreams
    except ImportError:  # pragma: no cover - kernel internals moved
        return None
    u = np.array([np.random.default_rng(SeedStreams.from_seed(s).service).random() for s in seeds])
    if u.size == 0:
        return None
    return {
        "n": int(u.size),
        "ks_p_value": float(stats.kstest(u, "uniform").pvalue),
        "ecdf": {f"{q:.1f}": float(np.mean(u < q)) for q in (0.4, 0.5, 0.6, 0.7, 0.8, 0.9)},
    }


def stream_check(diag: dict[str, Any] | None) -> dict[str, Any] | None:
    """The check row of :func:`first_service_draws` (None when there is no diagnostic)."""
    if diag is None:
        return None
    check = {
        "name": "diagnostic: the first service draws of the run seeds are uniform "
        "(Kolmogorov-Smirnov, 5%)",
        "passed": diag["ks_p_value"] >= 0.05,
        "detail": f"{diag['n']} draws, KS p = {diag['ks_p_value']:.4f}; share below 0.4 / 0.6 / "
        f"0.8: {diag['ecdf']['0.4']:.2f} / {diag['ecdf']['0.6']:.2f} / {diag['ecdf']['0.8']:.2f}",
    }
    return judged(check, diag["n"])
