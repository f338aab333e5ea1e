"""Results store: ``<out>/<study>/manifest.json`` and ``<out>/<study>/runs/<run_id>.parquet``.

One parquet file per finished run, one row per episode (DESIGN.md §Results). Its columns:

- the run's identity and main parameters (:data:`SPEC_COLUMNS`): ``study, condition,
  run_id, seed`` (the run's own seed, ``RunSpec.run_seed``), ``replicate, task, variant,
  technique, mode, beta, cs, trainer`` (preset name), ``train_start, train_episodes``;
- every per-episode array the run function returned, the required ones first
  (:data:`RECORD_COLUMNS`: ``episode, reward, steps, feedback_events, training, mean_beta``);
- every other resolved parameter, flattened (:func:`param_columns`): ``study_seed``,
  ``n_episodes``, ``max_steps``, ``sarsa_alpha``, ``hhat_kind``, ``trainer_*`` ...

The file's schema metadata also holds the full spec as JSON (``tamerbench.spec``).
Every file is written atomically (a temporary file in the same folder, then ``os.replace``),
and nothing is ever overwritten: :func:`open_store` refuses a folder that holds results of
another study text, or runs of this one unless resuming.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import subprocess
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

import tamerbench
from tamerbench.atomic import atomic_write
from tamerbench.errors import UserError
from tamerbench.spec import RunSpec, resolve, to_dict
from tamerbench.study import NESTED, Study

MANIFEST = "manifest.json"
RUNS = "runs"
SPEC_COLUMNS = ("study", "condition", "run_id", "seed", "replicate", "task", "variant",
                "technique", "mode", "beta", "cs", "trainer", "train_start", "train_episodes")
RECORD_COLUMNS = ("episode", "reward", "steps", "feedback_events", "training", "mean_beta")
COLUMNS = SPEC_COLUMNS + RECORD_COLUMNS


# --- files -------------------------------------------------------------------------------------

def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    text = json.dumps(data, indent=2, sort_keys=False) + "\n"
    atomic_write(path, lambda fh: fh.write(text.encode()))


def git_commit() -> str | None:
    """The package checkout's ``git rev-parse HEAD``, or ``None`` if unavailable."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(tamerbench.__file__).parent,
                             capture_output=True, text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


# --- run frames --------------------------------------------------------------------------------

def check_arrays(arrays: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` unless ``arrays`` are 1-D, of equal length, with the record columns."""
    missing = [c for c in RECORD_COLUMNS if c not in arrays]
    if missing:
        raise ValueError(f"run returned no {', '.join(missing)}")
    shapes = {name: np.shape(a) for name, a in arrays.items()}
    if len(set(shapes.values())) != 1 or len(shapes["episode"]) != 1:
        raise ValueError(f"run arrays must be 1-D of equal length, got shapes {shapes}")
    clash = set(arrays) & (set(SPEC_COLUMNS) | set(param_columns(RunSpec())))
    if clash:
        raise ValueError(f"run arrays {sorted(clash)} clash with spec columns")


def spec_columns(spec: RunSpec) -> dict[str, Any]:
    """The identity and main parameters of a run (:data:`SPEC_COLUMNS`)."""
    spec = resolve(spec)
    columns = {c: getattr(spec, c, None) for c in SPEC_COLUMNS}
    columns.update(run_id=spec.run_id, seed=spec.run_seed, trainer=spec.trainer.preset)
    return columns


def param_columns(spec: RunSpec) -> dict[str, Any]:
    """Every other resolved parameter, flattened as ``<table>_<field>``."""
    spec = resolve(spec)
    out: dict[str, Any] = {"study_seed": spec.seed, "n_episodes": spec.episodes}
    for f in dataclasses.fields(spec):
        if f.name in NESTED:
            sub = getattr(spec, f.name)
            out |= {f"{f.name}_{g.name}": getattr(sub, g.name) for g in dataclasses.fields(sub)}
        elif f.name not in SPEC_COLUMNS and f.name not in ("episodes",):
            out[f.name] = getattr(spec, f.name)
    out.pop("trainer_preset", None)
    return out


def run_frame(spec: RunSpec, arrays: Mapping[str, Any]) -> pd.DataFrame:
    """One row per episode: spec columns, the run's arrays, then the flattened parameters."""
    check_arrays(arrays)
    order = [c for c in RECORD_COLUMNS] + [c for c in arrays if c not in RECORD_COLUMNS]
    n = len(np.asarray(arrays[order[0]]))
    columns: dict[str, Any] = {k: [v] * n for k, v in spec_columns(spec).items()}
    columns.update((name, np.asarray(arrays[name])) for name in order)
    columns.update((k, [v] * n) for k, v in param_columns(spec).items())
    return pd.DataFrame(columns)


def _parquet_bytes(spec: RunSpec, frame: pd.DataFrame) -> Callable[[IO[bytes]], None]:
    table = pa.Table.from_pandas(frame, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"tamerbench.spec"] = json.dumps(to_dict(resolve(spec)), sort_keys=True).encode()
    meta[b"tamerbench.version"] = tamerbench.__version__.encode()
    table = table.replace_schema_metadata(meta)
    return lambda fh: pq.write_table(table, fh)


# --- the store ---------------------------------------------------------------------------------

def run_files(root: Path) -> list[Path]:
    """The finished run files of a results folder (temporary files excluded)."""
    runs = Path(root) / RUNS
    return sorted(p for p in runs.glob("*.parquet") if not p.name.startswith(".")) \
        if runs.is_dir() else []


@dataclass
class Store:
    """The results folder of one study during execution.

    Attributes:
        root: ``<out>/<study>``.
        study: The study whose runs are stored.
        manifest: The manifest as it will be (re)written.
    """

    root: Path
    study: Study
    manifest: dict[str, Any] = field(default_factory=dict)

    def path(self, run_id: str) -> Path:
        """Where the run's parquet file lives."""
        return self.root / RUNS / f"{run_id}.parquet"

    def has(self, run_id: str) -> bool:
        """Whether the run's file exists (such a run is never redone)."""
        return self.path(run_id).exists()

    def write(self, spec: RunSpec, arrays: Mapping[str, Any]) -> Path:
        """Write one finished run atomically; refuses to overwrite an existing file."""
        path = self.path(spec.run_id)
        if path.exists():
            raise FileExistsError(f"{path} exists; runs are never overwritten")
        atomic_write(path, _parquet_bytes(spec, run_frame(spec, arrays)))
        return path

    def begin(self, **session: Any) -> None:
        """Create the folder and record the start of an execution session in the manifest."""
        (self.root / RUNS).mkdir(parents=True, exist_ok=True)
        for stale in (self.root / RUNS).glob(".*.tmp"):
            stale.unlink(missing_ok=True)
        now, commit = _now(), git_commit()
        m = self.manifest or _new_manifest(self.study, now)
        entry = dict(started=now, finished=None, status="running", git_commit=commit,
                     package_version=tamerbench.__version__, **session)
        m.update(status="running", finished=None, backend=session.get("backend"),
                 git_commit=commit, package_version=tamerbench.__version__)
        m.setdefault("sessions", []).append(entry)
        self.manifest = m
        _write_json(self.root / MANIFEST, m)

    def finish(self, status: str, failures: list[dict[str, str]] | None = None) -> None:
        """Record the end of the session: ``complete``, ``failed`` or ``interrupted``."""
        m, now = self.manifest, _now()
        done = len(run_files(self.root))
        m["sessions"][-1].update(finished=now, status=status, runs_done=done,
                                 failures=failures or [])
        m.update(status=status, runs_done=done, finished=now if status == "complete" else None)
        _write_json(self.root / MANIFEST, m)


def _new_manifest(study: Study, now: str) -> dict[str, Any]:
    return {
        "study": study.name, "description": study.description,
        "study_file": str(study.path) if study.path else None,
        "study_hash": study.hash, "study_text": study.text,
        "package_version": tamerbench.__version__, "git_commit": None,
        "started": now, "finished": None, "status": "running", "backend": None,
        "runs": len(study.specs), "runs_done": 0,
        "run_ids": [s.run_id for s in study.specs], "sessions": [],
    }


def open_store(study: Study, out_root: str | Path, resume: bool = False) -> Store:
    """The study's results folder, checked but not yet written.

    Raises:
        UserError: the folder holds results of a different study text, run files without a
            manifest or of other runs, or runs of this study while ``resume`` is false.
    """
    root = Path(out_root) / study.name
    if root.exists() and not root.is_dir():
        raise UserError(f"{root} exists and is not a folder")
    manifest = _read_manifest(root) if (root / MANIFEST).exists() else {}
    files = run_files(root)
    if manifest and manifest.get("study_hash") != study.hash:
        raise UserError(f"{root} holds results of a different study text (sha256 "
                        f"{str(manifest.get('study_hash'))[:12]}, this file {study.hash[:12]}); "
                        "rename the study or choose another --out; nothing was overwritten")
    if files and not manifest:
        raise UserError(f"{root} holds run files but no {MANIFEST}; refusing to mix results")
    foreign = {p.stem for p in files} - {s.run_id for s in study.specs}
    if foreign:
        raise UserError(f"{root} holds {len(foreign)} run files that are not runs of this study "
                        f"(e.g. {sorted(foreign)[0]}); were they made by another package version?")
    if files and not resume:
        raise UserError(f"{root} already holds {len(files)} of {len(study.specs)} runs of this "
                        "study; pass --resume to run only the missing ones")
    return Store(root, study, manifest)


# --- loading -----------------------------------------------------------------------------------

def _read_manifest(root: Path) -> dict[str, Any]:
    try:
        return json.loads((root / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"{root / MANIFEST}: cannot read manifest: {exc}") from None


def load_manifest(directory: str | Path) -> dict[str, Any]:
    """The manifest of a results folder: study text and hash, versions, times, sessions."""
    root = Path(directory)
    if not (root / MANIFEST).is_file():
        raise UserError(f"{root}: not a results folder (no {MANIFEST})")
    return _read_manifest(root)


def load(directory: str | Path) -> pd.DataFrame:
    """All runs of a results folder as one tidy frame: one row per (run, episode).

    Runs appear in the study's order (conditions, then replicates), episodes in order.
    An empty study gives an empty frame with the :data:`COLUMNS`.
    """
    root = Path(directory)
    if not (root / MANIFEST).is_file() and not (root / RUNS).is_dir():
        raise UserError(f"{root}: not a results folder (no {MANIFEST}, no {RUNS}/)")
    order = {rid: i for i, rid in enumerate(_read_manifest(root).get("run_ids", []))} \
        if (root / MANIFEST).is_file() else {}
    files = sorted(run_files(root), key=lambda p: (order.get(p.stem, len(order)), p.stem))
    if not files:
        return pd.DataFrame(columns=list(COLUMNS))
    return pd.concat([pq.read_table(p).to_pandas() for p in files], ignore_index=True)
