"""The worker processes of parallel collections, sweeps and ceilings.

Workers start from a fork server, not by forking the caller: a process that has run a parallel torch
operation holds GNU OpenMP's thread pool, which does not survive ``fork``, and a forked child's first
parallel operation then waits for threads that do not exist (it hangs). A caller that trained or
evaluated a model before it starts a sweep would meet that. The fork server is a fresh process that
has run nothing, so its children start clean, and cheaply: they import the modules they need once each.
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes started by the fork server (by spawning where there is none).

    The functions and arguments submitted to it are pickled (as for any process pool), so they must
    be importable by name: module-level functions, not closures.
    """
    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method))
