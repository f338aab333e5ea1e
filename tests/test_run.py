import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tamerbench.engine.features import rbf_active
from tamerbench.engine.loop import q_grid, run
from tamerbench.engine.sarsa import argmax_ties, make_learner, q_values
from tamerbench.spec import RunSpec, SarsaParams, resolve
from tamerbench.tasks import TASK_CODES, VARIANT_CODES, env_reset, env_step

SHORT = RunSpec(task="mountain_car", episodes=4, sarsa=SarsaParams(rbf_per_dim=8))


def test_records_shape_and_flags():
    out = run(RunSpec(task="mountain_car", variant="gym", episodes=5))
    assert list(out["episode"]) == [1, 2, 3, 4, 5]
    assert all(len(v) == 5 for v in out.values())
    # gymnasium's 200-step cap is a truncation, never a termination
    capped = out["capped"]
    assert np.all(out["truncated"] == capped)
    assert not np.any(out["terminated"] & out["truncated"])
    assert np.all(out["steps"][capped] == 200)


def test_knox_cap_is_terminal():
    out = run(RunSpec(task="mountain_car", episodes=3, sarsa=SarsaParams(rbf_per_dim=8)))
    assert out["capped"][0] and out["steps"][0] == 500
    assert out["terminated"][0] and not out["truncated"][0]


def test_same_seed_same_curve_other_seed_differs():
    a, b = run(SHORT), run(SHORT)
    c = run(RunSpec(**{**SHORT.__dict__, "seed": 1}))
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["steps"], c["steps"])


def test_compiled_and_pure_python_agree():
    code = ("import json; from tamerbench.engine.loop import run; from tamerbench.spec import *;"
            "o = run(RunSpec(task='mountain_car', episodes=4, sarsa=SarsaParams(rbf_per_dim=8)));"
            "print(json.dumps([int(x) for x in o['steps']]))")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    assert json.loads(res.stdout.strip().splitlines()[-1]) == [int(x) for x in run(SHORT)["steps"]]


@pytest.mark.slow
def test_sarsa_learns_mountain_car():
    """Knox's setting (40x40 RBFs, alpha 0.15, lambda 0.84, weights -10), rl-library.

    Measured (seeds 0, 1, 2): first 10 episodes 389, 500, 320 steps; last 10 of 200: 111,
    119, 105 steps.
    """
    for seed in range(3):
        steps = run(RunSpec(task="mountain_car", episodes=200, seed=seed))["steps"]
        first, last = steps[:10].mean(), steps[-10:].mean()
        assert last < 200, (seed, first, last)
        assert last < 0.6 * first, (seed, first, last)


@pytest.mark.slow
def test_sarsa_learns_cart_pole():
    """Knox's setting (8^4 RBFs, alpha 0.05, lambda 0.86), rl-library with force noise.

    Measured (seeds 0, 1, 2): first 10 episodes 12.1, 10.6, 9.7 steps; last 10 of 150: 246,
    224, 219 steps (cap 300).
    """
    for seed in range(3):
        steps = run(RunSpec(task="cart_pole", episodes=150, seed=seed))["steps"]
        first, last = steps[:10].mean(), steps[-10:].mean()
        assert last > 2 * first, (seed, first, last)


def greedy_episode_lengths(weights, episodes, seed):
    spec = resolve(RunSpec(task="mountain_car"))
    rbf = q_grid(spec)
    lr = make_learner(weights, 0.0)
    rng = np.random.default_rng(seed)
    idx, val = np.zeros(rbf.max_active, np.int64), np.zeros(rbf.max_active)
    q = np.zeros(3)
    lengths = []
    task, variant = TASK_CODES["mountain_car"], VARIANT_CODES["rl-library"]
    for _ in range(episodes):
        state = np.zeros(2)
        env_reset(task, variant, state, rng)
        steps, done = 0, False
        while not done and steps < 500:
            k = rbf_active(rbf, state, idx, val)
            q_values(lr, rbf.block, rbf.n_state, rbf.bias, 3, idx, val, k, q)
            _, done = env_step(task, variant, state, argmax_ties(q, -1, False, rng), rng)
            steps += 1
        lengths.append(steps)
    return np.array(lengths)


def test_feature_layout_matches_knox_human_model(knox_hhat_dir):
    """H1-100 as fixed weights, greedy: measured 98.4 steps per episode (README says ~98)."""
    weights = np.array(json.loads((knox_hhat_dir / "H1-100.model").read_text()))
    assert weights.shape == (4803,)
    lengths = greedy_episode_lengths(weights, 30, seed=0)
    assert abs(lengths.mean() - 98) <= 10, lengths.mean()


_NRT_BALANCE = """
import json
from numba.core.runtime import rtsys
from tamerbench.engine.loop import run
from tamerbench.spec import HhatParams, RunSpec, TrainerParams
specs = [
    RunSpec(task="mountain_car", episodes=3),
    RunSpec(task="mountain_car", episodes=4, technique="control_sharing", mode="simultaneous",
            cs=2.0, train_episodes=2, trainer=TrainerParams("typical")),
    RunSpec(task="cart_pole", episodes=3, technique="action_biasing", beta=1.0,
            train_episodes=2, hhat=HhatParams(kind="knn"), trainer=TrainerParams("ideal")),
]
out = []
for spec in specs:
    run(spec)
    before = rtsys.get_allocation_stats()
    for r in range(1, 4):
        run(spec.__class__(**{**spec.__dict__, "replicate": r}))
    after = rtsys.get_allocation_stats()
    out.append([after.alloc - after.free - (before.alloc - before.free),
                after.mi_alloc - after.mi_free - (before.mi_alloc - before.mi_free),
                after.mi_alloc - before.mi_alloc])
# a kernel called straight from Python (as the gymnasium classes do every step)
import numpy as np
from tamerbench.tasks import env_reset, env_step
state, rng = np.zeros(2), np.random.default_rng(0)
env_reset(0, 0, state, rng)
before = rtsys.get_allocation_stats()
for _ in range(100):
    env_step(0, 0, state, 1, rng)
after = rtsys.get_allocation_stats()
out.append([after.alloc - after.free - (before.alloc - before.free),
            after.mi_alloc - after.mi_free - (before.mi_alloc - before.mi_free),
            after.mi_alloc - before.mi_alloc])
print(json.dumps(out))
"""


def test_compiled_loop_neither_leaks_nor_double_frees():
    """Per-step code runs without reference counting (``tamerbench.base.jit.kernel``).

    Numba's allocation statistics over three further runs of each mode, and over direct
    Python calls of a kernel, must balance: every array handed to compiled code is
    released once, none is kept.
    """
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    res = subprocess.run([sys.executable, "-c", _NRT_BALANCE], env=env, capture_output=True,
                         text=True, check=True)
    for alloc_diff, meminfo_diff, meminfos in json.loads(res.stdout.strip().splitlines()[-1]):
        assert meminfos > 0  # the statistics are on and count the runs' arrays
        assert alloc_diff == 0
        assert meminfo_diff == 0
