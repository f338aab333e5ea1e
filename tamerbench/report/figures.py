"""Figures of a report. Drawing only: every input is a summary frame computed by ``stats``.

Figures are plain ``matplotlib.figure.Figure`` objects rendered with the Agg canvas
(no pyplot state, no display needed); :func:`to_png` turns one into PNG bytes.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from tamerbench.report.stats import METRICS

BASELINE_STYLE = {"sarsa": dict(color="black", ls="--"), "tamer": dict(color="0.5", ls=":")}
MAX_CONDITIONS_PER_PANEL = 8


def _figure(ncols: int, width: float = 6.0, height: float = 4.0) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(width * ncols, height), layout="constrained")
    FigureCanvasAgg(fig)
    with sns.axes_style("whitegrid"):
        axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes


def _palette(names: Sequence[str]) -> dict[str, tuple[float, float, float]]:
    colors = sns.color_palette("colorblind" if len(names) <= 10 else "husl", len(names))
    return dict(zip(names, colors, strict=True))


def _style(technique: str, color: tuple[float, float, float]) -> dict[str, object]:
    return dict(BASELINE_STYLE.get(technique, dict(color=color, ls="-")))


def _panels(summary: pd.DataFrame) -> list[tuple[str, list[str]]]:
    """(panel title, conditions): one panel, or one per technique with baselines in each."""
    conds = summary[["technique", "condition"]].drop_duplicates()
    base = list(conds.loc[conds["technique"].isin(BASELINE_STYLE), "condition"])
    techs = [t for t in conds["technique"].unique() if t not in BASELINE_STYLE]
    if len(conds) <= MAX_CONDITIONS_PER_PANEL or len(techs) < 2:
        return [("", list(conds["condition"]))]
    return [(t, list(conds.loc[conds["technique"] == t, "condition"]) + base) for t in techs]


def learning_curves(summary: pd.DataFrame, title: str, band_label: str) -> Figure:
    """Mean reward per episode, one line per condition, with its band (``low``..``high``).

    ``summary``: rows of ``stats.curve_summary`` for one task and mode.
    """
    panels = _panels(summary)
    fig, axes = _figure(len(panels))
    colors = _palette(list(summary["condition"].unique()))
    for ax, (name, conds) in zip(axes, panels, strict=True):
        for cond in conds:
            c = summary[summary["condition"] == cond]
            style = _style(c["technique"].iloc[0], colors[cond])
            ax.plot(c["episode"], c["mean"], lw=1.2, label=cond, **style)
            ax.fill_between(c["episode"], c["low"], c["high"], color=style["color"], alpha=0.2,
                            lw=0)
        ax.set(title=name, xlabel="episode", ylabel=f"reward (mean, band: {band_label})")
        ax.legend(fontsize="small", loc="best")
    fig.suptitle(title)
    return fig


def sensitivity(summary: pd.DataFrame, param: str, title: str) -> Figure:
    """Each metric against ``param``: one line per series (technique) with 95% CI bars.

    ``summary``: ``stats.summarize(runs, by=["series", "technique", param])`` for one
    task, where ``series`` labels a line (the technique, or technique and mode).
    Series with a single value of ``param`` (e.g. baselines) are drawn as horizontal
    lines with their CI band.
    """
    fig, axes = _figure(len(METRICS), width=5.0)
    colors = _palette(list(summary["series"].unique()))
    swept = summary.groupby("series")[param].transform("nunique") > 1
    for ax, (metric, label) in zip(axes, METRICS.items(), strict=True):
        for name, s in summary[summary["metric"] == metric].groupby("series", sort=False):
            _sensitivity_line(ax, s.sort_values(param), param, str(name), colors[name])
        ax.set(xlabel=param, ylabel=f"{label} (mean, 95% CI)", title=label)
        _log_if_wide(ax, summary.loc[swept, param])
        ax.legend(fontsize="small", loc="best")
    fig.suptitle(title)
    return fig


def _sensitivity_line(ax: Axes, s: pd.DataFrame, param: str, name: str,
                      color: tuple[float, float, float]) -> None:
    style = _style(s["technique"].iloc[0], color)
    if s[param].nunique() > 1:
        err = np.vstack([s["mean"] - s["low"], s["high"] - s["mean"]])
        ax.errorbar(s[param], s["mean"], yerr=err, marker="o", capsize=3, label=name, **style)
        return
    row = s.iloc[0]
    ax.axhline(row["mean"], lw=1.2, label=name, **style)
    ax.axhspan(row["low"], row["high"], color=style["color"], alpha=0.12, lw=0)


def _log_if_wide(ax: Axes, x: pd.Series) -> None:
    """Log x axis when the swept values are positive and span a factor 10; ticks at the values."""
    x = np.unique(x.dropna())
    if len(x) and x.min() > 0 and x.max() / x.min() >= 10:
        ax.set_xscale("log")
    ax.set_xticks(x, labels=[f"{v:g}" for v in x])
    ax.minorticks_off()


def to_png(fig: Figure, dpi: int = 110) -> bytes:
    """PNG bytes of ``fig``."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
