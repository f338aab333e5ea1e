"""The simulated trainer model: knowledge, judgement and timing (docs/trainers.md).

One call judges one training step that starts at time ``t`` (state ``s``, action ``a``),
in this order; ``rng`` draws happen only where a probability lies strictly in (0, 1) or a
delay is random, so a deterministic trainer draws nothing:

1. *Schedule.* With a duty cycle (``P_DUTY_ON > 0``) the trainer is on while
   ``t mod (on + off) < on``; off steps do nothing. On steps add ``step_seconds`` to the
   active time ``S_ACTIVE`` (after the fatigue factor below has been read).
2. *Attention and fatigue.* The trainer judges the step with probability
   ``attend * exp(-active / fatigue_seconds)`` (no fatigue factor when 0) — sparser
   feedback as training goes on (docs/trainers.md §What the literature offers).
3. *Knowledge.* ``q = Q(s, .)`` by multilinear interpolation of the knowledge table
   (:func:`tamerbench.oracles.oracle_q`). Spread ``S = max q - min q``; normalised
   advantage ``z = (q[a] - max q) / S`` in [-1, 0] (V = max_a Q; ``z = 0`` when S = 0, where
   every action is optimal); then ``z += bias``.
4. *Judgement.* Threshold: approve when ``z >= -tol``, silence when
   ``-tol - band <= z < -tol``, disapprove below. Boltzmann (B-Pref's rational teacher):
   approve with probability ``1 / (1 + exp(-(z + tol) / temperature))``, else disapprove
   (temperature 0 is the threshold rule).
5. *Mistake.* The sign flips with probability ``mistake`` (Griffith et al. 2013's
   consistency C = 1 - mistake; B-Pref's mistake probability).
6. *Positivity.* A disapproval (after the flip) is withheld with probability
   ``drop_negative`` (human trainers give more positive than negative feedback).
7. *Intensity.* Relative margin from the threshold ``r = (z + tol) / tol`` on the approving
   side (1 if tol = 0), ``(-tol - z) / (1 - tol)`` on the other, clipped to [0, 1];
   presses ``n = 1 + [r >= press2] + [r >= press3]``, at most ``max_presses`` (the paper's
   fn. 1: more presses, more intense feedback). The margin is that of the true judgement, so
   a flipped judgement keeps its strength.
8. *Timing.* The first press comes at ``t + D``, D from the true delay distribution (fixed,
   uniform(lo, hi), gamma(k, theta), lognormal(median, sigma)); further presses follow
   every ``min_gap`` seconds. ``separate``: each press is one event of value +/-1;
   ``combined``: one event of value +/-n at ``t + D``. A judgement whose first press would
   come less than ``min_gap`` after the latest scheduled press (``S_LAST_PRESS``), or that
   does not fit in the queue, is dropped (``S_DROPPED``). With a press budget
   (``P_BUDGET_PRESSES``) the judgement that reaches it presses only the presses left.
9. *Policy-dependent feedback* (MacGlashan et al. 2017: praise fades once a behaviour is
   habitual). ``S_HABIT`` is the moving average, over the trainer's judgements, of its
   approvals (1 for a judgement that approves, 0 otherwise; rate ``1 / habit_memory``),
   updated before the mistake flip: the share of recent behaviour the trainer found good.
   An approval (after the flip and positivity) is withheld with probability
   ``habituation * S_HABIT`` (its value before this judgement). Disapproval is unaffected:
   as the learner's policy improves, praise thins while correction stays.
   ``habituation = 0`` (every shipped preset) draws nothing and changes nothing.
"""

from __future__ import annotations

import math

import numpy as np

from tamerbench.base.jit import kernel
from tamerbench.oracles import oracle_q
from tamerbench.trainers.core import (
    BOLTZMANN,
    COMBINED,
    FIXED,
    GAMMA,
    P_ATTEND,
    P_BAND,
    P_BIAS,
    P_BUDGET_PRESSES,
    P_DELAY,
    P_DELAY1,
    P_DELAY2,
    P_DROP_NEGATIVE,
    P_DUTY_OFF,
    P_DUTY_ON,
    P_FATIGUE,
    P_HABIT_MEMORY,
    P_HABITUATION,
    P_JUDGEMENT,
    P_MAX_PRESSES,
    P_MIN_GAP,
    P_MISTAKE,
    P_PRESS2,
    P_PRESS3,
    P_PRESS_MODE,
    P_TEMPERATURE,
    P_TOLERANCE,
    S_ACTIVE,
    S_DROPPED,
    S_EVENTS,
    S_HABIT,
    S_JUDGED,
    S_LAST_PRESS,
    S_PRESSES,
    UNIFORM,
    Trainer,
)
from tamerbench.trainers.queue import EventQueue, queue_push


@kernel
def bernoulli(rng: np.random.Generator, p: float) -> bool:
    """True with probability ``p``; draws one uniform only when ``0 < p < 1``."""
    if p <= 0.0:
        return False
    if p >= 1.0:
        return True
    return rng.random() < p


@kernel
def sample_delay(p: np.ndarray, rng: np.random.Generator) -> float:
    """One true reaction delay (seconds) from the distribution in slots ``P_DELAY*``.

    Lognormal: ``median * exp(sigma * N(0, 1))``; gamma: ``theta * Gamma(k, 1)``.
    """
    kind = int(p[P_DELAY])
    if kind == FIXED:
        return p[P_DELAY1]
    if kind == UNIFORM:
        return p[P_DELAY1] + (p[P_DELAY2] - p[P_DELAY1]) * rng.random()
    if kind == GAMMA:
        return p[P_DELAY2] * rng.standard_gamma(p[P_DELAY1])
    return p[P_DELAY1] * math.exp(p[P_DELAY2] * rng.standard_normal())


@kernel
def duty_on(p: np.ndarray, t: float) -> bool:
    """Whether the duty cycle has the trainer on at time ``t`` (always, if duty_on = 0)."""
    on = p[P_DUTY_ON]
    if on <= 0.0:
        return True
    return t % (on + p[P_DUTY_OFF]) < on


@kernel
def feedback_probability(p: np.ndarray, active: float) -> float:
    """``attend * exp(-active / fatigue_seconds)`` (no fatigue factor if that is 0)."""
    prob = p[P_ATTEND]
    if p[P_FATIGUE] > 0.0:
        prob *= math.exp(-active / p[P_FATIGUE])
    return prob


@kernel
def normalised_advantage(q: np.ndarray, action: int) -> float:
    """``(q[action] - max q) / (max q - min q)`` in [-1, 0]; 0 when all values are equal."""
    best = worst = q[0]
    for a in range(1, q.shape[0]):
        best, worst = max(best, q[a]), min(worst, q[a])
    spread = best - worst
    if not spread > 0.0:
        return 0.0
    return (q[action] - best) / spread


@kernel
def judge_sign(p: np.ndarray, z: float, rng: np.random.Generator) -> int:
    """+1 approve, -1 disapprove, 0 silence (threshold dead band) for advantage ``z``."""
    tol = p[P_TOLERANCE]
    if int(p[P_JUDGEMENT]) == BOLTZMANN and p[P_TEMPERATURE] > 0.0:
        x = (z + tol) / p[P_TEMPERATURE]
        prob = 1.0 / (1.0 + math.exp(-x)) if x > -700.0 else 0.0
        return 1 if bernoulli(rng, prob) else -1
    if z >= -tol:
        return 1
    if z >= -tol - p[P_BAND]:
        return 0
    return -1


@kernel
def press_count(p: np.ndarray, z: float) -> int:
    """Presses 1..max_presses from the relative margin of ``z`` from the threshold."""
    tol = p[P_TOLERANCE]
    if z >= -tol:
        r = (z + tol) / tol if tol > 0.0 else 1.0
    else:
        r = (-tol - z) / (1.0 - tol) if tol < 1.0 else 1.0
    r = min(max(r, 0.0), 1.0)
    n = 1 + int(r >= p[P_PRESS2]) + int(r >= p[P_PRESS3])
    return min(n, int(p[P_MAX_PRESSES]))


@kernel
def deliver(tr: Trainer, t: float, sign: int, n: int, rng: np.random.Generator,
            queue: EventQueue) -> int:
    """Queue ``n`` presses of sign ``sign`` judging the step at ``t``; returns events queued."""
    p, st = tr.params, tr.state
    if p[P_BUDGET_PRESSES] > 0.0:  # the last judgement within the budget may press less
        n = min(n, int(p[P_BUDGET_PRESSES] - st[S_PRESSES]))
    first = t + sample_delay(p, rng)
    gap = p[P_MIN_GAP]
    combined = int(p[P_PRESS_MODE]) == COMBINED
    events = 1 if combined else n
    if (gap > 0.0 and first < st[S_LAST_PRESS] + gap) or \
            queue.count[0] + events > queue.t.shape[0]:
        st[S_DROPPED] += 1
        return 0
    if combined:
        queue_push(queue, first, float(sign * n), t)
    else:
        for k in range(n):
            queue_push(queue, first + k * gap, float(sign), t)
    last = first if combined else first + (n - 1) * gap
    st[S_LAST_PRESS] = max(st[S_LAST_PRESS], last)
    st[S_PRESSES] += n
    st[S_EVENTS] += events
    return events


@kernel
def model_emit(tr: Trainer, t: float, state: np.ndarray, action: int,
               rng: np.random.Generator, queue: EventQueue) -> int:
    """Judge the step starting at ``t`` (steps 1-8 of the module docstring)."""
    p, st = tr.params, tr.state
    if not duty_on(p, t):
        return 0
    active = st[S_ACTIVE]
    st[S_ACTIVE] = active + tr.step_seconds
    if not bernoulli(rng, feedback_probability(p, active)):
        return 0
    st[S_JUDGED] += 1
    oracle_q(tr.knowledge, state, tr.work)
    z = normalised_advantage(tr.work, action) + p[P_BIAS]
    sign = judge_sign(p, z, rng)
    habit = st[S_HABIT]
    if p[P_HABITUATION] > 0.0:
        good = 1.0 if sign > 0 else 0.0
        st[S_HABIT] = habit + (good - habit) / p[P_HABIT_MEMORY]
    if sign == 0:
        return 0
    if bernoulli(rng, p[P_MISTAKE]):
        sign = -sign
    if sign < 0 and bernoulli(rng, p[P_DROP_NEGATIVE]):
        return 0
    if sign > 0 and bernoulli(rng, p[P_HABITUATION] * habit):
        return 0
    return deliver(tr, t, sign, press_count(p, z), rng, queue)
