"""Allowed values of the simulated trainer's parameters (no dependencies).

:class:`tamerbench.spec.TrainerParams` declares these in its field metadata, which the
study layer (:mod:`tamerbench.study`) reads to validate ``[defaults.trainer]`` keys. This
module imports nothing from the package, so ``spec`` can use it without an import cycle.

:class:`Interval` has the interface of ``tamerbench.study.Range`` (``in`` and
``describe()``); it is repeated here only because ``study`` imports ``spec``.
"""

from __future__ import annotations

from typing import NamedTuple

KNOWLEDGE = ("oracle", "noisy", "partial")
"""Trainer knowledge: the oracle Q, the oracle plus smooth noise, or a partly trained Q."""
JUDGEMENTS = ("threshold", "boltzmann")
"""How the judged action's normalised advantage becomes approval or disapproval."""
DELAYS = ("fixed", "uniform", "gamma", "lognormal")
"""Families of the trainer's true reaction delay."""
PRESS_MODES = ("separate", "combined")
"""Multiple presses as one +/-1 event each, or as one event of value +/-presses."""


class Interval(NamedTuple):
    """An interval of allowed numbers; ``None`` bounds are unbounded (as ``study.Range``)."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, x: object) -> bool:
        """Whether the number ``x`` lies in the interval."""
        assert isinstance(x, int | float)
        above = self.lo is None or (x > self.lo if self.lo_open else x >= self.lo)
        below = self.hi is None or (x < self.hi if self.hi_open else x <= self.hi)
        return above and below

    def describe(self) -> str:
        """Human-readable form, e.g. ``[0, 1]`` or ``> 0``."""
        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"{left}{self.lo:g}, {self.hi:g}{right}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        return f"{'<' if self.hi_open else '<='} {self.hi:g}"


PROBABILITY = Interval(0, 1)
NON_NEGATIVE = Interval(0)
POSITIVE = Interval(0, lo_open=True)
PRESSES = Interval(1, 3)
