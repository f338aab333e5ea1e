"""Per-condition summary of results/original-sim-mc (docs/calibration.md).

Run from the repository root after ``tamerbench run studies/original-sim-mc.toml``.
"""

from tamerbench.results import load

df = load("results/original-sim-mc")
keys = ["condition", "run_id"]
runs = df.groupby(keys).agg(mean=("reward", "mean")).reset_index()
tail = df[df["episode"] > df["episode"].max() - 10]
last = tail.groupby(keys)["reward"].mean().reset_index(name="last10")
head = df[df["episode"] <= 20]
first = head.groupby(keys)["reward"].mean().reset_index(name="first20")
r = runs.merge(last).merge(first)
g = r.groupby("condition").agg(n=("mean", "size"), mean=("mean", "mean"), se=("mean", "sem"),
                               last10=("last10", "mean"), first20=("first20", "mean"))
print(g.round(2).to_string())
