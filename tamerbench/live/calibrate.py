"""Fit a simulated trainer to a person: the trainer parameters a live session's log identifies.

Input: a session's reward log (``reward-log.csv``, the replay trainer's time mode) and the
saved ``study.toml`` beside it. Replaying the study (bit-identical to the session,
:mod:`tamerbench.live.learner`) gives every step's start time, state, action and training
flag; the task's oracle judges each step's action as a ``threshold`` trainer of tolerance
``tolerance`` would (approve when the normalised advantage ``z >= -tolerance``).

The model (the simulated trainer's, docs/trainers.md): a training step is judged with
probability ``attend``; the judgement is the oracle's, flipped with probability
``mistake``; a disapproval is withheld with probability ``drop_negative``; a judgement is
one or more presses of its sign, the first ``D`` seconds after the judged step starts
(``D`` lognormal, ``delay_median``, ``delay_sigma``), repeats following quickly.

The fit (docs/calibration.md, "From a live session"):

1. *Judgements.* Presses of the same sign less than ``burst_gap`` seconds apart are one
   judgement (repeated presses = intensity); its time is its first press's.
2. *Delay and mistake* jointly, by EM over which step each judgement rewards: the
   candidates are the steps that started between ``delay_lo`` and ``delay_hi`` seconds
   before the judgement; step ``j`` rewards judgement ``i`` with posterior weight
   ``∝ lognormal(τ_i - t_j) · (1 - mistake if the signs agree else mistake)``. The delay is
   identified only where the oracle's judgement changes within a judgement's candidates.
3. *Attention and positivity* from the judgement counts: with ``n`` training steps and
   ``P+`` the mean over them of ``(1 - mistake)·[oracle approves] + mistake·[oracle
   disapproves]``, ``attend = N+ / (n·P+)`` and ``drop_negative = 1 - N- / (attend·n·P-)``.
4. *Fatigue*: a Poisson regression of judgements per training step on the active training
   time before the step, ``log rate = a - active / fatigue_seconds``.

Confidence intervals: percentile bootstrap over judgements (``n_boot`` resamples, fixed
seed); the attention, positivity and fatigue counts are resampled with them.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tamerbench.base.atomic import atomic_write
from tamerbench.base.errors import UserError

DELAY_LO, DELAY_HI = 0.1, 2.5
"""Default candidate delays (seconds): a judgement rewards a step that started this long before."""
BURST_GAP = 0.15
"""Default gap (seconds) under which same-sign presses are one judgement."""
N_BOOT = 200
"""Default bootstrap resamples."""
MAX_PRESSES_SHARE = 0.1
"""Press counts held by fewer judgements than this share are not fitted (rarer, larger
counts are mostly two judgements closer than the burst gap)."""
PARAMS = ("delay_median", "delay_sigma", "mistake", "attend", "drop_negative",
          "presses_per_judgement", "repeat_gap", "positive_share", "presses_per_step",
          "presses_per_second", "fatigue_rate")
"""The fitted quantities (in the report's order)."""


@dataclass
class SessionSteps:
    """Every step of a replayed session (global step order)."""

    t: np.ndarray  # simulated start (seconds)
    training: np.ndarray  # bool
    oracle_sign: np.ndarray  # +1 approve / -1 disapprove (the oracle's threshold judgement)
    z: np.ndarray  # normalised advantage of the action taken
    step_seconds: float
    task: str


def session_steps(study_path: Path, tolerance: float = 0.0) -> SessionSteps:
    """Replay the session's study step by step; every step's time, training and oracle sign."""
    from tamerbench.engine import loop as engine_api
    from tamerbench.harness.study import load_study
    from tamerbench.oracles import load_oracle, oracle_q
    from tamerbench.trainers.model import normalised_advantage

    study = load_study(study_path)
    if len(study.specs) != 1:
        raise UserError(f"{study_path}: a session study is one run, got {len(study.specs)}")
    spec = study.specs[0]
    oracle, _ = load_oracle(spec.task, spec.variant)
    e = engine_api.prepare(spec)
    ts, tr, zs = [], [], []
    q = np.zeros(e.cfg.n_actions)
    while e.phase1_left > 0 or e.episode < e.cfg.episodes:
        engine_api.begin_episode(e)
        while e.progress is not None:
            info = engine_api.step(e)
            oracle_q(oracle, np.ascontiguousarray(info.state), q)
            zs.append(normalised_advantage(q, int(info.action)))
            ts.append(info.t)
            tr.append(info.training)
    z = np.array(zs)
    return SessionSteps(t=np.array(ts), training=np.array(tr, bool),
                        oracle_sign=np.where(z >= -tolerance, 1, -1), z=z,
                        step_seconds=float(spec.credit.step_seconds), task=spec.task)


def judgements(times: np.ndarray, values: np.ndarray, burst_gap: float = BURST_GAP
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Group presses into judgements: first-press time, sign, presses, and the repeat gaps.

    Presses (sorted by time) of one sign less than ``burst_gap`` after the previous press
    of the group are repeats of it.
    """
    t0: list[float] = []
    sign: list[int] = []
    count: list[int] = []
    gaps: list[float] = []
    last = -math.inf
    for t, v in zip(times, values, strict=True):
        s = 1 if v > 0 else -1
        if sign and s == sign[-1] and t - last < burst_gap:
            count[-1] += 1
            gaps.append(t - last)
        else:
            t0.append(float(t))
            sign.append(s)
            count.append(1)
        last = t
    return np.array(t0), np.array(sign, np.int64), np.array(count, np.int64), np.array(gaps)


@dataclass
class Candidates:
    """For every judgement, its candidate steps (flat, CSR rows ``ptr``)."""

    ptr: np.ndarray
    log_d: np.ndarray  # log of the delay to each candidate
    agree: np.ndarray  # candidate's oracle sign equals the judgement's


def candidates(t0: np.ndarray, sign: np.ndarray, steps: SessionSteps,
               lo: float = DELAY_LO, hi: float = DELAY_HI) -> Candidates:
    """The steps started ``lo`` to ``hi`` seconds before each judgement."""
    ptr, log_d, agree = [0], [], []
    for t, s in zip(t0, sign, strict=True):
        a = int(np.searchsorted(steps.t, t - hi, side="left"))
        b = int(np.searchsorted(steps.t, t - lo, side="right"))
        d = t - steps.t[a:b]
        log_d.append(np.log(d))
        agree.append(steps.oracle_sign[a:b] == s)
        ptr.append(ptr[-1] + (b - a))
    return Candidates(ptr=np.array(ptr), log_d=np.concatenate(log_d) if log_d else np.zeros(0),
                      agree=np.concatenate(agree) if agree else np.zeros(0, bool))


def em(c: Candidates, rows: np.ndarray, start: tuple[float, float, float] = (0.5, 0.5, 0.2),
       iters: int = 300, tol: float = 1e-9) -> tuple[float, float, float, np.ndarray]:
    """EM for (delay median, delay sigma, mistake) over the judgements ``rows``.

    Returns the estimates and each row's share of its posterior weight on candidates whose
    oracle sign differs within it (1 where the delay is identified, 0 where all agree).
    """
    seg = [np.arange(c.ptr[i], c.ptr[i + 1]) for i in rows]
    idx = np.concatenate(seg) if seg else np.zeros(0, np.int64)
    owner = np.repeat(np.arange(len(seg)), [len(s) for s in seg])
    ld, ag = c.log_d[idx], c.agree[idx]
    mu, sigma, m = math.log(start[0]), max(start[1], 0.05), min(max(start[2], 1e-3), 0.5)
    n = len(seg)
    for _ in range(iters):
        logf = -np.log(sigma) - 0.5 * ((ld - mu) / sigma) ** 2 - ld
        logw = logf + np.where(ag, math.log(1 - m), math.log(m))
        mx = np.full(n, -np.inf)
        np.maximum.at(mx, owner, logw)
        w = np.exp(logw - mx[owner])
        tot = np.bincount(owner, w, n)
        w /= tot[owner]
        mu2 = float(np.sum(w * ld) / n)
        s2 = math.sqrt(max(float(np.sum(w * (ld - mu2) ** 2) / n), 1e-6))
        m2 = min(max(float(np.sum(w * ~ag) / n), 1e-6), 0.5)
        done = abs(mu2 - mu) + abs(s2 - sigma) + abs(m2 - m) < tol
        mu, sigma, m = mu2, s2, m2
        if done:
            break
    mixed = np.bincount(owner, ag.astype(float), n)
    sizes = np.bincount(owner, minlength=n)
    identified = (mixed > 0) & (mixed < sizes)
    return math.exp(mu), sigma, m, identified


def _fatigue_rate(steps: SessionSteps, step_of: np.ndarray) -> float:
    """Slope ``1 / fatigue_seconds`` of judgements per training step over active time.

    A Poisson regression (``step_of``: each judgement's press step); NaN if it cannot be
    fitted.
    """
    import statsmodels.api as sm

    tr = np.flatnonzero(steps.training)
    if tr.size < 10:
        return math.nan
    counts = np.bincount(step_of, minlength=steps.t.size)[tr]
    active = np.arange(tr.size) * steps.step_seconds
    try:
        fit = sm.GLM(counts, sm.add_constant(active), family=sm.families.Poisson()).fit()
    except Exception:  # statsmodels raises several kinds on degenerate data
        return math.nan
    return float(-fit.params[1])


def estimate(steps: SessionSteps, t0: np.ndarray, sign: np.ndarray, count: np.ndarray,
             gaps: np.ndarray, cand: Candidates, rows: np.ndarray,
             start: tuple[float, float, float] = (0.5, 0.5, 0.2),
             iters: int = 300) -> dict[str, float]:
    """Every fitted quantity (:data:`PARAMS`) from the judgements ``rows``."""
    median, sigma, m, identified = em(cand, rows, start, iters)
    train = steps.training
    n = int(train.sum())
    p_pos = float(np.mean(np.where(steps.oracle_sign[train] > 0, 1 - m, m))) if n else math.nan
    n_pos = int(np.sum(sign[rows] > 0))
    n_neg = int(np.sum(sign[rows] < 0))
    attend = n_pos / (n * p_pos) if n and p_pos > 0 else math.nan
    denom = attend * n * (1 - p_pos)
    drop = 1 - n_neg / denom if denom > 0 else math.nan
    step_of = np.clip(np.searchsorted(steps.t, t0[rows], side="right") - 1, 0, None)
    seconds = n * steps.step_seconds
    presses = int(count[rows].sum())
    return {"delay_median": median, "delay_sigma": sigma, "mistake": m,
            "attend": attend, "drop_negative": drop,
            "presses_per_judgement": float(count[rows].mean()) if rows.size else math.nan,
            "repeat_gap": float(np.median(gaps)) if gaps.size else math.nan,
            "positive_share": n_pos / rows.size if rows.size else math.nan,
            "presses_per_step": presses / n if n else math.nan,
            "presses_per_second": presses / seconds if seconds else math.nan,
            "fatigue_rate": _fatigue_rate(steps, step_of),
            "_identified": float(np.mean(identified)) if identified.size else math.nan}


def _margins(z: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """The model's margins ``r`` (approvals, disapprovals) at the oracle's ``z``.

    As ``tamerbench.trainers.model.press_count`` computes them.
    """
    appr = z >= -tolerance
    r_a = (z[appr] + tolerance) / tolerance if tolerance > 0 else np.ones(int(appr.sum()))
    r_d = (-tolerance - z[~appr]) / (1 - tolerance) if tolerance < 1 else np.ones(
        int((~appr).sum()))
    return np.clip(r_a, 0, 1), np.clip(r_d, 0, 1)


def intensity(steps: SessionSteps, tolerance: float, positive_share: float,
              count: np.ndarray) -> dict[str, Any]:
    """``max_presses``, ``press2``, ``press3`` giving the observed press counts, if possible.

    The model gives a judgement ``1 + [r >= press2] + [r >= press3]`` presses (at most
    ``max_presses``), ``r`` its margin from the threshold: its share of judgements with at
    least ``n`` presses is ``positive_share · P(r_approve >= press_n) + (1 -
    positive_share) · P(r_disapprove >= press_n)`` over the training steps' oracle
    margins. Each ``press_n`` is the smallest threshold whose share does not exceed the
    observed one; when even ``press_n = 1`` gives more (e.g. tolerance 0: every approval
    has margin 1), the model cannot represent the person's repeats and they are left out.
    """
    r_a, r_d = _margins(steps.z[steps.training], tolerance)

    def share(th: float) -> float:
        pa = float(np.mean(r_a >= th)) if r_a.size else 0.0
        pd = float(np.mean(r_d >= th)) if r_d.size else 0.0
        return positive_share * pa + (1 - positive_share) * pd

    out: dict[str, Any] = {"max_presses": 1, "press2": 1.0, "press3": 1.0, "note": ""}
    for n, key in ((2, "press2"), (3, "press3")):
        observed = float(np.mean(count >= n)) if count.size else 0.0
        if observed < MAX_PRESSES_SHARE:
            break
        if share(1.0) > observed + 0.02:
            out["note"] = (f"{observed:.1%} of judgements have {n}+ presses, but with "
                           f"tolerance {tolerance} the model gives at least {share(1.0):.1%} "
                           f"{n}+ presses (its repeats follow the margin from the "
                           "threshold): repeats left out of the preset")
            break
        grid = np.linspace(0.0, 1.0, 1001)
        ok = [th for th in grid if share(th) <= observed + 1e-12]
        out[key] = float(ok[0]) if ok else 1.0
        out["max_presses"] = n
    if out["max_presses"] >= 2 and out["press3"] < out["press2"]:
        out["press3"] = out["press2"]
    return out


@dataclass
class Calibration:
    """A fitted trainer: estimates, bootstrap intervals and what the fit saw."""

    estimates: dict[str, float]
    ci: dict[str, tuple[float, float]]
    info: dict[str, Any]


def calibrate(log: Path, study: Path | None = None, *, tolerance: float = 0.0,
              burst_gap: float = BURST_GAP, delay_lo: float = DELAY_LO,
              delay_hi: float = DELAY_HI, n_boot: int = N_BOOT, seed: int = 0,
              level: float = 0.95) -> Calibration:
    """Fit the trainer parameters a session's log identifies (module docstring).

    ``study``: the session's saved study (default: ``study.toml`` beside the log).

    Raises:
        UserError: a missing or unreadable file, a log not in time mode, or no judgement
            on a training step.
    """
    from tamerbench.trainers.core import REPLAY_TIME
    from tamerbench.trainers.replay import load_log

    if not 0.0 <= tolerance <= 1.0:
        raise UserError(f"--tolerance must be in [0, 1], got {tolerance}")
    if not burst_gap > 0.0:
        raise UserError(f"--burst-gap must be positive (seconds), got {burst_gap}")
    if n_boot < 10:
        raise UserError(f"--n-boot must be at least 10, got {n_boot}")
    log = Path(log)
    study = Path(study) if study is not None else log.with_name("study.toml")
    for path, what in ((log, "reward log"), (study, "session study (study.toml)")):
        if not path.is_file():
            raise UserError(f"{path}: {what} not found")
    try:
        mode, rows = load_log(log)
    except (ValueError, OSError) as exc:
        raise UserError(str(exc)) from None
    if mode != REPLAY_TIME:
        raise UserError(f"{log}: calibration needs a time-mode log (time,value), "
                        "as a live session writes")
    steps = session_steps(study, tolerance)
    if steps.t.size == 0:
        raise UserError(f"{study}: the session has no completed episode")
    end = steps.t[-1] + steps.step_seconds
    times, values = rows[:, 0], rows[:, 2]
    keep = times < end
    step_of = np.searchsorted(steps.t, times, side="right") - 1
    keep &= step_of >= 0
    keep[keep] &= steps.training[step_of[keep]]
    t0, sign, count, gaps = judgements(times[keep], values[keep], burst_gap)
    if t0.size == 0:
        raise UserError(f"{log}: no press on a training step of the completed episodes")
    cand = candidates(t0, sign, steps, delay_lo, delay_hi)
    has = np.flatnonzero(np.diff(cand.ptr) > 0)
    all_rows = np.arange(t0.size)
    point = estimate(steps, t0, sign, count, gaps, cand, all_rows)
    start = (point["delay_median"], point["delay_sigma"], point["mistake"])
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    boot = {k: [] for k in PARAMS}
    for _ in range(n_boot):
        r = rng.integers(0, t0.size, t0.size)
        g = gaps[rng.integers(0, gaps.size, gaps.size)] if gaps.size else gaps
        est = estimate(steps, t0, sign, count, g, cand, r, start, iters=100)
        for k in PARAMS:
            boot[k].append(est[k])
    a = (1 - level) / 2
    ci = {k: (float(np.nanquantile(v, a)), float(np.nanquantile(v, 1 - a)))
          if np.isfinite(v).any() else (math.nan, math.nan)
          for k, v in ((k, np.array(v, float)) for k, v in boot.items())}
    info = {"log": str(log), "study": str(study), "task": steps.task,
            "steps": int(steps.t.size), "training_steps": int(steps.training.sum()),
            "presses": int(count.sum()), "presses_dropped": int((~keep).sum()),
            "judgements": int(t0.size), "judgements_without_candidate": int(t0.size - has.size),
            "delay_identified_share": point.pop("_identified"),
            "tolerance": tolerance, "burst_gap": burst_gap, "delay_window": [delay_lo, delay_hi],
            "n_boot": n_boot, "seed": seed, "level": level,
            "max_presses_seen": int(count.max()),
            "presses_share": {int(n): float(np.mean(count == n)) for n in np.unique(count)},
            "oracle_approval_share": float(np.mean(steps.oracle_sign[steps.training] > 0)),
            "intensity": intensity(steps, tolerance, point["positive_share"], count)}
    return Calibration(estimates=point, ci=ci, info=info)


def preset_toml(cal: Calibration) -> str:
    """The fitted trainer as a ``[defaults.trainer]`` table of a study."""
    e = cal.estimates
    fat = e["fatigue_rate"]
    lo, _ = cal.ci["fatigue_rate"]
    fatigue = 1.0 / fat if math.isfinite(fat) and fat > 0 and lo > 0 else 0.0
    inten = cal.info["intensity"]
    max_presses = int(inten["max_presses"])

    def f(x: float, d: int = 4) -> str:
        return repr(round(float(x), d)) if math.isfinite(x) else "0.0"

    lines = [f"# fitted by tamerbench calibrate --log {cal.info['log']}",
             "[defaults.trainer]",
             'preset = "ideal"  # the base: every key not set here is the ideal trainer\'s',
             'knowledge = "oracle"',
             'judgement = "threshold"',
             f"tolerance = {f(cal.info['tolerance'])}",
             f"mistake = {f(min(max(e['mistake'], 0.0), 1.0))}",
             f"drop_negative = {f(min(max(e['drop_negative'], 0.0), 1.0))}",
             'delay = "lognormal"',
             f"delay_median = {f(e['delay_median'])}",
             f"delay_sigma = {f(e['delay_sigma'])}",
             f"attend = {f(min(max(e['attend'], 0.0), 1.0))}",
             f"fatigue_seconds = {f(fatigue, 1)}",
             f"max_presses = {max_presses}"]
    if max_presses > 1:
        lines += [f"press2 = {f(inten['press2'])}", f"press3 = {f(inten['press3'])}",
                  f"min_gap = {f(e['repeat_gap'])}"]
    if inten["note"]:
        lines.append(f"# {inten['note']}")
    return "\n".join(lines) + "\n"


def report_md(cal: Calibration) -> str:
    """A short report: the numbers with their intervals, the preset, what is not identified."""
    e, ci, info = cal.estimates, cal.ci, cal.info
    pct = round(100 * info["level"])
    rows = [f"| `{k}` | {e[k]:.4g} | [{ci[k][0]:.4g}, {ci[k][1]:.4g}] |" for k in PARAMS]
    return "\n".join([
        "# Trainer calibrated from a live session", "",
        f"Log `{info['log']}`, study `{info['study']}` ({info['task']}): {info['steps']} steps, "
        f"{info['training_steps']} training; {info['presses']} presses on training steps "
        f"({info['presses_dropped']} others left out) in {info['judgements']} judgements "
        f"(same-sign presses < {info['burst_gap']} s apart). Oracle judgement: threshold, "
        f"tolerance {info['tolerance']} (it approves {info['oracle_approval_share']:.1%} of "
        "the training steps).", "",
        f"| quantity | estimate | {pct} % CI (bootstrap over judgements, "
        f"{info['n_boot']} resamples) |", "| --- | --- | --- |", *rows, "",
        f"The delay is identified by the judgements whose candidate steps (started "
        f"{info['delay_window'][0]}–{info['delay_window'][1]} s before) differ in the oracle's "
        f"judgement: {info['delay_identified_share']:.1%} of them here; "
        f"{info['judgements_without_candidate']} judgements had no candidate step.", "",
        "## Preset", "", "```toml", preset_toml(cal).rstrip(), "```", "",
        "## What the log cannot identify", "",
        "- The person's knowledge apart from the oracle: `mistake` lumps sign flips, "
        "judgement noise (`temperature`, `tolerance`, `band`, `bias`) and disagreement "
        "with the oracle; `knowledge`, `noise` and the judgement shape are not fitted.",
        "- Why the person repeats: the model ties repeats to the judgement's margin from "
        "the threshold (`press2`, `press3`, fitted to the observed share of repeated "
        "judgements where the model can give it"
        + (f"; here: {info['intensity']['note']}" if info["intensity"]["note"] else "")
        + ").",
        "- `press_mode`, the duty cycle, and `habituation` (policy-dependent feedback); "
        "pauses appear as the session's training control, not as trainer parameters.",
        "- `attend` and `drop_negative` assume the trainer is never busy (`min_gap` drops) "
        "and read with the fitted `mistake`; `fatigue_rate` (1 / `fatigue_seconds`) is set "
        "only when its interval excludes 0.", ""])


def cli_calibrate_log(args: Any) -> int:
    """``tamerbench calibrate --log``: write preset.toml, report.md and calibration.json."""
    cal = calibrate(Path(args.log), Path(args.study) if args.study else None,
                    tolerance=args.tolerance, burst_gap=args.burst_gap,
                    n_boot=args.n_boot, seed=args.seed)
    out = Path(args.out or f"reports/calibration-{Path(args.log).resolve().parent.name}")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "preset.toml", preset_toml(cal))
    atomic_write(out / "report.md", report_md(cal))
    doc = _finite({"estimates": cal.estimates, "ci": cal.ci, "info": cal.info})
    atomic_write(out / "calibration.json", json.dumps(doc, indent=2, allow_nan=False) + "\n")
    print(f"wrote {out / 'preset.toml'}, {out / 'report.md'}, {out / 'calibration.json'}")
    return 0


def _finite(x: Any) -> Any:
    """``x`` with every non-finite float replaced by ``None`` (strict JSON)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
