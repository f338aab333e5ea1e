"""The gymnasium ids of the tasks, registered without importing the compiled code.

``import tamerbench`` calls :func:`register_envs`. Each id names its Env class by an
entry-point string (``"tamerbench.tasks.envs:MountainCarEnv"``), so gymnasium imports the
tasks, and numba with them, only when ``gymnasium.make`` builds an environment. Imports
nothing of the package.
"""

from __future__ import annotations

import gymnasium

__all__ = ["SIMULATOR_IDS", "register_envs"]

SIMULATOR_IDS = {
    ("mountain_car", "rl-library"): "tamerbench/MountainCar-rllib-v0",
    ("mountain_car", "gym"): "tamerbench/MountainCar-gym-v0",
    ("cart_pole", "rl-library"): "tamerbench/CartPole-rllib-v0",
    ("cart_pole", "gym"): "tamerbench/CartPole-gym-v0",
}
"""The gymnasium id of every (task, variant)."""

_ENTRY_POINTS = {
    "mountain_car": "tamerbench.tasks.envs:MountainCarEnv",
    "cart_pole": "tamerbench.tasks.envs:CartPoleEnv",
}
_REWARD_THRESHOLDS = {("mountain_car", "gym"): -110.0, ("cart_pole", "gym"): 475.0}


def register_envs() -> None:
    """Register the four ids of :data:`SIMULATOR_IDS`; ids already registered are kept."""
    for (task, variant), env_id in SIMULATOR_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point=_ENTRY_POINTS[task],
            reward_threshold=_REWARD_THRESHOLDS.get((task, variant)),
            kwargs={"variant": variant},
        )
