"""The two tasks, mountain car and cart pole, each in two variants.

Variants (docs/engine.md §Tasks):

- ``rl-library``: the environment copy Knox's experiments used.
- ``gym``: bit-identical to gymnasium's ``MountainCar-v0`` / ``CartPole-v1`` for the same
  seed and actions.

The engine's compiled loop calls :func:`env_reset` and :func:`env_step` with the integer
codes of :data:`TASK_CODES` and :data:`VARIANT_CODES`. These kernels are pure dynamics: the
step cap (``tamerbench.spec.VARIANT_DEFAULTS``) is applied by the caller.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tamerbench.base.jit import kernel
from tamerbench.spec import TASKS, VARIANTS
from tamerbench.tasks.cart_pole import CP_FORCE_NOISE, THETA_THRESHOLD, cp_reset, cp_step
from tamerbench.tasks.mountain_car import mc_reset, mc_step

TASK_CODES = {n: i for i, n in enumerate(TASKS)}
VARIANT_CODES = {n: i for i, n in enumerate(VARIANTS)}

_MOUNTAIN_CAR = TASK_CODES["mountain_car"]
_CART_POLE = TASK_CODES["cart_pole"]
_GYM = VARIANT_CODES["gym"]


class TaskInfo(NamedTuple):
    """Sizes and feature bounds of a task.

    Attributes:
        obs_dim: Length of the state vector.
        n_actions: Number of discrete actions.
        low: float64 lower bounds used to normalise RBF features (not limits of the state).
        high: float64 upper bounds used to normalise RBF features (not limits of the state).
    """

    obs_dim: int
    n_actions: int
    low: np.ndarray
    high: np.ndarray


_BOUNDS = {
    # Mountain car: the physical limits, which are also the bounds of Knox's human models.
    "mountain_car": (3, (-1.2, -0.07), (0.6, 0.07)),
    # Cart pole: x to the failure limit, x_dot +-3 m/s, theta to the 12 degree failure
    # angle, theta_dot +-3.5 rad/s. Velocities can leave these ranges; the RBFs then just
    # see a state beyond the outermost means.
    "cart_pole": (2, (-2.4, -3.0, -THETA_THRESHOLD, -3.5), (2.4, 3.0, THETA_THRESHOLD, 3.5)),
}


def task_info(task: str) -> TaskInfo:
    """Return the :class:`TaskInfo` of ``task`` ("mountain_car" or "cart_pole").

    The bounds are fresh arrays on every call, so callers may modify them.

    Raises:
        ValueError: If ``task`` is not a known task.
    """
    if task not in _BOUNDS:
        raise ValueError(f"task: unknown task {task!r}; allowed: {', '.join(TASK_CODES)}")
    n_actions, low, high = _BOUNDS[task]
    low_arr = np.array(low, dtype=np.float64)
    return TaskInfo(low_arr.size, n_actions, low_arr, np.array(high, dtype=np.float64))


@kernel
def env_reset(task: int, variant: int, state: np.ndarray, rng: np.random.Generator) -> None:
    """Write the start state of (task, variant) into ``state`` (float64, length obs_dim).

    Args:
        task: A value of :data:`TASK_CODES`.
        variant: A value of :data:`VARIANT_CODES`.
        state: The state array, overwritten.
        rng: The environment's generator.
    """
    if task == _MOUNTAIN_CAR:
        mc_reset(state, variant == _GYM, rng)
    elif task == _CART_POLE:
        cp_reset(state, variant == _GYM, rng)
    else:
        raise ValueError("unknown task code")


@kernel
def env_step(
    task: int, variant: int, state: np.ndarray, action: int, rng: np.random.Generator
) -> tuple[float, bool]:
    """Advance ``state`` in place by one step of (task, variant); no step cap.

    Cart pole's ``rl-library`` variant uses the force noise ``CP_FORCE_NOISE``.

    Args:
        task: A value of :data:`TASK_CODES`.
        variant: A value of :data:`VARIANT_CODES`.
        state: The state array, updated in place.
        action: The discrete action.
        rng: The environment's generator.

    Returns:
        ``(reward, terminated)``; terminated is the task's own end (goal or failure).
    """
    if task == _MOUNTAIN_CAR:
        return mc_step(state, action, variant == _GYM)
    if task == _CART_POLE:
        return cp_step(state, action, variant == _GYM, CP_FORCE_NOISE, rng)
    raise ValueError("unknown task code")


