"""Several grids, [cross] axes, linked axes and named values expand as documented."""

from __future__ import annotations

from pathlib import Path

import pytest

from tamerbench.base.errors import UserError
from tamerbench.harness.study import parse_study

HEAD = '[study]\nname = "t"\nseed = 1\nruns = 2\nepisodes = 30\n\n[defaults]\nmode = "sequential"\n'


def expand(body: str, tmp_path: Path):
    return parse_study(HEAD + body, tmp_path)


def test_grids_cross_and_named_values(tmp_path):
    s = expand('[[conditions]]\ntechnique = "sarsa"\n\n[cross]\n'
               'credit.step_seconds = {fast = 0.1, slow = 0.3}\n\n'
               '[[grid]]\ntechnique = ["tamer"]\n\n'
               '[[grid]]\ntechnique = ["action_biasing"]\nbeta = [1.0, 10.0]\n', tmp_path)
    assert s.conditions == ("sarsa", "tamer fast", "action_biasing fast beta=1.0",
                            "action_biasing fast beta=10.0", "tamer slow",
                            "action_biasing slow beta=1.0", "action_biasing slow beta=10.0")
    by = {c.condition: c for c in s.condition_specs}
    assert by["action_biasing slow beta=10.0"].credit.step_seconds == 0.3
    assert by["sarsa"].credit.step_seconds == 0.2  # [cross] does not apply to conditions
    assert s.n_runs == 14 == len(s.specs)


def test_linked_axes_vary_together(tmp_path):
    text = HEAD.replace('mode = "sequential"', 'mode = "simultaneous"') + (
        '[[grid]]\ntechnique = ["action_biasing", "control_sharing"]\n'
        '[[grid.linked]]\ntrain_start = [1, 11]\ntrain_episodes = [10, 20]\n')
    s = parse_study(text, tmp_path)
    assert s.conditions == (
        "action_biasing train_start=1 train_episodes=10",
        "action_biasing train_start=11 train_episodes=20",
        "control_sharing train_start=1 train_episodes=10",
        "control_sharing train_start=11 train_episodes=20")
    assert [(c.train_start, c.train_episodes) for c in s.condition_specs[:2]] == [(1, 10), (11, 20)]


def test_the_forms_give_the_same_run_ids(tmp_path):
    old = expand('[grid]\ntechnique = ["tamer", "action_biasing"]\nbeta = [1.0, 2.0]\n', tmp_path)
    new = expand('[[grid]]\ntechnique = ["tamer"]\nbeta = [1.0, 2.0]\n'
                 '[[grid]]\ntechnique = ["action_biasing"]\nbeta = [1.0, 2.0]\n', tmp_path)
    assert [s.run_id for s in old.specs] == [s.run_id for s in new.specs]


@pytest.mark.parametrize(("body", "where"), [
    ('[[grid]]\n[[grid.linked]]\ntrain_start = [1, 2]\ntrain_episodes = [3]\n',
     "grid[0].linked[0]: linked axes must have the same number of values"),
    ('[cross]\nbeta = [1.0]\n[[grid]]\nbeta = [2.0]\n', "is both a [cross] and a grid axis"),
    ('[cross]\nbeta = [1.0]\n', "cross: [cross] axes are crossed with the grids"),
    ('[[grid]]\nhhat.path = {}\n', "grid[0].hhat.path: a grid axis must be"),
    ('[[grid]]\nbeta = {a = 1.0, b = -1.0}\n', "grid[0].beta.b: -1.0 is out of range"),
    ('[[grid]]\nbeta = {a = 1.0, b = 1}\n', "grid[0].beta.b: duplicate value"),
])
def test_format_mistakes_name_the_key(tmp_path, body, where):
    with pytest.raises(UserError) as info:
        expand(body, tmp_path)
    assert where in str(info.value), str(info.value)


POP = ('technique = "tamer"\ntrainer.preset = "typical"\n'
       'trainer.population.mistake = {dist = "beta", a = 2, b = 18}\n'
       'trainer.population.preset = {dist = "categorical", values = ["typical", "attentive"]}\n'
       "trainer.attend = 0.5\n")


def test_population_draws_become_concrete_trainer_fields(tmp_path):
    from tamerbench.trainers import population, presets

    s = expand(POP + '[[grid]]\nbeta = [1.0, 2.0]\n', tmp_path)
    specs = s.specs
    assert len(specs) == 4 and len({x.run_id for x in specs}) == 4
    want = [population.draw(s.populations[0].population, 1, r) for r in range(2)]
    for spec in specs:
        drawn = want[spec.replicate]
        assert spec.trainer.mistake == drawn["mistake"] and spec.trainer.preset == drawn["preset"]
        assert spec.trainer.attend == 0.5  # the study's own value beats the drawn preset's
        other = presets.PRESETS[drawn["preset"]].get("min_gap", presets.BASE["min_gap"])
        assert spec.trainer.min_gap == other  # the rest comes from the drawn preset
    # replicate r of every condition meets the same trainer
    assert specs[0].trainer == specs[2].trainer and specs[1].trainer == specs[3].trainer


def test_population_axis_and_validate_output(tmp_path, capsys):
    from tamerbench import cli

    body = ('technique = "tamer"\ntrainer.preset = "typical"\n[[grid]]\n'
            'trainer.population = {low = {mistake = {dist = "uniform", lo = 0, hi = 0.1}}, '
            'high = {mistake = {dist = "uniform", lo = 0.3, hi = 0.4}}}\n')
    s = expand(body, tmp_path)
    assert s.conditions == ("tamer low", "tamer high")
    assert all(0.3 <= x.trainer.mistake <= 0.4 for x in s.specs if x.condition == "tamer high")
    (tmp_path / "s.toml").write_text(HEAD + body)
    assert cli.main(["validate", str(tmp_path / "s.toml")]) == 0
    out = capsys.readouterr().out
    assert "trainer population of 1 conditions (tamer low)" in out and "mistake ~ uniform" in out


@pytest.mark.parametrize(("body", "where"), [
    ('technique = "tamer"\ntrainer.preset = "typical"\n'
     'trainer.population.mistake = {dist = "beta", a = -2, b = 18}\n',
     "defaults.trainer.population.mistake"),
    ('technique = "tamer"\ntrainer.population.mistake = {dist = "beta", a = 2, b = 18}\n',
     "needs a trainer preset"),
    ('technique = "tamer"\ntrainer.preset = "typical"\n'
     'trainer.population.press2 = {dist = "uniform", lo = 0.95, hi = 1.0}\n',
     "replicate 0]: the draw breaks a rule: trainer.press2"),
    ('technique = "tamer"\ntrainer.preset = "typical"\ntrainer.mistake = 0.1\n'
     'trainer.population.mistake = {dist = "beta", a = 2, b = 18}\n',
     "trainer.mistake is both set and drawn"),
])
def test_population_mistakes_fail_at_validate(tmp_path, body, where):
    with pytest.raises(UserError) as info:
        expand(body, tmp_path)
    assert where in str(info.value), str(info.value)
