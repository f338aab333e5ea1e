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
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from tamerbench.report.stats import Interval

N_RESAMPLES = 2000


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean along ``axis``: trim 25% at each end, average the rest.

    ``scipy.stats.trim_mean(x, 0.25, axis)`` computed as scipy does (partition, slice,
    mean) without its per-call wrapper.
    """
    a = np.asarray(x, dtype=float)
    n = a.shape[axis]
    if a.size == 0:
        return np.mean(a, axis=axis)
    cut = int(0.25 * n)
    part = np.partition(a, (cut, n - cut - 1), axis)
    return np.mean(np.take(part, np.arange(cut, n - cut), axis=axis), axis=axis)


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
    low, high = np.percentile(boot, [tail, 100 - tail], axis=0)  # one call, same values
    return low, high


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


def _sorted_statistic(name: str, srt: np.ndarray) -> np.ndarray:
    """Estimator ``name`` of each row of ``srt`` (resamples x runs, every row sorted).

    The same values as ESTIMATORS[name] along axis 1 (IQM: scipy's trim_mean cut).
    """
    n = srt.shape[1]
    if name == "mean":
        return srt.mean(axis=1)
    if name == "median":
        mid = n // 2
        return srt[:, mid] if n % 2 else 0.5 * (srt[:, mid - 1] + srt[:, mid])
    cut = int(0.25 * n)
    return srt[:, cut:n - cut].mean(axis=1)


def interval_estimates(runs: pd.DataFrame, by: Sequence[str], rng: np.random.Generator,
                       metrics: Sequence[str] = ("mean_reward", "end_reward"),
                       n_resamples: int = N_RESAMPLES, confidence: float = 0.95,
                       strata: str | None = None) -> pd.DataFrame:
    """Per group of the run frame, metric and estimator: estimate and bootstrap CI.

    Estimators: mean, median, IQM; strata: the ``strata`` column, else one per group.
    Per group one index matrix (:func:`bootstrap_indices`) resamples whole runs, and every
    metric and estimator of the group is computed on those resamples (sorted once).
    Long format: ``[*by, metric, estimator, n, estimate, low, high]``.
    """
    rows = []
    narrow = runs[list(dict.fromkeys([*by, *metrics, *([strata] if strata else [])]))]
    for key, g in narrow.groupby(list(by), sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        vals = g[list(metrics)].to_numpy(dtype=float)
        boot = None
        if len(g) >= 2:
            idx = bootstrap_indices(np.zeros(len(g)) if strata is None else
                                    g[strata].to_numpy(), rng, n_resamples)
            boot = np.sort(vals[idx], axis=1)  # resamples x runs x metrics
        for j, metric in enumerate(metrics):
            for name, fn in ESTIMATORS.items():
                est = float(fn(vals[:, j], axis=-1))
                low = high = np.nan
                if boot is not None:
                    low, high = _percentile(_sorted_statistic(name, boot[:, :, j]), confidence)
                rows.append((*key, metric, name, len(g), est, float(low), float(high)))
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
    from tamerbench.report.stats import a12_bootstrap

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    est = probability_of_improvement(x, y)
    if min(x.size, y.size) < 2:
        return Interval(est, np.nan, np.nan)
    # P(X > Y) + P(X = Y) / 2 is Vargha-Delaney's A12: the same resamples (x's block of
    # indices, then y's), counted without a resamples x runs x runs comparison.
    low, high = _percentile(a12_bootstrap(x, y, rng, n_resamples), confidence)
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
    from tamerbench.report.stats import resample_counts

    x, t = np.asarray(values, dtype=float), np.asarray(taus, dtype=float)
    idx = rng.integers(0, x.size, (n_resamples, x.size))
    # Runs above tau in a resample = n - (its draws of runs <= tau): cumulative counts of
    # the draws in sorted order, read at each tau's rank.
    order = np.argsort(x, kind="stable")
    cum = np.zeros((n_resamples, x.size + 1))
    np.cumsum(resample_counts(idx, x.size)[:, order], axis=1, out=cum[:, 1:])
    at_most = cum[:, np.searchsorted(x[order], t, side="right")]
    return _percentile((x.size - at_most) / x.size, confidence)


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


# --- arms shown, figures and the report section -------------------------------------------------

MAX_ROWS = 6
LABELS = {"mean_reward": "mean reward over the run", "end_reward": "end-run reward"}
BASE_STYLE = {"sarsa": dict(color="black", ls="--"), "tamer": dict(color="0.45", ls=":")}


def _arm_label(c: Any, value: float | None) -> str:
    if c.technique in ("sarsa", "tamer"):
        return {"sarsa": "SARSA-only", "tamer": "TAMER-only"}[c.technique]
    if c.mode == "sequential":
        return f"{c.technique} β={value:g}"
    return f"{c.technique} c_s={c.cs:g}, from ep. {c.train_start}"


@dataclass(frozen=True)
class Entry:
    """The arms of one set of interval figures: a Ĥ source's, or part ``part`` of ``parts``.

    Attributes:
        source: The Ĥ source (trainer or model) the arms share.
        half: The runs shown: "test" replicates or "all".
        arms: (label, condition) per row, at most MAX_ROWS.
        part: This entry's number among the source's entries (1-based).
        parts: How many entries the source's arms were split into.
    """

    source: str
    half: str
    arms: list[tuple[str, Any]]
    part: int = 1
    parts: int = 1

    @property
    def name_suffix(self) -> str:
        """Added to the figures' file names: "" for a whole source, else ``_part-k-of-n``."""
        return "" if self.parts == 1 else f"_part-{self.part}-of-{self.parts}"

    @property
    def title_suffix(self) -> str:
        """Added to the figures' titles: "" for a whole source, else ``, part k of n``."""
        return "" if self.parts == 1 else f", part {self.part} of {self.parts}"


def display_arms(conds: list[Any]) -> list[Entry]:
    """Per Ĥ source of one study and task, the arms its figures show.

    Sequential: SARSA-only, the source's TAMER-only and each technique at its best β
    (selected as the findings do), all on the test replicates ("test"), so the estimates
    of the selected arms are not biased by the selection. Simultaneous: SARSA-only and every
    condition of the source, all runs ("all"). At most MAX_ROWS arms per entry: larger
    sets are split in order into entries numbered part 1 of n, ..., part n of n.
    """
    from tamerbench.report import findings as fnd

    sarsa = [c for c in conds if c.technique == "sarsa"][:1]
    out = []
    for source in sorted({c.source for c in conds if c.technique != "sarsa"}):
        mine = [c for c in conds if c.source == source and c.technique != "sarsa"]
        seq = all(c.mode == "sequential" for c in mine)
        if seq:
            by_tech: dict[str, list[Any]] = {}
            for c in mine:
                by_tech.setdefault(c.technique, []).append(c)
            chosen = [fnd.select(cs, "fixed" if t == "tamer" else "best", "beta")
                      for t, cs in sorted(by_tech.items(), key=lambda kv: kv[0] != "tamer")]
            arms = [(_arm_label(c, None), c) for c in sarsa] + \
                [(_arm_label(s.cond, s.value), s.cond) for s in chosen]
        else:
            arms = [(_arm_label(c, None), c) for c in sarsa + sorted(
                mine, key=lambda c: (c.technique, c.cs, c.train_start))]
        half = "test" if seq else "all"
        chunks = [arms[i:i + MAX_ROWS] for i in range(0, len(arms), MAX_ROWS)]
        out += [Entry(source, half, chunk, k, len(chunks)) for k, chunk in enumerate(chunks, 1)]
    return out


def _new_figure(nrows: int, ncols: int, width: float, height: float,
                left: float = 0.08, bottom: float = 1.1) -> tuple[Any, np.ndarray]:
    """A Figure on the Agg canvas (no pyplot) with fixed margins.

    Fixed margins because constrained layout is slow; ``left`` leaves room for row labels.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    axes = np.array(fig.subplots(nrows, ncols, squeeze=False))
    fig.subplots_adjust(left=left, right=0.98, top=1 - 0.9 / height, bottom=bottom / height,
                        wspace=0.12 if left > 0.1 else 0.25)
    return fig, axes


def _xlim(values: list[np.ndarray], bounds: tuple[float, float]) -> tuple[float, float]:
    allv = np.concatenate([np.asarray(v, dtype=float).ravel() for v in values])
    allv = allv[np.isfinite(allv)]
    lo, hi = (float(allv.min()), float(allv.max())) if allv.size else bounds
    pad = 0.05 * (hi - lo or 1.0)
    return max(bounds[0], lo - pad), min(bounds[1], hi + pad)


def _color(label: str, i: int) -> dict[str, Any]:
    from tamerbench.report.figures import COLORBLIND

    for tech, style in BASE_STYLE.items():
        if label == {"sarsa": "SARSA-only", "tamer": "TAMER-only"}[tech]:
            return style
    return dict(color=COLORBLIND[i % MAX_ROWS % len(COLORBLIND)], ls="-")


EST_STYLE = {"mean": dict(color="#0072B2", marker="o", dy=-0.27),
             "median": dict(color="#D55E00", marker="s", dy=-0.12),
             "iqm": dict(color="#009E73", marker="D", dy=0.03)}


def interval_figure(arms: Mapping[str, Mapping[str, np.ndarray]], est: pd.DataFrame,
                    bounds: tuple[float, float], title: str, rng: np.random.Generator) -> Any:
    """Interval estimates: one panel per metric, one row per arm (at most MAX_ROWS).

    Each row holds the mean, median and IQM with their CIs and, just below them, the
    arm's per-run values as a strip. ``est``: interval_estimates rows with a ``label``
    column; ``arms``: label -> metric -> per-run values; the x axis stays within
    ``bounds`` (the metric's possible range).
    """
    labels = list(arms)
    fig, axes = _new_figure(1, len(LABELS), 13.0, 1.9 + 0.75 * len(labels), left=0.14)
    for ax, (metric, mlabel) in zip(axes[0], LABELS.items(), strict=True):
        e_m = est[est.metric == metric]
        lim = _xlim([arms[a][metric] for a in labels]
                    + [e_m[col].to_numpy() for col in ("low", "high")], bounds)
        for i, label in enumerate(labels):
            x = arms[label][metric]
            ax.scatter(x, i + 0.2 + 0.16 * rng.random(x.size), s=8, color="0.45", alpha=0.55,
                       lw=0, label="one run" if i == 0 else None)
            for name, st in EST_STYLE.items():
                e = e_m[(e_m.label == label) & (e_m.estimator == name)]
                if len(e):
                    e = e.iloc[0]
                    y = i + st["dy"]
                    ax.plot([e.low, e.high], [y, y], lw=2.5, color=st["color"])
                    ax.plot([e.estimate], [y], st["marker"], color=st["color"], ms=4.5,
                            label=(name.upper() if name == "iqm" else name) if i == 0 else None)
        ax.set_yticks(range(len(labels)), labels if ax is axes[0, 0] else [""] * len(labels))
        ax.set_ylim(len(labels) - 0.5, -0.6)
        ax.set_xlim(*lim)
        ax.set_title(mlabel, fontsize=10)
        ax.grid(axis="x", alpha=0.3)
        ax.set_xlabel("reward per episode", fontsize=9)
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle(f"{title}: mean, median, IQM with 95% bootstrap CIs", fontsize=10)
    return fig


def poi_figure(mats: Mapping[str, pd.DataFrame], labels: list[str], title: str) -> Any:
    """Heatmaps of P(row arm > column arm) per metric, each cell with its 95% CI."""
    n = len(labels)
    fig, axes = _new_figure(1, len(mats), 7.0 * len(mats), 3.6 + 0.75 * n, left=0.17,
                            bottom=2.4)
    for ax, (metric, m) in zip(axes[0], mats.items(), strict=True):
        grid = m.pivot(index="row", columns="col", values="poi").loc[labels, labels]
        ax.imshow(grid.to_numpy(), vmin=0, vmax=1, cmap="RdBu_r")
        cells = {(r.row, r.col): r for r in m.itertuples(index=False)}
        for i, a in enumerate(labels):
            for j, b in enumerate(labels):
                cell = cells[a, b]
                text = f"{cell.poi:.2f}" if i == j else \
                    f"{cell.poi:.2f}\n[{cell.low:.2f}, {cell.high:.2f}]"
                ax.text(j, i, text, ha="center", va="center", fontsize=7,
                        color="white" if abs(cell.poi - 0.5) > 0.3 else "black")
        ax.set_xticks(range(n), labels, rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(n), labels if ax is axes[0, 0] else [""] * n, fontsize=8)
        ax.set_title(f"P(row > column), {LABELS[metric]}", fontsize=9)
    fig.suptitle(title)
    return fig


def profile_taus(arms: Mapping[str, Mapping[str, np.ndarray]], bounds: tuple[float, float],
                 metric: str, n: int = 200) -> np.ndarray:
    """The thresholds tau of a performance profile: the data's span within the range."""
    return np.linspace(*_xlim([a[metric] for a in arms.values()], bounds), n)


def profile_bands(arms: Mapping[str, Mapping[str, np.ndarray]], bounds: tuple[float, float],
                  rng: np.random.Generator, n_resamples: int = 500
                  ) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
    """(metric, arm) -> the 95% bootstrap band of its profile (arms with two runs or more)."""
    out = {}
    for metric in LABELS:
        taus = profile_taus(arms, bounds, metric)
        for label, v in arms.items():
            if v[metric].size >= 2:
                out[metric, label] = profile_band(v[metric], taus, rng, n_resamples)
    return out


def profile_figure(arms: Mapping[str, Mapping[str, np.ndarray]], bounds: tuple[float, float],
                   title: str, rng: np.random.Generator,
                   bands: Mapping[tuple[str, str], tuple[np.ndarray, np.ndarray]] | None = None
                   ) -> Any:
    """Performance profiles per metric: fraction of runs above tau, one line per arm.

    Each line has a 95% bootstrap band (``bands`` from :func:`profile_bands`, else drawn
    here from ``rng``); tau spans the data within the possible range.
    """
    labels = list(arms)
    if bands is None:
        bands = profile_bands(arms, bounds, rng)
    fig, axes = _new_figure(1, len(LABELS), 12.0, 4.4)
    for ax, (metric, mlabel) in zip(axes[0], LABELS.items(), strict=True):
        taus = profile_taus(arms, bounds, metric)
        for i, label in enumerate(labels):
            x, style = arms[label][metric], _color(label, i)
            ax.plot(taus, performance_profile(x, taus), label=label, lw=1.5, **style)
            if (metric, label) in bands:
                low, high = bands[metric, label]
                ax.fill_between(taus, low, high, color=style["color"], alpha=0.12, lw=0)
        ax.set(xlim=(taus[0], taus[-1]), ylim=(0, 1.02), xlabel=f"tau ({mlabel})",
               ylabel="fraction of runs above tau", title=mlabel)
        ax.legend(fontsize=8, loc="lower left")
    fig.suptitle(title)
    return fig


def _fmt_iv(e: Any) -> str:
    f = ".1f" if max(abs(e.estimate), abs(e.low), abs(e.high)) >= 10 else ".3g"
    return f"{e.estimate:{f}} [{e.low:{f}}, {e.high:{f}}]"


_CELLS = [(metric, name) for metric in LABELS for name in ESTIMATORS]


def condition_table(runs: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    """Per condition (all runs): mean, median and IQM of both metrics with their CIs."""
    est = interval_estimates(runs, ["study", "task", "condition"], rng)
    found = {(r.study, r.task, r.condition, r.metric, r.estimator): r
             for r in est.itertuples(index=False)}  # one pass, not a filter per cell
    rows = []
    for study, task, cond in sorted({k[:3] for k in found}):
        row = dict(study=study, task=task, condition=cond,
                   runs=int(found[(study, task, cond, *_CELLS[0])].n))
        for metric, name in _CELLS:
            mlabel = LABELS[metric]
            row[f"{name.upper() if name == 'iqm' else name} of {mlabel} (95% CI)"] = \
                _fmt_iv(found[(study, task, cond, metric, name)])
        rows.append(row)
    return pd.DataFrame(rows)


def add_intervals(doc: Any, runs: pd.DataFrame, rng: np.random.Generator) -> None:
    """Add "Interval estimates" (table and, per study, task and Ĥ, three figures) to ``doc``."""
    from tamerbench.report import findings as fnd
    from tamerbench.report.figures import Drawing

    doc.heading(2, "Interval estimates (mean, median, IQM; probability of improvement; "
                   "performance profiles)")
    doc.para("In the manner of rliable: per condition the mean, median and interquartile "
             "mean (IQM, mean of the middle 50% of runs) with 95% percentile bootstrap CIs "
             f"({N_RESAMPLES} resamples of the runs, stratified by condition; display "
             "only, not tests). The figures show, per study, task and Ĥ, SARSA-only, "
             "TAMER-only and each technique at its best β (selected on the selection "
             "replicates; figures use the other replicates), with every run as a dot.")
    doc.table(condition_table(runs, rng))
    for (study, task), conds in sorted(fnd.index(runs).items()):
        variant = str(runs.loc[(runs["study"] == study) & (runs["task"] == task),
                               "variant"].iloc[0])
        bounds = reward_bounds(task, variant)
        for entry in display_arms(conds):
            vals = {lab: {m: c.arm(m, entry.half)[0] for m in LABELS} for lab, c in entry.arms}
            frame = pd.concat([pd.DataFrame(dict(label=lab, mean_reward=v["mean_reward"],
                                                 end_reward=v["end_reward"]))
                               for lab, v in vals.items()], ignore_index=True)
            est = interval_estimates(frame, ["label"], rng)
            title = f"{study}, {task}, Ĥ {entry.source}" + entry.title_suffix + \
                (" (test replicates)" if entry.half == "test" else "")
            slug = "_".join(x for x in (study, task, entry.source) if x)
            slug = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in slug) + \
                entry.name_suffix
            # The figures' dots are jittered by their own generator, and every bootstrap
            # is drawn here from ``rng``: a figure is the same wherever it is drawn.
            doc.figure(f"intervals_{slug}.png",
                       Drawing(interval_figure, (vals, est, bounds, title,
                                                 np.random.default_rng(0))),
                       f"{title}: mean, median and IQM with 95% bootstrap CIs and per-run dots")
            mats = {m: poi_matrix({lab: v[m] for lab, v in vals.items()}, rng, 1000)
                    for m in LABELS}
            doc.figure(f"poi_{slug}.png", Drawing(poi_figure, (mats, list(vals), title)),
                       f"{title}: probability of improvement P(row > column) with 95% CIs")
            bands = profile_bands(vals, bounds, rng)
            doc.figure(f"profiles_{slug}.png",
                       Drawing(profile_figure, (vals, bounds, title,
                                                np.random.default_rng(0), bands)),
                       f"{title}: performance profiles (fraction of runs above tau)")
