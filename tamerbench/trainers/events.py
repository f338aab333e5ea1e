"""Trainer reward events on the simulated clock, and the trainer interface of the loop.

A trainer judges the step that starts at time ``t`` (its state, action and next state) and
emits reward events ``(t_judged + true delay, h)``. Events wait in a time-ordered queue
(:mod:`tamerbench.trainers.queue`, re-exported here) until the clock reaches them; the loop
then hands them to credit assignment (:mod:`tamerbench.engine.credit`). Every trainer kind is a
:class:`~tamerbench.trainers.core.Trainer` with an integer code, so one compiled dispatch
(:func:`trainer_emit`) serves them all:

* ``TRAINER_NONE``: emits nothing;
* ``TRAINER_KNOX``: Knox's hand-coded mountain-car trainer
  (:mod:`tamerbench.trainers.handcoded`), one +/-1 event per step, no random draws;
* ``TRAINER_MODEL``: the trainer model (:mod:`tamerbench.trainers.model`);
* ``TRAINER_REPLAY``: a recorded log (:mod:`tamerbench.trainers.replay`).
"""

from __future__ import annotations

import numpy as np

from tamerbench.base.jit import kernel
from tamerbench.trainers.core import (
    P_BUDGET_PRESSES,
    P_BUDGET_SECONDS,
    P_REPLAY_MODE,
    S_ACTIVE,
    S_CALLS,
    S_EVENTS,
    S_JUDGED,
    S_PRESSES,
    TRAINER_KNOX,
    TRAINER_MODEL,
    TRAINER_NONE,
    TRAINER_REPLAY,
    Trainer,
    trainer_of,
)
from tamerbench.trainers.handcoded import PRESET as KNOX_PRESET
from tamerbench.trainers.handcoded import knox_delay, knox_feedback, knox_params
from tamerbench.trainers.model import model_emit
from tamerbench.trainers.queue import (
    EventQueue,
    make_queue,
    queue_clear,
    queue_pop_due,
    queue_pop_due_judged,
    queue_push,
)
from tamerbench.trainers.replay import replay_emit

__all__ = [
    "TRAINER_KNOX", "TRAINER_MODEL", "TRAINER_NONE", "TRAINER_REPLAY", "EventQueue",
    "Trainer", "make_queue", "queue_clear", "queue_pop_due", "queue_pop_due_judged",
    "queue_push", "trainer_emit", "trainer_of", "trainer_preset",
]


@kernel
def _knox_emit(tr: Trainer, t: float, state: np.ndarray, action: int,
               queue: EventQueue) -> int:
    queue_push(queue, t + knox_delay(tr.params), knox_feedback(state, action), t)
    tr.state[S_ACTIVE] += tr.step_seconds
    tr.state[S_JUDGED] += 1
    tr.state[S_EVENTS] += 1
    tr.state[S_PRESSES] += 1
    return 1


@kernel
def budget_spent(tr: Trainer) -> bool:
    """Whether the run's training budget (presses or active seconds; 0 = none) is used up.

    A trainer whose budget is spent is silent and stops counting active time for the rest
    of the run (a person who has stopped training).
    """
    p, st = tr.params, tr.state
    return (p[P_BUDGET_PRESSES] > 0.0 and st[S_PRESSES] >= p[P_BUDGET_PRESSES]) or \
        (p[P_BUDGET_SECONDS] > 0.0 and st[S_ACTIVE] >= p[P_BUDGET_SECONDS] - 1e-9)


@kernel
def trainer_emit(tr: Trainer, t: float, episode: int, step: int, state: np.ndarray,
                 action: int, next_state: np.ndarray, rng: np.random.Generator,
                 queue: EventQueue) -> int:
    """Let trainer ``tr`` judge the step starting at ``t``; returns the events queued.

    ``episode`` (1-based) and ``step`` (0-based within the episode) identify the step for
    step-mode replay. The loop calls this after the env step, only on steps during which
    training is on; ``rng`` is the run's trainer stream and nothing else draws from it.
    ``next_state`` is accepted for trainers that judge outcomes; none does yet.
    """
    tr.state[S_CALLS] += 1
    if tr.code == TRAINER_NONE or budget_spent(tr):
        return 0
    if tr.code == TRAINER_KNOX:
        return _knox_emit(tr, t, state, action, queue)
    if tr.code == TRAINER_MODEL:
        return model_emit(tr, t, state, action, rng, queue)
    if tr.code == TRAINER_REPLAY:
        tr.state[S_ACTIVE] += tr.step_seconds
        return replay_emit(tr, t, episode, step, rng, queue, int(tr.params[P_REPLAY_MODE]))
    return 0


def trainer_preset(name: str) -> tuple[int, np.ndarray]:
    """Trainer code and parameter array of a named preset (default ``step_seconds``).

    Kept for the loop's configuration; :func:`tamerbench.trainers.build.make_trainer`
    builds the full :class:`Trainer` (knowledge, logs, study overrides).
    """
    if name == "none":
        return TRAINER_NONE, np.zeros(1)
    if name == KNOX_PRESET:
        return TRAINER_KNOX, knox_params()
    from tamerbench.trainers.build import preset_params

    return preset_params(name)
