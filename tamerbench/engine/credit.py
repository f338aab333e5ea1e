"""TAMER credit assignment on the simulated clock (paper §2.2, footnote 5).

Semantics and parameters: docs/tamer.md §Credit assignment.

Clock. Step ``i`` starts at ``t_i`` (the episode loop keeps the clock, normally
``t_i = i * step_seconds``) and occupies the window ``[t_i, t_i + step_seconds)``. The clock
keeps running across episode boundaries, so a reward that arrives shortly after an episode
ends still credits that episode's last steps (and, by the density, possibly the first steps
of the next episode, as with a human watching a continuous display).

Credit. A reward event ``(t, h)`` credits step ``i`` with the probability that the trainer's
delay ``D`` places the judged moment inside step ``i``'s window, under the *assumed* delay
density ``F`` (separate from any trainer's true delay, so mismatch can be studied)::

    c_i = P(t - t_i - step_seconds < D <= t - t_i) = F(t - t_i) - F(t - t_i - step_seconds)

Samples (footnote 5). Each step yields at most one learning sample, labelled with all the
rewards that credit it: ``label = sum_events h * c_i``. Once the received credit
``sum_events c_i`` exceeds 0.5 and ``extrapolate`` is on (the original code's rule and the
default), the label is divided by it, i.e. it becomes the credit-weighted mean of the
crediting rewards. A step is finalised (learned once) when it can receive no more credit:
``t_now - t_i > max_delay + step_seconds``. Steps that received no credit, or that were
pushed while training was off, give no sample.

Call order per step, which the episode loop must keep: (1) apply every event with time
``<= t_now`` in time order (:func:`credit_apply_event`), (2) finalise ready steps
(:func:`credit_pop_ready` until it returns ``NOT_READY``), (3) push the new step
(:func:`credit_push_step`). At the end of a run (or of a sequential training phase) call
:func:`credit_flush` until ``NOT_READY`` after applying the remaining events; the episode end
itself does not flush.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tamerbench.base.jit import kernel
from tamerbench.spec import CreditParams

UNIFORM = 0
GAMMA = 1
DENSITY_CODES = {"uniform": UNIFORM, "gamma": GAMMA}

GAMMA_QUANTILE = 0.9999
"""Quantile of the gamma density used as its ``max_delay``. The assumed gamma density is
truncated there and renormalised: its tail mass ``1 - GAMMA_QUANTILE = 1e-4`` is neglected
(spread proportionally over ``[0, max_delay]``), so that a step's total credit is still 1."""

NOT_READY = -1
"""Pop status: no pending step is ready (or the buffer is empty)."""
NO_SAMPLE = 0
"""Pop status: a step was finalised but gives no sample (untrainable or no credit)."""
SAMPLE = 1
"""Pop status: a step was finalised and gives a learning sample."""

_EPS = 1e-16
_TINY = 1e-300
_MAX_ITER = 10000


class CreditModel(NamedTuple):
    """Numeric parameters of credit assignment (plain data for compiled code).

    Attributes:
        density: ``UNIFORM`` or ``GAMMA`` (the *assumed* delay density).
        p1: Uniform lower bound ``lo``, or gamma shape ``k`` (seconds / dimensionless).
        p2: Uniform upper bound ``hi``, or gamma scale ``theta`` (seconds).
        step_seconds: Simulated duration of one step.
        extrapolate: Divide a label by the received credit once that exceeds 0.5.
        max_delay: Delay beyond which the density has no mass (uniform: ``hi``; gamma: its
            ``GAMMA_QUANTILE`` quantile, where it is truncated).
        norm: Mass of the untruncated density below ``max_delay`` (uniform: 1), by which
            the truncated CDF is divided.
    """

    density: int
    p1: float
    p2: float
    step_seconds: float
    extrapolate: bool
    max_delay: float
    norm: float


class CreditBuffer(NamedTuple):
    """Ring buffer of pending steps (steps that may still receive credit).

    Slot ``(head[0] + j) % capacity`` for ``j < count[0]`` holds the ``j``-th oldest step.

    Attributes:
        state: Per-step state vector, shape (capacity, state_dim).
        action: Action taken in the step.
        t_start: Start time of the step on the simulated clock.
        trainable: Whether training was on during the step (else it gets no credit).
        num: Label numerator, sum of ``h * c`` over crediting events.
        credit: Credit received, sum of ``c`` over crediting events.
        index: Global index of the step (0 for the first step pushed into this buffer).
        head: One-element array, slot of the oldest pending step.
        count: One-element array, number of pending steps.
        pushed: One-element array, number of steps pushed so far (next step's index).
    """

    state: np.ndarray
    action: np.ndarray
    t_start: np.ndarray
    trainable: np.ndarray
    num: np.ndarray
    credit: np.ndarray
    index: np.ndarray
    head: np.ndarray
    count: np.ndarray
    pushed: np.ndarray


# --------------------------------------------------------------------------- densities


@kernel
def uniform_cdf(x: float, lo: float, hi: float) -> float:
    """CDF of the uniform delay density on ``[lo, hi]`` (a point mass at ``lo`` if equal)."""
    if x < lo:
        return 0.0
    if x >= hi:
        return 1.0
    return (x - lo) / (hi - lo)


@kernel
def _gamma_series(a: float, x: float) -> float:
    """Regularised lower incomplete gamma P(a, x) by its power series (x < a + 1)."""
    term = 1.0 / a
    total = term
    ap = a
    for _ in range(_MAX_ITER):
        ap += 1.0
        term *= x / ap
        total += term
        if abs(term) < abs(total) * _EPS:
            break
    return total * math.exp(-x + a * math.log(x) - math.lgamma(a))


@kernel
def _gamma_cfrac(a: float, x: float) -> float:
    """Regularised upper incomplete gamma Q(a, x) by Lentz's continued fraction (x >= a + 1)."""
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, _MAX_ITER):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        if abs(d) < _TINY:
            d = _TINY
        c = b + an / c
        if abs(c) < _TINY:
            c = _TINY
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return math.exp(-x + a * math.log(x) - math.lgamma(a)) * h


@kernel
def gamma_cdf(x: float, shape: float, scale: float) -> float:
    """CDF of the gamma(shape, scale) density: P(shape, x / scale), series or continued fraction."""
    if x <= 0.0:
        return 0.0
    z = x / scale
    if z < shape + 1.0:
        return min(1.0, _gamma_series(shape, z))
    return max(0.0, 1.0 - _gamma_cfrac(shape, z))


@kernel
def delay_cdf(model: CreditModel, x: float) -> float:
    """CDF ``F(x)`` of the assumed delay density.

    The gamma density is truncated at ``max_delay`` and renormalised (``F = 1`` from there
    on), so a step can receive no credit once it is finalised and its total credit is 1.
    """
    if model.density == UNIFORM:
        return uniform_cdf(x, model.p1, model.p2)
    if x >= model.max_delay:
        return 1.0
    return min(1.0, gamma_cdf(x, model.p1, model.p2) / model.norm)


@kernel
def gamma_quantile(p: float, shape: float, scale: float) -> float:
    """Delay ``x`` with ``gamma_cdf(x) = p`` (bisection to relative precision 1e-13)."""
    hi = shape * scale + scale
    while gamma_cdf(hi, shape, scale) < p:
        hi *= 2.0
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if gamma_cdf(mid, shape, scale) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return hi


def max_delay(density: int, p1: float, p2: float) -> float:
    """Longest delay the assumed density credits: uniform ``hi``; gamma its 0.9999 quantile.

    For the gamma density the neglected tail mass is ``1 - GAMMA_QUANTILE = 1e-4``; the
    density used for credit is truncated there and renormalised (see :func:`delay_cdf`).
    """
    if density == UNIFORM:
        return float(p2)
    return float(gamma_quantile(GAMMA_QUANTILE, float(p1), float(p2)))


def make_credit_model(params: CreditParams) -> CreditModel:
    """Validate ``spec.CreditParams`` and turn them into a :class:`CreditModel`."""
    if params.step_seconds <= 0.0:
        raise ValueError(f"credit.step_seconds must be positive, got {params.step_seconds}")
    if params.density not in DENSITY_CODES:
        raise ValueError(f"credit.density must be 'uniform' or 'gamma', got {params.density!r}")
    density = DENSITY_CODES[params.density]
    if density == UNIFORM:
        if not 0.0 <= params.lo <= params.hi:
            raise ValueError(f"credit: need 0 <= lo <= hi, got lo={params.lo}, hi={params.hi}")
        p1, p2 = float(params.lo), float(params.hi)
    else:
        if params.shape <= 0.0 or params.scale <= 0.0:
            raise ValueError(f"credit: gamma shape and scale must be positive, got "
                             f"shape={params.shape}, scale={params.scale}")
        p1, p2 = float(params.shape), float(params.scale)
    return credit_model(density, p1, p2, params.step_seconds, params.extrapolate)


def credit_model(density: int, p1: float, p2: float, step_seconds: float = 0.2,
                 extrapolate: bool = True) -> CreditModel:
    """A :class:`CreditModel` from a density code and its two parameters (no validation)."""
    md = max_delay(density, p1, p2)
    norm = 1.0 if density == UNIFORM else float(gamma_cdf(md, float(p1), float(p2)))
    return CreditModel(int(density), float(p1), float(p2), float(step_seconds),
                       bool(extrapolate), md, norm)


@kernel
def step_credit(model: CreditModel, t: float, t_start: float) -> float:
    """Credit ``F(t - t_start) - F(t - t_start - step_seconds)`` of a reward at ``t``."""
    dt = t - t_start
    return max(0.0, delay_cdf(model, dt) - delay_cdf(model, dt - model.step_seconds))


# --------------------------------------------------------------------------- buffer


def credit_capacity(model: CreditModel, margin: int = 4) -> int:
    """Pending steps the buffer must hold: those within ``max_delay + step_seconds``, + margin."""
    return int(math.ceil(model.max_delay / model.step_seconds)) + 2 + int(margin)


def make_credit_buffer(model: CreditModel, state_dim: int, margin: int = 4) -> CreditBuffer:
    """An empty pending-step buffer sized by :func:`credit_capacity`."""
    cap = credit_capacity(model, margin)
    return CreditBuffer(np.zeros((cap, state_dim)), np.zeros(cap, np.int64), np.zeros(cap),
                        np.zeros(cap, np.bool_), np.zeros(cap), np.zeros(cap),
                        np.zeros(cap, np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64),
                        np.zeros(1, np.int64))


@kernel
def credit_push_step(buf: CreditBuffer, state: np.ndarray, action: int, t_start: float,
                     trainable: bool) -> int:
    """Record a new step starting at ``t_start``; returns its global index.

    Raises ValueError when the buffer is full, which means ready steps were not popped.
    """
    cap = buf.t_start.shape[0]
    if buf.count[0] >= cap:
        raise ValueError("credit buffer full: pop ready steps before pushing")
    slot = (buf.head[0] + buf.count[0]) % cap
    for d in range(state.shape[0]):
        buf.state[slot, d] = state[d]
    buf.action[slot] = action
    buf.t_start[slot] = t_start
    buf.trainable[slot] = trainable
    buf.num[slot] = 0.0
    buf.credit[slot] = 0.0
    index = buf.pushed[0]
    buf.index[slot] = index
    buf.count[0] += 1
    buf.pushed[0] += 1
    return index


@kernel
def credit_apply_event(buf: CreditBuffer, model: CreditModel, t: float, h: float) -> float:
    """Credit a reward ``h`` at time ``t`` to every pending trainable step.

    Each gets ``num += h * c`` and ``credit += c``; untrainable steps get nothing. Returns
    the total credit handed out (for the credit-accuracy diagnostic: the share of the
    judged step is ``step_credit(model, t, t_judged) / total``).
    """
    cap = buf.t_start.shape[0]
    total = 0.0
    for j in range(buf.count[0]):
        slot = (buf.head[0] + j) % cap
        if buf.trainable[slot]:
            c = step_credit(model, t, buf.t_start[slot])
            if c > 0.0:
                buf.num[slot] += h * c
                buf.credit[slot] += c
                total += c
    return total


@kernel
def _finalise(buf: CreditBuffer, model: CreditModel,
              out_state: np.ndarray) -> tuple[int, int, float, float, int]:
    """Remove the oldest pending step and return (status, action, label, credit, index)."""
    cap = buf.t_start.shape[0]
    slot = buf.head[0]
    buf.head[0] = (slot + 1) % cap
    buf.count[0] -= 1
    credit = buf.credit[slot]
    action = int(buf.action[slot])
    index = int(buf.index[slot])
    if not buf.trainable[slot] or credit <= 0.0:
        return NO_SAMPLE, action, 0.0, credit, index
    label = buf.num[slot]
    if model.extrapolate and credit > 0.5:
        label /= credit
    for d in range(out_state.shape[0]):
        out_state[d] = buf.state[slot, d]
    return SAMPLE, action, label, credit, index


@kernel
def credit_pop_ready(buf: CreditBuffer, model: CreditModel, t_now: float,
                     out_state: np.ndarray) -> tuple[int, int, float, float, int]:
    """Finalise the oldest step if ``t_now - t_start > max_delay + step_seconds``.

    Returns ``(status, action, label, credit, index)``. ``status`` is ``NOT_READY`` (nothing
    finalised), ``NO_SAMPLE`` (finalised without credit, or untrainable) or ``SAMPLE``, in
    which case the step's state is copied into ``out_state``. ``credit`` is the credit the
    step received and ``index`` its global index. Call repeatedly until ``NOT_READY``.
    """
    if buf.count[0] == 0:
        return NOT_READY, -1, 0.0, 0.0, -1
    if t_now - buf.t_start[buf.head[0]] <= model.max_delay + model.step_seconds:
        return NOT_READY, -1, 0.0, 0.0, -1
    return _finalise(buf, model, out_state)


@kernel
def credit_flush(buf: CreditBuffer, model: CreditModel,
                 out_state: np.ndarray) -> tuple[int, int, float, float, int]:
    """Finalise the oldest pending step regardless of time (run end); same returns as pop."""
    if buf.count[0] == 0:
        return NOT_READY, -1, 0.0, 0.0, -1
    return _finalise(buf, model, out_state)


@kernel
def credit_received(buf: CreditBuffer, index: int) -> float:
    """Credit received so far by the pending step with global ``index``, or -1 if not pending."""
    cap = buf.t_start.shape[0]
    for j in range(buf.count[0]):
        slot = (buf.head[0] + j) % cap
        if buf.index[slot] == index:
            return buf.credit[slot]
    return -1.0


@kernel
def credit_clear(buf: CreditBuffer) -> None:
    """Drop every pending step without producing samples (keeps the index counter)."""
    buf.head[0] = 0
    buf.count[0] = 0


@kernel
def credit_share(model: CreditModel, t: float, t_judged: float, total: float) -> float:
    """Share of an event's credit on the step it judged; NaN if unknown or uncredited.

    ``total`` is what ``credit_apply_event`` returned for the event; ``t_judged`` is NaN for
    events of a time-stamped replay log. An event that credited nothing (``total = 0``)
    also gives NaN: it carried no information to any step.
    """
    if math.isnan(t_judged) or not total > 0.0:
        return np.nan
    return step_credit(model, t, t_judged) / total
