"""Trainer populations and human effort: paired gains over SARSA-only.

Every function takes the *run frame* of :func:`tamerbench.report.stats.per_run_metrics`
(one row per run) and, where training time is needed, the episode frame. A run with a
trainer is paired with the SARSA-only run of the same study, task and replicate: the
replicates share their seeds and, in a trainer population, their drawn trainer (common
random numbers, docs/trainers.md §Trainer populations), so the paired difference removes
the between-replicate variation both runs share.

* :func:`paired_gains`: one row per run with a trainer and a SARSA-only pair, its gain per
  metric and its simulated seconds of training (simultaneous: the ``active_seconds`` of its
  episodes; sequential: ``phase1_active_seconds``, the training before the counted run).
* :func:`gain_per_minute`: per condition and per technique, mean gain / mean simulated
  minutes of training, with a bootstrap CI over replicates (issue of human effort: what a
  trainer-hour buys).
* :func:`cell_tests`: per technique, the train_start x c_s cells of a population study,
  each a one-sample t-test of the paired gains, Benjamini–Hochberg across the cells
  (``scipy.stats.false_discovery_control``), "helps / hurts / neutral".
* :func:`trait_regression`: per technique and metric, OLS of each trainer's mean gain
  (over the technique's cells) on the standardised drawn trainer parameters, HC3 robust
  standard errors (statsmodels).
* :func:`add_population`: the report section (one call in ``render``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from tamerbench.report import claims, stats
from tamerbench.report.figures import Drawing  # drawn by the report's figure worker

if TYPE_CHECKING:
    from matplotlib.figure import Figure

KEYS = ("study", "task", "replicate")
"""A run and its SARSA-only pair share these."""
BOOTSTRAP = 2000
"""Resamples of the replicates for the gain-per-minute CI."""
MIN_BOOTSTRAP = 5
"""Fewest replicates for a bootstrap CI (with fewer, a percentile CI is far too narrow)."""
VERDICTS = ("helps", "hurts", "neutral")


def _seconds(episodes: pd.DataFrame) -> pd.Series:
    """Simulated seconds of training per run_id (sequential: phase 1; else its episodes)."""
    if "active_seconds" not in episodes:
        return pd.Series(dtype=float)
    g = episodes.groupby("run_id", sort=False)
    total = g["active_seconds"].sum().astype(float)
    if "phase1_active_seconds" in episodes and "mode" in episodes:
        first = g[["mode", "phase1_active_seconds"]].first()
        seq = first["mode"] == "sequential"
        total[seq] = first.loc[seq, "phase1_active_seconds"].astype(float)
    return total


def _sarsa_condition(conds: pd.DataFrame, row: pd.Series, match: claims.Matcher) -> str | None:
    """The one SARSA-only condition ``row`` pairs with (same task, variant and mode if any).

    ``match``: ``conds``'s :class:`claims.Matcher`, made once for all its rows.
    """
    cands = match.baselines(row, "sarsa")
    if len(cands) > 1 and "mode" in conds:
        same = [c for c in cands
                if (conds.loc[conds["condition"] == c, "mode"] == row["mode"]).all()]
        cands = same or cands
    return cands[0] if len(cands) == 1 else None


def paired_gains(runs: pd.DataFrame, episodes: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per run with a trainer that has a SARSA-only pair (same study/task/replicate).

    Columns: the run's own columns, ``gain_<metric>`` (run minus its SARSA-only pair) for
    each metric of ``stats.METRICS``, and, with ``episodes``, ``train_seconds`` (simulated
    seconds of training of the run; docs/report.md §Human effort). Runs whose pair is
    missing (an interrupted study) are left out.
    """
    if "study" not in runs:
        runs = runs.assign(study="")
    out = []
    seconds = _seconds(episodes) if episodes is not None else pd.Series(dtype=float)
    for _, grp in runs.groupby(["study", "task"], sort=True):
        conds = claims.conditions(grp)
        with_trainer = conds[(conds["technique"] != "sarsa")
                             & conds["trainer"].notna() & (conds["trainer"] != "none")]
        match = claims.Matcher(conds)
        for _, row in with_trainer.iterrows():
            base = _sarsa_condition(conds, row, match)
            if base is None:
                continue
            mine = grp[grp["condition"] == row["condition"]]
            pair = grp.loc[grp["condition"] == base, ["replicate", *stats.METRICS]]
            pair = pair.drop_duplicates("replicate")
            merged = mine.merge(pair, on="replicate", suffixes=("", "_sarsa"))
            for metric in stats.METRICS:
                merged[f"gain_{metric}"] = merged[metric] - merged[f"{metric}_sarsa"]
            merged["sarsa_condition"] = base
            out.append(merged)
    if not out:
        return pd.DataFrame()
    gains = pd.concat(out, ignore_index=True)
    if len(seconds):
        gains["train_seconds"] = gains["run_id"].map(seconds).astype(float)
    return gains


def population_columns(runs: pd.DataFrame) -> list[str]:
    """Numeric ``trainer_*`` columns drawn per replicate in a condition with a trainer.

    The rule for "drawn" is :func:`tamerbench.report.claims.drawn_columns`.
    """
    cols = [c for c in stats.trainer_columns(runs) if pd.api.types.is_numeric_dtype(runs[c])]
    if not cols or runs.empty:
        return []
    with_trainer = runs[runs["technique"] != "sarsa"]
    drawn = set().union(*claims.drawn_columns(with_trainer))
    return [c for c in cols if c in drawn]


def _ratio_ci(gain: np.ndarray, minutes: np.ndarray, rng: np.random.Generator,
              confidence: float) -> tuple[float, float, float]:
    """mean(gain) / mean(minutes) with a percentile bootstrap CI over the rows (replicates)."""
    m = minutes.mean()
    if not np.isfinite(m) or m <= 0:
        return np.nan, np.nan, np.nan
    est = gain.mean() / m
    if gain.size < MIN_BOOTSTRAP:
        return est, np.nan, np.nan
    idx = rng.integers(0, gain.size, size=(BOOTSTRAP, gain.size))
    den = minutes[idx].mean(axis=1)
    boot = np.where(den > 0, gain[idx].mean(axis=1) / np.where(den > 0, den, 1.0), np.nan)
    boot = boot[np.isfinite(boot)]
    a = (1 - confidence) / 2
    lo, hi = np.quantile(boot, [a, 1 - a]) if boot.size else (np.nan, np.nan)
    return float(est), float(lo), float(hi)


def gain_per_minute(gains: pd.DataFrame, rng: np.random.Generator,
                    confidence: float = 0.95) -> pd.DataFrame:
    """Gain over SARSA-only per simulated minute of training, per condition and per technique.

    Per group: ``n`` pairs, ``minutes`` (mean simulated minutes of training per run),
    ``gain_<metric>`` (mean paired gain) and ``per_min_<metric>`` = mean gain / mean minutes
    (a ratio of means: reward per episode gained per minute of a trainer's time), with a
    percentile bootstrap CI (``BOOTSTRAP`` resamples of the replicates, none with fewer than
    ``MIN_BOOTSTRAP`` replicates; a technique's row
    resamples whole replicates across its conditions, so each trainer stays one unit; it
    uses only the replicates that have every condition of the technique).
    ``level`` is "condition" or "technique" (all of a technique's conditions pooled).
    """
    if gains.empty or "train_seconds" not in gains:
        return pd.DataFrame()
    rows = []
    for (task, tech), grp in gains.groupby(["task", "technique"], sort=True):
        full = grp[grp["replicate"].isin(complete_replicates(grp))]
        units = [("technique", "all conditions", full)] \
            if grp["condition"].nunique() > 1 and len(full) else []
        units += [("condition", c, g) for c, g in grp.groupby("condition", sort=True)]
        for level, label, g in units:
            per_rep = g.groupby("replicate")[["train_seconds", *(f"gain_{m}" for m in
                                                                stats.METRICS)]].mean()
            minutes = per_rep["train_seconds"].to_numpy(dtype=float) / 60.0
            row: dict[str, Any] = dict(task=task, technique=tech, level=level, condition=label,
                                       n=len(g), minutes=float(minutes.mean()))
            for metric in stats.METRICS:
                gain = per_rep[f"gain_{metric}"].to_numpy(dtype=float)
                est, lo, hi = _ratio_ci(gain, minutes, rng, confidence)
                row.update({f"gain_{metric}": float(gain.mean()), f"per_min_{metric}": est,
                            f"per_min_{metric}_low": lo, f"per_min_{metric}_high": hi})
            rows.append(row)
    return pd.DataFrame(rows)


def cell_tests(gains: pd.DataFrame, alpha: float = 0.05,
               axes: Sequence[str] = ("train_start", "cs")) -> pd.DataFrame:
    """Per task, technique and metric, the cells over ``axes`` with their paired tests.

    Per cell: ``n`` pairs, mean gain with its 95% t CI, the one-sample t-test p of the
    paired gains (two-sided), ``p_bh`` (Benjamini–Hochberg over the cells of that task x
    technique x metric: one heatmap is one family) and ``verdict``: "helps" / "hurts" when
    ``p_bh < alpha`` with a positive / negative mean gain, else "neutral".
    """
    rows = []
    axes = [a for a in axes if a in gains]
    for (task, tech), grp in gains.groupby(["task", "technique"], sort=True):
        for metric in stats.METRICS:
            fam = []
            for key, cell in grp.groupby(axes, sort=True):
                d = cell[f"gain_{metric}"].to_numpy(dtype=float)
                d = d[np.isfinite(d)]
                ci = stats.mean_ci(d) if d.size > 1 else stats.Interval(np.nan, np.nan, np.nan)
                p = float(sps.ttest_1samp(d, 0.0).pvalue) if d.size > 1 and d.std() > 0 \
                    else np.nan
                key = key if isinstance(key, tuple) else (key,)
                fam.append(dict(task=task, technique=tech, metric=metric,
                                **dict(zip(axes, key, strict=True)), n=d.size,
                                gain=float(d.mean()) if d.size else np.nan,
                                low=ci.low, high=ci.high, p=p))
            frame = pd.DataFrame(fam)
            ok = frame["p"].notna()
            frame["p_bh"] = np.nan
            if ok.any():
                frame.loc[ok, "p_bh"] = sps.false_discovery_control(frame.loc[ok, "p"])
            sig = frame["p_bh"] < alpha
            frame["verdict"] = np.where(sig & (frame["gain"] > 0), "helps",
                                        np.where(sig & (frame["gain"] < 0), "hurts", "neutral"))
            frame["family_size"] = int(ok.sum())
            rows.append(frame)
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def complete_replicates(grp: pd.DataFrame) -> pd.Index:
    """Replicates of ``grp`` (one technique's paired gains) that have every one of its cells."""
    n_cells = grp["condition"].nunique()
    full = grp.groupby("replicate")["condition"].nunique()
    return full.index[full == n_cells]


MIN_TRAINERS = 5
"""Fewest trainers for any trait regression (one trait at a time below the joint model's need)."""


def trait_regression(gains: pd.DataFrame, traits: Sequence[str],
                     confidence: float = 0.95) -> pd.DataFrame:
    """Per task, technique and metric: which drawn trainer traits predict the gain.

    The unit is the trainer (replicate): its gain is the mean of its paired gains over the
    technique's cells, using only trainers that have every cell (a balanced design, so the
    mean carries the same cell mix for every trainer and the trainers are independent).
    OLS of that gain on the traits standardised over those trainers (z-scores), with HC3
    robust standard errors and t intervals (residual df: few trainers); a coefficient is the
    change in mean gain per sd of the trait.
    Traits constant over the trainers are dropped. The joint model (all traits at once,
    ``model = "joint"``) needs at least terms + 2 trainers; with fewer (but at least
    :data:`MIN_TRAINERS`) each trait is fitted alone (``model = "one trait at a time"``:
    slopes that do not adjust for the other traits). Columns: task, technique, metric,
    model, term, coef, low, high, p, trainers, r2.
    """
    import statsmodels.api as sm  # here: its import costs more than most reports

    rows = []
    for (task, tech), grp in gains.groupby(["task", "technique"], sort=True):
        sub = grp[grp["replicate"].isin(complete_replicates(grp))]
        per = sub.groupby("replicate")[[*traits, *(f"gain_{m}" for m in stats.METRICS)]].mean()
        x = per[list(traits)].astype(float)
        x = x.loc[:, x.std(ddof=0) > 0]
        if len(per) < MIN_TRAINERS or x.shape[1] == 0:
            continue
        z = (x - x.mean()) / x.std(ddof=0)
        joint = len(per) >= x.shape[1] + 3
        designs = [("joint", list(z.columns))] if joint else \
            [("one trait at a time", [c]) for c in z.columns]
        for metric in stats.METRICS:
            y = per[f"gain_{metric}"].astype(float)
            for model, cols in designs:
                design = sm.add_constant(z[cols], has_constant="add")
                fit = sm.OLS(y, design).fit(cov_type="HC3", use_t=True)
                ci = fit.conf_int(1 - confidence)
                for term in design.columns:
                    if term == "const" and not joint and cols[0] != z.columns[0]:
                        continue  # one intercept per metric in the one-at-a-time fits
                    rows.append(dict(task=task, technique=tech, metric=metric, model=model,
                                     term="intercept" if term == "const" else term,
                                     coef=float(fit.params[term]), low=float(ci.loc[term, 0]),
                                     high=float(ci.loc[term, 1]), p=float(fit.pvalues[term]),
                                     trainers=len(per),
                                     r2=float(fit.rsquared) if joint or term != "const"
                                     else np.nan))
    return pd.DataFrame(rows)


# --- drawing ------------------------------------------------------------------------------

def _figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def heatmap_figure(cells: pd.DataFrame, title: str) -> Figure:
    """One technique's heatmaps of the mean paired gain, one panel per metric.

    Rows: train_start; columns: c_s; cells significant after BH are marked + / −.
    """
    metrics = [m for m in stats.METRICS if m in set(cells["metric"])]
    fig = _figure(4.6 * len(metrics), 3.6)
    axs = np.atleast_1d(fig.subplots(1, len(metrics), squeeze=False)[0])
    for ax, metric in zip(axs, metrics, strict=True):
        c = cells[cells["metric"] == metric]
        grid = c.pivot(index="train_start", columns="cs", values="gain")
        verdict = c.pivot(index="train_start", columns="cs", values="verdict")
        lim = float(np.nanmax(np.abs(grid.to_numpy()))) or 1.0
        im = ax.imshow(grid.to_numpy(), cmap="RdBu", vmin=-lim, vmax=lim, aspect="auto")
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                v, mark = grid.iat[i, j], {"helps": " +", "hurts": " −"}.get(verdict.iat[i, j], "")
                if np.isfinite(v):
                    ax.text(j, i, f"{v:.3g}{mark}", ha="center", va="center", fontsize=7,
                            fontweight="bold" if mark else "normal")
        ax.set_xticks(range(grid.shape[1]), [f"{x:g}" for x in grid.columns])
        ax.set_yticks(range(grid.shape[0]), [f"{y:g}" for y in grid.index])
        ax.set(xlabel="c_s", ylabel="training starts at episode", title=stats.METRICS[metric])
        fig.colorbar(im, ax=ax, label="mean gain over SARSA-only")
    fig.suptitle(title, fontsize=10)
    return fig


def coefficient_figure(reg: pd.DataFrame, title: str) -> Figure:
    """Standardised trait coefficients with CIs: one panel per metric, one colour per technique."""
    reg = reg[reg["term"] != "intercept"]
    metrics = [m for m in stats.METRICS if m in set(reg["metric"])]
    terms = sorted(reg["term"].unique())
    techs = sorted(reg["technique"].unique())
    fig = _figure(4.2 * len(metrics), 0.45 * len(terms) * max(1, len(techs)) + 1.4)
    axs = fig.subplots(1, len(metrics), squeeze=False)[0]
    for ax, metric in zip(axs, metrics, strict=True):
        for k, tech in enumerate(techs):
            r = reg[(reg["metric"] == metric) & (reg["technique"] == tech)].set_index("term")
            r = r.reindex(terms)
            y = np.arange(len(terms)) + (k - (len(techs) - 1) / 2) * 0.25
            ax.errorbar(r["coef"], y, xerr=[r["coef"] - r["low"], r["high"] - r["coef"]],
                        fmt="o", ms=4, capsize=2, label=tech)
        ax.axvline(0, color="0.4", lw=0.8)
        ax.set_yticks(range(len(terms)), [t.removeprefix("trainer_") for t in terms])
        ax.set(xlabel="change in mean gain per sd of the trait (95% CI, HC3)",
               title=stats.METRICS[metric])
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(title, fontsize=10)
    return fig


# --- the report section ---------------------------------------------------------------------

def _fmt(x: float) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    return format(x, ".1f" if abs(x) >= 10 else ".3g")


def _ci(est: float, lo: float, hi: float) -> str:
    return f"{_fmt(est)} [{_fmt(lo)}, {_fmt(hi)}]"


def _p(p: float) -> str:
    return "n/a" if p is None or not np.isfinite(p) else ("<0.001" if p < 0.001 else f"{p:.3f}")


def _slug(*parts: str) -> str:
    import re
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", "_".join(p for p in parts if p))


def add_population(doc: Any, ctx: Any) -> None:
    """The population and human-effort section of one study's task.

    Gain per simulated minute of training (any study with a trainer and SARSA-only); for a
    trainer population also the start x c_s heatmaps and the trait regression.
    ``doc``/``ctx``: ``render.Doc`` and ``render.Context``.
    """
    gains = paired_gains(ctx.runs, ctx.episodes)
    if gains.empty:
        return
    _effort(doc, ctx, gains)
    traits = population_columns(ctx.runs)
    if traits:
        _heatmaps(doc, ctx, gains)
        _regression(doc, ctx, gains, traits)


def _effort(doc: Any, ctx: Any, gains: pd.DataFrame) -> None:
    table = gain_per_minute(gains, ctx.rng)
    if table.empty or not (table["minutes"] > 0).any():
        return
    doc.heading(3, f"{ctx.prefix}Gain per simulated minute of training")
    doc.para("Each run with a trainer is paired with the SARSA-only run of the same replicate "
             "(same seed, same drawn trainer). Gain: run minus pair, in reward per episode. "
             "Minutes: simulated minutes the trainer was active (simultaneous: its training "
             "episodes; sequential: phase 1). Gain per minute = mean gain / mean minutes, 95% "
             f"percentile bootstrap CI over replicates ({BOOTSTRAP} resamples; n/a with fewer than "
             f"{MIN_BOOTSTRAP} replicates); a technique's "
             "first row pools its conditions, resampling whole replicates.")
    shown = pd.DataFrame({
        "technique": table["technique"], "condition": table["condition"], "runs": table["n"],
        "minutes of training": [_fmt(x) for x in table["minutes"]],
        **{f"gain, {m}": [_fmt(x) for x in table[f"gain_{m}"]] for m in stats.METRICS},
        **{f"gain per minute, {m} (95% CI)": [
            _ci(e, lo, hi) for e, lo, hi in zip(table[f"per_min_{m}"], table[f"per_min_{m}_low"],
                                                table[f"per_min_{m}_high"], strict=True)]
           for m in stats.METRICS}})
    doc.table(shown, "gain per minute")


def _heatmaps(doc: Any, ctx: Any, gains: pd.DataFrame) -> None:
    cells = cell_tests(gains, ctx.alpha)
    if cells.empty or "train_start" not in cells or "cs" not in cells:
        return
    doc.heading(3, f"{ctx.prefix}Where each technique helps: training start x c_s")
    doc.para("Per cell: the mean paired gain over SARSA-only (replicate r against SARSA-only "
             "replicate r: the same seed and the same drawn trainer), one-sample t-test of the "
             "paired gains, Benjamini–Hochberg across the cells of each heatmap "
             f"(scipy.stats.false_discovery_control); helps / hurts: BH-adjusted p < {ctx.alpha} "
             "with a positive / negative gain (marked + / − in the figure), else neutral.")
    task = str(ctx.runs["task"].iloc[0])
    summary = []
    for tech, c in cells.groupby("technique", sort=True):
        for metric in stats.METRICS:
            cm = c[c["metric"] == metric]
            counts = cm["verdict"].value_counts()
            summary.append(f"{tech}, {stats.METRICS[metric]}: " + ", ".join(
                f"{v} in {int(counts.get(v, 0))}" for v in VERDICTS) + f" of {len(cm)} cells"
                + _best(cm))
        title = f"{ctx.prefix}{task}, {tech}: gain over SARSA-only"
        doc.figure(_slug("population", ctx.prefix.rstrip(", "), task, tech) + ".png",
                   Drawing(heatmap_figure, (c, title)),
                   f"{title} by training start (rows) and c_s (columns); + / −: helps / hurts "
                   "after BH")
    doc.bullets(summary)
    shown = pd.DataFrame({
        "technique": cells["technique"], "metric": cells["metric"],
        "train_start": cells["train_start"], "c_s": cells["cs"], "runs": cells["n"],
        "mean gain (95% CI)": [_ci(e, lo, hi) for e, lo, hi in
                               zip(cells["gain"], cells["low"], cells["high"], strict=True)],
        "p": [_p(p) for p in cells["p"]], "p (BH)": [_p(p) for p in cells["p_bh"]],
        "verdict": cells["verdict"]})
    doc.table(shown, "cells")


def _best(cm: pd.DataFrame) -> str:
    if cm.empty or not np.isfinite(cm["gain"]).any():
        return ""
    b = cm.loc[cm["gain"].idxmax()]
    w = cm.loc[cm["gain"].idxmin()]
    return (f"; largest gain {_fmt(b['gain'])} at start {b['train_start']:g}, c_s {b['cs']:g} "
            f"({b['verdict']}); smallest {_fmt(w['gain'])} at start {w['train_start']:g}, "
            f"c_s {w['cs']:g} ({w['verdict']})")


def _regression(doc: Any, ctx: Any, gains: pd.DataFrame, traits: list[str]) -> None:
    doc.heading(3, f"{ctx.prefix}Which trainer traits predict the gain")
    reg = trait_regression(gains, traits)
    complete = {t: len(complete_replicates(g)) for t, g in gains.groupby("technique")}
    have = ", ".join(f"{t} {n}" for t, n in complete.items())
    if reg.empty:
        doc.para(f"Too few trainers with every cell for a trait regression ({have}; it needs "
                 f"at least {MIN_TRAINERS}, and {len(traits) + 3} for the joint model of "
                 f"{len(traits)} traits).")
        return
    one = (reg["model"] != "joint").any()
    doc.para("Per technique and metric: OLS of each trainer's mean paired gain (over all the "
             "technique's cells; trainers with every cell) on the drawn trainer parameters, "
             "each standardised over the trainers (coefficient = change in mean gain per sd "
             f"of the trait), HC3 robust standard errors, 95% t intervals; not corrected for the "
             f"number of traits. Trainers with every cell: "
             f"{have}." + (f" Fewer than the joint model of {len(traits)} traits needs "
                           f"({len(traits) + 3}) for some technique: there each trait is "
                           "fitted alone, so its slope does not adjust for the other traits."
                           if one else ""))
    sig = reg[(reg["term"] != "intercept") & ((reg["low"] > 0) | (reg["high"] < 0))]
    doc.bullets([f"{r.technique}, {stats.METRICS[r.metric]} ({r.model}): {r.term} "
                 f"{'raises' if r.coef > 0 else 'lowers'} the gain by {_fmt(abs(r.coef))} per sd "
                 f"(95% CI {_fmt(r.low)} to {_fmt(r.high)})" for r in sig.itertuples()]
                or ["No trait's coefficient has a 95% CI that excludes 0."])
    shown = pd.DataFrame({
        "technique": reg["technique"], "metric": reg["metric"], "model": reg["model"],
        "term": reg["term"],
        "coefficient (95% CI)": [_ci(e, lo, hi) for e, lo, hi in
                                 zip(reg["coef"], reg["low"], reg["high"], strict=True)],
        "p": [_p(p) for p in reg["p"]], "trainers": reg["trainers"],
        "R²": ["n/a" if not np.isfinite(x) else f"{x:.2f}" for x in reg["r2"]]})
    doc.table(shown, "trait regression")
    task = str(ctx.runs["task"].iloc[0])
    title = f"{ctx.prefix}{task}: trainer traits and the gain over SARSA-only"
    doc.figure(_slug("traits", ctx.prefix.rstrip(", "), task) + ".png",
               Drawing(coefficient_figure, (reg, title)),
               f"{title}: standardised OLS coefficients with 95% HC3 CIs")

