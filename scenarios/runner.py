"""One scenario episode: a method drives the simulated Spot from the scenario's start to its goal.

The episode record (one JSON line of ``graspe run`` / ``graspe reproduce``) holds:

- the task (scenario, method, trial, seed, mode, realtime, planner, runtime) and ``key``;
- ``success`` (goal within d_th, no collision, fall or stuck), ``failure`` (``None``, ``collision:<tag>``,
  ``fall``, ``stuck``, ``timeout``, ``planner stalled: ...`` or ``planner error: ...``), ``time_s``;
- ``path_length_m`` (of the true trajectory), ``straight_line_m``, ``norm_length`` (their ratio);
- ``fp``, ``fn``, ``negatives``, ``positives``, ``fpr``, ``fnr``: each cycle's predictions of every
  candidate against the privileged labels at the true pose (``None`` without a predictor), with the
  paper's e_th gate (a candidate is predicted traversable if min(E_hat) >= e_th, and is traversable if
  its label vector is all ones);
- ``cycle_ms``: each cycle's latency from sensor data in to velocity out [ms];
- ``trajectory``: the true ``(x, y)`` at each cycle, and ``cycles``: a compact per-cycle log (time,
  r_img, r_point, chosen (v, w), mode, and the predicted and true traversability bit strings).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from graspe.interfaces import TraversabilityPredictor
from graspe.params import GraphParams, PlannerParams
from scenarios.methods import get_method
from scenarios.sweep import EpisodeTask, task_fields

if TYPE_CHECKING:
    from graspe.fusion.model import GraspePredictor
    from graspe.fusion.prior import GeometryPriorParams
    from graspe.fusion.tagger import ReturnTagger
    from graspe.interfaces import LidarScan
    from graspe.planner.dwa import Decision
    from harness.worlds.world import World

__all__ = ["TRUE_TAGS_ROW", "cycle_trace", "describe_prior", "load_predictor", "prior_difference",
           "run_episode", "tagger_free_steps"]


@lru_cache(maxsize=8)
def _cached_predictor(path: str, mtime: float, threads: int, runtime: str = "torch") -> GraspePredictor:
    import torch

    from graspe.fusion.checkpoint import load_checkpoint

    torch.set_num_threads(threads)
    return load_checkpoint(path).predictor(runtime=runtime)


def describe_prior(prior: GeometryPriorParams) -> str:
    """The rows a model's geometric prior holds, in words (`` with the geometric prior of two rows``)."""
    if not prior.enabled:
        return " without the geometric prior"
    wide = prior.wide_margin_m
    rows = " of two rows" if wide is None else f" and a {wide:g} m wide row"
    tagged = f" and tagged rows (a tagger of {prior.tagger_features} features)"
    return (" with the geometric prior" + rows + (tagged if prior.tagged else "")
            + (" and camera rows" if prior.camera else "")
            + (" and level rows at " + ", ".join(f"{v:g}" for v in prior.tagged_levels)
               if prior.tagged_levels else "")
            + (f" and a near-body row at {prior.near_body_m:g} m" if prior.near_body_m is not None else "")
            + (f" and a memory row of {prior.memory_s:g} s" if prior.memory_s is not None else "")
            + (f" and the memory row's points at a {prior.memory_margin_m:g} m margin"
               if prior.memory_margin_m is not None else "")
            + (" and r_img and r_point beside the rows" if prior.reliabilities else ""))


def prior_difference(wanted: GeometryPriorParams, held: GeometryPriorParams) -> str:
    """The fields in which two priors differ, as `` (GeometryPriorParams.F: A wanted, B held)``, for
    those the words of :func:`describe_prior` do not tell apart ("" when they do, or when the priors
    are equal)."""
    if wanted == held or describe_prior(wanted) != describe_prior(held):
        return ""
    fields = [f"{f.name}: {getattr(wanted, f.name)!r} wanted, {getattr(held, f.name)!r} held"
              for f in dataclasses.fields(wanted) if getattr(wanted, f.name) != getattr(held, f.name)]
    return " (GeometryPriorParams." + "; ".join(fields) + ")"


def load_predictor(method_name: str, models_dir: str | os.PathLike[str] | None = None,
                   threads: int = 1, runtime: str = "torch") -> TraversabilityPredictor | None:
    """The predictor of a method from its shipped checkpoint (``None`` for a method without one),
    its encoders run by ``runtime`` (``torch`` or ``onnxruntime``).

    Raises:
        HarnessError: If the checkpoint file is missing (with the command that makes it), or holds
            another model than the method's (variant, geometric prior).
    """
    from harness.errors import HarnessError

    method = get_method(method_name)
    path = method.checkpoint(Path(models_dir) if models_dir else None)
    if path is None:
        return None
    if not path.exists():
        raise HarnessError(f"method {method_name!r} needs the checkpoint {path}, which is missing; "
                           f"train it with `graspe train {method.train_flags} --out {path}`")
    predictor = _cached_predictor(str(path), path.stat().st_mtime, threads, runtime)
    net = predictor.net

    if (net.variant, net.prior) != (method.variant, method.prior):
        wanted, held = describe_prior(method.prior), describe_prior(net.prior)
        raise HarnessError(
            f"method {method_name!r} needs a {method.variant} model{wanted}, but {path} holds a "
            f"{net.variant} model{held}{prior_difference(method.prior, net.prior)}; train one with "
            f"`graspe train {method.train_flags} --out {path}`")
    return predictor


def _round(v: float | None, nd: int = 3) -> float | None:
    return None if v is None else round(float(v), nd)


def _start_pose(task: EpisodeTask, start: tuple[float, float, float]) -> tuple[float, float, float]:
    """The scenario's start with a small seeded jitter (+-0.3 m across, +-0.1 rad) per trial."""
    rng = np.random.default_rng([task.seed, 7])
    x, y, yaw = start
    return (x, y + float(rng.uniform(-0.3, 0.3)), yaw + float(rng.uniform(-0.1, 0.1)))


def run_episode(task: EpisodeTask, models_dir: str | None = None, threads: int = 1,
                trace: Callable[[dict[str, Any]], None] | None = None,
                taggers: Mapping[str, ReturnTagger] | None = None, true_tags: bool = False) -> dict[str, Any]:
    """Run one episode and return its record (see the module docstring).

    ``trace``, when given, receives one dict per planner cycle with everything behind the decision
    (:func:`cycle_trace`), for ``graspe trace``. With ``taggers`` (name: tagger) or ``true_tags``, each
    traced cycle the model scored also holds ``tagger_free_steps``: the tagged check of the prior (the
    planner's margin, the returns marked at the tagger's threshold) run on the cycle's scan with each
    of those taggers, and with ``true_tags`` with the returns the simulator tags as trees, bushes or
    rocks (:func:`tagger_free_steps`). Neither changes what the robot does.

    Raises:
        ValueError: If ``taggers`` or ``true_tags`` is given without ``trace``, or for a method without
            a model.
    """
    from graspe.planner.dwa import DWAConfig, DWAPlanner
    from graspe.planner.navigator import CycleRecord, Navigator
    from harness.sensor_models.camera import CameraConfig
    from harness.sensor_models.odometry import OdometryConfig
    from harness.sim_base import SimConfig
    from harness.sim_world import SimWorld
    from harness.worlds.ground_truth import StuckDetector, WorldIndex, collides, label_candidates
    from scenarios.registry import get_scenario

    scenario = get_scenario(task.scenario)
    world = scenario.build_world()
    index = WorldIndex(world)
    predictor = load_predictor(task.method, models_dir, threads, task.runtime)
    checked = dict(taggers or {})
    if (checked or true_tags) and (trace is None or predictor is None):
        raise ValueError(f"run_episode: other taggers' rows need a trace and a method with a model "
                         f"(method {task.method})")
    graph, gate = GraphParams(), PlannerParams().e_th
    start = _start_pose(task, scenario.start)
    sim = SimConfig(robot="spot", mode=task.mode, start_xy_yaw=start, seed=task.seed)  # type: ignore[arg-type]
    record: dict[str, Any] = task_fields(task)
    counts = {"fp": 0, "fn": 0, "negatives": 0, "positives": 0}
    trajectory: list[list[float]] = []
    cycles: list[dict[str, Any]] = []
    latencies: list[float] = []
    stuck = StuckDetector()
    wall0 = time.perf_counter()

    # The camera renders at the planner's 10 Hz (frames between cycles are never seen by the planner) and
    # only for methods that use it; odometry drift as a well-calibrated legged robot's (0.3 % scale).
    camera = CameraConfig(period_s=0.1, latency_s=0.03)
    odometry = OdometryConfig(linear_scale_sigma=0.003, yaw_scale_sigma=0.003)
    with SimWorld(world, sim, camera=camera, odometry=odometry, seed=task.seed,
                  use_camera=predictor is not None) as env:
        env.run_for(0.2)  # first frame and scan delivered

        def true_xy_yaw() -> tuple[float, float, float]:
            p = env.true_pose()
            return (p.x, p.y, p.yaw)

        def check_failure() -> str | None:
            x, y, yaw = true_xy_yaw()
            tag = collides(index, x, y, yaw)
            if tag is not None:
                return f"collision:{tag.name.lower()}"
            if not bool(index.inside_bounds(np.array([[x, y, yaw]]))[0]):
                return "out of bounds"
            if env.base.fallen:
                return "fall"
            cmd = env.base.active_command()
            if stuck.update(env.now(), x, y, 0.0 if cmd is None else cmd.v_x):
                return "stuck"
            return None

        def on_cycle(rec: CycleRecord) -> None:
            d = rec.decision
            pose = true_xy_yaw()
            trajectory.append([round(pose[0], 3), round(pose[1], 3)])
            latencies.append(1000.0 * rec.latency_s)
            entry: dict[str, Any] = {"t": round(rec.time_s, 2), "r_img": _round(d.r_img),
                                     "r_point": _round(d.r_point), "v": round(d.v_mps, 3),
                                     "w": round(d.w_radps, 3), "mode": d.mode}
            labels = None  # the privileged E_t of every candidate, when the counts or the trace need it
            cand = np.array([[c.v_mps, c.w_radps] for c in d.candidates], dtype=np.float64).reshape(-1, 2)
            if len(d.candidates) and (d.e_hat is not None or trace is not None):
                labels = label_candidates(index, pose, cand, graph.horizon, graph.step_dt_s)
            if d.e_hat is not None and labels is not None:
                truth = labels.min(axis=1) >= 1.0
                pred = np.asarray(d.e_hat).min(axis=1) >= gate
                counts["fp"] += int(np.sum(pred & ~truth))
                counts["fn"] += int(np.sum(~pred & truth))
                counts["negatives"] += int(np.sum(~truth))
                counts["positives"] += int(np.sum(truth))
                entry["pred"] = "".join("1" if b else "0" for b in pred)
                entry["true"] = "".join("1" if b else "0" for b in truth)
            cycles.append(entry)
            if trace is not None:
                # the predictor's prior of this cycle: it resets it on each call, and E_hat says it was called
                rows = getattr(predictor, "last_prior", None)
                prior = None
                if rows is not None and d.e_hat is not None and rows.shape[0] == len(d.candidates):
                    prior = prior_free_steps(rows, predictor.net.prior.checks)  # type: ignore[union-attr]
                entry = cycle_trace(rec.time_s, pose, d, labels, world, prior)
                scan = getattr(predictor, "last_scan", None)
                if (checked or true_tags) and d.e_hat is not None and scan is not None and labels is not None:
                    lid = env.latest_lidar  # the scan's own capture, unless a newer one came meanwhile
                    tags = lid.tags if true_tags and lid is not None and lid.scan is scan else None
                    entry["tagger_free_steps"] = tagger_free_steps(scan, cand, checked, tags, graph.horizon,
                                                                   graph.step_dt_s)
                trace(entry)

        planner = DWAPlanner(DWAConfig.preset(task.planner))
        if task.realtime:
            from harness.realtime import RealTimeRunner

            with RealTimeRunner(env) as runner:
                ctrl = runner.controller()

                def check_locked() -> str | None:
                    with runner.lock:
                        return check_failure()

                def wait_until(t: float) -> None:
                    runner.wait_until(t)

                nav = Navigator(ctrl, ctrl, planner, predictor, mode="realtime",  # type: ignore[arg-type]
                                wait_until=wait_until, keep_records=False)
                result = nav.run_episode(scenario.goal, task.timeout_s, on_cycle=on_cycle,
                                         check_failure=check_locked)
        else:
            nav = Navigator(env, env, planner, predictor, advance=env.run_for, keep_records=False)
            result = nav.run_episode(scenario.goal, task.timeout_s, on_cycle=on_cycle,
                                     check_failure=check_failure)
        final = true_xy_yaw()

    pts = np.array([list(start[:2]), *trajectory, list(final[:2])], dtype=np.float64)
    path = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    straight = math.dist(start[:2], scenario.goal)
    # the navigator stops on odometry; the true position must be within d_th plus what 0.3 % drift
    # gives over the way (0.25 m)
    reached = math.dist(final[:2], scenario.goal) <= PlannerParams().d_th + 0.25
    success = bool(result.reached and result.failure is None and reached)
    has_pred = predictor is not None
    record.update(
        success=success,
        failure=None if success else (result.failure or "not reached"),
        time_s=round(result.time_s, 3), wall_s=round(time.perf_counter() - wall0, 3),
        path_length_m=round(path, 3), straight_line_m=round(straight, 3),
        norm_length=round(path / straight, 4),
        **counts,
        fpr=(counts["fp"] / counts["negatives"]) if has_pred and counts["negatives"] else None,
        fnr=(counts["fn"] / counts["positives"]) if has_pred and counts["positives"] else None,
        cycle_ms=[round(v, 2) for v in latencies],
        trajectory=[*trajectory, [round(final[0], 3), round(final[1], 3)]],
        cycles=cycles,
        goal=list(scenario.goal), start=list(start),
    )
    return record


def prior_free_steps(rows: np.ndarray, checks: tuple[str, ...]) -> dict[str, list[int]]:
    """Per check of a geometric prior, per candidate, how many of its T steps the check leaves free
    before the first contact (T: free through the horizon), from the prior's ``(K, C T)`` rows
    (:func:`~graspe.fusion.prior.geometry_prior`; C = ``len(checks)``)."""
    r = np.asarray(rows).reshape(rows.shape[0], len(checks), -1) < 1.0  # True from the first contact on
    steps = np.where(r.any(axis=2), r.argmax(axis=2), r.shape[2])
    return {name: steps[:, i].tolist() for i, name in enumerate(checks)}


TRUE_TAGS_ROW = "true tags"
"""The name of :func:`tagger_free_steps`' row of the simulator's own tags."""


def tagger_free_steps(scan: LidarScan, candidates: np.ndarray, taggers: Mapping[str, ReturnTagger],
                      tags: np.ndarray | None, horizon: int, step_dt_s: float) -> dict[str, list[int]]:
    """Per tagger (and, with the scan's ground-truth ``tags`` ``(R, C)``, for :data:`TRUE_TAGS_ROW`), per
    candidate ``(K, 2)``, the free steps of the geometric prior's tagged check on ``scan``: the
    planner's default footprint and margin against the obstacle returns the tagger marks at its
    threshold (or that lie on trees, bushes and rocks by ``tags``), as :func:`prior_free_steps` counts
    them. A model's own tagger gives its ``tagged_returns`` row."""
    from graspe.planner.config import DWAConfig
    from graspe.planner.geometry import collision_index, obstacle_cells, predict_trajectory, solid_returns
    from harness.worlds.objects import NON_PLIABLE

    cfg = DWAConfig()
    rows, cols, xy, z = obstacle_cells(scan, cfg)
    trajectories = predict_trajectory(np.asarray(candidates, np.float64).reshape(-1, 2),
                                      np.arange(1, horizon + 1) * float(step_dt_s))
    marked: dict[str, np.ndarray] = {}
    if taggers:
        solid = solid_returns(scan, rows, cols, cfg)
        for name, tagger in taggers.items():
            marked[name] = xy[tagger.tag_returns(scan, rows, cols, xy, z, solid)[0]]
    if tags is not None:
        hard = np.isin(np.asarray(tags)[rows, cols], np.array([int(t) for t in NON_PLIABLE]))
        marked[TRUE_TAGS_ROW] = xy[hard]
    return {name: np.minimum(collision_index(trajectories, pts, cfg), horizon).astype(int).tolist()
            for name, pts in marked.items()}


def cycle_trace(time_s: float, pose: tuple[float, float, float], decision: Decision,
                labels: np.ndarray | None, world: World,
                prior: dict[str, list[int]] | None = None) -> dict[str, Any]:
    """One planner cycle in full: the true pose, the decision with every candidate's terms, E_hat and
    timings (:meth:`~graspe.planner.dwa.Decision.to_dict`), each candidate's privileged label vector
    ``labels`` at the true pose (``(K, T)``, ``None`` without candidates), the nearest obstacles, and
    for a model with the geometric prior each check's free steps per candidate (``prior_free_steps``,
    :func:`prior_free_steps`).

    ``nearest`` lists the three non-pliable objects whose centres lie nearest the robot: tag, centre
    ``(x, y)``, shape, size and the distance between the centres [m].
    """
    entry: dict[str, Any] = {"t": round(time_s, 3), "true_pose": [round(float(v), 4) for v in pose],
                             "decision": decision.to_dict(candidates=True)}
    if labels is not None:
        entry["labels"] = np.asarray(labels).round(3).tolist()
    x, y = pose[0], pose[1]
    near = sorted(
        ((math.hypot(o.position[0] - x, o.position[1] - y), o) for o in world.objects if not o.pliable),
        key=lambda pair: pair[0],
    )[:3]
    entry["nearest"] = [
        {"tag": o.tag.name.lower(), "xy": [round(o.position[0], 3), round(o.position[1], 3)],
         "shape": o.shape, "size": [round(v, 3) for v in o.size], "distance_m": round(d, 3)}
        for d, o in near
    ]
    if prior is not None:
        entry["prior_free_steps"] = prior
    return entry


def episode_worker(task: EpisodeTask) -> dict[str, Any]:
    """Top-level, picklable episode function for process pools and Ray (one torch thread each)."""
    try:
        return run_episode(task, os.environ.get("GRASPE_MODELS_DIR"), threads=1)
    except Exception as exc:  # a broken episode is a logged failure, never a crashed sweep
        rec = task_fields(task)
        rec.update(success=False, failure=f"episode error: {type(exc).__name__}: {exc}", time_s=0.0,
                   path_length_m=0.0, straight_line_m=0.0, norm_length=0.0, fp=0, fn=0, negatives=0,
                   positives=0, fpr=None, fnr=None, cycle_ms=[], trajectory=[], cycles=[])
        return rec

