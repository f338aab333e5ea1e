import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.stats as st

from tamerbench.engine import credit as cr
from tamerbench.spec import CreditParams

UNI = cr.make_credit_model(CreditParams())  # uniform [0.2, 0.8], 0.2 s steps, extrapolate


def _buffer(model, starts, trainable=True):
    buf = cr.make_credit_buffer(model, 2, margin=len(starts))
    for i, t in enumerate(starts):
        flag = trainable[i] if isinstance(trainable, list) else trainable
        cr.credit_push_step(buf, np.array([t, -t]), i % 3, t, flag)
    return buf


def _drain(buf, model, t_now=None):
    out = np.zeros(buf.state.shape[1])
    results = []
    while True:
        if t_now is None:
            res = cr.credit_flush(buf, model, out)
        else:
            res = cr.credit_pop_ready(buf, model, t_now, out)
        if res[0] == cr.NOT_READY:
            return results
        results.append((res, out.copy()))


def test_gamma_cdf_matches_scipy():
    for shape in (0.3, 1.0, 2.0, 4.5, 30.0):
        for scale in (0.05, 0.2, 1.3):
            for x in np.concatenate([np.linspace(0.0, 5.0, 41), [1e-4, 20.0, 80.0]]):
                want = st.gamma.cdf(x, shape, scale=scale)
                assert abs(cr.gamma_cdf(x, shape, scale) - want) < 1e-10, (shape, scale, x)


def test_gamma_max_delay_is_quantile():
    model = cr.make_credit_model(CreditParams(density="gamma", shape=2.0, scale=0.2))
    assert model.max_delay == pytest.approx(st.gamma.ppf(cr.GAMMA_QUANTILE, 2.0, scale=0.2),
                                            rel=1e-10)
    assert model.norm == pytest.approx(cr.GAMMA_QUANTILE, abs=1e-12)
    assert cr.delay_cdf(model, model.max_delay) == 1.0
    assert cr.delay_cdf(model, model.max_delay * (1 - 1e-9)) == pytest.approx(1.0, abs=1e-9)
    assert UNI.max_delay == 0.8


def test_uniform_cdf():
    assert cr.uniform_cdf(0.1, 0.2, 0.8) == 0.0
    assert cr.uniform_cdf(0.5, 0.2, 0.8) == pytest.approx(0.5)
    assert cr.uniform_cdf(0.9, 0.2, 0.8) == 1.0
    assert cr.uniform_cdf(0.3, 0.3, 0.3) == 1.0  # point mass


def test_bad_params_rejected():
    with pytest.raises(ValueError, match="density"):
        cr.make_credit_model(CreditParams(density="normal"))
    with pytest.raises(ValueError, match="lo <= hi"):
        cr.make_credit_model(CreditParams(lo=0.9, hi=0.2))
    with pytest.raises(ValueError, match="step_seconds"):
        cr.make_credit_model(CreditParams(step_seconds=0.0))


def test_step_credit_hand_values():
    third, sixth = 1 / 3, 1 / 6
    for t_start, want in ((0.6, sixth), (0.8, third), (1.0, third), (1.2, sixth), (1.4, 0.0)):
        assert cr.step_credit(UNI, 1.5, t_start) == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize("params", [CreditParams(), CreditParams(step_seconds=0.15, lo=0.1),
                                    CreditParams(density="gamma", shape=2.0, scale=0.2),
                                    CreditParams(density="gamma", shape=0.7, scale=0.3)])
def test_one_event_full_coverage_sums_to_one(params):
    model = cr.make_credit_model(params)
    step = model.step_seconds
    n = int(np.ceil((model.max_delay + 2 * step) / step)) + 2
    starts = [i * step for i in range(n)]
    t = starts[-1] + 0.5 * step  # all delays in [0, max_delay] are covered
    buf = _buffer(model, starts)
    total = cr.credit_apply_event(buf, model, t, 2.0)
    assert total == pytest.approx(1.0, abs=1e-12)
    assert buf.credit.sum() == pytest.approx(1.0, abs=1e-12)
    assert buf.num.sum() == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("params", [CreditParams(),
                                    CreditParams(density="gamma", shape=2.0, scale=0.2)])
def test_one_event_partial_coverage(params):
    model = cr.make_credit_model(params)
    step = model.step_seconds
    first = 1.0
    starts = [first + i * step for i in range(12)]
    t = 1.5
    buf = _buffer(model, starts)
    total = cr.credit_apply_event(buf, model, t, 1.0)
    # the steps cover delays in [0, t - first]: mass F(t - first)
    assert total == pytest.approx(cr.delay_cdf(model, t - first), abs=1e-12)
    if model.density == cr.UNIFORM:
        assert total == pytest.approx(0.5, abs=1e-12)


def test_delay_outside_window_credits_nothing():
    buf = _buffer(UNI, [1.4, 1.6, 1.8])  # delays <= 0.1 s
    assert cr.credit_apply_event(buf, UNI, 1.5, 1.0) == 0.0
    buf = _buffer(UNI, [0.0, 0.2, 0.4])  # delays >= 1.1 s
    assert cr.credit_apply_event(buf, UNI, 1.5, 1.0) == 0.0
    assert np.all(buf.credit == 0.0) and np.all(buf.num == 0.0)
    assert all(res[0] == cr.NO_SAMPLE for res, _ in _drain(buf, UNI))


def test_untrainable_steps_get_nothing():
    starts = [0.6, 0.8, 1.0, 1.2]
    buf = _buffer(UNI, starts, trainable=[True, False, True, False])
    total = cr.credit_apply_event(buf, UNI, 1.5, 1.0)
    assert total == pytest.approx(1 / 6 + 1 / 3)
    assert buf.credit[1] == 0.0 and buf.credit[3] == 0.0 and buf.num[1] == 0.0
    statuses = [res[0] for res, _ in _drain(buf, UNI)]
    assert statuses == [cr.SAMPLE, cr.NO_SAMPLE, cr.SAMPLE, cr.NO_SAMPLE]


@pytest.mark.parametrize("extrapolate", [True, False])
def test_labels_hand_computed(extrapolate):
    model = UNI._replace(extrapolate=extrapolate)
    starts = [0.0, 0.2, 0.4, 0.6, 0.8]
    buf = _buffer(model, starts)
    cr.credit_apply_event(buf, model, 1.0, 1.0)
    cr.credit_apply_event(buf, model, 1.2, -0.5)
    got = {res[4]: res for res, _ in _drain(buf, model, t_now=10.0)}
    assert got[0][0] == cr.NO_SAMPLE
    # step 0.2: credit 1/3 from the first reward only (<= 0.5: never extrapolated)
    assert got[1][0] == cr.SAMPLE and got[1][2] == pytest.approx(1 / 3)
    assert got[1][3] == pytest.approx(1 / 3)
    # steps 0.4 and 0.6: 1/3 from each reward, sum h*c = 1/6, credit 2/3 > 0.5
    for i in (2, 3):
        assert got[i][3] == pytest.approx(2 / 3)
        assert got[i][2] == pytest.approx(0.25 if extrapolate else 1 / 6)
    # step 0.8: 1/3 from the second reward only
    assert got[4][2] == pytest.approx(-1 / 6)
    assert [got[i][1] for i in range(5)] == [i % 3 for i in range(5)]


def test_pop_ready_timing_and_state():
    buf = _buffer(UNI, [0.0, 0.2])
    cr.credit_apply_event(buf, UNI, 0.5, 1.0)
    out = np.zeros(2)
    assert cr.credit_pop_ready(buf, UNI, 1.0, out)[0] == cr.NOT_READY  # 1.0 = 0.8 + 0.2
    res = cr.credit_pop_ready(buf, UNI, 1.2, out)
    assert res[0] == cr.SAMPLE and res[4] == 0
    np.testing.assert_array_equal(out, [0.0, -0.0])
    assert cr.credit_pop_ready(buf, UNI, 1.2, out)[0] == cr.NOT_READY
    res = cr.credit_pop_ready(buf, UNI, 1.41, out)
    assert res[0] == cr.SAMPLE and res[4] == 1
    np.testing.assert_array_equal(out, [0.2, -0.2])
    assert cr.credit_pop_ready(buf, UNI, 99.0, out)[0] == cr.NOT_READY  # empty


def test_credit_received_query_and_full_buffer():
    buf = cr.make_credit_buffer(UNI, 1)
    cap = buf.t_start.shape[0]
    assert cap == cr.credit_capacity(UNI) == 4 + 2 + 4
    for i in range(cap):
        assert cr.credit_push_step(buf, np.zeros(1), 0, 0.2 * i, True) == i
    with pytest.raises(ValueError, match="full"):
        cr.credit_push_step(buf, np.zeros(1), 0, 0.2 * cap, True)
    cr.credit_apply_event(buf, UNI, 1.5, 1.0)
    assert cr.credit_received(buf, 4) == pytest.approx(1 / 3)
    assert cr.credit_received(buf, 99) == -1.0


def test_streaming_loop_with_every_step_trainer():
    """Ring buffer wraps; a trainer rewarding every step at +0.5 s gives each step credit 1."""
    step, n, delay = 0.2, 200, 0.5
    buf = cr.make_credit_buffer(UNI, 1)
    events = []  # (time, h, judged index)
    samples = {}
    out = np.zeros(1)
    rng = np.random.default_rng(0)
    hs = rng.choice([-1.0, 1.0], n)
    shares = []
    for i in range(n + 10):
        t_now = i * step
        while events and events[0][0] <= t_now:
            t, h, j = events.pop(0)
            total = cr.credit_apply_event(buf, UNI, t, h)
            shares.append(cr.step_credit(UNI, t, j * step) / total)
        while True:
            res = cr.credit_pop_ready(buf, UNI, t_now, out)
            if res[0] == cr.NOT_READY:
                break
            samples[res[4]] = res
        if i < n:
            cr.credit_push_step(buf, np.array([float(i)]), 0, t_now, True)
            events.append((t_now + delay, hs[i], i))
    for i in range(3, n - 3):
        status, _, label, credit, _ = samples[i]
        assert status == cr.SAMPLE and credit == pytest.approx(1.0, abs=1e-9)
        # weights 1/6, 1/3, 1/3, 1/6 from the rewards for steps i-1, i, i+1, i+2
        want = hs[i - 1] / 6 + hs[i] / 3 + hs[i + 1] / 3 + hs[i + 2] / 6
        assert label == pytest.approx(want, abs=1e-9)
    assert np.allclose(shares[5:-5], 1 / 3)


def test_pure_python_path():
    code = (
        "import numpy as np\n"
        "from tamerbench.engine import credit as cr, combine as cb\n"
        "from tamerbench.trainers import events as ev\n"
        "from tamerbench.spec import CreditParams\n"
        "m = cr.make_credit_model(CreditParams(density='gamma'))\n"
        "b = cr.make_credit_buffer(m, 2)\n"
        "q = ev.make_queue(8)\n"
        "rng = np.random.default_rng(1)\n"
        "for i in range(5):\n"
        "    s = np.array([-0.5, 0.01 * (i - 2)])\n"
        "    tr = ev.trainer_of(*ev.trainer_preset('knox-handcoded')) if i == 0 else tr\n"
        "    ev.trainer_emit(tr, 0.2 * i, 1, i, s, i % 3, s, rng, q)\n"
        "    cr.credit_push_step(b, s, i % 3, 0.2 * i, True)\n"
        "tot = 0.0\n"
        "while True:\n"
        "    has, t, h = ev.queue_pop_due(q, 10.0)\n"
        "    if not has:\n"
        "        break\n"
        "    tot += cr.credit_apply_event(b, m, t, h)\n"
        "out = np.zeros(2)\n"
        "assert cr.credit_flush(b, m, out)[0] == cr.SAMPLE\n"
        "el = cb.make_eligibility(10)\n"
        "cb.elig_train(el, np.array([1, 2]), np.array([1.0, 0.5]), 2, 0.2)\n"
        "cb.elig_decay(el, 0.5)\n"
        "beta = cb.elig_beta(el, np.array([1, 2]), np.array([1.0, 0.5]), 2, 2.0)\n"
        "a = cb.select_action(cb.CONTROL_SHARING, np.zeros(3), np.arange(3.0), 0.5, 0.1, 0,\n"
        "                     False, rng, np.zeros(3))\n"
        "print(round(tot, 6), round(beta, 6), a)\n"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    tot, beta, _ = proc.stdout.split()
    assert float(beta) == pytest.approx(1 / 6, abs=1e-6)  # 2 * (0.1 + 0.05 * 0.5) / 1.5
    assert 0.0 < float(tot) <= 5.0
