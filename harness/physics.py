"""PyBullet clients: always an explicit client object, never the global connection."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

import pybullet
from pybullet_utils.bullet_client import BulletClient


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence the C-level stdout (PyBullet prints on connect and URDF import), so JSON stays clean."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real stdout (captured): nothing to silence
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def direct_client() -> BulletClient:
    """A new headless (DIRECT) PyBullet client."""
    with quiet_stdout():
        return BulletClient(connection_mode=pybullet.DIRECT)
