"""Comparison families: techniques against each other (Holm) and exploratory grids (BH).

Data convention: the *run frame* of :func:`tamerbench.report.stats.per_run_metrics`,
possibly of several studies (a condition is (study, condition); comparisons stay within a
study). Two kinds of family, declared here and named in the report's methods:

- **Technique vs technique** (pre-declared, Holm): per study, task and Ĥ source of a
  sequential study, every pair of techniques, each at its best β (selected on the
  selection replicates, tested on the others, as the findings do), two-sided, on each
  metric. One Holm family per (study, task, source, metric).
- **Exploratory grids** (Benjamini-Hochberg, ``scipy.stats.false_discovery_control``):
  every condition of a β / c_s / trainer grid against SARSA-only of its study, two-sided,
  on each metric. One BH family per (study, task, metric).

Both use :func:`tamerbench.report.contrast.compare` (paired by replicate where the design
allows, else Welch) and say "better" or "worse" for every significant result.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from tamerbench.report import findings as fnd
from tamerbench.report import power as pw
from tamerbench.report import stats
from tamerbench.report.contrast import POWER, compare

TECHNIQUES = (fnd.AB, fnd.CS, fnd.QA, fnd.RS)


def bh(pvalues: pd.Series | np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Benjamini-Hochberg adjusted p and rejections; NaN p-values stay NaN, not rejected."""
    p = np.asarray(pvalues, dtype=float)
    adj = np.full(p.size, np.nan)
    ok = np.isfinite(p)
    if ok.any():
        adj[ok] = sps.false_discovery_control(p[ok], method="bh")
    return np.nan_to_num(adj, nan=np.inf) < alpha, adj


def technique_pairs(runs: pd.DataFrame, alpha: float = 0.05) -> pd.DataFrame:
    """Every pair of techniques at their best β, per (study, task, source, metric).

    Sequential runs only (simultaneous studies fix c_s). Columns: ``study``, ``task``,
    ``source``, ``metric``, techniques ``a``/``b`` and their selected conditions, ``beta_a``,
    ``beta_b``, ``notes`` (edge-of-range flags), the output of ``compare`` (two-sided),
    ``family_size``, ``p_holm`` and ``significant`` (Holm within the family) and
    ``direction`` of a is better / worse than b when significant.
    """
    rows = []
    for (study, task), conds in sorted(fnd.index(runs).items()):
        mine = [c for c in conds if c.mode == "sequential" and c.technique in TECHNIQUES]
        for source in sorted({c.source for c in mine}):
            by_tech: dict[str, list] = {}
            for c in mine:
                if c.source == source:
                    by_tech.setdefault(c.technique, []).append(c)
            chosen = {t: fnd.select(cs, "best", "beta") for t, cs in by_tech.items()}
            for ta, tb in itertools.combinations(sorted(chosen), 2):
                sa, sb = chosen[ta], chosen[tb]
                for metric in stats.METRICS:
                    (xa, ra), (xb, rb) = sa.cond.arm(metric, "test"), sb.cond.arm(metric, "test")
                    res = compare(xa, xb, "two-sided", alpha, ra, rb)
                    rows.append(dict(study=study, task=task, source=source, metric=metric,
                                     a=ta, b=tb, condition_a=sa.condition,
                                     condition_b=sb.condition, beta_a=sa.value, beta_b=sb.value,
                                     notes="; ".join(x.note for x in (sa, sb) if x.note), **res))
    return _correct(pd.DataFrame(rows), ["study", "task", "source", "metric"], alpha, "holm")


def exploratory_grid(runs: pd.DataFrame, alpha: float = 0.05) -> pd.DataFrame:
    """Every non-baseline condition (and TAMER-only) against SARSA-only of its study and task.

    Two-sided, all runs, paired by replicate where possible; Benjamini-Hochberg within each
    (study, task, metric) family: ``p_bh``, ``significant``, ``direction``.
    """
    rows = []
    for (study, task), conds in sorted(fnd.index(runs).items()):
        base = [c for c in conds if c.technique == "sarsa"]
        if len(base) != 1:
            continue
        for c in conds:
            if c.technique == "sarsa":
                continue
            for metric in stats.METRICS:
                (xa, ra), (xb, rb) = c.arm(metric), base[0].arm(metric)
                res = compare(xa, xb, "two-sided", alpha, ra, rb)
                rows.append(dict(study=study, task=task, metric=metric, condition=c.condition,
                                 technique=c.technique, source=c.source, beta=c.beta, cs=c.cs,
                                 baseline=base[0].condition, **res))
    return _correct(pd.DataFrame(rows), ["study", "task", "metric"], alpha, "bh")


def _correct(frame: pd.DataFrame, keys: list[str], alpha: float, method: str) -> pd.DataFrame:
    if frame.empty:
        return frame
    parts = []
    for _, fam in frame.groupby(keys, sort=False):
        if method == "holm":
            reject, adj = stats.holm(fam["p"], alpha)
        else:
            reject, adj = bh(fam["p"], alpha)
        direction = np.where(reject, np.where(fam["diff"] > 0, "better", "worse"), "")
        parts.append(fam.assign(family_size=len(fam), **{f"p_{method}": adj},
                                significant=reject, direction=direction))
    return pd.concat(parts, ignore_index=True)


def power_by_family(frame: pd.DataFrame, keys: list[str], alpha: float = 0.05) -> pd.DataFrame:
    """Per family: runs per arm, detectable d (80% power, two-sided), runs needed.

    ``runs_needed_median``: over the family's non-significant comparisons, the median runs
    per arm that would detect the observed effect.
    """
    rows = []
    for key, fam in frame.groupby(keys, sort=True):
        n = int(min(fam["n_a"].min(), fam["n_b"].min()))
        ns = fam.loc[~fam["significant"], "runs_needed"].dropna()
        rows.append(dict(zip(keys, key if isinstance(key, tuple) else (key,), strict=True),
                         runs=n, comparisons=len(fam),
                         mde=pw.detectable_effect(n, alpha, POWER),
                         not_significant=int((~fam["significant"]).sum()),
                         runs_needed_median=float(ns.median()) if len(ns) else np.nan))
    return pd.DataFrame(rows)


# --- report sections --------------------------------------------------------------------------

def methods(alpha: float) -> list[str]:
    """The methods bullets of the two kinds of family."""
    return [
        "Pre-declared families (Holm, statsmodels multipletests method='holm'): technique vs "
        "technique at each technique's best β, one family per study x task x Ĥ x metric, "
        "two-sided.",
        "Exploratory grids (Benjamini-Hochberg, scipy.stats.false_discovery_control): every "
        "condition of a β / c_s / trainer grid against SARSA-only, one family per study x "
        f"task x metric, two-sided, at alpha = {alpha}. Every significant result says "
        "better or worse.",
        f"Power: per family, the smallest Cohen's d its run counts detect with {POWER:.0%} "
        "power (two-sided two-sample t-test at alpha), and for non-significant comparisons "
        "the runs per arm that would detect the observed effect (statsmodels.stats.power).",
    ]


def _fmt(x: float, f: str = ".3g") -> str:
    return "" if not np.isfinite(x) else format(x, f)


def _p(p: float) -> str:
    return fnd.fmt_p(p)


def _pair_table(t: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame({
        "a": [f"{a} (β {v:g})" for a, v in zip(t["a"], t["beta_a"], strict=True)],
        "b": [f"{b} (β {v:g})" for b, v in zip(t["b"], t["beta_b"], strict=True)],
        "runs a/b": [f"{x}/{y}" for x, y in zip(t["n_a"], t["n_b"], strict=True)],
        "test": t["test"],
        "a − b (95% CI)": [f"{_fmt(d)} [{_fmt(lo)}, {_fmt(hi)}]" for d, lo, hi in
                           zip(t["diff"], t["ci_low"], t["ci_high"], strict=True)],
        "corr": [_fmt(c, ".2f") for c in t["corr"]], "p": t["p"].map(_p),
        "p (Holm)": t["p_holm"].map(_p), "result": [d or "no significant difference"
                                                     for d in t["direction"]],
        "g (95% CI)": [f"{g:.2f} [{lo:.2f}, {hi:.2f}]" for g, lo, hi in
                       zip(t["g"], t["g_low"], t["g_high"], strict=True)],
        "runs needed": [_fmt(n, ".0f") for n in t["runs_needed"]],
    })


def _significant_lists(fam: pd.DataFrame, label: str) -> str:
    better = ", ".join(fam.loc[fam["direction"] == "better", label]) or "none"
    worse = ", ".join(fam.loc[fam["direction"] == "worse", label]) or "none"
    return f"Significantly better: {better}. Significantly worse: {worse}."


def add_technique_comparisons(doc: Any, runs: pd.DataFrame, alpha: float = 0.05
                              ) -> pd.DataFrame:
    """Add "Technique vs technique at the best β" (Holm families) to ``doc``.

    Returns the :func:`technique_pairs` frame (for :func:`add_exploratory`'s power table).
    """
    t = technique_pairs(runs, alpha)
    if t.empty:
        return t
    doc.heading(2, "Technique vs technique at the best β")
    doc.para(f"Best β per technique selected on the replicates r % {fnd.SELECTION_EVERY} == 0 "
             "by mean reward over the run; every pair tested two-sided on the other "
             "replicates (paired by replicate), Holm within each study x task x Ĥ x metric.")
    flags = sorted({n for ns in t["notes"] for n in ns.split("; ") if n})
    if flags:
        doc.bullets(flags)
    for (study, task, source, metric), fam in t.groupby(["study", "task", "source", "metric"],
                                                        sort=True):
        doc.heading(3, f"{study}, {task}, Ĥ {source}: {stats.METRICS[metric]}")
        lab = fam.assign(pair=fam["a"] + " vs " + fam["b"])
        doc.para(f"Holm family of {len(fam)}. " + _significant_lists(lab, "pair")
                 + " ('better' means a above b.)")
        doc.table(_pair_table(fam))
    return t


def add_exploratory(doc: Any, runs: pd.DataFrame, alpha: float = 0.05,
                    pairs: pd.DataFrame | None = None) -> None:
    """Add "Exploratory grids" (BH families) and the power of every family to ``doc``.

    ``pairs``: the :func:`technique_pairs` of ``runs`` if already computed.
    """
    g = exploratory_grid(runs, alpha)
    if g.empty:
        return
    doc.heading(2, "Exploratory grids against SARSA-only (Benjamini-Hochberg)")
    doc.bullets(methods(alpha))
    for (study, task, metric), fam in g.groupby(["study", "task", "metric"], sort=True):
        doc.heading(3, f"{study}, {task}: {stats.METRICS[metric]}")
        doc.para(f"BH family of {len(fam)} against {fam['baseline'].iloc[0]}. "
                 + _significant_lists(fam, "condition"))
        doc.table(pd.DataFrame({
            "condition": fam["condition"], "test": fam["test"],
            "runs": [f"{x}/{y}" for x, y in zip(fam["n_a"], fam["n_b"], strict=True)],
            "difference (95% CI)": [f"{_fmt(d)} [{_fmt(lo)}, {_fmt(hi)}]" for d, lo, hi in
                                    zip(fam["diff"], fam["ci_low"], fam["ci_high"],
                                        strict=True)],
            "corr": [_fmt(c, ".2f") for c in fam["corr"]], "p": fam["p"].map(_p),
            "p (BH)": fam["p_bh"].map(_p),
            "result": [d or "no significant difference" for d in fam["direction"]],
            "g": [_fmt(x, ".2f") for x in fam["g"]],
            "runs needed": [_fmt(n, ".0f") for n in fam["runs_needed"]]}))
    add_power(doc, g, technique_pairs(runs, alpha) if pairs is None else pairs, alpha)


def add_power(doc: Any, grid: pd.DataFrame, pairs: pd.DataFrame, alpha: float) -> None:
    """The power table: per family its runs, detectable effect and runs needed."""
    parts = [power_by_family(grid, ["study", "task", "metric"], alpha).assign(
        family="grid vs SARSA-only (BH)")]
    if not pairs.empty:
        parts.append(power_by_family(pairs, ["study", "task", "source", "metric"], alpha)
                     .assign(family="technique vs technique (Holm)"))
    p = pd.concat(parts, ignore_index=True)
    doc.heading(3, "Power per family")
    doc.para("The smallest standardised effect (Cohen's d) each family's run counts detect "
             f"with {POWER:.0%} power, two-sided at alpha = {alpha}; for its non-significant "
             "comparisons, the median number of runs per arm that would detect the observed "
             "effect.")
    doc.table(pd.DataFrame({
        "family": p["family"], "study": p["study"], "task": p["task"],
        "Ĥ": p.get("source", pd.Series([""] * len(p))).fillna(""),
        "metric": p["metric"], "runs per arm": p["runs"], "comparisons": p["comparisons"],
        "detectable d (80%)": [_fmt(x, ".2f") for x in p["mde"]],
        "not significant": p["not_significant"],
        "runs needed (median)": [_fmt(x, ".0f") for x in p["runs_needed_median"]]}))
