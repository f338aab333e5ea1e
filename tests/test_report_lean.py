"""The report's lean read: constant parameter columns stay out of the episode frame.

Every check runs on real results files (reduced copies of two shipped studies, run by the
serial backend) and compares the lean path with the full frame it stands in for.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from test_report import _run_reduced

from tamerbench.harness import results
from tamerbench.report import render

REDUCED = {r"^runs = \d+": "runs = 2", r"^episodes = \d+": "episodes = 6",
           r"^train_episodes = \d+": "train_episodes = 2"}


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> list[Path]:
    """quickstart (mountain car, typical) and robustness-mistake-cp-seq (cart pole, expert-cp,
    mistake swept): many columns constant in each, some with other values in the other, one
    swept in one only."""
    root = tmp_path_factory.mktemp("lean")
    return [_run_reduced(root, "quickstart", REDUCED),
            _run_reduced(root, "robustness-mistake-cp-seq", REDUCED)]


def _filled(frame: pd.DataFrame, constants: pd.DataFrame, order: tuple[str, ...]
            ) -> pd.DataFrame:
    """A lean frame with its constants put back, in the full frame's column order."""
    full = frame.assign(**results.broadcast(constants, len(frame)))
    return full[list(order)]


@pytest.mark.slow
def test_a_lean_read_is_the_full_frame_less_its_constant_columns(folders):
    for src in folders:
        full, lean = results.read(src), results.read(src, lean=True)
        assert lean.constants.shape[0] == 1 and len(lean.constants.columns) > 20
        assert not set(lean.constants.columns) & set(results.SPEC_COLUMNS)
        assert all(full.frame[c].nunique(dropna=False) == 1 for c in lean.constants.columns)
        assert tuple(full.frame.columns) == lean.columns
        pd.testing.assert_frame_equal(_filled(lean.frame, lean.constants, lean.columns),
                                      full.frame)
        assert lean.warnings == full.warnings
        assert results.read(src).constants.empty  # the default read is the full frame


@pytest.mark.slow
def test_combined_lean_folders_keep_out_only_what_is_constant_in_all_of_them(folders):
    full = render.read_folders(folders)
    lean = render.read_folders(folders, lean=True)
    one = [results.read(src, lean=True).constants for src in folders]
    # trainer_mistake is swept in one study, so it is back in the frame for both
    assert "trainer_mistake" in one[0].columns and "trainer_mistake" not in one[1].columns
    assert "trainer_mistake" in lean.frame.columns
    differ = [c for c in one[0].columns if c in one[1].columns
              and not one[0][c].equals(one[1][c])]
    assert differ  # the two trainers: constant in each, other values
    assert not set(differ) & set(lean.constants.columns)
    assert len(lean.constants.columns) > 10
    assert lean.order == tuple(full.frame.columns)
    pd.testing.assert_frame_equal(_filled(lean.frame, lean.constants, lean.order), full.frame)


@pytest.mark.slow
@pytest.mark.parametrize("which", [0, 1, None])
def test_the_lean_report_is_the_full_frames_report(folders, which):
    chosen = folders if which is None else [folders[which]]
    full = render.read_folders(chosen)
    lean = render.read_folders(chosen, lean=True)
    manifest = full.manifests if len(chosen) > 1 else full.manifests[0]
    a = render.context(full.frame, manifest)
    b = render.context(lean.frame, manifest, constants=lean.constants, order=lean.order)
    pd.testing.assert_frame_equal(b.runs, a.runs)
    assert len(b.episodes.columns) < len(a.episodes.columns)
    doc_a = render.render(full.frame, manifest, warnings=full.warnings, workers=0)
    doc_b = render.render(lean.frame, manifest, warnings=lean.warnings, workers=0,
                          constants=lean.constants, order=lean.order)
    assert doc_b.markdown() == doc_a.markdown()
    assert doc_b.figures == doc_a.figures
