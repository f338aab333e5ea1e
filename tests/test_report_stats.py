"""Stats layer against values worked out by hand (see the comments for the arithmetic)."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from tamerbench.report import claims, stats

A = [1.0, 2.0, 3.0, 4.0]  # mean 2.5, var 5/3
B = [3.0, 5.0, 7.0, 9.0]  # mean 6.0, var 20/3


def test_run_mean_and_end_run_mean_on_a_runs_by_episodes_matrix():
    scores = np.array([[1, 2, 3, 4, 5, 6], [0, 0, 0, 10, 10, 10]])
    assert stats.run_mean(scores) == pytest.approx([3.5, 5.0])
    assert stats.end_run_mean(scores, 2) == pytest.approx([5.5, 10.0])
    assert stats.end_run_mean(scores[0], 1) == pytest.approx(6.0)
    with pytest.raises(ValueError):
        stats.end_run_mean(scores, 0)


def _episodes(run_id, task, rewards, mode="sequential", training=None):
    n = len(rewards)
    return pd.DataFrame(dict(
        run_id=run_id, task=task, condition=f"c-{run_id}", technique="sarsa", mode=mode,
        episode=np.arange(1, n + 1), reward=np.asarray(rewards, dtype=float),
        training=training if training is not None else [False] * n))


def test_per_run_metrics_mean_over_run_and_task_end_windows():
    mc = _episodes("r1", "mountain_car", np.arange(1, 13))  # 1..12
    cp = _episodes("r2", "cart_pole", np.arange(1, 7))  # 1..6
    frame = pd.concat([mc, cp]).sample(frac=1.0, random_state=0)  # order must not matter
    runs = stats.per_run_metrics(frame).set_index("run_id")
    assert runs.loc["r1", "mean_reward"] == pytest.approx(6.5)
    assert runs.loc["r1", "end_reward"] == pytest.approx(7.5)  # mean(3..12), last 10
    assert runs.loc["r2", "mean_reward"] == pytest.approx(3.5)
    assert runs.loc["r2", "end_reward"] == pytest.approx(4.0)  # mean(2..6), last 5
    runs = stats.per_run_metrics(frame, end_window=2).set_index("run_id")
    assert runs["end_reward"].tolist() == pytest.approx([11.5, 5.5])
    runs = stats.per_run_metrics(frame, end_window={"cart_pole": 3}).set_index("run_id")
    assert runs["end_reward"].tolist() == pytest.approx([7.5, 5.0])


def test_sequential_training_episodes_are_not_counted_simultaneous_ones_are():
    seq = _episodes("s", "cart_pole", [100, 100, 1, 2, 3], training=[True, True, False, False,
                                                                     False])
    sim = _episodes("m", "cart_pole", [100, 100, 1, 2, 3], mode="simultaneous",
                    training=[True, True, False, False, False])
    runs = stats.per_run_metrics(pd.concat([seq, sim])).set_index("run_id")
    assert runs.loc["s", "mean_reward"] == pytest.approx(2.0)
    assert runs.loc["s", "episodes"] == 3
    assert runs.loc["m", "mean_reward"] == pytest.approx(206 / 5)


def test_mean_ci_is_student_t():
    iv = stats.mean_ci(A)
    half = 3.182446305284263 * math.sqrt(5 / 3) / 2  # t_{.975,3} * sd / sqrt(4)
    assert iv == pytest.approx((2.5, 2.5 - half, 2.5 + half))
    assert np.isnan(stats.mean_ci([1.0]).low)


def test_welch_t_df_and_ci_of_the_difference():
    w = stats.welch(A, B)
    se = math.sqrt(5 / 12 + 20 / 12)  # sqrt(var_a/4 + var_b/4) = 5/sqrt(12)
    df = (25 / 12) ** 2 / ((5 / 12) ** 2 / 3 + (20 / 12) ** 2 / 3)  # = 1875/425
    assert df == pytest.approx(4.411764705882353)
    assert w.diff == pytest.approx(-3.5)
    assert w.t == pytest.approx(-3.5 / se)
    assert w.df == pytest.approx(df)
    q = sps.t.ppf(0.975, df)
    assert (w.low, w.high) == pytest.approx((-3.5 - q * se, -3.5 + q * se))
    assert w.p == pytest.approx(2 * sps.t.cdf(-3.5 / se, df))


def test_welch_one_sided_halves_the_p_value():
    two, one = stats.welch(B, A), stats.welch(B, A, alternative="greater")
    assert one.p == pytest.approx(two.p / 2)
    assert stats.welch(A, B, alternative="greater").p == pytest.approx(1 - two.p / 2)


@pytest.mark.parametrize("alternative", ["two-sided", "greater"])
def test_welch_equals_scipy(alternative):
    rng = np.random.default_rng(4)
    for n1, n2 in ((2, 3), (5, 5), (40, 12)):
        a, b = rng.normal(0, 1, n1), rng.normal(0.5, 2, n2)
        res = sps.ttest_ind(a, b, equal_var=False, alternative=alternative)
        ci = res.confidence_interval(0.9)
        w = stats.welch(a, b, alternative=alternative, confidence=0.9)
        assert (w.t, w.df, w.p, w.low, w.high) == pytest.approx(
            (res.statistic, res.df, res.pvalue, ci.low, ci.high), rel=1e-10)


def test_welch_degenerate_samples_give_nan():
    w = stats.welch([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
    assert np.isnan(w.p) and np.isnan(w.low)


def test_hedges_g_has_the_small_sample_correction():
    d = -3.5 / math.sqrt(25 / 6)  # pooled var (3*5/3 + 3*20/3) / 6
    assert stats.hedges_g(A, B) == pytest.approx(d * (1 - 3 / (4 * 8 - 9)))
    assert stats.hedges_g(A, B) == pytest.approx(-1.4909942, abs=1e-6)


def test_a12_counts_ties_as_half():
    # a=1: 0 wins; a=2: two ties vs 2 -> 1; a=3: beats 2, 2 -> 2; total 3 of 9 pairs
    assert stats.a12([1, 2, 3], [2, 2, 4]) == pytest.approx(1 / 3)
    assert stats.a12([5, 6], [1, 2]) == 1.0
    assert stats.a12([1, 1], [1, 1]) == 0.5


def test_a12_bootstrap_uses_the_generator():
    a, b = np.arange(12.0), np.arange(12.0) + 2.5
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    ci1 = stats.a12_bootstrap_ci(a, b, rng, n_resamples=99)
    assert rng.bit_generator.state != before
    assert ci1 == stats.a12_bootstrap_ci(a, b, np.random.default_rng(1), n_resamples=99)
    assert ci1 != stats.a12_bootstrap_ci(a, b, np.random.default_rng(2), n_resamples=99)
    assert 0.0 <= ci1[0] <= stats.a12(a, b) <= ci1[1] <= 1.0


def test_vectorised_a12_bootstrap_equals_a12_of_each_resample():
    a, b = np.array([1.0, 2.0, 2.0, 5.0, 7.0]), np.array([2.0, 3.0, 4.0, 4.0])
    draws = stats.a12_bootstrap(a, b, np.random.default_rng(3), n_resamples=50)
    rng = np.random.default_rng(3)  # the same index draws: a's block, then b's
    ia, ib = rng.integers(0, 5, size=(50, 5)), rng.integers(0, 4, size=(50, 4))
    expected = [stats.a12(a[i], b[j]) for i, j in zip(ia, ib, strict=True)]
    assert draws == pytest.approx(expected, abs=1e-12)
    low, high = stats.a12_bootstrap_ci(a, b, np.random.default_rng(3), n_resamples=50)
    assert (low, high) == pytest.approx(tuple(np.quantile(expected, [0.025, 0.975])))


def test_brunner_munzel_identical_groups_and_complete_separation():
    assert stats.brunner_munzel_p(A, A) == pytest.approx(1.0)
    assert np.isnan(stats.brunner_munzel_p(A, [10.0, 11.0, 12.0, 13.0]))


def test_holm_on_a_hand_example():
    # sorted 0.01, 0.03, 0.04, 0.2 -> x4, x3, x2, x1 = 0.04, 0.09, 0.08->0.09 (monotone), 0.2
    reject, adj = stats.holm([0.01, 0.04, 0.03, 0.2])
    assert adj == pytest.approx([0.04, 0.09, 0.09, 0.2])
    assert reject.tolist() == [True, False, False, False]
    reject, adj = stats.holm([0.01, np.nan, 0.02])  # NaN leaves the family: m = 2
    assert adj[[0, 2]] == pytest.approx([0.02, 0.02]) and np.isnan(adj[1])
    assert reject.tolist() == [True, False, True]


def test_holm_equals_statsmodels_multipletests_on_random_families():
    from statsmodels.stats.multitest import multipletests

    rng = np.random.default_rng(5)
    for m in (1, 2, 5, 17):
        for _ in range(50):
            p = rng.uniform(0, 0.2, m) ** rng.uniform(0.5, 3)
            p[rng.uniform(size=m) < 0.1] = p[0]  # ties
            reject, adj = stats.holm(p, 0.05)
            want_reject, want_adj, _, _ = multipletests(p, alpha=0.05, method="holm")
            assert reject.tolist() == want_reject.tolist()
            assert adj == pytest.approx(want_adj, rel=1e-12, abs=0)


def test_a12_equals_the_mann_whitney_u_over_n1_n2():
    rng = np.random.default_rng(6)
    for _ in range(30):
        a, b = rng.integers(0, 6, rng.integers(2, 12)), rng.integers(0, 6, rng.integers(2, 12))
        u = sps.mannwhitneyu(a.astype(float), b.astype(float)).statistic
        assert stats.a12(a, b) == pytest.approx(u / (a.size * b.size), rel=1e-12)


def test_intersection_union_needs_every_test_to_reject():
    assert stats.intersection_union([0.01, 0.02, 0.03, 0.049])
    assert not stats.intersection_union([0.01, 0.02, 0.03, 0.06])
    assert not stats.intersection_union([0.01, 0.02, 0.03, np.nan])
    assert not stats.intersection_union([0.01, 0.02, 0.03, 0.05])  # p must be below alpha
    assert not stats.intersection_union([])


def test_min_detectable_effect_matches_the_reference_numbers():
    assert stats.min_detectable_effect(40, 40) == pytest.approx(0.63, abs=0.01)
    assert stats.min_detectable_effect(12, 12) == pytest.approx(1.2, abs=0.01)
    assert np.isnan(stats.min_detectable_effect(1, 5))


def test_curve_summary_bands():
    frame = pd.concat([_episodes("r1", "cart_pole", [1, 3]), _episodes("r2", "cart_pole", [3, 5])])
    frame["condition"] = "c"
    se = stats.curve_summary(frame, band="se")
    assert se["mean"].tolist() == [2.0, 4.0]
    assert se["low"].tolist() == pytest.approx([1.0, 3.0])  # sd sqrt(2) / sqrt(2) = 1
    ci = stats.curve_summary(frame, band="ci")
    assert ci["high"].tolist() == pytest.approx([2 + 12.706204736, 4 + 12.706204736])
    frame.loc[frame["episode"] == 2, "reward"] = 7.0  # no spread: zero-width band, not NaN
    assert stats.curve_summary(frame)["high"].iloc[1] == 7.0
    with pytest.raises(ValueError):
        stats.curve_summary(frame, band="sd")


def _runs(spec):
    """Run frame from {(condition, technique, beta): (mean rewards, end rewards)}."""
    rows = []
    for (cond, tech, beta), (means, ends) in spec.items():
        for i, (m, e) in enumerate(zip(means, ends, strict=True)):
            rows.append(dict(run_id=f"{cond}{i}", task="cart_pole", variant="gym", condition=cond,
                             technique=tech, beta=beta, cs=0.0, trainer="t", mode="sequential",
                             mean_reward=m, end_reward=e))
    return pd.DataFrame(rows)


LOW, MID, HIGH = [1.0, 2.0, 3.0, 2.0], [5.0, 6.0, 7.0, 6.0], [10.0, 11.0, 12.0, 11.0]


def test_full_success_is_an_intersection_union_of_four_one_sided_tests():
    runs = _runs({("s", "sarsa", 0.0): (LOW, LOW), ("t", "tamer", 0.0): (MID, MID),
                  ("ab", "action_biasing", 1.0): (HIGH, HIGH),
                  ("rs", "reward_shaping", 1.0): (HIGH, MID)})  # ties TAMER at end of run
    fs = claims.full_success(runs).set_index("condition")
    assert fs.loc["ab", "full_success"] and not fs.loc["rs", "full_success"]
    assert fs.loc["rs", "p_end_reward_tamer"] == pytest.approx(0.5)
    assert fs.loc["rs", "p_mean_reward_sarsa"] == pytest.approx(
        stats.welch(HIGH, LOW, alternative="greater").p)
    assert claims.full_success(runs[runs["technique"] != "tamer"]).empty


def test_comparisons_families_and_holm():
    runs = _runs({("s", "sarsa", 0.0): (LOW, LOW), ("t", "tamer", 0.0): (MID, MID),
                  ("ab1", "action_biasing", 1.0): (HIGH, HIGH),
                  ("ab2", "action_biasing", 2.0): (LOW, LOW)})
    comp = claims.comparisons(runs, np.random.default_rng(0))
    sizes = comp.groupby(["metric", "baseline"])["family_size"].first()
    assert sizes.loc[("mean_reward", "s")] == 3  # t, ab1, ab2 against SARSA-only
    assert sizes.loc[("mean_reward", "t")] == 2  # ab1, ab2; SARSA is not mirrored
    fam = comp[(comp["metric"] == "end_reward") & (comp["baseline"] == "s")]
    # action biasing at two betas: an exploratory grid, corrected by BH (tests/test_claims.py)
    assert set(fam["correction"]) == {"BH"}
    assert fam["p_adj"].tolist() == pytest.approx(
        sps.false_discovery_control(fam["p"], method="bh").tolist())
    assert fam.set_index("condition")["significant"].to_dict() == {
        "t": True, "ab1": True, "ab2": False}


def test_tamer_baseline_is_matched_on_trainer_parameters():
    runs = _runs({("s", "sarsa", 0.0): (LOW, LOW), ("t1", "tamer", 0.0): (MID, MID),
                  ("t2", "tamer", 0.0): (MID, MID), ("ab1", "action_biasing", 1.0): (HIGH, HIGH),
                  ("ab2", "action_biasing", 1.0): (HIGH, HIGH)})
    runs["trainer_mistake_prob"] = runs["condition"].map({"t1": 0.1, "ab1": 0.1, "t2": 0.3,
                                                          "ab2": 0.3})
    conds = claims.conditions(runs).set_index("condition", drop=False)
    assert claims.matched_baselines(conds, conds.loc["ab2"], "tamer") == ["t2"]
    assert claims.matched_baselines(conds, conds.loc["ab1"], "sarsa") == ["s"]
    assert claims.robustness_axes(runs) == ["trainer_mistake_prob"]
    assert claims.sweep_axes(runs) == []


def test_sweep_axes_when_beta_varies_within_a_technique():
    runs = _runs({("s", "sarsa", 0.0): (LOW, LOW), ("ab1", "action_biasing", 1.0): (HIGH, HIGH),
                  ("ab2", "action_biasing", 2.0): (LOW, LOW)})
    assert claims.sweep_axes(runs) == ["beta"]
    assert claims.sweep_axes(runs[runs["condition"] != "ab2"]) == []


def test_power_notes_only_below_twenty_runs():
    runs = _runs({("s", "sarsa", 0.0): (LOW, LOW), ("t", "tamer", 0.0): (MID, MID)})
    notes = claims.power_notes(runs)
    assert notes["n"].tolist() == [4]
    assert notes["mde"].iloc[0] == pytest.approx(stats.min_detectable_effect(4, 4))
    assert claims.power_notes(runs, threshold=4).empty


def test_tamer_baseline_is_the_same_hhat():
    from tamerbench.report.claims import matched_baselines

    conds = pd.DataFrame({
        "task": ["mc"] * 3, "variant": ["v"] * 3,
        "condition": ["tamer H1", "tamer H2", "ab H1"],
        "technique": ["tamer", "tamer", "action_biasing"], "trainer": ["none"] * 3,
        "hhat_path": ["h1.model", "h2.model", "h1.model"],
    })
    assert matched_baselines(conds, conds.iloc[2], "tamer") == ["tamer H1"]


def _diag_run(run_id, cond, mode, n, training, **extra):
    return pd.DataFrame(dict(
        run_id=run_id, condition=cond, mode=mode, trainer="typical", episode=np.arange(1, n + 1),
        training=training, feedback_events=[4] * n, presses=[6] * n,
        active_seconds=[1.5] * n, credit_accuracy=[0.5] * n,
        oracle_agreement=np.linspace(0.2, 0.8, n), train_episodes=2, **extra))


def test_trainer_diagnostics_by_hand_simultaneous_and_sequential_phase1():
    sim = pd.concat([_diag_run("s1", "sim", "simultaneous", 4, [True, True, False, False]),
                     _diag_run("s2", "sim", "simultaneous", 4, [True, False, False, False])])
    sim.loc[~sim["training"], ["feedback_events", "presses", "active_seconds"]] = 0
    p1 = dict(phase1_feedback_events=10, phase1_presses=14, phase1_active_seconds=3.0,
              phase1_credit_accuracy=0.75)
    seq = _diag_run("q1", "seq", "sequential", 3, [False] * 3, **p1)
    seq[["feedback_events", "presses", "active_seconds"]] = 0
    table = stats.trainer_diagnostics(pd.concat([sim, seq])).set_index("condition")
    # simultaneous: 4 events per training episode in both runs; 3 s and 1.5 s of training
    assert table.loc["sim", "feedback events / training episode"] == "4"
    assert table.loc["sim", "trainer seconds (simulated)"] == "2.25 [1.5, 3]"
    assert table.loc["sim", "oracle agreement at the end"] == "0.8"
    assert table.loc["sim", "recorded training episodes"] == 1
    # sequential: phase 1 of 2 episodes, 10 events and 14 presses in all
    assert table.loc["seq", "feedback events / training episode"] == "5"
    assert table.loc["seq", "presses / training episode"] == "7"
    assert table.loc["seq", "trainer seconds (simulated)"] == "3"
    assert table.loc["seq", "credit accuracy"] == "0.75"
    assert table.loc["seq", "recorded training episodes"] == 2
    without = stats.trainer_diagnostics(pd.concat([sim, seq.drop(columns=list(p1))]))
    assert without.set_index("condition").loc["seq", "recorded training episodes"] == 0


def test_the_direct_statistics_agree_with_scipys_wrappers_on_random_samples():
    """mean_ci, brunner_munzel_p and iqm skip scipy's per-call wrapper: same values as scipy.

    Samples of 2-40 runs, rounded so that ties occur, and pairs of identical groups.
    """
    from tamerbench.report import intervals

    rng = np.random.default_rng(20121)
    for trial in range(400):
        na, nb = rng.integers(2, 40, size=2)
        a = np.round(rng.normal(0.0, 1.0, na), int(rng.integers(0, 3)))
        b = a.copy() if trial % 9 == 0 else np.round(rng.normal(0.4, 1.5, nb), 1)
        ci = sps.ttest_1samp(a, 0.0).confidence_interval(0.95)
        iv = stats.mean_ci(a)
        assert (iv.low, iv.high) == pytest.approx((ci.low, ci.high), rel=1e-12, abs=1e-12)
        with np.errstate(all="ignore"):
            ref = float(sps.brunnermunzel(a, b).pvalue)
        got = stats.brunner_munzel_p(a, b)
        assert (np.isnan(ref) and np.isnan(got)) or got == pytest.approx(ref, rel=1e-12)
        m = np.round(rng.normal(size=(3, int(na))), 1)
        assert np.array_equal(intervals.iqm(m, axis=1), sps.trim_mean(m, 0.25, axis=1))
        assert np.array_equal(intervals.iqm(m, axis=0), sps.trim_mean(m, 0.25, axis=0))
