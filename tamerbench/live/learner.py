"""The engine's learner, stepped from Python with a person's presses (placeholder).

Waiting for the engine's public per-step API (branch ``engine``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

from tamerbench.live.presses import PressLog
from tamerbench.spec import RunSpec


class Shown(NamedTuple):
    """The step the page shows: where it starts and what the agent does.

    Attributes:
        episode: Episode in the loop's numbering (1-based; sequential phase-1 episodes
            first), as the replay log's step mode counts it.
        counted: Whether the episode is recorded (not sequential phase 1).
        episode_counted: Counted episode number (1-based), 0 in phase 1.
        step: Step of the episode (0-based).
        global_step: Step of the session: the simulated clock's step index.
        state: The state the step starts in.
        action: The action taken.
        beta: beta of the chosen action.
        chooser: Which chose the action: "Q", "Ĥ" or "Q = Ĥ" (both agree).
        training: Whether training is on for this step.
        ret: The episode's return before this step.
        labels: Credited samples Ĥ has learned so far in the session.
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


class LiveLearner:
    """Not yet available: needs the engine's per-step API."""

    def __init__(self, spec: RunSpec, log: PressLog) -> None:
        """Prepare the run of ``spec``."""
        raise NotImplementedError("the engine's per-step API has not landed yet")

    def __getattr__(self, name: str) -> Any:
        """Nothing else exists yet."""
        raise NotImplementedError(name)
