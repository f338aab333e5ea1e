"""``tamerbench calibrate --log``: bad input exits 2 with a one-line error naming it."""

from __future__ import annotations

import pytest

from tamerbench.cli import main


def _log(tmp_path, text="time,value\n0.3,1\n"):
    path = tmp_path / "reward-log.csv"
    path.write_text(text)
    return path


@pytest.mark.parametrize("make, extra, why", [
    (lambda t: t / "nope.csv", [], "reward log not found"),
    (_log, [], "session study (study.toml) not found"),
    (_log, ["--n-boot", "3"], "--n-boot must be at least 10"),
    (_log, ["--burst-gap", "0"], "--burst-gap must be positive"),
    (_log, ["--tolerance", "1.5"], "--tolerance must be in [0, 1]"),
])
def test_bad_calibrate_log_input_exits_2(tmp_path, capsys, make, extra, why):
    log = make(tmp_path)
    assert main(["calibrate", "--log", str(log), "--out", str(tmp_path / "o"), *extra]) == 2
    err = capsys.readouterr().err
    assert why in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_a_step_mode_log_is_refused(tmp_path, capsys):
    log = _log(tmp_path, "episode,step,value\n1,3,1\n")
    (tmp_path / "study.toml").write_text("")
    assert main(["calibrate", "--log", str(log), "--out", str(tmp_path / "o")]) == 2
    assert "needs a time-mode log" in capsys.readouterr().err


def _steps(z):
    import numpy as np

    from tamerbench.live.calibrate import SessionSteps

    z = np.asarray(z, float)
    return SessionSteps(t=np.arange(z.size) * 0.2, training=np.ones(z.size, bool),
                        oracle_sign=np.where(z >= 0, 1, -1), z=z, step_seconds=0.2,
                        task="mountain_car")


def test_intensity_fits_press2_where_the_model_can_give_the_repeats():
    import numpy as np

    from tamerbench.live.calibrate import intensity

    # tolerance 0.5: approvals' margins r = (z + 0.5) / 0.5 spread evenly over [0, 1];
    # disapprovals' margins r = (-0.5 - z) / 0.5 as well
    z = np.concatenate([np.linspace(-0.5, 0, 1001), np.linspace(-1, -0.5, 1001)[:-1]])
    count = np.array([2] * 30 + [1] * 70)  # 30 % of judgements repeat
    out = intensity(_steps(z), 0.5, 0.5, count)
    assert out["max_presses"] == 2 and out["note"] == ""
    assert abs(out["press2"] - 0.7) < 0.01  # P(r >= 0.7) = 0.3 on both sides
    # tolerance 0: every approval has margin 1, so 30 % repeats with half approvals cannot be
    out = intensity(_steps(z), 0.0, 0.5, count)
    assert out["max_presses"] == 1 and "repeats left out" in out["note"]
    # rare repeats are not fitted at all
    out = intensity(_steps(z), 0.5, 0.5, np.array([2] * 5 + [1] * 95))
    assert out["max_presses"] == 1 and out["note"] == ""
