"""Tests of tamerbench.tasks: gymnasium identity, variant facts, caps, pure-Python path."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numba
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

from tamerbench.base.gym_ids import SIMULATOR_IDS
from tamerbench.spec import VARIANT_DEFAULTS
from tamerbench.tasks import (
    TASK_CODES,
    VARIANT_CODES,
    env_reset,
    env_step,
    task_info,
)
from tamerbench.tasks.cart_pole import THETA_THRESHOLD, cp_reset, cp_step
from tamerbench.tasks.mountain_car import mc_step

GYM = VARIANT_CODES["gym"]
RLLIB = VARIANT_CODES["rl-library"]
MC = TASK_CODES["mountain_car"]
CP = TASK_CODES["cart_pole"]
REFERENCE_IDS = {"mountain_car": "MountainCar-v0", "cart_pole": "CartPole-v1"}
N_SEEDS = 20
N_STEPS = 1000


# ---------------------------------------------------------------- policies


def random_policy(task: str):
    n = task_info(task).n_actions
    return lambda obs, rng: int(rng.integers(n))


def controller_policy(task: str):
    """A mostly good policy, so that goals (MC) and truncations (CP) happen too."""
    def mc(obs, rng):
        return int(rng.integers(3)) if rng.random() < 0.1 else (2 if obs[1] >= 0 else 0)

    def cp(obs, rng):
        if rng.random() < 0.05:
            return int(rng.integers(2))
        return int(obs[2] + 0.5 * obs[3] + 0.05 * obs[0] + 0.1 * obs[1] > 0)

    return mc if task == "mountain_car" else cp


# ---------------------------------------------------------------- lockstep comparison


class KernelEnv:
    """The compiled kernels driven the way the engine loop drives them (cap applied here)."""

    def __init__(self, task: str, variant: str):
        self.task, self.variant = TASK_CODES[task], VARIANT_CODES[variant]
        defaults = VARIANT_DEFAULTS[(task, variant)]
        self.cap, self.cap_terminal = defaults["max_steps"], defaults["cap_terminal"]
        self.state = np.zeros(task_info(task).obs_dim)
        self.rng = None

    def reset(self, seed=None):
        if seed is not None:
            self.rng, _ = seeding.np_random(seed)
        env_reset(self.task, self.variant, self.state, self.rng)
        self.steps = 0
        return self.state.astype(np.float32), {}

    def step(self, action):
        reward, terminated = env_step(self.task, self.variant, self.state, action, self.rng)
        self.steps += 1
        capped = self.steps >= self.cap
        terminated = terminated or (capped and self.cap_terminal)
        truncated = capped and not self.cap_terminal
        return self.state.astype(np.float32), reward, terminated, truncated, {}


def same_obs(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype == np.float32 and a.shape == b.shape and a.tobytes() == b.tobytes()


def lockstep(ours, ref, policy, state64=None) -> dict[str, int]:
    """Step both envs with the same actions; assert every output is identical.

    Each seed block starts with reset(seed); episode ends inside a block reset without a seed.
    Returns how many episodes ended by termination and by truncation.
    """
    act_rng = np.random.default_rng(2012)
    ends = {"terminated": 0, "truncated": 0}
    for seed in range(N_SEEDS):
        obs, ref_obs = ours.reset(seed=seed)[0], ref.reset(seed=seed)[0]
        assert same_obs(obs, ref_obs), seed
        for t in range(N_STEPS):
            action = policy(ref_obs, act_rng)
            obs, r, term, trunc, _ = ours.step(action)
            ref_obs, ref_r, ref_term, ref_trunc, _ = ref.step(action)
            assert same_obs(obs, ref_obs), (seed, t)
            assert (r, bool(term), bool(trunc)) == (ref_r, ref_term, ref_trunc), (seed, t)
            if state64 is not None:
                assert state64().tobytes() == np.asarray(ref.unwrapped.state, float).tobytes()
            if term or trunc:
                ends["terminated" if term else "truncated"] += 1
                obs, ref_obs = ours.reset()[0], ref.reset()[0]
                assert same_obs(obs, ref_obs), (seed, t)
    return ends


def _add(total: dict[str, int], part: dict[str, int]) -> None:
    for key, value in part.items():
        total[key] += value


@pytest.mark.parametrize("task", ["mountain_car", "cart_pole"])
def test_gym_variant_make_matches_gymnasium(task):
    ends = {"terminated": 0, "truncated": 0}
    for make_policy in (random_policy, controller_policy):
        ours = gymnasium.make(SIMULATOR_IDS[(task, "gym")])
        ref = gymnasium.make(REFERENCE_IDS[task])
        _add(ends, lockstep(ours, ref, make_policy(task), state64=ours.unwrapped._state.copy))
    assert ends["terminated"] > 0 and ends["truncated"] > 0, ends


@pytest.mark.parametrize("task", ["mountain_car", "cart_pole"])
def test_gym_variant_kernels_match_gymnasium(task):
    ends = {"terminated": 0, "truncated": 0}
    for make_policy in (random_policy, controller_policy):
        ours = KernelEnv(task, "gym")
        ref = gymnasium.make(REFERENCE_IDS[task])
        _add(ends, lockstep(ours, ref, make_policy(task), state64=ours.state.copy))
    assert ends["terminated"] > 0 and ends["truncated"] > 0, ends


def test_gym_variant_time_limits_like_gymnasium():
    for task, cap in (("mountain_car", 200), ("cart_pole", 500)):
        env = gymnasium.make(SIMULATOR_IDS[(task, "gym")]).unwrapped
        assert (env.max_steps, env.cap_terminal) == (cap, False)
        assert gymnasium.spec(REFERENCE_IDS[task]).max_episode_steps == cap


# ---------------------------------------------------------------- gymnasium API


@pytest.mark.parametrize("env_id", sorted(SIMULATOR_IDS.values()))
def test_check_env(env_id):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gymnasium.make(env_id).unwrapped)
    messages = [str(w.message) for w in caught]
    # CartPole's velocities are unbounded, as in gymnasium's own CartPole space.
    allowed = ("minimum value is -infinity", "maximum value is infinity")
    expected = "CartPole" in env_id  # and nothing at all for mountain car
    unexpected = [m for m in messages if not (expected and any(a in m for a in allowed))]
    assert unexpected == []


def test_registration_is_idempotent():
    from tamerbench.base.gym_ids import register_envs

    register_envs()
    register_envs()
    for env_id in SIMULATOR_IDS.values():
        assert env_id in gymnasium.registry
        assert gymnasium.spec(env_id).max_episode_steps is None  # the env owns its cap


@pytest.mark.parametrize("env_id", sorted(SIMULATOR_IDS.values()))
def test_same_seed_same_rollout_other_seed_differs(env_id):
    def rollout(seed):
        env = gymnasium.make(env_id)
        obs = [env.reset(seed=seed)[0]]
        act_rng = np.random.default_rng(0)
        for _ in range(30):
            step = env.step(int(act_rng.integers(env.action_space.n)))
            obs.append(step[0])
            if step[2] or step[3]:
                obs.append(env.reset()[0])
        return np.array(obs)

    assert rollout(3).tobytes() == rollout(3).tobytes()
    assert rollout(3).tobytes() != rollout(4).tobytes()


@pytest.mark.parametrize(("task", "variant"), sorted(SIMULATOR_IDS))
def test_default_caps_follow_variant_defaults(task, variant):
    env = gymnasium.make(SIMULATOR_IDS[(task, variant)]).unwrapped
    defaults = VARIANT_DEFAULTS[(task, variant)]
    assert (env.max_steps, env.cap_terminal) == (defaults["max_steps"], defaults["cap_terminal"])


@pytest.mark.parametrize("variant", ["rl-library", "gym"])
def test_mountain_car_cap_is_applied_by_env(variant):
    env = gymnasium.make(SIMULATOR_IDS[("mountain_car", variant)])
    env.reset(seed=0)
    cap = env.unwrapped.max_steps
    for t in range(1, cap + 1):  # "no push" never reaches the goal
        _, reward, term, trunc, _ = env.step(1)
        assert reward == -1.0
        assert (term, trunc) == ((False, False) if t < cap else (variant == "rl-library",
                                                                 variant == "gym"))


@pytest.mark.parametrize("cap_terminal", [True, False])
def test_cap_override(cap_terminal):
    env = gymnasium.make("tamerbench/CartPole-rllib-v0", max_steps=3, cap_terminal=cap_terminal)
    env.reset(seed=1)
    flags = [env.step(0)[2:4] for _ in range(3)]
    assert flags[:2] == [(False, False), (False, False)]
    assert flags[2] == (cap_terminal, not cap_terminal)


def test_invalid_arguments():
    with pytest.raises(ValueError, match="variant"):
        gymnasium.make("tamerbench/MountainCar-rllib-v0", variant="nope")
    env = gymnasium.make("tamerbench/MountainCar-rllib-v0").unwrapped
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(3)


# ---------------------------------------------------------------- task info


def test_task_info():
    mc, cp = task_info("mountain_car"), task_info("cart_pole")
    assert (mc.obs_dim, mc.n_actions, cp.obs_dim, cp.n_actions) == (2, 3, 4, 2)
    assert mc.low.tolist() == [-1.2, -0.07] and mc.high.tolist() == [0.6, 0.07]
    assert cp.high.tolist() == [2.4, 3.0, THETA_THRESHOLD, 3.5]
    assert cp.low.dtype == np.float64 and np.array_equal(cp.low, -cp.high)
    mc.low[0] = 99.0
    assert task_info("mountain_car").low[0] == -1.2
    with pytest.raises(ValueError, match="unknown task"):
        task_info("acrobot")


# ---------------------------------------------------------------- rl-library facts


def test_mc_rllib_start_distribution():
    rng, state = np.random.default_rng(0), np.zeros(2)
    starts = []
    for _ in range(5000):
        env_reset(MC, RLLIB, state, rng)
        assert state[1] == 0.0
        starts.append(state[0])
    starts = np.array(starts)
    assert starts.min() >= -0.7 and starts.max() < -0.3
    assert starts.min() < -0.69 and starts.max() > -0.31


def test_mc_rllib_goal_step_reward_zero_and_velocity_not_required():
    state = np.array([0.49, 0.07])
    assert env_step(MC, RLLIB, state, 2, np.random.default_rng(0)) == (0.0, True)
    # Past the goal line but moving left: rl-library ends, gym does not; same physics.
    rllib, gym = np.array([0.55, -0.01]), np.array([0.55, -0.01])
    assert mc_step(rllib, 1, False) == (0.0, True)
    assert mc_step(gym, 1, True) == (-1.0, False)
    assert rllib.tobytes() == gym.tobytes() and rllib[1] < 0


def test_mc_rllib_pump_episode_rewards():
    rng, state = np.random.default_rng(5), np.zeros(2)
    env_reset(MC, RLLIB, state, rng)
    rewards = []
    for _ in range(500):
        reward, terminated = env_step(MC, RLLIB, state, 2 if state[1] >= 0 else 0, rng)
        rewards.append(reward)
        if terminated:
            break
    assert terminated and state[0] >= 0.5
    assert rewards[-1] == 0.0 and set(rewards[:-1]) == {-1.0}


def test_mc_left_wall_stops_car():
    state = np.array([-1.19, -0.07])
    for variant in (RLLIB, GYM):
        s = state.copy()
        env_step(MC, variant, s, 0, np.random.default_rng(0))
        assert s.tolist() == [-1.2, 0.0]


def test_cp_rllib_start_distribution():
    rng, state = np.random.default_rng(0), np.zeros(4)
    starts = []
    for _ in range(5000):
        env_reset(CP, RLLIB, state, rng)
        starts.append(state.copy())
    half = np.array([0.5, 0.5, 1 / 16, 1 / 16])
    starts = np.array(starts)
    assert (starts >= -half).all() and (starts < half).all()
    assert (starts.min(axis=0) < -0.98 * half).all() and (starts.max(axis=0) > 0.98 * half).all()


def test_cp_rllib_rewards():
    rng = np.random.default_rng(0)
    upright = np.zeros(4)
    assert env_step(CP, RLLIB, upright, 1, rng) == (1.0, False)
    falling = np.array([0.0, 0.0, 0.2, 2.0])
    assert env_step(CP, RLLIB, falling, 1, rng) == (-1.0, True)
    falling = np.array([0.0, 0.0, 0.2, 2.0])
    assert env_step(CP, GYM, falling, 1, rng) == (1.0, True)
    off_track = np.array([2.399, 1.0, 0.0, 0.0])
    assert env_step(CP, RLLIB, off_track, 1, rng) == (-1.0, True)


def _cp_trajectory(gym: bool, noise: float, seed: int = 7) -> np.ndarray:
    rng, state = np.random.default_rng(seed), np.zeros(4)
    cp_reset(state, False, rng)
    out = [state.copy()]
    for t in range(40):
        cp_step(state, t % 2, gym, noise, rng)
        out.append(state.copy())
    return np.array(out)


def test_cp_force_noise():
    noisy, quiet = _cp_trajectory(False, 1.0), _cp_trajectory(False, 0.0)
    assert np.abs(noisy - quiet).max() > 1e-3
    assert noisy.tobytes() == _cp_trajectory(False, 1.0).tobytes()
    # Without noise, rl-library physics are gym's physics bit for bit.
    assert quiet.tobytes() == _cp_trajectory(True, 1.0).tobytes()


@pytest.mark.parametrize("noise", [1.0, 0.5, 0.0])
def test_cp_force_noise_formula(noise):
    # From rest upright, x_dot after one step is linear in the force: recover the force.
    u = np.random.default_rng(3).random()
    state = np.zeros(4)
    cp_step(state, 1, False, noise, np.random.default_rng(3))
    xacc_per_newton = (1 + 0.05 / (1.1 * 0.5 * (4 / 3 - 0.1 / 1.1))) / 1.1
    force = state[1] / (0.02 * xacc_per_newton)
    assert force == pytest.approx(10 + 10 * 2 * (u - 0.5) * noise, rel=1e-12)


def test_cp_env_force_noise_parameter():
    def first_obs(noise):
        env = gymnasium.make("tamerbench/CartPole-rllib-v0", force_noise=noise)
        env.reset(seed=0)
        return env.step(1)[0]

    assert first_obs(0.0).tobytes() != first_obs(1.0).tobytes()


def test_cp_gym_reward_zero_after_termination_like_gymnasium():
    ours = gymnasium.make("tamerbench/CartPole-gym-v0").unwrapped
    ref = gymnasium.make("CartPole-v1").unwrapped
    ours.reset(seed=0), ref.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(40):
            a, b = ours.step(1), ref.step(1)
            assert a[0].tobytes() == b[0].tobytes() and a[1:] == b[1:]


# ---------------------------------------------------------------- pure-Python path


def short_rollout() -> list[str]:
    """Rewards, flags and states (as float hex) of all four variants, 300 steps each."""
    out = []
    for task in TASK_CODES.values():
        for variant in VARIANT_CODES.values():
            rng = np.random.default_rng(100 + 10 * task + variant)
            n_actions = 3 if task == MC else 2
            state = np.zeros(2 if task == MC else 4)
            env_reset(task, variant, state, rng)
            for _ in range(300):
                reward, terminated = env_step(task, variant, state, int(rng.integers(n_actions)),
                                              rng)
                out += [float(reward).hex(), str(bool(terminated))]
                out += [float(v).hex() for v in state]
                if terminated:
                    env_reset(task, variant, state, rng)
    return out


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="needs the compiled kernels in-process")
def test_pure_python_path_matches_compiled():
    assert hasattr(env_step, "py_func")  # compiled in this process
    code = (
        "import json, sys, numba; sys.path.insert(0, sys.argv[1]); "
        "assert numba.config.DISABLE_JIT; import test_tasks as t; "
        "assert not hasattr(t.env_step, 'py_func'); print(json.dumps(t.short_rollout()))"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    done = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent)], env=env,
                          capture_output=True, text=True, check=True, timeout=120)
    assert json.loads(done.stdout.strip().splitlines()[-1]) == short_rollout()
