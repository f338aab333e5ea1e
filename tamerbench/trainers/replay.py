"""Replay a recorded log of reward events instead of simulating a trainer.

Log formats (docs/trainers.md), chosen by the file suffix:

* CSV (``.csv``) with a header row, either ``time,value`` (time mode: ``time`` in seconds
  since the start of the run on the simulated clock) or ``episode,step,value`` (step mode:
  ``episode`` 1-based as passed by the loop, ``step`` 0-based within the episode). Blank
  lines and lines starting with ``#`` are ignored.
* JSONL (``.jsonl``): one JSON object per line with the same keys (``{"time": 1.4,
  "value": 1}`` or ``{"episode": 1, "step": 7, "value": -1}``); every line uses one mode.

A time-mode log may instead have the columns ``time,value,kind,step,wall_time``: a live
session's log (:mod:`tamerbench.live`). ``kind = "press"`` rows are events as above (their
``step``, the session's global step index, and ``wall_time``, Unix seconds, are what the
session saw; either may be empty). ``kind = "training"`` rows are the session's
start/stop training control: from global step ``step`` on (simulated time ``time``, the
step's start), the control is on (``value = 1``) or off (``value = 0``); before the first
such row it is on. :func:`load_schedule` returns them; the run applies them per step
(:func:`tamerbench.engine.loop.prepare`).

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

from tamerbench.base.jit import kernel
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

SESSION_COLUMNS = ("time", "value", "kind", "step", "wall_time")
"""Columns of a live session's time-mode log: presses and training-control rows."""
MODES = {("time", "value"): REPLAY_TIME, ("episode", "step", "value"): REPLAY_STEP,
         SESSION_COLUMNS: REPLAY_TIME}
"""Accepted column sets, in order, and the replay mode each selects."""
KINDS = ("press", "training")
"""Row kinds of a session log (:data:`SESSION_COLUMNS`)."""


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


def _optional(path: Path, line: int, key: str, text: object) -> float:
    """An optional number of a session row: NaN when empty (or null in JSONL)."""
    if text is None or (isinstance(text, str) and not text.strip()):
        return math.nan
    return _number(path, line, key, text, key == "step")


def _session_row(path: Path, line: int, fields: dict[str, object]) -> tuple[str, list[float]]:
    """A session row: ``("press", [time, -1, value])`` or a training row.

    A training row is ``("training", [step, on, time, wall_time])``.
    """
    kind = str(fields["kind"]).strip()
    if kind not in KINDS:
        raise _bad(path, line, f"kind must be {' or '.join(KINDS)}, got {fields['kind']!r}")
    t = _number(path, line, "time", fields["time"], False)
    step = _optional(path, line, "step", fields["step"])
    wall = _optional(path, line, "wall_time", fields["wall_time"])
    if kind == "press":
        return kind, [t, -1.0, _number(path, line, "value", fields["value"], False)]
    value = fields["value"]
    on = {"1": 1.0, "0": 0.0, 1: 1.0, 0: 0.0}.get(value if isinstance(value, int | str) and
                                                 not isinstance(value, bool) else None)
    if on is None:
        raise _bad(path, line, f"a training row's value must be 1 (on) or 0 (off), "
                               f"got {value!r}")
    if math.isnan(step):
        raise _bad(path, line, "a training row needs its step (the global step index)")
    return kind, [step, on, t, wall]


def _row(path: Path, line: int, fields: dict[str, object], keys: tuple[str, ...]
         ) -> tuple[str, list[float]]:
    """One log row as ``(kind, numbers)``.

    ``("press", [time, -1, value])``, ``("press", [episode, step, value])`` or a session's
    training row (:func:`_session_row`).
    """
    got = tuple(fields)
    if set(got) != set(keys):
        raise _bad(path, line, f"expected keys {', '.join(keys)}, got {', '.join(got) or 'none'}")
    if keys == SESSION_COLUMNS:
        return _session_row(path, line, fields)
    nums = [_number(path, line, k, fields[k], k in ("episode", "step")) for k in keys]
    return "press", ([nums[0], -1.0, nums[1]] if len(keys) == 2 else nums)


def _mode_of(path: Path, line: int, keys: tuple[str, ...]) -> tuple[str, ...]:
    for cols in MODES:
        if set(keys) == set(cols):
            return cols
    allowed = " or ".join(",".join(c) for c in MODES)
    raise _bad(path, line, f"unknown columns {','.join(keys)}; expected {allowed}")


def _read_csv(path: Path) -> tuple[tuple[str, ...], list[tuple[int, str, list[float]]]]:
    rows: list[tuple[int, str, list[float]]] = []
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
            rows.append((line, *_row(path, line, dict(zip(header, rec, strict=True)), cols)))
    if not cols:
        raise _bad(path, 1, "empty log: no header row")
    return cols, rows


def _read_jsonl(path: Path) -> tuple[tuple[str, ...], list[tuple[int, str, list[float]]]]:
    rows: list[tuple[int, str, list[float]]] = []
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
            rows.append((line, *_row(path, line, obj, cols)))
    if not cols:
        raise _bad(path, 1, "empty log: no events")
    return cols, rows


def _parse(path: Path) -> tuple[int, np.ndarray, np.ndarray]:
    """``(mode, events, schedule)`` of a log.

    Events sorted stably by time or (episode, step); the training rows ``[step, on, time,
    wall_time]`` sorted by step (at most one per step).
    """
    if path.suffix.lower() == ".csv":
        cols, rows = _read_csv(path)
    elif path.suffix.lower() == ".jsonl":
        cols, rows = _read_jsonl(path)
    else:
        raise ValueError(f"{path}: unknown log format {path.suffix!r}; expected .csv or .jsonl")
    log = np.array([r for _, k, r in rows if k == "press"],
                   dtype=np.float64).reshape(-1, LOG_COLUMNS)
    order = np.lexsort((log[:, 1], log[:, 0]))
    seen: dict[int, int] = {}
    for line, kind, r in rows:
        if kind == "training":
            if int(r[0]) in seen:
                raise _bad(path, line, f"a second training row for step {int(r[0])} "
                                       f"(the first is on line {seen[int(r[0])]})")
            seen[int(r[0])] = line
    sched = np.array([r for _, k, r in rows if k == "training"],
                     dtype=np.float64).reshape(-1, 4)
    sched = sched[np.argsort(sched[:, 0], kind="stable")]
    return MODES[cols], np.ascontiguousarray(log[order]), np.ascontiguousarray(sched)


def load_log(path: str | Path) -> tuple[int, np.ndarray]:
    """Parse a reward log: ``(mode, rows)``, rows sorted stably by time or (episode, step).

    Only the events: a session log's training rows are :func:`load_schedule`'s.

    Raises:
        ValueError: ``"<file>: line <n>: <what is wrong>"`` on bad input.
    """
    mode, log, _ = _parse(Path(path))
    return mode, log


def load_schedule(path: str | Path) -> np.ndarray | None:
    """A session log's training control, ``None`` if the log has no training row.

    Rows ``[step, on, time, wall_time]`` sorted by the global step from which each applies.

    Raises:
        ValueError: as :func:`load_log`.
    """
    _, _, sched = _parse(Path(path))
    return sched if sched.shape[0] else None


def _cell(x: float, integer: bool = False) -> str:
    if math.isnan(x):
        return ""
    return str(int(x)) if integer else repr(float(x))


def write_log(path: str | Path, mode: int, log: np.ndarray, *,
              press_info: np.ndarray | None = None,
              schedule: np.ndarray | None = None) -> None:
    """Write rows as :func:`load_log` reads them (CSV or JSONL by suffix).

    With ``press_info`` (per event ``[step, wall_time]``) or ``schedule`` (training rows
    ``[step, on, time, wall_time]``) a time-mode log is written as a session log
    (:data:`SESSION_COLUMNS`), rows in time order (a training row before a press at the
    same time).
    """
    path = Path(path)
    if mode == REPLAY_TIME and (press_info is not None or schedule is not None):
        _write_session_log(path, log, press_info, schedule)
        return
    keys = ("time", "value") if mode == REPLAY_TIME else ("episode", "step", "value")
    cols = (0, 2) if mode == REPLAY_TIME else (0, 1, 2)
    recs = [{k: (int(r[c]) if k in ("episode", "step") else float(r[c]))
             for k, c in zip(keys, cols, strict=True)} for r in log]
    if path.suffix.lower() == ".jsonl":
        path.write_text("".join(json.dumps(r) + "\n" for r in recs), encoding="utf-8")
        return
    lines = [",".join(keys)] + [",".join(repr(r[k]) for k in keys) for r in recs]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _write_session_log(path: Path, log: np.ndarray, press_info: np.ndarray | None,
                       schedule: np.ndarray | None) -> None:
    info = np.full((log.shape[0], 2), np.nan) if press_info is None else press_info
    sched = np.zeros((0, 4)) if schedule is None else schedule
    recs = [(float(r[0]), 1, {"time": float(r[0]), "value": float(r[2]), "kind": "press",
                              "step": i[0], "wall_time": i[1]}) for r, i in zip(log, info,
                                                                            strict=True)]
    recs += [(float(r[2]), 0, {"time": float(r[2]), "value": int(r[1]), "kind": "training",
                               "step": r[0], "wall_time": r[3]}) for r in sched]
    recs.sort(key=lambda x: (x[0], x[1]))
    if path.suffix.lower() == ".jsonl":
        out = []
        for _, _, r in recs:
            step, wall = float(r["step"]), float(r["wall_time"])
            out.append(json.dumps({**r, "step": None if math.isnan(step) else int(step),
                                   "wall_time": None if math.isnan(wall) else wall}))
        path.write_text("".join(x + "\n" for x in out), encoding="utf-8")
        return
    lines = [",".join(SESSION_COLUMNS)]
    for _, _, r in recs:
        value = str(r["value"]) if r["kind"] == "training" else repr(r["value"])
        lines.append(",".join([repr(r["time"]), value, str(r["kind"]),
                               _cell(float(r["step"]), True), _cell(float(r["wall_time"]))]))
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
    i, n = int(st[S_CURSOR]), log.shape[0]
    events = 0 * n  # 0 as a run-time int: a literal would compile _budget_left a second time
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
