"""Atomic writes: whole files or none, with the permissions a plain open() gives."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from graspe.atomic import write_atomic, write_bytes_atomic


def test_an_atomic_file_gets_the_mode_open_would_give(tmp_path: Path) -> None:
    """The result is readable as a plain ``open(path, "w")`` leaves a file (0666 less the umask), not
    owner-only as the temporary file starts out; its folder is created."""
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    out = write_bytes_atomic(tmp_path / "sub" / "result.json", b"{}\n")
    assert out.read_bytes() == b"{}\n"
    assert stat.S_IMODE(out.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)
    synced = write_atomic(tmp_path / "synced.bin", lambda f: f.write(b"abc"), fsync=True)
    assert synced.read_bytes() == b"abc" and stat.S_IMODE(synced.stat().st_mode) & 0o044 == 0o044 & ~_umask()


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    """A writer that raises leaves the previous content in place and no temporary file behind."""
    target = write_bytes_atomic(tmp_path / "table.csv", b"old")

    def boom(f: object) -> None:
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(target, boom)
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["table.csv"]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
