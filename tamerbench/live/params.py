"""The run parameters of a live session: one condition, validated as a study.

A session's parameters come from the same schema as a study's: a study file's ``[study]``
header (``name``, ``seed``, ``episodes``) and ``[defaults]`` (its ``[grid]`` and
``[[conditions]]`` are not used: a session is one run), then ``--set key=value``
overrides (``study.episodes=30``, ``technique=control_sharing``, ``sarsa.alpha=0.1`` ...).
The result is written out as a study text of one run and validated by
:func:`tamerbench.harness.study.parse_study`, so every key, type, range and cross-field rule is
checked exactly as ``tamerbench validate`` checks it.

The trainer is the person: the session text sets ``trainer.preset = "replay"`` and
``trainer.log`` to the session's own reward log (:data:`LOG_NAME`), which is what the
learner reads while the session runs (:mod:`tamerbench.live.learner`) and what makes the
saved text replay the session exactly.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tamerbench.base.errors import UserError
from tamerbench.harness.study import Study, parse_study
from tamerbench.spec import RunSpec

LOG_NAME = "reward-log.csv"
"""The session's reward log (time mode), next to its study text in the results folder."""
STUDY_NAME = "study.toml"
"""The session's study text in its results folder (replays the session when run)."""

HEADER = {"name": "live", "description": "a live training session", "seed": 0,
          "episodes": 20}
"""The ``[study]`` header when no study file is given."""
DEFAULTS: dict[str, Any] = {"task": "mountain_car", "technique": "action_biasing",
                            "mode": "simultaneous", "cs": 100.0, "train_start": 1,
                            "train_episodes": 16}
"""Run parameters when no study file is given: the paper's simultaneous mountain-car
experiment with action biasing (c_s = 100, training from episode 1 for 16 episodes, §4.2)."""
HEADER_KEYS = ("name", "description", "seed", "episodes")
"""``[study]`` keys a session takes (``runs`` is always 1)."""


def _flat(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted paths of a nested TOML table (``{"sarsa": {"alpha": 1}}`` -> ``sarsa.alpha``)."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def parse_sets(sets: Sequence[str]) -> dict[str, Any]:
    """``["key=value", ...]`` -> ``{key: value}``; values are TOML values, else strings."""
    out: dict[str, Any] = {}
    for item in sets:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UserError(f"--set {item!r}: expected key=value, e.g. technique=control_sharing")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        out[key] = value
    return out


def read_study_file(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``[study]`` header keys and flattened ``[defaults]`` of a study file."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read study file: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: not valid TOML: {exc}") from None
    head = doc.get("study", {}) if isinstance(doc.get("study"), dict) else {}
    defaults = doc.get("defaults", {}) if isinstance(doc.get("defaults"), dict) else {}
    return {k: head[k] for k in HEADER_KEYS if k in head}, _flat(defaults)


def session_parameters(study_file: str | Path | None, sets: Sequence[str]
                       ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Header and defaults of a session, with the ``--set`` overrides applied.

    Without a study file they start from :data:`HEADER` and :data:`DEFAULTS`;
    ``study.<key>`` overrides set header keys. A study file's ``trainer`` keys are dropped
    (listed under ``"_dropped"`` in the header): the person is the trainer.
    """
    if study_file is None:
        header, defaults = dict(HEADER), dict(DEFAULTS)
    else:
        header, defaults = read_study_file(study_file)
        header = {**HEADER, **header}
    dropped = sorted(k for k in defaults if k.startswith("trainer."))
    defaults = {k: v for k, v in defaults.items() if not k.startswith("trainer.")}
    for key, value in parse_sets(sets).items():
        if key.startswith("study."):
            if key[6:] not in HEADER_KEYS:
                raise UserError(f"--set {key}: a session takes only study."
                                f"{', study.'.join(HEADER_KEYS)}")
            header[key[6:]] = value
        elif key.startswith("trainer."):
            raise UserError(f"--set {key}: the trainer of a live session is the person "
                            "(trainer.preset = \"replay\" of the session's own log)")
        else:
            defaults[key] = value
    if dropped:
        header.setdefault("_dropped", dropped)
    return header, defaults


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                          ("inf" if value > 0 else "-inf"))
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    raise UserError(f"unsupported value {value!r} (use a number, boolean or string)")


def study_text(header: Mapping[str, Any], defaults: Mapping[str, Any]) -> str:
    """The TOML text of a one-run study: ``header`` plus ``defaults`` and the live trainer."""
    lines = ["# A live training session (tamerbench live). Running this file replays it.",
             "[study]"]
    head = {k: header[k] for k in HEADER_KEYS if k in header}
    lines += [f"{k} = {_toml_value(v)}" for k, v in head.items()] + ["runs = 1", "",
                                                                       "[defaults]"]
    flat = dict(defaults)
    flat.update({"trainer.preset": "replay", "trainer.log": LOG_NAME})
    tables: dict[str, dict[str, Any]] = {}
    for path, value in flat.items():
        table, _, leaf = path.rpartition(".")
        tables.setdefault(table, {})[leaf] = value
    lines += [f"{k} = {_toml_value(v)}" for k, v in tables.pop("", {}).items()]
    for table, values in tables.items():
        lines += ["", f"[defaults.{table}]"] + [f"{k} = {_toml_value(v)}"
                                                for k, v in values.items()]
    return "\n".join(lines) + "\n"


def validate(text: str, base: Path, file: str) -> Study:
    """Parse the session text as a study and check it is trainable by a person."""
    study = parse_study(text, base, file)
    if len(study.specs) != 1:
        raise UserError(f"{file}: a live session is one run, got {len(study.specs)}")
    spec = study.specs[0]
    if spec.technique == "sarsa":
        raise UserError(f"{file}: technique 'sarsa' has no Ĥ; a person cannot train it "
                        "(choose tamer, reward_shaping, q_augmentation, action_biasing "
                        "or control_sharing)")
    if spec.hhat.kind == "fixed":
        raise UserError(f"{file}: hhat.kind 'fixed' does not learn from presses; "
                        "use linear or knn")
    if spec.train_episodes < 1:
        raise UserError(f"{file}: train_episodes is 0: no episode would take the person's "
                        "reward (set train_episodes >= 1)")
    return study


def completed_text(header: Mapping[str, Any], defaults: Mapping[str, Any], spec: RunSpec,
                   episodes: int) -> str:
    """The study text of a session after ``episodes`` counted episodes.

    Only those episodes happened, so they are the run; in simultaneous mode the spec's
    training window is cut at the last of them (the steps that trained within it are the
    reward log's training control, :mod:`tamerbench.live.learner`).
    """
    header = {**header, "episodes": int(episodes)}
    defaults = dict(defaults)
    if spec.mode == "simultaneous":
        start = min(spec.train_start, episodes + 1)
        defaults["train_start"] = start
        defaults["train_episodes"] = max(0, min(spec.train_episodes, episodes - start + 1))
    return study_text(header, defaults)
