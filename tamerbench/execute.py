"""Execution: run a study's missing runs on Ray (default) or serially, writing each result.

Runs are independent and seeded by their spec only, so results are identical on either
backend and any number of workers. The driver writes each run's parquet file atomically as
soon as its result arrives; a run whose file exists is never redone, so ``resume`` (after
Ctrl-C, a failure or a lost node) runs exactly the missing ones.

Ray: without an address (``--address`` or ``$RAY_ADDRESS``) a local instance with
``workers`` (default: all) CPUs is started and shut down afterwards; with one, the driver
connects to that cluster, whose nodes must have the package installed. Runs are grouped into
tasks of a few seconds (estimated from episodes x step cap). A task whose worker dies is
retried by Ray (``MAX_RETRIES``); workers import the package once and load the compiled
engine from numba's on-disk cache.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import socket
import sys
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tamerbench import results
from tamerbench.errors import UserError
from tamerbench.progress import Progress
from tamerbench.spec import RunSpec
from tamerbench.study import Study, load_study, max_env_steps

RunFn = Callable[[RunSpec], dict[str, np.ndarray]]
Outcome = tuple[str, dict[str, np.ndarray] | None, str | None]

BACKENDS = ("ray", "serial")
MAX_RETRIES = 3
TASK_SECONDS = 4.0
STEPS_PER_SECOND = 1e6
TASKS_PER_SLOT = 4


class StudyFailed(Exception):
    """Some runs raised; every other run was written.

    Attributes:
        failures: ``{"run_id", "condition", "error"}`` per failed run (error: a traceback).
    """

    def __init__(self, failures: list[dict[str, str]], total: int) -> None:
        self.failures = failures
        last = failures[0]["error"].strip().splitlines()[-1]
        super().__init__(f"{len(failures)} of {total} runs failed (first: {failures[0]['run_id']}"
                         f" {failures[0]['condition']!r}: {last}); --resume retries them")


# --- work in a worker (or in-process) ----------------------------------------------------------

def default_run_fn() -> RunFn:
    """:func:`tamerbench.run.run`, imported when first needed."""
    from tamerbench.run import run

    return run


def run_batch(specs: Sequence[RunSpec], run_fn: RunFn | None = None) -> list[Outcome]:
    """Run specs one after another; each gives ``(run_id, arrays, None)`` or ``(id, None, tb)``."""
    fn = run_fn or default_run_fn()
    out: list[Outcome] = []
    for spec in specs:
        try:
            arrays = {k: np.asarray(v) for k, v in fn(spec).items()}
            results.check_arrays(arrays)
            out.append((spec.run_id, arrays, None))
        except Exception:
            out.append((spec.run_id, None, traceback.format_exc()))
    return out


def batches(specs: Sequence[RunSpec], slots: int, task_seconds: float = TASK_SECONDS,
            speed: float = STEPS_PER_SECOND) -> list[list[RunSpec]]:
    """Group runs, in order, into tasks of about ``task_seconds`` of estimated work.

    Cost is estimated as :func:`~tamerbench.study.max_env_steps` / ``speed``. A task holds
    at most ``len(specs) / (TASKS_PER_SLOT * slots)`` runs, so small studies still spread
    over every slot.
    """
    cap = max(1, math.ceil(len(specs) / (TASKS_PER_SLOT * max(slots, 1))))
    out: list[list[RunSpec]] = []
    cost = 0.0
    for spec in specs:
        c = max_env_steps(spec) / speed
        if not out or len(out[-1]) >= cap or cost + c > task_seconds:
            out.append([])
            cost = 0.0
        out[-1].append(spec)
        cost += c
    return out


# --- collecting results ------------------------------------------------------------------------

class _Sink:
    """Writes outcomes to the store, counts progress and collects failures."""

    def __init__(self, store: results.Store, specs: Sequence[RunSpec], prog: Progress) -> None:
        self.store, self.prog = store, prog
        self.specs = {s.run_id: s for s in specs}
        self.failures: list[dict[str, str]] = []

    def take(self, outcomes: Sequence[Outcome]) -> None:
        """Write every successful run (unless its file exists) and record the failures."""
        for run_id, arrays, error in outcomes:
            spec = self.specs[run_id]
            if error is not None or arrays is None:
                self.fail(spec, error or "no result")
                continue
            if not self.store.has(run_id):
                self.store.write(spec, arrays)
            self.prog.update(1, int(np.sum(arrays["steps"])))

    def fail(self, spec: RunSpec, error: str) -> None:
        """Record one failed run."""
        self.failures.append({"run_id": spec.run_id, "condition": spec.condition, "error": error})
        self.prog.update(1)


# --- backends ----------------------------------------------------------------------------------

def _run_serial(specs: list[RunSpec], sink: _Sink, run_fn: RunFn | None) -> None:
    """Run every spec in this process, writing each result as it comes."""
    fn = run_fn or default_run_fn()
    for spec in specs:
        sink.take(run_batch([spec], fn))


@functools.cache
def _remote_batch() -> Any:
    """:func:`run_batch` as a Ray remote function (one CPU, retried if its worker dies)."""
    import ray

    return ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(run_batch)


def _probe(address: str, timeout: float = 5.0) -> None:
    """Fail fast (Ray itself retries for minutes) if a ``HOST:PORT`` address does not answer."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", "ray://..." and the like: leave them to Ray
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise UserError(f"cannot reach a Ray head at {address}: {exc}; start one with "
                        "`ray start --head` (see docs/cluster.md)") from None


@contextlib.contextmanager
def ray_session(workers: int | None, address: str | None) -> Iterator[int]:
    """Connect to the cluster at ``address``, or start a local instance; yield slots.

    Slots is ``workers`` or the cluster's CPU count. A session this function opened is
    shut down on exit; one already open in the process is left alone.
    """
    import ray

    opened = not ray.is_initialized()
    if opened and address:
        _probe(address)
        try:
            ray.init(address=address, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise UserError(f"cannot connect to Ray at {address}: {exc}") from None
    elif opened:
        ray.init(address="local", num_cpus=workers or os.cpu_count() or 1,
                 include_dashboard=False, log_to_driver=False)
    try:
        yield workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    finally:
        if opened:
            ray.shutdown()


def _run_ray(groups: list[list[RunSpec]], sink: _Sink, run_fn: RunFn | None,
             window: int) -> None:
    """Keep up to ``window`` tasks in flight; write each task's runs as it finishes."""
    import ray

    remote, fn = _remote_batch(), ray.put(run_fn) if run_fn is not None else None
    queue, flying = deque(groups), {}
    try:
        while queue or flying:
            while queue and len(flying) < window:
                group = queue.popleft()
                flying[remote.remote(group, fn)] = group
            ready, _ = ray.wait(list(flying), num_returns=1, timeout=1.0)
            for ref in ready:
                _collect(ref, flying.pop(ref), sink)
            sink.prog.tick()
    except BaseException:
        for ref in flying:
            ray.cancel(ref, force=True)
        raise


def _collect(ref: Any, group: list[RunSpec], sink: _Sink) -> None:
    """Write a finished task's runs, or fail its runs if Ray gave up on it."""
    import ray

    try:
        outcomes = ray.get(ref)
    except ray.exceptions.RayError as exc:
        for spec in group:
            sink.fail(spec, f"{type(exc).__name__}: {exc}")
        return
    sink.take(outcomes)


# --- the entry point ---------------------------------------------------------------------------

def _order(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """Replicate-major order, so an interrupted study has a few of every condition."""
    return sorted(specs, key=lambda s: s.replicate)


def _check_options(backend: str, workers: int | None) -> None:
    if backend not in BACKENDS:
        raise UserError(f"unknown backend {backend!r}; allowed: {', '.join(BACKENDS)}")
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")


def run_study(study: Study, out_root: str | Path = "results", backend: str = "ray",
              workers: int | None = None, address: str | None = None, resume: bool = False,
              run_fn: RunFn | None = None, progress: bool = True) -> Path:
    """Run every run of ``study`` that has no result file yet; return the results folder.

    Args:
        study: A loaded study (:func:`tamerbench.study.load_study`).
        out_root: Results root; the study's folder is ``out_root/<study name>``.
        backend: ``"ray"`` or ``"serial"`` (in-process).
        workers: Ray slots: CPUs of a local instance, or at most this many tasks at once on
            a cluster. Default: all CPUs.
        address: Ray cluster address (default: ``$RAY_ADDRESS``, else a local instance).
        resume: Allow a folder that already holds some runs of this study; run the rest.
        run_fn: The run function (default :func:`tamerbench.run.run`).
        progress: Report progress on stderr.

    Raises:
        UserError: bad options, a folder of another study, or existing runs without resume.
        StudyFailed: some runs raised; the others were written.
        KeyboardInterrupt: after writing the manifest and stopping Ray; only whole run files
            remain.
    """
    _check_options(backend, workers)
    address = (address or os.environ.get("RAY_ADDRESS") or None) if backend == "ray" else None
    store = results.open_store(study, out_root, resume=resume)
    pending = _order([s for s in study.specs if not store.has(s.run_id)])
    if not pending:
        if progress:
            print(f"{store.root}: all {len(study.specs)} runs done; nothing to run",
                  file=sys.stderr)
        return store.root
    session = ray_session(workers, address) if backend == "ray" else contextlib.nullcontext(1)
    with session as slots:
        store.begin(backend=backend, workers=workers, address=address, runs_todo=len(pending))
        sink = _Sink(store, pending, Progress(len(pending), enabled=progress))
        _execute(pending, sink, backend, run_fn, slots, workers is not None and bool(address))
    if sink.failures:
        raise StudyFailed(sink.failures, len(study.specs))
    return store.root


def _execute(pending: list[RunSpec], sink: _Sink, backend: str, run_fn: RunFn | None,
             slots: int, strict: bool) -> None:
    """Run ``pending`` and record the session's end in the manifest, however it ends."""
    status = "interrupted"
    try:
        if backend == "serial":
            _run_serial(pending, sink, run_fn)
        else:
            if run_fn is None:  # compile once here; the workers then load numba's cache
                from tamerbench.run import warm_cache

                warm_cache(pending)
            _run_ray(batches(pending, slots), sink, run_fn, slots if strict else 2 * slots)
        status = "failed" if sink.failures else "complete"
    except Exception:
        status = "failed"
        raise
    finally:
        sink.prog.close()
        sink.store.finish(status, sink.failures)


def cli_run(args: Any) -> int:
    """``tamerbench run STUDY``: 0 when every run is done, 1 if some failed, 2 on bad input."""
    study = load_study(args.study)
    try:
        root = run_study(study, args.out, backend=args.backend, workers=args.workers,
                         address=args.address, resume=args.resume)
    except StudyFailed as exc:
        print(exc.failures[0]["error"], file=sys.stderr)
        print(f"tamerbench run: {exc}", file=sys.stderr)
        return 1
    print(f"results: {root} ({len(study.specs)} runs); report: tamerbench report {root}")
    return 0
