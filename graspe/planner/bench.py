"""Planning-cycle benchmark: sensor data in, velocity command out (Algorithm 1, one cycle).

A cycle is :meth:`~graspe.planner.dwa.DWAPlanner.plan` on a raw observation: the dynamic window,
the predictor on every candidate in one batch (reliability, encoders, graph, A-GNN), the LiDAR
geometry (obstacle points, free distances, V_a), the objective and the e_th gate. Without a
predictor it is the LiDAR-only DWA. The observations are the synthetic ones of
:func:`~graspe.fusion.synthetic.synthetic_observation` (a 320 x 240 image, a 16 x 1800 scan of
trees, rocks and grass); eight are cycled through, with the goal 15 m ahead and 2 m to the left.
The velocity shaping that follows (ruckig, once per control tick) is not part of the cycle.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from graspe.fusion.synthetic import synthetic_observation
from graspe.interfaces import TraversabilityPredictor
from graspe.planner.dwa import DWAPlanner

__all__ = ["bench_planning"]


def bench_planning(
    planner: DWAPlanner,
    predictor: TraversabilityPredictor | None,
    repeats: int = 50,
    warmup: int = 5,
    seed: int = 0,
) -> dict[str, Any]:
    """Median planning cycle of ``planner`` with ``predictor`` (``None``: the LiDAR-only DWA).

    Returns:
        ``cycle_ms`` (median wall time of ``plan``), ``cycle_ms_p90``, ``rate_hz``, ``candidates``
        (K of the window), ``repeats``, ``modes`` (decision modes seen, with counts), ``stages_ms``
        (median planner stages) and ``prediction_stages_ms`` (median predictor stages).
    """
    if repeats < 1 or warmup < 0:
        raise ValueError(f"bench_planning: expected repeats >= 1 and warmup >= 0 (got {repeats}, {warmup})")
    rng = np.random.default_rng(seed)
    obs = [synthetic_observation(rng, stamp_s=float(i)) for i in range(8)]
    goal = (15.0, 2.0)
    cycles: list[float] = []
    stages: list[dict[str, float]] = []
    pred_stages: list[dict[str, float]] = []
    modes: dict[str, int] = {}
    k = 0
    for i in range(warmup + repeats):
        planner.reset()  # every observation is a fresh start (no fallback run carried over)
        t0 = time.perf_counter()
        d = planner.plan(obs[i % len(obs)], goal, predictor)
        dt = (time.perf_counter() - t0) * 1e3
        if i >= warmup:
            cycles.append(dt)
            stages.append(d.timings_ms)
            pred_stages.append(d.prediction_timings_ms)
            modes[d.mode] = modes.get(d.mode, 0) + 1
            k = len(d.candidates)
    cycle = float(np.median(cycles))

    def medians(rows: list[dict[str, float]]) -> dict[str, float]:
        keys = sorted({key for r in rows for key in r})
        return {key: round(float(np.median([r.get(key, 0.0) for r in rows])), 3) for key in keys}

    return {
        "candidates": k,
        "repeats": int(repeats),
        "cycle_ms": round(cycle, 3),
        "cycle_ms_p90": round(float(np.percentile(cycles, 90)), 3),
        "rate_hz": round(1000.0 / cycle, 2),
        "modes": modes,
        "stages_ms": medians(stages),
        "prediction_stages_ms": medians(pred_stages),
    }
