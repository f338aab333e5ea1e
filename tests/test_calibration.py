"""Calibrated trainer presets meet their calibration targets (docs/calibration.md)."""

from dataclasses import replace
from pathlib import Path

import pytest

from tamerbench import calibration as C
from tamerbench.cli import main
from tamerbench.engine.loop import run
from tamerbench.harness.study import load_study
from tamerbench.spec import TrainerParams, resolve

REPLICATES = 4  # as in the committed calibration (tamerbench calibrate --runs 4)


def test_rank_orders_by_error_in_tolerances():
    rows = [({"a": 1}, {"score": (10.0, 0.0, 1)}), ({"a": 2}, {"score": (12.5, 0.0, 1)})]
    ranked = C.rank(rows, [C.Target("score", 12.0, 1.0)])
    assert [p["a"] for _, p, _ in ranked] == [2, 1]
    assert ranked[0][0] == pytest.approx(0.25) and ranked[1][0] == pytest.approx(4.0)


def test_calibrate_without_the_human_models_exits_2(tmp_path, capsys):
    assert main(["calibrate", "--human-dir", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "original human model not found" in capsys.readouterr().err


def _session(task, preset):
    return C.mean_traits(C.session_spec(task, TrainerParams(preset=preset), r, C.FIT_EPISODES)
                         for r in range(REPLICATES))


@pytest.mark.slow
@pytest.mark.parametrize(("preset", "human"), [("knox-h1", "H1-100"), ("knox-h2", "H2-100")])
def test_mountain_car_presets_match_their_human_model(knox_hhat_dir, preset, human):
    """Score within 3 reward per episode, agreement within 0.05, session within 2 minutes
    of 8 (the targets' tolerances; 8 runs each, seed 2012)."""
    target = C.mean_traits(replace(C.human_spec(human, directory=knox_hhat_dir), replicate=r)
                           for r in range(REPLICATES))
    got = _session("mountain_car", preset)
    for t in C.mc_targets(target):
        assert t.error(got[t.trait][0]) <= 1.0, (t, got[t.trait])


@pytest.mark.slow
def test_expert_cart_pole_preset_meets_what_it_was_chosen_for():
    """expert-cp: the calibration's feasible best (docs/calibration.md). The paper's target,
    sessions at >= 80 % of the cap, is met by no trainer of the grid; the preset's measured
    session (427 s of 720, 4 runs) must stay above half the cap, its greedy TAMER-only policy
    near the cap (290), at most 3.5 presses a second."""
    got = _session("cart_pole", "expert-cp")
    cap = C.SESSION_EPISODES["cart_pole"] * 300 * 0.2
    assert got["session_seconds"][0] >= 0.5 * cap, got["session_seconds"]
    assert got["score"][0] >= 280, got["score"]
    assert C.press_rate(got) <= C.MAX_PRESS_RATE


def test_calibration_json_is_strict_json_with_infeasible_errors_as_null():
    import json
    import math

    ranked = C.rank([({"attend": 1.0}, {"presses": [10.0], "session_seconds": [1.0]}),
                     ({"attend": 0.5}, {"presses": [1.0], "session_seconds": [1.0]})], [],
                    max_press_rate=5.0)
    assert [e for e, _, _ in ranked] == [0.0, math.inf]
    summary = {"rows": [{"error": e, "point": p} for e, p, _ in ranked]}
    text = json.dumps(C._json_finite(summary), allow_nan=False)
    assert json.loads(text) == {"rows": [{"error": 0.0, "point": {"attend": 0.5}},
                                         {"error": None, "point": {"attend": 1.0}}]}


STUDIES = Path(__file__).resolve().parents[1] / "studies"


@pytest.mark.parametrize(("study", "task", "preset"), [
    ("paper-sim-mc-h2-30", "mountain_car", "knox-h2"),
    ("paper-sim-cp-expert-30", "cart_pole", "expert-cp")])
@pytest.mark.parametrize("technique", C.SIM_TECHNIQUES)
def test_sim_session_specs_are_the_shipped_studies_conditions(study, task, preset, technique):
    """The session check runs the shipped simultaneous studies' conditions, cut at the end
    of their training (nothing else differs), for both of the paper's training windows."""
    conds = [c for c in load_study(STUDIES / f"{study}.toml").condition_specs
             if c.technique == technique]
    assert sorted((c.train_start, c.train_episodes) for c in conds) == \
        sorted(C.SIM_WINDOWS[task])
    for cond in conds:
        mine = C.sim_session_spec(task, TrainerParams(preset=preset), technique, 0,
                                  (cond.train_start, cond.train_episodes))
        assert mine.episodes == cond.train_start - 1 + cond.train_episodes
        assert resolve(replace(mine, episodes=cond.episodes, study=cond.study,
                               condition=cond.condition)) == resolve(cond)


def test_sim_session_is_the_training_episodes_of_the_full_run():
    """Running up to the end of the training window gives the same episodes as the whole run."""
    spec = C.sim_session_spec("cart_pole", TrainerParams(preset="expert-cp"),
                              "action_biasing", 1, (3, 6))
    got = C.sim_session(spec)
    full = run(replace(spec, episodes=20))
    assert list(full["training"].nonzero()[0]) == [2, 3, 4, 5, 6, 7]
    window = slice(2, 8)
    assert got["session_seconds"] == full["active_seconds"][window].sum() > 0
    assert got["presses"] == full["presses"][window].sum()
    assert got["cap_share"] == full["steps"][window].sum() / (6 * 300)


def test_calibrate_sessions_writes_its_report(tmp_path, capsys):
    import json

    out = tmp_path / "cal"
    assert main(["calibrate", "--sessions", "--runs", "1", "--out", str(out)]) == 2
    assert "--runs" in capsys.readouterr().err
    assert main(["calibrate", "--sessions", "--runs", "2", "--out", str(out)]) == 0
    data = json.loads((out / "sessions.json").read_text())
    n_presets = sum(len(p) for p in C.SIM_PRESETS.values())
    assert len(data["rows"]) == 4 * n_presets and len(data["overall"]) == n_presets
    text = (out / "sessions.md").read_text()
    for r in data["rows"].values():
        assert f"| {r['task']} | {r['preset']} | {r['technique']} | " \
               f"{r['train_episodes']} from {r['train_start']} |" in text
        assert r["session_seconds"][2] == 2 and r["meets"] in (True, False)
    for r in data["overall"].values():
        assert f"| {r['task']} | {r['preset']} | {r['session_seconds']:.0f} |" in text


def test_a_session_meets_the_paper_by_its_tasks_rule():
    assert C._meets("mountain_car", 480 + 120, 0.0) and not C._meets("mountain_car", 601, 1.0)
    assert C._meets("cart_pole", 0.0, C.CP_SESSION_FLOOR)
    assert not C._meets("cart_pole", 900.0, C.CP_SESSION_FLOOR - 0.01)


def test_docs_session_table_is_the_committed_sessions_report():
    """docs/calibration.md quotes reports/calibration/sessions.json's per-preset means."""
    import json

    root = Path(__file__).resolve().parents[1]
    data = json.loads((root / "reports/calibration/sessions.json").read_text())
    doc = (root / "docs/calibration.md").read_text()
    for r in data["overall"].values():
        rate = r["presses"] / r["session_seconds"]
        row = (f"| {r['task'].replace('_', ' ')} | {r['preset']} | {r['session_seconds']:.0f} | "
               f"{rate:.2f} | {r['cap_share']:.2f} |")
        assert row in doc, row
