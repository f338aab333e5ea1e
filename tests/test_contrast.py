"""Two-arm comparisons, power numbers and the β-selection scheme's false-positive rate."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from statsmodels.stats.power import TTestIndPower

from tamerbench.report import contrast, power
from tamerbench.report import findings as F
from tamerbench.report import stats as rstats


def test_paired_and_welch_match_scipy() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(1, 2, 12), rng.normal(0, 1, 12)
    rep = np.arange(12)
    paired = contrast.compare(a, b, "greater", rep_a=rep, rep_b=rep)
    ref = stats.ttest_rel(a, b, alternative="greater")
    ci = stats.ttest_rel(a, b).confidence_interval()
    assert paired["test"] == "paired t"
    assert paired["t"] == pytest.approx(ref.statistic) and paired["p"] == pytest.approx(ref.pvalue)
    assert (paired["ci_low"], paired["ci_high"]) == pytest.approx((ci.low, ci.high))
    assert paired["corr"] == pytest.approx(np.corrcoef(a, b)[0, 1])
    welch = contrast.compare(a, b[:9], "less")
    ref = stats.ttest_ind(a, b[:9], equal_var=False, alternative="less")
    assert welch["test"] == "Welch t" and welch["df"] == pytest.approx(ref.df)
    assert welch["p"] == pytest.approx(ref.pvalue) and np.isnan(welch["corr"])
    assert welch["g"] == pytest.approx(rstats.hedges_g(a, b[:9]))


def test_pairing_follows_replicates_not_row_order() -> None:
    a, b = np.array([1.0, 2.0, 3.0, 5.0]), np.array([0.0, 1.5, 2.0, 4.0])
    shuffled = contrast.compare(a[::-1], b, rep_a=[3, 2, 1, 0], rep_b=[0, 1, 2, 3])
    assert shuffled["t"] == pytest.approx(stats.ttest_rel(a, b).statistic)
    unmatched = contrast.compare(a, b, rep_a=[0, 1, 2, 3], rep_b=[0, 1, 2, 4])
    assert unmatched["test"] == "Welch t"


def test_equivalence_by_tost() -> None:
    rng = np.random.default_rng(1)
    base = rng.normal(0, 1, 60)
    same = contrast.compare(base + rng.normal(0, 0.1, 60), base, "equivalent",
                            rep_a=np.arange(60), rep_b=np.arange(60))
    far = contrast.compare(base + 2.0, base, "equivalent", rep_a=np.arange(60),
                           rep_b=np.arange(60))
    assert same["test"] == "paired t (TOST)" and same["significant"]
    assert not far["significant"] and far["p"] > 0.5


def test_power_numbers_match_statsmodels_and_hand_values() -> None:
    assert power.detectable_effect(40) == pytest.approx(0.634, abs=1e-3)
    assert power.detectable_effect(12) == pytest.approx(1.197, abs=1e-3)
    assert math.isnan(power.detectable_effect(1))
    # the detectable effect has the required power (noncentral t, computed directly)
    d, n = power.detectable_effect(20, alternative="greater"), 20
    crit = stats.t.isf(0.05, 2 * n - 2)
    assert stats.nct.sf(crit, 2 * n - 2, d * math.sqrt(n / 2)) == pytest.approx(0.8, abs=1e-6)
    for d in (0.05, 0.3, 0.8, 2.0):
        for alt, sm in (("two-sided", "two-sided"), ("greater", "larger")):
            ref = TTestIndPower().solve_power(d, power=0.8, alpha=0.05, alternative=sm)
            assert power.runs_needed(d, alternative=alt) == max(2, math.ceil(ref))
    assert math.isnan(power.runs_needed(0.0))


def test_underpowered_flag_follows_the_reference_effect() -> None:
    x = np.arange(5.0)
    small = contrast.compare(x, x + 10, "less")
    assert small["underpowered"] and small["power"] < contrast.POWER
    big = np.arange(30.0)
    assert not contrast.compare(big, big + 1, "less")["underpowered"]
    assert contrast.design_power(30, 30, 0.05, "greater") == pytest.approx(
        TTestIndPower().power(contrast.D_REF, 30, 0.05, alternative="larger"))


def _conds(values: np.ndarray, technique: str) -> list[F.Cond]:
    """Conditions (one per row of runs, all of one technique) with replicates 0..n-1."""
    n = values.shape[1]
    return [F.Cond(study="s", task="t", mode="sequential", technique=technique, source="H",
                   condition=f"{technique} {k}", beta=float(k), cs=0.0, train_start=1,
                   replicate=np.arange(n), values={F.MEAN: v, F.END: v})
            for k, v in enumerate(values)]


def _rejection_rates(n_studies: int, split: bool, seed: int) -> dict[str, float]:
    """Share of null studies in which technique A (5 β values) is found different from B (1)."""
    rng = np.random.default_rng(seed)
    hits = dict(greater=0, two=0)
    for _ in range(n_studies):
        crn = rng.normal(0, 0.5, 40)  # shared per replicate: no difference between techniques
        a = _conds(rng.normal(0, 1, (5, 40)) + crn, "A")
        b = _conds(rng.normal(0, 1, (1, 40)) + crn, "B")
        if split:  # the report's scheme: select on the selection replicates, test on the rest
            ca, cb = F.select(a, "best", "beta").cond, F.select(b, "best", "beta").cond
        else:  # naive: select and test on the same (all) runs
            ca, cb = (max(c, key=lambda x: x.values[F.MEAN].mean()) for c in (a, b))
        half = "test" if split else "all"
        (xa, ra), (xb, rb) = ca.arm(F.MEAN, half), cb.arm(F.MEAN, half)
        res = contrast.ttest(xa, xb, contrast.matched(xa, xb, ra, rb))
        hits["greater"] += res.pvalue("greater") < 0.05
        hits["two"] += res.pvalue("two-sided") < 0.05
    return {k: v / n_studies for k, v in hits.items()}


def test_best_beta_selection_keeps_the_false_positive_rate_at_alpha() -> None:
    """On null data the split scheme rejects at alpha within Monte Carlo error; selecting and
    testing on the same runs does not (so the check can fail)."""
    n = 2000
    mc_error = 3 * math.sqrt(0.05 * 0.95 / n)
    split = _rejection_rates(n, split=True, seed=11)
    assert abs(split["greater"] - 0.05) < mc_error, split
    assert abs(split["two"] - 0.05) < mc_error, split
    naive = _rejection_rates(n, split=False, seed=11)
    assert naive["greater"] > 0.05 + 2 * mc_error, naive

