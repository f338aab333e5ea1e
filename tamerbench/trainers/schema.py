"""Allowed values of the simulated trainer's parameters (no dependencies).

:class:`tamerbench.spec.TrainerParams` declares these in its field metadata, which the
study layer (:mod:`tamerbench.study`) reads to validate ``[defaults.trainer]`` keys. It
imports only :mod:`tamerbench.ranges`, so ``spec`` can use it without an import cycle;
``Interval`` is :class:`tamerbench.ranges.Range`.
"""

from __future__ import annotations

from tamerbench.ranges import Range as Interval

KNOWLEDGE = ("oracle", "noisy", "partial")
"""Trainer knowledge: the oracle Q, the oracle plus smooth noise, or a partly trained Q."""
JUDGEMENTS = ("threshold", "boltzmann")
"""How the judged action's normalised advantage becomes approval or disapproval."""
DELAYS = ("fixed", "uniform", "gamma", "lognormal")
"""Families of the trainer's true reaction delay."""
PRESS_MODES = ("separate", "combined")
"""Multiple presses as one +/-1 event each, or as one event of value +/-presses."""


PROBABILITY = Interval(0, 1)
NON_NEGATIVE = Interval(0)
POSITIVE = Interval(0, lo_open=True)
PRESSES = Interval(1, 3)
