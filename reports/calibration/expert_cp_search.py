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

Stage 1: 16 points x 4 sessions (replicates 0-3, seed 2012: the same sessions as
``tamerbench calibrate --runs 4``, common random numbers). Stage 2 refines around stage 1's
best point (mistake 0, drop_negative 0): ``min_gap`` 0.25 / 0.3 / 0.4, ``delay_sigma``
0.05 / 0.1, ``delay_median`` 0.4 / 0.5, ``tolerance`` 0.05 / 0.1, 8 sessions per point
(replicates 0-7). Both stages are ranked by ``calibration.rank`` against
``calibration.cp_targets()`` with ``calibration.MAX_PRESS_RATE``. The best point of stage
2 is then measured on 16 held-out sessions (replicates 100-115), so its reported session
length is not inflated by being the best of 24 noisy estimates. Writes
``expert_cp_search.json`` and ``expert_cp_search.md`` beside this file.

    python reports/calibration/expert_cp_search.py
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import replace
from pathlib import Path

from tamerbench import calibration as cal
from tamerbench.base.atomic import atomic_write
from tamerbench.spec import TrainerParams

GRID = {"mistake": (0.05, 0.0), "drop_negative": (0.2, 0.0), "min_gap": (0.3, 0.2),
        "attend": (1.0, 0.7)}
REPLICATES = 4
GRID2 = {"min_gap": (0.25, 0.3, 0.4), "delay_sigma": (0.05, 0.1), "delay_median": (0.4, 0.5),
         "tolerance": (0.05, 0.1)}
BASE2 = {"mistake": 0.0, "drop_negative": 0.0}
REPLICATES2 = 8
HELD_OUT = range(100, 116)
HERE = Path(__file__).resolve().parent


def _table(title: str, grid: dict, rows: list[dict], cap: float) -> list[str]:
    lines = [f"## {title}", "", "| error | " + " | ".join(grid) + " | score | agreement | "
             "session s | share of cap | presses/s |", "|---" * (len(grid) + 6) + "|"]
    for r in rows:
        m = r["traits"]
        lines.append(f"| {r['error']:.2f} | " + " | ".join(f"{r['point'][k]:g}" for k in grid)
                     + f" | {m['score'][0]:.1f} ({m['score'][1]:.2g}) | {m['agreement'][0]:.3f} "
                     f"| {m['session_seconds'][0]:.0f} ({m['session_seconds'][1]:.2g}) | "
                     f"{r['share_of_cap']:.0%} | {r['press_rate']:.2f} |")
    return [*lines, ""]


def _rows(ranked: list, cap: float) -> list[dict]:
    return [{"error": e, "point": p, "traits": m, "press_rate": cal.press_rate(m),
             "share_of_cap": m["session_seconds"][0] / cap} for e, p, m in ranked]


def main() -> None:
    """Measure both stages and the held-out check; write the JSON and Markdown tables."""
    t0, c0 = time.time(), time.process_time()
    cap = cal.SESSION_EPISODES["cart_pole"] * 300 * 0.2
    targets = cal.cp_targets()
    base = TrainerParams(preset="expert-cp")
    stage1 = _rows(cal.rank(cal.measure_grid("cart_pole", base, GRID, REPLICATES,
                                             cal.FIT_EPISODES), targets, cal.MAX_PRESS_RATE), cap)
    base2 = replace(base, **BASE2)
    stage2 = _rows(cal.rank(cal.measure_grid("cart_pole", base2, GRID2, REPLICATES2,
                                             cal.FIT_EPISODES), targets, cal.MAX_PRESS_RATE), cap)
    best = replace(base2, **stage2[0]["point"])
    held = cal.mean_traits(cal.session_spec("cart_pole", best, r, cal.FIT_EPISODES)
                           for r in HELD_OUT)
    check = _rows(cal.rank([(stage2[0]["point"], held)], targets, cal.MAX_PRESS_RATE), cap)
    out = {"grid": GRID, "grid2": GRID2, "base2": BASE2, "replicates": REPLICATES,
           "replicates2": REPLICATES2, "held_out": list(HELD_OUT), "seed": 2012,
           "cap_seconds": cap, "wall_seconds": time.time() - t0,
           "cpu_seconds": time.process_time() - c0, "stage1": stage1, "stage2": stage2,
           "held_out_check": check, "chosen": dataclasses.asdict(best)}
    atomic_write(HERE / "expert_cp_search.json", json.dumps(out, indent=1).encode())
    lines = ["# expert-cp: second search", "",
             f"`python reports/calibration/expert_cp_search.py` (seed 2012, "
             f"{out['cpu_seconds']:.0f} s CPU). Target: session >= {cal.CP_SESSION_FLOOR:.0%} "
             f"of {cap:.0f} s at <= {cal.MAX_PRESS_RATE} presses/s (error inf: faster). "
             "Mean (SE) over sessions.", "",
             *_table(f"Stage 1: base expert-cp, {REPLICATES} sessions per point", GRID, stage1,
                     cap),
             *_table(f"Stage 2: base expert-cp with mistake 0, drop_negative 0, {REPLICATES2} "
                     "sessions per point", GRID2, stage2, cap),
             *_table(f"Held-out check of stage 2's best: {len(HELD_OUT)} sessions (replicates "
                     f"{HELD_OUT.start}-{HELD_OUT.stop - 1})", GRID2, check, cap)]
    atomic_write(HERE / "expert_cp_search.md", ("\n".join(lines)).encode())


if __name__ == "__main__":
    main()
