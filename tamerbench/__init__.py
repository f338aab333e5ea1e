"""tamerbench: a benchmark harness for TAMER+RL (Knox & Stone, AAMAS 2012).

Importing the package registers its gymnasium ids (``tamerbench/MountainCar-rllib-v0``, ...).
"""

from tamerbench import _numba_cache

_numba_cache.configure()  # before any compiled function is defined

import tamerbench.tasks  # noqa: E402, F401  (registers the gymnasium ids)

__version__ = "0.1.0"
