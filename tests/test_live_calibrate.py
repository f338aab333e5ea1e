"""Calibrating a trainer from a live session: a simulated person with known parameters.

The person is a thread that watches the session's page state (in this process) and presses
over HTTP as the simulated trainer model does: it judges a training step with probability
``ATTEND``; its judgement is the oracle's (threshold, tolerance 0), flipped with
probability ``MISTAKE``; a disapproval is withheld with probability ``DROP``; the first
press comes a lognormal delay after the judged step starts, a repeat ``REPEAT_GAP``
later with probability ``REPEAT``. What it actually did (which step each press judged, its
realised delay on the session's clock, whether it flipped) is kept as the truth that the
fit must recover.
"""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from tamerbench.live import params
from tamerbench.live.calibrate import calibrate, preset_toml, report_md
from tests.live_helpers import command, make_session, serving

ATTEND, MISTAKE, DROP = 0.25, 0.1, 0.3
MEDIAN, SIGMA = 0.5, 0.3
REPEAT, REPEAT_GAP = 0.3, 0.1


class Person(threading.Thread):
    """A simulated person pressing on the page's current step (module docstring)."""

    def __init__(self, session, server, seed: int) -> None:
        super().__init__(daemon=True)
        from tamerbench.oracles import load_oracle

        self.session, self.server = session, server
        self.rng = np.random.default_rng(seed)
        self.oracle, _ = load_oracle(session.spec.task, session.spec.variant)
        self.judged: list[dict] = []  # every judgement made (pressed or withheld)
        self.sent: list[dict] = []  # every press: its judgement and the recorded press

    def _judge(self, shown) -> None:
        from tamerbench.oracles import oracle_q
        from tamerbench.trainers.model import normalised_advantage

        q = np.zeros(3)
        oracle_q(self.oracle, np.asarray(shown.state, float), q)
        o = 1 if normalised_advantage(q, shown.action) >= 0.0 else -1
        flip = bool(self.rng.random() < MISTAKE)
        s = -o if flip else o
        j = {"step": shown.global_step, "oracle": o, "sign": s, "flip": flip,
             "withheld": bool(s < 0 and self.rng.random() < DROP)}
        self.judged.append(j)
        if j["withheld"]:
            return
        d = MEDIAN * math.exp(SIGMA * self.rng.standard_normal())
        n = 2 if self.rng.random() < REPEAT else 1
        t0 = shown.global_step * self.session.step_seconds
        for r in range(n):
            self.pending.append((t0 + d + r * REPEAT_GAP, j, r))
        self.pending.sort(key=lambda x: x[0])

    def run(self) -> None:
        s = self.session
        self.pending: list = []
        seen = -1
        while not s.done.is_set():
            with s.lock:
                w, shown = s.state.window, s.state.shown
            if w is None or shown is None:
                time.sleep(0.001)
                continue
            if shown.global_step != seen:
                seen = shown.global_step
                if shown.training and self.rng.random() < ATTEND:
                    self._judge(shown)
            now = w.t_start + s.step_seconds * (time.monotonic() - w.wall_start) / s.wall_seconds
            while self.pending and self.pending[0][0] <= now:
                _, j, r = self.pending.pop(0)
                status, data = command(self.server, {"cmd": "press", "value": j["sign"],
                                                     "client_ms": 0.0})
                if status == 200:
                    self.sent.append({**j, "repeat": r, "time": data["press"]["time"]})
            time.sleep(0.001)


@pytest.mark.slow
def test_calibration_recovers_a_simulated_persons_parameters(tmp_path):
    # mountain car, 5 episodes of at most 300 steps, all training; 0.03 s a step
    session = make_session(tmp_path, ["study.episodes=5", "train_episodes=5",
                                      "max_steps=300"], wall=0.03)
    with serving(session, launch=True) as server:
        person = Person(session, server, seed=11)
        person.start()
        assert command(server, {"cmd": "start"})[0] == 200
        assert session.join(600)
        person.join(10)
    folder = session.folder
    cal = calibrate(folder / params.LOG_NAME, n_boot=100, seed=3)
    e, ci = cal.estimates, cal.ci
    steps = cal.info["training_steps"]
    assert steps >= 600

    # the truth: what the person did (first presses of judgements pressed in completed steps)
    end = steps * session.step_seconds
    first = [p for p in person.sent if p["repeat"] == 0 and p["time"] < end]
    delays = np.array([p["time"] - p["step"] * session.step_seconds for p in first])
    judged = [j for j in person.judged if j["step"] < steps]
    true = {"delay_median": float(np.exp(np.mean(np.log(delays)))),
            "delay_sigma": float(np.std(np.log(delays))),
            "mistake": float(np.mean([p["flip"] for p in first])),
            "attend": len(judged) / steps,
            "drop_negative": float(np.mean([j["withheld"] for j in judged if j["sign"] < 0])),
            "positive_share": float(np.mean([p["sign"] > 0 for p in first])),
            "presses_per_judgement": (len([p for p in person.sent if p["time"] < end])
                                      / len(first))}
    assert len(first) >= 100, len(first)
    # the realised values are near the nominal ones (the session's timing adds jitter)
    assert abs(true["delay_median"] - MEDIAN) < 0.08
    assert abs(true["delay_sigma"] - SIGMA) < 0.12

    # the fit recovers them within stated tolerances (about |bias| + 3.5 sd of the fit's
    # error over 20 synthetic sessions of this size; docs/calibration.md)
    tol = {"delay_median": 0.1, "delay_sigma": 0.2, "mistake": 0.08, "attend": 0.07,
           "drop_negative": 0.3, "positive_share": 0.04, "presses_per_judgement": 0.2}
    for k, t in tol.items():
        print(f"{k}: fitted {e[k]:.4f} [{ci[k][0]:.4f}, {ci[k][1]:.4f}], done {true[k]:.4f}")
        assert abs(e[k] - true[k]) < t, (k, e[k], true[k])
        assert ci[k][0] <= e[k] <= ci[k][1], (k, ci[k], e[k])
    assert cal.info["delay_identified_share"] > 0.3
    assert abs(e["repeat_gap"] - REPEAT_GAP) < 0.04

    # the preset is a valid study trainer table and the report states the numbers
    from tamerbench.harness.study import parse_study

    text = ('[study]\nname = "x"\nseed = 0\nruns = 1\nepisodes = 2\n[defaults]\n'
            'technique = "tamer"\nmode = "sequential"\ntrain_episodes = 1\n'
            + preset_toml(cal).split("\n", 1)[1])
    spec = parse_study(text, tmp_path).specs[0]
    assert spec.trainer.delay == "lognormal"
    assert spec.trainer.delay_median == pytest.approx(e["delay_median"], abs=1e-4)
    # the person repeats at random, the model by margin: with tolerance 0 every approval
    # would repeat, more than the person did, so the repeats are left out (and said so)
    assert spec.trainer.max_presses == 1
    assert "repeats left out" in preset_toml(cal)
    md = report_md(cal)
    assert "delay_median" in md and "cannot identify" in md

    # the command writes the preset, the report and the numbers
    from tamerbench.cli import main

    out = tmp_path / "calibration-person"
    assert main(["calibrate", "--log", str(folder / params.LOG_NAME), "--out", str(out),
                 "--n-boot", "20"]) == 0
    assert {p.name for p in out.iterdir()} == {"preset.toml", "report.md", "calibration.json"}
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["info"]["judgements"] == cal.info["judgements"]
    assert doc["estimates"]["delay_median"] == pytest.approx(e["delay_median"])
