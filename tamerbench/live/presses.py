"""The press log of a session: every press received, and the reward log derived from it.

Two files, both rewritten whole (atomically) whenever they are saved:

- ``presses.csv``: one row per press the server received, in arrival order, with its
  times on both clocks (:data:`COLUMNS`);
- ``reward-log.csv``: the presses that fell on the simulated clock, as ``time,value`` rows:
  the replay trainer's time-mode format (:mod:`tamerbench.trainers.replay`), so the log
  is read back by ``trainer.preset = "replay"`` and by anything that accepts such a log.
"""

from __future__ import annotations

import csv
import io
import math
import threading
from collections.abc import Callable
from pathlib import Path
from typing import IO, NamedTuple

import numpy as np

from tamerbench.base.atomic import atomic_write
from tamerbench.trainers.core import LOG_COLUMNS, REPLAY_TIME
from tamerbench.trainers.replay import write_log


class Press(NamedTuple):
    """One press as received.

    Attributes:
        seq: Arrival order, from 0.
        value: +1 or -1.
        time: Simulated time (seconds since the session's first step), NaN if the press
            came when no step was shown (before the start or after the end).
        wall_time: Unix time of arrival at the server (seconds).
        wall_offset: Seconds since the session's first step was shown (monotonic clock).
        episode: Episode shown (1-based, the loop's numbering: sequential phase-1
            episodes, then counted episodes); 0 if none.
        step: Step of the episode shown (0-based); -1 if none.
        global_step: Step of the session shown (the clock's step index); -1 if none.
        training: Whether training was on for the step shown.
        client_ms: The page's ``performance.now()`` at the key press (milliseconds).
    """

    seq: int
    value: int
    time: float
    wall_time: float
    wall_offset: float
    episode: int
    step: int
    global_step: int
    training: bool
    client_ms: float


COLUMNS = Press._fields


class PressLog:
    """Thread-safe list of presses and the live replay log the learner reads."""

    def __init__(self) -> None:
        """An empty log."""
        self._lock = threading.Lock()
        self._presses: list[Press] = []

    def add(self, press: Press) -> Press:
        """Append ``press`` with the next sequence number; returns it as stored."""
        with self._lock:
            press = press._replace(seq=len(self._presses))
            self._presses.append(press)
            return press

    def presses(self) -> list[Press]:
        """A copy of every press so far."""
        with self._lock:
            return list(self._presses)

    def on_clock(self, t_end: float = math.inf) -> list[Press]:
        """Presses with a simulated time before ``t_end``, in arrival (= time) order."""
        return [p for p in self.presses() if not math.isnan(p.time) and p.time < t_end]

    def rows(self, on: list[Press] | None = None) -> np.ndarray:
        """The replay rows ``[time, -1, value]`` of every press on the clock (or of ``on``)."""
        on = self.on_clock() if on is None else on
        rows = np.full((len(on), LOG_COLUMNS), -1.0)
        rows[:, 0] = [p.time for p in on]
        rows[:, 2] = [p.value for p in on]
        return rows

    def save(self, folder: Path, log_name: str, presses_name: str = "presses.csv",
             schedule: np.ndarray | None = None) -> None:
        """Write the reward log and the press table (each atomically, whole).

        The reward log is a session log (:data:`tamerbench.trainers.replay.SESSION_COLUMNS`):
        each press with its global step and wall time, and ``schedule``'s training rows
        ``[step, on, time, wall_time]`` (the training control's changes).
        """
        on = self.on_clock()
        rows = self.rows(on)
        info = np.array([[p.global_step, p.wall_time] for p in on],
                        dtype=np.float64).reshape(-1, 2)
        sched = np.zeros((0, 4)) if schedule is None else schedule
        _atomic(folder / log_name, lambda p: write_log(p, REPLAY_TIME, rows, press_info=info,
                                                       schedule=sched))
        text = io.StringIO()
        w = csv.writer(text, lineterminator="\n")
        w.writerow(COLUMNS)
        for p in self.presses():
            w.writerow([_cell(v) for v in p])
        atomic_write(folder / presses_name, text.getvalue())


def _cell(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def _atomic(path: Path, write: Callable[[Path], None]) -> None:
    """Let ``write`` fill a temporary path, then move it into place (whole file or none)."""
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")

    def copy(fh: IO[bytes]) -> None:
        write(tmp)
        fh.write(tmp.read_bytes())

    try:
        atomic_write(path, copy)
    finally:
        tmp.unlink(missing_ok=True)
