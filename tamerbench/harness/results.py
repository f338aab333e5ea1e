"""Results store: what a study's results folder holds, how it is written, verified and read.

Layout of ``<out>/<study>/`` (format 2):

- ``manifest.json``: the study text and hash, package version, git commit, the planned run
  ids, and one entry per execution session (start, end, status, failures).
- ``params.parquet``: one row per planned run: its identity and main parameters
  (:data:`SPEC_COLUMNS`) and every other resolved parameter, flattened
  (:func:`param_columns`). Written once, when the first session starts.
- ``episodes/<part>.parquet``: the unit of work. One file per group of finished runs (the
  results that arrived within a few seconds), one row per episode: ``run_id`` and every
  per-episode array the run function returned, the required ones first
  (:data:`RECORD_COLUMNS`). Its metadata lists the runs it holds with their episode counts
  and carries a SHA-256 checksum of its content.
- ``.lock``: held (``fcntl.flock``) by the one session that writes the folder; it names
  the holder's pid and host.
- ``set-aside/``: files that failed verification, moved there by ``run --resume``.

Folders of format 1 (``runs/<run_id>.parquet``, one file per run with every column on
every row) are still read, verified by their structure (they carry no checksum).

Every file is written atomically (a temporary file in the same folder, then
``os.replace``) and never overwritten. A run counts as done only when the file holding it
verifies (:func:`inspect`): it reads, its checksum matches, it has the expected columns and
types, and the run has exactly the episodes ``1..n`` of its spec. :func:`load` returns the
tidy frame: one row per (run, episode), the columns of :data:`COLUMNS`, then the run's extra
arrays, then the flattened parameters, with each column's type promoted once over all runs.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import errno
import fcntl
import functools
import hashlib
import json
import os
import socket
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

import tamerbench
from tamerbench.base.atomic import atomic_write
from tamerbench.base.errors import UserError
from tamerbench.harness.study import NESTED, Study
from tamerbench.spec import RunSpec, resolve

FORMAT = "2"
MANIFEST = "manifest.json"
PARAMS = "params.parquet"
EPISODES = "episodes"
RUNS = "runs"  # format 1: runs/<run_id>.parquet
SET_ASIDE = "set-aside"
LOCK = ".lock"
SPEC_COLUMNS = ("study", "condition", "run_id", "seed", "replicate", "task", "variant",
                "technique", "mode", "beta", "cs", "trainer", "train_start", "train_episodes")
RECORD_COLUMNS = ("episode", "reward", "steps", "feedback_events", "training", "mean_beta")
COLUMNS = SPEC_COLUMNS + RECORD_COLUMNS
#: Arrow type test per required column of an episode file.
RECORD_TYPES: dict[str, Callable[[pa.DataType], bool]] = {
    "run_id": lambda t: pa.types.is_string(t) or pa.types.is_large_string(t),
    "episode": pa.types.is_integer, "reward": pa.types.is_floating,
    "steps": pa.types.is_integer, "feedback_events": pa.types.is_integer,
    "training": pa.types.is_boolean, "mean_beta": pa.types.is_floating,
}
#: A part is written when it holds this many runs or rows, or its oldest run waited this long.
PART_RUNS, PART_ROWS, PART_SECONDS = 2000, 500_000, 5.0


# --- files -------------------------------------------------------------------------------------

def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    text = json.dumps(data, indent=2, sort_keys=False) + "\n"
    atomic_write(path, lambda fh: fh.write(text.encode()))


def _write_table(path: Path, table: pa.Table) -> None:
    atomic_write(path, lambda fh: pq.write_table(table, fh, compression="zstd",
                                                 write_statistics=False))


@functools.cache
def git_commit() -> str | None:
    """The package checkout's ``git rev-parse HEAD``, or ``None`` if unavailable."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(tamerbench.__file__).parent,
                             capture_output=True, text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def io_reason(exc: OSError) -> str:
    """One line for an I/O error: ``"<file>: <strerror>"`` (e.g. no space left on device)."""
    what = exc.strerror or type(exc).__name__
    return f"{exc.filename}: {what}" if exc.filename else f"{what} (errno {exc.errno})"


# --- run columns -------------------------------------------------------------------------------

@functools.cache
def _reserved() -> frozenset[str]:
    return frozenset(SPEC_COLUMNS) | frozenset(param_columns(RunSpec()))


def check_arrays(arrays: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` unless ``arrays`` are 1-D, of equal length, with the record columns."""
    missing = [c for c in RECORD_COLUMNS if c not in arrays]
    if missing:
        raise ValueError(f"run returned no {', '.join(missing)}")
    shapes = {name: np.shape(a) for name, a in arrays.items()}
    if len(set(shapes.values())) != 1 or len(shapes["episode"]) != 1:
        raise ValueError(f"run arrays must be 1-D of equal length, got shapes {shapes}")
    clash = set(arrays) & _reserved()
    if clash:
        raise ValueError(f"run arrays {sorted(clash)} clash with spec columns")


def spec_columns(spec: RunSpec) -> dict[str, Any]:
    """The identity and main parameters of a run (:data:`SPEC_COLUMNS`)."""
    return _spec_values(resolve(spec))


def _spec_values(spec: RunSpec, run_id: str | None = None) -> dict[str, Any]:
    columns = {c: getattr(spec, c, None) for c in SPEC_COLUMNS if c != "run_id"}
    columns.update(run_id=run_id or spec.run_id, seed=spec.run_seed, trainer=spec.trainer.preset)
    return {c: columns[c] for c in SPEC_COLUMNS}


def param_columns(spec: RunSpec) -> dict[str, Any]:
    """Every other resolved parameter, flattened as ``<table>_<field>``."""
    return _param_values(resolve(spec))


@functools.cache
def _fields(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _param_values(spec: RunSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"study_seed": spec.seed, "n_episodes": spec.episodes}
    for name in _fields(type(spec)):
        if name in NESTED:
            sub = getattr(spec, name)
            out |= {f"{name}_{g}": getattr(sub, g) for g in _fields(type(sub))}
        elif name not in SPEC_COLUMNS and name != "episodes":
            out[name] = getattr(spec, name)
    out.pop("trainer_preset", None)
    return out


def run_frame(spec: RunSpec, arrays: Mapping[str, Any]) -> pd.DataFrame:
    """One run as rows of the tidy frame: spec columns, the run's arrays, the parameters."""
    check_arrays(arrays)
    order = [c for c in RECORD_COLUMNS] + [c for c in arrays if c not in RECORD_COLUMNS]
    n = len(np.asarray(arrays[order[0]]))
    columns: dict[str, Any] = {k: [v] * n for k, v in spec_columns(spec).items()}
    columns.update((name, np.asarray(arrays[name])) for name in order)
    columns.update((k, [v] * n) for k, v in param_columns(spec).items())
    return pd.DataFrame(columns)


def params_table(specs: Iterable[RunSpec], run_ids: Iterable[str]) -> pa.Table:
    """One row per run: spec then parameter columns, types inferred once over all runs.

    ``specs`` must be resolved (a :class:`~tamerbench.harness.study.Study`'s are),
    ``run_ids`` theirs.
    """
    rows: dict[str, list[Any]] = {}
    for spec, run_id in zip(specs, run_ids, strict=True):
        for k, v in (_spec_values(spec, run_id) | _param_values(spec)).items():
            rows.setdefault(k, []).append(v)
    table = pa.Table.from_pandas(pd.DataFrame(rows), preserve_index=False)
    return _stamp(table.replace_schema_metadata({}), {})


# --- checksums and metadata --------------------------------------------------------------------

def checksum(table: pa.Table) -> str:
    """``sha256:<hex>`` of a table's column names and values (independent of the file).

    Per column: its name and length, which values are null, then the values: text as its
    dictionary of distinct strings and the codes into it, numbers and booleans as bytes.
    """
    h = hashlib.sha256()
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        h.update(f"{name}\0{len(col)}\0{col.null_count}\0".encode())
        if pa.types.is_null(col.type):
            continue
        if col.null_count:
            h.update(np.asarray(col.is_null().to_numpy(zero_copy_only=False)).tobytes())
        if _is_text(col.type):
            enc = pc.dictionary_encode(col.cast(pa.string()) if
                                       pa.types.is_dictionary(col.type) else col)
            h.update("\x1f".join(enc.dictionary.to_pylist()).encode())
            col = pc.fill_null(enc.indices, -1)
        elif col.null_count:
            col = pc.fill_null(col, False if pa.types.is_boolean(col.type) else 0)
        arr = np.asarray(col.to_numpy(zero_copy_only=False))
        h.update(arr.dtype.str.encode())
        h.update(np.ascontiguousarray(arr).tobytes())
    return "sha256:" + h.hexdigest()


def _is_text(t: pa.DataType) -> bool:
    return pa.types.is_string(t) or pa.types.is_large_string(t) or pa.types.is_dictionary(t)


def _stamp(table: pa.Table, extra: Mapping[str, Any]) -> pa.Table:
    meta = {b"tamerbench.format": FORMAT.encode(),
            b"tamerbench.version": tamerbench.__version__.encode(),
            b"tamerbench.git_commit": (git_commit() or "").encode(),
            b"tamerbench.checksum": checksum(table).encode()}
    meta |= {f"tamerbench.{k}".encode(): json.dumps(v).encode() for k, v in extra.items()}
    return table.replace_schema_metadata(meta)


def _meta(table: pa.Table, key: str) -> str | None:
    raw = (table.schema.metadata or {}).get(f"tamerbench.{key}".encode())
    return raw.decode() if raw is not None else None


def part_table(runs: list[tuple[str, Mapping[str, Any]]], study_hash: str) -> pa.Table:
    """The episode file of ``(run_id, arrays)`` pairs: ``run_id`` then every array."""
    names = list(RECORD_COLUMNS) + list(dict.fromkeys(
        k for _, arrays in runs for k in arrays if k not in RECORD_COLUMNS))
    counts = [len(arrays["episode"]) for _, arrays in runs]
    columns: dict[str, Any] = {"run_id": pa.array(np.repeat([r for r, _ in runs], counts))}
    if all(len(arrays) == len(names) for _, arrays in runs):
        for name in names:
            columns[name] = np.concatenate([np.asarray(a[name]) for _, a in runs])
        table = pa.table(columns)
    else:  # runs with different extra arrays: missing ones become nulls
        table = pa.concat_tables([pa.table({"run_id": pa.array([r] * n)} | {
            k: np.asarray(v) for k, v in a.items()}) for (r, a), n in zip(runs, counts,
                                                                           strict=True)],
            promote_options="permissive").select(["run_id", *names])
    return _stamp(table, {"runs": dict(zip([r for r, _ in runs], counts, strict=True)),
                          "study_hash": study_hash})


# --- the manifest ------------------------------------------------------------------------------

_MANIFEST_KEYS: dict[str, type | tuple[type, ...]] = {
    "study": str, "study_hash": str, "run_ids": list, "sessions": list}


def _read_manifest(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read manifest: {exc}") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: malformed manifest: expected a JSON object with "
                        f"{', '.join(_MANIFEST_KEYS)}, got {type(data).__name__}")
    for key, typ in _MANIFEST_KEYS.items():
        if not isinstance(data.get(key), typ):
            raise UserError(f"{path}: malformed manifest: {key!r} must be a "
                            f"{typ.__name__ if isinstance(typ, type) else typ}, "
                            f"got {type(data.get(key)).__name__}")
    if not all(isinstance(r, str) for r in data["run_ids"]) or \
            not all(isinstance(s, dict) for s in data["sessions"]):
        raise UserError(f"{path}: malformed manifest: run_ids must be strings and sessions "
                        "objects")
    return data


def load_manifest(directory: str | Path) -> dict[str, Any]:
    """The manifest of a results folder: study text and hash, versions, times, sessions."""
    root = Path(directory)
    if not (root / MANIFEST).is_file():
        raise UserError(f"{root}: not a results folder (no {MANIFEST})")
    return _read_manifest(root)


def _new_manifest(study: Study, run_ids: list[str], now: str) -> dict[str, Any]:
    return {
        "study": study.name, "description": study.description,
        "study_file": str(study.path) if study.path else None,
        "study_hash": study.hash, "study_text": study.text, "format": FORMAT,
        "package_version": tamerbench.__version__, "git_commit": None,
        "started": now, "finished": None, "status": "running", "backend": None,
        "runs": len(run_ids), "runs_done": 0, "run_ids": run_ids, "sessions": [],
    }


# --- the lock ----------------------------------------------------------------------------------

def lock_holder(root: str | Path) -> dict[str, Any] | None:
    """The session holding the folder's lock right now (its pid, host, start), or ``None``."""
    path = Path(root) / LOCK
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return _lock_info(fd) or {"pid": "?", "host": "?"}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _lock_info(fd: int) -> dict[str, Any]:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


class Lock:
    """An exclusive ``flock`` on ``<root>/.lock``, held until :meth:`release` or process exit.

    The kernel drops the lock when its holder dies, so a lock left by a killed process is
    simply taken over. The file is never replaced (that would break the lock), only rewritten
    in place with the holder's pid, host and start time.
    """

    def __init__(self, root: Path) -> None:
        self.path, self.fd = root / LOCK, -1
        self.previous: dict[str, Any] = {}

    def acquire(self) -> None:
        """Take the lock or raise :class:`UserError` naming the session that holds it."""
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise UserError(f"cannot write to the results folder: {io_reason(exc)}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            info = _lock_info(fd)
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES):
                raise UserError(f"{self.path}: cannot lock: {io_reason(exc)}") from None
            raise UserError(
                f"{self.path.parent} is being written by another tamerbench run (pid "
                f"{info.get('pid', '?')} on host {info.get('host', '?')}, since "
                f"{info.get('started', '?')}); wait for it or stop it, then --resume") from None
        self.fd, self.previous = fd, _lock_info(fd)

    def claim(self, **info: Any) -> None:
        """Write the holder's identity into the lock file (only a session that writes does)."""
        text = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                           "started": now(), **info}).encode()
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, text, 0)

    def release(self) -> None:
        """Drop the lock (the file stays, naming the last holder)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


# --- verification ------------------------------------------------------------------------------

@dataclass
class Unit:
    """A verified results file: the runs it holds (run id -> episodes) and its table."""

    path: Path
    runs: dict[str, int]
    table: pa.Table
    version: str | None
    fmt: str


@dataclass
class Bad:
    """A results file that failed verification, and why."""

    path: Path
    reason: str

    def __str__(self) -> str:
        return f"{self.path.name}: {self.reason}"


def _check_types(table: pa.Table) -> str | None:
    for name, ok in RECORD_TYPES.items():
        if name not in table.column_names:
            return f"missing column {name!r}"
        if not ok(table.schema.field(name).type):
            return f"column {name!r} has type {table.schema.field(name).type}"
    return None


def _episodes_ok(table: pa.Table, expected: Mapping[str, int]) -> str | None:
    """None if each run in ``table`` has exactly the episodes 1..expected[run], in order."""
    ids = table.column("run_id").combine_chunks()
    enc = pc.dictionary_encode(ids)
    codes = np.asarray(enc.indices.to_numpy(zero_copy_only=False), dtype=np.int64)
    names = enc.dictionary.to_pylist()
    episode = table.column("episode").to_numpy()
    counts = np.bincount(codes, minlength=len(names))
    for name, count in zip(names, counts, strict=True):
        if name not in expected:
            return f"holds run {name}, which is not a run of this study"
        if count != expected[name]:
            return f"run {name} has {count} episodes, expected {expected[name]}"
    order = np.argsort(codes, kind="stable")
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    want = np.arange(len(codes)) - starts + 1
    if not np.array_equal(episode[order], want):
        return "episode numbers are not 1..n in order"
    return None


def verify_part(path: Path, expected: Mapping[str, int] | None) -> Unit | Bad:
    """Verify an episode file (format 2) against run id -> expected episodes.

    With ``expected`` ``None`` (no params table to compare with), the episode counts its
    metadata lists are checked instead.
    """
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - any reader error means an unreadable file
        return Bad(path, f"unreadable ({_first_line(exc)})")
    if _meta(table, "format") != FORMAT or _meta(table, "checksum") is None:
        return Bad(path, "not a tamerbench episode file (no format 2 metadata or checksum)")
    try:
        listed = {str(k): int(v) for k, v in json.loads(_meta(table, "runs") or "").items()}
    except (ValueError, TypeError, AttributeError):
        return Bad(path, "its metadata lists no runs")
    problem = _check_types(table)
    if problem is None and checksum(table.replace_schema_metadata({})) != _meta(table, "checksum"):
        problem = "content does not match its checksum"
    if problem is None and set(listed) != set(table.column("run_id").unique().to_pylist()):
        problem = "its rows hold other runs than its metadata lists"
    if problem is None:
        problem = _episodes_ok(table, listed if expected is None else expected)
    if problem is not None:
        return Bad(path, problem)
    return Unit(path, listed, table, _meta(table, "version"), FORMAT)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def verify_run_file(path: Path, expected: Mapping[str, int]) -> Unit | Bad:
    """Verify a format-1 file ``runs/<run_id>.parquet`` (one run; no checksum)."""
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - any reader error means an unreadable file
        return Bad(path, f"unreadable ({_first_line(exc)})")
    problem = _check_types(table)
    if problem is None:
        ids = table.column("run_id").unique().to_pylist()
        if ids != [path.stem]:
            problem = f"holds run(s) {', '.join(map(str, ids[:2])) or 'none'}, not {path.stem}"
    if problem is None:
        n = expected.get(path.stem)
        if n is None and "n_episodes" in table.column_names and table.num_rows:
            n = int(table.column("n_episodes")[0].as_py())
        problem = _episodes_ok(table, {path.stem: n if n is not None else table.num_rows})
    if problem is not None:
        return Bad(path, problem)
    return Unit(path, {path.stem: table.num_rows}, table, None, "1")


def verify_params(root: Path, run_ids: list[str]) -> pa.Table | str:
    """The verified params table of a folder, or why it cannot be used."""
    path = root / PARAMS
    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        return "missing"
    except Exception as exc:  # noqa: BLE001 - any reader error means an unreadable file
        return f"unreadable ({_first_line(exc)})"
    if _meta(table, "checksum") != checksum(table.replace_schema_metadata({})):
        return "content does not match its checksum"
    if "run_id" not in table.column_names or table.column("run_id").to_pylist() != run_ids:
        return "its runs are not the manifest's run_ids"
    return table


# --- inspecting a folder -----------------------------------------------------------------------

@dataclass
class Inspection:
    """What a results folder holds, after verifying every file.

    Attributes:
        root: The folder.
        manifest: Its manifest (``{}`` if none).
        params: The verified params table, or ``None`` (format 1 folders, or not readable).
        units: Verified files, each run in exactly one of them.
        bad: Files that failed verification (including duplicates of runs held elsewhere).
        notes: Facts worth knowing that do not affect the numbers.
    """

    root: Path
    manifest: dict[str, Any]
    params: pa.Table | None
    units: list[Unit] = field(default_factory=list)
    bad: list[Bad] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    params_problem: str | None = None

    @property
    def done(self) -> set[str]:
        """Run ids held by verified files."""
        return set(self._done)

    _done: set[str] = field(default_factory=set)


def part_files(root: Path) -> list[Path]:
    """The episode files (format 2) of a results folder, temporary files excluded."""
    return _parquet_in(Path(root) / EPISODES)


def run_files(root: str | Path) -> list[Path]:
    """Every results file of a folder: episode parts, then format-1 run files."""
    return part_files(Path(root)) + _parquet_in(Path(root) / RUNS)


def _parquet_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob("*.parquet") if not p.name.startswith(".")) \
        if folder.is_dir() else []


def _expected_episodes(params: pa.Table | None) -> dict[str, int]:
    if params is None or "n_episodes" not in params.column_names:
        return {}
    return dict(zip(params.column("run_id").to_pylist(),
                    params.column("n_episodes").to_pylist(), strict=True))


def inspect(directory: str | Path) -> Inspection:
    """Read and verify every file of a results folder (read-only).

    A run counts once: a file holding a run already held by an earlier verified file (in
    name order, parts first) is listed as bad ("duplicate").
    """
    root = Path(directory)
    manifest = _read_manifest(root) if (root / MANIFEST).is_file() else {}
    ids = list(manifest.get("run_ids", []))
    params = verify_params(root, ids) if manifest else "missing"
    out = Inspection(root, manifest, params if isinstance(params, pa.Table) else None)
    if isinstance(params, str) and (params != "missing" or part_files(root)):
        out.params_problem = f"{PARAMS}: {params}"
    expected = _expected_episodes(out.params) if out.params is not None else None
    planned = set(ids) if manifest else None
    for path in part_files(root):
        _accept(out, verify_part(path, expected), planned)
    old = _parquet_in(root / RUNS)
    for path in old:
        _accept(out, verify_run_file(path, expected or {}), planned)
    if old:
        out.notes.append(f"{len(old)} run files in the format-1 layout (runs/<run_id>.parquet, "
                         "no checksum) were verified by their structure only")
    return out


def _accept(out: Inspection, result: Unit | Bad, planned: set[str] | None) -> None:
    if isinstance(result, Bad):
        out.bad.append(result)
        return
    if planned is not None and not set(result.runs) <= planned:
        foreign = sorted(set(result.runs) - planned)[0]
        out.bad.append(Bad(result.path, f"holds run {foreign}, which is not a run of this study"))
        return
    held = out._done.intersection(result.runs)
    if held:
        first = next(u.path.name for u in out.units if held.intersection(u.runs))
        out.bad.append(Bad(result.path, f"duplicate: run {sorted(held)[0]} is already in {first}"))
        return
    out.units.append(result)
    out._done.update(result.runs)


def set_aside(root: Path, bad: Iterable[Bad]) -> list[dict[str, str]]:
    """Move files that failed verification to ``<root>/set-aside/`` (never deleted)."""
    moved = []
    for b in bad:
        dest_dir = root / SET_ASIDE
        dest_dir.mkdir(exist_ok=True)
        dest = dest_dir / b.path.name
        k = 1
        while dest.exists():
            dest, k = dest_dir / f"{b.path.name}.{k}", k + 1
        os.replace(b.path, dest)
        moved.append({"file": str(b.path.relative_to(root)), "moved_to":
                      str(dest.relative_to(root)), "reason": b.reason})
    return moved


# --- the store ---------------------------------------------------------------------------------

class WriteError(Exception):
    """A results file could not be written (disk full, file-size limit, read-only, ...)."""

    def __init__(self, error: OSError) -> None:
        self.error = error
        super().__init__(io_reason(error))


@dataclass
class Store:
    """The results folder of one study during execution (one writer: see :class:`Lock`).

    Attributes:
        root: ``<out>/<study>``.
        study: The study whose runs are stored.
        run_ids: The study's run ids, in study order.
        manifest: The manifest as it will be (re)written.
    """

    root: Path
    study: Study
    run_ids: list[str]
    manifest: dict[str, Any] = field(default_factory=dict)
    lock: Lock | None = None
    extend_from: str | None = None
    done: set[str] = field(default_factory=set)
    _buffer: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    _held: set[str] = field(default_factory=set)
    _rows: int = 0
    _since: float = 0.0
    _seq: int = 0

    def acquire(self) -> None:
        """Create the folder and take its lock (:class:`UserError` if held or not writable)."""
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create the results folder: {io_reason(exc)}") from None
        self.lock = Lock(self.root)
        self.lock.acquire()
        if (self.root / MANIFEST).is_file():
            self.manifest = _read_manifest(self.root)
        if self.extend_from is not None:
            self._extend()

    def _extend(self) -> None:
        """Give the manifest this study's text, keeping the earlier one (see open_store)."""
        m = self.manifest
        if m.get("study_hash") != self.extend_from:
            raise UserError(f"{self.root}: its manifest changed while it was being opened; "
                            "run again")
        m.setdefault("extended", []).append({
            "at": now(), "from_study_hash": m["study_hash"], "from_study_text": m.get("study_text"),
            "from_runs": m.get("runs")})
        m.update(study=self.study.name, description=self.study.description,
                 study_file=str(self.study.path) if self.study.path else None,
                 study_hash=self.study.hash, study_text=self.study.text,
                 runs=len(self.run_ids), run_ids=list(self.run_ids))

    def release(self) -> None:
        """Drop the lock."""
        if self.lock is not None:
            self.lock.release()

    def mark_dead_sessions(self) -> int:
        """Record sessions still marked ``running`` (their process died) as ``died``."""
        dead = [s for s in self.manifest.get("sessions", []) if s.get("status") == "running"]
        for s in dead:
            s.update(status="died", noted=now(),
                     note="the session ended without recording its end (killed or crashed); "
                          "its unwritten runs are run again by --resume")
        if dead:
            self.manifest["status"] = "died"
        return len(dead)

    def check(self) -> Inspection:
        """Verify the folder's files; set aside the bad ones; remember the done runs."""
        found = inspect(self.root)
        self.done = found.done
        return found

    def has(self, run_id: str) -> bool:
        """Whether the run is held by a verified file (such a run is never redone)."""
        return run_id in self.done

    def begin(self, **session: Any) -> None:
        """Record the start of an execution session (writes params.parquet the first time)."""
        (self.root / EPISODES).mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(self.root)
        stamp, commit = now(), git_commit()
        m = self.manifest or _new_manifest(self.study, self.run_ids, stamp)
        moved = self.ensure_params()
        if moved:
            session = {**session, "set_aside": session.get("set_aside", []) + moved}
        entry = dict(started=stamp, finished=None, status="running", git_commit=commit,
                     package_version=tamerbench.__version__, pid=os.getpid(),
                     host=socket.gethostname(), **session)
        m.update(status="running", finished=None, backend=session.get("backend"),
                 git_commit=commit, package_version=tamerbench.__version__)
        m.setdefault("sessions", []).append(entry)
        self.manifest = m
        self._seq = 0
        if self.lock is not None:
            self.lock.claim(session=len(m["sessions"]))
        _write_json(self.root / MANIFEST, m)

    def ensure_params(self) -> list[dict[str, str]]:
        """Write params.parquet unless a verified one is there (a bad one is set aside)."""
        if isinstance(verify_params(self.root, self.run_ids), pa.Table):
            return []
        # an extended study's params are the earlier text's: replaced, not suspect
        moved = set_aside(self.root, [Bad(self.root / PARAMS, "fails verification")]) \
            if (self.root / PARAMS).exists() and self.extend_from is None else []
        _write_table(self.root / PARAMS, params_table(self.study.specs, self.run_ids))
        return moved

    def write_manifest(self) -> None:
        """Rewrite the manifest as it is now (atomically)."""
        _write_json(self.root / MANIFEST, self.manifest)

    def add(self, run_id: str, arrays: dict[str, Any]) -> None:
        """Buffer one finished run; a part file is written when the buffer is due."""
        if run_id in self.done or run_id in self._held:
            return
        self._held.add(run_id)
        if not self._buffer:
            self._since = time.monotonic()
        self._buffer.append((run_id, arrays))
        self._rows += len(arrays["episode"])
        self.flush(force=False)

    @property
    def buffered(self) -> list[str]:
        """Run ids finished but not yet written."""
        return [r for r, _ in self._buffer]

    def flush(self, force: bool = True) -> Path | None:
        """Write the buffered runs as one part file (if due, or always when ``force``).

        Raises:
            WriteError: the file could not be written (the runs stay buffered; no file is
                left behind).
        """
        if not self._buffer:
            return None
        due = len(self._buffer) >= PART_RUNS or self._rows >= PART_ROWS or \
            time.monotonic() - self._since >= PART_SECONDS
        if not (force or due):
            return None
        session = len(self.manifest.get("sessions", []))
        self._seq += 1
        path = self.root / EPISODES / f"s{session:03d}-{self._seq:06d}.parquet"
        while path.exists():
            self._seq += 1
            path = self.root / EPISODES / f"s{session:03d}-{self._seq:06d}.parquet"
        try:
            _write_table(path, part_table(self._buffer, self.study.hash))
        except OSError as exc:
            raise WriteError(exc) from exc
        self.done.update(r for r, _ in self._buffer)
        self._buffer, self._rows, self._held = [], 0, set()
        return path

    def finish(self, status: str, failures: list[dict[str, str]] | None = None) -> None:
        """Record the end of the session: ``complete``, ``failed`` or ``interrupted``."""
        m, stamp = self.manifest, now()
        done = len(self.done)
        m["sessions"][-1].update(finished=stamp, status=status, runs_done=done,
                                 failures=failures or [])
        m.update(status=status, runs_done=done, finished=stamp if status == "complete" else None)
        _write_json(self.root / MANIFEST, m)


def open_store(study: Study, out_root: str | Path, resume: bool = False,
               extend: bool = False) -> Store:
    """The study's results folder, checked but not yet written or locked.

    ``extend`` (implies ``resume``) accepts a folder written by an earlier text of the study
    when every run it holds is a run of this text (same run id, hence the same computation:
    a grid widened, a condition added): the manifest then takes this text, its earlier text
    is kept under ``extended``, and only the new runs are run.

    Raises:
        UserError: the folder holds results of a different study text (without ``extend``,
            or with runs this text does not contain), run files without a manifest, or runs
            of this study while ``resume`` is false.
    """
    root = Path(out_root) / study.name
    if root.exists() and not root.is_dir():
        raise UserError(f"{root} exists and is not a folder")
    manifest = _read_manifest(root) if (root / MANIFEST).exists() else {}
    files = run_files(root)
    ids = [s.run_id for s in study.specs]
    if manifest and manifest.get("study_hash") != study.hash:
        if not extend:
            raise UserError(
                f"{root} holds results of a different study text (sha256 "
                f"{str(manifest.get('study_hash'))[:12]}, this file {study.hash[:12]}); "
                "rename the study, choose another --out, or pass --extend if this text still "
                "contains every run held there; nothing was overwritten")
        foreign = sorted(inspect(root).done - set(ids))
        if foreign:
            raise UserError(
                f"{root}: --extend needs every run held there in this study, but "
                f"{len(foreign)} of them are not (e.g. run {foreign[0]}: a changed seed, "
                "count or parameter changes run ids); nothing was overwritten")
        return Store(root, study, ids, manifest, extend_from=str(manifest["study_hash"]))
    if files and not manifest:
        raise UserError(f"{root} holds run files but no {MANIFEST}; refusing to mix results")
    if manifest and manifest["run_ids"] != ids:
        raise UserError(f"{root}: its manifest plans other runs than this study expands to "
                        "(same text, other package version?); use another --out")
    if files and not (resume or extend):
        raise UserError(f"{root} already holds results of this study ({len(files)} files); "
                        "pass --resume to run only the missing runs")
    return Store(root, study, ids, manifest)


# --- loading -----------------------------------------------------------------------------------

@dataclass
class Results:
    """A results folder read for analysis: the tidy frame, the manifest, and warnings.

    ``constants`` (a lean read only, else no columns): one row holding the parameter
    columns that :func:`read` left out of ``frame`` because every run has the same value
    (dtype as in a full frame); ``columns``: the full frame's column names, in order.
    """

    frame: pd.DataFrame
    manifest: dict[str, Any]
    warnings: list[str]
    inspection: Inspection
    constants: pd.DataFrame = field(default_factory=pd.DataFrame)
    columns: tuple[str, ...] = ()


def read(directory: str | Path, skip_bad: bool = False, lean: bool = False) -> Results:
    """Verify and load a results folder; collect what a report of it must warn about.

    ``lean``: leave out of the frame every parameter column outside :data:`SPEC_COLUMNS`
    whose value is the same for every run (``Results.constants`` holds them). A study
    varies few of its ~80 parameters, so the frame is about a third of the full one's
    size; the report reads results this way (docs/report.md, Speed).

    Raises:
        UserError: not a results folder, a malformed manifest, or files that fail
            verification (unless ``skip_bad``: then they are left out with a warning).
    """
    root = Path(directory)
    if not (root / MANIFEST).is_file() and not (root / RUNS).is_dir():
        raise UserError(f"{root}: not a results folder (no {MANIFEST}, no {RUNS}/)")
    found = inspect(root)
    if found.params_problem and found.units and any(u.fmt == FORMAT for u in found.units):
        raise UserError(f"{root}: {found.params_problem}; `tamerbench run <study> --resume` "
                        "rewrites it from the study text")
    warnings: list[str] = []
    if found.bad:
        listed = "; ".join(str(b) for b in found.bad[:5])
        more = f" and {len(found.bad) - 5} more" if len(found.bad) > 5 else ""
        if not skip_bad:
            raise UserError(f"{root}: {len(found.bad)} results file(s) fail verification "
                            f"({listed}{more}); `tamerbench run <study> --resume` sets them "
                            "aside and re-runs their runs, or pass --skip-bad to report without "
                            "them")
        warnings.append(f"{len(found.bad)} results file(s) fail verification and are left out "
                        f"of this report: {listed}{more}")
    frame, constants, columns = _assemble(found, lean)
    warnings += _warnings(found, frame, columns)
    return Results(frame, found.manifest, warnings, found, constants, columns)


def broadcast(constants: pd.DataFrame, n: int) -> dict[str, Any]:
    """Each column of the one-row ``constants`` (a lean read's) repeated ``n`` times, dtype kept."""
    zeros = np.zeros(n, dtype=np.intp)
    return {c: pd.Series(constants[c].array.take(zeros), copy=False) for c in constants.columns}


def load(directory: str | Path, skip_bad: bool = False) -> pd.DataFrame:
    """All verified runs of a results folder as one tidy frame: one row per (run, episode).

    Runs appear in the study's order (conditions, then replicates), episodes in order;
    columns as :data:`COLUMNS`, then each run's extra arrays, then the flattened parameters.
    An empty study gives an empty frame with the :data:`COLUMNS`. Format-1 folders load too.

    Raises:
        UserError: see :func:`read`.
    """
    return read(directory, skip_bad=skip_bad).frame


def _assemble(found: Inspection, lean: bool = False
              ) -> tuple[pd.DataFrame, pd.DataFrame, tuple[str, ...]]:
    """The episode frame, its left-out constant columns (lean) and the full column order."""
    if not found.units:
        return pd.DataFrame(columns=list(COLUMNS)), pd.DataFrame(), COLUMNS
    params = found.params.to_pandas() if found.params is not None else None
    old = [u for u in found.units if u.fmt != FORMAT]
    if old:
        rows = _old_params(old)
        params = rows if params is None else pd.concat(
            [params, rows[~rows["run_id"].isin(params["run_id"])]], ignore_index=True)
    assert params is not None
    order = {r: i for i, r in enumerate(found.manifest.get("run_ids", []))}
    params = params.iloc[np.argsort([order.get(r, len(order)) for r in params["run_id"]],
                                    kind="stable")].reset_index(drop=True)
    episodes = _episode_table(found.units, set(params.columns) - {"run_id"})
    index = pc.index_in(episodes.column("run_id"), value_set=pa.array(params["run_id"]))
    assert index.null_count == 0, "every verified run has a parameter row"
    run = np.asarray(index.to_numpy(zero_copy_only=False), dtype=np.int64)
    rows = np.lexsort((episodes.column("episode").to_numpy(), run))
    run = run[rows]
    eps = _take_rows(episodes.drop_columns(["run_id"]), rows).to_pandas()
    # Columns are taken as arrays of their own dtype (one take each): converting string
    # columns to numpy objects and back costs more than the rest of the load. Rows are
    # sorted by run, so a parameter column is its values repeated by the runs' episode
    # counts (numpy columns: np.repeat, much faster than a take); object columns are
    # passed as object Series, which pandas does not scan to infer a type.
    counts = np.bincount(run, minlength=len(params))
    nulls = np.empty(len(run), dtype=object)  # one all-None array shared by every null column:
    # copy-on-write (pandas >= 3) copies it before any write, so sharing it is safe

    def spread(c: str) -> Any:
        col = params[c]
        if isinstance(col.dtype, np.dtype):
            if col.dtype != object:
                return np.repeat(col.to_numpy(), counts)
            empty = all(v is None for v in col)  # a null column: numpy fills with None
            values = nulls if empty else np.repeat(col.to_numpy(), counts)
            return pd.Series(values, dtype=object, copy=False)
        if pd.api.types.is_string_dtype(col.dtype) and len(col) \
                and col.nunique(dropna=False) == 1 and col.iloc[0] is not None:
            # a string constant over the study: repeated by pyarrow, not gathered row by row
            kind = pa.array(col.iloc[:1]).type
            return pd.array(pa.repeat(pa.scalar(col.iloc[0], kind), len(run)), dtype=col.dtype)
        return col.array.take(run)

    columns: dict[str, Any] = {}
    for c in SPEC_COLUMNS:
        columns[c] = spread(c) if c in params else np.full(len(run), None)
    columns |= {c: eps[c].array for c in eps.columns}
    rest = [c for c in params.columns if c not in SPEC_COLUMNS]
    names = (*columns, *rest)
    constant = [c for c in rest if params[c].nunique(dropna=False) <= 1] if lean else []
    columns |= {c: spread(c) for c in rest if c not in constant}
    return (pd.DataFrame(columns, copy=False),
            params[constant].iloc[:1].reset_index(drop=True), names)


def _take_rows(table: pa.Table, rows: np.ndarray) -> pa.Table:
    """``table.take(rows)``, as slices where ``rows`` runs through consecutive rows.

    A run's episodes are stored together and in order, so the rows sorted by run are a few
    thousand stretches of the files: slicing them is zero-copy, where a take gathers every
    value of every column (on ``paper-seq-mc`` 0.06-0.09 s against 0.13-0.78 s). The
    table is the same; a permutation of many short stretches is taken as before.
    """
    breaks = np.flatnonzero(np.diff(rows) != 1) + 1
    if not len(rows) or len(breaks) > len(rows) // 16:
        return table.take(pa.array(rows))
    starts, ends = np.r_[0, breaks], np.r_[breaks, len(rows)]
    return pa.concat_tables([table.slice(int(rows[a]), int(b - a))
                             for a, b in zip(starts, ends, strict=True)])


def _episode_table(units: list[Unit], param_names: set[str]) -> pa.Table:
    tables = []
    for u in units:
        t = u.table.replace_schema_metadata({})
        if u.fmt != FORMAT:
            t = t.drop_columns([c for c in t.column_names
                                if c in param_names or c in SPEC_COLUMNS and c != "run_id"])
        tables.append(t)
    table = pa.concat_tables(tables, promote_options="permissive")
    names = ["run_id", *RECORD_COLUMNS]
    return table.select(names + [c for c in table.column_names if c not in names])


def _old_params(units: list[Unit]) -> pd.DataFrame:
    """Parameter rows of format-1 runs (their first row), types inferred once over all."""
    table = pa.concat_tables([u.table.slice(0, 1).replace_schema_metadata({}) for u in units],
                             promote_options="permissive")
    keep = [c for c in table.column_names if c in SPEC_COLUMNS or _looks_like_param(c)]
    return pd.DataFrame({c: table.column(c).to_pylist() for c in keep})


@functools.cache
def _param_names() -> frozenset[str]:
    return frozenset(param_columns(RunSpec()))


def _looks_like_param(name: str) -> bool:
    return name in _param_names() or name.split("_", 1)[0] in NESTED


def _warnings(found: Inspection, frame: pd.DataFrame, columns: Sequence[str] = ()) -> list[str]:
    """What a report of these results must say at its top (``columns``: the full frame's)."""
    m, out = found.manifest, []
    planned = len(m.get("run_ids", [])) or len(found.done)
    done = frame["run_id"].nunique() if len(frame) else 0
    holder = lock_holder(found.root)
    if holder:
        out.append(f"UNFINISHED: the study is still running (pid {holder.get('pid')} on "
                   f"{holder.get('host')}); this report covers {done} of {planned} runs")
    elif done < planned:
        out.append(f"UNFINISHED: {done} of {planned} runs have results (manifest status "
                   f"{m.get('status', '?')!r}); `tamerbench run <study> --resume` runs the rest")
    failed = [f for s in m.get("sessions", [])[-1:] for f in s.get("failures", []) or []
              if isinstance(f, dict) and f.get("run_id") not in found.done]
    if failed:
        out.append(f"{len(failed)} run(s) failed in the last session and are missing "
                   f"(first: {failed[0].get('run_id')} {failed[0].get('condition', '')!r})")
    versions = {s.get("package_version") for s in m.get("sessions", [])} | \
        {u.version for u in found.units if u.version}
    versions.discard(None)
    if m and not versions:
        versions = {m.get("package_version")}
    other = sorted(str(v) for v in versions if v != tamerbench.__version__)
    if other:
        out.append(f"written by tamerbench {', '.join(other)}; this is "
                   f"{tamerbench.__version__}: parameters and defaults may differ")
    commits = {s.get("git_commit") for s in m.get("sessions", []) if s.get("git_commit")}
    if len(commits) > 1:
        out.append(f"runs were computed by {len(commits)} different commits "
                   f"({', '.join(sorted(c[:10] for c in commits))})")
    out += _column_warnings(found.units, frame, columns)
    return out


def _column_warnings(units: list[Unit], frame: pd.DataFrame,
                     columns: Sequence[str] = ()) -> list[str]:
    """Parameter columns absent from the frame, and record columns absent from some files.

    A record column counts as missing for the runs of a file whose table lacks it, not for
    runs that stored NaN in it (no Ĥ, no phase 1: a value, not a gap). ``columns``: the
    full frame's column names where ``frame`` is lean (default: its own).
    """
    if frame.empty:
        return []
    names = list(columns) or list(frame.columns)
    missing = [c for c in sorted(_param_names()) if c not in names]
    out = [f"columns missing (results of another package version?): {', '.join(missing[:8])}"
           + (f" and {len(missing) - 8} more" if len(missing) > 8 else "")] if missing else []
    extras = [c for c in names if c not in COLUMNS and c not in _param_names()]
    runs = frame["run_id"].nunique()
    for c in extras:
        empty = sum(len(u.runs) for u in units if c not in u.table.column_names)
        if empty:
            out.append(f"column {c!r} is missing in {empty} of {runs} runs (left empty)")
    return out


def remove_stale_temporaries(root: Path) -> None:
    """Delete ``.*.tmp`` files left by a killed writer (never whole files)."""
    for folder in (root, root / EPISODES, root / RUNS):
        for stale in folder.glob(".*.tmp") if folder.is_dir() else ():
            stale.unlink(missing_ok=True)


__all__ = ["COLUMNS", "RECORD_COLUMNS", "SPEC_COLUMNS", "Inspection", "Lock", "Results",
           "Store", "atomic_write", "check_arrays", "checksum", "inspect", "load",
           "load_manifest", "lock_holder", "open_store", "param_columns", "read", "run_frame",
           "run_files", "set_aside"]
