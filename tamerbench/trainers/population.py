"""Trainer populations: trainer parameters given as distributions, one trainer per replicate.

A study may give any trainer parameter as a distribution instead of a value
(``trainer.population.mistake = {dist = "beta", a = 2, b = 18}``). Replicate ``r`` then
meets its own trainer, drawn from the study seed and ``r`` alone — not from the condition —
so replicate ``r`` of every condition meets the *same* trainer (common random numbers:
differences between conditions are not confounded with differences between trainers).

Distributions (``dist`` and its keys):

* ``uniform``: ``lo``, ``hi`` — uniform on [lo, hi];
* ``log-uniform``: ``lo``, ``hi`` (0 < lo < hi) — log of the value uniform;
* ``truncated-normal``: ``mean``, ``sd`` (> 0), optional ``lo``, ``hi`` (default: the
  parameter's allowed range) — a normal restricted to [lo, hi];
* ``beta``: ``a``, ``b`` (> 0), optional ``lo``, ``hi`` (default 0, 1) — ``lo + (hi - lo) * B``
  with B ~ Beta(a, b);
* ``categorical``: ``values`` (a list), optional ``weights`` (non-negative, not all 0;
  default equal) — one of the values; for ``preset`` the values are preset names.

Every draw is one uniform number in [0, 1) (the top 53 bits of the first word) from its own
stream, ``SeedSequence(seed, spawn_key=
(replicate, POPULATION_KEY, crc32(name)))``, turned into the value by the inverse CDF: adding
a parameter to a population does not change the draws of the others, and the population's
streams are disjoint from the run's own (whose spawn keys are ``(replicate, i)`` with
``i`` < :data:`POPULATION_KEY`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from tamerbench.base.ranges import Range
from tamerbench.spec import PRESETS as PRESET_NAMES

POPULATION_KEY = 0x504F50
"""Second spawn-key word of the population streams ("POP"); far above the run's children."""

DISTS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("lo", "hi"), ()),
    "log-uniform": (("lo", "hi"), ()),
    "truncated-normal": (("mean", "sd"), ("lo", "hi")),
    "beta": (("a", "b"), ("lo", "hi")),
    "categorical": (("values",), ("weights",)),
}
"""Each distribution's required and optional keys (besides ``dist``)."""

PRESET_CHOICES = tuple(p for p in PRESET_NAMES if p not in ("none", "replay"))
"""Presets a population may draw (``none`` has no trainer; ``replay`` needs a log)."""

NOT_DRAWN = ("log", "knowledge_seed")
"""Trainer fields a population cannot draw (a file; the knowledge seed is per replicate)."""


class PopulationError(ValueError):
    """A bad population table; ``where`` names the key (e.g. ``trainer.population.mistake``)."""

    def __init__(self, where: str, message: str) -> None:
        super().__init__(f"{where}: {message}")
        self.where = where


@dataclass(frozen=True)
class Dist:
    """One parameter's distribution.

    Attributes:
        kind: A key of :data:`DISTS`.
        args: Numeric arguments by name (bounds filled in), e.g. ``{"a": 2.0, "b": 18.0,
            "lo": 0.0, "hi": 1.0}``; empty for ``categorical``.
        values: The categorical values (empty otherwise).
        weights: The categorical probabilities, summing to 1 (empty otherwise).
        integer: Whether the parameter is an integer (only ``categorical`` can draw one).
    """

    kind: str
    args: tuple[tuple[str, float], ...] = ()
    values: tuple[Any, ...] = ()
    weights: tuple[float, ...] = ()
    integer: bool = False

    def arg(self, name: str) -> float:
        """The numeric argument ``name``."""
        return dict(self.args)[name]

    def frozen(self) -> Any:
        """The scipy frozen distribution of a continuous ``Dist`` (for ppf and moments)."""
        return _frozen(self)


@functools.lru_cache(maxsize=256)
def _frozen(d: Dist) -> Any:
    from scipy import stats  # here, not at import: scipy.stats costs seconds at validate

    a = dict(d.args)
    if d.kind == "uniform":
        return stats.uniform(a["lo"], a["hi"] - a["lo"])
    if d.kind == "log-uniform":
        return stats.loguniform(a["lo"], a["hi"])
    if d.kind == "truncated-normal":
        m, s = a["mean"], a["sd"]
        return stats.truncnorm((a["lo"] - m) / s, (a["hi"] - m) / s, loc=m, scale=s)
    if d.kind == "beta":
        return stats.beta(a["a"], a["b"], loc=a["lo"], scale=a["hi"] - a["lo"])
    raise ValueError(f"{d.kind} has no continuous form")


@dataclass(frozen=True)
class Population:
    """Trainer parameters drawn per replicate: ``(name, Dist)`` pairs sorted by name."""

    params: tuple[tuple[str, Dist], ...]

    def names(self) -> tuple[str, ...]:
        """The drawn parameter names."""
        return tuple(n for n, _ in self.params)


def _fields() -> dict[str, dataclasses.Field[Any]]:
    from tamerbench.spec import TrainerParams

    return {f.name: f for f in dataclasses.fields(TrainerParams)}


def _number(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PopulationError(f"{where}.{key}", f"must be a finite number, got {value!r}")
    return float(value)


def _field_kind(f: dataclasses.Field[Any]) -> tuple[str, Range | None, tuple[str, ...] | None]:
    """(``"int"``, ``"float"`` or ``"str"``, allowed range, allowed choices) of a field."""
    t = str(f.type)
    kind = "int" if "int" in t else "float" if "float" in t else "str"
    allowed = f.metadata.get("allowed")
    rng = allowed if isinstance(allowed, Range) else None
    return kind, rng, None if allowed is None or rng is not None else allowed


def _parse_one(where: str, name: str, spec: Any, f: dataclasses.Field[Any]) -> Dist:
    kind, rng, choices = _field_kind(f)
    if name == "preset":
        choices = PRESET_CHOICES
    if not isinstance(spec, dict) or "dist" not in spec:
        raise PopulationError(where, f"must be a table with a 'dist' key; allowed dists: "
                              f"{', '.join(DISTS)}")
    dist = spec["dist"]
    if dist not in DISTS:
        raise PopulationError(f"{where}.dist", f"unknown distribution {dist!r}; allowed: "
                              f"{', '.join(DISTS)}")
    required, optional = DISTS[dist]
    for key in spec:
        if key != "dist" and key not in required + optional:
            raise PopulationError(f"{where}.{key}", f"unknown key for dist {dist!r}; allowed: "
                                  f"{', '.join(('dist', *required, *optional))}")
    for key in required:
        if key not in spec:
            raise PopulationError(f"{where}.{key}", f"missing; dist {dist!r} needs "
                                  f"{', '.join(required)}")
    if dist == "categorical":
        return _categorical(where, spec, kind, rng, choices)
    if kind != "float":
        allowed = ", ".join(choices) if choices else "integers in " + (
            rng.describe() if rng else "any")
        raise PopulationError(where, f"{name} is not a real number: only dist 'categorical' "
                              f"can draw it (values: {allowed})")
    args = {k: _number(where, k, spec[k]) for k in required + optional if k in spec}
    lo_default = rng.lo if rng is not None and rng.lo is not None else -math.inf
    hi_default = rng.hi if rng is not None and rng.hi is not None else math.inf
    if dist == "beta":
        args.setdefault("lo", 0.0)
        args.setdefault("hi", 1.0)
        for k in ("a", "b"):
            if args[k] <= 0:
                raise PopulationError(f"{where}.{k}", f"must be > 0, got {args[k]:g}")
    elif dist == "truncated-normal":
        args.setdefault("lo", lo_default)
        args.setdefault("hi", hi_default)
        if args["sd"] <= 0:
            raise PopulationError(f"{where}.sd", f"must be > 0, got {args['sd']:g}")
    elif dist == "log-uniform" and args["lo"] <= 0:
        raise PopulationError(f"{where}.lo", f"log-uniform needs lo > 0, got {args['lo']:g}")
    if not args["lo"] < args["hi"]:
        raise PopulationError(where, f"needs lo < hi, got [{args['lo']:g}, {args['hi']:g}]")
    if rng is not None:
        for k in ("lo", "hi"):
            v = args[k]
            open_end = (k == "lo" and rng.lo_open and v == rng.lo) or \
                (k == "hi" and rng.hi_open and v == rng.hi)
            if (math.isfinite(v) and v not in rng and not open_end) or \
                    (not math.isfinite(v) and (rng.lo if k == "lo" else rng.hi) is not None):
                raise PopulationError(f"{where}.{k}", f"{v:g} lies outside {name}'s allowed "
                                      f"range {rng.describe()}")
    if dist == "truncated-normal":
        d = Dist(dist, tuple(sorted(args.items())))
        if not d.frozen().ppf(0.5) == d.frozen().ppf(0.5):  # NaN: mass too far in the tail
            raise PopulationError(where, "the normal has no mass in [lo, hi]")
    return Dist(dist, tuple(sorted(args.items())))


def _categorical(where: str, spec: dict[str, Any], kind: str, rng: Range | None,
                 choices: tuple[str, ...] | None) -> Dist:
    values = spec["values"]
    if not isinstance(values, list) or not values:
        raise PopulationError(f"{where}.values", "must be a non-empty list")
    for v in values:
        if choices is not None:
            ok = v in choices
        elif kind == "int":
            ok = isinstance(v, int) and not isinstance(v, bool) and (rng is None or v in rng)
        elif kind == "float":
            ok = isinstance(v, int | float) and not isinstance(v, bool) and \
                math.isfinite(v) and (rng is None or v in rng)
        else:
            ok = isinstance(v, str)
        if not ok:
            allowed = ", ".join(choices) if choices else (
                f"{kind} values in {rng.describe()}" if rng else f"{kind} values")
            raise PopulationError(f"{where}.values", f"bad value {v!r}; allowed: {allowed}")
    weights = spec.get("weights", [1.0] * len(values))
    if not isinstance(weights, list) or len(weights) != len(values):
        raise PopulationError(f"{where}.weights", f"must be a list of {len(values)} numbers")
    w = [_number(where, "weights", x) for x in weights]
    if min(w) < 0 or sum(w) <= 0:
        raise PopulationError(f"{where}.weights", "must be non-negative and not all 0")
    total = sum(w)
    vals = tuple(float(v) if kind == "float" else v for v in values)
    return Dist("categorical", (), vals, tuple(x / total for x in w), kind == "int")


def parse_population(table: dict[str, Any], where: str = "trainer.population") -> Population:
    """The :class:`Population` of a study's ``trainer.population`` table.

    ``table`` maps trainer parameter names (fields of
    :class:`tamerbench.spec.TrainerParams`, including ``preset``) to distribution tables.

    Raises:
        PopulationError: An unknown parameter or distribution, a missing or bad argument,
            or a support outside the parameter's allowed range (``.where`` names the key).
    """
    if not isinstance(table, dict) or not table:
        raise PopulationError(where, "must be a non-empty table of trainer parameters")
    fields = _fields()
    drawable = [n for n in fields if n not in NOT_DRAWN]
    out = []
    for name in sorted(table):
        key = f"{where}.{name}"
        if name not in fields or name in NOT_DRAWN:
            raise PopulationError(key, f"not a drawable trainer parameter; allowed: "
                                  f"{', '.join(drawable)}")
        out.append((name, _parse_one(key, name, table[name], fields[name])))
    return Population(tuple(out))


def _uniform(seed: int, replicate: int, name: str) -> float:
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(replicate), POPULATION_KEY,
                                                     zlib.crc32(name.encode())))
    return float(int(ss.generate_state(1, np.uint64)[0]) >> 11) * 2.0**-53  # in [0, 1)


def _value(d: Dist, u: float) -> Any:
    """The inverse CDF of ``d`` at ``u`` (closed forms; scipy's frozen ppf is slow)."""
    if d.kind == "categorical":
        i = int(np.searchsorted(np.cumsum(d.weights), u, side="right"))
        return d.values[min(i, len(d.values) - 1)]
    from scipy import special  # here, not at import: scipy costs seconds at validate

    a = dict(d.args)
    lo, hi = a["lo"], a["hi"]
    if d.kind == "uniform":
        x = lo + (hi - lo) * u
    elif d.kind == "log-uniform":
        x = math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * u)
    elif d.kind == "beta":
        x = lo + (hi - lo) * float(special.betaincinv(a["a"], a["b"], u))
    else:
        m, sd = a["mean"], a["sd"]
        c_lo, c_hi = special.ndtr((lo - m) / sd), special.ndtr((hi - m) / sd)
        x = m + sd * float(special.ndtri(c_lo + (c_hi - c_lo) * u))
    return min(max(x, lo), hi)


def draw(pop: Population, seed: int, replicate: int) -> dict[str, Any]:
    """The trainer parameters of replicate ``replicate`` of a study with root ``seed``.

    Depends only on (population, seed, replicate): replicate r of every condition meets
    the same trainer. Values are plain Python numbers or strings, ready for
    :class:`tamerbench.spec.TrainerParams`.
    """
    return {name: _value(d, _uniform(seed, replicate, name)) for name, d in pop.params}


def moments(d: Dist) -> tuple[float, float]:
    """Mean and standard deviation of a numeric distribution (categorical: of its values)."""
    if d.kind == "categorical":
        v, w = np.asarray(d.values, float), np.asarray(d.weights)
        m = float(w @ v)
        return m, float(np.sqrt(w @ (v - m) ** 2))
    f = d.frozen()
    return float(f.mean()), float(f.std())


def describe(pop: Population) -> list[str]:
    """One readable line per drawn parameter (for ``validate``).

    For example ``mistake ~ beta(a=2, b=18) on [0, 1]: mean 0.1, sd 0.0655, 90% in
    [0.019, 0.226]``.
    """
    lines = []
    for name, d in pop.params:
        if d.kind == "categorical":
            opts = ", ".join(f"{v!r} {w:.3g}" for v, w in zip(d.values, d.weights, strict=True))
            lines.append(f"{name} ~ categorical({opts})")
            continue
        a = dict(d.args)
        shown = {k: v for k, v in a.items() if k not in ("lo", "hi")}
        head = ", ".join(f"{k}={v:g}" for k, v in shown.items())
        body = f"{d.kind}({head})" if head else d.kind
        m, s = moments(d)
        lo5, hi95 = d.frozen().ppf([0.05, 0.95])
        lines.append(f"{name} ~ {body} on [{a['lo']:g}, {a['hi']:g}]: mean {m:.3g}, "
                     f"sd {s:.3g}, 90% in [{lo5:.3g}, {hi95:.3g}]")
    return lines
