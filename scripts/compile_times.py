"""Where numba's cold compile time goes, per compiled function, for the runs of a study.

    python scripts/compile_times.py [STUDY.toml] [--top N] [--json FILE]

Runs one short run of every condition of the study (default ``studies/quickstart.toml``;
one episode, at most one training episode) in this process with an empty numba cache
(a temporary ``NUMBA_CACHE_DIR``), records numba's ``numba:compile`` events, and prints
per function and signature the inclusive time (the function and everything compiled while
it was) and the exclusive time (the function alone), the number of specialisations of
every function compiled more than once, and the wall time of the first run. Cache loads
send no compile event, so only real compilation is counted.

It also splits LLVM's share by stage, timing three private methods of numba's
``JITCodeLibrary`` (skipped, with a note, if this numba has none of them): the
per-function passes run as each function's IR is added, the module passes run on a
library's final module (the function with every callee's IR linked in), and machine-code
generation; and it names the libraries whose finalising (module passes and machine code)
took longest. Every compiled function's library is finalised on its own, and again as
part of every caller's library that links it. The rest of the compile time is numba's own
typing and lowering, in Python.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _name(disp: object) -> str:
    fn = getattr(disp, "py_func", None)
    return f"{fn.__module__}.{fn.__qualname__}" if fn else repr(disp)


LLVM_STAGES = {
    "_optimize_functions": "per-function passes (as each function's IR is added)",
    "_optimize_final_module": "module passes on each library's final module",
    "_finalize_final_module": "machine code of each final module",
}
"""Private methods of numba's ``JITCodeLibrary`` timed by :func:`_time_llvm`, and what they do."""


def _time_llvm() -> tuple[dict[str, list[float]], list[tuple[float, str]]]:
    """Wrap the :data:`LLVM_STAGES` methods and ``finalize`` with timers; return the records.

    Returns (per stage: [calls, seconds]) and a list of (seconds, library) per ``finalize``.
    """
    from numba.core import codegen

    stages: dict[str, list[float]] = {}
    finals: list[tuple[float, str]] = []
    lib = codegen.JITCodeLibrary
    for name in [*LLVM_STAGES, "finalize"]:
        orig = getattr(lib, name, None)
        if orig is None:
            continue
        stages[name] = [0, 0.0]

        def timed(self, *a, _orig=orig, _name=name, **k):
            start = time.perf_counter()
            try:
                return _orig(self, *a, **k)
            finally:
                dt = time.perf_counter() - start
                stages[_name][0] += 1
                stages[_name][1] += dt
                if _name == "finalize":
                    finals.append((dt, self.name))
        setattr(lib, name, timed)
    return stages, finals


def profile(study: Path) -> dict:
    """Compile events of the study's runs: per (function, signature) times, walls."""
    t0 = time.perf_counter()
    from numba.core import event as ev

    stages, finals = _time_llvm()

    from tamerbench.engine.loop import run
    from tamerbench.harness.study import load_study

    t_import = time.perf_counter() - t0
    first: dict[str, object] = {}
    for spec in load_study(study).specs:  # the first run of every condition
        first.setdefault(spec.condition, spec)
    specs = list(first.values())
    walls = []
    with ev.install_recorder("numba:compile") as rec:
        for spec in specs:
            short = replace(spec, episodes=1, train_episodes=min(spec.train_episodes, 1))
            start = time.perf_counter()
            run(short)
            walls.append(time.perf_counter() - start)
    incl: dict[tuple[str, str], float] = defaultdict(float)
    excl: dict[tuple[str, str], float] = defaultdict(float)
    stack: list[list] = []
    for ts, e in rec.buffer:
        key = (_name(e.data["dispatcher"]), str(e.data["args"]))
        if e.is_start:
            stack.append([key, ts, 0.0])
        else:
            k, start, child = stack.pop()
            assert k == key, (k, key)
            dur = ts - start
            incl[key] += dur
            excl[key] += dur - child
            if stack:
                stack[-1][2] += dur
    return {"import_s": t_import, "first_run_s": walls[0] if walls else 0.0,
            "runs_s": walls, "incl": incl, "excl": excl, "llvm": stages, "finals": finals}


def report(res: dict, top: int) -> str:
    """Markdown table of the ``top`` functions by exclusive compile time, and duplicates."""
    excl, incl = res["excl"], res["incl"]
    by_fn: dict[str, list[str]] = defaultdict(list)
    for fn, sig in excl:
        by_fn[fn].append(sig)
    total = sum(excl.values())
    lines = [f"import {res['import_s']:.1f} s; first run {res['first_run_s']:.1f} s; all runs "
             f"{sum(res['runs_s']):.1f} s; compiling {total:.1f} s in {len(excl)} "
             f"specialisations of {len(by_fn)} functions", "",
             "| function | specialisations | exclusive s | inclusive s (max) |",
             "| --- | --- | --- | --- |"]
    fn_excl = {fn: sum(excl[(fn, s)] for s in sigs) for fn, sigs in by_fn.items()}
    for fn in sorted(fn_excl, key=fn_excl.get, reverse=True)[:top]:
        mx = max(incl[(fn, s)] for s in by_fn[fn])
        lines.append(f"| `{fn}` | {len(by_fn[fn])} | {fn_excl[fn]:.2f} | {mx:.2f} |")
    dup = sorted(fn for fn, sigs in by_fn.items() if len(sigs) > 1)
    lines += ["", f"compiled more than once: {', '.join(dup) if dup else 'none'}", ""]
    stages = {k: v for k, v in res.get("llvm", {}).items() if k in LLVM_STAGES and v[0]}
    if not stages:
        lines.append("LLVM stages: not timed (this numba's JITCodeLibrary has none of "
                     + ", ".join(LLVM_STAGES) + ")")
        return "\n".join(lines)
    llvm = sum(v[1] for v in stages.values())
    lines += [f"LLVM: {llvm:.1f} s of the {total:.1f} s; numba's typing and lowering the rest",
              "", "| LLVM stage | calls | s |", "| --- | --- | --- |"]
    lines += [f"| {LLVM_STAGES[k]} | {int(v[0])} | {v[1]:.2f} |" for k, v in stages.items()]
    finals = sorted(res["finals"], reverse=True)
    if finals:
        lines += ["", "| library finalised (module passes and machine code) | s |",
                  "| --- | --- |"]
        lines += [f"| `{name}` | {dt:.2f} |" for dt, name in finals[:5]]
        lines.append(f"| the other {len(finals) - 5} | {sum(d for d, _ in finals[5:]):.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: profile a study's cold compile and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", nargs="?", default=str(REPO / "studies" / "quickstart.toml"))
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--json", help="also write the per-function times to this file")
    args = ap.parse_args(argv)
    if os.environ.get("NUMBA_CACHE_DIR"):
        res = profile(Path(args.study))
    else:  # an empty cache of its own, removed afterwards
        with tempfile.TemporaryDirectory(prefix="tamerbench-compile-") as cache:
            os.environ["NUMBA_CACHE_DIR"] = cache
            res = profile(Path(args.study))
    print(report(res, args.top))
    if args.json:
        rows = [{"function": fn, "signature": sig, "exclusive_s": res["excl"][(fn, sig)],
                 "inclusive_s": res["incl"][(fn, sig)]} for fn, sig in res["excl"]]
        Path(args.json).write_text(json.dumps({"first_run_s": res["first_run_s"],
                                               "import_s": res["import_s"],
                                               "functions": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
