"""Trainer knowledge, presets, replay logs, diagnostics and the pure-Python path."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tamerbench import spec
from tamerbench.base.errors import UserError
from tamerbench.engine.credit import (
    credit_apply_event,
    credit_model,
    credit_push_step,
    credit_share,
    make_credit_buffer,
)
from tamerbench.harness.study import parse_study
from tamerbench.oracles import Oracle, oracle_q, save_oracle
from tamerbench.spec import TrainerParams
from tamerbench.trainers import core, knowledge
from tamerbench.trainers import events as ev
from tamerbench.trainers.build import make_trainer
from tamerbench.trainers.diagnostics import (
    agreement,
    oracle_actions,
    state_sample,
    trainer_counts,
)
from tamerbench.trainers.knowledge import grid_points, mean_spread, noisy_oracle
from tamerbench.trainers.presets import PRESETS, resolve_trainer
from tamerbench.trainers.replay import load_log, write_log

REPO = Path(__file__).resolve().parents[1]
MC_ORACLE = REPO / "oracles" / "mountain_car-rl-library.npz"


def mc_like_oracle() -> Oracle:
    """A smooth synthetic 3-action Q on the mountain-car box, 41 x 41."""
    low, high = np.array([-1.2, -0.07]), np.array([0.6, 0.07])
    o = Oracle(low, high, np.array([41, 41], np.int64), np.zeros((41 * 41, 3)))
    x, v = grid_points(o).T
    q = np.stack([np.sin(3 * x) - 20 * v, 0.3 * np.cos(2 * x), 20 * v - np.sin(3 * x)], 1)
    return o._replace(q=q)


def reference_q(o, s):
    """Independent multilinear interpolation via scipy."""
    from scipy.interpolate import RegularGridInterpolator

    axes = [np.linspace(lo, hi, n) for lo, hi, n in zip(o.low, o.high, o.shape, strict=True)]
    grid = o.q.reshape(*o.shape, -1)
    return RegularGridInterpolator(axes, grid)(s)[0]


# --------------------------------------------------------------------------- knowledge


def test_noise_zero_is_the_oracle_exactly():
    o = mc_like_oracle()
    assert noisy_oracle(o, 0.0, 0.05, np.random.default_rng(0)) is o


def test_noise_has_the_documented_scale_and_smoothness():
    o = mc_like_oracle()
    n = noisy_oracle(o, 0.5, 0.05, np.random.default_rng(1))
    added = n.q - o.q
    assert np.allclose(added.std(axis=0), 0.5 * mean_spread(o))
    assert np.allclose(added.mean(axis=0), 0.0, atol=1e-12)
    grid = added[:, 0].reshape(41, 41)
    lag1 = np.corrcoef(grid[:-1].ravel(), grid[1:].ravel())[0, 1]
    assert lag1 > 0.8  # spatially smooth, not white


def test_a_seeded_noise_field_is_the_generators_field_and_is_computed_once():
    """seeded_field(seed) is smooth_field drawn by default_rng(seed), bit for bit; an equal
    SeedSequence (another object) hits the cache, another spawn key draws another field,
    the shared field is read-only, and a noisy oracle of a SeedSequence equals the
    uncached one at every noise level (the level scales the cached field)."""
    o = mc_like_oracle()
    knowledge.clear_field_cache()
    seed = np.random.SeedSequence(2012, spawn_key=(3, 1))
    fresh = knowledge.smooth_field(o.shape, 3, 0.05, np.random.default_rng(seed))
    field = knowledge.seeded_field(o.shape, 3, 0.05, seed)
    assert field.dtype == fresh.dtype and field.tobytes() == fresh.tobytes()
    hits, misses, _, size = knowledge.field_cache_info()
    assert (hits, misses, size) == (0, 1, 1)
    again = knowledge.seeded_field(o.shape, 3, 0.05, np.random.SeedSequence(2012, spawn_key=(3, 1)))
    assert again is field
    assert knowledge.field_cache_info()[:2] == (1, 1)
    other = knowledge.seeded_field(o.shape, 3, 0.05, np.random.SeedSequence(2012, spawn_key=(3, 2)))
    assert knowledge.field_cache_info()[:2] == (1, 2) and not np.array_equal(other, field)
    smoother = knowledge.seeded_field(o.shape, 3, 0.1, seed)
    assert knowledge.field_cache_info()[:2] == (1, 3) and not np.array_equal(smoother, field)
    assert not field.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        field[0, 0] = 0.0
    for noise in (0.2, 0.7):
        cached = noisy_oracle(o, noise, 0.05, seed)
        uncached = noisy_oracle(o, noise, 0.05, np.random.default_rng(seed))
        assert cached.q.tobytes() == uncached.q.tobytes() and cached.q.flags.writeable
    assert knowledge.field_cache_info()[:2] == (3, 3)
    for i in range(knowledge.FIELD_CACHE_SIZE + 1):  # a bounded cache: the oldest go first
        knowledge.seeded_field(o.shape, 3, 0.05, np.random.SeedSequence(i))
    assert knowledge.field_cache_info()[3] == knowledge.FIELD_CACHE_SIZE
    knowledge.clear_field_cache()


def test_agreement_falls_as_noise_rises():
    o = mc_like_oracle()
    states = state_sample("mountain_car", 4000, seed=5, oracle=o)
    ref = oracle_actions(o, states)
    agree = [agreement(oracle_actions(noisy_oracle(o, s, 0.05, np.random.default_rng(7)),
                                      states), ref) for s in (0.0, 0.25, 0.5, 1.0, 2.0)]
    assert agree[0] == 1.0
    assert all(a > b for a, b in zip(agree, agree[1:], strict=False)), agree


@pytest.mark.skipif(not MC_ORACLE.exists(), reason="mountain-car oracle not built")
def test_real_oracle_noise_and_agreement():
    from tamerbench.oracles import load_oracle

    o, _ = load_oracle("mountain_car", "rl-library", REPO / "oracles")
    states = state_sample("mountain_car", 2000, seed=3, oracle=o)
    ref = oracle_actions(o, states)
    out = np.empty(3)
    oracle_q(o, states[0], out)
    assert np.allclose(out, reference_q(o, states[:1]))
    agree = [agreement(oracle_actions(noisy_oracle(o, s, 0.05, np.random.default_rng(7)),
                                      states), ref) for s in (0.0, 0.5, 2.0)]
    assert agree[0] == 1.0 and agree[0] > agree[1] > agree[2]


def test_oracle_actions_match_reference_interpolation():
    o = mc_like_oracle()
    states = state_sample("mountain_car", 50, seed=1, oracle=o)
    want = [int(np.argmax(reference_q(o, s[None]))) for s in states]
    assert list(oracle_actions(o, states)) == want
    assert np.array_equal(states, state_sample("mountain_car", 50, seed=1, oracle=o))


# --------------------------------------------------------------------------- presets


def test_preset_names_agree_and_resolve():
    assert spec.PRESETS == ("none", *PRESETS)
    for name in spec.PRESETS[1:]:
        cfg = resolve_trainer(TrainerParams(preset=name, log="x.csv"))
        assert set(cfg) - {"preset"} == {f for f in TrainerParams.__dataclass_fields__
                                         if f != "preset"}
    cfg = resolve_trainer(TrainerParams(preset="typical", attend=0.5, delay="gamma"))
    assert cfg["attend"] == 0.5 and cfg["delay"] == "gamma" and cfg["mistake"] == 0.05
    ideal = resolve_trainer(TrainerParams(preset="ideal"))
    assert ideal["mistake"] == 0 and ideal["attend"] == 1 and ideal["delay"] == "fixed"
    with pytest.raises(ValueError, match="unknown preset"):
        resolve_trainer(TrainerParams(preset="nobody"))
    with pytest.raises(ValueError, match="press2 <= press3"):
        resolve_trainer(TrainerParams(preset="typical", press2=0.9, press3=0.1))


def test_study_validates_trainer_keys():
    head = '[study]\nname = "t"\nseed = 1\nruns = 1\nepisodes = 5\n[defaults]\n' \
           'technique = "tamer"\n[defaults.trainer]\npreset = "typical"\n'
    study = parse_study(head + "attend = 0.25\ndelay = \"gamma\"\n", Path("."))
    assert study.specs[0].trainer.attend == 0.25
    for bad, msg in [("attend = 1.5", "out of range"), ('delay = "weibull"', "unknown value"),
                     ("min_gap = -0.1", "out of range"), ("max_presses = 4", "out of range"),
                     ('attention = 0.3', "unknown key")]:
        with pytest.raises(UserError, match=msg):
            parse_study(head + bad + "\n", Path("."))


def test_make_trainer_builds_each_kind(tmp_path):
    save_oracle(tmp_path / "mountain_car-rl-library", mc_like_oracle(), {"method": "test"})
    kw = dict(oracle_dir=tmp_path, seed=np.random.SeedSequence(3))
    tr = make_trainer(TrainerParams(preset="ideal"), "mountain_car", "rl-library", **kw)
    assert tr.code == core.TRAINER_MODEL and tr.work.shape == (3,)
    assert np.allclose(tr.knowledge.q, mc_like_oracle().q, atol=1e-5)  # float32 on disk
    a = make_trainer(TrainerParams(preset="noisy"), "mountain_car", "rl-library", **kw)
    b = make_trainer(TrainerParams(preset="noisy"), "mountain_car", "rl-library", **kw)
    assert np.array_equal(a.knowledge.q, b.knowledge.q)
    assert not np.array_equal(a.knowledge.q, tr.knowledge.q)
    k = make_trainer(TrainerParams(preset="knox-handcoded"), "mountain_car", "rl-library")
    assert k.code == core.TRAINER_KNOX and k.params[0] == 0.5
    assert make_trainer(TrainerParams(), "cart_pole", "gym").code == core.TRAINER_NONE
    with pytest.raises(ValueError, match="needs a seed"):
        make_trainer(TrainerParams(preset="noisy"), "mountain_car", "rl-library",
                     oracle_dir=tmp_path)


@pytest.mark.slow
def test_partial_knowledge_from_a_short_sarsa_run(tmp_path):
    save_oracle(tmp_path / "mountain_car-rl-library", mc_like_oracle(), {"method": "test"})
    from tamerbench.engine.loop import sarsa_q_table

    p = TrainerParams(preset="novice", partial_episodes=3)
    kw = dict(oracle_dir=tmp_path, seed=1, sarsa_q=sarsa_q_table)
    a = make_trainer(p, "mountain_car", "rl-library", **kw)
    b = make_trainer(p, "mountain_car", "rl-library", **kw)
    assert a.knowledge.q.shape == (41 * 41, 3) and np.array_equal(a.knowledge.q, b.knowledge.q)
    assert np.ptp(a.knowledge.q) > 0  # learning moved Q away from the constant start


# --------------------------------------------------------------------------- replay


@pytest.mark.parametrize("suffix", [".csv", ".jsonl"])
def test_replay_round_trip_time_mode(tmp_path, suffix):
    log = np.array([[0.45, -1, 1.0], [0.1, -1, -1.0], [0.5, -1, 2.0], [3.0, -1, 1.0]])
    write_log(tmp_path / f"log{suffix}", core.REPLAY_TIME, log)
    mode, got = load_log(tmp_path / f"log{suffix}")
    assert mode == core.REPLAY_TIME and np.array_equal(got, log[np.argsort(log[:, 0])])
    tr = make_trainer(TrainerParams(preset="replay", log=f"log{suffix}"), "mountain_car",
                      "rl-library", base=tmp_path)
    q, rng = ev.make_queue(16), np.random.default_rng(0)
    s = np.zeros(2)
    emitted = [ev.trainer_emit(tr, 0.2 * i, 1, i, s, 0, s, rng, q) for i in range(5)]
    assert emitted == [1, 0, 2, 0, 0]  # 0.1 in [0, .2); 0.45, 0.5 in [.4, .6); 3.0 later
    out = [ev.queue_pop_due_judged(q, 9.0) for _ in range(3)]
    assert [(t, h) for _, t, h, _ in out] == [(0.1, -1.0), (0.45, 1.0), (0.5, 2.0)]
    assert all(np.isnan(j) for *_, j in out)


@pytest.mark.parametrize("suffix", [".csv", ".jsonl"])
def test_replay_round_trip_step_mode(tmp_path, suffix):
    log = np.array([[1, 3, 1.0], [2, 0, -1.0], [1, 3, 1.0], [1, 1, -1.0]])
    write_log(tmp_path / f"log{suffix}", core.REPLAY_STEP, log)
    mode, got = load_log(tmp_path / f"log{suffix}")
    assert mode == core.REPLAY_STEP and got.tolist() == sorted(log.tolist())
    tr = make_trainer(TrainerParams(preset="replay", log=str(tmp_path / f"log{suffix}")),
                      "mountain_car", "rl-library")
    q, rng, s = ev.make_queue(16), np.random.default_rng(0), np.zeros(2)
    steps = [(1, i) for i in range(5)] + [(2, i) for i in range(2)]
    emitted = [ev.trainer_emit(tr, 0.2 * k, e, i, s, 0, s, rng, q)
               for k, (e, i) in enumerate(steps)]
    assert emitted == [0, 1, 0, 2, 0, 1, 0]
    out = [ev.queue_pop_due_judged(q, 99.0) for _ in range(4)]
    assert [(round(t - j, 12), h) for _, t, h, j in out] == [(0.5, -1.0), (0.5, 1.0),
                                                              (0.5, 1.0), (0.5, -1.0)]
    assert trainer_counts(tr)[:2] == (4, 4)


@pytest.mark.parametrize(("name", "text", "line", "msg"), [
    ("a.csv", "time,value\n0.1,1\n0.2,abc\n", 3, "value must be a number"),
    ("b.csv", "time,value\n0.1,1\n\n-0.5,1\n", 4, "time must be non-negative"),
    ("c.csv", "t,v\n0.1,1\n", 1, "unknown columns"),
    ("d.csv", "episode,step,value\n1,2.5,1\n", 2, "step must be an integer"),
    ("e.csv", "episode,step,value\n1,2\n", 2, "expected 3 fields"),
    ("f.csv", "time,value\n0.1,0\n", 2, "non-zero"),
    ("g.jsonl", '{"time": 0.1, "value": 1}\n{"time": 0.2\n', 2, "not valid JSON"),
    ("h.jsonl", '{"time": 0.1, "value": 1}\n{"episode": 1, "step": 0, "value": 1}\n', 2,
     "mixes modes"),
    ("i.jsonl", '{"time": 0.1, "value": true}\n', 1, "value must be a number"),
    ("j.jsonl", '[1, 2]\n', 1, "expected a JSON object"),
    ("k.csv", "", 1, "empty log"),
])
def test_bad_logs_name_file_and_line(tmp_path, name, text, line, msg):
    (tmp_path / name).write_text(text)
    with pytest.raises(ValueError, match=rf"{name}: line {line}: .*{msg}"):
        load_log(tmp_path / name)


def test_unknown_log_format(tmp_path):
    with pytest.raises(ValueError, match="unknown log format"):
        load_log(tmp_path / "x.txt")


# --------------------------------------------------------------------------- diagnostics


def test_credit_share_of_a_fixed_delay():
    m = credit_model(0, 0.2, 0.8, 0.2)
    buf = make_credit_buffer(m, 1)
    for i in range(8):
        credit_push_step(buf, np.zeros(1), 0, 0.2 * i, True)
    total = credit_apply_event(buf, m, 0.8 + 0.5, 1.0)  # judged step 4 at t = 0.8
    assert credit_share(m, 1.3, 0.8, total) == pytest.approx(1 / 3)
    assert np.isnan(credit_share(m, 1.3, np.nan, total))


# --------------------------------------------------------------------------- pure Python

SNIPPET = """
import numpy as np
from tamerbench.oracles import Oracle
from tamerbench.trainers import core, events as ev
s = np.linspace(0, 1, 11)
o = Oracle(np.zeros(1), np.ones(1), np.array([11]), np.stack([0 * s, -s, -1 + 0 * s], 1))
out = []
for name in ("typical", "noisy", "attentive"):
    tr = core.trainer_of(*ev.trainer_preset(name), 3, 0.2, knowledge=o)
    tr.params[core.P_DELAY] = {"typical": 3, "noisy": 2, "attentive": 1}[name]
    rng, q = np.random.default_rng(5), ev.make_queue(64)
    for i in range(300):
        st = np.array([(i * 0.37) % 1.0])
        ev.trainer_emit(tr, 0.2 * i, 1, i, st, i % 3, st, rng, q)
        while True:
            has, t, h, j = ev.queue_pop_due_judged(q, np.inf)
            if not has:
                break
            out.append([t, h, j])
RESULT = repr(np.array(out).round(12).tolist())
"""


def test_pure_python_path_gives_the_same_events():
    code = SNIPPET + "print(RESULT)\n"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    scope: dict = {}
    exec(SNIPPET, scope)  # compiled, in this process
    assert len(json.loads(scope["RESULT"])) > 50
    assert proc.stdout.strip() == scope["RESULT"]
