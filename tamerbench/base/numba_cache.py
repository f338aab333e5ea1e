"""Numba's on-disk cache, kept in a folder keyed by the package's source code.

``@njit(cache=True)`` invalidates a cached function only when *its own* file changes;
a caller compiled against an older version of a function in another module keeps the
old machine code. Keying the cache folder by a digest of every source file that compiled
code can see rules that out, after an edit or an upgrade alike. The harness and report
modules, and the Python-only trainer modules (:data:`UNCOMPILED`; the knowledge tables are
data handed to the kernels), hold no compiled code and no constant a kernel reads, so
editing them keeps the cache warm. ``NUMBA_CACHE_DIR``, when
set, wins; if the cache folder cannot be created, numba's default (``__pycache__``)
stays in use.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]

#: Package files and folders (relative paths) that compiled code never reads; the test
#: ``test_uncompiled_modules_hold_no_compiled_code`` checks that none of them uses numba.
UNCOMPILED = (
    "report",
    "cli.py",
    "results.py",
    "bench.py",
    "base/atomic.py",
    "base/gym_ids.py",
    "trainers/__init__.py",
    "trainers/knowledge.py",
    "trainers/presets.py",
    "trainers/population.py",
    "calibration.py",
    "live",
    "harness",
)


def _seen_by_compiled_code(rel: str) -> bool:
    return not any(rel == u or rel.startswith(u + "/") for u in UNCOMPILED)


def source_digest(root: Path = PACKAGE) -> str:
    """16 hex digits of SHA-256 over the paths and bytes of ``root``'s compiled-visible ``*.py``."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if not _seen_by_compiled_code(rel):
            continue
        h.update(rel.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def folder() -> Path:
    """The cache folder compiled code uses: ``NUMBA_CACHE_DIR`` if set, else the digest's."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "tamerbench" / "numba" / source_digest()


def configure() -> None:
    """Point numba's cache at ``$XDG_CACHE_HOME/tamerbench/numba/<source digest>``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    from numba.core import config

    path = folder()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    config.CACHE_DIR = str(path)


def adopt(src: Path) -> int:
    """Copy into :func:`folder` the cache files of ``src`` that it lacks; return how many.

    ``src`` is a ``NUMBA_CACHE_DIR`` filled by the same source (numba lays both out alike).
    Each file appears whole (written aside, then renamed) and files already there are
    kept, so processes using the folder meanwhile are safe.
    """
    dst = folder()
    copied = 0
    for path in sorted(src.rglob("*")):
        target = dst / path.relative_to(src)
        if not path.is_file() or target.exists():
            continue
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
            tmp.write_bytes(path.read_bytes())
            os.replace(tmp, target)
        except OSError:
            continue
        copied += 1
    return copied
