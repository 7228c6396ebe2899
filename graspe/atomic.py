"""Files written atomically, readable as a plain ``open()`` would leave them.

Every result file of the project (data set shards and manifests, checkpoints, caches, tables, figures,
generated URDFs) is written through a temporary file in the target's folder and renamed into place
(:func:`os.replace`), so a crash never leaves half a file where a reader looks. :func:`tempfile.mkstemp`
creates that temporary file readable by its owner only (mode 0600); before the rename it gets the mode a
plain ``open(path, "w")`` would give (0666 less the process's umask), so that results on a shared
machine stay readable by the others who read them.
"""

from __future__ import annotations

import functools
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

__all__ = ["write_atomic", "write_bytes_atomic"]


@functools.cache
def _file_mode() -> int:
    """0666 less the umask (read once: the umask can only be read by setting it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomic(
    path: str | os.PathLike[str],
    write: Callable[[IO[bytes]], Any],
    *,
    fsync: bool = False,
    suffix: str = ".tmp",
) -> Path:
    """Call ``write(file)`` on a temporary binary file next to ``path``, then rename it into place.

    Args:
        path: The file to (re)place; its folder is created.
        write: Writes the content to the open file.
        fsync: Flush the content to the disk before the rename (data that must survive a power loss).
        suffix: Suffix of the temporary name (a writer that infers the format from it needs the real one).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    try:
        if hasattr(os, "fchmod"):
            os.fchmod(fd, _file_mode())
        with os.fdopen(fd, "wb") as f:
            write(f)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`write_atomic`)."""
    return write_atomic(path, lambda f: f.write(data))
