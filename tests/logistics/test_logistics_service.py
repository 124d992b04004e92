"""Resupply trials (paper eq. 6): outcome frequencies within binomial bounds."""

import numpy as np
import pytest
from scipy.stats import binom

from mjtestbed.enums import ServiceOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.logistics import draw_outcomes, outcome_probabilities, resupply_trial

N_TRIALS = 10_000
ALPHA = 1e-6  # two-sided miss chance per bound: a correct sampler essentially never fails


@pytest.mark.parametrize("p", [0.0, 0.1, 0.4, 0.6])
def test_outcome_frequencies_within_binomial_bounds(p):
    rng = np.random.default_rng(np.random.SeedSequence(20260514).spawn(1)[0])
    outcomes = [resupply_trial(p, rng) for _ in range(N_TRIALS)]
    counts = {o: outcomes.count(o) for o in ServiceOutcome}
    for outcome, q in outcome_probabilities(p).items():
        lo, hi = binom.interval(1.0 - ALPHA, N_TRIALS, q)
        assert lo <= counts[outcome] <= hi, (p, outcome, counts[outcome], (lo, hi))
    if p == 0.0:
        assert counts[ServiceOutcome.SUCCESS] == N_TRIALS


def test_paper_split_at_p_040_is_60_20_20():
    probs = outcome_probabilities(0.4)
    assert probs == {
        ServiceOutcome.SUCCESS: pytest.approx(0.6),
        ServiceOutcome.DENIAL: pytest.approx(0.2),
        ServiceOutcome.LATENCY: pytest.approx(0.2),
    }


def test_vectorised_draws_match_single_trials_and_permissive_draws_nothing():
    codes = draw_outcomes(0.4, 500, rng=7)
    rng = np.random.default_rng(7)
    singles = [resupply_trial(0.4, rng) for _ in range(500)]
    assert [list(ServiceOutcome)[c] for c in codes] == singles
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    assert resupply_trial(0.0, g1) is ServiceOutcome.SUCCESS
    assert g1.random() == g2.random()  # p = 0 left the stream untouched


@pytest.mark.parametrize("p", [-0.01, 1.5, float("nan")])
def test_rate_outside_unit_interval_is_refused(p):
    with pytest.raises(ConfigError, match=r"interdiction_p=.* is outside"):
        resupply_trial(p, 0)
