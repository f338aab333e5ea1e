"""The time-ordered queue of trainer reward events (see :mod:`tamerbench.trainers.events`).

A ring buffer sorted by delivery time; insertion moves the new event back past every later
one (equal times keep insertion order), so trainers may emit with differing delays. Each
event also records ``t_judged``, the start time of the step it judged (NaN when unknown,
e.g. a replayed time-stamped log), for the credit-accuracy diagnostic.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tamerbench.base.jit import kernel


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


@kernel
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


@kernel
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


@kernel
def queue_pop_due(q: EventQueue, t_now: float) -> tuple[bool, float, float]:
    """Pop the earliest event if its time is ``<= t_now``: ``(has, t, h)``."""
    has, t, h, _ = queue_pop_due_judged(q, t_now)
    return has, t, h


@kernel
def queue_clear(q: EventQueue) -> None:
    """Drop every queued event."""
    q.head[0] = 0
    q.count[0] = 0
