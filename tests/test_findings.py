"""Findings verdicts on synthetic studies built so that each finding holds, fails or is
underpowered, and once on a results folder written and loaded through tamerbench.harness.results."""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd
import pytest
import synth

from tamerbench.report import findings as F
from tamerbench.report import stats

AB, CS, QA, RS = F.AB, F.CS, F.QA, F.RS
MC_SEQ = dict(sarsa=-115.0, tamer=-101.0, reward_shaping=(-114.0, -106.0, -112.0),
              q_augmentation=(-110.0, -108.0, -106.0), action_biasing=(-105.0, -96.0, -100.0),
              control_sharing=(-104.0, -102.0, -98.0))
CP_SEQ = dict(sarsa=190.0, tamer=150.0, reward_shaping=(180.0, 190.0, 185.0),
              q_augmentation=(200.0, 220.0, 210.0), action_biasing=(230.0, 255.0, 240.0),
              control_sharing=(240.0, 245.0, 230.0))
MC_SIM = {("sarsa", ""): (-120.0, -120.0), (AB, "start"): (-100.0, -100.0),
          (AB, "later"): (-120.0, -98.0), (CS, "start"): (-101.0, -101.0),
          (CS, "later"): (-120.0, -99.0)}
CP_SIM = {("sarsa", ""): (100.0, 100.0), (AB, "start"): (220.0, 220.0),
          (AB, "later"): (100.0, 230.0), (CS, "start"): (210.0, 210.0),
          (CS, "later"): (100.0, 222.0)}


def paper_like(n_seq: int = 40, n_sim: int = 30, mc_seq: dict | None = None,
               cp_seq: dict | None = None, mc_sim: dict | None = None,
               cp_sim: dict | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run and episode frames of four studies in which every finding holds (by default)."""
    seq = pd.concat([
        synth.sequential("seq-mc", "mountain_car", mc_seq or MC_SEQ, n_seq, 1, sd=3.0,
                         sources=("H1", "H2"), end_shift=dict(tamer=-10.0)),
        synth.sequential("seq-cp", "cart_pole", cp_seq or CP_SEQ, n_seq, 2, sd=10.0)])
    episodes = pd.concat([
        synth.sim_episodes("sim-mc", "mountain_car", mc_sim or MC_SIM, n_sim, 3,
                           F.PAPER_CS["mountain_car"], later=21, sd=1.5),
        synth.sim_episodes("sim-cp", "cart_pole", cp_sim or CP_SIM, n_sim, 4,
                           F.PAPER_CS["cart_pole"], later=26, sd=5.0)], ignore_index=True)
    runs = pd.concat([seq, stats.per_run_metrics(episodes)], ignore_index=True)
    return runs, episodes


def verdict_of(runs: pd.DataFrame, episodes: pd.DataFrame, number: int) -> list[str]:
    v = F.verdicts(runs, 0.05, episodes)
    return list(v.loc[v["finding"] == number, "verdict"])


@pytest.fixture(scope="module")
def holding() -> pd.DataFrame:
    runs, episodes = paper_like()
    return F.verdicts(runs, 0.05, episodes)


def test_every_finding_reproduced_when_built_to_hold(holding: pd.DataFrame) -> None:
    assert list(holding["finding"]) == list(range(1, 10))
    assert list(holding["verdict"]) == ["reproduced"] * 9, holding[["finding", "verdict"]]
    assert holding["p"].max() < 0.05


def _with(base: dict, **changes: object) -> dict:
    return {**base, **changes}


FAILS = {
    1: dict(mc_seq=_with(MC_SEQ, control_sharing=(-104.0, -103.0, -102.0))),  # CS < TAMER mean
    2: dict(mc_seq=_with(MC_SEQ, q_augmentation=(-110.0, -115.0, -114.0))),  # QA ≈ SARSA
    3: dict(cp_seq=_with(CP_SEQ, control_sharing=(150.0, 170.0, 160.0))),  # CS < SARSA
    4: dict(cp_seq=_with(CP_SEQ, q_augmentation=(200.0, 260.0, 210.0))),  # QA beats AB
    5: dict(cp_seq=_with(CP_SEQ, reward_shaping=(180.0, 215.0, 185.0))),  # RS changes SARSA
    6: dict(mc_seq=_with(MC_SEQ, reward_shaping=(-104.0, -103.0, -105.0))),  # RS worst > QA's
    7: dict(cp_sim={**CP_SIM, (CS, "later"): (100.0, 95.0)}),  # CS later below SARSA
    8: dict(mc_sim={**MC_SIM, (AB, "later"): (-100.0, -99.0)}),  # later as good as start
    9: dict(cp_sim={**CP_SIM, (AB, "later"): (100.0, 200.0)}),  # worse after prior learning
}


@pytest.mark.parametrize("number", sorted(FAILS))
def test_finding_not_reproduced_when_built_to_fail(number: int) -> None:
    runs, episodes = paper_like(**FAILS[number])
    assert verdict_of(runs, episodes, number) == ["not reproduced"]


def test_underpowered_designs_are_inconclusive_even_when_every_test_rejects() -> None:
    runs, episodes = paper_like(n_seq=8, n_sim=3)
    v = F.verdicts(runs, 0.05, episodes)
    assert set(v["verdict"]) == {"inconclusive: underpowered"}
    assert (v["min_power"] < 0.8).all()


def test_paper_run_counts_are_powered_with_the_quarter_selection() -> None:
    comp = F.components(paper_like(n_seq=40, n_sim=30)[0], 0.05)
    seq = comp[comp["finding"] <= 6]
    assert set(seq["n_a"]) == {30} and not seq["underpowered"].any()


def test_missing_conditions_are_named() -> None:
    runs, episodes = paper_like()
    only_mc = runs[(runs["study"] == "seq-mc") & (runs["technique"] != "tamer")]
    v = F.verdicts(only_mc, 0.05, episodes).set_index("finding")["verdict"]
    assert v[1].startswith("not measurable: needs tamer runs with Ĥ from H1")
    assert v[3] == "not measurable: needs sequential runs on cart_pole"
    assert v[7].startswith("not measurable: needs ")
    assert "simultaneous runs on mountain_car" in v[7] and "simultaneous runs on cart_pole" in v[7]


def test_sim_finding_needs_the_papers_cs() -> None:
    runs, episodes = paper_like()
    runs = runs.assign(cs=np.where(runs["technique"] == CS, 5.0, runs["cs"]))
    v = F.verdicts(runs, 0.05, episodes).set_index("finding")["verdict"]
    assert "at c_s 2" in v[7] and v[7].startswith("not measurable")


def test_edge_of_range_best_beta_is_flagged() -> None:
    comp = F.components(paper_like()[0], 0.05)
    notes = " ".join(comp["notes"].dropna())
    assert "control_sharing (H1): best beta 1 at the edge" in notes
    assert "action_biasing (H1): best beta" not in notes  # its optimum 10 is bracketed


def test_edge_flags_name_the_unbracketed_techniques_only() -> None:
    runs = paper_like()[0]
    flags = " ".join(F.edge_flags(runs, "beta"))
    assert "control_sharing (H1): best beta 1 at the edge" in flags
    assert "action_biasing (H1)" not in flags  # its optimum 10 is bracketed
    # move action biasing's optimum to its largest beta: now it is flagged too
    top = runs.loc[runs["technique"] == "action_biasing", "beta"].max()
    lifted = runs.assign(mean_reward=runs["mean_reward"] + np.where(
        (runs["technique"] == "action_biasing") & (runs["beta"] == top), 1e4, 0.0))
    assert f"action_biasing (H1): best beta {top:g} at the edge" in " ".join(
        F.edge_flags(lifted, "beta"))
    assert F.edge_flags(runs.drop(columns="replicate"), "beta") == []


def test_edge_flags_are_visible_in_findings_table_and_sensitivity_section() -> None:
    from tamerbench.report import render

    runs, episodes = paper_like()
    doc = render.Doc()
    F.add_findings(doc, runs, episodes, 0.05)
    md = "\n".join(doc.md)
    table = md.split("| finding | claim | verdict |")[1].split("\n\n")[0]
    row1 = next(line for line in table.splitlines() if line.startswith("| 1 |"))
    assert "control_sharing (H1): best beta 1 at the edge of the tested range" in row1
    seq = runs[runs["study"] == "seq-mc"]
    doc = render.Doc()
    render._sensitivity(doc, render.Context(episodes.iloc[:0], seq, []), "mountain_car")
    md = "\n".join(doc.md)
    assert "### Sensitivity and robustness" in md and "Optimum not bracketed" in md
    assert "control_sharing (H1): best beta 1 at the edge" in md
    assert "action_biasing (H1)" not in md.split("Optimum not bracketed")[1]


def test_paired_test_used_for_replicate_matched_arms() -> None:
    comp = F.components(paper_like()[0], 0.05)
    made = comp[comp["missing"] == ""]
    assert set(made["test"]) <= {"paired t", "paired t (TOST)"}
    assert made["corr"].between(-1, 1).all()


def test_several_studies_per_task_give_one_row_each() -> None:
    runs, episodes = paper_like()
    extra = synth.sequential("seq-mc-2", "mountain_car", MC_SEQ, 40, 9, sd=3.0,
                             end_shift=dict(tamer=-10.0))
    v = F.verdicts(pd.concat([runs, extra], ignore_index=True), 0.05, episodes)
    assert list(v.loc[v["finding"] == 1, "scope"]) == ["seq-mc", "seq-mc-2"]
    assert list(v.loc[v["finding"] == 6, "scope"]) == ["seq-cp + seq-mc", "seq-cp + seq-mc-2"]


SIM_CP_TEXT = """
[study]
name = "sim-cp-tiny"
seed = 5
runs = 30
episodes = 60

[defaults]
task = "cart_pole"
mode = "simultaneous"
trainer.preset = "typical"
hhat.kind = "knn"

[[conditions]]
technique = "sarsa"

[[conditions]]
technique = "action_biasing"
cs = 200.0
train_start = 1
train_episodes = 12

[[conditions]]
technique = "action_biasing"
cs = 200.0
train_start = 26
train_episodes = 8

[[conditions]]
technique = "control_sharing"
cs = 1.0
train_start = 1
train_episodes = 12

[[conditions]]
technique = "control_sharing"
cs = 1.0
train_start = 26
train_episodes = 8
"""


def _fake_arrays(spec, levels: dict) -> dict[str, np.ndarray]:
    """Per-episode rewards at the condition's level (before / from its training start)."""
    rng = np.random.default_rng([spec.replicate, len(spec.condition)])
    ep = np.arange(1, spec.episodes + 1)
    sched = "" if spec.technique == "sarsa" else ("start" if spec.train_start == 1 else "later")
    before, after = levels[(spec.technique, sched)]
    reward = np.where(ep >= spec.train_start, after, before) + 5.0 * rng.standard_normal() \
        + 2.0 * rng.standard_normal(ep.size)
    training = (spec.technique != "sarsa") & (ep >= spec.train_start) \
        & (ep < spec.train_start + spec.train_episodes)
    return dict(episode=ep, reward=reward, steps=np.full(ep.size, 100), feedback_events=np.zeros(
        ep.size, dtype=np.int64), training=training, mean_beta=np.zeros(ep.size))


def test_findings_from_a_results_folder(tmp_path) -> None:
    """The real data path: run files written by tamerbench.harness.results, loaded back."""
    from tamerbench.harness import results
    from tamerbench.harness.study import parse_study

    study = parse_study(SIM_CP_TEXT, tmp_path)
    store = results.open_store(study, tmp_path / "results")
    store.acquire()
    store.begin(backend="test")
    for run_id, spec in zip(store.run_ids, study.specs, strict=True):
        store.add(run_id, _fake_arrays(spec, CP_SIM))
    store.flush()
    store.finish("complete")
    store.release()
    episodes = results.load(store.root)
    runs = stats.per_run_metrics(episodes)
    v = F.verdicts(runs, 0.05, episodes).set_index("finding")
    comp = F.components(runs, 0.05, episodes)
    for number in (7, 8, 9):  # cart pole measured and holding; mountain car missing
        assert v.loc[number, "verdict"] == "not measurable: needs simultaneous runs on " \
            "mountain_car"
        assert v.loc[number, "scope"] == "sim-cp-tiny"
        made = comp[(comp["finding"] == number) & (comp["missing"] == "")]
        assert len(made) == {7: 4, 8: 2, 9: 2}[number] and made["significant"].all()
        assert set(made["test"]) == {"paired t"} and (made["n_a"] == 30).all()
    assert v.loc[1, "verdict"] == "not measurable: needs sequential runs on mountain_car"


def test_sources_name_the_model_or_the_varying_trainer_fields() -> None:
    runs = pd.DataFrame(dict(hhat_path=["", "a/H1-100.model", "", ""],
                             trainer=["none", "none", "typical", "typical"],
                             mode="sequential", train_episodes=[0, 0, 10, 10],
                             trainer_mistake=[np.nan, np.nan, 0.1, 0.2],
                             trainer_attend=[np.nan, np.nan, 0.3, 0.3]))
    assert list(F.sources(runs)) == ["none, 0 training episodes", "H1-100",
                                     "typical, mistake=0.1, 10 training episodes",
                                     "typical, mistake=0.2, 10 training episodes"]


def test_findings_section_is_written() -> None:
    from tamerbench.report.render import Doc

    runs, episodes = paper_like()
    doc = Doc()
    v = F.add_findings(doc, runs, episodes, 0.05)
    md = "\n".join(doc.md)
    assert md.startswith("## Paper findings")
    table = md.split("| finding | claim | verdict |")[1].split("\n\n")[0]
    assert [line.split(" | ")[2] for line in table.strip().splitlines()[2:]] == \
        list(v["verdict"]) == ["reproduced"] * 9
    assert "### Contrasts behind the verdicts" in md and "Finding 9: " in md


def test_a_study_on_which_no_finding_is_measurable_gives_no_contrast_table():
    """A study none of whose findings can be measured (e.g. a cause study) must still report."""
    assert F.component_table(pd.DataFrame()).empty


def test_findings_row_names_each_flag_once() -> None:
    """A flag shared by several contrasts of a finding (the same unbracketed β) appears once."""
    runs, episodes = paper_like()
    table = F.verdicts(runs, 0.05, episodes).set_index("finding")
    rests = table.loc[1, "rests_on"]
    flag = "control_sharing (H1): best beta 1 at the edge of the tested range"
    assert rests.count(flag) == 1


def test_a_trainer_population_is_named_as_drawn_not_by_replicate_0(tmp_path) -> None:
    """Replicate r of every condition meets trainer r (attend, delay_median and mistake
    drawn per replicate), and ``noise`` is fixed per condition: read back from files, each
    condition's source names the drawn fields as drawn and the fixed one by its value."""
    from synth import write_results

    from tamerbench.harness import results
    from tamerbench.report import claims

    n = 8
    rng = np.random.default_rng(5)
    traits = dict(trainer_attend=rng.uniform(0.1, 1.0, n),
                  trainer_delay_median=rng.uniform(0.25, 1.0, n),
                  trainer_mistake=rng.uniform(0.0, 0.2, n))
    episodes = synth.sim_episodes("pop", "mountain_car", {
        ("sarsa", ""): (-120.0, -120.0), (AB, "start"): (-100.0, -100.0),
        (CS, "start"): (-101.0, -101.0)}, n, 6, F.PAPER_CS["mountain_car"], later=5,
        episodes=10)
    rep = episodes["replicate"].to_numpy()
    episodes = episodes.assign(steps=100, feedback_events=0, mean_beta=0.0,
                               **{c: v[rep] for c, v in traits.items()},
                               trainer_noise=np.where(episodes["technique"] == CS, 0.3, 0.0))
    manifest = dict(study="pop", study_text='[study]\nname = "pop"\n', study_hash="p0p",
                    package_version="0.1.0", git_commit="deadbeef",
                    started="2024-01-01T00:00:00", finished="2024-01-01T00:01:00",
                    backend="serial")
    loaded = results.load(write_results(tmp_path, episodes, manifest))
    runs = stats.per_run_metrics(loaded)
    assert len(runs) == 3 * n
    drawn = ("trainer_attend", "trainer_delay_median", "trainer_mistake")
    assert set(claims.drawn_columns(runs)) == {drawn}
    population = "population of drawn attend/delay_median/mistake"
    (conds,) = F.index(runs).values()
    assert {c.technique: c.source for c in conds} == {
        "sarsa": f"typical, noise=0, {population}", AB: f"typical, noise=0, {population}",
        CS: f"typical, noise=0.3, {population}"}
    # the same fields fixed per condition (one trainer per condition) are named by value
    fixed = runs.assign(**{c: np.where(runs["technique"] == CS, 0.5, 0.25) for c in drawn})
    assert set(claims.drawn_columns(fixed)) == {()}
    assert set(F.sources(fixed)) == {
        "typical, attend=0.25, delay_median=0.25, mistake=0.25, noise=0",
        "typical, attend=0.5, delay_median=0.5, mistake=0.5, noise=0.3"}


def test_fig7_pairs_a_trainer_populations_conditions_across_their_drawn_traits(tmp_path) -> None:
    """A population study draws a trainer per replicate (the same trainer for replicate r
    of every condition). Its from-start and later-trained conditions differ only in the
    training window, so they pair for Fig. 7 and finding 9 gets contrasts, read back from
    files; the same conditions with another population (other draws) do not pair."""
    from synth import write_results

    from tamerbench.harness import results
    from tamerbench.report import claims

    n = 8
    rng = np.random.default_rng(7)
    attend, mistake = rng.uniform(0.1, 1.0, n), rng.uniform(0.0, 0.2, n)
    episodes = synth.sim_episodes("popf9", "mountain_car", {
        ("sarsa", ""): (-120.0, -120.0), (AB, "start"): (-100.0, -100.0),
        (AB, "later"): (-120.0, -90.0)}, n, 11, F.PAPER_CS["mountain_car"], later=11,
        episodes=30)
    rep = episodes["replicate"].to_numpy()
    # run ids as the store makes them (digests): a condition's first run is any replicate
    ids = {r: hashlib.sha256(r.encode()).hexdigest()[:16] for r in episodes["run_id"].unique()}
    episodes = episodes.assign(steps=100, feedback_events=0, mean_beta=0.0,
                               trainer_attend=attend[rep], trainer_mistake=mistake[rep],
                               run_id=episodes["run_id"].map(ids))
    manifest = dict(study="popf9", study_text='[study]\nname = "popf9"\n', study_hash="f9",
                    package_version="0.1.0", git_commit="deadbeef",
                    started="2024-01-01T00:00:00", finished="2024-01-01T00:01:00",
                    backend="serial")
    loaded = results.load(write_results(tmp_path, episodes, manifest))
    runs = stats.per_run_metrics(loaded, columns=claims.parameter_columns(loaded))
    assert claims.prior_pairs(runs) == [(f"{AB} start", f"{AB} later")]
    table = claims.prior_learning(loaded, runs)
    assert len(table) == 1
    comp = F.components(runs, 0.05, loaded)
    nine = comp[(comp["finding"] == 9) & (comp["task"] == "mountain_car")]
    assert len(nine) == 1 and nine["missing"].fillna("").eq("").all(), nine["missing"].tolist()
    # another population for the later condition: its replicates met other trainers
    other = runs.assign(trainer_attend=np.where(runs["condition"] == f"{AB} later",
                                                runs["trainer_attend"] + 0.05,
                                                runs["trainer_attend"]))
    assert claims.prior_pairs(other) == []
