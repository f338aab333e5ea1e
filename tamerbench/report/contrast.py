"""One two-arm comparison of runs: paired or Welch t-test, equivalence, effect size, power.

Data convention: an *arm* is the runs of one condition (one scalar per run, e.g. its mean
reward) with each run's replicate index. Replicate r of every condition of a study shares
its environment stream (common random numbers), so two arms of one study with the same
replicates are compared run for run: a paired t-test (``scipy.stats.ttest_rel``) on the
replicate-matched differences. Otherwise Welch's t-test (``ttest_ind(equal_var=False)``).

``alternative`` is "two-sided", "greater" (arm a > arm b), "less" (a < b) or "equivalent"
(|mean a - mean b| < D_REF pooled SDs: two one-sided tests, statsmodels ``ttost_*``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from scipy import special
from statsmodels.stats.meta_analysis import effectsize_smd
from statsmodels.stats.weightstats import ttost_ind, ttost_paired

from tamerbench.report import power as pw

D_REF = 0.8
"""Smallest effect of interest (Cohen's d, a "large" effect): a comparison whose design has
less than POWER power to detect it is underpowered, and equivalence means |d| < D_REF."""
POWER = 0.8
ALTERNATIVES = ("two-sided", "greater", "less", "equivalent")


def matched(a: np.ndarray, b: np.ndarray, rep_a: np.ndarray | None,
            rep_b: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """The arms ordered by replicate if they hold the same distinct replicates, else None."""
    if rep_a is None or rep_b is None or a.size < 2 or a.size != b.size:
        return None
    ra, rb = np.asarray(rep_a), np.asarray(rep_b)
    if len(np.unique(ra)) != ra.size or set(ra.tolist()) != set(rb.tolist()):
        return None
    return a[np.argsort(ra, kind="stable")], b[np.argsort(rb, kind="stable")]


def _quiet(fn: Any, *args: Any, **kw: Any) -> Any:
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kw)


def _hedges(a: np.ndarray, b: np.ndarray, confidence: float) -> tuple[float, float, float]:
    """Hedges' g of a vs b with its normal-approximation CI (variance from statsmodels)."""
    if min(a.size, b.size) < 2:
        return np.nan, np.nan, np.nan
    g, var = _quiet(effectsize_smd, a.mean(), a.std(ddof=1), a.size, b.mean(), b.std(ddof=1),
                    b.size)
    half = special.ndtri(0.5 + confidence / 2) * np.sqrt(var)  # scipy.stats.norm.ppf
    return float(g), float(g - half), float(g + half)


class TTest(NamedTuple):
    """A t statistic with its degrees of freedom and the standard error of the difference."""

    statistic: float
    df: float
    se: float
    diff: float

    def pvalue(self, alternative: str) -> float:
        """p-value for "two-sided", "greater" (diff > 0) or "less"."""
        # scipy.stats.t.sf(t, df) is special.stdtr(df, -t) and cdf(t, df) stdtr(df, t)
        if alternative == "greater":
            return float(special.stdtr(self.df, -self.statistic))
        if alternative == "less":
            return float(special.stdtr(self.df, self.statistic))
        return float(2 * special.stdtr(self.df, -abs(self.statistic)))

    def interval(self, confidence: float) -> tuple[float, float]:
        """Two-sided ``confidence`` interval of the difference."""
        half = special.stdtrit(self.df, 0.5 + confidence / 2) * self.se  # t.ppf
        return self.diff - half, self.diff + half


def ttest(a: np.ndarray, b: np.ndarray, pair: tuple | None) -> TTest:
    """Paired t-test on ``pair`` (replicate-matched a, b), else Welch's t-test of a vs b.

    The same statistics as ``scipy.stats.ttest_rel`` / ``ttest_ind(equal_var=False)``,
    computed in closed form (tests check the agreement); NaN when undefined.
    """
    with np.errstate(all="ignore"):
        if pair is not None:
            d = pair[0] - pair[1]
            se = d.std(ddof=1) / np.sqrt(d.size)
            df = d.size - 1.0
        else:
            va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
            se = np.sqrt(va + vb)
            df = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
        diff = float(a.mean() - b.mean())
        t = diff / se if se > 0 else np.nan
    return TTest(float(t), float(df), float(se), diff)


def _pooled_sd(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1))
                         / (a.size + b.size - 2)))


def _tost(a: np.ndarray, b: np.ndarray, pair: tuple | None) -> float:
    margin = D_REF * _pooled_sd(a, b)
    if not np.isfinite(margin) or margin == 0:
        return np.nan
    if pair is not None:
        p, _, _ = _quiet(ttost_paired, pair[0], pair[1], -margin, margin)
    else:
        p, _, _ = _quiet(ttost_ind, a, b, -margin, margin, usevar="unequal")
    return float(p)


def design_power(n_a: int, n_b: int, alpha: float, alternative: str) -> float:
    """Power to detect d = D_REF with min(n_a, n_b) runs per group (two-sample t-test).

    One-sided for "greater"/"less"; two-sided for "two-sided"; for "equivalent" the
    power of the two one-sided tests to show equivalence at a true difference of 0,
    2 P(one-sided rejects at D_REF) - 1. Independent-sample power is used for paired
    tests as well: the across-replicate correlation is not known before the data.
    """
    n = min(n_a, n_b)
    if alternative == "equivalent":
        return max(0.0, 2 * pw.power_at(D_REF, n, alpha, "greater") - 1) if n >= 2 else np.nan
    return pw.power_at(D_REF, n, alpha, alternative)


def compare(a: Sequence[float], b: Sequence[float], alternative: str = "two-sided",
            alpha: float = 0.05, rep_a: Sequence[int] | None = None,
            rep_b: Sequence[int] | None = None, confidence: float = 0.95) -> dict[str, Any]:
    """Compare arm ``a`` with arm ``b`` (one value per run); see the module docstring.

    Pass ``rep_a``/``rep_b`` (replicate indices) only when both arms come from one study:
    they are then paired by replicate if they hold the same replicates. Returns the test
    used, group sizes and means, ``diff`` = mean a - mean b with its two-sided
    ``confidence`` CI, ``t``, ``df``, ``p`` (for ``alternative``; TOST p for
    "equivalent"), ``significant`` (p < alpha), ``direction`` ("better"/"worse": the sign
    of diff when a two-sided test is significant), Hedges' g with its CI, ``corr`` (the
    across-replicate Pearson correlation of paired arms), ``power`` (design_power),
    ``underpowered`` (power < POWER) and ``runs_needed`` (runs per group to detect the
    observed g with POWER at alpha, for a result that is not significant).
    """
    if alternative not in ALTERNATIVES:
        raise ValueError(f"alternative must be one of {ALTERNATIVES}, got {alternative!r}")
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    pair = matched(a, b, None if rep_a is None else np.asarray(rep_a),
                   None if rep_b is None else np.asarray(rep_b))
    res = ttest(a, b, pair)
    ci_low, ci_high = res.interval(confidence)
    side = "two-sided" if alternative == "equivalent" else alternative
    p = _tost(a, b, pair) if alternative == "equivalent" else res.pvalue(side)
    g, g_low, g_high = _hedges(a, b, confidence)
    corr = _quiet(np.corrcoef, *pair)[0, 1] if pair is not None else np.nan
    power = design_power(a.size, b.size, alpha, alternative)
    sig = bool(np.isfinite(p) and p < alpha)
    return dict(
        test=("paired t" if pair is not None else "Welch t")
        + (" (TOST)" if alternative == "equivalent" else ""),
        alternative=alternative, n_a=a.size, n_b=b.size, mean_a=float(a.mean()),
        mean_b=float(b.mean()), diff=res.diff, ci_low=float(ci_low),
        ci_high=float(ci_high), t=res.statistic, df=float(res.df), p=p,
        significant=sig, direction=_direction(sig, alternative, a.mean() - b.mean()),
        g=g, g_low=g_low, g_high=g_high, corr=float(corr), power=power,
        underpowered=bool(not np.isfinite(power) or power < POWER),
        runs_needed=np.nan if sig or alternative == "equivalent"
        else pw.runs_needed(g, alpha, POWER, side))


def _direction(sig: bool, alternative: str, diff: float) -> str:
    if not sig or alternative == "equivalent":
        return ""
    if alternative == "greater":
        return "better"
    if alternative == "less":
        return "worse"
    return "better" if diff > 0 else "worse"
