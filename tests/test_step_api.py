"""The public run API: prepare/execute/weights, and stepping a prepared run from Python."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tamerbench.engine.loop import (
    RECORD_FIELDS,
    Records,
    begin_episode,
    execute,
    hhat_weights,
    prepare,
    push_reward,
    run,
    sim_time,
    step,
    weights,
)
from tamerbench.spec import EligibilityParams, HhatParams, RunSpec, SarsaParams, TrainerParams

GRID = dict(rbf_per_dim=8, rel_width=0.5)
SMALL = RunSpec(task="mountain_car", episodes=3, seed=4, sarsa=SarsaParams(**GRID),
                hhat=HhatParams(**GRID), eligibility=EligibilityParams(**GRID))
SPECS = {
    "sarsa": SMALL,
    "seq-ab-phase1": replace(SMALL, technique="action_biasing", beta=5.0, train_episodes=2,
                             trainer=TrainerParams(preset="typical")),
    "sim-cs": replace(SMALL, technique="control_sharing", mode="simultaneous", cs=1.0,
                      train_start=2, train_episodes=1, trainer=TrainerParams(preset="typical")),
    "cp-sim-knn": RunSpec(task="cart_pole", episodes=4, seed=2, technique="action_biasing",
                          mode="simultaneous", cs=1.0, train_episodes=2,
                          hhat=HhatParams(kind="knn"), trainer=TrainerParams(preset="typical")),
}


def _step_all(engine, training=None, rewards=None):
    """Drive every episode with :func:`step`; returns the StepInfos."""
    infos = []
    while engine.episode < engine.cfg.episodes:
        begin_episode(engine)
        while True:
            for t, v in (rewards(engine) if rewards else ()):
                push_reward(engine, t, v)
            info = step(engine, training)
            infos.append(info)
            if info.done:
                break
    return infos


def test_records_fields_come_from_the_record_type():
    assert RECORD_FIELDS == Records._fields
    out = run(SMALL)
    assert tuple(out) == RECORD_FIELDS
    assert list(out["episode"]) == [1, 2, 3]


def test_execute_is_run_and_weights_are_the_learners():
    engine = prepare(SMALL)
    w0 = weights(engine)
    rec = execute(engine)
    ref = run(SMALL)
    for key in RECORD_FIELDS:
        np.testing.assert_array_equal(getattr(rec, key), ref[key])
    assert weights(engine).shape == w0.shape and not np.array_equal(weights(engine), w0)
    with pytest.raises(RuntimeError, match="already run"):
        execute(engine)
    stepped = prepare(SMALL)
    begin_episode(stepped)
    with pytest.raises(RuntimeError, match="already run"):
        execute(stepped)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_stepping_from_python_gives_the_compiled_records(name):
    spec = SPECS[name]
    stepped = prepare(spec)
    infos = _step_all(stepped)
    ref = prepare(spec)
    execute(ref)
    for key in RECORD_FIELDS:
        np.testing.assert_array_equal(getattr(stepped.records, key), getattr(ref.records, key),
                                      err_msg=key)
    np.testing.assert_array_equal(weights(stepped), weights(ref))
    np.testing.assert_array_equal(hhat_weights(stepped), hhat_weights(ref))
    counted = [i for i in infos if not i.phase1]
    assert sum(i.done for i in counted) == spec.episodes
    assert [i.records["steps"] for i in counted if i.done] == list(ref.records.steps)
    assert sum(i.phase1 and i.done for i in infos) == stepped.cfg.train_episodes * (
        spec.mode == "sequential")


def test_step_info_describes_the_step():
    spec = SPECS["sim-cs"]
    engine = prepare(spec)
    infos = _step_all(engine)
    first = [i for i in infos if i.episode == 1]
    assert [i.step for i in first] == list(range(len(first)))
    assert first[-1].done and not any(i.done for i in first[:-1])
    assert all(i.training == (i.episode == 2) for i in infos)  # train_start 2, one episode
    for i in infos:
        assert i.greedy_q == int(np.argmax(i.q)) and i.by_hhat == (i.action != i.greedy_q)
        assert i.state.shape == (2,) and i.h.shape == (3,) and 0.0 <= i.beta <= 1.0
    assert any(i.by_hhat for i in infos if i.episode >= 2)  # β > 0 once Ĥ is trained
    times = [i.t for i in infos]
    assert times == sorted(times) and times[1] - times[0] == pytest.approx(0.2)


def test_live_rewards_train_hhat_only_while_training_is_on():
    spec = replace(SMALL, technique="action_biasing", mode="simultaneous", cs=1.0,
                   train_episodes=0, episodes=2)

    def every_third(engine):
        t = sim_time(engine)
        return [(t + 0.1, 1.0)] if round(t / 0.2) % 3 == 0 else []

    off = prepare(spec, live=True)
    w0 = hhat_weights(off)
    _step_all(off, training=False, rewards=every_third)
    np.testing.assert_array_equal(hhat_weights(off), w0)
    assert off.records.feedback_events.sum() == 0 and not off.records.training.any()

    on = prepare(spec, live=True)
    _step_all(on, training=True, rewards=every_third)
    assert not np.array_equal(hhat_weights(on), w0)
    steps = on.records.steps
    starts = np.concatenate([[0], np.cumsum(steps)[:-1]])
    expected = [int(np.sum(np.arange(s0, s0 + n) % 3 == 0))
                for s0, n in zip(starts, steps, strict=True)]
    assert list(on.records.feedback_events) == expected
    assert on.records.training.all()
    assert np.all(on.records.presses == on.records.feedback_events)
    np.testing.assert_allclose(on.records.active_seconds, 0.2 * steps)


def test_push_reward_needs_a_live_run_with_a_learnable_hhat():
    with pytest.raises(RuntimeError, match="live=True"):
        push_reward(prepare(SPECS["sim-cs"]), 0.0, 1.0)
    with pytest.raises(RuntimeError, match="no Ĥ that learns"):
        push_reward(prepare(SMALL, live=True), 0.0, 1.0)
    engine = prepare(SPECS["sim-cs"], live=True)
    with pytest.raises(ValueError, match="finite"):
        push_reward(engine, float("nan"), 1.0)


def test_warm_cache_runs_one_short_run_per_shape():
    from tamerbench.engine.loop import warm_cache
    from tamerbench.harness.study import load_study

    study = Path(__file__).resolve().parents[1] / "studies" / "quickstart.toml"
    specs = load_study(study).specs  # SARSA-only and three Ĥ techniques
    assert warm_cache(specs) == 2
    assert warm_cache([]) == 0
