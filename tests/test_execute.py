"""Execution: every run exactly once, identical on every backend, resumable, interruptible."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from tamerbench import cli, execute, results
from tamerbench.errors import UserError
from tamerbench.execute import StudyFailed, batches, run_study
from tamerbench.progress import Progress
from tamerbench.study import load_study

DATA = Path(__file__).parent / "data"
sys.path.insert(0, str(DATA))
import fake_run  # noqa: E402
from fake_run import CrashOnce, RecordNode  # noqa: E402

fake = fake_run.fake_run

STUDY = """
[study]
name = "tiny"
description = "execution tests"
seed = 11
runs = {runs}
episodes = 20

[defaults]
task = "mountain_car"
sarsa.rbf_per_dim = 8

[grid]
technique = ["sarsa", "action_biasing"]
"sarsa.alpha" = [0.1, 0.2]
"""


def study_file(tmp_path: Path, runs: int = 4) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(STUDY.format(runs=runs))
    return path


def mtimes(root: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}


def serial_reference(tmp_path: Path, path: Path, run_fn=fake) -> pd.DataFrame:
    root = run_study(load_study(path), tmp_path / "ref", backend="serial", run_fn=run_fn,
                     progress=False)
    return results.load(root)


def assert_same_runs(frame: pd.DataFrame, reference: pd.DataFrame) -> None:
    assert frame.groupby("run_id").size().eq(20).all()
    pd.testing.assert_frame_equal(frame, reference)


class Counting:
    """fake_run that counts its calls; optionally fails on some runs."""

    def __init__(self, fail: Exception | type[BaseException] | None = None, after: int = 0):
        self.calls, self.fail, self.after = 0, fail, after

    def __call__(self, spec):
        self.calls += 1
        if self.fail is not None and self.calls > self.after:
            raise self.fail
        return fake(spec)


# --- serial ------------------------------------------------------------------------------------

def test_serial_runs_everything_once_and_resume_does_nothing(tmp_path):
    study = load_study(study_file(tmp_path))
    count = Counting()
    root = run_study(study, tmp_path / "out", backend="serial", run_fn=count, progress=False)
    assert count.calls == len(study.specs) == 16
    assert len(results.run_files(root)) == 16
    before = mtimes(root)
    again = Counting(fail=AssertionError("must not run"))
    run_study(study, tmp_path / "out", backend="serial", resume=True, run_fn=again)
    assert again.calls == 0 and mtimes(root) == before
    with pytest.raises(UserError, match="--resume"):
        run_study(study, tmp_path / "out", backend="serial", run_fn=again)


def test_ctrl_c_leaves_whole_files_and_resume_finishes(tmp_path, monkeypatch, capsys):
    path = study_file(tmp_path)
    out = tmp_path / "out"
    interrupting = Counting(KeyboardInterrupt, after=5)
    monkeypatch.setattr(execute, "default_run_fn", lambda: interrupting)
    assert cli.main(["run", str(path), "--out", str(out), "--backend", "serial"]) == 130
    root = out / "tiny"
    assert len(results.run_files(root)) == 5
    assert list(root.rglob("*.tmp")) == []
    assert results.load_manifest(root)["status"] == "interrupted"
    assert cli.main(["run", str(path), "--out", str(out), "--backend", "serial"]) == 2
    assert "--resume" in capsys.readouterr().err
    monkeypatch.setattr(execute, "default_run_fn", lambda: fake)
    assert cli.main(["run", str(path), "--out", str(out), "--backend", "serial",
                     "--resume"]) == 0
    assert_same_runs(results.load(root), serial_reference(tmp_path, path))
    manifest = results.load_manifest(root)
    assert manifest["status"] == "complete" and len(manifest["sessions"]) == 2


def test_failing_runs_exit_1_and_the_others_are_written(tmp_path, monkeypatch, capsys):
    path = study_file(tmp_path)
    study = load_study(path)
    bad = {study.specs[3].run_id}

    def flaky(spec):
        if spec.run_id in bad:
            raise RuntimeError("engine exploded")
        return fake(spec)

    monkeypatch.setattr(execute, "default_run_fn", lambda: flaky)
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--backend", "serial"]) == 1
    err = capsys.readouterr().err
    assert "1 of 16 runs failed" in err and "engine exploded" in err
    manifest = results.load_manifest(out / "tiny")
    assert manifest["status"] == "failed" and manifest["sessions"][0]["failures"]
    assert len(results.run_files(out / "tiny")) == 15
    with pytest.raises(StudyFailed):
        run_study(study, out, backend="serial", resume=True, run_fn=flaky, progress=False)
    run_study(study, out, backend="serial", resume=True, run_fn=fake, progress=False)
    assert len(results.run_files(out / "tiny")) == 16


def test_bad_options_write_nothing(tmp_path):
    study = load_study(study_file(tmp_path))
    for kwargs in ({"workers": 0}, {"backend": "dask"}):
        with pytest.raises(UserError):
            run_study(study, tmp_path / "out", run_fn=fake, **kwargs)
    assert not (tmp_path / "out").exists()


def test_cli_run_with_the_real_engine(tmp_path, capsys):
    path = study_file(tmp_path, runs=2)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--backend", "serial"]) == 0
    assert "results:" in capsys.readouterr().out
    frame = results.load(tmp_path / "out" / "tiny")
    assert len(frame) == 8 * 20 and frame["episode"].max() == 20
    assert (frame["steps"] > 0).all()


# --- batching and progress ---------------------------------------------------------------------

def test_batches(tmp_path):
    specs = load_study(study_file(tmp_path, runs=25)).specs  # 100 runs of <= 10,000 steps
    groups = batches(specs, slots=2, task_seconds=4.0, speed=1e6)
    assert [s for g in groups for s in g] == list(specs)
    assert max(len(g) for g in groups) == 13  # ceil(100 / (4 tasks x 2 slots))
    assert len(batches(specs, slots=2, task_seconds=0.035, speed=1e6)[0]) == 3
    assert all(len(g) == 1 for g in batches(specs, slots=2, task_seconds=1e-9))


def test_progress_plain_lines_every_interval():
    now = [0.0]
    stream = io.StringIO()
    prog = Progress(4, stream=stream, live=False, interval=10.0, clock=lambda: now[0])
    now[0] = 5.0
    prog.update(1, 1_000_000)
    assert stream.getvalue() == ""
    now[0] = 10.0
    prog.update(1, 1_000_000)
    prog.close()
    lines = stream.getvalue().splitlines()
    assert lines == ["2/4 runs  elapsed 0:00:10  ETA 0:00:10  200.00k steps/s"] * 2


def test_progress_live_bar_and_silence():
    stream = io.StringIO()
    prog = Progress(2, stream=stream, live=True, clock=lambda: 1.0)
    prog.update(1, 10)
    prog.close()
    assert stream.getvalue().startswith("\r[############............] 1/2 runs")
    quiet = io.StringIO()
    prog = Progress(2, enabled=False, stream=quiet)
    prog.update(2, 10)
    prog.close()
    assert quiet.getvalue() == ""


# --- Ray ---------------------------------------------------------------------------------------

@pytest.fixture
def by_value():
    """Ship the test run functions to Ray workers by value (they cannot import tests/)."""
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(fake_run)
    yield
    ray.cloudpickle.unregister_pickle_by_value(fake_run)


@pytest.mark.slow
def test_ray_matches_serial_with_the_real_engine_and_resume_is_a_no_op(tmp_path, monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    path = study_file(tmp_path)
    from tamerbench.run import run

    reference = serial_reference(tmp_path, path, run_fn=run)
    study = load_study(path)
    root = run_study(study, tmp_path / "out", backend="ray", workers=2, progress=False)
    assert_same_runs(results.load(root), reference)
    assert results.load_manifest(root)["backend"] == "ray"
    before = mtimes(root)
    run_study(study, tmp_path / "out", backend="ray", resume=True,
              run_fn=Counting(fail=AssertionError("must not run")))
    assert mtimes(root) == before


@pytest.mark.slow
def test_a_killed_worker_is_retried_and_every_run_is_written_once(tmp_path, monkeypatch,
                                                                   by_value):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    path = study_file(tmp_path)
    study = load_study(path)
    victims = (study.specs[1].run_id, study.specs[-1].run_id)
    markers = tmp_path / "markers"
    markers.mkdir()
    root = run_study(study, tmp_path / "out", backend="ray", workers=2,
                     run_fn=CrashOnce(markers, victims), progress=False)
    for run_id in victims:
        pids = (markers / f"{run_id}.calls").read_text().split()
        assert len(pids) == 2 and pids[0] != pids[1]  # the first worker died
    assert_same_runs(results.load(root), serial_reference(tmp_path, path))
    assert sorted(p.stem for p in results.run_files(root)) == sorted(s.run_id for s in study.specs)


@pytest.mark.slow
def test_a_two_node_cluster_gives_the_serial_results(tmp_path, monkeypatch, by_value):
    from ray.cluster_utils import Cluster

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    path = study_file(tmp_path, runs=2)
    markers = tmp_path / "nodes"
    markers.mkdir()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        address = cluster.address
        root = run_study(load_study(path), tmp_path / "out", address=address,
                         run_fn=RecordNode(markers), progress=False)
    finally:
        cluster.shutdown()
    nodes = {p.read_text() for p in markers.iterdir()}
    assert len(nodes) == 2
    assert_same_runs(results.load(root), serial_reference(tmp_path, path))
    assert results.load_manifest(root)["sessions"][0]["address"] == address


@pytest.mark.slow
def test_sigint_under_ray_exits_130_and_resume_completes(tmp_path, monkeypatch):
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    path = study_file(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(DATA / "interrupt_driver.py"), str(path),
                             str(out)], env=env, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not results.run_files(out / "tiny") and time.monotonic() < deadline:
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    root = out / "tiny"
    done = len(results.run_files(root))
    assert 0 < done < 16 and list(root.rglob("*.tmp")) == []
    assert results.load_manifest(root)["status"] == "interrupted"
    run_study(load_study(path), out, backend="serial", resume=True, run_fn=fake, progress=False)
    assert_same_runs(results.load(root), serial_reference(tmp_path, path))


def test_an_unreachable_address_fails_fast_as_bad_input(tmp_path, monkeypatch):
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    study = load_study(study_file(tmp_path))
    with pytest.raises(UserError, match="cannot reach a Ray head"):
        run_study(study, tmp_path / "out", address=f"127.0.0.1:{port}", run_fn=fake)
    assert not (tmp_path / "out").exists()


def test_cli_refuses_results_of_a_different_study_text(tmp_path, monkeypatch, capsys):
    path = study_file(tmp_path, runs=1)
    out = tmp_path / "out"
    monkeypatch.setattr(execute, "default_run_fn", lambda: fake)
    assert cli.main(["run", str(path), "--out", str(out), "--backend", "serial"]) == 0
    before = mtimes(out)
    path.write_text(path.read_text().replace("episodes = 20", "episodes = 30"))
    for extra in ([], ["--resume"]):
        assert cli.main(["run", str(path), "--out", str(out), "--backend", "serial", *extra]) == 2
        assert "different study text" in capsys.readouterr().err
    assert mtimes(out) == before
