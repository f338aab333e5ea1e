"""Progress of a study on stderr: a live bar on a terminal, plain periodic lines otherwise.

Shows runs done / total, elapsed time, an ETA (elapsed per finished run times the runs
left) and environment steps per second, summed from the ``steps`` the runs returned.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


def _clock(seconds: float) -> str:
    """``3725`` -> ``1:02:05``."""
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _rate(steps_per_second: float) -> str:
    """``1234567`` -> ``1.23M``."""
    for unit, size in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if steps_per_second >= size:
            return f"{steps_per_second / size:.2f}{unit}"
    return f"{steps_per_second:.0f}"


class Progress:
    """Reports runs done out of ``total``.

    Args:
        total: Runs to do in this session.
        enabled: ``False`` prints nothing.
        stream: Where to write (default: ``sys.stderr``).
        live: Redraw one line in place (default: whether ``stream`` is a TTY).
        interval: Seconds between plain lines when not live.
        clock: Monotonic time source, in seconds.
    """

    def __init__(self, total: int, enabled: bool = True, stream: TextIO | None = None,
                 live: bool | None = None, interval: float = 10.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.total, self.enabled, self.interval, self.clock = total, enabled, interval, clock
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self.done = self.steps = 0
        self.start = self.last = clock()

    def line(self) -> str:
        """The current status, e.g. ``12/40 runs  elapsed 0:00:12  ETA 0:00:28  1.20M steps/s``."""
        elapsed = self.clock() - self.start
        eta = _clock(elapsed / self.done * (self.total - self.done)) if self.done else "?"
        rate = _rate(self.steps / elapsed) if elapsed > 0 else "?"
        text = (f"{self.done}/{self.total} runs  elapsed {_clock(elapsed)}  ETA {eta}  "
                f"{rate} steps/s")
        if not self.live:
            return text
        width = 24
        filled = width * self.done // max(self.total, 1)
        return f"[{'#' * filled}{'.' * (width - filled)}] {text}"

    def update(self, runs: int = 1, steps: int = 0) -> None:
        """Count finished runs and their environment steps; redraw if due."""
        self.done += runs
        self.steps += int(steps)
        self.tick()

    def tick(self) -> None:
        """Redraw: live bars at most every 0.2 s, plain lines every ``interval`` seconds."""
        now = self.clock()
        if now - self.last >= (0.2 if self.live else self.interval):
            self._show()
            self.last = now

    def close(self) -> None:
        """Print the final status (and end the live line)."""
        self._show()
        if self.enabled and self.live:
            self.stream.write("\n")
            self.stream.flush()

    def _show(self) -> None:
        if not self.enabled:
            return
        self.stream.write(f"\r{self.line()}\x1b[K" if self.live else f"{self.line()}\n")
        self.stream.flush()
