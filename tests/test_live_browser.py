"""A live session in a real browser: keys pressed on the page train the engine's learner."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tamerbench.harness import results
from tamerbench.live import params
from tamerbench.trainers.replay import load_log, load_schedule
from tests.browser import browser_page
from tests.live_helpers import make_session, page_url, serving
from tests.test_live_session import assert_same_records, replay_records

KEYS = ["ArrowUp", "ArrowUp", "ArrowDown", "/", "z", "ArrowUp", "+", "-"]
VALUES = {"ArrowUp": 1, "/": 1, "+": 1, "ArrowDown": -1, "z": -1, "-": -1}


@pytest.mark.slow
def test_browser_session_trains_saves_and_replays(tmp_path):
    session = make_session(tmp_path, wall=0.03)
    with browser_page() as page, serving(session, launch=True) as server:
        page.goto(page_url(server))
        page.wait_for_function("() => window.live && window.live.status === 'ready'",
                               timeout=120_000)
        assert page.locator("canvas#task").is_visible()
        page.click("#start")
        page.wait_for_function("() => window.live.shown && window.live.shown.training",
                               timeout=30_000)
        pressed, toggled = [], 0
        while len(pressed) < 24 and not session.done.is_set():
            if len(pressed) in (8, 9) and toggled < 2:  # training off, then on again (T)
                page.keyboard.press("t")
                toggled += 1
                time.sleep(0.3)
                continue
            if page.evaluate("() => window.live.shown.training"):
                key = KEYS[len(pressed) % len(KEYS)]
                page.keyboard.press(key)
                pressed.append(VALUES[key])
            time.sleep(0.05)
        page.wait_for_function(f"() => window.live.acked === {len(pressed)}", timeout=10_000)
        page.wait_for_function("() => window.live.ended === true", timeout=120_000)
        labels = int(page.locator("#labels").inner_text())
        shown_rows = page.locator("#episodes tbody tr").count()
        assert page.console_errors == []
    assert session.join(60)
    got = session.log.presses()
    # the presses arrived, in order, each with its simulated and wall time
    assert [p.value for p in got] == pressed
    trained = [p for p in got if p.training]  # the last may land just after training ended
    assert len(trained) >= len(got) - 1
    for p in got:
        t0 = p.global_step * session.step_seconds
        assert t0 <= p.time < t0 + session.step_seconds
        assert p.client_ms > 0 and p.wall_time > 0
    # Ĥ received credited labels (shown on the page)
    assert labels > 0
    # results folder and log are written and load
    frame = results.load(session.folder)
    assert len(frame) == shown_rows == 3
    assert frame["presses"].sum() == frame["feedback_events"].sum() == len(trained)
    _, rows = load_log(session.folder / params.LOG_NAME)
    assert rows[:, 2].tolist() == pressed
    # the page's training control: off then on, each applied from a step and logged
    switches = session.state.switches
    assert [s["on"] for s in switches] == [False, True]
    sched = load_schedule(session.folder / params.LOG_NAME)
    assert sched[:, 0].astype(int).tolist() == [s["global_step"] + 1 for s in switches]
    assert sched[:, 1].tolist() == [0.0, 1.0]
    # the replay reproduces the run
    assert_same_records(frame, replay_records(session.folder))
    assert np.all(frame["training"].to_numpy() == [True, True, False])

