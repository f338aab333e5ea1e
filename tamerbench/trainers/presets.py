"""Named trainer presets and their resolution against a study's overrides.

A preset is a full set of trainer-model parameters (the fields of
:class:`tamerbench.spec.TrainerParams` other than ``preset``). :func:`resolve_trainer`
starts from the preset and replaces every field the study set (not ``None``). The
rationale and sources of each preset are in docs/trainers.md (REFERENCE.md §Simulated
trainers in the literature).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from tamerbench.trainers.schema import DELAYS, JUDGEMENTS, KNOWLEDGE, PRESS_MODES

if TYPE_CHECKING:
    from tamerbench.spec import TrainerParams

BASE: dict[str, Any] = dict(
    knowledge="oracle", noise=0.0, noise_smooth=0.05, partial_episodes=20, knowledge_seed=None,
    judgement="threshold", tolerance=0.0, band=0.0, temperature=0.1, bias=0.0, mistake=0.0,
    drop_negative=0.0, max_presses=1, press2=0.5, press3=0.9, press_mode="separate",
    delay="fixed", delay_seconds=0.5, delay_lo=0.2, delay_hi=0.8, delay_shape=4.0,
    delay_scale=0.125, delay_median=0.5, delay_sigma=0.35, attend=1.0, min_gap=0.0,
    fatigue_seconds=0.0, duty_on=0.0, duty_off=0.0, log="", habituation=0.0, habit_memory=20.0,
    budget_presses=0, budget_seconds=0.0,
)
"""Every model parameter's value in the ``ideal`` preset; other presets change a few."""

_TYPICAL: dict[str, Any] = dict(
    judgement="boltzmann", tolerance=0.1, temperature=0.05, mistake=0.05, drop_negative=0.2,
    max_presses=3, press2=0.6, press3=0.9, delay="lognormal", delay_median=0.5,
    delay_sigma=0.35, attend=0.3, min_gap=0.3,
)

PRESETS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "attentive": dict(tolerance=0.05, mistake=0.01, max_presses=2, delay="lognormal",
                      delay_median=0.45, delay_sigma=0.25, attend=0.8, min_gap=0.2),
    "typical": _TYPICAL,
    "sparse": dict(_TYPICAL, attend=0.08),
    "noisy": dict(_TYPICAL, knowledge="noisy", noise=0.5, mistake=0.15),
    "fatigued": dict(_TYPICAL, attend=0.5, fatigue_seconds=90.0),
    "positive-biased": dict(_TYPICAL, bias=0.1, drop_negative=0.7),
    "novice": dict(_TYPICAL, knowledge="partial", partial_episodes=20),
    # calibrated (docs/calibration.md, reports/calibration/): fitted to the original human
    # models' TAMER-only score and oracle agreement and to the paper's 8-minute session
    "knox-h1": dict(_TYPICAL, knowledge="noisy", noise=0.4, attend=1.0, mistake=0.0),
    "knox-h2": dict(_TYPICAL, knowledge="noisy", noise=0.4, attend=0.5, mistake=0.0),
    # the longest cart-pole session among trainers pressing at most 3.5 times a second
    "expert-cp": dict(_TYPICAL, attend=1.0, max_presses=1, delay_sigma=0.1),
    "replay": dict(delay="fixed", delay_seconds=0.5),
    "knox-handcoded": dict(delay="fixed", delay_seconds=0.5),
}
"""Overrides of :data:`BASE` per preset (``none`` is the absence of a trainer)."""

MODEL_PRESETS = tuple(k for k in PRESETS if k not in ("replay", "knox-handcoded"))
"""Presets run by the compiled trainer model (code ``TRAINER_MODEL``)."""


def preset_names() -> tuple[str, ...]:
    """Every name ``trainer.preset`` accepts, ``none`` first."""
    return ("none", *PRESETS)


def _check(cfg: dict[str, Any], name: str) -> None:
    """Cross-field checks the per-field metadata cannot express."""
    for key, allowed in (("knowledge", KNOWLEDGE), ("judgement", JUDGEMENTS),
                         ("delay", DELAYS), ("press_mode", PRESS_MODES)):
        if cfg[key] not in allowed:
            raise ValueError(f"trainer.{key}: unknown value {cfg[key]!r}; allowed: "
                             f"{', '.join(allowed)}")
    if cfg["delay"] == "uniform" and cfg["delay_lo"] > cfg["delay_hi"]:
        raise ValueError(f"trainer: uniform delay needs delay_lo <= delay_hi, got "
                         f"[{cfg['delay_lo']}, {cfg['delay_hi']}]")
    if cfg["press2"] > cfg["press3"]:
        raise ValueError(f"trainer: need press2 <= press3, got {cfg['press2']} > {cfg['press3']}")
    if name == "replay" and not cfg["log"]:
        raise ValueError('trainer.log: preset "replay" needs a log file (CSV or JSONL)')


def resolve_trainer(params: TrainerParams) -> dict[str, Any]:
    """Full parameter dict of ``params``: its preset's values, overridden by set fields.

    Raises:
        ValueError: Unknown preset, unknown choice, or inconsistent values.
    """
    name = params.preset
    if name == "none":
        return {"preset": "none"}
    if name not in PRESETS:
        raise ValueError(f"trainer.preset: unknown preset {name!r}; allowed: "
                         f"{', '.join(preset_names())}")
    cfg = dict(BASE, **PRESETS[name])
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if f.name != "preset" and value is not None:
            cfg[f.name] = value
    _check(cfg, name)
    return {"preset": name, **cfg}
