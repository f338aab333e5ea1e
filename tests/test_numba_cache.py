import os
import re
import subprocess
import sys

from tamerbench.base.numba_cache import source_digest


def test_digest_changes_with_any_source_file(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    before = source_digest(tmp_path)
    assert source_digest(tmp_path) == before
    (tmp_path / "sub" / "b.py").write_text("y = 3\n")
    assert source_digest(tmp_path) != before


def test_cache_folder_is_keyed_by_the_source(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    code = ("import tamerbench.base.jit, numba.core.config as c; "
            "from tamerbench.base.numba_cache import source_digest; "
            "print(c.CACHE_DIR, source_digest())")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    cache_dir, digest = out.stdout.split()
    assert cache_dir == str(tmp_path / "tamerbench" / "numba" / digest)


def test_numba_cache_dir_wins(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "mine"))
    code = "import tamerbench.base.jit, numba.core.config as c; print(c.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == str(tmp_path / "mine")


def test_uncompiled_modules_hold_no_compiled_code():
    """Files left out of the cache key define no compiled function and use no numba."""
    from tamerbench.base.numba_cache import PACKAGE, _seen_by_compiled_code

    left_out = [p for p in PACKAGE.rglob("*.py")
                if not _seen_by_compiled_code(p.relative_to(PACKAGE).as_posix())]
    assert left_out
    pattern = re.compile(r"^\s*(@(kernel|runtime|njit|numba)|import numba|from numba)", re.M)
    for path in left_out:
        m = pattern.search(path.read_text())
        assert m is None, f"{path} uses {m and m[0]!r} but is left out of the cache key"


def test_editing_the_report_keeps_the_cache_key(tmp_path):
    (tmp_path / "sarsa.py").write_text("x = 1\n")
    (tmp_path / "report").mkdir()
    (tmp_path / "report" / "render.py").write_text("y = 2\n")
    before = source_digest(tmp_path)
    (tmp_path / "report" / "render.py").write_text("y = 3\n")
    assert source_digest(tmp_path) == before


def test_editing_the_trainer_knowledge_keeps_the_cache_key(tmp_path):
    """trainers/knowledge.py (Python and scipy only: its tables are data passed to the
    kernels) is left out of the key, so editing it does not recompile the engine."""
    (tmp_path / "trainers").mkdir()
    (tmp_path / "trainers" / "model.py").write_text("x = 1\n")
    (tmp_path / "trainers" / "knowledge.py").write_text("y = 2\n")
    before = source_digest(tmp_path)
    (tmp_path / "trainers" / "knowledge.py").write_text("y = 3\n")
    assert source_digest(tmp_path) == before
    (tmp_path / "trainers" / "model.py").write_text("x = 2\n")
    assert source_digest(tmp_path) != before


def test_adopt_copies_missing_cache_files_and_keeps_existing(tmp_path, monkeypatch):
    from tamerbench.base.numba_cache import adopt, folder

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "user"))
    src = tmp_path / "fresh"
    (src / "mod_abc").mkdir(parents=True)
    (src / "mod_abc" / "f-1.py311.nbi").write_bytes(b"index")
    (src / "mod_abc" / "f-1.py311.1.nbc").write_bytes(b"new data")
    (folder() / "mod_abc").mkdir(parents=True)
    (folder() / "mod_abc" / "f-1.py311.1.nbc").write_bytes(b"old data")
    assert adopt(src) == 1
    assert (folder() / "mod_abc" / "f-1.py311.nbi").read_bytes() == b"index"
    assert (folder() / "mod_abc" / "f-1.py311.1.nbc").read_bytes() == b"old data"
    assert sorted(p.name for p in folder().rglob("*")) == ["f-1.py311.1.nbc", "f-1.py311.nbi",
                                                           "mod_abc"]
