"""Loop-level properties of the combination techniques and both TAMER+RL modes (§3, §4)."""

from dataclasses import replace

import numpy as np
import pytest

from tamerbench.engine.loop import run
from tamerbench.spec import TECHNIQUES, HhatParams, RunSpec, SarsaParams, TrainerParams

KNOX = TrainerParams("knox-handcoded")
SMALL = SarsaParams(rbf_per_dim=10, rel_width=0.3)


def same(a, b, keys=("reward", "steps", "terminated", "truncated")):
    return all(np.array_equal(a[k], b[k]) for k in keys)


@pytest.mark.parametrize("technique", [t for t in TECHNIQUES if t not in ("sarsa", "tamer")])
@pytest.mark.parametrize("mode", ["sequential", "simultaneous"])
def test_beta_zero_is_sarsa(technique, mode):
    base = RunSpec(task="mountain_car", episodes=12, sarsa=SMALL, replicate=3)
    sarsa = run(base)
    spec = replace(base, technique=technique, mode=mode, beta=0.0, cs=0.0, train_episodes=4,
                   trainer=KNOX, hhat=HhatParams(rbf_per_dim=10, rel_width=0.3))
    out = run(spec)
    assert same(out, sarsa)
    assert out["feedback_events"][:4].sum() > 0 if mode == "simultaneous" else True


def test_beta_zero_is_sarsa_on_cart_pole_with_knn():
    base = RunSpec(task="cart_pole", episodes=10, sarsa=SarsaParams(rbf_per_dim=4))
    spec = replace(base, technique="action_biasing", mode="simultaneous", cs=0.0,
                   train_episodes=3, hhat=HhatParams(kind="knn"), trainer=KNOX)
    assert same(run(spec), run(base))


def test_control_sharing_beta_one_follows_hhat(knox_hhat_dir):
    """beta >= 1 (no annealing): every action is argmax Ĥ, i.e. the TAMER-only policy."""
    fixed = HhatParams(kind="fixed", path=str(knox_hhat_dir / "H1-100.model"))
    base = RunSpec(task="mountain_car", episodes=8, hhat=fixed, beta_decay=1.0)
    tamer = run(replace(base, technique="tamer"))
    for beta in (1.0, 3.0):
        assert same(run(replace(base, technique="control_sharing", beta=beta)), tamer)


def test_q_augmentation_changes_learning_action_biasing_only_selection(knox_hhat_dir):
    fixed = HhatParams(kind="fixed", path=str(knox_hhat_dir / "H1-100.model"))
    base = RunSpec(task="mountain_car", episodes=30, hhat=fixed, beta=1.0)
    ab = run(replace(base, technique="action_biasing"))
    qa = run(replace(base, technique="q_augmentation"))
    assert not same(ab, qa)
    # beta is annealed for action biasing and constant for Q augmentation (§3.1)
    np.testing.assert_allclose(ab["mean_beta"], 0.98 ** np.arange(30))
    np.testing.assert_allclose(qa["mean_beta"], 1.0)


def test_simultaneous_training_window_and_feedback():
    spec = RunSpec(task="mountain_car", episodes=10, sarsa=SMALL, technique="control_sharing",
                   mode="simultaneous", cs=2.0, train_start=3, train_episodes=4, trainer=KNOX,
                   hhat=HhatParams(rbf_per_dim=10, rel_width=0.3))
    out = run(spec)
    assert list(out["training"]) == [False, False, True, True, True, True] + [False] * 4
    assert np.all(out["feedback_events"][out["training"]] == out["steps"][out["training"]])
    assert np.all(out["feedback_events"][~out["training"]] == 0)
    assert np.all(out["mean_beta"][:2] == 0.0)
    assert np.all((out["mean_beta"] >= 0) & (out["mean_beta"] <= 2.0))
    assert out["mean_beta"][5] > 0.1
    # after training stops, beta decays towards zero
    assert out["mean_beta"][-1] < out["mean_beta"][6]


def test_sequential_phase_one_is_not_counted():
    spec = RunSpec(task="mountain_car", episodes=6, sarsa=SMALL, technique="action_biasing",
                   beta=5.0, train_episodes=5, trainer=KNOX,
                   hhat=HhatParams(rbf_per_dim=10, rel_width=0.3))
    out = run(spec)
    assert len(out["reward"]) == 6
    assert not out["training"].any() and out["feedback_events"].sum() == 0
    # the trained Ĥ changed the RL run
    assert not same(out, run(replace(spec, beta=0.0)))


def _mean_rewards(spec, runs):
    return np.array([run(replace(spec, replicate=r))["reward"].mean() for r in range(runs)])


@pytest.mark.slow
def test_sequential_human_models_beat_sarsa(knox_hhat_dir):
    """Sequential mountain car, 500 episodes, H1-100 (paper Fig. 1); 10 runs each.

    Measured mean reward per episode (SE): SARSA-only -115.3 (1.9); action biasing
    beta0 = 10: -99.9 (0.4); control sharing beta0 = 1: -99.5 (0.2).
    """
    fixed = HhatParams(kind="fixed", path=str(knox_hhat_dir / "H1-100.model"))
    base = RunSpec(task="mountain_car", episodes=500, hhat=fixed)
    sarsa = _mean_rewards(base, 10)
    for technique, beta in (("action_biasing", 10.0), ("control_sharing", 1.0)):
        got = _mean_rewards(replace(base, technique=technique, beta=beta), 10)
        assert got.mean() > sarsa.mean() + 3 * np.hypot(got.std(ddof=1), sarsa.std(ddof=1)) / \
            np.sqrt(10), (technique, got.mean(), sarsa.mean())


@pytest.mark.slow
def test_simultaneous_handcoded_trainer_beats_sarsa():
    """Simultaneous mountain car, Knox's hand-coded trainer from episode 1 for 16 episodes.

    Measured mean reward per episode over 500 episodes, 5 runs (SE): SARSA-only -117.8
    (2.5); action biasing c_s = 100: -101.9 (0.9); control sharing c_s = 2: -102.2 (0.7).
    """
    base = RunSpec(task="mountain_car", episodes=500)
    sarsa = _mean_rewards(base, 5)
    for technique, cs in (("action_biasing", 100.0), ("control_sharing", 2.0)):
        spec = replace(base, technique=technique, mode="simultaneous", cs=cs, train_start=1,
                       train_episodes=16, trainer=KNOX)
        got = _mean_rewards(spec, 5)
        assert got.mean() > sarsa.mean(), (technique, got.mean(), sarsa.mean())
