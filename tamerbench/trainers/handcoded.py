"""Knox's hand-coded mountain-car trainer (docs/trainers.md §What the literature offers).

Judgement: +1 when the action pushes in the direction of the car's velocity, -1 otherwise,
on every step. The velocity is that of the state in which the action was taken
(``state[1]``; mountain-car actions 0 = push left, 1 = no push, 2 = push right), so the
trainer rewards energy pumping. Rule at ``v == 0`` (episode starts, and the left wall,
where the dynamics zero the velocity): only pushing right, towards the goal, is rewarded;
at the wall it is the only useful push, and from rest any push adds energy.
"No push" is always -1.

Timing: every reward is delivered after a fixed delay (``params[KNOX_DELAY]``, default
0.5 s, the mean of the default assumed uniform density on [0.2, 0.8] s), measured from the
start of the judged step, i.e. from when its action is shown.

These functions only judge; :func:`tamerbench.trainers.events.trainer_emit` puts the
event on the queue.
"""

from __future__ import annotations

import numpy as np

from tamerbench.base.jit import kernel
from tamerbench.trainers.core import N_PARAMS, P_BUDGET_PRESSES, P_BUDGET_SECONDS

PRESET = "knox-handcoded"
KNOX_DELAY = 0
"""Index of the fixed delay (seconds) in the trainer's parameter array."""

LEFT = 0
NONE = 1
RIGHT = 2


def knox_params(delay: float = 0.5, budget_presses: int = 0,
                budget_seconds: float = 0.0) -> np.ndarray:
    """Parameter array of Knox's trainer.

    The delay (seconds, non-negative) is in slot ``KNOX_DELAY``, the run's training budget
    in the common budget slots (0: none).
    """
    if delay < 0.0:
        raise ValueError(f"knox trainer delay must be non-negative, got {delay}")
    p = np.zeros(N_PARAMS)
    p[KNOX_DELAY] = float(delay)
    p[P_BUDGET_PRESSES] = float(budget_presses)
    p[P_BUDGET_SECONDS] = float(budget_seconds)
    return p


@kernel
def knox_feedback(state: np.ndarray, action: int) -> float:
    """+1 if ``action`` pushes along the velocity ``state[1]`` (right when it is 0), else -1."""
    v = state[1]
    if v > 0.0:
        good = action == RIGHT
    elif v < 0.0:
        good = action == LEFT
    else:
        good = action == RIGHT
    return 1.0 if good else -1.0


@kernel
def knox_delay(params: np.ndarray) -> float:
    """The trainer's fixed true delay in seconds."""
    return params[KNOX_DELAY]
