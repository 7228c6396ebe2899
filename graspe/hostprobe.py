"""How fast the host is at the moment a benchmark runs, so that timings taken at different hours compare.

A shared or virtual machine's speed drifts: on the 2-core hosts of this project a 10M-step Python loop
has taken 0.17 s in one hour and 0.93 s in another, and every timing with it. :func:`host_probe` times
two small fixed workloads, one per kind of work a planning cycle does:

- ``python_ms``: a 1M-step loop of the interpreter (the planner's and the prior's Python and small
  numpy calls follow it),
- ``conv_ms``: a 3 x 3 convolution of 16 to 16 channels over a 128 x 96 map on one torch thread (the
  encoders and the segmenter follow it),

each the median of a few runs. The benchmarks report a probe taken before and one taken after their
cycles (``host`` in their JSON), with the CPU's name, its logical cores and the one-minute load: a
timing whose probes moved between its start and end, or whose probes are far from another run's, was
taken on another host speed.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any

import numpy as np

__all__ = ["cpu_name", "host_probe", "host_report"]


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _python_loop(steps: int) -> None:
    total = 0
    for i in range(steps):
        total += i


def host_probe(repeats: int = 5) -> dict[str, float]:
    """Median ``python_ms`` and ``conv_ms`` over ``repeats`` runs (see the module's text).

    The convolution runs on one torch thread whatever the process's setting, which it restores.
    """
    import torch

    if repeats < 1:
        raise ValueError(f"host_probe: expected repeats >= 1 (got {repeats})")
    py: list[float] = []
    for _ in range(repeats):
        t = time.perf_counter()
        _python_loop(1_000_000)
        py.append((time.perf_counter() - t) * 1e3)
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(1, 16, 96, 128, generator=gen)
    w = torch.randn(16, 16, 3, 3, generator=gen)
    threads = torch.get_num_threads()
    conv: list[float] = []
    try:
        torch.set_num_threads(1)
        with torch.inference_mode():
            torch.nn.functional.conv2d(x, w, padding=1)  # first call: oneDNN's set-up
            for _ in range(repeats):
                t = time.perf_counter()
                for _ in range(10):
                    torch.nn.functional.conv2d(x, w, padding=1)
                conv.append((time.perf_counter() - t) * 1e3 / 10)
    finally:
        torch.set_num_threads(threads)
    return {"python_ms": round(float(np.median(py)), 3), "conv_ms": round(float(np.median(conv)), 3)}


def host_report(before: dict[str, float], after: dict[str, float]) -> dict[str, Any]:
    """The ``host`` object of a benchmark's JSON: the CPU, its logical cores, the one-minute load at
    the end, and the probes ``before`` and ``after`` the benchmark's cycles."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {
        "cpu": cpu_name(),
        "logical_cpus": os.cpu_count(),
        "load_1m": None if load is None else round(float(load), 2),
        "probe_before": before,
        "probe_after": after,
    }
