"""Reliability-aware Dynamic Window Approach (Section IV-G, Algorithm 1).

One planning cycle, in the paper's steps:

1. ``V_s`` (line 4, :func:`velocity_space`): all velocities ``v in [0, v_max]``, ``w in [-w_max, w_max]``.
2. ``V_d`` (line 6, :func:`dynamic_window`): the velocities reachable from the current ``(v, w)`` within
   ``Δt`` at the acceleration limits; :func:`sample_window` draws the K candidates of ``V_s ∩ V_d``.
3. :func:`predict_trajectory`: each candidate held for the horizon ``T Δt`` (closed-form arcs), the
   trajectory the heading is judged on and GrASPE scores.
4. ``V_a`` (line 12, :func:`admissible_velocities`): velocities from which the robot can stop before the
   nearest obstacle on its curve (Fox et al., 1997), with the obstacles the LiDAR returns above the
   ground (:func:`obstacle_points`) and, with ``memory_s`` (off by default; not in the paper), the
   remembered solid returns that no beam of the scan has since seen through (:class:`ObstacleMemory`:
   a low rock that the body hides from the rings once it is within about 2.5 m). The
   free path is measured along the curve of curvature ``w / v`` for a fixed length
   (:func:`predict_path`, :func:`obstacle_distance`), as Fox et al. do, so slowing down never pushes
   an obstacle past the time horizon and out of sight. The stopping distance is the candidate's own, as Fox
   et al. have it; with ``brake_from_current`` (off by default; not in the paper) a candidate slower
   than the robot is braked from the robot's speed, which V_d lets it be 0.3 m/s above.
5. ``Q = γ1 heading + γ2 vel + γ3 dist`` (lines 10, 14, :func:`objective`) with every term normalised to
   [0, 1] (:func:`heading_term`, :func:`velocity_term`, :func:`distance_term`). The weights follow the
   parameter table (γ2 velocity = 0.5, γ3 obstacle distance = 3.2), not Algorithm 1's printed order
   (DESIGN item 7). Algorithm 1 wraps Q in a smoothing σ; a monotone σ does not change the argmax, so it
   is left out and Q is reported as the plain weighted sum.
6. When ``r_point <= r_th`` (line 8) the point cloud is unreliable: ``V_a`` and the ``dist`` term are
   dropped and ``V_r = V_s ∩ V_d``; otherwise ``V_r = V_s ∩ V_d ∩ V_a``. With ``solid_va`` (off by
   default, :meth:`DWAConfig.cautious`; not in the paper) an unreliable scan keeps a V_a against
   its *solid* returns only (:func:`solid_returns`: returns whose neighbours along the ring form a
   consistent surface); the fallback's turn is checked against them with or without it
   (``solid_turn``). What makes a scan unreliable is scattering (tall grass puts each return at a
   random depth inside the patch), and scattered returns are what :func:`solid_returns` leaves
   out; but r_point also falls when the robot is close to any solid object, whose returns then fill
   the front half-plane while the range noise hides their planarity from the smoothness at that
   range. Dropping V_a there leaves only the gate
   between the robot and a trunk a metre away. With ``memory_va`` (off by default; not in the paper;
   the ``tracked-memory`` preset) an unreliable scan keeps a V_a against the obstacle memory's
   remembered returns alone (item 4), with ``memory_margin_m`` more margin: a low rock the rings no
   longer see.
7. Lines 16-24 take the best-Q velocity, ask GrASPE for its ``E_hat`` and, while ``min(E_hat) < e_th``,
   remove it and take the next. Here all K candidates are scored in **one** predictor call and the
   first candidate of ``V_r`` in descending-Q order that passes the gate is chosen
   (:func:`select_candidate`): the same command, one batch (DESIGN item 8; a test checks the equivalence
   with the one-at-a-time loop).
8. V_r holds only velocities that make progress (``v >= min_speed_mps``): turning in place always looks
   free and would win Q whenever the way ahead is blocked, a local minimum of DWA.
9. The LiDAR finds no admissible velocity at all while GrASPE passes some (``blocked_creep_mps``):
   a trusted scan among pliable vegetation puts returns all round the footprint, V_a empties and the
   reliability switch of line 8 never fires, since a few near returns do not lower r_point. Once the
   robot is down to a creep, V_a and ``dist`` are dropped for that cycle, as line 8 does for an
   unreliable scan, and GrASPE's gate chooses among the velocities no faster than the creep speed
   (mode ``lidar_blocked``). At speed an empty V_a still means braking: the robot first stops. With
   ``solid_va`` the creep velocities must still be admissible against the solid returns (item 6):
   stems and leaves, whose returns jitter, do not stop the creep, a rock or a trunk does.
10. No candidate passes (DESIGN item 9, :class:`DWAPlanner`): turn in place towards the heading with
   the best success probability (LiDAR-only DWA: the most open heading) for at most
   ``fallback_max_cycles`` cycles, then stop. The turn is checked against the scan's returns (an
   unreliable scan's solid ones, ``solid_turn``): when neither direction is free the robot stops.
   With ``turn_memory_s`` (not in the paper; the ``tracked-turn`` preset) those solid returns include
   the last seconds', since the solid test drops a near trunk's returns in some scans; with
   ``turn_scan_age`` the check counts the turn made since the scan was taken. With ``backoff_mps``
   (not in the paper, in no preset) a robot that may turn neither way backs straight up instead of
   standing, while the way back is admissible, for at most ``backoff_max_m``.

With ``predictor=None`` the planner is the LiDAR-only DWA of Fox et al. (the ``dwa`` baseline): every
return above the ground is an obstacle, ``V_a`` and the ``dist`` term are always on, and no scan (or a
stale one) means no candidate is admissible (the robot stops rather than drive blind).

Frames: candidates and trajectories are in the robot's footprint frame at the time of the observation
(x forward, y left); the goal is given in the odometry frame and turned into the footprint frame with
the observation's odometry pose.

Modules: the configuration, its presets and planner names are :mod:`graspe.planner.config`, the
windows, arcs, obstacle returns and collision checks :mod:`graspe.planner.geometry`, the obstacle
memory :mod:`graspe.planner.memory`; this module holds the cost terms, the decision record and
:class:`DWAPlanner`, and re-exports the others' public names.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np

from graspe.errors import InvalidSensorDataError, ParameterError
from graspe.interfaces import LidarScan, Observation, Prediction, TraversabilityPredictor, Twist
from graspe.params import PlannerParams
from graspe.planner.config import PLANNER_PRESETS, DWAConfig, planner_name
from graspe.planner.geometry import (
    Window,
    admissible_velocities,
    braking_distance,
    collision_index,
    dynamic_window,
    footprint_samples,
    obstacle_cells,
    obstacle_distance,
    obstacle_points,
    obstacle_returns,
    predict_path,
    predict_trajectory,
    sample_window,
    solid_returns,
    to_footprint,
    to_odometry,
    turn_clearance,
    velocity_space,
)
from graspe.planner.memory import ObstacleMemory
from graspe.side_thread import SideThread

if TYPE_CHECKING:
    from graspe.fusion.tagger import ReturnTagger

DecisionMode = Literal[
    "goal_reached",  # d_goal < d_th: stop (Algorithm 1, line 5)
    "best_q",  # the best-Q velocity of V_r (and it passed e_th, when a predictor is used)
    "e_th_gate",  # better-Q velocities failed min(E_hat) >= e_th; a lower-ranked one was chosen
    "lidar_blocked",  # V_a empty at a creep: GrASPE's gate chose a creep velocity without V_a
    "fallback_turn",  # nothing passed: turning in place towards the best heading
    "fallback_backoff",  # nothing passed, neither turn is safe: backing straight up (backoff_mps)
    "fallback_stop",  # nothing passed for too long, or turning is not safe: stop
    "invalid_odometry",  # odometry missing, stale or non-finite: stop
]


def heading_term(trajectories: np.ndarray, goal_xy: np.ndarray, d_th: float) -> np.ndarray:
    """heading(v, w) in [0, 1]: ``1 - |Δψ| / π`` (higher is better).

    Δψ is the angle between the robot's heading and the direction from its position to the goal
    (Fox et al.), taken at the end of the arc, or where the arc first enters the goal disc (radius d_th)
    if it does, so that an arc reaching the goal is judged by how it arrives, not by where it would
    go past the goal.

    Args:
        trajectories: ``(K, S, 3)`` poses in the footprint frame.
        goal_xy: Goal ``(2,)`` in the footprint frame [m].
        d_th: Goal-reaching distance [m].
    """
    gap = np.hypot(trajectories[..., 0] - goal_xy[0], trajectories[..., 1] - goal_xy[1])  # (K, S) [m]
    inside = gap < d_th
    s_last = trajectories.shape[1] - 1
    idx = np.where(inside.any(axis=1), inside.argmax(axis=1), s_last)
    pose = trajectories[np.arange(trajectories.shape[0]), idx]
    bearing = np.arctan2(goal_xy[1] - pose[:, 1], goal_xy[0] - pose[:, 0])
    err = np.abs(wrap_angle(bearing - pose[:, 2]))
    return 1.0 - err / math.pi


def velocity_term(candidates: np.ndarray, v_max_mps: float) -> np.ndarray:
    """vel(v, w) in [0, 1]: the forward velocity ``v / v_max``."""
    return np.clip(candidates[:, 0] / v_max_mps, 0.0, 1.0)


def distance_term(free_distance_m: np.ndarray, cap_m: float) -> np.ndarray:
    """dist(v, w) in [0, 1]: free path length on the arc ``min(dist, cap) / cap``."""
    return np.minimum(free_distance_m, cap_m) / cap_m


def objective(
    heading: np.ndarray, velocity: np.ndarray, distance: np.ndarray | None, weights: PlannerParams
) -> np.ndarray:
    """Q(v, w) (lines 10, 14): ``γ1 heading + γ2 vel [+ γ3 dist]``; without ``distance`` (unreliable
    point cloud, line 10) the dist term is left out."""
    q = weights.gamma_1 * heading + weights.gamma_2 * velocity
    if distance is not None:
        q = q + weights.gamma_3 * distance
    return q


def rank_candidates(q: np.ndarray, in_search_space: np.ndarray) -> np.ndarray:
    """Indices of V_r's candidates in descending Q (ties: lower index first, as ``argmax``)."""
    order = np.argsort(-q, kind="stable")
    return order[in_search_space[order]]


def select_candidate(
    q: np.ndarray, in_search_space: np.ndarray, e_min: np.ndarray | None, e_th: float
) -> tuple[int | None, int]:
    """Lines 16-24 in one batch: the best-Q candidate of V_r with ``min(E_hat) >= e_th``.

    Args:
        q: ``(K,)`` Q values.
        in_search_space: ``(K,)`` bool, membership of V_r.
        e_min: ``(K,)`` min over T of each candidate's E_hat, or ``None`` (no gate: LiDAR-only DWA).
        e_th: The success probability threshold e_th.

    Returns:
        The chosen index (``None`` when no candidate passes) and the number of better-Q candidates of
        V_r that the gate rejected before it.
    """
    order = rank_candidates(q, in_search_space)
    if e_min is None:
        return (int(order[0]), 0) if order.size else (None, 0)
    for rejected, idx in enumerate(order):
        if e_min[idx] >= e_th:
            return int(idx), rejected
    return None, int(order.size)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to [-π, π)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


# -- decision record ------------------------------------------------------------------------------
@dataclass(frozen=True)
class CandidateScore:
    """One candidate velocity and why it was (not) chosen.

    Attributes:
        v_mps, w_radps: The candidate ``(v, w)``.
        heading, velocity, distance: The normalised terms of Q, each in [0, 1] (``distance`` is
            reported even when the term is dropped from Q).
        q: Q(v, w) as used for the ranking (with ``success_weight`` min(E_hat) added).
        free_distance_m: Free path on the arc before the footprint meets an obstacle [m] (``inf``:
            free over the horizon).
        admissible: Whether it is in V_a (against the solid returns alone when an unreliable scan
            keeps V_a, ``DWAConfig.solid_va``).
        in_search_space: Whether it is in V_r (the set the choice is made from).
        e_min: min over T of its E_hat (``None`` without a predictor).
        passes_e_th: ``e_min >= e_th`` (``None`` without a predictor).
    """

    v_mps: float
    w_radps: float
    heading: float
    velocity: float
    distance: float
    q: float
    free_distance_m: float
    admissible: bool
    in_search_space: bool
    e_min: float | None
    passes_e_th: bool | None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict (``inf`` free distance becomes ``None``)."""
        d = dataclasses.asdict(self)
        if not math.isfinite(d["free_distance_m"]):
            d["free_distance_m"] = None
        return d


@dataclass(frozen=True)
class Decision:
    """The result of one planning cycle: the command and everything behind it.

    Attributes:
        v_mps, w_radps: The chosen velocity (finite, within V_s, or ``(-backoff_mps, 0)`` for the
            back-off; ``(0, 0)`` for a stop).
        mode: Which branch produced it (:data:`DecisionMode`).
        chosen: Index of the chosen candidate in ``candidates`` (``None`` for a stop or a fallback).
        candidates: Every candidate of ``V_s ∩ V_d`` with its terms.
        e_hat: ``(K, T)`` E_hat of every candidate, read-only (``None`` without a predictor).
        r_img, r_point: Reliabilities used (``None`` without a predictor; 0 for a missing or stale
            sensor).
        lidar_trusted: Whether V_a and the dist term were used (``r_point > r_th``, or no predictor).
        d_goal_m: Distance from the robot to the goal [m] (``nan`` with invalid odometry).
        rejected_by_e_th: Better-Q candidates of V_r that failed the e_th gate before the chosen one.
        fallback_cycles: Consecutive cycles without a passing candidate, this one included.
        stale: Inputs treated as missing this cycle: any of ``camera``, ``lidar``, ``odometry``.
        timings_ms: Planner wall time per stage [ms] (``predict`` is the predictor call, ``total``
            the whole plan).
        prediction_timings_ms: The predictor's own stage timings [ms].
    """

    v_mps: float
    w_radps: float
    mode: DecisionMode
    chosen: int | None
    candidates: tuple[CandidateScore, ...]
    e_hat: np.ndarray | None
    r_img: float | None
    r_point: float | None
    lidar_trusted: bool
    d_goal_m: float
    rejected_by_e_th: int
    fallback_cycles: int
    stale: tuple[str, ...]
    timings_ms: dict[str, float]
    prediction_timings_ms: dict[str, float]

    @property
    def twist(self) -> Twist:
        """The chosen velocity as a body twist (no lateral motion)."""
        return Twist(self.v_mps, 0.0, self.w_radps)

    @property
    def is_stop(self) -> bool:
        """Whether the command is a standstill."""
        return self.v_mps == 0.0 and self.w_radps == 0.0

    def to_dict(self, *, candidates: bool = True) -> dict[str, Any]:
        """A JSON-safe dict (E_hat as nested lists; candidates optional)."""
        out: dict[str, Any] = {
            "v_mps": self.v_mps,
            "w_radps": self.w_radps,
            "mode": self.mode,
            "chosen": self.chosen,
            "r_img": self.r_img,
            "r_point": self.r_point,
            "lidar_trusted": self.lidar_trusted,
            "d_goal_m": self.d_goal_m if math.isfinite(self.d_goal_m) else None,
            "rejected_by_e_th": self.rejected_by_e_th,
            "fallback_cycles": self.fallback_cycles,
            "stale": list(self.stale),
            "timings_ms": dict(self.timings_ms),
            "prediction_timings_ms": dict(self.prediction_timings_ms),
        }
        if candidates:
            out["candidates"] = [c.to_dict() for c in self.candidates]
            out["e_hat"] = None if self.e_hat is None else self.e_hat.tolist()
        return out


# -- the planner ----------------------------------------------------------------------------------
def _fresh(stamp_s: float, now_s: float, max_age_s: float) -> bool:
    return math.isfinite(stamp_s) and math.isfinite(now_s) and abs(now_s - stamp_s) <= max_age_s


def _finite_or(value: float, default: float) -> float:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else default


class _LidarHalf(NamedTuple):
    points: np.ndarray  # (N, 2) obstacle returns, footprint frame [m]
    free_d: np.ndarray  # (K,) free path against all of them [m]
    admissible: np.ndarray  # (K,) V_a against all of them
    solid_points: np.ndarray  # (M, 2) the solid ones (empty unless GrASPE with solid_va)
    remembered: np.ndarray  # (R, 2) the remembered returns (among ``points`` with memory_trusted)
    solid_mask: np.ndarray | None  # (N,) which of ``points`` are solid, when that was computed
    all_solid: bool  # every obstacle return is solid (then V_a against them is ``admissible``)
    ms: float
    speed: float  # the robot's forward speed V_a was computed at [m/s]


class DWAPlanner:
    """Algorithm 1 with batched GrASPE scoring and a documented fallback.

    The planner holds one piece of state: the count of consecutive cycles without a passing candidate
    (and the turning direction chosen when that run began). :meth:`reset` clears it.

    Fallback (DESIGN item 9), when no candidate of V_r passes:

    * turn in place at ``recovery_w_radps`` towards the end of the candidate arc with the highest
      ``min(E_hat)`` (LiDAR-only DWA: the longest free path), or towards the goal when that arc ends
      straight ahead. The direction is kept for the rest of the run so the turn sweeps every heading.
      Turning in place does not advance into terrain the predictor distrusts, and it shows both sensors
      a new view from which a candidate may pass; the paper saw the same search by rotation from DWA.
      When the LiDAR is trusted the turn itself must be admissible (it may not sweep the footprint into
      a new obstacle; the other direction is tried); otherwise stop.
    * after ``fallback_max_cycles`` cycles (one full turn by default) stop and stay stopped until a
      candidate passes again.

    With a predictor and ``overlap`` (the default), the LiDAR half of the cycle (obstacle points,
    free distances and angles, V_a) runs on a second thread while the predictor scores the
    candidates: the two do not depend on each other, and numpy releases the GIL. A predictor with
    a ``side_thread()`` (:class:`~graspe.fusion.model.GraspePredictor`) lends its own second
    thread, so that the cycle runs on two threads, not three. The decision is the same;
    ``timings_ms["obstacles"]`` is then that thread's time and ``obstacles_wait`` how long the
    cycle waited for it after the prediction.

    Args:
        config: Planner settings.
        overlap: Run the LiDAR geometry beside the predictor.
    """

    def __init__(self, config: DWAConfig | None = None, overlap: bool = True) -> None:
        self.config = config if config is not None else DWAConfig()
        self.overlap = overlap
        self._side = SideThread("dwa-geometry")  # copies and forked children start their own
        self._memory = ObstacleMemory(self.config)
        self._memory_config = dataclasses.replace(
            self.config, safety_margin_m=self.config.safety_margin_m + self.config.memory_margin_m
        )
        if self.config.memory_margin_m > 0.0 and self.config.contact_margin_m is None:
            # a remembered return the robot already stands within the extra margin of is held to the
            # plain margin, and only a motion towards it is refused: otherwise every candidate, a turn
            # in place included, starts inside the margin and the robot is held stopped beside it
            self._memory_config = dataclasses.replace(
                self._memory_config, contact_margin_m=self.config.safety_margin_m
            )
        self._turn_memory: list[tuple[float, np.ndarray]] = []  # (stamp, (N, 2) odometry-frame xy)
        self._fallback_cycles = 0
        self._fallback_sign = 0.0
        self._backoff_m = 0.0  # backed up in this run of fallback cycles [m]
        c = self.config
        n = max(1, math.ceil(c.horizon_s / c.trajectory_dt_s - 1e-9))
        self._times_s = np.linspace(0.0, c.horizon_s, n + 1)
        self._times_s.setflags(write=False)

    def _geometry(
        self, cand: np.ndarray, lidar: LidarScan | None, has_predictor: bool, now_s: float,
        pose: tuple[float, float, float], speed: float, tagger: ReturnTagger | None = None,
    ) -> _LidarHalf:
        """The LiDAR half of a cycle (lines 10-12): V_a on every obstacle return (with the remembered
        ones) and, for GrASPE with ``solid_va``, on the solid ones (the V_a an unreliable scan keeps);
        with ``tagged_obstacles``, the obstacle returns are those ``tagger`` marks, with
        ``tagged_distance`` the distance term's."""
        t = time.perf_counter()
        c = self.config
        distance_points = None  # the distance term's obstacles, when not V_a's (tagged_distance)
        if c.needs_tagger and lidar is not None:
            assert tagger is not None  # plan() refuses the options without one
            rows, cols, points, height = obstacle_cells(lidar, c)
            solid = solid_returns(lidar, rows, cols, c)
            tagged = tagger.tag_returns(lidar, rows, cols, points, height, solid)[0]
            if c.tagged_obstacles:  # every check's obstacles, the memory's too
                points, height, solid = points[tagged], height[tagged], tagged[tagged]
            else:
                distance_points = points[tagged]
        else:
            points, solid, height = obstacle_returns(
                lidar, c, with_solid=c.solid_va or c.solid_obstacles or c.memory_s > 0.0
            )
        if c.solid_obstacles:  # scattered returns (grass, foliage) are not obstacles
            points, height, solid = points[solid], height[solid], solid[solid]
        earlier = np.zeros((0, 2))
        if c.memory_s > 0.0:
            earlier = self._memory.update(now_s, pose, lidar, points, solid, height)
            if c.memory_trusted and distance_points is not None:
                distance_points = np.concatenate([distance_points, earlier])
            if c.memory_trusted:
                points = np.concatenate([points, earlier])
                solid = np.concatenate([solid, np.ones(earlier.shape[0], dtype=bool)])
        free_d, admissible = self._admissible(cand, points, speed)
        if distance_points is not None:
            free_d = obstacle_distance(cand, distance_points, c)
        if lidar is None and not has_predictor:
            admissible[:] = False  # no scan: the LiDAR-only DWA knows of no free velocity
        solid_points = points[solid] if has_predictor and c.solid_va else points[:0]
        computed = c.solid_va or c.solid_obstacles or c.memory_s > 0.0 or c.tagged_obstacles
        ms = (time.perf_counter() - t) * 1e3
        return _LidarHalf(points, free_d, admissible, solid_points, earlier, solid if computed else None,
                          bool(solid.all()), ms, speed)

    def _solid_admissible(self, cand: np.ndarray, half: _LidarHalf, timings: dict[str, float]) -> np.ndarray:
        """V_a against the solid returns alone, computed only in the cycles that use it."""
        if half.all_solid:
            return half.admissible
        t = time.perf_counter()
        admissible = self._admissible(cand, half.solid_points, half.speed)[1]
        timings["obstacles_solid"] = (time.perf_counter() - t) * 1e3
        return admissible

    def _memory_admissible(self, cand: np.ndarray, half: _LidarHalf, timings: dict[str, float]) -> np.ndarray:
        """V_a against the remembered returns alone, with ``memory_margin_m`` more margin
        (``memory_va``)."""
        t = time.perf_counter()
        admissible = self._admissible(cand, half.remembered, half.speed, self._memory_config)[1]
        timings["obstacles_memory"] = (time.perf_counter() - t) * 1e3
        return admissible

    def _admissible(self, cand: np.ndarray, points: np.ndarray, speed: float,
                    config: DWAConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(free_d, admissible)`` of the candidates against ``points``, the robot at ``speed``
        (with ``config``'s footprint and margins, the planner's own by default)."""
        c = self.config if config is None else config
        free_d = obstacle_distance(cand, points, c)
        free_a = np.full(cand.shape[0], np.inf)
        turning = cand[:, 0] <= 0
        if turning.any():
            free_a[turning] = turn_clearance(cand[turning, 1], points, c)
        return free_d, admissible_velocities(cand, free_d, free_a, c, speed)

    @property
    def fallback_cycles(self) -> int:
        """Consecutive cycles without a passing candidate so far."""
        return self._fallback_cycles

    @property
    def stalled(self) -> bool:
        """Whether the fallback has run out of turning and the robot is held stopped."""
        return self._fallback_cycles > self.config.fallback_max_cycles

    def reset(self) -> None:
        """Forget the fallback state and the remembered returns (call at the start of an episode)."""
        self._fallback_cycles = 0
        self._fallback_sign = 0.0
        self._backoff_m = 0.0
        self._memory.clear()
        self._turn_memory.clear()

    def candidates(self, v_mps: float, w_radps: float) -> np.ndarray:
        """The K candidates of ``V_s ∩ V_d`` around the current ``(v, w)``."""
        c = self.config
        return sample_window(dynamic_window(v_mps, w_radps, c), c.n_v, c.n_w)

    def plan(
        self,
        observation: Observation,
        goal_xy: tuple[float, float] | np.ndarray,
        predictor: TraversabilityPredictor | None = None,
    ) -> Decision:
        """One cycle of Algorithm 1.

        Args:
            observation: O_t (odometry, camera, LiDAR, velocity history).
            goal_xy: Goal ``(x, y)`` in the odometry frame [m].
            predictor: GrASPE (or any :class:`TraversabilityPredictor`); ``None`` runs the LiDAR-only
                DWA baseline.

        Returns:
            The :class:`Decision`; its velocity is always finite and within V_s (the back-off's,
            ``fallback_backoff``, within ``[-backoff_mps, 0]``).

        Raises:
            ParameterError: If ``goal_xy`` is not two finite numbers.
            InvalidSensorDataError: If the predictor's E_hat does not have one row per candidate.
        """
        t0 = time.perf_counter()
        c = self.config
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(-1)
        if goal.shape != (2,) or not np.isfinite(goal).all():
            raise ParameterError(type(self).__name__, "goal_xy", goal_xy, "expected two finite numbers [m]")
        tagger = getattr(predictor, "tagger", None) if c.needs_tagger else None
        if c.needs_tagger and tagger is None:
            name = "tagged_obstacles" if c.tagged_obstacles else "tagged_distance"
            raise ParameterError("DWAConfig", name, True, "needs a predictor that carries a return tagger "
                                 "(a model trained with --prior-tagger)")
        timings: dict[str, float] = {}

        # Stale or broken inputs are missing inputs.
        now = _finite_or(observation.stamp_s, math.nan)
        stale: list[str] = []
        odom = observation.odometry
        pose = odom.pose
        odom_values = (odom.stamp_s, pose.x, pose.y, pose.yaw, odom.twist.v_x, odom.twist.w_z)
        odom_ok = all(math.isfinite(x) for x in odom_values) and _fresh(odom.stamp_s, now, c.max_sensor_age_s)
        camera = observation.camera
        if camera is not None and not _fresh(camera.stamp_s, now, c.max_sensor_age_s):
            camera = None
            stale.append("camera")
        lidar = observation.lidar
        if lidar is not None and not _fresh(lidar.stamp_s, now, c.max_sensor_age_s):
            lidar = None
            stale.append("lidar")
        if not odom_ok:
            stale.append("odometry")
            self._fallback_cycles = 0
            return self._stop("invalid_odometry", math.nan, stale, timings, t0)

        dx, dy = goal[0] - pose.x, goal[1] - pose.y
        d_goal = math.hypot(dx, dy)
        if d_goal < c.weights.d_th:  # Algorithm 1, line 5
            self.reset()
            return self._stop("goal_reached", d_goal, stale, timings, t0)
        cy, sy = math.cos(pose.yaw), math.sin(pose.yaw)
        goal_fp = np.array([cy * dx + sy * dy, -sy * dx + cy * dy])

        # V_s ∩ V_d, trajectories.
        t = time.perf_counter()
        cand = self.candidates(odom.twist.v_x, odom.twist.w_z)
        cand.setflags(write=False)
        traj = predict_trajectory(cand, self._times_s)
        timings["window"] = (time.perf_counter() - t) * 1e3

        # The LiDAR half (V_a, dist), beside the prediction when there is one.
        geometry = None
        if predictor is not None and self.overlap:
            side = getattr(predictor, "side_thread", None)  # GraspePredictor's: one thread, not two
            pool = side() if callable(side) else self._side.executor()
            geometry = pool.submit(self._geometry, cand, lidar, True, now, (pose.x, pose.y, pose.yaw),
                                   odom.twist.v_x, tagger)

        # GrASPE: every candidate in one batch (DESIGN item 8).
        e_hat: np.ndarray | None = None
        e_min: np.ndarray | None = None
        r_img: float | None = None
        r_point: float | None = None
        pred_timings: dict[str, float] = {}
        if predictor is not None:
            t = time.perf_counter()
            prediction = predictor.predict(self._sanitised(observation, camera, lidar), cand)
            timings["predict"] = (time.perf_counter() - t) * 1e3
            e_hat, r_img, r_point = self._read_prediction(prediction, cand.shape[0], camera, lidar)
            e_min = e_hat.min(axis=1) if e_hat.shape[1] else np.zeros(cand.shape[0])
            pred_timings = dict(prediction.timings_ms)
            lidar_trusted = r_point > c.r_th  # Algorithm 1, line 8: r_point <= r_th is unreliable
        else:
            lidar_trusted = True

        # V_a and the terms of Q.
        if geometry is not None:
            t = time.perf_counter()
            half = geometry.result()
            timings["obstacles_wait"] = (time.perf_counter() - t) * 1e3
        else:
            half = self._geometry(cand, lidar, predictor is not None, now, (pose.x, pose.y, pose.yaw),
                                  odom.twist.v_x, tagger)
        timings["obstacles"] = half.ms
        points, free_d, admissible = half.points, half.free_d, half.admissible
        solid_va = c.solid_va and not lidar_trusted and lidar is not None
        if solid_va:  # an unreliable scan keeps V_a against its solid returns (item 6)
            points, admissible = half.solid_points, self._solid_admissible(cand, half, timings)
        memory_va = c.memory_va and not lidar_trusted and lidar is not None and not solid_va
        if memory_va:  # an unreliable scan keeps V_a against what the memory holds of the blind zone
            admissible = self._memory_admissible(cand, half, timings)
        heading = heading_term(traj, goal_fp, c.weights.d_th)
        velocity = velocity_term(cand, c.v_max_mps)
        distance = distance_term(free_d, c.distance_cap_m)
        q = self._with_success(objective(heading, velocity, distance if lidar_trusted else None, c.weights),
                               e_min)
        progress = cand[:, 0] >= c.min_speed_mps - 1e-12
        in_vr = progress & (admissible if lidar_trusted or solid_va or memory_va else True)
        chosen, rejected = select_candidate(q, in_vr, e_min, c.weights.e_th)
        blocked = False
        if (
            chosen is None and e_min is not None and lidar_trusted and c.blocked_creep_mps > 0.0
            and not np.any(progress & admissible)
            and abs(odom.twist.v_x) <= c.blocked_creep_mps + 1e-9  # odometry checked finite above
        ):
            creep = progress & (cand[:, 0] <= c.blocked_creep_mps + 1e-12)
            if c.solid_va:  # hard surfaces still stop the creep; foliage does not
                creep &= self._solid_admissible(cand, half, timings)
            elif c.solid_creep and lidar is not None:
                creep &= self._admissible(cand, self._solid_obstacles(lidar, half), half.speed)[1]
            q_creep = self._with_success(objective(heading, velocity, None, c.weights), e_min)
            chosen, rejected = select_candidate(q_creep, creep, e_min, c.weights.e_th)
            if chosen is not None:
                blocked, q, in_vr = True, q_creep, creep

        scores = tuple(
            CandidateScore(
                v_mps=float(cand[i, 0]), w_radps=float(cand[i, 1]),
                heading=float(heading[i]), velocity=float(velocity[i]), distance=float(distance[i]),
                q=float(q[i]), free_distance_m=float(free_d[i]), admissible=bool(admissible[i]),
                in_search_space=bool(in_vr[i]),
                e_min=None if e_min is None else float(e_min[i]),
                passes_e_th=None if e_min is None else bool(e_min[i] >= c.weights.e_th),
            )
            for i in range(cand.shape[0])
        )

        if chosen is not None:
            self._fallback_cycles = 0
            self._fallback_sign = 0.0
            self._backoff_m = 0.0
            mode: DecisionMode = "lidar_blocked" if blocked else "best_q" if rejected == 0 else "e_th_gate"
            v_cmd, w_cmd = float(cand[chosen, 0]), float(cand[chosen, 1])
        else:
            self._fallback_cycles += 1
            v_cmd, w_cmd = 0.0, 0.0
            mode = "fallback_stop"
            if self._fallback_cycles <= c.fallback_max_cycles:
                sign = self._fallback_direction(cand, traj, e_min, free_d, heading, goal_fp)
                blind = predictor is None and lidar is None  # no scan: even a turn is unchecked
                checked = lidar_trusted or solid_va
                if not checked and c.solid_turn and lidar is not None:
                    points, checked = self._solid_obstacles(lidar, half), True
                    if c.turn_memory_s > 0.0:
                        points = self._remember_turn(lidar.stamp_s, (pose.x, pose.y, pose.yaw), points)
                lag = max(0.0, now - lidar.stamp_s) if c.turn_scan_age and lidar is not None else 0.0
                turn = 0.0 if blind else self._safe_turn(sign, points, checked, lag)
                if turn != 0.0:
                    self._fallback_sign = turn
                    mode = "fallback_turn"
                    w_cmd = turn * c.recovery_w_radps
                elif checked and lidar is not None and self._can_back_off(points, odom.twist.v_x):
                    self._backoff_m += c.backoff_mps * c.period_s
                    mode = "fallback_backoff"
                    v_cmd = -c.backoff_mps

        v_cmd, w_cmd = self._guard(v_cmd, w_cmd)
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return Decision(
            v_mps=v_cmd, w_radps=w_cmd, mode=mode, chosen=chosen, candidates=scores, e_hat=e_hat,
            r_img=r_img, r_point=r_point, lidar_trusted=bool(lidar_trusted), d_goal_m=d_goal,
            rejected_by_e_th=rejected, fallback_cycles=self._fallback_cycles, stale=tuple(stale),
            timings_ms=timings, prediction_timings_ms=pred_timings,
        )

    # -- internals ---------------------------------------------------------------------------------
    def _with_success(self, q: np.ndarray, e_min: np.ndarray | None) -> np.ndarray:
        """Q with ``success_weight`` min(E_hat) added (Q itself without a predictor or the weight)."""
        w = self.config.success_weight
        return q if e_min is None or w == 0.0 else q + w * e_min

    def _stop(
        self, mode: DecisionMode, d_goal: float, stale: list[str], timings: dict[str, float], t0: float
    ) -> Decision:
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return Decision(
            v_mps=0.0, w_radps=0.0, mode=mode, chosen=None, candidates=(), e_hat=None, r_img=None,
            r_point=None, lidar_trusted=False, d_goal_m=d_goal, rejected_by_e_th=0,
            fallback_cycles=self._fallback_cycles, stale=tuple(stale), timings_ms=timings,
            prediction_timings_ms={},
        )

    @staticmethod
    def _sanitised(observation: Observation, camera: object, lidar: object) -> Observation:
        """The observation the predictor sees: stale sensors removed, non-finite history set to rest."""
        changes: dict[str, Any] = {}
        if camera is None and observation.camera is not None:
            changes["camera"] = None
        if lidar is None and observation.lidar is not None:
            changes["lidar"] = None
        vh = observation.velocity_history
        if not np.isfinite(vh).all():
            changes["velocity_history"] = np.nan_to_num(vh, nan=0.0, posinf=0.0, neginf=0.0)
        return dataclasses.replace(observation, **changes) if changes else observation

    @staticmethod
    def _read_prediction(
        prediction: Prediction, k: int, camera: object, lidar: object
    ) -> tuple[np.ndarray, float, float]:
        e_hat = np.asarray(prediction.e_hat, dtype=np.float64)
        if e_hat.ndim != 2 or e_hat.shape[0] != k:
            raise InvalidSensorDataError(
                "Prediction.e_hat", f"expected shape (K, T) with K = {k} candidates (got {e_hat.shape})"
            )
        e_hat = np.clip(np.nan_to_num(e_hat, nan=0.0, posinf=0.0, neginf=0.0), 0.0, 1.0)
        e_hat.setflags(write=False)
        r_img = 0.0 if camera is None else min(max(_finite_or(prediction.r_img, 0.0), 0.0), 1.0)
        r_point = 0.0 if lidar is None else min(max(_finite_or(prediction.r_point, 0.0), 0.0), 1.0)
        return e_hat, r_img, r_point

    def _fallback_direction(
        self, cand: np.ndarray, traj: np.ndarray, e_min: np.ndarray | None, free_d: np.ndarray,
        heading: np.ndarray, goal_fp: np.ndarray,
    ) -> float:
        """+1 (left) or -1 (right): kept from the run so far, else towards the best arc's end.

        The best arc has the highest min(E_hat) (LiDAR-only DWA: the longest free path), ties broken
        by the heading term; an arc that ends straight ahead defers to the side of the goal.
        """
        if self._fallback_sign != 0.0:
            return self._fallback_sign
        c = self.config
        progress = np.flatnonzero(cand[:, 0] >= c.min_speed_mps - 1e-12)
        bearing = math.atan2(goal_fp[1], goal_fp[0])
        if progress.size:
            primary = np.minimum(free_d, c.distance_cap_m) if e_min is None else e_min
            order = np.lexsort((-heading[progress], -primary[progress]))
            end = traj[progress[order[0]], -1]
            arc_bearing = math.atan2(end[1], end[0])
            if abs(arc_bearing) >= 0.05:
                bearing = arc_bearing
        return 1.0 if bearing >= 0.0 else -1.0

    def _solid_obstacles(self, lidar: LidarScan, half: _LidarHalf) -> np.ndarray:
        """The solid obstacle returns of ``lidar``, with the remembered ones (:class:`ObstacleMemory`),
        that the fallback's turn of an unreliable scan (``solid_turn``) and the creep
        (``solid_creep``) are checked against."""
        if half.solid_mask is not None:
            return half.points[half.solid_mask]
        points, solid, _ = obstacle_returns(lidar, self.config, with_solid=True)
        return points[solid]

    def _remember_turn(
        self, stamp_s: float, pose: tuple[float, float, float], points: np.ndarray
    ) -> np.ndarray:
        """``points`` (footprint frame, this cycle's solid returns) joined by those of the turn checks
        of the last ``turn_memory_s`` seconds, brought from the odometry frame into the current
        footprint frame; ``points`` are remembered for the next cycles (once per scan stamp)."""
        keep = [(t, p) for t, p in self._turn_memory if 0.0 <= stamp_s - t <= self.config.turn_memory_s]
        if not keep or keep[0][0] != stamp_s:  # a scan already remembered adds nothing
            keep.insert(0, (stamp_s, to_odometry(pose, points)))
        self._turn_memory = keep
        earlier = np.concatenate([p for _, p in keep[1:]]) if len(keep) > 1 else np.zeros((0, 2))
        return np.concatenate([points, to_footprint(pose, earlier)])

    def _safe_turn(self, sign: float, points: np.ndarray, checked: bool, lag_s: float = 0.0) -> float:
        """The turning direction to use (``sign``, its opposite, or 0 when neither is safe against
        ``points``); ``sign`` unchecked when ``checked`` is False (no scan to check against).
        ``lag_s`` is added to the reaction time (``turn_scan_age``)."""
        if not checked:
            return sign
        c = self.config
        cfg = dataclasses.replace(c, reaction_time_s=c.reaction_time_s + lag_s) if lag_s > 0.0 else c
        for s in (sign, -sign):
            turn = np.array([[0.0, s * c.recovery_w_radps]])
            free_a = turn_clearance(turn[:, 1], points, c)
            if admissible_velocities(turn, np.zeros(1), free_a, cfg)[0]:
                return s
        return 0.0

    def _can_back_off(self, points: np.ndarray, v_mps: float) -> bool:
        """Whether the back-off may go on: enabled, ``backoff_max_m`` not used up, and the straight
        way back admissible against ``points`` (mirrored front to back, the footprint being
        symmetric), braking from the robot's backward speed or the back-off's, whichever is faster."""
        c = self.config
        if c.backoff_mps <= 0.0 or self._backoff_m + c.backoff_mps * c.period_s > c.backoff_max_m + 1e-9:
            return False
        speed = max(c.backoff_mps, -_finite_or(v_mps, 0.0))
        back = np.array([[speed, 0.0]])
        free = obstacle_distance(back, points * np.array([-1.0, 1.0]), c)
        return bool(admissible_velocities(back, free, np.full(1, np.inf), c)[0])

    def _guard(self, v: float, w: float) -> tuple[float, float]:
        """Last line of defence: a finite velocity within V_s, or the back-off's (a non-finite one
        becomes a stop)."""
        c = self.config
        if not (math.isfinite(v) and math.isfinite(w)):
            return 0.0, 0.0
        lo = -c.backoff_mps if v < 0.0 and c.backoff_mps > 0.0 else c.v_min_mps
        v = 0.0 if v == 0.0 else min(max(v, lo), c.v_max_mps)
        return float(v), float(min(max(w, -c.w_max_radps), c.w_max_radps))


__all__ = [
    "PLANNER_PRESETS",
    "CandidateScore",
    "DWAConfig",
    "DWAPlanner",
    "Decision",
    "DecisionMode",
    "ObstacleMemory",
    "Window",
    "admissible_velocities",
    "braking_distance",
    "collision_index",
    "distance_term",
    "dynamic_window",
    "footprint_samples",
    "heading_term",
    "objective",
    "obstacle_cells",
    "obstacle_distance",
    "obstacle_points",
    "obstacle_returns",
    "planner_name",
    "predict_path",
    "predict_trajectory",
    "rank_candidates",
    "sample_window",
    "select_candidate",
    "solid_returns",
    "turn_clearance",
    "velocity_space",
    "velocity_term",
    "wrap_angle",
]
