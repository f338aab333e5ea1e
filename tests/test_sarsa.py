import numpy as np
import pytest

from tamerbench.engine.sarsa import (
    ACCUMULATING,
    REPLACING,
    argmax_ties,
    egreedy,
    make_learner,
    q_values,
    raise_traces,
    td_update,
    weights,
)


def dense_reference(w0, steps, decay, mode, block, n_state, bias):
    """Plain dense SARSA(lambda) weight/trace bookkeeping for the same sequence."""
    w, e = w0.copy(), np.zeros_like(w0)
    for action, idx, val, step in steps:
        phi = np.zeros_like(w0)
        phi[action * block + idx] = val
        phi[action * block + n_state] = bias
        e = e + phi if mode == ACCUMULATING else np.maximum(e, phi)
        w += step * e
        e *= decay
    return w


@pytest.mark.parametrize("mode", [REPLACING, ACCUMULATING])
@pytest.mark.parametrize("decay", [0.84, 0.3, 0.0, 1.0])
def test_lazy_traces_equal_dense_traces(mode, decay):
    rng = np.random.default_rng(0)
    n_state, block, n_actions, bias = 30, 31, 3, 0.1
    w0 = rng.normal(size=n_actions * block)
    lr = make_learner(w0, decay)
    steps = []
    for _ in range(400):  # long enough to pass several renormalisations
        action = int(rng.integers(n_actions))
        idx = rng.choice(n_state, size=6, replace=False)
        val = rng.uniform(0.01, 1.0, size=6)
        step = float(rng.normal())
        raise_traces(lr, block, n_state, bias, action, idx, val, 6, mode)
        td_update(lr, step)
        steps.append((action, idx, val, step))
    expected = dense_reference(w0, steps, decay, mode, block, n_state, bias)
    np.testing.assert_allclose(weights(lr), expected, rtol=1e-9, atol=1e-9)
    q = np.zeros(n_actions)
    q_values(lr, block, n_state, bias, n_actions, steps[-1][1], steps[-1][2], 6, q)
    for a in range(n_actions):
        blk = expected[a * block:(a + 1) * block]
        ref = blk[steps[-1][1]] @ steps[-1][2] + blk[n_state] * bias
        assert q[a] == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_argmax_ties_rules():
    rng = np.random.default_rng(0)
    v = np.array([1.0, 3.0, 3.0])
    picks = {argmax_ties(v, -1, False, rng) for _ in range(200)}
    assert picks == {1, 2}
    assert all(argmax_ties(v, 2, True, rng) == 2 for _ in range(50))
    assert argmax_ties(np.array([0.0, 5.0, 1.0]), 0, True, rng) == 1


def test_egreedy_explores_at_rate_epsilon():
    rng = np.random.default_rng(3)
    v = np.array([0.0, 1.0, 0.0])
    n = 20000
    greedy = sum(egreedy(v, 0.3, -1, False, rng) == 1 for _ in range(n))
    # P(greedy) = 0.7 + 0.3 / 3 = 0.8
    assert abs(greedy / n - 0.8) < 0.015
