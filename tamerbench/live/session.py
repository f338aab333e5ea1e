"""A live session: the stepping thread, the person's commands, and what the session leaves.

The stepping thread shows step ``k`` for ``wall_seconds`` (publishing the state and the
action to the page), then closes its window, hands the window's presses to the learner
(:mod:`tamerbench.live.clock`), computes the step and shows step ``k + 1``. Commands from
the page (press, training on/off, start, stop) arrive on the server's threads and take a
lock only to read or change the shown window and the flags.

What a session leaves in ``<out>/<name>/`` (docs/live.md):

- ``study.toml``: the session as a one-run study (``trainer.preset = "replay"`` of its own
  log); running it replays the session;
- ``reward-log.csv``, ``presses.csv``: the reward log (the presses on the clock and the
  training control's changes, step by step) and every press (:mod:`.presses`);
- ``manifest.json``, ``params.parquet`` and ``episodes/``: the results store of the completed
  episodes (:mod:`tamerbench.harness.results`), with the trainer's diagnostics columns;
- ``hhat.model``: a linear Ĥ's weights after the last completed episode, a JSON array in
  the format of the original human models (``hhat.kind = "fixed"`` reads it);
- ``session.json``: wall-clock facts of the session (start, end, step rates, how it ended,
  the training switches and every rejected message).

Files are written whole (atomically); the press files also after every episode. Stopping
(the page's stop button, Ctrl-C, or the last episode) ends the partial episode unrecorded
and writes everything, keeping every press received.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from tamerbench.base.atomic import atomic_write
from tamerbench.base.errors import UserError
from tamerbench.harness import results
from tamerbench.harness.study import Study
from tamerbench.live import params
from tamerbench.live.broadcast import Broadcaster
from tamerbench.live.clock import Window, press_time, step_start, window_end
from tamerbench.live.learner import LiveLearner, Shown
from tamerbench.live.presses import Press, PressLog

SESSION_FILE = "session.json"
PRESSES_FILE = "presses.csv"
HHAT_FILE = "hhat.model"
"""A linear Ĥ's weights after the last completed episode (the original human models' format)."""
MAX_PRESSES_PER_STEP = 32
"""Most presses a step takes (a person manages a few; the learner takes at most 256)."""
MAX_ERRORS = 1000
"""Rejected messages kept in ``session.json`` (the count is always exact)."""


def _utc(t: float) -> str:
    return dt.datetime.fromtimestamp(t, dt.UTC).isoformat(timespec="milliseconds")


class Refused(Exception):
    """A command the session will not carry out now; ``status`` is the HTTP answer."""

    def __init__(self, why: str, status: int) -> None:
        super().__init__(why)
        self.status = status


@dataclass
class Config:
    """Where and how fast a session runs.

    Attributes:
        header: The session's ``[study]`` keys (:func:`params.session_parameters`).
        defaults: Its run parameters (dotted keys).
        out: Results root; the session writes ``out/<name>/``.
        wall_seconds: Wall time for which each step is shown (default: the simulated
            ``credit.step_seconds``, so the page runs in real time).
    """

    header: dict[str, Any]
    defaults: dict[str, Any]
    out: Path
    wall_seconds: float | None = None


@dataclass
class State:
    """What the command handlers read and change (under :attr:`Session.lock`)."""

    status: str = "preparing"  # preparing -> ready -> running -> stopping -> saved
    window: Window | None = None
    shown: Shown | None = None
    computing: bool = False  # a window closed, the next step is not shown yet
    delivered: int = 0  # presses handed to the learner
    step_presses: dict[int, int] = field(default_factory=dict)  # presses of the shown step
    training_enabled: bool = True
    switch_wall: float = math.nan  # wall time of the last switch of the training control
    switches: list[dict[str, Any]] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)
    n_errors: int = 0


class Session:
    """One live session: its folder, its learner, its press log and its stepping thread."""

    def __init__(self, config: Config) -> None:
        """Validate the parameters and create the session folder (nothing runs yet).

        Raises:
            UserError: bad parameters (the folder is then not kept) or an existing folder.
        """
        self.config = config
        stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%d-%H%M%S")
        base = str(config.header["name"])
        self.name = f"{base}-{stamp}" if base.startswith("live") else f"{base}-live-{stamp}"
        config.header["name"] = self.name  # the saved study is named as its folder
        self.folder = Path(config.out) / self.name
        self.folder.mkdir(parents=True, exist_ok=False)
        try:
            self.study = self._validated(params.study_text(config.header, config.defaults))
        except BaseException:
            for p in self.folder.iterdir():
                p.unlink()
            self.folder.rmdir()
            raise
        self.spec = self.study.specs[0]
        self.step_seconds = float(self.spec.credit.step_seconds)
        self.wall_seconds = float(config.wall_seconds or self.step_seconds)
        if not self.wall_seconds > 0:
            raise UserError(f"--step-seconds must be positive, got {self.wall_seconds}")
        self.lock = threading.Lock()
        self.changed = threading.Condition(self.lock)
        self.state = State()
        self.log = PressLog()
        self.out = Broadcaster()
        self.started = threading.Event()
        self.stop_requested = threading.Event()
        self.done = threading.Event()
        self.learner: LiveLearner | None = None
        self.records: dict[str, Any] = {}
        self.wall_start = 0.0
        self.mono_start = 0.0
        self.ended_by = ""
        self._thread: threading.Thread | None = None

    def _validated(self, text: str) -> Study:
        """Write ``study.toml`` and an empty reward log, then validate the text as a study."""
        self._write_text(params.STUDY_NAME, text)
        PressLog().save(self.folder, params.LOG_NAME, PRESSES_FILE)
        return params.validate(text, self.folder, str(self.folder / params.STUDY_NAME))

    def _write_text(self, name: str, text: str) -> None:
        atomic_write(self.folder / name, text)

    # --- commands (server threads) ----------------------------------------------------------

    def press(self, value: int, client_ms: float) -> Press:
        """Record a press of ``value`` (+1/-1) at this moment; returns it with its times.

        Between the close of a step's window and the showing of the next step (while the
        step is computed) the press waits for the next step, whose start it gets.

        Raises:
            Refused: the session is being saved (every press accepted is in the saved
                files), or the step already has :data:`MAX_PRESSES_PER_STEP` presses.
        """
        wall, mono = time.time(), time.monotonic()
        with self.changed:
            # however long the computation takes (an episode's end, a first compile): a press
            # given the closed window's time would be credited a step later than replay does
            self.changed.wait_for(lambda: not self.state.computing)
            w, shown = self.state.window, self.state.shown
            if self.state.status in ("stopping", "saved"):
                raise Refused("the session has ended; presses are no longer recorded", 409)
            if self.state.status != "running" or w is None or shown is None:
                press = Press(0, value, float("nan"), wall, mono - self.mono_start, 0, -1, -1,
                              False, client_ms)
            else:
                if self.state.step_presses.get(w.step, 0) >= MAX_PRESSES_PER_STEP:
                    raise Refused(f"more than {MAX_PRESSES_PER_STEP} presses in one step; "
                                  "press refused", 429)
                self.state.step_presses = {w.step: self.state.step_presses.get(w.step, 0) + 1}
                t = press_time(w, mono, self.wall_seconds, self.step_seconds)
                press = Press(0, value, t, wall, mono - self.mono_start, shown.episode,
                              shown.step, shown.global_step, shown.training, client_ms)
            return self.log.add(press)

    def set_training(self, on: bool) -> None:
        """The start/stop training control: applies from the next step shown.

        Like a press, a switch received while a step is computed waits for the next step
        to be shown, so it always applies from the step after the one shown.
        """
        wall = time.time()
        with self.changed:
            self.changed.wait_for(lambda: not self.state.computing)
            self.state.training_enabled = on
            self.state.switch_wall = wall
            shown = self.state.shown
            self.state.switches.append({"on": on, "wall_time": wall,
                                        "episode": shown.episode if shown else 0,
                                        "step": shown.step if shown else -1,
                                        "global_step": shown.global_step if shown else -1})
        self.out.publish(self.snapshot())

    def start(self) -> None:
        """Start stepping (idempotent)."""
        self.started.set()

    def stop(self, why: str = "stop button") -> None:
        """End the session: the current episode is dropped, everything is written."""
        if not self.ended_by:
            self.ended_by = why
        self.stop_requested.set()
        self.started.set()

    def error(self, what: str, detail: Mapping[str, Any] | None = None) -> None:
        """Note a rejected message (kept in ``session.json``; also sent to the page)."""
        entry = {"wall_time": time.time(), "error": what, **(detail or {})}
        with self.lock:
            self.state.n_errors += 1
            if len(self.state.errors) < MAX_ERRORS:
                self.state.errors.append(entry)
        self.out.publish({"type": "error", "error": what})

    def snapshot(self) -> dict[str, Any]:
        """The session's state for a page that (re)connects."""
        with self.lock:
            return {"type": "status", "status": self.state.status, "name": self.name,
                    "task": self.spec.task, "variant": self.spec.variant,
                    "technique": self.spec.technique, "mode": self.spec.mode,
                    "episodes": self.spec.episodes, "train_start": self.spec.train_start,
                    "train_episodes": self.spec.train_episodes,
                    "wall_seconds": self.wall_seconds, "step_seconds": self.step_seconds,
                    "training_enabled": self.state.training_enabled,
                    "presses": len(self.log.presses()), "folder": str(self.folder)}

    # --- the stepping thread ---------------------------------------------------------------

    def launch(self) -> None:
        """Start the stepping thread (it waits for :meth:`start`)."""
        self._thread = threading.Thread(target=self._main, name="tamerbench-live", daemon=True)
        self._thread.start()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the session to be written; whether it was."""
        return self.done.wait(timeout)

    def _main(self) -> None:
        try:
            self.learner = LiveLearner(self.spec, self.folder / params.LOG_NAME)
            self._set_status("ready")
            self.started.wait()
            self._run()
        except Exception as exc:  # the session still writes what it has
            self.ended_by = self.ended_by or f"error: {type(exc).__name__}: {exc}"
            raise
        finally:
            self._finish()

    def _set_status(self, status: str) -> None:
        with self.lock:
            self.state.status = status
        self.out.publish(self.snapshot())

    def _run(self) -> None:
        if self.stop_requested.is_set():
            return
        self.wall_start, self.mono_start = time.time(), time.monotonic()
        self._set_status("running")
        lr = self.learner
        assert lr is not None
        while lr.episodes_left() and not self.stop_requested.is_set():
            shown = lr.begin_episode(*self._control())
            while shown is not None:
                self._show(shown)
                if self._wait_window():
                    return
                self._close_window()
                readout, shown = lr.step(*self._control())
                self.out.publish({"type": "step", **readout})
            record = lr.end_episode()
            self.out.publish({"type": "episode", **record})
            self._save_log()
        self.ended_by = self.ended_by or "last episode"

    def _control(self) -> tuple[bool, float]:
        """The training control for the next step shown, and the wall time it was set."""
        with self.lock:
            return self.state.training_enabled, self.state.switch_wall

    def _save_log(self) -> None:
        """Write the reward log (presses and the training control's changes) and presses.csv."""
        sched = self.learner.schedule_rows() if self.learner is not None else None
        self.log.save(self.folder, params.LOG_NAME, PRESSES_FILE, schedule=sched)

    def _show(self, shown: Shown) -> None:
        with self.changed:
            k = shown.global_step
            self.state.window = Window(k, step_start(k, self.step_seconds), time.monotonic())
            self.state.shown = shown
            self.state.computing = False
            self.changed.notify_all()
        self.out.publish({"type": "show", **shown._asdict(),
                          "t": step_start(shown.global_step, self.step_seconds)})

    def _wait_window(self) -> bool:
        """Sleep until the shown window ends; True if the session was stopped meanwhile."""
        with self.lock:
            assert self.state.window is not None
            end = self.state.window.wall_start + self.wall_seconds
        return self.stop_requested.wait(max(0.0, end - time.monotonic()))

    def _close_window(self) -> None:
        """Hand the window's presses to the learner; later ones wait for the next step."""
        with self.lock:
            self.state.computing = True
            w = self.state.window
            assert w is not None
            presses = self.log.presses()[self.state.delivered:]
            self.state.delivered += len(presses)
        t_end = window_end(w.step, self.step_seconds)
        events = [(p.time, float(p.value)) for p in presses if not math.isnan(p.time)]
        assert all(t < t_end for t, _ in events)  # the replay trainer's call for step k
        assert self.learner is not None
        self.learner.deliver(events)

    # --- writing ---------------------------------------------------------------------------

    def _finish(self) -> None:
        with self.changed:
            self.state.status = "stopping"
            self.state.computing = False
            self.changed.notify_all()
        try:
            self._save_log()
            done = self.learner.completed() if self.learner is not None else 0
            if done > 0:
                self._write_results(done)
            self._write_session(done)
        finally:
            self._set_status("saved")
            self.out.close()
            self.done.set()

    def _write_results(self, episodes: int) -> None:
        """The completed episodes as a one-run study: study.toml, manifest, run file."""
        assert self.learner is not None
        text = params.completed_text(self.config.header, self.config.defaults, self.spec,
                                     episodes)
        self._write_text(params.STUDY_NAME, text)
        study = params.parse_study(text, self.folder, str(self.folder / params.STUDY_NAME))
        study = replace(study, path=self.folder / params.STUDY_NAME)
        store = results.open_store(study, self.folder.parent)  # the study is named as its folder
        store.acquire()
        try:
            store.begin(backend="live", wall_seconds=self.wall_seconds,
                        ended_by=self.ended_by)
            self.records = self.learner.records()
            store.add(store.run_ids[0], self.records)
            store.flush()
            if self.learner.hhat_at_end is not None:
                weights = json.dumps([float(x) for x in self.learner.hhat_at_end])
                atomic_write(self.folder / HHAT_FILE, weights + "\n")
            store.finish("complete" if self.ended_by == "last episode" else "interrupted")
        finally:
            store.release()

    def _write_session(self, episodes: int) -> None:
        with self.lock:
            st = self.state
            info = {"name": self.name, "started": _utc(self.wall_start) if self.wall_start
                    else None, "finished": _utc(time.time()), "ended_by": self.ended_by,
                    "episodes_completed": episodes, "wall_seconds": self.wall_seconds,
                    "step_seconds": self.step_seconds, "presses": len(self.log.presses()),
                    "presses_on_clock": len(self.log.on_clock()),
                    "training_switches": st.switches, "rejected_messages": st.n_errors,
                    "errors": st.errors,
                    "dropped_study_keys": self.config.header.get("_dropped", [])}
        text = json.dumps(info, indent=2) + "\n"
        self._write_text(SESSION_FILE, text)


def run_until_stopped(session: Session, on_ready: Callable[[], None] | None = None) -> None:
    """Run ``session`` in this thread's care: Ctrl-C stops it and waits for its files."""
    session.launch()
    if on_ready:
        on_ready()
    try:
        while not session.join(0.25):
            pass
    except KeyboardInterrupt:
        session.stop("Ctrl-C")
        session.join()
        raise
