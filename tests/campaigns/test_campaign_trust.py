"""Estimates that never overclaim, and inputs that are refused in one line.

The estimators are checked against known failure probabilities on synthetic robustness
functions of the unit cube (the cube's uniform measure is the space's nominal distribution),
beside Monte Carlo on the same budget and seeds.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from mjtestbed.campaigns.methods import make_method, search, zero_hit_upper
from mjtestbed.campaigns.space import Parameter, parse_space
from mjtestbed.errors import ConfigError

SEEDS = range(10)


def halfspace(p: float):
    """Violations where u0 < p (P = p); robustness falls toward them: CE finds them."""
    return lambda u, start: u[:, 0] - p


def deceptive(p: float):
    """Violations where u0 > 1 - p (P = p), but robustness falls toward u0 = 0: the levels
    drift away from the failures, as in the contested-resupply space where CE saw none."""
    return lambda u, start: np.where(u[:, 0] > 1 - p, -1.0, u[:, 0])


def _estimates(method: str, f, budget: int):
    return [search(make_method(method, 2, budget, s), f).estimate() for s in SEEDS]


def test_cross_entropy_matches_monte_carlo_where_it_finds_the_failures():
    p = 0.002
    ce, mc = (
        _estimates("cross-entropy", halfspace(p), 2000),
        _estimates("random", halfspace(p), 2000),
    )
    for est in (ce, mc):
        assert sum(e.ci_low <= p <= e.ci_high for e in est) >= 8  # 95 % intervals, 10 seeds
        assert all(e.ci_high > e.ci_low for e in est)
    assert all(e.estimate is not None and e.warning is None for e in ce)
    # importance sampling earns its keep: its intervals are far narrower than Monte Carlo's
    width = lambda est: np.median([e.ci_high - e.ci_low for e in est])  # noqa: E731
    assert width(ce) < width(mc) / 3


@pytest.mark.parametrize("budget", [300, 500])
def test_cross_entropy_that_never_reaches_a_failure_says_so_with_an_honest_bound(budget):
    p = 0.0026  # the contested-resupply space's P, where CE reported [0, 0]
    for seed in SEEDS:
        ce = search(make_method("cross-entropy", 2, budget, seed), deceptive(p))
        e = ce.estimate()
        assert np.sum(np.array(ce.history.robustness) < 0) == 0  # it really found none
        assert e.estimate is None
        assert "found no violation" in e.warning
        assert e.ci_low == 0.0 and e.ci_high > e.ci_low  # never an interval of width 0
        # the zero-hit bound of its draws from the nominal distribution (the first level)
        n0 = int(np.sum(np.array(ce.history.stage) == 0))
        assert n0 == ce.level_size
        assert e.ci_high == pytest.approx(1 - 0.05 ** (1 / n0))
        assert e.ci_high >= p  # it holds the truth
    # and so does Monte Carlo's interval on the same budget (Wilson; rule of three at 0 hits)
    mc = _estimates("random", deceptive(p), budget)
    assert sum(e.ci_low <= p <= e.ci_high for e in mc) >= 8


def test_monte_carlo_with_zero_hits_warns_with_the_rule_of_three():
    e = search(make_method("random", 2, 400, 1), lambda u, s: np.ones(len(u))).estimate()
    assert e.estimate == 0.0 and e.ci_low < 1e-12 and e.ci_high > 0
    assert f"P(violation) < {zero_hit_upper(0, 400):.3g}" in e.warning
    assert zero_hit_upper(0, 400) == pytest.approx(1 - 0.05 ** (1 / 400))
    assert zero_hit_upper(0, 400) == pytest.approx(3 / 400, rel=0.01)


def test_error_cases_are_left_out_of_estimates():
    r = lambda u, s: np.where(u[:, 1] < 0.1, np.nan, u[:, 0] - 0.3)  # noqa: E731
    e = search(make_method("random", 2, 500, 2), r).estimate()
    assert e.samples == int(np.sum(~np.isnan(search(make_method("random", 2, 500, 2), r)
                                           .history.robustness)))  # fmt: skip
    assert "ERROR case(s) left out" in e.warning and e.ci_low <= 0.3 <= e.ci_high
    ce = search(make_method("cross-entropy", 2, 1000, 2), r).estimate()
    assert ce.estimate is not None and ce.ci_low <= 0.3 <= ce.ci_high
    for name in ("local", "optuna-tpe"):  # falsifiers go on past NaN
        m = search(make_method(name, 2, 30, 2), r)
        assert m.evaluated == 30 and np.nanmin(m.history.robustness) < 0


@pytest.mark.parametrize(
    ("option", "words"),
    [
        ("level_size=abc", "option level_size='abc' is not a whole number"),
        ("quantile=nan", "option quantile=nan is not a finite number"),
        ("level_size=2.5", "option level_size=2.5 is not a whole number"),
    ],
)
def test_a_method_option_of_the_wrong_type_is_one_line(option, words):
    from mjtestbed.cli.options import parse_set

    with pytest.raises(ConfigError, match=words.replace("(", r"\(")):
        make_method("ce", 2, 100, 0, **parse_set([option]))


def test_truncated_normal_far_in_a_tail_is_sampled_from_its_own_density():
    p = Parameter(name="a", key="k", distribution="normal", mean=0.0, std=0.01, low=0.5, high=0.9)
    u = np.random.default_rng(0).random(2000)
    x = np.array([p.value(v) for v in u])
    assert np.all((x >= 0.5) & (x <= 0.9))
    assert np.mean(x == 0.9) == 0  # it used to put every sample on the far bound
    # the conditional density: x - 0.5 ~ exponential with mean std² / (0.5 - mean)
    ref = stats.truncnorm(50.0, 90.0, loc=0.0, scale=0.01)
    assert stats.kstest(x, ref.cdf).pvalue > 0.01
    assert np.mean(x) == pytest.approx(ref.mean(), rel=1e-4)
    # a range with the mean inside keeps today's values to the bit
    q = Parameter(
        name="b", key="k", distribution="normal", mean=90.0, std=8.0, low=60.0, high=100.0
    )
    from scipy import special

    a, b = special.ndtr(-30 / 8), special.ndtr(10 / 8)
    assert q.value(0.3) == 90.0 + 8.0 * float(special.ndtri(a + 0.3 * (b - a)))


def test_truncated_normal_whose_mass_underflows_is_refused_in_one_line():
    with pytest.raises(ConfigError, match=r"no mass that double precision can sample"):
        parse_space(
            {
                "name": "s",
                "parameters": [
                    {"name": "a", "key": "logistics.interdiction_rate", "distribution": "normal",
                     "mean": 0.0, "std": 1e-300, "low": 0.5, "high": 0.9}
                ],
                "requirements": [{"name": "r", "formula": "always (fuel_pct >= 1)"}],
            }
        )  # fmt: skip


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": "disable"},
        cwd=cwd,
        timeout=240,
        check=False,
    )


def test_campaign_run_with_a_bad_option_value_is_one_line_exit_2(tmp_path):
    p = _cli("campaign", "run", "supply_run", "--method", "ce", "--option", "level_size=abc",
             "--out", str(tmp_path / "c"), cwd=tmp_path)  # fmt: skip
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines() == [
        "error: method 'cross-entropy' option level_size='abc' is not a whole number"
    ]


SPACE = (Path(__file__).parents[1] / "data" / "tiny_space.toml").read_text()
"""A tiny contested supply-run space (``{base}``: the shipped supply run), shared by tests."""


@pytest.fixture(scope="module")
def case_file(tmp_path_factory) -> Path:
    from mjtestbed.campaigns.campaign import CampaignSettings, run_campaign
    from mjtestbed.kernel.config import default_config_path

    d = tmp_path_factory.mktemp("trust")
    space = d / "tiny.toml"
    space.write_text(SPACE.format(base=default_config_path().as_posix()))
    run_campaign(space, CampaignSettings(budget=1, seed=4), d / "c", workers=1, progress=False)
    return d / "c" / "cases" / "0000.toml"


def test_an_edited_override_is_replayed_from_the_parameters_and_named(case_file, tmp_path):
    from mjtestbed.campaigns.cases import load_case, replay_case

    case = load_case(case_file)
    assert case.param_keys == {"interdiction": "logistics.interdiction_rate"}
    assert replay_case(case_file)["replay"]["identical"] is True
    old = case.params["interdiction"]
    text = case_file.read_text()
    edited = tmp_path / "edited.toml"
    edited.write_text(
        text.replace(f"interdiction = {old!r}", "interdiction = 0.9").replace(
            f'"logistics.interdiction_rate" = {old!r}', '"logistics.interdiction_rate" = 0.9'
        )
    )
    res = replay_case(edited)
    rep = res["replay"]
    assert rep["identical"] is False
    assert rep["edited"] == [f"logistics.interdiction_rate: stored {old!r}, now 0.9"]
    # the CLI says the case was edited and exits 1
    p = _cli("episode", "run", "--case", str(edited), cwd=tmp_path)
    assert p.returncode == 1
    assert "case edited:" in p.stderr and "logistics.interdiction_rate" in p.stderr


def test_edited_params_that_no_longer_match_the_overrides_are_refused(case_file, tmp_path):
    from mjtestbed.campaigns.cases import load_case

    old = load_case(case_file).params["interdiction"]
    edited = tmp_path / "params_only.toml"
    edited.write_text(
        case_file.read_text().replace(f"interdiction = {old!r}", "interdiction = 0.9")
    )
    with pytest.raises(ConfigError, match=r"\[params\] interdiction=0.9 does not match"):
        load_case(edited)
    p = _cli("episode", "run", "--case", str(edited), cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "'logistics.interdiction_rate'" in p.stderr
