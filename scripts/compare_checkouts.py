"""Time a study's runs under two checkouts in one process, alternating, and compare records.

    python scripts/compare_checkouts.py STUDY.toml --base CHECKOUT [--new CHECKOUT]
        [--rounds 7] [--replicate 0] [CONDITION ...]

Each checkout's package is copied into a temporary folder under a name of its own
(``tb_base``, ``tb_new``; every ``tamerbench`` in its source renamed), so both engines live
in one Python process with numba caches of their own (in the usual cache folder, under
the digest of the renamed source). One run of each condition
(replicate ``--replicate``, with its drawn trainer: ``Study.run_spec``) is made with
each, then ``--rounds`` rounds alternate them run by run, and the best time per step of
each is printed with their ratio. Both meet the same load at nearly the same moment,
which separate processes on a machine whose speed drifts do not (docs/engine.md, Speed).
Every run's records are compared between the two: a row says whether they are the same
bits. ``--new`` defaults to the checkout this script belongs to; conditions default to
all of the study's. Oracle files come from ``$TAMERBENCH_ORACLES``, else from the new
checkout's ``oracles/``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import NoReturn

import numpy as np

_WORD = re.compile(r"\btamerbench\b")


def _fail(message: str) -> NoReturn:
    """Bad input: one line on stderr, exit 2 (as the command line does)."""
    print(f"compare_checkouts: {message}", file=sys.stderr)
    sys.exit(2)


def _copy(checkout: Path, name: str, into: Path) -> None:
    """Copy ``checkout``'s package to ``into/name`` with its own name in every source file."""
    src = checkout / "tamerbench"
    if not (src / "__init__.py").is_file():
        _fail(f"{checkout} has no tamerbench/ package")
    dst = into / name
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__"))
    for path in dst.rglob("*.py"):
        path.write_text(_WORD.sub(name, path.read_text()))
    # keep the numba cache beside the usual one (its digest is the renamed source's)
    cache = dst / "base" / "numba_cache.py"
    text = cache.read_text()
    folder = f'base / "{name}" / "numba"'
    if folder not in text:
        _fail(f"{cache} does not name its cache folder as expected")
    cache.write_text(text.replace(folder, 'base / "tamerbench" / "numba"'))


def _same(a: dict, b: dict) -> bool:
    """Whether two runs' record dictionaries hold the same columns and the same bits."""
    if a.keys() != b.keys():
        return False
    return all(np.array_equal(np.asarray(a[k]), np.asarray(b[k]),
                              equal_nan=np.asarray(a[k]).dtype.kind == "f") for k in a)


def main() -> None:
    """Parse the arguments, load both engines, time the runs and print the table."""
    here = Path(__file__).resolve().parents[1]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("study")
    ap.add_argument("conditions", nargs="*")
    ap.add_argument("--base", required=True, help="the checkout to compare against")
    ap.add_argument("--new", default=str(here), help="default: this script's checkout")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--replicate", type=int, default=0)
    args = ap.parse_intermixed_args()
    os.environ.setdefault("TAMERBENCH_ORACLES", str(Path(args.new) / "oracles"))
    tmp = Path(tempfile.mkdtemp(prefix="compare_checkouts-"))
    try:
        names = {"base": "tb_base", "new": "tb_new"}
        for key, name in names.items():
            _copy(Path(getattr(args, key)).resolve(), name, tmp)
        sys.path.insert(0, str(tmp))
        engines = {}
        for key, name in names.items():
            study = importlib.import_module(f"{name}.harness.study").load_study(args.study)
            known = [s.condition for s in study.condition_specs]
            try:
                specs = {c: study.run_spec(c, args.replicate) for c in args.conditions or known}
            except (KeyError, ValueError) as exc:  # an unknown condition, a bad replicate
                _fail(f"{exc.args[0]} ({args.study}); its conditions: {', '.join(known)}")
            engines[key] = (importlib.import_module(f"{name}.run").run, specs)
        conditions = list(engines["new"][1])
        first = {key: {c: run(specs[c]) for c in conditions}  # compiles or loads the cache
                 for key, (run, specs) in engines.items()}
        best = {}
        for _ in range(args.rounds):
            for c in conditions:
                for key, (run, specs) in engines.items():
                    t = time.perf_counter()
                    rec = run(specs[c])
                    dt = time.perf_counter() - t
                    per_step = dt / max(1, int(np.sum(rec["steps"]))) * 1e6
                    best[key, c] = min(best.get((key, c), np.inf), per_step)
        print(f"best of {args.rounds} rounds, replicate {args.replicate}; µs per step")
        print("| condition | steps | base | new | new / base | same records |")
        print("| --- | --- | --- | --- | --- | --- |")
        for c in conditions:
            steps = int(np.sum(first["new"][c]["steps"]))
            b, n = best["base", c], best["new", c]
            same = "yes" if _same(first["base"][c], first["new"][c]) else "NO"
            print(f"| {c} | {steps} | {b:.2f} | {n:.2f} | {n / b:.2f} | {same} |")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
