"""Results store: columns, atomic verified writes, the lock, provenance, old layout, warnings."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import tamerbench
from tamerbench.base.errors import UserError
from tamerbench.harness import results
from tamerbench.harness.study import parse_study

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

TRAINED = """
[study]
name = "trained"
seed = 3
runs = 2
episodes = 5

[defaults]
sarsa.rbf_per_dim = 8
trainer.preset = "typical"
train_episodes = 2

[grid]
technique = ["action_biasing"]
"trainer.delay_median" = [0.3, 0.5]

[[conditions]]
technique = "sarsa"
trainer.preset = "none"
"""

DESIGN_COLUMNS = ["study", "condition", "run_id", "seed", "task", "variant", "technique", "mode",
                  "beta", "cs", "trainer", "train_start", "train_episodes", "episode", "reward",
                  "steps", "feedback_events", "training", "mean_beta"]


@pytest.fixture
def study(tmp_path):
    return parse_study(TEXT, tmp_path)


def fill(study, out, per_part=1, which=None):
    """Write the study's runs with the store's own API, ``per_part`` runs per part file."""
    store = results.open_store(study, out, resume=True)
    store.acquire()
    store.begin(backend="test")
    for i, (run_id, spec) in enumerate(zip(store.run_ids, study.specs, strict=True)):
        if which is None or i in which:
            store.add(run_id, fake_run(spec))
            if len(store.buffered) >= per_part:
                store.flush()
    store.flush()
    store.finish("complete")
    store.release()
    return store


def expected_frame(study):
    return pd.concat([results.run_frame(s, fake_run(s)) for s in study.specs], ignore_index=True)


def write_format_1(study, out):
    """A results folder as the previous version wrote it: one file per run, every column."""
    root = Path(out) / study.name
    (root / "runs").mkdir(parents=True)
    for spec in study.specs:
        table = pa.Table.from_pandas(results.run_frame(spec, fake_run(spec)),
                                     preserve_index=False)
        pq.write_table(table, root / "runs" / f"{spec.run_id}.parquet")
    manifest = {"study": study.name, "study_hash": study.hash, "study_text": study.text,
                "package_version": tamerbench.__version__, "status": "complete",
                "runs": len(study.specs), "run_ids": [s.run_id for s in study.specs],
                "sessions": [{"status": "complete", "package_version": tamerbench.__version__}]}
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


# --- columns -----------------------------------------------------------------------------------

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


@pytest.mark.parametrize("per_part", [1, 3, 100])
def test_load_returns_one_tidy_frame_in_study_order(study, tmp_path, per_part):
    store = fill(study, tmp_path / "out", per_part=per_part)
    frame = results.load(store.root)
    assert set(DESIGN_COLUMNS) <= set(frame.columns)
    assert len(frame) == len(study.specs) * 5
    assert list(dict.fromkeys(frame["run_id"])) == [s.run_id for s in study.specs]
    assert frame["condition"].unique().tolist() == list(study.conditions)
    pd.testing.assert_frame_equal(frame, expected_frame(study), check_dtype=False)
    assert list(frame.columns) == list(expected_frame(study).columns)


def test_parameters_are_stored_once_per_run(study, tmp_path):
    store = fill(study, tmp_path / "out", per_part=4)
    params = pq.read_table(store.root / "params.parquet")
    assert params.num_rows == len(study.specs)
    assert params.column("run_id").to_pylist() == store.run_ids
    (part,) = results.part_files(store.root)
    table = pq.read_table(part)
    assert table.column_names == ["run_id", *results.RECORD_COLUMNS, "terminated", "truncated",
                                  "extra_metric"]
    meta = table.schema.metadata
    assert json.loads(meta[b"tamerbench.runs"]) == {r: 5 for r in store.run_ids}
    assert meta[b"tamerbench.checksum"].decode() == results.checksum(
        table.replace_schema_metadata({}))


def test_column_types_are_promoted_once_over_all_runs(tmp_path):
    study = parse_study(TRAINED, tmp_path)
    frame = results.load(fill(study, tmp_path / "out").root)  # one run per part
    assert frame["trainer_delay_median"].isna().sum() == 10  # the SARSA-only runs
    assert frame["trainer_delay_median"].dtype == np.float64
    mixed = [c for c in frame.columns if frame[c].notna().any() and frame[c].isna().any()]
    for c in mixed:  # every column with gaps has one type, not object of floats and Nones
        assert frame[c].dtype != object or frame[c].dropna().map(type).eq(str).all(), c


def test_manifest_has_provenance(study, tmp_path):
    store = fill(study, tmp_path / "out")
    m = results.load_manifest(store.root)
    assert m["study_text"] == TEXT and m["study_hash"] == study.hash
    assert m["runs"] == 4 and m["runs_done"] == 4 and m["status"] == "complete"
    assert m["package_version"] and "git_commit" in m and m["backend"] == "test"
    assert m["started"] and m["finished"] and m["run_ids"] == [s.run_id for s in study.specs]
    assert m["sessions"][0]["pid"] == os.getpid() and m["sessions"][0]["host"]


def test_writes_are_atomic_and_leave_no_temporary_files(study, tmp_path):
    store = fill(study, tmp_path / "out")
    leftovers = [p.name for p in store.root.rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []

    def broken(fh):
        fh.write(b"half a file")
        raise KeyboardInterrupt

    target = store.root / "episodes" / "partial.parquet"
    with pytest.raises(KeyboardInterrupt):
        results.atomic_write(target, broken)
    assert not target.exists() and list(store.root.rglob("*.tmp")) == []


def test_a_run_is_never_written_twice(study, tmp_path):
    store = fill(study, tmp_path / "out")
    files = results.run_files(store.root)
    store = results.open_store(study, tmp_path / "out", resume=True)
    store.acquire()
    store.check()
    store.add(store.run_ids[0], fake_run(study.specs[0]))
    assert store.buffered == [] and store.flush() is None
    store.release()
    assert results.run_files(store.root) == files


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


def test_run_files_without_manifest_are_refused(study, tmp_path):
    store = fill(study, tmp_path / "out")
    (store.root / "manifest.json").unlink()
    with pytest.raises(UserError, match="no manifest"):
        results.open_store(study, tmp_path / "out", resume=True)


def test_load_of_empty_and_missing_folders(study, tmp_path):
    store = results.open_store(study, tmp_path / "out")
    store.acquire()
    store.begin(backend="test")
    assert list(results.load(store.root).columns) == list(results.COLUMNS)
    store.release()
    with pytest.raises(UserError, match="not a results folder"):
        results.load(tmp_path / "nowhere")
    with pytest.raises(UserError, match="not a results folder"):
        results.load_manifest(tmp_path / "nowhere")


@pytest.mark.parametrize("text", ["[]", '"x"', '{"study": "store"}', "{not json",
                                  '{"study": "s", "study_hash": "h", "run_ids": [1], '
                                  '"sessions": []}'])
def test_a_malformed_manifest_is_bad_input(study, tmp_path, text):
    store = fill(study, tmp_path / "out")
    (store.root / "manifest.json").write_text(text)
    with pytest.raises(UserError, match="manifest"):
        results.load(store.root)
    with pytest.raises(UserError, match="manifest"):
        results.open_store(study, tmp_path / "out", resume=True)


# --- verification ------------------------------------------------------------------------------

def _rewrite(path: Path, table: pa.Table, fix_checksum: bool) -> None:
    meta = dict(table.schema.metadata)
    if fix_checksum:
        meta[b"tamerbench.checksum"] = results.checksum(table.replace_schema_metadata({})).encode()
    pq.write_table(table.replace_schema_metadata(meta), path)


def damage(root: Path, how: str) -> Path:
    """Damage the first part file of a folder the way a bad day would."""
    parts = results.part_files(root)
    path = parts[0]
    table = pq.read_table(path)
    if how == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif how == "garbage":
        path.write_bytes(os.urandom(path.stat().st_size))
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "short":  # a valid file with fewer episodes (checksum made to match)
        _rewrite(path, table.slice(0, 3), fix_checksum=True)
    elif how == "edited":  # one reward changed, checksum left alone
        reward = table.column("reward").to_numpy().copy()
        reward[0] += 1.0
        _rewrite(path, table.set_column(2, "reward", pa.array(reward)), fix_checksum=False)
    elif how == "no-column":
        _rewrite(path, table.drop_columns(["mean_beta"]), fix_checksum=True)
    elif how == "copy":  # another part's content under this name: its runs twice
        shutil.copyfile(parts[0], parts[1])
        return parts[1]
    else:
        raise ValueError(how)
    return path


REASONS = {"truncated": "unreadable", "garbage": "unreadable", "empty": "unreadable",
           "short": "has 3 episodes, expected 5", "edited": "checksum",
           "no-column": "missing column 'mean_beta'", "copy": "duplicate"}


@pytest.mark.parametrize("how", list(REASONS))
def test_damaged_files_fail_verification_and_are_named(study, tmp_path, how):
    store = fill(study, tmp_path / "out")
    path = damage(store.root, how)
    found = results.inspect(store.root)
    bad = {b.path.name: b.reason for b in found.bad}
    assert list(bad) == [path.name] and REASONS[how] in bad[path.name], bad
    assert len(found.done) == 3
    with pytest.raises(UserError, match=path.name) as err:
        results.load(store.root)
    assert "--skip-bad" in str(err.value) and "--resume" in str(err.value)
    got = results.read(store.root, skip_bad=True)
    assert got.frame["run_id"].nunique() == 3
    assert any(path.name in w and "left out" in w for w in got.warnings)
    assert any(w.startswith("UNFINISHED: 3 of 4 runs") for w in got.warnings)


def test_set_aside_moves_never_deletes(study, tmp_path):
    store = fill(study, tmp_path / "out")
    path = damage(store.root, "garbage")
    data = path.read_bytes()
    found = results.inspect(store.root)
    moved = results.set_aside(store.root, found.bad)
    assert moved[0]["file"] == f"episodes/{path.name}"
    assert (store.root / moved[0]["moved_to"]).read_bytes() == data and not path.exists()
    assert results.inspect(store.root).bad == []


# --- the old layout ----------------------------------------------------------------------------

def test_format_1_results_still_load_as_the_same_frame(study, tmp_path):
    root = write_format_1(study, tmp_path / "old")
    old = results.load(root)
    new = results.load(fill(study, tmp_path / "new", per_part=3).root)
    pd.testing.assert_frame_equal(old, new)
    pd.testing.assert_frame_equal(new, expected_frame(study), check_dtype=False)
    # the frame the previous version's load gave (each file to pandas, concatenated)
    before = pd.concat([pq.read_table(root / "runs" / f"{s.run_id}.parquet").to_pandas()
                        for s in study.specs], ignore_index=True)
    pd.testing.assert_frame_equal(new, before)


def test_format_1_swapped_and_short_files_are_detected(study, tmp_path):
    root = write_format_1(study, tmp_path / "old")
    a, b, c = (root / "runs" / f"{s.run_id}.parquet" for s in study.specs[:3])
    a_bytes = a.read_bytes()
    a.write_bytes(b.read_bytes())
    b.write_bytes(a_bytes)
    pq.write_table(pq.read_table(c).slice(0, 4), c)
    bad = {x.path.name: x.reason for x in results.inspect(root).bad}
    assert set(bad) == {a.name, b.name, c.name}
    assert "not " + a.stem in bad[a.name] and "4 episodes, expected 5" in bad[c.name]


def test_format_1_and_format_2_mixed_in_one_folder(study, tmp_path):
    root = write_format_1(study, tmp_path / "out")
    for s in study.specs[2:]:
        (root / "runs" / f"{s.run_id}.parquet").unlink()
    store = fill(study, tmp_path / "out", which={2, 3})
    assert store.root == root
    pd.testing.assert_frame_equal(results.load(root), expected_frame(study), check_dtype=False)


# --- the lock ----------------------------------------------------------------------------------

def test_one_writer_per_folder(study, tmp_path):
    first = results.open_store(study, tmp_path / "out")
    first.acquire()
    first.begin(backend="test")
    second = results.open_store(study, tmp_path / "out", resume=True)
    with pytest.raises(UserError, match=f"pid {os.getpid()} on host"):
        second.acquire()
    assert results.lock_holder(first.root)["pid"] == os.getpid()
    first.release()
    assert results.lock_holder(first.root) is None
    second.acquire()  # taken over once released (the kernel releases it when a holder dies)
    assert second.mark_dead_sessions() == 1
    assert second.manifest["sessions"][0]["status"] == "died"
    second.release()


# --- warnings ----------------------------------------------------------------------------------

def test_warnings_for_unfinished_failed_and_other_version(study, tmp_path):
    store = fill(study, tmp_path / "out", which={0, 1})
    m = results.load_manifest(store.root)
    m["sessions"][-1]["failures"] = [{"run_id": store.run_ids[3], "condition": "c",
                                      "error": "x"}]
    m["sessions"][-1]["package_version"] = "0.0.1"
    (store.root / "manifest.json").write_text(json.dumps(m))
    warnings = results.read(store.root).warnings
    assert warnings[0].startswith("UNFINISHED: 2 of 4 runs")
    assert any("1 run(s) failed in the last session" in w for w in warnings)
    assert any("written by tamerbench 0.0.1" in w for w in warnings)
    assert results.read(fill(study, tmp_path / "all").root).warnings == []


def test_nan_values_are_not_missing_columns_but_a_file_without_one_is(study, tmp_path):
    store = results.open_store(study, tmp_path / "out", resume=True)
    store.acquire()
    store.begin(backend="test")
    for i, (run_id, spec) in enumerate(zip(store.run_ids, study.specs, strict=True)):
        arrays = fake_run(spec)
        if i == 0:  # a value: e.g. no Ĥ, no phase 1
            arrays["extra_metric"] = np.full(len(arrays["episode"]), np.nan)
        if i == 1:  # a gap: a file written without the column
            del arrays["extra_metric"]
        store.add(run_id, arrays)
        store.flush()
    store.finish("complete")
    store.release()
    warnings = results.read(store.root).warnings
    assert warnings == ["column 'extra_metric' is missing in 1 of 4 runs (left empty)"]


# --- the report of damaged or partial results --------------------------------------------------

def test_report_refuses_damaged_files_or_warns_with_skip_bad(tmp_path, capsys):
    from tamerbench import cli

    study = parse_study(TEXT.replace("runs = 2", "runs = 8"), tmp_path)
    store = fill(study, tmp_path / "out", which=set(range(15)))
    bad = damage(store.root, "truncated")
    out = tmp_path / "report"
    assert cli.main(["report", str(store.root), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and bad.name in err and "--skip-bad" in err
    assert not out.exists()
    assert cli.main(["report", str(store.root), "--out", str(out), "--skip-bad"]) == 0
    err = capsys.readouterr().err
    assert "warning: 1 results file(s) fail verification" in err and bad.name in err
    assert "warning: UNFINISHED: 14 of 16 runs" in err
    md = (out / "report.md").read_text()
    top = md.split("## Methods")[0]
    assert "## Warnings: read these first" in top and bad.name in top and "UNFINISHED" in top


def test_a_damaged_params_table_is_refused_then_rewritten_from_the_study(study, tmp_path):
    store = fill(study, tmp_path / "out")
    (store.root / "params.parquet").write_bytes(b"garbage")
    with pytest.raises(UserError, match="params.parquet: unreadable.*--resume"):
        results.load(store.root)
    again = results.open_store(study, tmp_path / "out", resume=True)
    again.acquire()
    assert again.ensure_params()[0]["moved_to"] == "set-aside/params.parquet"
    again.release()
    pd.testing.assert_frame_equal(results.load(store.root), expected_frame(study),
                                  check_dtype=False)


def test_take_rows_by_stretches_equals_a_take():
    """Rows in a few consecutive stretches (runs stored together) are sliced, others taken;
    either way the table is exactly ``table.take(rows)``."""
    rng = np.random.default_rng(3)
    n = 400
    table = pa.table({"a": np.arange(n), "b": rng.normal(size=n),
                      "s": pa.array([f"r{i % 7}" for i in range(n)]),
                      "t": pa.array([i % 3 == 0 for i in range(n)])})
    table = pa.concat_tables([table.slice(0, 150), table.slice(150)])  # two chunks, as files
    blocks = np.split(np.arange(n), [40, 90, 200, 260, 333])
    stretched = np.concatenate([blocks[i] for i in rng.permutation(len(blocks))])
    for rows in (stretched, rng.permutation(n), np.arange(n), np.arange(0)):
        got = results._take_rows(table, rows)
        assert got.equals(table.take(pa.array(rows, type=pa.int64()))), rows[:10]
