"""Study files: schema, validation and expansion into RunSpecs.

A study file (TOML) is the whole specification of an experiment (docs/studies.md):

- ``[study]``: ``name, description, seed, runs, episodes``;
- ``[defaults]``: run fields shared by every condition (nested tables ``sarsa``, ``hhat``,
  ``credit``, ``trainer``, ``eligibility``);
- ``[grid]``: axes as lists; their cartesian product gives one condition per combination;
- ``[[conditions]]``: explicit extra conditions, each a table of overrides of ``[defaults]``
  and an optional ``label``.

The schema is the :class:`tamerbench.spec.RunSpec` dataclass itself: the settable keys,
their types and defaults come from its fields (and those of its nested parameter
dataclasses); :data:`CHOICES` and :data:`RANGES` add the allowed values. Every key is
checked before anything runs; a mistake raises :class:`~tamerbench.errors.UserError`
whose one-line message names the file, the key path and what is allowed.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import inspect
import itertools
import math
import re
import tomllib
import typing
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

from tamerbench import spec as specs
from tamerbench.errors import UserError
from tamerbench.ranges import Range
from tamerbench.spec import RunSpec, resolve

UNIT = Range(0, 1)
NON_NEGATIVE = Range(0)
POSITIVE = Range(0, lo_open=True)
RBF_COUNT = Range(2)

#: Allowed values of the string fields (keyed by dotted field path). A field may also
#: declare ``dataclasses.field(metadata={"choices": (...)})``; ``trainer.preset`` is read
#: from :data:`tamerbench.trainers.PRESET_NAMES` at validation time.
CHOICES: dict[str, tuple[str, ...]] = {
    "task": specs.TASKS,
    "variant": specs.VARIANTS,
    "technique": specs.TECHNIQUES,
    "mode": specs.MODES,
    "sarsa.traces": ("replacing", "accumulating"),
    "hhat.kind": ("linear", "knn", "fixed"),
    "credit.density": ("uniform", "gamma"),
}

#: Allowed intervals of numeric fields. A field may also declare
#: ``dataclasses.field(metadata={"range": Range(...)})``. Unlisted numbers are unbounded.
RANGES: dict[str, Range] = {
    "max_steps": Range(1),
    "beta": NON_NEGATIVE,
    "beta_decay": UNIT,
    "cs": NON_NEGATIVE,
    "train_start": Range(1),
    "train_episodes": NON_NEGATIVE,
    "sarsa.alpha": POSITIVE,
    "sarsa.lam": UNIT,
    "sarsa.gamma": UNIT,
    "sarsa.epsilon": UNIT,
    "sarsa.epsilon_decay": UNIT,
    "sarsa.rbf_per_dim": RBF_COUNT,
    "sarsa.rel_width": POSITIVE,
    "sarsa.cutoff": Range(0, 1, hi_open=True),
    "hhat.lr": NON_NEGATIVE,
    "hhat.rbf_per_dim": RBF_COUNT,
    "hhat.rel_width": POSITIVE,
    "credit.step_seconds": POSITIVE,
    "credit.lo": NON_NEGATIVE,
    "credit.hi": POSITIVE,
    "credit.shape": POSITIVE,
    "credit.scale": POSITIVE,
    "eligibility.a": NON_NEGATIVE,
    "eligibility.step_decay": UNIT,
    "eligibility.episode_decay": UNIT,
    "eligibility.rbf_per_dim": RBF_COUNT,
    "eligibility.rel_width": POSITIVE,
}

#: RunSpec fields that a study sets itself; they may not appear in defaults/grid/conditions.
RESERVED: dict[str, str] = {
    "episodes": "[study] episodes",
    "seed": "[study] seed",
    "replicate": "[study] runs (replicates 0..runs-1)",
    "study": "[study] name",
    "condition": "the grid axes or a condition's label",
}

#: Nested parameter tables of a RunSpec: field name -> dataclass.
NESTED: dict[str, type] = {
    f.name: t for f in dataclasses.fields(RunSpec)
    if dataclasses.is_dataclass(t := typing.get_type_hints(RunSpec)[f.name])
}

SECTIONS = ("study", "defaults", "grid", "conditions")
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}


class Key(NamedTuple):
    """One settable run parameter of a study file.

    Attributes:
        path: Dotted field path, e.g. ``"sarsa.alpha"``.
        type: Python type of the value: bool, int, float or str.
        default: The dataclass default (``None``: the task's or variant's default).
        doc: The field's docstring entry.
        choices: Allowed strings, or ``None``.
        range: Allowed interval of a number, or ``None``.
    """

    path: str
    type: type
    default: Any
    doc: str
    choices: tuple[str, ...] | None
    range: Range | None


@dataclass(frozen=True)
class Study:
    """A validated, expanded study file.

    Attributes:
        name: Study name (also the results folder name).
        description: Free text.
        seed: Root seed shared by every run.
        runs: Replicates per condition.
        episodes: Counted episodes per run.
        text: The study file's text, as read.
        hash: SHA-256 hex digest of ``text``.
        specs: Resolved RunSpecs, condition by condition, replicates 0..runs-1 in each.
        path: The study file.
    """

    name: str
    description: str
    seed: int
    runs: int
    episodes: int
    text: str
    hash: str
    specs: tuple[RunSpec, ...]
    path: Path | None = None

    @property
    def conditions(self) -> tuple[str, ...]:
        """Condition labels in file order."""
        return tuple(dict.fromkeys(s.condition for s in self.specs))

    @property
    def max_env_steps(self) -> int:
        """Upper bound on the environment steps of all runs (see :func:`max_env_steps`)."""
        return sum(max_env_steps(s) for s in self.specs)


class _Invalid(Exception):
    """A mistake at a key path; :func:`load_study` prefixes the file name."""

    def __init__(self, where: str, message: str) -> None:
        super().__init__(f"{where}: {message}")


class _Setting(NamedTuple):
    """A validated value and the key path it came from."""

    value: Any
    where: str


Settings = dict[str, _Setting]


# --- schema ------------------------------------------------------------------------------------

def _attribute_docs(cls: type) -> dict[str, str]:
    """The entries of the Google-style ``Attributes:`` section of a class docstring."""
    docs: dict[str, str] = {}
    current, inside = None, False
    for line in (inspect.getdoc(cls) or "").splitlines():
        if line.strip() == "Attributes:":
            inside = True
        elif inside and (m := re.match(r"^ {4}(\w+): (.*)$", line)):
            current = m[1]
            docs[current] = m[2].strip()
        elif inside and current and line.startswith("        "):
            docs[current] += " " + line.strip()
    return docs


def _scalar_type(hint: Any) -> type:
    """``float | None`` -> ``float``."""
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return args[0]


def _preset_names() -> tuple[str, ...]:
    """Trainer presets, read when a study is validated (the registry grows)."""
    from tamerbench import trainers

    return tuple(trainers.PRESET_NAMES)


def _keys_of(cls: type, prefix: str) -> Iterator[Key]:
    """The settable keys of one dataclass, paths prefixed by ``prefix``."""
    hints, docs = typing.get_type_hints(cls), _attribute_docs(cls)
    for f in dataclasses.fields(cls):
        path = prefix + f.name
        if path in RESERVED or f.name in NESTED and not prefix:
            continue
        choices = _preset_names() if path == "trainer.preset" else CHOICES.get(path)
        yield Key(path, _scalar_type(hints[f.name]), f.default, docs.get(f.name, ""),
                  f.metadata.get("choices", choices), f.metadata.get("range", RANGES.get(path)))


def schema() -> dict[str, Key]:
    """Every key a study may set, by dotted path, derived from the RunSpec dataclasses."""
    keys = {k.path: k for k in _keys_of(RunSpec, "")}
    for name, cls in NESTED.items():
        keys.update((k.path, k) for k in _keys_of(cls, name + "."))
    return keys


def key_table() -> str:
    """Markdown table of every settable key (the reference table of docs/studies.md)."""
    rows = ["| key | type | default | allowed | meaning |", "| --- | --- | --- | --- | --- |"]
    for k in schema().values():
        default = "task default" if k.default is None else _fmt(k.default)
        allowed = ", ".join(k.choices) if k.choices else k.range.describe() if k.range else ""
        rows.append(f"| `{k.path}` | {k.type.__name__} | {default} | {allowed} | {k.doc} |")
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
    return value


def _check_value(key: Key, value: Any, where: str) -> Any:
    """``value`` validated against the key's type, choices and range."""
    value = _check_type(value, key.type, where)
    if key.choices is not None and value not in key.choices:
        raise _Invalid(where, f"unknown value {value!r}; allowed: {', '.join(key.choices)}")
    if key.range is not None and value not in key.range:
        raise _Invalid(where, f"{_fmt(value)} is out of range; allowed: {key.range.describe()}")
    return value


def _lookup(path: str, where: str, keys: dict[str, Key]) -> Key:
    """The schema key at ``path``, or an error listing the allowed keys at that level."""
    if path in keys:
        return keys[path]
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

class _Header(NamedTuple):
    name: str
    description: str
    seed: int
    runs: int
    episodes: int


HEADER_KEYS: dict[str, tuple[type, Range | None]] = {
    "name": (str, None), "description": (str, None), "seed": (int, Range(0, 2**63 - 1)),
    "runs": (int, Range(1)), "episodes": (int, Range(1)),
}


def _header(doc: dict[str, Any]) -> _Header:
    """Validate the ``[study]`` section."""
    table = doc.get("study")
    if not isinstance(table, dict):
        raise _Invalid("study", "missing [study] table (name, description, seed, runs, episodes)")
    for name in table:
        if name not in HEADER_KEYS:
            raise _Invalid(f"study.{name}", f"unknown key; allowed: {', '.join(HEADER_KEYS)}")
    values = {"description": ""}
    for name, (typ, rng) in HEADER_KEYS.items():
        if name not in table and name not in values:
            raise _Invalid(f"study.{name}", f"missing; [study] needs {TYPE_NAMES[typ]} {name}")
        if name in table:
            key = Key(f"study.{name}", typ, None, "", None, rng)
            values[name] = _check_value(key, table[name], f"study.{name}")
    if not NAME_RE.match(values["name"]):
        raise _Invalid("study.name", f"{values['name']!r} is not a folder name; allowed: "
                                     "letters, digits, '_', '-', '.', not starting with '.'")
    return _Header(**values)


def _grid(doc: dict[str, Any], keys: dict[str, Key]) -> list[tuple[str, list[_Setting]]]:
    """Validate ``[grid]``: one ``(field path, values)`` per axis, in file order."""
    table = doc.get("grid", {})
    if not isinstance(table, dict):
        raise _Invalid("grid", f"expected a table of axes, got {_toml_type(table)}")
    axes: dict[str, list[_Setting]] = {}
    for path, at, values in _flatten(table, "grid"):
        _once(path, at, axes)
        key = _lookup(path, at, keys)
        if not isinstance(values, list) or not values:
            raise _Invalid(at, f"a grid axis must be a non-empty list of values "
                               f"({TYPE_NAMES[key.type]} each), got {_toml_type(values)} "
                               f"{_fmt(values)}")
        settings = [_Setting(_check_value(key, v, f"{at}[{i}]"), f"{at}[{i}]")
                    for i, v in enumerate(values)]
        _no_repeats(settings)
        axes[path] = settings
    return list(axes.items())


def _no_repeats(settings: list[_Setting]) -> None:
    """A grid axis may not list a value twice."""
    seen: dict[Any, str] = {}
    for s in settings:
        marker = (type(s.value), s.value)
        if marker in seen:
            raise _Invalid(s.where, f"duplicate value {_fmt(s.value)} (also {seen[marker]})")
        seen[marker] = s.where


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
    """Readable label: the technique, then ``key=value`` for every varied key."""
    technique = settings["technique"].value if "technique" in settings else RunSpec.technique
    parts = [f"{p}={_fmt(s.value)}" for p, s in varied.items() if p != "technique"]
    return " ".join([technique, *parts])


def _conditions(doc: dict[str, Any], keys: dict[str, Key]) -> list[_Condition]:
    """Grid combinations over the defaults, then the explicit conditions over the defaults.

    A study with neither a grid nor explicit conditions has one condition: the defaults.
    """
    base = _settings(doc.get("defaults", {}), "defaults", keys)
    axes, out = _grid(doc, keys), []
    if axes:
        for combo in itertools.product(*(values for _, values in axes)):
            over = {path: s for (path, _), s in zip(axes, combo, strict=True)}
            origin = "grid " + ", ".join(s.where for s in combo)
            out.append(_Condition(_label(base | over, over), base | over, origin))
    for i, (label, over) in enumerate(_explicit(doc, keys)):
        out.append(_Condition(label or _label(base | over, over), base | over, f"conditions[{i}]"))
    return out or [_Condition(_label(base, {}), base, "defaults")]


def _build(cond: _Condition, head: _Header) -> RunSpec:
    """The resolved RunSpec (replicate 0) of one condition."""
    top = {p: s.value for p, s in cond.settings.items() if "." not in p}
    nested: dict[str, dict[str, Any]] = {name: {} for name in NESTED}
    for path, s in cond.settings.items():
        if "." in path:
            table, leaf = path.split(".", 1)
            nested[table][leaf] = s.value
    parts = {name: NESTED[name](**kw) for name, kw in nested.items()}
    return resolve(RunSpec(**top, **parts, study=head.name, condition=cond.label, seed=head.seed,
                           episodes=head.episodes))


def _where(cond: _Condition, path: str) -> str:
    """Key path of a setting, or where its default applies, with the condition label."""
    s = cond.settings.get(path)
    return f"{s.where if s else path + ' (default)'} [condition {cond.label!r}]"


def _check_run(spec: RunSpec, cond: _Condition, base: Path) -> RunSpec:
    """Cross-field checks of one resolved spec; resolves ``hhat.path`` against ``base``."""
    end = spec.train_start + spec.train_episodes - 1
    if spec.mode == "simultaneous" and end > spec.episodes:
        raise _Invalid(_where(cond, "train_start"),
                       f"training window {spec.train_start}..{end} "
                       f"(train_episodes {spec.train_episodes}) ends after the last episode "
                       f"{spec.episodes}; need train_start + train_episodes - 1 <= study.episodes")
    if spec.credit.density == "uniform" and spec.credit.lo >= spec.credit.hi:
        raise _Invalid(_where(cond, "credit.lo"),
                       f"uniform delay density needs lo < hi, got [{spec.credit.lo}, "
                       f"{spec.credit.hi}]")
    if spec.hhat.kind == "fixed" and spec.technique != "sarsa":  # SARSA-only has no Ĥ
        return replace(spec, hhat=replace(spec.hhat, path=_weights_path(spec, cond, base)))
    return spec


def _weights_path(spec: RunSpec, cond: _Condition, base: Path) -> str:
    """Absolute path of a fixed H-hat weight file, which must exist."""
    where = _where(cond, "hhat.path")
    if not spec.hhat.path:
        raise _Invalid(where, 'hhat.kind = "fixed" needs hhat.path, a weight file')
    path = (base / spec.hhat.path).resolve()
    if not path.is_file():
        raise _Invalid(where, f"weight file {str(path)!r} does not exist")
    return str(path)


def _unique(runs: list[tuple[RunSpec, _Condition]]) -> None:
    """No two conditions may share a label or all their parameters."""
    labels: dict[str, str] = {}
    params: dict[str, str] = {}
    for spec, cond in runs:
        if cond.label in labels:
            raise _Invalid(cond.origin, f"condition label {cond.label!r} is also used by "
                                        f"{labels[cond.label]}; labels must be distinct")
        same = replace(spec, condition="").run_id
        if same in params:
            raise _Invalid(cond.origin, f"same run parameters as {params[same]} (run_id "
                                        f"{spec.run_id}); remove one of them")
        labels[cond.label], params[same] = cond.origin, f"{cond.origin} ({cond.label!r})"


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
        runs = [(_check_run(_build(c, head), c, base), c) for c in conditions]
        _unique(runs)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{file}: not valid TOML: {exc}") from None
    except _Invalid as exc:
        raise UserError(f"{file}: {exc}") from None
    expanded = tuple(replace(s, replicate=r) for s, _ in runs for r in range(head.runs))
    digest = hashlib.sha256(text.encode()).hexdigest()
    return Study(*head, text=text, hash=digest, specs=expanded)


def load_study(path: str | Path) -> Study:
    """Read, validate and expand a study file (see :func:`parse_study`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read study file: {exc}") from None
    return replace(parse_study(text, path.resolve().parent, str(path)), path=path)


def max_env_steps(spec: RunSpec) -> int:
    """Upper bound on a run's environment steps: (episodes + phase-1 episodes) * step cap.

    Sequential runs of a technique that uses H-hat first train it for ``train_episodes``
    uncounted episodes. Episodes usually end before the cap, so this over-estimates.
    """
    spec = resolve(spec)
    phase1 = spec.train_episodes if spec.mode == "sequential" and spec.technique != "sarsa" else 0
    return (spec.episodes + phase1) * int(spec.max_steps or 0)


# --- command line ------------------------------------------------------------------------------

def describe(study: Study) -> str:
    """The text ``tamerbench validate`` prints: conditions, runs and estimated steps."""
    title = f"study {study.name}" + (f": {study.description}" if study.description else "")
    lines = [title,
             f"file {study.path} (sha256 {study.hash[:12]})",
             f"seed {study.seed}, {study.runs} runs per condition, "
             f"{study.episodes} episodes per run",
             f"{len(study.conditions)} conditions:"]
    for label in study.conditions:
        runs = [s for s in study.specs if s.condition == label]
        steps = sum(max_env_steps(s) for s in runs)
        lines.append(f"  {label:<48} {len(runs):>4} runs  <= {steps:>14,} steps")
    lines.append(f"total: {len(study.specs)} runs, at most {study.max_env_steps:,} env steps "
                 "(episodes x step cap: an upper bound; most episodes end earlier)")
    from tamerbench.report.power import detectable_effect  # statsmodels only when describing
    lines.append(f"detectable effect: {study.runs} runs per condition detect Cohen's d >= "
                 f"{detectable_effect(study.runs):.2f} (two-sided t-test, alpha 0.05, 80% power)")
    return "\n".join(lines)


def cli_validate(args: Any) -> int:
    """``tamerbench validate STUDY``: print the expanded study; write nothing."""
    print(describe(load_study(args.study)))
    return 0
