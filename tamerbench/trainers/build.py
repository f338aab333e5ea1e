"""Build a :class:`~tamerbench.trainers.core.Trainer` from a study's ``TrainerParams``.

Everything is resolved here, in Python, before compiled code starts: the preset and its
overrides (:func:`~tamerbench.trainers.presets.resolve_trainer`), the parameter array, the
knowledge table (oracle, noisy or partial; :mod:`tamerbench.trainers.knowledge`) and a
replay log (:mod:`tamerbench.trainers.replay`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from tamerbench.oracles import ORACLE_DIR
from tamerbench.spec import DELAYS, JUDGEMENTS, PRESS_MODES, TrainerParams
from tamerbench.tasks import task_info
from tamerbench.trainers import core
from tamerbench.trainers.core import Trainer, trainer_of
from tamerbench.trainers.handcoded import PRESET as KNOX_PRESET
from tamerbench.trainers.handcoded import knox_params
from tamerbench.trainers.knowledge import SarsaQ, build_knowledge
from tamerbench.trainers.presets import resolve_trainer
from tamerbench.trainers.replay import load_log

_DELAY_FIELDS = {"fixed": ("delay_seconds", None), "uniform": ("delay_lo", "delay_hi"),
                 "gamma": ("delay_shape", "delay_scale"),
                 "lognormal": ("delay_median", "delay_sigma")}
"""The two ``P_DELAY1``/``P_DELAY2`` values of each delay family."""

_SLOTS = {"tolerance": core.P_TOLERANCE, "band": core.P_BAND,
          "temperature": core.P_TEMPERATURE, "bias": core.P_BIAS, "mistake": core.P_MISTAKE,
          "drop_negative": core.P_DROP_NEGATIVE, "max_presses": core.P_MAX_PRESSES,
          "press2": core.P_PRESS2, "press3": core.P_PRESS3, "attend": core.P_ATTEND,
          "min_gap": core.P_MIN_GAP, "fatigue_seconds": core.P_FATIGUE,
          "duty_on": core.P_DUTY_ON, "duty_off": core.P_DUTY_OFF,
          "habituation": core.P_HABITUATION, "habit_memory": core.P_HABIT_MEMORY,
          "budget_presses": core.P_BUDGET_PRESSES, "budget_seconds": core.P_BUDGET_SECONDS}
"""Numeric config keys copied unchanged into their parameter slot."""


def params_array(cfg: dict[str, Any]) -> np.ndarray:
    """The float64 parameter array (slots ``core.P_*``) of a resolved trainer config."""
    p = np.zeros(core.N_PARAMS)
    for key, slot in _SLOTS.items():
        p[slot] = float(cfg[key])
    p[core.P_JUDGEMENT] = JUDGEMENTS.index(cfg["judgement"])
    p[core.P_PRESS_MODE] = PRESS_MODES.index(cfg["press_mode"])
    p[core.P_DELAY] = DELAYS.index(cfg["delay"])
    first, second = _DELAY_FIELDS[cfg["delay"]]
    p[core.P_DELAY1] = float(cfg[first])
    p[core.P_DELAY2] = float(cfg[second]) if second else 0.0
    return p


def preset_params(name: str) -> tuple[int, np.ndarray]:
    """Code and parameter array of a model or replay preset, without overrides."""
    cfg = resolve_trainer(TrainerParams(preset=name, log="-" if name == "replay" else None))
    code = core.TRAINER_REPLAY if name == "replay" else core.TRAINER_MODEL
    return code, params_array(cfg)


def _knowledge_seed(cfg: dict[str, Any],
                    seed: int | np.random.SeedSequence | None) -> np.random.SeedSequence:
    """``knowledge_seed`` if set, else the run's trainer-knowledge seed."""
    if cfg["knowledge_seed"] is not None:
        return np.random.SeedSequence(int(cfg["knowledge_seed"]))
    if seed is None:
        raise ValueError(f"trainer: knowledge {cfg['knowledge']!r} needs a seed "
                         "(set trainer.knowledge_seed or pass seed)")
    return seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)


def _log_path(log: str, base: str | os.PathLike[str] | None) -> Path:
    path = Path(log)
    return path if path.is_absolute() or base is None else Path(base) / path


def make_trainer(params: TrainerParams, task: str, variant: str, *, step_seconds: float = 0.2,
                 seed: int | np.random.SeedSequence | None = None,
                 oracle_dir: str | os.PathLike[str] = ORACLE_DIR,
                 base: str | os.PathLike[str] | None = None,
                 sarsa_q: SarsaQ | None = None) -> Trainer:
    """The compiled-ready trainer of ``params`` for (task, variant).

    Args:
        params: The study's trainer table (preset + overrides).
        task: Task name (sets the number of actions and the oracle).
        variant: Task variant (selects the oracle file).
        step_seconds: Simulated duration of one step (the credit model's).
        seed: Seed of the knowledge noise / partial run when ``knowledge_seed`` is unset
            (the run passes a dedicated child of its SeedSequence).
        oracle_dir: Directory of the oracle artifacts.
        base: Directory against which a relative replay ``log`` path resolves.
        sarsa_q: The SARSA(lambda) learner behind partial knowledge (the run setup passes
            ``tamerbench.engine.loop.sarsa_q_table``; required only for ``partial``).

    Raises:
        ValueError: Bad parameters or replay log; FileNotFoundError: missing oracle.
    """
    cfg = resolve_trainer(params)
    n_actions = task_info(task).n_actions
    name = cfg["preset"]
    if name == "none":
        return trainer_of(core.TRAINER_NONE, np.zeros(1), n_actions, step_seconds)
    if name == KNOX_PRESET:
        if cfg["delay"] != "fixed":
            raise ValueError("trainer: knox-handcoded has a fixed delay; got delay "
                             f"{cfg['delay']!r}")
        return trainer_of(core.TRAINER_KNOX, knox_params(
            cfg["delay_seconds"], cfg["budget_presses"], cfg["budget_seconds"]), n_actions,
            step_seconds)
    p = params_array(cfg)
    if name == "replay":
        mode, log = load_log(_log_path(cfg["log"], base))
        p[core.P_REPLAY_MODE] = mode
        return trainer_of(core.TRAINER_REPLAY, p, n_actions, step_seconds, log=log)
    kseed = None if cfg["knowledge"] == "oracle" else _knowledge_seed(cfg, seed)
    knowledge = build_knowledge(cfg, task, variant, kseed, oracle_dir, sarsa_q)
    return trainer_of(core.TRAINER_MODEL, p, n_actions, step_seconds, knowledge=knowledge)
