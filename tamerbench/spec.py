"""Frozen run specifications and the run-parameter schema: every parameter declared once.

A :class:`RunSpec` is the single input of a run. Study files (``tamerbench.harness.study``)
expand into RunSpecs. Each field of RunSpec and of its parameter tables is declared once,
with :func:`param`: its type (the annotation), its allowed values or range, its default
and where that default comes from, and a one-line meaning. Everything else is derived
from these declarations: the study validator, the key table of docs/studies.md, the
command line's error messages and the name tuples from which the compiled loop's integer
codes are numbered (``TECHNIQUE_CODES = {n: i for i, n in enumerate(TECHNIQUES)}``).

Defaults come from one of four places (``source`` in the field metadata):

- ``dataclass``: the value in the declaration;
- ``task``: the task's value, declared beside the field (``task={...}``);
- ``variant``: the (task, variant)'s value, declared beside the field (``variant={...}``);
- ``preset``: the trainer preset's value (``tamerbench.trainers.presets``).

:func:`resolve` fills in every task, variant and preset default, so a ``run_id`` always
names fully explicit parameters. Each parameter table has one cross-field ``check``;
:meth:`RunSpec.check` runs them all and raises :class:`ParamError` naming the key.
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

from tamerbench.base.ranges import INT64_MAX, Range
from tamerbench.trainers import presets as _presets

# --- names (the compiled loop numbers its codes from these tuples) ------------------------------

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
TRACES = ("replacing", "accumulating")
HHAT_KINDS = ("linear", "knn", "fixed")
"""Ĥ models; the compiled loop numbers them from 1 (0 is "no Ĥ", SARSA-only)."""
DENSITIES = ("uniform", "gamma")
KNOWLEDGE = ("oracle", "noisy", "partial")
"""Trainer knowledge: the oracle Q, the oracle plus smooth noise, or a partly trained Q."""
JUDGEMENTS = ("threshold", "boltzmann")
"""How the judged action's normalised advantage becomes approval or disapproval."""
DELAYS = ("fixed", "uniform", "gamma", "lognormal")
"""Families of the trainer's true reaction delay."""
PRESS_MODES = ("separate", "combined")
"""Multiple presses as one +/-1 event each, or as one event of value +/-presses."""
PRESETS = ("none", *_presets.PRESETS)
"""Every name ``trainer.preset`` accepts; "none" is a run without a trainer."""

# --- limits and common ranges -----------------------------------------------------------------

MAX_EPISODES = 1_000_000
"""Most episodes of a run, and of a training phase (a run's records hold one row each)."""
MAX_STEPS = 10_000_000
"""Largest step cap per episode."""
MAX_RBF = 1000
"""Most RBF means per state dimension."""

UNIT = Range(0, 1)
NON_NEGATIVE = Range(0)
POSITIVE = Range(0, lo_open=True)
RBF_COUNT = Range(2, MAX_RBF)
SEED = Range(0, INT64_MAX)

MC_RBF = {"mountain_car": 40, "cart_pole": 8}
"""Knox's RBF means per dimension, shared by SARSA's, Ĥ's and the eligibility grids."""
MC_WIDTH = {"mountain_car": 0.08, "cart_pole": 0.13}
"""Knox's relWidth of those grids."""

SOURCES = ("dataclass", "task", "variant", "preset")


def param(allowed: Range | tuple[str, ...] | None = None, doc: str = "", *,
          default: Any = None, task: dict[str, Any] | None = None,
          variant: dict[tuple[str, str], Any] | None = None, preset: bool = False) -> Any:
    """Declare one run parameter (a dataclass field with its schema in the metadata).

    Args:
        allowed: A :class:`~tamerbench.base.ranges.Range` of numbers, a tuple of allowed
            strings, or ``None`` (any value of the field's type; integers within int64).
        doc: One-line meaning.
        default: The dataclass default (``None`` when another source supplies it).
        task: Default per task (source ``task``).
        variant: Default per (task, variant) (source ``variant``).
        preset: The trainer preset supplies the default (source ``preset``).
    """
    source = "task" if task else "variant" if variant else "preset" if preset else "dataclass"
    meta = {"allowed": allowed, "doc": doc, "source": source, "task": task, "variant": variant}
    return field(default=default, metadata=meta)


class ParamError(ValueError):
    """A cross-field rule broken; ``key`` is the dotted parameter path it names."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key, self.message = key, message
NORMALISATIONS = {"symmetric": (-1.0, 1.0), "unit": (0.0, 1.0)}
"""RBF grid normalisations: each state dimension mapped from its bounds to this interval
(Knox's convention: [-1, 1] on the path of the mountain-car human models, [0, 1] the
feature generator's default; docs/engine.md)."""
NORMALISE = {"mountain_car": "symmetric", "cart_pole": "unit"}
"""Task default of every grid's normalisation."""


@dataclass(frozen=True)
class SarsaParams:
    """SARSA(lambda) on linear Gaussian-RBF features (paper §2.1; docs/engine.md)."""

    alpha: float | None = param(POSITIVE, "Step size; the update is w += alpha * delta * e "
                                "(not divided by feature count).",
                                task={"mountain_car": 0.15, "cart_pole": 0.05})
    lam: float | None = param(UNIT, "Trace decay lambda.",
                              task={"mountain_car": 0.84, "cart_pole": 0.86})
    gamma: float | None = param(UNIT, "Discount factor.",
                                task={"mountain_car": 1.0, "cart_pole": 0.999})
    epsilon: float | None = param(UNIT, "Initial exploration rate of the epsilon-greedy policy.",
                                  task={"mountain_car": 0.00625, "cart_pole": 0.085})
    epsilon_decay: float | None = param(UNIT, "Factor applied to epsilon after every episode.",
                                        task={"mountain_car": 0.99, "cart_pole": 0.9995})
    init_weight: float | None = param(None, "Initial value of every weight (pessimistic for "
                                      "mountain car).",
                                      task={"mountain_car": -10.0, "cart_pole": 0.0})
    traces: str = param(TRACES, '"replacing" or "accumulating" eligibility traces.',
                        default="replacing")
    rbf_per_dim: int | None = param(RBF_COUNT, "Number of RBF means per state dimension.",
                                    task=MC_RBF)
    rel_width: float | None = param(POSITIVE, "Knox's relWidth; kernel width w = (hi - lo) * "
                                    "rel_width / (n - 1).", task=MC_WIDTH)
    bias: float = param(None, "Value of the per-action bias feature (0 disables it).",
                        default=0.1)
    zero_other_traces: bool = param(None, "With replacing traces, also zero the traces of the "
                                    "other actions' features of the visited state (off: with "
                                    "Knox's wide RBFs it erases most of the eligibility).",
                                    default=False)
    knox: bool = param(None, "Reproduce the original Java code: traces kept across episodes, "
                       "greedy ties keep the previous action, the bias weight starts at "
                       "init_weight, and the step cap is terminal.", default=False)
    cutoff: float = param(Range(0, 1, lo_open=True, hi_open=True),
                          "Gaussian kernels whose value is below this are treated as zero.",
                          default=1e-6)
    normalise: str | None = param(tuple(NORMALISATIONS), '"symmetric" (state mapped to [-1, 1]) '
                                  'or "unit" ([0, 1]) before the RBFs.', task=NORMALISE)

    def check(self) -> None:
        """No cross-field rule: every SARSA parameter is valid on its own."""


@dataclass(frozen=True)
class HhatParams:
    """The model of human reward, H-hat (paper §2.2)."""

    kind: str = param(HHAT_KINDS, '"linear" (gradient descent on RBF state-action features), '
                      '"knn" (per-action k-NN, k = max(1, floor(sqrt(N)))) or "fixed" (frozen '
                      "weights read from path).", default="linear")
    lr: float = param(NON_NEGATIVE, "Learning rate of the linear model.", default=0.001)
    init_weight: float = param(None, "Initial weight of the linear model.", default=0.0)
    path: str = param(None, 'JSON weight file of kind = "fixed", relative to the study file.',
                      default="")
    rbf_per_dim: int | None = param(RBF_COUNT, "RBF means per dimension of the linear model.",
                                    task=MC_RBF)
    rel_width: float | None = param(POSITIVE, "relWidth of the linear model's RBFs.",
                                    task=MC_WIDTH)
    k: int = param(Range(0, MAX_EPISODES), "Neighbours of the k-NN model (0: max(1, floor("
                   "sqrt(N))) of its N samples).", default=0)
    normalise: str | None = param(tuple(NORMALISATIONS), "Normalisation of the linear model's "
                                  "RBF grid (as sarsa.normalise).", task=NORMALISE)

    def check(self) -> None:
        """No rule of its own; whether a fixed Ĥ needs a file depends on the technique."""


@dataclass(frozen=True)
class CreditParams:
    """TAMER credit assignment on the simulated clock (paper §2.2 and footnote 5)."""

    step_seconds: float = param(POSITIVE, "Simulated duration of one environment step.",
                                default=0.2)
    density: str = param(DENSITIES, 'Assumed delay density, "uniform" or "gamma".',
                         default="uniform")
    lo: float = param(NON_NEGATIVE, "Lower bound of the uniform density (seconds).",
                      default=0.2)
    hi: float = param(POSITIVE, "Upper bound of the uniform density (seconds).", default=0.8)
    shape: float = param(POSITIVE, "Shape k of the gamma density.", default=2.0)
    scale: float = param(POSITIVE, "Scale theta of the gamma density (seconds).", default=0.2)
    extrapolate: bool = param(None, "Divide a step's label by its received credit once that "
                              "exceeds 0.5.", default=True)

    def check(self) -> None:
        """A uniform density needs ``lo < hi``."""
        if self.density == "uniform" and self.lo >= self.hi:
            raise ParamError("lo", f"uniform delay density needs lo < hi, got [{self.lo}, "
                                   f"{self.hi}]")


def _trainer(allowed: Range | tuple[str, ...] | None, doc: str) -> Any:
    """A trainer-model parameter whose default is the preset's."""
    return param(allowed, doc, preset=True)


@dataclass(frozen=True)
class TrainerParams:
    """A simulated trainer (docs/trainers.md). Unset (``None``) fields take the preset's value.

    :meth:`resolved` fills them in; a resolved trainer of a preset other than "none" has
    every field set, which is what a run records and hashes.
    """

    preset: str = param(PRESETS, 'Named parameter set ("none": no trainer); the other fields '
                        "override it.", default="none")
    knowledge: str | None = _trainer(KNOWLEDGE, '"oracle" (the oracle Q), "noisy" (oracle + '
                                     'smooth noise) or "partial" (Q of SARSA(lambda) stopped '
                                     "after partial_episodes episodes).")
    noise: float | None = _trainer(NON_NEGATIVE, "Noise std as a multiple of the oracle's mean "
                                   "advantage spread (noisy knowledge).")
    noise_smooth: float | None = _trainer(NON_NEGATIVE, "Noise correlation length: Gaussian "
                                          "sigma as a fraction of each state dimension's range.")
    partial_episodes: int | None = _trainer(Range(0, MAX_EPISODES),
                                            "SARSA(lambda) episodes behind partial knowledge.")
    knowledge_seed: int | None = _trainer(SEED, "Seed of the knowledge noise / partial run "
                                          "(unset: from the run seed).")
    judgement: str | None = _trainer(JUDGEMENTS, '"threshold" or "boltzmann" (logistic in the '
                                     "normalised advantage).")
    tolerance: float | None = _trainer(UNIT, "Approve when the normalised advantage z = (Q(s,a) "
                                       "- max Q) / spread is at least -tolerance.")
    band: float | None = _trainer(UNIT, "Threshold judgement: silence when -tolerance - band "
                                  "<= z < -tolerance.")
    temperature: float | None = _trainer(NON_NEGATIVE, "Boltzmann: P(approve) = 1 / (1 + "
                                         "exp(-(z + tolerance) / temperature)).")
    bias: float | None = _trainer(Range(-1, 1), "Added to z before judging (positive values "
                                  "approve more).")
    mistake: float | None = _trainer(UNIT, "Probability of flipping the sign of a judgement "
                                     "(Griffith's 1 - C).")
    drop_negative: float | None = _trainer(UNIT, "Probability of withholding a disapproval "
                                           "(positivity bias).")
    max_presses: int | None = _trainer(Range(1, 3), "Most presses per judgement (intensity "
                                       "1-3).")
    press2: float | None = _trainer(UNIT, "Relative margin from the threshold at which a "
                                    "judgement gets 2 presses.")
    press3: float | None = _trainer(UNIT, "Relative margin from the threshold at which a "
                                    "judgement gets 3 presses.")
    press_mode: str | None = _trainer(PRESS_MODES, '"separate" (one +/-1 event per press) or '
                                      '"combined" (one +/-n event).')
    delay: str | None = _trainer(DELAYS, 'True reaction delay: "fixed", "uniform", "gamma" or '
                                 '"lognormal".')
    delay_seconds: float | None = _trainer(NON_NEGATIVE, "Fixed delay (seconds).")
    delay_lo: float | None = _trainer(NON_NEGATIVE, "Uniform delay lower bound (seconds).")
    delay_hi: float | None = _trainer(NON_NEGATIVE, "Uniform delay upper bound (seconds).")
    delay_shape: float | None = _trainer(POSITIVE, "Gamma delay shape k.")
    delay_scale: float | None = _trainer(POSITIVE, "Gamma delay scale theta (seconds).")
    delay_median: float | None = _trainer(POSITIVE, "Lognormal delay median (seconds).")
    delay_sigma: float | None = _trainer(NON_NEGATIVE, "Lognormal delay sigma (std of the log "
                                         "delay).")
    attend: float | None = _trainer(UNIT, "Probability of judging a step at all (before "
                                    "fatigue).")
    min_gap: float | None = _trainer(NON_NEGATIVE, "Least time between presses (seconds); a "
                                     "judgement that would press sooner is dropped.")
    fatigue_seconds: float | None = _trainer(NON_NEGATIVE, "Feedback probability is multiplied "
                                             "by exp(-active / fatigue_seconds) (0: no fatigue).")
    duty_on: float | None = _trainer(NON_NEGATIVE, "Active for duty_on seconds of every duty_on "
                                     "+ duty_off on the simulated clock (0: always on).")
    duty_off: float | None = _trainer(NON_NEGATIVE, "Off part of the duty cycle (seconds).")
    habituation: float | None = _trainer(UNIT, "Policy-dependent feedback (MacGlashan et al. "
                                         "2017): an approval is withheld with probability "
                                         "habituation x the share of approvals among recent "
                                         "judgements (0: off).")
    habit_memory: float | None = _trainer(Range(1), "Judgements over which that share is a "
                                          "moving average (rate 1/memory).")
    budget_presses: int | None = _trainer(Range(0, INT64_MAX), "Most button presses in a run "
                                          "(0: no limit); the trainer is then silent.")
    budget_seconds: float | None = _trainer(NON_NEGATIVE, "Most simulated seconds of active "
                                            "training in a run (0: no limit).")
    log: str | None = _trainer(None, 'Reward log to replay (preset "replay"): CSV or JSONL, '
                               "relative to the study file.")

    def resolved(self) -> TrainerParams:
        """Every unset field filled in from the preset ("none" is returned unchanged).

        Raises:
            ParamError: Unknown preset.
        """
        if self.preset == "none":
            return self
        if self.preset not in _presets.PRESETS:
            raise ParamError("preset", f"unknown preset {self.preset!r}; allowed: "
                                       f"{', '.join(PRESETS)}")
        values = dict(_presets.BASE, **_presets.PRESETS[self.preset])
        return _fill(self, values)

    def check(self) -> None:
        """Cross-field rules of a resolved trainer (see :meth:`resolved`)."""
        if self.preset == "none":
            return
        if self.delay == "uniform" and self.delay_lo > self.delay_hi:
            raise ParamError("delay_lo", f"uniform delay needs delay_lo <= delay_hi, got "
                                         f"[{self.delay_lo}, {self.delay_hi}]")
        if self.press2 > self.press3:
            raise ParamError("press2", f"need press2 <= press3, got {self.press2} > "
                                       f"{self.press3}")
        if self.preset == "replay" and not self.log:
            raise ParamError("log", 'preset "replay" needs a log file (CSV or JSONL)')
        if self.preset == "knox-handcoded" and self.delay != "fixed":
            raise ParamError("delay", f'preset "knox-handcoded" has a fixed delay; got delay '
                                      f"{self.delay!r}")


@dataclass(frozen=True)
class EligibilityParams:
    """The eligibility module that sets beta in simultaneous mode (paper §4.1)."""

    a: float = param(NON_NEGATIVE, "Accumulation factor: e <- min(1, e + a * f_n) on trained "
                     "steps.", default=0.2)
    step_decay: float | None = param(UNIT, "Per-step decay of e on steps without training.",
                                     task={"mountain_car": 0.9998, "cart_pole": 0.99996})
    episode_decay: float | None = param(UNIT, "Extra decay of e at the end of every episode.",
                                        task={"mountain_car": 1.0, "cart_pole": 0.98})
    rbf_per_dim: int | None = param(RBF_COUNT, "RBF means per dimension of the module's "
                                    "features.", task=MC_RBF)
    rel_width: float | None = param(POSITIVE, "relWidth of the module's features.",
                                    task=MC_WIDTH)
    normalise: str | None = param(tuple(NORMALISATIONS), "Normalisation of the module's RBF "
                                  "grid (as sarsa.normalise).", task=NORMALISE)

    def check(self) -> None:
        """No cross-field rule: every eligibility parameter is valid on its own."""


@dataclass(frozen=True)
class RunSpec:
    """One run: a task, a technique, its parameters and a seed.

    Seeds derive from ``(seed, replicate)`` via SeedSequence, so replicate r of every
    condition shares its environment stream (common random numbers).
    """

    task: str = param(TASKS, "The task.", default="mountain_car")
    variant: str = param(VARIANTS, '"rl-library" (Knox\'s environment copy) or "gym" '
                         "(gymnasium-identical).", default="rl-library")
    technique: str = param(TECHNIQUES, "How Ĥ is combined with SARSA (paper §3.1).",
                           default="sarsa")
    mode: str = param(MODES, '"sequential" or "simultaneous" (paper §3 and §4).',
                      default="sequential")
    episodes: int = param(Range(1, MAX_EPISODES), "Counted episodes of the run.", default=500)
    seed: int = param(SEED, "Root seed of the study.", default=0)
    replicate: int = param(Range(0, INT64_MAX), "Replicate index.", default=0)
    max_steps: int | None = param(Range(1, MAX_STEPS), "Step cap per episode.", variant={
        ("mountain_car", "rl-library"): 500, ("mountain_car", "gym"): 200,
        ("cart_pole", "rl-library"): 300, ("cart_pole", "gym"): 500})
    cap_terminal: bool | None = param(None, "Whether reaching the cap is terminal (always under "
                                      "sarsa.knox).", variant={
        ("mountain_car", "rl-library"): True, ("mountain_car", "gym"): False,
        ("cart_pole", "rl-library"): True, ("cart_pole", "gym"): False})
    beta: float = param(NON_NEGATIVE, "Combination parameter beta (sequential: beta0 of the "
                        "annealing schedule).", default=0.0)
    beta_decay: float | None = param(UNIT, "Sequential annealing factor d in beta0 * "
                                     "d**episode.", task={"mountain_car": 0.98, "cart_pole": 0.97})
    cs: float = param(NON_NEGATIVE, "Eligibility scale c_s (simultaneous mode).", default=0.0)
    train_start: int = param(Range(1, MAX_EPISODES), "First training episode (1-based) in "
                             "simultaneous mode.", default=1)
    train_episodes: int = param(Range(0, MAX_EPISODES), "Training episodes: simultaneous "
                                "window length, or sequential phase 1.", default=0)
    study: str = param(None, "Name of the study the run belongs to.", default="")
    condition: str = param(None, "Readable condition label.", default="")
    sarsa: SarsaParams = field(default_factory=SarsaParams)
    hhat: HhatParams = field(default_factory=HhatParams)
    credit: CreditParams = field(default_factory=CreditParams)
    trainer: TrainerParams = field(default_factory=TrainerParams)
    eligibility: EligibilityParams = field(default_factory=EligibilityParams)

    @functools.cached_property
    def run_id(self) -> str:
        """Stable 16-hex-digit hash of the fully resolved spec (computed once per object).

        A fixed Ĥ and a replay log enter by the SHA-256 of their file's content, not by
        their path, so the same study gives the same run ids in any checkout or on any node.
        Parameters added after run ids were first issued (:data:`LATER_PARAMS`) enter only
        when they differ from their resolved default, so earlier results keep their ids.
        """
        data = to_dict(resolve(self))
        base = _default_dict(self.task, self.variant)
        for table, name in LATER_PARAMS:
            if data[table][name] == base[table][name]:
                del data[table][name]
        if data["hhat"]["path"]:
            data["hhat"]["path"] = _file_digest(data["hhat"]["path"])
        if data["trainer"]["log"]:
            data["trainer"]["log"] = _file_digest(data["trainer"]["log"])
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def seed_sequence(self) -> np.random.SeedSequence:
        """The run's SeedSequence, derived from the study seed and the replicate index."""
        return np.random.SeedSequence(self.seed, spawn_key=(self.replicate,))

    @property
    def run_seed(self) -> int:
        """A 32-bit integer that identifies the run's random streams (the ``seed`` column)."""
        return int(self.seed_sequence().generate_state(1)[0])

    def check(self) -> None:
        """Every table's cross-field rules and the whole-run rules, on a resolved spec.

        Raises:
            ParamError: ``key`` is the dotted path of the parameter the rule names.
        """
        for name in TABLES:
            try:
                getattr(self, name).check()
            except ParamError as exc:
                raise ParamError(f"{name}.{exc.key}", exc.message) from None
        end = self.train_start + self.train_episodes - 1
        if self.mode == "simultaneous" and end > self.episodes:
            raise ParamError("train_start", f"training window {self.train_start}..{end} "
                             f"(train_episodes {self.train_episodes}) ends after the last "
                             f"episode {self.episodes}; need train_start + train_episodes - 1 "
                             "<= study.episodes")
        if uses_hhat(self) and self.hhat.kind == "fixed" and not self.hhat.path:
            raise ParamError("hhat.path", 'hhat.kind = "fixed" needs hhat.path, a weight file')


TABLES: dict[str, type] = {"sarsa": SarsaParams, "hhat": HhatParams, "credit": CreditParams,
                           "trainer": TrainerParams, "eligibility": EligibilityParams}
"""The nested parameter tables of a RunSpec: field name -> dataclass."""


def uses_hhat(spec: RunSpec) -> bool:
    """Whether the run has an Ĥ (every technique but SARSA-only)."""
    return spec.technique != "sarsa"


def has_phase1(spec: RunSpec) -> bool:
    """Whether a sequential run starts with a training phase (a learnable Ĥ is trained)."""
    return (spec.mode == "sequential" and uses_hhat(spec) and spec.hhat.kind != "fixed"
            and spec.train_episodes > 0)


def max_env_steps(spec: RunSpec) -> int:
    """Upper bound on a run's environment steps: (episodes + phase-1 episodes) * step cap.

    Episodes usually end before the cap, so this over-estimates.
    """
    spec = resolve(spec)
    phase1 = spec.train_episodes if has_phase1(spec) else 0
    return (spec.episodes + phase1) * int(spec.max_steps or 0)


LATER_PARAMS = (("sarsa", "normalise"), ("hhat", "k"), ("hhat", "normalise"),
                ("eligibility", "normalise"), ("trainer", "habituation"),
                ("trainer", "habit_memory"), ("trainer", "budget_presses"),
                ("trainer", "budget_seconds"))
"""(table, field) of the parameters added after the first run ids (see ``RunSpec.run_id``)."""


@functools.lru_cache(maxsize=8)
def _default_dict(task: str, variant: str) -> dict[str, Any]:
    """The resolved default spec of a task and variant, as :func:`to_dict` gives it."""
    return to_dict(resolve(RunSpec(task=task, variant=variant)))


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


def _defaults(cls: type, key: str, select: Any) -> dict[str, Any]:
    """The declared ``task`` or ``variant`` defaults of a dataclass for one task/variant."""
    return {f.name: f.metadata[key][select] for f in dataclasses.fields(cls)
            if f.metadata.get(key)}


TASK_DEFAULTS: dict[str, dict[str, Any]] = {
    task: {"beta_decay": _defaults(RunSpec, "task", task)["beta_decay"],
           **{name: _defaults(cls, "task", task) for name, cls in TABLES.items()
              if _defaults(cls, "task", task)}}
    for task in TASKS
}
"""Task defaults, derived from the declarations (``{"sarsa": {...}, "beta_decay": ...}``)."""

VARIANT_DEFAULTS: dict[tuple[str, str], dict[str, Any]] = {
    (task, variant): _defaults(RunSpec, "variant", (task, variant))
    for task in TASKS for variant in VARIANTS
}
"""Variant defaults (``max_steps``, ``cap_terminal``), derived from the declarations."""


def _fill(obj: Any, defaults: dict[str, Any]) -> Any:
    """Replace the ``None`` fields of a dataclass by ``defaults``."""
    missing = {k: v for k, v in defaults.items() if getattr(obj, k) is None}
    return replace(obj, **missing) if missing else obj


def resolve(spec: RunSpec) -> RunSpec:
    """Return ``spec`` with every task, variant and trainer-preset default made explicit."""
    if spec.task not in TASKS:
        raise ValueError(f"task: unknown task {spec.task!r}; allowed: {', '.join(TASKS)}")
    if spec.variant not in VARIANTS:
        allowed = ", ".join(VARIANTS)
        raise ValueError(f"variant: unknown variant {spec.variant!r}; allowed: {allowed}")
    top = dict(VARIANT_DEFAULTS[(spec.task, spec.variant)],
               beta_decay=TASK_DEFAULTS[spec.task]["beta_decay"])
    if spec.sarsa.knox:
        top["cap_terminal"] = True
    spec = _fill(spec, top)
    tables = {name: _fill(getattr(spec, name), TASK_DEFAULTS[spec.task].get(name, {}))
              for name in TABLES}
    tables["trainer"] = tables["trainer"].resolved()
    return replace(spec, **tables)


def to_dict(spec: RunSpec) -> dict[str, Any]:
    """Plain nested dict of a spec (JSON-serialisable)."""
    return dataclasses.asdict(spec)


def from_dict(data: dict[str, Any]) -> RunSpec:
    """Inverse of :func:`to_dict`."""
    kwargs = dict(data)
    for name, cls in TABLES.items():
        if name in kwargs and isinstance(kwargs[name], dict):
            kwargs[name] = cls(**kwargs[name])
    return RunSpec(**kwargs)
