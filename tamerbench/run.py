"""THE episode loop: one :class:`~tamerbench.spec.RunSpec` in, per-episode records out.

:func:`run` resolves every choice in Python (task, variant, technique, Ĥ kind, trainer,
delay density, feature grids, seeds), turns it into integer codes and arrays, and then
executes the whole run — all episodes — in compiled code. Techniques
(:mod:`tamerbench.combine`), Ĥ models (:mod:`tamerbench.hhat`), trainers
(:mod:`tamerbench.trainers`) and credit assignment (:mod:`tamerbench.credit`) plug into
the single loop in :func:`_episode`; nothing has its own copy of it.

Modes (paper §3 and §4):

* ``sequential``: phase 1 lets the trainer train a TAMER-only agent for
  ``train_episodes`` episodes (skipped for a ``fixed`` Ĥ and for SARSA-only); Ĥ is then
  frozen and phase 2 runs ``episodes`` counted episodes with beta = beta0 * d**episode
  (constant for Q augmentation).
* ``simultaneous``: Ĥ learns online while training is on (episodes ``train_start`` ..
  ``train_start + train_episodes - 1``, 1-based); beta comes from the eligibility module
  (§4.1). Every episode is counted.

Random streams: the run's ``SeedSequence`` spawns independent generators for the
environment, the learner's exploration, the trainer, Ĥ and the sequential training phase,
so e.g. a technique that explores differently does not shift the start states.
"""

from __future__ import annotations

import functools
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from tamerbench import combine, hhat
from tamerbench._jit import kernel
from tamerbench.credit import (
    NOT_READY,
    SAMPLE,
    CreditBuffer,
    CreditModel,
    credit_apply_event,
    credit_flush,
    credit_pop_ready,
    credit_push_step,
    make_credit_buffer,
    make_credit_model,
)
from tamerbench.features import RBF, make_rbf, rbf_active, rbf_rows
from tamerbench.oracles import ORACLE_DIR, load_oracle
from tamerbench.sarsa import (
    ACCUMULATING,
    REPLACING,
    Learner,
    fold,
    make_learner,
    q_values_slopes,
    raise_traces,
    td_update,
    zero_other_traces,
)
from tamerbench.spec import MODES, NORMALISATIONS, RunSpec, resolve
from tamerbench.tasks import TASK_CODES, VARIANT_CODES, env_reset, env_step, task_info
from tamerbench.trainers.build import make_trainer
from tamerbench.trainers.core import Trainer
from tamerbench.trainers.diagnostics import (
    credit_share,
    oracle_actions,
    state_sample,
    trainer_counts,
)
from tamerbench.trainers.events import (
    TRAINER_NONE,
    EventQueue,
    make_queue,
    queue_clear,
    queue_pop_due_judged,
    trainer_emit,
    trainer_preset,
)

#: Bias feature of Ĥ's linear model (the layout of the original human models).
HHAT_BIAS = 0.1
#: States of the fixed sample on which argmax Ĥ is compared with the oracle's greedy action.
AGREEMENT_STATES = 256

#: Per-episode record fields returned by :func:`run`, in order.
RECORD_FIELDS = (
    "episode", "reward", "steps", "terminated", "truncated", "capped",
    "feedback_events", "training", "mean_beta", "agreement", "presses", "active_seconds",
    "credit_accuracy", "oracle_agreement",
)

SEQUENTIAL, SIMULTANEOUS = 0, 1


class LoopConfig(NamedTuple):
    """Scalar settings of the compiled loop (all choices resolved to codes)."""

    task: int
    variant: int
    n_actions: int
    episodes: int
    max_steps: int
    cap_terminal: bool
    alpha: float
    gamma: float
    epsilon: float
    epsilon_decay: float
    trace_mode: int
    zero_other_traces: bool
    keep_traces: bool
    knox_ties: bool
    technique: int
    mode: int
    hhat_kind: int
    hhat_lr: float
    beta0: float
    beta_decay: float
    cs: float
    train_start: int
    train_episodes: int
    trainer: int
    elig_a: float
    elig_step_decay: float
    elig_episode_decay: float
    elig_state_only: bool
    h_shares_q_features: bool
    e_shares_q_features: bool


class Records(NamedTuple):
    """Per-episode output arrays, filled by the compiled loop."""

    reward: np.ndarray
    steps: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    capped: np.ndarray
    feedback_events: np.ndarray
    training: np.ndarray
    mean_beta: np.ndarray
    agreement: np.ndarray
    presses: np.ndarray
    active_seconds: np.ndarray
    credit_accuracy: np.ndarray
    oracle_agreement: np.ndarray


class Work(NamedTuple):
    """Preallocated per-state buffers: the state, its features, Q, Ĥ and beta per action."""

    state: np.ndarray
    idx: np.ndarray
    val: np.ndarray
    h_idx: np.ndarray
    h_val: np.ndarray
    e_idx: np.ndarray
    e_val: np.ndarray
    k: np.ndarray  # [Q features, Ĥ features, eligibility features]
    q: np.ndarray
    h: np.ndarray
    betas: np.ndarray
    scratch: np.ndarray
    slope: np.ndarray  # dQ/dS per action (sarsa.q_values_slopes)


class Model(NamedTuple):
    """Ĥ: the linear (or fixed) weights on their RBF grid, and the k-NN model."""

    rbf_h: RBF
    w_h: np.ndarray
    knn: hhat.KnnModel


class Feedback(NamedTuple):
    """The trainer, its event queue and credit assignment on the simulated clock."""

    trainer: Trainer
    queue: EventQueue
    credit: CreditModel
    buf: CreditBuffer
    sample_state: np.ndarray
    step_idx: np.ndarray  # (buffer slots, features): Ĥ features of each pending step
    step_val: np.ndarray
    step_k: np.ndarray
    clock: np.ndarray  # [global step count]
    credit_log: np.ndarray  # [sum of credit shares on the judged step, events counted]


class Influence(NamedTuple):
    """The eligibility module that sets beta in simultaneous mode (§4.1)."""

    rbf_e: RBF
    elig: combine.Eligibility


class Human(NamedTuple):
    """Everything about the human side of a run.

    The loop passes only the part a step needs (numba copies every array reference of a
    tuple it passes, which is measurable per step for a tuple this large).
    """

    model: Model
    feedback: Feedback
    influence: Influence
    sample: np.ndarray  # (n, dim) fixed states for the oracle agreement (n = 0: none)
    sample_ref: np.ndarray  # (n,) the oracle's greedy action at each sample state
    sample_ptr: np.ndarray  # (n + 1,) state i's Ĥ features are sample_idx/val[ptr[i]:ptr[i+1]]
    sample_idx: np.ndarray
    sample_val: np.ndarray
    sample_h: np.ndarray  # (n_actions,) work area


# ----------------------------------------------------------------------------- per state


@kernel
def _observe(cfg: LoopConfig, rbf: RBF, lr: Learner, state: np.ndarray, idx: np.ndarray,
             val: np.ndarray, ks: np.ndarray, q: np.ndarray, slope: np.ndarray) -> None:
    """Featurise ``state`` and fill Q of every action and its slope (arrays of a :class:`Work`)."""
    k = rbf_active(rbf, state, idx, val)
    ks[0] = k
    q_values_slopes(lr, rbf.block, rbf.n_state, rbf.bias, cfg.n_actions, idx, val, k, q, slope)


@kernel
def _observe_human(cfg: LoopConfig, md: Model, inf: Influence, wk: Work, beta_ep: float) -> None:
    """Fill Ĥ and beta of every action at ``wk.state`` (after :func:`_observe`)."""
    if cfg.hhat_kind != hhat.KNN:
        hidx, hval, hk = _h_features(cfg, wk)
        if not cfg.h_shares_q_features:
            hk = rbf_active(md.rbf_h, wk.state, hidx, hval)
        wk.k[1] = hk
        hhat.linear_predict(md.rbf_h, md.w_h, cfg.n_actions, hidx, hval, hk, wk.h)
    else:
        hhat.knn_predict(md.knn, wk.state, wk.h)
    if cfg.mode == SEQUENTIAL:
        wk.betas[:] = beta_ep
    else:
        _eligibility_betas(cfg, inf, wk)


@kernel(inline="always")
def _eligibility_betas(cfg: LoopConfig, inf: Influence, wk: Work) -> None:
    """Beta per action from the eligibility module (§4.1); one state-only beta for CS."""
    eidx, evl, ek = _elig_features(cfg, wk)
    if not cfg.e_shares_q_features:
        ek = rbf_active(inf.rbf_e, wk.state, eidx, evl)
    wk.k[2] = ek
    if cfg.elig_state_only:
        wk.betas[:] = combine.elig_beta(inf.elig, eidx, evl, ek, cfg.cs, 0)
        return
    for a in range(cfg.n_actions):
        wk.betas[a] = combine.elig_beta(inf.elig, eidx, evl, ek, cfg.cs, a * inf.rbf_e.block)


@kernel(inline="always")
def _h_features(cfg: LoopConfig, wk: Work) -> tuple[np.ndarray, np.ndarray, int]:
    """Ĥ's features of ``wk.state`` (after :func:`_observe_human`): Q's own on a shared grid."""
    if cfg.h_shares_q_features:
        return wk.idx, wk.val, wk.k[0]
    return wk.h_idx, wk.h_val, wk.k[1]


@kernel(inline="always")
def _elig_features(cfg: LoopConfig, wk: Work) -> tuple[np.ndarray, np.ndarray, int]:
    """The eligibility module's features of ``wk.state``: Q's own when the grids agree."""
    if cfg.e_shares_q_features:
        return wk.idx, wk.val, wk.k[0]
    return wk.e_idx, wk.e_val, wk.k[2]





# ----------------------------------------------------------------------------- the human


@kernel
def _learn_ready(cfg: LoopConfig, md: Model, fb: Feedback, t_now: float, flush: bool) -> None:
    """Finalise steps that can receive no more credit and learn their samples (fn. 5)."""
    while True:
        if flush:
            status, action, label, _, index = credit_flush(fb.buf, fb.credit, fb.sample_state)
        else:
            status, action, label, _, index = credit_pop_ready(fb.buf, fb.credit, t_now,
                                                               fb.sample_state)
        if status == NOT_READY:
            return
        if status != SAMPLE:
            continue
        slot = index % fb.step_k.shape[0]
        hhat.update(cfg.hhat_kind, md.rbf_h, md.w_h, md.knn, action, fb.sample_state,
                    fb.step_idx[slot], fb.step_val[slot], fb.step_k[slot], label, cfg.hhat_lr)


@kernel
def _human_before(cfg: LoopConfig, md: Model, fb: Feedback, wk: Work, action: int,
                  training: bool) -> None:
    """At the start of a step: deliver due rewards, learn ready samples, log this step."""
    t_now = fb.clock[0] * fb.credit.step_seconds
    while True:
        has, t, h, judged = queue_pop_due_judged(fb.queue, t_now)
        if not has:
            break
        share = credit_share(fb.credit, t, judged, credit_apply_event(fb.buf, fb.credit, t, h))
        if not np.isnan(share):
            fb.credit_log[0] += share
            fb.credit_log[1] += 1.0
    _learn_ready(cfg, md, fb, t_now, False)
    index = credit_push_step(fb.buf, wk.state, action, t_now, training)
    if training and cfg.hhat_kind == hhat.LINEAR:  # keep the step's features for its sample
        slot = index % fb.step_k.shape[0]
        hidx, hval, hk = _h_features(cfg, wk)
        for m in range(hk):
            fb.step_idx[slot, m] = hidx[m]
            fb.step_val[slot, m] = hval[m]
        fb.step_k[slot] = hk


@kernel
def _trainer_step(fb: Feedback, wk: Work, action: int, next_state: np.ndarray,
                  rng: np.random.Generator, episode: int, step: int) -> int:
    """After the env step of a training step: the trainer judges it (events queued)."""
    return trainer_emit(fb.trainer, fb.clock[0] * fb.credit.step_seconds, episode, step,
                        wk.state, action, next_state, rng, fb.queue)


@kernel
def _influence_step(cfg: LoopConfig, inf: Influence, wk: Work, action: int,
                    training: bool) -> None:
    """Eligibility traces grow on training steps and decay on the others (§4.1)."""
    if training:
        off = 0 if cfg.elig_state_only else action * inf.rbf_e.block
        eidx, evl, ek = _elig_features(cfg, wk)
        combine.elig_train(inf.elig, eidx, evl, ek, cfg.elig_a, off)
    else:
        combine.elig_decay(inf.elig, cfg.elig_step_decay)


# ----------------------------------------------------------------------------- one episode


@kernel
def _mark(cfg: LoopConfig, rbf: RBF, lr: Learner, action: int, idx: np.ndarray,
          val: np.ndarray, k: int) -> None:
    raise_traces(lr, rbf.block, rbf.n_state, rbf.bias, action, idx, val, k, cfg.trace_mode)
    if cfg.zero_other_traces:
        zero_other_traces(lr, rbf.block, rbf.n_state, cfg.n_actions, action, idx, k)


@kernel
def _agree(cfg: LoopConfig, q: np.ndarray, h: np.ndarray) -> int:
    """1 if argmax Ĥ equals argmax Q at this state (first index on ties), else 0."""
    bh, bq = 0, 0
    for a in range(1, cfg.n_actions):
        if h[a] > h[bh]:
            bh = a
        if q[a] > q[bq]:
            bq = a
    return int(bh == bq)


@kernel
def _episode(cfg: LoopConfig, tech: int, rbf: RBF, lr: Learner, md: Model, fb: Feedback,
             inf: Influence, cur: Work, nxt: Work, epsilon: float, beta_ep: float,
             training: bool,
             rng_env: np.random.Generator, rng_agent: np.random.Generator,
             rng_trainer: np.random.Generator, episode: int) -> tuple:
    """Run one episode with technique ``tech`` (TAMER in sequential phase 1).

    Returns (return, steps, terminated, truncated, capped, feedback events, sum of the
    chosen actions' beta, steps where argmax Ĥ = argmax Q).
    """
    human = cfg.hhat_kind != hhat.NONE
    trainer = human and cfg.trainer != TRAINER_NONE
    influence = human and cfg.mode == SIMULTANEOUS
    env_reset(cfg.task, cfg.variant, cur.state, rng_env)
    _observe(cfg, rbf, lr, cur.state, cur.idx, cur.val, cur.k, cur.q, cur.slope)
    if human:
        _observe_human(cfg, md, inf, cur, beta_ep)
    a = combine.select_action_betas(tech, cur.q, cur.h, cur.betas, epsilon, -1,
                                    cfg.knox_ties, rng_agent, cur.scratch)
    total, steps, events, beta_sum, agree = 0.0, 0, 0, 0.0, 0
    learn = tech != combine.TAMER
    while True:
        q_sa = combine.td_value(tech, cur.q[a], cur.h[a], cur.betas[a])
        beta_sum += cur.betas[a]
        if human:
            agree += _agree(cfg, cur.q, cur.h)
        # outside training only pending steps and queued rewards need the credit machinery
        if trainer and (training or fb.buf.count[0] > 0 or fb.queue.count[0] > 0):
            _human_before(cfg, md, fb, cur, a, training)
        for d in range(cur.state.shape[0]):
            nxt.state[d] = cur.state[d]
        r, terminated = env_step(cfg.task, cfg.variant, nxt.state, a, rng_env)
        if trainer:
            if training:
                events += _trainer_step(fb, cur, a, nxt.state, rng_trainer, episode, steps)
            fb.clock[0] += 1
        if influence:
            _influence_step(cfg, inf, cur, a, training)
        steps += 1
        total += r
        capped = (not terminated) and steps >= cfg.max_steps
        truncated = capped and not cfg.cap_terminal
        terminated = terminated or (capped and cfg.cap_terminal)
        delta = combine.shaped_reward(tech, r, cur.betas[a], cur.h[a]) - q_sa
        if learn:
            _mark(cfg, rbf, lr, a, cur.idx, cur.val, cur.k[0])
        if terminated:
            if learn:
                td_update(lr, cfg.alpha * delta)
            break
        _observe(cfg, rbf, lr, nxt.state, nxt.idx, nxt.val, nxt.k, nxt.q, nxt.slope)
        if human:
            _observe_human(cfg, md, inf, nxt, beta_ep)
        a2 = combine.select_action_betas(tech, nxt.q, nxt.h, nxt.betas, epsilon, a,
                                         cfg.knox_ties, rng_agent, nxt.scratch)
        if learn:
            q_next = combine.td_value(tech, nxt.q[a2], nxt.h[a2], nxt.betas[a2])
            ds = td_update(lr, cfg.alpha * (delta + cfg.gamma * q_next))
            # Q(s', a') moved with the update; the next TD error needs its new value
            nxt.q[a2] += nxt.slope[a2] * ds
        if truncated:
            break
        cur, nxt = nxt, cur
        a = a2
    return total, steps, terminated, truncated, capped, events, beta_sum, agree


# ----------------------------------------------------------------------------- the run


@kernel
def _train_phase(cfg: LoopConfig, rbf: RBF, lr: Learner, hu: Human, cur: Work, nxt: Work,
                 rng_train: np.random.Generator, rng_trainer: np.random.Generator) -> None:
    """Sequential phase 1: the trainer trains a TAMER-only agent; not counted (§3)."""
    for ep in range(cfg.train_episodes):
        _episode(cfg, combine.TAMER, rbf, lr, hu.model, hu.feedback, hu.influence, cur, nxt,
                 0.0, 0.0, True, rng_train, rng_train, rng_trainer, ep + 1)
    if cfg.trainer != TRAINER_NONE:
        _learn_ready(cfg, hu.model, hu.feedback, 0.0, True)
        queue_clear(hu.feedback.queue)


@kernel
def _run_episodes(cfg: LoopConfig, rbf: RBF, lr: Learner, hu: Human, cur: Work, nxt: Work,
                  rec: Records, rng_env: np.random.Generator, rng_agent: np.random.Generator,
                  rng_trainer: np.random.Generator, rng_train: np.random.Generator) -> None:
    """All episodes of a run, compiled; fills ``rec``."""
    sequential = cfg.mode == SEQUENTIAL
    if sequential:
        _train_phase(cfg, rbf, lr, hu, cur, nxt, rng_train, rng_trainer)
    epsilon = cfg.epsilon
    agreement = _oracle_agreement(cfg, hu)
    for ep in range(cfg.episodes):
        training = (not sequential) and cfg.train_start <= ep < cfg.train_start + \
            cfg.train_episodes
        beta_ep = combine.sequential_beta(cfg.technique, cfg.beta0, cfg.beta_decay, ep)
        before = _diagnostics_start(hu.feedback)
        out = _episode(cfg, cfg.technique, rbf, lr, hu.model, hu.feedback, hu.influence, cur,
                       nxt, epsilon, beta_ep, training, rng_env, rng_agent, rng_trainer, ep + 1)
        fold(lr, not cfg.keep_traces)
        if not sequential:
            combine.elig_decay(hu.influence.elig, cfg.elig_episode_decay)
        if training:  # Ĥ changes only while training is on
            agreement = _oracle_agreement(cfg, hu)
        _record(rec, ep, out, training, cfg.hhat_kind != hhat.NONE)
        _record_diagnostics(rec, ep, hu.feedback, before, agreement)
        epsilon *= cfg.epsilon_decay


@kernel
def _record(rec: Records, ep: int, out: tuple, training: bool, has_hhat: bool) -> None:
    total, steps, term, trunc, capped, events, beta_sum, agree = out
    rec.reward[ep] = total
    rec.steps[ep] = steps
    rec.terminated[ep] = term
    rec.truncated[ep] = trunc
    rec.capped[ep] = capped
    rec.feedback_events[ep] = events
    rec.training[ep] = training
    rec.mean_beta[ep] = beta_sum / steps
    rec.agreement[ep] = agree / steps if has_hhat else np.nan


@kernel
def _diagnostics_start(fb: Feedback) -> tuple[int, int, float]:
    """Trainer totals at an episode's start; the credit log restarts."""
    fb.credit_log[:] = 0.0
    return trainer_counts(fb.trainer)


@kernel
def _record_diagnostics(rec: Records, ep: int, fb: Feedback, before: tuple[int, int, float],
                        agreement: float) -> None:
    """Presses, active seconds, credit accuracy and oracle agreement of episode ``ep``."""
    _, presses, active = trainer_counts(fb.trainer)
    rec.presses[ep] = presses - before[1]
    rec.active_seconds[ep] = active - before[2]
    n = fb.credit_log[1]
    rec.credit_accuracy[ep] = fb.credit_log[0] / n if n > 0 else np.nan
    rec.oracle_agreement[ep] = agreement


@kernel
def _oracle_agreement(cfg: LoopConfig, hu: Human) -> float:
    """Share of the fixed state sample on which argmax Ĥ is the oracle's greedy action."""
    n = hu.sample.shape[0]
    if n == 0 or cfg.hhat_kind == hhat.NONE:
        return np.nan
    h, md, ptr = hu.sample_h, hu.model, hu.sample_ptr
    hits = 0
    for i in range(n):
        lo = ptr[i]
        hhat.predict(cfg.hhat_kind, md.rbf_h, md.w_h, md.knn, cfg.n_actions, hu.sample[i],
                     hu.sample_idx[lo:], hu.sample_val[lo:], ptr[i + 1] - lo, h)
        best = 0
        for a in range(1, cfg.n_actions):
            if h[a] > h[best]:
                best = a
        hits += int(best == hu.sample_ref[i])
    return hits / n


# ----------------------------------------------------------------------------- Python side


def _grid(spec: RunSpec, n: int, rel_width: float, bias: float, normalise: str) -> RBF:
    return _task_grid(spec.task, n, rel_width, bias, spec.sarsa.cutoff, normalise)


def _task_grid(task: str, n: int, rel_width: float, bias: float, cutoff: float,
               normalise: str) -> RBF:
    info = task_info(task)
    lo, hi = NORMALISATIONS[normalise]
    return make_rbf(info.low, info.high, n, rel_width, bias, lo, hi, cutoff)


def q_grid(spec: RunSpec) -> RBF:
    """The SARSA feature grid of a (resolved) spec."""
    return _grid(spec, spec.sarsa.rbf_per_dim, spec.sarsa.rel_width, spec.sarsa.bias,
                 spec.sarsa.normalise)


def uses_hhat(spec: RunSpec) -> bool:
    """Whether the run has an Ĥ (every technique but SARSA-only)."""
    return spec.technique != "sarsa"


def has_phase1(spec: RunSpec) -> bool:
    """Whether a sequential run starts with a training phase (learnable Ĥ, a trainer)."""
    return (spec.mode == "sequential" and uses_hhat(spec) and spec.hhat.kind != "fixed"
            and spec.train_episodes > 0)


def _same_grid(spec: RunSpec, n: int, rel_width: float, normalise: str) -> bool:
    s = spec.sarsa
    return (n, rel_width, normalise) == (s.rbf_per_dim, s.rel_width, s.normalise)


def _loop_config(spec: RunSpec) -> LoopConfig:
    s, el = spec.sarsa, spec.eligibility
    mode = {"replacing": REPLACING, "accumulating": ACCUMULATING}
    if s.traces not in mode:
        raise ValueError(f"sarsa.traces: {s.traces!r}; allowed: replacing, accumulating")
    if spec.mode not in MODES:
        raise ValueError(f"mode: {spec.mode!r}; allowed: {', '.join(MODES)}")
    kind = hhat.KIND_CODES[spec.hhat.kind] if uses_hhat(spec) else hhat.NONE
    trainer = trainer_preset(spec.trainer.preset)[0] if kind in (hhat.LINEAR, hhat.KNN) \
        else TRAINER_NONE
    sim = spec.mode == "simultaneous"
    f = float
    return LoopConfig(
        TASK_CODES[spec.task], VARIANT_CODES[spec.variant], task_info(spec.task).n_actions,
        int(spec.episodes), int(spec.max_steps), bool(spec.cap_terminal), f(s.alpha),
        f(s.gamma), f(s.epsilon), f(s.epsilon_decay), mode[s.traces],
        s.traces == "replacing" and bool(s.zero_other_traces), bool(s.knox), bool(s.knox),
        combine.TECHNIQUE_CODES[spec.technique], SIMULTANEOUS if sim else SEQUENTIAL, kind,
        f(spec.hhat.lr), f(spec.beta), f(spec.beta_decay), f(spec.cs),
        int(spec.train_start) - 1, int(spec.train_episodes) if (sim or has_phase1(spec)) else 0,
        trainer, f(el.a), f(el.step_decay), f(el.episode_decay),
        spec.technique == "control_sharing",
        _same_grid(spec, spec.hhat.rbf_per_dim, spec.hhat.rel_width, spec.hhat.normalise),
        _same_grid(spec, el.rbf_per_dim, el.rel_width, el.normalise),
    )


def _make_work(spec: RunSpec, rbf: RBF, rbf_h: RBF, rbf_e: RBF, n_actions: int) -> Work:
    dim = task_info(spec.task).obs_dim
    m = max(rbf.max_active, rbf_h.max_active, rbf_e.max_active)
    return Work(np.zeros(dim), np.zeros(m, np.int64), np.zeros(m), np.zeros(m, np.int64),
                np.zeros(m), np.zeros(m, np.int64), np.zeros(m), np.zeros(3, np.int64),
                np.zeros(n_actions), np.zeros(n_actions), np.zeros(n_actions),
                np.zeros(n_actions), np.zeros(n_actions))


def _make_records(n: int) -> Records:
    return Records(np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.bool_),
                   np.zeros(n, np.bool_), np.zeros(n, np.bool_), np.zeros(n, np.int64),
                   np.zeros(n, np.bool_), np.zeros(n), np.zeros(n), np.zeros(n, np.int64),
                   np.zeros(n), np.zeros(n), np.zeros(n))


def _hhat_weights(spec: RunSpec, rbf_h: RBF, n_actions: int) -> np.ndarray:
    if uses_hhat(spec) and spec.hhat.kind == "fixed":
        return hhat.load_weights(spec.hhat.path, n_actions * rbf_h.block)
    return hhat.make_linear(rbf_h, n_actions, spec.hhat.init_weight)


def _make_human(spec: RunSpec, cfg: LoopConfig, rbf_h: RBF, rbf_e: RBF) -> Human:
    info = task_info(spec.task)
    n_train = cfg.train_episodes * cfg.max_steps if cfg.hhat_kind == hhat.KNN else 0
    preset = spec.trainer.preset if cfg.trainer != TRAINER_NONE else "none"
    trainer = make_trainer(replace(spec.trainer, preset=preset), spec.task, spec.variant,
                           step_seconds=spec.credit.step_seconds, oracle_dir=ORACLE_DIR,
                           seed=child_seed(spec, "knowledge"))
    credit = make_credit_model(spec.credit)
    sample, ref = _agreement_sample(spec.task, spec.variant) if uses_hhat(spec) else _NO_SAMPLE
    e_size = rbf_e.n_state if cfg.elig_state_only else cfg.n_actions * rbf_e.block
    model = Model(rbf_h, _hhat_weights(spec, rbf_h, cfg.n_actions),
                  hhat.make_knn(cfg.n_actions, info.low, info.high, n_train, k=spec.hhat.k))
    buf = make_credit_buffer(credit, info.obs_dim)
    slots = buf.t_start.shape[0]
    m = rbf_h.max_active if cfg.hhat_kind == hhat.LINEAR else 1  # Ĥ features per pending step
    feedback = Feedback(trainer, make_queue(256), credit, buf, np.zeros(info.obs_dim),
                        np.zeros((slots, m), np.int64), np.zeros((slots, m)),
                        np.zeros(slots, np.int64), np.zeros(1, np.int64), np.zeros(2))
    ptr, idx, val = _sample_features(spec, sample.shape[0], cfg.hhat_kind == hhat.KNN)
    return Human(model, feedback, Influence(rbf_e, combine.make_eligibility(e_size)), sample,
                 ref, ptr, idx, val, np.zeros(cfg.n_actions))


_NO_SAMPLE = (np.zeros((0, 1)), np.zeros(0, np.int64))


def _sample_features(spec: RunSpec, n_states: int,
                     knn: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The agreement sample's features on Ĥ's grid, as rows ``ptr, idx, val``.

    Computed once per process and grid; a k-NN Ĥ reads the states instead (empty rows).
    """
    if knn or n_states == 0:
        return np.zeros(n_states + 1, np.int64), np.zeros(1, np.int64), np.zeros(1)
    h = spec.hhat
    return _sample_features_cached(spec.task, spec.variant, h.rbf_per_dim, h.rel_width,
                                   spec.sarsa.cutoff, h.normalise)


@functools.lru_cache(maxsize=16)
def _sample_features_cached(task: str, variant: str, n: int, rel_width: float,
                            cutoff: float, normalise: str
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rbf = _task_grid(task, n, rel_width, HHAT_BIAS, cutoff, normalise)
    return rbf_rows(rbf, _agreement_sample(task, variant)[0])


@functools.cache
def _agreement_sample(task: str, variant: str) -> tuple[np.ndarray, np.ndarray]:
    """The fixed state sample (seed 0) and the oracle's greedy actions; empty if no oracle."""
    try:
        oracle, _ = load_oracle(task, variant, ORACLE_DIR)
    except FileNotFoundError:
        return _NO_SAMPLE
    states = state_sample(task, AGREEMENT_STATES, 0, oracle)
    return states, oracle_actions(oracle, states)


#: Purposes of the run's random streams, in spawn order (append only: order fixes seeds).
GENERATOR_NAMES = ("env", "agent", "trainer", "hhat", "train", "knowledge")


def child_seed(spec: RunSpec, purpose: str) -> np.random.SeedSequence:
    """The run's SeedSequence child for ``purpose`` (one of :data:`GENERATOR_NAMES`)."""
    return spec.seed_sequence().spawn(len(GENERATOR_NAMES))[GENERATOR_NAMES.index(purpose)]


def generators(spec: RunSpec) -> dict[str, np.random.Generator]:
    """Independent generators for the run's purposes, spawned from its SeedSequence."""
    seqs = spec.seed_sequence().spawn(len(GENERATOR_NAMES))
    return {n: np.random.Generator(np.random.PCG64(s))
            for n, s in zip(GENERATOR_NAMES, seqs, strict=True)}


def initial_weights(spec: RunSpec, rbf: RBF, n_actions: int) -> np.ndarray:
    """Q weights: ``init_weight`` everywhere; the bias weight too under ``knox``, else 0."""
    w = np.full(n_actions * rbf.block, float(spec.sarsa.init_weight))
    if not spec.sarsa.knox:
        w[rbf.n_state :: rbf.block] = 0.0
    return w


def run(spec: RunSpec) -> dict[str, np.ndarray]:
    """Execute one run; return per-episode arrays named by :data:`RECORD_FIELDS`."""
    spec = resolve(spec)
    cfg = _loop_config(spec)
    rbf = q_grid(spec)
    rbf_h = _grid(spec, spec.hhat.rbf_per_dim, spec.hhat.rel_width, HHAT_BIAS,
                  spec.hhat.normalise)
    rbf_e = _grid(spec, spec.eligibility.rbf_per_dim, spec.eligibility.rel_width, 0.0,
                  spec.eligibility.normalise)
    lr = make_learner(initial_weights(spec, rbf, cfg.n_actions), cfg.gamma * spec.sarsa.lam)
    hu = _make_human(spec, cfg, rbf_h, rbf_e)
    cur, nxt = (_make_work(spec, rbf, rbf_h, rbf_e, cfg.n_actions) for _ in range(2))
    rec = _make_records(spec.episodes)
    g = generators(spec)
    _run_episodes(cfg, rbf, lr, hu, cur, nxt, rec, g["env"], g["agent"], g["trainer"],
                  g["train"])
    out = {"episode": np.arange(1, spec.episodes + 1, dtype=np.int64)}
    out.update(rec._asdict())
    return out
