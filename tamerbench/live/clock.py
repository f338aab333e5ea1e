"""Presses in wall time onto the simulated clock.

The learner's clock (:mod:`tamerbench.engine.credit`) gives step ``k`` of the session the window
``[t_k, t_k + step_seconds)`` with ``t_k = k * step_seconds``; steps are counted over the
whole session, across episodes, as the engine's clock counts them. The page shows step
``k`` (the state it starts in and the action taken) for ``wall_seconds`` of wall time,
from ``W_k`` on. A press received at wall time ``w`` while step ``k`` is shown gets the
simulated time

    t = t_k + step_seconds * (w - W_k) / wall_seconds,

clamped into the step's window (:func:`window_low`, :func:`window_end`). The stepping
thread computes step ``k`` only after its
window has closed, so every press of the window is in the log before the replay trainer
reads the window (:func:`tamerbench.trainers.replay.replay_emit` takes the events of
``[t_k, t_k + step_seconds)`` when it is called for step ``k``). A press received after
step ``k``'s window closed and before step ``k + 1`` is shown belongs to step ``k + 1``, at
its start ``t_{k+1}``.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class Window(NamedTuple):
    """The step being shown: its global index, simulated start and wall start."""

    step: int
    t_start: float
    wall_start: float


def step_start(step: int, step_seconds: float) -> float:
    """``t_k``: the simulated start of global step ``k``, computed as the engine does."""
    return step * step_seconds


def window_end(step: int, step_seconds: float) -> float:
    """End of step ``k``'s window as the replay trainer computes it: ``t_k + step_seconds``."""
    return step_start(step, step_seconds) + step_seconds


def window_low(step: int, step_seconds: float) -> float:
    """The earliest time a press of step ``k`` gets.

    ``t_k``, unless ``t_{k-1} + step_seconds`` rounds above it (by an ulp): the replay
    trainer's call for step ``k - 1`` would take a press at ``t_k`` then.
    """
    t = step_start(step, step_seconds)
    return max(t, window_end(step - 1, step_seconds)) if step > 0 else t


def press_time(window: Window, wall: float, wall_seconds: float, step_seconds: float) -> float:
    """Simulated time of a press at wall time ``wall`` during ``window`` (module docstring).

    The result lies in ``[window_low(k), window_end(k))`` in floating point: the replay
    trainer's call for step ``k`` takes it, and no other call does.
    """
    frac = (wall - window.wall_start) / wall_seconds
    t = window.t_start + step_seconds * min(max(frac, 0.0), 1.0)
    end = window_end(window.step, step_seconds)
    if t >= end:
        t = math.nextafter(end, -math.inf)
    return max(t, window_low(window.step, step_seconds))
