"""Trainer reward events on the simulated clock, and the trainer interface of the loop.

A trainer judges the step that starts at time ``t`` (its state, action and next state) and
emits reward events ``(t_judged + true delay, h)``. Events wait in a time-ordered queue
until the clock reaches them; the loop then hands them to credit assignment
(:mod:`tamerbench.credit`). Trainers are chosen by an integer code and get their numeric
parameters as a float64 array, so new trainers keep the same signature
(:func:`trainer_emit`).

Queue: a ring buffer sorted by time; insertion moves the new event back past every later
one (equal times keep insertion order), so trainers may emit with differing delays.
Each event also records ``t_judged``, the start time of the step it judged, for the
credit-accuracy diagnostic.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from tamerbench.trainers.handcoded import PRESET as KNOX_PRESET
from tamerbench.trainers.handcoded import knox_delay, knox_feedback, knox_params

TRAINER_NONE = 0
TRAINER_KNOX = 1


class EventQueue(NamedTuple):
    """Pending reward events, oldest first: slot ``(head[0] + j) % capacity``, ``j < count[0]``.

    Attributes:
        t: Delivery time of each event (simulated seconds).
        h: Reward value.
        judged: Start time of the step the trainer judged.
        head: One-element array, slot of the earliest event.
        count: One-element array, number of queued events.
    """

    t: np.ndarray
    h: np.ndarray
    judged: np.ndarray
    head: np.ndarray
    count: np.ndarray


def make_queue(capacity: int = 64) -> EventQueue:
    """An empty event queue holding up to ``capacity`` events."""
    if capacity < 1:
        raise ValueError(f"queue capacity must be positive, got {capacity}")
    return EventQueue(np.zeros(capacity), np.zeros(capacity), np.zeros(capacity),
                      np.zeros(1, np.int64), np.zeros(1, np.int64))


@njit(cache=True)
def queue_push(q: EventQueue, t: float, h: float, judged: float) -> None:
    """Insert event ``(t, h)`` (judging the step started at ``judged``) in time order.

    Raises ValueError when the queue is full.
    """
    cap = q.t.shape[0]
    n = q.count[0]
    if n >= cap:
        raise ValueError("event queue full")
    pos = n
    while pos > 0:
        prev = (q.head[0] + pos - 1) % cap
        if q.t[prev] <= t:
            break
        cur = (q.head[0] + pos) % cap
        q.t[cur] = q.t[prev]
        q.h[cur] = q.h[prev]
        q.judged[cur] = q.judged[prev]
        pos -= 1
    slot = (q.head[0] + pos) % cap
    q.t[slot] = t
    q.h[slot] = h
    q.judged[slot] = judged
    q.count[0] = n + 1


@njit(cache=True)
def queue_pop_due_judged(q: EventQueue, t_now: float) -> tuple[bool, float, float, float]:
    """Pop the earliest event if its time is ``<= t_now``: ``(has, t, h, t_judged)``."""
    if q.count[0] == 0:
        return False, 0.0, 0.0, 0.0
    slot = q.head[0]
    if q.t[slot] > t_now:
        return False, 0.0, 0.0, 0.0
    q.head[0] = (slot + 1) % q.t.shape[0]
    q.count[0] -= 1
    return True, q.t[slot], q.h[slot], q.judged[slot]


@njit(cache=True)
def queue_pop_due(q: EventQueue, t_now: float) -> tuple[bool, float, float]:
    """Pop the earliest event if its time is ``<= t_now``: ``(has, t, h)``."""
    has, t, h, _ = queue_pop_due_judged(q, t_now)
    return has, t, h


@njit(cache=True)
def queue_clear(q: EventQueue) -> None:
    """Drop every queued event."""
    q.head[0] = 0
    q.count[0] = 0


@njit(cache=True)
def trainer_emit(code: int, params: np.ndarray, t: float, state: np.ndarray, action: int,
                 next_state: np.ndarray, rng: np.random.Generator, q: EventQueue) -> int:
    """Let trainer ``code`` judge the step starting at ``t``; returns the events queued.

    ``TRAINER_NONE`` emits nothing; ``TRAINER_KNOX`` emits one +/-1 event at
    ``t + delay`` (see :mod:`tamerbench.trainers.handcoded`) and draws no random numbers.
    The loop calls this only on steps during which training is on.
    """
    if code == TRAINER_KNOX:
        queue_push(q, t + knox_delay(params), knox_feedback(state, action), t)
        return 1
    return 0


def trainer_preset(name: str) -> tuple[int, np.ndarray]:
    """Trainer code and default parameter array of a named preset."""
    if name == "none":
        return TRAINER_NONE, np.zeros(1)
    if name == KNOX_PRESET:
        return TRAINER_KNOX, knox_params()
    raise ValueError(f"trainer.preset: unknown preset {name!r}; allowed: none, {KNOX_PRESET}")
