"""Trainer identity: the resolved preset is recorded and hashed, replay logs resolve against
the study file and enter run ids by content, and a missing log fails at validate."""

from __future__ import annotations

from pathlib import Path

from tamerbench import cli
from tamerbench.harness import results
from tamerbench.harness.study import load_study
from tamerbench.spec import RunSpec, TrainerParams, resolve
from tamerbench.trainers import presets

HEAD = '[study]\nname = "t"\nseed = 1\nruns = 1\nepisodes = 3\n\n[defaults]\ntechnique = "tamer"\n'
REPLAY = HEAD + 'trainer.preset = "replay"\ntrainer.log = "logs/feedback.csv"\n'


def test_resolved_preset_is_in_the_spec_and_the_columns():
    spec = resolve(RunSpec(technique="tamer", trainer=TrainerParams(preset="typical")))
    assert spec.trainer.mistake == presets.PRESETS["typical"]["mistake"]
    assert all(getattr(spec.trainer, k) == v for k, v in presets.BASE.items()
               if k not in presets.PRESETS["typical"])
    columns = results.param_columns(spec)
    assert columns["trainer_mistake"] == spec.trainer.mistake
    assert columns["trainer_attend"] == presets.PRESETS["typical"]["attend"]


def test_runs_differing_only_in_a_presets_value_get_different_ids(monkeypatch):
    def spec() -> RunSpec:  # a new run of the same study file (run_id is cached per object)
        return RunSpec(technique="tamer", trainer=TrainerParams(preset="typical"))

    before = spec().run_id
    monkeypatch.setitem(presets.PRESETS, "typical", dict(presets.PRESETS["typical"],
                                                         mistake=0.06))
    assert spec().run_id != before
    monkeypatch.undo()
    assert spec().run_id == before


def test_specs_without_a_trainer_keep_their_unresolved_trainer():
    spec = resolve(RunSpec(technique="sarsa"))
    assert spec.trainer == TrainerParams()


def write_log(folder: Path, text: str = "time,value\n0.3,1\n0.9,-1\n") -> Path:
    (folder / "logs").mkdir(parents=True, exist_ok=True)
    path = folder / "logs" / "feedback.csv"
    path.write_text(text)
    return path


def test_relative_log_resolves_against_the_study_folder(tmp_path, monkeypatch):
    folder = tmp_path / "studies"
    log = write_log(folder)
    (folder / "s.toml").write_text(REPLAY)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    study = load_study(folder / "s.toml")
    assert {s.trainer.log for s in study.specs} == {str(log.resolve())}
    assert cli.main(["validate", str(folder / "s.toml")]) == 0


def test_log_content_enters_the_run_id_not_its_path(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for folder in (a, b):
        write_log(folder)
        (folder / "s.toml").write_text(REPLAY)
    ids = [load_study(f / "s.toml").specs[0].run_id for f in (a, b)]
    assert ids[0] == ids[1]
    write_log(b, "time,value\n0.3,1\n")
    assert load_study(b / "s.toml").specs[0].run_id != ids[0]


def test_missing_log_exits_2_at_validate(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(REPLAY)
    assert cli.main(["validate", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert "defaults.trainer.log" in err and "feedback.csv" in err and "does not exist" in err


def test_replay_run_works_from_another_directory(tmp_path, monkeypatch):
    from tamerbench.engine.loop import run

    folder = tmp_path / "studies"
    write_log(folder)
    (folder / "s.toml").write_text(REPLAY + 'mode = "simultaneous"\ntrain_episodes = 3\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    out = run(load_study(folder / "s.toml").specs[0])
    assert out["feedback_events"].sum() == 2  # both logged events, from the study's folder


def test_later_parameters_enter_the_run_id_only_off_their_default():
    """Parameters added after the first run ids keep old ids at their defaults."""
    from dataclasses import replace

    from tamerbench.spec import HhatParams, RunSpec, SarsaParams

    base = RunSpec(task="mountain_car", technique="tamer", hhat=HhatParams(kind="knn"))
    same = replace(base, sarsa=SarsaParams(normalise="symmetric"), hhat=HhatParams(kind="knn", k=0))
    assert same.run_id == base.run_id
    assert replace(base, sarsa=SarsaParams(normalise="unit")).run_id != base.run_id
    assert replace(base, hhat=HhatParams(kind="knn", k=1)).run_id != base.run_id
