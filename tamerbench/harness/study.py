"""Study files: validation and expansion into RunSpecs (format: docs/studies.md).

A study file (TOML) is the whole specification of an experiment:

- ``[study]``: ``name, description, seed, runs, episodes`` (the fields of :class:`Header`);
- ``[defaults]``: run parameters shared by every condition;
- ``[[grid]]`` (or one ``[grid]``): axes as lists, or as tables of named values
  (``hhat.path = {H1 = "...", H2 = "..."}``); each grid's cartesian product over the
  defaults gives one condition per combination; ``[[grid.linked]]`` groups axes that vary
  together;
- ``[cross]``: axes crossed with every grid (for example the list of Ĥ models);
- ``[[conditions]]``: explicit single conditions, overrides of ``[defaults]``.

The schema is :mod:`tamerbench.spec`: the settable keys, their types, allowed values,
defaults and meanings are read from the field declarations there. Every key, every
cross-field rule, every weight file and replay log is checked before anything runs; a
mistake raises :class:`~tamerbench.base.errors.UserError` whose one-line message names the
file, the key path and what is allowed. Validation never builds every run: a study holds
one RunSpec per condition and counts replicates.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import itertools
import math
import os
import re
import tomllib
import typing
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

from tamerbench import spec as specs
from tamerbench.base.errors import UserError
from tamerbench.base.ranges import INT64_MAX, INT64_MIN, Range
from tamerbench.spec import ParamError, RunSpec, TrainerParams, max_env_steps, param, resolve
from tamerbench.trainers import population as pop

MAX_RUNS_PER_CONDITION = 10_000_000
MAX_CONDITIONS = 100_000
"""Most conditions of a study (the grid size)."""
MAX_RUNS = 100_000_000
"""Most runs of a study (conditions x runs)."""
MAX_NAME = 64
"""Longest study name (it is also a folder name)."""
NAME_RULE = (f"1-{MAX_NAME} characters: letters, digits, '_', '-', '.', starting with a "
             "letter or digit")
NAME_RE = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_.-]{{0,{MAX_NAME - 1}}}")
MAX_WEIGHT_BYTES_PER_NUMBER = 64
"""A fixed Ĥ weight file may hold at most this many bytes per expected weight (+ 64 KiB)."""
STEPS_PER_SECOND = {"mountain_car": 1_100_000, "cart_pole": 118_000}
"""Measured engine speed on one core with Knox's grids (docs/engine.md, SARSA rows)."""
COST_WARNING_SECONDS = 3600.0
"""``validate`` warns when the cost bound exceeds this many seconds on one core."""
POPULATION = "trainer.population"
"""The key of a trainer population (docs/trainers.md): parameters drawn per replicate."""
CHECKED_DRAWS = 10_000
"""``validate`` checks the cross-field rules of the first this many draws of a population."""


@dataclass(frozen=True)
class Header:
    """The ``[study]`` table; its fields are the study's schema (as the RunSpec's are)."""

    name: str = param(None, "Study name, also the results folder name (" + NAME_RULE + ").",
                      default="")
    description: str = param(None, "Free text.", default="")
    seed: int = param(specs.SEED, "Root seed shared by every run.", default=0)
    runs: int = param(Range(1, MAX_RUNS_PER_CONDITION), "Replicates per condition.", default=1)
    episodes: int = param(Range(1, specs.MAX_EPISODES), "Counted episodes per run.",
                          default=1)


HEADER_REQUIRED = ("name", "seed", "runs", "episodes")
"""``[study]`` keys without which a study is refused (``description`` may be left out)."""


@dataclass(frozen=True)
class Study(Header):
    """A validated study file: its header, text, and one resolved RunSpec per condition.

    Attributes:
        text: The study file's text, as read.
        hash: SHA-256 hex digest of ``text``.
        condition_specs: One resolved RunSpec (replicate 0) per condition, in file order;
            a condition with a trainer population holds its trainer before the draw.
        path: The study file.
        populations: Per condition, its trainer population or ``None``.
    """

    text: str = ""
    hash: str = ""
    condition_specs: tuple[RunSpec, ...] = ()
    path: Path | None = None
    populations: tuple[_Drawn | None, ...] = ()

    @property
    def conditions(self) -> tuple[str, ...]:
        """Condition labels in file order."""
        return tuple(s.condition for s in self.condition_specs)

    @property
    def n_runs(self) -> int:
        """Number of runs: conditions x replicates."""
        return len(self.condition_specs) * self.runs

    def _with_draws(self) -> Iterator[tuple[RunSpec, _Drawn | None]]:
        """Each condition's spec with its trainer population (``None``: none)."""
        return zip(self.condition_specs, self.populations or
                   (None,) * len(self.condition_specs), strict=True)

    def iter_specs(self) -> Iterator[RunSpec]:
        """Every run's RunSpec, condition by condition, replicates 0..runs-1 in each."""
        for s, drawn in self._with_draws():
            for r in range(self.runs):
                yield _replicate(s, drawn, r)

    def run_spec(self, condition: str, replicate: int) -> RunSpec:
        """The RunSpec of one run: ``condition``'s replicate ``replicate``, its trainer drawn.

        ``dataclasses.replace(condition_spec, replicate=r)`` is not that run when the
        condition has a trainer population (it keeps the trainer before the draw).
        Raises ``KeyError`` for an unknown condition, ``ValueError`` for a replicate
        outside ``0..runs-1``.
        """
        if not 0 <= replicate < self.runs:
            raise ValueError(f"replicate {replicate} outside 0..{self.runs - 1} of {self.name}")
        for s, d in self._with_draws():
            if s.condition == condition:
                return _replicate(s, d, replicate)
        raise KeyError(f"no condition {condition!r} in {self.name}")

    @functools.cached_property
    def specs(self) -> tuple[RunSpec, ...]:
        """Every run's RunSpec (built on first use; see :meth:`iter_specs`)."""
        return tuple(self.iter_specs())

    @property
    def max_env_steps(self) -> int:
        """Upper bound on the environment steps of all runs (see :func:`max_env_steps`)."""
        return sum(max_env_steps(s) for s in self.condition_specs) * self.runs


class _Drawn(NamedTuple):
    """A condition's trainer population: the trainer as the study set it, and the draws."""

    trainer: TrainerParams
    population: pop.Population
    where: str


def _replicate(spec: RunSpec, drawn: _Drawn | None, r: int) -> RunSpec:
    """Replicate ``r`` of a condition: its population's draw becomes concrete trainer fields."""
    if drawn is None:
        return replace(spec, replicate=r)
    values = pop.draw(drawn.population, spec.seed, r)
    trainer = replace(drawn.trainer, **values).resolved()
    return replace(spec, replicate=r, trainer=replace(trainer, log=spec.trainer.log))


class _Invalid(Exception):
    """A mistake at a key path; :func:`load_study` prefixes the file name."""

    def __init__(self, where: str, message: str) -> None:
        super().__init__(f"{where}: {message}")


class _Setting(NamedTuple):
    """A validated value, the key path it came from, and its name (named values)."""

    value: Any
    where: str
    name: str | None = None


Settings = dict[str, _Setting]


# --- schema ------------------------------------------------------------------------------------

NESTED: dict[str, type] = specs.TABLES
"""Nested parameter tables of a RunSpec: field name -> dataclass."""

RESERVED: dict[str, str] = {
    "episodes": "[study] episodes",
    "seed": "[study] seed",
    "replicate": "[study] runs (replicates 0..runs-1)",
    "study": "[study] name",
    "condition": "the grid axes or a condition's label",
}
"""RunSpec fields that a study sets itself; they may not appear in defaults/grid/conditions."""

SECTIONS = ("study", "defaults", "grid", "cross", "conditions")
LINKED = "linked"
"""The key of a grid (or of ``[cross]``) that holds groups of axes varying together."""
TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
              dict: "a table"}


class Key(NamedTuple):
    """One settable parameter of a study file, as declared in :mod:`tamerbench.spec`.

    Attributes:
        path: Dotted field path, e.g. ``"sarsa.alpha"``.
        type: Python type of the value: bool, int, float or str.
        default: The dataclass default (``None``: from the task, variant or preset).
        doc: The field's one-line meaning.
        choices: Allowed strings, or ``None``.
        range: Allowed interval of a number, or ``None``.
        source: Where the default comes from: dataclass, task, variant or preset.
        defaults: The task's or variant's values (source task or variant), else ``None``.
    """

    path: str
    type: type
    default: Any
    doc: str
    choices: tuple[str, ...] | None
    range: Range | None
    source: str = "dataclass"
    defaults: dict[Any, Any] | None = None


def _scalar_type(hint: Any) -> type:
    """``float | None`` -> ``float``."""
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return args[0]


def _keys_of(cls: type, prefix: str, skip: tuple[str, ...] = ()) -> Iterator[Key]:
    """The keys declared by one dataclass, paths prefixed by ``prefix``."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or "doc" not in f.metadata:
            continue
        allowed, meta = f.metadata["allowed"], f.metadata
        yield Key(prefix + f.name, _scalar_type(hints[f.name]), f.default, meta["doc"],
                  None if allowed is None or isinstance(allowed, Range) else allowed,
                  allowed if isinstance(allowed, Range) else None,
                  meta["source"], meta.get("task") or meta.get("variant"))


def schema() -> dict[str, Key]:
    """Every key a study may set in defaults, grids and conditions, by dotted path."""
    keys = {k.path: k for k in _keys_of(RunSpec, "", tuple(RESERVED))}
    for name, cls in NESTED.items():
        keys.update((k.path, k) for k in _keys_of(cls, name + "."))
    return keys


def header_schema() -> dict[str, Key]:
    """The keys of ``[study]``, by dotted path (``study.name``, ...)."""
    return {k.path: k for k in _keys_of(Header, "study.")}


def _default_text(k: Key) -> str:
    """The default column of the key table."""
    if k.source == "dataclass":
        return "" if k.default is None else _fmt(k.default)
    if k.source == "preset":
        return "preset"
    values = ", ".join(f"{'/'.join(w) if isinstance(w, tuple) else w} {_fmt(v)}"
                       for w, v in (k.defaults or {}).items())
    return f"{k.source}: {values}"


def key_table() -> str:
    """Markdown table of every key of a study file (the reference table of docs/studies.md)."""
    rows = ["| key | type | default | allowed | meaning |", "| --- | --- | --- | --- | --- |"]
    keys = header_schema() | schema() | {POPULATION: POPULATION_KEY}
    for k in keys.values():
        default = "required" if k.path.split(".")[-1] in HEADER_REQUIRED and \
            k.path.startswith("study.") else _default_text(k)
        allowed = ", ".join(k.choices) if k.choices else k.range.describe() if k.range else ""
        typ = "table" if k.type is dict else k.type.__name__
        rows.append(f"| `{k.path}` | {typ} | {default} | {allowed} | {k.doc} |")
    return "\n".join(rows)


# --- values ------------------------------------------------------------------------------------

def _fmt(value: Any) -> str:
    """TOML-like rendering of a scalar for labels and messages."""
    if isinstance(value, bool):
        return str(value).lower()
    return repr(value) if isinstance(value, float) else str(value)


def _show(value: Any) -> str:
    """A value as quoted in messages: strings in quotes, the rest as in TOML."""
    return repr(value) if isinstance(value, str) else _fmt(value)


def _toml_type(value: Any) -> str:
    names = {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
             dict: "table"}
    return next((n for t, n in names.items() if isinstance(value, t)), type(value).__name__)


def _check_type(value: Any, typ: type, where: str) -> Any:
    """``value`` converted to ``typ`` (ints are accepted as floats; bools are not ints)."""
    ok = isinstance(value, typ) and not (typ is int and isinstance(value, bool))
    if typ is float and isinstance(value, int) and not isinstance(value, bool):
        value, ok = float(value), True
    if not ok:
        raise _Invalid(where, f"expected {TYPE_NAMES.get(typ, typ.__name__)}, "
                              f"got {_toml_type(value)} {_show(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise _Invalid(where, f"expected a finite number, got {_fmt(value)}")
    if typ is int and not INT64_MIN <= value <= INT64_MAX:
        raise _Invalid(where, f"{value} does not fit a 64-bit integer; allowed: "
                              f"[{INT64_MIN}, {INT64_MAX}]")
    return value


def _check_value(key: Key, value: Any, where: str) -> Any:
    """``value`` validated against the key's type, choices and range."""
    value = _check_type(value, key.type, where)
    if key is POPULATION_KEY:
        try:
            return pop.parse_population(value, where)
        except pop.PopulationError as exc:
            raise _Invalid(exc.where, str(exc).removeprefix(f"{exc.where}: ")) from None
    if key.choices is not None and value not in key.choices:
        raise _Invalid(where, f"unknown value {value!r}; allowed: {', '.join(key.choices)}")
    if key.range is not None and value not in key.range:
        raise _Invalid(where, f"{_fmt(value)} is out of range; allowed: {key.range.describe()}")
    return value


POPULATION_KEY = Key(POPULATION, dict, None, "Trainer parameters drawn per replicate: "
                     "{param = {dist = ...}, ...} (see Trainer populations).", None, None)


def _lookup(path: str, where: str, keys: dict[str, Key]) -> Key:
    """The schema key at ``path``, or an error listing the allowed keys at that level."""
    if path in keys:
        return keys[path]
    if path == POPULATION:
        return POPULATION_KEY
    if path in RESERVED:
        raise _Invalid(where, f"cannot be set here; it comes from {RESERVED[path]}")
    if path in NESTED:
        raise _Invalid(where, f"{path} is a table of parameters, not a value")
    prefix, _, leaf = path.rpartition(".")
    if prefix and prefix not in NESTED:
        raise _Invalid(where, f"unknown table {prefix!r}; allowed tables: {', '.join(NESTED)}")
    level = [k.split(".")[-1] for k in keys if k.rpartition(".")[0] == prefix]
    level += [] if prefix else list(NESTED)
    close = difflib.get_close_matches(leaf, level, 1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    scope = f" in {prefix}" if prefix else ""
    raise _Invalid(where, f"unknown key{hint}; allowed{scope}: {', '.join(level)}")


def _flatten(table: dict[str, Any], where: str, prefix: str = "") -> Iterator[tuple[str, str, Any]]:
    """Yield ``(field path, key path, value)`` for every leaf of a table of run fields.

    Nested tables (``[defaults.sarsa]``, ``sarsa.alpha = ...``) and quoted dotted keys
    (``"sarsa.alpha" = ...``) both give the field path ``sarsa.alpha``.
    """
    for name, value in table.items():
        path, at = prefix + name, f"{where}.{name}"
        if path in NESTED and isinstance(value, dict):
            yield from _flatten(value, at, path + ".")
        else:
            yield path, at, value


def _settings(table: Any, where: str, keys: dict[str, Key], skip: tuple[str, ...] = ()) -> Settings:
    """Validate a table of scalar overrides (``[defaults]`` or one condition)."""
    if not isinstance(table, dict):
        raise _Invalid(where, f"expected a table, got {_toml_type(table)}")
    out: Settings = {}
    for path, at, value in _flatten({k: v for k, v in table.items() if k not in skip}, where):
        _once(path, at, out)
        out[path] = _Setting(_check_value(_lookup(path, at, keys), value, at), at)
    return out


def _once(path: str, at: str, seen: dict[str, Any]) -> None:
    """A field may be given once per table, however its key is spelled."""
    if path in seen:
        raise _Invalid(at, f"{path} is given twice, e.g. as a quoted \"{path}\" key and in a "
                           "nested table; give it once")


# --- sections ----------------------------------------------------------------------------------

def _header(doc: dict[str, Any]) -> Header:
    """Validate the ``[study]`` section."""
    keys = header_schema()
    table = doc.get("study")
    if not isinstance(table, dict):
        raise _Invalid("study", f"missing [study] table ({', '.join(k[6:] for k in keys)})")
    for name in table:
        if f"study.{name}" not in keys:
            raise _Invalid(f"study.{name}", f"unknown key; allowed: "
                                            f"{', '.join(k[6:] for k in keys)}")
    values = {}
    for path, key in keys.items():
        name = path[6:]
        if name in table:
            values[name] = _check_value(key, table[name], path)
        elif name in HEADER_REQUIRED:
            raise _Invalid(path, f"missing; [study] needs {TYPE_NAMES[key.type]} {name}")
    if not NAME_RE.fullmatch(values["name"]):
        raise _Invalid("study.name", f"{values['name']!r} is not a valid study name; allowed: "
                                     f"{NAME_RULE}")
    return Header(**values)


Axis = list[tuple[tuple[str, _Setting], ...]]
"""One axis: its values, each one or more (field path, setting) pairs (linked axes)."""


def _axis_values(path: str, at: str, values: Any, key: Key) -> list[_Setting]:
    """The validated values of one axis: a non-empty list, or a table of named values."""
    if key is POPULATION_KEY and not (isinstance(values, dict) and values and
                                      all(isinstance(v, dict) for v in values.values())):
        raise _Invalid(at, "a grid axis of trainer populations must be a table of named "
                           "populations, e.g. {low = {mistake = {...}}, high = {...}}")
    if isinstance(values, dict) and values:
        out = [_Setting(_check_value(key, v, f"{at}.{n}"), f"{at}.{n}", n)
               for n, v in values.items()]
    elif isinstance(values, list) and values:
        out = [_Setting(_check_value(key, v, f"{at}[{i}]"), f"{at}[{i}]")
               for i, v in enumerate(values)]
    else:
        raise _Invalid(at, f"a grid axis must be a non-empty list of values "
                           f"({TYPE_NAMES[key.type]} each) or a table of named values, got "
                           f"{_toml_type(values)} {_fmt(values)}")
    _no_repeats(out)
    return out


def _axes(table: Any, where: str, keys: dict[str, Key]) -> list[Axis]:
    """Validate one grid table: its axes in file order, linked groups as one axis each."""
    if not isinstance(table, dict):
        raise _Invalid(where, f"expected a table of axes, got {_toml_type(table)}")
    axes: list[Axis] = []
    seen: dict[str, Any] = {}
    for path, at, values in _flatten({k: v for k, v in table.items() if k != LINKED}, where):
        _once(path, at, seen)
        seen[path] = at
        axes.append([((path, s),) for s in _axis_values(path, at, values, _lookup(path, at, keys))])
    groups = table.get(LINKED, [])
    groups = [groups] if isinstance(groups, dict) else groups
    if not isinstance(groups, list):
        raise _Invalid(f"{where}.{LINKED}", "expected tables of axes that vary together")
    for i, group in enumerate(groups):
        axes.append(_linked(group, f"{where}.{LINKED}[{i}]", keys, seen))
    return axes


def _linked(group: Any, where: str, keys: dict[str, Key], seen: dict[str, Any]) -> Axis:
    """Axes of equal length that vary together: value i of each goes with value i of the rest."""
    if not isinstance(group, dict) or not group:
        raise _Invalid(where, "expected a table of axes of equal length that vary together")
    columns: list[tuple[str, list[_Setting]]] = []
    for path, at, values in _flatten(group, where):
        _once(path, at, seen)
        seen[path] = at
        columns.append((path, _axis_values(path, at, values, _lookup(path, at, keys))))
    lengths = {len(v) for _, v in columns}
    if len(lengths) > 1:
        sizes = ", ".join(f"{p} {len(v)}" for p, v in columns)
        raise _Invalid(where, f"linked axes must have the same number of values, got {sizes}")
    return [tuple((p, v[i]) for p, v in columns) for i in range(lengths.pop())]


def _no_repeats(settings: list[_Setting]) -> None:
    """A grid axis may not list a value twice."""
    seen: dict[Any, str] = {}
    for s in settings:
        marker = (type(s.value), s.value)
        if marker in seen:
            raise _Invalid(s.where, f"duplicate value {_fmt(s.value)} (also {seen[marker]})")
        seen[marker] = s.where


def _grids(doc: dict[str, Any], keys: dict[str, Key]) -> list[list[Axis]]:
    """Validate ``[grid]`` (one table) or ``[[grid]]`` (several): the axes of each grid."""
    grids = doc.get("grid", [])
    if isinstance(grids, dict):
        return [_axes(grids, "grid", keys)] if grids else []
    if not isinstance(grids, list):
        raise _Invalid("grid", f"expected a table of axes or [[grid]] tables, got "
                               f"{_toml_type(grids)}")
    return [_axes(g, f"grid[{i}]", keys) for i, g in enumerate(grids)]


def _explicit(doc: dict[str, Any], keys: dict[str, Key]) -> list[tuple[str | None, Settings]]:
    """Validate ``[[conditions]]``: one ``(label or None, overrides)`` per entry."""
    entries = doc.get("conditions", [])
    if not isinstance(entries, list):
        raise _Invalid("conditions", "expected an array of tables; write [[conditions]]")
    out = []
    for i, entry in enumerate(entries):
        where = f"conditions[{i}]"
        over = _settings(entry, where, keys, skip=("label",))
        label = entry.get("label")
        if label is not None and (not isinstance(label, str) or not label.strip()):
            raise _Invalid(f"{where}.label", f"expected a non-empty string, got {_show(label)}")
        out.append((label, over))
    return out


# --- expansion ---------------------------------------------------------------------------------

class _Condition(NamedTuple):
    label: str
    settings: Settings
    origin: str


def _label(settings: Settings, varied: Settings) -> str:
    """Readable label: the technique, then a named value's name or ``key=value`` per axis."""
    technique = settings["technique"].value if "technique" in settings else RunSpec.technique
    parts = [s.name or f"{p}={_fmt(s.value)}" for p, s in varied.items() if p != "technique"]
    return " ".join([technique, *parts])


def _size(axes: list[Axis]) -> int:
    return math.prod(len(a) for a in axes)


def _crossed(grids: list[list[Axis]], cross: list[Axis]) -> int:
    """Number of grid conditions, refused beyond :data:`MAX_CONDITIONS` before building any."""
    n = sum(_size(g) for g in grids) * _size(cross)
    if n > MAX_CONDITIONS:
        raise _Invalid("grid", f"the grids give {n:,} conditions; the limit is "
                               f"{MAX_CONDITIONS:,}")
    return n


def _combos(axes: list[Axis]) -> Iterator[tuple[Settings, str]]:
    """Every combination of a list of axes: the settings it sets and where they came from."""
    for combo in itertools.product(*axes):
        over = {path: s for value in combo for path, s in value}
        yield over, ", ".join(s.where for s in over.values())


def _conditions(doc: dict[str, Any], keys: dict[str, Key]) -> list[_Condition]:
    """Explicit conditions and grid conditions over the defaults, in file order.

    Grid conditions: for every combination of the ``[cross]`` axes, every grid in file
    order, every combination of its axes. A study with neither has one condition.
    """
    base = _settings(doc.get("defaults", {}), "defaults", keys)
    grids = _grids(doc, keys)
    cross = _axes(doc.get("cross", {}), "cross", keys) if "cross" in doc else []
    if cross and not grids:
        raise _Invalid("cross", "[cross] axes are crossed with the grids; add a [[grid]]")
    _crossed(grids, cross)
    explicit = [_Condition(label or _label(base | over, over), base | over, f"conditions[{i}]")
                for i, (label, over) in enumerate(_explicit(doc, keys))]
    gridded = []
    for shared, shared_at in _combos(cross):
        for axes in grids:
            for over, at in _combos(axes):
                if clash := set(shared) & set(over):
                    raise _Invalid(next(iter(over.values())).where,
                                   f"{', '.join(sorted(clash))} is both a [cross] and a grid "
                                   "axis; give it in one of them")
                varied = shared | over
                origin = "grid " + ", ".join(filter(None, (shared_at, at)))
                gridded.append(_Condition(_label(base | varied, varied), base | varied, origin))
    sections = [s for s in doc if s in ("grid", "conditions")]
    parts = {"grid": gridded, "conditions": explicit}
    out = [c for s in sections for c in parts[s]]
    return out or [_Condition(_label(base, {}), base, "defaults")]


def _build(cond: _Condition, head: Header) -> RunSpec:
    """The resolved RunSpec (replicate 0) of one condition."""
    top = {p: s.value for p, s in cond.settings.items() if "." not in p}
    nested: dict[str, dict[str, Any]] = {name: {} for name in NESTED}
    for path, s in cond.settings.items():
        if "." in path and path != POPULATION:
            table, leaf = path.split(".", 1)
            nested[table][leaf] = s.value
    parts = {name: NESTED[name](**kw) for name, kw in nested.items()}
    return resolve(RunSpec(**top, **parts, study=head.name, condition=cond.label, seed=head.seed,
                           episodes=head.episodes))


def _where(cond: _Condition, path: str) -> str:
    """Key path of a setting, or where its default applies, with the condition label."""
    s = cond.settings.get(path)
    if s is None and path.startswith("trainer.") and "trainer.preset" in cond.settings:
        s = cond.settings["trainer.preset"]
        return f"{s.where} ({path} of the preset) [condition {cond.label!r}]"
    return f"{s.where if s else path + ' (default)'} [condition {cond.label!r}]"


def _check_run(spec: RunSpec, cond: _Condition, base: Path) -> RunSpec:
    """Cross-field checks of one resolved spec; resolves and checks its files."""
    try:
        spec.check()
    except ParamError as exc:
        raise _Invalid(_where(cond, exc.key), exc.message) from None
    if spec.hhat.kind == "fixed" and specs.uses_hhat(spec):
        path = _file(spec.hhat.path, _where(cond, "hhat.path"), base, "weight file")
        _check_weights(path, spec, _where(cond, "hhat.path"))
        spec = replace(spec, hhat=replace(spec.hhat, path=path))
    if spec.trainer.preset == "replay":
        path = _file(spec.trainer.log, _where(cond, "trainer.log"), base, "replay log")
        _check_log(path, _where(cond, "trainer.log"))
        spec = replace(spec, trainer=replace(spec.trainer, log=path))
    return spec


def _file(name: str, where: str, base: Path, what: str) -> str:
    """Absolute path of a file named in a study (relative to its folder), which must exist."""
    path = (base / name).resolve()
    if not path.is_file():
        raise _Invalid(where, f"{what} {str(path)!r} does not exist")
    return str(path)


@functools.lru_cache(maxsize=64)
def _weights_ok(path: str, mtime_ns: int, expected: int) -> str | None:
    """Why a weight file is unusable (``None``: it is fine); checked once per file version."""
    from tamerbench.engine.hhat import load_weights

    limit = MAX_WEIGHT_BYTES_PER_NUMBER * expected + 65536
    try:
        load_weights(path, expected, max_bytes=limit)
    except ValueError as exc:
        return str(exc)
    return None


def _check_weights(path: str, spec: RunSpec, where: str) -> None:
    """A fixed Ĥ's weight file: bounded size, a flat JSON array of the grid's length."""
    from tamerbench.engine.features import make_rbf
    from tamerbench.tasks import task_info

    info = task_info(spec.task)
    block = make_rbf(info.low, info.high, spec.hhat.rbf_per_dim, spec.hhat.rel_width).block
    why = _weights_ok(path, os.stat(path).st_mtime_ns, info.n_actions * block)
    if why:
        raise _Invalid(where, why)


@functools.lru_cache(maxsize=64)
def _log_ok(path: str, mtime_ns: int) -> str | None:
    """Why a replay log is unusable (``None``: it is fine); checked once per file version."""
    from tamerbench.trainers.replay import load_log

    try:
        load_log(path)
    except (ValueError, OSError, RecursionError) as exc:
        return " ".join(str(exc).split())
    return None


def _check_log(path: str, where: str) -> None:
    """A replay log parses (format of ``tamerbench.trainers.replay``)."""
    why = _log_ok(path, os.stat(path).st_mtime_ns)
    if why:
        raise _Invalid(where, why if path in why else f"{path}: {why}")


def _drawn(spec: RunSpec, cond: _Condition, head: Header) -> _Drawn | None:
    """A condition's population, with the rules of its first draws checked."""
    setting = cond.settings.get(POPULATION)
    if setting is None:
        return None
    table = {p.split(".", 1)[1]: s.value for p, s in cond.settings.items()
             if p.startswith("trainer.") and p != POPULATION}
    if both := sorted(set(table) & set(setting.value.names()) - {"preset"}):
        raise _Invalid(setting.where, f"trainer.{both[0]} is both set and drawn "
                                      f"[condition {cond.label!r}]; give it once")
    drawn = _Drawn(TrainerParams(**table), setting.value, setting.where)
    if spec.trainer.preset == "none" and "preset" not in setting.value.names():
        raise _Invalid(_where(cond, "trainer.preset"), "a trainer population needs a trainer "
                                                        "preset (or draws trainer.preset)")
    for r in range(min(head.runs, CHECKED_DRAWS)):
        try:
            _replicate(spec, drawn, r).check()
        except ParamError as exc:
            raise _Invalid(f"{setting.where} [condition {cond.label!r}, replicate {r}]",
                           f"the draw breaks a rule: {exc}") from None
    return drawn


def _unique(runs: list[tuple[RunSpec, _Condition]], drawn: tuple[_Drawn | None, ...]) -> None:
    """No two conditions may share a label or all their parameters (and population)."""
    labels: dict[str, str] = {}
    params: dict[tuple[str, Any], str] = {}
    for (spec, cond), d in zip(runs, drawn, strict=True):
        if cond.label in labels:
            raise _Invalid(cond.origin, f"condition label {cond.label!r} is also used by "
                                        f"{labels[cond.label]}; labels must be distinct")
        same = (replace(spec, condition="").run_id, d and d.population)
        if same in params:
            raise _Invalid(cond.origin, f"same run parameters as {params[same]} (run_id "
                                        f"{spec.run_id}); remove one of them")
        labels[cond.label], params[same] = cond.origin, f"{cond.origin} ({cond.label!r})"


def _total(head: Header, n_conditions: int) -> None:
    """Refuse studies of more than :data:`MAX_RUNS` runs."""
    n = head.runs * n_conditions
    if n > MAX_RUNS:
        raise _Invalid("study.runs", f"{n_conditions:,} conditions x {head.runs:,} runs = "
                                     f"{n:,} runs; the limit is {MAX_RUNS:,}")


def parse_study(text: str, base: Path, file: str = "<study>") -> Study:
    """Validate and expand a study file's text; relative paths resolve against ``base``.

    Raises:
        UserError: ``"<file>: <key path>: <what is wrong; what is allowed>"``.
    """
    try:
        doc = tomllib.loads(text)
        for section in doc:
            if section not in SECTIONS:
                raise _Invalid(section, f"unknown section; allowed: {', '.join(SECTIONS)}")
        head, keys = _header(doc), schema()
        conditions = _conditions(doc, keys)
        _total(head, len(conditions))
        runs = [(_check_run(_build(c, head), c, base), c) for c in conditions]
        drawn = tuple(_drawn(s, c, head) for s, c in runs)
        _unique(runs, drawn)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{file}: not valid TOML: {exc}") from None
    except _Invalid as exc:
        raise UserError(f"{file}: {exc}") from None
    digest = hashlib.sha256(text.encode()).hexdigest()
    return Study(**dataclasses.asdict(head), text=text, hash=digest,
                 condition_specs=tuple(s for s, _ in runs), populations=drawn)


def load_study(path: str | Path) -> Study:
    """Read, validate and expand a study file (see :func:`parse_study`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read study file: {exc}") from None
    return replace(parse_study(text, path.resolve().parent, str(path)), path=path)


# --- command line ------------------------------------------------------------------------------

def cost_seconds(study: Study) -> float:
    """Upper bound on the study's compute on one core at :data:`STEPS_PER_SECOND`."""
    return sum(max_env_steps(s) * study.runs / STEPS_PER_SECOND[s.task]
               for s in study.condition_specs)


def describe(study: Study) -> str:
    """The text ``tamerbench validate`` prints: conditions, runs and estimated steps."""
    title = f"study {study.name}" + (f": {study.description}" if study.description else "")
    lines = [title,
             f"file {study.path} (sha256 {study.hash[:12]})",
             f"seed {study.seed}, {study.runs} runs per condition, "
             f"{study.episodes} episodes per run",
             f"{len(study.conditions)} conditions:"]
    for s in study.condition_specs:
        steps = max_env_steps(s) * study.runs
        lines.append(f"  {s.condition:<48} {study.runs:>4} runs  <= {steps:>14,} steps")
    lines.append(f"total: {study.n_runs} runs, at most {study.max_env_steps:,} env steps "
                 "(episodes x step cap: an upper bound; most episodes end earlier)")
    lines += _population_lines(study)
    cost = cost_seconds(study)
    if cost > COST_WARNING_SECONDS:
        lines.append(f"warning: up to {cost / 3600:,.1f} core-hours at the measured engine "
                     f"speed (mountain car {STEPS_PER_SECOND['mountain_car']:,} steps/s, cart "
                     f"pole {STEPS_PER_SECOND['cart_pole']:,} steps/s on one core)")
    return "\n".join(lines)


def _population_lines(study: Study) -> list[str]:
    """Each distinct trainer population and the conditions that draw from it."""
    groups: dict[pop.Population, list[str]] = {}
    for s, drawn in zip(study.condition_specs, study.populations, strict=True):
        if drawn is not None:
            groups.setdefault(drawn.population, []).append(s.condition)
    lines = []
    for population, labels in groups.items():
        more = ", ..." if len(labels) > 3 else ""
        which = "every condition" if len(labels) == len(study.conditions) else \
            f"{len(labels)} conditions ({', '.join(labels[:3])}{more})"
        lines.append(f"trainer population of {which}; replicate r of each meets the same trainer:")
        lines += [f"  {line}" for line in pop.describe(population)]
    return lines
