"""The trainer model: sampled behaviour matches its configured distributions."""

import numpy as np
import pytest
from scipy import integrate, stats

from tamerbench.oracles import Oracle
from tamerbench.spec import TrainerParams
from tamerbench.trainers import core
from tamerbench.trainers import events as ev
from tamerbench.trainers.build import params_array
from tamerbench.trainers.presets import resolve_trainer

DT = 0.2
ALPHA = 0.001  # goodness-of-fit tests must not reject at this level (fixed seeds)


def line_oracle() -> Oracle:
    """1-D oracle on [0, 1] with Q = [0, -s, -1]: action 1 has z = -s exactly (spread 1)."""
    s = np.linspace(0.0, 1.0, 11)
    q = np.stack([np.zeros_like(s), -s, -np.ones_like(s)], axis=1)
    return Oracle(np.zeros(1), np.ones(1), np.array([11], np.int64), q)


def model(**over) -> core.Trainer:
    base = dict(attend=1.0, delay="fixed", delay_seconds=0.0)
    cfg = resolve_trainer(TrainerParams(preset="ideal", **(base | over)))
    return core.trainer_of(core.TRAINER_MODEL, params_array(cfg), 3, DT, knowledge=line_oracle())


def drive(tr, n, seed=0, action=1, states=None):
    """Call the trainer on n steps; return its events (t, h, t_judged) and judged states."""
    rng = np.random.default_rng(seed)
    if states is None:
        states = np.random.default_rng(seed + 1000).random((n, 1))
    q = ev.make_queue(64)
    out = []
    for i in range(n):
        ev.trainer_emit(tr, DT * i, 1, i, states[i], action, states[i], rng, q)
        while True:
            has, t, h, judged = ev.queue_pop_due_judged(q, np.inf)
            if not has:
                break
            out.append((t, h, judged))
    return np.array(out).reshape(-1, 3), states


# --------------------------------------------------------------------------- timing


@pytest.mark.parametrize(("over", "dist"), [
    (dict(delay="uniform", delay_lo=0.2, delay_hi=0.9), stats.uniform(0.2, 0.7)),
    (dict(delay="gamma", delay_shape=4.0, delay_scale=0.125), stats.gamma(4.0, scale=0.125)),
    (dict(delay="lognormal", delay_median=0.5, delay_sigma=0.35),
     stats.lognorm(0.35, scale=0.5)),
])
def test_delays_follow_their_distribution(over, dist):
    ev_, _ = drive(model(**over), 3000, seed=1)
    delays = ev_[:, 0] - ev_[:, 2]
    assert len(delays) == 3000
    assert stats.kstest(delays, dist.cdf).pvalue > ALPHA
    assert stats.kstest(delays + 0.05, dist.cdf).pvalue < ALPHA  # the test has power


def test_fixed_delay_is_exact():
    ev_, _ = drive(model(delay="fixed", delay_seconds=0.3), 200)
    assert np.allclose(ev_[:, 0] - ev_[:, 2], 0.3, rtol=0, atol=1e-12)


@pytest.mark.parametrize("attend", [0.3, 0.08])
def test_attention_rate_is_binomial(attend):
    tr = model(attend=attend)
    drive(tr, 4000, seed=2)
    judged = int(tr.state[core.S_JUDGED])
    assert stats.binomtest(judged, 4000, attend).pvalue > ALPHA
    assert tr.state[core.S_ACTIVE] == pytest.approx(4000 * DT)


def test_fatigue_thins_feedback_exponentially():
    n, f, attend = 3000, 120.0, 0.9
    tr = model(attend=attend, fatigue_seconds=f)
    ev_, _ = drive(tr, n, seed=3)
    p = attend * np.exp(-DT * np.arange(n) / f)
    judged_at = np.round(ev_[:, 2] / DT).astype(int)
    for lo, hi in [(0, 500), (500, 1500), (1500, 3000)]:
        k = np.sum((judged_at >= lo) & (judged_at < hi))
        mean, var = p[lo:hi].sum(), (p[lo:hi] * (1 - p[lo:hi])).sum()
        assert abs(k - mean) / np.sqrt(var) < 3.5


def test_duty_cycle_and_active_time():
    tr = model(duty_on=1.0, duty_off=1.0)
    ev_, _ = drive(tr, 100)
    assert np.all((ev_[:, 2] + 1e-9) % 2.0 < 1.0)
    assert len(ev_) == 50 and tr.state[core.S_ACTIVE] == pytest.approx(50 * DT)


def test_min_gap_between_presses():
    tr = model(delay="lognormal", delay_median=0.5, delay_sigma=0.3, min_gap=0.3,
               max_presses=3, tolerance=0.2, press2=0.3, press3=0.6)
    ev_, _ = drive(tr, 2000, seed=4)
    t = np.sort(ev_[:, 0])
    assert np.all(np.diff(t) >= 0.3 - 1e-12)
    assert tr.state[core.S_DROPPED] > 0
    assert tr.state[core.S_EVENTS] == len(ev_)


# --------------------------------------------------------------------------- judgement


def test_threshold_signs_and_dead_band():
    ev_, states = drive(model(tolerance=0.2, band=0.3), 2000, seed=5)
    s = states[np.round(ev_[:, 2] / DT).astype(int), 0]
    assert np.all(ev_[s <= 0.2 - 1e-9, 1] == 1.0)
    assert np.all(ev_[s > 0.5 + 1e-9, 1] == -1.0)
    assert not np.any((s > 0.2 + 1e-9) & (s < 0.5 - 1e-9))  # silence in the band


def test_mistake_flip_rate_is_binomial():
    ev_, _ = drive(model(mistake=0.15), 3000, seed=6, action=0)  # always optimal: z = 0
    flips = int(np.sum(ev_[:, 1] < 0))
    assert len(ev_) == 3000
    assert stats.binomtest(flips, 3000, 0.15).pvalue > ALPHA


def test_positivity_drops_disapprovals():
    tr = model(drop_negative=0.4)
    ev_, _ = drive(tr, 3000, seed=7, action=2)  # always the worst action: z = -1
    assert np.all(ev_[:, 1] == -1.0)
    assert stats.binomtest(len(ev_), 3000, 0.6).pvalue > ALPHA


def test_boltzmann_approval_rate():
    tol, temp = 0.2, 0.1
    ev_, _ = drive(model(judgement="boltzmann", tolerance=tol, temperature=temp), 3000, seed=8)
    p, _ = integrate.quad(lambda s: 1 / (1 + np.exp(-(tol - s) / temp)), 0, 1)
    assert stats.binomtest(int(np.sum(ev_[:, 1] > 0)), 3000, p).pvalue > ALPHA


@pytest.mark.parametrize("mode", ["separate", "combined"])
def test_intensity_counts_chi_square(mode):
    # z = -s uniform on [-1, 0]; the relative margin r is uniform on [0, 1] on each side
    tr = model(tolerance=0.2, max_presses=3, press2=0.5, press3=0.8, press_mode=mode)
    ev_, _ = drive(tr, 3000, seed=9)
    if mode == "separate":
        _, presses = np.unique(ev_[:, 2], return_counts=True)
        assert np.all(np.abs(ev_[:, 1]) == 1.0)
    else:
        presses = np.abs(ev_[:, 1]).astype(int)
    counts = np.bincount(presses, minlength=4)[1:]
    assert counts.sum() == 3000 and tr.state[core.S_PRESSES] == presses.sum()
    assert stats.chisquare(counts, 3000 * np.array([0.5, 0.3, 0.2])).pvalue > ALPHA


def test_max_presses_caps_intensity():
    ev_, _ = drive(model(tolerance=0.2, max_presses=2, press2=0.5, press3=0.8), 500)
    _, presses = np.unique(ev_[:, 2], return_counts=True)
    assert presses.max() == 2


# --------------------------------------------------------------------------- randomness


def test_same_seed_same_events_other_seed_differs():
    def events(seed):
        tr = core.trainer_of(*ev.trainer_preset("typical"), 3, DT, knowledge=line_oracle())
        return drive(tr, 800, seed=seed, states=np.linspace(0, 1, 800)[:, None])[0]

    a, b, c = events(11), events(11), events(12)
    assert np.array_equal(a, b)
    assert len(a) > 50 and (a.shape != c.shape or not np.array_equal(a, c))


def test_trainer_draws_only_from_its_rng():
    before = np.random.get_state()[1].copy()
    rng = np.random.default_rng(0)
    state0 = rng.bit_generator.state
    drive(model(), 100)  # deterministic trainer: attends always, fixed delay
    np.random.default_rng(0)
    assert np.array_equal(np.random.get_state()[1], before)
    tr, q = model(), ev.make_queue(64)
    s = np.array([0.3])
    ev.trainer_emit(tr, 0.0, 1, 0, s, 1, s, rng, q)
    assert rng.bit_generator.state == state0  # nothing random configured: no draw
    tr2 = model(attend=0.5)
    ev.trainer_emit(tr2, 0.0, 1, 0, s, 1, s, rng, q)
    assert rng.bit_generator.state != state0


# --------------------------------------------------------------------------- policy-dependent


def test_praise_fades_once_good_behaviour_is_habitual():
    """Always the optimal action: the habit share tends to 1, so approvals are withheld with
    probability -> habituation; early approvals are all delivered."""
    h, m, n = 0.6, 20.0, 3000
    tr = model(habituation=h, habit_memory=m)
    ev_, _ = drive(tr, n, seed=21, action=0)
    assert np.all(ev_[:, 1] == 1.0)
    judged_at = np.round(ev_[:, 2] / DT).astype(int)
    late = int(np.sum(judged_at >= 500))  # habit > 1 - (1 - 1/20)**500 ~ 1
    assert stats.binomtest(late, n - 500, 1 - h).pvalue > ALPHA
    early = int(np.sum(judged_at < 5))  # habit <= 1 - 0.95**4 = 0.19 here
    assert early >= 3
    assert tr.state[core.S_HABIT] == pytest.approx(1.0, abs=1e-9)


def test_habituation_leaves_disapproval_and_tracks_the_policy():
    """Action 1 has z = -s, s uniform: half the judgements approve (tolerance 0.5), so the
    habit share is about 0.5; approvals thin by habituation * 0.5, disapprovals stay."""
    h, n = 0.8, 4000
    base, _ = drive(model(tolerance=0.5), n, seed=22)
    ev_, _ = drive(model(tolerance=0.5, habituation=h, habit_memory=50.0), n, seed=22)
    neg_base, neg = int(np.sum(base[:, 1] < 0)), int(np.sum(ev_[:, 1] < 0))
    assert neg == neg_base  # same states, same judgements: every disapproval delivered
    pos = int(np.sum(ev_[:, 1] > 0))
    assert stats.binomtest(pos, int(np.sum(base[:, 1] > 0)), 1 - h * 0.5).pvalue > ALPHA
    worst, _ = drive(model(habituation=h), 500, seed=23, action=2)
    assert len(worst) == 500 and np.all(worst[:, 1] == -1.0)  # nothing to habituate to


# --------------------------------------------------------------------------- budgets


@pytest.mark.parametrize("mode", ["separate", "combined"])
def test_press_budget_is_exact(mode):
    tr = model(tolerance=0.2, max_presses=3, press2=0.3, press3=0.6, press_mode=mode,
               budget_presses=101)
    ev_, _ = drive(tr, 1000, seed=24)
    assert np.abs(ev_[:, 1]).sum() == 101 == tr.state[core.S_PRESSES]
    judged_at = np.round(ev_[:, 2] / DT).astype(int)
    assert judged_at.max() < 100  # >= 1 press per step: spent within the first 101 steps


def test_seconds_budget_stops_training_time():
    tr = model(budget_seconds=30.0)
    ev_, _ = drive(tr, 1000, seed=25)
    assert len(ev_) == 150 and tr.state[core.S_ACTIVE] == pytest.approx(30.0)
    assert ev_[:, 2].max() < 30.0


def test_knox_trainer_respects_its_budget():
    from tamerbench.trainers.build import make_trainer

    tr = make_trainer(TrainerParams(preset="knox-handcoded", budget_presses=40), "mountain_car",
                      "rl-library")
    q, rng, s = ev.make_queue(64), np.random.default_rng(0), np.array([-0.5, 0.01])
    total = 0
    for i in range(100):
        total += ev.trainer_emit(tr, DT * i, 1, i, s, 2, s, rng, q)
        while ev.queue_pop_due_judged(q, np.inf)[0]:
            pass
    assert total == 40 == tr.state[core.S_PRESSES]
