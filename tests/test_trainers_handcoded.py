import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from tamerbench.trainers import events as ev
from tamerbench.trainers import handcoded as hc
from tamerbench.trainers.core import trainer_of


def _pop_all(q, t_now=np.inf):
    out = []
    while True:
        has, t, h, judged = ev.queue_pop_due_judged(q, t_now)
        if not has:
            return out
        out.append((t, h, judged))


def test_queue_orders_by_time_stable_for_ties():
    q = ev.make_queue(8)
    for i, t in enumerate([0.5, 0.3, 0.9, 0.3, 0.1]):
        ev.queue_push(q, t, float(i), 0.0)
    got = _pop_all(q)
    assert [t for t, _, _ in got] == [0.1, 0.3, 0.3, 0.5, 0.9]
    assert [h for _, h, _ in got] == [4.0, 1.0, 3.0, 0.0, 2.0]


def test_queue_pop_due_respects_clock():
    q = ev.make_queue(4)
    ev.queue_push(q, 1.0, 1.0, 0.5)
    ev.queue_push(q, 2.0, -1.0, 1.5)
    assert ev.queue_pop_due(q, 0.99) == (False, 0.0, 0.0)
    assert ev.queue_pop_due(q, 1.0) == (True, 1.0, 1.0)
    assert ev.queue_pop_due(q, 1.5)[0] is False
    assert ev.queue_pop_due_judged(q, 5.0) == (True, 2.0, -1.0, 1.5)
    assert ev.queue_pop_due(q, 5.0)[0] is False


def test_queue_full_raises():
    q = ev.make_queue(2)
    ev.queue_push(q, 1.0, 1.0, 0.0)
    ev.queue_push(q, 2.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="full"):
        ev.queue_push(q, 3.0, 1.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(hs.lists(hs.tuples(hs.booleans(), hs.floats(0.0, 10.0)), max_size=60))
def test_queue_matches_sorted_reference_with_wraparound(ops):
    q = ev.make_queue(5)
    ref = []
    for k, (push, t) in enumerate(ops):
        if push and len(ref) < 5:
            ev.queue_push(q, t, float(k), 0.0)
            ref.append((t, float(k)))
            ref.sort(key=lambda e: e[0])  # stable: ties keep insertion order
        else:
            has, t_got, h_got = ev.queue_pop_due(q, t)
            due = bool(ref) and ref[0][0] <= t
            assert has == due
            if due:
                assert (t_got, h_got) == ref.pop(0)


@pytest.mark.parametrize(("v", "action", "want"), [
    (0.01, 2, 1.0), (0.01, 0, -1.0), (0.01, 1, -1.0),
    (-0.02, 0, 1.0), (-0.02, 2, -1.0), (-0.02, 1, -1.0),
    (0.0, 2, 1.0), (0.0, 0, -1.0), (0.0, 1, -1.0),
])
def test_knox_signs(v, action, want):
    assert hc.knox_feedback(np.array([-0.5, v]), action) == want


@pytest.mark.parametrize("delay", [0.5, 0.3, 0.0])
def test_knox_fixed_delay_and_no_randomness(delay):
    code, params = ev.trainer_preset("knox-handcoded")
    assert code == ev.TRAINER_KNOX and params[hc.KNOX_DELAY] == 0.5
    params = hc.knox_params(delay)
    q = ev.make_queue(8)
    rng = np.random.default_rng(3)
    before = rng.bit_generator.state
    s = np.array([-0.4, -0.01])
    tr = trainer_of(ev.TRAINER_KNOX, params)
    for i in range(3):
        n = ev.trainer_emit(tr, 0.2 * i, 1, i, s, 0, s, rng, q)
        assert n == 1
    assert rng.bit_generator.state == before
    got = _pop_all(q)
    assert [t for t, _, _ in got] == pytest.approx([0.2 * i + delay for i in range(3)])
    assert [j for _, _, j in got] == pytest.approx([0.2 * i for i in range(3)])
    assert all(h == 1.0 for _, h, _ in got)


def test_trainer_none_and_presets():
    code, params = ev.trainer_preset("none")
    q = ev.make_queue(2)
    s = np.zeros(2)
    tr = trainer_of(code, params)
    assert ev.trainer_emit(tr, 0.0, 1, 0, s, 2, s, np.random.default_rng(0), q) == 0
    assert q.count[0] == 0
    with pytest.raises(ValueError, match="unknown preset"):
        ev.trainer_preset("nobody")
    with pytest.raises(ValueError, match="non-negative"):
        hc.knox_params(-1.0)
