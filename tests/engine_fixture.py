"""The engine's bit-identity fixture: a small covering set of runs and their records.

``python tests/engine_fixture.py`` runs :data:`CASES` with the
current engine and writes every record array to ``tests/data/engine-fixture.npz``;
``tests/test_engine_fixture.py`` reruns them and compares each array exactly. Regenerate
the file only for a change that is meant to alter results, and say so in the commit.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from tamerbench.spec import (
    CreditParams,
    EligibilityParams,
    HhatParams,
    RunSpec,
    SarsaParams,
    TrainerParams,
)

REPO = Path(__file__).resolve().parents[1]
FIXTURE = REPO / "tests" / "data" / "engine-fixture.npz"
#: The original human models (absent outside the project's machine: that case skips).
HHAT_DIR = REPO.parent / "shared" / "data" / "knox-mc-hhat"
#: Cases that need the original human models.
NEEDS_HHAT = ("mc-seq-ab-fixed",)

_MC = RunSpec(task="mountain_car", seed=3, episodes=4)
_CP = RunSpec(task="cart_pole", seed=5, episodes=6)
_TYPICAL = TrainerParams(preset="typical")


def cases(hhat_dir: Path = HHAT_DIR) -> dict[str, RunSpec]:
    """Name -> RunSpec of every fixture case."""
    seq = dict(mode="sequential", train_episodes=3, trainer=_TYPICAL)
    sim = dict(mode="simultaneous", train_start=2, train_episodes=3, trainer=_TYPICAL)
    return {
        "mc-sarsa": _MC,
        "mc-sarsa-gym-knox": replace(_MC, variant="gym", sarsa=SarsaParams(knox=True)),
        "mc-sarsa-8x8-acc": replace(_MC, episodes=6, sarsa=SarsaParams(
            rbf_per_dim=8, rel_width=0.5, traces="accumulating")),
        "mc-tamer-seq": replace(_MC, technique="tamer", **seq),
        "mc-seq-rs": replace(_MC, technique="reward_shaping", beta=2.0, **seq),
        "mc-seq-qa": replace(_MC, technique="q_augmentation", beta=2.0, **seq),
        "mc-seq-ab": replace(_MC, technique="action_biasing", beta=10.0, **seq),
        "mc-seq-cs-novice": replace(_MC, technique="control_sharing", beta=0.5,
                                    **dict(seq, trainer=TrainerParams(preset="novice"))),
        "mc-seq-ab-knox": replace(_MC, technique="action_biasing", beta=10.0,
                                  **dict(seq, trainer=TrainerParams(preset="knox-handcoded"))),
        "mc-seq-ab-fixed": replace(_MC, technique="action_biasing", beta=5.0, hhat=HhatParams(
            kind="fixed", path=str(hhat_dir / "H1-100.model"))),
        "mc-sim-cs": replace(_MC, technique="control_sharing", cs=2.0, **sim),
        "mc-sim-ab-gamma": replace(_MC, technique="action_biasing", cs=1.0, **sim,
                                   credit=CreditParams(density="gamma")),
        "mc-sim-rs": replace(_MC, technique="reward_shaping", cs=1.0, **sim),
        "mc-sim-qa-8x8": replace(_MC, technique="q_augmentation", cs=1.0, **sim,
                                 eligibility=EligibilityParams(rbf_per_dim=8, rel_width=0.3)),
        "cp-sarsa": _CP,
        "cp-sarsa-gym": replace(_CP, variant="gym"),
        "cp-seq-ab-knn": replace(_CP, technique="action_biasing", beta=1.0,
                                 hhat=HhatParams(kind="knn"), **seq),
        "cp-sim-cs-knn": replace(_CP, technique="control_sharing", cs=1.0,
                                 hhat=HhatParams(kind="knn"), **sim),
        "cp-sim-rs-linear": replace(_CP, technique="reward_shaping", cs=1.0, **sim),
        "cp-tamer-sim": replace(_CP, technique="tamer", **sim),
    }


def records(spec: RunSpec) -> dict[str, np.ndarray]:
    """The record arrays of one run, through the public ``run``."""
    from tamerbench.engine.loop import run

    return run(spec)


def generate(path: Path = FIXTURE) -> None:
    """Run every case and write ``<case>/<field>`` arrays to ``path`` (npz)."""
    if not HHAT_DIR.is_dir():
        sys.exit(f"the original Ĥ models are needed to generate the fixture: {HHAT_DIR}")
    arrays = {}
    for name, spec in cases().items():
        for key, value in records(spec).items():
            arrays[f"{name}/{key}"] = value
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path)


if __name__ == "__main__":
    generate()
