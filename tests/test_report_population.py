"""The population section on synthetic results written to files and loaded back.

The synthetic study has a SARSA-only condition and action biasing over train_start x c_s;
replicate r meets trainer r (drawn ``attend`` and ``mistake``) in every condition. A run's
level is the SARSA-only level plus its cell's effect plus ``TRAIT_EFFECT`` per sd of
``attend`` (``mistake`` has no effect) plus noise, so the paired gain has known structure.
"""


import numpy as np
import pandas as pd
import pytest
from synth import write_results

from tamerbench.report import population as pop
from tamerbench.report import stats
from tamerbench.report.render import build_report, context, load_results

MANIFEST = dict(study="popsynth", study_text='[study]\nname = "popsynth"\n', study_hash="p0p",
                package_version="0.1.0", git_commit="deadbeef", started="2024-01-01T00:00:00",
                finished="2024-01-01T00:01:00", backend="serial")
STARTS, CS = (1, 5), (0.5, 1.0, 2.0)
EFFECT_CELL = (5, 2.0)
"""The one cell whose true gain is not 0."""
CELL_EFFECT, TRAIT_EFFECT, NOISE = 3.0, 2.0, 1.0
EPISODES, TRAIN_EPISODES = 8, 3


def _frame(n: int, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    attend = rng.uniform(0.1, 1.0, n)
    mistake = rng.uniform(0.0, 0.2, n)
    z = (attend - attend.mean()) / attend.std()
    base = -150.0 + 10.0 * rng.standard_normal(n)  # shared by a replicate's runs (CRN)
    conds = [("sarsa", 0.0, 1)] + [("action_biasing", c, s) for s in STARTS for c in CS]
    frames = []
    for tech, cs, start in conds:
        label = "sarsa" if tech == "sarsa" else f"action_biasing cs={cs:g} start={start}"
        for r in range(n):
            level = base[r]
            if tech != "sarsa":
                level += TRAIT_EFFECT * z[r] + (CELL_EFFECT if (start, cs) == EFFECT_CELL else 0)
            level += NOISE * rng.standard_normal()
            ep = np.arange(1, EPISODES + 1)
            training = (ep >= start) & (ep < start + TRAIN_EPISODES) & (tech != "sarsa")
            frames.append(pd.DataFrame(dict(
                study="popsynth", condition=label, run_id=f"{label}-{r}".replace(" ", "_"),
                seed=r, replicate=r, task="mountain_car", variant="rl-library", technique=tech,
                mode="simultaneous", beta=0.0, cs=cs, trainer="typical", train_start=start,
                train_episodes=0 if tech == "sarsa" else TRAIN_EPISODES, episode=ep,
                reward=np.full(EPISODES, level), steps=100, training=training,
                trainer_attend=attend[r], trainer_mistake=mistake[r],
                active_seconds=np.where(training, 20.0 + 5.0 * r, 0.0),
                presses=np.where(training, 3, 0), feedback_events=np.where(training, 2, 0),
                mean_beta=0.0)))
    return pd.concat(frames, ignore_index=True)


@pytest.fixture(scope="module")
def loaded(tmp_path_factory):
    """The context of 60 synthetic trainers' results, read back from their files."""
    folder = write_results(tmp_path_factory.mktemp("pop"), _frame(60, seed=7), MANIFEST)
    episodes, manifests, _ = load_results([folder])
    return folder, context(episodes, manifests[0])


def test_population_columns_are_the_drawn_traits(loaded):
    _, ctx = loaded
    assert pop.population_columns(ctx.runs) == ["trainer_attend", "trainer_mistake"]


def test_regression_recovers_the_trait_effect_with_the_right_sign(loaded):
    _, ctx = loaded
    gains = pop.paired_gains(ctx.runs, ctx.episodes)
    reg = pop.trait_regression(gains, ["trainer_attend", "trainer_mistake"])
    r = reg[reg["metric"] == "mean_reward"].set_index("term")
    assert set(reg["trainers"]) == {60}
    attend, mistake = r.loc["trainer_attend"], r.loc["trainer_mistake"]
    assert attend["low"] > 0 and attend["low"] < TRAIT_EFFECT < attend["high"]
    assert mistake["low"] < 0 < mistake["high"]  # no effect built in (fixed seed)
    # intercept: the cells' mean effect, CELL_EFFECT / 6 cells
    assert r.loc["intercept", "low"] < CELL_EFFECT / 6 < r.loc["intercept", "high"]


def test_the_cell_with_an_effect_is_significant_and_the_null_cells_are_not(loaded):
    _, ctx = loaded
    cells = pop.cell_tests(pop.paired_gains(ctx.runs, ctx.episodes))
    c = cells[cells["metric"] == "mean_reward"].set_index(["train_start", "cs"])
    assert len(c) == len(STARTS) * len(CS) and (c["family_size"] == 6).all()
    assert c.loc[EFFECT_CELL, "verdict"] == "helps" and c.loc[EFFECT_CELL, "p_bh"] < 0.001
    null = c.drop(index=[EFFECT_CELL])
    assert (null["verdict"] == "neutral").sum() >= 4
    # BH-adjusted p never below the raw p, and it is scipy's
    assert (c["p_bh"] >= c["p"] - 1e-15).all()


def test_gain_per_minute_equals_the_hand_computation(loaded):
    _, ctx = loaded
    gains = pop.paired_gains(ctx.runs, ctx.episodes)
    table = pop.gain_per_minute(gains, np.random.default_rng(0))
    runs = ctx.runs
    sarsa = runs[runs["technique"] == "sarsa"].set_index("replicate")["mean_reward"]
    label = "action_biasing cs=2 start=5"
    mine = runs[runs["condition"] == label].set_index("replicate")["mean_reward"]
    gain = (mine - sarsa.reindex(mine.index)).to_numpy()
    minutes = TRAIN_EPISODES * (20.0 + 5.0 * mine.index.to_numpy()) / 60.0
    row = table[(table["level"] == "condition") & (table["condition"] == label)].iloc[0]
    assert row["minutes"] == pytest.approx(minutes.mean(), rel=1e-12)
    assert row["per_min_mean_reward"] == pytest.approx(gain.mean() / minutes.mean(), rel=1e-12)
    assert row["per_min_mean_reward_low"] < row["per_min_mean_reward"] \
        < row["per_min_mean_reward_high"]
    pooled = table[table["level"] == "technique"].iloc[0]
    all_gain = gains.groupby("replicate")["gain_mean_reward"].mean()
    assert pooled["per_min_mean_reward"] == pytest.approx(all_gain.mean() / minutes.mean(),
                                                          rel=1e-12)


def test_gain_per_minute_without_a_population(tmp_path):
    """A study with a trainer and SARSA-only but no drawn traits still gets the effort table."""
    frame = _frame(6, seed=1).assign(trainer_attend=0.5, trainer_mistake=0.05)
    ctx = context(*[x if i == 0 else x[0] for i, x in
                    enumerate(load_results([write_results(tmp_path, frame, MANIFEST)])[:2])])
    assert pop.population_columns(ctx.runs) == []
    build_report(ctx.episodes, ctx.manifests[0], tmp_path / "out")
    md = (tmp_path / "out" / "report.md").read_text()
    assert "Gain per simulated minute of training" in md
    assert "Where each technique helps" not in md


def test_report_has_the_population_section_and_figures(loaded, tmp_path):
    _, ctx = loaded
    build_report(ctx.episodes, ctx.manifests[0], tmp_path)
    md = (tmp_path / "report.md").read_text()
    for heading in ("Gain per simulated minute of training",
                    "Where each technique helps: training start x c_s",
                    "Which trainer traits predict the gain"):
        assert f"### {heading}" in md
    assert "action_biasing, " + stats.METRICS["mean_reward"] + ": helps in 1, hurts in 0" in md
    assert "trainer_attend raises the gain" in md
    figs = {p.name for p in (tmp_path / "figures").glob("*.png")}
    assert "population_mountain_car_action_biasing.png" in figs
    assert "traits_mountain_car.png" in figs


def test_too_few_trainers_fit_one_trait_at_a_time_then_none(loaded):
    _, ctx = loaded
    gains = pop.paired_gains(ctx.runs, ctx.episodes)
    extra = np.random.default_rng(3).uniform(size=gains["replicate"].max() + 1)
    gains = gains.assign(trainer_extra=extra[gains["replicate"]])
    traits = ["trainer_attend", "trainer_mistake", "trainer_extra"]
    five = pop.trait_regression(gains[gains["replicate"] < 5], traits)  # joint needs 6
    assert set(five["model"]) == {"one trait at a time"} and set(five["trainers"]) == {5}
    per_metric = five[five["metric"] == "mean_reward"]
    assert sorted(per_metric["term"]) == sorted(["intercept", *traits])
    assert set(pop.trait_regression(gains[gains["replicate"] < 6], traits)["model"]) == {"joint"}
    assert pop.trait_regression(gains[gains["replicate"] < 4], traits).empty


def test_the_pooled_row_uses_only_complete_replicates(loaded):
    _, ctx = loaded
    gains = pop.paired_gains(ctx.runs, ctx.episodes)
    # replicate 0 loses one cell (an interrupted study): it leaves the pooled row only
    drop = (gains["replicate"] == 0) & (gains["condition"] == gains["condition"].iloc[0])
    table = pop.gain_per_minute(gains[~drop], np.random.default_rng(0))
    pooled = table[table["level"] == "technique"].iloc[0]
    assert pooled["n"] == len(gains[gains["replicate"] != 0])
