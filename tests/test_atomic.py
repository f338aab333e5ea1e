"""The one atomic-write helper: whole files, plain permissions, nothing left on failure."""

import os
import stat

import pytest

from tamerbench.base.atomic import atomic_write


@pytest.mark.parametrize("content", [b"abc", "abc", lambda fh: fh.write(b"abc")])
def test_writes_bytes_text_or_a_writer(tmp_path, content):
    target = tmp_path / "sub" / "f.txt"  # missing folders are made
    atomic_write(target, content)
    assert target.read_bytes() == b"abc"
    assert os.listdir(target.parent) == ["f.txt"]


def test_permissions_are_a_plain_open_files(tmp_path):
    umask = os.umask(0)
    os.umask(umask)
    atomic_write(tmp_path / "f", b"x")
    with open(tmp_path / "g", "wb") as fh:
        fh.write(b"x")
    mode = stat.S_IMODE((tmp_path / "f").stat().st_mode)
    assert mode == stat.S_IMODE((tmp_path / "g").stat().st_mode) == 0o666 & ~umask


def test_failure_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "f"
    target.write_bytes(b"old")

    def broken(fh):
        fh.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, broken)
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["f"]
