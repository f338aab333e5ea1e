"""``tamerbench validate`` prints the detectable effect of the study's run count."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tamerbench import cli
from tamerbench.report.power import detectable_effect, power_at

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def _d(text: str, label: str) -> float:
    return float(re.search(rf"{label} d >= ([0-9.]+)", text).group(1))


@pytest.mark.parametrize("study, runs, test_runs", [("paper-seq-mc.toml", 40, 30),
                                                    ("quickstart.toml", 20, 15)])
def test_validate_prints_the_detectable_effect_of_the_run_count(capsys, study, runs, test_runs):
    assert cli.main(["validate", str(STUDIES / study)]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if f"two conditions, {runs} runs each" in x)
    assert _d(line, "two-sided") == pytest.approx(detectable_effect(runs), abs=0.005)
    assert _d(line, "one-sided") == pytest.approx(
        detectable_effect(runs, alternative="greater"), abs=0.005)
    line = next(x for x in out.splitlines() if f"{test_runs} test runs per arm" in x)
    assert _d(line, "one-sided") == pytest.approx(
        detectable_effect(test_runs, alternative="greater"), abs=0.005)
    assert "Cohen's d" in out and "unknown until the runs exist" in out


def test_the_power_lines_say_whether_findings_can_be_reproduced():
    # 40 runs: 30 test runs, one-sided power at d = 0.8 is 0.92 -> enough
    assert power_at(0.8, 30, alternative="greater") == pytest.approx(0.92, abs=0.01)
    assert "enough for a 'reproduced' verdict" in cli.power_lines(40)[2]
    # 12 runs: 9 test runs, power 0.5 -> inconclusive
    assert "inconclusive: underpowered" in cli.power_lines(12)[2]
    # the two-sided numbers of docs/report.md: n = 40 -> 0.63, n = 12 -> 1.2, n = 6 -> 1.8
    assert "d >= 0.63" in cli.power_lines(40)[1]
    assert "d >= 1.2" in cli.power_lines(12)[1]
    assert "d >= 1.8" in cli.power_lines(6)[1]
    assert "nothing (fewer than 2 runs)" in cli.power_lines(1)[1]
    assert "no test" in cli.power_lines(1)[2]
