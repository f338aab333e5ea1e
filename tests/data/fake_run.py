"""Deterministic stand-ins for tamerbench.engine.loop.run, for execution tests only.

Every number derives from the spec alone (its SeedSequence and parameters), so results must be
identical on every backend and worker count.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from tamerbench.spec import RunSpec, resolve


def fake_run(spec: RunSpec) -> dict[str, np.ndarray]:
    """Per-episode arrays drawn from the run's own seed; beta and alpha shift the reward."""
    spec = resolve(spec)
    rng = np.random.default_rng(spec.seed_sequence())
    n, cap = spec.episodes, spec.max_steps
    episode = np.arange(1, n + 1)
    steps = rng.integers(50, cap + 1, size=n)
    training = (episode >= spec.train_start) & (episode < spec.train_start + spec.train_episodes)
    reward = -steps + 100.0 * spec.beta + 10.0 * spec.sarsa.alpha + rng.normal(size=n)
    return {
        "episode": episode, "reward": reward, "steps": steps,
        "terminated": steps < cap, "truncated": steps >= cap,
        "feedback_events": rng.poisson(3.0, size=n) * training, "training": training,
        "mean_beta": np.where(training, spec.beta, 0.0), "extra_metric": rng.random(n),
    }


class SlowRun:
    """fake_run after sleeping ``seconds``."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def __call__(self, spec: RunSpec) -> dict[str, np.ndarray]:
        time.sleep(self.seconds)
        return fake_run(spec)


class CrashOnce:
    """Kills its worker process (os._exit) on the first attempt of each of ``run_ids``.

    A marker file per run in ``marker_dir`` records the first attempt, so the retry succeeds;
    ``<run_id>.calls`` logs the pid of every attempt.
    """

    def __init__(self, marker_dir: str | Path, run_ids: tuple[str, ...]) -> None:
        self.marker_dir, self.run_ids = str(marker_dir), run_ids

    def __call__(self, spec: RunSpec) -> dict[str, np.ndarray]:
        marker = Path(self.marker_dir) / f"{spec.run_id}.attempt"
        first = not marker.exists()
        with open(Path(self.marker_dir) / f"{spec.run_id}.calls", "a") as fh:
            fh.write(f"{os.getpid()}\n")
        if first and spec.run_id in self.run_ids:
            marker.touch()
            os._exit(1)
        return fake_run(spec)


class RecordNode:
    """fake_run that records which Ray node ran each run (a file per run in ``marker_dir``)."""

    def __init__(self, marker_dir: str | Path) -> None:
        self.marker_dir = str(marker_dir)

    def __call__(self, spec: RunSpec) -> dict[str, np.ndarray]:
        import ray

        node = ray.get_runtime_context().get_node_id()
        (Path(self.marker_dir) / f"{spec.run_id}.node").write_text(node)
        time.sleep(0.2)
        return fake_run(spec)


class Counted:
    """fake_run that appends its run id to ``log`` (a file: it counts across processes)."""

    def __init__(self, log: str | Path, fail_on: tuple[str, ...] = (),
                 interrupt_after: int | None = None) -> None:
        self.log, self.fail_on, self.interrupt_after = str(log), fail_on, interrupt_after

    def __call__(self, spec: RunSpec) -> dict[str, np.ndarray]:
        with open(self.log, "a") as fh:
            fh.write(f"{spec.run_id}\n")
        if spec.run_id in self.fail_on:
            raise RuntimeError("engine exploded")
        return fake_run(spec)


def calls(log: str | Path) -> list[str]:
    """Run ids logged by :class:`Counted`, in call order."""
    path = Path(log)
    return path.read_text().split() if path.exists() else []


class Spin:
    """From replicate ``start`` on, a run that never returns within a test: it loops in C.

    Like a long compiled episode loop, it never returns to the interpreter, so Python's
    signal handlers cannot run in its process. It touches ``marker`` when it starts spinning.
    """

    def __init__(self, marker: str | Path, start: int = 2) -> None:
        self.marker, self.start = str(marker), start

    def __call__(self, spec: RunSpec) -> dict[str, np.ndarray]:
        import re

        if spec.replicate >= self.start:
            Path(self.marker).touch()
            re.match(r"(a+)+$", "a" * 60 + "b")  # catastrophic backtracking: years in C
        return fake_run(spec)


class NoRewardFor:
    """fake_run, without its ``reward`` array for runs whose ``sarsa.alpha`` is ``alpha``."""

    def __init__(self, alpha: float) -> None:
        self.alpha = alpha

    def __call__(self, spec: RunSpec) -> dict[str, np.ndarray]:
        out = fake_run(spec)
        if spec.sarsa.alpha == self.alpha:
            del out["reward"]
        return out
