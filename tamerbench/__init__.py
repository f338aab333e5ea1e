"""tamerbench: a benchmark harness for TAMER+RL (Knox & Stone, AAMAS 2012).

Importing the package registers its gymnasium ids (``tamerbench/MountainCar-rllib-v0``, ...).
"""

import tamerbench.tasks  # noqa: F401  (registers the gymnasium ids)

__version__ = "0.1.0"
