"""Simulated trainers: what the episode loop asks of a trainer, and the named presets.

``PRESET_NAMES`` lists every preset a study file may name under ``trainer.preset``;
"none" means the run has no trainer (SARSA-only runs, or a fixed Ĥ).
"""

PRESET_NAMES: tuple[str, ...] = ("none", "knox-handcoded")
