"""The engine's learner, stepped from Python with a person's presses.

The session's run is prepared by :func:`tamerbench.engine.loop.prepare` from the session's spec
(``trainer.preset = "replay"`` of the session's own log, empty when the session starts) and
stepped with :func:`tamerbench.engine.loop.begin_episode` / :func:`tamerbench.engine.loop.step`:
the compiled step the study loop runs, nothing else. The presses of step ``k``'s window
(:mod:`tamerbench.live.clock`) are handed over with :func:`tamerbench.engine.loop.push_reward`
just before step ``k`` is computed; the step queues them where a trainer emits, exactly as the
replay trainer queues the events of ``[t_k, t_k + step_seconds)`` of the saved log when it is
called during step ``k`` (one event and one press each, of that episode), and drops them if step
``k`` does not train, as the replay trainer skips such a window. So the saved study replays the
session bit for bit.

Training is decided per step. Simultaneous mode trains a step when its episode is in the
spec's window (``train_start .. train_start + train_episodes - 1``) and the page's
start/stop control is on when the step is shown; a switch takes effect at the next step
shown. Every change of the control, step by step, is kept (:attr:`LiveLearner.schedule`)
and saved as the reward log's training rows (:mod:`tamerbench.trainers.replay`), which
the replay applies at the same steps (:func:`tamerbench.engine.loop.default_training`).
Sequential mode trains its phase-1 episodes; the control does not apply there.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from tamerbench.engine import loop as engine_api
from tamerbench.live.clock import step_start
from tamerbench.spec import RunSpec

TECHNIQUES_ACTING_ON_HHAT = ("q_augmentation", "action_biasing", "control_sharing")
"""Techniques whose action choice reads Ĥ (reward shaping changes Q only, §3.1)."""


class Shown(NamedTuple):
    """The step the page shows: where it starts and what the agent does.

    Attributes:
        episode: Episode in the loop's numbering: phase-1 episodes of a sequential run,
            else the counted episode (1-based).
        counted: Whether the episode is recorded (not sequential phase 1).
        episode_counted: Counted episode number (1-based), 0 in phase 1.
        step: Step of the episode (0-based).
        global_step: Step of the session: the simulated clock's step index.
        state: The state the step starts in.
        action: The action the agent takes.
        beta: β of the chosen action.
        chooser: Which chose the action: ``"Q"``, ``"Ĥ"``, ``"Q = Ĥ"`` (both give it) or
            ``"exploration"``.
        training: Whether training is on for this step.
        ret: The episode's return before this step.
        labels: Steps at which Ĥ learned (received a credited label) so far.
    """

    episode: int
    counted: bool
    episode_counted: int
    step: int
    global_step: int
    state: list[float]
    action: int
    beta: float
    chooser: str
    training: bool
    ret: float
    labels: int


def warm_up(spec: RunSpec) -> None:
    """Compile (or load from numba's cache) every kernel a session calls, on a throwaway run.

    So the first steps of the session are not held up by compiling.
    """
    e = engine_api.prepare(spec, live=True)
    engine_api.begin_episode(e)
    engine_api.push_reward(e, 0.1, 1.0)
    engine_api.step(e, training=True)
    engine_api.step(e, training=False)


def chooser(technique: str, phase1: bool, action: int, q: np.ndarray, h: np.ndarray) -> str:
    """Which of Q and Ĥ chose ``action`` (first index on ties, as the loop's argmax)."""
    gq, gh = int(np.argmax(q)), int(np.argmax(h))
    if phase1 or technique == "tamer":
        return "Ĥ"
    if technique not in TECHNIQUES_ACTING_ON_HHAT:
        return "Q" if action == gq else "exploration"
    if action == gq:
        return "Q = Ĥ" if gh == gq else "Q"
    return "Ĥ" if action == gh else "exploration"


class LiveLearner:
    """One run of the engine, one step at a time, with the person's presses."""

    def __init__(self, spec: RunSpec, log_path: Path | None = None) -> None:
        """Prepare the run of ``spec`` (``log_path``: its replay log, if given relative)."""
        if log_path is not None:
            spec = replace(spec, trainer=replace(spec.trainer, log=str(log_path)))
        self.spec = spec
        warm_up(spec)
        self.engine = engine_api.prepare(spec, live=True)
        self.simultaneous = self.engine.spec.mode == "simultaneous"
        self.switch_on = True
        self._switch_wall = math.nan
        self._control = True  # the control as last applied to a step
        #: Changes of the training control, ``[step, on, time, wall_time]`` rows: from
        #: global step ``step`` (simulated start ``time``) on, training is on/off; the wall
        #: time is that of the switch that caused it (NaN if unknown).
        self.schedule: list[tuple[int, int, float, float]] = []
        self._training = False
        self._events: list[tuple[float, float]] = []
        self._ret = 0.0
        self._step = 0
        self._labels = 0
        self._hhat = self._hhat_signature()
        self._last_episode = 0
        self._last_records: dict[str, Any] | None = None
        #: A linear Ĥ's weights at the end of the last counted episode (None before).
        self.hhat_at_end: np.ndarray | None = None

    # --- what the session calls ------------------------------------------------------------

    def episodes_left(self) -> bool:
        """Whether another episode (phase 1 or counted) remains."""
        e = self.engine
        return e.phase1_left > 0 or e.episode < e.cfg.episodes

    def begin_episode(self, switch_on: bool, switch_wall: float = math.nan) -> Shown:
        """Start the next episode and show its first step.

        ``switch_on``: the page's training control (switched at wall time ``switch_wall``),
        applied to that step.
        """
        e = self.engine
        self.switch_on, self._switch_wall = switch_on, switch_wall
        engine_api.begin_episode(e)
        self._ret, self._step = 0.0, 0
        return self._shown()

    def deliver(self, events: list[tuple[float, float]]) -> None:
        """The presses of the window that just closed, ``(simulated time, value)``."""
        self._events.extend(events)

    def step(self, switch_on: bool, switch_wall: float = math.nan
             ) -> tuple[dict[str, Any], Shown | None]:
        """Compute the step shown; its readout and the next step (``None``: episode over).

        ``switch_on`` (switched at wall time ``switch_wall``): the control for the next step.
        """
        e = self.engine
        self.switch_on, self._switch_wall = switch_on, switch_wall
        for t, value in self._events:  # the step drops them if it does not train
            engine_api.push_reward(e, t, value)
        self._events.clear()
        info = engine_api.step(e, training=self._training)
        self._ret += info.reward
        self._step += 1
        sig = self._hhat_signature()
        if not np.array_equal(sig, self._hhat):
            self._labels += 1
            self._hhat = sig
        self._last_episode = info.episode
        readout = {"episode": info.episode, "phase1": info.phase1, "step": info.step,
                   "t": info.t, "action": info.action, "reward": info.reward,
                   "beta": info.beta, "training": info.training, "done": info.done}
        if info.done:
            self._last_records = info.records
            if info.records is not None and self.engine.spec.hhat.kind == "linear":
                self.hhat_at_end = engine_api.hhat_weights(e)  # of the last counted episode
            return readout, None
        return readout, self._shown()

    def end_episode(self) -> dict[str, Any]:
        """The finished episode's summary (its records if counted)."""
        rec = self._last_records
        self._last_records = None
        phase1 = rec is None
        out: dict[str, Any] = {"episode": self._last_episode, "counted": not phase1,
                               "training": self._training,
                               "episode_counted": self.engine.episode, "labels": self._labels}
        if rec is not None:
            out.update({k: _plain(v) for k, v in rec.items()})
        else:
            out.update(reward=self._ret, steps=self._step, presses=None, mean_beta=None)
        return out

    def completed(self) -> int:
        """Counted episodes finished."""
        return int(self.engine.episode)

    def records(self) -> dict[str, np.ndarray]:
        """The records of the finished counted episodes (as :func:`tamerbench.run.run`'s)."""
        n = self.completed()
        return {k: np.asarray(v)[:n].copy()
                for k, v in engine_api.records_dict(self.engine.records).items()}

    def schedule_rows(self) -> np.ndarray:
        """:attr:`schedule` as the reward log's training rows (``[step, on, time, wall]``)."""
        return np.array(self.schedule, dtype=np.float64).reshape(-1, 4)

    def hhat_weights(self) -> np.ndarray:
        """Ĥ's linear weights now (a copy)."""
        return engine_api.hhat_weights(self.engine)

    # --- internals -------------------------------------------------------------------------

    def _step_trains(self) -> bool:
        """Training of the step about to be shown (module docstring); notes control changes."""
        e = self.engine
        if not self.simultaneous:
            return engine_api.default_training(e)
        if self.switch_on != self._control:
            self._control = self.switch_on
            k = e.steps_taken
            self.schedule.append((k, int(self.switch_on),
                                  step_start(k, float(e.spec.credit.step_seconds)),
                                  self._switch_wall))
        return engine_api.default_training(e) and self._control

    def _hhat_signature(self) -> np.ndarray:
        """What changes when Ĥ learns: its weights (linear) or its sample counts (k-NN)."""
        if self.engine.spec.hhat.kind == "knn":
            return self.engine.human.model.knn.count.copy()
        return engine_api.hhat_weights(self.engine)

    def _shown(self) -> Shown:
        e = self.engine
        p = e.progress
        assert p is not None
        cur, a = e.cur, int(p.action)
        self._training = self._step_trains()
        counted = not e.in_phase1
        episode = (e.cfg.train_episodes - e.phase1_left + 1) if e.in_phase1 else e.episode + 1
        return Shown(episode=episode, counted=counted,
                     episode_counted=e.episode + 1 if counted else 0, step=self._step,
                     global_step=int(e.human.feedback.clock[0]),
                     state=[float(x) for x in cur.state], action=a,
                     beta=float(cur.betas[a]),
                     chooser=chooser(e.spec.technique, e.in_phase1, a, cur.q, cur.h),
                     training=self._training, ret=self._ret, labels=self._labels)


def _plain(v: Any) -> Any:
    """A JSON-friendly scalar (NaN -> None)."""
    v = v.item() if hasattr(v, "item") else v
    return None if isinstance(v, float) and v != v else v
