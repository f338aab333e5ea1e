"""Diagnostics of a trainer's feedback, for the loop's per-episode records.

* Counters: :func:`trainer_counts` reads the running totals in the trainer's state
  (events, presses, active simulated seconds); per-episode values are the differences
  between the totals at the episode's end and its start.
* Credit accuracy: for an event delivered at ``t`` that judged the step started at
  ``t_judged``, the share of its credit that landed on that step
  (:func:`tamerbench.engine.credit.credit_share`, beside the credit model it reads).
* Greedy agreement: the share of a fixed state sample (:func:`state_sample`) on which
  argmax Ĥ equals the oracle's greedy action (:func:`oracle_actions`, :func:`agreement`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tamerbench.base.jit import kernel
from tamerbench.oracles import Oracle, oracle_q
from tamerbench.tasks import task_info
from tamerbench.trainers.core import S_ACTIVE, S_EVENTS, S_PRESSES, Trainer


@kernel
def trainer_counts(tr: Trainer) -> tuple[int, int, float]:
    """Running totals ``(events queued, presses, active simulated seconds)``."""
    st = tr.state
    return int(st[S_EVENTS]), int(st[S_PRESSES]), st[S_ACTIVE]


def state_sample(task: str, n: int, seed: int, oracle: Oracle | None = None) -> np.ndarray:
    """``n`` states drawn uniformly over the oracle's grid box (else the task's RBF box).

    The sample is fixed by ``seed`` alone (``default_rng(SeedSequence(seed))``), so every
    run of a study scores agreement on the same states. Uniform over the box, not over the
    visited region: for mountain car the box is the whole state space.
    """
    if n < 1:
        raise ValueError(f"state sample size must be positive, got {n}")
    info = task_info(task)
    low, high = (oracle.low, oracle.high) if oracle is not None else (info.low, info.high)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    return np.ascontiguousarray(rng.uniform(low, high, size=(n, low.shape[0])))


@njit(cache=True)  # allocates; called from Python
def oracle_actions(oracle: Oracle, states: np.ndarray) -> np.ndarray:
    """The greedy action (lowest index on ties) of ``oracle`` at every row of ``states``."""
    out = np.empty(states.shape[0], np.int64)
    q = np.empty(oracle.q.shape[1])
    for i in range(states.shape[0]):
        oracle_q(oracle, states[i], q)
        out[i] = np.argmax(q)
    return out


def agreement(actions: np.ndarray, reference: np.ndarray) -> float:
    """Share of states on which two greedy action arrays agree."""
    return float(np.mean(np.asarray(actions) == np.asarray(reference)))
