"""Time the eligibility module's betas of a simultaneous step, per action and in one pass.

    python scripts/elig_parts.py [--reps 7]

On Knox's grids (cart pole 8^4, two actions; mountain car 40x40, three), featurises 200
states in the middle of the task's state box, fills the module's traces at random, and
times compiled loops that compute every action's beta as the loop did before
(``combine.elig_beta`` once per action) and as it does now (``combine.elig_betas``, one
pass), best of ``--reps``, interleaved. Both give the same bits (asserted). See
docs/engine.md, "The eligibility module's betas".
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from tamerbench.engine import combine as cb
from tamerbench.engine.features import rbf_active
from tamerbench.engine.loop import q_grid
from tamerbench.spec import RunSpec, resolve
from tamerbench.tasks import task_info


@numba.njit
def _per_action(el, idx, val, ks, block, n, out):  # noqa: ANN001, ANN202
    total = 0.0
    for r in range(idx.shape[0]):
        for a in range(n):
            out[a] = cb.elig_beta(el, idx[r], val[r], ks[r], 100.0, a * block)
        total += out[n - 1]
    return total


@numba.njit
def _one_pass(el, idx, val, ks, block, n, out):  # noqa: ANN001, ANN202
    total = 0.0
    for r in range(idx.shape[0]):
        cb.elig_betas(el, idx[r], val[r], ks[r], 100.0, block, n, out)
        total += out[n - 1]
    return total


def main() -> None:
    """Print per task the microseconds per state of both ways."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    for task in ("cart_pole", "mountain_car"):
        rbf = q_grid(resolve(RunSpec(task=task)))
        info = task_info(task)
        n = info.n_actions
        states = info.low + (info.high - info.low) * (0.3 + 0.4 * rng.random((200, len(info.low))))
        idx = np.zeros((200, rbf.max_active), np.int64)
        val = np.zeros((200, rbf.max_active))
        ks = np.array([rbf_active(rbf, s, idx[r], val[r]) for r, s in enumerate(states)])
        el = cb.make_eligibility(n * rbf.block)
        el.raw[:] = 0.5 * rng.random(el.raw.shape[0])
        out = np.zeros(n)
        best = {"per action": np.inf, "one pass": np.inf}
        sums = {}
        for _ in range(args.reps):
            for name, fn in (("per action", _per_action), ("one pass", _one_pass)):
                t0 = time.perf_counter()
                sums[name] = fn(el, idx, val, ks, rbf.block, n, out)
                best[name] = min(best[name], (time.perf_counter() - t0) / 200 * 1e6)
        assert sums["per action"] == sums["one pass"]
        print(f"{task}: {ks.mean():.0f} active features, {n} actions: " + ", ".join(
            f"{k} {v:.3f} µs" for k, v in best.items()) + " per state")


if __name__ == "__main__":
    main()
