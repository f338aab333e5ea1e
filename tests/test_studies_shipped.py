"""Every study file in studies/ validates (CI validates them all and runs none)."""

from pathlib import Path

import pytest

from tamerbench.study import load_study

STUDIES = sorted((Path(__file__).resolve().parents[1] / "studies").glob("*.toml"))
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "knox-mc-hhat"


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_shipped_study_validates(path):
    if "knox-mc-hhat" in path.read_text() and not SHARED.is_dir():
        pytest.skip(f"{path.name} reads the original human models from {SHARED}")
    study = load_study(path)
    assert study.specs and study.name == path.stem
    assert len({s.run_id for s in study.specs}) == len(study.specs)


def test_the_paper_studies_are_shipped():
    names = {p.stem for p in STUDIES}
    assert {"quickstart", "paper-seq-mc", "paper-seq-cp", "paper-sim-mc", "paper-sim-cp",
            "robustness-mistakes", "robustness-delay"} <= names
