"""Inference benchmark: one control cycle of the prediction model, from a raw observation.

A cycle is what the planner waits for: reliability (r_img, r_point), preprocessing, the image,
point and velocity encoders, K trajectory images and TrajNet, the graph W and the A-GNN, for K
candidates in one batch. The observation is synthetic but of realistic size and content
(:func:`~graspe.fusion.synthetic.synthetic_observation`: a textured 320 x 240 image and a
16 x 1800 scan of trees, rocks and grass); eight of them, each with its own random candidates,
are cycled through, and nothing is cached between cycles.

On a machine whose cores are shared (the simulator, other jobs), start the process with
``OMP_WAIT_POLICY=PASSIVE``: torch's OpenMP threads otherwise spin while they wait, and with two
threads on two busy cores a cycle measured here took 200-1000 ms instead of 35-40 ms. The variable
is read when the OpenMP runtime loads, before any of this code runs.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from graspe.fusion.model import GraspeNet, GraspePredictor, SensorGeometry, get_profile
from graspe.fusion.synthetic import DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT, synthetic_observation

__all__ = ["bench_inference", "untrained_predictor"]


def untrained_predictor(profile: str = "cpu", variant: str = "graspe", seed: int = 0) -> GraspePredictor:
    """A predictor with random weights (same cost as a trained one) and the default camera geometry."""
    torch.manual_seed(seed)
    net = GraspeNet(get_profile(profile), variant)
    return GraspePredictor(net, SensorGeometry(DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT))


def bench_inference(
    predictor: GraspePredictor, candidates: int = 16, repeats: int = 30, warmup: int = 5, seed: int = 0
) -> dict[str, Any]:
    """Median cycle time of ``predictor`` on synthetic observations.

    Args:
        predictor: The predictor to time.
        candidates: K, candidates per cycle.
        repeats: Timed cycles.
        warmup: Untimed cycles first.
        seed: Seed of the synthetic observations and candidates.

    Returns:
        ``cycle_ms`` (median wall time of ``predict``), ``rate_hz``, ``cycle_ms_p90``,
        ``stages_ms`` (median per stage), ``threads``, ``profile``, ``variant``, ``candidates``,
        ``repeats``.
    """
    rng = np.random.default_rng(seed)
    obs = [synthetic_observation(rng, stamp_s=float(i)) for i in range(min(repeats + warmup, 8))]
    cands = [
        np.column_stack([rng.uniform(0.0, 1.5, candidates), rng.uniform(-1.0, 1.0, candidates)]).astype(
            np.float32
        )
        for _ in range(len(obs))
    ]
    cycles, stages = [], []
    for i in range(warmup + repeats):
        o, c = obs[i % len(obs)], cands[i % len(obs)]
        t0 = time.perf_counter()
        p = predictor.predict(o, c)
        dt = (time.perf_counter() - t0) * 1e3
        if i >= warmup:
            cycles.append(dt)
            stages.append(p.timings_ms)
    cycle = float(np.median(cycles))
    return {
        "profile": predictor.profile.name,
        "variant": predictor.net.variant,
        "candidates": int(candidates),
        "threads": torch.get_num_threads(),
        "repeats": int(repeats),
        "cycle_ms": round(cycle, 3),
        "cycle_ms_p90": round(float(np.percentile(cycles, 90)), 3),
        "rate_hz": round(1000.0 / cycle, 2),
        "stages_ms": {
            k: round(float(np.median([s.get(k, 0.0) for s in stages])), 3) for k in stages[0] if k != "total"
        },
    }
