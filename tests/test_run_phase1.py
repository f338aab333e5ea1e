"""Sequential phase 1 (the trainer trains TAMER before the counted run) is in the records."""

from dataclasses import replace

import numpy as np

from tamerbench.engine.loop import run
from tamerbench.spec import HhatParams, RunSpec, SarsaParams, TrainerParams

GRID = dict(rbf_per_dim=8, rel_width=0.5)
SEQ = RunSpec(task="mountain_car", episodes=3, seed=9, technique="action_biasing", beta=5.0,
              train_episodes=2, trainer=TrainerParams(preset="typical"),
              sarsa=SarsaParams(**GRID), hhat=HhatParams(**GRID))
PHASE1 = ("phase1_steps", "phase1_feedback_events", "phase1_presses", "phase1_active_seconds",
          "phase1_credit_accuracy", "phase1_oracle_agreement")


def test_phase1_diagnostics_of_a_sequential_run_with_a_trainer():
    out = run(SEQ)
    for key in PHASE1:  # one value per run, on every row
        assert np.unique(out[key]).size == 1, key
    first = {k: out[k][0] for k in PHASE1}
    assert 2 <= first["phase1_steps"] <= 2 * 500
    assert first["phase1_feedback_events"] > 0
    assert first["phase1_presses"] >= first["phase1_feedback_events"] > 0
    assert 0 < first["phase1_active_seconds"] <= first["phase1_steps"] * 0.2 + 1e-9
    assert 0 < first["phase1_credit_accuracy"] <= 1
    assert 0 <= first["phase1_oracle_agreement"] <= 1
    # Ĥ is frozen after phase 1: the counted run's oracle agreement is phase 1's
    assert np.all(out["oracle_agreement"] == first["phase1_oracle_agreement"])
    # the counted episodes have no trainer
    assert np.all(out["feedback_events"] == 0) and not out["training"].any()


def test_no_phase1_gives_zeros_and_nans():
    for spec in (replace(SEQ, technique="sarsa"), replace(SEQ, train_episodes=0),
                 replace(SEQ, mode="simultaneous", cs=1.0)):
        out = run(spec)
        assert np.all(out["phase1_steps"] == 0) and np.all(out["phase1_presses"] == 0)
        assert np.all(out["phase1_feedback_events"] == 0)
        assert np.all(out["phase1_active_seconds"] == 0)
        assert np.isnan(out["phase1_credit_accuracy"]).all()
        assert np.isnan(out["phase1_oracle_agreement"]).all()
