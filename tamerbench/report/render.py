"""The report of one or more studies: ``report.md``, a self-contained ``report.html``, ``figures/``.

:func:`build_report` turns the episode frame (one row per episode; docs/cluster.md §The
results store) and the manifests into the three outputs; :func:`cli_report` is
``tamerbench report``.
All numbers come from ``stats`` and ``claims``; this module only formats and writes.
:func:`render` is a list of section calls on a :class:`Context`; a new section is one
function ``section(doc, ctx)`` and one line there.
"""

from __future__ import annotations

import argparse
import base64
import html
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tamerbench.base.atomic import atomic_write
from tamerbench.base.errors import UserError
from tamerbench.report import claims, families, figures, findings, intervals, population, stats

DESCRIPTORS = ("mode", "variant", "beta", "cs", "trainer", "train_start", "train_episodes")
BAND_LABELS = {"ci": "95% CI", "se": "±1 SE"}
MAX_LINES = 6
"""Lines per learning-curve panel before the figure is faceted by technique and Ĥ/trainer."""
COLLAPSE_ROWS = 15
"""Tables longer than this are collapsible (<details>) in the HTML page."""
CSS = ("body{font-family:sans-serif;max-width:75em;margin:auto;padding:0 1em;line-height:1.4}"
       "table{border-collapse:collapse;font-size:85%;margin:.5em 0}"
       "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right;white-space:nowrap}"
       "th{background:#f0f0f0}.scroll{overflow-x:auto;max-width:100%}"
       "figure{margin:1em 0}img{max-width:100%;height:auto}figcaption{font-size:90%}"
       "pre{background:#f4f4f4;padding:.5em;overflow:auto}nav{background:#fafafa;"
       "border:1px solid #ddd;padding:.3em 1em}summary{cursor:pointer;color:#246}")


def anchor(text: str, seen: dict[str, int]) -> str:
    """The heading's anchor id as GitHub makes it; the HTML page uses the same id.

    Lower case, punctuation dropped, spaces to '-'; repeats get -1, -2, ...
    """
    base = re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")
    n = seen.get(base, 0)
    seen[base] = n + 1
    return base if n == 0 else f"{base}-{n}"


@dataclass
class Doc:
    """A report being written in markdown and HTML side by side, with a table of contents."""

    md: list[str] = field(default_factory=list)
    html: list[str] = field(default_factory=list)
    figures: dict[str, bytes] = field(default_factory=dict)
    toc: list[tuple[int, str, str]] = field(default_factory=list)
    toc_at: int | None = None
    painter: figures.Painter | None = None
    _ids: dict[str, int] = field(default_factory=dict)
    _slots: dict[str, tuple[int, str]] = field(default_factory=dict)
    _jobs: list[figures.Job] = field(default_factory=list)
    _early: dict[str, figures.Job] = field(default_factory=dict)

    def heading(self, level: int, text: str) -> str:
        """Add a heading of ``level`` (1 = title); levels 2 and 3 enter the contents."""
        ident = anchor(text, self._ids)
        if level in (2, 3):
            self.toc.append((level, text, ident))
        self.md.append(f"{'#' * level} {text}\n")
        self.html.append(f'<h{level} id="{ident}">{html.escape(text)}</h{level}>')
        return ident

    def contents_here(self) -> None:
        """Put the table of contents at this point (filled in when the page is written)."""
        self.toc_at = len(self.md)
        self.md.append("")
        self.html.append("")

    def para(self, text: str) -> None:
        """Add a paragraph of plain text."""
        self.md.append(f"{text}\n")
        self.html.append(f"<p>{html.escape(text)}</p>")

    def bullets(self, items: Sequence[str]) -> None:
        """Add a bulleted list of plain-text items."""
        self.md.append("".join(f"- {i}\n" for i in items))
        self.html.append("<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>")

    def table(self, frame: pd.DataFrame, what: str = "table") -> None:
        """Add a table of already formatted cells; long ones collapse in the HTML page."""
        self.md.append(_md_table(frame))
        body = ('<div class="scroll">' + frame.to_html(index=False, border=0, na_rep="")
                + "</div>")
        if len(frame) > COLLAPSE_ROWS:
            body = (f"<details><summary>{html.escape(what)}: {len(frame)} rows (show)</summary>"
                    f"{body}</details>")
        self.html.append(body)

    def figure(self, name: str, png: bytes | figures.Drawing, caption: str) -> None:
        """Add figure ``figures/<name>``: embedded as base64 PNG, linked to the full-size file.

        ``png``: the PNG bytes, or a :class:`figures.Drawing`, drawn by the doc's painter
        (possibly in another process; :meth:`finish` collects it) or else at once.
        """
        self.md.append(f"[![{caption}](figures/{name})](figures/{name})\n")
        self._slots[name] = (len(self.html), caption)
        self.html.append("")
        if name in self._early:
            self._jobs.append(self._early.pop(name))
            return
        if isinstance(png, figures.Drawing):
            if self.painter is not None:
                self._jobs.append(self.painter.submit(name, png))
                return
            png = png.png()
        self._embed(name, png)

    def draw_early(self, name: str, drawing: figures.Drawing) -> None:
        """Hand ``drawing`` to the painter now, for the :meth:`figure` ``name`` added later.

        The page is the same; the figure's worker starts on it sooner (a no-op without a
        painter).
        """
        if self.painter is not None and name not in self._early:
            self._early[name] = self.painter.submit(name, drawing)

    def _embed(self, name: str, png: bytes) -> None:
        at, caption = self._slots[name]
        self.figures[name] = png
        data = base64.b64encode(png).decode("ascii")
        self.html[at] = (f'<figure><a href="figures/{html.escape(name)}">'
                         f'<img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
                         f"</a><figcaption>{html.escape(caption)} (click for full size)"
                         "</figcaption></figure>")

    def finish(self) -> None:
        """Collect this doc's figures from the painter, which stays up (a no-op without one)."""
        if self.painter is not None:
            for name, png in self.painter.collect(self._jobs + list(self._early.values())
                                                  ).items():
                if name not in self._slots:  # drawn early but never added
                    continue
                self._embed(name, png)
            self.painter, self._jobs = None, []
            self.figures = {n: self.figures[n] for n in self._slots if n in self.figures}

    def pre(self, text: str, lang: str = "", summary: str | None = None) -> None:
        """Add preformatted text; with ``summary``, collapsible in the HTML page."""
        self.md.append(f"```{lang}\n{text.rstrip()}\n```\n")
        block = f"<pre>{html.escape(text)}</pre>"
        if summary:
            block = f"<details><summary>{html.escape(summary)}</summary>{block}</details>"
        self.html.append(block)

    def _contents(self) -> tuple[str, str]:
        md = "Contents:\n\n" + "".join(f"{'  ' * (lv - 2)}- [{t}](#{i})\n"
                                       for lv, t, i in self.toc)
        items = "".join(f'<li style="margin-left:{(lv - 2) * 1.5}em"><a href="#{i}">'
                        f"{html.escape(t)}</a></li>" for lv, t, i in self.toc)
        return md, f'<nav id="contents"><strong>Contents</strong><ul>{items}</ul></nav>'

    def markdown(self) -> str:
        """The whole markdown report."""
        md = list(self.md)
        if self.toc_at is not None:
            md[self.toc_at] = self._contents()[0]
        return "\n".join(md)

    def html_page(self, title: str) -> str:
        """The whole self-contained HTML page."""
        parts = list(self.html)
        if self.toc_at is not None:
            parts[self.toc_at] = self._contents()[1]
        body = "\n".join(parts)
        return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
                '<meta name="viewport" content="width=device-width, initial-scale=1">'
                f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>\n"
                f"{body}\n</body></html>\n")


def _md_table(frame: pd.DataFrame) -> str:
    def cell(v: object) -> str:
        return "" if v is None or (isinstance(v, float) and np.isnan(v)) else \
            str(v).replace("|", "\\|")
    head = "| " + " | ".join(map(cell, frame.columns)) + " |\n"
    rule = "|" + "---|" * len(frame.columns) + "\n"
    rows = "".join("| " + " | ".join(map(cell, r)) + " |\n" for r in frame.itertuples(index=False))
    return head + rule + rows


def _num(x: float, fmt: str = "") -> str:
    if x is None or not np.isfinite(x):
        return "n/a" if x is None or np.isnan(x) else str(x)
    return format(x, fmt or (".1f" if abs(x) >= 10 else ".3g"))


def _ci(est: float, low: float, high: float, fmt: str = "") -> str:
    return f"{_num(est, fmt)} [{_num(low, fmt)}, {_num(high, fmt)}]"


def _p(p: float) -> str:
    if p is None or np.isnan(p):
        return "n/a"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def _bm(p: float, a12: float) -> str:
    separated = np.isnan(p) and a12 in (0.0, 1.0)
    return "n/a (complete separation)" if separated else _p(p)


def _slug(*parts: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", "_".join(p for p in parts if p))


def _metric_label(metric: str, runs: pd.DataFrame) -> str:
    if metric != "end_reward":
        return stats.METRICS[metric]
    ks = sorted(runs["end_window"].unique())
    return f"end-run reward (last {', '.join(map(str, ks))} episodes)"


# --- the context of a report ---------------------------------------------------------------

@dataclass
class Context:
    """What every section reads: the frames of all studies and the report's options.

    Attributes:
        episodes: The episode frame (every study).
        runs: Its run frame (:func:`stats.per_run_metrics`, with every parameter column).
        manifests: One manifest per study, in the order given.
        band: Learning-curve band, "ci" or "se".
        alpha: Significance level.
        rng: Generator of the display-only bootstraps.
        prefix: Heading prefix of the study being rendered ("" for a one-study report).
    """

    episodes: pd.DataFrame
    runs: pd.DataFrame
    manifests: list[Mapping[str, Any]]
    band: str = "ci"
    alpha: float = 0.05
    rng: np.random.Generator = field(default_factory=np.random.default_rng)
    prefix: str = ""

    @property
    def studies(self) -> list[str]:
        """Study names in manifest order (then any others found in the runs)."""
        names = [str(m.get("study", "?")) for m in self.manifests]
        found = list(self.runs["study"].unique()) if "study" in self.runs else []
        return list(dict.fromkeys([*[n for n in names if n in found], *found])) or names

    def subset(self, study: str | None = None, task: str | None = None) -> Context:
        """The context restricted to one study and/or task."""
        ep, runs = self.episodes, self.runs
        if study is not None and "study" in runs:
            ep = stats.select_rows(ep, ep["study"] == study)
            runs = stats.select_rows(runs, runs["study"] == study)
        if task is not None:
            ep = stats.select_rows(ep, ep["task"] == task)
            runs = stats.select_rows(runs, runs["task"] == task)
        prefix = f"{study}, " if study is not None and len(self.studies) > 1 else self.prefix
        return Context(ep, runs, self.manifests, self.band, self.alpha, self.rng, prefix)


# --- sections ------------------------------------------------------------------------------

def _header(doc: Doc, ctx: Context) -> None:
    runs = ctx.runs
    names = ctx.studies
    doc.heading(1, f"tamerbench report: {' + '.join(names)}")
    n_cond = len(runs[["study", "task", "condition"]].drop_duplicates()) if "study" in runs \
        else len(runs[["task", "condition"]].drop_duplicates())
    lo, hi = int(runs["episodes"].min()), int(runs["episodes"].max())
    studies = f" from {len(names)} studies" if len(names) > 1 else ""
    doc.para(f"{len(runs)} runs in {n_cond} condition(s) on {runs['task'].nunique()} task(s)"
             f"{studies}; {lo if lo == hi else f'{lo} to {hi}'} counted episodes per run.")
    doc.contents_here()


def _methods(doc: Doc, ctx: Context) -> None:
    doc.heading(2, "Methods")
    doc.bullets([
        "Unit of analysis: the run. Each run gives two scalars: its mean reward over all "
        "counted episodes and its end-run reward (mean of its last k episodes).",
        "Intervals in tables are 95% Student-t confidence intervals over runs. Learning-curve "
        f"bands are {BAND_LABELS[ctx.band]} of the per-episode mean over runs, cut to the "
        "episode return's possible range; figures draw every run's value beside each interval.",
        "Comparisons: condition minus baseline (technique sarsa = SARSA-only, tamer = "
        "TAMER-only), Welch's t-test with the 95% CI of the difference, Hedges' g, "
        "Vargha-Delaney A12 (probability that a run of the condition beats a baseline run; "
        "its CI is a percentile bootstrap, for display only), and a Brunner-Munzel p-value as "
        "a pre-declared robustness check.",
        "Multiple comparisons with the baselines: one family per task x metric x baseline "
        "condition. A family where each technique appears once is pre-declared and "
        "Holm-corrected; a family holding a beta / c_s / trainer grid (a technique at several "
        "settings) is exploratory and Benjamini-Hochberg-corrected "
        f"(scipy.stats.false_discovery_control), both at alpha = {ctx.alpha}. Every "
        "significant result says better or worse (the sign of the difference).",
        "Full success (paper): beats both baselines on both metrics; an intersection-union "
        f"test of four one-sided tests, each at alpha = {ctx.alpha}, no correction. Each test "
        "is a paired t-test on replicate-matched runs when both arms hold the same "
        "replicates (common random numbers: replicate r of every condition shares its "
        "environment stream), else Welch's t-test.",
    ])


def _power(doc: Doc, ctx: Context) -> None:
    notes = claims.power_notes(ctx.runs, ctx.alpha)
    if notes.empty:
        return
    sizes = "; ".join(f"n = {n}: " + (f"d >= {m:.2f}" if np.isfinite(m) else "no test possible")
                      for n, m in zip(notes["n"], notes["mde"], strict=True))
    doc.para(f"Power note: some conditions have fewer than 20 runs. The smallest effect a "
             f"two-sided Welch/t test at alpha = {ctx.alpha} detects with 80% power (Cohen's d, "
             f"equal groups) is {sizes}. Read the results below as estimates with their CIs; a "
             "non-significant difference is not evidence of no difference.")


def _facet(conds: pd.DataFrame) -> pd.Series:
    """Per condition its Ĥ or trainer label when the study has several, else ""."""
    others = conds[~conds["technique"].isin(claims.BASELINES)]
    for col in ("hhat_path", "trainer"):
        if col in conds and others[col].nunique(dropna=True) > 1:
            stem = col == "hhat_path"
            return conds[col].map(lambda v, stem=stem: "" if pd.isna(v) else
                                  Path(str(v)).stem if stem else str(v))
    return pd.Series("", index=conds.index)


def _panels(conds: pd.DataFrame, simultaneous: bool,
            levels: Mapping[str, str] | None = None) -> list[figures.Panel]:
    """One panel, or one per technique x Ĥ/trainer with the matched baselines in each.

    ``levels``: condition -> trainer level (:func:`_sweep_facet`). Where the study has one Ĥ
    source and a technique would put more than MAX_LINES conditions in one panel, its
    panels are split by level, each with that level's TAMER-only.
    """
    conds = conds.assign(facet=_facet(conds))
    if levels and (conds["facet"] == "").all():
        level = conds["condition"].map(levels).fillna("").astype(object)
        crowded = conds[~conds["technique"].isin(claims.BASELINES)].groupby("technique").size()
        if (level != "").any() and (crowded > MAX_LINES).any():
            conds = conds.assign(facet=level)
    sarsa = list(conds.loc[conds["technique"] == "sarsa", "condition"])
    tamer = conds[conds["technique"] == "tamer"]
    tamer_is_base = (tamer.groupby("facet").size() <= 1).all() if len(tamer) else True
    base_techs = ("sarsa", "tamer") if tamer_is_base else ("sarsa",)
    main = conds[~conds["technique"].isin(base_techs)]
    windows = main.loc[main["train_episodes"] > 0, "train_start"].nunique() > 1 \
        if simultaneous and "train_episodes" in main else False
    if len(conds) <= MAX_LINES and not (windows and main["technique"].nunique() > 1):
        return [figures.Panel("", tuple(conds["condition"]))]
    panels = []
    for (tech, facet), grp in main.groupby(["technique", "facet"], sort=False):
        base = sarsa + (list(tamer.loc[tamer["facet"].isin((facet, "")), "condition"])
                        if tamer_is_base else [])
        title = f"{tech}, {facet}" if facet else str(tech)
        panels.append(figures.Panel(title, (*grp["condition"], *base)))
    return panels


def _mode_conditions(conds: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Conditions per mode; a mode lacking a baseline technique borrows it from the others."""
    is_base = conds["technique"].isin(claims.BASELINES)
    modes = list(conds.loc[~is_base, "mode"].unique()) or list(conds["mode"].unique())
    out = {}
    for mode in modes:
        own = conds[conds["mode"] == mode]
        borrowed = is_base & ~conds["technique"].isin(own["technique"])
        out[mode] = pd.concat([own, conds[borrowed]])
    return out


def _bounds(runs: pd.DataFrame, task: str) -> tuple[float, float] | None:
    if "max_steps" not in runs or runs["max_steps"].isna().all():
        return None
    return stats.return_range(task, float(runs["max_steps"].max()))


Planned = list[tuple[str, figures.Drawing, str]]
"""Figures computed before they are added to the page: (name, drawing, caption)."""


def _figure_plan(ctx: Context, task: str) -> Planned:
    """The learning-curve figures, then the per-run score figure, of one study's task."""
    return [*_curves(ctx, task), *_scores(ctx, task)]


def _curves(ctx: Context, task: str) -> Planned:
    """The learning-curve figures of one study's task (one per mode)."""
    out: Planned = []
    conds = claims.conditions(ctx.runs)
    summary = stats.curve_summary(ctx.episodes, ctx.band)
    bounds = _bounds(ctx.runs, task)
    if bounds is not None:
        summary = summary.assign(low=summary["low"].clip(*bounds),
                                 high=summary["high"].clip(*bounds))
    per_mode = _mode_conditions(conds)
    levels = dict(zip(ctx.runs["condition"], _sweep_facet(ctx.runs), strict=True))
    for mode, mc in per_mode.items():
        suffix = mode if len(per_mode) > 1 else ""
        sim = mode == "simultaneous"
        windows = {r.condition: (int(r.train_start), int(r.train_start + r.train_episodes - 1))
                   for r in mc.itertuples() if sim and r.train_episodes > 0}
        panels = _panels(mc, sim, levels)
        styles: dict[str, dict[str, object]] = {}
        for p in panels:
            techs = mc.set_index("condition").loc[list(p.conditions), "technique"]
            main = set(techs.iloc[:1]) if p.title else set()
            styles |= figures.line_styles(techs.reset_index(),
                                          [b for b in claims.BASELINES if b not in main])
        zoom = figures.ZOOM_EPISODES.get(task, 0)
        curves = figures.Curves(summary[summary["condition"].isin(mc["condition"])], panels,
                                styles, windows, zoom if ctx.runs["episodes"].max() > 2 * zoom
                                else 0, BAND_LABELS[ctx.band])
        title = f"{ctx.prefix}{task}{f' ({mode})' if suffix else ''}: learning curves"
        cut = f", cut to the possible return range [{bounds[0]:g}, {bounds[1]:g}]" if bounds \
            else ""
        zoomed = (f"; right of each panel the first {curves.zoom} episodes, left the whole run "
                  f"scaled to the episodes after {curves.zoom}") if curves.zoom else ""
        shaded = "; shaded: training window" if windows else ""
        out.append((_slug("curves", ctx.prefix.rstrip(", "), task, suffix) + ".png",
                    figures.Drawing(figures.learning_curves, (curves, title)),
                    f"{title}, mean reward per episode over runs, band {BAND_LABELS[ctx.band]}"
                    f"{cut}{zoomed}{shaded}"))
    return out


def _scores(ctx: Context, task: str) -> Planned:
    """Per-run score figure: every condition's mean, 95% CI and runs, per metric."""
    conds = claims.conditions(ctx.runs)
    summ = stats.summarize(ctx.runs, by=["condition"])
    bounds = _bounds(ctx.runs, task)
    if bounds is not None:
        summ = summ.assign(low=summ["low"].clip(*bounds), high=summ["high"].clip(*bounds))
    values = {(c, m): g[m].to_numpy(dtype=float)
              for c, g in ctx.runs[["condition", *stats.METRICS]].groupby("condition")
              for m in stats.METRICS}
    title = f"{ctx.prefix}{task}: per-run scores"
    cut = " (intervals cut to the possible return range)" if bounds else ""
    return [(_slug("scores", ctx.prefix.rstrip(", "), task) + ".png",
             figures.Drawing(figures.scores, (summ, values, conds[["condition", "technique"]],
                                              title)),
             f"{title}: mean and 95% CI per condition{cut}, each dot one run")]


def _varying(conds: pd.DataFrame) -> list[str]:
    cols = [c for c in (*DESCRIPTORS, *stats.trainer_columns(conds)) if c in conds]
    return [c for c in cols if conds[c].nunique(dropna=False) > 1]


def _condition_table(doc: Doc, ctx: Context) -> None:
    runs = ctx.runs
    conds = claims.conditions(runs)
    summ = stats.summarize(runs, by=["condition"])
    table = conds[["condition", "technique", *_varying(conds), "n"]].rename(columns={"n": "runs"})
    for metric in stats.METRICS:
        s = summ[summ["metric"] == metric].set_index("condition")
        cells = [_ci(*s.loc[c, ["mean", "low", "high"]]) for c in table["condition"]]
        table[f"{_metric_label(metric, runs)} (95% CI)"] = cells
    doc.heading(3, f"{ctx.prefix}Per-condition results")
    doc.table(table.astype(str).replace({"nan": ""}), "per-condition results")


def _comparison_table(fam: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame({
        "condition": fam["condition"],
        "runs (cond/base)": [f"{a}/{b}" for a, b in zip(fam["n"], fam["n_base"], strict=True)],
        "difference (95% CI)": [_ci(*r) for r in fam[["diff", "ci_low", "ci_high"]].to_numpy()],
        "Welch t": [_num(t, ".2f") for t in fam["t"]],
        "df": [_num(d, ".1f") for d in fam["df"]],
        "p": fam["p"].map(_p),
        f"p ({fam['correction'].iloc[0]})": fam["p_adj"].map(_p),
        "result": [d or "no significant difference" for d in fam["direction"]],
        "Hedges' g": [_num(g, ".2f") for g in fam["hedges_g"]],
        "A12 (95% bootstrap CI)": [_ci(*r, ".2f")
                                   for r in fam[["a12", "a12_low", "a12_high"]].to_numpy()],
        "Brunner-Munzel p": [_bm(p, a) for p, a in zip(fam["bm_p"], fam["a12"], strict=True)],
    })


def _comparisons(doc: Doc, ctx: Context) -> None:
    runs = ctx.runs
    comp = claims.comparisons(runs, ctx.rng, ctx.alpha)
    doc.heading(3, f"{ctx.prefix}Comparisons with the baselines")
    if comp.empty:
        doc.para("No comparisons: this task needs a baseline condition (technique sarsa or "
                 "tamer) and at least one other condition.")
        return
    for (metric, base), fam in comp.groupby(["metric", "baseline"], sort=False):
        doc.heading(4, f"{_metric_label(metric, runs)}: conditions vs baseline '{base}'")
        method = fam["correction"].iloc[0]
        kind = ("exploratory grid, Benjamini-Hochberg" if method == "BH"
                else "pre-declared family, Holm")
        better = fam.loc[fam["direction"] == "better", "condition"]
        worse = fam.loc[fam["direction"] == "worse", "condition"]
        doc.para(f"{len(fam)} test(s), {kind}. Significantly better than '{base}': "
                 f"{', '.join(better) or 'none'}. Significantly worse than '{base}': "
                 f"{', '.join(worse) or 'none'}.")
        doc.table(_comparison_table(fam), f"comparisons with '{base}'")


def _full_success(doc: Doc, ctx: Context) -> None:
    runs = ctx.runs
    if not set(claims.BASELINES) <= set(runs["technique"]):
        return
    fs = claims.full_success(runs, ctx.alpha)
    doc.heading(3, f"{ctx.prefix}Full success (paper §3 criterion)")
    if fs.empty:
        doc.para("Both baselines are present but no other technique is: nothing to test.")
        return
    table = fs[["condition"]].copy()
    if fs[["sarsa", "tamer"]].drop_duplicates().shape[0] > 1:
        table["baselines (sarsa / tamer)"] = fs["sarsa"] + " / " + fs["tamer"]
    for col, label in (("p_mean_reward_sarsa", "mean > SARSA-only"),
                       ("p_end_reward_sarsa", "end-run > SARSA-only"),
                       ("p_mean_reward_tamer", "mean > TAMER-only"),
                       ("p_end_reward_tamer", "end-run > TAMER-only")):
        table[f"p ({label})"] = fs[col].map(_p)
    table["test"] = fs["tests"]
    table["full success"] = fs["full_success"].map({True: "yes", False: "no"})
    doc.para(f"One-sided p-values (paired t-test by replicate where both arms hold the same "
             f"replicates, else Welch); full success iff all four are below alpha = "
             f"{ctx.alpha} (intersection-union test, no correction needed).")
    doc.table(table, "full success")


def _sensitivity(doc: Doc, ctx: Context, task: str) -> None:
    """Metric against each swept parameter per Ĥ/trainer: swept series as lines (Fig. 3)."""
    runs = ctx.runs
    axes = [(p, f"{p} sensitivity") for p in claims.sweep_axes(runs)]
    axes += [(p, "trainer robustness") for p in claims.robustness_axes(runs)]
    if not axes:
        return
    mixed = runs["mode"].nunique() > 1
    series = runs["technique"] + (" (" + runs["mode"] + ")" if mixed else "")
    runs = runs.assign(series=series)
    facet_of = {p: _sweep_facet(runs, p) for p, _ in axes}
    # a parameter is drawn only where it varies within a facet's series: one that varies
    # only between facets (a trainer field set by each facet's preset) has no line to draw
    swept_by = {p: runs.assign(facet=facet_of[p]).groupby(["facet", "series"])[p]
                .transform("nunique") > 1 for p, _ in axes}
    axes = [(p, kind) for p, kind in axes if swept_by[p].any()]
    if not axes:
        return
    doc.heading(3, f"{ctx.prefix}Sensitivity and robustness")
    for param, kind in axes:
        swept = swept_by[param]
        runs = runs.assign(facet=facet_of[param])
        facets = sorted(f for f in runs["facet"].unique() if f) or [""]
        shown = runs[swept | runs["technique"].isin(claims.BASELINES)]
        shown = _spread_baselines(shown, facets)
        summ = stats.summarize(shown, by=["facet", "series", "technique", param])
        bounds = _bounds(runs, task)
        if bounds is not None:
            summ = summ.assign(low=summ["low"].clip(*bounds), high=summ["high"].clip(*bounds))
        values = {(f, s, v, m): g[m].to_numpy(dtype=float)
                  for (f, s, v), g in shown.groupby(["facet", "series", param], dropna=False)
                  for m in stats.METRICS}
        title = f"{ctx.prefix}{task}: {kind}, metrics against {param}"
        fig = figures.Drawing(figures.sensitivity, (summ, values, param, facets, title))
        name = _slug("robust" if kind.startswith("trainer") else "sensitivity", param,
                     ctx.prefix.rstrip(", "), task) + ".png"
        hhats = "hhat_path" in runs and runs["hhat_path"].nunique() > 1
        per = f" per {'Ĥ' if hhats else 'trainer'}" if facets != [""] else ""
        doc.figure(name, fig,
                   f"{title}{per} (mean over runs, 95% CI cut to the possible return range, "
                   "dots: runs; horizontal lines: baselines)")
        if param in claims.SWEEP_AXES:
            _edge_note(doc, ctx, param)


def _edge_note(doc: Doc, ctx: Context, param: str) -> None:
    """Say which techniques have their best ``param`` at the edge of the tested range."""
    flags = findings.edge_flags(ctx.runs, param)
    how = (f"best {param} by mean reward over the run on the selection replicates "
           f"(r % {findings.SELECTION_EVERY} == 0), as the findings choose it")
    if flags:
        doc.para(f"Optimum not bracketed ({how}): " + "; ".join(flags) + ". A larger (or "
                 f"smaller) {param} than tested may do better, so these techniques may be "
                 "under-rated; widen the grid to bracket their optimum.")
    else:
        doc.para(f"Every swept technique's best {param} lies inside its tested range ({how}).")


def _sweep_facet(runs: pd.DataFrame, param: str | None = None) -> pd.Series:
    """Per run the panel of ``param``'s sensitivity figure: its Ĥ or trainer (:func:`_facet`).

    Without ``param``, every trainer field that differs between conditions is a level (the
    learning-curve panels' split).

    Where every technique has one Ĥ file and one preset but a trainer field other than
    ``param`` differs between conditions (a study crossing trainer levels, e.g. attention),
    each level is its own panel ("attend=0.3"): a line never pools two trainers' Ĥ (paper
    Fig. 3 draws one Ĥ per panel). Fields drawn per replicate (a population) and ``param``
    itself are not levels; a run without those fields (SARSA-only) has no panel and is
    drawn in every one.
    """
    base = _facet(runs)
    if (base != "").any():
        return base
    others = runs[~runs["technique"].isin(claims.BASELINES)]
    fields = [c for c in claims.robustness_axes(runs)
              if c != param and others[c].nunique(dropna=True) > 1]
    drawn = set().union(*claims.drawn_columns(runs)) if fields else set()
    fields = [c for c in fields if c not in drawn]
    if not fields:
        return base

    def label(row: pd.Series) -> str:
        return ", ".join(f"{c[8:]}={row[c]:g}" for c in fields if pd.notna(row[c]))

    return runs[fields].apply(label, axis=1).astype(object)


def _spread_baselines(shown: pd.DataFrame, facets: list[str]) -> pd.DataFrame:
    """Baselines without a facet (SARSA-only) appear in every facet's panel."""
    if facets == [""]:
        return shown
    blank = shown["facet"] == ""
    copies = [shown[blank].assign(facet=f) for f in facets]
    return pd.concat([shown[~blank], *copies], ignore_index=True)


def _prior_learning(doc: Doc, ctx: Context, task: str) -> None:
    """Fig. 7 of the paper: training after MDP-only learning vs from the start (§4.3)."""
    table = claims.prior_learning(ctx.episodes, ctx.runs)
    if table.empty:
        return
    doc.heading(3, f"{ctx.prefix}Training after prior MDP-only learning vs from the start "
                "(paper Fig. 7)")
    doc.para("Equal-length windows that both begin with training: episodes 1..m-n of the "
             "runs trained from episode 1 against episodes n+1..m of the runs trained from "
             "episode n+1; the two conditions have every other parameter equal. Welch's "
             "t-test of the difference (later minus from start).")
    shown = pd.DataFrame({
        "technique": table["technique"], "trainer": table["trainer"],
        "from start": table["from start"], "after prior learning": table["after prior learning"],
        "window": table["window"],
        "mean from start": [_num(x) for x in table["mean_start"]],
        "mean after prior": [_num(x) for x in table["mean_later"]],
        "difference (95% CI)": [_ci(d, lo, hi) for d, lo, hi in
                                zip(table["diff"], table["ci_low"], table["ci_high"], strict=True)],
        "p": [_p(p) for p in table["p"]],
    })
    doc.table(shown, "prior learning")
    title = f"{ctx.prefix}{task}: with and without prior MDP-only learning (paper Fig. 7)"
    doc.figure(_slug("prior", ctx.prefix.rstrip(", "), task) + ".png",
               figures.Drawing(figures.prior_learning, (table, title)),
               f"{title}: mean reward over the equal-length window, bars ±1 SE as in the paper, "
               "dots: runs")


def _diagnostics(doc: Doc, ctx: Context) -> None:
    """Trainer diagnostics per condition with a trainer (feedback, time, credit, Ĥ quality)."""
    table = stats.trainer_diagnostics(ctx.episodes)
    if table.empty:
        return
    doc.heading(3, f"{ctx.prefix}Trainer diagnostics")
    seq = ctx.runs[(ctx.runs["mode"] == "sequential") & (ctx.runs["trainer"] != "none")]
    notes = ["Per run, over its training episodes, then mean [min, max] over runs: feedback "
             "events and presses per training episode, simulated seconds the trainer was "
             "active, credit accuracy (mean over episodes with credited feedback) and the share "
             "of a fixed state sample where argmax Ĥ is the oracle's greedy action, at the end "
             "of the run."]
    if len(seq) and (table.loc[table["mode"] == "sequential", "recorded training episodes"]
                     == 0).any():
        notes.append("Sequential runs: these results do not record phase 1 (the training "
                     "before the counted run), so their feedback counts, presses and seconds "
                     "are not available; the agreement is that of Ĥ after phase 1.")
    elif len(seq):
        notes.append("Sequential runs: the training figures are those of phase 1 (the "
                     "training before the counted run, not counted in the rewards); the "
                     "agreement is that of Ĥ after phase 1, frozen for the counted run.")
    doc.para(" ".join(notes))
    doc.table(table.astype(str).replace({"nan": "n/a"}), "trainer diagnostics")


def _task_sections(doc: Doc, ctx: Context, plan: Planned) -> None:
    """Every section of one study's task; ``plan``: its :func:`_figure_plan`."""
    task = str(ctx.runs["task"].iloc[0])
    doc.heading(2, f"{ctx.prefix}Task: {task}" if not ctx.prefix else f"{ctx.prefix}{task}")
    _power(doc, ctx)
    for name, drawing, caption in plan:
        doc.figure(name, drawing, caption)
    _condition_table(doc, ctx)
    _comparisons(doc, ctx)
    _full_success(doc, ctx)
    _sensitivity(doc, ctx, task)
    _prior_learning(doc, ctx, task)
    _diagnostics(doc, ctx)
    population.add_population(doc, ctx)


def _field(value: object) -> str:
    if isinstance(value, list | tuple | dict):
        return f"{len(value)} item(s)"
    return "" if value is None else str(value)


def _portable(session: Mapping[str, Any]) -> dict[str, Any]:
    """A manifest session as the report shows it: Ray's session folder by its name only.

    The folder's path (``/tmp/ray/session_...``) is the machine's; the manifest keeps it
    for cleaning up after a killed driver, a report names the session.
    """
    out = dict(session)
    if out.get("ray_session_dir"):
        out["ray_session_dir"] = Path(str(out["ray_session_dir"])).name
    return out


def _provenance(doc: Doc, ctx: Context) -> None:
    doc.heading(2, "Study file and provenance")
    for manifest in ctx.manifests:
        name = str(manifest.get("study", "?"))
        if len(ctx.manifests) > 1:
            doc.heading(3, f"Study {name}")
        keys = [k for k in manifest if k not in ("study_text", "sessions")]
        doc.table(pd.DataFrame({"field": keys, "value": [_field(manifest[k]) for k in keys]}),
                  "manifest")
        sessions = [_portable(s) for s in manifest.get("sessions") or []]
        if sessions:
            doc.heading(3 if len(ctx.manifests) == 1 else 4, "Execution sessions")
            doc.table(pd.DataFrame(sessions).map(_field), "execution sessions")
        doc.heading(3 if len(ctx.manifests) == 1 else 4, "Study file")
        doc.pre(str(manifest.get("study_text", "")), "toml",
                summary=f"the study file of {name} (show)")


def context(episodes: pd.DataFrame, manifest: Mapping[str, Any] | Sequence[Mapping[str, Any]],
            band: str = "ci", end_window: int | Mapping[str, int] | None = None,
            alpha: float = 0.05, seed: int = 0, constants: pd.DataFrame | None = None,
            order: Sequence[str] = ()) -> Context:
    """The :class:`Context` of an episode frame and its manifest(s) (see :func:`render`).

    ``constants``, ``order``: those of a lean frame (:func:`read_folders`); the run frame
    is then the full frame's, and the episode frame stays lean.
    """
    if band not in BAND_LABELS:
        raise ValueError(f"band must be one of {', '.join(BAND_LABELS)}, got {band!r}")
    manifests = [manifest] if isinstance(manifest, Mapping) else list(manifest)
    names = pd.DataFrame(columns=list(order)) if len(order) else episodes
    runs = stats.per_run_metrics(episodes, end_window, columns=claims.parameter_columns(names),
                                 constants=constants, order=order)
    return Context(episodes, runs, manifests, band, alpha, np.random.default_rng(seed))


def figure_workers() -> int:
    """Processes that draw figures beside the report's own: 1 on two cores or more, else 0."""
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return 1 if (cores or 1) >= 2 else 0


def render(episodes: pd.DataFrame, manifest: Mapping[str, Any] | Sequence[Mapping[str, Any]],
           band: str = "ci", end_window: int | Mapping[str, int] | None = None,
           alpha: float = 0.05, seed: int = 0, warnings: Sequence[str] = (),
           workers: int | figures.Painter | None = None,
           constants: pd.DataFrame | None = None, order: Sequence[str] = ()) -> Doc:
    """The report of the episode frame ``episodes`` as a :class:`Doc` (nothing written).

    ``manifest``: the study's manifest, or one per study when ``episodes`` holds several
    (column ``study``). ``end_window``: end-run window k (int, or task -> k; default 10 for
    mountain car, 5 for cart pole). ``seed`` seeds the display-only bootstraps.
    ``warnings`` (from :func:`tamerbench.harness.results.read`) open the report.
    ``workers``: processes drawing figures while the statistics are computed (default
    :func:`figure_workers`; 0 draws each figure in this process when it is added), or a
    :class:`figures.Painter` already started. The report is the same either way.
    ``constants``, ``order``: a lean frame's (:func:`read_folders`); the report is the one
    of the full frame.
    """
    own = not isinstance(workers, figures.Painter)
    painter = figures.Painter(figure_workers() if workers is None else workers) if own \
        else workers
    try:
        doc = _start(episodes, manifest, painter, band=band, end_window=end_window,
                     alpha=alpha, seed=seed, warnings=warnings, constants=constants,
                     order=order)
        doc.finish()
    finally:
        if own:
            painter.shutdown()
    return doc


def _start(episodes: pd.DataFrame, manifest: Mapping[str, Any] | Sequence[Mapping[str, Any]],
           painter: figures.Painter, band: str = "ci",
           end_window: int | Mapping[str, int] | None = None, alpha: float = 0.05,
           seed: int = 0, warnings: Sequence[str] = (), constants: pd.DataFrame | None = None,
           order: Sequence[str] = ()) -> Doc:
    """The report's :class:`Doc` with its figures submitted to ``painter``, not yet collected."""
    doc = Doc(painter=painter)
    ctx = context(episodes, manifest, band, end_window, alpha, seed, constants, order)
    try:
        _sections(doc, ctx, warnings)
    except BaseException:
        doc.finish()  # nothing of this report is left in the painter
        raise
    return doc


def _sections(doc: Doc, ctx: Context, warnings: Sequence[str]) -> None:
    _header(doc, ctx)
    if warnings:
        doc.heading(2, "Warnings: read these first")
        doc.bullets([f"WARNING: {w}" for w in warnings])
    _methods(doc, ctx)
    runs = ctx.runs
    parts = [(study, task) for study in ctx.studies for task in sorted(
        (runs[runs["study"] == study] if "study" in runs else runs)["task"].unique())]
    plans = []  # each part's first figures, handed to the painter before anything else
    for study, task in parts:
        plans.append(_figure_plan(ctx.subset(study, task), str(task)))
        for name, drawing, _ in plans[-1]:
            doc.draw_early(name, drawing)
    # Sections over every study go here, one call each.
    findings.add_findings(doc, ctx.runs, ctx.episodes, ctx.alpha)
    for (study, task), plan in zip(parts, plans, strict=True):  # subsets made again, not kept
        _task_sections(doc, ctx.subset(study, task), plan)
    pairs = families.add_technique_comparisons(doc, ctx.runs, ctx.alpha)
    families.add_exploratory(doc, ctx.runs, ctx.alpha, pairs)
    intervals.add_intervals(doc, ctx.runs, ctx.rng)
    _provenance(doc, ctx)


def build_report(episodes: pd.DataFrame,
                 manifest: Mapping[str, Any] | Sequence[Mapping[str, Any]], out: str | Path,
                 **options: Any) -> Path:
    """Write ``out/report.md``, ``out/report.html`` and ``out/figures/*.png``; return ``out``.

    Once they are written, ``out/figures/`` holds this report's figures only: PNGs left
    there by an earlier report are removed (other files are left alone).

    ``options`` are those of :func:`render` (band, end_window, alpha, seed, warnings,
    workers, constants, order).
    """
    return _write(render(episodes, manifest, **options), manifest, out)


def _write(doc: Doc, manifest: Mapping[str, Any] | Sequence[Mapping[str, Any]],
           out: str | Path) -> Path:
    """Collect ``doc``'s figures and write its files to ``out`` (see :func:`build_report`)."""
    out = Path(out)
    doc.finish()
    for name, png in doc.figures.items():
        atomic_write(out / "figures" / name, png)
    atomic_write(out / "report.md", doc.markdown().encode())
    names = [m.get("study", "?") for m in ([manifest] if isinstance(manifest, Mapping)
                                          else manifest)]
    title = f"tamerbench report: {' + '.join(map(str, names))}"
    atomic_write(out / "report.html", doc.html_page(title).encode())
    remove_stale_figures(out / "figures", set(doc.figures))
    return out


def remove_stale_figures(folder: Path, keep: set[str]) -> list[str]:
    """Remove the ``*.png`` files of ``folder`` not named in ``keep``; return their names.

    Called after the report's own figures and pages are written, so a reader never finds a
    page without its figures. Subfolders and files other than PNGs are not touched.
    """
    if not folder.is_dir():
        return []
    stale = sorted(p for p in folder.glob("*.png")
                   if p.name not in keep and (p.is_file() or p.is_symlink()))
    for p in stale:
        p.unlink(missing_ok=True)
    return [p.name for p in stale]


@dataclass
class Loaded:
    """Results folders read for a report (:func:`read_folders`).

    ``frame``: the episode frame of every folder; ``manifests`` and ``warnings``: theirs.
    A lean read leaves out of ``frame`` the parameter columns whose value is the same in
    every run of every folder: ``constants`` holds them (one row), ``order`` is the full
    frame's column order (else both are empty).
    """

    frame: pd.DataFrame
    manifests: list[dict[str, Any]]
    warnings: list[str]
    constants: pd.DataFrame = field(default_factory=pd.DataFrame)
    order: tuple[str, ...] = ()


def read_folders(folders: Sequence[str | Path], skip_bad: bool = False,
                 lean: bool = False) -> Loaded:
    """Read, verify and combine several results folders (see :func:`load_results`).

    ``lean``: as ``tamerbench.harness.results.read``'s, over all the folders: a column
    constant in every folder with one value stays out of the frame; one that is constant
    in some folders only is put back into their frames before they are combined.

    Raises:
        UserError: a folder without results files or episodes, a file that fails
            verification (unless ``skip_bad``), or two folders of one study.
    """
    from tamerbench.harness import results

    got, warnings = [], []
    for src in map(Path, folders):
        if not results.run_files(src):
            raise UserError(f"no results in {src} (expected {src / 'episodes'}/*.parquet)")
        one = results.read(src, skip_bad=skip_bad, lean=lean)
        if one.frame.empty:
            raise UserError(f"no episodes in the results of {src}")
        got.append(one)
        who = f"{src}: " if len(folders) > 1 else ""
        warnings += [f"{who}{w}" for w in one.warnings]
    manifests = [g.manifest for g in got]
    names = [str(m.get("study")) for m in manifests]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(f"results of study {dup[0]} given twice; pass each study's folder once")
    if len(got) == 1:
        return Loaded(got[0].frame, manifests, warnings, got[0].constants, got[0].columns)
    if not lean:
        return Loaded(pd.concat([g.frame for g in got], ignore_index=True), manifests, warnings)
    first = got[0].constants
    common = [c for c in first.columns
              if all(c in g.constants.columns and g.constants[c].dtype == first[c].dtype
                     and g.constants[c].equals(first[c]) for g in got)]
    frames = []
    for g in got:
        back = g.constants[[c for c in g.constants.columns if c not in common]]
        frames.append(g.frame.assign(**results.broadcast(back, len(g.frame))))
    order = tuple(dict.fromkeys(c for g in got for c in g.columns))
    frame = pd.concat(frames, ignore_index=True)
    frame = frame[[c for c in order if c in frame.columns]]
    return Loaded(frame, manifests, warnings, first[common], order)


def load_results(folders: Sequence[str | Path], skip_bad: bool = False
                 ) -> tuple[pd.DataFrame, list[dict[str, Any]], list[str]]:
    """The episode frame of several results folders, their manifests and the warnings.

    Each folder is read and verified by :func:`tamerbench.harness.results.read`; its warnings are
    prefixed with the folder when there are several.

    Raises:
        UserError: a folder without results files or episodes, a file that fails
            verification (unless ``skip_bad``), or two folders of one study.
    """
    got = read_folders(folders, skip_bad)
    return got.frame, got.manifests, got.warnings


def cli_report(args: argparse.Namespace) -> int:
    """``tamerbench report RESULTS_DIR [RESULTS_DIR ...] [--out DIR] [--band ci|se] [--each]``.

    Several folders make one combined report (``--out`` required), or with ``--each`` one
    report per folder, ``<out>/<study>/`` (``out`` defaults to ``reports``), written by one
    process: the package is imported once for all of them, one figure worker draws for
    all of them, and each report's files are written after the next folder is loaded and
    its statistics computed, so both run while the worker finishes the figures of the
    report before.
    """
    folders = args.results_dir if isinstance(args.results_dir, list) else [args.results_dir]
    _system_allocator()
    figures.freeze_imports()  # the worker forked below inherits the frozen set
    if getattr(args, "each", False):
        root = Path(args.out) if args.out else Path("reports")
        jobs = [([f], None, root) for f in folders]
    else:
        if len(folders) > 1 and not args.out:
            raise UserError("a report of several results folders needs --out DIR")
        jobs = [(folders, Path(args.out) if args.out else None, Path("reports"))]
    painter = figures.Painter(figure_workers())  # its worker starts up during the first load
    pending: tuple[Doc, Any, Path, list[str]] | None = None
    try:
        for group, out, root in jobs:
            try:
                got = read_folders(group, getattr(args, "skip_bad", False), lean=True)
                manifest = got.manifests if len(got.manifests) > 1 else got.manifests[0]
                out = out or root / str(got.manifests[0].get("study", Path(group[0]).name))
                doc = _start(got.frame, manifest, painter, band=getattr(args, "band", "ci"),
                             warnings=got.warnings, constants=got.constants, order=got.order)
                warns = got.warnings
                del got
            finally:
                if pending is not None:  # the report before, written whatever this one does
                    _written(*pending)
                    pending = None
            pending = (doc, manifest, out, warns)
        if pending is not None:
            _written(*pending)
    finally:
        painter.shutdown()
    return 0


def _written(doc: Doc, manifest: Any, out: Path, warnings: Sequence[str]) -> None:
    """Write one report of :func:`cli_report` and say so."""
    _write(doc, manifest, out)
    for warning in warnings:
        print(f"tamerbench report: warning: {warning}", file=sys.stderr)
    print(f"wrote {out / 'report.md'}, {out / 'report.html'} and {out / 'figures'}/")


def _system_allocator() -> None:
    """Give Arrow the C library's allocator, unless ``ARROW_DEFAULT_MEMORY_POOL`` chooses one.

    Arrow's default (mimalloc) hands the load's large buffers back to the system and
    maps them anew, page by page, each time: measured on ``paper-seq-mc``, about two thirds
    of the report's system CPU time (docs/report.md, Speed). The frames are the same.
    """
    import os

    if "ARROW_DEFAULT_MEMORY_POOL" not in os.environ:
        import pyarrow as pa

        pa.set_memory_pool(pa.system_memory_pool())
