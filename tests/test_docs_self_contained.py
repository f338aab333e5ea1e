"""The repository stands on its own: no text file points at files outside it.

Users of the package have only the repository. Facts the code relies on are stated in
``docs/``; the one allowed reference outside is the folder of the original human models,
``../shared/data/knox-mc-hhat`` (read at run time, never committed).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".ini", ".json", ".yaml", ".yml",
                 ".html", ".css", ".js", ".sh", ".rst"}
"""Suffixes scanned in the folders below (binary results and figures are not text)."""

FOLDERS = ("tamerbench", "docs", "studies", "tests")
"""Folders scanned recursively; ``README.md`` and ``reports/*.md`` are scanned too."""

# Built by concatenation so that this file does not match its own needles.
OUTSIDE_FILES = ("REFERENCE" + ".md", "DESIGN" + ".md")
SHARED = "../" + "shared"
ALLOWED_SHARED = SHARED + "/data/knox-mc-hhat"
SHARED_RE = re.compile(re.escape(SHARED) + r"(?!/data/knox-mc-hhat)")


def _in_scope(rel: str) -> bool:
    """Whether a repository-relative path is one of the scanned text files."""
    parts = rel.split("/")
    if rel == "README.md":
        return True
    if len(parts) == 2 and parts[0] == "reports" and parts[1].endswith(".md"):
        return True
    return parts[0] in FOLDERS and Path(rel).suffix in TEXT_SUFFIXES


def _scanned_files() -> list[Path]:
    """Tracked text files in scope (every file in scope when this is not a git checkout)."""
    try:
        out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        out = [p.relative_to(REPO).as_posix() for p in REPO.rglob("*") if p.is_file()]
    return [REPO / rel for rel in sorted(out) if _in_scope(rel) and (REPO / rel).is_file()]


def _offences(text: str) -> list[str]:
    """The forbidden references in ``text``: outside files and paths into the shared folder."""
    found = [name for name in OUTSIDE_FILES if name in text]
    found += [text[m.start():m.start() + 40].splitlines()[0] for m in SHARED_RE.finditer(text)]
    return found


def test_scan_covers_the_package_and_docs() -> None:
    files = {p.relative_to(REPO).as_posix() for p in _scanned_files()}
    assert {"README.md", "docs/engine.md", "tamerbench/engine/hhat.py",
            "studies/paper-seq-mc.toml"} <= files


def test_offence_detection() -> None:
    assert _offences("see " + OUTSIDE_FILES[0] + " §Dynamics") == [OUTSIDE_FILES[0]]
    assert _offences("(" + OUTSIDE_FILES[1] + ")") == [OUTSIDE_FILES[1]]
    assert _offences("read from " + SHARED + ", never copied") == [SHARED + ", never copied"]
    assert _offences(SHARED + "/seed/paper.pdf") == [SHARED + "/seed/paper.pdf"]
    assert _offences("../" + ALLOWED_SHARED + "/H1-100.model") == []
    assert _offences("models in " + ALLOWED_SHARED + "/") == []


def test_no_text_file_points_outside_the_repository() -> None:
    bad = []
    for path in _scanned_files():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for line_no, line in enumerate(text.splitlines(), 1):
            for offence in _offences(line):
                bad.append(f"{path.relative_to(REPO)}:{line_no}: {offence}")
    assert not bad, ("files point outside the repository (state the fact in docs/ instead; "
                     f"only {ALLOWED_SHARED} may be named):\n" + "\n".join(bad))


MACHINE_PATH_RE = re.compile(r"(?<![\w.~/-])/(?:tmp|home|root|work|Users|var|opt|mnt)/")
"""An absolute path into a machine's own folders (``/tmp/ray/session_...``, a home folder)."""


def test_committed_reports_name_no_machine_paths() -> None:
    """Generated reports travel with the repository: their provenance names no folder of
    the machine that made them (a Ray session folder is kept by its name only)."""
    assert MACHINE_PATH_RE.search("| /tmp/ray/session_2026-12-16_19-06-36 |")
    assert not MACHINE_PATH_RE.search("| session_2026-12-16_19-06-36 | 12 runs/s |")
    try:
        tracked = subprocess.run(["git", "ls-files", "reports"], cwd=REPO, capture_output=True,
                                 text=True, check=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        tracked = [p.relative_to(REPO).as_posix() for p in (REPO / "reports").rglob("*")]
    reports = [REPO / rel for rel in tracked if Path(rel).suffix in {".md", ".html", ".json"}]
    assert any(p.name == "report.md" for p in reports)
    bad = [f"{p.relative_to(REPO)}: {m.group(0)}..." for p in reports if p.is_file()
           for m in [MACHINE_PATH_RE.search(p.read_text(encoding="utf-8", errors="replace"))]
           if m]
    assert not bad, "committed reports name this machine's folders:\n" + "\n".join(bad)
