"""Time whole studies: run the shipped paper and robustness studies and say where the time goes.

    python scripts/time_studies.py             # studies/paper-*.toml, studies/robustness-*.toml
    python scripts/time_studies.py --workers 1 studies/paper-sim-cp.toml
    python scripts/time_studies.py --max-runs 40 --json   # first 40 runs of each, JSON

Every study runs with :func:`tamerbench.harness.execute.run_study` on Ray, exactly as ``tamerbench
run`` does, into a temporary results folder that is deleted afterwards. Before the clock
starts, one episode of every condition runs in this process, so numba's cache is warm
(a cold cache is compiled there, untimed). One local Ray instance serves all studies; its
start-up is timed once and charged to the whole programme.

``--simulate`` replaces the runs by workers that return zero records at once, so the
wall time is the driver's and Ray's alone: its runs/s is the most one driver sustains, and
``run seconds / driver CPU per run`` the number of workers it keeps busy.

Per study the script prints its wall time, runs/s, env steps/s (from the written
records), and how the workers' time ``workers x wall`` divides:

* ``compute``: inside :func:`tamerbench.engine.loop.run`, measured in the workers (wall and CPU);
* ``first``: from the study's start to each worker's first run (task dispatch, worker
  start-up and import, the cache load);
* ``tail``: from each worker's last run to the study's end (load imbalance of the last
  tasks, the last result transfer and the driver's last writes);
* ``ray``: the rest, between runs (task dispatch, result transfer, pickling).

``ray %`` is ``(first + ray) / (workers x wall)``; ``tail`` is shown apart because it is
a property of the batching, not of Ray. On a shared machine wall times are inflated by
the other processes: the load average (``os.getloadavg``) is printed with each study,
and CPU times (workers' ``compute cpu``, the driver's own ``driver cpu``) are reported
beside wall times.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_STUDIES = ("studies/paper-*.toml", "studies/robustness-*.toml")


class TimedRun:
    """A run function for the workers that appends (pid, start, end, cpu) per run to a log.

    Picklable by value; each worker process appends to its own file in ``log_dir``. With
    ``simulate`` it returns zero records of the right length and types without running
    (a worker that costs nothing, to measure what the driver and Ray can sustain).
    """

    def __init__(self, log_dir: str, simulate: bool = False) -> None:
        self.log_dir, self.simulate = log_dir, simulate

    def __call__(self, spec: Any) -> dict[str, np.ndarray]:
        """:func:`tamerbench.engine.loop.run`, timed (or its simulation)."""
        from tamerbench.engine.loop import run

        if self.simulate:  # one real one-episode run per worker process gives the dtypes
            cache = sys.modules.setdefault("_time_studies_template", type(sys)("_t"))
            if not hasattr(cache, "template"):
                cache.template = run(replace(spec, episodes=1))
            template = cache.template
        t0, c0 = time.time(), time.process_time()
        if self.simulate:
            out = {k: np.zeros(spec.episodes, v.dtype) for k, v in template.items()}
            out["episode"] = np.arange(1, spec.episodes + 1, dtype=np.int64)
        else:
            out = run(spec)
        t1, c1 = time.time(), time.process_time()
        with open(os.path.join(self.log_dir, f"{os.getpid()}.log"), "a") as f:
            f.write(f"{os.getpid()} {t0!r} {t1!r} {c1 - c0!r}\n")
        return out


def warm(study: Any) -> float:
    """One episode of every condition in this process (compiles or loads numba's cache)."""
    from tamerbench.engine.loop import run

    t0 = time.perf_counter()
    seen = set()
    for spec in study.specs:
        if spec.condition not in seen:
            seen.add(spec.condition)
            run(replace(spec, episodes=1))
    return time.perf_counter() - t0


def read_log(log_dir: str) -> dict[int, list[tuple[float, float, float]]]:
    """Per worker pid: its runs' (start, end, cpu seconds), in start order."""
    per: dict[int, list[tuple[float, float, float]]] = {}
    for path in glob.glob(os.path.join(log_dir, "*.log")):
        for line in Path(path).read_text().splitlines():
            pid, t0, t1, cpu = line.split()
            per.setdefault(int(pid), []).append((float(t0), float(t1), float(cpu)))
    for runs in per.values():
        runs.sort()
    return per


def split(per: dict[int, list[tuple[float, float, float]]], start: float, end: float,
          workers: int) -> dict[str, float]:
    """Divide ``workers x (end - start)`` into compute, first, tail and ray seconds."""
    compute = sum(t1 - t0 for runs in per.values() for t0, t1, _ in runs)
    cpu = sum(c for runs in per.values() for _, _, c in runs)
    first = sum(runs[0][0] - start for runs in per.values())
    tail = sum(end - runs[-1][1] for runs in per.values())
    idle = (workers - len(per)) * (end - start)  # slots that never ran anything
    total = workers * (end - start)
    ray_s = total - compute - first - tail - idle
    return {"compute_s": compute, "compute_cpu_s": cpu, "first_s": first, "tail_s": tail,
            "idle_s": idle, "ray_s": ray_s, "ray_share": (first + ray_s) / total,
            "tail_share": (tail + idle) / total}


def time_study(path: str, out_root: str, workers: int, max_runs: int | None,
               simulate: bool = False) -> dict[str, Any]:
    """Run one study (warm cache, open Ray session) and return its timing row."""
    from tamerbench.harness import results
    from tamerbench.harness.execute import run_study
    from tamerbench.harness.study import load_study

    study = load_study(path)
    if max_runs is not None:  # the first replicates of every condition: about max_runs runs
        per_condition = max(1, -(-max_runs // len(study.conditions)))
        study = replace(study, runs=min(study.runs, per_condition))
    warm_s = 0.0 if simulate else warm(study)
    log_dir = tempfile.mkdtemp(prefix="timelog-", dir=out_root)
    load0 = os.getloadavg()[0]
    d0, start = time.process_time(), time.time()
    root = run_study(study, out_root, backend="ray", workers=workers, progress=False,
                     run_fn=TimedRun(log_dir, simulate))
    end, driver_cpu = time.time(), time.process_time() - d0
    steps = int(results.load(root)["steps"].sum())
    row = {"study": study.name, "runs": len(study.specs), "steps": steps,
           "wall_s": end - start, "runs_per_s": len(study.specs) / (end - start),
           "steps_per_s": steps / (end - start), "driver_cpu_s": driver_cpu,
           "warm_s": warm_s, "load_before": load0, "load_after": os.getloadavg()[0],
           "workers": workers, "simulated": simulate,
           "driver_ms_per_run": 1e3 * driver_cpu / len(study.specs)}
    row.update(split(read_log(log_dir), start, end, workers))
    shutil.rmtree(root)
    shutil.rmtree(log_dir)
    return row


def format_rows(rows: list[dict[str, Any]], startup_s: float, workers: int) -> str:
    """A plain-text table of the study rows and the programme's total."""
    head = (f"{'study':<20} {'runs':>5} {'wall s':>7} {'runs/s':>7} {'steps/s':>9} "
            f"{'compute s':>9} {'cpu s':>7} {'ray %':>6} {'tail %':>6} {'driver cpu':>10} "
            f"{'load':>5}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['study']:<20} {r['runs']:>5} {r['wall_s']:>7.1f} "
                     f"{r['runs_per_s']:>7.2f} {r['steps_per_s']:>9,.0f} "
                     f"{r['compute_s']:>9.1f} {r['compute_cpu_s']:>7.1f} "
                     f"{100 * r['ray_share']:>6.1f} {100 * r['tail_share']:>6.1f} "
                     f"{r['driver_cpu_s']:>10.1f} {r['load_before']:>5.1f}")
    wall = sum(r["wall_s"] for r in rows)
    lines.append(f"all {len(rows)} studies: {wall:.1f} s wall on {workers} workers, plus "
                 f"{startup_s:.1f} s Ray start-up; {sum(r['runs'] for r in rows)} runs, "
                 f"compute {sum(r['compute_s'] for r in rows):.1f} s wall / "
                 f"{sum(r['compute_cpu_s'] for r in rows):.1f} s CPU in the workers")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Time the given (default: all shipped paper and robustness) studies on Ray."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("studies", nargs="*", help="study files (default: the shipped paper and "
                   "robustness studies)")
    p.add_argument("--workers", type=int, default=2, help="Ray workers (default 2)")
    p.add_argument("--max-runs", type=int, default=None,
                   help="time about N runs of each study: its first replicates of every condition")
    p.add_argument("--simulate", action="store_true",
                   help="workers return zero records at once: the driver's and Ray's ceiling")
    p.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    args = p.parse_args(argv)
    paths = args.studies or sorted(f for pat in DEFAULT_STUDIES for f in glob.glob(str(ROOT / pat)))
    if not paths:
        print("time_studies: no study files found", file=sys.stderr)
        return 2
    import ray
    import ray.cloudpickle

    if __name__ != "__main__":  # imported (tests): ship TimedRun to the workers by value
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    out_root = tempfile.mkdtemp(prefix="time-studies-")
    try:
        t0 = time.time()
        ray.init(address="local", num_cpus=args.workers, include_dashboard=False,
                 log_to_driver=False)
        startup_s = time.time() - t0
        rows = []
        for path in paths:
            rows.append(time_study(path, out_root, args.workers, args.max_runs,
                                   args.simulate))
            print(f"{rows[-1]['study']}: {rows[-1]['wall_s']:.1f} s", file=sys.stderr)
    finally:
        ray.shutdown()
        shutil.rmtree(out_root, ignore_errors=True)
    if args.json:
        print(json.dumps({"ray_startup_s": startup_s, "studies": rows}, indent=2))
    else:
        print(format_rows(rows, startup_s, args.workers))
        if args.simulate:
            runs = sum(r["runs"] for r in rows)
            rate = runs / sum(r["wall_s"] for r in rows)
            per_run = sum(r["driver_cpu_s"] for r in rows) / runs
            print(f"simulated: {rate:.1f} runs/s through the driver (wall), driver CPU "
                  f"{1e3 * per_run:.1f} ms per run; one driver keeps about "
                  f"{0.2 / per_run:.0f} workers busy with runs of 0.2 s (by CPU), "
                  f"{0.2 * rate:.0f} (by this machine's wall time)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
