"""Where the k-NN Ĥ's scan beats its tree: both searches over synthetic trajectories.

    python scripts/knn_scan.py [--dim D] [--queries Q]

For each number of samples per action (64 to 8,192) and each neighbour rule (k = 1, and
the default k = floor(sqrt(N))), fills a two-action model from a clipped random walk in
[-1, 1]^D, then times ``knn_predict`` over Q queries that continue the walk (best of 5,
warm start on): through the tree alone (``scan_ratio = 0``) and always scanning. Both
must give the same predictions. ``hhat.SCAN_RATIO`` is set from where they cross (see
docs/engine.md, "The k-NN Ĥ's share").
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from tamerbench.engine import hhat

ALWAYS = 10**6
"""A scan ratio above any sample count here: the search always scans."""


@numba.njit
def _fill(m: hhat.KnnModel, states: np.ndarray, labels: np.ndarray) -> None:
    for i in range(states.shape[0]):
        hhat.knn_add(m, i % 2, states[i], labels[i])


@numba.njit
def _queries(m: hhat.KnnModel, states: np.ndarray, out: np.ndarray) -> float:
    total = 0.0
    for i in range(states.shape[0]):
        hhat.knn_predict(m, states[i], out)
        total += out[0] + out[1]
    return total


def main() -> None:
    """Print one row per (k rule, samples per action)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=4)
    ap.add_argument("--queries", type=int, default=3000)
    args = ap.parse_args()
    rng = np.random.default_rng(3)
    dim, nq = args.dim, args.queries
    print("k | samples per action | tree µs | scan µs (query of both actions)")
    for k in (1, 0):
        for n in (64, 128, 256, 512, 1024, 2048, 4096, 8192):
            walk = np.clip(np.cumsum(rng.normal(0, 0.03, (2 * n + nq, dim)), axis=0), -1, 1)
            labels = rng.normal(size=2 * n)
            queries = walk[2 * n:] + rng.normal(0, 0.005, (nq, dim))
            models = {}
            for name, ratio in (("tree", 0), ("scan", ALWAYS)):
                models[name] = hhat.make_knn(2, -np.ones(dim), np.ones(dim), 2 * n, k=k,
                                             scan_ratio=ratio)
                _fill(models[name], walk[:2 * n], labels)
            out = np.zeros(2)
            best, value = {}, {}
            for _ in range(5):  # alternate, so that both meet the same load
                for name, m in models.items():
                    m.n_last[:] = 0
                    t0 = time.perf_counter()
                    value[name] = _queries(m, queries, out)
                    best[name] = min(best.get(name, np.inf), time.perf_counter() - t0)
            assert value["tree"] == value["scan"], "the searches disagree"
            print(f"{k or 'floor(sqrt(N))'} | {n} | {best['tree'] / nq * 1e6:.2f} | "
                  f"{best['scan'] / nq * 1e6:.2f}", flush=True)


if __name__ == "__main__":
    main()
