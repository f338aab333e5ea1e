"""Measure the results store's cost per run: driver overhead, disk, and load time.

Usage: ``python scripts/store_bench.py [--runs 10000] [--episodes 1] [--backend serial|ray]
[--workers 2] [--out DIR] [--json]``

Runs a synthetic study whose run function returns its arrays at once (no engine), so the
time of ``run_study`` is the driver's own cost: expanding run ids, verifying, the serial
child's or Ray's transport, buffering and writing part files, the manifest. It is reported
as wall time and as the driver process's CPU time (which a loaded machine inflates less),
with the serial child's CPU time apart. Then
it reports the folder's bytes per run (all files) next to the raw bytes of the episode
metrics themselves (8 bytes per value of each per-episode array), and the time of
``tamerbench.harness.results.load`` of the whole folder. Goals (docs/cluster.md): driver overhead
<= 2 ms per run, disk <= 4 KB per run plus the episode metrics, load of 10,000 runs <= 2 s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tamerbench.spec import RunSpec

STUDY = """
[study]
name = "store-bench"
seed = 1
runs = {replicates}
episodes = {episodes}

[defaults]
task = "mountain_car"

[grid]
technique = ["sarsa", "action_biasing"]
beta = {betas}
"""


def instant(spec: RunSpec) -> dict[str, np.ndarray]:
    """Per-episode arrays of a run, computed in microseconds (no engine)."""
    n = spec.episodes
    steps = (np.arange(n) * 7 + spec.replicate) % 400 + 100
    return {"episode": np.arange(1, n + 1), "reward": -steps.astype(float), "steps": steps,
            "terminated": steps < 500, "truncated": steps >= 500,
            "feedback_events": np.zeros(n, dtype=np.int64), "training": np.zeros(n, bool),
            "mean_beta": np.zeros(n)}


def measure(runs: int, episodes: int, backend: str, workers: int, out: Path) -> dict:
    """Run the synthetic study into ``out`` and measure it."""
    from tamerbench.harness import results
    from tamerbench.harness.execute import run_study
    from tamerbench.harness.study import parse_study

    betas = max(1, runs // 200)
    replicates = max(1, runs // (2 * betas))
    text = STUDY.format(replicates=replicates, episodes=episodes,
                        betas=[round(0.1 * (i + 1), 3) for i in range(betas)])
    t0 = time.perf_counter()
    study = parse_study(text, Path("."))
    parsed = time.perf_counter() - t0
    n = len(study.specs)
    fn = sys.modules[__name__.replace("__main__", "store_bench")].instant \
        if __name__ == "__main__" else instant
    t0, c0 = time.perf_counter(), time.process_time()
    k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    root = run_study(study, out, backend=backend, workers=workers if backend == "ray" else None,
                     run_fn=fn, progress=False)
    driver, cpu = time.perf_counter() - t0, time.process_time() - c0
    k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    child = (k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime)
    disk = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    metric_bytes = episodes * 8 * len(instant(study.specs[0]))
    t0 = time.perf_counter()
    frame = results.load(root)
    loaded = time.perf_counter() - t0
    assert len(frame) == n * episodes
    return {"runs": n, "episodes": episodes, "backend": backend, "study_parse_s": parsed,
            "driver_wall_s": driver, "driver_wall_ms_per_run": 1e3 * driver / n,
            "driver_cpu_ms_per_run": 1e3 * cpu / n, "child_cpu_ms_per_run": 1e3 * child / n,
            "load_average_1min": os.getloadavg()[0],
            "disk_bytes_per_run": disk / n, "metric_bytes_per_run": metric_bytes,
            "overhead_bytes_per_run": disk / n - metric_bytes,
            "files": len(results.run_files(root)), "load_s": loaded,
            "frame_columns": frame.shape[1]}


def main() -> None:
    """Parse arguments, measure, print."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10_000)
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--backend", choices=("serial", "ray"), default="serial")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default=None, help="results root (default: a temporary folder)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="store-bench-"))
    try:
        got = measure(args.runs, args.episodes, args.backend, args.workers, out)
    finally:
        if not args.out:
            shutil.rmtree(out, ignore_errors=True)
    if args.json:
        print(json.dumps(got, indent=2))
    else:
        for k, v in got.items():
            print(f"{k:>24}  {v:.3f}" if isinstance(v, float) else f"{k:>24}  {v}")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    import store_bench  # noqa: F401 - the run function must be importable by the child

    main()
