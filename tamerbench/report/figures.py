"""Figures of a report. Drawing only: every input is a summary frame computed by ``stats``.

Figures are plain ``matplotlib.figure.Figure`` objects rendered with the Agg canvas
(no pyplot state, no display needed); :func:`to_png` turns one into PNG bytes. A panel
carries about six lines at most (the caller facets by technique and by Ĥ or trainer),
baselines have their own line styles, and every interval is drawn with the per-run
values beside it.
"""

from __future__ import annotations

import functools
import io
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from tamerbench.report.stats import METRICS

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# matplotlib is imported where a figure is drawn, not with this module: a report's
# figures are drawn by a worker process (Painter), which then imports it while the
# report's own process computes the statistics.

SARSA_STYLE = dict(color="black", ls="--", lw=1.4)
#: TAMER-only baselines: greys with distinct dash patterns, so two never look alike.
TAMER_STYLES = (dict(color="0.45", ls=":", lw=1.6), dict(color="0.6", ls="-.", lw=1.4),
                dict(color="0.3", ls=(0, (1, 3)), lw=1.6),
                dict(color="0.7", ls=(0, (5, 2)), lw=1.4))
ZOOM_EPISODES = {"mountain_car": 75, "cart_pole": 30}
"""Episodes of the early-episode panel, as in the paper's Fig. 1 (75) and Fig. 2 (30)."""
FONT = {"font.size": 8.5, "axes.titlesize": 9, "axes.labelsize": 8.5, "legend.fontsize": 7.5,
        "xtick.labelsize": 7.5, "ytick.labelsize": 7.5,
        # Titles sit at the top of their axes (nothing is drawn above an axes): a fixed
        # position spares matplotlib measuring every tick label to place each title.
        "axes.titley": 1.0}
#: seaborn's "whitegrid" style, written out so that drawing a report does not import seaborn
#: (its import is slower than drawing most figures).
WHITEGRID = {
    "figure.facecolor": "white", "axes.labelcolor": ".15", "xtick.direction": "out",
    "ytick.direction": "out", "xtick.color": ".15", "ytick.color": ".15", "axes.axisbelow": True,
    "grid.linestyle": "-", "text.color": ".15", "font.family": ["sans-serif"],
    "font.sans-serif": ["Arial", "DejaVu Sans", "Liberation Sans", "Bitstream Vera Sans",
                        "sans-serif"],
    "lines.solid_capstyle": "round", "patch.edgecolor": "w", "patch.force_edgecolor": True,
    "xtick.top": False, "ytick.right": False, "axes.grid": True, "axes.facecolor": "white",
    "axes.edgecolor": ".8", "grid.color": ".8", "axes.spines.left": True,
    "axes.spines.bottom": True, "axes.spines.right": True, "axes.spines.top": True,
    "xtick.bottom": False, "ytick.left": False}
#: seaborn's "colorblind" palette (Wong-style, colour-blind safe), as hex colours.
COLORBLIND = ("#0173b2", "#de8f05", "#029e73", "#d55e00", "#cc78bc", "#ca9161", "#fbafe4",
              "#949494", "#ece133", "#56b4e9")


def palette(n: int) -> list[object]:
    """``n`` distinct colours: the colour-blind palette for up to 8, else viridis samples.

    The same colours as ``seaborn.color_palette("colorblind" or "viridis", n)``.
    """
    if n <= 8:
        return [COLORBLIND[i % len(COLORBLIND)] for i in range(n)]
    import matplotlib as mpl

    return [tuple(c[:3]) for c in mpl.colormaps["viridis"](np.linspace(0, 1, n + 2)[1:-1])]


@dataclass(frozen=True)
class Panel:
    """One panel: a title and the conditions drawn in it, in legend order."""

    title: str
    conditions: tuple[str, ...]


@dataclass(frozen=True)
class Curves:
    """Everything a learning-curve figure draws.

    Attributes:
        summary: ``stats.curve_summary`` rows (condition, episode, mean, low, high).
        panels: The panels, each with its conditions.
        styles: condition -> line style (``color``, ``ls``, ``lw``).
        windows: condition -> (first, last) training episode (simultaneous mode).
        zoom: Episodes of the early-episode panel (0: none).
        band_label: What the band is ("95% CI", "±1 SE").
    """

    summary: pd.DataFrame
    panels: Sequence[Panel]
    styles: Mapping[str, Mapping[str, object]]
    windows: Mapping[str, tuple[int, int]] = field(default_factory=dict)
    zoom: int = 0
    band_label: str = "95% CI"


def _figure(width: float, height: float, layout: str | None = "constrained") -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _axes(fig: Figure, nrows: int, ncols: int, **grid: object) -> np.ndarray:
    return np.asarray(fig.subplots(nrows, ncols, squeeze=False, **grid))


def _styled(draw: Callable[..., Figure]) -> Callable[..., Figure]:
    """Draw inside the report's style: white grid, small fonts (read when text is made)."""
    @functools.wraps(draw)
    def wrapper(*args: object, **kwargs: object) -> Figure:
        import matplotlib as mpl

        with mpl.rc_context({**WHITEGRID, **FONT}):
            return draw(*args, **kwargs)
    return wrapper


def line_styles(conditions: pd.DataFrame,
                baselines: Sequence[str] = ("sarsa", "tamer")) -> dict[str, dict[str, object]]:
    """Condition -> style for one panel's conditions (columns ``condition``, ``technique``).

    SARSA-only is black dashed, TAMER-only baselines get distinct grey dash patterns, the
    others solid lines in distinct colour-blind-safe colours, in the given order. Only the
    techniques in ``baselines`` are styled as baselines.
    """
    out: dict[str, dict[str, object]] = {}
    base = [b for b in ("sarsa", "tamer") if b in baselines]
    others = conditions[~conditions["technique"].isin(base)]["condition"]
    colors = palette(len(others))
    colors = dict(zip(others, colors, strict=True))
    n_tamer = 0
    for cond, tech in zip(conditions["condition"], conditions["technique"], strict=True):
        if tech == "sarsa" and "sarsa" in base:
            out[cond] = dict(SARSA_STYLE)
        elif tech == "tamer" and "tamer" in base:
            out[cond] = dict(TAMER_STYLES[n_tamer % len(TAMER_STYLES)])
            n_tamer += 1
        else:
            out[cond] = dict(color=colors[cond], ls="-", lw=1.3)
    return out


@_styled
def learning_curves(curves: Curves, title: str) -> Figure:
    """Mean reward per episode, one line per condition with its band, per panel.

    Each panel has a full-run axis whose y range starts after the first ``zoom`` episodes
    (so they do not squash the rest) and, beside it, the first ``zoom`` episodes at full
    scale. Training windows are shaded in their condition's colour. Panels sit two to a
    row, each with its legend below it; the layout is computed in inches (fixed margins
    sized for the tick labels, titles and legends), not by a layout engine.
    """
    n = len(curves.panels)
    pairs = 2 if n > 1 else 1
    rows = -(-n // pairs)
    per = 2 if curves.zoom else 1
    entries = max(len(p.conditions) + any(c in curves.windows for c in p.conditions)
                  for p in curves.panels)
    pair_w = 6.6 if per == 2 else 5.2
    # two legend columns where the longest label fits in half a panel, else one
    labels = [_panel_label(p, c) for p in curves.panels for c in p.conditions]
    ncol = 2 if _text_width(labels) + 0.45 <= pair_w / 2 else 1
    legend_h = -(-entries // ncol) * 0.15
    ax_h, below, top = 1.9, 0.45, 0.55  # axes height; ticks + xlabel below it; titles above
    row_h = ax_h + below + legend_h + 0.35
    width, height = pair_w * pairs, top + rows * row_h - 0.25
    fig = _figure(width, height, layout=None)
    lines = _by_condition(curves.summary)
    left, gap, right = 0.62, 0.45, 0.12
    main_w = (pair_w - left - right - (gap if per == 2 else 0)) * (2 / 3 if per == 2 else 1)
    zoom_w = pair_w - left - right - gap - main_w
    for i, panel in enumerate(curves.panels):
        r, c = divmod(i, pairs)
        y = height - top - r * row_h - ax_h
        x = c * pair_w + left
        ax = fig.add_axes((x / width, y / height, main_w / width, ax_h / height))
        _curve_panel(ax, curves, panel, lines, zoom_out=per == 2, legend_at=-below / ax_h,
                     ncol=ncol)
        if per == 2:
            zx = x + main_w + gap
            _curve_panel(fig.add_axes((zx / width, y / height, zoom_w / width, ax_h / height)),
                         curves, panel, lines, last=curves.zoom)
    fig.suptitle(title, fontsize=10, y=1 - 0.08 / height, va="top")
    return fig


def _panel_label(panel: Panel, cond: str) -> str:
    """A condition's legend label in ``panel``: without the panel's technique in front."""
    tech = panel.title.split(",")[0]
    return cond[len(tech) + 1:] if tech and cond.startswith(tech + " ") else cond


def _curve_panel(ax: Axes, curves: Curves, panel: Panel, lines: Mapping[str, np.ndarray],
                 zoom_out: bool = False, last: int | None = None,
                 legend_at: float = -0.2, ncol: int = 2) -> None:
    later = []
    for cond in panel.conditions:
        c = lines.get(cond)
        if c is None:
            continue
        if last is not None:
            c = c[:, c[0] <= last]
        later.append(c[1, c[0] > curves.zoom])
        style = curves.styles[cond]
        ax.plot(c[0], c[1], label=_panel_label(panel, cond), **style)
        ax.fill_between(c[0], c[2], c[3], color=style["color"], alpha=0.15, lw=0)
        if cond in curves.windows:
            lo, hi = curves.windows[cond]
            ax.axvspan(lo - 0.5, hi + 0.5, color=style["color"], alpha=0.12, lw=0)
    if last is not None:
        ax.set(title=f"first {last} episodes", xlabel="episode", xlim=(1, last))
        return
    ax.set(title=panel.title, xlabel="episode", ylabel=f"reward (mean, band {curves.band_label})")
    if zoom_out and curves.zoom:
        _ylim_after(ax, np.concatenate(later) if later else np.array([]))
    handles, labels = ax.get_legend_handles_labels()
    if any(c in curves.windows for c in panel.conditions):
        from matplotlib.patches import Patch

        handles.append(Patch(color="0.6", alpha=0.3, lw=0))
        labels.append("shaded: training window")
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.0, legend_at), ncol=ncol,
              frameon=False, borderaxespad=0.0)


def _ylim_after(ax: Axes, later: np.ndarray) -> None:
    """Y range of the mean lines' values ``later`` (those after the zoomed episodes)."""
    if not later.size:
        return
    lo, hi = float(later.min()), float(later.max())
    pad = max(0.15 * (hi - lo), 1.0)
    ax.set_ylim(lo - 2 * pad, hi + pad)


def _by_condition(summary: pd.DataFrame) -> dict[str, np.ndarray]:
    """Condition -> 4 x episodes array (episode, mean, low, high) of a curve summary."""
    cond = summary["condition"].to_numpy()
    data = summary[["episode", "mean", "low", "high"]].to_numpy(dtype=float).T
    order = np.argsort(cond, kind="stable")
    keys, starts = np.unique(cond[order], return_index=True)
    ends = [*starts[1:], len(order)]
    return {str(k): data[:, order[a:b]] for k, a, b in zip(keys, starts, ends, strict=True)}


def _strip(ax: Axes, values: np.ndarray, at: float, offset: float, color: object,
           vertical: bool, rng: np.random.Generator) -> None:
    """Per-run values as small dots beside an interval drawn at ``at``."""
    jitter = at + offset + rng.uniform(-0.12, 0.12, len(values)) * abs(offset) * 2
    x, y = (jitter, values) if vertical else (values, jitter)
    ax.scatter(x, y, s=6, color=color, alpha=0.45, lw=0)


def _text_width(labels: Sequence[str], size: float = 7.5) -> float:
    """About the width in inches of the longest of ``labels`` at font ``size`` (points)."""
    return max((len(str(t)) for t in labels), default=0) * size * 0.55 / 72


@_styled
def scores(summary: pd.DataFrame, values: Mapping[tuple[str, str], np.ndarray],
           conditions: pd.DataFrame, title: str) -> Figure:
    """Per-run scores: per metric, one row per condition with its mean, interval and runs.

    ``summary``: ``stats.summarize(runs, by=["condition"])`` with ``low``/``high`` already
    cut to the possible range by the caller; ``values``: (condition, metric) -> per-run values;
    ``conditions``: condition and technique, in display order. The intervals, means and
    runs of a panel are drawn as one collection each; the margins are computed in inches.
    """
    n = len(conditions)
    width, height = 11.0, 0.24 * n + 1.3
    fig = _figure(width, height, layout=None)
    left = min(_text_width(conditions["condition"]) + 0.25, 4.0)
    top, bottom, gap = 0.45, 0.5, 0.25
    ax_w = (width - left - 0.15 - gap) / len(METRICS)
    axes = [fig.add_axes(((left + i * (ax_w + gap)) / width, bottom / height, ax_w / width,
                          (height - top - bottom) / height)) for i in range(len(METRICS))]
    styles = line_styles(conditions)
    techs = [t for t in conditions["technique"].unique() if t not in ("sarsa", "tamer")]
    colors = dict(zip(techs, [COLORBLIND[i % len(COLORBLIND)] for i in range(len(techs))],
                      strict=True))
    for cond, tech in zip(conditions["condition"], conditions["technique"], strict=True):
        if tech in colors:  # one colour per technique: rows of a technique read as a group
            styles[cond]["color"] = colors[tech]
    rng = np.random.default_rng(0)  # jitter of the dots only
    conds = list(conditions["condition"])
    from matplotlib.collections import LineCollection
    from matplotlib.colors import to_rgba

    rgba = [to_rgba(styles[c]["color"]) for c in conds]
    for ax, (metric, label) in zip(axes, METRICS.items(), strict=True):
        s = summary[summary["metric"] == metric].set_index("condition").loc[conds]
        ax.add_collection(LineCollection(
            [((lo, y), (hi, y)) for y, (lo, hi) in enumerate(zip(s["low"], s["high"],
                                                                strict=True))],
            colors=rgba, linewidths=2.2,
            linestyles=["-" if styles[c]["ls"] == "-" else (0, (2, 1)) for c in conds]))
        ax.scatter(s["mean"], range(n), s=16, c=rgba, lw=0, zorder=3)
        runs = [np.asarray(values[(c, metric)], dtype=float) for c in conds]
        ys = np.concatenate([y + 0.3 + rng.uniform(-0.12, 0.12, len(v)) * 0.6
                             for y, v in enumerate(runs)]) if runs else np.array([])
        ax.scatter(np.concatenate(runs) if runs else [], ys, s=6, lw=0, alpha=0.45,
                   c=[rgba[i] for i, v in enumerate(runs) for _ in range(len(v))] or None)
        ax.set_yticks(range(n), labels=conds)
        ax.set_ylim(n - 0.4, -0.6)
        ax.set(title=label, xlabel=f"{label} (mean and 95% CI; dots: runs)")
    for ax in axes[1:]:
        ax.tick_params(labelleft=False)
    fig.suptitle(title, fontsize=10, y=1 - 0.06 / height, va="top")
    return fig


@_styled
def sensitivity(summary: pd.DataFrame, values: Mapping[tuple, np.ndarray], param: str,
                facets: Sequence[str], title: str) -> Figure:
    """Each metric (rows) against ``param`` per facet (columns: Ĥ or trainer), as Fig. 3.

    ``summary``: ``stats.summarize(runs, by=["facet", "series", "technique", param])``;
    series with one value of ``param`` (the baselines) are horizontal lines with their
    band. ``values``: (facet, series, param value, metric) -> per-run values, drawn beside
    each interval. Intervals are 95% CIs.
    """
    swept = summary.groupby(["facet", "series"])[param].transform("nunique") > 1
    xs = np.unique(summary.loc[swept, param].dropna())
    log = len(xs) > 0 and xs.min() > 0 and xs.max() / xs.min() >= 10
    series = list(summary.loc[swept, "series"].unique())
    base = summary[~swept].drop_duplicates(["facet", "series"])
    # Fixed margins in inches: two-line y labels left of every column, the legend right.
    legend_w = _text_width([*series, *base["series"]]) + 0.5
    left, gap, right, top, bottom, vgap = 0.85, 0.85, legend_w + 0.1, 0.55, 0.5, 0.75
    col_w = max((max(4.6 * len(facets), 6.0) - left - right - gap * (len(facets) - 1))
                / len(facets), 2.6)
    width = left + right + col_w * len(facets) + gap * (len(facets) - 1)
    height = 6.2
    row_h = (height - top - bottom - vgap * (len(METRICS) - 1)) / len(METRICS)
    fig = _figure(width, height, layout=None)
    axes = np.array([[fig.add_axes(((left + j * (col_w + gap)) / width,
                                    (height - top - row_h - i * (row_h + vgap)) / height,
                                    col_w / width, row_h / height))
                      for j in range(len(facets))] for i in range(len(METRICS))])
    rng = np.random.default_rng(0)
    for j, facet in enumerate(facets):
        fs = summary[summary["facet"] == facet]
        styles = line_styles(pd.DataFrame({
            "condition": [*series, *base.loc[base["facet"] == facet, "series"]],
            "technique": [*[_tech(fs, x) for x in series],
                          *base.loc[base["facet"] == facet, "technique"]]}))
        for i, (metric, label) in enumerate(METRICS.items()):
            ax = axes[i, j]
            m = fs[fs["metric"] == metric]
            for k, name in enumerate(series):
                _swept_line(ax, m[m["series"] == name].sort_values(param), param, name,
                            styles[name], values, (facet, metric), k, len(series), log, rng)
            for name in base.loc[base["facet"] == facet, "series"]:
                row = m[m["series"] == name].iloc[0]
                ax.axhline(row["mean"], label=name, **styles[name])
                ax.axhspan(row["low"], row["high"], color=styles[name]["color"], alpha=0.1, lw=0)
            ax.set(xlabel=param, ylabel=f"{label}\n(mean, 95% CI; dots: runs)",
                   title=f"{facet}: {label}" if facet else label)
            _x_axis(ax, xs, log)
    # one legend for every panel's lines, right of the top-right panel (whose own facet
    # may have no line of its own)
    handles: dict[str, Any] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    if handles:
        axes[0, -1].legend(list(handles.values()), list(handles), loc="upper left",
                           bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.suptitle(title, fontsize=10, y=1 - 0.08 / height, va="top")
    return fig


def _tech(frame: pd.DataFrame, series: str) -> str:
    t = frame.loc[frame["series"] == series, "technique"]
    return str(t.iloc[0]) if len(t) else "other"


def _swept_line(ax: Axes, s: pd.DataFrame, param: str, name: str, style: Mapping[str, object],
                values: Mapping[tuple, np.ndarray], key: tuple[str, str], k: int, n: int,
                log: bool, rng: np.random.Generator) -> None:
    if s.empty:
        return
    dodge = (k - (n - 1) / 2) * 0.035
    x = s[param].to_numpy(dtype=float)
    xd = x * 10 ** dodge if log else x + dodge * (np.ptp(x) or 1.0)
    err = np.vstack([s["mean"] - s["low"], s["high"] - s["mean"]])
    ax.errorbar(xd, s["mean"], yerr=err, marker="o", ms=3.5, capsize=2, label=name, **style)
    facet, metric = key
    px, py = [], []  # every run of the series, drawn as one collection
    for xi, xv in zip(xd, x, strict=True):
        v = values.get((facet, name, xv, metric))
        if v is not None:
            at = np.log10(xi) if log else xi
            pos = at + (0.04 if log else 0.015 * (np.ptp(x) or 1.0))
            spread = rng.uniform(-0.5, 0.5, len(v)) * (0.03 if log else 0.01 * (np.ptp(x) or 1))
            px.append(10 ** (pos + spread) if log else pos + spread)
            py.append(np.asarray(v, dtype=float))
    if px:
        ax.scatter(np.concatenate(px), np.concatenate(py), s=4, color=style["color"],
                   alpha=0.3, lw=0)


def _x_axis(ax: Axes, xs: np.ndarray, log: bool) -> None:
    """Ticks at the tested values, labels thinned so that none overlap."""
    if log:
        ax.set_xscale("log")
    if not len(xs):
        return
    pos = np.log10(xs) if log else xs
    span = float(np.ptp(pos)) or 1.0
    min_gap = span * 0.09  # about a label's width at this figure size
    labels, last = [], -np.inf
    for p, v in zip(pos, xs, strict=True):
        keep = p - last >= min_gap
        labels.append(f"{v:g}" if keep else "")
        last = p if keep else last
    ax.set_xticks(xs, labels=labels)
    ax.minorticks_off()


@_styled
def prior_learning(table: pd.DataFrame, title: str) -> Figure:
    """Paper Fig. 7: mean reward of both groups per pair, ±1 SE bars, runs as dots."""
    fig = _figure(max(2.2 * len(table), 5.0), 3.6)
    ax = _axes(fig, 1, 1)[0, 0]
    rng = np.random.default_rng(0)
    labels = []
    for i, row in enumerate(table.itertuples(index=False)):
        for off, vals, color, name in ((-0.2, row.start_values, "#1f4e9c", "from start"),
                                       (0.2, row.later_values, "#8fb4e6", "after prior learning")):
            vals = np.asarray(vals, dtype=float)
            se = vals.std(ddof=1) / np.sqrt(vals.size) if vals.size > 1 else np.nan
            ax.bar(i + off, vals.mean(), 0.36, yerr=se, color=color, capsize=3,
                   label=name if i == 0 else None)
            _strip(ax, vals, i + off, 0.0, "black", vertical=True, rng=rng)
        labels.append(f"{row.technique}\n{row.task}")
    ax.set_xticks(range(len(table)), labels=labels)
    ax.set(ylabel="mean reward over the equal-length window\n(bars: ±1 SE; dots: runs)")
    ax.legend(loc="best")
    fig.suptitle(title, fontsize=10)
    return fig


def to_png(fig: Figure, dpi: int = 100) -> bytes:
    """PNG bytes of ``fig``."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


@dataclass(frozen=True)
class Drawing:
    """A figure to draw later: ``draw(*args)`` makes it, :meth:`png` encodes it.

    The arguments are data (summaries, per-run values) and every drawing function makes
    its own jitter generator, so the PNG is the same wherever and whenever it is drawn.
    """

    draw: Callable[..., Figure]
    args: tuple = ()

    def png(self) -> bytes:
        """The figure's PNG bytes."""
        return to_png(self.draw(*self.args))


def _draw(drawing: Drawing) -> bytes:
    return drawing.png()


def _warm_up() -> None:
    """Import matplotlib and load its font (a worker does this while the caller loads).

    Then everything imported so far is left out of the cyclic garbage collector's passes
    (``gc.freeze``, see :func:`freeze_imports`).
    """
    to_png(_figure(1.0, 1.0, layout=None))
    freeze_imports()


def freeze_imports() -> None:
    """Leave the objects that exist now out of the cyclic collector's passes (``gc.freeze``).

    For a report's processes: the modules, classes and functions their imports made live
    until the process ends, and each full collection walked them all again (measured on
    ``paper-seq-mc``: about 0.2 s of the 0.8 s the learning-curves figure takes to draw,
    docs/report.md, Speed). Objects made later are collected as before.
    """
    import gc

    gc.freeze()


class Painter:
    """Draws :class:`Drawing` objects into PNG bytes, in ``workers`` processes beside this one.

    Worker processes are forked at once (they inherit the imported modules) and import
    matplotlib while the caller goes on loading results and computing; they draw while it
    computes. :meth:`collect` returns the PNGs of some submitted drawings, drawing in the
    caller what no worker has started yet (last submitted first, while two or more wait,
    or any once the caller has matplotlib); the workers stay up, so one painter can serve
    several reports in turn. :meth:`finish` collects everything and shuts the workers down.
    With ``workers`` 0, or where fork is not available, drawings are drawn when submitted.
    """

    def __init__(self, workers: int = 1) -> None:
        import multiprocessing as mp

        self._pool = None
        self._jobs: list[Job] = []
        if workers > 0 and "fork" in mp.get_all_start_methods():
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("fork"))
            for _ in range(workers):
                self._pool.submit(_warm_up)

    def submit(self, key: str, drawing: Drawing) -> Job:
        """Queue ``drawing`` under ``key`` (drawn now without workers); its :class:`Job`."""
        if self._pool is None:
            job = Job(key, drawing, png=drawing.png())
        else:
            job = Job(key, drawing, future=self._pool.submit(_draw, drawing))
        self._jobs.append(job)
        return job

    def collect(self, jobs: Sequence[Job]) -> dict[str, bytes]:
        """The PNG of each of ``jobs`` by key, once all are drawn (see the class docstring)."""
        import sys

        for job in reversed(jobs):
            waiting = sum(j.future is not None and not (j.future.running() or j.future.done())
                          for j in jobs)
            if job.png is None and job.future is not None and \
                    (waiting >= 2 or "matplotlib.figure" in sys.modules) and job.future.cancel():
                job.png = job.drawing.png()  # not started by a worker: draw it here
        for job in jobs:
            if job.png is None:
                job.png = job.future.result()
        done = {id(j) for j in jobs}
        self._jobs = [j for j in self._jobs if id(j) not in done]
        return {j.key: j.png for j in jobs}

    def finish(self) -> dict[str, bytes]:
        """Every drawing not yet collected, its PNG by key; the workers are shut down."""
        try:
            return self.collect(list(self._jobs))
        finally:
            self.shutdown()

    def shutdown(self) -> None:
        """Stop the workers (drawings not collected are lost)."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None


@dataclass
class Job:
    """One submitted drawing: its key, and its PNG once drawn (else the worker's future)."""

    key: str
    drawing: Drawing
    future: Any = None
    png: bytes | None = None