"""Results store: DESIGN columns, atomic writes, provenance, refusal to overwrite."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from tamerbench import results
from tamerbench.errors import UserError
from tamerbench.study import parse_study

sys.path.insert(0, str(Path(__file__).parent / "data"))
from fake_run import fake_run  # noqa: E402

TEXT = """
[study]
name = "store"
seed = 3
runs = 2
episodes = 5

[defaults]
sarsa.rbf_per_dim = 8

[grid]
technique = ["action_biasing", "sarsa"]
"""

DESIGN_COLUMNS = ["study", "condition", "run_id", "seed", "task", "variant", "technique", "mode",
                  "beta", "cs", "trainer", "train_start", "train_episodes", "episode", "reward",
                  "steps", "feedback_events", "training", "mean_beta"]


@pytest.fixture
def study(tmp_path):
    return parse_study(TEXT, tmp_path)


def fill(study, out):
    store = results.open_store(study, out)
    store.begin(backend="test")
    for spec in study.specs:
        store.write(spec, fake_run(spec))
    store.finish("complete")
    return store


def test_run_frame_has_design_columns_and_every_array(study):
    spec = study.specs[0]
    frame = results.run_frame(spec, fake_run(spec))
    assert list(frame.columns[:len(results.COLUMNS)]) == list(results.COLUMNS)
    assert set(DESIGN_COLUMNS) <= set(frame.columns)
    assert {"terminated", "truncated", "extra_metric", "sarsa_alpha", "hhat_kind",
            "eligibility_a", "credit_density", "study_seed", "n_episodes"} <= set(frame.columns)
    assert len(frame) == 5 and frame["episode"].tolist() == [1, 2, 3, 4, 5]
    assert (frame["seed"] == spec.run_seed).all() and (frame["run_id"] == spec.run_id).all()
    assert frame["trainer"].iloc[0] == "none" and frame["training"].dtype == bool
    assert frame["sarsa_rbf_per_dim"].iloc[0] == 8 and frame["study_seed"].iloc[0] == 3


def test_bad_arrays_are_refused(study):
    spec = study.specs[0]
    arrays = fake_run(spec)
    with pytest.raises(ValueError, match="mean_beta"):
        results.check_arrays({k: v for k, v in arrays.items() if k != "mean_beta"})
    with pytest.raises(ValueError, match="equal length"):
        results.check_arrays(arrays | {"reward": np.zeros(3)})
    with pytest.raises(ValueError, match="clash"):
        results.check_arrays(arrays | {"beta": np.zeros(5)})


def test_load_returns_one_tidy_frame_in_study_order(study, tmp_path):
    store = fill(study, tmp_path / "out")
    frame = results.load(store.root)
    assert set(DESIGN_COLUMNS) <= set(frame.columns)
    assert len(frame) == len(study.specs) * 5
    assert list(dict.fromkeys(frame["run_id"])) == [s.run_id for s in study.specs]
    assert frame["condition"].unique().tolist() == list(study.conditions)
    expected = pd.concat([results.run_frame(s, fake_run(s)) for s in study.specs],
                         ignore_index=True)
    pd.testing.assert_frame_equal(frame, expected, check_dtype=False)


def test_parquet_carries_the_spec(study, tmp_path):
    store = fill(study, tmp_path / "out")
    spec = study.specs[1]
    meta = pq.read_schema(store.path(spec.run_id)).metadata
    assert json.loads(meta[b"tamerbench.spec"])["replicate"] == 1


def test_manifest_has_provenance(study, tmp_path):
    store = fill(study, tmp_path / "out")
    m = results.load_manifest(store.root)
    assert m["study_text"] == TEXT and m["study_hash"] == study.hash
    assert m["runs"] == 4 and m["runs_done"] == 4 and m["status"] == "complete"
    assert m["package_version"] and "git_commit" in m and m["backend"] == "test"
    assert m["started"] and m["finished"] and m["run_ids"] == [s.run_id for s in study.specs]


def test_writes_are_atomic_and_leave_no_temporary_files(study, tmp_path):
    store = fill(study, tmp_path / "out")
    leftovers = [p.name for p in store.root.rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []

    def broken(fh):
        fh.write(b"half a file")
        raise KeyboardInterrupt

    target = store.root / "runs" / "partial.parquet"
    with pytest.raises(KeyboardInterrupt):
        results.atomic_write(target, broken)
    assert not target.exists() and list(store.root.rglob("*.tmp")) == []


def test_a_run_file_is_never_overwritten(study, tmp_path):
    store = fill(study, tmp_path / "out")
    spec = study.specs[0]
    before = store.path(spec.run_id).stat().st_mtime_ns
    with pytest.raises(FileExistsError):
        store.write(spec, fake_run(spec))
    assert store.path(spec.run_id).stat().st_mtime_ns == before


def test_different_study_text_is_refused(study, tmp_path):
    fill(study, tmp_path / "out")
    other = parse_study(TEXT.replace("episodes = 5", "episodes = 6"), tmp_path)
    with pytest.raises(UserError, match="different study text"):
        results.open_store(other, tmp_path / "out", resume=True)


def test_existing_runs_need_resume(study, tmp_path):
    fill(study, tmp_path / "out")
    with pytest.raises(UserError, match="--resume"):
        results.open_store(study, tmp_path / "out")
    assert results.open_store(study, tmp_path / "out", resume=True).root.name == "store"


def test_run_files_without_manifest_or_of_other_runs_are_refused(study, tmp_path):
    store = fill(study, tmp_path / "out")
    (store.root / "runs" / "0123456789abcdef.parquet").write_bytes(b"")
    with pytest.raises(UserError, match="not runs of this study"):
        results.open_store(study, tmp_path / "out", resume=True)
    (store.root / "manifest.json").unlink()
    with pytest.raises(UserError, match="no manifest"):
        results.open_store(study, tmp_path / "out", resume=True)


def test_load_of_empty_and_missing_folders(study, tmp_path):
    store = results.open_store(study, tmp_path / "out")
    store.begin(backend="test")
    assert list(results.load(store.root).columns) == list(results.COLUMNS)
    with pytest.raises(UserError, match="not a results folder"):
        results.load(tmp_path / "nowhere")
    with pytest.raises(UserError, match="not a results folder"):
        results.load_manifest(tmp_path / "nowhere")
