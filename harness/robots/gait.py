"""Trotting gait controller that tracks a commanded body twist.

The controller is written against the kinematics read from a robot's URDF (:class:`LegKinematics`):
hip positions, the nominal standing feet (centred under the whole robot's centre of mass, which
pinocchio gives from the URDF's inertias) and the standing height come from the model, so every
registry robot walks with it. Each control tick it

1. advances the gait phase (diagonal pairs FL+HR and FR+HL, half a period apart);
2. moves stance feet backwards in the horizontal frame at the reference twist
   (``p_dot = -v - w x p``), which pushes the body forward at that twist when the feet grip, plus a
   proportional and a bounded integral correction by the measured twist error; the error fed back is
   clipped (``max_feedback_error_*``), so a push or a stumble is left to the foot placement instead
   of being fought by the stance legs;
3. swings the other feet towards a touchdown point chosen by Raibert's heuristic,
   ``p_td = p_nominal + v T_st / 2 + k_v (v_meas - v_ref)`` plus the yaw rotation of the nominal
   point over half a stance, along a cubic Hermite whose end tangents are a stance foot's velocity
   relative to the body (the foot leaves and lands at zero ground speed), under a sine arch;
4. expresses the targets in the base frame (stance targets as if the body were level, so the stance
   legs level it; swing targets through the measured roll and pitch, so feet land on the ground);
5. solves leg IK through pinocchio and returns joint targets for PyBullet's joint PD.

Joint PD: PyBullet's position motor is a velocity-level constraint, solved with the contacts up to
the joint's torque limit, that asks for the joint speed ``qd* + k_p (q* - q) / dt_physics`` at the
end of each physics step (``k_p`` = :attr:`GaitParams.position_gain`, velocity gain 1). A large
``k_p`` turns millimetre conflicts between the targets and the ground (a foot touching down a little
early, a body that sags a little under load) into torques at the limit: at 0.6, Spot trotting at
0.8 m/s had a joint at its torque limit in 24 % of the samples (6 % at 0.05), and every robot fell in
random soaks or on the fixed profile. At 0.05 a position error closes at 25 /s (2 ms physics) while
the speed target is still tracked at once; see ``harness/robots/README.md`` for the measurements.

The trot starts when the reference or the body's drift (its velocity averaged over a gait period,
so the sway of stepping in place does not count) leaves the rest band, and stops at a pair switch
after ``stand_after_s`` at rest.

Frames: ``H`` is the horizontal frame at the base origin, yaw-aligned with the body, z up. ``B`` is
the base link frame. Foot positions are those of the foot frames (the centres of the foot spheres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from graspe.floats import np_clip, np_clip_float_bounds, np_maximum, np_minimum
from harness.robots.kinematics import LegKinematics
from harness.robots.registry import RobotSpec

# Phase offsets of FL, FR, HL, HR in a trot: the diagonals FL+HR and FR+HL alternate.
TROT_OFFSETS = np.array([0.0, 0.5, 0.5, 0.0])
_TROT_OFFSETS = tuple(float(v) for v in TROT_OFFSETS)


@dataclass(frozen=True)
class GaitParams:
    """Settings of the trot (defaults scaled to the robot by :meth:`for_robot`).

    Attributes:
        period_s: Full gait cycle [s]; each diagonal pair is in stance for ``duty * period_s``.
        duty: Fraction of the cycle a foot is on the ground.
        swing_height_m: Peak foot lift during swing [m].
        raibert_gain_s: Gain k_v of the velocity feedback in the touchdown point [s].
        velocity_filter_s: Time constant of the low-pass on the measured body velocity [s].
        start_speed_mps: Reference speed above which the robot starts stepping [m/s].
        start_yaw_rate_radps: Reference yaw rate above which the robot starts stepping [rad/s].
        stand_after_s: Time at rest after which the robot stops stepping and stands [s].
        max_step_m: Largest touchdown offset from the nominal foot point [m].
        stance_feedback_gain: Proportional correction of the stance feet's speed by the twist error.
        stance_integral_gain_per_s: Integral correction of the stance feet's speed [1/s].
        max_stance_correction: Bound of the integral correction, relative to the reference.
        max_feedback_error_mps: Clip of the linear twist error that the stance correction sees [m/s].
        max_feedback_yaw_error_radps: Clip of the yaw-rate error that the stance correction sees
            [rad/s].
        stance_tilt_compensation: Fraction of the measured roll and pitch that stance targets follow
            (0 levels the body through the stance legs at full stiffness; 1 does not level it).
        body_height_m: Height of the base origin above the ground while walking [m]
            (``None``: the model's standing height).
        position_gain: PyBullet joint PD position gain ``k_p``: the fraction of the joint position error
            that the motor asks to close per physics step (see the module docstring).
        velocity_gain: PyBullet joint PD velocity gain (1: the joint speed target is tracked at once).
    """

    period_s: float = 0.4
    duty: float = 0.55
    swing_height_m: float = 0.10
    raibert_gain_s: float = 0.10
    velocity_filter_s: float = 0.05
    start_speed_mps: float = 0.02
    start_yaw_rate_radps: float = 0.02
    stand_after_s: float = 0.5
    max_step_m: float = 0.25
    stance_tilt_compensation: float = 0.3
    stance_feedback_gain: float = 0.3
    stance_integral_gain_per_s: float = 1.0
    max_stance_correction: float = 0.3
    max_feedback_error_mps: float = 0.1
    max_feedback_yaw_error_radps: float = 0.2
    body_height_m: float | None = None
    position_gain: float = 0.05
    velocity_gain: float = 1.0

    def __post_init__(self) -> None:
        from graspe.validation import require_positive, require_range

        name = type(self).__name__
        for f in (
            "period_s",
            "swing_height_m",
            "velocity_filter_s",
            "stand_after_s",
            "max_step_m",
            "max_feedback_error_mps",
            "max_feedback_yaw_error_radps",
        ):
            require_positive(name, f, getattr(self, f))
        require_range(name, "duty", self.duty, 0.3, 0.8)
        require_range(name, "raibert_gain_s", self.raibert_gain_s, 0.0, 1.0)
        require_range(name, "position_gain", self.position_gain, 0.0, 1.0)
        require_range(name, "velocity_gain", self.velocity_gain, 0.0, 10.0)

    @classmethod
    def for_robot(cls, spec: RobotSpec, kin: LegKinematics) -> GaitParams:
        """Defaults scaled to the robot's leg length (``spec.gait`` overrides them)."""
        scale = kin.standing_height_m / 0.5
        base = cls(
            period_s=0.4 * math.sqrt(scale),
            swing_height_m=0.10 * scale,
            max_step_m=0.25 * scale,
            raibert_gain_s=0.10 * math.sqrt(scale),
        )
        overrides = dict(getattr(spec, "gait", None) or {})
        known = {k: v for k, v in overrides.items() if k in cls.__dataclass_fields__}
        return cls(**{**base.__dict__, **known})


@dataclass
class BodyState:
    """Measured base state the controller needs (world frame unless said otherwise).

    Attributes:
        position: Base position [m].
        rpy: Roll, pitch, yaw [rad].
        linear_velocity: Base linear velocity in the world frame [m/s].
        angular_velocity: Base angular velocity in the world frame [rad/s].
    """

    position: np.ndarray
    rpy: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    def horizontal_velocity(self) -> np.ndarray:
        """``(v_x, v_y, w_z)`` in the yaw-aligned horizontal frame."""
        c, s = math.cos(self.rpy[2]), math.sin(self.rpy[2])
        vx, vy = self.linear_velocity[0], self.linear_velocity[1]
        return np.array([c * vx + s * vy, -s * vx + c * vy, self.angular_velocity[2]])


def rotation_rp(roll: float, pitch: float) -> np.ndarray:
    """``R = R_y(pitch) R_x(roll)``: the base frame's tilt seen from the horizontal frame."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return ry @ rx


def centre_of_mass(kin: LegKinematics) -> np.ndarray:
    """Centre of mass of the whole robot at its standing angles, in the base frame [m].

    Pinocchio's ``centerOfMass`` leaves out the base link's inertia in a fixed-base model (it sits on
    joint 0), so the sum runs over every inertia here.
    """
    model, data = kin.model, kin.data
    q = pin.neutral(model)
    q[kin.q_index] = kin.stand_q
    pin.forwardKinematics(model, data, q)
    masses = np.array([inertia.mass for inertia in model.inertias])
    levers = np.array([data.oMi[i].act(inertia.lever) for i, inertia in enumerate(model.inertias)])
    return (masses[:, None] * levers).sum(axis=0) / masses.sum()


@dataclass
class _LegState:
    stance: np.ndarray  # (4,) bool
    feet_h: np.ndarray  # (4, 3) foot positions in H
    liftoff_h: np.ndarray  # (4, 3) where each swing began
    touchdown_h: np.ndarray = field(default_factory=lambda: np.zeros((4, 3)))


class TrotController:
    """Trot that tracks a body twist; outputs joint position targets each control tick.

    Args:
        spec: The robot.
        kin: Its leg kinematics (pinocchio, read from the URDF).
        dt_s: Control period [s].
        params: Gait settings (``None``: :meth:`GaitParams.for_robot`).
    """

    def __init__(
        self, spec: RobotSpec, kin: LegKinematics, dt_s: float, params: GaitParams | None = None
    ) -> None:
        self.spec = spec
        self.kin = kin
        self.dt_s = float(dt_s)
        self.params = params or GaitParams.for_robot(spec, kin)
        self.height_m = self.params.body_height_m or kin.standing_height_m
        nominal = np.array(kin.nominal_foot_positions, dtype=float)
        # Nominal stance points in H: under the nominal feet, at the walking height.
        self.nominal_h = nominal.copy()
        self.nominal_h[:, 2] = -(self.height_m - kin.foot_radius_m)
        # The nominal feet centred under the centre of mass: a trot's diagonals then both pass below
        # it, and the body does not rock from one diagonal to the other.
        self.com_b = centre_of_mass(kin)
        self.nominal_h[:, :2] += self.com_b[:2] - nominal[:, :2].mean(axis=0)
        self.phase = 0.0
        self.stepping = False
        self._rest_time_s = 0.0
        self._v_filt = [0.0, 0.0, 0.0]
        self._v_cycle = [0.0, 0.0, 0.0]  # measured twist low-passed over a gait period
        self._integral = [0.0, 0.0, 0.0]
        lin, yaw = self.params.max_feedback_error_mps, self.params.max_feedback_yaw_error_radps
        self._err_max = (float(lin), float(lin), float(yaw))
        self._nominal_h = self.nominal_h.tolist()
        self.q = np.array(spec.stand_q, dtype=float)
        self.reset()

    @property
    def stance_duration_s(self) -> float:
        """Time a foot spends on the ground per cycle [s]."""
        return self.params.duty * self.params.period_s

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start standing with all feet at the nominal points."""
        self.phase = 0.0
        self.stepping = False
        self._rest_time_s = 0.0
        self._v_filt[:] = [0.0, 0.0, 0.0]
        self._v_cycle[:] = [0.0, 0.0, 0.0]
        self._integral[:] = [0.0, 0.0, 0.0]
        self.legs = _LegState(
            stance=np.ones(4, dtype=bool),
            feet_h=self.nominal_h.copy(),
            liftoff_h=self.nominal_h.copy(),
            touchdown_h=self.nominal_h.copy(),
        )
        self.q = self.kin.inverse_kinematics(self.nominal_h, np.asarray(q if q is not None else self.q))

    def leg_phases(self) -> np.ndarray:
        """Phase of each leg in its own cycle, in [0, 1): stance first, then swing."""
        return (self.phase + TROT_OFFSETS) % 1.0

    def _update_stepping(self, ref: tuple[float, float, float]) -> None:
        moving = abs(ref[0]) > self.params.start_speed_mps or abs(ref[1]) > self.params.start_speed_mps
        moving = moving or abs(ref[2]) > self.params.start_yaw_rate_radps
        # Drift of the body (cycle average: the sway of stepping in place does not count) keeps it stepping.
        cx, cy = self._v_cycle[0], self._v_cycle[1]
        moving = moving or math.sqrt(cx * cx + cy * cy) > 2 * self.params.start_speed_mps
        if moving:
            self._rest_time_s = 0.0
            self.stepping = True
        else:
            self._rest_time_s += self.dt_s

    def step(self, ref: np.ndarray, body: BodyState) -> tuple[np.ndarray, np.ndarray]:
        """One control tick.

        Args:
            ref: Reference twist ``(v_x, v_y, w_z)`` in the body frame.
            body: The measured base state.

        Returns:
            Joint position targets (12,) and joint velocity targets (12,), in the spec's order.

        The arithmetic runs on Python floats, leg by leg (numpy's per-call cost dominates on arrays of
        four), each operation in the order of the array formulation it replaced and with numpy's tie
        rules (:mod:`graspe.floats`), so the targets are the array code's to the bit.
        """
        p = self.params
        dt = self.dt_s
        r = [float(v) for v in np.asarray(ref, dtype=float)]
        rvx, rvy, rwz = r
        alpha = dt / (p.velocity_filter_s + dt)
        measured = body.horizontal_velocity().tolist()
        vf, vc = self._v_filt, self._v_cycle
        beta = dt / (p.period_s + dt)
        for i in range(3):
            vf[i] += alpha * (measured[i] - vf[i])
            vc[i] += beta * (measured[i] - vc[i])
        self._update_stepping((rvx, rvy, rwz))

        legs = self.legs
        old_stance = legs.stance.tolist()
        if self.stepping:
            new_phase = (self.phase + dt / p.period_s) % 1.0
            # Stop at a pair switch once at rest for long enough: all four feet are down there.
            if self._rest_time_s >= p.stand_after_s:
                for boundary in (0.0, p.duty):
                    crossed = (self.phase < boundary <= new_phase) or (
                        boundary == 0.0 and new_phase < self.phase
                    )
                    if crossed:
                        new_phase = boundary
                        self.stepping = False
                        break
            self.phase = new_phase
        phases = [(self.phase + off) % 1.0 for off in _TROT_OFFSETS]
        stance = [ph < p.duty for ph in phases] if self.stepping else [True] * 4
        feet = legs.feet_h.tolist()
        liftoff = legs.liftoff_h.tolist()
        for i in range(4):
            if old_stance[i] and not stance[i]:  # lifting off
                liftoff[i] = list(feet[i])

        # Stance: the feet move backwards in H at the reference twist (no slip assumed), corrected
        # by the measured twist error (proportional and integral) for what slip and PD lag lose. The
        # error is clipped: a large one (a push) is the foot placement's to correct, and stance feet
        # that chase it drive the legs into their torque limits.
        err = [r[i] - vf[i] for i in range(3)]
        # np.minimum(np.maximum(err, -err_max), err_max)
        err_fb = [np_minimum(np_maximum(err[i], -self._err_max[i]), self._err_max[i]) for i in range(3)]
        integral = self._integral
        if self.stepping:
            for i in range(3):
                bound = p.max_stance_correction * np_maximum(abs(r[i]), 0.2)
                step = p.stance_integral_gain_per_s * err_fb[i] * dt
                integral[i] = np_clip(integral[i] + step, -bound, bound)
        else:
            integral[:] = [0.0, 0.0, 0.0]
        vx, vy, wz = (r[i] + p.stance_feedback_gain * err_fb[i] + integral[i] for i in range(3))
        nom = self._nominal_h
        for i in range(4):
            if stance[i]:
                f = feet[i]
                dx = -(vx - wz * f[1]) * dt
                dy = -(vy + wz * f[0]) * dt
                f[0] += dx
                f[1] += dy
                f[2] = nom[i][2]

        # Swing: towards Raibert's touchdown point.
        if not all(stance):
            t_st = self.stance_duration_s
            half_yaw = rwz * t_st / 2.0
            c, s = math.cos(half_yaw), math.sin(half_yaw)
            t_sw = (1.0 - p.duty) * p.period_s
            td = []
            for i in range(4):
                n0, n1, n2 = nom[i]
                rot_x = c * n0 - s * n1
                rot_y = s * n0 + c * n1
                # Raibert's velocity feedback. (The outward offset (h/g)^(1/2)/2 (v x w) that legged
                # controllers add for turns made this trot less stable in the benchmark turns: left out.)
                tx = rot_x + rvx * t_st / 2.0 - p.raibert_gain_s * err[0]
                ty = rot_y + rvy * t_st / 2.0 - p.raibert_gain_s * err[1]
                ox, oy = tx - n0, ty - n1
                norm = math.sqrt(ox * ox + oy * oy)
                scale = np_minimum(1.0, p.max_step_m / np_maximum(norm, 1e-9))
                tx, ty = n0 + ox * scale, n1 + oy * scale
                td.append([tx, ty, n2])
                if stance[i]:
                    continue
                # Swing progress at the end of this tick: the first swing tick already moves the foot
                # and the last one puts it on the touchdown point.
                sw = np_clip_float_bounds((phases[i] - p.duty) / (1.0 - p.duty) + dt / t_sw, 0.0, 1.0)
                # Horizontal: cubic Hermite from the lift-off point to the touchdown point, both end
                # tangents the body-relative velocity of a stance foot at the nominal point, so the
                # foot leaves and lands at zero ground speed. Hermite basis: h01 = s^2 (3 - 2 s),
                # h00 = 1 - h01, and h10 + h11 = s (1 - s) (1 - 2 s) for the two equal tangents.
                gx = (rwz * n1 - rvx) * t_sw
                gy = -(rvy + rwz * n0) * t_sw
                h_td = sw * sw * (3.0 - 2.0 * sw)
                h_tangent = sw * (1.0 - sw) * (1.0 - 2.0 * sw)
                lx, ly = liftoff[i][0], liftoff[i][1]
                # Vertical: a sine arch, which clears the ground at once after lift-off. (A
                # (1 - cos) arch, landing at zero vertical speed, made go2 fall on the fixed profile:
                # measured, left out.)
                feet[i] = [lx + h_td * (tx - lx) + h_tangent * gx, ly + h_td * (ty - ly) + h_tangent * gy,
                           n2 + p.swing_height_m * math.sin(math.pi * sw)]
            legs.touchdown_h = np.array(td)
        legs.stance = np.array(stance)
        legs.feet_h = np.array(feet)
        legs.liftoff_h = np.array(liftoff)
        feet_a = legs.feet_h
        stance_a = legs.stance

        # To the base frame. Swing feet go through the measured tilt, so they land on the ground;
        # stance feet through a fraction of it, so the stance legs pull the body towards level
        # (fraction 0: fully levelling; 1: holding the tilt).
        roll, pitch = float(body.rpy[0]), float(body.rpy[1])
        if self.stepping:
            w = p.stance_tilt_compensation
            # R^T p for each foot, as rows: p @ R.
            level = feet_a @ rotation_rp(w * roll, w * pitch)
            targets_b = np.where(stance_a[:, None], level, feet_a @ rotation_rp(roll, pitch))
        else:
            targets_b = feet_a.copy()
        self.targets_b = targets_b
        q_prev = self.q
        self.q = self.kin.inverse_kinematics(targets_b, q_prev)
        qd = (self.q - q_prev) / dt
        return self.q.copy(), qd
