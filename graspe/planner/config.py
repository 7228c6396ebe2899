"""The planner's configuration: :class:`DWAConfig`, its presets and planner names.

A planner name is a preset, optionally followed by fields set on it (``PRESET[,FIELD=VALUE...]``,
``graspe run/reproduce/trace --planner``); :func:`planner_name` gives the one spelling that tables
and sweeps use. The algorithm these fields steer is described in :mod:`graspe.planner.dwa`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from graspe.errors import ParameterError
from graspe.params import GraphParams, PlannerParams, ReliabilityParams
from graspe.validation import require_positive, require_positive_int, require_range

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
        already inside the safety margin and returns inside the body left out. See docs/measured.md,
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


__all__ = ["PLANNER_PRESETS", "DWAConfig", "planner_name"]
