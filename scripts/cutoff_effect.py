"""The kernel cutoff's effect on learning: paired differences against the default cutoff.

    python scripts/cutoff_effect.py [RESULTS_DIR]   # default results/cp-cutoff

Reads the results of ``studies/cp-cutoff.toml`` (or any study crossing ``sarsa.cutoff``
with techniques) and prints, per technique and cutoff, the mean reward over the run and
the end-run reward (last 5 episodes), and each one's paired difference from the smallest
cutoff of the study (replicate r of every condition shares its environment stream, so the
runs pair by replicate) with a 95% t interval. The intervals are per row, not corrected
for the number of rows. The table is in docs/engine.md.
"""

from __future__ import annotations

import argparse
import sys

END_EPISODES = 5


def table(folder: str) -> str:
    """The Markdown table of ``folder``'s results (see the module docstring)."""
    from tamerbench.harness import results
    from tamerbench.report.stats import mean_ci

    f = results.load(folder)
    keys = ["technique", "sarsa_cutoff", "replicate"]
    last = f["episode"].max()
    metrics = {"mean": f.groupby(keys)["reward"].mean(),
               "end": f[f["episode"] > last - END_EPISODES].groupby(keys)["reward"].mean()}
    cutoffs = sorted(f["sarsa_cutoff"].unique())
    ref = cutoffs[0]
    lines = [f"| technique | cutoff | mean reward | end-run (last {END_EPISODES}) | "
             f"mean: paired diff vs {ref:g} [95% CI] | end-run: paired diff vs {ref:g} [95% CI] |",
             "| --- | --- | --- | --- | --- | --- |"]
    for tech in dict.fromkeys(f["technique"]):
        for c in cutoffs:
            row = [tech, f"{c:g}"] + [f"{m[tech, c].mean():.1f}" for m in metrics.values()]
            for m in metrics.values():
                if c == ref:
                    row.append("—")
                    continue
                d = mean_ci((m[tech, c] - m[tech, ref]).to_numpy())
                row.append(f"{d.estimate:+.1f} [{d.low:+.1f}, {d.high:+.1f}]")
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results_dir", nargs="?", default="results/cp-cutoff")
    print(table(ap.parse_args(argv).results_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
