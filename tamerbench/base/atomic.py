"""Whole files only: the one way the package writes an output file.

:func:`atomic_write` writes through a temporary file in the target's folder, flushes it to
disk and moves it into place with ``os.replace``, so a reader sees either the old file (or
none) or the whole new one, never a part; on any error, Ctrl-C included, the temporary
file is removed and the target is untouched. The file gets the permissions a plain
``open(path, "w")`` would give it (``0o666`` less the process umask), not ``mkstemp``'s
private ``0o600``. Missing parent folders are created. Imports nothing of the package.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

_UMASK = os.umask(0)
os.umask(_UMASK)

Content = bytes | str | Callable[[IO[bytes]], None]


def atomic_write(path: str | os.PathLike[str], content: Content) -> None:
    """Write ``content`` (bytes, UTF-8 text, or ``write(binary_file)``) to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            if isinstance(content, str):
                fh.write(content.encode())
            elif isinstance(content, bytes):
                fh.write(content)
            else:
                content(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
