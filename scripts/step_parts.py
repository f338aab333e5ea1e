"""Time the parts of a SARSA step (RBF evaluation, Q sums, raising the traces), compiled.

    python scripts/step_parts.py [--task cart_pole] [--reps 400] [--cutoff 1e-6] [--base CHECKOUT]

Featurises 40 fixed states near the middle of the task's state box on Knox's grid
(cart pole 8^4, mountain car 40x40) and times compiled loops over them: RBF evaluation
alone, then with the Q values and slopes of every action, then also raising the traces
(best of ``--reps`` repetitions, so that other processes' interruptions drop out). With
``--base`` the same loops also run on ``features.py`` and ``sarsa.py`` of another checkout
(for example a ``git worktree`` of an older commit), interleaved repetition by repetition
in this one process, so that both versions meet the same load; the checksums printed
show whether the two give the same bits. ``--cutoff`` is ``sarsa.cutoff`` (kernels below it
are not evaluated; default the engine's 1e-6); the kept kernels per state are printed.
Uses an empty temporary numba cache.
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path


def _load(path: Path, name: str):  # noqa: ANN202 - a module
    """Import the file at ``path`` as module ``name`` (a copy on ``sys.path``)."""
    folder = Path(tempfile.mkdtemp(prefix="tamerbench-parts-src-"))
    shutil.copy(path, folder / f"{name}.py")
    sys.path.insert(0, str(folder))
    return importlib.import_module(name)


def main(argv: list[str] | None = None) -> int:
    """Command line: print per version the microseconds per state of each part."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="cart_pole", choices=("cart_pole", "mountain_car"))
    ap.add_argument("--reps", type=int, default=400)
    ap.add_argument("--cutoff", type=float, default=1e-6,
                    help="sarsa.cutoff: kernels below this are not evaluated (default 1e-6)")
    ap.add_argument("--base", help="another checkout whose engine to time beside this one")
    args = ap.parse_args(argv)
    os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="tamerbench-parts-"))

    import numpy as np
    from numba import njit

    from tamerbench.engine import features, sarsa
    from tamerbench.tasks import task_info

    versions = {"this": (features, sarsa)}
    if args.base:
        eng = Path(args.base) / "tamerbench" / "engine"
        versions["base"] = (_load(eng / "features.py", "_base_features"),
                            _load(eng / "sarsa.py", "_base_sarsa"))
    info = task_info(args.task)
    grid = (8, 0.13, 0.0, 1.0) if args.task == "cart_pole" else (40, 0.08, -1.0, 1.0)
    n, rel, lo, hi = grid
    na = info.n_actions
    rbf = features.make_rbf(info.low, info.high, n, rel, 0.1, lo, hi, args.cutoff)
    rng = np.random.default_rng(0)
    unit = np.clip(rng.normal(0.5, 0.1, size=(40, info.low.shape[0])), 0.0, 1.0)
    states = info.low + unit * (info.high - info.low)
    u0 = rng.normal(size=na * rbf.block)
    c0 = rng.uniform(0.0, 1.0, size=na * rbf.block)

    def make(ft, sa):  # noqa: ANN001, ANN202
        ra, qs, rt = ft.rbf_active, sa.q_values_slopes, sa.raise_traces

        @njit
        def go(lr, rbf, states, idx, val, out, slope, what, na, acc):  # noqa: ANN001, ANN202
            for i in range(states.shape[0]):
                k = ra(rbf, states[i], idx, val)
                if what >= 1:
                    qs(lr, rbf.block, rbf.n_state, rbf.bias, na, idx, val, k, out, slope)
                    acc[i] = out[0] + out[1]
                if what >= 2:
                    rt(lr, rbf.block, rbf.n_state, rbf.bias, i % na, idx, val, k, 0)

        return go

    # one learner and one set of buffers for every version (this package's types)
    lr = sarsa.make_learner(u0, 0.86 * 0.999)
    idx, val = np.zeros(rbf.max_active, np.int64), np.zeros(rbf.max_active)
    out, slope, acc = np.zeros(na), np.zeros(na), np.zeros(states.shape[0])
    kept = [features.rbf_active(rbf, s, idx, val) for s in states]
    print(f"cutoff {args.cutoff:g}: window {min(n, 2 * rbf.radius + 1)} cells per dimension, "
          f"{rbf.max_active} candidates, kept {np.mean(kept):.0f} per state "
          f"(min {min(kept)}, max {max(kept)})")
    runs = {}
    for name, (ft, sa) in versions.items():
        lr.u[:], lr.c[:], lr.scalars[0], lr.scalars[1] = u0, c0, 0.3, 1.0
        go = make(ft, sa)
        go(lr, rbf, states, idx, val, out, slope, 2, na, acc)
        print(f"{name}: checksum of Q {acc.tobytes().hex()[-16:]}, "
              f"sum u {lr.u.sum()!r}, sum c {lr.c.sum()!r}")
        runs[name] = go
    best = {(v, w): np.inf for v in runs for w in range(3)}
    for _ in range(args.reps):
        for v, go in runs.items():
            for w in range(3):
                t = time.perf_counter()
                go(lr, rbf, states, idx, val, out, slope, w, na, acc)
                best[v, w] = min(best[v, w], time.perf_counter() - t)
    for v in runs:
        b = [best[v, w] / states.shape[0] * 1e6 for w in range(3)]
        print(f"{args.task} {v}: rbf {b[0]:.3f}  q {b[1] - b[0]:.3f}  raise {b[2] - b[1]:.3f}  "
              f"total {b[2]:.3f} us per state")
    return 0


if __name__ == "__main__":
    sys.exit(main())
