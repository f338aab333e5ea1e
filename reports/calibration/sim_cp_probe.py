"""Simultaneous cart-pole probe over the trainer-quality axis (docs/calibration.md).

Run from the repository root: ``python reports/calibration/sim_cp_probe.py``. Writes
``reports/calibration/sim_cp_probe.json``: per (technique, trainer), for each of 3 runs,
the mean reward, the mean of the last 5 episodes, and the trained Ĥ's oracle agreement.
"""

import json
import time

from tamerbench.run import run
from tamerbench.spec import EligibilityParams, HhatParams, RunSpec, TrainerParams

ROWS = (("none", "sarsa", 0.0), ("typical", "action_biasing", 200.0),
        ("expert-cp", "action_biasing", 200.0), ("ideal", "action_biasing", 200.0),
        ("expert-cp", "control_sharing", 1.0))

t0 = time.time()
res = {}
for preset, tech, cs in ROWS:
    rows = []
    for r in range(3):
        spec = RunSpec(task="cart_pole", mode="simultaneous", technique=tech, cs=cs,
                       episodes=150, seed=2012, replicate=r, train_start=1, train_episodes=12,
                       hhat=HhatParams(kind="knn"), trainer=TrainerParams(preset=preset),
                       eligibility=EligibilityParams(a=0.2))
        out = run(spec)
        rows.append((float(out["reward"].mean()), float(out["reward"][-5:].mean()),
                     float(out["oracle_agreement"][-1])))
    res[f"{tech}/{preset}"] = rows
    print(tech, preset, rows, round(time.time() - t0), flush=True)
with open("reports/calibration/sim_cp_probe.json", "w") as fh:
    json.dump(res, fh, indent=1)
