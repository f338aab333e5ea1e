"""Every study file in studies/ validates (CI validates them all and runs none)."""

from pathlib import Path

import pytest

from tamerbench.harness.study import load_study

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


def test_rewritten_paper_seq_mc_keeps_its_conditions_and_run_ids():
    """The run ids of paper-seq-mc.toml as it was (41 explicit conditions, on main before the
    [[grid]]/[cross] rewrite): same labels, order and ids, replicate by replicate."""
    if not SHARED.is_dir():
        pytest.skip(f"paper-seq-mc.toml reads the original human models from {SHARED}")
    fixture = Path(__file__).parent / "data" / "paper-seq-mc-run-ids.txt"
    want = fixture.read_text().splitlines()
    study = load_study(Path(__file__).resolve().parents[1] / "studies" / "paper-seq-mc.toml")
    got = [f"{s.run_id} {s.replicate} {s.condition}" for s in study.specs]
    assert got == want
    assert len(study.text.splitlines()) <= 40
