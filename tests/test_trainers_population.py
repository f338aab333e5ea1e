"""Trainer populations: parsing, deterministic draws with common random numbers, moments."""

import math

import numpy as np
import pytest
from scipy import stats

from tamerbench.spec import TrainerParams
from tamerbench.trainers.population import (
    PopulationError,
    describe,
    draw,
    moments,
    parse_population,
)
from tamerbench.trainers.presets import resolve_trainer

TABLE = {
    "mistake": {"dist": "beta", "a": 2, "b": 18},
    "attend": {"dist": "uniform", "lo": 0.1, "hi": 0.9},
    "fatigue_seconds": {"dist": "log-uniform", "lo": 30, "hi": 600},
    "delay_median": {"dist": "truncated-normal", "mean": 0.5, "sd": 0.15, "lo": 0.2, "hi": 1.0},
    "preset": {"dist": "categorical", "values": ["typical", "attentive"], "weights": [3, 1]},
    "max_presses": {"dist": "categorical", "values": [1, 2, 3]},
}
N = 4000  # replicates for the moment tests


def test_draw_is_deterministic_per_seed_and_replicate():
    pop = parse_population(TABLE)
    assert draw(pop, 2012, 7) == draw(parse_population(dict(TABLE)), 2012, 7)
    assert draw(pop, 2012, 7) != draw(pop, 2012, 8)
    assert draw(pop, 2012, 7) != draw(pop, 2013, 7)


def test_draw_is_common_across_conditions_and_stable_per_parameter():
    """The draw depends on (seed, replicate) only, and one parameter's value does not
    depend on which other parameters the population draws."""
    full = parse_population(TABLE)
    alone = parse_population({"mistake": TABLE["mistake"]})
    for r in range(20):
        assert draw(full, 5, r)["mistake"] == draw(alone, 5, r)["mistake"]


def test_drawn_values_resolve_as_trainer_parameters():
    pop = parse_population(TABLE)
    for r in range(50):
        values = draw(pop, 1, r)
        cfg = resolve_trainer(TrainerParams(**values))
        assert cfg["preset"] in ("typical", "attentive")
        assert isinstance(cfg["max_presses"], int)
        assert 0.2 <= cfg["delay_median"] <= 1.0


@pytest.mark.parametrize("name", ["mistake", "attend", "fatigue_seconds", "delay_median"])
def test_sample_moments_match_the_declared_distribution(name):
    """Mean within 4 standard errors, sd within 5 %, and a KS test at alpha = 0.001."""
    pop = parse_population({name: TABLE[name]})
    d = dict(pop.params)[name]
    x = np.array([draw(pop, 99, r)[name] for r in range(N)])
    m, s = moments(d)
    assert abs(x.mean() - m) < 4 * s / math.sqrt(N)
    assert abs(x.std(ddof=1) / s - 1) < 0.05
    assert stats.kstest(x, d.frozen().cdf).pvalue > 0.001
    lo, hi = d.arg("lo"), d.arg("hi")
    assert x.min() >= lo and x.max() <= hi


def test_beta_moments_are_the_beta_distribution():
    d = dict(parse_population(TABLE).params)["mistake"]
    m, s = moments(d)
    assert m == pytest.approx(2 / 20)
    assert s == pytest.approx(math.sqrt(2 * 18 / (20**2 * 21)))


def test_categorical_frequencies_match_weights():
    pop = parse_population({k: TABLE[k] for k in ("preset", "max_presses")})
    got = [draw(pop, 3, r) for r in range(N)]
    n_typ = sum(g["preset"] == "typical" for g in got)
    assert stats.binomtest(n_typ, N, 0.75).pvalue > 0.001
    counts = np.bincount([g["max_presses"] for g in got], minlength=4)[1:]
    assert stats.chisquare(counts).pvalue > 0.001


@pytest.mark.parametrize(("table", "where", "msg"), [
    ({"mistak": {"dist": "beta", "a": 2, "b": 3}}, "trainer.population.mistak",
     "not a drawable trainer parameter"),
    ({"mistake": {"dist": "gauss"}}, "trainer.population.mistake.dist", "allowed: uniform"),
    ({"mistake": 0.1}, "trainer.population.mistake", "table with a 'dist' key"),
    ({"mistake": {"dist": "beta", "a": 2}}, "trainer.population.mistake.b", "missing"),
    ({"mistake": {"dist": "beta", "a": -1, "b": 2}}, "trainer.population.mistake.a", "> 0"),
    ({"mistake": {"dist": "uniform", "lo": 0.1, "hi": 1.5}}, "trainer.population.mistake.hi",
     "outside mistake's allowed range [0, 1]"),
    ({"mistake": {"dist": "uniform", "lo": 0.5, "hi": 0.2}}, "trainer.population.mistake",
     "lo < hi"),
    ({"mistake": {"dist": "uniform", "lo": 0, "hi": 1, "mean": 2}},
     "trainer.population.mistake.mean", "unknown key"),
    ({"attend": {"dist": "log-uniform", "lo": 0, "hi": 1}}, "trainer.population.attend.lo",
     "lo > 0"),
    ({"max_presses": {"dist": "uniform", "lo": 1, "hi": 3}}, "trainer.population.max_presses",
     "only dist 'categorical'"),
    ({"preset": {"dist": "categorical", "values": ["typical", "none"]}},
     "trainer.population.preset.values", "bad value 'none'"),
    ({"judgement": {"dist": "categorical", "values": ["threshold"], "weights": [1, 2]}},
     "trainer.population.judgement.weights", "list of 1 numbers"),
    ({"log": {"dist": "categorical", "values": ["a.csv"]}}, "trainer.population.log",
     "not a drawable"),
    ({}, "trainer.population", "non-empty"),
])
def test_bad_tables_name_the_key(table, where, msg):
    with pytest.raises(PopulationError) as err:
        parse_population(table)
    assert err.value.where == where
    assert msg in str(err.value)
    assert str(err.value).startswith(where + ": ")
    assert isinstance(err.value, ValueError)


def test_describe_names_every_parameter():
    lines = describe(parse_population(TABLE))
    assert len(lines) == len(TABLE)
    beta = next(s for s in lines if s.startswith("mistake"))
    assert beta.startswith("mistake ~ beta(a=2, b=18) on [0, 1]: mean 0.1, sd 0.0655")
    assert any(s.startswith("preset ~ categorical('typical' 0.75, 'attentive' 0.25)")
               for s in lines)
