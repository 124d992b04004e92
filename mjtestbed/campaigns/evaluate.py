"""The one task function of a campaign: run a case's episode, score its STL requirements.

Every evaluation (campaign batches, case replay, the benchmark's real episodes) goes through
:func:`run_case`, so a new kind of SUT is wired in one place. ``params`` of a case:

* ``episode``: the resolved episode config dict (space base + overrides + parameters);
* ``requirements``: ``[{"name", "formula"}]``;
* ``engine``: STL engine (``auto``, ``numpy``, ``rtamt``), optional;
* ``params``: the named parameter values (informational; the episode already holds them);
* ``sut_link``: optional external-SUT link, passed untouched to ``run_episode(sut_link=...)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mjtestbed.campaigns.modes import failure_mode
from mjtestbed.campaigns.signals import SIGNALS, SignalRecorder, signals_digest
from mjtestbed.campaigns.stl import Formula
from mjtestbed.errors import ConfigError


def compile_requirements(
    requirements: Sequence[Mapping[str, str]], engine: str = "auto"
) -> list[tuple[str, Formula]]:
    """Parse each ``{"name", "formula"}``.

    Raises:
        ConfigError: ``requirement 'name': <what is wrong, with the column>``.
    """
    out = []
    for r in requirements:
        try:
            out.append((r["name"], Formula(r["formula"], SIGNALS, engine=engine)))
        except ConfigError as exc:
            raise ConfigError(f"requirement {r['name']!r} ({r['formula']!r}): {exc}") from None
    if not out:
        raise ConfigError(
            "a campaign needs at least one requirement ([[requirements]] or --require)"
        )
    return out


def score(
    signals: Mapping[str, Any], requirements: Sequence[tuple[str, Formula]]
) -> dict[str, Any]:
    """Robustness of each requirement, their minimum, and the violated one and its clause."""
    robs = {name: f.robustness(signals) for name, f in requirements}
    worst = min(robs, key=lambda k: (robs[k], k))
    rob = robs[worst]
    violated = worst if rob < 0 else None
    clause = None
    if violated is not None:
        f = dict(requirements)[worst]
        clauses = f.conjuncts
        if len(clauses) > 1:
            vals = {c: Formula(c, SIGNALS).robustness(signals) for c in clauses}
            clause = min(vals, key=lambda c: vals[c])
        else:
            clause = f.text
    return {"robustness": rob, "requirements": robs, "violated": violated, "clause": clause}


def run_case(
    params: Mapping[str, Any], seed: int, *, record: str | Path | None = None
) -> dict[str, Any]:
    """Run one case and score it.

    Args:
        params: see the module docstring.
        seed: the episode seed.
        record: write a rerun recording of the episode here.

    Returns:
        ``{"robustness", "requirements", "violated", "clause", "outcome", "reason", "ticks",
        "mode", "signals_digest", "max_slope_deg", "summary"}`` (JSON-ready).
    """
    from mjtestbed.kernel import run_episode
    from mjtestbed.kernel.config import parse_config

    reqs = compile_requirements(params["requirements"], params.get("engine", "auto"))
    link = params.get("sut_link")
    # An external SUT (lockstep protocol, mjtestbed.sut.remote) rides in the params untouched.
    extra = {"sut_link": link} if link is not None else {}
    recorder = SignalRecorder()
    summary = run_episode(
        parse_config(params["episode"], source="case episode"),
        int(seed),
        record=record,
        on_tick=recorder,
        **extra,
    ).to_dict()
    signals = recorder.arrays()
    if signals["time_s"].size:
        scored = score(signals, reqs)
    else:  # e.g. an external SUT that never connected: nothing satisfied any requirement
        scored = {
            "robustness": -math.inf,
            "requirements": {name: -math.inf for name, _ in reqs},
            "violated": reqs[0][0],
            "clause": "the episode ended before its first tick",
        }
    max_slope = float(signals["slope_deg"].max()) if signals["slope_deg"].size else 0.0
    return {
        **scored,
        "outcome": summary["outcome"],
        "reason": summary["reason"],
        "ticks": summary["ticks"],
        "mode": failure_mode(summary, signals, scored["violated"]),
        "signals_digest": signals_digest(signals),
        "max_slope_deg": max_slope if math.isfinite(max_slope) else None,
        "summary": summary,
    }


def campaign_task(params: dict[str, Any], seed: int) -> dict[str, Any]:
    """Runner form of :func:`run_case` (``(params, seed) -> dict``, module level: it pickles)."""
    return run_case(params, seed)
