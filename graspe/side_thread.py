"""A one-worker thread pool that survives pickling and forking, for work beside a planning cycle.

The predictor puts its points and reliabilities on such a thread, and the planner its LiDAR geometry.
A pool does not travel: a pickled copy starts without one, and so does a process forked after the
worker thread started (the inherited executor has no live thread, and a task queued on it would
never run). Both make their own on first use.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

__all__ = ["SideThread"]


class SideThread:
    """A lazily started one-worker :class:`~concurrent.futures.ThreadPoolExecutor`, one per process.

    Args:
        name: Prefix of the worker thread's name.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._pool: ThreadPoolExecutor | None = None
        self._pid = 0

    def __getstate__(self) -> dict[str, Any]:
        return {"name": self.name, "_pool": None, "_pid": 0}

    def executor(self) -> ThreadPoolExecutor:
        """The executor of this process (started on first use, and again in a forked child)."""
        if self._pool is None or self._pid != os.getpid():
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=self.name)
            self._pid = os.getpid()
        return self._pool
