"""Process settings that make the CPU inference cycle fast and steady.

A cycle allocates and frees several tensors of about a megabyte each (the K candidate graphs W,
their normalisation, the attention of the GAT layer). With glibc's default settings the heap's
top is trimmed back to the operating system after every cycle, and the next cycle page-faults
the same memory in again: on the cpu profile that cost about 1.4 ms of an 11 ms cycle, all of
it in the A-GNN (measured with ``graspe bench inference``). :func:`keep_heap_pad` asks glibc to
keep a pad of freed memory at the heap's top instead (``M_TOP_PAD``, as the environment variable
``MALLOC_TOP_PAD_`` would), which removes those faults; it costs at most that much resident
memory. It also fixes the size from which glibc maps a block of its own (``M_MMAP_THRESHOLD``) at
the same 32 MiB: glibc moves that threshold with the blocks a process frees, and after ONNX
Runtime's sessions had run (``runtime="onnxruntime"``) TrajNet's 10 MB first feature map came from
fresh pages every cycle, 13 ms for the paper profile's 16 candidates against 6 ms from the heap.
On other C libraries it does nothing.

The planning cycle runs two threads in one process: the encoders on the caller's thread, the
reliabilities and the planner's LiDAR geometry on a second one. Every PyTorch operation called from
Python holds the interpreter lock while it is dispatched, so the encoders' hundred-odd small
operations and the second thread's numpy code kept waiting for each other: the encoders took
6.3 ms beside the second thread against 4.9 ms alone. :class:`FrozenTraces` runs a module as a
frozen TorchScript trace instead, whose whole forward runs in C++ with the lock released (the
cpu-profile planning cycle: 11.3 -> 8.5 ms, with bit-identical outputs).

The ``paper`` profile's encoders are bound by arithmetic (ResNet18 at full width on 320 x 240).
:class:`CastEncoder` runs an encoder in bfloat16 (``GraspePredictor(precision="bfloat16")``): its
weights and inputs in bfloat16, its output back in float32, so the graph and the head are unchanged.
On a CPU with bfloat16 dot products (``avx512_bf16``, AMX; :func:`cpu_bf16`) oneDNN's kernels do
about twice the work a second; elsewhere they are emulated and may be slower.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import logging
import sys
import warnings
from typing import Any

import torch
from torch import Tensor, nn

from graspe.fusion.choices import PRECISIONS

__all__ = [
    "HEAP_PAD_BYTES", "PRECISIONS", "CastEncoder", "FrozenTraces", "Traced", "cpu_bf16", "keep_heap_pad",
]

_log = logging.getLogger(__name__)

HEAP_PAD_BYTES = 32 * 1024 * 1024
"""Freed memory kept at the heap's top (32 MiB: a few cycles' worth of the paper profile's tensors)."""

_M_TOP_PAD = -2  # glibc's mallopt parameter numbers (malloc.h)
_M_MMAP_THRESHOLD = -3


@functools.cache
def keep_heap_pad(pad_bytes: int = HEAP_PAD_BYTES) -> bool:
    """Keep ``pad_bytes`` of freed memory at the top of the heap, and serve blocks below that size
    from the heap (glibc); once per process and size.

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
    return bool(mallopt(_M_TOP_PAD, int(pad_bytes))) and bool(mallopt(_M_MMAP_THRESHOLD, int(pad_bytes)))


class FrozenTraces:
    """Frozen TorchScript traces of inference modules, made on first use, one per input shape.

    ``traces(name, module, *inputs)`` returns ``module(*inputs)``: the first call for a given
    ``name`` and input shapes and dtypes traces ``module`` on those inputs
    (:func:`torch.jit.trace`, then :func:`torch.jit.freeze`) and keeps the trace only if its
    output is bit-identical to the module's own; later calls run the trace, which holds the
    interpreter lock only to enter and leave it. A module whose tracing fails, or whose trace
    differs, keeps running as it is (logged once).

    A trace records one path through ``forward``: only modules whose control flow depends on the
    inputs' shapes and dtypes alone (never on their values) may be given here. The traces freeze
    the weights as they are at tracing time, so a change to a module's weights needs a new
    instance. Copies (``pickle``, ``copy.deepcopy``) start without traces and make their own.

    Args:
        enabled: ``False`` runs every module as it is (the reference the traces are tested against).
        max_traces: Input shapes traced at most; calls with further shapes run the modules as they
            are (a caller that varies K every cycle does not grow the cache without bound).
        skip: Names of modules that always run as they are (those that leave PyTorch, such as an
            ONNX Runtime session, whose trace would record its output as a constant).
    """

    def __init__(self, enabled: bool = True, max_traces: int = 32, skip: tuple[str, ...] = ()) -> None:
        self.enabled = enabled
        self.max_traces = max_traces
        self.skip = tuple(skip)
        self._cache: dict[tuple[Any, ...], Any] = {}

    def __getstate__(self) -> dict[str, Any]:
        return {"enabled": self.enabled, "max_traces": self.max_traces, "skip": self.skip, "_cache": {}}

    def traced(self) -> list[str]:
        """Names of the modules that run as traces (once per input shape)."""
        return sorted(key[0] for key, fn in self._cache.items() if isinstance(fn, torch.jit.ScriptModule))

    def __call__(self, name: str, module: nn.Module, *inputs: Tensor) -> Tensor:
        if not self.enabled or name in self.skip:
            return module(*inputs)
        key = (name, *((tuple(t.shape), t.dtype) for t in inputs))
        fn = self._cache.get(key)
        if fn is None:
            if len(self._cache) >= self.max_traces:
                return module(*inputs)
            fn, out = self._trace(name, module, inputs)
            self._cache[key] = fn
            return out
        return fn(*inputs)

    @staticmethod
    def _trace(name: str, module: nn.Module, inputs: tuple[Tensor, ...]) -> tuple[Any, Tensor]:
        """The trace of ``module`` on ``inputs`` (or ``module`` itself) and the module's own output."""
        expected = module(*inputs)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # TracerWarning, and TorchScript's deprecation notice
                traced = torch.jit.freeze(torch.jit.trace(module.eval(), inputs, check_trace=False),
                                          optimize_numerics=False)
                got = traced(*inputs)
        except Exception as exc:  # any failure leaves the module running as it is
            _log.warning("FrozenTraces: %s runs untraced: tracing failed (%s)", name, exc)
            return module, expected
        if not (isinstance(got, Tensor) and got.dtype == expected.dtype and torch.equal(got, expected)):
            _log.warning("FrozenTraces: %s runs untraced: its trace's output differs", name)
            return module, expected
        return traced, expected


class Traced(nn.Module):
    """``module`` run through ``traces`` under ``name``: a :class:`FrozenTraces` entry as a module,
    for code that is handed a module to run (the obstacle segmenter's ``runner``).

    Args:
        traces: The traces (the predictor's, so that its copies make their own).
        name: The module's name among them.
        module: The module, in eval mode; its control flow may depend only on the inputs' shapes.
    """

    def __init__(self, traces: FrozenTraces, name: str, module: nn.Module) -> None:
        super().__init__()
        self.traces = traces
        self.name = name
        self.module = module.eval()

    def forward(self, *inputs: Tensor) -> Tensor:
        return self.traces(self.name, self.module, *inputs)


class CastEncoder(nn.Module):
    """``module`` run in ``dtype``: its weights converted once, its inputs cast on the way in and
    its output cast back to float32 on the way out (one module, so that a trace holds the casts).
    Inputs that are not floating point (ImgNet's uint8 image) or ``None`` (TrajNet without an
    extra input) are passed as they are: the module scales them in its own dtype.

    Args:
        module: The encoder (converted in place; pass a copy to keep the original).
        dtype: ``torch.bfloat16`` (or any floating dtype).
    """

    def __init__(self, module: nn.Module, dtype: torch.dtype) -> None:
        super().__init__()
        self.module = module.to(dtype)
        self.dtype = dtype

    def forward(self, *inputs: Tensor | None) -> Tensor:
        cast = (x.to(self.dtype) if x is not None and x.is_floating_point() else x for x in inputs)
        out: Tensor = self.module(*cast)
        return out.float()


@functools.cache
def cpu_bf16() -> bool | None:
    """Whether this CPU has bfloat16 dot-product instructions (``avx512_bf16`` or ``amx_bf16`` in
    ``/proc/cpuinfo``); ``None`` where that file is not there to ask."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return bool(flags & {"avx512_bf16", "amx_bf16"})
    except OSError:
        return None
    return False
