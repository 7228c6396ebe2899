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
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np

from graspe.errors import InvalidSensorDataError, ParameterError
from graspe.interfaces import LidarScan, Observation, Prediction, TraversabilityPredictor, Twist
from graspe.jit import kernel
from graspe.params import GraphParams, PlannerParams, ReliabilityParams
from graspe.side_thread import SideThread
from graspe.validation import require_positive, require_positive_int, require_range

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


# -- configuration --------------------------------------------------------------------------------
PLANNER_PRESETS = ("default", "cautious", "solid", "tracked-turn", "tracked-memory", "tracked-memory-tagged",
                   "tracked-memory-tagged-distance", "tracked-memory-tagged-distance-success")
"""Names of :meth:`DWAConfig.preset` (``graspe run/reproduce/trace --planner``)."""


@dataclass(frozen=True)
class DWAConfig:
    """Settings of the reliability-aware DWA.

    Attributes:
        v_min_mps: Lowest forward velocity of V_s [m/s] (0: Algorithm 1's ``v in [0, v_max]``).
        v_max_mps: Highest forward velocity of V_s, v_max [m/s].
        w_max_radps: Yaw-rate bound of V_s, w_max [rad/s].
        a_v_mps2: Linear acceleration and braking limit, v̇_max [m/s^2] (V_d and V_a).
        a_w_radps2: Angular acceleration and braking limit, ω̇_max [rad/s^2] (V_d and V_a).
        j_v_mps3: Linear jerk limit of the braking in V_a [m/s^3]: the commands go through the
            jerk-limited shaper (:class:`~graspe.planner.shaping.VelocityShaper`, Spot's 3.0), which
            reaches full deceleration only after ``a / j``. ``inf`` is Fox et al.'s instant braking.
        j_w_radps3: Angular jerk limit of the braking in V_a [rad/s^3] (as ``j_v_mps3``).
        window_dt_s: Δt of V_d [s]. Algorithm 1 initialises one Δt next to T and uses it in V_d; it is
            read as the extrapolation step of the horizon (GraphParams.step_dt_s, 0.3 s), so V_d spans
            ±0.3 m/s and ±0.3 rad/s at the default accelerations.
        n_v: Samples of v across the window.
        n_w: Samples of w across the window. Odd, so that the window's centre (keep the current turn
            rate; straight on when going straight) is a candidate. K = n_v n_w = 15, within the paper's
            "12 to 16 (v, ω) pairs".
        period_s: Planner period [s] (one Algorithm 1 cycle; the navigator runs at this rate).
        horizon_steps: T, steps of the trajectory horizon (GraphParams.horizon, 10).
        step_dt_s: Time step of the T-step extrapolation [s] (GraphParams.step_dt_s, 0.3): the
            horizon is ``T step_dt_s`` = 3 s, the same one GrASPE scores.
        trajectory_dt_s: Sampling step of the time-parameterised trajectories (heading) [s].
        path_step_m: Arc-length step of the curves checked for obstacles [m].
        turn_step_rad: Angle step of the in-place turn checked for obstacles [rad].
        grid_cell_m: Cell of the occupancy grid the obstacle check rasterises the points into [m].
        footprint_length_m: Robot footprint length along x [m] (Spot: 1.1).
        footprint_width_m: Robot footprint width along y [m] (Spot's body: 0.5; 0.6 with the legs
            out to the side in a trot, as the failure detector's footprint).
        safety_margin_m: Margin added on every side of the footprint [m].
        contact_margin_m: ``None`` (the default): a return already inside the margin blocks every
            motion and is left out of the turn's check. A number [m] (0.05, the failure detector's
            margin): such a return is checked with this smaller margin, so it blocks the motions
            that sweep towards it, turns included, and not the others.
        ignore_inside_body: Whether returns inside the body's own outline (the footprint without
            its margin) are left out: only what the robot stands in (pliable stems, leaves) or its
            own legs can be there, since a hard object there would be a collision already.
        obstacle_min_height_m: LiDAR returns at or below this height above the ground (footprint z)
            are ground [m].
        obstacle_max_height_m: Returns above this height pass over the robot (Spot stands 0.84 m) [m].
        distance_cap_m: Free path length at which ``dist`` saturates at 1, and the length of the curve
            checked for obstacles [m] (v_max x horizon).
        min_speed_mps: Slowest forward velocity in V_r [m/s]. Slower candidates (turning in place,
            creeping round tight circles) make no progress along a path and would always look free;
            they are scored and reported but never chosen: turning in place is the fallback's.
        reaction_time_s: Time a chosen velocity is held before braking can begin [s] (one planner
            period), added to the stopping distance in V_a.
        brake_from_current: Whether V_a brakes a candidate slower than the robot from the robot's
            current forward speed (odometry) rather than from the candidate's: V_d lets a candidate be
            up to ``a_v window_dt_s`` = 0.3 m/s slower than the robot, a speed the robot reaches only
            after 0.3 s, so Fox et al.'s check on the candidate's own speed admits, at 1 m/s, candidates
            whose true stopping distance is 0.3 m longer than the check's. False is the check on the
            candidate's speed.
        max_sensor_age_s: A camera frame, scan or odometry older than this (against the
            observation's stamp) is treated as missing: reliability 0, never fresh [s].
        r_th: Point cloud reliability threshold r_th (0.4); ``r_point <= r_th`` drops V_a and dist.
        solid_va: Whether an unreliable scan (``r_point <= r_th``) keeps V_a against its *solid*
            returns (:func:`solid_returns`) instead of dropping it (item 6 of the module docstring;
            False, the default, is Algorithm 1 as printed). The creep of item 9 is then checked
            against them too (the fallback's turn is, with or without it: ``solid_turn``).
        solid_obstacles: Whether every obstacle check (V_a, the distance term, the fallback's turn)
            sees the *solid* returns only (:func:`solid_returns`; False, the default, is Fox's DWA
            and Algorithm 1: every return above the ground is an obstacle). Not in the paper: the
            hand-made reading of the scan that `graspe ceiling`'s ``lidar-solid`` check scores, as a
            planner (preset ``solid``).
        tagged_obstacles: Whether every obstacle check (V_a, the distance term, the fallback's turn,
            the memory) sees only the returns that the predictor's return tagger
            (:mod:`graspe.fusion.tagger`) takes for trees, bushes and rocks: the tagger learnt from
            the simulator's ground truth instead of ``solid_obstacles``' hand-made test. Needs a
            predictor that carries a tagger (a model trained with ``--prior-tagger``); planning
            without one is refused. Not in the paper (preset ``tracked-memory-tagged``).
        tagged_distance: Whether the distance term alone sees only the tagged returns (with the
            remembered ones under ``memory_trusted``), V_a, the memory and the fallback every return
            as before: grass ahead no longer steers Q away, and nothing the tagger misses is driven
            into (preset ``tracked-memory-tagged-distance``; the same tagger needed).
        solid_neighbours: Returns on each side along the ring that a solid return's neighbourhood
            holds (3).
        solid_spacing_deg: Azimuth between those neighbours [deg] (0.6, as r_point's smoothness).
        solid_run: Columns on each side whose returns must pass the neighbourhood test too (2).
        solid_max_incidence_deg: Steepest surface, to the beam, a solid neighbourhood may have [deg]
            (70).
        solid_range_noise_m: Range noise of a hard surface the solid test allows for [m] (0.02, a
            VLP-16's). Foliage, whose returns jitter by several centimetres more, mostly fails it.
        solid_noise_steps: Range steps up to ``solid_noise_steps sqrt(2) solid_range_noise_m`` (the
            difference of two noisy returns) always pass the solid test (2.5).
        memory_s: How long the solid returns of earlier scans are remembered [s] (0, the default:
            no memory; 5 in :meth:`DWAConfig.cautious`).
            The LiDAR on Spot's back does not see a 0.3 m rock once it is within about 2.5 m (the
            body hides the lower rings ahead, and the others pass over it), so the check forgets it
            before the robot reaches it; the remembered returns (kept in the odometry frame,
            :class:`ObstacleMemory`) join its obstacles until a beam of a later scan passes under
            them and comes back from beyond. Only solid returns are kept, so that scattering (tall
            grass) does not pile up into a wall.
        memory_radius_m: Remembered returns farther than this from the robot are dropped [m].
        memory_confirm_scans: Scans that must have seen a solid return in a grid cell before the
            memory uses it (2).
        memory_trusted: Whether the remembered returns (``memory_s``) join a trusted scan's obstacles
            (True, the default: V_a, the distance term and the turn see them). False keeps a trusted
            scan's checks Algorithm 1's, on its own returns, and uses the memory for ``memory_va``
            only.
        memory_va: Whether an unreliable scan (``r_point <= r_th``) keeps V_a against the remembered
            returns of :class:`ObstacleMemory` (``memory_s`` > 0) alone (False, the default; not in
            the paper; ``solid_va``, where on, takes precedence). Algorithm 1 drops V_a there; the
            memory holds what the scan can no longer see (a low rock in the blind zone ahead), which
            the camera, the only judge left, passed into in Scenario 1. The scan's own returns,
            foliage and grass among them, stay out of V_a as in Algorithm 1.
        memory_margin_m: Margin added to ``safety_margin_m`` for ``memory_va``'s check [m] (0). A
            remembered low rock is known by the top of its far side, which the rings saw from
            afar; its near edge, which the body hid from them, reaches about 0.1 m nearer. The
            remembered returns the robot already stands within that margin of (it came there under
            a trusted scan, with the plain margin) are checked with the plain margin, as the
            ``contact_margin_m`` rule does (unless that is set): the robot may move along or away
            from them, not towards them.
        solid_turn: Whether the fallback's turn in place is checked against the *solid* returns of
            an unreliable scan (True, the default; not in the paper, whose Algorithm 1 has no
            fallback, DESIGN item 9). A trusted scan's turn is checked against all its returns; an
            unreliable one's was not checked at all, and r_point falls when the robot stands next to
            a trunk (item 6): in Scenario 4 the robot turned into the trunk beside it. A trunk, a rock
            or a bush beside the body blocks the turn; grass and foliage, whose returns scatter, do
            not. Without a scan the turn stays unchecked.
        turn_memory_s: How long the solid returns that the fallback's turn of an unreliable scan is
            checked against (``solid_turn``) are remembered [s] (0: only the current scan's; not in
            the paper). Next to a trunk in clutter the solid test passes a different part of the
            trunk's returns in each scan, and none in some: in Scenario 4 one scan with none let the
            turn go on until the trunk was nearer than the turn's stopping angle. The remembered
            returns are kept in the odometry frame and, like the current ones, left out when inside
            the footprint's margin.
        turn_scan_age: Whether the fallback's turn check adds the scan's age (the observation's stamp
            less the scan's) to ``reaction_time_s`` (False, the default; not in the paper). The returns
            show the obstacles where they were when the scan was taken, and a robot turning in place
            has turned on since: turning at 0.5 rad/s with a scan 0.1 s old, the check granted
            0.05 rad that was no longer free.
        backoff_mps: Speed of the fallback's back-off [m/s] (0, the default: none; not in the paper):
            when neither direction of the turn is safe the robot backs straight up, for at most
            ``backoff_max_m`` in a run of fallback cycles, if the way back is admissible against the
            returns the turn was checked against (the scan behind the body mirrored onto V_a's
            forward check), instead of standing until the fallback runs out. Beside a trunk, a turn
            that is refused both ways is often free again 0.2 m further back.
        backoff_max_m: Longest back-off in one run of fallback cycles [m].
        solid_creep: Whether the creep of item 9 (``lidar_blocked``) must be admissible against the
            solid returns, as with ``solid_va``, without ``solid_va``'s V_a for an unreliable scan
            (False, the default; not in the paper).
        success_weight: Weight of a candidate's min(E_hat) in Q (0, the default: Algorithm 1, where
            E_hat only gates; not in the paper): ``Q + success_weight min(E_hat)`` ranks the
            candidates, and the e_th gate still applies. Algorithm 1 takes the best-Q candidate that
            passes e_th however narrowly, so the straight candidate the model is unsure of (0.6) wins
            over the turn it is sure of (0.9) because it heads for the goal. In Scenario 4 the bush
            behind the grass is seen late and in part: in most cycles of the last second the model
            scores the candidates that clip it below the turns by it, but above e_th, and the heading
            term drove the robot into it in 12 of 20 trials.
            Q's terms each lie in [0, 1], so 5 makes a difference of 0.1 in min(E_hat) weigh as much
            as about 0.2 of the heading term (preset ``tracked-memory-tagged-distance-success``).
        weights: γ1, γ2, γ3, e_th and d_th (the paper's PlannerParams).
        blocked_creep_mps: Creep speed for a cycle in which the LiDAR admits no velocity but GrASPE
            passes some [m/s]: at or below it, V_a and ``dist`` are dropped for the cycle and only
            velocities up to it are eligible (item 9 of the module docstring; 0 disables it, the
            LiDAR-only DWA never uses it).
        recovery_w_radps: Yaw rate of the fallback turn in place [rad/s].
        fallback_max_cycles: Consecutive cycles without a passing candidate after which the robot
            stops instead of turning (126 x 0.1 s at 0.5 rad/s: one full turn, so every heading has
            been seen by both sensors once).

    Raises:
        ParameterError: A field outside its range (the error names the field).
    """

    v_min_mps: float = 0.0
    v_max_mps: float = 1.0
    w_max_radps: float = 1.0
    a_v_mps2: float = 1.0
    a_w_radps2: float = 1.0
    j_v_mps3: float = 3.0
    j_w_radps3: float = 3.0
    window_dt_s: float = GraphParams().step_dt_s
    n_v: int = 3
    n_w: int = 5
    period_s: float = 0.1
    horizon_steps: int = GraphParams().horizon
    step_dt_s: float = GraphParams().step_dt_s
    trajectory_dt_s: float = 0.1
    path_step_m: float = 0.1
    turn_step_rad: float = 0.1
    grid_cell_m: float = 0.05
    footprint_length_m: float = 1.1
    footprint_width_m: float = 0.5
    safety_margin_m: float = 0.1
    contact_margin_m: float | None = None
    ignore_inside_body: bool = False
    obstacle_min_height_m: float = 0.15
    obstacle_max_height_m: float = 1.0
    distance_cap_m: float = 3.0
    min_speed_mps: float = 0.1
    reaction_time_s: float = 0.1
    brake_from_current: bool = False
    max_sensor_age_s: float = 0.5
    r_th: float = ReliabilityParams().r_th
    solid_va: bool = False
    solid_obstacles: bool = False
    tagged_obstacles: bool = False
    tagged_distance: bool = False
    solid_neighbours: int = 3
    solid_spacing_deg: float = 0.6
    solid_run: int = 2
    solid_max_incidence_deg: float = 70.0
    solid_range_noise_m: float = 0.02
    solid_noise_steps: float = 2.5
    memory_s: float = 0.0
    memory_radius_m: float = 2.5
    memory_confirm_scans: int = 2
    memory_trusted: bool = True
    memory_va: bool = False
    memory_margin_m: float = 0.0
    solid_turn: bool = True
    turn_memory_s: float = 0.0
    turn_scan_age: bool = False
    backoff_mps: float = 0.0
    backoff_max_m: float = 0.5
    solid_creep: bool = False
    success_weight: float = 0.0
    weights: PlannerParams = field(default_factory=PlannerParams)
    blocked_creep_mps: float = 0.3
    recovery_w_radps: float = 0.5
    fallback_max_cycles: int = 126

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in (
            "v_max_mps", "w_max_radps", "a_v_mps2", "a_w_radps2", "window_dt_s", "period_s",
            "step_dt_s", "trajectory_dt_s", "path_step_m", "turn_step_rad", "grid_cell_m",
            "footprint_length_m", "footprint_width_m", "obstacle_max_height_m", "distance_cap_m",
            "max_sensor_age_s", "recovery_w_radps", "solid_spacing_deg", "memory_radius_m",
            "solid_noise_steps",
        ):
            require_positive(name, f, getattr(self, f))
        for f in ("j_v_mps3", "j_w_radps3"):  # inf: instant braking
            value = getattr(self, f)
            if not (isinstance(value, int | float) and value > 0.0 and not math.isnan(value)):
                raise ParameterError(name, f, value, "expected a number > 0 (inf for instant braking)")
        for f in ("n_v", "n_w", "horizon_steps", "fallback_max_cycles", "solid_neighbours",
                  "memory_confirm_scans"):
            require_positive_int(name, f, getattr(self, f))
        require_range(name, "solid_run", self.solid_run, 0, 100)
        require_range(name, "v_min_mps", self.v_min_mps, 0.0, self.v_max_mps)
        if self.v_min_mps >= self.v_max_mps:
            raise ParameterError(
                name, "v_min_mps", self.v_min_mps, f"expected < v_max_mps = {self.v_max_mps}"
            )
        require_range(name, "safety_margin_m", self.safety_margin_m, 0.0, 10.0)
        if self.contact_margin_m is not None:
            require_range(name, "contact_margin_m", self.contact_margin_m, 0.0, self.safety_margin_m)
        require_range(name, "min_speed_mps", self.min_speed_mps, 0.0, self.v_max_mps)
        require_range(name, "blocked_creep_mps", self.blocked_creep_mps, 0.0, self.v_max_mps)
        require_range(name, "reaction_time_s", self.reaction_time_s, 0.0, 10.0)
        require_range(
            name, "obstacle_min_height_m", self.obstacle_min_height_m, 0.0, self.obstacle_max_height_m
        )
        if self.obstacle_min_height_m >= self.obstacle_max_height_m:
            raise ParameterError(
                name, "obstacle_min_height_m", self.obstacle_min_height_m,
                f"expected < obstacle_max_height_m = {self.obstacle_max_height_m}",
            )
        require_range(name, "r_th", self.r_th, 0.0, 1.0)
        require_range(name, "solid_max_incidence_deg", self.solid_max_incidence_deg, 0.0, 89.9)
        require_range(name, "solid_range_noise_m", self.solid_range_noise_m, 0.0, 1.0)
        require_range(name, "memory_s", self.memory_s, 0.0, 600.0)
        if self.memory_va and self.memory_s <= 0.0:
            raise ParameterError(name, "memory_va", self.memory_va, "expected memory_s > 0 with it")
        if not self.memory_trusted and not self.memory_va:
            raise ParameterError(name, "memory_trusted", self.memory_trusted,
                                 "expected memory_va with it (the memory would be used nowhere)")
        require_range(name, "memory_margin_m", self.memory_margin_m, 0.0, 10.0)
        require_range(name, "turn_memory_s", self.turn_memory_s, 0.0, 60.0)
        require_range(name, "backoff_mps", self.backoff_mps, 0.0, self.v_max_mps)
        require_range(name, "backoff_max_m", self.backoff_max_m, 0.0, 100.0)
        require_range(name, "success_weight", self.success_weight, 0.0, 100.0)
        if self.recovery_w_radps > self.w_max_radps:
            raise ParameterError(
                name, "recovery_w_radps", self.recovery_w_radps,
                f"expected <= w_max_radps = {self.w_max_radps}",
            )
        if not isinstance(self.weights, PlannerParams):
            raise ParameterError(name, "weights", self.weights, "expected a PlannerParams")

    @classmethod
    def cautious(cls, **overrides: Any) -> DWAConfig:
        """The safety options (not in the paper, off by default): V_a against the solid returns of an
        unreliable scan (``solid_va``), the obstacle memory of the LiDAR's blind zone
        (``memory_s = 5``), the legs in the footprint (0.6 m wide), the contact margin for returns
        already inside the safety margin and returns inside the body left out. See the README's
        "Safety options" for what they change in the scenarios."""
        fields: dict[str, Any] = dict(
            solid_va=True, memory_s=5.0, footprint_width_m=0.6, contact_margin_m=0.05,
            ignore_inside_body=True,
        )
        fields.update(overrides)
        return cls(**fields)

    @classmethod
    def preset(cls, name: str) -> DWAConfig:
        """A named configuration: ``default`` (Algorithm 1 with the parameter table), ``cautious``
        (:meth:`cautious`), ``solid`` (obstacles are the solid returns only, ``solid_obstacles``),
        ``tracked-turn`` (the fallback's turn checked against the solid returns of the last second,
        ``turn_memory_s = 1``, and with the scan's age counted, ``turn_scan_age``) or
        ``tracked-memory`` (the tracked turn, and the obstacle memory, ``memory_s = 5``, whose
        remembered returns join a trusted scan's checks and keep V_a under an unreliable one with
        0.1 m more margin, ``memory_va``) or ``tracked-memory-tagged`` (``tracked-memory`` whose
        obstacles are the returns the predictor's tagger marks, ``tagged_obstacles``) or
        ``tracked-memory-tagged-distance`` (``tracked-memory`` whose distance term alone sees the
        tagged returns, ``tagged_distance``) or ``tracked-memory-tagged-distance-success``
        (``tracked-memory-tagged-distance`` whose Q counts the candidate's min(E_hat),
        ``success_weight = 5``).

        A name may set fields after its preset: ``PRESET,FIELD=VALUE[,FIELD=VALUE...]``, where a
        field is a number or flag of the configuration, or ``weights.NAME`` of its
        :class:`~graspe.params.PlannerParams` (``tracked-memory-tagged-distance-success,success_weight=3``
        is that preset with w = 3; ``default,weights.e_th=0.6`` Algorithm 1 with e_th = 0.6). The values
        are checked as the configuration checks them. :func:`planner_name` spells such a name the one
        way the tables use.

        Raises:
            ParameterError: For a preset not in :data:`PLANNER_PRESETS`, listing the known ones, and for
                a field that is not one, is given twice, or a value that does not fit it.
        """
        if name == "default":
            return cls()
        if name == "cautious":
            return cls.cautious()
        if name == "solid":
            return cls(solid_obstacles=True)
        if name == "tracked-turn":
            return cls(turn_memory_s=1.0, turn_scan_age=True)
        if name == "tracked-memory":
            return cls(turn_memory_s=1.0, turn_scan_age=True,
                       memory_s=5.0, memory_va=True, memory_margin_m=0.1)
        if name == "tracked-memory-tagged":
            return dataclasses.replace(cls.preset("tracked-memory"), tagged_obstacles=True)
        if name == "tracked-memory-tagged-distance":
            return dataclasses.replace(cls.preset("tracked-memory"), tagged_distance=True)
        if name == "tracked-memory-tagged-distance-success":
            return dataclasses.replace(cls.preset("tracked-memory-tagged-distance"), success_weight=5.0)
        base, overrides = _planner_parts(name)
        if overrides:
            config = cls.preset(base)
            weights: dict[str, Any] = {k[len("weights."):]: v for k, v in overrides.items()
                                       if k.startswith("weights.")}
            top: dict[str, Any] = {k: v for k, v in overrides.items() if not k.startswith("weights.")}
            if weights:
                top["weights"] = dataclasses.replace(config.weights, **weights)
            return dataclasses.replace(config, **top)
        raise ParameterError("DWAConfig", "preset", name, f"expected one of {', '.join(PLANNER_PRESETS)}")

    @property
    def needs_tagger(self) -> bool:
        """Whether planning needs the predictor's return tagger (``tagged_obstacles`` or
        ``tagged_distance``)."""
        return self.tagged_obstacles or self.tagged_distance

    @property
    def k(self) -> int:
        """K, the number of candidates per cycle."""
        return self.n_v * self.n_w

    @property
    def horizon_s(self) -> float:
        """Length of a candidate trajectory, ``T step_dt_s`` [s]."""
        return self.horizon_steps * self.step_dt_s

    @property
    def half_extent_m(self) -> tuple[float, float]:
        """Half length and half width of the footprint with the margin [m]."""
        m = self.safety_margin_m
        return (0.5 * self.footprint_length_m + m, 0.5 * self.footprint_width_m + m)


def _field_types() -> dict[str, str]:
    """The fields a planner name may set, with their types' names: DWAConfig's numbers and flags, and
    ``weights.NAME`` for PlannerParams'."""
    out = {f.name: str(f.type) for f in dataclasses.fields(DWAConfig)
           if str(f.type) in ("float", "int", "bool", "float | None")}
    out.update({f"weights.{f.name}": str(f.type) for f in dataclasses.fields(PlannerParams)
                if str(f.type) in ("float", "int", "bool")})
    return out


def _parse_value(name: str, key: str, kind: str, text: str) -> float | int | bool | None:
    """``text`` as a value of the field ``key`` of type ``kind`` (or a ParameterError naming both)."""
    low = text.strip().lower()
    try:
        if kind == "bool":
            if low not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return low in ("true", "1", "yes")
        if kind == "float | None" and low == "none":
            return None
        if kind == "int":
            return int(low)
        value = float(low)
        if math.isnan(value):
            raise ValueError(text)
        return value
    except ValueError:
        wanted = "true or false" if kind == "bool" else kind.replace(" | None", " or none")
        raise ParameterError("DWAConfig", "preset", name, f"{key} takes {wanted}, not {text!r}") from None


def _planner_parts(name: str) -> tuple[str, dict[str, float | int | bool | None]]:
    """``(preset, {field: value})`` of a planner name ``PRESET[,FIELD=VALUE...]``."""
    base, *items = str(name).split(",")
    types = _field_types()
    out: dict[str, float | int | bool | None] = {}
    for item in items:
        key, sep, text = (part.strip() for part in item.partition("="))
        if not sep or not key or not text:
            raise ParameterError("DWAConfig", "preset", name,
                                 f"expected FIELD=VALUE after the preset, not {item!r}")
        if key not in types:
            raise ParameterError("DWAConfig", "preset", name, f"{key!r} is not a field a planner name sets; "
                                 f"those are {', '.join(sorted(types))}")
        if key in out:
            raise ParameterError("DWAConfig", "preset", name, f"{key} is set twice")
        out[key] = _parse_value(name, key, types[key], text)
    return base.strip(), out


def planner_name(name: str) -> str:
    """The one spelling of a planner name that the tables and sweeps use: the preset, then its fields
    in alphabetical order, each value as its type prints it (``3`` -> ``3.0`` for a float).

    Raises:
        ParameterError: If :meth:`DWAConfig.preset` refuses the name (checked here).
    """
    base, overrides = _planner_parts(name)
    DWAConfig.preset(name)  # the preset and the values, checked

    def text(v: float | int | bool | None) -> str:
        return "none" if v is None else str(v).lower() if isinstance(v, bool) else repr(v)

    return ",".join([base, *(f"{k}={text(overrides[k])}" for k in sorted(overrides))])


# -- Algorithm 1, step by step --------------------------------------------------------------------
@dataclass(frozen=True)
class Window:
    """A rectangle of velocities ``[v_lo, v_hi] x [w_lo, w_hi]`` [m/s, rad/s]."""

    v_lo: float
    v_hi: float
    w_lo: float
    w_hi: float


def velocity_space(config: DWAConfig) -> Window:
    """V_s (Algorithm 1, line 4): every velocity the robot may be asked for."""
    return Window(config.v_min_mps, config.v_max_mps, -config.w_max_radps, config.w_max_radps)


def dynamic_window(v_mps: float, w_radps: float, config: DWAConfig) -> Window:
    """V_s ∩ V_d (line 6): the velocities reachable from ``(v, w)`` within Δt, inside V_s.

    ``V_d = [v - v̇ Δt, v + v̇ Δt] x [w - ω̇ Δt, w + ω̇ Δt]``. A current velocity outside V_s (reversing,
    turning faster than w_max) is first brought into V_s, so the window is never empty.
    """
    vs = velocity_space(config)
    v = min(max(v_mps, vs.v_lo), vs.v_hi)
    w = min(max(w_radps, vs.w_lo), vs.w_hi)
    dv = config.a_v_mps2 * config.window_dt_s  # [m/s]
    dw = config.a_w_radps2 * config.window_dt_s  # [rad/s]
    return Window(max(vs.v_lo, v - dv), min(vs.v_hi, v + dv), max(vs.w_lo, w - dw), min(vs.w_hi, w + dw))


def _axis(lo: float, hi: float, n: int) -> np.ndarray:
    return np.linspace(lo, hi, n) if n > 1 else np.array([(lo + hi) / 2.0])


def sample_window(window: Window, n_v: int, n_w: int) -> np.ndarray:
    """The ``(n_v n_w, 2)`` candidates ``(v [m/s], w [rad/s])`` on an even grid over ``window``.

    Ordered v-major (all w for the lowest v first). A single sample sits at the window's centre.
    """
    vs = _axis(window.v_lo, window.v_hi, n_v)  # [m/s]
    ws = _axis(window.w_lo, window.w_hi, n_w)  # [rad/s]
    grid = np.stack(np.meshgrid(vs, ws, indexing="ij"), axis=-1).reshape(-1, 2)
    return np.ascontiguousarray(grid, dtype=np.float64)


def predict_trajectory(candidates: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Poses ``(K, S, 3)`` of ``(x [m], y [m], yaw [rad])`` for each candidate held constant.

    The robot starts at the origin of the footprint frame facing +x; a constant ``(v, w)`` drives the
    arc ``x = v/w sin(w t)``, ``y = v/w (1 - cos(w t))``, ``yaw = w t`` (a straight line when w = 0).

    Args:
        candidates: ``(K, 2)`` velocities ``(v, w)``.
        times_s: ``(S,)`` sample times [s].
    """
    v = candidates[:, 0:1]
    w = candidates[:, 1:2]
    t = np.asarray(times_s, dtype=np.float64)[None, :]
    yaw = w * t
    straight = np.abs(w) < 1e-9
    w_safe = np.where(straight, 1.0, w)
    x = np.where(straight, v * t, v / w_safe * np.sin(yaw))
    y = np.where(straight, 0.5 * v * w * t * t, v / w_safe * (1.0 - np.cos(yaw)))
    return np.stack([x, y, yaw], axis=-1)


def obstacle_points(scan: LidarScan | None, config: DWAConfig) -> np.ndarray:
    """``(N, 2)`` xy [m] of the LiDAR returns that are obstacles to the footprint.

    A return is an obstacle when its footprint-frame height lies in
    ``(obstacle_min_height_m, obstacle_max_height_m]`` (above the ground, below the robot's top) and it
    lies within reach of any candidate trajectory (and, with ``ignore_inside_body``, outside the
    body's outline). Non-finite points are dropped.
    See :func:`obstacle_returns` for the arithmetic.
    """
    return obstacle_returns(scan, config, with_solid=False)[0]


def obstacle_returns(
    scan: LidarScan | None, config: DWAConfig, with_solid: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(points, solid, height)``: the obstacle returns' ``(N, 2)`` xy [m] (:func:`obstacle_points`),
    ``(N,)`` bool, whether each lies on a locally consistent surface (:func:`solid_returns`; all
    False without ``with_solid``), and ``(N,)`` their heights z [m], all in the footprint frame.
    Their cells of the organised scan are :func:`obstacle_cells`'.
    """
    if scan is None:
        return np.zeros((0, 2)), np.zeros(0, dtype=bool), np.zeros(0)
    rows, cols, xy, z = obstacle_cells(scan, config)
    solid = solid_returns(scan, rows, cols, config) if with_solid else np.zeros(rows.size, dtype=bool)
    return xy, solid, z


def obstacle_cells(
    scan: LidarScan, config: DWAConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, cols, xy, z)`` of the obstacle returns (:func:`obstacle_points`): their ring and
    column in the organised scan, ``(N, 2)`` xy and ``(N,)`` height z in the footprint frame [m].

    Only the returns that can pass both of :func:`obstacle_points`' tests are turned into points, in
    the arithmetic of :meth:`~graspe.interfaces.LidarScan.points_footprint`: a point of range r lies at
    least ``r - |t|`` from the footprint origin (t the mount's offset), so with a height of at most
    ``z_max`` in magnitude its horizontal distance is at least ``sqrt((r - |t|)^2 - z_max^2)``.
    """
    reach = config.v_max_mps * config.horizon_s + math.hypot(*config.half_extent_m) + 0.1  # [m]
    z_abs = max(abs(config.obstacle_min_height_m), abs(config.obstacle_max_height_m))
    t = scan.mount.translation()
    r_max = float(np.linalg.norm(t)) + math.hypot(reach, z_abs) + 1e-6
    ranges = np.asarray(scan.ranges_m)
    with np.errstate(invalid="ignore"):
        rows, cols = np.nonzero(np.isfinite(ranges) & (ranges <= r_max))
    el, az = scan.elevation_rad, scan.azimuth_rad
    ce, se, ca, sa = np.cos(el)[rows], np.sin(el)[rows], np.cos(az)[cols], np.sin(az)[cols]
    r = ranges[rows, cols].astype(np.float64)
    sensor = np.stack([r * ce * ca, r * ce * sa, r * se], axis=-1)
    sensor = sensor.astype(np.float32).astype(np.float64)  # as LidarScan.points_sensor rounds them
    pts = (sensor @ scan.mount.rotation().T + t).astype(np.float32).astype(np.float64)
    z = pts[:, 2]
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(pts).all(axis=1)
        keep &= (z > config.obstacle_min_height_m) & (z <= config.obstacle_max_height_m)
        keep &= np.hypot(pts[:, 0], pts[:, 1]) <= reach
        if config.ignore_inside_body:  # only what the robot stands in, or its legs, can be there
            keep &= (np.abs(pts[:, 0]) > 0.5 * config.footprint_length_m) | (
                np.abs(pts[:, 1]) > 0.5 * config.footprint_width_m
            )
    return rows[keep], cols[keep], np.ascontiguousarray(pts[keep, :2]), np.ascontiguousarray(pts[keep, 2])


def solid_returns(scan: LidarScan, rows: np.ndarray, cols: np.ndarray, config: DWAConfig) -> np.ndarray:
    """Whether the returns at ``(rows, cols)`` of an organised scan lie on locally consistent surfaces.

    A return is *solid* when of the ``solid_neighbours`` returns on each side of it along its ring,
    spaced ``solid_spacing_deg`` apart, all but at most one exist (a VLP-16 loses many returns within
    a metre) and no range step between consecutive ones exceeds both what a surface at
    ``solid_max_incidence_deg`` to the beam gives and ``solid_noise_steps`` standard deviations of
    the difference of two returns with the range noise ``solid_range_noise_m``; and the returns of
    the ``solid_run`` next columns on both sides pass too (a consistent neighbourhood among
    scattered or jittering returns is chance, five side by side are not). Trunks, rocks, bushes and
    walls are solid; the returns scattered through tall grass (a random depth inside the patch at
    every ray) are not, nor, mostly, the jittering returns of foliage, nor the returns at an
    occlusion boundary. This is the neighbourhood test of LOAM's feature selection (and of r_point's), with a
    noise floor, so that a surface a metre away keeps its returns.
    """
    ranges = np.asarray(scan.ranges_m, dtype=np.float64)
    n_cols = ranges.shape[1]
    if rows.size == 0:
        return np.zeros(0, dtype=bool)
    step, circular = scan.azimuth_step()
    q = max(1, round(math.radians(config.solid_spacing_deg) / step))
    s = config.solid_neighbours
    r0 = ranges[rows, cols]
    limit = np.maximum(
        math.tan(math.radians(config.solid_max_incidence_deg)) * step * q * r0,
        config.solid_noise_steps * math.sqrt(2.0) * config.solid_range_noise_m,
    )
    solid = np.ones(rows.size, dtype=bool)
    for sign in (-1, 1):
        prev, found = r0, np.zeros(rows.size, dtype=np.int64)
        for o in range(1, s + 1):
            c = cols + sign * o * q
            if circular:
                c = c % n_cols
                r = ranges[rows, c]
            else:
                inside = (c >= 0) & (c < n_cols)
                r = np.full(rows.size, np.nan)
                r[inside] = ranges[rows[inside], c[inside]]
            with np.errstate(invalid="ignore"):
                there = np.isfinite(r) & (r > 0)
                solid &= ~there | (np.abs(r - prev) <= limit)
            prev = np.where(there, r, prev)
            found += there
        solid &= found >= max(1, s - 1)  # a lost return (near-range dropout) is passed over
    # A consistent neighbourhood inside scattering or foliage is chance; a run of them is not: keep
    # the returns whose ``solid_run`` columns on each side pass too.
    grid = np.zeros(ranges.shape, dtype=bool)
    grid[rows[solid], cols[solid]] = True
    run = solid.copy()
    for o in range(1, config.solid_run + 1):
        for c in (cols - o, cols + o):
            if circular:
                run &= grid[rows, c % n_cols]
            else:
                run &= grid[rows, np.clip(c, 0, n_cols - 1)] & (c >= 0) & (c < n_cols)
    return run


def footprint_samples(config: DWAConfig) -> np.ndarray:
    """``(M, 2)`` points [m] covering the footprint (with its margin) at most one grid cell apart
    (read-only: one array per footprint, shared by every check)."""
    hx, hy = config.half_extent_m
    return _footprint(float(hx), float(hy), float(config.grid_cell_m))[0]


@functools.lru_cache(maxsize=64)
def _footprint(hx: float, hy: float, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The samples of :func:`footprint_samples`, their x and y as contiguous rows, and the reach ``r``
    [cells] of :func:`collision_index`'s prefilter."""
    xs = np.linspace(-hx, hx, max(2, math.ceil(2 * hx / cell) + 1))
    ys = np.linspace(-hy, hy, max(2, math.ceil(2 * hy / cell) + 1))
    fp = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    r = math.floor(float(np.max(np.hypot(fp[:, 0], fp[:, 1]))) / cell + 1e-6) + 1  # rounding-safe
    fx, fy = np.ascontiguousarray(fp[:, 0]), np.ascontiguousarray(fp[:, 1])
    for a in (fp, fx, fy):
        a.setflags(write=False)
    return fp, fx, fy, r


def collision_index(
    trajectories: np.ndarray, points_xy: np.ndarray, config: DWAConfig, prefilter: bool = True
) -> np.ndarray:
    """Index of the first pose of each trajectory whose footprint covers an obstacle.

    The obstacle points are rasterised into an occupancy grid of ``grid_cell_m`` cells around the
    robot (as a costmap) and the footprint is sampled at the same spacing, so a check costs the same
    for any number of points; contact is found to within about 0.7 cell (covered by the margin).

    The loops are compiled (:func:`graspe.jit.kernel`: without the interpreter lock, each trajectory's
    poses in order until the first contact). With ``prefilter`` (the same result, faster) the footprint
    samples are only looked up for the poses near an obstacle: every sample of a pose lies within
    ``r = floor(R / cell) + 1`` cells of the pose centre's cell on each axis (R the footprint's
    circumradius), so a pose whose ``(2 r + 1)``-cell square holds no occupied cell, counted in O(1)
    from the grid's summed-area table, cannot cover one.

    Args:
        trajectories: ``(K, S, 3)`` poses.
        points_xy: ``(N, 2)`` obstacle points in the footprint frame [m].
        config: Footprint, margin and grid cell.
        prefilter: Skip the poses that the summed-area table clears.

    Returns:
        ``(K,)`` int: the first colliding sample, or ``S`` (one past the end) when none collides.

    Raises:
        ValueError: If a pose or an obstacle point is not finite.
    """
    k, s, _ = trajectories.shape
    first = np.full(k, s, dtype=np.int64)
    if points_xy.shape[0] == 0 or k * s == 0:
        return first
    cell = float(config.grid_cell_m)
    hx, hy = config.half_extent_m
    _, fx, fy, r = _footprint(float(hx), float(hy), cell)
    poses = np.ascontiguousarray(trajectories, dtype=np.float64).reshape(-1, 3)
    points = np.ascontiguousarray(points_xy, dtype=np.float64)
    if not (np.isfinite(poses).all() and np.isfinite(points).all()):  # the compiled loop indexes by them
        raise ValueError("collision_index: expected finite poses and obstacle points")
    heading = poses[:, 2]
    _first_contacts(poses, np.cos(heading), np.sin(heading), s, points, cell, fx, fy, r, prefilter, first)
    return first


@kernel
def _first_contacts(poses: np.ndarray, cos: np.ndarray, sin: np.ndarray, s: int, points: np.ndarray,
                    cell: float, fx: np.ndarray, fy: np.ndarray, r: int, prefilter: bool,
                    first: np.ndarray) -> None:
    """:func:`collision_index`'s loops: ``first[c]`` the first of the ``s`` poses of trajectory ``c``
    (rows ``c s .. c s + s - 1`` of ``poses``, headings' ``cos`` and ``sin`` given) whose footprint
    samples ``(fx, fy)`` meet a cell of the grid of ``points``; left as it is where none does. The grid
    spans the points with one cell to spare on each side, and a free border around it takes every
    sample that falls outside."""
    n = points.shape[0]
    lo0, lo1, hi0, hi1 = points[0, 0], points[0, 1], points[0, 0], points[0, 1]
    for i in range(1, n):
        lo0, hi0 = min(lo0, points[i, 0]), max(hi0, points[i, 0])
        lo1, hi1 = min(lo1, points[i, 1]), max(hi1, points[i, 1])
    lo0 -= cell
    lo1 -= cell
    nx = math.floor((hi0 + cell - lo0) / cell) + 1
    ny = math.floor((hi1 + cell - lo1) / cell) + 1
    grid = np.zeros((nx + 2, ny + 2), dtype=np.bool_)
    for i in range(n):
        grid[math.floor((points[i, 0] - lo0) / cell) + 1,
             math.floor((points[i, 1] - lo1) / cell) + 1] = True
    sat = np.zeros((nx + 1, ny + 1), dtype=np.int32)  # summed-area table of the grid inside the border
    if prefilter:
        for x in range(nx):
            row = 0
            for y in range(ny):
                row += grid[x + 1, y + 1]
                sat[x + 1, y + 1] = sat[x, y + 1] + row
    for c in range(first.shape[0]):
        for t in range(s):
            i = c * s + t
            px, py = poses[i, 0], poses[i, 1]
            if prefilter:
                # the (2 r + 1)-cell square about the pose centre's cell, clipped to the grid
                cx, cy = math.floor((px - lo0) / cell), math.floor((py - lo1) / cell)
                x0, x1 = min(max(cx - r, 0), nx), min(max(cx + r + 1, 0), nx)
                y0, y1 = min(max(cy - r, 0), ny), min(max(cy + r + 1, 0), ny)
                if x1 <= x0 or y1 <= y0 or sat[x1, y1] - sat[x0, y1] - sat[x1, y0] + sat[x0, y0] <= 0:
                    continue
            hit = False
            for j in range(fx.shape[0]):
                wx = px + cos[i] * fx[j] - sin[i] * fy[j]
                wy = py + sin[i] * fx[j] + cos[i] * fy[j]
                ix = min(max(math.floor((wx - lo0) / cell), -1), nx)
                iy = min(max(math.floor((wy - lo1) / cell), -1), ny)
                if grid[ix + 1, iy + 1]:
                    hit = True
                    break
            if hit:
                first[c] = t
                break


def predict_path(candidates: np.ndarray, lengths_m: np.ndarray) -> np.ndarray:
    """Poses ``(K, P, 3)`` along each candidate's curve, by arc length (Fox et al.'s curvature).

    A candidate with ``v > 0`` follows a circle of curvature ``κ = w / v`` whatever its speed; the
    obstacle distance is measured along this curve, so slowing down never hides an obstacle beyond the
    time horizon. A candidate with ``v <= 0`` has no path: its poses all sit at the origin.

    Args:
        candidates: ``(K, 2)`` velocities ``(v, w)``.
        lengths_m: ``(P,)`` arc lengths [m].
    """
    v = candidates[:, 0:1]
    kappa = np.where(v > 0, candidates[:, 1:2] / np.where(v > 0, v, 1.0), 0.0)  # [1/m]
    s = np.asarray(lengths_m, dtype=np.float64)[None, :] * (v > 0)
    yaw = kappa * s
    straight = np.abs(kappa) < 1e-9
    k_safe = np.where(straight, 1.0, kappa)
    x = np.where(straight, s, np.sin(yaw) / k_safe)
    y = np.where(straight, 0.5 * kappa * s * s, (1.0 - np.cos(yaw)) / k_safe)
    return np.stack([x, y, yaw], axis=-1)


def obstacle_distance(candidates: np.ndarray, points_xy: np.ndarray, config: DWAConfig) -> np.ndarray:
    """dist: the free path along each candidate's curve before the footprint meets an obstacle [m].

    The curve is checked for ``distance_cap_m`` every ``path_step_m``; the free path is the arc length
    of the last free sample (0 when the footprint covers an obstacle now, ``inf`` when the checked curve
    is free). A candidate with ``v <= 0`` has no path: 0.

    Returns:
        ``(K,)`` free path lengths [m].
    """
    n = max(1, math.ceil(config.distance_cap_m / config.path_step_m - 1e-9))
    lengths = np.linspace(0.0, config.distance_cap_m, n + 1)
    path = predict_path(candidates, lengths)
    if config.contact_margin_m is None:
        first = collision_index(path, points_xy, config)
    else:
        first = _first_contact(path, points_xy, config)
    free = np.where(first > n, np.inf, lengths[np.maximum(first - 1, 0)])
    free = np.where(first == 0, 0.0, free)
    return np.where(candidates[:, 0] > 0, free, 0.0)


def _first_contact(path: np.ndarray, points_xy: np.ndarray, config: DWAConfig) -> np.ndarray:
    """:func:`collision_index` with ``contact_margin_m`` for the points already inside the margin."""
    clear, band = _contact_split(points_xy, config)
    contact = _contact_config(config)
    hx, hy = (h + config.grid_cell_m for h in contact.half_extent_m)  # the grid's rounding included
    touching = (np.abs(band[:, 0]) <= hx) & (np.abs(band[:, 1]) <= hy)
    first = np.full(path.shape[0], path.shape[1], dtype=np.int64)
    if clear.shape[0]:
        first = np.minimum(first, collision_index(path, clear, config))
    if np.any(~touching):
        first = np.minimum(first, collision_index(path, band[~touching], contact))
    if np.any(touching):  # within the contact margin now: only a motion towards them is refused
        first = np.minimum(first, collision_index(path[:, 1:], band[touching], contact) + 1)
    return first


def _contact_split(points_xy: np.ndarray, config: DWAConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(clear, band)``: the points outside the footprint with its margin, and those already inside
    the margin (checked with ``contact_margin_m`` only, so that a return beside or behind the robot
    that is already within the margin does not block every motion, while the body still may not
    touch it). "Within" includes the grid's rounding (one cell), as :func:`collision_index` finds
    contact to within a cell: a return just outside the margin would otherwise count as clear and
    still be hit at the first pose."""
    hx, hy = (h + config.grid_cell_m for h in config.half_extent_m)
    band = (np.abs(points_xy[:, 0]) <= hx) & (np.abs(points_xy[:, 1]) <= hy)
    return points_xy[~band], points_xy[band]


@functools.lru_cache(maxsize=8)
def _contact_config(config: DWAConfig) -> DWAConfig:
    return dataclasses.replace(config, safety_margin_m=config.contact_margin_m or 0.0)


def turn_clearance(w_radps: np.ndarray, points_xy: np.ndarray, config: DWAConfig) -> np.ndarray:
    """The free angle of an in-place turn in the direction of each ``w`` before the footprint sweeps
    into an obstacle [rad] (``inf`` when a half turn is free, 0 when in contact now).

    Points already inside the footprint (with its margin) are left out: they are in contact
    whatever the robot does, and only new contacts are a reason not to turn. With
    ``contact_margin_m`` they are checked with that smaller margin instead, and only the points
    inside that are left out.
    """
    w = np.asarray(w_radps, dtype=np.float64).reshape(-1)
    n = max(1, math.ceil(math.pi / config.turn_step_rad - 1e-9))
    angles = np.linspace(0.0, math.pi, n + 1)
    poses = np.zeros((w.size, n + 1, 3))
    poses[..., 2] = np.sign(w)[:, None] * angles[None, :]
    first = np.full(w.size, n + 1, dtype=np.int64)
    groups = [(points_xy, config)]  # points inside the margin: left out
    if config.contact_margin_m is not None:
        groups = list(zip(_contact_split(points_xy, config), (config, _contact_config(config)), strict=True))
    for pts, cfg in groups:
        hx, hy = cfg.half_extent_m
        pts = pts[(np.abs(pts[:, 0]) > hx) | (np.abs(pts[:, 1]) > hy)]
        if pts.shape[0]:
            first = np.minimum(first, collision_index(poses, pts, cfg))
    free = np.where(first > n, np.inf, angles[np.maximum(first - 1, 0)])
    return np.where(first == 0, 0.0, free)


def admissible_velocities(
    candidates: np.ndarray, free_distance_m: np.ndarray, free_angle_rad: np.ndarray, config: DWAConfig,
    current_v_mps: float = 0.0,
) -> np.ndarray:
    """V_a (line 12): velocities from which the robot stops before the nearest obstacle on its curve.

    Fox et al.'s ``v <= sqrt(2 dist v̇_b)``, with the path covered during one reaction time added and
    the braking jerk-limited as the shaper brakes (:func:`braking_distance`): ``v t_r + b(v) <= dist``,
    which is ``v t_r + v^2 / (2 v̇) <= dist`` at infinite jerk. With ``config.brake_from_current`` the
    speed braked from is ``max(v, current_v_mps)``: a candidate slower than the robot is a speed the
    robot has not reached yet. An in-place turn (``v = 0``) must stop within its free angle:
    ``|w| t_r + b(|w|) <= angle``.

    Args:
        candidates: ``(K, 2)`` velocities.
        free_distance_m: ``(K,)`` from :func:`obstacle_distance`.
        free_angle_rad: ``(K,)`` from :func:`turn_clearance` (used where ``v <= 0``).
        config: Accelerations and reaction time.
        current_v_mps: The robot's forward speed now (odometry) [m/s].

    Returns:
        ``(K,)`` bool.
    """
    v, w = candidates[:, 0], np.abs(candidates[:, 1])
    if config.brake_from_current:
        v = np.maximum(v, current_v_mps)
    tr = config.reaction_time_s
    stop_d = v * tr + braking_distance(v, config.a_v_mps2, config.j_v_mps3)  # [m]
    stop_a = w * tr + braking_distance(w, config.a_w_radps2, config.j_w_radps3)  # [rad]
    return np.where(v > 0, stop_d <= free_distance_m, stop_a <= free_angle_rad)


def braking_distance(speed: np.ndarray, accel: float, jerk: float) -> np.ndarray:
    """Distance (or angle) covered while braking from ``speed`` to rest with the deceleration limited
    to ``accel`` and its rate of change to ``jerk``, starting at zero deceleration (the profile the
    jerk-limited shaper follows).

    The deceleration ramps up at ``jerk``, holds at ``accel`` when the speed allows, and ramps down;
    the speed curve is point-symmetric about the braking's midpoint, so the distance is
    ``speed * duration / 2`` with the duration ``speed / accel + accel / jerk`` when ``speed >=
    accel^2 / jerk`` and ``2 sqrt(speed / jerk)`` below it. ``jerk = inf`` gives ``speed^2 / (2 accel)``.
    """
    s = np.abs(np.asarray(speed, dtype=np.float64))
    if math.isinf(jerk):
        return s * s / (2.0 * accel)
    duration = np.where(s >= accel * accel / jerk, s / accel + accel / jerk, 2.0 * np.sqrt(s / jerk))
    return s * duration / 2.0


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
def _to_odometry(pose: tuple[float, float, float], xy: np.ndarray) -> np.ndarray:
    """``(N, 2)`` points in the footprint frame at ``pose`` -> the odometry frame."""
    x, y, yaw = pose
    cos, sin = math.cos(yaw), math.sin(yaw)
    return np.stack([x + cos * xy[:, 0] - sin * xy[:, 1], y + sin * xy[:, 0] + cos * xy[:, 1]], axis=1)


def _to_footprint(pose: tuple[float, float, float], xy: np.ndarray) -> np.ndarray:
    """``(N, 2)`` points in the odometry frame -> the footprint frame at ``pose``."""
    x, y, yaw = pose
    cos, sin = math.cos(yaw), math.sin(yaw)
    d = xy - (x, y)
    return np.stack([cos * d[:, 0] + sin * d[:, 1], -sin * d[:, 0] + cos * d[:, 1]], axis=1)


def _nearest_column(azimuth_rad: np.ndarray, query_rad: np.ndarray) -> np.ndarray:
    """Index of the column whose azimuth is nearest to each query angle (any order, wrapping)."""
    az = np.mod(np.asarray(azimuth_rad, dtype=np.float64), 2 * math.pi)
    order = np.argsort(az)
    srt = az[order]
    q = np.mod(query_rad, 2 * math.pi)
    hi = np.searchsorted(srt, q) % srt.size
    lo = (hi - 1) % srt.size
    gap_lo = np.abs((srt[lo] - q + math.pi) % (2 * math.pi) - math.pi)
    gap_hi = np.abs((srt[hi] - q + math.pi) % (2 * math.pi) - math.pi)
    return order[np.where(gap_lo <= gap_hi, lo, hi)]


def _fresh(stamp_s: float, now_s: float, max_age_s: float) -> bool:
    return math.isfinite(stamp_s) and math.isfinite(now_s) and abs(now_s - stamp_s) <= max_age_s


def _finite_or(value: float, default: float) -> float:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else default


class ObstacleMemory:
    """The solid obstacle returns of recent scans, kept in the odometry frame (``DWAConfig.memory_s``),
    to fill the LiDAR's blind zone.

    A remembered return joins the current scan's obstacles until a scan shows free space there: a
    beam that passes its xy at or under its height and comes back beyond it (:meth:`seen_through`).
    A low rock stays, although the rings pass over it once the robot is near: on Spot the body hides
    the rings from -9 degrees down ahead of the sensor on its back, so a 0.3 m rock drops out of the
    scan about 2.5 m ahead, and a beam that gives no return (the body, a dropout) or stops short
    shows nothing. A trunk that is not there any more is cleared by the ground returns behind it.
    Where the scan sees the obstacle itself, its returns and the remembered ones overlap. The memory
    is a set of grid cells (``grid_cell_m``) with the newest return of each and the number of scans
    that saw one there; only cells seen solid in ``memory_confirm_scans`` scans count, so that the
    rare chance-solid return of foliage does not pile up, while a rock's cells are seen by scan after
    scan. Cells older than ``memory_s``, farther than ``memory_radius_m`` from the robot or seen
    through are dropped at each update, and none inside the body's outline is used (see
    :func:`obstacle_points`).
    """

    def __init__(self, config: DWAConfig, clear_margin_m: float = 0.1) -> None:
        self.config = config
        self.clear_margin_m = clear_margin_m
        self.clear()

    def __len__(self) -> int:
        return int(self._xyz.shape[0])

    def clear(self) -> None:
        """Forget every remembered return."""
        self._xyz, self._stamp, self._seen = np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
        self._last_scan_s = math.nan

    def seen_through(self, scan: LidarScan, local: np.ndarray) -> np.ndarray:
        """``(M,)`` whether ``scan`` shows free space at each of the ``(M, 3)`` footprint-frame
        returns ``local``: a beam of the return's azimuth column, at or below its elevation (so that
        it passes the return's xy at or under its height), came back more than ``clear_margin_m``
        beyond it. A beam that passes over the return (a low rock under the rings), one that gave no
        return (blocked by the robot's own body, or a dropout) or one that stopped short (something
        nearer hides it) shows nothing there."""
        sensor = (local - scan.mount.translation()) @ scan.mount.rotation()  # into the sensor frame
        dist = np.hypot(sensor[:, 0], sensor[:, 1])
        el = np.asarray(scan.elevation_rad, dtype=np.float64)
        col = _nearest_column(scan.azimuth_rad, np.arctan2(sensor[:, 1], sensor[:, 0]))
        reach = np.cos(el)[:, None] * scan.ranges_m[:, col].astype(np.float64)  # (rings, M) horizontal
        under = el[:, None] <= np.arctan2(sensor[:, 2], dist)[None, :]
        with np.errstate(invalid="ignore"):  # NaN: no return, nothing seen
            beyond = reach > dist[None, :] + self.clear_margin_m
        return np.any(under & beyond, axis=0)

    def update(
        self, now_s: float, pose: tuple[float, float, float], scan: LidarScan | None,
        points: np.ndarray, solid: np.ndarray, height: np.ndarray, remember: bool = True,
    ) -> np.ndarray:
        """Remember this scan's solid returns; return the confirmed earlier ones it cannot see.

        Args:
            now_s: The observation's stamp [s].
            pose: The robot's odometry pose ``(x, y, yaw)`` at the observation.
            scan: The scan (``None``: no scan, nothing is seen through; a scan whose stamp was seen
                before adds nothing).
            points: ``(N, 2)`` this scan's obstacle returns, footprint frame [m].
            solid: ``(N,)`` which of them are solid.
            height: ``(N,)`` their heights [m].
            remember: Add this scan's returns (``False``: only forget and answer; a later call may
                still add the scan).

        Returns:
            ``(M, 2)`` the confirmed remembered returns outside the body's outline, footprint frame
            [m]. Those older than ``memory_s``, farther than ``memory_radius_m`` or seen through by
            this scan are forgotten first.
        """
        c = self.config
        local = np.column_stack([_to_footprint(pose, self._xyz[:, :2]), self._xyz[:, 2]])
        keep = (now_s - self._stamp <= c.memory_s) & (np.hypot(local[:, 0], local[:, 1]) <= c.memory_radius_m)
        if scan is not None and local.shape[0]:
            keep &= ~self.seen_through(scan, local)  # seen free: forgotten
        self._xyz, self._stamp, self._seen = self._xyz[keep], self._stamp[keep], self._seen[keep]
        local = local[keep]
        outside = (np.abs(local[:, 0]) > 0.5 * c.footprint_length_m) | (
            np.abs(local[:, 1]) > 0.5 * c.footprint_width_m
        )
        use = (self._seen >= c.memory_confirm_scans) & outside
        earlier = np.ascontiguousarray(local[use, :2])
        if remember and scan is not None and scan.stamp_s != self._last_scan_s:
            self._last_scan_s = scan.stamp_s
            near = solid & (np.hypot(points[:, 0], points[:, 1]) <= c.memory_radius_m)
            new, z = points[near], height[near]
            world = np.column_stack([_to_odometry(pose, new), z])
            _, one = np.unique(np.floor(world / c.grid_cell_m).astype(np.int64), axis=0, return_index=True)
            world = world[one]  # one return per cell and scan
            xyz = np.concatenate([world, self._xyz])
            stamp = np.concatenate([np.full(world.shape[0], scan.stamp_s), self._stamp])
            seen = np.concatenate([np.ones(world.shape[0], dtype=np.int64), self._seen])
            cells = np.floor(xyz / c.grid_cell_m).astype(np.int64)
            _, first, inverse = np.unique(cells, axis=0, return_index=True, return_inverse=True)
            self._seen = np.bincount(inverse.reshape(-1), weights=seen).astype(np.int64)  # scans per cell
            self._xyz, self._stamp = xyz[first], stamp[first]  # the newest return of each cell
        return earlier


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
            keep.insert(0, (stamp_s, _to_odometry(pose, points)))
        self._turn_memory = keep
        earlier = np.concatenate([p for _, p in keep[1:]]) if len(keep) > 1 else np.zeros((0, 2))
        return np.concatenate([points, _to_footprint(pose, earlier)])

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
