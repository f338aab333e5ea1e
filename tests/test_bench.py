"""``tamerbench bench`` and scripts/time_studies.py: rows, fields, what is measured once."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest
from numba.core import config as numba_config

from tamerbench import bench

ROOT = Path(__file__).resolve().parent.parent
ROW_FIELDS = {"name", "label", "path", "steps_per_s", "median_steps_per_s", "steps"}


def _time_studies():
    spec = importlib.util.spec_from_file_location("time_studies",
                                                  ROOT / "scripts" / "time_studies.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["time_studies"] = mod  # as an import would (the script ships itself to Ray)
    spec.loader.exec_module(mod)
    return mod


def test_cart_pole_knn_rows_exist_and_use_knn():
    for name, mode in (("cp-seq-ab-knn-8^4", "sequential"), ("cp-sim-ab-knn-8^4", "simultaneous")):
        spec = bench.CONFIGS[name][1]
        assert (spec.task, spec.mode, spec.hhat.kind) == ("cart_pole", mode, "knn")
        assert spec.trainer.preset == "typical" and spec.train_episodes > 0


def _fake_children(calls, compiled_marker=True, gate=None):
    """A stand-in for ``bench._child``: the compile processes are recorded in ``calls``."""

    def fake_child(names, episodes, env):
        if env.get("NUMBA_DISABLE_JIT") == "1":  # the pure-Python row
            return {"steps": 10, "seconds": 1.0, "total": 1.0}
        if gate is not None:
            assert gate.wait(60), "the rows did not run while the compile processes did"
        calls.append((tuple(names), episodes, env.get("NUMBA_CACHE_DIR")))
        if len(calls) == 1 and compiled_marker:  # the cold process compiles into its cache
            (Path(env["NUMBA_CACHE_DIR"]) / "mod" / "f.nbi").parent.mkdir()
            (Path(env["NUMBA_CACHE_DIR"]) / "mod" / "f.nbi").write_text("compiled")
        return {"steps": 10, "seconds": 3.0 if len(calls) == 1 else 0.5, "total": 4.0}

    return fake_child


def test_compile_is_measured_once_for_all_rows(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "user"))
    monkeypatch.setattr(bench, "_child", _fake_children(calls))
    # this process's cache lacks the loop (numba's own cache folder is fixed at import, so
    # the variable above does not empty it): the compiled rows wait for the compile processes
    monkeypatch.setattr(bench, "loop_cached", lambda: False)
    measured = []

    def fake_measure(spec, repeats):
        measured.append(len(calls))
        return {"steps_per_s": 1.0, "median_steps_per_s": 1.0, "steps": 1}

    monkeypatch.setattr(bench, "measure", fake_measure)
    names = ["mc-sarsa-8x8", "cp-sarsa-8^4", "cp-sim-ab-knn-8^4"]
    rows = bench.bench(names)
    assert [r["name"] for r in rows] == names + ["mc-sarsa-8x8"]  # and the pure-Python row
    assert measured == [2, 2, 2]
    # one cold and one warm process, each running every measured configuration, same cache
    assert [c[0] for c in calls] == [tuple(names)] * 2
    assert calls[0][2] == calls[1][2] is not None
    assert calls[0][2] != str(tmp_path / "user")
    # what the cold process compiled joined this process's cache: the rows load it
    assert (tmp_path / "user" / "mod" / "f.nbi").read_text() == "compiled"
    compiled = [r for r in rows if r["path"] == "compiled"]
    assert all((r["compile_s"], r["load_s"]) == (3.0, 0.5) for r in compiled)
    assert all(ROW_FIELDS <= set(r) for r in compiled)
    assert {"name", "label", "path", "steps_per_s", "steps"} <= set(rows[-1])


def test_rows_run_beside_the_compile_processes_when_the_loop_is_cached(monkeypatch, tmp_path):
    import threading

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "user"))
    monkeypatch.setattr(bench, "loop_cached", lambda: True)
    calls, gate = [], threading.Event()
    monkeypatch.setattr(bench, "_child", _fake_children(calls, gate=gate))

    def fake_measure(spec, repeats):
        gate.set()  # the compile processes may only finish once a row has been measured
        return {"steps_per_s": 1.0, "median_steps_per_s": 1.0, "steps": 1}

    monkeypatch.setattr(bench, "measure", fake_measure)
    rows = bench.bench(["cp-sarsa-8^4"])
    assert len(calls) == 2
    assert (rows[0]["compile_s"], rows[0]["load_s"]) == (3.0, 0.5)


@pytest.mark.skipif(numba_config.DISABLE_JIT, reason="numba's cache needs compiled code")
def test_loop_cached_reads_numba_s_index(monkeypatch, tmp_path):
    from tamerbench.engine.loop import run
    from tamerbench.spec import RunSpec, SarsaParams

    run(RunSpec(task="mountain_car", episodes=1, sarsa=SarsaParams(rbf_per_dim=4)))
    assert bench.loop_cached()  # the run loaded or compiled the loop into the cache
    monkeypatch.setattr(numba_config, "CACHE_DIR", str(tmp_path))  # an empty cache
    assert not bench.loop_cached()


def test_no_compile_leaves_compile_fields_out(monkeypatch):
    monkeypatch.setattr(bench, "_child", lambda *a: pytest.fail("no subprocess expected"))
    monkeypatch.setattr(bench, "measure", lambda spec, repeats: {
        "steps_per_s": 2.0, "median_steps_per_s": 2.0, "steps": 4})
    rows = bench.bench(["cp-seq-ab-knn-8^4"], compile_time=False)
    assert [r["name"] for r in rows] == ["cp-seq-ab-knn-8^4"]
    assert "compile_s" not in rows[0] and ROW_FIELDS <= set(rows[0])
    assert "cp-seq-ab-knn-8^4" in bench.format_table(rows)


def test_knn_rows_measure_real_runs():
    rows = bench.bench(["cp-seq-ab-knn-8^4", "cp-sim-ab-knn-8^4"], quick=True,
                       compile_time=False)
    assert [r["name"] for r in rows] == ["cp-seq-ab-knn-8^4", "cp-sim-ab-knn-8^4"]
    assert all(r["steps"] > 0 and r["steps_per_s"] > 0 for r in rows)
    json.dumps(rows)


def test_time_split_adds_up_to_workers_times_wall():
    ts = _time_studies()
    # worker 1: runs 1-3 s and 3.5-6 s; worker 2: 2-5 s; study from 0 to 10 s on 3 slots
    per = {1: [(1.0, 3.0, 1.5), (3.5, 6.0, 2.0)], 2: [(2.0, 5.0, 2.5)]}
    out = ts.split(per, start=0.0, end=10.0, workers=3)
    assert out["compute_s"] == pytest.approx(7.5)
    assert out["compute_cpu_s"] == pytest.approx(6.0)
    assert out["first_s"] == pytest.approx(3.0)
    assert out["tail_s"] == pytest.approx(9.0)
    assert out["idle_s"] == pytest.approx(10.0)
    assert out["ray_s"] == pytest.approx(0.5)  # the gap between worker 1's runs
    total = out["compute_s"] + out["first_s"] + out["tail_s"] + out["idle_s"] + out["ray_s"]
    assert total == pytest.approx(30.0)
    assert out["ray_share"] == pytest.approx(3.5 / 30)
    assert out["tail_share"] == pytest.approx(19.0 / 30)


@pytest.mark.slow
def test_time_studies_runs_a_study_on_ray(capsys):
    ts = _time_studies()
    assert ts.main(["--workers", "1", "--max-runs", "2", "--json",
                    str(ROOT / "studies" / "paper-sim-mc.toml")]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["studies"]
    from tamerbench.harness.study import load_study

    conditions = len(load_study(ROOT / "studies" / "paper-sim-mc.toml").conditions)  # 5 > 2
    assert row["study"] == "paper-sim-mc" and row["runs"] == conditions and row["steps"] > 0
    assert row["compute_s"] > 0 and 0 <= row["ray_share"] <= 1


def test_cutoff_rows_differ_from_their_base_row_only_in_the_cutoff():
    from dataclasses import replace

    for name, base in (("cp-sarsa-8^4-cutoff-1e-3", "cp-sarsa-8^4"),
                       ("cp-seq-ab-knn-8^4-cutoff-1e-3", "cp-seq-ab-knn-8^4")):
        spec, ref = bench.CONFIGS[name][1], bench.CONFIGS[base][1]
        assert spec.sarsa.cutoff == 1e-3 != ref.sarsa.cutoff
        assert replace(spec, sarsa=ref.sarsa) == ref


def test_table_columns_stay_aligned_with_long_row_names():
    rows = [{"name": n, "path": "compiled", "steps_per_s": 123456.0}
            for n in ("mc-sarsa-8x8", "cp-seq-ab-knn-8^4-cutoff-1e-3")]
    lines = bench.format_table(rows).splitlines()
    assert len({len(line) for line in lines}) == 1
    assert len({line.index("compiled") for line in lines[2:]}) == 1


COMPARE_STUDY = """
[study]
name = "compare"
description = "compare_checkouts test"
seed = 5
runs = 1
episodes = 5

[defaults]
task = "cart_pole"
sarsa.rbf_per_dim = 3

[[conditions]]
technique = "sarsa"
"""


def _compare(tmp_path: Path, base: Path) -> list[str]:
    import os
    import subprocess

    study = tmp_path / "compare.toml"
    study.write_text(COMPARE_STUDY)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")  # pure Python: no compile of two copies
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "compare_checkouts.py"),
                          str(study), "--base", str(base), "--rounds", "1"], env=env,
                         capture_output=True, text=True, timeout=300, check=True).stdout
    return [line for line in out.splitlines() if line.startswith("| sarsa |")]


def test_compare_checkouts_sees_same_and_different_records(tmp_path):
    """Against itself the records are the same bits; against other physics they are not."""
    (row,) = _compare(tmp_path, ROOT)
    assert row.endswith("| yes |"), row
    other = tmp_path / "other"
    shutil.copytree(ROOT / "tamerbench", other / "tamerbench",
                    ignore=shutil.ignore_patterns("__pycache__"))
    pole = other / "tamerbench" / "tasks" / "cart_pole.py"
    text = pole.read_text()
    assert "GRAVITY = 9.8\n" in text
    pole.write_text(text.replace("GRAVITY = 9.8\n", "GRAVITY = 40.0\n"))
    (row,) = _compare(tmp_path, other)
    assert row.endswith("| NO |"), row
