"""Command round trip through the Spot SDK to the simulated Spot (send to acknowledged).

:func:`bench_command_rtt` starts a simulated Spot in this process on a loopback port, connects
graspe's :class:`~graspe.robot.spot.SpotBase` through the unmodified SDK (TLS, token, lease, time
sync), stands the robot up and streams synchro velocity commands at ``rate_hz``. The round trip of
one command is the wall time of ``SpotBase.send`` (the SDK builds the request, converts the end
time, the server checks the lease, time sync and limits, hands the command to the body, answers;
the SDK checks the response), the figure a planner's latency budget sees.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from typing import Any

from graspe.interfaces import VelocityCommand
from graspe.robot.spot import SpotBase
from harness.sim_base import Mode
from harness.spot_sim.inprocess import simulated_spot


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))
    return ordered[index]


def bench_command_rtt(samples: int = 200, rate_hz: float = 50.0, mode: Mode = "ideal") -> dict[str, Any]:
    """Median and tail of the command round trip on loopback [ms], and the odometry read time.

    Args:
        samples: Velocity commands to time.
        rate_hz: Rate they are sent at [Hz].
        mode: Simulated body (``ideal`` or ``legged``).

    Returns:
        A JSON-ready dict (``median_ms``, ``p90_ms``, ``p99_ms``, ``max_ms``, ``odometry_median_ms``...).
    """
    period = 1.0 / rate_hz
    rtt_ms: list[float] = []
    odom_ms: list[float] = []
    with (
        tempfile.TemporaryDirectory(prefix="graspe-spot-rtt-") as cert_dir,
        simulated_spot(cert_dir, mode=mode, client={"client_name": "graspe-bench"}) as (server, spot_config),
    ):
        with SpotBase(spot_config) as spot:
            next_tick = time.monotonic()
            for i in range(samples):
                v = 0.3 if (i // 50) % 2 == 0 else -0.3  # back and forth: the robot stays near home
                command = VelocityCommand(v, 0.0, 0.0, spot.now() + 0.6)
                t0 = time.perf_counter()
                spot.send(command)
                rtt_ms.append((time.perf_counter() - t0) * 1e3)
                if i % 5 == 0:
                    t0 = time.perf_counter()
                    spot.odometry()
                    odom_ms.append((time.perf_counter() - t0) * 1e3)
                next_tick += period
                time.sleep(max(0.0, next_tick - time.monotonic()))
        stats = server.runner.stats() if server.runner is not None else None
    return {
        "bench": "spot-rtt",
        "what": (
            "SpotBase.send round trip to the simulated Spot over loopback TLS gRPC (send to acknowledged)"
        ),
        "mode": mode,
        "samples": samples,
        "rate_hz": rate_hz,
        "median_ms": round(statistics.median(rtt_ms), 3),
        "mean_ms": round(statistics.fmean(rtt_ms), 3),
        "p90_ms": round(_percentile(rtt_ms, 0.90), 3),
        "p99_ms": round(_percentile(rtt_ms, 0.99), 3),
        "max_ms": round(max(rtt_ms), 3),
        "odometry_median_ms": round(statistics.median(odom_ms), 3),
        "target_median_ms": 5.0,
        "meets_target": statistics.median(rtt_ms) <= 5.0,
        "sim_overruns": stats.overruns if stats is not None else None,
    }
