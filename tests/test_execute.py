"""Execution: every run exactly once, identical on every backend, resumable, interruptible."""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet
import pytest

from tamerbench import cli
from tamerbench.base.errors import UserError
from tamerbench.harness import execute, results
from tamerbench.harness.execute import StudyFailed, batches, run_study
from tamerbench.harness.progress import Progress
from tamerbench.harness.study import load_study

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


def counted(tmp_path: Path, **kwargs) -> fake_run.Counted:
    return fake_run.Counted(tmp_path / f"calls-{len(list(tmp_path.glob('calls-*')))}.log",
                            **kwargs)


def driver(*args: str, fn: str = "fake", log: Path | str = "-", prefix: tuple = (),
           ready: bool = False, **kwargs) -> subprocess.Popen:
    """``tamerbench ARGS`` in a new process with the fake run function ``fn`` (``ready``:
    it prints ``ready`` on stdout once imported)."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    if ready:
        env["CLI_DRIVER_READY"] = "1"
    return subprocess.Popen([*prefix, sys.executable, str(DATA / "cli_driver.py"), fn, str(log),
                             *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kwargs)


def finish(proc: subprocess.Popen, timeout: float = 120) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


def wait_for(condition, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out waiting"
        time.sleep(0.1)


def run_args(path: Path, out: Path, *extra: str) -> list[str]:
    return ["run", str(path), "--out", str(out), "--backend", "serial", *extra]


# --- serial ------------------------------------------------------------------------------------

def test_serial_runs_everything_once_and_resume_does_nothing(tmp_path):
    study = load_study(study_file(tmp_path))
    count = counted(tmp_path)
    root = run_study(study, tmp_path / "out", backend="serial", run_fn=count, progress=False)
    assert sorted(fake_run.calls(count.log)) == sorted(s.run_id for s in study.specs)
    assert results.load(root)["run_id"].nunique() == 16
    before = mtimes(root)
    again = counted(tmp_path)
    run_study(study, tmp_path / "out", backend="serial", resume=True, run_fn=again)
    assert fake_run.calls(again.log) == [] and mtimes(root) == before
    with pytest.raises(UserError, match="--resume"):
        run_study(study, tmp_path / "out", backend="serial", run_fn=again)


def test_extend_keeps_the_runs_a_widened_study_still_contains(tmp_path):
    """A grid widened by one alpha: --extend runs only the 8 new runs; the folder then equals
    a fresh run of the new text, and the earlier text is kept in the manifest."""
    path, out = study_file(tmp_path), tmp_path / "out"
    first = load_study(path)
    root = run_study(first, out, backend="serial", run_fn=fake, progress=False)
    wider = STUDY.format(runs=4).replace('[0.1, 0.2]', '[0.1, 0.2, 0.3]')
    path.write_text(wider)
    with pytest.raises(UserError, match="different study text.*--extend"):
        run_study(load_study(path), out, backend="serial", resume=True, run_fn=fake,
                  progress=False)
    count = counted(tmp_path)
    run_study(load_study(path), out, backend="serial", extend=True, run_fn=count,
              progress=False)
    new = {s.run_id for s in load_study(path).specs} - {s.run_id for s in first.specs}
    assert sorted(fake_run.calls(count.log)) == sorted(new) and len(new) == 8
    m = results.load_manifest(root)
    assert m["study_hash"] == load_study(path).hash and m["study_text"] == wider
    assert m["extended"][0]["from_study_hash"] == first.hash and m["status"] == "complete"
    assert not (root / "set-aside").exists()  # the earlier params are replaced, not suspect
    assert_same_runs(results.load(root), serial_reference(tmp_path, path))


def test_extend_records_a_text_that_only_edits_a_comment(tmp_path):
    """A complete folder, its study file's comment and description edited: --extend runs
    nothing but the manifest takes the new text (the earlier one kept under ``extended``),
    so a later --resume of the edited file is accepted."""
    path, out = study_file(tmp_path), tmp_path / "out"
    first = load_study(path)
    root = run_study(first, out, backend="serial", run_fn=fake, progress=False)
    edited = "# widened later, perhaps\n" + STUDY.format(runs=4).replace(
        '"execution tests"', '"execution tests, edited"')
    path.write_text(edited)
    count = counted(tmp_path)
    run_study(load_study(path), out, backend="serial", extend=True, run_fn=count,
              progress=False)
    assert fake_run.calls(count.log) == []
    m = results.load_manifest(root)
    assert m["study_hash"] == load_study(path).hash and m["study_text"] == edited
    assert m["description"] == "execution tests, edited"
    assert [(e["from_study_hash"], e["from_study_text"]) for e in m["extended"]] == \
        [(first.hash, first.text)]
    assert m["status"] == "complete"
    again = counted(tmp_path)
    run_study(load_study(path), out, backend="serial", resume=True, run_fn=again,
              progress=False)
    assert fake_run.calls(again.log) == []
    assert len(results.load_manifest(root)["extended"]) == 1


def test_extend_refuses_a_text_that_drops_or_changes_held_runs(tmp_path):
    path, out = study_file(tmp_path), tmp_path / "out"
    root = run_study(load_study(path), out, backend="serial", run_fn=fake, progress=False)
    before = mtimes(root)
    path.write_text(STUDY.format(runs=4).replace("seed = 11", "seed = 12"))
    code = cli.main(run_args(path, out, "--extend"))
    assert code == 2 and mtimes(root) == before


def test_ctrl_c_in_a_long_serial_run_exits_130_with_whole_files(tmp_path):
    """The run never returns (it loops in C); SIGINT must still stop the study at once."""
    path, out = study_file(tmp_path), tmp_path / "out"
    proc = driver(*run_args(path, out), fn="spin", log=tmp_path / "spinning")
    try:
        wait_for(lambda: (tmp_path / "spinning").exists() or proc.poll() is not None)
        proc.send_signal(signal.SIGINT)
        code, err = finish(proc, timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 130, err
    root = out / "tiny"
    assert results.load(root)["run_id"].nunique() == 8  # the 8 finished runs were written
    assert list(root.rglob("*.tmp")) == []
    assert results.load_manifest(root)["status"] == "interrupted"
    run_study(load_study(path), out, backend="serial", resume=True, run_fn=fake, progress=False)
    assert_same_runs(results.load(root), serial_reference(tmp_path, path))
    assert len(results.load_manifest(root)["sessions"]) == 2


def test_failing_runs_exit_1_and_the_others_are_written(tmp_path, monkeypatch, capsys):
    path = study_file(tmp_path)
    study = load_study(path)
    flaky = counted(tmp_path, fail_on=(study.specs[3].run_id,))
    monkeypatch.setattr(execute, "default_run_fn", lambda: flaky)
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--backend", "serial"]) == 1
    err = capsys.readouterr().err
    assert "1 of 16 runs failed" in err and "engine exploded" in err
    manifest = results.load_manifest(out / "tiny")
    assert manifest["status"] == "failed" and manifest["sessions"][0]["failures"]
    assert results.load(out / "tiny")["run_id"].nunique() == 15
    with pytest.raises(StudyFailed):
        run_study(study, out, backend="serial", resume=True, run_fn=flaky, progress=False)
    run_study(study, out, backend="serial", resume=True, run_fn=fake, progress=False)
    assert_same_runs(results.load(out / "tiny"), serial_reference(tmp_path, path))


def test_a_run_that_kills_its_process_fails_alone(tmp_path):
    study = load_study(study_file(tmp_path, runs=1))
    markers = tmp_path / "m"
    markers.mkdir()
    victim = study.specs[1].run_id
    with pytest.raises(StudyFailed, match="1 of 4 runs failed.*process died"):
        run_study(study, tmp_path / "out", backend="serial", progress=False,
                  run_fn=CrashOnce(markers, (victim,)))
    assert results.load(tmp_path / "out" / "tiny")["run_id"].nunique() == 3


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


def _imported_in_fresh_python(code: str, names: str, timeout: float = 600) -> list[str]:
    """Run ``code`` in a fresh interpreter; which of the modules ``names`` it imported.

    ``names`` is a Python expression, a predicate on a module name (variable ``m``).
    """
    probe = f"{code}; import sys; print(sorted(m for m in sys.modules if {names}))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, done.stderr
    return eval(done.stdout.strip())  # noqa: S307 - a list literal printed by the probe


def test_the_serial_driver_leaves_the_engine_to_its_child(tmp_path):
    """A serial run of the real engine: the driver never imports numba (its child does,
    at start-up, while the driver opens the folder), and the rows are those of a run in
    this process."""
    path, out = study_file(tmp_path, runs=1), tmp_path / "out"
    code = ("from tamerbench.harness.execute import run_study; "
            "from tamerbench.harness.study import load_study; "
            f"run_study(load_study({str(path)!r}), {str(out)!r}, backend='serial', "
            "progress=False)")
    assert _imported_in_fresh_python(
        code, "m.split('.')[0] == 'numba' or m == 'tamerbench.engine.loop'") == []
    from tamerbench.engine.loop import run

    study = load_study(path)
    frame = results.load(out / "tiny").sort_values(["run_id", "episode"], ignore_index=True)
    for spec in study.specs:
        rows = frame[frame["run_id"] == spec.run_id]
        np.testing.assert_array_equal(rows["reward"].to_numpy(), run(spec)["reward"])


def test_the_serial_child_module_imports_neither_pandas_nor_the_engine():
    """The serial child starts light: its module needs numpy only, so the child spends its
    first moments importing the engine, not the results store."""
    heavy = "m in ('pandas', 'pyarrow', 'numba', 'tamerbench.harness.results', " \
        "'tamerbench.engine.loop')"
    assert _imported_in_fresh_python("import tamerbench.harness.child", heavy, 120) == []


def test_a_serial_run_whose_arrays_fail_the_check_fails_alone(tmp_path):
    """The driver checks the child's arrays (``results.check_arrays``) as a Ray worker does:
    a run without ``reward`` fails, the others are written."""
    path, out = study_file(tmp_path), tmp_path / "out"
    study = load_study(path)
    bad = {s.run_id for s in study.specs if s.sarsa.alpha == 0.1}
    with pytest.raises(StudyFailed) as info:
        run_study(study, out, backend="serial", run_fn=fake_run.NoRewardFor(0.1),
                  progress=False)
    assert {f["run_id"] for f in info.value.failures} == bad and 0 < len(bad) < len(study.specs)
    assert all("run returned no reward" in f["error"] for f in info.value.failures)
    assert set(results.load(out / "tiny")["run_id"]) == {s.run_id for s in study.specs} - bad


# --- damaged files, the lock -------------------------------------------------------------------

@pytest.mark.parametrize("how", ["truncated", "garbage", "short", "copy"])
def test_resume_sets_aside_damaged_files_and_reruns_exactly_their_runs(tmp_path, capsys, how):
    from test_results import damage

    path = study_file(tmp_path)
    study = load_study(path)
    root = run_study(study, tmp_path / "out", backend="serial", run_fn=fake, progress=False)
    parts = results.part_files(root)
    assert len(parts) == 1  # fast runs: one part; split it so one file holds a few runs
    store = results.open_store(study, tmp_path / "out", resume=True)
    store.acquire()
    table = pyarrow.parquet.read_table(parts[0])
    ids = list(dict.fromkeys(table.column("run_id").to_pylist()))
    parts[0].unlink()
    store.manifest = results.load_manifest(root)
    store.done = set()
    for group in (ids[:5], ids[5:]):
        for run_id in group:
            spec = next(s for s in study.specs if s.run_id == run_id)
            store.add(run_id, fake(spec))
        store.flush()
    store.release()
    bad = damage(root, how)
    lost = set(ids[:5]) if how != "copy" else set(ids[5:])
    count = counted(tmp_path)
    capsys.readouterr()
    run_study(study, tmp_path / "out", backend="serial", resume=True, run_fn=count,
              progress=False)
    err = capsys.readouterr().err
    assert f"episodes/{bad.name} fails verification" in err and "set-aside/" in err
    assert sorted(fake_run.calls(count.log)) == sorted(lost)
    assert (root / "set-aside" / bad.name).exists()
    assert_same_runs(results.load(root), serial_reference(tmp_path, path))
    session = results.load_manifest(root)["sessions"][-1]
    assert session["set_aside"][0]["file"] == f"episodes/{bad.name}"


def test_a_second_writer_exits_2_and_a_killed_one_is_taken_over(tmp_path):
    path, out = study_file(tmp_path), tmp_path / "out"
    first = driver(*run_args(path, out), fn="slow")
    try:
        wait_for(lambda: (results.lock_holder(out / "tiny") or {}).get("session"))
        second = driver(*run_args(path, out, "--resume"))
        code, err = finish(second, timeout=60)
        assert code == 2, err
        assert f"pid {first.pid} on host" in err and len(err.strip().splitlines()) == 1
        os.kill(first.pid, signal.SIGKILL)
        first.wait(timeout=30)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    root = out / "tiny"
    written = results.inspect(root).done
    log = tmp_path / "third.log"
    third = driver(*run_args(path, out, "--resume"), fn="counted", log=log)
    code, err = finish(third)
    assert code == 0, err
    assert "died without recording its end" in err
    assert_same_runs(results.load(root), serial_reference(tmp_path, path))
    calls = fake_run.calls(log)  # every run exactly once over both sessions
    assert len(calls) == len(set(calls)) and set(calls) == {
        s.run_id for s in load_study(path).specs} - written
    sessions = results.load_manifest(root)["sessions"]
    assert [s["status"] for s in sessions] == ["died", "complete"]


# --- I/O faults --------------------------------------------------------------------------------

def _unshare() -> None:
    if shutil.which("unshare") is None or subprocess.run(
            ["unshare", "-rm", "true"], capture_output=True).returncode != 0:
        pytest.skip("needs `unshare -rm` (user and mount namespaces) for a read-only or full "
                    "file system as root")


def test_a_read_only_out_is_exit_2_with_one_line(tmp_path):
    path, out = study_file(tmp_path), tmp_path / "ro"
    out.mkdir()
    if os.geteuid() == 0:
        _unshare()
        prefix = ("unshare", "-rm", "sh", "-c", f'mount --bind "{out}" "{out}" && '
                  f'mount -o remount,bind,ro "{out}" && exec "$0" "$@"')
    else:
        out.chmod(0o555)
        prefix = ()
    code, err = finish(driver(*run_args(path, out), prefix=prefix))
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "cannot create the results folder" in err
    assert "Read-only file system" in err or "Permission denied" in err
    assert list(out.iterdir()) == []


def test_a_file_size_limit_refuses_a_local_ray_in_one_line(tmp_path):
    path, out = study_file(tmp_path), tmp_path / "out"
    prefix = ("bash", "-c", 'ulimit -f 2000 && exec "$0" "$@"')
    code, err = finish(driver("run", str(path), "--out", str(out), prefix=prefix))
    assert code == 1, err
    assert len(err.strip().splitlines()) == 1 and "file-size limit" in err
    assert "--backend serial" in err


FAULTS = {"file-size limit": ("bash", "-c", 'ulimit -f 2000 && exec "$0" "$@"'),
          "full disk": None}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_write_faults_mid_study_are_exit_1_listed_and_resumable(tmp_path, fault):
    path, out = study_file(tmp_path), tmp_path / "out"
    path.write_text(path.read_text().replace("episodes = 20", "episodes = 40000"))
    prefix = FAULTS[fault]
    if prefix is None:
        _unshare()
        out.mkdir()
        prefix = ("unshare", "-rm", "sh", "-c",
                  f'mount -t tmpfs -o size=3m tmpfs "{out}" && exec "$0" "$@"')
        # the tmpfs vanishes with the process: copy what it held out before it exits
        copy = tmp_path / "copy"
        prefix = ("unshare", "-rm", "sh", "-c",
                  f'mount -t tmpfs -o size=3m tmpfs "{out}" && "$0" "$@"; c=$?; '
                  f'cp -a "{out}/." "{copy}"; exit $c')
        copy.mkdir()
    code, err = finish(driver(*run_args(path, out), prefix=prefix), timeout=300)
    if FAULTS[fault] is None:
        out = tmp_path / "copy"
    assert code == 1, err
    lines = err.strip().splitlines()
    assert "cannot write results" in lines[-1] and "--resume" in lines[-1], err
    assert "Traceback" not in err
    root = out / "tiny"
    manifest = results.load_manifest(root)
    failures = manifest["sessions"][-1]["failures"]
    assert manifest["status"] == "failed" and failures
    assert all(f["error"].startswith("not written") for f in failures)
    assert list(root.rglob("*.tmp")) == [] and results.inspect(root).bad == []
    run_study(load_study(path), out, backend="serial", resume=True, run_fn=fake,
              progress=False)
    frame = results.load(root)
    assert frame["run_id"].nunique() == 16 and len(frame) == 16 * 40000


# --- batching and progress ---------------------------------------------------------------------

def test_batches(tmp_path):
    specs = load_study(study_file(tmp_path, runs=25)).specs  # 100 runs of <= 10,000 steps
    groups = batches(specs, slots=2, task_seconds=4.0, speed=1e6)
    assert [s for g in groups for s in g] == list(specs)
    assert max(len(g) for g in groups) == 13  # ceil(100 / (4 tasks x 2 slots))
    assert len(batches(specs, slots=2, task_seconds=0.035, speed=1e6)[0]) == 3
    assert all(len(g) == 1 for g in batches(specs, slots=2, task_seconds=1e-9))


def test_batches_cost_runs_at_their_tasks_speed():
    # the same step bound costs STEPS_PER_SECOND's ratio more seconds on cart pole
    from dataclasses import replace

    from tamerbench.harness.study import STEPS_PER_SECOND, max_env_steps
    from tamerbench.spec import RunSpec

    mc = [RunSpec(task="mountain_car", episodes=10, max_steps=1000, seed=1, replicate=r)
          for r in range(64)]
    cp = [replace(s, task="cart_pole") for s in mc]
    seconds = max_env_steps(mc[0]) / STEPS_PER_SECOND["cart_pole"]  # one cart-pole run
    assert max_env_steps(cp[0]) == max_env_steps(mc[0])
    assert all(len(g) == 1 for g in batches(cp, slots=1, task_seconds=1.5 * seconds))
    assert max(len(g) for g in batches(mc, slots=1, task_seconds=1.5 * seconds)) > 1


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
    from tamerbench.engine.loop import run

    reference = serial_reference(tmp_path, path, run_fn=run)
    study = load_study(path)
    root = run_study(study, tmp_path / "out", backend="ray", workers=2, progress=False)
    assert_same_runs(results.load(root), reference)
    assert results.load_manifest(root)["backend"] == "ray"
    before = mtimes(root)
    count = counted(tmp_path)
    run_study(study, tmp_path / "out", backend="ray", resume=True, run_fn=count)
    assert mtimes(root) == before and fake_run.calls(count.log) == []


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
    assert results.inspect(root).done == {s.run_id for s in study.specs}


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
        execute.check_head(address)  # the GCS answers GetClusterId; another Ray gRPC server
        raylet = f"{address.rpartition(':')[0]}:{cluster.head_node.node_manager_port}"
        with pytest.raises(UserError, match="speaks gRPC but answered GetClusterId with an"):
            execute.check_head(raylet)  # (the head's raylet) does not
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
        wait_for(lambda: results.run_files(out / "tiny") or proc.poll() is not None, 300)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    root = out / "tiny"
    done = len(results.inspect(root).done)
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


def _processes_of(mark: str) -> list[int]:
    found = []
    for pid in (p for p in os.listdir("/proc") if p.isdigit()):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
            fds = [os.readlink(f"/proc/{pid}/fd/{f}") for f in os.listdir(f"/proc/{pid}/fd")]
        except OSError:
            continue
        if mark in cmd or any(mark in f for f in fds):
            found.append(int(pid))
    return found


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_driver_leaves_no_ray_processes_and_resume_completes(tmp_path):
    path, out = study_file(tmp_path), tmp_path / "out"
    proc = driver("run", str(path), "--out", str(out), "--workers", "2", fn="slow")
    session_dir = None
    try:
        def started():
            nonlocal session_dir
            with contextlib.suppress(Exception):
                session_dir = results.load_manifest(out / "tiny")["sessions"][-1].get(
                    "ray_session_dir")
            return bool(session_dir) or proc.poll() is not None

        wait_for(started, timeout=300)
        assert session_dir, proc.stderr.read() if proc.poll() is not None else ""
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    wait_for(lambda: not [p for p in _processes_of(session_dir) if p != os.getpid()],
             timeout=60)
    run_study(load_study(path), out, backend="serial", resume=True, run_fn=fake,
              progress=False)
    assert_same_runs(results.load(out / "tiny"), serial_reference(tmp_path, path))
    assert results.load_manifest(out / "tiny")["sessions"][0]["status"] == "died"


def _h2_frame(kind: int, flags: int, stream: int, payload: bytes = b"") -> bytes:
    return (len(payload).to_bytes(3, "big") + bytes([kind, flags]) + stream.to_bytes(4, "big")
            + payload)


H2_SETTINGS = _h2_frame(4, 0, 0)
PING = _h2_frame(6, 0, 0, b"12345678")


def _grpc_reply(message: bytes, padded: bool = False) -> bytes:
    """Response headers (any block: the client does not decode it) and one DATA frame."""
    body = b"\0" + len(message).to_bytes(4, "big") + message
    data = _h2_frame(0, 0x8, 1, b"\x03" + body + b"\0\0\0") if padded else _h2_frame(0, 0, 1, body)
    return _h2_frame(1, 0x4, 1, b"\x88") + data


SERVERS = {  # what the fake server sends: on connecting, then once it has the call's path
    "silent TCP": (b"", None),
    "HTTP/1": (b"HTTP/1.1 400 Bad Request\r\n\r\n", None),
    "HTTP/2, no reply": (H2_SETTINGS, PING),
    "gRPC error, trailers only": (H2_SETTINGS, _h2_frame(1, 0x5, 1, b"\x88garbled-hpack")),
    "gRPC reset": (H2_SETTINGS, _h2_frame(3, 0, 1, (7).to_bytes(4, "big"))),
    "DATA of garbage": (H2_SETTINGS, PING + _h2_frame(1, 0x4, 1, b"\x88")
                        + _h2_frame(0, 0, 1, b"garbage, not a gRPC message")),
    "gRPC message of garbage": (H2_SETTINGS, _grpc_reply(b"\xff\xff\xff\xff\xff\xff")),
    "reply without a cluster id": (H2_SETTINGS, _grpc_reply(b"")),
}


@contextlib.contextmanager
def fake_server(greeting: bytes, reply: bytes | None) -> Iterator[tuple[str, list[bytes]]]:
    """A local server sending ``greeting`` on connecting and ``reply`` once it reads a gRPC
    path; yields its address and the bytes each closed connection received (a connection
    still open holds ``b""`` there)."""
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))
    received: list[bytes] = []
    stop = threading.Event()

    def serve(conn: socket.socket) -> None:
        data, slot = b"", len(received)
        received.append(b"")
        with conn:
            conn.sendall(greeting)
            conn.settimeout(0.1)
            sent = reply is None
            while not stop.is_set():
                try:
                    chunk = conn.recv(65536)
                    if not chunk:
                        break
                    data += chunk
                    if not sent and b"GetClusterId" in data:
                        conn.sendall(reply)
                        sent = True
                except TimeoutError:
                    continue
                except OSError:  # the client reset the connection
                    break
        received[slot] = data

    def accept() -> None:
        server.settimeout(0.1)
        while not stop.is_set():
            with contextlib.suppress(OSError):
                conn, _ = server.accept()
                threading.Thread(target=serve, args=(conn,), daemon=True).start()

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        yield f"127.0.0.1:{server.getsockname()[1]}", received
    finally:
        stop.set()
        thread.join()
        server.close()


@pytest.mark.parametrize("kind", ["silent TCP", "HTTP/1", "HTTP/2, no reply",
                                  "DATA of garbage"])
def test_an_address_that_is_not_a_ray_head_exits_2_at_once(tmp_path, kind):
    """A plain TCP server, a web server, an HTTP/2 server that does not answer the call, a
    gRPC-like server answering garbage: `run --address` exits 2 within 10 s of starting
    (once its modules are imported: that alone takes longer on a loaded machine) with one
    line naming the address, and nothing is written."""
    with fake_server(*SERVERS[kind]) as (address, _):
        proc = driver("run", str(study_file(tmp_path)), "--out", str(tmp_path / "out"),
                      "--address", address, ready=True)
        try:
            assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
        finally:
            code, err = finish(proc, timeout=10)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "not a Ray head" in err and address in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("kind", "says"), [
    ("silent TCP", "no answer to an HTTP/2 connection preface"),
    ("HTTP/1", "does not speak HTTP/2: it answered b'HTTP/1.1 400 Bad' to an HTTP/2"),
    ("HTTP/2, no reply", "sent no reply to GetClusterId within 0.5 s"),
    ("gRPC error, trailers only", "answered GetClusterId with an error status"),
    ("gRPC reset", "reset the call GetClusterId (error code 7)"),
    ("DATA of garbage", "not a gRPC message: b'garbage, not a g'"),
    ("gRPC message of garbage", "(not a GetClusterIdReply)"),
    ("reply without a cluster id", "(no cluster id)"),
])
def test_check_head_says_what_answered(kind, says):
    with fake_server(*SERVERS[kind]) as (address, _):
        with pytest.raises(UserError, match=f"^{re.escape(address)} is not a Ray head: ") as caught:
            execute.check_head(address, timeout=0.5)  # a silent server: bounded by the timeout
    assert says in str(caught.value)


def test_check_head_accepts_a_gcs_reply_and_speaks_http2_by_the_rules():
    """A server answering like Ray's GCS (after a PING, in a padded DATA frame) passes; the
    client acked both SETTINGS and the PING and sent the call as HPACK literals."""
    from ray.core.generated import gcs_service_pb2 as gcs

    message = gcs.GetClusterIdReply(cluster_id=b"c" * 28).SerializeToString()
    with fake_server(H2_SETTINGS, PING + H2_SETTINGS + _grpc_reply(message, padded=True)) as \
            (address, received):
        execute.check_head(address, timeout=2)
        wait_for(lambda: received and received[0], timeout=30)  # read to the client's close
    sent = received[0]
    assert sent.startswith(execute.H2_PREFACE + _h2_frame(4, 0, 0))
    assert sent.count(_h2_frame(4, 1, 0)) == 2 and _h2_frame(6, 1, 0, b"12345678") in sent
    for name, value in [(b":path", b"/ray.rpc.NodeInfoGcsService/GetClusterId"),
                        (b":method", b"POST"), (b"content-type", b"application/grpc"),
                        (b"te", b"trailers")]:
        assert b"\0" + bytes([len(name)]) + name + bytes([len(value)]) + value in sent
    assert _h2_frame(0, 1, 1, b"\0\0\0\0\0") in sent  # the empty request, ending the stream


@pytest.mark.parametrize(("address", "says"), [
    ("ray://127.0.0.1:10001", "Ray Client (ray://) addresses are not supported"),
    ("localhost", "expected HOST:PORT"),
    ("127.0.0.1:http", "expected HOST:PORT"),
])
def test_addresses_of_the_wrong_form_are_refused_before_connecting(address, says):
    with pytest.raises(UserError, match=re.escape(says)):
        execute.check_head(address)


def test_hpack_integers_follow_rfc_7541():
    """The examples of RFC 7541 C.1 (with a 5-bit prefix) and the 7-bit string lengths."""
    assert execute._hpack_int(10, 5) == bytes([10])
    assert execute._hpack_int(1337, 5) == bytes([31, 154, 10])
    assert execute._hpack_int(126) == bytes([126]) and execute._hpack_int(127) == bytes([127, 0])


def test_auto_is_resolved_as_ray_resolves_it_and_then_checked(monkeypatch):
    from ray._private import services

    with fake_server(*SERVERS["HTTP/1"]) as (address, _):
        monkeypatch.setattr(services, "canonicalize_bootstrap_address", lambda _: address)
        with pytest.raises(UserError, match=f"^--address auto found {re.escape(address)} is "
                                            "not a Ray head: it does not speak HTTP/2"):
            execute.check_head("auto")

    def none_here(_):
        raise ConnectionError("Could not find any running Ray instance.\nmore")

    monkeypatch.setattr(services, "canonicalize_bootstrap_address", none_here)
    with pytest.raises(UserError, match=r"^--address auto: Could not find any running Ray "
                                        r"instance\.$"):
        execute.check_head("auto")


@pytest.mark.parametrize("kind", ["silent TCP", "HTTP/2, no reply"])
def test_ctrl_c_interrupts_the_address_check(kind):
    """With a long timeout, SIGINT stops the check at once (before the timeout passes)."""
    code = ("import signal, sys\n"
            "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
            "from tamerbench.harness.execute import check_head\n"
            "print('go', flush=True)\n"
            "try:\n"
            "    check_head(sys.argv[1], timeout=600)\n"
            "except KeyboardInterrupt:\n"
            "    sys.exit(130)\n")
    with fake_server(*SERVERS[kind]) as (address, received):
        proc = subprocess.Popen([sys.executable, "-c", code, address], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stdout is not None and proc.stdout.readline() == "go\n"
            wait_for(lambda: received or proc.poll() is not None, timeout=120)  # it connected
            time.sleep(0.5)
            proc.send_signal(signal.SIGINT)
        finally:
            code, err = finish(proc, timeout=60)
    assert code == 130, err
