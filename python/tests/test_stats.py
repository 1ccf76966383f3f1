"""vsn's statistics (the Rust core's, as `vsn table` and `vsn compare` use them) against the
reference implementations: rliable's interquartile mean, stratified bootstrap intervals and
probability of improvement, and scipy's exact binomial test for McNemar's."""

import numpy as np
import pytest
import scipy.stats
from rliable import library as rly
from rliable import metrics

import vsn.stats

REPS = 20_000
# The bootstrap's own noise at REPS resamples on a handful of runs: the interval's ends from two
# different random streams differ by about this much.
NOISE = 0.02
# The probability of improvement of 5 runs against 5 takes steps of 1/25: rliable's own lower end
# for the pair below is 0.52 or 0.56 by numpy seed (seeds 0 to 5 at 20,000 resamples), one step.
POI_NOISE = 0.045


def _rliable_iqm(scores):
    est, ci = rly.get_interval_estimates({"x": scores}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=REPS)
    return est["x"][0], ci["x"][0][0], ci["x"][1][0]


@pytest.mark.parametrize(
    "scores",
    [
        np.array([[0.78], [0.84], [0.61], [0.90], [0.72]]),  # five seeds of one cell
        np.array([[0.07, 0.78], [0.12, 0.84], [0.02, 0.61], [0.18, 0.90], [0.09, 0.72], [0.11, 0.66]]),  # two tasks
        np.random.default_rng(7).uniform(0, 1, (10, 3)),
    ],
)
def test_iqm_and_its_interval_match_rliable(scores):
    value, low, high = vsn.stats.iqm([scores[:, t] for t in range(scores.shape[1])], resamples=REPS, seed=0)
    ref_value, ref_low, ref_high = _rliable_iqm(scores)
    assert value == pytest.approx(ref_value, abs=1e-12), "the same estimate"
    assert low == pytest.approx(ref_low, abs=NOISE) and high == pytest.approx(ref_high, abs=NOISE)
    assert vsn.stats.iqm([scores[:, 0]], seed=0) == vsn.stats.iqm([scores[:, 0]], seed=0), "seeded"


def test_the_probability_of_improvement_matches_rliable():
    x = np.array([[0.78], [0.84], [0.61], [0.90], [0.72]])
    y = np.array([[0.07], [0.12], [0.80], [0.18], [0.61]])
    value, low, high = vsn.stats.probability_of_improvement(x[:, 0], y[:, 0], resamples=REPS, seed=0)
    assert value == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
    est, ci = rly.get_interval_estimates({"xy": [x, y]}, metrics.probability_of_improvement, reps=REPS)
    assert low == pytest.approx(ci["xy"][0], abs=POI_NOISE) and high == pytest.approx(ci["xy"][1], abs=POI_NOISE)


@pytest.mark.parametrize("only_a, only_b", [(0, 0), (0, 5), (1, 10), (7, 7), (13, 4), (72, 1), (400, 600)])
def test_mcnemar_is_scipys_exact_binomial_test(only_a, only_b):
    n = only_a + only_b
    expected = 1.0 if n == 0 else scipy.stats.binomtest(only_a, n, 0.5).pvalue
    assert vsn.stats.mcnemar(only_a, only_b) == pytest.approx(expected, rel=1e-9, abs=1e-300)


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(ValueError, match="resamples: 0 is out of range"):
        vsn.stats.iqm([[0.5, 0.6]], resamples=0)
    with pytest.raises(ValueError, match="confidence: 1.5 is out of range"):
        vsn.stats.iqm([[0.5, 0.6]], confidence=1.5)
