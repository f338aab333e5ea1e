"""Named trainer presets (data) and their resolution against a study's overrides.

A preset is a full set of trainer-model parameters (the fields of
:class:`tamerbench.spec.TrainerParams` other than ``preset``). The parameters' types,
ranges and cross-field rules are declared on those fields (``tamerbench.spec``); this
module holds only the values and imports nothing of the package, so the schema
(``tamerbench.spec``) reads them from the layer below the trainers (it counts as part of
the schema layer). The rationale and sources of each preset are in docs/trainers.md.
"""

from __future__ import annotations

import dataclasses
from typing import Any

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


def resolve_trainer(params: Any) -> dict[str, Any]:
    """Full parameter dict of a ``TrainerParams``: the preset's values, then its set fields.

    ``{"preset": "none"}`` for a run without a trainer.

    Raises:
        ValueError: Unknown preset or inconsistent values (``TrainerParams.check``).
    """
    if params.preset == "none":
        return {"preset": "none"}
    full = params.resolved()
    full.check()
    return dataclasses.asdict(full)
