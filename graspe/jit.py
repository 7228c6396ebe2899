"""Compiled loops for the scan's work in a planning cycle (numba).

A planning cycle's LiDAR work (the footprint checks, the return tagger's features) is loops over small
arrays: numpy runs it as many short calls that each hold the interpreter lock, so the planner's side
thread and the encoders on the caller's thread took turns instead of running side by side. A
:func:`kernel` is compiled once (cached on disk beside its module, so a new process loads it in a
fraction of a second), runs without the lock, and keeps IEEE arithmetic as written (no fused
multiply-adds, no reassociation): the kernels give the numpy code's results to the bit, which their
tests check against plain numpy restatements. Division by zero gives numpy's inf and NaN, not an
exception. Transcendental functions are left to numpy by the callers (numpy's vectorised ``sin`` and
``cos`` may round differently from the C library's).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

__all__ = ["kernel"]

F = TypeVar("F", bound=Callable[..., Any])


def kernel(fn: F) -> F:
    """``fn`` compiled in nopython mode, without the interpreter lock, cached on disk, numpy's error
    model."""
    return cast(F, numba.njit(cache=True, nogil=True, error_model="numpy", fastmath=False)(fn))
