"""Linear SARSA(lambda) on sparse RBF features (Sutton & Barto; paper §2.1).

Update per transition (s, a, r, s', a'): raise the traces of (s, a)'s features, then
``delta = r + gamma * Q'(s', a') - Q'(s, a)`` (no bootstrap when s' is terminal),
``w += alpha * delta * e`` and ``e *= gamma * lambda``. ``Q'`` is Q, or Q + beta*H-hat
under Q augmentation (paper §3.1). Replacing traces set ``e = max(e, phi)``,
accumulating traces ``e += phi``.

Exact traces in O(active features) per step. Between two raises a trace decays
geometrically, so every trace is ``e_j(t) = c_j * p_t`` with one shared factor
``p_t = (gamma*lambda)**(t - t0)``. The weights are stored as ``w_j = u_j + c_j * S``
with ``S = sum_t alpha * delta_t * p_t``: a TD update of *all* weights is the scalar
``S += alpha * delta * p_t``; raising a trace changes ``c_j`` and compensates ``u_j``
so ``w_j`` is unchanged. When ``p_t`` falls below ``RENORM_AT`` (every ~50 steps for
gamma*lambda = 0.84) the state is folded back (``u = w, c *= p, S = 0, p = 1``), an
O(weights) pass that keeps the rounding error near 1e-12 relative. No trace is ever
truncated: the result equals dense traces up to rounding.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tamerbench.base.jit import kernel, runtime, unsigned

REPLACING = 0
ACCUMULATING = 1
#: Fold the lazy representation back into plain weights once p_t drops below this.
RENORM_AT = 1e-4


class Learner(NamedTuple):
    """Linear action values with lazily applied eligibility traces.

    Attributes:
        u: Per-weight offset; the weight is ``u + c * S``.
        c: Per-weight trace coefficient; the trace is ``c * p``.
        scalars: ``[S, p, decay]`` with decay = gamma * lambda.
    """

    u: np.ndarray
    c: np.ndarray
    scalars: np.ndarray


def make_learner(w0: np.ndarray, decay: float) -> Learner:
    """A learner starting from weights ``w0`` with no traces; ``decay = gamma * lambda``."""
    return Learner(np.array(w0, dtype=np.float64), np.zeros(w0.shape[0]),
                   np.array([0.0, 1.0, decay]))


def weights(lr: Learner) -> np.ndarray:
    """The current weight vector (a copy)."""
    return lr.u + lr.c * lr.scalars[0]


@kernel
def fold(lr: Learner, clear: bool) -> None:
    """Fold the lazy state into ``u``; with ``clear`` also remove every trace."""
    s, p = lr.scalars[0], lr.scalars[1]
    for j in range(lr.u.shape[0]):
        lr.u[j] += lr.c[j] * s
        lr.c[j] = 0.0 if clear else lr.c[j] * p
    lr.scalars[0] = 0.0
    lr.scalars[1] = 1.0


@kernel
def q_parts(lr: Learner, block: int, n_state: int, bias: float, action: int,
            idx: np.ndarray, val: np.ndarray, k: int) -> tuple[float, float]:
    """``(U, C)`` with ``Q(s, action) = U + C * S``: the feature dot products of ``u`` and ``c``.

    Summed in feature order, then the bias term: the same bits as :func:`q_values_slopes`.
    """
    u, c = lr.u, lr.c
    off = unsigned(action * block)
    su = sc = 0.0
    for m in range(k):
        j = off + unsigned(idx[m])
        su += u[j] * val[m]
        sc += c[j] * val[m]
    jb = action * block + n_state
    return su + u[jb] * bias, sc + c[jb] * bias


@kernel
def q_value(lr: Learner, block: int, n_state: int, bias: float, action: int,
            idx: np.ndarray, val: np.ndarray, k: int) -> float:
    """Q(s, action) at the featurised state."""
    big_u, big_c = q_parts(lr, block, n_state, bias, action, idx, val, k)
    return big_u + big_c * lr.scalars[0]


@kernel
def q_values(lr: Learner, block: int, n_state: int, bias: float, n_actions: int,
             idx: np.ndarray, val: np.ndarray, k: int, out: np.ndarray) -> None:
    """Write Q(s, a) for every action at the featurised state into ``out``."""
    for a in range(n_actions):
        out[a] = q_value(lr, block, n_state, bias, a, idx, val, k)


@kernel
def q_values_slopes(lr: Learner, block: int, n_state: int, bias: float, n_actions: int,
                    idx: np.ndarray, val: np.ndarray, k: int, out: np.ndarray,
                    slope: np.ndarray) -> None:
    """As :func:`q_values`, and write each action's ``C`` (:func:`q_parts`) into ``slope``.

    A TD update changes only ``S``, so afterwards Q(s, a) is ``out[a] + slope[a] * dS``
    (:func:`td_update` returns dS): no second pass over the features. Two or three
    actions share one pass over the features, with independent sums.
    """
    u, c, s = lr.u, lr.c, lr.scalars[0]
    if not 2 <= n_actions <= 3:
        for a in range(n_actions):
            _store(out, slope, a, q_parts(lr, block, n_state, bias, a, idx, val, k), s)
        return
    three = n_actions == 3  # loop-invariant: the compiler makes one loop per case
    o1, o2 = unsigned(block), unsigned(2 * block)
    u0 = u1 = u2 = c0 = c1 = c2 = 0.0
    for m in range(k):
        j, v = unsigned(idx[m]), val[m]  # unsigned: no check for negative indices
        u0 += u[j] * v
        c0 += c[j] * v
        u1 += u[o1 + j] * v
        c1 += c[o1 + j] * v
        if three:
            u2 += u[o2 + j] * v
            c2 += c[o2 + j] * v
    b1, b2 = block + n_state, 2 * block + n_state
    _store(out, slope, 0, (u0 + u[n_state] * bias, c0 + c[n_state] * bias), s)
    _store(out, slope, 1, (u1 + u[b1] * bias, c1 + c[b1] * bias), s)
    if three:
        _store(out, slope, 2, (u2 + u[b2] * bias, c2 + c[b2] * bias), s)


@kernel(inline="always")
def _store(out: np.ndarray, slope: np.ndarray, a: int, parts: tuple[float, float],
           s: float) -> None:
    out[a] = parts[0] + parts[1] * s
    slope[a] = parts[1]


@kernel
def raise_traces(lr: Learner, block: int, n_state: int, bias: float, action: int,
                 idx: np.ndarray, val: np.ndarray, k: int, mode: int) -> None:
    """Raise the traces of (s, action)'s active features and its bias feature."""
    u, c, s, p = lr.u, lr.c, lr.scalars[0], lr.scalars[1]
    off = unsigned(action * block)
    inv = 1.0 / p
    accumulate = mode == ACCUMULATING
    for m in range(k):
        _raise(u, c, off + unsigned(idx[m]), val[m] * inv, s, accumulate)
    if bias != 0.0:
        _raise(u, c, off + unsigned(n_state), bias * inv, s, accumulate)


@kernel(inline="always")
def _raise(u: np.ndarray, c: np.ndarray, j: int, x: float, s: float,
           accumulate: bool) -> None:
    """Raise trace coefficient ``c[j]`` by ``x`` (replace: to at least ``x``), keeping ``w[j]``."""
    new = c[j] + x if accumulate else max(c[j], x)
    u[j] += (c[j] - new) * s
    c[j] = new


@kernel
def zero_other_traces(lr: Learner, block: int, n_state: int, n_actions: int, action: int,
                      idx: np.ndarray, k: int) -> None:
    """Zero the traces of the other actions' copies of these features (and their bias)."""
    u, c, s = lr.u, lr.c, lr.scalars[0]
    for b in range(n_actions):
        if b == action:
            continue
        for m in range(k + 1):
            j = b * block + (idx[m] if m < k else n_state)
            u[j] += c[j] * s
            c[j] = 0.0


@kernel
def td_update(lr: Learner, step: float) -> float:
    """``w += step * e`` for every weight, then ``e *= gamma * lambda``; returns dS.

    dS is the change of ``S`` (``step * p``): Q of any state-action moved by its ``C``
    times dS (:func:`q_values`).
    """
    p = lr.scalars[1]
    ds = step * p
    lr.scalars[0] += ds
    p *= lr.scalars[2]
    lr.scalars[1] = p
    if p < RENORM_AT:
        fold(lr, p == 0.0)
    return ds


@kernel
def egreedy(values: np.ndarray, epsilon: float, prev_action: int, knox_ties: bool,
            rng: np.random.Generator) -> int:
    """Epsilon-greedy choice over ``values``.

    With probability epsilon a uniformly random action; otherwise the greedy action, ties
    broken uniformly at random, or (``knox_ties``, the original code) by keeping
    ``prev_action`` when it is among the best.
    """
    n = values.shape[0]
    if epsilon > 0.0 and rng.random() < epsilon:
        return draw_int(rng, n)
    return argmax_ties(values, prev_action, knox_ties, rng)


@kernel
def argmax_ties(values: np.ndarray, prev_action: int, knox_ties: bool,
                rng: np.random.Generator) -> int:
    """Index of the largest value; ties as in :func:`egreedy`. Draws only on a tie."""
    n = values.shape[0]
    best = values[0]
    for a in range(1, n):
        if values[a] > best:
            best = values[a]
    n_best = 0 * n  # 0 as a run-time int: a literal would compile draw_int a second time
    for a in range(n):
        if values[a] == best:
            n_best += 1
    if n_best == 1:
        for a in range(n):
            if values[a] == best:
                return a
    if knox_ties and 0 <= prev_action < n and values[prev_action] == best:
        return prev_action
    pick = draw_int(rng, n_best)
    for a in range(n):
        if values[a] == best:
            if pick == 0:
                return a
            pick -= 1
    return 0


@runtime  # numba's Generator.integers needs its runtime
def draw_int(rng: np.random.Generator, n: int) -> int:
    """A uniform integer in ``[0, n)`` from ``rng`` (``rng.integers(0, n)``)."""
    return int(rng.integers(0, n))
