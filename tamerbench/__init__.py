"""tamerbench: a benchmark harness for TAMER+RL (Knox & Stone, AAMAS 2012).

Importing the package registers its gymnasium ids (``tamerbench/MountainCar-rllib-v0``,
...; :mod:`tamerbench.base.gym_ids`) and nothing else: the compiled engine (and numba, whose
cache :mod:`tamerbench.base.jit` configures) is imported only by the modules that need it, so
validating a study file stays fast.
"""

from tamerbench.base.gym_ids import register_envs

register_envs()

__version__ = "0.1.0"
