"""The ``tamerbench`` command: run | validate | report | oracle | bench | calibrate | live.

Exit codes: 0 success, 2 bad input (one-line reason on stderr), 1 any other failure.
Each subcommand's work lives in its own module; this file only parses arguments.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from tamerbench.base.errors import UserError


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a study file", description="Run every run of a study.")
    p.add_argument("study", help="study file (TOML)")
    p.add_argument("--out", default="results", help="results root (default: results/)")
    p.add_argument("--backend", choices=("ray", "serial"), default="ray")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: all cores)")
    p.add_argument("--address", default=None,
                   help="Ray cluster address (default: $RAY_ADDRESS, else local)")
    p.add_argument("--resume", action="store_true", help="run only the runs that are missing")
    p.add_argument("--extend", action="store_true",
                   help="as --resume, for a folder of an earlier text of the study whose runs "
                        "this text all contains (a widened grid): keep them, run the new ones")
    p.set_defaults(handler="tamerbench.harness.execute:cli_run")


def _add_validate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="check a study file and print its runs; writes nothing",
                       description="Validate a study file: print conditions, runs, steps.")
    p.add_argument("study", help="study file (TOML)")
    p.set_defaults(handler="tamerbench.cli:cli_validate")


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write report.md, report.html and figures",
                       description="Write the statistical report of one or more studies' "
                                   "results (several folders: one combined report).")
    p.add_argument("results_dir", nargs="+", help="results/<study> folder(s)")
    p.add_argument("--out", default=None,
                   help="output folder (default: reports/<study>; required for several)")
    p.add_argument("--band", choices=("ci", "se"), default="ci",
                   help="learning-curve band: 95%% CI (default) or standard error")
    p.add_argument("--skip-bad", action="store_true",
                   help="leave out results files that fail verification (the report says so)"
                        " instead of refusing them")
    p.add_argument("--each", action="store_true",
                   help="one report per results folder, in OUT/<study>/ (default OUT: "
                        "reports/), from one process")
    p.set_defaults(handler="tamerbench.report.render:cli_report")


def _add_oracle(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("oracle", help="build or check oracle Q-functions",
                       description="Build or check the near-optimal Q-functions in oracles/.")
    p.add_argument("action", choices=("build", "check"))
    p.add_argument("task", nargs="?", default=None,
                   help="mountain_car or cart_pole (check: all if omitted)")
    p.add_argument("--variant", default=None, help="rl-library or gym (default: both)")
    p.add_argument("--dir", default=None,
                   help="oracle folder (default: $TAMERBENCH_ORACLES, else the repo's oracles/)")
    p.set_defaults(handler="tamerbench.oracles:cli_oracle")


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure env steps per second of named configurations",
                       description="Benchmark the compiled engine (and the pure-Python path).")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--only", default=None, help="comma-separated configuration names")
    p.add_argument("--quick", action="store_true", help="shorter measurements")
    p.add_argument("--no-compile", action="store_true",
                   help="skip the cold-compile and cache-load measurement")
    p.set_defaults(handler="tamerbench.bench:cli_bench")


def _add_calibrate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="fit trainer presets to the original human data "
                       "or to a live session's log",
                       description="Measure the original human models and fit the calibrated "
                       "trainer presets, or with --log fit a trainer to a live session "
                       "(docs/calibration.md).")
    p.add_argument("--out", default=None, help="report folder (default: reports/calibration; "
                   "with --log reports/calibration-<session>)")
    p.add_argument("--runs", type=int, default=4, help="runs per measured point (default 4)")
    p.add_argument("--human-dir", default=None,
                   help="folder of H1-100.model etc. (default: ../shared/data/knox-mc-hhat)")
    p.add_argument("--sessions", action="store_true", help="only measure the presets' "
                   "sessions in the paper's simultaneous setting (sessions.md, sessions.json)")
    p.add_argument("--log", default=None, help="a live session's reward-log.csv: fit a "
                   "trainer to that person instead")
    p.add_argument("--study", default=None,
                   help="with --log: the session's study (default: study.toml beside the log)")
    p.add_argument("--tolerance", type=float, default=0.0,
                   help="with --log: the oracle judgement's tolerance (default 0)")
    p.add_argument("--burst-gap", type=float, default=0.15, help="with --log: same-sign "
                   "presses closer than this (seconds) are one judgement (default 0.15)")
    p.add_argument("--n-boot", type=int, default=200,
                   help="with --log: bootstrap resamples (default 200)")
    p.add_argument("--seed", type=int, default=0, help="with --log: bootstrap seed")
    p.set_defaults(handler="tamerbench.calibration:cli_calibrate")


def _add_live(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("live", help="train an agent yourself in the browser (a local page)",
                       description="Start a live training session and its local web page.")
    p.add_argument("study", nargs="?", default=None,
                   help="study file whose [study] and [defaults] set the run (optional)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a parameter, e.g. technique=control_sharing, cs=2, "
                        "study.episodes=30 (repeatable)")
    p.add_argument("--out", default="results", help="results root (default: results/)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1)")
    p.add_argument("--port", type=int, default=0, help="port (default: any free port)")
    p.add_argument("--step-seconds", type=float, default=None,
                   help="wall seconds each step is shown (default: credit.step_seconds, 0.2)")
    p.add_argument("--no-browser", action="store_true", help="only print the page's address")
    p.set_defaults(handler="tamerbench.live.command:cli_live")


def power_lines(runs: int, alpha: float = 0.05, power: float = 0.8) -> list[str]:
    """What ``runs`` per condition can detect: the lines ``validate`` prints after the study.

    Effects are Cohen's d (the difference in units of the metric's run-to-run standard
    deviation, which is not known before the runs exist), from
    :func:`tamerbench.report.power.detectable_effect`. The paper-findings contrasts at a
    best or worst β test only the replicates not used to select β (docs/report.md).
    """
    from tamerbench.report.contrast import D_REF
    from tamerbench.report.findings import SELECTION_EVERY
    from tamerbench.report.power import detectable_effect, power_at

    def d(n: int, alternative: str) -> str:
        v = detectable_effect(n, alpha, power, alternative)
        return f"d >= {v:.2f}" if v == v else "nothing (fewer than 2 runs)"

    test = sum(1 for r in range(runs) if r % SELECTION_EVERY)
    at_ref = power_at(D_REF, test, alpha, "greater")
    verdict = ("enough for a 'reproduced' verdict" if at_ref >= power else
               "too little: such findings are 'inconclusive: underpowered'")
    return [
        f"power (Cohen's d: difference / run-to-run SD of the metric, which is unknown until "
        f"the runs exist; {power:.0%} power, alpha = {alpha}):",
        f"  two conditions, {runs} runs each: two-sided {d(runs, 'two-sided')}, "
        f"one-sided {d(runs, 'greater')}",
        f"  paper-findings contrasts at a best/worst beta: {test} test runs per arm, one-sided "
        f"{d(test, 'greater')}; power {at_ref:.2f} at d = {D_REF} ({verdict})"
        if at_ref == at_ref else
        f"  paper-findings contrasts at a best/worst beta: {test} test runs per arm: no test",
    ]


def cli_validate(args: argparse.Namespace) -> int:
    """``tamerbench validate STUDY``: print the expanded study and its power; write nothing."""
    from tamerbench.harness.study import describe, load_study

    study = load_study(args.study)
    print(describe(study))
    print("\n".join(power_lines(study.runs)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``tamerbench`` command."""
    parser = argparse.ArgumentParser(prog="tamerbench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_run, _add_validate, _add_report, _add_oracle, _add_bench,
                _add_calibrate, _add_live):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    args = build_parser().parse_args(argv)
    module_name, func_name = args.handler.split(":")
    if args.command == "run" and getattr(args, "backend", None) == "serial":
        from tamerbench.harness import child  # light: starts importing the engine at once

        child.prestart()
    try:
        module = __import__(module_name, fromlist=[func_name])
        return int(getattr(module, func_name)(args) or 0)
    except UserError as exc:
        print(f"tamerbench {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tamerbench {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
