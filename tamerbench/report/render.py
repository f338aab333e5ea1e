"""The report of a study: ``report.md``, a self-contained ``report.html`` and ``figures/``.

:func:`build_report` turns the episode frame (one row per episode, DESIGN.md §Contracts)
and the manifest into the three outputs; :func:`cli_report` is ``tamerbench report``.
All numbers come from ``stats`` and ``claims``; this module only formats and writes.
"""

from __future__ import annotations

import argparse
import base64
import html
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tamerbench.atomic import atomic_write
from tamerbench.errors import UserError
from tamerbench.report import claims, figures, stats

DESCRIPTORS = ("mode", "variant", "beta", "cs", "trainer", "train_start", "train_episodes")
BAND_LABELS = {"ci": "95% CI", "se": "±1 SE"}
CSS = ("body{font-family:sans-serif;max-width:70em;margin:auto;padding:1em}"
       "table{border-collapse:collapse;font-size:90%;margin:.5em 0}"
       "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
       "img{max-width:100%}pre{background:#f4f4f4;padding:.5em;overflow:auto}")


@dataclass
class Doc:
    """A report being written in markdown and HTML side by side."""

    md: list[str] = field(default_factory=list)
    html: list[str] = field(default_factory=list)
    figures: dict[str, bytes] = field(default_factory=dict)

    def heading(self, level: int, text: str) -> None:
        """Add a heading of ``level`` (1 = title)."""
        self.md.append(f"{'#' * level} {text}\n")
        self.html.append(f"<h{level}>{html.escape(text)}</h{level}>")

    def para(self, text: str) -> None:
        """Add a paragraph of plain text."""
        self.md.append(f"{text}\n")
        self.html.append(f"<p>{html.escape(text)}</p>")

    def bullets(self, items: Sequence[str]) -> None:
        """Add a bulleted list of plain-text items."""
        self.md.append("".join(f"- {i}\n" for i in items))
        self.html.append("<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>")

    def table(self, frame: pd.DataFrame) -> None:
        """Add a table of already formatted cells."""
        self.md.append(_md_table(frame))
        self.html.append(frame.to_html(index=False, border=0, na_rep=""))

    def figure(self, name: str, png: bytes, caption: str) -> None:
        """Add figure ``figures/<name>`` (embedded as base64 PNG in the HTML)."""
        self.figures[name] = png
        self.md.append(f"![{caption}](figures/{name})\n")
        data = base64.b64encode(png).decode("ascii")
        self.html.append(f'<figure><img alt="{html.escape(caption)}" '
                         f'src="data:image/png;base64,{data}"><figcaption>'
                         f"{html.escape(caption)}</figcaption></figure>")

    def pre(self, text: str, lang: str = "") -> None:
        """Add preformatted text."""
        self.md.append(f"```{lang}\n{text.rstrip()}\n```\n")
        self.html.append(f"<pre>{html.escape(text)}</pre>")

    def html_page(self, title: str) -> str:
        """The whole self-contained HTML page."""
        body = "\n".join(self.html)
        return (f'<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>{html.escape(title)}'
                f"</title><style>{CSS}</style></head><body>\n{body}\n</body></html>\n")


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


def _header(doc: Doc, manifest: Mapping[str, Any], runs: pd.DataFrame) -> None:
    doc.heading(1, f"tamerbench report: {manifest.get('study', '?')}")
    n_cond = len(runs[["task", "condition"]].drop_duplicates())
    lo, hi = int(runs["episodes"].min()), int(runs["episodes"].max())
    doc.para(f"{len(runs)} runs in {n_cond} condition(s) on {runs['task'].nunique()} task(s); "
             f"{lo if lo == hi else f'{lo} to {hi}'} counted episodes per run. "
             "Sections: methods, one per task, then the study file and provenance.")


def _methods(doc: Doc, band: str, alpha: float) -> None:
    doc.heading(2, "Methods")
    doc.bullets([
        "Unit of analysis: the run. Each run gives two scalars: its mean reward over all "
        "counted episodes and its end-run reward (mean of its last k episodes).",
        "Intervals in tables are 95% Student-t confidence intervals over runs. Learning-curve "
        f"bands are {BAND_LABELS[band]} of the per-episode mean over runs.",
        "Comparisons: condition minus baseline (technique sarsa = SARSA-only, tamer = "
        "TAMER-only), Welch's t-test with the 95% CI of the difference, Hedges' g, "
        "Vargha-Delaney A12 (probability that a run of the condition beats a baseline run; "
        "its CI is a percentile bootstrap, for display only), and a Brunner-Munzel p-value as "
        "a pre-declared robustness check.",
        f"Multiple comparisons: Holm correction at alpha = {alpha} within each family "
        "(one task x metric x baseline condition); 'significant' refers to the Holm-adjusted p.",
        "Full success (paper): beats both baselines on both metrics; an intersection-union "
        f"test of four one-sided Welch tests, each at alpha = {alpha}, no correction.",
    ])


def _power(doc: Doc, runs: pd.DataFrame, alpha: float) -> None:
    notes = claims.power_notes(runs, alpha)
    if notes.empty:
        return
    sizes = "; ".join(f"n = {n}: " + (f"d >= {m:.2f}" if np.isfinite(m) else "no test possible")
                      for n, m in zip(notes["n"], notes["mde"], strict=True))
    doc.para(f"Power note: some conditions have fewer than 20 runs. The smallest effect a "
             f"two-sided Welch/t test at alpha = {alpha} detects with 80% power (Cohen's d, "
             f"equal groups) is {sizes}. Read the results below as estimates with their CIs; a "
             "non-significant difference is not evidence of no difference.")


def _mode_curves(summary: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Curves per mode; a mode lacking a baseline technique borrows it from the other modes."""
    is_base = summary["technique"].isin(claims.BASELINES)
    modes = list(summary.loc[~is_base, "mode"].unique()) or list(summary["mode"].unique())
    out = {}
    for mode in modes:
        own = summary[summary["mode"] == mode]
        borrowed = is_base & ~summary["technique"].isin(own["technique"])
        out[mode] = pd.concat([own, summary[borrowed]])
    return out


def _curves(doc: Doc, episodes: pd.DataFrame, band: str, task: str) -> None:
    per_mode = _mode_curves(stats.curve_summary(episodes, band))
    for mode, summary in per_mode.items():
        suffix = mode if len(per_mode) > 1 else ""
        title = f"{task}{f' ({mode})' if suffix else ''}: learning curves"
        fig = figures.learning_curves(summary, title, BAND_LABELS[band])
        doc.figure(_slug("curves", task, suffix) + ".png", figures.to_png(fig),
                   f"{title}, mean reward per episode with {BAND_LABELS[band]} band")


def _varying(conds: pd.DataFrame) -> list[str]:
    cols = [c for c in (*DESCRIPTORS, *stats.trainer_columns(conds)) if c in conds]
    return [c for c in cols if conds[c].nunique(dropna=False) > 1]


def _condition_table(doc: Doc, runs: pd.DataFrame) -> None:
    conds = claims.conditions(runs)
    summ = stats.summarize(runs, by=["condition"])
    table = conds[["condition", "technique", *_varying(conds), "n"]].rename(columns={"n": "runs"})
    for metric in stats.METRICS:
        s = summ[summ["metric"] == metric].set_index("condition")
        cells = [_ci(*s.loc[c, ["mean", "low", "high"]]) for c in table["condition"]]
        table[f"{_metric_label(metric, runs)} (95% CI)"] = cells
    doc.heading(3, "Per-condition results")
    doc.table(table.astype(str).replace({"nan": ""}))


def _comparison_table(fam: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame({
        "condition": fam["condition"],
        "runs (cond/base)": [f"{a}/{b}" for a, b in zip(fam["n"], fam["n_base"], strict=True)],
        "difference (95% CI)": [_ci(*r) for r in fam[["diff", "ci_low", "ci_high"]].to_numpy()],
        "Welch t": [_num(t, ".2f") for t in fam["t"]],
        "df": [_num(d, ".1f") for d in fam["df"]],
        "p": fam["p"].map(_p),
        "p (Holm)": fam["p_holm"].map(_p),
        "significant (Holm)": fam["significant"].map({True: "yes", False: "no"}),
        "Hedges' g": [_num(g, ".2f") for g in fam["hedges_g"]],
        "A12 (95% bootstrap CI)": [_ci(*r, ".2f")
                                   for r in fam[["a12", "a12_low", "a12_high"]].to_numpy()],
        "Brunner-Munzel p": [_bm(p, a) for p, a in zip(fam["bm_p"], fam["a12"], strict=True)],
    })


def _comparisons(doc: Doc, runs: pd.DataFrame, rng: np.random.Generator, alpha: float) -> None:
    comp = claims.comparisons(runs, rng, alpha)
    doc.heading(3, "Comparisons with the baselines")
    if comp.empty:
        doc.para("No comparisons: this task needs a baseline condition (technique sarsa or "
                 "tamer) and at least one other condition.")
        return
    for (metric, base), fam in comp.groupby(["metric", "baseline"], sort=False):
        doc.heading(4, f"{_metric_label(metric, runs)}: conditions vs baseline '{base}'")
        doc.para(f"Holm family of {len(fam)} test(s). Significant after correction: "
                 f"{', '.join(fam.loc[fam['significant'], 'condition']) or 'none'}.")
        doc.table(_comparison_table(fam))


def _full_success(doc: Doc, runs: pd.DataFrame, alpha: float) -> None:
    if not set(claims.BASELINES) <= set(runs["technique"]):
        return
    fs = claims.full_success(runs, alpha)
    doc.heading(3, "Full success (paper §3 criterion)")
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
    table["full success"] = fs["full_success"].map({True: "yes", False: "no"})
    doc.para(f"One-sided Welch p-values; full success iff all four are below alpha = {alpha} "
             "(intersection-union test, no correction needed).")
    doc.table(table)


def _sensitivity(doc: Doc, runs: pd.DataFrame, task: str) -> None:
    """Metric against each swept parameter: swept series as lines, baselines as references."""
    axes = [(p, f"{p} sensitivity") for p in claims.sweep_axes(runs)]
    axes += [(p, "trainer robustness") for p in claims.robustness_axes(runs)]
    if not axes:
        return
    doc.heading(3, "Sensitivity and robustness")
    mixed = runs["mode"].nunique() > 1
    series = runs["technique"] + (" (" + runs["mode"] + ")" if mixed else "")
    runs = runs.assign(series=series)
    for param, kind in axes:
        swept = runs.groupby("series")[param].transform("nunique") > 1
        shown = runs[swept | runs["technique"].isin(claims.BASELINES)]
        summ = stats.summarize(shown, by=["series", "technique", param])
        title = f"{task}: {kind}, metrics against {param}"
        fig = figures.sensitivity(summ, param, title)
        name = _slug("robust" if kind.startswith("trainer") else "sensitivity", param, task)
        name += ".png"
        doc.figure(name, figures.to_png(fig), f"{title} (mean over runs, 95% CI)")


def _prior_learning(doc: Doc, episodes: pd.DataFrame) -> None:
    """Fig. 7 of the paper: training after MDP-only learning vs from the start (§4.3)."""
    table = claims.prior_learning(episodes)
    if table.empty:
        return
    doc.heading(3, "Training after prior MDP-only learning vs from the start (paper Fig. 7)")
    doc.para("Equal-length windows that both begin with training: episodes 1..m-n of the "
             "runs trained from episode 1 against episodes n+1..m of the runs trained from "
             "episode n+1. Welch's t-test of the difference (later minus from start).")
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
    doc.table(shown)


def _field(value: object) -> str:
    if isinstance(value, list | tuple | dict):
        return f"{len(value)} item(s)"
    return "" if value is None else str(value)


def _provenance(doc: Doc, manifest: Mapping[str, Any]) -> None:
    doc.heading(2, "Study file and provenance")
    keys = [k for k in manifest if k not in ("study_text", "sessions")]
    doc.table(pd.DataFrame({"field": keys, "value": [_field(manifest[k]) for k in keys]}))
    sessions = manifest.get("sessions") or []
    if sessions:
        doc.heading(3, "Execution sessions")
        doc.table(pd.DataFrame(sessions).map(_field))
    doc.heading(3, "Study file")
    doc.pre(str(manifest.get("study_text", "")), "toml")


def render(episodes: pd.DataFrame, manifest: Mapping[str, Any], band: str = "ci",
           end_window: int | Mapping[str, int] | None = None, alpha: float = 0.05,
           seed: int = 0) -> Doc:
    """The report of the episode frame ``episodes`` as a :class:`Doc` (nothing written).

    ``end_window``: end-run window k (int, or task -> k; default 10 for mountain car,
    5 for cart pole). ``seed`` seeds the display-only bootstrap of the A12 CIs.
    """
    rng = np.random.default_rng(seed)
    runs = stats.per_run_metrics(episodes, end_window)
    doc = Doc()
    _header(doc, manifest, runs)
    _methods(doc, band, alpha)
    for task in sorted(runs["task"].unique()):
        doc.heading(2, f"Task: {task}")
        task_runs = runs[runs["task"] == task]
        _power(doc, task_runs, alpha)
        _curves(doc, episodes[episodes["task"] == task], band, task)
        _condition_table(doc, task_runs)
        _comparisons(doc, task_runs, rng, alpha)
        _full_success(doc, task_runs, alpha)
        _sensitivity(doc, task_runs, task)
        _prior_learning(doc, episodes[episodes["task"] == task])
    _provenance(doc, manifest)
    return doc


def build_report(episodes: pd.DataFrame, manifest: Mapping[str, Any], out: str | Path,
                 **options: Any) -> Path:
    """Write ``out/report.md``, ``out/report.html`` and ``out/figures/*.png``; return ``out``.

    ``options`` are those of :func:`render` (band, end_window, alpha, seed).
    """
    out = Path(out)
    doc = render(episodes, manifest, **options)
    for name, png in doc.figures.items():
        atomic_write(out / "figures" / name, png)
    atomic_write(out / "report.md", "\n".join(doc.md).encode())
    title = f"tamerbench report: {manifest.get('study', '?')}"
    atomic_write(out / "report.html", doc.html_page(title).encode())
    return out


def cli_report(args: argparse.Namespace) -> int:
    """``tamerbench report RESULTS_DIR [--out DIR] [--band ci|se]``."""
    from tamerbench import results

    src = Path(args.results_dir)
    if not results.run_files(src):
        raise UserError(f"no results in {src} (expected {src / 'runs'}/<run_id>.parquet)")
    episodes, manifest = results.load(src), results.load_manifest(src)
    if episodes.empty:
        raise UserError(f"no episodes in the results of {src}")
    out = Path(args.out) if args.out else Path("reports") / str(manifest.get("study", src.name))
    build_report(episodes, manifest, out, band=getattr(args, "band", "ci"))
    print(f"wrote {out / 'report.md'}, {out / 'report.html'} and {out / 'figures'}/")
    return 0
