"""Comparisons with the baselines: Holm or BH families, direction, paired full success."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from tamerbench.report import claims, contrast, stats

SEQ_TEXT = """
[study]
name = "seq-claims"
seed = 3
runs = 8
episodes = 20

[defaults]
task = "mountain_car"
mode = "sequential"
train_episodes = 2
trainer.preset = "typical"
hhat.kind = "linear"

[[conditions]]
technique = "sarsa"

[[conditions]]
technique = "tamer"

[[grid]]
technique = ["action_biasing"]
beta = [0.5, 1.0, 2.0]
"""

# mean reward per technique/beta; replicate r adds the same large offset to every condition
# (common random numbers), so only a paired test sees the +3 of every technique over SARSA
LEVELS = {("sarsa", None): -150.0, ("tamer", None): -147.0, ("action_biasing", 0.5): -144.0,
          ("action_biasing", 1.0): -160.0, ("action_biasing", 2.0): -144.0}


def _runs(levels, n=8, offset_sd=20.0, noise_sd=0.5, seed=0, replicate=True):
    rng = np.random.default_rng(seed)
    offsets = offset_sd * rng.standard_normal(n)
    rows = []
    for (tech, beta), level in levels.items():
        cond = tech if beta is None else f"{tech} beta={beta}"
        for r in range(n):
            v = level + offsets[r] + noise_sd * rng.standard_normal()
            rows.append(dict(run_id=f"{cond}-{r}", task="mountain_car", variant="rl-library",
                             condition=cond, technique=tech, beta=beta or 0.0, cs=0.0,
                             trainer="none" if tech == "sarsa" else "typical",
                             mode="sequential", replicate=r, mean_reward=v, end_reward=v))
    runs = pd.DataFrame(rows)
    return runs if replicate else runs.drop(columns="replicate")


def test_a_beta_grid_is_an_exploratory_bh_family_and_each_result_has_a_direction():
    comp = claims.comparisons(_runs(LEVELS), np.random.default_rng(0))
    fam = comp[(comp["metric"] == "mean_reward") & (comp["baseline"] == "sarsa")]
    assert set(fam["correction"]) == {"BH"} and fam["family_size"].iloc[0] == 4
    assert fam["p_adj"].to_numpy() == pytest.approx(
        sps.false_discovery_control(fam["p"].to_numpy(), method="bh"))
    assert (fam["significant"] == (fam["p_adj"] < 0.05)).all()
    d = fam.set_index("condition")["direction"]
    # Welch on these runs sees nothing: the replicate offsets hide the +-3 and even -10
    assert not fam["significant"].any() and (d == "").all()


def test_direction_better_and_worse_and_holm_without_a_grid():
    levels = {("sarsa", None): 0.0, ("tamer", None): 30.0, ("action_biasing", 1.0): 60.0,
              ("control_sharing", 1.0): -40.0}
    comp = claims.comparisons(_runs(levels, offset_sd=0.0, noise_sd=5.0),
                              np.random.default_rng(0))
    fam = comp[(comp["metric"] == "end_reward") & (comp["baseline"] == "sarsa")]
    assert set(fam["correction"]) == {"Holm"}
    reject, adj = stats.holm(fam["p"])
    assert fam["p_adj"].tolist() == pytest.approx(adj.tolist())
    assert fam.set_index("condition")["direction"].to_dict() == {
        "tamer": "better", "action_biasing beta=1.0": "better",
        "control_sharing beta=1.0": "worse"}
    assert claims.exploratory(fam) is False
    assert claims.exploratory(pd.DataFrame(dict(technique=["a", "a"], condition=["x", "y"])))


def test_full_success_pairs_runs_by_replicate_where_the_design_does():
    levels = {("sarsa", None): -150.0, ("tamer", None): -147.0, ("action_biasing", 0.5): -144.0}
    runs = _runs(levels)
    fs = claims.full_success(runs).set_index("condition")
    assert fs.loc["action_biasing beta=0.5", "tests"] == "paired t"
    assert fs.loc["action_biasing beta=0.5", "full_success"]  # +3 over each, paired
    a = runs.loc[runs["technique"] == "action_biasing", "mean_reward"].to_numpy()
    b = runs.loc[runs["technique"] == "tamer", "mean_reward"].to_numpy()
    assert fs.loc["action_biasing beta=0.5", "p_mean_reward_tamer"] == pytest.approx(
        sps.ttest_rel(a, b, alternative="greater").pvalue)
    # the same runs without replicate indices: Welch, and the offsets hide the effect
    welch = claims.full_success(_runs(levels, replicate=False)).set_index("condition")
    assert welch.loc["action_biasing beta=0.5", "tests"] == "Welch t"
    assert not welch.loc["action_biasing beta=0.5", "full_success"]
    assert welch.loc["action_biasing beta=0.5", "p_mean_reward_tamer"] == pytest.approx(
        sps.ttest_ind(a, b, equal_var=False, alternative="greater").pvalue)


def test_full_success_does_not_pair_arms_with_other_replicates():
    levels = {("sarsa", None): -150.0, ("tamer", None): -147.0, ("action_biasing", 0.5): -144.0}
    runs = _runs(levels)
    runs.loc[runs["technique"] == "tamer", "replicate"] += 100
    fs = claims.full_success(runs).iloc[0]
    assert fs["tests"] == "Welch t / paired t"  # paired with SARSA-only, Welch with TAMER-only
    assert not contrast.matched(np.zeros(3), np.zeros(3), np.arange(3), np.arange(3) + 1)


def _fake_arrays(spec) -> dict[str, np.ndarray]:
    """Episode rewards at the condition's level plus the replicate's shared offset."""
    beta = spec.beta if spec.technique == "action_biasing" else None
    shared = np.random.default_rng([spec.replicate]).standard_normal()
    own = np.random.default_rng([spec.replicate, len(spec.condition)])
    ep = np.arange(1, spec.episodes + 1)
    reward = LEVELS[(spec.technique, beta)] + 20.0 * shared + 0.5 * own.standard_normal(ep.size)
    return dict(episode=ep, reward=reward, steps=np.full(ep.size, 100),
                feedback_events=np.zeros(ep.size, dtype=np.int64),
                training=np.zeros(ep.size, dtype=bool), mean_beta=np.zeros(ep.size))


def test_claims_from_a_results_folder(tmp_path):
    """The real data path: run files written by tamerbench.harness.results, loaded back."""
    from tamerbench.harness import results
    from tamerbench.harness.study import parse_study

    study = parse_study(SEQ_TEXT, tmp_path)
    store = results.open_store(study, tmp_path / "results")
    store.acquire()
    store.begin(backend="test")
    for run_id, spec in zip(store.run_ids, study.specs, strict=True):
        store.add(run_id, _fake_arrays(spec))
    store.flush()
    store.finish("complete")
    store.release()
    runs = stats.per_run_metrics(results.load(store.root))
    fs = claims.full_success(runs)
    assert set(fs["tests"]) == {"paired t"}
    beta = runs.drop_duplicates("condition").set_index("condition")["beta"]
    # beta 0.5 and 2.0 beat both baselines run for run; beta 1.0 is worse than both
    assert dict(zip(fs["condition"].map(beta), fs["full_success"], strict=True)) == {
        0.5: True, 1.0: False, 2.0: True}
    comp = claims.comparisons(runs, np.random.default_rng(0))
    assert set(comp["correction"]) == {"BH"}  # the beta grid is in every family
    assert len(comp) == 2 * (4 + 3)  # per metric: 4 vs SARSA-only, 3 vs TAMER-only
