"""The serial backend's child process: one fresh interpreter that runs specs in turn.

The driver (:mod:`tamerbench.harness.execute`) hands it the run function, then
``(run_id, spec)`` items, and reads back one outcome per item, in order:
``(run_id, arrays, None)`` or ``(run_id, None, traceback)``; the driver checks the
arrays (``results.check_arrays``) as it receives them. This module imports numpy and
nothing of the results store or pandas, so the child starts quickly; and ``tamerbench run
--backend serial`` starts it before the driver imports anything heavy (:func:`prestart`),
so it imports the engine and loads numba's cache while the driver reads the study and
opens the results folder (docs/engine.md, "Compiled code and its cache").
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import traceback
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from tamerbench.spec import RunSpec

RunFn = Callable[["RunSpec"], dict[str, np.ndarray]]
"""A run function: spec -> the run's per-episode arrays (the engine's is :class:`EngineRun`)."""
Outcome = tuple[str, dict[str, np.ndarray] | None, str | None]
"""``(run_id, arrays, None)`` for a finished run, ``(run_id, None, traceback)`` for a failed one."""

COMMAND = ("import sys; from tamerbench.harness.child import main; "
           "main(*map(int, sys.argv[1:]))")
"""What the child's interpreter runs (``python -c COMMAND READ_FD WRITE_FD``)."""


class EngineRun:
    """:func:`tamerbench.engine.loop.run`, imported at the first call or by :meth:`load`.

    Picklable by reference without importing the engine, so a driver hands it to the
    serial child (or to Ray workers) without importing numba itself.
    """

    def __call__(self, spec: RunSpec) -> dict[str, np.ndarray]:
        """The run of ``spec`` (:func:`tamerbench.engine.loop.run`)."""
        from tamerbench.engine.loop import run

        return run(spec)

    def load(self) -> None:
        """Import the engine now."""
        import tamerbench.engine.loop  # noqa: F401


def die_with_parent() -> None:
    """Ask Linux to kill this process when its parent dies (no-op elsewhere)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def run_one(run_id: str, spec: RunSpec, run_fn: RunFn) -> Outcome:
    """``(run_id, arrays, None)``, or ``(run_id, None, traceback)`` if the run raised."""
    try:
        return run_id, {k: np.asarray(v) for k, v in run_fn(spec).items()}, None
    except Exception:
        return run_id, None, traceback.format_exc()


def main(read_fd: int, write_fd: int) -> None:
    """The child: receive the run function, then run each ``(run_id, spec)`` until ``None``.

    The engine's run function (:class:`EngineRun`) imports the engine at once, before the
    first spec arrives.
    """
    from multiprocessing.connection import Connection

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver handles Ctrl-C
    die_with_parent()
    inbox, outbox = Connection(read_fd, writable=False), Connection(write_fd, readable=False)
    try:
        run_fn = inbox.recv()
        if isinstance(run_fn, EngineRun):
            run_fn.load()
        while (item := inbox.recv()) is not None:
            outbox.send(run_one(*item, run_fn))
    except (EOFError, BrokenPipeError):
        return


class Child:
    """One child process that runs specs (a fresh interpreter); restarted if it dies."""

    def __init__(self, run_fn: RunFn) -> None:
        self.run_fn = run_fn
        self.proc: subprocess.Popen | None = None
        self.inbox: Any = None
        self.outbox: Any = None

    def start(self) -> None:
        """Start the child now (else at the first :meth:`send`), so it loads meanwhile."""
        if self.proc is None:
            self._start()

    def _start(self) -> None:
        from multiprocessing.connection import Connection

        to_child, from_parent = os.pipe()
        to_parent, from_child = os.pipe()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        self.proc = subprocess.Popen([sys.executable, "-c", COMMAND, str(to_child),
                                      str(from_child)], pass_fds=(to_child, from_child),
                                     env=env, stdin=subprocess.DEVNULL)
        os.close(to_child)
        os.close(from_child)
        self.outbox = Connection(from_parent, readable=False)
        self.inbox = Connection(to_parent, writable=False)
        self.outbox.send(self.run_fn)

    def send(self, item: tuple[str, Any]) -> None:
        """Queue one spec for the child (started if needed); a dead child shows in receive."""
        if self.proc is None:
            self._start()
        with contextlib.suppress(OSError):
            self.outbox.send(item)

    def receive(self, tick: Callable[[], None]) -> Outcome | str:
        """The next outcome, or why the child died; Ctrl-C (KeyboardInterrupt) comes at once."""
        while not self.inbox.poll(0.2):
            if self.proc is not None and self.proc.poll() is not None:
                code = self.proc.returncode
                self.close()
                return f"the run's process died (exit code {code})"
            tick()
        try:
            return self.inbox.recv()
        except (EOFError, OSError):
            self.close()
            return "the run's process died while sending its result"

    def close(self) -> None:
        """Stop the child (kill it if it is busy)."""
        for conn in (self.inbox, self.outbox):
            if conn is not None:
                conn.close()
        self.inbox = self.outbox = None
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
            self.proc = None


_prestarted: Child | None = None


def prestart() -> None:
    """Start a child for the engine's run function now (``tamerbench run --backend serial``).

    :func:`take` hands it to the study's run; a process that never takes it (bad input,
    nothing to run) leaves it to die with it.
    """
    global _prestarted
    if _prestarted is None:
        _prestarted = Child(EngineRun())
        _prestarted.start()


def take(run_fn: RunFn) -> Child:
    """A started child for ``run_fn``: the prestarted one if it runs the engine too, else new.

    A prestarted child that does not fit ``run_fn`` is stopped.
    """
    global _prestarted
    child, _prestarted = _prestarted, None
    if child is not None and isinstance(run_fn, EngineRun):
        return child
    if child is not None:
        child.close()
    child = Child(run_fn)
    child.start()
    return child
