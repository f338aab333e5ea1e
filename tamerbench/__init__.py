"""tamerbench: a benchmark harness for TAMER+RL (Knox & Stone, AAMAS 2012) with simulated trainers."""

__version__ = "0.1.0"
