"""``tamerbench bench``: environment steps per second of named configurations.

Each configuration is a RunSpec. The compiled rows run it in this process after a warm-up
call (so numba's compile or cache load is excluded) and report steps/s of the whole run.
Compile time is measured once for the run loop as a whole, not per row: a fresh
subprocess whose numba cache directory is empty runs one episode of every measured
configuration (``compile_s``), and a second fresh subprocess does the same with that
now-warm cache (``load_s``); every compiled row carries these two numbers. The two
subprocesses run while this process measures the rows (on another core) when this
process's own cache already holds the run loop; otherwise the compiled rows wait for them
and load what they compiled. The pure-Python row runs
the same source under ``NUMBA_DISABLE_JIT=1`` in a subprocess; the gymnasium row is a
plain Python SARSA(lambda) loop over ``gymnasium.make`` with numpy features, the usual
way such experiments are written, for comparison.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from tamerbench.spec import HhatParams, RunSpec, SarsaParams, TrainerParams

CONFIGS: dict[str, tuple[str, RunSpec]] = {
    "mc-sarsa-8x8": ("SARSA(λ), mountain car rl-library, 8×8 RBFs",
                     RunSpec(task="mountain_car", episodes=200,
                             sarsa=SarsaParams(rbf_per_dim=8, rel_width=0.5))),
    "mc-sarsa-40x40": ("SARSA(λ), mountain car rl-library, Knox's 40×40 RBFs",
                       RunSpec(task="mountain_car", episodes=100)),
    "cp-sarsa-4^4": ("SARSA(λ), cart pole rl-library, 4⁴ RBFs",
                     RunSpec(task="cart_pole", episodes=300,
                             sarsa=SarsaParams(rbf_per_dim=4, rel_width=0.5))),
    "cp-sarsa-8^4": ("SARSA(λ), cart pole rl-library, Knox's 8⁴ RBFs",
                     RunSpec(task="cart_pole", episodes=60)),
    "mc-seq-ab-40x40": ("sequential action biasing, frozen linear Ĥ on 40×40 RBFs",
                        RunSpec(task="mountain_car", episodes=100, technique="action_biasing",
                                beta=10.0, hhat=HhatParams(kind="linear"))),
    "mc-sim-cs-40x40": ("simultaneous control sharing, linear Ĥ, typical trainer for 16 "
                        "episodes, eligibility module",
                        RunSpec(task="mountain_car", episodes=100, technique="control_sharing",
                                mode="simultaneous", cs=2.0, train_episodes=16,
                                trainer=TrainerParams("typical"))),
    "cp-seq-ab-knn-8^4": ("sequential action biasing on cart pole, k-NN Ĥ trained for 10 "
                          "episodes by the typical trainer (paper-seq-cp)",
                          RunSpec(task="cart_pole", episodes=60, technique="action_biasing",
                                  beta=10.0, train_episodes=10, hhat=HhatParams(kind="knn"),
                                  trainer=TrainerParams("typical"))),
    "cp-sim-ab-knn-8^4": ("simultaneous action biasing on cart pole, k-NN Ĥ, typical trainer "
                          "for 12 episodes, eligibility module (paper-sim-cp)",
                          RunSpec(task="cart_pole", episodes=60, technique="action_biasing",
                                  mode="simultaneous", cs=200.0, train_episodes=12,
                                  hhat=HhatParams(kind="knn"),
                                  trainer=TrainerParams("typical"))),
}


def _with_cutoff(base: str, cutoff: float) -> tuple[str, RunSpec]:
    """Row ``base`` with kernels below ``cutoff`` dropped (``sarsa.cutoff``, docs/engine.md)."""
    label, spec = CONFIGS[base]
    return (f"{label}; kernels below {cutoff:g} dropped (sarsa.cutoff; the default is 1e-6)",
            replace(spec, sarsa=replace(spec.sarsa, cutoff=cutoff)))


#: The fast, inexact option on Knox's cart-pole grid, beside the exact rows it changes.
CONFIGS["cp-sarsa-8^4-cutoff-1e-3"] = _with_cutoff("cp-sarsa-8^4", 1e-3)
CONFIGS["cp-seq-ab-knn-8^4-cutoff-1e-3"] = _with_cutoff("cp-seq-ab-knn-8^4", 1e-3)

#: The configuration that is also timed on the pure-Python path (kept short).
PURE_PYTHON = "mc-sarsa-8x8"


def _timed_run(spec: RunSpec) -> tuple[int, float]:
    """Steps and seconds of one whole run (setup by ``prepare`` and the compiled ``execute``)."""
    from tamerbench.engine.loop import execute, prepare

    start = time.perf_counter()
    records = execute(prepare(spec))
    return int(records.steps.sum()), time.perf_counter() - start


def measure(spec: RunSpec, repeats: int = 3) -> dict[str, float]:
    """Warm up, then time ``repeats`` runs (replicates 1..repeats); best steps/s."""
    _timed_run(replace(spec, episodes=2))
    rates, steps_total = [], 0
    for r in range(1, repeats + 1):
        steps, seconds = _timed_run(replace(spec, replicate=r))
        rates.append(steps / seconds)
        steps_total += steps
    return {"steps_per_s": max(rates), "median_steps_per_s": float(np.median(rates)),
            "steps": steps_total}


_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from tamerbench.bench import CONFIGS, _timed_run
from dataclasses import replace
steps, seconds = 0, 0.0
for name in sys.argv[1].split(","):
    s, sec = _timed_run(replace(CONFIGS[name][1], episodes=int(sys.argv[2])))
    steps, seconds = steps + s, seconds + sec
print(json.dumps({"steps": steps, "seconds": seconds, "total": time.perf_counter() - t0}))
"""


def _child(names: list[str], episodes: int, env: dict[str, str]) -> dict[str, float]:
    """Run ``episodes`` of each named configuration, one after the other, in a new process."""
    out = subprocess.run([sys.executable, "-c", _CHILD, ",".join(names), str(episodes)],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def compile_times(names: list[str]) -> dict[str, float]:
    """One episode of each named run in a fresh process: empty cache, then the warm one.

    ``compile_s`` is therefore numba's compile time of the run loop as a whole (every
    specialisation these runs need), ``load_s`` its cache load, each plus a few runs. The
    compiled code then joins this process's cache folder, so a first ``bench`` compiles
    once, not twice.
    """
    job = _CompileJob(names)
    job.start()
    return job.join()


class _CompileJob:
    """:func:`compile_times`' two subprocesses in a thread, so that rows can run meanwhile."""

    def __init__(self, names: list[str]) -> None:
        self.names = names
        self.cache = tempfile.TemporaryDirectory()
        self.result: dict[str, float] = {}
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            env = dict(os.environ, NUMBA_CACHE_DIR=self.cache.name)
            cold = _child(self.names, 1, env)
            warm = _child(self.names, 1, env)
            self.result = {"compile_s": cold["seconds"], "load_s": warm["seconds"]}
        except BaseException as exc:  # re-raised in join()
            self.error = exc

    def start(self) -> None:
        self.thread.start()

    def join(self) -> dict[str, float]:
        """Wait for both subprocesses; their cache joins this process's; the two times."""
        from tamerbench.base import numba_cache as _numba_cache

        self.thread.join()
        try:
            if self.error is not None:
                raise self.error
            _numba_cache.adopt(Path(self.cache.name))  # rows load it instead of compiling
        finally:
            self.cache.cleanup()
        return self.result


def loop_cached() -> bool:
    """Whether this process's numba cache holds the run loop (see `engine.loop.loop_cached`)."""
    from tamerbench.engine.loop import loop_cached as _cached

    return _cached()


def pure_python(name: str = PURE_PYTHON, episodes: int = 2) -> dict[str, float]:
    """Steps/s of the same source under NUMBA_DISABLE_JIT=1 (short run)."""
    res = _child([name], episodes, dict(os.environ, NUMBA_DISABLE_JIT="1"))
    return {"steps_per_s": res["steps"] / res["seconds"], "steps": res["steps"]}


def gymnasium_loop(n_steps: int = 20000, per_dim: int = 8, seed: int = 0) -> dict[str, float]:
    """A typical Python SARSA(lambda) loop over gymnasium.make with numpy RBF features."""
    import gymnasium as gym

    env = gym.make("MountainCar-v0")
    low, high = env.observation_space.low, env.observation_space.high
    means = np.stack(np.meshgrid(*[np.linspace(-1, 1, per_dim)] * 2, indexing="ij"), -1)
    means = means.reshape(-1, 2)
    width = 2 * 0.5 / (per_dim - 1)
    rng = np.random.default_rng(seed)

    def phi(obs: np.ndarray) -> np.ndarray:
        z = -1 + 2 * (obs - low) / (high - low)
        return np.exp(-0.5 * ((means - z) ** 2).sum(1) / width)

    w = np.zeros((3, means.shape[0]))
    e = np.zeros_like(w)
    obs, _ = env.reset(seed=seed)
    f = phi(obs)
    a = int(np.argmax(w @ f))
    start = time.perf_counter()
    for _ in range(n_steps):
        obs, r, term, trunc, _ = env.step(a)
        f2 = phi(obs)
        a2 = int(rng.integers(3)) if rng.random() < 0.01 else int(np.argmax(w @ f2))
        delta = r + (0.0 if term else w[a2] @ f2) - w[a] @ f
        e *= 0.84
        e[a] = np.maximum(e[a], f)
        w += 0.1 * delta * e
        if term or trunc:
            obs, _ = env.reset()
            f2, e[:] = phi(obs), 0.0
        f, a = f2, a2
    return {"steps_per_s": n_steps / (time.perf_counter() - start), "steps": n_steps}


def knn_query_cost(samples: int = 10_000, queries: int = 2000, seed: int = 0) -> dict[str, float]:
    """Microseconds per k-NN Ĥ prediction (both cart-pole actions) after ``samples`` samples."""
    from tamerbench.engine import hhat
    from tamerbench.tasks import task_info

    info = task_info("cart_pole")
    rng = np.random.default_rng(seed)
    model = hhat.make_knn(2, info.low, info.high, samples)
    for i in range(samples):
        hhat.knn_add(model, i % 2, rng.uniform(info.low, info.high), float(rng.normal()))
    states = rng.uniform(info.low, info.high, size=(queries, 4))
    out = np.zeros(2)
    hhat.knn_predict(model, states[0], out)
    start = time.perf_counter()
    for s in states:
        hhat.knn_predict(model, s, out)
    per = (time.perf_counter() - start) / queries
    return {"us_per_query": per * 1e6, "steps_per_s": 1.0 / per, "steps": queries}


def bench(only: list[str] | None = None, quick: bool = False,
          compile_time: bool = True) -> list[dict[str, Any]]:
    """Measure every (or the named) configuration; returns one row per configuration.

    ``compile_time=False`` leaves out the two subprocesses of :func:`compile_times` (the
    compiled rows then have no ``compile_s`` and ``load_s``). With them, the rows that need
    no compiled code run while they do, and the compiled rows too when this process's
    cache already holds the run loop (:func:`loop_cached`); otherwise the compiled rows
    wait and load what the subprocesses compiled.
    """
    names = [n for n in CONFIGS if not only or n in only]
    job = _CompileJob(names) if names and compile_time else None
    if job is not None:
        job.start()
    compiled: dict[str, float] = {}
    extra: dict[str, dict[str, Any]] = {}
    if not only or PURE_PYTHON in only:
        extra["pure"] = {"name": PURE_PYTHON, "label": CONFIGS[PURE_PYTHON][0],
                         "path": "pure-python (NUMBA_DISABLE_JIT=1)", **pure_python()}
    if not only or "gymnasium-loop" in only:
        loop = gymnasium_loop(5000 if quick else 20000)
        extra["gym"] = {"name": "gymnasium-loop", "label": "Python loop over gymnasium.make, "
                        "numpy 8×8 RBFs", "path": "python", **loop}
    if job is not None and not loop_cached():
        compiled, job = job.join(), None
    rows = []
    for name in names:
        label, spec = CONFIGS[name]
        if quick:
            spec = replace(spec, episodes=max(2, spec.episodes // 5))
        row = {"name": name, "label": label, "path": "compiled"}
        row.update(measure(spec, repeats=1 if quick else 3))
        rows.append(row)
    if not only or "knn-query-10k" in only:
        extra["knn"] = {"name": "knn-query-10k", "label": "k-NN Ĥ prediction, cart pole, "
                        "10,000 samples (queries/s)", "path": "compiled", **knn_query_cost()}
    if job is not None:
        compiled = job.join()
    for row in rows:
        row.update(compiled)
    return rows + [extra[k] for k in ("pure", "gym", "knn") if k in extra]


def format_table(rows: list[dict[str, Any]]) -> str:
    """Plain-text table of benchmark rows (k-NN row: queries/s and microseconds per query)."""
    w = max([len("configuration"), *(len(r["name"]) for r in rows)])
    head = (f"{'configuration':<{w}} {'path':<34} {'steps/s':>12} {'us/step':>8} "
            f"{'compile s':>10} {'load s':>7}")
    lines = [head, "-" * len(head)]
    for r in rows:
        comp = f"{r['compile_s']:.2f}" if "compile_s" in r else "-"
        load = f"{r['load_s']:.2f}" if "load_s" in r else "-"
        lines.append(f"{r['name']:<{w}} {r['path']:<34} {r['steps_per_s']:>12,.0f} "
                     f"{1e6 / r['steps_per_s']:>8.2f} {comp:>10} {load:>7}")
    return "\n".join(lines)


def cli_bench(args: Any) -> int:
    """Handler of ``tamerbench bench``."""
    only = args.only.split(",") if args.only else None
    if only:
        known = set(CONFIGS) | {"gymnasium-loop", "knn-query-10k"}
        bad = [n for n in only if n not in known]
        if bad:
            from tamerbench.base.errors import UserError

            raise UserError(f"--only: unknown configuration {bad[0]!r}; allowed: "
                            + ", ".join(sorted(known)))
    rows = bench(only, quick=args.quick, compile_time=not args.no_compile)
    print(json.dumps(rows, indent=2) if args.json else format_table(rows))
    if not args.json and any("compile_s" in r for r in rows):
        print("compile s / load s: one fresh process running one episode of every measured "
              "configuration, with an empty and then a warm numba cache (the same for all rows)")
    return 0
