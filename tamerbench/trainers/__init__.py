"""Simulated trainers: what the episode loop asks of a trainer, and the named presets.

The names a study may give ``trainer.preset`` are ``tamerbench.spec.PRESETS``, derived
from :data:`tamerbench.trainers.presets.PRESETS` ("none" means the run has no trainer:
SARSA-only runs, or a fixed Ĥ). See docs/trainers.md.
"""
