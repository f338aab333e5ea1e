"""Intervals of allowed numbers, for the run-parameter schema (see ``tamerbench.spec``)."""

from __future__ import annotations

from typing import NamedTuple

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
"""Every integer parameter must fit a signed 64-bit integer (the compiled loop's type)."""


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
        """Human-readable form, e.g. ``[0, 1]``, ``> 0`` or ``[1, 1000000]``."""
        lo, hi = _num(self.lo), _num(self.hi)
        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"{left}{lo}, {hi}{right}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {lo}"
        return f"{'<' if self.hi_open else '<='} {hi}"


def _num(x: float | None) -> str:
    """Integers exactly (``1000000``), other numbers in ``%g`` form."""
    return "" if x is None else str(x) if isinstance(x, int) else f"{x:g}"
