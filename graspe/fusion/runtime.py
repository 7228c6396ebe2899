"""Process settings that make the CPU inference cycle fast and steady.

A cycle allocates and frees several tensors of about a megabyte each (the K candidate graphs W,
their normalisation, the attention of the GAT layer). With glibc's default settings the heap's
top is trimmed back to the operating system after every cycle, and the next cycle page-faults
the same memory in again: on the cpu profile that cost about 1.4 ms of an 11 ms cycle, all of
it in the A-GNN (measured with ``graspe bench inference``). :func:`keep_heap_pad` asks glibc to
keep a pad of freed memory at the heap's top instead (``M_TOP_PAD``, as the environment variable
``MALLOC_TOP_PAD_`` would), which removes those faults; it costs at most that much resident
memory. On other C libraries it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys

__all__ = ["HEAP_PAD_BYTES", "keep_heap_pad"]

HEAP_PAD_BYTES = 32 * 1024 * 1024
"""Freed memory kept at the heap's top (32 MiB: a few cycles' worth of the paper profile's tensors)."""

_M_TOP_PAD = -2  # glibc's mallopt parameter number (malloc.h)


@functools.cache
def keep_heap_pad(pad_bytes: int = HEAP_PAD_BYTES) -> bool:
    """Keep ``pad_bytes`` of freed memory at the top of the heap (glibc); once per process and size.

    Returns:
        Whether the setting was applied (False off Linux or where the C library has no ``mallopt``).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_TOP_PAD, int(pad_bytes)))
