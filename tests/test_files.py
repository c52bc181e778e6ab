"""Outputs are written under a temporary name, then renamed, with ordinary permissions."""

import os
import stat

import pytest

from armnav.support.files import atomic_path, write_text


def test_atomic_write_leaves_no_temporary_and_normal_mode(tmp_path):
    p = tmp_path / "a" / "out.txt"
    write_text(p, "hello")
    assert p.read_text() == "hello"
    assert os.listdir(p.parent) == ["out.txt"]
    mask = os.umask(0); os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask


def test_failed_write_leaves_old_file_untouched(tmp_path):
    p = tmp_path / "out.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("half")
            raise RuntimeError("boom")
    assert p.read_text() == "old"
    assert os.listdir(tmp_path) == ["out.txt"]
