"""Oracle Q-functions: near-optimal action values on a uniform grid, built by value iteration.

An *oracle* is a table of Q(s, a) on a uniform grid over the state box, read by multilinear
interpolation (:func:`oracle_q`); states outside the box are clamped to it. The simulated
trainers derive their judgement from it (e.g. the advantage Q(s, a) - V(s)), so the values
are genuine action values of the task under the recorded discount, not just a policy:

    Q(s, a) = E[ r(s, a, s') + gamma * V(s') ],  V(s) = max_a Q(s, a),  V = 0 after termination.

``r`` is the variant's own reward (docs/engine.md §Tasks). The step cap is ignored while
building (infinite horizon; episodic for mountain car, discounted for cart pole). Value
iteration runs over the exact dynamics of :mod:`tamerbench.tasks`: every (grid point,
action) is stepped once (cart pole ``rl-library``: at the nodes of a Gauss-Legendre rule
for the uniform force noise, so that Q is the expectation over the noise), its successor's
interpolation cell and weights are stored, and then Gauss-Seidel sweeps update V in place
until the largest change falls below a tolerance.

Artifacts (``oracles/<task>-<variant>.npz`` + ``.json``): the npz holds ``low``, ``high``,
``shape`` and ``q`` (float32, converted to float64 on load); the JSON holds the method,
grid, discount, iterations, Bellman residual, build time, package version and the greedy
policy's measured episode statistics (:func:`evaluate_greedy`), which
``tamerbench oracle check`` re-measures with the same seed.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from tamerbench.base.atomic import atomic_write
from tamerbench.base.errors import UserError
from tamerbench.base.jit import kernel
from tamerbench.spec import TASKS, VARIANT_DEFAULTS, VARIANTS
from tamerbench.tasks import TASK_CODES, VARIANT_CODES, env_reset, env_step, task_info
from tamerbench.tasks.cart_pole import (
    CP_FORCE_NOISE,
    FORCE_MAG,
    THETA_THRESHOLD,
    X_THRESHOLD,
    cp_failed,
    cp_physics,
)
from tamerbench.tasks.mountain_car import MAX_POSITION, MAX_SPEED, MIN_POSITION, mc_step


class Oracle(NamedTuple):
    """Q(s, a) on a uniform grid (see the module docstring).

    Attributes:
        low: (dim,) float64 lower corner of the grid box.
        high: (dim,) float64 upper corner of the grid box.
        shape: (dim,) int64 points per dimension, both ends included (each >= 2).
        q: (prod(shape), n_actions) float64; row index in C order (first dim outermost).
    """

    low: np.ndarray
    high: np.ndarray
    shape: np.ndarray
    q: np.ndarray


#: Where the artifacts live: ``$TAMERBENCH_ORACLES``, else the repository's ``oracles/``.
ORACLE_DIR = Path(os.environ.get("TAMERBENCH_ORACLES",
                                 Path(__file__).resolve().parents[1] / "oracles"))
EVAL_EPISODES = 10_000
"""Episodes of the greedy evaluation recorded in the metadata and re-run by the check."""
EVAL_SEED = 20120604
"""Root seed of the greedy evaluation (one Generator from ``SeedSequence(EVAL_SEED)``)."""
STEPS_TOLERANCE = 0.5
"""How much worse (mean steps or mean return) a check may measure before it fails."""

_DEFAULTS: dict[str, dict[str, Any]] = {
    # 601 x 601 over the whole state box; undiscounted shortest path to the goal.
    "mountain_car": dict(
        shape=(601, 601), low=(MIN_POSITION, -MAX_SPEED), high=(MAX_POSITION, MAX_SPEED),
        gamma=1.0, tol=1e-6, max_sweeps=5000,
    ),
    # x and theta span the failure limits; the velocity ranges cover the balancing region.
    "cart_pole": dict(
        shape=(17, 21, 37, 37), low=(-X_THRESHOLD, -2.5, -THETA_THRESHOLD, -3.0),
        high=(X_THRESHOLD, 2.5, THETA_THRESHOLD, 3.0), gamma=0.99, tol=1e-4, max_sweeps=3000,
    ),
}
_QUADRATURE_NODES = 3
"""Gauss-Legendre nodes for the expectation over cart pole's uniform force noise."""


# --------------------------------------------------------------------------- interpolation


@kernel
def oracle_q(oracle: Oracle, state: np.ndarray, out: np.ndarray) -> None:
    """Write every action's interpolated Q at ``state`` into ``out`` (length n_actions).

    Multilinear interpolation over the 2**dim corners of the grid cell holding ``state``;
    each coordinate is first clamped to [low, high]. Exact on grid points. No allocation.
    """
    low, high, shape, q = oracle.low, oracle.high, oracle.shape, oracle.q
    dim = low.shape[0]
    n_actions = q.shape[1]
    for a in range(n_actions):
        out[a] = 0.0
    for corner in range(1 << dim):
        weight = 1.0
        flat = 0
        for d in range(dim):
            n = shape[d]
            t = (state[d] - low[d]) / (high[d] - low[d]) * (n - 1)
            t = min(max(t, 0.0), n - 1.0)
            i = min(int(t), n - 2)
            f = t - i
            if (corner >> (dim - 1 - d)) & 1:
                flat = flat * n + i + 1
                weight *= f
            else:
                flat = flat * n + i
                weight *= 1.0 - f
        if weight != 0.0:
            for a in range(n_actions):
                out[a] += weight * q[flat, a]


@kernel
def oracle_greedy(oracle: Oracle, state: np.ndarray, out: np.ndarray) -> int:
    """The greedy action at ``state`` (lowest index on ties); ``out`` receives all Q values."""
    oracle_q(oracle, state, out)
    best = 0
    for a in range(1, out.shape[0]):
        if out[a] > out[best]:
            best = a
    return best


# --------------------------------------------------------------------------- grid helpers


@njit(cache=True)  # allocates; called from Python
def _strides(shape: np.ndarray) -> np.ndarray:
    """C-order strides (in rows) of a grid of ``shape``."""
    dim = shape.shape[0]
    strides = np.ones(dim, dtype=np.int64)
    for d in range(dim - 2, -1, -1):
        strides[d] = strides[d + 1] * shape[d + 1]
    return strides


@kernel
def _grid_point(
    low: np.ndarray, high: np.ndarray, shape: np.ndarray, flat: int, point: np.ndarray
) -> None:
    """Write the coordinates of grid row ``flat`` (C order) into ``point``."""
    rem = flat
    for d in range(low.shape[0] - 1, -1, -1):
        i = rem % shape[d]
        rem //= shape[d]
        point[d] = low[d] + i * (high[d] - low[d]) / (shape[d] - 1)


@kernel
def _locate(
    low: np.ndarray, high: np.ndarray, shape: np.ndarray, strides: np.ndarray,
    state: np.ndarray, frac: np.ndarray,
) -> int:
    """Row of the lower corner of ``state``'s (clamped) cell; fractions go to ``frac``."""
    base = 0
    for d in range(low.shape[0]):
        n = shape[d]
        t = (state[d] - low[d]) / (high[d] - low[d]) * (n - 1)
        t = min(max(t, 0.0), n - 1.0)
        i = min(int(t), n - 2)
        frac[d] = t - i
        base += i * strides[d]
    return base


class _Transitions(NamedTuple):
    """Successors of every (grid row n, action a, noise node k).

    ``base[n, a, k]`` is the successor's cell row and ``frac[n, a, k]`` its fractions;
    ``prob[n, a, k]`` is the node's probability, 0 when the successor is terminal;
    ``const[n, a]`` is the expected immediate reward.
    """

    base: np.ndarray
    frac: np.ndarray
    prob: np.ndarray
    const: np.ndarray


@njit(cache=True)  # allocates; called from Python
def _mc_transitions(
    low: np.ndarray, high: np.ndarray, shape: np.ndarray, gym: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic mountain-car successors of every grid point and action."""
    n_rows = 1
    for d in range(shape.shape[0]):
        n_rows *= shape[d]
    strides = _strides(shape)
    base = np.zeros((n_rows, 3, 1), dtype=np.int64)
    frac = np.zeros((n_rows, 3, 1, 2), dtype=np.float32)
    prob = np.zeros((n_rows, 3, 1))
    const = np.zeros((n_rows, 3))
    point = np.empty(2)
    state = np.empty(2)
    f = np.empty(2)
    for n in range(n_rows):
        _grid_point(low, high, shape, n, point)
        for a in range(3):
            state[:] = point
            reward, done = mc_step(state, a, gym)
            const[n, a] = reward
            if not done:
                prob[n, a, 0] = 1.0
                base[n, a, 0] = _locate(low, high, shape, strides, state, f)
                frac[n, a, 0, 0] = f[0]
                frac[n, a, 0, 1] = f[1]
    return base, frac, prob, const


@njit(cache=True)  # allocates; called from Python
def _cp_transitions(
    low: np.ndarray, high: np.ndarray, shape: np.ndarray, gym: bool, noise: float,
    nodes: np.ndarray, weights: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cart-pole successors at every noise node ``U = nodes[k]`` (probability ``weights[k]``).

    The force is cart_pole.cp_step's: ``+-10 + 10 * 2 * (U - 0.5) * noise`` (rl-library) or
    ``+-10`` (gym; use one node of weight 1).
    """
    n_rows = 1
    for d in range(shape.shape[0]):
        n_rows *= shape[d]
    strides = _strides(shape)
    n_nodes = nodes.shape[0]
    base = np.zeros((n_rows, 2, n_nodes), dtype=np.int64)
    frac = np.zeros((n_rows, 2, n_nodes, 4), dtype=np.float32)
    prob = np.zeros((n_rows, 2, n_nodes))
    const = np.zeros((n_rows, 2))
    point = np.empty(4)
    state = np.empty(4)
    f = np.empty(4)
    for n in range(n_rows):
        _grid_point(low, high, shape, n, point)
        for a in range(2):
            for k in range(n_nodes):
                force = FORCE_MAG if a == 1 else -FORCE_MAG
                if not gym:
                    force += FORCE_MAG * 2.0 * (nodes[k] - 0.5) * noise
                state[:] = point
                cp_physics(state, force)
                failed = cp_failed(state)
                reward = -1.0 if (failed and not gym) else 1.0
                const[n, a] += weights[k] * reward
                if not failed:
                    prob[n, a, k] = weights[k]
                    base[n, a, k] = _locate(low, high, shape, strides, state, f)
                    frac[n, a, k, :] = f
    return base, frac, prob, const


# --------------------------------------------------------------------------- value iteration


@njit(cache=True)  # allocates; called from Python
def _backup(
    tr: _Transitions, strides: np.ndarray, gamma: float, v: np.ndarray, n: int, a: int
) -> float:
    """Q(row n, a) = const + gamma * sum_k prob_k * V(successor_k), V interpolated."""
    dim = strides.shape[0]
    acc = tr.const[n, a]
    for k in range(tr.prob.shape[2]):
        p = tr.prob[n, a, k]
        if p == 0.0:
            continue
        b = tr.base[n, a, k]
        s = 0.0
        for corner in range(1 << dim):
            w = 1.0
            flat = b
            for d in range(dim):
                f = float(tr.frac[n, a, k, d])
                if (corner >> d) & 1:
                    w *= f
                    flat += strides[d]
                else:
                    w *= 1.0 - f
            s += w * v[flat]
        acc += gamma * p * s
    return acc


@njit(cache=True)  # allocates; called from Python
def _sweep(
    tr: _Transitions, strides: np.ndarray, gamma: float, v: np.ndarray, q: np.ndarray,
    in_place: bool,
) -> float:
    """One sweep of Bellman backups over all rows; returns max |max_a Q - V|.

    ``in_place`` (Gauss-Seidel) writes each new V at once; otherwise ``v`` is left alone and
    only ``q`` is refreshed (a Jacobi pass, which measures the Bellman residual).
    """
    n_rows, n_actions = q.shape
    residual = 0.0
    for n in range(n_rows):
        best = -np.inf
        for a in range(n_actions):
            value = _backup(tr, strides, gamma, v, n, a)
            q[n, a] = value
            best = max(best, value)
        residual = max(residual, abs(best - v[n]))
        if in_place:
            v[n] = best
    return residual


def _value_iteration(
    tr: _Transitions, shape: np.ndarray, gamma: float, tol: float, max_sweeps: int
) -> tuple[np.ndarray, int, float]:
    """Gauss-Seidel value iteration from V = 0; returns (Q, sweeps, Bellman residual)."""
    strides = _strides(shape)
    n_rows, n_actions = tr.const.shape
    v = np.zeros(n_rows)
    q = np.zeros((n_rows, n_actions))
    sweeps = 0
    while sweeps < max_sweeps:
        sweeps += 1
        if _sweep(tr, strides, gamma, v, q, True) < tol:
            break
    residual = _sweep(tr, strides, gamma, v, q, False)
    return q, sweeps, float(residual)


# --------------------------------------------------------------------------- evaluation


@njit(cache=True)  # allocates; called from Python
def _greedy_rollouts(
    task: int, variant: int, oracle: Oracle, n_episodes: int, max_steps: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the greedy policy for ``n_episodes``; returns (steps, returns, reached_cap)."""
    state = np.empty(oracle.low.shape[0])
    buf = np.empty(oracle.q.shape[1])
    steps = np.zeros(n_episodes, dtype=np.int64)
    returns = np.zeros(n_episodes)
    capped = np.zeros(n_episodes, dtype=np.bool_)
    for e in range(n_episodes):
        env_reset(task, variant, state, rng)
        done = False
        t = 0
        total = 0.0
        while t < max_steps and not done:
            action = oracle_greedy(oracle, state, buf)
            reward, done = env_step(task, variant, state, action, rng)
            total += reward
            t += 1
        steps[e] = t
        returns[e] = total
        capped[e] = not done
    return steps, returns, capped


def evaluate_greedy(
    task: str, variant: str, oracle: Oracle, episodes: int = EVAL_EPISODES,
    seed: int = EVAL_SEED,
) -> dict[str, Any]:
    """Measure the greedy policy of ``oracle`` on (task, variant), episodes capped as default.

    One Generator from ``SeedSequence(seed)`` drives all episodes in turn (the environment's
    start states and, for cart pole rl-library, its force noise). Returns a dict with
    ``episodes, seed, max_steps, mean_steps, mean_return, cap_fraction`` (the fraction of
    episodes that reached the step cap without terminating: success for cart pole, failure
    for mountain car).
    """
    max_steps = int(VARIANT_DEFAULTS[(task, variant)]["max_steps"])
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    steps, returns, capped = _greedy_rollouts(
        TASK_CODES[task], VARIANT_CODES[variant], oracle, episodes, max_steps, rng
    )
    return dict(
        episodes=int(episodes), seed=int(seed), max_steps=max_steps,
        mean_steps=float(steps.mean()), mean_return=float(returns.mean()),
        cap_fraction=float(capped.mean()),
    )


# --------------------------------------------------------------------------- build


def _gauss_legendre_unit(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the n-point Gauss-Legendre rule for U ~ U[0, 1)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def _transitions(
    task: str, variant: str, low: np.ndarray, high: np.ndarray, shape: np.ndarray
) -> tuple[_Transitions, str]:
    """Successor table of (task, variant) on the grid, and a description of the method."""
    gym = variant == "gym"
    if task == "mountain_car":
        return _Transitions(*_mc_transitions(low, high, shape, gym)), "deterministic dynamics"
    if gym:
        nodes, weights = np.array([0.5]), np.array([1.0])
        how = "deterministic dynamics"
    else:
        nodes, weights = _gauss_legendre_unit(_QUADRATURE_NODES)
        how = (f"expectation over the uniform force noise of +-{FORCE_MAG * CP_FORCE_NOISE:g} N "
               f"by {_QUADRATURE_NODES}-point Gauss-Legendre quadrature")
    tr = _cp_transitions(low, high, shape, gym, CP_FORCE_NOISE, nodes, weights)
    return _Transitions(*tr), how


def build_oracle(
    task: str, variant: str, shape: tuple[int, ...] | None = None,
    low: tuple[float, ...] | None = None, high: tuple[float, ...] | None = None,
    gamma: float | None = None, tol: float | None = None, max_sweeps: int | None = None,
    episodes: int = EVAL_EPISODES, seed: int = EVAL_SEED,
) -> tuple[Oracle, dict[str, Any]]:
    """Compute the oracle of (task, variant) by value iteration; returns (oracle, metadata).

    Unset arguments take the task's defaults (``_DEFAULTS``). The returned q is rounded to
    float32 (as stored), and the greedy evaluation in the metadata is measured on it.
    """
    _check_names(task, variant)
    cfg = dict(_DEFAULTS[task])
    for key, value in dict(shape=shape, low=low, high=high, gamma=gamma, tol=tol,
                           max_sweeps=max_sweeps).items():
        if value is not None:
            cfg[key] = value
    grid_shape = np.array(cfg["shape"], dtype=np.int64)
    grid_low = np.array(cfg["low"], dtype=np.float64)
    grid_high = np.array(cfg["high"], dtype=np.float64)
    if grid_shape.size != task_info(task).obs_dim or np.any(grid_shape < 2):
        raise UserError(f"oracle: grid shape {tuple(grid_shape)} does not fit task {task}")
    start = time.perf_counter()
    tr, how = _transitions(task, variant, grid_low, grid_high, grid_shape)
    q, sweeps, residual = _value_iteration(
        tr, grid_shape, float(cfg["gamma"]), float(cfg["tol"]), int(cfg["max_sweeps"])
    )
    seconds = time.perf_counter() - start
    oracle = Oracle(grid_low, grid_high, grid_shape, q.astype(np.float32).astype(np.float64))
    meta = _metadata(task, variant, oracle, cfg, how, sweeps, residual, seconds)
    meta["greedy"] = evaluate_greedy(task, variant, oracle, episodes, seed)
    return oracle, meta


def _metadata(
    task: str, variant: str, oracle: Oracle, cfg: dict[str, Any], how: str, sweeps: int,
    residual: float, seconds: float,
) -> dict[str, Any]:
    """The JSON metadata of a freshly built oracle (without the greedy evaluation)."""
    from tamerbench import __version__

    return dict(
        task=task, variant=variant,
        method=(f"Gauss-Seidel value iteration over the exact dynamics ({how}) on a uniform "
                "grid with multilinear interpolation; V = 0 after termination; step cap "
                "ignored"),
        reward="the variant's own reward",
        grid=dict(shape=[int(s) for s in oracle.shape], low=oracle.low.tolist(),
                  high=oracle.high.tolist()),
        n_actions=int(oracle.q.shape[1]), discount=float(cfg["gamma"]),
        iterations=int(sweeps), tolerance=float(cfg["tol"]), bellman_residual=residual,
        build_seconds=round(seconds, 2), package_version=__version__,
    )


# --------------------------------------------------------------------------- files


def _stem(task: str, variant: str, directory: str | os.PathLike[str]) -> Path:
    """Path stem of the artifact pair of (task, variant) in ``directory``."""
    return Path(directory) / f"{task}-{variant}"


def save_oracle(
    path_stem: str | os.PathLike[str], oracle: Oracle, meta: dict[str, Any]
) -> None:
    """Write ``<stem>.npz`` (q as float32, compressed) and ``<stem>.json``, each atomically."""
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    arrays = dict(low=oracle.low, high=oracle.high, shape=oracle.shape,
                  q=oracle.q.astype(np.float32))
    atomic_write(stem.with_suffix(".npz"), lambda fh: np.savez_compressed(fh, **arrays))
    text = json.dumps(meta, indent=2, sort_keys=True) + "\n"
    atomic_write(stem.with_suffix(".json"), lambda fh: fh.write(text.encode()))


def load_oracle(
    task: str, variant: str, directory: str | os.PathLike[str] = ORACLE_DIR
) -> tuple[Oracle, dict[str, Any]]:
    """Load the oracle of (task, variant) from ``directory``; q comes back as float64.

    Raises:
        UserError: If the task or variant is unknown.
        FileNotFoundError: If the artifact files are missing.
    """
    _check_names(task, variant)
    stem = _stem(task, variant, directory)
    npz = stem.with_suffix(".npz")
    st = npz.stat()
    oracle = _read_npz(str(npz.resolve()), st.st_mtime_ns, st.st_size)
    meta = json.loads(stem.with_suffix(".json").read_text())
    return oracle, meta


@functools.lru_cache(maxsize=8)
def _read_npz(path: str, mtime_ns: int, size: int) -> Oracle:
    """The arrays of an oracle file, read once per process and file version.

    Decompressing a 3 MB table took longer than a short run; the arrays are shared by
    every run of the process and are never written to.
    """
    with np.load(path) as data:
        return Oracle(
            np.ascontiguousarray(data["low"], dtype=np.float64),
            np.ascontiguousarray(data["high"], dtype=np.float64),
            np.ascontiguousarray(data["shape"], dtype=np.int64),
            np.ascontiguousarray(data["q"], dtype=np.float64),
        )


_README_HEAD = """# Oracle Q-functions

Near-optimal action values Q(s, a) of every (task, variant), on a uniform grid read by
multilinear interpolation (`tamerbench.oracles.oracle_q`). Simulated trainers derive their
judgement from them. Each oracle is a pair of files:

- `<task>-<variant>.npz`: `low`, `high`, `shape` and `q` (float32, rows in C order over the
  grid, one column per action), compressed;
- `<task>-<variant>.json`: method, grid, discount, sweeps, Bellman residual, build time,
  package version, and the greedy policy's measured episode statistics (`greedy`: episodes,
  seed, step cap, mean steps, mean return, fraction of episodes reaching the cap).

Rebuild with `tamerbench oracle build TASK [--variant V]` (this table is regenerated);
check with `tamerbench oracle check`, which re-runs the recorded greedy evaluation and exits
1 if the policy does worse than recorded. See `docs/oracles.md`.

"""


def build_table(directory: str | os.PathLike[str] = ORACLE_DIR) -> str:
    """Markdown table of the oracles present in ``directory`` (from their JSON and files)."""
    lines = [
        "| task | variant | method | grid | discount | size | build | sweeps "
        "| greedy mean steps | mean return | cap fraction | episodes (seed) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for task in TASKS:
        for variant in VARIANTS:
            stem = _stem(task, variant, directory)
            if not stem.with_suffix(".json").exists():
                continue
            meta = json.loads(stem.with_suffix(".json").read_text())
            g = meta["greedy"]
            size = stem.with_suffix(".npz").stat().st_size / 1e6
            grid = "x".join(str(n) for n in meta["grid"]["shape"])
            method = "VI, noise quadrature" if "quadrature" in meta["method"] else "VI"
            lines.append(
                f"| {task} | {variant} | {method} | {grid} | {meta['discount']:g} "
                f"| {size:.2f} MB | {meta['build_seconds']:.1f} s | {meta['iterations']} "
                f"| {g['mean_steps']:.2f} | {g['mean_return']:.2f} | {g['cap_fraction']:.3f} "
                f"| {g['episodes']} ({g['seed']}) |"
            )
    return "\n".join(lines) + "\n"


def write_readme(directory: str | os.PathLike[str] = ORACLE_DIR) -> None:
    """(Re)write ``<directory>/README.md`` with the build table, atomically."""
    path = Path(directory) / "README.md"
    text = _README_HEAD + build_table(directory)
    atomic_write(path, lambda fh: fh.write(text.encode()))


# --------------------------------------------------------------------------- check


def _compare(task: str, recorded: dict[str, Any], measured: dict[str, Any]) -> str:
    """Why ``measured`` is worse than ``recorded`` ('' if it is not)."""
    if task == "mountain_car" and measured["mean_steps"] > recorded["mean_steps"] + STEPS_TOLERANCE:
        return f"mean steps {measured['mean_steps']:.2f} > recorded {recorded['mean_steps']:.2f}"
    if task == "cart_pole" and measured["mean_steps"] < recorded["mean_steps"] - STEPS_TOLERANCE:
        return f"mean steps {measured['mean_steps']:.2f} < recorded {recorded['mean_steps']:.2f}"
    if measured["mean_return"] < recorded["mean_return"] - STEPS_TOLERANCE:
        return (f"mean return {measured['mean_return']:.2f} < recorded "
                f"{recorded['mean_return']:.2f}")
    worse_cap = (measured["cap_fraction"] < recorded["cap_fraction"] - 1e-9
                 if task == "cart_pole"
                 else measured["cap_fraction"] > recorded["cap_fraction"] + 1e-9)
    if worse_cap:
        return (f"cap fraction {measured['cap_fraction']:.3f} vs recorded "
                f"{recorded['cap_fraction']:.3f}")
    return ""


def _shape_problem(task: str, variant: str, oracle: Oracle, meta: dict[str, Any]) -> str:
    """Why the loaded artifact does not match its metadata or task ('' if it does)."""
    info = task_info(task)
    if meta.get("task") != task or meta.get("variant") != variant:
        return f"metadata names {meta.get('task')}/{meta.get('variant')}"
    if list(oracle.shape) != list(meta["grid"]["shape"]) or oracle.low.size != info.obs_dim:
        return f"grid shape {list(oracle.shape)} does not match metadata or task"
    if oracle.q.shape != (int(np.prod(oracle.shape)), info.n_actions):
        return f"q has shape {oracle.q.shape}"
    if not np.all(np.isfinite(oracle.q)):
        return "q has non-finite values"
    return ""


def check_oracle(
    task: str, variant: str, directory: str | os.PathLike[str] = ORACLE_DIR
) -> dict[str, Any]:
    """Re-measure the stored oracle's greedy policy with the recorded episodes and seed.

    Returns a dict ``task, variant, ok, reason, recorded, measured, seconds``; ``ok`` is
    False (with a one-line ``reason``) when the files are missing or inconsistent, or the
    policy does worse than recorded beyond :data:`STEPS_TOLERANCE` steps (cap fraction: no
    tolerance).
    """
    _check_names(task, variant)
    start = time.perf_counter()
    result: dict[str, Any] = dict(task=task, variant=variant, ok=False, recorded=None,
                                  measured=None)
    try:
        oracle, meta = load_oracle(task, variant, directory)
    except (OSError, ValueError, KeyError) as exc:
        result.update(reason=f"cannot load {_stem(task, variant, directory)}: {exc}",
                      seconds=time.perf_counter() - start)
        return result
    reason = _shape_problem(task, variant, oracle, meta)
    if not reason:
        recorded = meta["greedy"]
        measured = evaluate_greedy(task, variant, oracle, recorded["episodes"], recorded["seed"])
        result.update(recorded=recorded, measured=measured)
        reason = _compare(task, recorded, measured)
    result.update(ok=not reason, reason=reason, seconds=time.perf_counter() - start)
    return result


# --------------------------------------------------------------------------- CLI


def _check_names(task: str, variant: str) -> None:
    """Raise UserError naming an unknown task or variant."""
    if task not in TASKS:
        raise UserError(f"unknown task {task!r}; allowed: {', '.join(TASKS)}")
    if variant not in VARIANTS:
        raise UserError(f"unknown variant {variant!r}; allowed: {', '.join(VARIANTS)}")


def _targets(args: argparse.Namespace) -> list[tuple[str, str]]:
    """The (task, variant) pairs named by the CLI arguments."""
    tasks = TASKS if args.task is None else (args.task,)
    variants = VARIANTS if args.variant is None else (args.variant,)
    pairs = [(t, v) for t in tasks for v in variants]
    for task, variant in pairs:
        _check_names(task, variant)
    return pairs


def _summary(greedy: dict[str, Any]) -> str:
    """One-line summary of a greedy evaluation."""
    return (f"mean steps {greedy['mean_steps']:.2f}, mean return {greedy['mean_return']:.2f}, "
            f"cap fraction {greedy['cap_fraction']:.3f} over {greedy['episodes']} episodes")


def cli_oracle(args: argparse.Namespace) -> int:
    """``tamerbench oracle build|check [TASK] [--variant V] [--dir D]``; returns the exit code.

    ``build`` needs a task and writes ``D/<task>-<variant>.npz/.json``. ``check`` (all
    oracles when no task is given) prints one line per oracle and returns 1 if any fails.

    Raises:
        UserError: On an unknown action, task or variant, or ``build`` without a task.
    """
    if args.action not in ("build", "check"):
        raise UserError(f"unknown oracle action {args.action!r}; allowed: build, check")
    if args.action == "build" and args.task is None:
        raise UserError("oracle build needs a task: mountain_car or cart_pole")
    pairs = _targets(args)
    directory = args.dir if args.dir is not None else ORACLE_DIR
    if args.action == "build":
        for task, variant in pairs:
            oracle, meta = build_oracle(task, variant)
            save_oracle(_stem(task, variant, directory), oracle, meta)
            print(f"built {task}/{variant} in {meta['build_seconds']:.1f} s "
                  f"({meta['iterations']} sweeps): {_summary(meta['greedy'])}")
        write_readme(directory)
        return 0
    failed = 0
    for task, variant in pairs:
        res = check_oracle(task, variant, directory)
        if res["ok"]:
            print(f"ok {task}/{variant} ({res['seconds']:.1f} s): {_summary(res['measured'])}")
        else:
            failed += 1
            print(f"FAIL {task}/{variant}: {res['reason']}")
    return 1 if failed else 0


__all__ = [
    "Oracle", "build_oracle", "build_table", "check_oracle", "cli_oracle", "evaluate_greedy",
    "load_oracle", "oracle_greedy", "oracle_q", "save_oracle", "write_readme",
]
