"""Intervals of allowed numbers, for validating study-file values (see ``tamerbench.study``)."""

from __future__ import annotations

from typing import NamedTuple


class Range(NamedTuple):
    """An interval of allowed numbers; ``None`` bounds are unbounded."""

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
