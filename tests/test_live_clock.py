"""The press clock: wall time in a shown step to the replay trainer's window of that step."""

from __future__ import annotations

import numpy as np

from tamerbench.live.clock import Window, press_time, step_start, window_end, window_low


def test_press_times_fall_in_the_replay_window_of_their_step():
    rng = np.random.default_rng(0)
    for ss in (0.2, 0.1, 0.05, 1 / 3):
        for k in list(range(0, 50)) + list(rng.integers(0, 10**7, 200)):
            k = int(k)
            w = Window(k, step_start(k, ss), 100.0)
            for frac in (-0.5, 0.0, 1e-12, 0.3, 0.999999999, 1.0, 2.0):
                t = press_time(w, 100.0 + frac * 0.05, 0.05, ss)
                # the replay trainer's test at step k (t_k <= t < t_k + ss), and not at k - 1
                assert step_start(k, ss) <= t < step_start(k, ss) + ss
                assert k == 0 or not t < step_start(k - 1, ss) + ss
                assert window_low(k, ss) <= t < window_end(k, ss)


def test_press_time_scales_wall_time_to_the_simulated_step():
    w = Window(10, step_start(10, 0.2), 50.0)
    assert press_time(w, 50.0, 0.02, 0.2) == step_start(10, 0.2)
    assert abs(press_time(w, 50.01, 0.02, 0.2) - (2.0 + 0.1)) < 1e-12
    assert press_time(w, 49.0, 0.02, 0.2) == press_time(w, 50.0, 0.02, 0.2)  # before: start
    assert press_time(w, 60.0, 0.02, 0.2) < window_end(10, 0.2)  # late: just inside the end
