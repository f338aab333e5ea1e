"""Linear SARSA(lambda) on sparse RBF features (Sutton & Barto; paper §2.1).

Weights ``w`` hold one block per action (``features.RBF.block`` entries each). The
eligibility traces are stored sparsely: a dense value array plus the list of weight
indices whose trace is non-zero, so a step costs O(active traces), not O(weights).
Traces that decay below ``tol`` are dropped (treated as zero).

Update per transition (s, a, r, s', a'):
``delta = r + gamma * Q'(s', a') - Q'(s, a)`` (no bootstrap when s' is terminal), then
``w += alpha * delta * e`` and ``e *= gamma * lambda``. ``Q'`` is Q, or Q + beta*H-hat
under Q augmentation (paper §3.1); traces are set before the weight update.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

REPLACING = 0
ACCUMULATING = 1


class Traces(NamedTuple):
    """Sparse eligibility traces over ``n`` weights.

    Attributes:
        e: Trace value per weight (zero where inactive).
        idx: ``idx[:count[0]]`` are the weights with an active trace.
        pos: Position of each weight in ``idx``, or -1.
        count: One-element array holding the number of active traces.
    """

    e: np.ndarray
    idx: np.ndarray
    pos: np.ndarray
    count: np.ndarray


def make_traces(n: int) -> Traces:
    """Empty traces for ``n`` weights."""
    return Traces(np.zeros(n), np.zeros(n, np.int64), np.full(n, -1, np.int64),
                  np.zeros(1, np.int64))


@njit(cache=True)
def trace_set(tr: Traces, j: int, value: float, mode: int) -> None:
    """Raise weight ``j``'s trace: replacing ``e = max(e, value)``, accumulating ``e += value``."""
    if tr.pos[j] < 0:
        tr.pos[j] = tr.count[0]
        tr.idx[tr.count[0]] = j
        tr.count[0] += 1
        tr.e[j] = value
    elif mode == ACCUMULATING:
        tr.e[j] += value
    elif value > tr.e[j]:
        tr.e[j] = value


@njit(cache=True)
def trace_zero(tr: Traces, j: int) -> None:
    """Set weight ``j``'s trace to zero (it stays listed until the next sweep)."""
    if tr.pos[j] >= 0:
        tr.e[j] = 0.0


@njit(cache=True)
def trace_clear(tr: Traces) -> None:
    """Remove every trace (episode end)."""
    for m in range(tr.count[0]):
        j = tr.idx[m]
        tr.e[j] = 0.0
        tr.pos[j] = -1
    tr.count[0] = 0


@njit(cache=True)
def update_and_decay(w: np.ndarray, tr: Traces, step: float, decay: float, tol: float) -> None:
    """``w += step * e`` then ``e *= decay``; traces falling below ``tol`` are dropped."""
    m = 0
    while m < tr.count[0]:
        j = tr.idx[m]
        w[j] += step * tr.e[j]
        tr.e[j] *= decay
        if tr.e[j] < tol:
            tr.e[j] = 0.0
            tr.pos[j] = -1
            last = tr.count[0] - 1
            moved = tr.idx[last]
            tr.idx[m] = moved
            tr.pos[moved] = m
            tr.count[0] = last
            if moved == j:
                break
        else:
            m += 1


@njit(cache=True)
def mark_features(tr: Traces, block: int, n_state: int, n_actions: int, action: int,
                  idx: np.ndarray, val: np.ndarray, k: int, bias: float, mode: int,
                  zero_others: bool) -> None:
    """Raise the traces of (s, action)'s active features, including the bias.

    With ``zero_others`` (clean replacing traces) the same features of the other actions'
    blocks are zeroed, as Sutton & Barto suggest for replacing traces with several actions.
    """
    off = action * block
    for j in range(k):
        trace_set(tr, off + idx[j], val[j], mode)
    if bias != 0.0:
        trace_set(tr, off + n_state, bias, mode)
    if zero_others:
        for b in range(n_actions):
            if b != action:
                for j in range(k):
                    trace_zero(tr, b * block + idx[j])
                trace_zero(tr, b * block + n_state)


@njit(cache=True)
def egreedy(values: np.ndarray, epsilon: float, prev_action: int, knox_ties: bool,
            rng: np.random.Generator) -> int:
    """Epsilon-greedy choice over ``values``.

    With probability epsilon a uniformly random action; otherwise the greedy action, ties
    broken uniformly at random, or (``knox_ties``, the original code) by keeping
    ``prev_action`` when it is among the best.
    """
    n = values.shape[0]
    if epsilon > 0.0 and rng.random() < epsilon:
        return int(rng.integers(0, n))
    return argmax_ties(values, prev_action, knox_ties, rng)


@njit(cache=True)
def argmax_ties(values: np.ndarray, prev_action: int, knox_ties: bool,
                rng: np.random.Generator) -> int:
    """Index of the largest value; ties as in :func:`egreedy`. Draws only on a tie."""
    n = values.shape[0]
    best = values[0]
    for a in range(1, n):
        if values[a] > best:
            best = values[a]
    n_best = 0
    for a in range(n):
        if values[a] == best:
            n_best += 1
    if n_best == 1:
        for a in range(n):
            if values[a] == best:
                return a
    if knox_ties and 0 <= prev_action < n and values[prev_action] == best:
        return prev_action
    pick = int(rng.integers(0, n_best))
    for a in range(n):
        if values[a] == best:
            if pick == 0:
                return a
            pick -= 1
    return 0
