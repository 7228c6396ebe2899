"""The host probe that the benchmarks report beside their timings."""

from __future__ import annotations

import math

import pytest
import torch

from graspe.hostprobe import cpu_name, host_probe, host_report


def test_probe_times_both_workloads_and_keeps_the_thread_count() -> None:
    """Both figures are positive and finite; the convolution runs on one thread and the process's
    torch thread count is what it was; repeats below one are refused by name."""
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        probe = host_probe(repeats=2)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
    assert set(probe) == {"python_ms", "conv_ms"}
    assert all(v > 0 and math.isfinite(v) for v in probe.values())
    with pytest.raises(ValueError, match="repeats"):
        host_probe(repeats=0)


def test_report_carries_the_cpu_and_both_probes() -> None:
    a, b = {"python_ms": 20.0, "conv_ms": 1.0}, {"python_ms": 25.0, "conv_ms": 1.2}
    r = host_report(a, b)
    assert r["cpu"] == cpu_name() != "" and r["logical_cpus"] >= 1
    assert r["probe_before"] == a and r["probe_after"] == b
    assert r["load_1m"] is None or r["load_1m"] >= 0
