"""The trainer's knowledge: an Oracle-format Q table (DESIGN.md §Simulated trainers).

* ``oracle``: the oracle Q of (task, variant), :func:`tamerbench.oracles.load_oracle`.
* ``noisy``: the oracle plus a spatially smooth noise field on its grid,
  ``Q~(s, a) = Q(s, a) + noise * S_bar * N_a(s)``: for each action independently, white
  Gaussian noise on the grid is smoothed by ``scipy.ndimage.gaussian_filter`` over the state
  dimensions only (sigma = ``noise_smooth * (points - 1)`` grid cells per dimension, i.e.
  ``noise_smooth`` of the dimension's range; edges ``nearest``), then standardised over the
  grid to mean 0 and std 1 (``N_a``). ``S_bar`` is the oracle's mean advantage spread,
  the mean over grid points of ``max_a Q - min_a Q``. So the added noise of every action
  has grid std exactly ``noise * S_bar``; ``noise = 0`` returns the oracle itself.
* ``partial``: Q of a SARSA(lambda) run (the task's default learner, technique ``sarsa``)
  stopped after ``partial_episodes`` episodes, evaluated on the oracle's grid — a trainer
  who knows the task only as well as a short-trained agent.

Random numbers come from a generator of the trainer's knowledge seed only.
"""

from __future__ import annotations

import os

import numpy as np
from numba import njit
from scipy.ndimage import gaussian_filter

from tamerbench.features import RBF, rbf_active
from tamerbench.oracles import ORACLE_DIR, Oracle, load_oracle
from tamerbench.sarsa import Learner, make_learner, q_values
from tamerbench.spec import RunSpec


def mean_spread(oracle: Oracle) -> float:
    """Mean over grid points of the advantage spread ``max_a Q - min_a Q``."""
    return float(np.mean(oracle.q.max(axis=1) - oracle.q.min(axis=1)))


def smooth_field(shape: np.ndarray, n_actions: int, smooth: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Per-action smooth noise on the grid, (prod(shape), n_actions), mean 0, std 1 each."""
    dims = tuple(int(n) for n in shape)
    white = rng.standard_normal((*dims, n_actions))
    if smooth > 0.0:
        sigma = [smooth * (n - 1) for n in dims] + [0.0]
        white = gaussian_filter(white, sigma, mode="nearest")
    field = white.reshape(-1, n_actions)
    field = field - field.mean(axis=0)
    std = field.std(axis=0)
    return field / np.where(std > 0.0, std, 1.0)


def noisy_oracle(oracle: Oracle, noise: float, smooth: float,
                 rng: np.random.Generator) -> Oracle:
    """The oracle plus smooth noise of grid std ``noise * mean_spread`` (module docstring)."""
    if noise < 0.0:
        raise ValueError(f"trainer.noise must be non-negative, got {noise}")
    if noise == 0.0:
        return oracle
    field = smooth_field(oracle.shape, oracle.q.shape[1], smooth, rng)
    q = oracle.q + noise * mean_spread(oracle) * field
    return Oracle(oracle.low, oracle.high, oracle.shape, np.ascontiguousarray(q))


def grid_points(oracle: Oracle) -> np.ndarray:
    """Coordinates of every grid row, (prod(shape), dim), C order (first dim outermost)."""
    axes = [np.linspace(lo, hi, int(n)) for lo, hi, n in
            zip(oracle.low, oracle.high, oracle.shape, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.ascontiguousarray(np.stack([m.ravel() for m in mesh], axis=1))


def linear_q_table(rbf: RBF, w: np.ndarray, n_actions: int, points: np.ndarray) -> np.ndarray:
    """Q of linear weights ``w`` on RBF state-action features at every row of ``points``."""
    return _q_table(rbf, make_learner(w, 0.0), n_actions, points)


@njit(cache=True)  # allocates; called from Python
def _q_table(rbf: RBF, lr: Learner, n_actions: int, points: np.ndarray) -> np.ndarray:
    idx = np.zeros(rbf.max_active, np.int64)
    val = np.zeros(rbf.max_active)
    out = np.zeros((points.shape[0], n_actions))
    for i in range(points.shape[0]):
        k = rbf_active(rbf, points[i], idx, val)
        q_values(lr, rbf.block, rbf.n_state, rbf.bias, n_actions, idx, val, k, out[i])
    return out


def sarsa_weights(spec: RunSpec) -> tuple[RBF, np.ndarray]:
    """Feature grid and Q weights of SARSA(lambda) after the run ``spec`` (hook).

    Uses ``tamerbench.run.sarsa_weights(spec)`` when the loop provides it; otherwise
    rebuilds the run from the loop's own helpers (same code path as ``run.run``).
    """
    from tamerbench import run as loop
    from tamerbench import sarsa

    hook = getattr(loop, "sarsa_weights", None)
    if hook is not None:
        return hook(spec)
    spec = loop.resolve(spec)
    cfg = loop._loop_config(spec)
    rbf = loop.q_grid(spec)
    rbf_h = loop._grid(spec, spec.hhat.rbf_per_dim, spec.hhat.rel_width, loop.HHAT_BIAS,
                       spec.hhat.normalise)
    rbf_e = loop._grid(spec, spec.eligibility.rbf_per_dim, spec.eligibility.rel_width, 0.0,
                       spec.eligibility.normalise)
    lr = make_learner(loop.initial_weights(spec, rbf, cfg.n_actions), cfg.gamma * spec.sarsa.lam)
    hu = loop._make_human(spec, cfg, rbf_h, rbf_e)
    cur, nxt = (loop._make_work(spec, rbf, rbf_h, rbf_e, cfg.n_actions) for _ in range(2))
    rec = loop._make_records(spec.episodes)
    g = loop.generators(spec)
    loop._run_episodes(cfg, rbf, lr, hu, cur, nxt, rec, g["env"], g["agent"], g["trainer"],
                       g["train"])
    return rbf, sarsa.weights(lr)


def partial_oracle(oracle: Oracle, task: str, variant: str, episodes: int, seed: int) -> Oracle:
    """Q of SARSA(lambda) after ``episodes`` episodes (run seed ``seed``) on the oracle grid."""
    if episodes < 1:
        return Oracle(oracle.low, oracle.high, oracle.shape, np.zeros_like(oracle.q))
    spec = RunSpec(task=task, variant=variant, technique="sarsa", episodes=int(episodes),
                   seed=int(seed))
    rbf, w = sarsa_weights(spec)
    q = linear_q_table(rbf, w, oracle.q.shape[1], grid_points(oracle))
    return Oracle(oracle.low, oracle.high, oracle.shape, q)


def build_knowledge(cfg: dict, task: str, variant: str, seed: np.random.SeedSequence | None,
                    oracle_dir: str | os.PathLike[str] = ORACLE_DIR) -> Oracle:
    """The knowledge table of a resolved trainer config (``presets.resolve_trainer``).

    ``seed`` (required unless the knowledge is ``oracle``) seeds the noise generator, or
    gives the partial SARSA run its seed.
    """
    oracle, _ = load_oracle(task, variant, oracle_dir)
    kind = cfg["knowledge"]
    if kind == "oracle":
        return oracle
    assert seed is not None
    if kind == "noisy":
        return noisy_oracle(oracle, float(cfg["noise"]), float(cfg["noise_smooth"]),
                            np.random.default_rng(seed))
    run_seed = int(seed.generate_state(1)[0])
    return partial_oracle(oracle, task, variant, int(cfg["partial_episodes"]), run_seed)
