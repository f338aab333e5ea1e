"""A session log's training control: the format, and the replay applying it per step."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tamerbench.engine.loop import begin_episode, default_training, execute, prepare, run, step
from tamerbench.spec import EligibilityParams, HhatParams, RunSpec, SarsaParams, TrainerParams
from tamerbench.trainers.core import REPLAY_TIME
from tamerbench.trainers.replay import load_log, load_schedule, write_log

GRID = dict(rbf_per_dim=8, rel_width=0.5)
#: Simultaneous action biasing, 3 episodes capped at 80 steps, training in episodes 1-2.
BASE = RunSpec(task="mountain_car", episodes=3, seed=5, technique="action_biasing",
               mode="simultaneous", cs=1.0, train_start=1, train_episodes=2, max_steps=80,
               sarsa=SarsaParams(**GRID), hhat=HhatParams(**GRID),
               eligibility=EligibilityParams(**GRID))
#: Presses on the simulated clock (0.2 s a step): [time, -1, value].
EVENTS = np.array([[t, -1.0, v] for t, v in ((0.5, 1.0), (1.9, -1.0), (3.3, 1.0), (6.1, 1.0),
                                              (9.0, -1.0), (17.0, 1.0), (20.1, -1.0),
                                              (25.5, 1.0), (30.2, 1.0))])


def _spec(path: Path) -> RunSpec:
    return replace(BASE, trainer=TrainerParams(preset="replay", log=str(path)))


def _log(tmp: Path, name: str, schedule: list[tuple[int, int]] | None) -> Path:
    rows = None if schedule is None else np.array(
        [[k, on, 0.2 * k, 1.7e9 + k] for k, on in schedule], dtype=float).reshape(-1, 4)
    path = tmp / name
    write_log(path, REPLAY_TIME, EVENTS, schedule=rows)
    return path


def _same(a: dict, b: dict) -> None:
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("suffix", [".csv", ".jsonl"])
def test_session_log_round_trips(tmp_path, suffix):
    info = np.array([[2, 1.7e9], [9, np.nan]] + [[np.nan, np.nan]] * (len(EVENTS) - 2))
    sched = np.array([[3, 0, 0.6, 1.7e9 + 1], [40, 1, 8.0, np.nan]])
    path = tmp_path / f"log{suffix}"
    write_log(path, REPLAY_TIME, EVENTS, press_info=info, schedule=sched)
    mode, rows = load_log(path)
    assert mode == REPLAY_TIME
    np.testing.assert_array_equal(rows, EVENTS)
    np.testing.assert_array_equal(load_schedule(path), sched)
    plain = tmp_path / f"plain{suffix}"
    write_log(plain, REPLAY_TIME, EVENTS)
    assert load_schedule(plain) is None


@pytest.mark.parametrize("text, why", [
    ("time,value,kind,step,wall_time\n0.4,1,switch,2,\n", "kind must be press or training"),
    ("time,value,kind,step,wall_time\n0.4,2,training,2,\n", "must be 1 (on) or 0 (off)"),
    ("time,value,kind,step,wall_time\n0.4,0,training,,\n", "needs its step"),
    ("time,value,kind,step,wall_time\n0.4,0,training,2,\n0.4,1,training,2,\n",
     "a second training row for step 2"),
    ("time,value,kind,step,wall_time\n0.4,0,press,2,\n", "value must be non-zero"),
    ("time,value,kind,step,wall_time\n0.4,1,press,2.5,\n", "step must be an integer"),
])
def test_bad_session_rows_name_the_line(tmp_path, text, why):
    path = tmp_path / "log.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=re.escape(why)) as err:
        load_log(path)
    assert f"{path}: line " in str(err.value)


def test_a_control_that_stays_on_replays_as_the_compiled_loop(tmp_path):
    plain = run(_spec(_log(tmp_path, "plain.csv", None)))
    on = _spec(_log(tmp_path, "on.csv", [(0, 1), (50, 1)]))
    engine = prepare(on)
    assert engine.schedule is not None  # stepped from Python, not the compiled loop
    _same(plain, run(on))


def test_the_control_switches_training_per_step(tmp_path):
    # off from step 10, on again from step 30 (both inside episode 1), off from step 120
    sched = [(10, 0), (30, 1), (120, 0)]
    spec = _spec(_log(tmp_path, "sw.csv", sched))
    got = run(spec)
    # the same run stepped by hand with the control's flags
    engine = prepare(replace(spec, trainer=TrainerParams(preset="replay",
                                                         log=str(_log(tmp_path, "p.csv", None)))))
    flags, k = [], 0
    while engine.episode < engine.cfg.episodes:
        begin_episode(engine)
        while engine.progress is not None:
            window = default_training(engine)
            on = not (10 <= k < 30 or k >= 120)
            flags.append(window and on)
            step(engine, training=window and on)
            k += 1
    _same(got, {f: getattr(engine.records, f) for f in got})
    assert not all(flags[:80]) and any(flags[:80])  # switched within episode 1
    assert got["training"].tolist()[:2] == [True, True] and not got["training"][2]
    # and it differs from the run without the control
    assert not np.array_equal(got["feedback_events"],
                              run(_spec(_log(tmp_path, "n.csv", None)))["feedback_events"])


def test_execute_refuses_a_second_call_with_a_control(tmp_path):
    engine = prepare(_spec(_log(tmp_path, "x.csv", [(5, 0)])))
    execute(engine)
    with pytest.raises(RuntimeError, match="already run"):
        execute(engine)
