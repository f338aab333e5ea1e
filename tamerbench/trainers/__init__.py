"""Simulated trainers: what the episode loop asks of a trainer, and the named presets.

``PRESET_NAMES`` lists every preset a study file may name under ``trainer.preset``;
"none" means the run has no trainer (SARSA-only runs, or a fixed Ĥ). It must equal
``tamerbench.trainers.presets.preset_names()`` (a test checks); it is spelled out here so
that validating a study does not import the compiled trainer code. See docs/trainers.md.
"""

PRESET_NAMES: tuple[str, ...] = (
    "none", "ideal", "attentive", "typical", "sparse", "noisy", "fatigued", "positive-biased",
    "novice", "knox-h1", "knox-h2", "expert-cp",
    "replay", "knox-handcoded",
)
