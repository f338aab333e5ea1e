"""Pure statistics of a study: per-run metrics, interval estimates, tests and effect sizes.

Data convention (restated in each docstring): the *episode frame* has one row per
episode (the columns of ``tamerbench.harness.results.load``; docs/cluster.md §The results
store); the *run frame* has one row per run with the run's descriptors and one scalar
per metric (``mean_reward``, ``end_reward``).
The run is the unit of analysis (docs/report.md §What is computed). Array functions take
``scores`` as a runs x episodes array, or one run's episodes as a 1-D array.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy import special, stats
from statsmodels.stats.meta_analysis import effectsize_smd
from statsmodels.stats.power import TTestIndPower

METRICS: dict[str, str] = {
    "mean_reward": "mean reward over the run",
    "end_reward": "end-run reward",
}
END_WINDOW: dict[str, int] = {"mountain_car": 10, "cart_pole": 5}
"""End-run window (last k episodes) per task, as in the paper (docs/report.md §What is computed)."""

RUN_COLUMNS = ("study", "condition", "seed", "replicate", "task", "variant", "technique",
               "mode", "beta", "cs", "trainer", "train_start", "train_episodes")


class Interval(NamedTuple):
    """A point estimate with the bounds of its interval."""

    estimate: float
    low: float
    high: float


class Welch(NamedTuple):
    """Welch's t-test of mean(a) - mean(b) with the CI of the difference."""

    diff: float
    low: float
    high: float
    t: float
    df: float
    p: float


def run_mean(scores: np.ndarray) -> np.ndarray:
    """Mean reward over the whole run: mean over the last axis of runs x episodes ``scores``."""
    return np.mean(np.asarray(scores, dtype=float), axis=-1)


def end_run_mean(scores: np.ndarray, k: int) -> np.ndarray:
    """End-run reward: mean of the last ``k`` episodes of runs x episodes ``scores``."""
    if k < 1:
        raise ValueError(f"end-run window must be >= 1 episode, got {k}")
    return run_mean(np.asarray(scores, dtype=float)[..., -k:])


def trainer_columns(frame: pd.DataFrame) -> list[str]:
    """Columns of ``frame`` (episode or run frame) that hold trainer parameters (``trainer_*``)."""
    return [c for c in frame.columns if c.startswith("trainer_")]


def hhat_columns(frame: pd.DataFrame) -> list[str]:
    """Columns of ``frame`` that describe the Ĥ model (``hhat_*``, e.g. a fixed model's path)."""
    return [c for c in frame.columns if c.startswith("hhat_")]


def select_rows(frame: pd.DataFrame, mask: pd.Series | np.ndarray) -> pd.DataFrame:
    """``frame[mask]``, or ``frame`` itself when the mask keeps every row (no copy).

    The report narrows its frames to one study or task many times; on a one-study,
    one-task report every such mask keeps everything, and copying a million-row frame
    for it costs more than the section that reads it.
    """
    mask = np.asarray(mask, dtype=bool)
    return frame if mask.all() else frame[mask]


def counted_episodes(episodes: pd.DataFrame) -> pd.DataFrame:
    """Rows of the episode frame that belong to the RL run.

    Sequential mode trains H-hat before the RL run and does not count those episodes
    (paper §3), so sequential rows with ``training`` set are dropped. Simultaneous
    training episodes are counted and kept.
    """
    if "training" not in episodes or "mode" not in episodes:
        return episodes
    phase1 = (episodes["mode"] == "sequential") & episodes["training"].astype(bool)
    return episodes.loc[~phase1]


def _window(task: str, end_window: int | Mapping[str, int] | None) -> int:
    if isinstance(end_window, int):
        return end_window
    return {**END_WINDOW, **(end_window or {})}.get(task, 10)


def promote_numeric(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with every object column whose non-null values are all numbers made float.

    Run files of runs without a trainer store the ``trainer_*`` parameters as nulls, so
    combining them with other runs' files can leave those columns ``object``; numeric
    parameters must stay numeric (a robustness axis, a sort order). Booleans and strings
    are left as they are.
    """
    out = {}
    for col in [c for c in frame.columns if frame[c].dtype == "object"]:
        values = frame[col].dropna()
        if len(values) and all(isinstance(v, int | float | np.integer | np.floating)
                               and not isinstance(v, bool | np.bool_) for v in values):
            out[col] = pd.to_numeric(frame[col], errors="coerce").astype(float)
    return frame.assign(**out) if out else frame


def per_run_metrics(episodes: pd.DataFrame,
                    end_window: int | Mapping[str, int] | None = None,
                    columns: Sequence[str] = (), constants: pd.DataFrame | None = None,
                    order: Sequence[str] = ()) -> pd.DataFrame:
    """The run frame: one row per ``run_id`` of the episode frame.

    Columns: the run's descriptors (RUN_COLUMNS, ``trainer_*``, ``hhat_*`` and the extra
    per-run ``columns`` present, numeric ones promoted by :func:`promote_numeric`),
    ``episodes``, ``end_window`` (k), ``mean_reward`` (mean over counted episodes) and
    ``end_reward`` (mean of the last k counted episodes; k from ``end_window``: an int for
    every task, or a task -> k mapping over END_WINDOW).

    ``constants`` and ``order``: for a lean episode frame (``tamerbench.harness.results.read``
    with ``lean``), the parameter columns it left out (one row) and the full frame's column
    order; the run frame is then the one the full frame gives.
    """
    constants = constants if constants is not None else pd.DataFrame()
    full = pd.DataFrame(columns=list(order)) if len(order) else episodes  # its columns only
    # Rows in (run_id, episode) order, found without sorting the whole (wide) frame: only
    # the runs' first rows and the rewards are taken.
    rows = np.arange(len(episodes))
    if "training" in episodes and "mode" in episodes:
        phase1 = (episodes["mode"] == "sequential").to_numpy(dtype=bool) & \
            episodes["training"].to_numpy(dtype=bool)
        rows = rows[~phase1]
    codes, _ = pd.factorize(episodes["run_id"].to_numpy()[rows], sort=True)
    rows = rows[np.lexsort((episodes["episode"].to_numpy()[rows], codes))]
    codes = np.sort(codes)
    want = (*RUN_COLUMNS, *trainer_columns(full), *hhat_columns(full), *columns)
    have = {*episodes.columns, *constants.columns}
    desc = list(dict.fromkeys(c for c in want if c in have))
    starts = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]]) if len(rows) else \
        np.array([], dtype=int)
    ends = np.r_[starts[1:], len(rows)]
    runs = episodes[["run_id", *(c for c in desc if c in episodes.columns)]] \
        .iloc[rows[starts]].reset_index(drop=True)
    if len(constants.columns):
        from tamerbench.harness.results import broadcast

        kept = constants[[c for c in constants.columns if c in desc]]
        runs = pd.concat([runs, pd.DataFrame(broadcast(kept, len(runs)))], axis=1)
        runs = runs[["run_id", *desc]]
    runs = promote_numeric(runs)
    runs["episodes"] = ends - starts
    runs["end_window"] = [_window(t, end_window) for t in runs["task"]]
    k = runs["end_window"].to_numpy()
    if len(k) and k.min() < 1:
        raise ValueError(f"end-run window must be >= 1 episode, got {k.min()}")
    reward = np.r_[episodes["reward"].to_numpy(dtype=float)[rows], 0.0]
    runs["mean_reward"] = np.add.reduceat(reward, starts) / (ends - starts) if len(starts) \
        else np.array([])
    first = np.maximum(ends - k, starts)
    ends_sum = np.add.reduceat(reward, np.column_stack([first, ends]).ravel())[::2] \
        if len(starts) else np.array([])
    runs["end_reward"] = ends_sum / (ends - first)
    return runs


def return_range(task: str, max_steps: float) -> tuple[float, float]:
    """The possible range of one episode's return with a step cap of ``max_steps``.

    Mountain car: -1 per step, so [-max_steps, 0]. Cart pole: +1 per step and at worst
    -1 on failure (Knox's copy), so [-1, max_steps].
    """
    if task == "mountain_car":
        return -float(max_steps), 0.0
    if task == "cart_pole":
        return -1.0, float(max_steps)
    raise ValueError(f"unknown task {task!r}")


DIAGNOSTICS = ("feedback_events", "presses", "active_seconds", "credit_accuracy",
               "oracle_agreement")


def trainer_diagnostics(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per condition with a trainer: what the trainer did and how good Ĥ became.

    Input: the episode frame. Sequential runs' training is phase 1, taken from the
    per-run ``phase1_*`` columns when the results have them (else from rows with
    ``training`` set, if any). Per run: training episodes recorded, feedback
    events and presses per training episode, simulated seconds the trainer was active
    (sum), credit accuracy (mean over episodes where it is defined) and ``oracle_agreement``
    of the run's last episode. Per condition: runs and, per quantity, the mean over runs
    with the smallest and largest run, formatted "mean [min, max]". Empty when no run
    has a trainer or the diagnostic columns are missing.
    """
    need = {"trainer", "training", *DIAGNOSTICS}
    if not need <= set(episodes.columns):
        return pd.DataFrame()
    used = ["run_id", "episode", "condition", "mode", "training", *DIAGNOSTICS,
            *[c for c in (*PHASE1, "train_episodes") if c in episodes.columns]]
    ep = episodes[used]  # only the columns read below: the sort copies every one
    ep = ep[episodes["trainer"].notna() & (episodes["trainer"] != "none")]
    if ep.empty:
        return pd.DataFrame()
    ep = ep.sort_values(["run_id", "episode"], kind="stable")
    train = ep[ep["training"].astype(bool)]
    g, gt = ep.groupby("run_id", sort=True), train.groupby("run_id", sort=True)
    per_run = g[["condition", "mode"]].first()
    n_train = gt.size().reindex(per_run.index, fill_value=0)
    per_run["recorded training episodes"] = n_train
    for col, label in (("feedback_events", "feedback events / training episode"),
                       ("presses", "presses / training episode")):
        total = gt[col].sum().reindex(per_run.index)
        per_run[label] = (total / n_train).where(n_train > 0)
    per_run["trainer seconds (simulated)"] = g["active_seconds"].sum()
    per_run["credit accuracy"] = g["credit_accuracy"].mean()
    per_run["oracle agreement at the end"] = g["oracle_agreement"].last()
    if set(PHASE1) <= set(ep.columns) and "train_episodes" in ep.columns:
        _phase1(per_run, g[[*PHASE1, "train_episodes"]].first())
    rows = []
    for cond, grp in per_run.groupby("condition", sort=True):
        row: dict[str, object] = {"condition": cond, "mode": grp["mode"].iloc[0],
                                  "runs": len(grp)}
        for col in per_run.columns[2:]:
            row[col] = _spread(grp[col].to_numpy(dtype=float))
        row["recorded training episodes"] = int(grp["recorded training episodes"].min())
        rows.append(row)
    return pd.DataFrame(rows)


PHASE1 = ("phase1_feedback_events", "phase1_presses", "phase1_active_seconds",
          "phase1_credit_accuracy")
"""Per-run totals of a sequential run's phase 1 (one value per run, on every row)."""


def _phase1(per_run: pd.DataFrame, p1: pd.DataFrame) -> None:
    """Fill sequential runs' training figures from their phase-1 totals (paper §3)."""
    seq = (per_run["mode"] == "sequential") & (p1["train_episodes"] > 0)
    n = p1["train_episodes"].where(seq)
    per_run.loc[seq, "recorded training episodes"] = n[seq]
    per_run.loc[seq, "feedback events / training episode"] = \
        (p1["phase1_feedback_events"] / n)[seq]
    per_run.loc[seq, "presses / training episode"] = (p1["phase1_presses"] / n)[seq]
    per_run.loc[seq, "trainer seconds (simulated)"] = p1["phase1_active_seconds"][seq]
    per_run.loc[seq, "credit accuracy"] = p1["phase1_credit_accuracy"][seq]


def _spread(x: np.ndarray) -> str:
    x = x[~np.isnan(x)]
    if not x.size:
        return "n/a"
    fmt = (lambda v: f"{v:.3g}") if abs(x).max() < 100 else (lambda v: f"{v:.0f}")
    return fmt(x.mean()) if x.min() == x.max() else \
        f"{fmt(x.mean())} [{fmt(x.min())}, {fmt(x.max())}]"


def mean_ci(x: Sequence[float], confidence: float = 0.95) -> Interval:
    """Mean of ``x`` (one value per run) with its Student-t confidence interval.

    The interval of ``scipy.stats.ttest_1samp(x, 0).confidence_interval(confidence)``,
    computed directly (scipy's wrapper costs milliseconds a call; a report makes hundreds).
    """
    x = np.asarray(x, dtype=float)
    if x.size < 2:
        m = float(x.mean()) if x.size else np.nan
        return Interval(m, np.nan, np.nan)
    m = float(x.mean())
    with np.errstate(all="ignore"):
        half = float(special.stdtrit(x.size - 1, 0.5 + confidence / 2)) * \
            float(np.sqrt(x.var(ddof=1) / x.size))
    return Interval(m, m - half, m + half)


def curve_summary(episodes: pd.DataFrame, band: str = "ci",
                  confidence: float = 0.95) -> pd.DataFrame:
    """Learning curves: per (task, mode, technique, beta, cs, condition, episode) the mean reward.

    ``low``/``high`` bound a Student-t ``confidence`` interval (``band="ci"``) or
    mean -/+ one standard error (``band="se"``, about a 68% interval). Input is the
    episode frame; counted episodes only.
    """
    if band not in ("ci", "se"):
        raise ValueError(f"band must be 'ci' or 'se', got {band!r}")
    keys = [k for k in ("task", "mode", "technique", "beta", "cs", "condition", "episode")
            if k in episodes]
    g = counted_episodes(episodes).groupby(keys, sort=True, dropna=False)["reward"]
    out = g.agg(["mean", "sem", "count"]).reset_index()
    half = out["sem"]
    if band == "ci":  # as ttest_1samp's interval; zero spread gives a zero-width band
        df = (out["count"] - 1).where(out["count"] > 1).to_numpy(dtype=float)
        half = half * special.stdtrit(df, 0.5 + confidence / 2)  # scipy.stats.t.ppf
    out["low"], out["high"] = out["mean"] - half, out["mean"] + half
    return out


def summarize(runs: pd.DataFrame, by: Sequence[str], confidence: float = 0.95) -> pd.DataFrame:
    """Per group of the run frame and per metric: runs ``n``, ``mean``, ``low``, ``high`` (t-CI).

    Long format: columns ``[*by, metric, n, mean, low, high]``; groups with missing
    keys (e.g. ``trainer_*`` of a run without trainer) are kept.
    """
    rows = []
    narrow = runs[list(dict.fromkeys([*by, *METRICS]))]  # groups of the wide frame are slow
    for key, grp in narrow.groupby(list(by), sort=True, dropna=False):
        for metric in METRICS:
            iv = mean_ci(grp[metric], confidence)
            rows.append((*key, metric, len(grp), iv.estimate, iv.low, iv.high))
    return pd.DataFrame(rows, columns=[*by, "metric", "n", "mean", "low", "high"])


def welch(a: Sequence[float], b: Sequence[float], alternative: str = "two-sided",
          confidence: float = 0.95) -> Welch:
    """Welch's t-test of mean(a) - mean(b) (``scipy.stats.ttest_ind(equal_var=False)``).

    ``alternative="greater"`` tests mean(a) > mean(b); the CI then is one-sided.
    Degenerate samples (n < 2 or zero variance in both) give NaN statistics.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if alternative in ("two-sided", "greater") and min(a.size, b.size) >= 2:
        va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
        if va + vb > 0:  # the usual case, computed directly (scipy's wrapper is slow)
            return _welch_direct(float(a.mean() - b.mean()), va, vb, a.size, b.size,
                                 alternative, confidence)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = stats.ttest_ind(a, b, equal_var=False, alternative=alternative)
        ci = res.confidence_interval(confidence)
    t, p = float(res.statistic), float(res.pvalue)
    low, high = (np.nan, np.nan) if np.isnan(t) else (float(ci.low), float(ci.high))
    return Welch(float(a.mean() - b.mean()), low, high, t, float(res.df), p)


def _welch_direct(diff: float, va: float, vb: float, na: int, nb: int, alternative: str,
                  confidence: float) -> Welch:
    """Welch's statistic, Welch-Satterthwaite df, p and CI from the squared standard errors."""
    se = np.sqrt(va + vb)
    df = (va + vb) ** 2 / (va ** 2 / (na - 1) + vb ** 2 / (nb - 1))
    t = diff / se
    # scipy.stats.t's sf(t, df) is special.stdtr(df, -t), its ppf(q, df) special.stdtrit(df, q)
    if alternative == "greater":
        p = float(special.stdtr(df, -t))
        low, high = diff - float(special.stdtrit(df, confidence)) * se, np.inf
    else:
        p = float(2 * special.stdtr(df, -abs(t)))
        q = float(special.stdtrit(df, 0.5 + confidence / 2))
        low, high = diff - q * se, diff + q * se
    return Welch(diff, float(low), float(high), float(t), float(df), p)


def hedges_g(a: Sequence[float], b: Sequence[float]) -> float:
    """Hedges' g of a vs b: pooled-SD standardised mean difference x (1 - 3 / (4(n1+n2) - 9))."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # n < 2: NaN
        g, _ = effectsize_smd(a.mean(), a.std(ddof=1), a.size, b.mean(), b.std(ddof=1), b.size)
    return float(g)


def a12(a: Sequence[float], b: Sequence[float]) -> float:
    """Vargha-Delaney A12 = P(a > b) + 0.5 P(a = b) = Mann-Whitney U of ``a`` / (n1 n2)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    wins = (a[:, None] > b[None, :]).sum() + 0.5 * (a[:, None] == b[None, :]).sum()
    return float(wins / (a.size * b.size))


def a12_bootstrap(a: Sequence[float], b: Sequence[float], rng: np.random.Generator,
                  n_resamples: int = 2000) -> np.ndarray:
    """A12 of ``n_resamples`` bootstrap resamples (runs resampled within each group).

    Vectorised: with W[i, j] = 1, 0.5 or 0 as a_i >, =, < b_j, a resample drawing run i
    of ``a`` c_i times and run j of ``b`` d_j times has A12 = c W d / (n1 n2). W d is read
    off the cumulative counts of the resampled b runs in sorted order (the b draws below
    a_i plus half those equal to it), so the cost is resamples x (n1 + n2) and every sum is
    exact (integers and halves). The indices are drawn from ``rng`` (a's block of
    n_resamples x n1, then b's).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n1, n2 = a.size, b.size
    ia = rng.integers(0, n1, size=(n_resamples, n1))
    ib = rng.integers(0, n2, size=(n_resamples, n2))
    ca, cb = resample_counts(ia, n1), resample_counts(ib, n2)
    order = np.argsort(b, kind="stable")
    cum = np.zeros((n_resamples, n2 + 1))
    np.cumsum(cb[:, order], axis=1, out=cum[:, 1:])
    below = cum[:, np.searchsorted(b[order], a, side="left")]
    upto = cum[:, np.searchsorted(b[order], a, side="right")]
    return (ca * (below + upto)).sum(axis=1) / (2 * n1 * n2)


def resample_counts(idx: np.ndarray, n: int) -> np.ndarray:
    """Per row of resampled indices ``idx`` (resamples x n), how often each index is drawn."""
    rows = np.arange(idx.shape[0])[:, None] * n
    return np.bincount((rows + idx).ravel(), minlength=idx.shape[0] * n).reshape(-1, n) \
        .astype(float)


def a12_bootstrap_ci(a: Sequence[float], b: Sequence[float], rng: np.random.Generator,
                     confidence: float = 0.95, n_resamples: int = 2000) -> tuple[float, float]:
    """Percentile bootstrap CI of A12 (:func:`a12_bootstrap`); for display only.

    NaN bounds when a group has fewer than two runs (``rng`` is then not drawn from).
    """
    if min(np.size(a), np.size(b)) < 2:
        return np.nan, np.nan
    draws = a12_bootstrap(a, b, rng, n_resamples)
    tail = (1 - confidence) / 2
    low, high = np.quantile(draws, [tail, 1 - tail])
    return float(low), float(high)


def brunner_munzel_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Brunner-Munzel p-value (``scipy.stats.brunnermunzel``, t distribution).

    Computed directly from mid-ranks (the same formulas; scipy's wrapper costs milliseconds
    a call). NaN when the groups are completely separated or constant (variance estimate 0).
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    nx, ny = x.size, y.size
    if min(nx, ny) < 1:
        return np.nan
    rankc = _midranks(np.concatenate((x, y)))
    rankcx, rankcy = rankc[:nx], rankc[nx:]
    rankcx_mean, rankcy_mean = rankcx.mean(), rankcy.mean()
    rankx, ranky = _midranks(x), _midranks(y)
    with np.errstate(all="ignore"):
        temp_x = rankcx - rankx - rankcx_mean + rankx.mean()
        temp_y = rankcy - ranky - rankcy_mean + ranky.mean()
        sx = np.dot(temp_x, temp_x) / (nx - 1)
        sy = np.dot(temp_y, temp_y) / (ny - 1)
        wbfn = nx * ny * (rankcy_mean - rankcx_mean) / ((nx + ny) * np.sqrt(nx * sx + ny * sy))
        df = (nx * sx + ny * sy) ** 2 / ((nx * sx) ** 2 / (nx - 1) + (ny * sy) ** 2 / (ny - 1))
        return float(2 * special.stdtr(df, -abs(wbfn)))


def _midranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of ``x`` with ties given their mean rank (``scipy.stats.rankdata``)."""
    order = np.argsort(x, kind="mergesort")
    sx = x[order]
    new = np.r_[True, sx[1:] != sx[:-1]]
    dense = np.cumsum(new) - 1
    starts = np.flatnonzero(np.r_[new, True])
    mid = (starts[:-1] + starts[1:] + 1) / 2.0
    ranks = np.empty(x.size)
    ranks[order] = mid[dense]
    return ranks


def holm(pvalues: Sequence[float], alpha: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Holm correction of one family: (reject, adjusted p). NaN p-values stay NaN, not rejected."""
    p = np.asarray(pvalues, dtype=float)
    reject, adj = np.zeros(p.size, dtype=bool), np.full(p.size, np.nan)
    ok = np.flatnonzero(~np.isnan(p))
    if ok.size:
        # Holm's step-down, as statsmodels' multipletests(method="holm") computes it
        # (that function runs gc.collect() on every call, which costs seconds on a big heap).
        order = np.argsort(p[ok], kind="mergesort")
        sp = p[ok][order]
        factors = np.arange(sp.size, 0, -1)
        fails = np.flatnonzero(sp > alpha / factors)
        rej = np.arange(sp.size) < (fails[0] if fails.size else sp.size)
        reject[ok[order]] = rej
        adj[ok[order]] = np.minimum(np.maximum.accumulate(sp * factors), 1.0)
    return reject, adj


def intersection_union(pvalues: Sequence[float], alpha: float = 0.05) -> bool:
    """Intersection-union test: reject the union null iff every test rejects at ``alpha``.

    No multiplicity correction is needed or applied; a NaN p-value never rejects.
    """
    p = np.asarray(pvalues, dtype=float)
    return bool(p.size > 0 and np.all(p < alpha))


def min_detectable_effect(n1: int, n2: int, alpha: float = 0.05, power: float = 0.8) -> float:
    """Smallest Cohen's d a two-sided two-sample t-test detects with ``power`` at n1, n2."""
    if min(n1, n2) < 2:
        return np.nan
    return float(TTestIndPower().solve_power(effect_size=None, nobs1=n1, ratio=n2 / n1,
                                             alpha=alpha, power=power))
