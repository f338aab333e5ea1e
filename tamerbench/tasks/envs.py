"""gymnasium Env classes over the same compiled kernels as the engine, and their ids.

Registered ids (by :func:`tamerbench.base.gym_ids.register_envs`, called by ``import tamerbench``):

- ``tamerbench/MountainCar-rllib-v0``, ``tamerbench/MountainCar-gym-v0``
- ``tamerbench/CartPole-rllib-v0``, ``tamerbench/CartPole-gym-v0``

Step caps: each Env applies its own cap (``max_steps``), either as termination or as
truncation (``cap_terminal``), with the variant's defaults from
``tamerbench.spec.VARIANT_DEFAULTS``. The ids are therefore registered without
``max_episode_steps``, so ``gymnasium.make`` adds no ``TimeLimit`` wrapper; a cap flagged
terminal could not be expressed by one. For the gym variants the defaults (200 and 500
steps, truncation) reproduce what ``TimeLimit`` does for ``MountainCar-v0`` and
``CartPole-v1``. Override them with ``gymnasium.make(id, max_steps=..., cap_terminal=...)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import logger, spaces

from tamerbench.spec import VARIANT_DEFAULTS, VARIANTS
from tamerbench.tasks import cart_pole, mountain_car


class _TaskEnv(gymnasium.Env[np.ndarray, np.int64]):
    """Shared reset, step and cap handling; subclasses supply the kernels and spaces."""

    metadata: dict[str, Any] = {"render_modes": []}
    task = ""

    def __init__(
        self, variant: str, max_steps: int | None, cap_terminal: bool | None,
        action_space: spaces.Discrete, observation_space: spaces.Box,
    ) -> None:
        if variant not in VARIANTS:
            allowed = ", ".join(VARIANTS)
            raise ValueError(f"variant: unknown variant {variant!r}; allowed: {allowed}")
        defaults = VARIANT_DEFAULTS[(self.task, variant)]
        self.variant = variant
        self.max_steps = int(defaults["max_steps"] if max_steps is None else max_steps)
        self.cap_terminal = bool(defaults["cap_terminal"] if cap_terminal is None else cap_terminal)
        if self.max_steps < 1:
            raise ValueError(f"max_steps: must be at least 1, got {self.max_steps}")
        self._gym = variant == "gym"
        self.action_space = action_space
        self.observation_space = observation_space
        self._state = np.zeros(self.observation_space.shape, dtype=np.float64)
        self._steps = -1  # -1 until the first reset

    def _reset_kernel(self) -> None:
        raise NotImplementedError

    def _step_kernel(self, action: int) -> tuple[float, bool]:
        raise NotImplementedError

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw a start state from ``self.np_random``; ``options`` is accepted and unused."""
        super().reset(seed=seed)
        self._reset_kernel()
        self._steps = 0
        return self._state.astype(np.float32), {}

    def step(self, action: np.int64 | int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one step; the cap ends the episode as configured by ``cap_terminal``."""
        if self._steps < 0:
            raise gymnasium.error.ResetNeeded("Call reset before step.")
        if not self.action_space.contains(action):
            raise ValueError(f"{action!r} ({type(action)}) invalid")
        reward, terminated = self._step_kernel(int(action))
        self._steps += 1
        capped = self._steps >= self.max_steps
        terminated = bool(terminated) or (capped and self.cap_terminal)
        truncated = capped and not self.cap_terminal
        return self._state.astype(np.float32), float(reward), terminated, truncated, {}


class MountainCarEnv(_TaskEnv):
    """Mountain car (Moore 1990; Sutton & Barto 1998) on tamerbench's compiled kernels.

    Observation:
        ``Box([-1.2, -0.07], [0.6, 0.07], float32)``: the car's position x and velocity v.
        The state itself is float64; observations are its float32 cast.

    Actions:
        ``Discrete(3)``: 0 = push left, 1 = no push, 2 = push right.

    Dynamics:
        v += (a - 1) * 0.001 - 0.0025 * cos(3x), clipped to [-0.07, 0.07]; x += v, clipped
        to [-1.2, 0.6]; v = 0 when the car is at the left wall moving left. Identical in
        both variants (``tamerbench.tasks.mountain_car``).

    Reward:
        ``rl-library``: -1 per step, 0 on the step that reaches the goal.
        ``gym``: -1 on every step.

    Start:
        v = 0 and x ~ U[-0.7, -0.3) (``rl-library``) or x ~ U[-0.6, -0.4] (``gym``, drawn
        exactly as gymnasium's ``MountainCar-v0`` does).

    Episode end:
        Termination at the goal: x >= 0.5 (``rl-library``) or x >= 0.5 and v >= 0
        (``gym``). The step cap ``max_steps`` (default 500 for ``rl-library``, flagged
        terminal; 200 for ``gym``, flagged truncation) ends the episode as set by
        ``cap_terminal``.

    Version history:
        v0: Initial release. ``tamerbench/MountainCar-gym-v0`` matches gymnasium 1.x
        ``MountainCar-v0`` bit for bit (observations, rewards, flags) for the same seeds
        and actions with default reset options.

    Args:
        variant: "rl-library" or "gym".
        max_steps: Step cap per episode (the variant's default if None).
        cap_terminal: Whether the cap is termination rather than truncation (variant default
            if None).
    """

    task = "mountain_car"

    def __init__(
        self, variant: str = "rl-library", max_steps: int | None = None,
        cap_terminal: bool | None = None,
    ) -> None:
        low = np.array([mountain_car.MIN_POSITION, -mountain_car.MAX_SPEED], dtype=np.float32)
        high = np.array([mountain_car.MAX_POSITION, mountain_car.MAX_SPEED], dtype=np.float32)
        space = spaces.Box(low, high, dtype=np.float32)
        super().__init__(variant, max_steps, cap_terminal, spaces.Discrete(3), space)

    def _reset_kernel(self) -> None:
        mountain_car.mc_reset(self._state, self._gym, self.np_random)

    def _step_kernel(self, action: int) -> tuple[float, bool]:
        return mountain_car.mc_step(self._state, action, self._gym)


def _cart_pole_space() -> spaces.Box:
    """Gymnasium CartPole's observation space: x to ±4.8, theta to ±24°, velocities free."""
    high = np.array(
        [cart_pole.X_THRESHOLD * 2, np.inf, cart_pole.THETA_THRESHOLD * 2, np.inf],
        dtype=np.float32,
    )
    return spaces.Box(-high, high, dtype=np.float32)


class CartPoleEnv(_TaskEnv):
    """Cart pole (Barto, Sutton & Anderson 1983) on tamerbench's compiled kernels.

    Observation:
        ``Box`` of float32 ``[x, x_dot, theta, theta_dot]`` with gymnasium's bounds
        (±4.8, ±inf, ±24°, ±inf). The state itself is float64.

    Actions:
        ``Discrete(2)``: 0 = push left, 1 = push right, with force 10 N.

    Dynamics:
        gymnasium's equations (gravity 9.8, cart 1.0 kg, pole 0.1 kg, half-length 0.5 m,
        tau 0.02 s, explicit Euler), identical in both variants. ``rl-library`` adds force
        noise ``10 * 2 * (U - 0.5) * force_noise`` with U ~ U[0, 1) drawn every step.

    Reward:
        ``rl-library``: +1 per step, -1 on the failure step.
        ``gym``: +1 on every step, including the terminating one (gymnasium's default);
        like gymnasium, 0 on steps taken after termination without a reset.

    Start:
        ``rl-library``: x, x_dot ~ U[-0.5, 0.5), theta, theta_dot ~ U[-1/16, 1/16) rad.
        ``gym``: all four ~ U(-0.05, 0.05), drawn exactly as gymnasium's ``CartPole-v1``.

    Episode end:
        Termination when |theta| > 12° or |x| > 2.4. The step cap ``max_steps`` (default
        300 for ``rl-library``, flagged terminal; 500 for ``gym``, flagged truncation) ends
        the episode as set by ``cap_terminal``.

    Version history:
        v0: Initial release. ``tamerbench/CartPole-gym-v0`` matches gymnasium 1.x
        ``CartPole-v1`` bit for bit (observations, rewards, flags) for the same seeds and
        actions with default options.

    Args:
        variant: "rl-library" or "gym".
        max_steps: Step cap per episode (the variant's default if None).
        cap_terminal: Whether the cap is termination rather than truncation (variant default
            if None).
        force_noise: Force-noise level of the ``rl-library`` variant (ignored by ``gym``).
    """

    task = "cart_pole"

    def __init__(
        self, variant: str = "rl-library", max_steps: int | None = None,
        cap_terminal: bool | None = None, force_noise: float = cart_pole.CP_FORCE_NOISE,
    ) -> None:
        super().__init__(variant, max_steps, cap_terminal, spaces.Discrete(2), _cart_pole_space())
        self.force_noise = float(force_noise)
        self._steps_beyond_terminated: int | None = None

    def _reset_kernel(self) -> None:
        cart_pole.cp_reset(self._state, self._gym, self.np_random)
        self._steps_beyond_terminated = None

    def _step_kernel(self, action: int) -> tuple[float, bool]:
        reward, failed = cart_pole.cp_step(
            self._state, action, self._gym, self.force_noise, self.np_random
        )
        if failed and self._gym:
            reward = self._after_termination(reward)
        return reward, failed

    def _after_termination(self, reward: float) -> float:
        """Gymnasium CartPole's rule: reward 0 on failed steps after the first one."""
        if self._steps_beyond_terminated is None:
            self._steps_beyond_terminated = 0
            return reward
        if self._steps_beyond_terminated == 0:
            logger.warn("step() called after terminated = True; call reset() (reward is 0).")
        self._steps_beyond_terminated += 1
        return 0.0
