"""What the k-NN Ĥ costs in a run: its queries on the run's own states, against the whole step.

    python scripts/knn_cost.py STUDY.toml [CONDITION ...] [--replicate R] [--states N]

For each condition (default: every condition with a k-NN Ĥ but SARSA-only), steps
replicate R of the run through the stepping API to collect the states it visits, then
times ``knn_predict`` of the run's final model over the last N of those states (best of 5
passes) three ways: cold (the warm start cleared before every query: the tree search
without a bound), warm through the tree alone (``scan_ratio = 0``), and as a run queries
(warm, scanning the samples while ``hhat.SCAN_RATIO`` allows). It also times the whole run
(``tamerbench.run.run``, best of 3) for its microseconds per env step. See docs/engine.md,
"Where a cart-pole step goes".
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from tamerbench.engine import hhat, loop
from tamerbench.harness.study import load_study
from tamerbench.run import run


@numba.njit
def _queries(m: hhat.KnnModel, states: np.ndarray, out: np.ndarray, cold: bool) -> float:
    total = 0.0
    for i in range(states.shape[0]):
        if cold:
            m.n_last[:] = 0
        hhat.knn_predict(m, states[i], out)
        total += out[0]
    return total


def _best(fn, *args, reps: int = 5) -> tuple[float, object]:
    fn(*args)
    best, value = np.inf, None
    for _ in range(reps):
        t0 = time.perf_counter()
        value = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best, value


def _states(spec) -> tuple[np.ndarray, loop.Engine]:
    engine = loop.prepare(spec)
    states = []
    while True:
        loop.begin_episode(engine)
        while True:
            info = loop.step(engine)
            states.append(info.state.copy())
            if info.done:
                break
        if not info.phase1 and info.episode >= spec.episodes:
            return np.array(states), engine


def main() -> None:
    """Print one row per condition (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study")
    ap.add_argument("conditions", nargs="*")
    ap.add_argument("--replicate", type=int, default=0)
    ap.add_argument("--states", type=int, default=6000)
    args = ap.parse_args()
    study = load_study(args.study)
    specs = [study.run_spec(s.condition, args.replicate) for s in study.condition_specs
             if s.hhat.kind == "knn" and s.technique != "sarsa"
             and (not args.conditions or s.condition in args.conditions)]
    print("condition | samples per action | k | query µs cold | warm tree | warm scan | "
          "run µs/step")
    for spec in specs:
        states, engine = _states(spec)
        m = engine.human.model.knn
        qs = np.ascontiguousarray(states[-args.states:])
        out = np.zeros(m.count.shape[0])
        cold, v_cold = _best(_queries, m, qs, out, True)
        tree, v_tree = _best(_queries, m._replace(scan_ratio=0), qs, out, False)
        warm, v_warm = _best(_queries, m, qs, out, False)
        assert v_cold == v_tree == v_warm, "the searches disagree"
        whole, rec = _best(run, spec, reps=3)
        per_step = whole / float(rec["steps"].sum()) * 1e6
        n = [int(c) for c in m.count]
        us = [f"{t / len(qs) * 1e6:.2f}" for t in (cold, tree, warm)]
        print(f"{spec.condition} | {n} | {hhat.knn_k(min(n))} | {' | '.join(us)} | "
              f"{per_step:.2f}", flush=True)


if __name__ == "__main__":
    main()
