"""What perfect perception would give: the planner's collision check fed the ground truth's obstacles.

A learned traversability model is scored against privileged labels (:mod:`harness.worlds.ground_truth`)
that know every obstacle, seen or not. How far can any reading of the sensors get? This module replays
a collection (:func:`harness.collect.collect_world`: the same worlds, observations, candidates and
labels as ``graspe collect`` with the same settings) and scores, on each recorded observation, the
planner's own collision check (:func:`graspe.planner.geometry.collision_index`, scored as
:func:`graspe.fusion.evaluate.lidar_reference` scores it) given five sets of obstacle points:

``lidar``
    every LiDAR return between the ground and the robot's top, pliable or not (the LiDAR-only DWA;
    the same figures as ``graspe evaluate --lidar-reference``);
``lidar-solid``
    only the returns that lie on locally consistent surfaces (:func:`graspe.planner.geometry.solid_returns`,
    a reading of the scan alone: the returns scattered through grass are not solid);
``lidar-non-pliable``
    only the returns the ground truth tags as trees, bushes or rocks: a perfect classification of the
    points (``graspe evaluate --lidar-reference-non-pliable``);
``lidar-camera-non-pliable``
    those, and the clean render's tree, bush and rock pixels back-projected with their true depth: a
    perfect classification of everything either sensor shows (the lens occlusion of Scenario 2's
    leaves is not in the clean render; hanging leaves in the scene do hide what is behind them).
``lidar-camera-contact``
    the non-pliable returns, and the clean render's tree, bush and rock pixels placed where each
    column's run of them meets the ground (:func:`graspe.fusion.ground_contact.contact_points`): a
    perfect segmentation of the image read without depth, as a learnt segmenter would be read.
``lidar-non-pliable-memory``
    the non-pliable returns of this observation and of every earlier one of the drive, carried by the
    true pose: a perfect classification of the points with a perfect memory (what the geometric prior's
    memory row, :class:`graspe.fusion.prior.PriorMemory`, reaches for with the tagger's returns).

What ``lidar-camera-contact`` still passes are obstacles neither sensor shows at the observation: low
rocks under the lowest beam and outside the camera's view, trunks behind vegetation, obstacles the
candidate only turns towards. Its FPR bounds from below what any model of those two sensors can reach
at one observation with that check's footprint; each safety margin trades FPR for FNR. A memory of the
drive moves that bound: the trunk behind a leaf curtain was in view on the way in
(``lidar-non-pliable-memory``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from graspe.fusion.dataset import CONDITIONS, SPLITS, split_for_world_seed
from graspe.fusion.evaluate import collision_check_scores, evaluate_predictions, scan_without
from graspe.fusion.ground_contact import contact_points
from graspe.params import GraphParams, PlannerParams
from graspe.planner.config import DWAConfig
from graspe.planner.geometry import obstacle_points, obstacle_returns, predict_trajectory
from harness.collect import CollectConfig, collect_world, world_seed
from harness.pool import worker_pool
from harness.worlds.ground_truth import WorldIndex, auto_substeps, extrapolate
from harness.worlds.objects import NON_PLIABLE, PLIABLE, Tag

if TYPE_CHECKING:
    from graspe.interfaces import Observation
    from harness.sim_world import SimWorld

__all__ = ["CHECKS", "ceiling_indices", "perception_ceiling", "score_world"]

CHECKS: tuple[str, ...] = ("lidar", "lidar-solid", "lidar-non-pliable", "lidar-camera-non-pliable",
                           "lidar-camera-contact", "lidar-non-pliable-memory")
"""The point sets the check is given, from the sensors as they are to perfect perception."""

_PLIABLE_CODES = [int(t) for t in PLIABLE]
_OBSTACLE_CODES = [int(t) for t in NON_PLIABLE]


def ceiling_indices(cfg: CollectConfig, split: str = "test") -> list[int]:
    """Indices of the collection's worlds that fall into ``split`` (by world seed, as the data set's)."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    code = SPLITS.index(split)
    return [i for i in range(cfg.worlds) if split_for_world_seed(world_seed(cfg.seed, i)) == code]


def _first_obstacle_tags(index: WorldIndex, pose: tuple[float, float, float], cand: np.ndarray, t: int,
                         dt: float) -> np.ndarray:
    """``(K,)`` int8 tag of the first obstacle each candidate's footprint meets within the horizon
    (-1: none), along the labeller's own poses."""
    n_sub = auto_substeps(index, cand, dt)
    hits = index.first_hits(extrapolate(pose, cand, t, dt, n_sub).reshape(-1, 3)).reshape(len(cand), -1)
    first = np.where(hits >= 0, np.arange(hits.shape[1])[None, :], hits.shape[1]).min(axis=1)
    tags = np.full(len(cand), -1, dtype=np.int8)
    for k in np.flatnonzero(first < hits.shape[1]):
        tags[k] = int(index.world.objects[int(hits[k, first[k]])].tag)
    return tags


def score_world(cfg: CollectConfig, index: int, margins: Sequence[float]) -> dict[str, Any]:
    """Replay world ``index`` of the collection and score every check at every margin.

    Returns:
        ``{"index", "labels": (M, K, T), "condition": (M,), "obstacle": (M, K) tag of the first
        obstacle each candidate meets (-1: none), "scores": {(margin, check): (M, K, T)}}``.
    """
    configs = [DWAConfig(safety_margin_m=float(m)) for m in margins]
    dt = GraphParams().step_dt_s
    rows: list[tuple[np.ndarray, int, dict[tuple[float, str], np.ndarray], np.ndarray]] = []
    world_index: WorldIndex | None = None  # the labeller's index of the world, built on first use
    drive: dict[int, np.ndarray] = {}  # per margin: the drive's non-pliable returns so far, world frame

    def observe(env: SimWorld, obs: Observation, cand: np.ndarray, labels: np.ndarray, cond: int) -> None:
        nonlocal world_index
        lidar, camera = env.latest_lidar, env.latest_camera
        assert obs.lidar is not None and lidar is not None and camera is not None
        assert env.camera_model is not None
        t = labels.shape[1]
        c = np.asarray(cand, dtype=np.float64)
        trajectories = predict_trajectory(c, np.arange(1, t + 1) * dt)
        truth = scan_without(obs.lidar, np.isin(lidar.tags, _PLIABLE_CODES))
        mount = camera.frame.mount
        cam = env.camera_model.surface_points(camera.clean, _OBSTACLE_CODES) @ mount.rotation().T
        cam += mount.translation()
        contact = contact_points(np.isin(camera.clean.tags, _OBSTACLE_CODES), camera.frame.intrinsics, mount)
        scores: dict[tuple[float, str], np.ndarray] = {}
        true = env.true_pose()
        c_yaw, s_yaw = np.cos(true.yaw), np.sin(true.yaw)
        rot = np.array([[c_yaw, -s_yaw], [s_yaw, c_yaw]])
        for j, (margin, config) in enumerate(zip(margins, configs, strict=True)):
            low, high = config.obstacle_min_height_m, config.obstacle_max_height_m
            seen = cam[(cam[:, 2] > low) & (cam[:, 2] <= high), :2]
            truth_points = obstacle_points(truth, config)
            world_points = truth_points @ rot.T + np.array([true.x, true.y])
            drive[j] = np.concatenate([drive[j], world_points]) if j in drive else world_points
            remembered = (drive[j] - np.array([true.x, true.y])) @ rot  # into the footprint frame now
            every, solid, _ = obstacle_returns(obs.lidar, config)
            points = {
                "lidar": every,
                "lidar-solid": every[solid],
                "lidar-non-pliable": truth_points,
                "lidar-camera-non-pliable": np.concatenate([truth_points, seen]),
                "lidar-camera-contact": np.concatenate([truth_points, contact]),
                "lidar-non-pliable-memory": remembered,
            }
            for name, p in points.items():
                scores[(float(margin), name)] = collision_check_scores(trajectories, p, config, c[:, 0], t)
        world_index = world_index or WorldIndex(env.world)
        obstacle = _first_obstacle_tags(world_index, (true.x, true.y, true.yaw), c, t, dt)
        rows.append((np.asarray(labels, np.float32), int(cond), scores, obstacle))

    collect_world(cfg, index, None, on_observation=observe)
    keys = [(float(m), name) for m in margins for name in CHECKS]
    return {
        "index": index,
        "labels": np.stack([r[0] for r in rows]) if rows else np.zeros((0, cfg.candidates, 0), np.float32),
        "condition": np.array([r[1] for r in rows], dtype=np.int8),
        "obstacle": np.stack([r[3] for r in rows]) if rows else np.zeros((0, cfg.candidates), np.int8),
        "scores": {k: np.stack([r[2][k] for r in rows]) for k in keys} if rows else {},
    }


def _score_one(args: tuple[CollectConfig, int, tuple[float, ...]]) -> dict[str, Any]:
    return score_world(*args)


def perception_ceiling(
    cfg: CollectConfig,
    split: str = "test",
    margins: Sequence[float] = (DWAConfig().safety_margin_m,),
    max_worlds: int | None = None,
    workers: int = 2,
    on_world: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Rates of the checks (:data:`CHECKS`) at each safety margin on one split of a collection.

    Args:
        cfg: The collection (its seed, world count and settings pick the worlds and observations).
        split: Which worlds (``test``: those ``graspe evaluate --split test`` scores).
        margins: Safety margins of the check's footprint [m] (the planner's is 0.1).
        max_worlds: Score only the first this many worlds of the split.
        workers: Worker processes.
        on_world: Called with each finished world's index (progress).

    Returns:
        ``{"split", "worlds", "observations", "samples", "margins": {str(margin): {check: rates}}}``,
        the rates as :func:`~graspe.fusion.evaluate.evaluate_predictions` gives them, each with
        ``missed_by_obstacle``: per class of the first obstacle a failing candidate meets, how many
        such candidates the check passes (``passed``) of how many there are (``failing``).

    Raises:
        ValueError: If a margin is negative or no world of the collection falls into ``split``.
    """
    margins = tuple(float(m) for m in margins)
    if not margins or any(not (m >= 0.0) for m in margins):
        raise ValueError(f"perception_ceiling: expected non-negative safety margins (got {margins})")
    indices = ceiling_indices(cfg, split)[:max_worlds]
    if not indices:
        raise ValueError(f"perception_ceiling: none of the collection's {cfg.worlds} worlds is in {split!r}")
    jobs = [(cfg, i, margins) for i in indices]
    parts: list[dict[str, Any]] = []
    if workers <= 1:
        for job in jobs:
            parts.append(_score_one(job))
            if on_world is not None:
                on_world(job[1])
    else:
        with worker_pool(workers) as pool:
            for part in pool.map(_score_one, jobs):
                parts.append(part)
                if on_world is not None:
                    on_world(int(part["index"]))
    parts = [p for p in parts if len(p["labels"])]
    labels = np.concatenate([p["labels"] for p in parts])
    condition = np.concatenate([p["condition"] for p in parts])
    obstacle = np.concatenate([p["obstacle"] for p in parts])
    failing = labels.min(axis=2) < 1.0
    out: dict[str, Any] = {
        "split": split,
        "worlds": len(indices),
        "observations": int(labels.shape[0]),
        "samples": int(labels.shape[0] * labels.shape[1]),
        "conditions": list(CONDITIONS),
        "margins": {},
    }
    e_th = PlannerParams().e_th
    for m in margins:
        entries: dict[str, Any] = {}
        for name in CHECKS:
            scores = np.concatenate([p["scores"][(m, name)] for p in parts])
            rates = evaluate_predictions(scores, labels, condition, e_th)
            passed = failing & (scores.min(axis=2) >= e_th)
            rates["missed_by_obstacle"] = {
                Tag(code).name.lower(): {"passed": int((passed & (obstacle == code)).sum()),
                                         "failing": int((failing & (obstacle == code)).sum())}
                for code in sorted(_OBSTACLE_CODES)
            }
            entries[name] = rates
        out["margins"][str(m)] = entries
    return out
