"""THE episode loop: one :class:`~tamerbench.spec.RunSpec` in, per-episode records out.

:func:`run` resolves every choice in Python (task, variant, technique, feature grids,
seeds), turns it into integer codes and arrays, and then executes the whole run — all
episodes — in one compiled function, :func:`_run_episodes`. Techniques, Ĥ models and
trainers plug into the single loop in :func:`_episode`; nothing has its own copy.

Random streams: the run's ``SeedSequence`` (from the study seed and replicate) spawns
independent generators for the environment, the learner's exploration, the trainer and
Ĥ, so e.g. a technique that explores differently does not shift the start states.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from tamerbench.features import RBF, make_rbf, rbf_active
from tamerbench.sarsa import (
    ACCUMULATING,
    REPLACING,
    Learner,
    egreedy,
    fold,
    make_learner,
    q_value,
    q_values,
    raise_traces,
    td_update,
    zero_other_traces,
)
from tamerbench.spec import RunSpec, resolve
from tamerbench.tasks import TASK_CODES, VARIANT_CODES, env_reset, env_step, task_info

#: Normalised feature range per task (REFERENCE.md §Features: [-1, 1] for mountain car).
FEATURE_RANGE = {"mountain_car": (-1.0, 1.0), "cart_pole": (0.0, 1.0)}

#: Per-episode record fields returned by :func:`run`, in order.
RECORD_FIELDS = (
    "episode", "reward", "steps", "terminated", "truncated", "capped",
    "feedback_events", "training", "mean_beta",
)


class LoopConfig(NamedTuple):
    """Scalar settings of the compiled loop (all choices resolved to codes)."""

    task: int
    variant: int
    n_actions: int
    episodes: int
    max_steps: int
    cap_terminal: bool
    alpha: float
    lam: float
    gamma: float
    epsilon: float
    epsilon_decay: float
    trace_mode: int
    zero_other_traces: bool
    keep_traces: bool
    knox_ties: bool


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


class Work(NamedTuple):
    """Preallocated state and feature buffers of the loop."""

    state: np.ndarray
    next_state: np.ndarray
    idx: np.ndarray
    val: np.ndarray
    idx2: np.ndarray
    val2: np.ndarray
    q: np.ndarray


def _make_records(n: int) -> Records:
    return Records(np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.bool_),
                   np.zeros(n, np.bool_), np.zeros(n, np.bool_), np.zeros(n, np.int64),
                   np.zeros(n, np.bool_), np.zeros(n))


def _make_work(dim: int, rbf: RBF, n_actions: int) -> Work:
    return Work(np.zeros(dim), np.zeros(dim), np.zeros(rbf.max_active, np.int64),
                np.zeros(rbf.max_active), np.zeros(rbf.max_active, np.int64),
                np.zeros(rbf.max_active), np.zeros(n_actions))


@njit(cache=True)
def _q(cfg: LoopConfig, rbf: RBF, lr: Learner, idx, val, k, out) -> None:
    q_values(lr, rbf.block, rbf.n_state, rbf.bias, cfg.n_actions, idx, val, k, out)


@njit(cache=True)
def _mark(cfg: LoopConfig, rbf: RBF, lr: Learner, action: int, idx, val, k) -> None:
    raise_traces(lr, rbf.block, rbf.n_state, rbf.bias, action, idx, val, k, cfg.trace_mode)
    if cfg.zero_other_traces:
        zero_other_traces(lr, rbf.block, rbf.n_state, cfg.n_actions, action, idx, k)


@njit(cache=True)
def _episode(cfg: LoopConfig, rbf: RBF, lr: Learner, wk: Work, epsilon: float,
             rng_env: np.random.Generator, rng_agent: np.random.Generator) -> tuple:
    """Run one SARSA(lambda) episode; returns (return, steps, terminated, truncated, capped)."""
    state, nxt = wk.state, wk.next_state
    idx, val, idx2, val2 = wk.idx, wk.val, wk.idx2, wk.val2
    q = wk.q
    env_reset(cfg.task, cfg.variant, state, rng_env)
    k = rbf_active(rbf, state, idx, val)
    _q(cfg, rbf, lr, idx, val, k, q)
    a = egreedy(q, epsilon, -1, cfg.knox_ties, rng_agent)
    total, steps = 0.0, 0
    while True:
        # Q(s, a) with the current weights (the last update moved them along the traces)
        q_sa = q_value(lr, rbf.block, rbf.n_state, rbf.bias, a, idx, val, k)
        nxt[:] = state
        r, terminated = env_step(cfg.task, cfg.variant, nxt, a, rng_env)
        steps += 1
        total += r
        capped = (not terminated) and steps >= cfg.max_steps
        truncated = capped and not cfg.cap_terminal
        terminated = terminated or (capped and cfg.cap_terminal)
        _mark(cfg, rbf, lr, a, idx, val, k)
        delta = r - q_sa
        if terminated:
            td_update(lr, cfg.alpha * delta)
            break
        k2 = rbf_active(rbf, nxt, idx2, val2)
        _q(cfg, rbf, lr, idx2, val2, k2, q)
        a2 = egreedy(q, epsilon, a, cfg.knox_ties, rng_agent)
        delta += cfg.gamma * q[a2]
        td_update(lr, cfg.alpha * delta)
        if truncated:
            break
        state, nxt = nxt, state
        idx, idx2 = idx2, idx
        val, val2 = val2, val
        k, a = k2, a2
    return total, steps, terminated, truncated, capped


@njit(cache=True)
def _run_episodes(cfg: LoopConfig, rbf: RBF, lr: Learner, wk: Work, rec: Records,
                  rng_env: np.random.Generator, rng_agent: np.random.Generator) -> None:
    """All episodes of a run, compiled; fills ``rec``."""
    epsilon = cfg.epsilon
    for ep in range(cfg.episodes):
        total, steps, term, trunc, capped = _episode(cfg, rbf, lr, wk, epsilon,
                                                     rng_env, rng_agent)
        fold(lr, not cfg.keep_traces)
        rec.reward[ep] = total
        rec.steps[ep] = steps
        rec.terminated[ep] = term
        rec.truncated[ep] = trunc
        rec.capped[ep] = capped
        epsilon *= cfg.epsilon_decay


def q_grid(spec: RunSpec) -> RBF:
    """The SARSA feature grid of a (resolved) spec."""
    info = task_info(spec.task)
    lo, hi = FEATURE_RANGE[spec.task]
    s = spec.sarsa
    return make_rbf(info.low, info.high, s.rbf_per_dim, s.rel_width, s.bias, lo, hi, s.cutoff)


def _loop_config(spec: RunSpec) -> LoopConfig:
    s = spec.sarsa
    mode = {"replacing": REPLACING, "accumulating": ACCUMULATING}
    if s.traces not in mode:
        raise ValueError(f"sarsa.traces: {s.traces!r}; allowed: replacing, accumulating")
    return LoopConfig(
        TASK_CODES[spec.task], VARIANT_CODES[spec.variant], task_info(spec.task).n_actions,
        spec.episodes, spec.max_steps, bool(spec.cap_terminal), s.alpha, s.lam, s.gamma,
        s.epsilon, s.epsilon_decay, mode[s.traces],
        s.traces == "replacing" and s.zero_other_traces, s.knox, s.knox,
    )


def generators(spec: RunSpec) -> dict[str, np.random.Generator]:
    """Independent generators for the run's purposes, spawned from its SeedSequence."""
    names = ("env", "agent", "trainer", "hhat")
    return {n: np.random.Generator(np.random.PCG64(s))
            for n, s in zip(names, spec.seed_sequence().spawn(len(names)), strict=True)}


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
    lr = make_learner(initial_weights(spec, rbf, cfg.n_actions), cfg.gamma * cfg.lam)
    wk = _make_work(task_info(spec.task).obs_dim, rbf, cfg.n_actions)
    rec = _make_records(spec.episodes)
    rng = generators(spec)
    _run_episodes(cfg, rbf, lr, wk, rec, rng["env"], rng["agent"])
    out = {"episode": np.arange(1, spec.episodes + 1, dtype=np.int64)}
    out.update(rec._asdict())
    return out
