"""Simulated trainers inside real runs: learning from them, determinism, diagnostics."""

from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from tamerbench.engine.loop import run
from tamerbench.spec import RunSpec, TrainerParams

TAMER = RunSpec(task="mountain_car", technique="tamer", episodes=5, train_episodes=20)


def greedy_rewards(preset, runs):
    spec = replace(TAMER, trainer=TrainerParams(preset))
    return np.array([run(replace(spec, replicate=r))["reward"].mean() for r in range(runs)])


@pytest.mark.slow
def test_tamer_trained_by_ideal_beats_minus_200_and_noisy_is_worse():
    """Sequential TAMER-only, 20 training episodes, greedy on the frozen Ĥ; 20 runs each.

    Measured mean reward per episode (SE): ideal -94.8 (1.5), every run above -120;
    noisy -139.2 (21.8), heavy-tailed (two runs -313 and -500). One-sided Mann-Whitney
    p = 0.0004 (Welch p = 0.028).
    """
    ideal, noisy = greedy_rewards("ideal", 20), greedy_rewards("noisy", 20)
    assert np.all(ideal > -200), ideal
    assert stats.mannwhitneyu(ideal, noisy, alternative="greater").pvalue < 0.01


def test_trainer_runs_are_deterministic_and_replicates_independent():
    spec = RunSpec(task="mountain_car", technique="action_biasing", mode="simultaneous",
                   cs=100.0, episodes=6, train_episodes=4, trainer=TrainerParams("typical"))
    a, b, c = run(spec), run(spec), run(replace(spec, replicate=1))
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["feedback_events"], c["feedback_events"])


def test_diagnostics_are_recorded():
    spec = RunSpec(task="mountain_car", technique="control_sharing", mode="simultaneous",
                   cs=2.0, episodes=6, train_start=2, train_episodes=3,
                   trainer=TrainerParams("ideal"))
    out = run(spec)
    train = out["training"]
    assert list(train) == [False, True, True, True, False, False]
    # ideal attends every step with one press each
    np.testing.assert_array_equal(out["presses"][train], out["steps"][train])
    np.testing.assert_allclose(out["active_seconds"][train], 0.2 * out["steps"][train])
    assert np.all(out["presses"][~train] == 0)
    # a 0.5 s delay under the assumed uniform [0.2, 0.8] window: 1/3 of each reward's credit
    # lands on the judged step
    # (the first training episode also has a few uncreditable untrained steps in the window)
    np.testing.assert_allclose(out["credit_accuracy"][2:4], 1 / 3, atol=1e-9)
    assert out["credit_accuracy"][1] == pytest.approx(1 / 3, abs=0.01)
    assert np.isnan(out["credit_accuracy"][0])
    assert 0.0 <= np.nanmin(out["oracle_agreement"]) <= np.nanmax(out["oracle_agreement"]) <= 1
    assert out["oracle_agreement"][4] == out["oracle_agreement"][5]  # Ĥ frozen after training


@pytest.mark.parametrize(("over", "key", "cap"), [
    (dict(budget_presses=250), "presses", 250),
    (dict(budget_seconds=40.0), "active_seconds", 40.0),
])
def test_training_budget_is_respected_in_a_run(over, key, cap):
    """Simultaneous run, 16 training episodes: the trainer stops when its budget is spent."""
    spec = RunSpec(task="mountain_car", technique="action_biasing", mode="simultaneous",
                   cs=100.0, episodes=20, train_episodes=16,
                   trainer=TrainerParams("knox-handcoded", **over))
    out = run(spec)
    assert out[key].sum() == pytest.approx(cap)
    free = run(replace(spec, trainer=TrainerParams("knox-handcoded")))
    assert free[key].sum() > 2 * cap  # the budget binds
