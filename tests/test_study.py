"""Study files: validation names the key path; expansion gives stable, resolved RunSpecs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from tamerbench import cli
from tamerbench.base.errors import UserError
from tamerbench.harness.study import key_table, load_study, max_env_steps, parse_study, schema
from tamerbench.spec import resolve

HEADER = 'name = "t"\nseed = 1\nruns = 2\nepisodes = 20'
DEFAULTS = 'task = "mountain_car"\nsarsa.rbf_per_dim = 8'
GRID = 'technique = ["action_biasing", "control_sharing"]\nbeta = [0.5, 1.0]'
CONDITIONS = ('technique = "sarsa"', 'technique = "tamer"')


def make(study: str = HEADER, defaults: str = DEFAULTS, grid: str = GRID,
         conditions: tuple[str, ...] = CONDITIONS, extra: str = "") -> str:
    """A study file's text with the given section bodies."""
    text = f"[study]\n{study}\n\n[defaults]\n{defaults}\n\n[grid]\n{grid}\n"
    text += "".join(f"\n[[conditions]]\n{body}\n" for body in conditions)
    return text + extra


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# (id, study text, key path the message must name)
MISTAKES = [
    ("unknown-key", make(defaults=DEFAULTS + "\nalpah = 0.1"), "defaults.alpah"),
    ("unknown-nested-key", make(defaults=DEFAULTS + "\nsarsa.alpah = 0.1"), "defaults.sarsa.alpah"),
    ("unknown-table", make(defaults=DEFAULTS + "\nsarssa.alpha = 0.1"), "defaults.sarssa"),
    ("wrong-type", make(defaults=DEFAULTS + '\nsarsa.alpha = "big"'), "defaults.sarsa.alpha"),
    ("bool-not-int", make(defaults=DEFAULTS + "\ntrain_episodes = true"),
     "defaults.train_episodes"),
    ("float-not-int", make(defaults=DEFAULTS + "\nmax_steps = 10.5"), "defaults.max_steps"),
    ("negative-beta", make(grid='technique = ["action_biasing"]\nbeta = [0.5, 1.0, -1.0]'),
     "grid.beta[2]"),
    ("negative-cs", make(defaults=DEFAULTS + "\ncs = -1"), "defaults.cs"),
    ("negative-alpha", make(defaults=DEFAULTS + "\nsarsa.alpha = -0.1"), "defaults.sarsa.alpha"),
    ("lam-above-1", make(defaults=DEFAULTS + "\nsarsa.lam = 1.5"), "defaults.sarsa.lam"),
    ("gamma-below-0", make(defaults='task = "mountain_car"\n[defaults.sarsa]\ngamma = -0.5'),
     "defaults.sarsa.gamma"),
    ("epsilon-above-1", make(conditions=('technique = "sarsa"\nsarsa.epsilon = 2',)),
     "conditions[0].sarsa.epsilon"),
    ("zero-episodes", make(study=HEADER.replace("episodes = 20", "episodes = 0")),
     "study.episodes"),
    ("negative-runs", make(study=HEADER.replace("runs = 2", "runs = -3")), "study.runs"),
    ("missing-seed", make(study=HEADER.replace("seed = 1\n", "")), "study.seed"),
    ("bad-study-name", make(study=HEADER.replace('"t"', '"../t"')), "study.name"),
    ("unknown-study-key", make(study=HEADER + "\nrepeats = 3"), "study.repeats"),
    ("unknown-task", make(defaults='task = "acrobot"'), "defaults.task"),
    ("unknown-variant", make(defaults=DEFAULTS + '\nvariant = "v2"'), "defaults.variant"),
    ("unknown-technique", make(conditions=('technique = "sarsa"', 'technique = "actionbias"')),
     "conditions[1].technique"),
    ("unknown-mode", make(defaults=DEFAULTS + '\nmode = "parallel"'), "defaults.mode"),
    ("unknown-traces", make(defaults=DEFAULTS + '\nsarsa.traces = "dutch"'),
     "defaults.sarsa.traces"),
    ("unknown-hhat-kind", make(grid='"hhat.kind" = ["linear", "gp"]'), "grid.hhat.kind[1]"),
    ("unknown-density", make(defaults=DEFAULTS + '\ncredit.density = "beta"'),
     "defaults.credit.density"),
    ("unknown-preset", make(defaults=DEFAULTS + '\ntrainer.preset = "nobody"'),
     "defaults.trainer.preset"),
    ("window-past-end", make(defaults=DEFAULTS + '\nmode = "simultaneous"\ntrain_start = 15'
                                                "\ntrain_episodes = 10"), "defaults.train_start"),
    ("grid-window-past-end", make(defaults=DEFAULTS + '\nmode = "simultaneous"\n'
                                                      "train_episodes = 5",
                                  grid="train_start = [1, 17]"), "grid.train_start[1]"),
    ("train-start-0", make(defaults=DEFAULTS + "\ntrain_start = 0"), "defaults.train_start"),
    ("empty-axis", make(grid="beta = []"), "grid.beta"),
    ("axis-not-list", make(grid="beta = 0.5"), "grid.beta"),
    ("axis-given-twice", make(grid='"sarsa.alpha" = [0.1]\n[grid.sarsa]\nalpha = [0.2]'),
     "grid.sarsa.alpha: sarsa.alpha is given twice"),
    ("key-given-twice", make(defaults=DEFAULTS + '\n"sarsa.rbf_per_dim" = 4'),
     "defaults.sarsa.rbf_per_dim"),
    ("duplicate-axis-value", make(grid="beta = [0.5, 1, 1.0]"), "grid.beta[2]"),
    ("fixed-without-path", make(defaults=DEFAULTS + '\nhhat.kind = "fixed"'), "hhat.path"),
    ("fixed-missing-file", make(defaults=DEFAULTS + '\nhhat.kind = "fixed"\n'
                                                    'hhat.path = "nope.json"'),
     "defaults.hhat.path"),
    ("reserved-seed", make(defaults=DEFAULTS + "\nseed = 3"), "defaults.seed"),
    ("reserved-episodes", make(grid="episodes = [10, 20]"), "grid.episodes"),
    ("table-for-value", make(defaults=DEFAULTS + "\n[defaults.beta]\nx = 1"), "defaults.beta"),
    ("value-for-table", make(defaults=DEFAULTS + "\nhhat = 3"), "defaults.hhat"),
    ("uniform-lo-above-hi", make(defaults=DEFAULTS + "\ncredit.lo = 0.9"), "credit.lo"),
    ("nan", make(defaults=DEFAULTS + "\nbeta = nan"), "defaults.beta"),
    ("unknown-section", make(extra="\n[gird]\nbeta = [1]\n"), "gird"),
    ("conditions-not-array", make(conditions=(), extra='\n[conditions]\ntechnique = "sarsa"\n'),
     "conditions"),
    ("duplicate-condition", make(conditions=('technique = "sarsa"', 'technique = "sarsa"')),
     "conditions[1]"),
    ("duplicate-run", make(conditions=('technique = "sarsa"\nlabel = "a"',
                                       'technique = "sarsa"\nlabel = "b"')),
     "conditions[1]: same run parameters as conditions[0]"),
    ("duplicate-label", make(conditions=('technique = "sarsa"',
                                         'technique = "tamer"\nlabel = "sarsa"')),
     "conditions[1]"),
    ("empty-label", make(conditions=('technique = "sarsa"\nlabel = ""',)), "conditions[0].label"),
    ("missing-study", "[defaults]\nbeta = 1.0\n", "study"),
    ("bad-toml", make() + "\nbeta = = 1\n", "not valid TOML"),
]


@pytest.mark.parametrize("command", ["run", "validate"])
@pytest.mark.parametrize(("text", "where"), [m[1:] for m in MISTAKES],
                         ids=[m[0] for m in MISTAKES])
def test_bad_study_exits_2_naming_the_key(tmp_path, capsys, command, text, where):
    path = write(tmp_path, text)
    out = tmp_path / "out"
    argv = [command, str(path)] + (["--out", str(out), "--backend", "serial"]
                                   if command == "run" else [])
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert str(path) in err and where in err, err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]


def test_at_least_fifteen_distinct_mistakes():
    assert len({m[2] for m in MISTAKES}) >= 15


def test_messages_say_what_is_allowed(tmp_path):
    cases = {
        make(defaults='task = "acrobot"'): "allowed: mountain_car, cart_pole",
        make(defaults=DEFAULTS + "\nsarsa.lam = 1.5"): "allowed: [0, 1]",
        make(defaults=DEFAULTS + "\nsarsa.alpah = 1"): "did you mean 'alpha'?",
        make(defaults=DEFAULTS + "\ntrain_episodes = true"): "expected an integer, got boolean",
    }
    for text, allowed in cases.items():
        with pytest.raises(UserError, match=allowed.replace("[", r"\[").replace("?", r"\?")):
            load_study(write(tmp_path, text))


def test_expansion_grid_then_conditions(tmp_path):
    study = load_study(write(tmp_path, make()))
    assert study.conditions == ("action_biasing beta=0.5", "action_biasing beta=1.0",
                                "control_sharing beta=0.5", "control_sharing beta=1.0",
                                "sarsa", "tamer")
    assert len(study.specs) == 6 * 2
    assert [s.replicate for s in study.specs[:4]] == [0, 1, 0, 1]
    first = study.specs[0]
    assert (first.study, first.seed, first.episodes, first.beta) == ("t", 1, 20, 0.5)
    assert first.sarsa.rbf_per_dim == 8
    assert all(s == resolve(s) for s in study.specs)
    assert len({s.run_id for s in study.specs}) == len(study.specs)
    assert study.specs[-1].technique == "tamer" and study.specs[-1].beta == 0.0


def test_run_ids_are_stable_and_key_spellings_agree(tmp_path):
    nested = make(defaults='task = "mountain_car"\n[defaults.sarsa]\nrbf_per_dim = 8',
                  grid='[grid.sarsa]\nalpha = [0.1, 0.2]')
    dotted = make(grid='sarsa.alpha = [0.1, 0.2]')
    quoted = make(grid='"sarsa.alpha" = [0.1, 0.2]')
    ids = [[s.run_id for s in load_study(write(tmp_path, t, f"{i}.toml")).specs]
           for i, t in enumerate((nested, dotted, quoted, dotted))]
    assert ids[0] == ids[1] == ids[2] == ids[3]
    assert load_study(write(tmp_path, dotted)).conditions[0] == "sarsa sarsa.alpha=0.1"


def test_int_accepted_for_float_and_hashes_like_float(tmp_path):
    a = load_study(write(tmp_path, make(grid="beta = [1]"), "a.toml"))
    b = load_study(write(tmp_path, make(grid="beta = [1.0]"), "b.toml"))
    assert a.specs[0].beta == 1.0 and isinstance(a.specs[0].beta, float)
    assert a.specs[0].run_id == b.specs[0].run_id


def test_condition_label_overrides(tmp_path):
    text = make(grid="", conditions=('technique = "sarsa"\nlabel = "SARSA only"',
                                     'technique = "tamer"\nhhat.kind = "knn"'))
    assert load_study(write(tmp_path, text)).conditions == ("SARSA only", "tamer hhat.kind=knn")


def test_defaults_alone_make_one_condition(tmp_path):
    study = load_study(write(tmp_path, make(grid="", conditions=())))
    assert study.conditions == ("sarsa",) and len(study.specs) == 2


def test_fixed_hhat_path_resolves_against_study_folder(tmp_path):
    folder = tmp_path / "studies"
    folder.mkdir()
    (folder / "w.json").write_text(json.dumps([0.0] * 4803))  # 3 actions x (40 x 40 + 1)
    text = make(defaults=DEFAULTS + '\nhhat.kind = "fixed"\nhhat.path = "w.json"')
    study = load_study(write(folder, text))
    with_hhat = {s.hhat.path for s in study.specs if s.technique != "sarsa"}
    assert with_hhat == {str((folder / "w.json").resolve())}


def test_parse_is_pure_and_hash_is_of_text(tmp_path):
    text = make()
    a = parse_study(text, tmp_path)
    b = parse_study(text + "\n# a comment\n", tmp_path)
    assert [s.run_id for s in a.specs] == [s.run_id for s in b.specs]
    assert a.hash != b.hash and len(a.hash) == 64


def test_schema_follows_the_dataclasses():
    keys = schema()
    assert keys["sarsa.alpha"].type is float and keys["sarsa.alpha"].default is None
    assert keys["train_start"].type is int and keys["sarsa.knox"].type is bool
    assert keys["trainer.preset"].choices and "none" in keys["trainer.preset"].choices
    assert not {"seed", "replicate", "study", "condition", "episodes"} & set(keys)
    assert all(k.doc for k in keys.values()), [k.path for k in keys.values() if not k.doc]


def test_docs_hold_the_generated_key_table():
    docs = (Path(__file__).parents[1] / "docs" / "studies.md").read_text()
    assert docs.count("<!-- key table: begin -->") == 1 and docs.count("| key | type |") == 1
    between = docs.split("<!-- key table: begin -->\n", 1)[1].split("<!-- key table: end -->")[0]
    assert between == key_table() + "\n", "regenerate the table with study.key_table()"


def test_max_env_steps_counts_sequential_phase_one(tmp_path):
    study = load_study(write(tmp_path, make()))
    spec = replace(study.specs[0], mode="sequential", train_episodes=5)
    assert max_env_steps(spec) == (20 + 5) * 500
    assert max_env_steps(replace(spec, technique="sarsa")) == 20 * 500


def test_validate_prints_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = write(tmp_path, make())
    assert cli.main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "6 conditions" in out and "12 runs" in out and "upper bound" in out
    assert "control_sharing beta=1.0" in out and "120,000" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]


def test_the_documented_example_is_valid(tmp_path):
    docs = (Path(__file__).parents[1] / "docs" / "studies.md").read_text()
    example = docs.split("```toml\n", 1)[1].split("```", 1)[0]
    study = load_study(write(tmp_path, example))
    assert study.conditions == ("action_biasing beta=0.5", "action_biasing beta=1.0",
                                "control_sharing beta=0.5", "control_sharing beta=1.0",
                                "SARSA only", "tamer")
    assert len(study.specs) == 72


def test_run_spec_is_the_run_with_its_drawn_trainer():
    """``Study.run_spec(condition, r)`` is the r-th run of ``specs``: with a trainer
    population, not the condition's spec with another replicate number (the trainer is
    drawn per replicate)."""
    study = load_study(Path(__file__).resolve().parents[1] / "studies"
                       / "trainer-population-cp.toml")
    by_run = {(s.condition, s.replicate): s for s in study.iter_specs()}
    for cond in (study.conditions[0], study.conditions[7], study.conditions[-1]):
        for r in (0, 1, study.runs - 1):
            assert study.run_spec(cond, r) == by_run[cond, r]
    cond = study.conditions[7]
    undrawn = replace(next(s for s in study.condition_specs if s.condition == cond), replicate=1)
    assert undrawn != study.run_spec(cond, 1)  # the trainer before the draw
    with pytest.raises(KeyError, match="no condition"):
        study.run_spec("no such condition", 0)
    with pytest.raises(ValueError, match="outside"):
        study.run_spec(cond, study.runs)
