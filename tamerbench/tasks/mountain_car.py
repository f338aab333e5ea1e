"""Mountain car: compiled start and step kernels for both variants.

The physics are the same in every variant (docs/engine.md §Tasks):

- v += (a - 1) * 0.001 - 0.0025 * cos(3x), then v is clipped to [-0.07, 0.07];
- x += v, then x is clipped to [-1.2, 0.6];
- at the left wall with v < 0, v is set to 0 (inelastic collision).

Actions: 0 = push left, 1 = no push, 2 = push right. The state is a float64 array
``[x, v]`` that the kernels read and write in place.

Variants differ only in the start, the goal and the reward:

- ``rl-library`` (Knox's copy): x ~ U[-0.7, -0.3), v = 0; goal x >= 0.5; reward -1 per
  step and 0 on the step that reaches the goal.
- ``gym``: bit-identical to gymnasium 1.x ``MountainCar-v0``: x ~ U[-0.6, -0.4] drawn by
  one ``rng.uniform`` call, as gymnasium does; goal x >= 0.5 and v >= 0; reward -1 on
  every step.

The kernels have no step cap; the episode loop (or the gymnasium Env) applies it.
The arithmetic follows gymnasium's expression order so that the floats agree exactly.
"""

from __future__ import annotations

import math

import numpy as np

from tamerbench.base.jit import kernel

MIN_POSITION = -1.2
MAX_POSITION = 0.6
MAX_SPEED = 0.07
GOAL_POSITION = 0.5
FORCE = 0.001
GRAVITY = 0.0025

RLLIB_START = (-0.7, -0.3)
"""Start interval of x in the ``rl-library`` variant (half-open)."""
GYM_START = (-0.6, -0.4)
"""Start interval of x in the ``gym`` variant (gymnasium's reset bounds)."""


@kernel
def mc_reset(state: np.ndarray, gym: bool, rng: np.random.Generator) -> None:
    """Write a start state into ``state`` (length 2), drawing one uniform from ``rng``.

    Args:
        state: float64 array ``[x, v]``, overwritten.
        gym: True for the ``gym`` variant, False for ``rl-library``.
        rng: The environment's generator.
    """
    if gym:
        state[0] = rng.uniform(GYM_START[0], GYM_START[1])
    else:
        state[0] = rng.uniform(RLLIB_START[0], RLLIB_START[1])
    state[1] = 0.0


@kernel
def mc_physics(state: np.ndarray, action: int) -> None:
    """Advance ``[x, v]`` in place by one step of the shared physics."""
    position = state[0]
    velocity = state[1]
    velocity += (action - 1) * FORCE + math.cos(3 * position) * (-GRAVITY)
    velocity = min(max(velocity, -MAX_SPEED), MAX_SPEED)
    position += velocity
    position = min(max(position, MIN_POSITION), MAX_POSITION)
    if position == MIN_POSITION and velocity < 0:
        velocity = 0.0
    state[0] = position
    state[1] = velocity


@kernel
def mc_step(state: np.ndarray, action: int, gym: bool) -> tuple[float, bool]:
    """Advance ``state`` in place by one step; return ``(reward, terminated)``.

    Args:
        state: float64 array ``[x, v]``, updated in place.
        action: 0 (left), 1 (none) or 2 (right).
        gym: True for the ``gym`` variant, False for ``rl-library``.

    Returns:
        The step's reward and whether the goal was reached.
    """
    mc_physics(state, action)
    if gym:
        return -1.0, bool(state[0] >= GOAL_POSITION and state[1] >= 0.0)
    goal = bool(state[0] >= GOAL_POSITION)
    return (0.0 if goal else -1.0), goal
