"""Claims of a study: comparisons with the baselines (Holm or BH families), full success, power.

Every function takes the *run frame* of :func:`tamerbench.report.stats.per_run_metrics`
(one row per run, one scalar per metric; the run is the unit of analysis).
A condition is identified by (task, condition). Baselines are the techniques in
BASELINES: ``sarsa`` (SARSA-only) and ``tamer`` (TAMER-only).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from tamerbench.report import stats
from tamerbench.report.contrast import compare

BASELINES = ("sarsa", "tamer")
SWEEP_AXES = ("beta", "cs")


def conditions(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (task, condition) of the run frame with its descriptors and run count ``n``."""
    skip = ("run_id", "seed", "replicate", "task", "condition", *stats.METRICS)
    groups = runs.groupby(["task", "condition"], sort=True)
    out = groups[[c for c in runs.columns if c not in skip]].first()
    out["n"] = groups.size()
    order = [c for c in ("technique", "beta", "cs") if c in out]
    return out.reset_index().sort_values(["task", *order, "condition"], ignore_index=True)


def matched_baselines(conds: pd.DataFrame, row: pd.Series, technique: str) -> list[str]:
    """Baseline conditions of ``technique`` that ``row`` (a conditions() row) is compared with.

    Candidates share the task and variant. For ``tamer``, candidates with the same
    trainer, ``trainer_*`` and ``hhat_*`` parameters are preferred (the TAMER-only policy
    of the same Ĥ, as in the paper); if none has them, all candidates are used.
    """
    return Matcher(conds).baselines(row, technique)


class Matcher:
    """:func:`matched_baselines` over one conditions frame, read once into plain records.

    Make one per conditions frame and ask it for every row's baselines (:meth:`baselines`).
    """

    def __init__(self, conds: pd.DataFrame) -> None:
        self.keys = [c for c in ("trainer", *stats.trainer_columns(conds),
                                 *stats.hhat_columns(conds)) if c in conds]
        self.variant = "variant" in conds
        self.records = _matching_columns(conds).to_dict("records")
        self.by: dict[tuple, list[dict]] = {}
        for rec in self.records:
            key = (rec["task"], rec["technique"], rec.get("variant") if self.variant else None)
            self.by.setdefault(key, []).append(rec)

    def baselines(self, row: Any, technique: str) -> list[str]:
        """The conditions of ``technique`` that ``row`` is compared with (see above)."""
        cand = [c for c in self.by.get((row["task"], technique,
                                        row["variant"] if self.variant else None), [])
                if c["condition"] != row["condition"]]
        if technique == "tamer":
            match = [c for c in cand if all(_same(c[k], row[k]) for k in self.keys)]
            cand = match or cand
        return [c["condition"] for c in cand]


def _same(value: Any, wanted: Any) -> bool:
    """Equal, or both missing (a baseline and a condition without that parameter)."""
    if pd.isna(wanted):
        return bool(pd.isna(value))
    return not pd.isna(value) and bool(value == wanted)


def _matching_columns(conds: pd.DataFrame) -> pd.DataFrame:
    """The columns :func:`matched_baselines` reads (filtering a wide frame per call is slow)."""
    keys = ("task", "technique", "variant", "condition", "trainer",
            *stats.trainer_columns(conds), *stats.hhat_columns(conds))
    return conds[[c for c in keys if c in conds]]


def _pairs(conds: pd.DataFrame) -> Iterator[tuple[dict[str, Any], str]]:
    """(condition record, baseline condition) for every comparison; baselines are not mirrored."""
    match = Matcher(conds)
    for row in match.records:
        for i, base in enumerate(BASELINES):
            if row["technique"] in BASELINES[: i + 1]:
                continue
            for b in match.baselines(row, base):
                yield row, b


def _values(runs: pd.DataFrame) -> dict[tuple[str, str, str], np.ndarray]:
    """(task, condition, metric) -> the runs' values, for every condition of the run frame."""
    narrow = runs[["task", "condition", *stats.METRICS]]  # groups of the wide frame are slow
    return {(task, cond, metric): grp[metric].to_numpy(dtype=float)
            for (task, cond), grp in narrow.groupby(["task", "condition"], sort=False)
            for metric in stats.METRICS}


def _compare(a: np.ndarray, b: np.ndarray, rng: np.random.Generator,
             confidence: float) -> dict[str, float]:
    w = stats.welch(a, b, confidence=confidence)
    lo, hi = stats.a12_bootstrap_ci(a, b, rng, confidence)
    return dict(n=a.size, n_base=b.size, mean=a.mean(), mean_base=b.mean(), diff=w.diff,
                ci_low=w.low, ci_high=w.high, t=w.t, df=w.df, p=w.p,
                hedges_g=stats.hedges_g(a, b), a12=stats.a12(a, b), a12_low=lo, a12_high=hi,
                bm_p=stats.brunner_munzel_p(a, b))


def comparisons(runs: pd.DataFrame, rng: np.random.Generator, alpha: float = 0.05,
                confidence: float = 0.95) -> pd.DataFrame:
    """Every condition against each matched baseline, per task and metric.

    Two-sided Welch test with the CI of the difference (condition - baseline), Hedges' g,
    A12 (with a display-only bootstrap CI drawn from ``rng``) and Brunner-Munzel p.
    A family is one task x metric x baseline condition. ``correction``: "Holm" for a
    pre-declared family (each technique once), "BH" (Benjamini-Hochberg,
    ``scipy.stats.false_discovery_control``) for an exploratory one (a technique at several
    β / c_s / trainer settings, :func:`exploratory`); ``p_adj`` is the adjusted p,
    ``significant`` means p_adj < ``alpha`` and ``direction`` says "better" or "worse"
    (the sign of the difference) for every significant row, "" otherwise.
    """
    conds, values = conditions(runs), _values(runs)
    rows = []
    for row, base in _pairs(conds):
        for metric in stats.METRICS:
            a = values[row["task"], row["condition"], metric]
            b = values[row["task"], base, metric]
            rows.append(dict(task=row["task"], metric=metric, baseline=base,
                             condition=row["condition"], technique=row["technique"],
                             **_compare(a, b, rng, confidence)))
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    families = out.groupby(["task", "metric", "baseline"], sort=False)
    return pd.concat([_correct(fam, alpha) for _, fam in families], ignore_index=True)


def exploratory(family: pd.DataFrame) -> bool:
    """Whether a family of comparisons is an exploratory grid (corrected by BH, not Holm).

    It is when some technique in it has several conditions: a β, c_s or trainer grid.
    """
    return bool((family.groupby("technique")["condition"].nunique() > 1).any())


def _correct(fam: pd.DataFrame, alpha: float) -> pd.DataFrame:
    if exploratory(fam):
        p = fam["p"].to_numpy(dtype=float)
        adj = np.full(p.size, np.nan)
        ok = np.isfinite(p)
        if ok.any():
            adj[ok] = sps.false_discovery_control(p[ok], method="bh")
        reject, method = np.nan_to_num(adj, nan=np.inf) < alpha, "BH"
    else:
        (reject, adj), method = stats.holm(fam["p"], alpha), "Holm"
    direction = np.where(reject, np.where(fam["diff"] > 0, "better", "worse"), "")
    return fam.assign(family_size=len(fam), correction=method, p_adj=adj, significant=reject,
                      direction=direction)


def _replicates(runs: pd.DataFrame) -> dict[tuple[str, str], np.ndarray] | None:
    """(task, condition) -> the runs' replicate indices, in the order of :func:`_values`."""
    if "replicate" not in runs:
        return None
    narrow = runs[["task", "condition", "replicate"]]
    return {(task, cond): grp["replicate"].to_numpy(dtype=int)
            for (task, cond), grp in narrow.groupby(["task", "condition"], sort=False)}


def full_success(runs: pd.DataFrame, alpha: float = 0.05) -> pd.DataFrame:
    """The paper's full-success test per non-baseline condition with both baselines matched.

    Intersection-union test of four one-sided tests (condition > SARSA-only and
    > TAMER-only, on mean reward and end-run reward), each at ``alpha``, no correction.
    Each test is paired by replicate when both arms hold the same replicates (common
    random numbers: replicate r of every condition shares its environment stream), else
    Welch (:func:`tamerbench.report.contrast.compare`); ``tests`` names the tests used.
    Empty when a task lacks either baseline.
    """
    match, values, reps = Matcher(conditions(runs)), _values(runs), _replicates(runs)
    rows = []
    for row in match.records:
        if row["technique"] in BASELINES:
            continue
        for s in match.baselines(row, "sarsa"):
            for t in match.baselines(row, "tamer"):
                rows.append(_success_row(values, reps, row, s, t, alpha))
    return pd.DataFrame(rows)


def _success_row(values: dict[tuple[str, str, str], np.ndarray],
                 reps: dict[tuple[str, str], np.ndarray] | None, row: Any, sarsa: str,
                 tamer: str, alpha: float) -> dict[str, object]:
    out: dict[str, object] = dict(task=row["task"], condition=row["condition"],
                                  technique=row["technique"], sarsa=sarsa, tamer=tamer)
    tests = set()
    for base_name, base in (("sarsa", sarsa), ("tamer", tamer)):
        rep_a = reps[row["task"], row["condition"]] if reps is not None else None
        rep_b = reps[row["task"], base] if reps is not None else None
        for metric in stats.METRICS:
            a = values[row["task"], row["condition"], metric]
            b = values[row["task"], base, metric]
            res = compare(a, b, "greater", alpha, rep_a, rep_b)
            out[f"p_{metric}_{base_name}"] = res["p"]
            tests.add(res["test"])
    out["full_success"] = stats.intersection_union(
        [v for k, v in out.items() if k.startswith("p_")], alpha)
    out["tests"] = " / ".join(sorted(tests))
    return out


def power_notes(runs: pd.DataFrame, alpha: float = 0.05, power: float = 0.8,
                threshold: int = 20) -> pd.DataFrame:
    """Per task and group size n < ``threshold``: the minimum detectable Cohen's d.

    Two-sided two-sample t-test at ``alpha`` with ``power`` and n runs in each group
    (``statsmodels`` TTestIndPower). Empty when every condition has >= threshold runs.
    """
    sizes = conditions(runs)[["task", "n"]].drop_duplicates()
    small = sizes[sizes["n"] < threshold].sort_values(["task", "n"])
    mde = [stats.min_detectable_effect(int(n), int(n), alpha, power) for n in small["n"]]
    return small.assign(mde=mde).reset_index(drop=True)


def sweep_axes(runs: pd.DataFrame) -> list[str]:
    """Combination parameters (``beta``, ``cs``) that vary across conditions of one technique."""
    return _varying(runs, [ax for ax in SWEEP_AXES if ax in runs])


def robustness_axes(runs: pd.DataFrame) -> list[str]:
    """Numeric ``trainer_*`` parameters that vary across conditions of one technique."""
    cols = [c for c in stats.trainer_columns(runs) if pd.api.types.is_numeric_dtype(runs[c])]
    return _varying(runs, cols)


def _varying(runs: pd.DataFrame, cols: Sequence[str]) -> list[str]:
    """Those of ``cols`` with more than one value (NaN aside) within some task and technique."""
    if not cols:
        return []
    counts = runs.groupby(["task", "technique"])[list(cols)].nunique()
    return [c for c in cols if bool((counts[c] > 1).any())]


WINDOW = ("train_start", "train_episodes")
IDENTITY = ("condition", "run_id", "seed", "replicate")


def parameter_columns(frame: pd.DataFrame) -> list[str]:
    """Columns of ``frame`` that hold a run's parameters, identity columns excluded.

    The store's spec and parameter columns, e.g. ``beta``, ``cs``, ``trainer_mistake``.
    """
    from tamerbench.harness import results
    from tamerbench.spec import RunSpec

    names = {*results.SPEC_COLUMNS, *results.param_columns(RunSpec())} - set(IDENTITY)
    return [c for c in frame.columns if c in names]


def drawn_columns(runs: pd.DataFrame) -> pd.Series:
    """Per run, the ``trainer_*`` columns drawn within its condition (a tuple, maybe empty).

    A field is drawn (a trainer population's) when its values differ between the runs of
    one condition (same study, task and condition label: its replicates), so no single
    value describes the condition. The one rule for "drawn": the findings' sources name such
    fields as drawn, the population section regresses gains on them, and the Fig. 7
    pairing (:func:`prior_pairs`) matches conditions across them.
    """
    cols = [c for c in runs.columns if c.startswith("trainer_")]
    cols = [c for c in cols if runs[c].nunique(dropna=False) > 1]  # constant: never drawn
    if not cols or "condition" not in runs or runs.empty:
        return pd.Series([()] * len(runs), index=runs.index, dtype=object)
    keys = [k for k in ("study", "task", "condition") if k in runs]
    varies = runs.groupby(keys, sort=False, dropna=False)[cols].transform("nunique") \
        .to_numpy() > 1
    patterns, which = np.unique(varies, axis=0, return_inverse=True)
    names = [tuple(c for c, v in zip(cols, p, strict=True) if v) for p in patterns]
    return pd.Series([names[i] for i in which.ravel()], index=runs.index, dtype=object)


def _window_means(episodes: pd.DataFrame, first: int, last: int) -> np.ndarray:
    """Per-run mean reward over episodes ``first..last`` (1-based, inclusive)."""
    sel = episodes[(episodes["episode"] >= first) & (episodes["episode"] <= last)]
    return sel.groupby("run_id")["reward"].mean().to_numpy(dtype=float)


def prior_pairs(runs: pd.DataFrame) -> list[tuple[str, str]]:
    """(trained from episode 1, trained from a later episode) condition pairs of a run frame.

    Two simultaneous conditions pair when every parameter (:func:`parameter_columns`:
    study, task, technique, trainer and its parameters, c_s, Ĥ, ...) is equal except the
    training window (``train_start``, ``train_episodes``), and both have training episodes.
    Trainer fields drawn per replicate (a population, :func:`drawn_columns`) are compared
    replicate by replicate: the conditions pair when replicate r met the same trainer in
    both. A frame without the training-window columns has no pairs.
    """
    if not {"mode", "train_start", "train_episodes"} <= set(runs.columns):
        return []
    sim = runs[(runs["mode"] == "simultaneous") & (runs["train_episodes"] > 0)]
    drawn = sorted(set().union(*drawn_columns(sim))) if len(sim) else []
    conds = sim.drop_duplicates("condition")
    keys = [c for c in parameter_columns(conds) if c not in WINDOW and c not in drawn]
    draws = _draws(sim, drawn) if drawn else {}
    pairs = []
    for _, grp in conds.groupby(keys, sort=True, dropna=False):
        early = grp.loc[grp["train_start"] == 1, "condition"]
        later = grp.loc[grp["train_start"] > 1, "condition"]
        pairs += [(e, lt) for e in early for lt in later
                  if not drawn or _same_draws(draws.get(e), draws.get(lt))]
    return pairs


def _draws(sim: pd.DataFrame, drawn: list[str]) -> dict[str, pd.DataFrame]:
    """Per condition of a run frame: its ``drawn`` trainer fields, indexed by replicate."""
    if "replicate" not in sim:
        return {}
    sub = sim[["condition", "replicate", *drawn]]
    return {str(c): g.drop(columns="condition").set_index("replicate")
            for c, g in sub.groupby("condition", sort=False, observed=True)}


def _same_draws(da: pd.DataFrame | None, db: pd.DataFrame | None) -> bool:
    """Whether two conditions' draws (:func:`_draws`) agree on every shared replicate."""
    if da is None or db is None:
        return False
    shared = da.index.intersection(db.index)
    if not len(shared):
        return False
    left = da.loc[shared].astype(object).where(da.loc[shared].notna(), None)
    right = db.loc[shared].astype(object).where(db.loc[shared].notna(), None)
    return bool((left.to_numpy() == right.to_numpy()).all())


def prior_learning(episodes: pd.DataFrame, runs: pd.DataFrame | None = None) -> pd.DataFrame:
    """The paper's §4.3 / Fig. 7 comparison: does MDP-only learning before training help?

    For each pair of :func:`prior_pairs` (same parameters except the training window),
    over runs of m episodes with the later condition trained from episode n + 1: group
    "from start" averages episodes 1..m-n, group "after prior learning" episodes n+1..m,
    so both windows are m - n episodes long and start with training. Welch's test of later
    minus from-start. ``episodes``: the episode frame of one study; ``runs``: its run frame
    with the parameter columns (computed when omitted). One row per pair.
    """
    sim = simultaneous_rows(episodes)
    if sim.empty:
        return pd.DataFrame()
    if runs is None:
        runs = stats.per_run_metrics(sim, columns=parameter_columns(sim))
    by_cond = runs.drop_duplicates("condition").set_index("condition")
    pairs = prior_pairs(runs)
    parts = by_condition(sim, {c for pair in pairs for c in pair})
    rows = []
    for first, later in pairs:
        n = int(by_cond.loc[later, "train_start"]) - 1
        rows.append(_prior_row(by_cond.loc[later], parts[first], parts[later], first, later, n))
    return pd.DataFrame(rows)


def simultaneous_rows(episodes: pd.DataFrame) -> pd.DataFrame:
    """The simultaneous rows of an episode frame (the frame itself when all are)."""
    mask = episodes["mode"] == "simultaneous"
    return episodes if mask.all() else episodes[mask]


WINDOW_COLUMNS = ["episode", "reward", "run_id", "replicate"]
"""The episode columns the Fig. 7 windows read (:func:`_window_means`, ``findings``)."""


def by_condition(frame: pd.DataFrame, conditions: set[str]) -> dict[str, pd.DataFrame]:
    """The :data:`WINDOW_COLUMNS` of each of ``conditions``' rows (in frame order), in one pass.

    The same rows as ``frame[frame["condition"] == c]`` for each, without a mask of the
    whole frame per condition (a population report pairs dozens of conditions).
    """
    sub = frame[["condition", *WINDOW_COLUMNS]]
    keep = sub["condition"].isin(conditions)
    if not keep.all():
        sub = sub[keep]
    return {str(c): g for c, g in sub.groupby("condition", sort=False, observed=True)}


def _prior_row(cond: pd.Series, a_ep: pd.DataFrame, b_ep: pd.DataFrame, first: str,
               later: str, n: int) -> dict:
    """One Fig. 7 row: ``a_ep`` the episodes of ``first`` (from start), ``b_ep`` of ``later``."""
    m = int(min(a_ep["episode"].max(), b_ep["episode"].max()))
    a = _window_means(a_ep, 1, m - n)
    b = _window_means(b_ep, n + 1, m)
    w = stats.welch(b, a)
    return {**{k: cond.get(k) for k in ("task", "variant", "technique", "trainer")},
            "from start": first, "after prior learning": later, "window": m - n,
            "n_start": a.size, "n_later": b.size, "mean_start": float(a.mean()),
            "mean_later": float(b.mean()), "diff": w.diff, "ci_low": w.low,
            "ci_high": w.high, "p": w.p, "start_values": a, "later_values": b}
