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
from graspe.fusion.runtime import cpu_bf16
from graspe.fusion.synthetic import DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT, synthetic_observation
from graspe.interfaces import Observation
from graspe.params import PlannerParams

__all__ = ["bench_inference", "compare_predictors", "untrained_predictor"]


def untrained_predictor(
    profile: str = "cpu", variant: str = "graspe", seed: int = 0, precision: str = "float32",
    runtime: str | None = None,
) -> GraspePredictor:
    """A predictor with random weights (same cost as a trained one) and the default camera geometry."""
    with torch.random.fork_rng(devices=[]):  # seeded weights; the caller's global RNG untouched
        torch.manual_seed(seed)
        net = GraspeNet(get_profile(profile), variant)
    return GraspePredictor(
        net, SensorGeometry(DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT), precision=precision,
        runtime=runtime,
    )


def _observations(
    rng: np.random.Generator, n: int, candidates: int
) -> tuple[list[Observation], list[np.ndarray]]:
    """``n`` synthetic observations, each with its own ``candidates`` random (v, w)."""
    obs = [synthetic_observation(rng, stamp_s=float(i)) for i in range(n)]
    cands = [
        np.column_stack([rng.uniform(0.0, 1.5, candidates), rng.uniform(-1.0, 1.0, candidates)]).astype(
            np.float32
        )
        for _ in range(n)
    ]
    return obs, cands


def compare_predictors(
    predictor: GraspePredictor, reference: GraspePredictor, candidates: int = 16, n: int = 8,
    seed: int = 0, e_th: float = PlannerParams().e_th,
) -> dict[str, Any]:
    """How far ``predictor``'s E_hat is from ``reference``'s on the synthetic observations of
    :func:`bench_inference` (the same seed gives the same observations): ``max_abs_diff`` and
    ``mean_abs_diff`` of E_hat, and ``gate_flips``, the candidates whose ``min(E_hat) >= e_th``
    differs, of ``gate_candidates``."""
    obs, cands = _observations(np.random.default_rng(seed), n, candidates)
    diffs, flips = [], 0
    for o, c in zip(obs, cands, strict=True):
        a, b = predictor.predict(o, c).e_hat, reference.predict(o, c).e_hat
        diffs.append(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)))
        flips += int(np.sum((a.min(axis=1) >= e_th) != (b.min(axis=1) >= e_th)))
    d = np.concatenate([x.ravel() for x in diffs])
    return {
        "max_abs_diff": round(float(d.max()), 5),
        "mean_abs_diff": round(float(d.mean()), 5),
        "gate_flips": flips,
        "gate_candidates": n * candidates,
    }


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
        ``repeats``, ``precision`` and ``runtime`` (the encoders') and ``cpu_bf16``
        (:func:`~graspe.fusion.runtime.cpu_bf16`).
    """
    obs, cands = _observations(np.random.default_rng(seed), min(repeats + warmup, 8), candidates)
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
        "precision": predictor.precision,
        "runtime": predictor.runtime,
        "cpu_bf16": cpu_bf16(),
        "cycle_ms": round(cycle, 3),
        "cycle_ms_p90": round(float(np.percentile(cycles, 90)), 3),
        "rate_hz": round(1000.0 / cycle, 2),
        "stages_ms": {
            k: round(float(np.median([s.get(k, 0.0) for s in stages])), 3) for k in stages[0] if k != "total"
        },
    }
