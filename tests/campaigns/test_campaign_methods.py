"""Search methods on synthetic objectives with known failure probabilities."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.campaigns.methods import (
    METHODS,
    first_violation,
    make_method,
    search,
    wilson,
)
from mjtestbed.errors import ConfigError

P_CORNER = 0.03 * 0.05  # both coordinates in their top 3 % and 5 %: 1.5e-3


def corner(u: np.ndarray, start: int) -> np.ndarray:
    return np.maximum(0.97 - u[:, 0], 0.95 - u[:, 1])


def half(u: np.ndarray, start: int) -> np.ndarray:
    return u[:, 0] - 0.2  # violated on u0 < 0.2: P = 0.2


def test_cross_entropy_estimate_is_unbiased_and_covers_a_rare_probability():
    est, covered = [], 0
    for rep in range(40):
        e = search(make_method("cross-entropy", 2, 1500, rep), corner).estimate()
        est.append(e.estimate)
        covered += e.ci_low <= P_CORNER <= e.ci_high
    est = np.array(est)
    # unbiased: the mean of 40 estimates is within 3 standard errors of the truth
    assert abs(est.mean() - P_CORNER) < 3 * est.std(ddof=1) / np.sqrt(est.size)
    assert covered >= 33  # 95 % intervals: >= 33 of 40 holds with probability > 0.99
    assert np.median(np.abs(est / P_CORNER - 1)) < 0.2  # 1500 episodes: ~10 % relative error
    # plain Monte Carlo with the same 1500 episodes expects 2.2 violations: no such precision


@pytest.mark.parametrize("name", ["random", "sobol", "lhs"])
def test_designs_estimate_the_share_with_a_wilson_interval(name):
    m = search(make_method(name, 3, 2000, 7), half)
    e = m.estimate()
    assert e.ci_low <= 0.2 <= e.ci_high
    assert (e.ci_low, e.ci_high) == wilson(round(e.estimate * 2000), 2000)
    if name != "random":  # stratified designs put exactly 20 % of the points below 0.2
        assert e.estimate == pytest.approx(0.2, abs=1e-3)


def test_wilson_interval():
    lo, hi = wilson(0, 100)
    assert lo == pytest.approx(0.0, abs=1e-15) and hi == pytest.approx(0.037, abs=1e-3)
    lo, hi = wilson(50, 100)
    assert (lo, hi) == pytest.approx((0.4038, 0.5962), abs=1e-4)


@pytest.mark.parametrize("name", ["optuna-tpe", "local"])  # CMA-ES: benchmarks/campaign.py
def test_falsifiers_find_the_corner_faster_than_random(name):
    def hits(method: str) -> float:
        runs = [
            first_violation(
                search(
                    make_method(method, 2, 3000, s), corner, stop_at_first_violation=True
                ).history.robustness
            )
            for s in range(6)
        ]
        return float(np.median([r or 3000 for r in runs]))

    assert hits(name) * 3 < hits("random")


@pytest.mark.parametrize("name", METHODS)
def test_same_seed_same_points_and_budget_respected(name):
    a = search(make_method(name, 2, 40, 3), corner)
    b = search(make_method(name, 2, 40, 3), corner)
    assert np.array_equal(np.array(a.history.u), np.array(b.history.u))
    assert a.evaluated == 40
    assert all(((0 <= u) & (u < 1)).all() for u in a.history.u)
    if name.startswith("optuna") or name == "local":
        assert a.estimate().estimate is None  # a falsifier gives no probability


def test_local_search_restarts_from_a_passing_local_minimum():
    """A bowl whose bottom passes (robustness 0.2 at a) beside a small failure disc at c."""
    a, c = np.array([0.3, 0.3]), np.array([0.8, 0.75])

    def decoy(u: np.ndarray, start: int) -> np.ndarray:
        return np.minimum(
            0.2 + np.linalg.norm(u - a, axis=1), 2 * (np.linalg.norm(u - c, axis=1) - 0.06)
        )

    m = search(make_method("local", 2, 2000, 4), decoy, stop_at_first_violation=True)
    assert m.history.robustness[-1] < 0 and m.restarts >= 1
    near_a = np.linalg.norm(np.array(m.history.u[: m.origin]) - a, axis=1).min()
    assert near_a < 0.05  # it had descended into the decoy before restarting


def test_local_search_batches_and_options():
    m = search(make_method("local", 3, 30, 1, batch=4, startup=6), corner)
    assert m.evaluated == 30
    assert len(m.history.u) == 30
    with pytest.raises(ConfigError, match=r"overshoot=0\.5 is below 1"):
        make_method("local", 2, 10, 0, overshoot=0.5)
    with pytest.raises(ConfigError, match=r"method 'optuna-tpe' has no option 'sigma0'"):
        make_method("optuna-tpe", 2, 10, 0, sigma0=0.2)


def test_bad_method_and_options():
    with pytest.raises(ConfigError, match="method='annealing' is unknown"):
        make_method("annealing", 2, 10, 0)
    with pytest.raises(ConfigError, match="no option 'popsize'"):
        make_method("cross-entropy", 2, 10, 0, popsize=3)
    with pytest.raises(ConfigError, match=r"quantile=1\.5 is outside"):
        make_method("ce", 2, 10, 0, quantile=1.5)
