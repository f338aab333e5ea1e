"""Numba's on-disk cache, kept in a folder keyed by the package's source code.

``@njit(cache=True)`` invalidates a cached function only when *its own* file changes;
a caller compiled against an older version of a function in another module keeps the
old machine code. Keying the cache folder by a digest of every source file of the
package rules that out, after an edit or an upgrade alike. ``NUMBA_CACHE_DIR``, when
set, wins; if the cache folder cannot be created, numba's default (``__pycache__``)
stays in use.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def source_digest(root: Path = PACKAGE) -> str:
    """16 hex digits of SHA-256 over the relative paths and bytes of ``root``'s ``*.py``."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    """Point numba's cache at ``$XDG_CACHE_HOME/tamerbench/numba/<source digest>``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    from numba.core import config

    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = base / "tamerbench" / "numba" / source_digest()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    config.CACHE_DIR = str(folder)
