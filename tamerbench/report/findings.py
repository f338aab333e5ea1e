"""The paper's nine findings as pre-declared tests, with verdicts computed from the runs.

Data convention: every function takes the *run frame* of
:func:`tamerbench.report.stats.per_run_metrics` (one row per run, columns ``study``,
``task``, ``mode``, ``technique``, ``beta``, ``cs``, ``train_start``, ``replicate``,
``hhat_*``, ``trainer_*``, ``mean_reward``, ``end_reward``), possibly of several studies.
A condition is identified by (study, condition); the baselines of a condition come from
its own study. The *source* of a condition is where its Ĥ came from: the fixed model's
file name, or the trainer and its parameters (:func:`sources`).

Each finding (paper §3.3 and §4.2; :data:`FINDINGS`) is a conjunction of one-sided (or
equivalence) contrasts between two arms, and is tested as an intersection-union test:
reproduced iff every contrast rejects at alpha, so no multiplicity correction is needed.
Arms "at the best β" (or the worst) are selected on the selection replicates
(``replicate % SELECTION_EVERY == 0``) and every arm of such a contrast is tested on the
other replicates (:func:`split`), so the selection does not bias the test.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from scipy import stats as sps

from tamerbench.report import contrast
from tamerbench.report.claims import drawn_columns
from tamerbench.report.contrast import compare

SELECTION_EVERY = 4
"""Replicates r with r % SELECTION_EVERY == 0 select β; the others test the selected arm."""
BASELINES = ("sarsa", "tamer")
PAPER_CS: dict[str, dict[str, float]] = {
    "mountain_car": {"action_biasing": 100.0, "control_sharing": 2.0},
    "cart_pole": {"action_biasing": 200.0, "control_sharing": 1.0},
}
"""The paper's simultaneous c_s per task and technique (§4.2); simultaneous findings use them."""
AB, CS, QA, RS = "action_biasing", "control_sharing", "q_augmentation", "reward_shaping"
MC, CP = "mountain_car", "cart_pole"
MEAN, END = "mean_reward", "end_reward"
VERDICTS = ("reproduced", "not reproduced", "inconclusive: underpowered", "not measurable")


class Arm(NamedTuple):
    """One side of a contrast: a technique at a β choice, in simultaneous mode a schedule.

    ``at``: "fixed" (the one condition), "best" or "worst" (the β, or c_s, with the
    highest / lowest mean reward on the selection replicates). ``schedule``: "start"
    (training from episode 1) or "later" (training starts later), simultaneous only.
    """

    technique: str
    at: str = "fixed"
    schedule: str | None = None

    def label(self) -> str:
        """Short text, e.g. ``action_biasing (best β)``."""
        extra = [f"{self.at} β"] if self.at != "fixed" else []
        extra += [f"trained {'from episode 1' if self.schedule == 'start' else 'later'}"] \
            if self.schedule else []
        return self.technique + (f" ({', '.join(extra)})" if extra else "")


class Test(NamedTuple):
    """A declared contrast: arm a against arm b on ``metric``, ``alternative`` as in scipy."""

    a: Arm
    b: Arm
    metric: str
    alternative: str


@dataclass(frozen=True)
class Finding:
    """A paper finding and its pre-declared operationalisation.

    Attributes:
        number: The finding's number (1-9).
        claim: The paper's claim in short.
        mode: "sequential" or "simultaneous": the runs it is tested on.
        tasks: Tasks it needs; contrasts are built per task and per source.
        tests: The contrasts (rule "all": every one must reject, an intersection-union test).
        rule: "all", or "prior" (Fig. 7 windows: Stouffer-combined one-sided tests of
            later > from start over the pairs, and no pair significantly worse, Holm).
        operationalisation: One or two sentences for the report and the docs.
    """

    number: int
    claim: str
    mode: str
    tasks: tuple[str, ...]
    tests: tuple[Test, ...]
    operationalisation: str
    rule: str = "all"


def _beats_baselines(t: str, metrics_sarsa: tuple[str, ...] = (MEAN, END),
                     metrics_tamer: tuple[str, ...] = (MEAN, END)) -> tuple[Test, ...]:
    best = Arm(t, "best")
    return tuple([Test(best, Arm("sarsa"), m, "greater") for m in metrics_sarsa]
                 + [Test(best, Arm("tamer"), m, "greater") for m in metrics_tamer])


def _vs(ts: tuple[str, ...], us: tuple[str, ...], at: str, alternative: str) -> tuple[Test, ...]:
    return tuple(Test(Arm(t, at), Arm(u, at), MEAN, alternative) for t in ts for u in us)


_IUT = ("one-sided paired t-tests (Welch where runs are not replicate-matched) at alpha, "
        "best β selected on a quarter of the replicates and tested on the rest; "
        "reproduced iff every test rejects (intersection-union test)")

FINDINGS: tuple[Finding, ...] = (
    Finding(1, "MC: action biasing and control sharing succeed on all four criteria and "
            "significantly beat the other techniques in cumulative reward",
            "sequential", (MC,),
            _beats_baselines(AB) + _beats_baselines(CS) + _vs((AB, CS), (RS, QA), "best",
                                                                "greater"),
            "Per Ĥ, action biasing and control sharing at their best β against SARSA-only "
            "and that Ĥ's TAMER-only policy on mean and end-run reward, and against reward "
            f"shaping and Q augmentation at their best β on mean reward: {_IUT}."),
    Finding(2, "MC: reward shaping and Q augmentation beat SARSA-only on both metrics and "
            "TAMER-only on end-run reward", "sequential", (MC,),
            _beats_baselines(RS, metrics_tamer=(END,)) + _beats_baselines(QA, metrics_tamer=(END,)),
            "Per Ĥ, reward shaping and Q augmentation at their best β against SARSA-only on "
            f"mean and end-run reward and against TAMER-only on end-run reward: {_IUT}."),
    Finding(3, "CP: action biasing and control sharing succeed fully", "sequential", (CP,),
            _beats_baselines(AB) + _beats_baselines(CS),
            "Per Ĥ, action biasing and control sharing at their best β against SARSA-only "
            f"and TAMER-only on mean and end-run reward (full success): {_IUT}."),
    Finding(4, "CP: Q augmentation succeeds fully but is significantly worse than action "
            "biasing and control sharing", "sequential", (CP,),
            _beats_baselines(QA) + _vs((QA,), (AB, CS), "best", "less"),
            "Per Ĥ, Q augmentation at its best β: full success against both baselines, and "
            "lower mean reward than action biasing and control sharing at their best β: "
            f"{_IUT}."),
    Finding(5, "CP: reward shaping at its best β does not significantly change SARSA(λ)",
            "sequential", (CP,),
            (Test(Arm(RS, "best"), Arm("sarsa"), MEAN, "equivalent"),
             Test(Arm(RS, "best"), Arm("sarsa"), END, "equivalent")),
            "Per Ĥ, reward shaping at its best β against SARSA-only on mean and end-run "
            f"reward: equivalence within ±{contrast.D_REF} pooled SDs by two one-sided "
            "tests (TOST) at alpha, selection as above; reproduced iff both are equivalent."),
    Finding(6, "Over β: action biasing ≈ control sharing > Q augmentation > reward shaping "
            "(worst-β performance)", "sequential", (MC, CP),
            _vs((AB, CS), (QA,), "worst", "greater") + _vs((QA,), (RS,), "worst", "greater"),
            "Per task and Ĥ, each technique at its worst β (selected on a quarter of the "
            "replicates, tested on the rest) on mean reward: action biasing and control "
            "sharing above Q augmentation, and Q augmentation above reward shaping; "
            "one-sided tests, reproduced iff all reject (intersection-union test). The "
            "width of the beneficial β range is shown in the exploratory grid, not tested."),
    Finding(7, "Simultaneous: action biasing and control sharing beat SARSA-only on both "
            "tasks", "simultaneous", (MC, CP),
            tuple(Test(Arm(t, schedule=s), Arm("sarsa"), MEAN, "greater")
                  for t in (AB, CS) for s in ("start", "later")),
            "Per task, action biasing and control sharing at the paper's c_s, trained from "
            "episode 1 and trained later, against SARSA-only on mean reward over the run: "
            "one-sided paired t-tests (Welch if unmatched) at alpha, reproduced iff all "
            "reject (intersection-union test). The ratio of control sharing trained later "
            "to SARSA-only on cart pole (paper: about 2) is shown, not tested."),
    Finding(8, "Simultaneous: training from episode 1 gives more mean reward than training "
            "later", "simultaneous", (MC, CP),
            tuple(Test(Arm(t, schedule="start"), Arm(t, schedule="later"), MEAN, "greater")
                  for t in (AB, CS)),
            "Per task and technique (paper's c_s), training from episode 1 against training "
            "later on mean reward over the run: one-sided tests at alpha, reproduced iff all "
            "reject (intersection-union test)."),
    Finding(9, "Fig. 7: after prior MDP-only learning, training does better over "
            "equal-length windows (3 of 4 better, 1 about equal)", "simultaneous", (MC, CP),
            (), "For each pair of the Fig. 7 comparison (equal-length windows that both "
            "begin with training), one-sided tests of later > from start; reproduced iff "
            "their Stouffer combination rejects at alpha and no pair is significantly worse "
            "(one-sided, Holm over the pairs).", rule="prior"),
)


# --- arms -----------------------------------------------------------------------------------

def sources(runs: pd.DataFrame) -> pd.Series:
    """Per run, where its Ĥ came from: the fixed model's file stem, else the trainer.

    A trainer source is the preset name, the ``trainer_*`` values that differ between the
    runs of ``runs`` and, in sequential mode, the number of training episodes (they make
    the frozen Ĥ). Fields drawn within the run's condition (:func:`drawn_columns`) are
    named, not valued: "typical, population of drawn attend/mistake", since each replicate
    met another trainer. Baseline SARSA-only runs get a source too but are never matched
    on it.
    """
    if not len(runs):
        return pd.Series([], dtype=object)
    tcols = sorted(c for c in runs.columns if c.startswith("trainer_")
                   and runs[c].nunique(dropna=True) > 1)
    cols = [c for c in ("hhat_path", "trainer", "mode", "train_episodes", *tcols) if c in runs]
    desc = runs[cols].astype(object)
    desc = desc.where(desc.notna(), None)  # one null, so that equal descriptors are equal keys
    drawn = drawn_columns(runs)

    def one(values: tuple, drawn: tuple[str, ...]) -> str:
        row = dict(zip(cols, values, strict=True))
        path = row.get("hhat_path")
        if isinstance(path, str) and path:
            return Path(path).stem
        parts = [str(row.get("trainer", ""))]
        parts += [f"{c[8:]}={row[c]:g}" if isinstance(row[c], float) else f"{c[8:]}={row[c]}"
                  for c in tcols if c not in drawn and row[c] is not None]
        if drawn:
            parts.append("population of drawn " + "/".join(sorted(c[8:] for c in drawn)))
        if row.get("mode") == "sequential" and row.get("train_episodes") is not None:
            parts.append(f"{int(row['train_episodes'])} training episodes")
        return ", ".join(parts)

    named: dict[tuple, str] = {}  # computed once per distinct descriptor set
    out = []
    for values, d in zip(desc.itertuples(index=False, name=None), drawn, strict=True):
        key = (tuple(None if c in d else v for c, v in zip(cols, values, strict=True)), d)
        if key not in named:
            named[key] = one(*key)
        out.append(named[key])
    return pd.Series(out, index=runs.index, dtype=object)


def with_sources(runs: pd.DataFrame) -> pd.DataFrame:
    """The run frame with a ``source`` column (:func:`sources`)."""
    if "source" in runs:
        return runs
    return runs.assign(source=sources(runs).to_numpy())


def is_selection(replicate: pd.Series | np.ndarray) -> np.ndarray:
    """Whether a replicate belongs to the β-selection set (``r % SELECTION_EVERY == 0``)."""
    return np.asarray(replicate, dtype=int) % SELECTION_EVERY == 0


def _param(mode: str) -> str:
    return "beta" if mode == "sequential" else "cs"


@dataclass(frozen=True)
class Cond:
    """One condition of one study: descriptors and per-run arrays (ordered by replicate)."""

    study: str
    task: str
    mode: str
    technique: str
    source: str
    condition: str
    beta: float
    cs: float
    train_start: int
    replicate: np.ndarray
    values: Mapping[str, np.ndarray]

    def arm(self, metric: str, half: str = "all") -> tuple[np.ndarray, np.ndarray]:
        """(values, replicates) of ``metric`` over "all" runs or the "test" replicates."""
        keep = slice(None) if half == "all" else ~is_selection(self.replicate)
        return self.values[metric][keep], self.replicate[keep]


def index(runs: pd.DataFrame) -> dict[tuple[str, str], list[Cond]]:
    """The run frame as (study, task) -> its conditions (one groupby, then plain arrays)."""
    r = slim(runs).sort_values(["study", "task", "condition", "replicate"], kind="stable")
    out: dict[tuple[str, str], list[Cond]] = {}
    for (study, task, cond), g in r.groupby(["study", "task", "condition"], sort=True):
        first = g.iloc[0]
        out.setdefault((study, task), []).append(Cond(
            study=study, task=task, mode=first["mode"], technique=first["technique"],
            source=first["source"], condition=cond, beta=float(first["beta"]),
            cs=float(first["cs"]), train_start=int(first["train_start"]),
            replicate=g["replicate"].to_numpy(dtype=int),
            values={m: g[m].to_numpy(dtype=float) for m in (MEAN, END)}))
    return out


class Selected(NamedTuple):
    """An arm resolved to one condition: its swept value and a flag note."""

    cond: Cond
    value: float
    note: str

    @property
    def condition(self) -> str:
        """The condition's name."""
        return self.cond.condition


def select(cands: list[Cond], at: str, param: str) -> Selected:
    """The condition of ``cands`` (conditions of one technique and source) an arm means.

    ``at="best"``/``"worst"``: highest / lowest mean of ``mean_reward`` over the selection
    replicates (ties: the lowest ``param``). ``at="fixed"``: the first. The note flags a
    best value at the edge of the tested range ("optimum not bracketed") or a single value.
    """
    cands = sorted(cands, key=lambda c: getattr(c, param))
    if at == "fixed":
        return Selected(cands[0], float(getattr(cands[0], param)), "")
    score = np.array([c.values[MEAN][is_selection(c.replicate)].mean()
                      if is_selection(c.replicate).any() else np.nan for c in cands])
    if np.isnan(score).all():
        raise LookupError("no selection replicates")
    pick = int(np.nanargmax(score) if at == "best" else np.nanargmin(score))
    c, note = cands[pick], ""
    v, who = float(getattr(c, param)), f"{c.technique} ({c.source})"
    if len(cands) == 1:
        note = f"{who}: single {param} tested"
    elif at == "best" and pick in (0, len(cands) - 1):
        note = f"{who}: best {param} {v:g} at the edge of the tested range (optimum not " \
               "bracketed, technique may be under-rated)"
    return Selected(c, v, note)


def edge_flags(runs: pd.DataFrame, param: str) -> list[str]:
    """Notes of every technique whose best ``param`` lies at the edge of its tested range.

    Per study, task, mode, technique, Ĥ source and training start, over the conditions
    that sweep ``param`` (at least two values), the best is chosen as the findings choose
    it (:func:`select`, on the selection replicates). Baselines are not swept.
    """
    if param not in runs or "replicate" not in runs:
        return []
    notes, scopes = [], index(runs)
    for (study, task), conds in sorted(scopes.items()):
        groups: dict[tuple, list[Cond]] = {}
        for c in conds:
            if c.technique not in BASELINES:
                groups.setdefault((c.mode, c.technique, c.source, c.train_start), []).append(c)
        for cands in groups.values():
            if len({getattr(c, param) for c in cands}) < 2:
                continue
            try:
                note = select(cands, "best", param).note
            except LookupError:  # no selection replicates
                continue
            if "edge" in note:
                notes.append(note if len(scopes) == 1 else f"{study}, {task}: {note}")
    return notes


class Scope(NamedTuple):
    """The conditions of one study on one task in the finding's mode."""

    study: str
    task: str
    conds: list[Cond]


def _arm_conds(scope: Scope, arm: Arm, source: str, cs_table: Mapping[str, float] | None
               ) -> tuple[list[Cond] | None, str]:
    c = [x for x in scope.conds if x.technique == arm.technique]
    need = f"{arm.label()} runs"
    if arm.technique != "sarsa":
        c = [x for x in c if x.source == source]
        need += f" with Ĥ from {source}"
    if arm.schedule:
        c = [x for x in c if (x.train_start == 1) == (arm.schedule == "start")]
    if cs_table and arm.technique in cs_table:
        c = [x for x in c if np.isclose(x.cs, cs_table[arm.technique])]
        need += f" at c_s {cs_table[arm.technique]:g}"
    if not c:
        return None, need + f" on {scope.task} ({scope.study})"
    if arm.at == "fixed" and len(c) > 1:
        return None, (f"one {arm.label()} condition with Ĥ from {source} on {scope.task} "
                      f"({scope.study}), found {len(c)}")
    return c, ""


def _test_row(scope: Scope, source: str, test: Test, alpha: float,
              cs_table: Mapping[str, float] | None, cache: dict) -> dict[str, Any]:
    head = dict(study=scope.study, task=scope.task, source=source, a=test.a.label(),
                b=test.b.label(), metric=test.metric, alternative=test.alternative)
    chosen = []
    for arm in (test.a, test.b):
        key = (scope.study, scope.task, source, arm)
        if key not in cache:
            cands, missing = _arm_conds(scope, arm, source, cs_table)
            cache[key] = missing if cands is None else select(cands, arm.at,
                                                              _param(cands[0].mode))
        if isinstance(cache[key], str):
            return {**head, "missing": cache[key]}
        chosen.append(cache[key])
    half = "test" if any(arm.at != "fixed" for arm in (test.a, test.b)) else "all"
    (xa, ra), (xb, rb) = (s.cond.arm(test.metric, half) for s in chosen)
    res = compare(xa, xb, test.alternative, alpha, ra, rb)
    return {**head, "condition_a": chosen[0].condition, "condition_b": chosen[1].condition,
            "notes": "; ".join(s.note for s in chosen if s.note), "missing": "", **res}


# --- findings -------------------------------------------------------------------------------

def _scopes(idx: Mapping[tuple[str, str], list[Cond]], finding: Finding
            ) -> tuple[list[list[Scope]], list[str]]:
    """Every choice of one study per covered task, and the needed tasks no study covers."""
    per_task, missing = [], []
    for task in finding.tasks:
        found = []
        for (study, t), conds in sorted(idx.items()):
            mine = [c for c in conds if c.mode == finding.mode]
            if t == task and mine:
                found.append(Scope(study, task, mine))
        if found:
            per_task.append(found)
        else:
            missing.append(f"{finding.mode} runs on {task}")
    return [list(c) for c in itertools.product(*per_task)] if per_task else [], missing


def _scope_sources(scope: Scope, finding: Finding) -> list[str]:
    techs = {arm.technique for t in finding.tests for arm in (t.a, t.b)} - set(BASELINES)
    return sorted({c.source for c in scope.conds if c.technique in techs}) or ["(none)"]


KEEP = ("study", "task", "mode", "technique", "condition", "beta", "cs", "train_start",
        "replicate", "source", MEAN, END)


def slim(runs: pd.DataFrame) -> pd.DataFrame:
    """The columns the findings read, with ``source``, strings as plain Python objects."""
    out = with_sources(runs)[list(KEEP)].copy()
    for c in ("study", "task", "mode", "technique", "condition", "source"):
        out[c] = out[c].astype(object)
    return out


def components(runs: pd.DataFrame, alpha: float = 0.05,
               episodes: pd.DataFrame | None = None) -> pd.DataFrame:
    """Every contrast of every finding and scope: one row per (finding, scope, source, test).

    Columns: ``finding``, ``scope`` (the studies used), ``study``, ``task``, ``source``,
    the arms ``a``/``b`` and their conditions, ``metric``, ``alternative``, the output of
    :func:`tamerbench.report.contrast.compare`, ``notes`` and ``missing`` (non-empty when an
    arm has no runs: the comparison cannot be made). Finding 9 needs ``episodes``.
    """
    idx = index(runs)
    if episodes is not None:
        from tamerbench.report import claims

        keep = ["study", "task", "variant", "mode", "technique", "trainer", "condition",
                "run_id", "replicate", "train_start", "train_episodes", "episode", "reward"]
        keep += [c for c in claims.parameter_columns(episodes) if c not in keep]
        episodes = episodes[[c for c in keep if c in episodes]]
    rows = []
    for f in FINDINGS:
        scopes, missing = _scopes(idx, f)
        for chosen in scopes or [[]]:
            label = " + ".join(sorted({s.study for s in chosen}))
            rows += [dict(finding=f.number, scope=label, missing=m) for m in missing]
            for row in _finding_rows(f, chosen, alpha, episodes):
                rows.append(dict(finding=f.number, scope=label, **row))
    return pd.DataFrame(rows)


def _finding_rows(f: Finding, chosen: list[Scope], alpha: float,
                  episodes: pd.DataFrame | None) -> list[dict[str, Any]]:
    if f.rule == "prior":
        return [r for s in chosen for r in prior_rows(s, episodes, alpha)]
    cache: dict = {}
    rows = []
    for scope in chosen:
        cs_table = PAPER_CS.get(scope.task) if f.mode == "simultaneous" else None
        for source in _scope_sources(scope, f):
            rows += [_test_row(scope, source, t, alpha, cs_table, cache) for t in f.tests]
    return rows


def prior_rows(scope: Scope, episodes: pd.DataFrame | None, alpha: float
               ) -> list[dict[str, Any]]:
    """Finding 9's contrasts in one scope: later-trained minus from-start window means.

    The pairs and windows are those of ``claims.prior_learning`` (paper Fig. 7); each run's
    window mean is compared, paired by replicate where the study's design allows.
    """
    from tamerbench.report import claims, stats

    head = dict(study=scope.study, task=scope.task, source="", metric="window mean reward",
                alternative="greater")
    if episodes is None:
        return [{**head, "missing": "the episode frame (Fig. 7 windows)"}]
    ep = stats.select_rows(episodes, (episodes["study"] == scope.study)
                           & (episodes["task"] == scope.task))
    pairs = claims.prior_learning(ep) if len(ep) else pd.DataFrame()
    if pairs.empty:
        return [{**head, "missing": f"simultaneous conditions trained from episode 1 and "
                 f"later, one technique and trainer, on {scope.task} ({scope.study})"}]
    rows = []
    parts = claims.by_condition(ep, set(pairs["from start"]) | set(pairs["after prior learning"]))
    for p in pairs.itertuples(index=False):
        start = _windows(parts[p[pairs.columns.get_loc("from start")]], True, int(p.window))
        later = _windows(parts[p[pairs.columns.get_loc("after prior learning")]], False,
                         int(p.window))
        res = compare(later["reward"], start["reward"], "greater", alpha,
                      later["replicate"], start["replicate"])
        rows.append({**head, "a": f"{p.technique} after prior learning",
                     "b": f"{p.technique} from the start", "source": str(p.trainer),
                     "condition_a": p[pairs.columns.get_loc("after prior learning")],
                     "condition_b": p[pairs.columns.get_loc("from start")],
                     "notes": f"window of {int(p.window)} episodes", "missing": "", **res})
    return rows


def _windows(c: pd.DataFrame, first: bool, window: int) -> pd.DataFrame:
    """Per run of one condition's episodes ``c``: mean reward over a window of episodes.

    The first ``window`` episodes (``first``), or the last ``window``.
    """
    m = int(c["episode"].max())
    sel = c[c["episode"] <= window] if first else c[c["episode"] > m - window]
    return sel.groupby("run_id").agg(reward=("reward", "mean"), replicate=("replicate", "first"))


def _verdict(f: Finding, comp: pd.DataFrame, alpha: float) -> tuple[str, pd.Series | None]:
    missing = sorted(set(comp["missing"].dropna()) - {""})
    made = comp[comp["missing"].fillna("") == ""]
    weakest = made.loc[made["p"].fillna(np.inf).idxmax()] if "p" in made and \
        made["p"].notna().any() else None
    if missing:
        shown = "; ".join(missing[:3]) + (f"; and {len(missing) - 3} more" if len(missing) > 3
                                          else "")
        return f"not measurable: needs {shown}", weakest
    if weakest is None:
        return "not measurable: needs runs", None
    comp = made
    if comp["underpowered"].any():
        return "inconclusive: underpowered", weakest
    if f.rule == "prior":
        return ("reproduced" if _prior_holds(comp, alpha) else "not reproduced"), weakest
    return ("reproduced" if bool(comp["significant"].all()) else "not reproduced"), weakest


def stouffer(p_greater: np.ndarray) -> float:
    """Stouffer's combination of one-sided p-values (``scipy.stats.combine_pvalues``)."""
    p = np.asarray(p_greater, dtype=float)
    if p.size == 0 or np.isnan(p).any():
        return np.nan
    return float(sps.combine_pvalues(np.clip(p, 1e-300, 1 - 1e-16), method="stouffer").pvalue)


def _prior_holds(comp: pd.DataFrame, alpha: float) -> bool:
    from tamerbench.report import stats

    p = comp["p"].to_numpy(dtype=float)
    worse, _ = stats.holm(1 - p, alpha)  # one-sided p of later < start for a t statistic
    return bool(stouffer(p) < alpha and not worse.any())


def verdicts(runs: pd.DataFrame, alpha: float = 0.05, episodes: pd.DataFrame | None = None,
             comp: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per finding and scope: verdict, statistic, effect size with CI, conditions.

    ``comp`` is :func:`components` (computed if not given). The statistic and effect of a
    conjunction are those of its weakest contrast (largest p; the IUT's p is that p).
    """
    comp = components(runs, alpha, episodes) if comp is None else comp
    rows = []
    for f in FINDINGS:
        fc = comp[comp["finding"] == f.number]
        for scope, sc in fc.groupby("scope", sort=True, dropna=False):
            rows.append(_verdict_row(f, str(scope), sc, alpha))
    return pd.DataFrame(rows)


def _verdict_row(f: Finding, scope: str, sc: pd.DataFrame, alpha: float) -> dict[str, Any]:
    verdict, w = _verdict(f, sc, alpha)
    row: dict[str, Any] = dict(finding=f.number, claim=f.claim, verdict=verdict, scope=scope,
                               tests=int((sc["missing"].fillna("") == "").sum()))
    if w is None:
        return {**row, "weakest": "", "statistic": "", "p": np.nan, "effect": "",
                "rests_on": scope, "min_power": np.nan}
    sc = sc[sc["missing"].fillna("") == ""]
    stat = "Stouffer p " + fmt_p(stouffer(sc["p"])) + "; " if f.rule == "prior" else ""
    row.update(
        weakest=f"{w['a']} vs {w['b']}, {w['metric']}, {w['task']}"
        + (f", Ĥ {w['source']}" if w["source"] else ""),
        statistic=stat + f"{w['test']} t = {w['t']:.2f}, df = {w['df']:.1f}",
        p=float(sc["p"].max()) if f.rule != "prior" else stouffer(sc["p"]),
        effect=f"g = {w['g']:.2f} [{w['g_low']:.2f}, {w['g_high']:.2f}]; diff = "
        f"{w['diff']:.3g} [{w['ci_low']:.3g}, {w['ci_high']:.3g}]",
        rests_on=_rests_on(sc), min_power=float(sc["power"].min()))
    if f.number == 7:
        row["rests_on"] += "; " + twice_note(sc)
    return row


def _rests_on(sc: pd.DataFrame) -> str:
    n = sorted({int(x) for x in pd.concat([sc["n_a"], sc["n_b"]]).dropna()})
    parts = [f"studies {sc['scope'].iloc[0]}", f"runs per arm {', '.join(map(str, n))}"]
    srcs = sorted({s for s in sc["source"].dropna() if s})
    if srcs:
        parts.append("Ĥ " + ", ".join(srcs))
    chosen = sorted({c for c in pd.concat([sc["condition_a"], sc["condition_b"]]).dropna()})
    parts.append("conditions " + ", ".join(chosen))
    notes = sorted({n for cell in sc["notes"].dropna() for n in cell.split("; ") if n})
    if notes:
        parts.append("flags: " + "; ".join(notes))
    return "; ".join(parts)


def twice_note(sc: pd.DataFrame) -> str:
    """Finding 7's descriptive ratio: control sharing trained later / SARSA-only, cart pole."""
    r = sc[(sc["task"] == CP) & (sc["a"] == Arm(CS, schedule="later").label())]
    if r.empty:
        return "ratio CS later / SARSA-only on cart pole: not measured"
    ratio = float(r["mean_a"].iloc[0] / r["mean_b"].iloc[0])
    return f"ratio CS later / SARSA-only on cart pole {ratio:.2f} (paper: about 2)"


def fmt_p(p: float) -> str:
    """A p-value as shown in the report tables ("<0.001", "0.042", "n/a")."""
    return "n/a" if not np.isfinite(p) else ("<0.001" if p < 0.001 else f"{p:.3f}")


# --- report section ---------------------------------------------------------------------------

def methods(alpha: float) -> list[str]:
    """The methods bullets of the findings, families and power (plain text)."""
    return [
        "Paper findings: each is a pre-declared conjunction of contrasts (one-sided where the "
        "claim is one-sided), tested as an intersection-union test at alpha = "
        f"{alpha}: 'reproduced' iff every contrast rejects; no correction is needed or applied. "
        "Each finding is its own family; the nine are not corrected against each other.",
        f"Best (or worst) β: selected on the replicates r with r % {SELECTION_EVERY} == 0 by "
        "mean reward over the run, and every arm of that contrast is tested on the other "
        "replicates, so selection does not bias the test. A best β at the edge of the tested "
        "range is flagged: the optimum was not bracketed and the technique may be under-rated.",
        "Common random numbers: replicate r of every condition of a study shares its "
        "environment stream, so two arms of one study with the same replicates are compared "
        "with a paired t-test on the replicate-matched differences (the across-replicate "
        "correlation is reported); arms that are not matched use Welch's t-test.",
        f"Underpowered: a contrast whose design has less than {contrast.POWER:.0%} power to "
        f"detect a standardised effect of d = {contrast.D_REF} (two-sample t-test at the "
        "smaller arm's run count, the contrast's alpha and sidedness; for equivalence the "
        "TOST power at a true difference of 0). A finding with an underpowered contrast is "
        "'inconclusive: underpowered' whatever its p-values: it is never 'reproduced'.",
        f"Equivalence (finding 5): |difference| < {contrast.D_REF} pooled SDs, two one-sided "
        "tests (TOST) at alpha.",
    ]


def verdict_table(v: pd.DataFrame) -> pd.DataFrame:
    """The findings table as shown: finding, claim, verdict, statistic, effect, conditions."""
    return pd.DataFrame({
        "finding": v["finding"], "claim": v["claim"], "verdict": v["verdict"],
        "weakest contrast": v["weakest"], "statistic": v["statistic"],
        "p (IUT)": [fmt_p(p) for p in v["p"]], "effect (95% CI)": v["effect"],
        "rests on": v["rests_on"]})


def component_table(comp: pd.DataFrame) -> pd.DataFrame:
    """Every contrast behind the verdicts, formatted (empty when none could be measured)."""
    if "condition_a" not in comp.columns:  # no finding measurable: the frame has no columns
        return pd.DataFrame()
    c = comp[comp["missing"].fillna("") == ""]
    side = {"greater": "a > b", "less": "a < b", "equivalent": "a ≈ b", "two-sided": "a ≠ b"}
    return pd.DataFrame({
        "finding": c["finding"], "task": c["task"], "Ĥ": c["source"], "a": c["condition_a"],
        "b": c["condition_b"], "metric": c["metric"], "claim": c["alternative"].map(side),
        "test": c["test"], "runs a/b": [f"{int(x)}/{int(y)}" for x, y in zip(c["n_a"], c["n_b"],
                                                                              strict=True)],
        "diff (95% CI)": [f"{d:.3g} [{lo:.3g}, {hi:.3g}]" for d, lo, hi in
                          zip(c["diff"], c["ci_low"], c["ci_high"], strict=True)],
        "p": [fmt_p(p) for p in c["p"]],
        "rejects": c["significant"].map({True: "yes", False: "no"}),
        "g (95% CI)": [f"{g:.2f} [{lo:.2f}, {hi:.2f}]" for g, lo, hi in
                       zip(c["g"], c["g_low"], c["g_high"], strict=True)],
        "corr": [f"{r:.2f}" if np.isfinite(r) else "" for r in c["corr"]],
        "power at d=0.8": [f"{p:.2f}" for p in c["power"]],
        "runs needed": [f"{int(n)}" if np.isfinite(n) else "" for n in c["runs_needed"]],
        "flags": c["notes"].fillna("")})


def add_findings(doc: Any, runs: pd.DataFrame, episodes: pd.DataFrame | None,
                 alpha: float = 0.05) -> pd.DataFrame:
    """Add the "Paper findings" section to ``doc`` (render.Doc); return the verdicts."""
    comp = components(runs, alpha, episodes)
    v = verdicts(runs, alpha, episodes, comp)
    doc.heading(2, "Paper findings")
    doc.para("One row per finding of the paper (§3.3, §4.2) and per set of studies it is "
             "tested on. Verdicts: reproduced, not reproduced, inconclusive: underpowered, "
             "or not measurable (with the conditions it needs). The statistic and effect are "
             "those of the weakest contrast (largest p).")
    doc.bullets(methods(alpha))
    doc.table(verdict_table(v))
    doc.heading(3, "Operationalisations")
    doc.bullets([f"Finding {f.number}: {f.operationalisation}" for f in FINDINGS])
    shown = component_table(comp)
    if len(shown):
        doc.heading(3, "Contrasts behind the verdicts")
        doc.table(shown)
    return v
