"""The :class:`Trainer` bundle handed to compiled code, trainer codes and array slots.

Every trainer kind uses the same NamedTuple type, so the loop compiles once and branches on
``Trainer.code``. ``params`` holds numbers fixed for the
run (slots ``P_*``), ``state`` the trainer's mutable state and running counters (slots
``S_*``; the loop reads the counters for its per-episode diagnostics).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tamerbench.oracles import Oracle

TRAINER_NONE = 0
TRAINER_KNOX = 1
TRAINER_MODEL = 2
TRAINER_REPLAY = 3

# ---- params slots (TRAINER_MODEL; TRAINER_REPLAY uses the delay and replay slots)
P_JUDGEMENT = 0
"""0 = threshold, 1 = boltzmann."""
P_TOLERANCE = 1
P_BAND = 2
P_TEMPERATURE = 3
P_BIAS = 4
P_MISTAKE = 5
P_DROP_NEGATIVE = 6
P_MAX_PRESSES = 7
P_PRESS2 = 8
P_PRESS3 = 9
P_PRESS_MODE = 10
"""0 = separate +/-1 events, 1 = one combined +/-n event."""
P_DELAY = 11
"""0 = fixed, 1 = uniform, 2 = gamma, 3 = lognormal."""
P_DELAY1 = 12
"""fixed: seconds; uniform: lo; gamma: shape k; lognormal: median (seconds)."""
P_DELAY2 = 13
"""fixed: unused; uniform: hi; gamma: scale theta (seconds); lognormal: sigma."""
P_ATTEND = 14
P_MIN_GAP = 15
P_FATIGUE = 16
"""Fatigue time constant in active seconds (0: no fatigue)."""
P_DUTY_ON = 17
P_DUTY_OFF = 18
P_REPLAY_MODE = 19
"""Replay: 0 = time-stamped log, 1 = (episode, step) log."""
P_HABITUATION = 20
"""Policy-dependent feedback: an approval is withheld with probability habituation * S_HABIT."""
P_HABIT_MEMORY = 21
"""Judgements over which S_HABIT averages (an exponential moving average of rate 1/memory)."""
P_BUDGET_PRESSES = 22
"""Most presses in a run (0: no limit); every trainer kind."""
P_BUDGET_SECONDS = 23
"""Most simulated seconds of active training in a run (0: no limit); every trainer kind."""
N_PARAMS = 24

THRESHOLD, BOLTZMANN = 0, 1
SEPARATE, COMBINED = 0, 1
FIXED, UNIFORM, GAMMA, LOGNORMAL = 0, 1, 2, 3
REPLAY_TIME, REPLAY_STEP = 0, 1

# ---- state slots
S_ACTIVE = 0
"""Simulated seconds during which the trainer was training (duty cycle on)."""
S_LAST_PRESS = 1
"""Delivery time of the latest scheduled press (-inf before the first)."""
S_EVENTS = 2
"""Reward events queued so far."""
S_PRESSES = 3
"""Button presses so far (a combined event of value +/-n counts n)."""
S_JUDGED = 4
"""Steps the trainer attended to and judged."""
S_DROPPED = 5
"""Judgements dropped by the minimum gap or a full queue."""
S_CURSOR = 6
"""Replay: index of the next log row."""
S_CALLS = 7
"""Calls of ``trainer_emit`` (training steps seen)."""
S_HABIT = 8
"""Moving average of the trainer's approvals over its recent judgements: how habitual good
behaviour has become (policy-dependent feedback)."""
N_STATE = 9

LOG_COLUMNS = 3
"""Replay log rows: ``[time, -1, value]`` (time mode) or ``[episode, step, value]``."""


class Trainer(NamedTuple):
    """Everything the compiled trainer needs (plain arrays; one type for every kind).

    Attributes:
        code: ``TRAINER_NONE``, ``TRAINER_KNOX``, ``TRAINER_MODEL`` or ``TRAINER_REPLAY``.
        params: float64 (N_PARAMS,) fixed numbers, slots ``P_*`` (Knox: ``[delay]``).
        state: float64 (N_STATE,) mutable state and counters, slots ``S_*``.
        knowledge: Oracle-format Q table the trainer judges by (a 2-point dummy if unused).
        log: float64 (n, LOG_COLUMNS) replay rows sorted by time or (episode, step).
        work: float64 (n_actions,) scratch for the Q values of the judged state.
        step_seconds: Simulated duration of one step.
    """

    code: int
    params: np.ndarray
    state: np.ndarray
    knowledge: Oracle
    log: np.ndarray
    work: np.ndarray
    step_seconds: float


def new_state() -> np.ndarray:
    """A fresh trainer state: counters 0, no press yet."""
    st = np.zeros(N_STATE)
    st[S_LAST_PRESS] = -np.inf
    return st


def dummy_knowledge(n_actions: int) -> Oracle:
    """A 2-point zero table for trainers that judge without knowledge."""
    return Oracle(np.zeros(1), np.ones(1), np.full(1, 2, np.int64), np.zeros((2, n_actions)))


def trainer_of(code: int, params: np.ndarray, n_actions: int = 3, step_seconds: float = 0.2,
               knowledge: Oracle | None = None, log: np.ndarray | None = None) -> Trainer:
    """Assemble a :class:`Trainer` from its parts (no validation; see ``make_trainer``)."""
    if knowledge is None:
        knowledge = dummy_knowledge(n_actions)
    if log is None:
        log = np.zeros((0, LOG_COLUMNS))
    return Trainer(int(code), np.ascontiguousarray(params, np.float64), new_state(), knowledge,
                   np.ascontiguousarray(log, np.float64), np.zeros(knowledge.q.shape[1]),
                   float(step_seconds))
