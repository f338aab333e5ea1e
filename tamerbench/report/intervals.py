"""Interval estimates in the manner of rliable, through numpy and scipy.

Data convention: ``values`` is a 1-D array of per-run scores (one scalar per run, e.g. its
mean reward; the run is the unit of analysis) and ``strata`` an equally long array of
labels (e.g. the task): a *stratified* bootstrap resamples runs with replacement within
each stratum, keeping every stratum's run count. Frames are the *run frame* of
:func:`tamerbench.report.stats.per_run_metrics`.

- point estimates: mean, median and interquartile mean (IQM: the mean of the middle 50%,
  ``scipy.stats.trim_mean(x, 0.25)``), each with a percentile stratified-bootstrap CI;
- probability of improvement P(X > Y) + P(X = Y) / 2 between two arms, with its CI;
- performance profiles: the fraction of runs scoring above each threshold tau, with a band.

Every resample is drawn at once as an index matrix (resamples x runs): no Python loop per
resample. Every generator passed in is used.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from tamerbench.report.stats import Interval

N_RESAMPLES = 2000


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean along ``axis``: trim 25% at each end, average the rest."""
    return stats.trim_mean(np.asarray(x, dtype=float), 0.25, axis=axis)


ESTIMATORS: dict[str, Callable[..., np.ndarray]] = {
    "mean": lambda x, axis=-1: np.mean(x, axis=axis),
    "median": lambda x, axis=-1: np.median(x, axis=axis),
    "iqm": iqm,
}


def bootstrap_indices(strata: Sequence[Any] | np.ndarray, rng: np.random.Generator,
                      n_resamples: int = N_RESAMPLES) -> np.ndarray:
    """A resamples x runs index matrix: each row resamples every stratum within itself.

    Column j of a row holds a run of the same stratum as run j (runs of a stratum may
    be anywhere in ``strata``).
    """
    strata = np.asarray(strata)
    out = np.empty((n_resamples, strata.size), dtype=np.intp)
    for s in np.unique(strata):  # loop over strata, not over resamples
        members = np.flatnonzero(strata == s)
        out[:, members] = members[rng.integers(0, members.size, (n_resamples, members.size))]
    return out


def _percentile(boot: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    tail = 100 * (1 - confidence) / 2
    return np.percentile(boot, tail, axis=0), np.percentile(boot, 100 - tail, axis=0)


def stratified_bootstrap_ci(values: Sequence[float], statistic: Callable[..., np.ndarray],
                            rng: np.random.Generator,
                            strata: Sequence[Any] | None = None,
                            n_resamples: int = N_RESAMPLES,
                            confidence: float = 0.95) -> Interval:
    """``statistic(values)`` with its percentile stratified-bootstrap CI.

    ``statistic(x, axis)`` reduces along ``axis``. One stratum when ``strata`` is None.
    Fewer than 2 runs: NaN bounds (``rng`` is then not drawn from).
    """
    x = np.asarray(values, dtype=float)
    est = float(statistic(x, axis=-1))
    if x.size < 2:
        return Interval(est, np.nan, np.nan)
    idx = bootstrap_indices(np.zeros(x.size) if strata is None else strata, rng, n_resamples)
    low, high = _percentile(statistic(x[idx], axis=1), confidence)
    return Interval(est, float(low), float(high))


def interval_estimates(runs: pd.DataFrame, by: Sequence[str], rng: np.random.Generator,
                       metrics: Sequence[str] = ("mean_reward", "end_reward"),
                       n_resamples: int = N_RESAMPLES, confidence: float = 0.95,
                       strata: str | None = None) -> pd.DataFrame:
    """Per group of the run frame, metric and estimator: estimate and bootstrap CI.

    Estimators: mean, median, IQM; strata: the ``strata`` column, else one per group.
    Long format: ``[*by, metric, estimator, n, estimate, low, high]``.
    """
    rows = []
    for key, g in runs.groupby(list(by), sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        s = None if strata is None else g[strata].to_numpy()
        for metric in metrics:
            for name, fn in ESTIMATORS.items():
                iv = stratified_bootstrap_ci(g[metric], fn, rng, s, n_resamples, confidence)
                rows.append((*key, metric, name, len(g), *iv))
    return pd.DataFrame(rows, columns=[*by, "metric", "estimator", "n", "estimate", "low",
                                       "high"])


def probability_of_improvement(x: Sequence[float], y: Sequence[float]) -> float:
    """P(X > Y) + P(X = Y) / 2 over all pairs of a run of x and a run of y."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return float(_poi(x[None, :], y[None, :])[0])


def _poi(xb: np.ndarray, yb: np.ndarray) -> np.ndarray:
    """Row-wise P(X > Y) + P(X = Y) / 2 of resamples x runs matrices ``xb``, ``yb``."""
    gt = (xb[:, :, None] > yb[:, None, :]).mean(axis=(1, 2))
    eq = (xb[:, :, None] == yb[:, None, :]).mean(axis=(1, 2))
    return gt + 0.5 * eq


def poi_interval(x: Sequence[float], y: Sequence[float], rng: np.random.Generator,
                 n_resamples: int = N_RESAMPLES, confidence: float = 0.95) -> Interval:
    """Probability of improvement of x over y with its bootstrap CI.

    Each arm is resampled within itself (the bootstrap is stratified by arm).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    est = probability_of_improvement(x, y)
    if min(x.size, y.size) < 2:
        return Interval(est, np.nan, np.nan)
    xb = x[rng.integers(0, x.size, (n_resamples, x.size))]
    yb = y[rng.integers(0, y.size, (n_resamples, y.size))]
    low, high = _percentile(_poi(xb, yb), confidence)
    return Interval(est, float(low), float(high))


def poi_matrix(arms: Mapping[str, Sequence[float]], rng: np.random.Generator,
               n_resamples: int = N_RESAMPLES) -> pd.DataFrame:
    """P(row arm > column arm) for every ordered pair of ``arms`` (label -> per-run values).

    Long format: ``row``, ``col``, ``poi``, ``low``, ``high``; the diagonal is 0.5.
    """
    rows = []
    for a, xa in arms.items():
        for b, xb in arms.items():
            iv = Interval(0.5, np.nan, np.nan) if a == b else poi_interval(xa, xb, rng,
                                                                            n_resamples)
            rows.append((a, b, *iv))
    return pd.DataFrame(rows, columns=["row", "col", "poi", "low", "high"])


def performance_profile(values: Sequence[float], taus: Sequence[float]) -> np.ndarray:
    """Fraction of runs whose score is above each threshold in ``taus``."""
    x, t = np.asarray(values, dtype=float), np.asarray(taus, dtype=float)
    return (x[:, None] > t[None, :]).mean(axis=0)


def profile_band(values: Sequence[float], taus: Sequence[float], rng: np.random.Generator,
                 n_resamples: int = N_RESAMPLES, confidence: float = 0.95
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap band of the performance profile (resamples x taus at once)."""
    x, t = np.asarray(values, dtype=float), np.asarray(taus, dtype=float)
    xb = x[rng.integers(0, x.size, (n_resamples, x.size))]
    prof = (xb[:, :, None] > t[None, None, :]).mean(axis=1)
    return _percentile(prof, confidence)


def reward_bounds(task: str, variant: str) -> tuple[float, float]:
    """The range a run's mean (or end-run) reward can take, from the variant's step cap.

    Mountain car: -1 per step up to the cap, 0 at best. Cart pole: +1 per step up to the
    cap; rl-library gives -1 on the failing step, so a run can score as low as -1.
    """
    from tamerbench.spec import VARIANT_DEFAULTS

    cap = float(VARIANT_DEFAULTS[(task, variant)]["max_steps"])
    if task == "mountain_car":
        return -cap, 0.0
    return (-1.0 if variant == "rl-library" else 0.0), cap
