"""Calibration of simulated trainers against the human data we have (docs/calibration.md).

The facts (Knox & Stone 2012 and the original human models):

* the original mountain-car human models H1-100, H2-100 and H1-1 (fixed linear Ĥ weights,
  read from ``../shared/data/knox-mc-hhat/`` relative to the repository): their greedy
  TAMER-only score, their agreement with the oracle's greedy action on the agreement sample,
  and their output range;
* the paper's sessions: mountain car 16 training episodes in about 8 minutes, cart pole 12
  episodes in about 15 minutes, each trained by an author (an expert), the cart-pole Ĥ by
  k-NN. These are the sessions of its simultaneous experiments (§4.2); the fits measure
  them in a sequential TAMER-only session, and :func:`sim_sessions` checks the presets in
  the paper's own simultaneous setting.

:func:`traits` measures the same traits for any Ĥ — a fixed model, or one a simulated
trainer trains in a sequential TAMER-only session — so presets can be fitted to the human
models (:func:`fit`). A *trait set* is: ``score`` (mean reward per episode of the greedy
TAMER-only policy on the frozen Ĥ), ``agreement`` (share of the agreement sample where
argmax Ĥ is the oracle's greedy action), ``h_lo``/``h_hi`` (the 5th and 95th percentiles of
Ĥ over the agreement sample and all actions), ``session_seconds`` (simulated seconds of
training in phase 1), ``presses`` (button presses in phase 1).
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from tamerbench.spec import HhatParams, RunSpec, TrainerParams, resolve

HUMAN_MODELS = ("H1-100", "H2-100", "H1-1")
"""The original mountain-car human models (files ``<name>.model``)."""

HUMAN_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "knox-mc-hhat"
"""Where the human models are read from: ``../shared/data/knox-mc-hhat`` of the repository."""

TRAIT_NAMES = ("score", "agreement", "h_lo", "h_hi", "session_seconds", "presses")

SESSION_SECONDS = {"mountain_car": 8 * 60.0, "cart_pole": 15 * 60.0}
"""The paper's session lengths (about 8 and 15 minutes; §4.2)."""
SESSION_EPISODES = {"mountain_car": 16, "cart_pole": 12}
"""The paper's training episodes per session."""
SESSION_HHAT = {"mountain_car": "linear", "cart_pole": "knn"}
"""The Ĥ a session trains: the human models' linear form, the paper's cart-pole k-NN (§3)."""


def human_model_path(name: str, directory: Path = HUMAN_DIR) -> Path:
    """Path of an original human model; FileNotFoundError names the folder if absent."""
    path = directory / f"{name}.model"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: original human model not found (expected in "
                                "../shared/data/knox-mc-hhat relative to the repository)")
    return path


def _run_keep(spec: RunSpec) -> tuple[dict[str, np.ndarray], Any, Any]:
    """:func:`tamerbench.engine.loop.run`, also returning the run's human side and loop config.

    The calibration needs the trained Ĥ and the trainer's phase-1 counters, which the
    per-episode records do not hold; the prepared engine exposes both.
    """
    from tamerbench.engine import loop

    engine = loop.prepare(spec)
    records = loop.execute(engine)
    return loop.records_dict(records), engine.human, engine.cfg


def _h_on_sample(hu: Any, cfg: Any) -> np.ndarray:
    """Ĥ of every action at every agreement-sample state, shape (n, n_actions)."""
    from tamerbench.engine import hhat

    n = hu.sample.shape[0]
    out = np.zeros((n, cfg.n_actions))
    md, ptr = hu.model, hu.sample_ptr
    for i in range(n):
        lo = int(ptr[i])
        hhat.predict(cfg.hhat_kind, md.rbf_h, md.w_h, md.knn, cfg.n_actions, hu.sample[i],
                     hu.sample_idx[lo:], hu.sample_val[lo:], int(ptr[i + 1]) - lo, out[i])
    return out


def traits(spec: RunSpec) -> dict[str, float]:
    """The trait set of one sequential TAMER-only run (``spec.technique = "tamer"``)."""
    from tamerbench.trainers import core

    if spec.technique != "tamer" or spec.mode != "sequential":
        raise ValueError("traits: needs a sequential TAMER-only spec")
    rec, hu, cfg = _run_keep(spec)
    h = _h_on_sample(hu, cfg)
    st = hu.feedback.trainer.state
    return {"score": float(np.mean(rec["reward"])),
            "agreement": float(rec["oracle_agreement"][-1]),
            "h_lo": float(np.percentile(h, 5)), "h_hi": float(np.percentile(h, 95)),
            "session_seconds": float(st[core.S_ACTIVE]), "presses": float(st[core.S_PRESSES])}


def mean_traits(specs: Iterable[RunSpec]) -> dict[str, tuple[float, float, int]]:
    """Mean, standard error and count of each trait over runs."""
    rows = [traits(s) for s in specs]
    return {k: _mean_se([r[k] for r in rows]) for k in TRAIT_NAMES}


def _mean_se(x: Sequence[float]) -> tuple[float, float, int]:
    """Mean, standard error (NaN for one value) and count."""
    a = np.asarray(x, dtype=float)
    se = float(a.std(ddof=1) / math.sqrt(len(a))) if len(a) > 1 else math.nan
    return float(a.mean()), se, len(a)


def human_spec(name: str, episodes: int = 20, directory: Path = HUMAN_DIR) -> RunSpec:
    """Greedy TAMER-only evaluation of an original human model (rl-library mountain car)."""
    return RunSpec(task="mountain_car", technique="tamer", mode="sequential", episodes=episodes,
                   seed=2012, hhat=HhatParams(kind="fixed",
                                              path=str(human_model_path(name, directory))),
                   study="calibration", condition=name)


def session_spec(task: str, trainer: TrainerParams, replicate: int, episodes: int = 20,
                 seed: int = 2012) -> RunSpec:
    """A paper-length training session (16 MC / 12 CP episodes) then greedy evaluation.

    Mountain car trains a linear Ĥ (the human models' form), cart pole a k-NN Ĥ (§4.2).
    """
    return RunSpec(task=task, technique="tamer", mode="sequential", episodes=episodes,
                   train_episodes=SESSION_EPISODES[task], seed=seed, replicate=replicate,
                   hhat=HhatParams(kind=SESSION_HHAT[task]), trainer=trainer,
                   study="calibration", condition=trainer.preset)


SIM_CS = {("mountain_car", "action_biasing"): 100.0, ("mountain_car", "control_sharing"): 2.0,
          ("cart_pole", "action_biasing"): 200.0, ("cart_pole", "control_sharing"): 1.0}
"""The paper's eligibility-module scale c_s per task and technique (§4.2)."""

SIM_WINDOWS = {"mountain_car": ((1, SESSION_EPISODES["mountain_car"]), (21, 12)),
               "cart_pole": ((1, SESSION_EPISODES["cart_pole"]), (26, 8))}
"""The paper's simultaneous training windows, (first training episode, training episodes):
from the start, or after 20 (mountain car) or 25 (cart pole) SARSA-only episodes (§4.2)."""

SIM_PRESETS = {"mountain_car": ("knox-h1", "knox-h2", "typical"),
               "cart_pole": ("expert-cp", "attentive", "ideal", "typical")}
"""Presets whose simultaneous sessions ``tamerbench calibrate --sessions`` measures."""

SIM_TECHNIQUES = ("action_biasing", "control_sharing")


def sim_session_spec(task: str, trainer: TrainerParams, technique: str, replicate: int,
                     window: tuple[int, int] | None = None, seed: int = 2012) -> RunSpec:
    """A paper simultaneous run up to the end of its training window (§4.2).

    The paper's session lengths (mountain car about 8 minutes, cart pole about 15) are those
    of its simultaneous experiments: SARSA(λ) learns throughout, and action biasing or
    control sharing (c_s of :data:`SIM_CS`, eligibility a = 0.2) brings in the Ĥ being
    trained during the window (default: the first of :data:`SIM_WINDOWS`, from episode 1).
    The run stops at the window's end: a run's episodes do not depend on how many follow.
    """
    first, n = window or SIM_WINDOWS[task][0]
    return RunSpec(task=task, technique=technique, mode="simultaneous",
                   episodes=first - 1 + n, train_start=first, train_episodes=n,
                   cs=SIM_CS[(task, technique)], seed=seed, replicate=replicate,
                   hhat=HhatParams(kind=SESSION_HHAT[task]), trainer=trainer,
                   study="calibration",
                   condition=f"{trainer.preset} {technique} train_start={first}")


def sim_session(spec: RunSpec) -> dict[str, float]:
    """A simultaneous run's training episodes: trainer seconds, presses, share of the step cap.

    ``session_seconds`` sums the episodes' ``active_seconds`` (the measure of the fits'
    sequential sessions); ``cap_share`` is their steps over ``training episodes x cap``.
    """
    from tamerbench.engine.loop import run

    rec = run(spec)
    train = rec["training"].astype(bool)
    steps = rec["steps"][train]
    cap = resolve(spec).max_steps
    return {"session_seconds": float(rec["active_seconds"][train].sum()),
            "presses": float(rec["presses"][train].sum()),
            "cap_share": float(steps.sum() / (len(steps) * cap)) if len(steps) else math.nan}


SIM_TRAITS = ("session_seconds", "presses", "cap_share")


def _meets(task: str, session_seconds: float, cap_share: float) -> bool:
    """Whether a session matches the paper's (§4.2 gives only the lengths).

    Mountain car: within the fits' tolerance of 8 minutes. Cart pole, whose 15 minutes
    exceed what 12 episodes at the cap can last: at least CP_SESSION_FLOOR of the cap.
    """
    if task == "mountain_car":
        return abs(session_seconds - SESSION_SECONDS[task]) <= TOLERANCES["session_seconds"]
    return cap_share >= CP_SESSION_FLOOR


def sim_sessions(replicates: int) -> dict[str, Any]:
    """The presets' sessions in the paper's simultaneous setting (§4.2).

    Mean (SE, n) of :func:`sim_session` per task, preset, technique and training window
    (replicates 0..n-1), and per task and preset the mean over the paper's four session
    kinds (2 techniques x 2 windows; its 12 sessions per task were 3 of each), which is what
    "sessions typically took" describes. Each row says whether it meets :func:`_meets`.
    """
    rows: dict[str, Any] = {}
    overall: dict[str, Any] = {}
    for task, presets in SIM_PRESETS.items():
        for preset in presets:
            kinds = []  # each kind's mean traits
            for technique in SIM_TECHNIQUES:
                for window in SIM_WINDOWS[task]:
                    runs = [sim_session(sim_session_spec(task, TrainerParams(preset=preset),
                                                         technique, r, window))
                            for r in range(replicates)]
                    m = {k: _mean_se([r[k] for r in runs]) for k in SIM_TRAITS}
                    kinds.append(m)
                    rows[f"{task} {preset} {technique} {window[0]}"] = {
                        "task": task, "preset": preset, "technique": technique,
                        "train_start": window[0], "train_episodes": window[1],
                        "meets": _meets(task, m["session_seconds"][0], m["cap_share"][0]), **m}
            mean = {k: float(np.mean([m[k][0] for m in kinds])) for k in SIM_TRAITS}
            overall[f"{task} {preset}"] = {
                "task": task, "preset": preset,
                "meets": _meets(task, mean["session_seconds"], mean["cap_share"]), **mean}
            print(f"calibrate --sessions: {task} {preset}: typical session "
                  f"{mean['session_seconds']:.0f} s", file=sys.stderr, flush=True)
    return {"rows": rows, "overall": overall}


def render_sessions(result: dict[str, Any], replicates: int) -> str:
    """The simultaneous-session check (Markdown) of :func:`sim_sessions`."""
    windows = "; ".join(
        f"{task.replace('_', ' ')}: " + " or ".join(
            f"{n} episodes from episode {first}" for first, n in SIM_WINDOWS[task])
        for task in SIM_WINDOWS)
    lines = ["# Trainer sessions in the paper's simultaneous setting", "",
             f"Made by `tamerbench calibrate --sessions` ({replicates} runs per row, seed "
             "2012; docs/calibration.md). Simultaneous TAMER+RL as in the paper's "
             f"experiments (§4.2), trained for {windows}; mountain car with a linear Ĥ, "
             "cart pole with a k-NN Ĥ; c_s "
             + ", ".join(f"{tech.replace('_', ' ')} {cs:g} ({t.replace('_', ' ')})"
                         for (t, tech), cs in SIM_CS.items())
             + "; eligibility a 0.2. A session is the training episodes' simulated seconds "
             "(0.2 s a step). The paper: mountain car sessions typically took about 8 "
             "minutes (met within 2 minutes), cart pole about 15, more than its 12 training "
             "episodes can last at the 300-step cap (720 s), so cart pole is met at "
             f"{CP_SESSION_FLOOR:.0%} of the cap or more.", "",
             "## Per preset: the mean over the paper's four session kinds", "",
             "| task | preset | session s | presses/s | steps / cap | meets the paper's "
             "session |", "| --- " * 6 + "|"]
    for r in result["overall"].values():
        rate = r["presses"] / r["session_seconds"] if r["session_seconds"] > 0 else 0.0
        lines.append(f"| {r['task']} | {r['preset']} | {r['session_seconds']:.0f} | "
                     f"{rate:.2f} | {r['cap_share']:.2f} | {'yes' if r['meets'] else 'no'} |")
    lines += ["", "## Per session kind (mean (SE) over runs)", "",
              "| task | preset | technique | training | session s | presses | presses/s | "
              "steps / cap | meets it alone |", "| --- " * 9 + "|"]
    for r in result["rows"].values():
        secs, presses, share = r["session_seconds"], r["presses"], r["cap_share"]
        lines.append(f"| {r['task']} | {r['preset']} | {r['technique']} | "
                     f"{r['train_episodes']} from {r['train_start']} | {secs[0]:.0f} "
                     f"({secs[1]:.0f}) | {presses[0]:.0f} | {press_rate(r):.2f} | {share[0]:.2f} "
                     f"({share[1]:.2f}) | {'yes' if r['meets'] else 'no'} |")
    return "\n".join(lines) + "\n"


def write_sessions(out: Path, replicates: int) -> dict[str, Any]:
    """Measure :func:`sim_sessions`; write ``out/sessions.md`` and ``out/sessions.json``."""
    import json

    from tamerbench.harness.results import atomic_write

    result = sim_sessions(replicates)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_json_finite({"replicates": replicates, **result}), indent=1,
                      sort_keys=True, allow_nan=False)
    atomic_write(out / "sessions.json", lambda fh: fh.write(text.encode()))
    atomic_write(out / "sessions.md",
                 lambda fh: fh.write(render_sessions(result, replicates).encode()))
    return result


@dataclass(frozen=True)
class Target:
    """A calibration target: a trait's value and the tolerance within which a fit matches."""

    trait: str
    value: float
    tolerance: float

    def error(self, got: float) -> float:
        """Distance in tolerances (<= 1: within the tolerance)."""
        return abs(got - self.value) / self.tolerance


def measure_grid(task: str, base: TrainerParams, grid: dict[str, Sequence[Any]],
                 replicates: int, episodes: int = 20) -> list[tuple[dict[str, Any], dict]]:
    """Every grid point's mean traits.

    ``grid`` maps trainer fields to candidate values; each point is ``base`` with those
    fields replaced, measured on replicates 0 .. replicates - 1 (the same seeds for every
    point: common random numbers).
    """
    names = sorted(grid)
    out = []
    for values in itertools.product(*(grid[n] for n in names)):
        point = dict(zip(names, values, strict=True))
        tr = replace(base, **point)
        out.append((point, mean_traits(session_spec(task, tr, r, episodes)
                                       for r in range(replicates))))
        print(f"calibrate: {task} {point}: " + ", ".join(
            f"{k} {v[0]:.3g}" for k, v in out[-1][1].items()), file=sys.stderr, flush=True)
    return out


def press_rate(m: dict[str, tuple[float, float, int]]) -> float:
    """Mean presses per second of training in a session."""
    secs = m["session_seconds"][0]
    return m["presses"][0] / secs if secs > 0 else 0.0


def rank(rows: list[tuple[dict[str, Any], dict]], targets: list[Target],
         max_press_rate: float = math.inf) -> list[tuple[float, dict[str, Any], dict]]:
    """Grid rows with their total squared error in tolerances, best first (stable).

    Rows pressing faster than ``max_press_rate`` per second are infeasible (error inf).
    """
    scored = [(math.inf if max_press_rate < math.inf and press_rate(m) > max_press_rate else
               sum(t.error(m[t.trait][0]) ** 2 for t in targets), p, m) for p, m in rows]
    return sorted(scored, key=lambda row: row[0])


# ----------------------------------------------------------------------------- the procedure

MC_GRID: dict[str, Sequence[Any]] = {
    "attend": (0.2, 0.5, 1.0),
    "mistake": (0.0, 0.1, 0.2),
    "noise": (0.0, 0.4),
}
"""Mountain car: feedback rate, consistency and knowledge noise, over the typical trainer
(a coarse grid: the whole calibration has to run on a shared 2-core machine)."""

CP_GRID: dict[str, Sequence[Any]] = {
    "attend": (0.4, 1.0),
    "max_presses": (1, 3),
    "min_gap": (0.0, 0.3),
    "delay_sigma": (0.1, 0.35),
}
"""Cart pole: feedback rate and the timing of presses (presses per judgement, least gap
between presses, spread of the reaction delay), over the typical trainer with oracle
knowledge. A first grid over attend x mistake alone never reached the target (the best
session was 123 s of 720): with two actions the judgement is almost always right, and
what decides is whether the presses credit the judged step."""

MC_BASE = TrainerParams(preset="typical", knowledge="noisy")
CP_BASE = TrainerParams(preset="typical")

FIT_EPISODES = 10
"""Greedy evaluation episodes per run in the fits (20 for the human models)."""

TOLERANCES = {"score": 3.0, "agreement": 0.05, "session_seconds": 120.0}
"""Match tolerances: reward per episode, share of the agreement sample, seconds."""

MAX_PRESS_RATE = 3.5
"""Cart pole: the most presses per second a person sustains over a session (an assumption:
the typical trainer's 0.3 s least gap allows 3.3). Without it the longest sessions come
from three presses on every 0.2 s step, 15 a second."""

CP_SESSION_FLOOR = 0.8
"""Cart pole's session: 12 episodes of at most 300 steps are at most 720 s of training, less
than the paper's "about 15 minutes" (which includes pauses), so the target is that the
training episodes mostly reach the cap: at least this share of 720 s."""


def human_targets(name: str, replicates: int) -> dict[str, tuple[float, float, int]]:
    """Mean traits of one original human model (greedy evaluation, 20 episodes a run)."""
    return mean_traits(replace(human_spec(name), replicate=r) for r in range(replicates))


def mc_targets(human: dict[str, tuple[float, float, int]]) -> list[Target]:
    """A human model's score and agreement, and the paper's 8-minute session."""
    return [Target("score", human["score"][0], TOLERANCES["score"]),
            Target("agreement", human["agreement"][0], TOLERANCES["agreement"]),
            Target("session_seconds", SESSION_SECONDS["mountain_car"],
                   TOLERANCES["session_seconds"])]


def cp_targets() -> list[Target]:
    """Cart pole: training episodes near the cap (the only cart-pole fact with a number)."""
    cap = SESSION_EPISODES["cart_pole"] * 300 * 0.2
    return [Target("session_seconds", cap, cap * (1 - CP_SESSION_FLOOR))]


def _fmt(m: dict[str, tuple[float, float, int]], keys: Sequence[str] = TRAIT_NAMES) -> str:
    cells = []
    for k in keys:
        mean, se, _ = m[k]
        cells.append(f"{mean:.3g} ({se:.2g})" if se == se else f"{mean:.3g}")
    return " | ".join(cells)


def calibrate(out: Path, replicates: int = 8, human_dir: Path = HUMAN_DIR) -> dict[str, Any]:
    """Run the whole calibration and write ``out/report.md`` and ``out/calibration.json``.

    Returns the JSON-ready summary (human traits, every grid point, the chosen fits).
    """
    import json
    import time

    from tamerbench.harness.results import atomic_write

    def write_text(path: Path, text: str) -> None:
        atomic_write(path, lambda fh: fh.write(text.encode()))

    t0 = time.time()
    humans = {n: human_targets_from(n, replicates, human_dir) for n in HUMAN_MODELS}
    fits: dict[str, Any] = {}
    mc = measure_grid("mountain_car", MC_BASE, MC_GRID, replicates, FIT_EPISODES)
    for preset, human in (("knox-h1", "H1-100"), ("knox-h2", "H2-100")):
        fits[preset] = {"task": "mountain_car", "target": human,
                        "rows": rank(mc, mc_targets(humans[human]))}
    cp = measure_grid("cart_pole", CP_BASE, CP_GRID, replicates, FIT_EPISODES)
    fits["expert-cp"] = {"task": "cart_pole", "target": "session",
                         "rows": rank(cp, cp_targets(), MAX_PRESS_RATE)}
    summary = {"replicates": replicates, "seconds": time.time() - t0, "humans": humans,
               "fits": {k: {**v, "rows": [{"error": e, "point": p, "traits": m}
                                          for e, p, m in v["rows"]]}
                        for k, v in fits.items()}}
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "calibration.json", json.dumps(_json_finite(summary), indent=1,
                                                    sort_keys=True, allow_nan=False))
    write_text(out / "report.md", render(summary))
    return summary


def _json_finite(value: Any) -> Any:
    """``value`` with every non-finite float (an infeasible row's error) as None: valid JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_finite(v) for v in value]
    return value


def human_targets_from(name: str, replicates: int, directory: Path) -> dict[str, Any]:
    """:func:`human_targets` for the model files in ``directory``."""
    return mean_traits(replace(human_spec(name, directory=directory), replicate=r)
                       for r in range(replicates))


def render(summary: dict[str, Any]) -> str:
    """The calibration report (Markdown) of a :func:`calibrate` summary."""
    head = "| Ĥ | " + " | ".join(TRAIT_NAMES) + " |"
    rule = "| --- " * (len(TRAIT_NAMES) + 1) + "|"
    lines = ["# Trainer calibration", "",
             f"Made by `tamerbench calibrate` ({summary['replicates']} runs per row, seed 2012, "
             f"{summary['seconds']:.0f} s). Mean (SE) over runs. See docs/calibration.md.",
             *([f"Note: {summary['note']}."] if summary.get("note") else []), "",
             "## The original human models (greedy TAMER-only, 20 episodes a run)", "",
             head, rule]
    for name, m in summary["humans"].items():
        lines.append(f"| {name} | {_fmt(m)} |")
    for preset, f in summary["fits"].items():
        lines += ["", f"## {preset} ({f['task']}, target {f['target']})", "",
                  "| error | point | " + " | ".join(TRAIT_NAMES) + " | presses/s |",
                  "| --- " * (len(TRAIT_NAMES) + 3) + "|"]
        for row in f["rows"]:
            point = ", ".join(f"{k} {v:g}" for k, v in row["point"].items())
            rate = press_rate(row["traits"])
            lines.append(f"| {row['error']:.2f} | {point} | {_fmt(row['traits'])} | "
                         f"{rate:.2f} |")
    return "\n".join(lines) + "\n"


def cli_calibrate(args: Any) -> int:
    """``tamerbench calibrate``: exit 2 when the human models are missing."""
    from tamerbench.base.errors import UserError

    if getattr(args, "log", None):
        from tamerbench.live.calibrate import cli_calibrate_log

        return cli_calibrate_log(args)
    directory = Path(args.human_dir) if args.human_dir else HUMAN_DIR
    args.out = args.out or "reports/calibration"
    if args.runs < 2:
        raise UserError(f"--runs: need at least 2 runs per point, got {args.runs}")
    if getattr(args, "sessions", False):
        write_sessions(Path(args.out), args.runs)
        print(f"wrote {args.out}/sessions.md")
        return 0
    try:
        for name in HUMAN_MODELS:
            human_model_path(name, directory)
    except FileNotFoundError as exc:
        raise UserError(str(exc)) from None
    summary = calibrate(Path(args.out), args.runs, directory)
    print(f"wrote {args.out}/report.md ({summary['seconds']:.0f} s)")
    return 0
