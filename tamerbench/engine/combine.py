"""TAMER+RL combination techniques, sequential beta annealing and the eligibility module.

Techniques (paper §3.1), each weighting H-hat by the combination parameter beta:

- ``reward_shaping``: R' = R + beta * H(s, a) of the transition's state-action
  (the original code's r + beta * H(s_prev, a_prev), docs/tamer.md);
- ``q_augmentation``: Q' = Q + beta * H, in action selection and in the TD error;
- ``action_biasing``: Q + beta * H in action selection only;
- ``control_sharing``: with probability min(beta, 1) take argmax_a H(s, a), otherwise the
  base epsilon-greedy choice on Q;
- baselines ``sarsa`` (epsilon-greedy on Q) and ``tamer`` (greedy on H).

With beta = 0 every technique other than ``tamer`` draws exactly the random numbers SARSA
draws, so runs are bit-identical to SARSA-only for the same seed.

Sequential beta (paper §3.1): beta_ep = beta0 * d**ep, constant for Q augmentation.

Eligibility module (paper §4.1): traces e over the module's features give
beta = c_s * (e . f_n) / ||f_n||_1, with e_i <- min(1, e_i + a * f_n,i) on trained steps,
e <- step_decay * e on untrained steps and e <- episode_decay * e at episode ends.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tamerbench.base.jit import kernel, runtime, unsigned
from tamerbench.engine.sarsa import argmax_ties, egreedy
from tamerbench.spec import TECHNIQUES

TECHNIQUE_CODES: dict[str, int] = {n: i for i, n in enumerate(TECHNIQUES)}
SARSA = TECHNIQUE_CODES["sarsa"]
TAMER = TECHNIQUE_CODES["tamer"]
REWARD_SHAPING = TECHNIQUE_CODES["reward_shaping"]
Q_AUGMENTATION = TECHNIQUE_CODES["q_augmentation"]
ACTION_BIASING = TECHNIQUE_CODES["action_biasing"]
CONTROL_SHARING = TECHNIQUE_CODES["control_sharing"]


# --------------------------------------------------------------------------- techniques


@kernel
def _control_sharing(q: np.ndarray, h: np.ndarray, beta: float, epsilon: float,
                     prev_action: int, knox_ties: bool, rng: np.random.Generator) -> int:
    """Take argmax H with probability min(beta, 1), else epsilon-greedy on Q (§3.1).

    The uniform is drawn only when 0 < beta < 1: beta <= 0 consumes exactly SARSA's random
    numbers and beta >= 1 always follows H.
    """
    if beta >= 1.0:
        return argmax_ties(h, prev_action, knox_ties, rng)
    if beta > 0.0 and rng.random() < beta:
        return argmax_ties(h, prev_action, knox_ties, rng)
    return egreedy(q, epsilon, prev_action, knox_ties, rng)


@runtime  # allocates the beta array
def select_action(tech: int, q: np.ndarray, h: np.ndarray, beta: float, epsilon: float,
                  prev_action: int, knox_ties: bool, rng: np.random.Generator,
                  scratch: np.ndarray) -> int:
    """Choose an action from Q values ``q`` and H-hat values ``h`` (one per action).

    sarsa, reward_shaping: epsilon-greedy on Q; q_augmentation, action_biasing:
    epsilon-greedy on Q + beta * H (written into ``scratch``, at least ``len(q)`` long);
    control_sharing: see :func:`_control_sharing`; tamer: greedy on H. Ties follow
    :func:`tamerbench.engine.sarsa.argmax_ties`. One beta for every action; the loop calls
    :func:`select_action_betas`.
    """
    betas = np.full(q.shape[0], beta)
    return select_action_betas(tech, q, h, betas, epsilon, prev_action, knox_ties, rng,
                               scratch)


@kernel
def select_action_betas(tech: int, q: np.ndarray, h: np.ndarray, betas: np.ndarray,
                        epsilon: float, prev_action: int, knox_ties: bool,
                        rng: np.random.Generator, scratch: np.ndarray) -> int:
    """As :func:`select_action` with one beta per action (the loop's entry point).

    q_augmentation and action_biasing use Q(s, a) + betas[a] * H(s, a); in simultaneous
    mode betas[a] comes from the eligibility module at (s, a) (§4.1). control_sharing uses
    the state-only ``betas[0]``; the other techniques ignore ``betas``.
    """
    if tech == TAMER:
        return argmax_ties(h, prev_action, knox_ties, rng)
    if tech == CONTROL_SHARING:
        return _control_sharing(q, h, betas[0], epsilon, prev_action, knox_ties, rng)
    if tech == Q_AUGMENTATION or tech == ACTION_BIASING:
        n = q.shape[0]
        for a in range(n):
            scratch[a] = q[a] + betas[a] * h[a]
        return egreedy(scratch[:n], epsilon, prev_action, knox_ties, rng)
    return egreedy(q, epsilon, prev_action, knox_ties, rng)


@kernel
def shaped_reward(tech: int, r: float, beta: float, h_sa: float) -> float:
    """Reward the learner sees: r + beta * H(s_prev, a_prev) under reward shaping, else r."""
    if tech == REWARD_SHAPING:
        return r + beta * h_sa
    return r


@kernel
def td_value(tech: int, q_sa: float, h_sa: float, beta: float) -> float:
    """Q'(s, a) in the TD error: Q + beta * H under Q augmentation, Q otherwise (§3.1)."""
    if tech == Q_AUGMENTATION:
        return q_sa + beta * h_sa
    return q_sa


@kernel
def sequential_beta(tech: int, beta0: float, decay: float, episode: int) -> float:
    """Sequential beta: beta0 * decay**episode, except constant beta0 for Q augmentation.

    ``episode`` counts the RL run's counted episodes from 0, so the first counted episode
    uses beta0 (the sequential training phase is not counted, paper §3.1, footnote 9).
    """
    if tech == Q_AUGMENTATION:
        return beta0
    return beta0 * decay**episode


# --------------------------------------------------------------------------- eligibility

_RENORM_BELOW = 1e-150


class Eligibility(NamedTuple):
    """Eligibility-module traces, stored as ``e = scale[0] * raw`` (paper §4.1).

    Decaying multiplies the scale, O(1); training touches only the active features. When
    the scale falls below 1e-150 it is folded into ``raw`` (O(n), rarely).

    Attributes:
        raw: Unscaled trace per module feature.
        scale: One-element array, the global factor.
    """

    raw: np.ndarray
    scale: np.ndarray


def make_eligibility(n_features: int) -> Eligibility:
    """Zero traces over ``n_features`` module features (the original code starts at 0)."""
    return Eligibility(np.zeros(n_features), np.ones(1))


@kernel
def elig_beta(el: Eligibility, idx: np.ndarray, val: np.ndarray, k: int, cs: float,
              offset: int = 0) -> float:
    """Return beta = c_s * (e . f_n) / ||f_n||_1 over the active features ``offset + idx[:k]``.

    f_n: the original code min-max normalises each feature over its *possible* values
    (RBF: min 0, max 1; the constant bias has min = max and maps to 0), so for the RBF
    values of :func:`tamerbench.engine.features.rbf_active` f_n = f on the active set and 0
    elsewhere; pass no bias. beta is invariant to rescaling f_n, so f / max(f) gives the
    same beta (but not the same trace growth in :func:`elig_train`). Returns 0 when no
    feature is active; always within [0, c_s] for c_s >= 0.
    """
    num = 0.0
    den = 0.0
    off = unsigned(offset)  # unsigned: no check for negative indices
    for j in range(k):
        f = val[j]
        num += el.raw[off + unsigned(idx[j])] * f
        den += f
    if den <= 0.0:
        return 0.0
    # every e_i = scale * raw_i is at most 1 (elig_train clamps it), so the clamp of
    # each term is only a rounding guard: clamping the mean does the same
    return cs * min(1.0, max(0.0, el.scale[0] * num / den))


@kernel
def elig_betas(el: Eligibility, idx: np.ndarray, val: np.ndarray, k: int, cs: float,
               block: int, n_actions: int, out: np.ndarray) -> None:
    """Write :func:`elig_beta` of every action ``a`` (module offset ``a * block``) into ``out``.

    Two or three actions share one pass over the features and one sum of f_n; every sum
    runs in :func:`elig_beta`'s order, so each beta is the same as its own call gives.
    """
    if not 2 <= n_actions <= 3:
        for a in range(n_actions):
            out[a] = elig_beta(el, idx, val, k, cs, a * block)
        return
    three = n_actions == 3  # loop-invariant: the compiler makes one loop per case
    o1, o2 = unsigned(block), unsigned(2 * block)
    raw = el.raw
    n0 = n1 = n2 = den = 0.0
    for j in range(k):
        f = val[j]
        i = unsigned(idx[j])  # unsigned: no check for negative indices
        n0 += raw[i] * f
        n1 += raw[o1 + i] * f
        if three:
            n2 += raw[o2 + i] * f
        den += f
    if den <= 0.0:
        for a in range(n_actions):
            out[a] = 0.0
        return
    s = el.scale[0]
    out[0] = cs * min(1.0, max(0.0, s * n0 / den))
    out[1] = cs * min(1.0, max(0.0, s * n1 / den))
    if three:
        out[2] = cs * min(1.0, max(0.0, s * n2 / den))


@kernel
def elig_train(el: Eligibility, idx: np.ndarray, val: np.ndarray, k: int, a: float,
               offset: int = 0) -> None:
    """Trained step: e_i <- min(1, e_i + a * f_n,i) on the active features (f_n as above)."""
    s = el.scale[0]
    inv = 1.0 / s
    off = unsigned(offset)  # unsigned: no check for negative indices
    for j in range(k):
        i = off + unsigned(idx[j])
        el.raw[i] = min(1.0, s * el.raw[i] + a * val[j]) * inv


@kernel
def elig_decay(el: Eligibility, factor: float) -> None:
    """Decay e <- factor * e (untrained steps: step decay; episode end: episode decay), O(1)."""
    if factor == 1.0:
        return
    if factor <= 0.0:
        el.raw[:] = 0.0
        el.scale[0] = 1.0
        return
    el.scale[0] *= factor
    if el.scale[0] < _RENORM_BELOW:
        s = el.scale[0]
        for i in range(el.raw.shape[0]):
            el.raw[i] *= s
        el.scale[0] = 1.0


@kernel
def elig_values(el: Eligibility, out: np.ndarray) -> None:
    """Write the dense trace vector e into ``out`` (diagnostics and tests)."""
    s = el.scale[0]
    for i in range(el.raw.shape[0]):
        out[i] = min(1.0, s * el.raw[i])
