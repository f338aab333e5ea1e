"""Tests of the H-hat models: exact k-NN, linear gradient steps, the original human models."""

import json
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit
from numba.core import config as numba_config

from tamerbench.engine import hhat
from tamerbench.engine.features import make_rbf, rbf_active, rbf_dense

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "knox-mc-hhat"
needs_data = pytest.mark.skipif(
    not DATA.is_dir(),
    reason=f"original human models not found at {DATA} (../shared/data/knox-mc-hhat)")


# ------------------------------------------------------------------ brute-force reference


def brute_knn(points, labels, query, low, high, k_fixed=0):
    """Plain reference: k = max(1, floor(sqrt(N))) (or ``k_fixed``, at most N) nearest by
    stable sort; mean label."""
    points = np.asarray(points, dtype=float).reshape(-1, len(low))
    n = len(points)
    if n == 0:
        return 0.0, np.zeros(0, dtype=int)
    p = (points - low) / (high - low)
    q = (np.asarray(query) - low) / (high - low)
    d2 = np.zeros(n)
    for j in range(len(low)):  # summed in dimension order, as documented
        d2 += (p[:, j] - q[j]) ** 2
    k = max(1, int(np.floor(np.sqrt(n)))) if k_fixed <= 0 else min(k_fixed, n)
    chosen = np.sort(np.argsort(d2, kind="stable")[:k])
    total = 0.0
    for i in chosen:  # insertion order, sequential
        total += labels[i]
    return total / k, chosen


def fill(model, states, actions, labels):
    """Add samples one at a time; return per-action lists for the reference."""
    per = [([], []) for _ in range(model.count.shape[0])]
    for s, a, y in zip(states, actions, labels, strict=True):
        hhat.knn_add(model, int(a), s, float(y))
        per[a][0].append(s)
        per[a][1].append(y)
    return per


def check_against_brute(model, per, queries):
    n_actions = model.count.shape[0]
    out = np.zeros(n_actions)
    idx = np.zeros(model.heap_i.shape[0], np.int64)
    for q in queries:
        hhat.knn_predict(model, q, out)
        for a in range(n_actions):
            want, chosen = brute_knn(*per[a], q, model.low, model.high, model.k)
            k = hhat.knn_neighbours(model, a, q, idx)
            np.testing.assert_array_equal(idx[:k], chosen)
            assert out[a] == want


# ------------------------------------------------------------------ k-NN


SEARCHES = pytest.mark.parametrize("scan_ratio", [0, hhat.SCAN_RATIO], ids=["tree", "scan"])
"""Both searches: the tree alone (``scan_ratio = 0``) and the default, which scans warm queries."""


@SEARCHES
@pytest.mark.parametrize("dim", [2, 4])
@pytest.mark.parametrize("n", [0, 1, 5, 100, 3000])
def test_knn_matches_brute_force(dim, n, scan_ratio):
    rng = np.random.default_rng(1000 * dim + n)
    low, high = rng.uniform(-3, -1, dim), rng.uniform(1, 3, dim)
    centre, spread = rng.uniform(low / 2, high / 2), (high - low) / 8
    states = centre + spread * rng.standard_normal((n, dim))
    actions = rng.integers(0, 2, n)
    model = hhat.make_knn(2, low, high, capacity=n, leaf_size=8, min_tail=8,
                          scan_ratio=scan_ratio)
    per = fill(model, states, actions, rng.standard_normal(n))
    inside = states[rng.integers(0, n, 15)] + 0.1 * spread * rng.standard_normal((15, dim)) \
        if n else np.zeros((0, dim))
    outside = rng.uniform(2 * low - high, 2 * high - low, (15, dim))  # beyond the bounds too
    check_against_brute(model, per, np.vstack([inside, outside]))
    if n >= 100:
        assert model.n_tree.min() > 0, "the tree path was not exercised"


@SEARCHES
@pytest.mark.parametrize("k", [1, 3, 50])
def test_knn_with_a_fixed_k_matches_brute_force(k, scan_ratio):
    """``hhat.k``: a fixed number of neighbours (capped at the samples), tree and tail."""
    rng = np.random.default_rng(7 + k)
    low, high = np.array([-1.2, -0.07]), np.array([0.6, 0.07])
    for n in (0, 2, 40, 600):
        model = hhat.make_knn(2, low, high, capacity=n, leaf_size=8, min_tail=8, k=k,
                              scan_ratio=scan_ratio)
        states = low + (high - low) * rng.random((n, 2))
        per = fill(model, states, rng.integers(0, 2, n), rng.standard_normal(n))
        check_against_brute(model, per, low + (high - low) * rng.random((10, 2)))
    with pytest.raises(ValueError, match="k must be >= 0"):
        hhat.make_knn(2, low, high, capacity=4, k=-1)


lattice = st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4), st.integers(0, 1),
                             st.integers(-3, 3)), max_size=120)


@settings(max_examples=60, deadline=None)
@given(samples=lattice, queries=st.lists(st.tuples(st.integers(-2, 6), st.integers(-2, 6)),
                                         min_size=1, max_size=5))
def test_knn_ties_broken_by_insertion_order(samples, queries):
    """Many equal distances (states on a coarse lattice, duplicates): the earlier sample
    wins, in the tree and in the scan."""
    for scan_ratio in (0, hhat.SCAN_RATIO):
        model = hhat.make_knn(2, [0.0, 0.0], [1.0, 1.0], capacity=120, leaf_size=2,
                              min_tail=1, scan_ratio=scan_ratio)
        states = [np.array([x, y]) / 4.0 for x, y, _, _ in samples]
        per = fill(model, states, [a for *_, a, _ in samples], [y / 2 for *_, y in samples])
        check_against_brute(model, per, [np.array(q) / 4.0 for q in queries])


@SEARCHES
def test_knn_warm_start_along_a_trajectory_matches_brute_force(scan_ratio):
    """Queries a small step apart, samples added between them (k grows), a NaN query: the
    warm start (the last query's neighbours bound the next search) finds the same k."""
    rng = np.random.default_rng(7)
    low, high = -np.ones(4), np.ones(4)
    walk = np.cumsum(rng.normal(0, 0.03, (900, 4)), axis=0)
    model = hhat.make_knn(2, low, high, capacity=900, leaf_size=8, min_tail=8,
                          scan_ratio=scan_ratio)
    per = fill(model, walk[:400], rng.integers(0, 2, 400), rng.normal(size=400))
    queries = walk[100:160] + rng.normal(0, 0.005, (60, 4))
    check_against_brute(model, per, queries)
    assert np.all(model.n_last == [hhat.knn_k(int(n)) for n in model.count])  # warm
    for chunk in range(5):  # grow the model between stretches of the trajectory
        lo = 400 + 100 * chunk
        more = fill(model, walk[lo:lo + 100], rng.integers(0, 2, 100), rng.normal(size=100))
        for a in range(2):
            per[a][0].extend(more[a][0])
            per[a][1].extend(more[a][1])
        check_against_brute(model, per, walk[lo + 50:lo + 70] + rng.normal(0, 0.005, (20, 4)))
    out = np.zeros(2)
    hhat.knn_predict(model, np.full(4, np.nan), out)  # a NaN query leaves later ones exact
    check_against_brute(model, per, walk[800:810])


def test_knn_small_cases_by_hand():
    model = hhat.make_knn(2, [0.0], [10.0], capacity=4)
    out = np.full(2, np.nan)
    hhat.knn_predict(model, np.array([3.0]), out)
    assert out.tolist() == [0.0, 0.0]  # no samples: 0
    for x, y in [(1.0, 1.0), (2.0, 2.0), (9.0, 9.0), (8.0, 8.0)]:
        hhat.knn_add(model, 0, np.array([x]), y)
    hhat.knn_predict(model, np.array([0.0]), out)
    assert out.tolist() == [1.5, 0.0]  # N = 4, k = 2: the labels 1 and 2
    with pytest.raises(ValueError, match="full"):
        hhat.knn_add(model, 0, np.array([5.0]), 5.0)


@njit
def _query_loop(model, queries, out):
    acc = 0.0
    for i in range(queries.shape[0]):
        hhat.knn_predict(model, queries[i], out)
        acc += out[0] + out[1]
    return acc


@njit
def _add_loop(model, states, actions, labels):
    for i in range(states.shape[0]):
        hhat.knn_add(model, actions[i], states[i], labels[i])


def test_knn_query_cost_at_10000_samples():
    """Cost of one knn_predict (both actions) after 10,000 samples in 4-D; printed, not asserted.

    Measured on the shared 2-core dev machine (noisy): 25-65 us with the KD-tree against
    80-165 us for the same exact selection with the tree disabled (a linear scan), about
    5,000 samples per action; at 20,000 samples about 90-140 us against 230-380 us.
    """
    rng = np.random.default_rng(7)
    n, dim = 10_000, 4
    states = np.clip(np.cumsum(rng.normal(0, 0.02, (n, dim)), axis=0), -1, 1)  # a trajectory
    actions, labels = rng.integers(0, 2, n), rng.standard_normal(n)
    n_queries = 20 if numba_config.DISABLE_JIT else 2000
    queries = states[rng.integers(0, n, n_queries)] + rng.normal(0, 0.05, (n_queries, dim))
    times = {}
    for name, min_tail in (("kd-tree", 32), ("brute force", n + 1)):
        model = hhat.make_knn(2, -np.ones(dim), np.ones(dim), n, min_tail=min_tail)
        _add_loop(model, states, actions, labels)
        out = np.zeros(2)
        _query_loop(model, queries[:2], out)  # compile
        start = time.perf_counter()
        times[name] = _query_loop(model, queries, out), time.perf_counter() - start
    assert times["kd-tree"][0] == times["brute force"][0]
    print("\nk-NN query (2 actions, N=10,000, 4-D): "
          + ", ".join(f"{k} {t / len(queries) * 1e6:.1f} us" for k, (_, t) in times.items()))


# ------------------------------------------------------------------ linear


def mc_rbf():
    return make_rbf(low=[-1.2, -0.07], high=[0.6, 0.07], n=40, rel_width=0.08, bias=0.1,
                    lo=-1, hi=1)


def features(rbf, state):
    idx, val = np.zeros(rbf.max_active, np.int64), np.zeros(rbf.max_active)
    return idx, val, rbf_active(rbf, np.asarray(state, dtype=float), idx, val)


def test_linear_update_reduces_error():
    rbf = make_rbf(low=[0.0, 0.0], high=[1.0, 1.0], n=5, rel_width=0.5, bias=0.1)
    idx, val, k = features(rbf, [0.3, 0.7])
    w = hhat.make_linear(rbf, 3, 0.0)
    label, errors = 1.5, []
    for _ in range(5):
        before = label - _predict(rbf, w, idx, val, k)[1]
        assert hhat.linear_update(rbf, w, 1, idx, val, k, label, 0.1) == before
        errors.append(before**2)
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False))


def test_linear_update_full_step_reaches_label():
    """With lr * |phi|^2 = 1 the step w += lr * (y - w.phi) * phi gives w.phi = y exactly."""
    rbf = make_rbf(low=[0.0, 0.0], high=[1.0, 1.0], n=5, rel_width=0.5, bias=0.1)
    idx, val, k = features(rbf, [0.3, 0.7])
    norm2 = float(np.sum(val[:k] ** 2) + rbf.bias**2)  # bias feature included
    w = hhat.make_linear(rbf, 3, 0.0)
    w[: rbf.block] = 0.25
    w[rbf.block:] = -0.5
    before = w.copy()
    hhat.linear_update(rbf, w, 1, idx, val, k, 1.5, 1.0 / norm2)
    assert _predict(rbf, w, idx, val, k)[1] == pytest.approx(1.5, abs=1e-12)
    changed = np.flatnonzero(w != before)
    assert changed.min() >= rbf.block and changed.max() == 2 * rbf.block - 1  # bias last


def _predict(rbf, w, idx, val, k):
    out = np.zeros(w.shape[0] // rbf.block)
    hhat.linear_predict(rbf, w, out.shape[0], idx, val, k, out)
    return out


# ------------------------------------------------------------------ fixed (original models)


@needs_data
def test_original_model_matches_dense_features():
    rbf = mc_rbf()
    w = hhat.load_weights(DATA / "H1-100.model", 3 * rbf.block)
    assert w.shape == (4803,) and rbf.block == 1601
    rng = np.random.default_rng(3)
    out = np.zeros(3)
    for state in rng.uniform([-1.2, -0.07], [0.6, 0.07], (50, 2)):
        idx, val, k = features(rbf, state)
        hhat.linear_predict(rbf, w, 3, idx, val, k, out)
        phi = rbf_dense(rbf, state)
        dense = [w[a * 1601:a * 1601 + 1600] @ phi + w[a * 1601 + 1600] * 0.1 for a in range(3)]
        np.testing.assert_allclose(out, dense, rtol=0, atol=1e-4)
        assert np.all(np.abs(out) < 3.0)


@pytest.mark.parametrize("content, what", [
    (json.dumps([0.5] * 10), "found 10 entries"),
    (json.dumps({"w": [0.5] * 12}), "found a JSON dict"),
    ("[0.5, 0.5,", "not valid JSON"),
    (json.dumps([0.5] * 11 + ["x"]), "entry 11"),
    (None, "cannot read"),
])
def test_bad_weight_files_name_the_path(tmp_path, content, what):
    path = tmp_path / "bad.model"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ValueError) as info:
        hhat.load_weights(str(path), 12)
    message = str(info.value)
    assert str(path) in message and what in message and "12 numbers" in message
    assert "\n" not in message


def test_good_weight_file(tmp_path):
    path = tmp_path / "ok.model"
    path.write_text(json.dumps([1, 2.5, -3]))
    np.testing.assert_array_equal(hhat.load_weights(path, 3), [1.0, 2.5, -3.0])


# ------------------------------------------------------------------ dispatch


def test_dispatch_by_kind_code():
    assert hhat.KIND_CODES == {"linear": hhat.LINEAR, "knn": hhat.KNN, "fixed": hhat.FIXED}
    assert (hhat.NONE, hhat.LINEAR, hhat.KNN, hhat.FIXED) == (0, 1, 2, 3)
    rbf = make_rbf(low=[0.0, 0.0], high=[1.0, 1.0], n=5, rel_width=0.5, bias=0.1)
    state = np.array([0.3, 0.7])
    idx, val, k = features(rbf, state)
    knn = hhat.make_knn(2, rbf.low, rbf.high, capacity=4)
    out = np.full(2, np.nan)
    for kind in (hhat.NONE, hhat.LINEAR, hhat.KNN, hhat.FIXED):
        w = hhat.make_linear(rbf, 2, 0.0)
        hhat.update(kind, rbf, w, knn, 1, state, idx, val, k, 2.0, 0.5)
        hhat.predict(kind, rbf, w, knn, 2, state, idx, val, k, out)
        assert out[0] == 0.0
        assert (out[1] != 0.0) == (kind in (hhat.LINEAR, hhat.KNN))
    assert out[1] == 0.0 and knn.count.tolist() == [0, 1]
