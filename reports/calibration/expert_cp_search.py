"""A second, stated search for the cart-pole expert (docs/calibration.md §expert-cp).

The calibration's cart-pole target is a session whose 12 training episodes mostly reach the
cap (>= 80 % of 720 s of training) at a press rate a person sustains (<= 3.5 presses per
second). ``expert-cp`` (the best point of ``calibration.CP_GRID``) trains for 59 % of it.
This search starts from ``expert-cp`` and varies the four levers that separate it from
``ideal`` (which reaches 84 % at 5 presses a second) other than the press rate itself:

* ``mistake`` 0.05 / 0 (Griffith's 1 - C),
* ``drop_negative`` 0.2 / 0 (disapprovals withheld),
* ``min_gap`` 0.3 / 0.2 s (least gap between presses: 0.2 s allows one press per step),
* ``attend`` 1.0 / 0.7 (feedback rate, to keep ``min_gap`` 0.2 under 3.5 presses/s).

16 points x 4 sessions (replicates 0-3, seed 2012: the same sessions as ``tamerbench
calibrate --runs 4``, common random numbers), ranked by ``calibration.rank`` against
``calibration.cp_targets()`` with ``calibration.MAX_PRESS_RATE``. Writes
``expert_cp_search.json`` and ``expert_cp_search.md`` beside this file.

    python reports/calibration/expert_cp_search.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from tamerbench import calibration as cal
from tamerbench.atomic import atomic_write
from tamerbench.spec import TrainerParams

GRID = {"mistake": (0.05, 0.0), "drop_negative": (0.2, 0.0), "min_gap": (0.3, 0.2),
        "attend": (1.0, 0.7)}
REPLICATES = 4
HERE = Path(__file__).resolve().parent


def main() -> None:
    """Measure the grid, rank it and write the JSON and Markdown tables."""
    t0, c0 = time.time(), time.process_time()
    rows = cal.measure_grid("cart_pole", TrainerParams(preset="expert-cp"), GRID, REPLICATES,
                            cal.FIT_EPISODES)
    ranked = cal.rank(rows, cal.cp_targets(), cal.MAX_PRESS_RATE)
    cap = cal.SESSION_EPISODES["cart_pole"] * 300 * 0.2
    out = {"grid": GRID, "replicates": REPLICATES, "seed": 2012, "cap_seconds": cap,
           "wall_seconds": time.time() - t0, "cpu_seconds": time.process_time() - c0,
           "rows": [{"error": e, "point": p, "traits": m, "press_rate": cal.press_rate(m),
                     "share_of_cap": m["session_seconds"][0] / cap} for e, p, m in ranked]}
    atomic_write(HERE / "expert_cp_search.json", json.dumps(out, indent=1).encode())
    lines = ["# expert-cp: second search", "",
             f"`python reports/calibration/expert_cp_search.py`: base `expert-cp`, "
             f"{REPLICATES} sessions per point (seed 2012, replicates 0-{REPLICATES - 1}), "
             f"{out['cpu_seconds']:.0f} s CPU. Target: session >= {cal.CP_SESSION_FLOOR:.0%} "
             f"of {cap:.0f} s at <= {cal.MAX_PRESS_RATE} presses/s (error inf: faster).", "",
             "| error | " + " | ".join(GRID) + " | score | agreement | session s | share of cap "
             "| presses/s |", "|---" * (len(GRID) + 6) + "|"]
    for r in out["rows"]:
        m = r["traits"]
        lines.append(f"| {r['error']:.2f} | " + " | ".join(f"{r['point'][k]:g}" for k in GRID)
                     + f" | {m['score'][0]:.1f} ({m['score'][1]:.2g}) | {m['agreement'][0]:.3f} "
                     f"| {m['session_seconds'][0]:.0f} ({m['session_seconds'][1]:.2g}) | "
                     f"{r['share_of_cap']:.0%} | {r['press_rate']:.2f} |")
    atomic_write(HERE / "expert_cp_search.md", ("\n".join(lines) + "\n").encode())


if __name__ == "__main__":
    main()
