"""Synthetic run frames for the findings and interval tests (no engine involved).

A run frame has the columns of ``tamerbench.report.stats.per_run_metrics``; each
condition's runs draw ``mean_reward`` and ``end_reward`` from normals with the given means.
Replicate r of every condition shares a common-random-number offset of sd ``crn``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

SEQ_BETAS = {"reward_shaping": (0.1, 1.0, 10.0), "q_augmentation": (0.01, 0.1, 1.0),
             "action_biasing": (0.1, 10.0, 1000.0), "control_sharing": (0.1, 0.5, 1.0)}


def condition(study: str, task: str, mode: str, technique: str, mean: float, sd: float,
              n: int, rng: np.random.Generator, *, beta: float = 0.0, cs: float = 0.0,
              source: str = "H1", train_start: int = 1, crn: np.ndarray | None = None,
              end_shift: float = 0.0) -> pd.DataFrame:
    """The runs of one condition (``source`` becomes the fixed Ĥ's model path)."""
    offset = np.zeros(n) if crn is None else crn[:n]
    mean_r = mean + offset + sd * rng.standard_normal(n)
    end_r = mean + end_shift + offset + sd * rng.standard_normal(n)
    label = f"{technique} {source} beta={beta} cs={cs} start={train_start}"
    path = "" if technique == "sarsa" else f"models/{source}.model"
    return pd.DataFrame(dict(
        study=study, condition=label, run_id=[f"{study}-{label}-{r}" for r in range(n)],
        seed=range(n), replicate=range(n), task=task, variant="rl-library",
        technique=technique, mode=mode, beta=beta, cs=cs, trainer="none",
        train_start=train_start, train_episodes=0, hhat_path=path, episodes=100,
        end_window=10, mean_reward=mean_r, end_reward=end_r))


def sequential(study: str, task: str, means: dict[str, float | Sequence[float]], n: int,
               seed: int, sd: float = 1.0, sources: Sequence[str] = ("H1",),
               end_shift: dict[str, float] | None = None) -> pd.DataFrame:
    """A sequential study: ``means[technique]`` is a scalar (baselines) or one mean per β."""
    rng = np.random.default_rng(seed)
    crn = rng.standard_normal(n) * 0.5 * sd
    shift = end_shift or {}
    parts = [condition(study, task, "sequential", "sarsa", means["sarsa"], sd, n, rng, crn=crn,
                       end_shift=shift.get("sarsa", 0.0))]
    for src in sources:
        if "tamer" in means:
            parts.append(condition(study, task, "sequential", "tamer", means["tamer"], sd, n, rng,
                                   source=src, crn=crn, end_shift=shift.get("tamer", 0.0)))
        for tech, betas in SEQ_BETAS.items():
            if tech not in means:
                continue
            for beta, m in zip(betas, np.broadcast_to(means[tech], len(betas)), strict=True):
                parts.append(condition(study, task, "sequential", tech, float(m), sd, n, rng,
                                       beta=beta, source=src, crn=crn,
                                       end_shift=shift.get(tech, 0.0)))
    return pd.concat(parts, ignore_index=True)


def sim_episodes(study: str, task: str, levels: dict[tuple[str, str], tuple[float, float]],
                 n: int, seed: int, cs: dict[str, float], later: int, episodes: int = 60,
                 sd: float = 1.0) -> pd.DataFrame:
    """A simultaneous study's episode frame.

    ``levels[(technique, schedule)] = (before, after)``: a run's reward per episode before
    and from its training start (schedule "start": from episode 1, "later": from episode
    ``later``; SARSA-only: schedule "" and before = after), plus a per-run offset of sd
    ``sd`` and per-episode noise of sd ``sd / 2``.
    """
    rng = np.random.default_rng(seed)
    parts = []
    ep = np.arange(1, episodes + 1)
    for (tech, sched), (before, after) in levels.items():
        start = later if sched == "later" else 1
        label = f"{tech} {sched}".strip()
        level = np.where(ep >= start, after, before)[None, :] + sd * rng.standard_normal((n, 1))
        reward = level + 0.5 * sd * rng.standard_normal((n, episodes))
        rep = np.repeat(np.arange(n), episodes)
        parts.append(pd.DataFrame(dict(
            study=study, condition=label, run_id=[f"{study}-{label}-{r}" for r in rep],
            seed=rep, replicate=rep, task=task, variant="rl-library", technique=tech,
            mode="simultaneous", beta=0.0, cs=cs.get(tech, 0.0), trainer="typical",
            train_start=start, train_episodes=0 if tech == "sarsa" else 8,
            episode=np.tile(ep, n), reward=reward.ravel(),
            training=np.tile((ep >= start) & (ep < start + 8) & (tech != "sarsa"), n),
            hhat_path="")))
    return pd.concat(parts, ignore_index=True)


def write_results(root: Path, frame: pd.DataFrame, manifest: Mapping[str, Any]) -> Path:
    """``frame`` (an episode frame) as the results folder ``root/results/<study>``: one
    format-1 run file per run, and ``manifest`` with the run ids and one complete session."""
    study = root / "results" / str(manifest["study"])
    (study / "runs").mkdir(parents=True)
    sessions = [dict(started=manifest["started"], status="complete", failures=[])]
    full = dict(manifest, run_ids=sorted(frame["run_id"].unique()), sessions=sessions)
    (study / "manifest.json").write_text(json.dumps(full))
    for run_id, run in frame.groupby("run_id"):
        run.to_parquet(study / "runs" / f"{run_id}.parquet", index=False)
    return study
