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
