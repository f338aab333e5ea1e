import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from tamerbench.engine import combine as cb
from tamerbench.engine.features import make_rbf, rbf_active
from tamerbench.spec import TECHNIQUES

BETA_TECHS = [cb.SARSA, cb.REWARD_SHAPING, cb.Q_AUGMENTATION, cb.ACTION_BIASING,
              cb.CONTROL_SHARING]


def test_codes_cover_techniques():
    assert list(cb.TECHNIQUE_CODES) == list(TECHNIQUES)
    assert sorted(cb.TECHNIQUE_CODES.values()) == list(range(6))


@pytest.mark.parametrize("knox_ties", [False, True])
@pytest.mark.parametrize("tech", BETA_TECHS)
def test_beta_zero_reproduces_sarsa(tech, knox_ties):
    data = np.random.default_rng(5)
    r1, r2 = np.random.default_rng(11), np.random.default_rng(11)
    scratch = np.zeros(3)
    prev1 = prev2 = 0
    for _ in range(2000):
        q = np.round(data.normal(size=3), 1)  # coarse values: frequent ties
        h = data.normal(size=3)
        a1 = cb.select_action(cb.SARSA, q, h, 0.0, 0.2, prev1, knox_ties, r1, scratch)
        a2 = cb.select_action(tech, q, h, 0.0, 0.2, prev2, knox_ties, r2, scratch)
        assert a1 == a2
        a3 = cb.select_action_betas(tech, q, h, np.zeros(3), 0.2, prev2, knox_ties, r2, scratch)
        a4 = cb.select_action(cb.SARSA, q, h, 0.0, 0.2, prev1, knox_ties, r1, scratch)
        assert a3 == a4
        prev1, prev2 = a1, a2
    assert r1.bit_generator.state == r2.bit_generator.state


@pytest.mark.parametrize("beta", [1.0, 1.5, 40.0])
def test_control_sharing_full_beta_follows_hhat(beta):
    rng = np.random.default_rng(0)
    data = np.random.default_rng(1)
    for _ in range(500):
        q, h = data.normal(size=3), data.normal(size=3)
        a = cb.select_action(cb.CONTROL_SHARING, q, h, beta, 1.0, 0, False, rng, np.zeros(3))
        assert a == int(np.argmax(h))


def test_control_sharing_partial_beta_frequency():
    rng = np.random.default_rng(2)
    q, h = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    picks = [cb.select_action(cb.CONTROL_SHARING, q, h, 0.3, 0.0, 0, False, rng, np.zeros(3))
             for _ in range(4000)]
    assert set(picks) == {0, 2}
    assert np.mean(np.array(picks) == 2) == pytest.approx(0.3, abs=0.03)


@pytest.mark.parametrize("tech", [cb.Q_AUGMENTATION, cb.ACTION_BIASING])
def test_biased_selection_on_q_plus_beta_h(tech):
    rng = np.random.default_rng(0)
    q, h = np.array([1.0, 0.0, 0.2]), np.array([0.0, 1.0, -1.0])
    sc = np.zeros(3)
    assert cb.select_action(tech, q, h, 2.0, 0.0, 0, False, rng, sc) == 1
    assert cb.select_action(tech, q, h, 0.5, 0.0, 0, False, rng, sc) == 0
    # per-action beta: only action 2's H counts
    betas = np.array([0.0, 0.0, -5.0])
    assert cb.select_action_betas(tech, q, h, betas, 0.0, 0, False, rng, sc) == 2
    assert cb.select_action_betas(tech, q, h, np.array([0, 3.0, 0]), 0.0, 0, False, rng, sc) == 1


def test_other_selections():
    rng = np.random.default_rng(0)
    q, h = np.array([1.0, 0.0, 0.2]), np.array([0.0, 1.0, -1.0])
    sc = np.zeros(3)
    assert cb.select_action(cb.TAMER, q, h, 0.0, 1.0, 0, False, rng, sc) == 1
    for tech in (cb.SARSA, cb.REWARD_SHAPING):
        assert cb.select_action(tech, q, h, 100.0, 0.0, 0, False, rng, sc) == 0


def test_td_value_and_shaped_reward():
    assert cb.td_value(cb.Q_AUGMENTATION, 1.0, 2.0, 0.5) == 2.0
    for tech in (cb.SARSA, cb.ACTION_BIASING, cb.CONTROL_SHARING, cb.REWARD_SHAPING):
        assert cb.td_value(tech, 1.0, 2.0, 0.5) == 1.0
    assert cb.shaped_reward(cb.REWARD_SHAPING, -1.0, 0.5, 2.0) == 0.0
    for tech in (cb.SARSA, cb.Q_AUGMENTATION, cb.ACTION_BIASING, cb.CONTROL_SHARING):
        assert cb.shaped_reward(tech, -1.0, 0.5, 2.0) == -1.0


def test_sequential_beta():
    assert cb.sequential_beta(cb.ACTION_BIASING, 2.0, 0.98, 0) == 2.0
    assert cb.sequential_beta(cb.CONTROL_SHARING, 2.0, 0.98, 3) == pytest.approx(2 * 0.98**3)
    assert cb.sequential_beta(cb.Q_AUGMENTATION, 2.0, 0.98, 50) == 2.0


# --------------------------------------------------------------------------- eligibility

RBF = make_rbf(np.zeros(2), np.ones(2), 6, 0.1)


def _feats(state):
    idx = np.zeros(RBF.max_active, np.int64)
    val = np.zeros(RBF.max_active)
    k = rbf_active(RBF, np.asarray(state, float), idx, val)
    return idx, val, k


def _dense_beta(e, idx, val, k, cs):
    f = val[:k]
    return cs * float(np.minimum(1.0, e[idx[:k]]) @ f) / float(f.sum())


_op = hs.tuples(hs.sampled_from(["train", "decay", "beta"]),
                hs.tuples(hs.floats(0, 1), hs.floats(0, 1)), hs.floats(0.0, 1.0))


@settings(max_examples=80, deadline=None)
@given(hs.lists(_op, max_size=80), hs.floats(0.0, 200.0))
def test_beta_in_range_and_matches_dense_reference(ops, cs):
    el = cb.make_eligibility(RBF.n_state)
    dense = np.zeros(RBF.n_state)
    out = np.zeros(RBF.n_state)
    for kind, state, x in ops:
        idx, val, k = _feats(state)
        if kind == "train":
            cb.elig_train(el, idx, val, k, x)
            dense[idx[:k]] = np.minimum(1.0, dense[idx[:k]] + x * val[:k])
        elif kind == "decay":
            cb.elig_decay(el, x)
            dense *= x
        beta = cb.elig_beta(el, idx, val, k, cs)
        assert 0.0 <= beta <= cs
        assert beta == pytest.approx(_dense_beta(dense, idx, val, k, cs), rel=1e-9, abs=1e-300)
        cb.elig_values(el, out)
        np.testing.assert_allclose(out, dense, rtol=1e-9, atol=1e-300)


def test_beta_rises_with_training_and_decays_after():
    el = cb.make_eligibility(RBF.n_state)
    near, far = _feats([0.3, 0.3]), _feats([1.0, 1.0])
    cs = 100.0
    betas = []
    for _ in range(25):
        cb.elig_train(el, *near, 0.2)
        betas.append(cb.elig_beta(el, *near, cs))
    assert np.all(np.diff(betas) >= 0) and betas[-1] > 0.5 * cs
    assert cb.elig_beta(el, *far, cs) < 1e-4 * cs
    raw = el.raw.copy()
    decayed = []
    for _ in range(200):
        cb.elig_decay(el, 0.95)
        decayed.append(cb.elig_beta(el, *near, cs))
    np.testing.assert_array_equal(el.raw, raw)  # O(1) decay: only the scale changed
    assert np.all(np.diff(decayed) < 0) and decayed[-1] < 1e-3 * cs


def test_scale_renormalisation_keeps_values():
    el = cb.make_eligibility(RBF.n_state)
    dense = np.zeros(RBF.n_state)
    idx, val, k = _feats([0.5, 0.5])
    for factor in (1e-80, 1e-80, 1e-10):
        cb.elig_train(el, idx, val, k, 0.7)
        dense[idx[:k]] = np.minimum(1.0, dense[idx[:k]] + 0.7 * val[:k])
        cb.elig_decay(el, factor)
        dense *= factor
    assert el.scale[0] >= 1e-150
    cb.elig_train(el, idx, val, k, 0.7)
    dense[idx[:k]] = np.minimum(1.0, dense[idx[:k]] + 0.7 * val[:k])
    out = np.zeros(RBF.n_state)
    cb.elig_values(el, out)
    np.testing.assert_allclose(out, dense, rtol=1e-9, atol=1e-300)


def test_state_action_blocks_via_offset():
    el = cb.make_eligibility(3 * RBF.n_state)
    idx, val, k = _feats([0.2, 0.7])
    for _ in range(10):
        cb.elig_train(el, idx, val, k, 0.2, RBF.n_state)  # action 1 trained
    b = [cb.elig_beta(el, idx, val, k, 1.0, a * RBF.n_state) for a in range(3)]
    assert b[0] == 0.0 and b[2] == 0.0 and b[1] > 0.5
    assert cb.elig_beta(el, idx, val, 0, 1.0) == 0.0  # no active feature


@pytest.mark.parametrize("n_actions", [1, 2, 3, 4])
def test_elig_betas_equal_elig_beta_of_every_action(n_actions):
    """The one-pass betas are bit for bit each action's own elig_beta (and 0 without features)."""
    rng = np.random.default_rng(n_actions)
    el = cb.make_eligibility(n_actions * RBF.n_state)
    for _ in range(40):
        idx, val, k = _feats(rng.uniform(-1, 1, 2))
        cb.elig_train(el, idx, val, k, 0.3, int(rng.integers(n_actions)) * RBF.n_state)
        cb.elig_decay(el, 0.93)
    out = np.full(n_actions, np.nan)
    distinct = 0
    for point in rng.uniform(-1, 1, (20, 2)):
        idx, val, k = _feats(point)
        for cs in (1.0, 200.0):
            cb.elig_betas(el, idx, val, k, cs, RBF.n_state, n_actions, out)
            want = [cb.elig_beta(el, idx, val, k, cs, a * RBF.n_state) for a in range(n_actions)]
            assert list(out) == want
            distinct += len(set(want)) == n_actions and min(want) > 0.0
    assert distinct > 5  # the betas differ between actions, none of them 0
    cb.elig_betas(el, idx, val, 0, 1.0, RBF.n_state, n_actions, out)
    assert list(out) == [0.0] * n_actions
