"""Power of two-group comparisons of runs (``statsmodels.stats.power``).

Data convention: a comparison has ``n`` runs per group (the run is the unit of analysis);
effects are standardised mean differences (Cohen's d, or Hedges' g as its estimate).
``alternative`` is "two-sided", "greater" or "less" as in ``scipy.stats``: a one-sided
test's power depends only on |d| in the claimed direction.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import stats
from statsmodels.stats.power import TTestIndPower

ALTERNATIVES = ("two-sided", "greater", "less")


def _sm_alternative(alternative: str) -> str:
    if alternative not in ALTERNATIVES:
        raise ValueError(f"alternative must be one of {ALTERNATIVES}, got {alternative!r}")
    return "two-sided" if alternative == "two-sided" else "larger"


def detectable_effect(n_per_group: int, alpha: float = 0.05, power: float = 0.8,
                      alternative: str = "two-sided") -> float:
    """Smallest Cohen's d a two-sample t-test with ``n_per_group`` runs per group detects.

    Equal groups, level ``alpha``, probability ``power`` of rejecting; NaN below 2 runs.
    For example 40 runs per group, two-sided at 0.05: d = 0.63; 12 runs: d = 1.20.
    """
    if n_per_group < 2:
        return math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = TTestIndPower().solve_power(effect_size=None, nobs1=n_per_group, ratio=1.0,
                                        alpha=alpha, power=power,
                                        alternative=_sm_alternative(alternative))
    return float(np.asarray(d).item())


def power_at(effect: float, n_per_group: int, alpha: float = 0.05,
             alternative: str = "two-sided") -> float:
    """Power of the equal-group two-sample t-test to detect Cohen's d = |``effect``|."""
    if n_per_group < 2 or not np.isfinite(effect):
        return math.nan
    return float(TTestIndPower().power(effect_size=abs(effect), nobs1=n_per_group, ratio=1.0,
                                       alpha=alpha, alternative=_sm_alternative(alternative)))


GRID_MAX = 2000


def _power_grid(effect: float, n: np.ndarray, alpha: float, alternative: str) -> np.ndarray:
    """TTestIndPower's power for equal groups of each size in ``n`` in one vectorised call."""
    df = 2.0 * n - 2
    nc = effect * np.sqrt(n / 2.0)
    if _sm_alternative(alternative) == "larger":
        return stats.nct.sf(stats.t.isf(alpha, df), df, nc)
    crit = stats.t.isf(alpha / 2, df)
    return stats.nct.sf(crit, df, nc) + stats.nct.cdf(-crit, df, nc)


def runs_needed(effect: float, alpha: float = 0.05, power: float = 0.8,
                alternative: str = "two-sided") -> float:
    """Runs per group (rounded up) a two-sample t-test needs to detect d = |``effect``|.

    NaN for a zero or non-finite effect (no finite number of runs detects it). The t-test
    needs at least the normal approximation's n; the smallest n above it on a short
    vectorised power grid (up to GRID_MAX), else TTestIndPower's solver (tests check both).
    """
    if not np.isfinite(effect) or effect == 0:
        return math.nan
    z = stats.norm.isf(alpha if _sm_alternative(alternative) == "larger" else alpha / 2)
    guess = int(2 * ((z + stats.norm.ppf(power)) / abs(effect)) ** 2)  # normal approximation
    grid = np.arange(max(2, guess - 2), min(guess + 40, GRID_MAX) + 1)
    reach = np.nonzero(_power_grid(abs(effect), grid, alpha, alternative) >= power)[0]
    if reach.size:
        return float(grid[reach[0]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        n = TTestIndPower().solve_power(effect_size=abs(effect), nobs1=None, ratio=1.0,
                                        alpha=alpha, power=power,
                                        alternative=_sm_alternative(alternative))
    n = float(np.asarray(n).item())
    return float(max(2, math.ceil(n))) if np.isfinite(n) else math.nan
