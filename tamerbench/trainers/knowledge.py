"""The trainer's knowledge: an Oracle-format Q table (docs/trainers.md §Knowledge).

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
  who knows the task only as well as a short-trained agent. The run itself is made by the
  caller's ``sarsa_q`` (the run setup hands in ``tamerbench.engine.loop.sarsa_q_table``), so this
  package never imports the engine.

Random numbers come from a generator of the trainer's knowledge seed only. The noise field
of a seed is computed once per process for the most recent seeds (:func:`seeded_field`):
replicate r of every condition draws the same field, and smoothing it costs more than many
a run.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable

import numpy as np

from tamerbench.oracles import ORACLE_DIR, Oracle, load_oracle


def mean_spread(oracle: Oracle) -> float:
    """Mean over grid points of the advantage spread ``max_a Q - min_a Q``."""
    return float(np.mean(oracle.q.max(axis=1) - oracle.q.min(axis=1)))


def smooth_field(shape: np.ndarray, n_actions: int, smooth: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Per-action smooth noise on the grid, (prod(shape), n_actions), mean 0, std 1 each."""
    dims = tuple(int(n) for n in shape)
    white = rng.standard_normal((*dims, n_actions))
    if smooth > 0.0:
        from scipy.ndimage import gaussian_filter  # imported here: 0.4 s, noisy trainers only

        sigma = [smooth * (n - 1) for n in dims] + [0.0]
        white = gaussian_filter(white, sigma, mode="nearest")
    field = white.reshape(-1, n_actions)
    field = field - field.mean(axis=0)
    std = field.std(axis=0)
    return field / np.where(std > 0.0, std, 1.0)


#: Noise fields kept per process by :func:`seeded_field` (least recently used dropped).
FIELD_CACHE_SIZE = 8


def _seed_key(seed: np.random.SeedSequence) -> tuple[object, tuple[int, ...], int]:
    """Everything a SeedSequence's generated state depends on: entropy, spawn key, pool size."""
    entropy = seed.entropy
    ent = int(entropy) if np.ndim(entropy) == 0 else tuple(int(e) for e in entropy)
    return ent, tuple(int(k) for k in seed.spawn_key), int(seed.pool_size)


@functools.lru_cache(maxsize=FIELD_CACHE_SIZE)
def _cached_field(key: tuple[object, tuple[int, ...], int], dims: tuple[int, ...],
                  n_actions: int, smooth: float) -> np.ndarray:
    entropy, spawn_key, pool_size = key
    seed = np.random.SeedSequence(entropy, spawn_key=spawn_key, pool_size=pool_size)
    field = smooth_field(np.array(dims), n_actions, smooth, np.random.default_rng(seed))
    field.flags.writeable = False  # shared by every caller of this seed: never modified
    return field


def seeded_field(shape: np.ndarray, n_actions: int, smooth: float,
                 seed: np.random.SeedSequence) -> np.ndarray:
    """:func:`smooth_field` drawn by ``default_rng(seed)``, as a read-only array.

    Computed once per process for each of the last FIELD_CACHE_SIZE keys (the seed's
    entropy, spawn key and pool size, the grid's shape, the action count, the smoothing):
    the field depends on nothing else. The caller scales it by the noise level.
    """
    return _cached_field(_seed_key(seed), tuple(int(n) for n in shape), int(n_actions),
                         float(smooth))


def field_cache_info() -> tuple[int, int, int | None, int]:
    """The noise-field cache's (hits, misses, maxsize, currsize), as ``functools`` counts."""
    return _cached_field.cache_info()


def clear_field_cache() -> None:
    """Empty the noise-field cache and reset its counts."""
    _cached_field.cache_clear()


def noisy_oracle(oracle: Oracle, noise: float, smooth: float,
                 rng: np.random.Generator | np.random.SeedSequence) -> Oracle:
    """The oracle plus smooth noise of grid std ``noise * mean_spread`` (module docstring).

    ``rng``: the generator that draws the field, or the SeedSequence of ``default_rng``
    (then the field comes from :func:`seeded_field`; the result is the same bit for bit).
    """
    if noise < 0.0:
        raise ValueError(f"trainer.noise must be non-negative, got {noise}")
    if noise == 0.0:
        return oracle
    n_actions = oracle.q.shape[1]
    field = seeded_field(oracle.shape, n_actions, smooth, rng) \
        if isinstance(rng, np.random.SeedSequence) else \
        smooth_field(oracle.shape, n_actions, smooth, rng)
    q = oracle.q + noise * mean_spread(oracle) * field  # the level scales the shared field
    return Oracle(oracle.low, oracle.high, oracle.shape, np.ascontiguousarray(q))


def grid_points(oracle: Oracle) -> np.ndarray:
    """Coordinates of every grid row, (prod(shape), dim), C order (first dim outermost)."""
    axes = [np.linspace(lo, hi, int(n)) for lo, hi, n in
            zip(oracle.low, oracle.high, oracle.shape, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.ascontiguousarray(np.stack([m.ravel() for m in mesh], axis=1))


#: The learner behind partial knowledge: ``(task, variant, episodes, seed, points) -> Q``,
#: Q of the task's default SARSA(lambda) after ``episodes`` episodes at every row of
#: ``points`` ((n, n_actions)). The run setup passes :func:`tamerbench.engine.loop.sarsa_q_table`;
#: trainers never run the loop.
SarsaQ = Callable[[str, str, int, int, np.ndarray], np.ndarray]


def partial_oracle(oracle: Oracle, task: str, variant: str, episodes: int, seed: int,
                   sarsa_q: SarsaQ) -> Oracle:
    """Q of SARSA(lambda) after ``episodes`` episodes (run seed ``seed``) on the oracle grid."""
    if episodes < 1:
        return Oracle(oracle.low, oracle.high, oracle.shape, np.zeros_like(oracle.q))
    q = sarsa_q(task, variant, int(episodes), int(seed), grid_points(oracle))
    return Oracle(oracle.low, oracle.high, oracle.shape, np.ascontiguousarray(q))


def build_knowledge(cfg: dict, task: str, variant: str, seed: np.random.SeedSequence | None,
                    oracle_dir: str | os.PathLike[str] = ORACLE_DIR,
                    sarsa_q: SarsaQ | None = None) -> Oracle:
    """The knowledge table of a resolved trainer config (``presets.resolve_trainer``).

    ``seed`` (required unless the knowledge is ``oracle``) seeds the noise generator, or
    gives the partial SARSA run its seed; ``sarsa_q`` (required for ``partial``) is the
    learner that run uses.
    """
    oracle, _ = load_oracle(task, variant, oracle_dir)
    kind = cfg["knowledge"]
    if kind == "oracle":
        return oracle
    assert seed is not None
    if kind == "noisy":
        return noisy_oracle(oracle, float(cfg["noise"]), float(cfg["noise_smooth"]), seed)
    if sarsa_q is None:
        raise ValueError("trainer: partial knowledge needs the SARSA learner "
                         "(make_trainer(..., sarsa_q=tamerbench.engine.loop.sarsa_q_table))")
    run_seed = int(seed.generate_state(1)[0])
    return partial_oracle(oracle, task, variant, int(cfg["partial_episodes"]), run_seed,
                          sarsa_q)
