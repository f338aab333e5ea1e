"""Interval estimates, probability of improvement and performance profiles against values
worked out by hand or by exact enumeration of the bootstrap distribution."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from tamerbench.report import intervals as iv


def test_iqm_by_hand() -> None:
    assert iv.iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iv.iqm(np.array([[1.0, 2, 3, 100], [0, 0, 4, 4]]), axis=1) == pytest.approx([2.5, 2])


def test_bootstrap_indices_stay_within_strata() -> None:
    strata = np.array(["a", "b", "a", "b", "b"])
    idx = iv.bootstrap_indices(strata, np.random.default_rng(0), 500)
    assert idx.shape == (500, 5)
    assert (strata[idx] == strata[None, :]).all()
    assert set(np.unique(idx[:, 1])) == {1, 3, 4}  # every member of stratum b is drawn


@pytest.mark.parametrize("name", ["mean", "median", "iqm"])
def test_bootstrap_ci_matches_exact_enumeration(name: str) -> None:
    """Percentile CI from 40,000 resamples vs the exact bootstrap distribution (4^4 draws)."""
    x = np.array([0.0, 1.0, 3.0, 7.0])
    fn = iv.ESTIMATORS[name]
    exact = np.array([fn(x[list(c)]) for c in itertools.product(range(4), repeat=4)])
    est = iv.stratified_bootstrap_ci(x, fn, np.random.default_rng(1), n_resamples=40_000)
    assert est.estimate == pytest.approx(fn(x))
    for got, q in ((est.low, 2.5), (est.high, 97.5)):
        lo, hi = np.percentile(exact, q - 0.3), np.percentile(exact, q + 0.3)
        assert lo - 1e-9 <= got <= hi + 1e-9, (name, q, got, lo, hi)


def test_interval_estimates_frame() -> None:
    runs = pd.DataFrame(dict(condition=["a"] * 4 + ["b"] * 2, mean_reward=[1.0, 2, 3, 4, 5, 5],
                             end_reward=[0.0] * 6))
    out = iv.interval_estimates(runs, ["condition"], np.random.default_rng(0), n_resamples=200)
    assert len(out) == 2 * 2 * 3
    row = out[(out.condition == "a") & (out.metric == "mean_reward") & (out.estimator == "iqm")]
    assert row["estimate"].item() == pytest.approx(2.5) and row["n"].item() == 4
    b = out[(out.condition == "b") & (out.metric == "mean_reward")]
    assert (b["low"] == 5).all() and (b["high"] == 5).all()


def test_probability_of_improvement_by_hand() -> None:
    # pairs (x, y): (1,2) 0, (1,2) 0, (2,2) .5, (2,2) .5, (3,2) 1, (3,2) 1 -> 3 / 6
    assert iv.probability_of_improvement([1, 2, 3], [2, 2]) == pytest.approx(0.5)
    assert iv.probability_of_improvement([5, 6], [1, 2, 3]) == 1.0
    m = iv.poi_matrix({"x": [5.0, 6.0, 7.0], "y": [1.0, 2.0, 6.0]}, np.random.default_rng(0),
                      n_resamples=300)
    xy = m[(m.row == "x") & (m.col == "y")].iloc[0]
    # by hand: x=5 beats 1,2 (2), x=6 beats 1,2 and ties 6 (2.5), x=7 beats all (3) -> 7.5/9
    assert xy["poi"] == pytest.approx(7.5 / 9)
    yx = m[(m.row == "y") & (m.col == "x")].iloc[0]
    assert yx["poi"] == pytest.approx(1 - 7.5 / 9)
    assert 0 <= xy["low"] <= xy["poi"] <= xy["high"] <= 1
    assert m[m.row == m.col]["poi"].eq(0.5).all()


def test_performance_profile_by_hand() -> None:
    prof = iv.performance_profile([1.0, 2.0, 2.0, 5.0], [0.0, 1.0, 2.0, 4.0, 5.0])
    assert prof.tolist() == [1.0, 0.75, 0.25, 0.25, 0.0]
    low, high = iv.profile_band([1.0, 2.0, 2.0, 5.0], [0.0, 5.0], np.random.default_rng(0), 500)
    assert low.tolist() == [1.0, 0.0] and high.tolist() == [1.0, 0.0]


def test_reward_bounds() -> None:
    assert iv.reward_bounds("mountain_car", "rl-library") == (-500.0, 0.0)
    assert iv.reward_bounds("cart_pole", "rl-library") == (-1.0, 300.0)


def test_interval_figure_stays_within_the_possible_range() -> None:
    rng = np.random.default_rng(0)
    arms = {"SARSA-only": {"mean_reward": np.array([-500.0, -500.0, -120.0]),
                           "end_reward": np.array([-500.0, -110.0, -100.0])},
            "x": {"mean_reward": np.array([-100.0, -90.0, -95.0]),
                  "end_reward": np.array([-80.0, -85.0, -2.0])}}
    frame = pd.concat([pd.DataFrame(dict(label=k, **v)) for k, v in arms.items()])
    est = iv.interval_estimates(frame, ["label"], rng, n_resamples=200)
    fig = iv.interval_figure(arms, est, (-500.0, 0.0), "t", rng)
    for ax in fig.axes[:2]:
        lo, hi = ax.get_xlim()
        assert -500.0 <= lo < -490 and -100 < hi <= 0.0
        assert len(ax.get_yticks()) == 2


def test_display_arms_are_at_most_six_and_use_test_replicates() -> None:
    import synth

    from tamerbench.report import findings as F

    runs = synth.sequential("s", "mountain_car", dict(
        sarsa=-115.0, tamer=-101.0, reward_shaping=-110.0, q_augmentation=-108.0,
        action_biasing=(-105.0, -96.0, -100.0), control_sharing=-100.0), 40, 1)
    (conds,) = F.index(runs).values()
    (entry,) = iv.display_arms(conds)
    source, half, arms = entry.source, entry.half, entry.arms
    assert source == "H1" and half == "test" and (entry.part, entry.parts) == (1, 1)
    assert [lab.split(" β=")[0] for lab, _ in arms] == [
        "SARSA-only", "TAMER-only", "action_biasing", "control_sharing", "q_augmentation",
        "reward_shaping"]
    assert arms[2][0] == "action_biasing β=10"  # its clear optimum (the others tie)
    assert arms[2][1].arm("mean_reward", half)[0].size == 30


def test_a_source_split_into_parts_gets_one_file_per_part() -> None:
    """Nine arms of one source (SARSA-only and eight simultaneous conditions) make two
    entries, numbered by display_arms; each part's three figures have their own file
    names and say "part k of 2" in their titles, so no part overwrites another."""
    import synth

    from tamerbench.report import findings as F
    from tamerbench.report import stats
    from tamerbench.report.render import Doc

    techs = (F.AB, F.CS, F.QA, F.RS)
    levels = {("sarsa", ""): (-120.0, -120.0)} | {
        (t, sched): (-110.0 - i, -100.0 - i) for i, t in enumerate(techs)
        for sched in ("start", "later")}
    episodes = synth.sim_episodes("sim", "mountain_car", levels, 3, 0,
                                  dict.fromkeys(techs, 0.5), later=5, episodes=12)
    runs = stats.per_run_metrics(episodes)
    (conds,) = F.index(runs).values()
    entries = iv.display_arms(conds)
    assert [(e.part, e.parts, len(e.arms)) for e in entries] == [(1, 2, 6), (2, 2, 3)]
    assert len({lab for e in entries for lab, _ in e.arms}) == 9  # every arm shown once
    doc = Doc()
    iv.add_intervals(doc, runs, np.random.default_rng(0))
    names = sorted(doc.figures)
    assert names == sorted(f"{kind}_sim_mountain_car_typical_part-{k}-of-2.png"
                           for kind in ("intervals", "poi", "profiles") for k in (1, 2))
    md = doc.markdown()
    for k in (1, 2):
        assert f"sim, mountain_car, Ĥ typical, part {k} of 2: mean, median and IQM" in md
