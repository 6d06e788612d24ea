"""Binomial statistics of Monte Carlo proportions (P(phase 3)): error and interval."""
from __future__ import annotations

import numpy as np
from scipy.stats import binomtest

__all__ = ["mc_error", "wilson_interval"]


def mc_error(p, n: int):
    """Monte Carlo (standard) error sqrt(p (1 - p) / n) of a proportion p of n samples.

    p : float or numpy array (dimensionless, in [0, 1]); n : number of samples >= 1.
    Returns the same kind as p (a numpy float for a float).
    """
    return np.sqrt(p * (1.0 - p) / n)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (sensible also at 0 or n successes).

    ``scipy.stats.binomtest(successes, n).proportion_ci(confidence, "wilson")``; (nan, nan)
    for n = 0.
    """
    if n == 0:
        return float("nan"), float("nan")
    ci = binomtest(int(successes), int(n)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)
