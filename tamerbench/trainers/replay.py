"""Replay a recorded log of reward events instead of simulating a trainer.

Log formats (docs/trainers.md), chosen by the file suffix:

* CSV (``.csv``) with a header row, either ``time,value`` (time mode: ``time`` in seconds
  since the start of the run on the simulated clock) or ``episode,step,value`` (step mode:
  ``episode`` 1-based as passed by the loop, ``step`` 0-based within the episode). Blank
  lines and lines starting with ``#`` are ignored.
* JSONL (``.jsonl``): one JSON object per line with the same keys (``{"time": 1.4,
  "value": 1}`` or ``{"episode": 1, "step": 7, "value": -1}``); every line uses one mode.

Values are finite non-zero numbers (one event each; +/-1 is one press). Time mode: the
trainer emits, during the step ``[t, t + step_seconds)``, every event whose time falls in
that window, delivered at exactly that time, with judged time NaN (unknown). Events of
steps during which the trainer is not called (training off) are skipped. Step mode: the
events of (episode, step) are emitted when the loop judges that step, delivered at
``t + D`` with D from the trainer's delay distribution, judged time ``t``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from tamerbench._jit import kernel
from tamerbench.trainers.core import (
    LOG_COLUMNS,
    P_BUDGET_PRESSES,
    REPLAY_STEP,
    REPLAY_TIME,
    S_CURSOR,
    S_EVENTS,
    S_PRESSES,
    Trainer,
)
from tamerbench.trainers.model import sample_delay
from tamerbench.trainers.queue import EventQueue, queue_push

MODES = {("time", "value"): REPLAY_TIME, ("episode", "step", "value"): REPLAY_STEP}
"""Accepted column sets, in order, and the replay mode each selects."""


def _bad(path: Path, line: int, why: str) -> ValueError:
    return ValueError(f"{path}: line {line}: {why}")


def _number(path: Path, line: int, key: str, text: object, integer: bool) -> float:
    """A finite number (an integer >= 0 or >= 1 for steps/episodes) from a log field."""
    try:
        if isinstance(text, bool):
            raise ValueError
        x = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise _bad(path, line, f"{key} must be a number, got {text!r}") from None
    if not math.isfinite(x):
        raise _bad(path, line, f"{key} must be finite, got {text!r}")
    if integer and (x != int(x) or x < (1 if key == "episode" else 0)):
        low = 1 if key == "episode" else 0
        raise _bad(path, line, f"{key} must be an integer >= {low}, got {text!r}")
    if key == "time" and x < 0.0:
        raise _bad(path, line, f"time must be non-negative, got {text!r}")
    if key == "value" and x == 0.0:
        raise _bad(path, line, "value must be non-zero")
    return x


def _row(path: Path, line: int, fields: dict[str, object], keys: tuple[str, ...]) -> list[float]:
    """One log row ``[time, -1, value]`` or ``[episode, step, value]``."""
    got = tuple(fields)
    if set(got) != set(keys):
        raise _bad(path, line, f"expected keys {', '.join(keys)}, got {', '.join(got) or 'none'}")
    nums = [_number(path, line, k, fields[k], k in ("episode", "step")) for k in keys]
    return [nums[0], -1.0, nums[1]] if len(keys) == 2 else nums


def _mode_of(path: Path, line: int, keys: tuple[str, ...]) -> tuple[str, ...]:
    for cols in MODES:
        if set(keys) == set(cols):
            return cols
    allowed = " or ".join(",".join(c) for c in MODES)
    raise _bad(path, line, f"unknown columns {','.join(keys)}; expected {allowed}")


def _read_csv(path: Path) -> tuple[tuple[str, ...], list[list[float]]]:
    rows: list[list[float]] = []
    cols: tuple[str, ...] = ()
    with path.open(newline="", encoding="utf-8") as f:
        for line, rec in enumerate(csv.reader(f), start=1):
            if not rec or not "".join(rec).strip() or rec[0].lstrip().startswith("#"):
                continue
            rec = [x.strip() for x in rec]
            if not cols:
                cols = _mode_of(path, line, tuple(rec))
                header = tuple(rec)
                continue
            if len(rec) != len(header):
                raise _bad(path, line, f"expected {len(header)} fields, got {len(rec)}")
            rows.append(_row(path, line, dict(zip(header, rec, strict=True)), cols))
    if not cols:
        raise _bad(path, 1, "empty log: no header row")
    return cols, rows


def _read_jsonl(path: Path) -> tuple[tuple[str, ...], list[list[float]]]:
    rows: list[list[float]] = []
    cols: tuple[str, ...] = ()
    with path.open(encoding="utf-8") as f:
        for line, text in enumerate(f, start=1):
            if not text.strip():
                continue
            try:
                obj = json.loads(text)
            except json.JSONDecodeError as exc:
                raise _bad(path, line, f"not valid JSON: {exc.msg}") from None
            if not isinstance(obj, dict):
                raise _bad(path, line, "expected a JSON object")
            mode = _mode_of(path, line, tuple(obj))
            if cols and mode != cols:
                raise _bad(path, line, f"mixes modes: {','.join(mode)} after {','.join(cols)}")
            cols = mode
            rows.append(_row(path, line, obj, cols))
    if not cols:
        raise _bad(path, 1, "empty log: no events")
    return cols, rows


def load_log(path: str | Path) -> tuple[int, np.ndarray]:
    """Parse a reward log: ``(mode, rows)``, rows sorted stably by time or (episode, step).

    Raises:
        ValueError: ``"<file>: line <n>: <what is wrong>"`` on bad input.
    """
    path = Path(path)
    if path.suffix.lower() == ".csv":
        cols, rows = _read_csv(path)
    elif path.suffix.lower() == ".jsonl":
        cols, rows = _read_jsonl(path)
    else:
        raise ValueError(f"{path}: unknown log format {path.suffix!r}; expected .csv or .jsonl")
    log = np.array(rows, dtype=np.float64).reshape(-1, LOG_COLUMNS)
    order = np.lexsort((log[:, 1], log[:, 0]))
    return MODES[cols], np.ascontiguousarray(log[order])


def write_log(path: str | Path, mode: int, log: np.ndarray) -> None:
    """Write rows as :func:`load_log` reads them (CSV or JSONL by suffix)."""
    path = Path(path)
    keys = ("time", "value") if mode == REPLAY_TIME else ("episode", "step", "value")
    cols = (0, 2) if mode == REPLAY_TIME else (0, 1, 2)
    recs = [{k: (int(r[c]) if k in ("episode", "step") else float(r[c]))
             for k, c in zip(keys, cols, strict=True)} for r in log]
    if path.suffix.lower() == ".jsonl":
        path.write_text("".join(json.dumps(r) + "\n" for r in recs), encoding="utf-8")
        return
    lines = [",".join(keys)] + [",".join(repr(r[k]) for k in keys) for r in recs]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


@kernel
def _before(log: np.ndarray, i: int, episode: int, step: int) -> bool:
    """Whether log row ``i`` judges a step before (episode, step)."""
    return log[i, 0] < episode or (log[i, 0] == episode and log[i, 1] < step)


@kernel
def _budget_left(tr: Trainer, pending: int) -> bool:
    """Whether one more press fits in the run's press budget (0: no limit)."""
    cap = tr.params[P_BUDGET_PRESSES]
    return cap <= 0.0 or tr.state[S_PRESSES] + pending < cap


@kernel
def replay_emit(tr: Trainer, t: float, episode: int, step: int, rng: np.random.Generator,
                queue: EventQueue, mode: int) -> int:
    """Queue the logged events of the step starting at ``t`` (see the module docstring)."""
    log, st = tr.log, tr.state
    i, n, events = int(st[S_CURSOR]), log.shape[0], 0
    if mode == REPLAY_TIME:
        end = t + tr.step_seconds
        while i < n and log[i, 0] < end:
            if log[i, 0] >= t and queue.count[0] < queue.t.shape[0] and \
                    _budget_left(tr, events):
                queue_push(queue, log[i, 0], log[i, 2], np.nan)
                events += 1
            i += 1
    else:
        while i < n and _before(log, i, episode, step):
            i += 1
        while i < n and log[i, 0] == episode and log[i, 1] == step:
            if queue.count[0] < queue.t.shape[0] and _budget_left(tr, events):
                queue_push(queue, t + sample_delay(tr.params, rng), log[i, 2], t)
                events += 1
            i += 1
    st[S_CURSOR] = i
    st[S_EVENTS] += events
    st[S_PRESSES] += events
    return events
