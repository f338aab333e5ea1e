import math

import numpy as np
import pytest

from tamerbench.engine.features import make_rbf, rbf_active, rbf_dense
from tamerbench.engine.sarsa import make_learner, q_values

MC_LOW, MC_HIGH = np.array([-1.2, -0.07]), np.array([0.6, 0.07])


def active_dense(rbf, state):
    idx = np.zeros(rbf.max_active, np.int64)
    val = np.zeros(rbf.max_active)
    k = rbf_active(rbf, np.asarray(state, float), idx, val)
    out = np.zeros(rbf.n_state)
    out[idx[:k]] = val[:k]
    return out, k


def test_hand_computed_case():
    # 3 means per dim on [0, 1]: 0, 0.5, 1; rel_width 0.5 -> w = 1 * 0.5 / 2 = 0.25
    rbf = make_rbf(np.zeros(2), np.ones(2), 3, 0.5, cutoff=1e-12)
    assert rbf.width == pytest.approx(0.25)
    f, _ = active_dense(rbf, [0.5, 0.0])
    # feature (i, j) has mean (0.5 i, 0.5 j); x-major index 3 i + j
    d2 = lambda i, j: (0.5 - 0.5 * i) ** 2 + (0.0 - 0.5 * j) ** 2  # noqa: E731
    expected = [math.exp(-0.5 * d2(i, j) / 0.25) for i in range(3) for j in range(3)]
    np.testing.assert_allclose(f, expected, rtol=1e-12)
    assert f[3] == pytest.approx(1.0)  # mean (0.5, 0) sits on the state


@pytest.mark.parametrize("n, rel", [(40, 0.08), (8, 0.08), (8, 0.5), (3, 1.0)])
def test_sparse_matches_dense_within_cutoff(n, rel):
    rbf = make_rbf(MC_LOW, MC_HIGH, n, rel, lo=-1.0, hi=1.0)
    rng = np.random.default_rng(1)
    for _ in range(50):
        s = rng.uniform(MC_LOW, MC_HIGH)
        sparse, k = active_dense(rbf, s)
        dense = rbf_dense(rbf, s)
        assert np.abs(sparse - dense).max() < rbf.cutoff
        assert k <= rbf.max_active
        kept = sparse > 0
        np.testing.assert_allclose(sparse[kept], dense[kept], rtol=1e-9)


def test_knox_grid_is_sparse():
    rbf = make_rbf(MC_LOW, MC_HIGH, 40, 0.08, lo=-1.0, hi=1.0)
    assert rbf.width == pytest.approx(2 * 0.08 / 39)
    _, k = active_dense(rbf, [-0.5, 0.0])
    assert 50 < k < 250  # of 1600 kernels


def test_four_dims_and_outside_bounds():
    low, high = -np.ones(4), np.ones(4)
    rbf = make_rbf(low, high, 4, 0.5)
    for s in ([0.1, -0.3, 0.9, 0.0], [3.0, -5.0, 0.0, 0.2]):
        sparse, _ = active_dense(rbf, s)
        assert np.abs(sparse - rbf_dense(rbf, s)).max() < rbf.cutoff


def test_state_action_layout_with_bias():
    rbf = make_rbf(MC_LOW, MC_HIGH, 8, 0.3, bias=0.1, lo=-1.0, hi=1.0)
    rng = np.random.default_rng(2)
    w = rng.normal(size=3 * rbf.block)
    s = np.array([-0.4, 0.01])
    idx = np.zeros(rbf.max_active, np.int64)
    val = np.zeros(rbf.max_active)
    k = rbf_active(rbf, s, idx, val)
    q = np.zeros(3)
    q_values(make_learner(w, 0.5), rbf.block, rbf.n_state, rbf.bias, 3, idx, val, k, q)
    phi = np.append(rbf_dense(rbf, s), 0.1)
    expected = [w[a * rbf.block:(a + 1) * rbf.block] @ phi for a in range(3)]
    np.testing.assert_allclose(q, expected, atol=1e-5)


def test_unit_normalisation_at_rel_width_r_equals_symmetric_at_2r():
    """``sarsa.normalise``: [0, 1] at relWidth r gives the same features as [-1, 1] at 2r
    (the distances halve and Knox's w halves twice over)."""
    from tamerbench.engine.loop import q_grid
    from tamerbench.spec import RunSpec, SarsaParams, resolve

    unit = q_grid(resolve(RunSpec(sarsa=SarsaParams(normalise="unit", rbf_per_dim=34,
                                                    rel_width=0.062))))
    sym = q_grid(resolve(RunSpec(sarsa=SarsaParams(rbf_per_dim=34, rel_width=0.124))))
    assert (unit.lo, unit.hi, sym.lo, sym.hi) == (0.0, 1.0, -1.0, 1.0)
    default = resolve(RunSpec())
    assert default.sarsa.normalise == "symmetric"
    assert resolve(RunSpec(task="cart_pole")).sarsa.normalise == "unit"
    rng = np.random.default_rng(3)
    states = np.column_stack([rng.uniform(-1.2, 0.6, 50), rng.uniform(-0.07, 0.07, 50)])
    for s in states:
        np.testing.assert_allclose(rbf_dense(unit, s), rbf_dense(sym, s), rtol=1e-12,
                                   atol=1e-15)
