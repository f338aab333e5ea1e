"""Oracle Q-functions: interpolation, artifacts, the check and the CLI."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from tamerbench.base.errors import UserError
from tamerbench.oracles import (
    EVAL_EPISODES,
    Oracle,
    build_oracle,
    check_oracle,
    cli_oracle,
    load_oracle,
    oracle_greedy,
    oracle_q,
    save_oracle,
)
from tamerbench.spec import TASKS, VARIANTS

REPO = Path(__file__).resolve().parents[1]
ORACLE_DIR = REPO / "oracles"
PAIRS = [(t, v) for t in TASKS for v in VARIANTS]
GRIDS = {"mountain_car": ((601, 601), 3), "cart_pole": ((17, 21, 37, 37), 2)}


def _toy(low, high, shape, fn, n_actions=2) -> Oracle:
    """An oracle whose q at grid point p is fn(p) + a for action a."""
    low, high = np.array(low, float), np.array(high, float)
    shape = np.array(shape, np.int64)
    axes = [np.linspace(lo, hi, n) for lo, hi, n in zip(low, high, shape, strict=True)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, low.size)
    base = np.array([fn(p) for p in points])
    q = base[:, None] + np.arange(n_actions)[None, :]
    return Oracle(low, high, shape, q)


def _q(oracle: Oracle, state) -> np.ndarray:
    out = np.empty(oracle.q.shape[1])
    oracle_q(oracle, np.asarray(state, dtype=np.float64), out)
    return out


def _bilinear(p):
    return 1.0 + 2.0 * p[0] - 3.0 * p[1] + 0.5 * p[0] * p[1]


def _quadrilinear(p):
    return p[0] * p[1] - 2.0 * p[2] + 3.0 * p[0] * p[2] * p[3] - p[3] + 0.25


def test_2d_exact_on_grid_points_and_linear_between():
    rng = np.random.default_rng(1)
    shape = (3, 5)
    low, high = np.array([0.0, -1.0]), np.array([1.0, 1.0])
    q = rng.normal(size=(15, 2))
    oracle = Oracle(low, high, np.array(shape, np.int64), q)
    xs, ys = np.linspace(0, 1, 3), np.linspace(-1, 1, 5)
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            np.testing.assert_allclose(_q(oracle, [x, y]), q[i * 5 + j], atol=1e-12)
    # Along an edge: linear between the two grid points.
    for t in (0.25, 0.5, 0.9):
        state = [xs[1] + t * (xs[2] - xs[1]), ys[3]]
        np.testing.assert_allclose(_q(oracle, state), (1 - t) * q[1 * 5 + 3] + t * q[2 * 5 + 3])
    # Cell centre: the mean of the four corners.
    centre = _q(oracle, [0.25, -0.75])
    np.testing.assert_allclose(centre, q[[0, 1, 5, 6]].mean(axis=0))
    # Bilinear functions are reproduced exactly anywhere in the box.
    exact = _toy(low, high, shape, _bilinear)
    for state in rng.uniform(low, high, size=(20, 2)):
        np.testing.assert_allclose(_q(exact, state), _bilinear(state) + np.arange(2), atol=1e-12)


def test_2d_clamps_outside_the_box():
    oracle = _toy((0.0, -1.0), (1.0, 1.0), (3, 5), _bilinear)
    np.testing.assert_allclose(_q(oracle, [5.0, -7.0]), _q(oracle, [1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(_q(oracle, [-2.0, 0.3]), _q(oracle, [0.0, 0.3]), atol=1e-12)
    np.testing.assert_allclose(_q(oracle, [0.4, 9.0]), _bilinear([0.4, 1.0]) + np.arange(2),
                               atol=1e-12)


def test_4d_exact_linear_and_clamped():
    rng = np.random.default_rng(2)
    low, high, shape = (-1.0, 0.0, -0.5, -2.0), (1.0, 3.0, 0.5, 2.0), (2, 4, 3, 5)
    oracle = _toy(low, high, shape, _quadrilinear, n_actions=3)
    for _ in range(10):  # grid points
        idx = [int(rng.integers(n)) for n in shape]
        point = [lo + i * (hi - lo) / (n - 1)
                 for lo, hi, n, i in zip(low, high, shape, idx, strict=True)]
        flat = np.ravel_multi_index(idx, shape)
        np.testing.assert_allclose(_q(oracle, point), oracle.q[flat], atol=1e-12)
    for state in rng.uniform(low, high, size=(30, 4)):  # multilinear => exact
        np.testing.assert_allclose(_q(oracle, state), _quadrilinear(state) + np.arange(3),
                                   atol=1e-12)
    outside = np.array([3.0, -1.0, 0.2, 9.0])
    clamped = np.clip(outside, low, high)
    np.testing.assert_allclose(_q(oracle, outside), _quadrilinear(clamped) + np.arange(3),
                               atol=1e-12)


def test_greedy_takes_lowest_index_on_ties():
    oracle = Oracle(np.zeros(1), np.ones(1), np.array([2], np.int64),
                    np.array([[1.0, 3.0, 3.0], [0.0, 0.0, 0.0]]))
    buf = np.empty(3)
    assert oracle_greedy(oracle, np.array([0.0]), buf) == 1
    assert oracle_greedy(oracle, np.array([1.0]), buf) == 0


_PURE_SCRIPT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from tamerbench.oracles import Oracle, build_oracle, oracle_q
    rng = np.random.default_rng(3)
    toy = Oracle(np.array([-1.0, 0.0, -0.5, -2.0]), np.array([1.0, 3.0, 0.5, 2.0]),
                 np.array([2, 4, 3, 5], np.int64), rng.normal(size=(120, 2)))
    out = np.empty(2)
    values = []
    for state in rng.uniform(-3, 3, size=(25, 4)):
        oracle_q(toy, state, out)
        values.append(out.tolist())
    mc, mc_meta = build_oracle("mountain_car", "rl-library", shape=(15, 13), max_sweeps=15,
                               episodes=3)
    cp, cp_meta = build_oracle("cart_pole", "rl-library", shape=(3, 3, 4, 4), max_sweeps=5,
                               episodes=3)
    json.dump(dict(toy=values, mc=mc.q.tolist(), cp=cp.q.tolist(), mc_greedy=mc_meta["greedy"],
                   cp_greedy=cp_meta["greedy"]), sys.stdout)
    """
)


def _run_script(disable_jit: bool) -> dict:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable_jit else "0")
    proc = subprocess.run([sys.executable, "-c", _PURE_SCRIPT], env=env, capture_output=True,
                          text=True, check=True, timeout=600)
    return json.loads(proc.stdout)


def test_compiled_equals_pure_python():
    compiled, pure = _run_script(False), _run_script(True)
    np.testing.assert_allclose(compiled["toy"], pure["toy"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled["mc"], pure["mc"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(compiled["cp"], pure["cp"], rtol=0, atol=1e-12)
    assert compiled["mc_greedy"] == pure["mc_greedy"]
    assert compiled["cp_greedy"] == pure["cp_greedy"]


def test_save_load_round_trip(tmp_path):
    oracle, meta = build_oracle("mountain_car", "gym", shape=(31, 31), episodes=5)
    save_oracle(tmp_path / "mountain_car-gym", oracle, meta)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mountain_car-gym.json",
                                                          "mountain_car-gym.npz"]
    loaded, loaded_meta = load_oracle("mountain_car", "gym", tmp_path)
    assert loaded.q.dtype == np.float64 and loaded.shape.dtype == np.int64
    np.testing.assert_array_equal(loaded.q, oracle.q)  # q was already float32-rounded
    assert loaded_meta == json.loads(json.dumps(meta))
    assert check_oracle("mountain_car", "gym", tmp_path)["ok"]


def test_mountain_car_values_are_steps_to_goal():
    oracle, meta = build_oracle("mountain_car", "rl-library", shape=(101, 101), episodes=5)
    assert meta["discount"] == 1.0 and meta["bellman_residual"] < 1e-5
    buf = np.empty(3)
    at_goal = _q(oracle, [0.49, 0.05])
    np.testing.assert_allclose(at_goal, 0.0)  # every action reaches the goal: reward 0
    assert oracle_greedy(oracle, np.array([-0.5, 0.02]), buf) == 2  # push with the velocity
    assert np.all(_q(oracle, [-0.5, 0.0]) < -50)


# --------------------------------------------------------------------------- committed artifacts


@pytest.fixture(scope="module")
def fresh_checks():
    """check_oracle for all four committed oracles, and how long that took."""
    start = time.perf_counter()
    results = {pair: check_oracle(*pair, ORACLE_DIR) for pair in PAIRS}
    return results, time.perf_counter() - start


@pytest.mark.parametrize(("task", "variant"), PAIRS)
def test_artifact_shape_and_metadata(task, variant):
    oracle, meta = load_oracle(task, variant, ORACLE_DIR)
    shape, n_actions = GRIDS[task]
    assert tuple(oracle.shape) == shape
    assert oracle.q.shape == (int(np.prod(shape)), n_actions) and oracle.q.dtype == np.float64
    assert oracle.low.shape == oracle.high.shape == (len(shape),)
    assert np.all(np.isfinite(oracle.q))
    assert (ORACLE_DIR / f"{task}-{variant}.npz").stat().st_size <= 5_000_000
    for key in ("task", "variant", "method", "grid", "discount", "iterations",
                "bellman_residual", "build_seconds", "package_version", "greedy"):
        assert key in meta, key
    assert meta["grid"]["shape"] == list(shape)
    assert meta["discount"] == (1.0 if task == "mountain_car" else 0.99)
    greedy = meta["greedy"]
    assert greedy["episodes"] >= 100 and greedy["episodes"] == EVAL_EPISODES
    for key in ("seed", "max_steps", "mean_steps", "mean_return", "cap_fraction"):
        assert key in greedy, key


def test_check_passes_for_all_four_in_under_a_minute(fresh_checks):
    results, seconds = fresh_checks
    for pair, res in results.items():
        assert res["ok"], (pair, res["reason"])
        assert res["measured"] == res["recorded"]  # same seed, same stored table
    print(f"oracle check of all four: {seconds:.2f} s")
    assert seconds < 60


def test_targets_from_a_fresh_check(fresh_checks):
    results, _ = fresh_checks
    assert results[("mountain_car", "rl-library")]["measured"]["mean_steps"] <= 95
    assert results[("mountain_car", "gym")]["measured"]["cap_fraction"] == 0.0
    for variant in VARIANTS:
        assert results[("cart_pole", variant)]["measured"]["cap_fraction"] >= 0.99


@pytest.mark.parametrize("variant", VARIANTS)
def test_cart_pole_values_are_action_values(variant):
    oracle, _ = load_oracle("cart_pole", variant, ORACLE_DIR)
    upright = _q(oracle, [0.0, 0.0, 0.0, 0.0])
    assert 90 < upright.max() <= 100.0 + 1e-6  # about 1 / (1 - 0.99) while balancing
    np.testing.assert_allclose(upright[0], upright[1], atol=1e-2)  # symmetric (up to VI tol)
    falling_right = _q(oracle, [0.0, 0.0, 0.1, 0.5])
    falling_left = _q(oracle, [0.0, 0.0, -0.1, -0.5])
    assert falling_right[1] - falling_right[0] > 0.1  # push right under a right-falling pole
    np.testing.assert_allclose(falling_right, falling_left[::-1], atol=1e-2)
    assert _q(oracle, [0.0, 0.0, 0.18, 1.5]).max() < 5  # past saving: failure is imminent


def test_check_fails_when_worse_than_recorded(tmp_path):
    for suffix in (".npz", ".json"):
        shutil.copy(ORACLE_DIR / f"mountain_car-gym{suffix}", tmp_path)
    meta_path = tmp_path / "mountain_car-gym.json"
    meta = json.loads(meta_path.read_text())
    meta["greedy"]["mean_steps"] -= 1.0
    meta_path.write_text(json.dumps(meta))
    res = check_oracle("mountain_car", "gym", tmp_path)
    assert not res["ok"] and "mean steps" in res["reason"]
    args = argparse.Namespace(action="check", task="mountain_car", variant="gym", dir=tmp_path)
    assert cli_oracle(args) == 1
    missing = check_oracle("cart_pole", "gym", tmp_path)
    assert not missing["ok"] and "cannot load" in missing["reason"]


def test_cli_check_exit_zero(capsys):
    args = argparse.Namespace(action="check", task="mountain_car", variant="rl-library",
                              dir=str(ORACLE_DIR))
    assert cli_oracle(args) == 0
    assert capsys.readouterr().out.startswith("ok mountain_car/rl-library")


@pytest.mark.parametrize(
    ("task", "variant", "bad"),
    [("pendulum", None, "pendulum"), ("cart_pole", "atari", "atari"), (None, "nope", "nope")],
)
def test_cli_bad_input_names_the_value(task, variant, bad):
    for action in ("build", "check"):
        if action == "build" and task is None:
            continue
        args = argparse.Namespace(action=action, task=task, variant=variant, dir="oracles")
        with pytest.raises(UserError, match=bad):
            cli_oracle(args)


def test_cli_build_needs_a_task():
    args = argparse.Namespace(action="build", task=None, variant=None, dir="oracles")
    with pytest.raises(UserError, match="needs a task"):
        cli_oracle(args)


def test_main_exit_code_on_bad_task():
    from tamerbench.cli import main

    assert main(["oracle", "check", "pendulum"]) == 2
