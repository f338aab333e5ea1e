"""Calibrated trainer presets meet their calibration targets (docs/calibration.md)."""

from dataclasses import replace

import pytest

from tamerbench import calibration as C
from tamerbench.cli import main
from tamerbench.spec import TrainerParams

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
