"""The run-parameter schema: every parameter's range and type, and every cross-field rule,
are enforced by `validate` with exit 2 and a one-line message naming the key."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tamerbench import cli, spec
from tamerbench.base.ranges import INT64_MAX
from tamerbench.harness.study import header_schema, schema
from tamerbench.spec import RunSpec, TrainerParams, resolve

HEADER = {"name": '"t"', "seed": "1", "runs": "2", "episodes": "20"}


def toml(value: object) -> str:
    """A scalar as TOML text."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return "inf" if value == math.inf else "-inf" if value == -math.inf else repr(value)
    return json.dumps(value) if isinstance(value, str) else str(value)


def outside(key) -> list[object]:
    """Values just outside a key's allowed values (none for booleans and free strings)."""
    if key.choices:
        return ["not-" + key.choices[0]]
    if key.type is bool or key.type is str:
        return []
    rng, out = key.range, []
    step = (lambda x, d: x + d) if key.type is int else \
        (lambda x, d: math.nextafter(x, math.inf if d > 0 else -math.inf))
    if rng is None:
        return [math.inf]
    if rng.lo is not None:
        out.append(rng.lo if rng.lo_open else step(key.type(rng.lo), -1))
    if rng.hi is not None:
        out.append(rng.hi if rng.hi_open else step(key.type(rng.hi), 1))
    return out


def wrong_type(key) -> object:
    return 1 if key.type is str or key.type is bool else "x"


def study_text(defaults: str = "", header: dict[str, str] | None = None) -> str:
    head = "\n".join(f"{k} = {v}" for k, v in (header or HEADER).items())
    return f"[study]\n{head}\n\n[defaults]\n{defaults}\n"


def validate(tmp_path: Path, text: str, capsys) -> tuple[int, str]:
    path = tmp_path / "study.toml"
    path.write_text(text)
    code = cli.main(["validate", str(path)])
    err = capsys.readouterr().err.strip()
    return code, err


RUN_CASES = [(k.path, v) for k in schema().values() for v in [*outside(k), wrong_type(k)]]
HEAD_CASES = [(k.path, v) for k in header_schema().values() for v in [*outside(k), wrong_type(k)]]


def test_every_parameter_is_declared_with_a_meaning_and_a_source():
    keys = schema() | header_schema()
    assert len(keys) > 60
    for k in keys.values():
        assert k.doc and k.source in spec.SOURCES, k.path
        if k.type in (int, float) and k.path not in ("sarsa.init_weight", "sarsa.bias",
                                                     "hhat.init_weight"):
            assert k.range is not None, f"{k.path} has no declared range"
    assert all(k.source == "preset" for p, k in keys.items()
               if p.startswith("trainer.") and p != "trainer.preset")
    # every number-valued key has a value just outside it, every key a wrong type
    assert {p for p, _ in RUN_CASES} == set(schema())


@pytest.mark.parametrize(("path", "value"), RUN_CASES, ids=[f"{p}={v!r}" for p, v in RUN_CASES])
def test_validate_rejects_each_parameter_outside_its_range(tmp_path, capsys, path, value):
    code, err = validate(tmp_path, study_text(f"{path} = {toml(value)}"), capsys)
    assert code == 2, err
    assert len(err.splitlines()) == 1 and f"defaults.{path}:" in err, err


@pytest.mark.parametrize(("path", "value"), HEAD_CASES, ids=[f"{p}={v!r}" for p, v in HEAD_CASES])
def test_validate_rejects_each_study_key_outside_its_range(tmp_path, capsys, path, value):
    header = dict(HEADER, **{path.split(".")[1]: toml(value)})
    code, err = validate(tmp_path, study_text(header=header), capsys)
    assert code == 2, err
    assert len(err.splitlines()) == 1 and f"{path}:" in err, err


def test_integers_must_fit_int64(tmp_path, capsys):
    code, err = validate(tmp_path, study_text(f"max_steps = {INT64_MAX + 1}"), capsys)
    assert code == 2 and "defaults.max_steps" in err and "64-bit" in err, err


# --- cross-field rules -------------------------------------------------------------------------

REPLAY = 'technique = "tamer"\ntrainer.preset = "replay"\n'
CROSS_RULES = [
    ("credit-lo-above-hi", "credit.lo = 0.9", "defaults.credit.lo", "lo < hi"),
    ("uniform-delay-lo-above-hi", 'technique = "tamer"\ntrainer.preset = "typical"\n'
     'trainer.delay = "uniform"\ntrainer.delay_lo = 0.9\ntrainer.delay_hi = 0.3',
     "defaults.trainer.delay_lo", "delay_lo <= delay_hi"),
    ("press2-above-press3-set", 'technique = "tamer"\ntrainer.preset = "typical"\n'
     "trainer.press2 = 0.95", "defaults.trainer.press2", "press2 <= press3"),
    ("replay-needs-log", REPLAY, "trainer.log", "needs a log file"),
    ("knox-needs-fixed-delay", 'technique = "tamer"\ntrainer.preset = "knox-handcoded"\n'
     'trainer.delay = "gamma"', "defaults.trainer.delay", "fixed delay"),
    ("window-past-end", 'mode = "simultaneous"\ntrain_start = 15\ntrain_episodes = 10',
     "defaults.train_start", "ends after the last episode"),
    ("fixed-needs-path", 'technique = "tamer"\nhhat.kind = "fixed"', "hhat.path",
     "needs hhat.path"),
    ("sarsa-cutoff-zero", "sarsa.cutoff = 0", "defaults.sarsa.cutoff", "(0, 1)"),
]


@pytest.mark.parametrize(("defaults", "where", "why"), [c[1:] for c in CROSS_RULES],
                         ids=[c[0] for c in CROSS_RULES])
def test_cross_field_rules_fail_at_validate(tmp_path, capsys, defaults, where, why):
    code, err = validate(tmp_path, study_text(defaults), capsys)
    assert code == 2, err
    assert len(err.splitlines()) == 1 and where in err and why in err, err


def test_every_table_has_one_check_and_run_spec_runs_them():
    for cls in spec.TABLES.values():
        assert callable(cls.check)
    bad = resolve(RunSpec(technique="tamer", trainer=TrainerParams(preset="typical",
                                                                   press2=0.95)))
    with pytest.raises(spec.ParamError, match="trainer.press2"):
        bad.check()


# --- files named by a study --------------------------------------------------------------------

def fixed(path: str) -> str:
    return f'technique = "tamer"\nhhat.kind = "fixed"\nhhat.path = "{path}"'


@pytest.mark.parametrize(("content", "why"), [
    ("[1.0, 2.0]", "found 2 entries"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ("[" + ", ".join(["NaN"] * 4803) + "]", "entry 0"),
    ('{"weights": [1]}', "found a JSON dict"),
    ("not json", "not valid JSON"),
])
def test_bad_weight_files_fail_at_validate_naming_the_file(tmp_path, capsys, content, why):
    (tmp_path / "w.json").write_text(content)
    code, err = validate(tmp_path, study_text(fixed("w.json")), capsys)
    assert code == 2 and "defaults.hhat.path" in err and "w.json" in err and why in err, err
    assert "RecursionError" not in err and len(err.splitlines()) == 1


def test_huge_weight_file_is_refused_by_size(tmp_path, capsys):
    with open(tmp_path / "w.json", "wb") as f:
        f.truncate(200 * 2**20)  # sparse: 200 MB without writing them
    code, err = validate(tmp_path, study_text(fixed("w.json")), capsys)
    assert code == 2 and "w.json" in err and "bytes, more than" in err, err


@pytest.mark.parametrize(("content", "why"), [
    (None, "does not exist"),
    ("time,value\n0.5,zero\n", "line 2"),
    ("when,value\n0.5,1\n", "expected"),
])
def test_bad_replay_logs_fail_at_validate_naming_the_file(tmp_path, capsys, content, why):
    if content is not None:
        (tmp_path / "log.csv").write_text(content)
    code, err = validate(tmp_path, study_text(REPLAY + 'trainer.log = "log.csv"'), capsys)
    assert code == 2 and "defaults.trainer.log" in err and "log.csv" in err and why in err, err
