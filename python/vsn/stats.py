"""Results with their uncertainty, computed by vsn's Rust core (``vsn::stats``) exactly as
``vsn table`` and ``vsn compare`` compute them: the interquartile mean over runs with its
stratified bootstrap interval and the probability of improvement (as rliable defines them), and
the exact McNemar test of paired successes (as ``scipy.stats.binomtest``). Every resampling is
seeded, so the same call gives the same numbers."""

from __future__ import annotations

from . import _core

#: Bootstrap resamples unless told otherwise.
RESAMPLES = 10_000


def iqm(strata, *, resamples: int = RESAMPLES, confidence: float = 0.95, seed: int = 0):
    """``(iqm, low, high)`` of the scores in ``strata``: a list of the runs' scores per task (one
    list for one task), the interval a stratified bootstrap percentile interval."""
    return _core.iqm_interval([[float(v) for v in s] for s in strata], int(resamples), float(confidence), int(seed))


def probability_of_improvement(x, y, *, resamples: int = RESAMPLES, confidence: float = 0.95, seed: int = 0):
    """``(p, low, high)``: the probability that a run scoring as ``x`` does beats one of ``y``."""
    return _core.probability_of_improvement([float(v) for v in x], [float(v) for v in y], int(resamples),
                                            float(confidence), int(seed))


def mcnemar(only_a: int, only_b: int) -> float:
    """The exact McNemar test's two-sided p-value for the episodes only A and only B solved."""
    return _core.mcnemar_exact(int(only_a), int(only_b))
