"""The storm study: the paper's greedy (plans once) against greedy that replans, paired."""

from __future__ import annotations

import json

from mjtestbed.experiments.storm import main, storm_tasks, summarise_storm


def test_the_study_pairs_the_suts_and_reports_survival_with_intervals(capsys, tmp_path):
    assert main(["--runs", "1", "--workers", "1", "--json", "--out", str(tmp_path / "s")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert list(s["suts"]) == ["greedy", "replanning"] and s["errors"] == 0
    for v in s["suts"].values():
        assert v["runs"] == 1 and sum(v["outcomes"].values()) == 1
        assert 0.0 <= v["ci_low"] <= v["survival"] <= v["ci_high"] <= 1.0
    assert 0.0 < s["corridor_drowned"]["mean"] < 1.0  # the storm drowns some of the corridor
    seeds = {t.params["sut"]: t.seed for t in storm_tasks({}, ["greedy", "replanning"], 1, 2026)}
    assert seeds["greedy"] == seeds["replanning"]  # run i of each SUT: the same seed


def test_the_paired_difference_and_the_refusals():
    rows = [
        {"sut": sut, "run": i, "outcome": o, "corridor_cells": 10, "corridor_drowned": 2}
        for i, (a, b) in enumerate([("COMPLETED", "COMPLETED"), ("IMMOBILIZED", "COMPLETED")])
        for sut, o in (("greedy", a), ("replanning", b))
    ]
    s = summarise_storm(rows, ["greedy", "replanning"])
    assert s["suts"]["greedy"]["survived"] == 1 and s["suts"]["replanning"]["survived"] == 2
    assert s["differences"]["replanning"]["mean"] == 0.5
    assert s["corridor_drowned"]["mean"] == 0.2
    assert main(["--suts", "greedy"]) == 2 and main(["--suts", "greedy,bogus"]) == 2
