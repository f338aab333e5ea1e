"""THE episode loop: one :class:`~tamerbench.spec.RunSpec` in, per-episode records out.

:func:`prepare` resolves every choice in Python (task, variant, technique, Ĥ kind,
trainer, delay density, feature grids, seeds), turns it into integer codes and arrays and
returns an :class:`Engine`; :func:`execute` then runs the whole run — all episodes — in
compiled code, and :func:`run` is the two in one. Techniques (:mod:`tamerbench.engine.combine`),
Ĥ models (:mod:`tamerbench.engine.hhat`), trainers (:mod:`tamerbench.trainers`) and credit
assignment (:mod:`tamerbench.engine.credit`) plug into the single step function :func:`_step`;
nothing has its own copy of it. The compiled episode loop (:func:`_episode`) calls
:func:`_step` until the episode ends, and :func:`begin_episode`, :func:`push_reward` and
:func:`step` drive the very same functions one step at a time from Python (a person in
the loop; ``docs/engine.md`` §Stepping a run from Python).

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
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from tamerbench.base.jit import cached_from_python, kernel, runtime
from tamerbench.engine import combine, hhat, sarsa
from tamerbench.engine.credit import (
    NOT_READY,
    SAMPLE,
    CreditBuffer,
    CreditModel,
    credit_apply_event,
    credit_flush,
    credit_pop_ready,
    credit_push_step,
    credit_share,
    make_credit_buffer,
    make_credit_model,
)
from tamerbench.engine.features import RBF, make_rbf, rbf_active, rbf_rows
from tamerbench.engine.sarsa import (
    ACCUMULATING,
    REPLACING,
    Learner,
    fold,
    make_learner,
    q_values,
    q_values_slopes,
    raise_traces,
    td_update,
    zero_other_traces,
)
from tamerbench.oracles import ORACLE_DIR, load_oracle
from tamerbench.spec import MODES, NORMALISATIONS, RunSpec, has_phase1, resolve, uses_hhat
from tamerbench.tasks import TASK_CODES, VARIANT_CODES, env_reset, env_step, task_info
from tamerbench.trainers.build import make_trainer
from tamerbench.trainers.core import S_ACTIVE, S_EVENTS, S_PRESSES, Trainer
from tamerbench.trainers.diagnostics import (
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
    queue_push,
    trainer_emit,
    trainer_preset,
)
from tamerbench.trainers.replay import load_schedule

#: Bias feature of Ĥ's linear model (the layout of the original human models).
HHAT_BIAS = 0.1
#: States of the fixed sample on which argmax Ĥ is compared with the oracle's greedy action.
AGREEMENT_STATES = 256
#: Most reward events a live person may push for one step.
INBOX = 256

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
    train_start: int  # 0-based first training episode (simultaneous)
    train_episodes: int  # simultaneous window length or sequential phase 1 (0: none)
    trainer: int  # the simulated trainer's code (TRAINER_NONE: none)
    feedback: bool  # credit assignment runs: a learnable Ĥ and a trainer or a live person
    live: bool  # reward events pushed from Python (:func:`push_reward`) join the queue
    elig_a: float
    elig_step_decay: float
    elig_episode_decay: float
    elig_state_only: bool
    h_shares_q_features: bool
    e_shares_q_features: bool


class Records(NamedTuple):
    """Per-episode output arrays, filled by the compiled loop (:func:`run`'s keys, in order)."""

    episode: np.ndarray  # 1-based counted episode
    reward: np.ndarray  # return
    steps: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    capped: np.ndarray  # the step cap ended the episode
    feedback_events: np.ndarray  # reward events the trainer queued
    training: np.ndarray  # training was on for at least one step
    mean_beta: np.ndarray  # mean over steps of the chosen action's beta
    agreement: np.ndarray  # share of steps with argmax Ĥ = argmax Q (NaN without Ĥ)
    presses: np.ndarray
    active_seconds: np.ndarray  # simulated seconds the trainer was active
    credit_accuracy: np.ndarray  # mean credit share on the judged step (NaN: no events)
    oracle_agreement: np.ndarray  # argmax Ĥ = the oracle's on a fixed state sample
    # sequential phase 1 (§3), one value per run repeated on every row (0 / NaN: none)
    phase1_steps: np.ndarray  # steps trained
    phase1_feedback_events: np.ndarray
    phase1_presses: np.ndarray
    phase1_active_seconds: np.ndarray
    phase1_credit_accuracy: np.ndarray
    phase1_oracle_agreement: np.ndarray  # of Ĥ at the end of phase 1 (frozen from then on)


#: Per-episode record fields returned by :func:`run`, in order (the fields of :class:`Records`).
RECORD_FIELDS = Records._fields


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
    inbox: EventQueue  # a live person's events of the coming step (:func:`push_reward`)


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


class RunState(NamedTuple):
    """What carries from one counted episode to the next (one-element arrays)."""

    epsilon: np.ndarray  # exploration rate of the current episode
    beta: np.ndarray  # sequential beta of the current episode
    agreement: np.ndarray  # oracle agreement of Ĥ (refreshed after training episodes)
    presses: np.ndarray  # trainer presses before the current episode (or phase 1)
    active: np.ndarray  # trainer active seconds before the current episode (or phase 1)
    phase1_steps: np.ndarray  # sequential phase 1 so far / in total
    phase1_events: np.ndarray
    phase1_presses: np.ndarray
    phase1_active: np.ndarray
    phase1_credit: np.ndarray  # credit accuracy over phase 1
    phase1_agreement: np.ndarray  # Ĥ's oracle agreement at its end


class Progress(NamedTuple):
    """An episode so far: what :func:`_begin` and every :func:`_step` return.

    After the last step (``done``) it is the episode's result, which :func:`_end_episode`
    writes to the records.
    """

    action: int  # the action the next step takes
    reward: float  # return so far
    steps: int
    feedback_events: int  # reward events queued by the trainer (and pushed from Python)
    beta_sum: float  # sum over steps of the chosen action's beta
    agree: int  # steps where argmax Ĥ = argmax Q
    trained: int  # steps with training on
    terminated: bool
    truncated: bool
    capped: bool
    done: bool  # terminated or truncated: the episode is over
    last_reward: float  # the environment reward of the last step


# ----------------------------------------------------------------------------- per state


@kernel
def _observe(cfg: LoopConfig, rbf: RBF, lr: Learner, state: np.ndarray, idx: np.ndarray,
             val: np.ndarray, ks: np.ndarray, q: np.ndarray, slope: np.ndarray) -> None:
    """Featurise ``state`` and fill Q of every action and its slope (arrays of a :class:`Work`)."""
    k = rbf_active(rbf, state, idx, val)
    ks[0] = k
    q_values_slopes(lr, rbf.block, rbf.n_state, rbf.bias, cfg.n_actions, idx, val, k, q, slope)


@kernel(inline="always")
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
        # offset 0 as a run-time int: a literal 0 would compile elig_beta a second time
        wk.betas[:] = combine.elig_beta(inf.elig, eidx, evl, ek, cfg.cs, 0 * inf.rbf_e.block)
        return
    combine.elig_betas(inf.elig, eidx, evl, ek, cfg.cs, inf.rbf_e.block, cfg.n_actions,
                       wk.betas)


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


@kernel(inline="always")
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
    _learn_ready(cfg, md, fb, t_now, cfg.n_actions < 0)  # False, not a literal (docs/engine.md)
    index = credit_push_step(fb.buf, wk.state, action, t_now, training)
    if training and cfg.hhat_kind == hhat.LINEAR:  # keep the step's features for its sample
        slot = index % fb.step_k.shape[0]
        hidx, hval, hk = _h_features(cfg, wk)
        for m in range(hk):
            fb.step_idx[slot, m] = hidx[m]
            fb.step_val[slot, m] = hval[m]
        fb.step_k[slot] = hk


@kernel(inline="always")
def _trainer_step(fb: Feedback, wk: Work, action: int, next_state: np.ndarray,
                  rng: np.random.Generator, episode: int, step: int) -> int:
    """After the env step of a training step: the trainer judges it (events queued)."""
    return trainer_emit(fb.trainer, fb.clock[0] * fb.credit.step_seconds, episode, step,
                        wk.state, action, next_state, rng, fb.queue)


@kernel(inline="always")
def _take_inbox(cfg: LoopConfig, fb: Feedback) -> int:
    """A live training step: the person's events of this step join the queue (as replayed).

    Called where a simulated trainer emits. Each event is one press; without a simulated
    trainer the person's active time grows by the step, as a replay trainer's does.
    """
    events = 0
    while True:
        has, t, h, judged = queue_pop_due_judged(fb.inbox, np.inf)
        if not has:
            break
        queue_push(fb.queue, t, h, judged)
        events += 1
    st = fb.trainer.state
    st[S_EVENTS] += events
    st[S_PRESSES] += events
    if cfg.trainer == TRAINER_NONE:
        st[S_ACTIVE] += fb.trainer.step_seconds
    return events


@kernel(inline="always")
def _influence_step(cfg: LoopConfig, inf: Influence, wk: Work, action: int,
                    training: bool) -> None:
    """Eligibility traces grow on training steps and decay on the others (§4.1)."""
    if training:
        off = 0 if cfg.elig_state_only else action * inf.rbf_e.block
        eidx, evl, ek = _elig_features(cfg, wk)
        combine.elig_train(inf.elig, eidx, evl, ek, cfg.elig_a, off)
    else:
        combine.elig_decay(inf.elig, cfg.elig_step_decay)


# ----------------------------------------------------------------------------- one step


@kernel(inline="always")
def _mark(cfg: LoopConfig, rbf: RBF, lr: Learner, action: int, idx: np.ndarray,
          val: np.ndarray, k: int) -> None:
    raise_traces(lr, rbf.block, rbf.n_state, rbf.bias, action, idx, val, k, cfg.trace_mode)
    if cfg.zero_other_traces:
        zero_other_traces(lr, rbf.block, rbf.n_state, cfg.n_actions, action, idx, k)


@kernel(inline="always")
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
def _begin(cfg: LoopConfig, tech: int, rbf: RBF, lr: Learner, md: Model, inf: Influence,
           cur: Work, epsilon: float, beta_ep: float, rng_env: np.random.Generator,
           rng_agent: np.random.Generator) -> Progress:
    """Start an episode with technique ``tech``: reset, observe, choose the first action."""
    env_reset(cfg.task, cfg.variant, cur.state, rng_env)
    _observe(cfg, rbf, lr, cur.state, cur.idx, cur.val, cur.k, cur.q, cur.slope)
    if cfg.hhat_kind != hhat.NONE:
        _observe_human(cfg, md, inf, cur, beta_ep)
    no_previous = -cfg.n_actions // cfg.n_actions  # -1 as a run-time int, not a literal
    a = combine.select_action_betas(tech, cur.q, cur.h, cur.betas, epsilon, no_previous,
                                    cfg.knox_ties, rng_agent, cur.scratch)
    return Progress(action=a, reward=0.0, steps=0, feedback_events=0, beta_sum=0.0, agree=0,
                    trained=0, terminated=False, truncated=False, capped=False, done=False,
                    last_reward=0.0)


@kernel(inline="always")
def _step(cfg: LoopConfig, tech: int, rbf: RBF, lr: Learner, md: Model, fb: Feedback,
          inf: Influence, cur: Work, nxt: Work, p: Progress, epsilon: float, beta_ep: float,
          training: bool, rng_env: np.random.Generator, rng_agent: np.random.Generator,
          rng_trainer: np.random.Generator, episode: int) -> Progress:
    """One step of an episode: act ``p.action`` in ``cur``, learn, choose the next action.

    The next state and action are left in ``nxt`` (the caller swaps ``cur`` and ``nxt``
    for the next step). ``training`` says whether the trainer judges this step and Ĥ
    learns from it; ``episode`` (1-based) identifies the step for step-mode replay.
    """
    human = cfg.hhat_kind != hhat.NONE
    feedback = human and cfg.feedback
    influence = human and cfg.mode == SIMULTANEOUS
    learn = tech != combine.TAMER
    a = p.action
    q_sa = combine.td_value(tech, cur.q[a], cur.h[a], cur.betas[a])
    beta_sum = p.beta_sum + cur.betas[a]
    agree = p.agree
    if human:
        agree += _agree(cfg, cur.q, cur.h)
    # outside training only pending steps and queued rewards need the credit machinery
    if feedback and (training or fb.buf.count[0] > 0 or fb.queue.count[0] > 0):
        _human_before(cfg, md, fb, cur, a, training)
    for d in range(cur.state.shape[0]):
        nxt.state[d] = cur.state[d]
    r, terminated = env_step(cfg.task, cfg.variant, nxt.state, a, rng_env)
    events = p.feedback_events
    if feedback:
        if training and cfg.trainer != TRAINER_NONE:
            events += _trainer_step(fb, cur, a, nxt.state, rng_trainer, episode, p.steps)
        if training and cfg.live:
            events += _take_inbox(cfg, fb)
        fb.clock[0] += 1
    if influence:
        _influence_step(cfg, inf, cur, a, training)
    steps = p.steps + 1
    total = p.reward + r
    capped = (not terminated) and steps >= cfg.max_steps
    truncated = capped and not cfg.cap_terminal
    terminated = terminated or (capped and cfg.cap_terminal)
    delta = combine.shaped_reward(tech, r, cur.betas[a], cur.h[a]) - q_sa
    if learn:
        _mark(cfg, rbf, lr, a, cur.idx, cur.val, cur.k[0])
    trained = p.trained + int(training)
    if terminated:
        if learn:
            td_update(lr, cfg.alpha * delta)
        return Progress(action=a, reward=total, steps=steps, feedback_events=events,
                        beta_sum=beta_sum, agree=agree, trained=trained, terminated=True,
                        truncated=False, capped=capped, done=True, last_reward=r)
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
    return Progress(action=a2, reward=total, steps=steps, feedback_events=events,
                    beta_sum=beta_sum, agree=agree, trained=trained, terminated=False,
                    truncated=truncated, capped=capped, done=truncated, last_reward=r)


# ----------------------------------------------------------------------------- one episode


@kernel
def _episode(cfg: LoopConfig, tech: int, rbf: RBF, lr: Learner, md: Model, fb: Feedback,
             inf: Influence, cur: Work, nxt: Work, p: Progress, epsilon: float, beta_ep: float,
             training: bool, rng_env: np.random.Generator, rng_agent: np.random.Generator,
             rng_trainer: np.random.Generator, episode: int) -> Progress:
    """THE episode loop: :func:`_step` from ``p`` (:func:`_begin`'s) until the episode ends.

    A function of its own with :func:`_step` inlined, so that no call passes the run's
    structures per step (about 880 arguments once numba flattens them; docs/engine.md,
    *The step's call*).
    """
    while not p.done:
        p = _step(cfg, tech, rbf, lr, md, fb, inf, cur, nxt, p, epsilon, beta_ep, training,
                  rng_env, rng_agent, rng_trainer, episode)
        cur, nxt = nxt, cur
    return p


@kernel(inline="always")
def _in_window(cfg: LoopConfig, ep: int) -> bool:
    """Whether counted episode ``ep`` (0-based) trains: the simultaneous window (§4)."""
    return cfg.mode == SIMULTANEOUS and cfg.train_start <= ep < cfg.train_start + \
        cfg.train_episodes


@kernel(inline="always")
def _start_counted(cfg: LoopConfig, hu: Human, rs: RunState) -> None:
    """Before the first counted episode: initial epsilon and Ĥ's oracle agreement."""
    rs.epsilon[0] = cfg.epsilon
    rs.agreement[0] = _oracle_agreement(cfg, hu)
    if cfg.mode == SEQUENTIAL and cfg.train_episodes > 0:
        rs.phase1_agreement[0] = rs.agreement[0]


@kernel(inline="always")
def _begin_counted(cfg: LoopConfig, rbf: RBF, lr: Learner, hu: Human, cur: Work,
                   rs: RunState, rng_env: np.random.Generator,
                   rng_agent: np.random.Generator, ep: int) -> Progress:
    """Start counted episode ``ep`` (0-based): its beta, the diagnostics' baseline, reset."""
    rs.beta[0] = combine.sequential_beta(cfg.technique, cfg.beta0, cfg.beta_decay, ep)
    _diagnostics_start(hu.feedback, rs)
    return _begin(cfg, cfg.technique, rbf, lr, hu.model, hu.influence, cur, rs.epsilon[0],
                  rs.beta[0], rng_env, rng_agent)


@kernel(inline="always")
def _end_counted(cfg: LoopConfig, lr: Learner, hu: Human, rec: Records, rs: RunState,
                 ep: int, p: Progress) -> None:
    """After counted episode ``ep``: fold traces, decay eligibility, write its records."""
    fold(lr, not cfg.keep_traces)
    if cfg.mode == SIMULTANEOUS:
        combine.elig_decay(hu.influence.elig, cfg.elig_episode_decay)
    if p.trained > 0:  # Ĥ changes only while training is on
        rs.agreement[0] = _oracle_agreement(cfg, hu)
    _record(rec, ep, p, cfg.hhat_kind != hhat.NONE)
    _record_diagnostics(rec, ep, hu.feedback, rs)
    _record_phase1(rec, ep, rs)
    rs.epsilon[0] *= cfg.epsilon_decay


@kernel(inline="always")
def _begin_phase1(cfg: LoopConfig, rbf: RBF, lr: Learner, hu: Human, cur: Work,
                  rs: RunState, rng_train: np.random.Generator, first: bool) -> Progress:
    """Start a sequential phase-1 episode: TAMER only, greedy, the training stream (§3)."""
    if first:  # the phase's diagnostics start from here
        _diagnostics_start(hu.feedback, rs)
    return _begin(cfg, combine.TAMER, rbf, lr, hu.model, hu.influence, cur, 0.0, 0.0,
                  rng_train, rng_train)


@kernel(inline="always")
def _end_phase1_episode(rs: RunState, p: Progress) -> None:
    """Add a finished phase-1 episode to the phase's totals."""
    rs.phase1_steps[0] += p.steps
    rs.phase1_events[0] += p.feedback_events


@kernel(inline="always")
def _end_phase1(cfg: LoopConfig, hu: Human, rs: RunState) -> None:
    """After phase 1: learn every pending step, drop undelivered rewards; Ĥ is then frozen.

    The phase's presses, active seconds and credit accuracy go to ``rs``.
    """
    fb = hu.feedback
    if cfg.feedback:
        _learn_ready(cfg, hu.model, fb, 0.0, cfg.n_actions > 0)  # True, not a literal
        queue_clear(fb.queue)
    _, presses, active = trainer_counts(fb.trainer)
    rs.phase1_presses[0] = presses - rs.presses[0]
    rs.phase1_active[0] = active - rs.active[0]
    n = fb.credit_log[1]
    rs.phase1_credit[0] = fb.credit_log[0] / n if n > 0 else np.nan


# ----------------------------------------------------------------------------- the run


@kernel(inline="always")
def _train_phase(cfg: LoopConfig, rbf: RBF, lr: Learner, hu: Human, cur: Work, nxt: Work,
                 rs: RunState, rng_train: np.random.Generator,
                 rng_trainer: np.random.Generator) -> None:
    """Sequential phase 1: the trainer trains a TAMER-only agent; not counted (§3)."""
    for ep in range(cfg.train_episodes):
        p = _begin_phase1(cfg, rbf, lr, hu, cur, rs, rng_train, ep == 0)
        p = _episode(cfg, combine.TAMER, rbf, lr, hu.model, hu.feedback, hu.influence, cur,
                     nxt, p, 0.0, 0.0, cfg.train_episodes > 0, rng_train, rng_train, rng_trainer,
                     ep + 1)  # training on: a run-time True (a literal compiles _episode twice)
        _end_phase1_episode(rs, p)
    _end_phase1(cfg, hu, rs)


@kernel
def _run_episodes(cfg: LoopConfig, rbf: RBF, lr: Learner, hu: Human, cur: Work, nxt: Work,
                  rec: Records, rs: RunState, rng_env: np.random.Generator,
                  rng_agent: np.random.Generator, rng_trainer: np.random.Generator,
                  rng_train: np.random.Generator) -> None:
    """All episodes of a run, compiled; fills ``rec``."""
    if cfg.mode == SEQUENTIAL:
        _train_phase(cfg, rbf, lr, hu, cur, nxt, rs, rng_train, rng_trainer)
    _start_counted(cfg, hu, rs)
    for ep in range(cfg.episodes):
        p = _begin_counted(cfg, rbf, lr, hu, cur, rs, rng_env, rng_agent, ep)
        p = _episode(cfg, cfg.technique, rbf, lr, hu.model, hu.feedback, hu.influence, cur,
                     nxt, p, rs.epsilon[0], rs.beta[0], _in_window(cfg, ep), rng_env,
                     rng_agent, rng_trainer, ep + 1)
        _end_counted(cfg, lr, hu, rec, rs, ep, p)


@kernel(inline="always")
def _record(rec: Records, ep: int, p: Progress, has_hhat: bool) -> None:
    rec.reward[ep] = p.reward
    rec.steps[ep] = p.steps
    rec.terminated[ep] = p.terminated
    rec.truncated[ep] = p.truncated
    rec.capped[ep] = p.capped
    rec.feedback_events[ep] = p.feedback_events
    rec.training[ep] = p.trained > 0
    rec.mean_beta[ep] = p.beta_sum / p.steps
    rec.agreement[ep] = p.agree / p.steps if has_hhat else np.nan


@kernel(inline="always")
def _diagnostics_start(fb: Feedback, rs: RunState) -> None:
    """Trainer totals at an episode's start; the credit log restarts."""
    fb.credit_log[:] = 0.0
    _, presses, active = trainer_counts(fb.trainer)
    rs.presses[0] = presses
    rs.active[0] = active


@kernel(inline="always")
def _record_diagnostics(rec: Records, ep: int, fb: Feedback, rs: RunState) -> None:
    """Presses, active seconds, credit accuracy and oracle agreement of episode ``ep``."""
    _, presses, active = trainer_counts(fb.trainer)
    rec.presses[ep] = presses - rs.presses[0]
    rec.active_seconds[ep] = active - rs.active[0]
    n = fb.credit_log[1]
    rec.credit_accuracy[ep] = fb.credit_log[0] / n if n > 0 else np.nan
    rec.oracle_agreement[ep] = rs.agreement[0]


@kernel(inline="always")
def _record_phase1(rec: Records, ep: int, rs: RunState) -> None:
    """The run's sequential phase-1 diagnostics, on the row of episode ``ep``."""
    rec.phase1_steps[ep] = rs.phase1_steps[0]
    rec.phase1_feedback_events[ep] = rs.phase1_events[0]
    rec.phase1_presses[ep] = rs.phase1_presses[0]
    rec.phase1_active_seconds[ep] = rs.phase1_active[0]
    rec.phase1_credit_accuracy[ep] = rs.phase1_credit[0]
    rec.phase1_oracle_agreement[ep] = rs.phase1_agreement[0]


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


def _same_grid(spec: RunSpec, n: int, rel_width: float, normalise: str) -> bool:
    s = spec.sarsa
    return (n, rel_width, normalise) == (s.rbf_per_dim, s.rel_width, s.normalise)


def _loop_config(spec: RunSpec, live: bool = False) -> LoopConfig:
    s, el = spec.sarsa, spec.eligibility
    mode = {"replacing": REPLACING, "accumulating": ACCUMULATING}
    if s.traces not in mode:
        raise ValueError(f"sarsa.traces: {s.traces!r}; allowed: replacing, accumulating")
    if spec.mode not in MODES:
        raise ValueError(f"mode: {spec.mode!r}; allowed: {', '.join(MODES)}")
    kind = hhat.KIND_CODES[spec.hhat.kind] if uses_hhat(spec) else hhat.NONE
    learnable = kind in (hhat.LINEAR, hhat.KNN)
    trainer = trainer_preset(spec.trainer.preset)[0] if learnable else TRAINER_NONE
    sim = spec.mode == "simultaneous"
    f = float
    return LoopConfig(
        task=TASK_CODES[spec.task], variant=VARIANT_CODES[spec.variant],
        n_actions=task_info(spec.task).n_actions, episodes=int(spec.episodes),
        max_steps=int(spec.max_steps), cap_terminal=bool(spec.cap_terminal),
        alpha=f(s.alpha), gamma=f(s.gamma), epsilon=f(s.epsilon),
        epsilon_decay=f(s.epsilon_decay), trace_mode=mode[s.traces],
        zero_other_traces=s.traces == "replacing" and bool(s.zero_other_traces),
        keep_traces=bool(s.knox), knox_ties=bool(s.knox),
        technique=combine.TECHNIQUE_CODES[spec.technique],
        mode=SIMULTANEOUS if sim else SEQUENTIAL, hhat_kind=kind, hhat_lr=f(spec.hhat.lr),
        beta0=f(spec.beta), beta_decay=f(spec.beta_decay), cs=f(spec.cs),
        train_start=int(spec.train_start) - 1,
        train_episodes=int(spec.train_episodes) if (sim or has_phase1(spec)) else 0,
        trainer=trainer, feedback=learnable and (trainer != TRAINER_NONE or live), live=live,
        elig_a=f(el.a), elig_step_decay=f(el.step_decay),
        elig_episode_decay=f(el.episode_decay),
        elig_state_only=spec.technique == "control_sharing",
        h_shares_q_features=_same_grid(spec, spec.hhat.rbf_per_dim, spec.hhat.rel_width,
                                       spec.hhat.normalise),
        e_shares_q_features=_same_grid(spec, el.rbf_per_dim, el.rel_width, el.normalise),
    )


def _make_work(spec: RunSpec, rbf: RBF, rbf_h: RBF, rbf_e: RBF, n_actions: int) -> Work:
    dim = task_info(spec.task).obs_dim
    m = max(rbf.max_active, rbf_h.max_active, rbf_e.max_active)

    def feats() -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(m, np.int64), np.zeros(m)

    (idx, val), (h_idx, h_val), (e_idx, e_val) = feats(), feats(), feats()
    return Work(state=np.zeros(dim), idx=idx, val=val, h_idx=h_idx, h_val=h_val, e_idx=e_idx,
                e_val=e_val, k=np.zeros(3, np.int64), q=np.zeros(n_actions),
                h=np.zeros(n_actions), betas=np.zeros(n_actions), scratch=np.zeros(n_actions),
                slope=np.zeros(n_actions))


def _make_records(n: int) -> Records:
    def i() -> np.ndarray:
        return np.zeros(n, np.int64)

    def b() -> np.ndarray:
        return np.zeros(n, np.bool_)

    def f() -> np.ndarray:
        return np.zeros(n)

    return Records(episode=np.arange(1, n + 1, dtype=np.int64), reward=f(), steps=i(),
                   terminated=b(), truncated=b(), capped=b(), feedback_events=i(),
                   training=b(), mean_beta=f(), agreement=f(), presses=i(),
                   active_seconds=f(), credit_accuracy=f(), oracle_agreement=f(),
                   phase1_steps=i(), phase1_feedback_events=i(), phase1_presses=i(),
                   phase1_active_seconds=f(), phase1_credit_accuracy=f(),
                   phase1_oracle_agreement=f())


def _make_run_state() -> RunState:
    def i() -> np.ndarray:
        return np.zeros(1, np.int64)

    nan = np.full(1, np.nan)
    return RunState(epsilon=np.zeros(1), beta=np.zeros(1), agreement=np.zeros(1),
                    presses=i(), active=np.zeros(1), phase1_steps=i(), phase1_events=i(),
                    phase1_presses=i(), phase1_active=np.zeros(1), phase1_credit=nan.copy(),
                    phase1_agreement=nan.copy())


def _hhat_weights(spec: RunSpec, rbf_h: RBF, n_actions: int) -> np.ndarray:
    if uses_hhat(spec) and spec.hhat.kind == "fixed":
        return hhat.load_weights(spec.hhat.path, n_actions * rbf_h.block)
    return hhat.make_linear(rbf_h, n_actions, spec.hhat.init_weight)


def _knn_capacity(cfg: LoopConfig, live: bool) -> int:
    """Most samples per action a k-NN Ĥ can receive: every step a run may train on."""
    if cfg.hhat_kind != hhat.KNN:
        return 0
    episodes = cfg.train_episodes + (cfg.episodes if live else 0)
    return episodes * cfg.max_steps


def _make_human(spec: RunSpec, cfg: LoopConfig, rbf_h: RBF, rbf_e: RBF,
                live: bool = False) -> Human:
    info = task_info(spec.task)
    preset = spec.trainer.preset if cfg.trainer != TRAINER_NONE else "none"
    trainer = make_trainer(replace(spec.trainer, preset=preset), spec.task, spec.variant,
                           step_seconds=spec.credit.step_seconds, oracle_dir=ORACLE_DIR,
                           seed=child_seed(spec, "knowledge"), sarsa_q=sarsa_q_table)
    credit = make_credit_model(spec.credit)
    sample, ref = _agreement_sample(spec.task, spec.variant) if uses_hhat(spec) else _NO_SAMPLE
    e_size = rbf_e.n_state if cfg.elig_state_only else cfg.n_actions * rbf_e.block
    model = Model(rbf_h=rbf_h, w_h=_hhat_weights(spec, rbf_h, cfg.n_actions),
                  knn=hhat.make_knn(cfg.n_actions, info.low, info.high,
                                    _knn_capacity(cfg, live), k=spec.hhat.k))
    buf = make_credit_buffer(credit, info.obs_dim)
    slots = buf.t_start.shape[0]
    m = rbf_h.max_active if cfg.hhat_kind == hhat.LINEAR else 1  # Ĥ features per pending step
    feedback = Feedback(trainer=trainer, queue=make_queue(256), credit=credit, buf=buf,
                        sample_state=np.zeros(info.obs_dim),
                        step_idx=np.zeros((slots, m), np.int64), step_val=np.zeros((slots, m)),
                        step_k=np.zeros(slots, np.int64), clock=np.zeros(1, np.int64),
                        credit_log=np.zeros(2), inbox=make_queue(INBOX if live else 1))
    ptr, idx, val = _sample_features(spec, sample.shape[0], cfg.hhat_kind == hhat.KNN)
    influence = Influence(rbf_e=rbf_e, elig=combine.make_eligibility(e_size))
    return Human(model=model, feedback=feedback, influence=influence, sample=sample,
                 sample_ref=ref, sample_ptr=ptr, sample_idx=idx, sample_val=val,
                 sample_h=np.zeros(cfg.n_actions))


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


# ----------------------------------------------------------------------------- public API


@dataclass
class Engine:
    """A prepared run: every structure the compiled loop reads and writes, and where it is.

    Made by :func:`prepare`; run whole by :func:`execute`, or one step at a time by
    :func:`begin_episode` / :func:`step` (``docs/engine.md`` §Stepping a run from Python).
    The fields are the loop's own structures; read them, but change them only through
    the functions of this module.
    """

    spec: RunSpec  # resolved
    cfg: LoopConfig
    rbf: RBF  # Q's feature grid
    learner: Learner
    human: Human
    cur: Work
    nxt: Work
    records: Records
    state: RunState
    rng_env: np.random.Generator
    rng_agent: np.random.Generator
    rng_trainer: np.random.Generator
    rng_train: np.random.Generator
    live: bool = False
    #: Sequential phase-1 episodes still to run (stepping only; ``execute`` runs them all).
    phase1_left: int = 0
    #: Counted episodes finished (stepping only).
    episode: int = 0
    #: The current episode's progress (``None`` between episodes).
    progress: Progress | None = None
    #: The current episode is a sequential phase-1 episode.
    in_phase1: bool = False
    executed: bool = False
    stepped: bool = False
    #: A live session's training control from its replay log (``load_schedule``'s rows
    #: ``[step, on, time, wall_time]``; ``None`` without one). With one, every step trains
    #: as :func:`default_training` says and :func:`execute` steps the run from Python.
    schedule: np.ndarray | None = None
    #: Steps taken so far, over every episode (phase 1 included): the control's step index.
    steps_taken: int = 0


def prepare(spec: RunSpec, *, live: bool = False) -> Engine:
    """Resolve ``spec`` and build every structure of its run (nothing is executed yet).

    ``live = True`` prepares the run for :func:`step` with reward events pushed from
    Python (:func:`push_reward`): credit assignment runs even without a simulated trainer,
    and a k-NN Ĥ has room for a sample from every step. The spec's rules are not checked
    here (``validate`` checks study files; call :meth:`~tamerbench.spec.RunSpec.check` on a
    spec built by hand): a benchmark may run a training window longer than its episodes.
    """
    spec = resolve(spec)
    cfg = _loop_config(spec, live)
    rbf = q_grid(spec)
    rbf_h = _grid(spec, spec.hhat.rbf_per_dim, spec.hhat.rel_width, HHAT_BIAS,
                  spec.hhat.normalise)
    rbf_e = _grid(spec, spec.eligibility.rbf_per_dim, spec.eligibility.rel_width, 0.0,
                  spec.eligibility.normalise)
    lr = make_learner(initial_weights(spec, rbf, cfg.n_actions), cfg.gamma * spec.sarsa.lam)
    hu = _make_human(spec, cfg, rbf_h, rbf_e, live)
    cur, nxt = (_make_work(spec, rbf, rbf_h, rbf_e, cfg.n_actions) for _ in range(2))
    g = generators(spec)
    replayed = cfg.trainer != TRAINER_NONE and spec.trainer.preset == "replay"
    return Engine(spec=spec, cfg=cfg, rbf=rbf, learner=lr, human=hu, cur=cur, nxt=nxt,
                  records=_make_records(spec.episodes), state=_make_run_state(),
                  rng_env=g["env"], rng_agent=g["agent"], rng_trainer=g["trainer"],
                  rng_train=g["train"], live=live,
                  phase1_left=cfg.train_episodes if cfg.mode == SEQUENTIAL else 0,
                  schedule=load_schedule(spec.trainer.log) if replayed else None)


def _claim(engine: Engine) -> None:
    if engine.executed or engine.stepped:
        raise RuntimeError("execute: this Engine has already run; prepare a new one")
    engine.executed = True


def execute(engine: Engine) -> Records:
    """Run every episode of a fresh :class:`Engine` in compiled code; return its records.

    A run with a training control (:attr:`Engine.schedule`, a live session's log) is
    stepped from Python instead (:func:`_execute_stepped`): the compiled loop's training
    flag is per episode, the control's per step.
    """
    if engine.schedule is not None:
        return _execute_stepped(engine)
    _claim(engine)
    e = engine
    _run_episodes(e.cfg, e.rbf, e.learner, e.human, e.cur, e.nxt, e.records, e.state,
                  e.rng_env, e.rng_agent, e.rng_trainer, e.rng_train)
    e.episode = e.cfg.episodes
    e.phase1_left = 0
    return e.records


def _execute_stepped(engine: Engine) -> Records:
    """Every episode by :func:`begin_episode` / :func:`step` (the compiled loop's own step).

    Each step trains as :func:`default_training` says, so the records are those of the
    live session whose log holds the control.
    """
    e = engine
    if e.executed or e.stepped:
        raise RuntimeError("execute: this Engine has already run; prepare a new one")
    while e.phase1_left > 0 or e.episode < e.cfg.episodes:
        begin_episode(e)
        while e.progress is not None:
            step(e)
    e.executed = True
    return e.records


def weights(engine: Engine) -> np.ndarray:
    """Q's current weight vector (a copy), on the grid ``engine.rbf``."""
    return sarsa.weights(engine.learner)


def hhat_weights(engine: Engine) -> np.ndarray:
    """Ĥ's linear weights (a copy; meaningful for a linear or fixed Ĥ)."""
    return engine.human.model.w_h.copy()


def records_dict(records: Records) -> dict[str, np.ndarray]:
    """The records as a dict of arrays named by :data:`RECORD_FIELDS`."""
    return records._asdict()


def run(spec: RunSpec) -> dict[str, np.ndarray]:
    """Execute one run; return per-episode arrays named by :data:`RECORD_FIELDS`."""
    return records_dict(execute(prepare(spec)))


def sarsa_q_table(task: str, variant: str, episodes: int, seed: int,
                  points: np.ndarray) -> np.ndarray:
    """Q at every row of ``points`` of the task's default SARSA(λ) after ``episodes`` episodes.

    The learner behind a trainer's partial knowledge (``trainer.knowledge = "partial"``):
    the run setup hands this function to :func:`tamerbench.trainers.build.make_trainer`.
    """
    engine = prepare(RunSpec(task=task, variant=variant, technique="sarsa",
                             episodes=int(episodes), seed=int(seed)))
    execute(engine)
    return linear_q_table(engine.rbf, weights(engine), engine.cfg.n_actions, points)


def linear_q_table(rbf: RBF, w: np.ndarray, n_actions: int, points: np.ndarray) -> np.ndarray:
    """Q of linear weights ``w`` on RBF state-action features at every row of ``points``."""
    return _q_table(rbf, make_learner(w, 0.0), n_actions, np.ascontiguousarray(points))


@runtime  # allocates; called from Python
def _q_table(rbf: RBF, lr: Learner, n_actions: int, points: np.ndarray) -> np.ndarray:
    idx = np.zeros(rbf.max_active, np.int64)
    val = np.zeros(rbf.max_active)
    out = np.zeros((points.shape[0], n_actions))
    for i in range(points.shape[0]):
        k = rbf_active(rbf, points[i], idx, val)
        q_values(lr, rbf.block, rbf.n_state, rbf.bias, n_actions, idx, val, k, out[i])
    return out


def loop_cached() -> bool:
    """Whether numba's cache holds the run loop for this source (a run loads, not compiles)."""
    return cached_from_python(_run_episodes)


def warm_cache(specs: Iterable[RunSpec]) -> int:
    """Compile (or load from numba's disk cache) what ``specs`` run; returns runs made.

    Runs a one-episode copy (at most one training episode) of one spec per distinct shape
    (task, variant, technique family, mode, Ĥ kind, trainer preset, credit density): the
    loop itself is one specialisation for every run, but the code called from Python around
    it (oracles, partial knowledge, delay densities, the k-NN model) depends on the shape.
    The execution driver calls it before dispatching, so Ray workers load the cache instead
    of all compiling the same kernels at once.
    """
    shapes: dict[tuple, RunSpec] = {}
    for spec in specs:
        key = (spec.task, spec.variant, spec.technique == "sarsa", spec.mode, spec.hhat.kind,
               spec.trainer.preset, spec.trainer.knowledge, spec.credit.density)
        shapes.setdefault(key, spec)
    for spec in shapes.values():
        run(replace(spec, episodes=1, train_episodes=min(spec.train_episodes, 1)))
    return len(shapes)


# ----------------------------------------------------------------------------- stepping


class StepInfo(NamedTuple):
    """What one :func:`step` did (copies; the engine's buffers move on)."""

    episode: int  # 1-based; phase-1 episodes count separately (``phase1``)
    phase1: bool  # a sequential phase-1 (TAMER-only training) episode
    step: int  # 0-based step within the episode
    t: float  # simulated time at the step's start (seconds)
    state: np.ndarray  # the state acted in
    action: int
    reward: float  # the environment's reward
    terminated: bool
    truncated: bool
    done: bool
    training: bool
    beta: float  # beta of the chosen action (0 for SARSA and TAMER)
    q: np.ndarray  # Q of every action at ``state``
    h: np.ndarray  # Ĥ of every action at ``state`` (zeros without Ĥ)
    greedy_q: int  # argmax Q (first index on ties)
    by_hhat: bool  # the chosen action is not argmax Q (Ĥ or exploration chose it)
    records: dict[str, float] | None  # the finished counted episode's records (at its end)


def sim_time(engine: Engine) -> float:
    """The simulated clock (seconds): steps taken with the credit machinery on x step length."""
    return float(engine.human.feedback.clock[0]) * engine.spec.credit.step_seconds


def default_training(engine: Engine) -> bool:
    """Training of the coming step by the spec and the session log's training control.

    The spec trains phase 1 and the simultaneous window (per episode); a session log's
    control (:attr:`Engine.schedule`, :func:`training_control`) can switch it off per step.
    """
    if not training_control(engine):
        return False
    if engine.phase1_left > 0 or engine.in_phase1:
        return True
    return bool(_in_window(engine.cfg, engine.episode))


def training_control(engine: Engine) -> bool:
    """The session log's training control at the coming step (on without a log's control).

    The last training row at or before :attr:`Engine.steps_taken` decides; before the
    first row the control is on.
    """
    s = engine.schedule
    if s is None:
        return True
    i = int(np.searchsorted(s[:, 0], engine.steps_taken, side="right")) - 1
    return i < 0 or bool(s[i, 1])


def begin_episode(engine: Engine) -> None:
    """Start the next episode (sequential phase 1 first, then the counted ones)."""
    e = engine
    if e.executed:
        raise RuntimeError("begin_episode: this Engine was executed; prepare a new one")
    if e.progress is not None:
        raise RuntimeError("begin_episode: the current episode has not ended")
    e.stepped = True
    hu = e.human
    if e.phase1_left > 0:
        e.in_phase1 = True
        first = e.phase1_left == e.cfg.train_episodes
        e.progress = _begin_phase1(e.cfg, e.rbf, e.learner, hu, e.cur, e.state, e.rng_train,
                                   first)
        return
    if e.episode >= e.cfg.episodes:
        raise RuntimeError(f"begin_episode: all {e.cfg.episodes} episodes have run")
    if e.episode == 0:
        _start_counted(e.cfg, hu, e.state)
    e.progress = _begin_counted(e.cfg, e.rbf, e.learner, hu, e.cur, e.state, e.rng_env,
                                e.rng_agent, e.episode)


def push_reward(engine: Engine, t: float, value: float) -> None:
    """Hand a person's reward event ``value`` at simulated time ``t`` (seconds) to the run.

    Push the events given during the coming step (``t`` within ``[sim_time(engine),
    sim_time(engine) + step_seconds)``) before calling :func:`step`. The step queues them
    where a simulated trainer emits, exactly as the replay trainer queues a time-mode log
    (delivered at ``t``, judged time unknown), and only if training is on for that step:
    otherwise they are dropped, as replay drops them. Each is one event and one press.
    """
    e = engine
    if not e.live:
        raise RuntimeError("push_reward: prepare the run with prepare(spec, live=True)")
    if not e.cfg.feedback:
        raise RuntimeError("push_reward: this run has no Ĥ that learns from rewards "
                           "(hhat.kind must be linear or knn, technique not sarsa)")
    if not np.isfinite(t) or not np.isfinite(value):
        raise ValueError(f"push_reward: time and value must be finite, got {t!r}, {value!r}")
    inbox = e.human.feedback.inbox
    if inbox.count[0] >= inbox.t.shape[0]:
        raise ValueError(f"push_reward: more than {INBOX} events in one step")
    queue_push(inbox, float(t), float(value), np.nan)


def step(engine: Engine, training: bool | None = None) -> StepInfo:
    """Take one step of the current episode (:func:`_step`, the compiled loop's own).

    ``training`` switches training on or off for this step (``None``: the spec's schedule,
    :func:`default_training`). At the episode's end the counted episode's records are
    written (as :func:`execute` writes them) and returned in :attr:`StepInfo.records`.
    """
    e = engine
    if e.progress is None:
        raise RuntimeError("step: no episode is running (begin_episode first)")
    train = default_training(e) if training is None else bool(training)
    p, cfg, hu, cur = e.progress, e.cfg, e.human, e.cur
    if e.in_phase1:
        tech, eps, beta, rng_env, rng_agent = combine.TAMER, 0.0, 0.0, e.rng_train, e.rng_train
        episode = cfg.train_episodes - e.phase1_left + 1
    else:
        tech, eps, beta = cfg.technique, float(e.state.epsilon[0]), float(e.state.beta[0])
        rng_env, rng_agent, episode = e.rng_env, e.rng_agent, e.episode + 1
    t, a = sim_time(e), int(p.action)
    state, q, h = cur.state.copy(), cur.q.copy(), cur.h.copy()
    chosen_beta = float(cur.betas[a])
    p = _step(cfg, tech, e.rbf, e.learner, hu.model, hu.feedback, hu.influence, cur, e.nxt,
              p, eps, beta, train, rng_env, rng_agent, e.rng_trainer, episode)
    queue_clear(hu.feedback.inbox)  # events of an untrained step are dropped
    e.cur, e.nxt = e.nxt, e.cur
    e.progress = p
    e.steps_taken += 1
    greedy = int(np.argmax(q))
    phase1 = e.in_phase1
    rec = _end_episode(e, p) if p.done else None
    return StepInfo(episode=episode, phase1=phase1, step=int(p.steps) - 1, t=t,
                    state=state, action=a, reward=float(p.last_reward),
                    terminated=bool(p.terminated), truncated=bool(p.truncated),
                    done=bool(p.done), training=train, beta=chosen_beta, q=q, h=h,
                    greedy_q=greedy, by_hhat=a != greedy, records=rec)


def _end_episode(e: Engine, p: Progress) -> dict[str, float] | None:
    """Close the finished episode as the compiled loop does; the counted one's records."""
    e.progress = None
    if e.in_phase1:
        e.in_phase1 = False
        e.phase1_left -= 1
        _end_phase1_episode(e.state, p)
        if e.phase1_left == 0:
            _end_phase1(e.cfg, e.human, e.state)
        return None
    ep = e.episode
    _end_counted(e.cfg, e.learner, e.human, e.records, e.state, ep, p)
    e.episode += 1
    return {name: getattr(e.records, name)[ep].item() for name in RECORD_FIELDS}
