"""Live sessions driven over HTTP: what they write, replay exactness, stopping, Ctrl-C."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tamerbench.harness import results
from tamerbench.live import params
from tamerbench.live.session import PRESSES_FILE, SESSION_FILE
from tamerbench.trainers.core import REPLAY_TIME
from tamerbench.trainers.replay import load_log
from tests.live_helpers import command, make_session, serving

REPO = Path(__file__).resolve().parents[1]


def drive(session, server, presses: int, stop_after: int | None = None) -> list[dict]:
    """Start the session and press +1/-1 (alternating in pairs) on training steps."""
    assert command(server, {"cmd": "start"})[0] == 200
    sent: list[dict] = []
    stopped = False
    while not session.done.is_set():
        shown = session.state.shown
        if shown is not None and shown.training and len(sent) < presses:
            value = 1 if (len(sent) // 2) % 2 == 0 else -1
            status, data = command(server, {"cmd": "press", "value": value,
                                            "client_ms": float(len(sent))})
            if status == 409:  # refused once the session is being saved: not recorded
                assert "ended" in data["error"] and (stopped or session.done.is_set()
                                                     or session.state.status != "running")
            else:
                assert status == 200, data
                sent.append(data["press"])
        if stop_after is not None and len(sent) >= stop_after:
            command(server, {"cmd": "stop"})
            stopped, stop_after = True, None
        time.sleep(0.004)
    return sent


def replay_records(folder: Path) -> dict[str, np.ndarray]:
    """Run the saved study.toml (the replay trainer on the saved log) in this process."""
    from tamerbench.engine.loop import run
    from tamerbench.harness.study import load_study

    spec = load_study(folder / params.STUDY_NAME).specs[0]
    cwd = os.getcwd()
    os.chdir(folder)  # a relative trainer.log is read from the working directory
    try:
        return run(spec)
    finally:
        os.chdir(cwd)


def assert_same_records(frame, records) -> None:
    for key, values in records.items():
        np.testing.assert_array_equal(frame[key].to_numpy(), values, err_msg=key)


@pytest.mark.slow
def test_session_writes_a_results_folder_that_replays_exactly(tmp_path):
    session = make_session(tmp_path)
    with serving(session, launch=True) as server:
        sent = drive(session, server, presses=40)
    folder = session.folder
    assert session.ended_by == "last episode"
    # every press arrived, with its times on both clocks
    got = session.log.presses()
    assert len(got) == len(sent) == 40
    trained = [p for p in got if p.training]  # the last may land just after training ended
    assert len(trained) >= len(got) - 1
    for p in got:
        t0 = p.global_step * session.step_seconds
        assert t0 <= p.time < t0 + session.step_seconds
    assert [p.time for p in got] == sorted(p.time for p in got)
    assert [p.wall_time for p in got] == sorted(p.wall_time for p in got)
    # the reward log is the replay trainer's format, with every press on the clock
    mode, rows = load_log(folder / params.LOG_NAME)
    assert mode == REPLAY_TIME
    assert rows[:, 0].tolist() == [p.time for p in got]
    assert rows[:, 2].tolist() == [p.value for p in got]
    with (folder / PRESSES_FILE).open() as f:
        table = list(csv.DictReader(f))
    assert [float(r["time"]) for r in table] == [p.time for p in got]
    assert all(float(r["wall_time"]) > 0 for r in table)
    # the results folder loads like a study's
    frame = results.load(folder)
    manifest = results.load_manifest(folder)
    assert manifest["status"] == "complete" and manifest["runs_done"] == 1
    assert list(frame["episode"]) == [1, 2, 3]
    assert list(frame["training"]) == [True, True, False]
    assert frame["presses"].sum() == frame["feedback_events"].sum() == len(trained)
    assert session.state.shown.labels > 0  # Ĥ learned credited samples
    info = json.loads((folder / SESSION_FILE).read_text())
    assert info["presses"] == 40 and info["episodes_completed"] == 3
    # replaying the saved study gives the same records, bit for bit
    assert_same_records(frame, replay_records(folder))


@pytest.mark.slow
def test_stop_mid_session_keeps_every_press_and_whole_files(tmp_path):
    session = make_session(tmp_path, ["study.episodes=4", "train_episodes=3",
                                      "max_steps=80"])
    with serving(session, launch=True) as server:
        sent = drive(session, server, presses=30, stop_after=12)
    folder = session.folder
    assert session.ended_by == "stop button"
    assert len(session.log.presses()) == len(sent) >= 12
    with (folder / PRESSES_FILE).open() as f:
        assert len(list(csv.DictReader(f))) == len(sent)
    assert not list(folder.rglob(".*.tmp*"))
    done = json.loads((folder / SESSION_FILE).read_text())["episodes_completed"]
    if done:
        frame = results.load(folder)
        assert len(frame) == done
        assert results.load_manifest(folder)["status"] == "interrupted"
        assert_same_records(frame, replay_records(folder))


@pytest.mark.slow
def test_ctrl_c_writes_the_session(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO), CI="1")
    cmd = [sys.executable, "-m", "tamerbench.cli", "live", "--no-browser", "--out",
           str(tmp_path), "--step-seconds", "0.01", "--set", "study.episodes=50",
           "--set", "train_episodes=50", "--set", "max_steps=100"]
    # a process started in the background inherits SIGINT ignored, and Python then installs
    # no KeyboardInterrupt handler: give the child the default disposition
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=tmp_path,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line = proc.stdout.readline()
        assert "open http://127.0.0.1:" in line, line + proc.stderr.read()
        url = line.split("open ", 1)[1].strip()
        from urllib.request import Request, urlopen

        def post(msg):
            req = Request(url.replace("/?", "/api?"), json.dumps(msg).encode(),
                          {"Content-Type": "application/json"})
            return json.loads(urlopen(req, timeout=10).read())

        post({"cmd": "start"})
        times = [post({"cmd": "press", "value": 1, "client_ms": 0})["press"]["time"]
                 for _ in range(5) if not time.sleep(0.05)]
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    (folder,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    info = json.loads((folder / SESSION_FILE).read_text())
    assert info["ended_by"] == "Ctrl-C" and info["presses"] == 5
    _, rows = load_log(folder / params.LOG_NAME)
    assert rows[:, 0].tolist() == [t for t in times if t is not None and math.isfinite(t)]


@pytest.mark.slow
def test_training_switches_within_episodes_are_logged_and_replay_exactly(tmp_path):
    from tamerbench.engine.loop import prepare
    from tamerbench.harness.study import load_study
    from tamerbench.trainers.replay import load_schedule

    session = make_session(tmp_path, ["study.episodes=3", "train_episodes=2",
                                      "max_steps=60"])
    plan = [(8, False), (20, True), (70, False), (95, True)]  # (global step shown, switch)
    with serving(session, launch=True) as server:
        assert command(server, {"cmd": "start"})[0] == 200
        pressed: set[int] = set()
        while not session.done.is_set():
            shown = session.state.shown
            if shown is not None:
                k = shown.global_step
                if plan and k >= plan[0][0]:
                    status, _ = command(server, {"cmd": "training", "on": plan.pop(0)[1]})
                    assert status in (200, 409)
                if k % 4 == 0 and k not in pressed:
                    pressed.add(k)
                    command(server, {"cmd": "press", "value": 1 if k % 8 else -1,
                                     "client_ms": 0.0})
            time.sleep(0.002)
    folder = session.folder
    assert session.ended_by == "last episode" and not plan
    info = json.loads((folder / SESSION_FILE).read_text())
    switches = info["training_switches"]
    assert [s["on"] for s in switches] == [False, True, False, True]
    # each switch applies from the step after the one shown when it arrived
    sched = load_schedule(folder / params.LOG_NAME)
    assert sched is not None
    assert sched[:, 0].astype(int).tolist() == [s["global_step"] + 1 for s in switches]
    assert sched[:, 1].tolist() == [0.0, 1.0, 0.0, 1.0]
    np.testing.assert_allclose(sched[:, 2], sched[:, 0] * session.step_seconds)
    # presses on untrained steps are recorded, marked, and not given to the learner
    got = session.log.presses()
    off = [p for p in got if not p.training]
    assert off and any(p.episode == 1 for p in off)  # switched off within episode 1
    frame = results.load(folder)
    assert list(frame["training"]) == [True, True, False]
    assert frame["presses"].sum() == sum(p.training for p in got if p.episode <= 3)
    # the saved study keeps the window; the log's control decides the steps within it
    spec = load_study(folder / params.STUDY_NAME).specs[0]
    assert (spec.train_start, spec.train_episodes) == (1, 2)
    assert prepare(spec).schedule is not None
    assert_same_records(frame, replay_records(folder))
