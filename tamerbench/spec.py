"""Frozen run specifications: everything one run needs, hashable and serialisable.

A :class:`RunSpec` is the single input of :func:`tamerbench.run.run`. Study files
(``tamerbench.study``) expand into RunSpecs; the dataclass fields below are also the
schema that study files are validated against, so every field carries a docstring.

Fields left as ``None`` mean "the task's default" and are filled in by
:func:`resolve`, which every consumer calls before hashing or running, so that a
``run_id`` always names fully explicit parameters.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from tamerbench.trainers.schema import (
    DELAYS,
    JUDGEMENTS,
    KNOWLEDGE,
    NON_NEGATIVE,
    POSITIVE,
    PRESS_MODES,
    PRESSES,
    PROBABILITY,
    Interval,
)

TASKS = ("mountain_car", "cart_pole")
VARIANTS = ("rl-library", "gym")
TECHNIQUES = (
    "sarsa",
    "tamer",
    "reward_shaping",
    "q_augmentation",
    "action_biasing",
    "control_sharing",
)
MODES = ("sequential", "simultaneous")
NORMALISATIONS = {"symmetric": (-1.0, 1.0), "unit": (0.0, 1.0)}
"""RBF grid normalisations: each state dimension mapped from its bounds to this interval
(Knox's convention: [-1, 1] on the path of the mountain-car human models, [0, 1] the
feature generator's default)."""


@dataclass(frozen=True)
class SarsaParams:
    """SARSA(lambda) on linear Gaussian-RBF features (paper §2.1; REFERENCE.md).

    Attributes:
        alpha: Step size; the update is w += alpha * delta * e (not divided by feature count).
        lam: Trace decay lambda.
        gamma: Discount factor.
        epsilon: Initial exploration rate of the epsilon-greedy policy.
        epsilon_decay: Factor applied to epsilon after every episode.
        init_weight: Initial value of every weight (pessimistic for mountain car).
        traces: "replacing" (default) or "accumulating" eligibility traces.
        rbf_per_dim: Number of RBF means per state dimension.
        rel_width: Knox's relWidth; kernel width w = (hi - lo) * rel_width / (n - 1).
        bias: Value of the per-action bias feature (0 disables it).
        zero_other_traces: With replacing traces, also zero the traces of the other actions'
            features of the visited state (Sutton & Barto's option for binary features). Off by
            default: with Knox's wide RBFs it erases most of the eligibility and mountain car
            stops learning within 200 episodes.
        knox: Reproduce the original Java code: traces kept across episodes, greedy ties keep
            the previous action, the bias weight starts at ``init_weight`` (else 0), and the
            step cap ends the episode as terminal.
        cutoff: Gaussian kernels whose value is below this are treated as zero.
        normalise: "symmetric" (state mapped to [-1, 1]) or "unit" ([0, 1]) before the RBFs
            (task default if unset: mountain car symmetric, cart pole unit).
    """

    alpha: float | None = None
    lam: float | None = None
    gamma: float | None = None
    epsilon: float | None = None
    epsilon_decay: float | None = None
    init_weight: float | None = None
    traces: str = "replacing"
    rbf_per_dim: int | None = None
    rel_width: float | None = None
    bias: float = 0.1
    zero_other_traces: bool = False
    knox: bool = False
    cutoff: float = 1e-6
    normalise: str | None = field(default=None, metadata={"choices": tuple(NORMALISATIONS)})


@dataclass(frozen=True)
class HhatParams:
    """The model of human reward, H-hat (paper §2.2).

    Attributes:
        kind: "linear" (gradient descent on RBF state-action features), "knn" (per-action
            k-NN, k = max(1, floor(sqrt(N)))), or "fixed" (frozen weights loaded from ``path``).
        lr: Learning rate of the linear model.
        init_weight: Initial weight of the linear model.
        path: JSON weight file for ``kind = "fixed"`` (relative to the study file).
        rbf_per_dim: RBF means per dimension of the linear model (task default if unset).
        rel_width: relWidth of the linear model's RBFs (task default if unset).
        k: Neighbours of the k-NN model (0: max(1, floor(sqrt(N))) of the N samples).
        normalise: Normalisation of the linear model's RBF grid (as ``sarsa.normalise``).
    """

    kind: str = "linear"
    lr: float = 0.001
    init_weight: float = 0.0
    path: str = ""
    rbf_per_dim: int | None = None
    rel_width: float | None = None
    k: int = field(default=0, metadata={"range": Interval(0)})
    normalise: str | None = field(default=None, metadata={"choices": tuple(NORMALISATIONS)})


@dataclass(frozen=True)
class CreditParams:
    """TAMER credit assignment on the simulated clock (paper §2.2 and footnote 5).

    Attributes:
        step_seconds: Simulated duration of one environment step.
        density: Assumed delay density, "uniform" or "gamma".
        lo: Lower bound of the uniform density (seconds).
        hi: Upper bound of the uniform density (seconds).
        shape: Shape k of the gamma density.
        scale: Scale theta of the gamma density (seconds).
        extrapolate: Divide a step's label by its received credit once that exceeds 0.5.
    """

    step_seconds: float = 0.2
    density: str = "uniform"
    lo: float = 0.2
    hi: float = 0.8
    shape: float = 2.0
    scale: float = 0.2
    extrapolate: bool = True


def _choice(names: tuple[str, ...]) -> Any:
    """A preset-resolved string field restricted to ``names``."""
    return field(default=None, metadata={"choices": names})


def _ranged(interval: Interval) -> Any:
    """A preset-resolved number field restricted to ``interval``."""
    return field(default=None, metadata={"range": interval})


@dataclass(frozen=True)
class TrainerParams:
    """A simulated trainer (docs/trainers.md). Unset (``None``) fields take the preset's value.

    Attributes:
        preset: Named parameter set ("none": no trainer); the other fields override it.
        knowledge: "oracle" (the oracle Q), "noisy" (oracle + smooth noise) or "partial"
            (Q of SARSA(lambda) stopped after ``partial_episodes`` episodes).
        noise: Noise std as a multiple of the oracle's mean advantage spread (noisy knowledge).
        noise_smooth: Noise correlation length: Gaussian sigma as a fraction of each state
            dimension's range.
        partial_episodes: SARSA(lambda) episodes behind partial knowledge.
        knowledge_seed: Seed of the knowledge noise / partial run (unset: from the run seed).
        judgement: "threshold" or "boltzmann" (logistic in the normalised advantage).
        tolerance: Approve when the normalised advantage z = (Q(s,a) - max Q) / spread is
            at least -tolerance.
        band: Threshold judgement: silence when -tolerance - band <= z < -tolerance.
        temperature: Boltzmann: P(approve) = 1 / (1 + exp(-(z + tolerance) / temperature)).
        bias: Added to z before judging (positive values approve more).
        mistake: Probability of flipping the sign of a judgement (Griffith's 1 - C).
        drop_negative: Probability of withholding a disapproval (positivity bias).
        max_presses: Most presses per judgement (intensity 1-3).
        press2: Relative margin from the threshold at which a judgement gets 2 presses.
        press3: Relative margin from the threshold at which a judgement gets 3 presses.
        press_mode: "separate" (one +/-1 event per press) or "combined" (one +/-n event).
        delay: True reaction delay: "fixed", "uniform", "gamma" or "lognormal".
        delay_seconds: Fixed delay (seconds).
        delay_lo: Uniform delay lower bound (seconds).
        delay_hi: Uniform delay upper bound (seconds).
        delay_shape: Gamma delay shape k.
        delay_scale: Gamma delay scale theta (seconds).
        delay_median: Lognormal delay median (seconds).
        delay_sigma: Lognormal delay sigma (std of the log delay).
        attend: Probability of judging a step at all (before fatigue).
        min_gap: Least time between presses (seconds); a judgement that would press
            sooner after the latest scheduled press is dropped.
        fatigue_seconds: Feedback probability is multiplied by exp(-active / fatigue_seconds),
            active = simulated seconds trained so far (0: no fatigue).
        duty_on: On/off duty cycle: active for duty_on seconds of every duty_on + duty_off
            on the simulated clock (0: always on).
        duty_off: Off part of the duty cycle (seconds).
        log: Reward log to replay (preset "replay"): CSV or JSONL, relative to the study file.
        habituation: Policy-dependent feedback (MacGlashan et al. 2017): an approval is
            withheld with probability habituation * (share of approvals among the recent
            judgements); 0 is off.
        habit_memory: Judgements over which that share is a moving average (rate 1/memory).
        budget_presses: Most button presses in a run (0: no limit); the trainer is then silent.
        budget_seconds: Most simulated seconds of active training in a run (0: no limit).
    """

    preset: str = "none"
    knowledge: str | None = _choice(KNOWLEDGE)
    noise: float | None = _ranged(NON_NEGATIVE)
    noise_smooth: float | None = _ranged(NON_NEGATIVE)
    partial_episodes: int | None = _ranged(NON_NEGATIVE)
    knowledge_seed: int | None = _ranged(Interval(0, 2**63 - 1))
    judgement: str | None = _choice(JUDGEMENTS)
    tolerance: float | None = _ranged(PROBABILITY)
    band: float | None = _ranged(PROBABILITY)
    temperature: float | None = _ranged(NON_NEGATIVE)
    bias: float | None = _ranged(Interval(-1, 1))
    mistake: float | None = _ranged(PROBABILITY)
    drop_negative: float | None = _ranged(PROBABILITY)
    max_presses: int | None = _ranged(PRESSES)
    press2: float | None = _ranged(PROBABILITY)
    press3: float | None = _ranged(PROBABILITY)
    press_mode: str | None = _choice(PRESS_MODES)
    delay: str | None = _choice(DELAYS)
    delay_seconds: float | None = _ranged(NON_NEGATIVE)
    delay_lo: float | None = _ranged(NON_NEGATIVE)
    delay_hi: float | None = _ranged(NON_NEGATIVE)
    delay_shape: float | None = _ranged(POSITIVE)
    delay_scale: float | None = _ranged(POSITIVE)
    delay_median: float | None = _ranged(POSITIVE)
    delay_sigma: float | None = _ranged(NON_NEGATIVE)
    attend: float | None = _ranged(PROBABILITY)
    min_gap: float | None = _ranged(NON_NEGATIVE)
    fatigue_seconds: float | None = _ranged(NON_NEGATIVE)
    duty_on: float | None = _ranged(NON_NEGATIVE)
    duty_off: float | None = _ranged(NON_NEGATIVE)
    log: str | None = None
    habituation: float | None = _ranged(PROBABILITY)
    habit_memory: float | None = _ranged(Interval(1))
    budget_presses: int | None = _ranged(NON_NEGATIVE)
    budget_seconds: float | None = _ranged(NON_NEGATIVE)


@dataclass(frozen=True)
class EligibilityParams:
    """The eligibility module that sets beta in simultaneous mode (paper §4.1).

    Attributes:
        a: Accumulation factor: e <- min(1, e + a * f_n) on trained steps.
        step_decay: Per-step decay of e on steps without training.
        episode_decay: Extra decay of e at the end of every episode.
        rbf_per_dim: RBF means per dimension of the module's features (task default if unset).
        rel_width: relWidth of the module's features (task default if unset).
        normalise: Normalisation of the module's RBF grid (as ``sarsa.normalise``).
    """

    a: float = 0.2
    step_decay: float | None = None
    episode_decay: float | None = None
    rbf_per_dim: int | None = None
    rel_width: float | None = None
    normalise: str | None = field(default=None, metadata={"choices": tuple(NORMALISATIONS)})


@dataclass(frozen=True)
class RunSpec:
    """One run: a task, a technique, its parameters and a seed.

    Attributes:
        task: "mountain_car" or "cart_pole".
        variant: "rl-library" (Knox's environment copy) or "gym" (gymnasium-identical).
        technique: One of TECHNIQUES.
        mode: "sequential" or "simultaneous" (paper §3 and §4).
        episodes: Counted episodes of the run.
        seed: Root seed of the study.
        replicate: Replicate index; seeds derive from (seed, replicate) via SeedSequence,
            so replicate r of every condition shares its environment stream.
        max_steps: Step cap per episode (the variant's default if unset).
        cap_terminal: Whether reaching the cap is terminal (variant default if unset).
        beta: Combination parameter beta (sequential: beta0 of the annealing schedule).
        beta_decay: Sequential annealing factor d in beta0 * d**episode (task default if unset).
        cs: Eligibility scale c_s (simultaneous mode).
        train_start: First training episode (1-based) in simultaneous mode.
        train_episodes: Training episodes: simultaneous window length, or sequential phase 1.
        study: Name of the study the run belongs to.
        condition: Readable condition label.
    """

    task: str = "mountain_car"
    variant: str = "rl-library"
    technique: str = "sarsa"
    mode: str = "sequential"
    episodes: int = 500
    seed: int = 0
    replicate: int = 0
    max_steps: int | None = None
    cap_terminal: bool | None = None
    beta: float = 0.0
    beta_decay: float | None = None
    cs: float = 0.0
    train_start: int = 1
    train_episodes: int = 0
    study: str = ""
    condition: str = ""
    sarsa: SarsaParams = field(default_factory=SarsaParams)
    hhat: HhatParams = field(default_factory=HhatParams)
    credit: CreditParams = field(default_factory=CreditParams)
    trainer: TrainerParams = field(default_factory=TrainerParams)
    eligibility: EligibilityParams = field(default_factory=EligibilityParams)

    @property
    def run_id(self) -> str:
        """Stable 16-hex-digit hash of the fully resolved spec.

        A fixed Ĥ enters by the SHA-256 of its file's content, not by its path, so the
        same study gives the same run ids in any checkout or on any cluster node.
        """
        data = to_dict(resolve(self))
        if data["hhat"]["path"]:
            data["hhat"]["path"] = _file_digest(data["hhat"]["path"])
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def seed_sequence(self) -> np.random.SeedSequence:
        """The run's SeedSequence, derived from the study seed and the replicate index."""
        return np.random.SeedSequence(self.seed, spawn_key=(self.replicate,))

    @property
    def run_seed(self) -> int:
        """A 32-bit integer that identifies the run's random streams (the ``seed`` column)."""
        return int(self.seed_sequence().generate_state(1)[0])


def _file_digest(path: str) -> str:
    """``sha256:<hex>`` of a file's bytes, or the path itself if it cannot be read."""
    try:
        st = Path(path).stat()
    except OSError:
        return path
    return _digest_of(path, st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=64)
def _digest_of(path: str, mtime_ns: int, size: int) -> str:
    """Digest of one version of a file (keyed by mtime and size: read once per version)."""
    try:
        return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return path


TASK_DEFAULTS: dict[str, dict[str, Any]] = {
    "mountain_car": {
        "sarsa": dict(alpha=0.15, lam=0.84, gamma=1.0, epsilon=0.00625, epsilon_decay=0.99,
                      init_weight=-10.0, rbf_per_dim=40, rel_width=0.08, normalise="symmetric"),
        "hhat": dict(rbf_per_dim=40, rel_width=0.08, normalise="symmetric"),
        "eligibility": dict(step_decay=0.9998, episode_decay=1.0, rbf_per_dim=40, rel_width=0.08,
                            normalise="symmetric"),
        "beta_decay": 0.98,
    },
    "cart_pole": {
        "sarsa": dict(alpha=0.05, lam=0.86, gamma=0.999, epsilon=0.085, epsilon_decay=0.9995,
                      init_weight=0.0, rbf_per_dim=8, rel_width=0.13, normalise="unit"),
        "hhat": dict(rbf_per_dim=8, rel_width=0.13, normalise="unit"),
        "eligibility": dict(step_decay=0.99996, episode_decay=0.98, rbf_per_dim=8, rel_width=0.13,
                            normalise="unit"),
        "beta_decay": 0.97,
    },
}

VARIANT_DEFAULTS: dict[tuple[str, str], dict[str, Any]] = {
    ("mountain_car", "rl-library"): dict(max_steps=500, cap_terminal=True),
    ("mountain_car", "gym"): dict(max_steps=200, cap_terminal=False),
    ("cart_pole", "rl-library"): dict(max_steps=300, cap_terminal=True),
    ("cart_pole", "gym"): dict(max_steps=500, cap_terminal=False),
}


def _fill(obj: Any, defaults: dict[str, Any]) -> Any:
    """Replace the ``None`` fields of a dataclass by ``defaults``."""
    missing = {k: v for k, v in defaults.items() if getattr(obj, k) is None}
    return replace(obj, **missing) if missing else obj


def resolve(spec: RunSpec) -> RunSpec:
    """Return ``spec`` with every task- or variant-dependent default made explicit."""
    if spec.task not in TASK_DEFAULTS:
        raise ValueError(f"task: unknown task {spec.task!r}; allowed: {', '.join(TASKS)}")
    if spec.variant not in VARIANTS:
        allowed = ", ".join(VARIANTS)
        raise ValueError(f"variant: unknown variant {spec.variant!r}; allowed: {allowed}")
    td = TASK_DEFAULTS[spec.task]
    top = dict(VARIANT_DEFAULTS[(spec.task, spec.variant)], beta_decay=td["beta_decay"])
    if spec.sarsa.knox:
        top["cap_terminal"] = True
    spec = _fill(spec, top)
    return replace(
        spec,
        sarsa=_fill(spec.sarsa, td["sarsa"]),
        hhat=_fill(spec.hhat, td["hhat"]),
        eligibility=_fill(spec.eligibility, td["eligibility"]),
    )


def to_dict(spec: RunSpec) -> dict[str, Any]:
    """Plain nested dict of a spec (JSON-serialisable)."""
    return dataclasses.asdict(spec)


def from_dict(data: dict[str, Any]) -> RunSpec:
    """Inverse of :func:`to_dict`."""
    kwargs = dict(data)
    for name, cls in (("sarsa", SarsaParams), ("hhat", HhatParams), ("credit", CreditParams),
                      ("trainer", TrainerParams), ("eligibility", EligibilityParams)):
        if name in kwargs and isinstance(kwargs[name], dict):
            kwargs[name] = cls(**kwargs[name])
    return RunSpec(**kwargs)
