"""`validate` is cheap and complete: counts without building every run, refuses counts
beyond the declared limits, and refuses unsafe study names, each with exit 2."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import pytest

from tamerbench import cli, spec
from tamerbench.harness import study
from tamerbench.harness.study import parse_study

HEAD = '[study]\nname = "big"\nseed = 1\nruns = {runs}\nepisodes = {episodes}\n'
BODY = '\n[defaults]\nmax_steps = {max_steps}\n\n[[grid]]\nbeta = [0.5, 1.0]\n'


def text(runs: int = 2, episodes: int = 10, max_steps: int = 100, name: str = "big") -> str:
    head = HEAD.format(runs=runs, episodes=episodes).replace('"big"', f'"{name}"')
    return head + BODY.format(max_steps=max_steps)


def test_ten_million_runs_validate_in_bounded_memory(tmp_path):
    tracemalloc.start()
    s = parse_study(text(runs=5_000_000), tmp_path)  # 2 conditions x 5e6 = 1e7 runs
    out = study.describe(s)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert s.n_runs == 10_000_000 and "total: 10000000 runs" in out
    assert peak < 20 * 2**20, f"validate of 1e7 runs peaked at {peak / 2**20:.1f} MiB"
    assert "warning: up to" in out  # 1e7 runs x 1000 steps is far beyond an hour


def test_small_study_has_no_cost_warning(tmp_path):
    assert "warning" not in study.describe(parse_study(text(), tmp_path))


@pytest.mark.parametrize(("body", "where", "limit"), [
    (text(episodes=10**12), "study.episodes", f"{spec.MAX_EPISODES}"),
    (text(runs=10**8), "study.runs", f"{study.MAX_RUNS_PER_CONDITION}"),
    (text(max_steps=10**19), "defaults.max_steps", "64-bit"),
    (text(max_steps=10**8), "defaults.max_steps", f"{spec.MAX_STEPS}"),
    (HEAD.format(runs=1, episodes=1) + "\n[[grid]]\nbeta = [" + ", ".join(map(str, range(400)))
     + "]\ncs = [" + ", ".join(map(str, range(400))) + "]\n", "grid", "100,000"),
    (text(runs=9_000_000).replace("beta = [0.5, 1.0]", "beta = [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, "
                                  "6.0, 7.0, 8.0, 9.0, 10.0, 11.0]"), "study.runs", "100,000,000"),
])
def test_counts_beyond_the_limits_exit_2_with_the_limit(tmp_path, capsys, body, where, limit):
    path = tmp_path / "s.toml"
    path.write_text(body)
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and where in err and limit in err, err


@pytest.mark.parametrize("name", ["a" * 300, "abc\\n", "../x", ".hidden", "a b", "x/y", ""])
def test_unsafe_study_names_are_refused_with_the_rule(tmp_path, capsys, name):
    path = tmp_path / "s.toml"
    path.write_text(text(name=name))
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "study.name" in err and study.NAME_RULE in err, err


def test_longest_allowed_name_is_accepted(tmp_path):
    assert parse_study(text(name="a" * study.MAX_NAME), Path(tmp_path)).name == "a" * 64
