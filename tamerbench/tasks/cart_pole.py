"""Cart pole: compiled start and step kernels for both variants.

The physics are the same in every variant (docs/engine.md §Tasks): gravity 9.8, cart
mass 1.0, pole mass 0.1, pole half-length 0.5, force magnitude 10, time step 0.02 s,
explicit Euler integration. The episode fails when |theta| > 12 degrees (gymnasium's
``12 * 2 * pi / 360`` rad) or |x| > 2.4.

Actions: 0 = push left, 1 = push right. The state is a float64 array
``[x, x_dot, theta, theta_dot]`` that the kernels read and write in place.

Variants:

- ``rl-library`` (Knox's copy): x, x_dot ~ U[-0.5, 0.5); theta, theta_dot ~
  U[-1/16, 1/16) rad, drawn in that order. Reward +1 per step and -1 on the failure step.
  Force noise: every step draws one U ~ U[0, 1) and applies
  ``force = +-10 + 10 * 2 * (U - 0.5) * noise``; the engine uses ``noise = CP_FORCE_NOISE``.
  The draw happens even when ``noise = 0``, so the stream does not depend on the noise.
- ``gym``: bit-identical to gymnasium 1.x ``CartPole-v1`` with default options: all four
  ~ U(-0.05, 0.05), drawn one after the other exactly as
  ``uniform(low=-0.05, high=0.05, size=(4,))`` does; reward +1 on every step, including
  the terminating one; no force noise and no draws while stepping.

The kernels have no step cap; the episode loop (or the gymnasium Env) applies it.
The arithmetic follows gymnasium's expression order so that the floats agree exactly.
"""

from __future__ import annotations

import math

import numpy as np

from tamerbench.base.jit import kernel

GRAVITY = 9.8
MASSCART = 1.0
MASSPOLE = 0.1
TOTAL_MASS = MASSPOLE + MASSCART
LENGTH = 0.5
"""Half the pole's length, as in gymnasium."""
POLEMASS_LENGTH = MASSPOLE * LENGTH
FORCE_MAG = 10.0
TAU = 0.02
THETA_THRESHOLD = 12 * 2 * math.pi / 360
X_THRESHOLD = 2.4

CP_FORCE_NOISE = 1.0
"""Default force-noise level of the ``rl-library`` variant (Knox's copy uses 1.0)."""
RLLIB_START = (0.5, 0.5, 1.0 / 16.0, 1.0 / 16.0)
"""Half-widths of the ``rl-library`` start intervals of x, x_dot, theta, theta_dot."""
GYM_START = 0.05
"""Half-width of the ``gym`` start interval of every state variable."""


@kernel
def cp_reset(state: np.ndarray, gym: bool, rng: np.random.Generator) -> None:
    """Write a start state into ``state`` (length 4), drawing four uniforms from ``rng``.

    Args:
        state: float64 array ``[x, x_dot, theta, theta_dot]``, overwritten.
        gym: True for the ``gym`` variant, False for ``rl-library``.
        rng: The environment's generator.
    """
    for i in range(4):
        half = GYM_START if gym else RLLIB_START[i]
        state[i] = rng.uniform(-half, half)


@kernel
def cp_physics(state: np.ndarray, force: float) -> None:
    """Advance ``state`` in place by one Euler step under ``force`` (gymnasium's formulas)."""
    x, x_dot, theta, theta_dot = state[0], state[1], state[2], state[3]
    costheta = math.cos(theta)
    sintheta = math.sin(theta)
    temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS
    thetaacc = (GRAVITY * sintheta - costheta * temp) / (
        LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS)
    )
    xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS
    state[0] = x + TAU * x_dot
    state[1] = x_dot + TAU * xacc
    state[2] = theta + TAU * theta_dot
    state[3] = theta_dot + TAU * thetaacc


@kernel
def cp_failed(state: np.ndarray) -> bool:
    """Whether the pole has fallen past 12 degrees or the cart has left [-2.4, 2.4]."""
    x, theta = state[0], state[2]
    return bool(
        x < -X_THRESHOLD or x > X_THRESHOLD or theta < -THETA_THRESHOLD or theta > THETA_THRESHOLD
    )


@kernel
def cp_step(
    state: np.ndarray, action: int, gym: bool, noise: float, rng: np.random.Generator
) -> tuple[float, bool]:
    """Advance ``state`` in place by one step; return ``(reward, terminated)``.

    Args:
        state: float64 array ``[x, x_dot, theta, theta_dot]``, updated in place.
        action: 0 (push left) or 1 (push right).
        gym: True for the ``gym`` variant, False for ``rl-library``.
        noise: Force-noise level of the ``rl-library`` variant (ignored by ``gym``).
        rng: The environment's generator (one draw per ``rl-library`` step).

    Returns:
        The step's reward and whether the episode failed on this step.
    """
    force = FORCE_MAG if action == 1 else -FORCE_MAG
    if not gym:
        force += FORCE_MAG * 2.0 * (rng.random() - 0.5) * noise
    cp_physics(state, force)
    failed = cp_failed(state)
    if gym:
        return 1.0, failed
    return (-1.0 if failed else 1.0), failed
