"""SimBase: the simulated robot behind graspe's :class:`~graspe.interfaces.BaseController`.

A PyBullet world (its own physics client, never the global connection) with a registry robot that
either walks (``legged``: the trot of :mod:`harness.robots.gait` through PyBullet's joint PD) or
glides (``ideal``: the reference twist is imposed on the base and the legs are animated by the same
gait). The command contract is Spot's: a :class:`~graspe.interfaces.VelocityCommand` holds until its
expiry, and a robot without a valid command decelerates to rest within the robot-side limits.

One :class:`~harness.clock.SimClock` owns time; physics, gait control and anything a caller adds are
declared on it as integer multiples of the physics step. In lockstep use (call :meth:`SimBase.step`
or :meth:`SimBase.run_for`) a seeded run is deterministic bit for bit.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from graspe.errors import CommandClampedWarning, InvalidCommandError
from graspe.interfaces import Odometry, Pose, Twist, VelocityCommand
from graspe.planner.shaping import TwistLimits, VelocityShaper, clamp_twist
from graspe.validation import require_positive
from harness.clock import SimClock
from harness.physics import direct_client, quiet_stdout
from harness.robots.gait import BodyState, GaitParams, TrotController
from harness.robots.kinematics import LegKinematics
from harness.robots.loading import LoadedRobot, load_robot
from harness.robots.registry import RobotSpec, get_robot

Mode = Literal["legged", "ideal"]
MODES: tuple[Mode, ...] = ("legged", "ideal")

# Robot-side slew limits: looser than a client's shaping so that a shaped stream passes unchanged,
# and the deceleration an expired command stops with.
ROBOT_SIDE_LIMITS = TwistLimits(
    max_a_x_mps2=1.5, max_a_y_mps2=1.5, max_a_w_radps2=2.0,
    max_j_x_mps3=6.0, max_j_y_mps3=6.0, max_j_w_radps3=8.0,
)


@dataclass(frozen=True)
class SimConfig:
    """Settings of a simulated base.

    Attributes:
        robot: Registry name of the robot.
        mode: ``legged`` (real gait, joint PD) or ``ideal`` (twist imposed on the base).
        physics_dt_s: Physics step [s] (``None``: 0.002 legged, 0.01 ideal).
        control_period_s: Gait control period [s], an integer multiple of the physics step
            (``None``: 0.004 legged, 0.04 ideal; the ideal base only animates its legs).
        limits: Robot-side twist limits (velocity caps, and the slew limits applied to commands,
            including the deceleration to rest when a command expires).
        ground_friction: Lateral friction of the ground.
        fall_tilt_rad: |roll| or |pitch| beyond which the robot has fallen [rad].
        fall_height_fraction: Base height below this fraction of the standing height is a fall.
        start_xy_yaw: Start pose on the ground ``(x [m], y [m], yaw [rad])``.
        seed: Seed of the simulation's random generator.
    """

    robot: str = "spot"
    mode: Mode = "legged"
    physics_dt_s: float | None = None
    control_period_s: float | None = None
    limits: TwistLimits = ROBOT_SIDE_LIMITS
    ground_friction: float = 1.0
    fall_tilt_rad: float = 0.8
    fall_height_fraction: float = 0.5
    start_xy_yaw: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0

    def __post_init__(self) -> None:
        from graspe.errors import ParameterError

        name = type(self).__name__
        if self.mode not in MODES:
            raise ParameterError(name, "mode", self.mode, f"expected one of {MODES}")
        if self.physics_dt_s is None:
            object.__setattr__(self, "physics_dt_s", 0.002 if self.mode == "legged" else 0.01)
        if self.control_period_s is None:
            object.__setattr__(self, "control_period_s", 0.004 if self.mode == "legged" else 0.04)
        for f in ("physics_dt_s", "control_period_s", "ground_friction", "fall_tilt_rad"):
            require_positive(name, f, getattr(self, f))
        if not 0.0 < self.fall_height_fraction < 1.0:
            raise ParameterError(name, "fall_height_fraction", self.fall_height_fraction, "expected (0, 1)")

    @property
    def physics_step_s(self) -> float:
        """The physics step in force [s]."""
        assert self.physics_dt_s is not None  # filled in __post_init__
        return self.physics_dt_s

    @property
    def control_step_s(self) -> float:
        """The gait control period in force [s]."""
        assert self.control_period_s is not None  # filled in __post_init__
        return self.control_period_s


@dataclass
class FallEvent:
    """A detected fall: when, and which criterion tripped."""

    time_s: float
    reason: str


@dataclass
class _CommandState:
    latest: VelocityCommand | None = None
    received: int = 0


@dataclass
class StepRecord:
    """What a control tick saw and did (for logging and benchmarks)."""

    time_s: float
    commanded: Twist
    reference: Twist
    measured: Twist
    pose: Pose
    stance: tuple[bool, ...] = field(default_factory=tuple)


def quaternion_to_rpy(quat: tuple[float, float, float, float]) -> np.ndarray:
    """Roll, pitch, yaw of an ``(x, y, z, w)`` quaternion (PyBullet's convention)."""
    x, y, z, w = quat
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


class SimBase:
    """The harness side of :class:`~graspe.interfaces.BaseController`.

    Args:
        config: Settings of the simulated base.
        client: A PyBullet client to build in (``None``: a new DIRECT client owned by this base).
        ground: Whether to add a flat ground plane (a world may bring its own).
    """

    def __init__(
        self, config: SimConfig = SimConfig(), client: BulletClient | None = None, ground: bool = True
    ) -> None:
        self.config = config
        self.rng = np.random.default_rng(config.seed)
        self._owns_client = client is None
        self.client = client if client is not None else direct_client()
        self.clock = SimClock(config.physics_step_s)
        self.physics_period = self.clock.declare("physics", config.physics_step_s)
        self.control_period = self.clock.declare("gait control", config.control_step_s)
        self.spec: RobotSpec = get_robot(config.robot)
        self.kin = LegKinematics.from_spec(self.spec)
        c = self.client
        c.setPhysicsEngineParameter(
            fixedTimeStep=config.physics_step_s, numSubSteps=0, deterministicOverlappingPairs=1
        )
        c.setGravity(0.0, 0.0, -9.81)
        self.ground_id: int | None = None
        if ground:
            shape = c.createCollisionShape(pybullet.GEOM_PLANE)
            self.ground_id = c.createMultiBody(0.0, shape)
            c.changeDynamics(self.ground_id, -1, lateralFriction=config.ground_friction)
        x, y, yaw = config.start_xy_yaw
        with quiet_stdout():
            self.robot: LoadedRobot = load_robot(
                c, self.spec, base_position=(x, y, self.kin.standing_height_m), yaw=yaw
            )
        self.robot.disable_default_motors()
        self.gait = TrotController(
            self.spec, self.kin, config.control_step_s, GaitParams.for_robot(self.spec, self.kin)
        )
        self.robot_shaper = VelocityShaper(config.limits, config.control_step_s)
        self._cmd = _CommandState()
        self.falls: list[FallEvent] = []
        self._fallen = False
        self._q_target = self.gait.q.copy()
        self._qd_target = np.zeros(12)
        self._ideal_pose = np.array([x, y, yaw])
        self._last_record: StepRecord | None = None
        self.on_control: list[Callable[[StepRecord], None]] = []
        self.control_cpu_s = 0.0  # CPU time spent in the gait control ticks (for benchmarks)
        self._set_joints_now(self._q_target)
        if config.mode == "legged":
            self._settle()

    # -- BaseController ---------------------------------------------------------------------------
    def now(self) -> float:
        """Simulated time [s] (the robot's clock)."""
        return self.clock.time_s

    def send(self, command: VelocityCommand) -> None:
        """Accept a velocity command; beyond the limits it is clamped with a warning.

        Raises:
            InvalidCommandError: If ``command`` is not a :class:`VelocityCommand` with finite values.
        """
        if not isinstance(command, VelocityCommand):
            raise InvalidCommandError("type", float("nan"))
        twist = clamp_twist(command.twist, self.config.limits, source="received command")
        if twist is not command.twist:
            command = VelocityCommand.from_twist(twist, command.expires_at_s)
        self._cmd.latest = command
        self._cmd.received += 1

    def odometry(self) -> Odometry:
        """Ground-truth odometry of the base (noise models live in the sensor models)."""
        body = self.body_state()
        vx, vy, wz = body.horizontal_velocity()
        return Odometry(
            stamp_s=self.now(),
            pose=Pose(*map(float, body.position), *map(float, body.rpy)),
            twist=Twist(float(vx), float(vy), float(wz)),
        )

    def stop(self) -> None:
        """Drop the current command: the robot decelerates to rest within the robot-side limits."""
        self._cmd.latest = None

    # -- state -------------------------------------------------------------------------------------
    @property
    def fallen(self) -> bool:
        """Whether the robot is down now."""
        return self._fallen

    @property
    def last_record(self) -> StepRecord | None:
        """The latest control tick's record."""
        return self._last_record

    def active_command(self) -> VelocityCommand | None:
        """The command in force now, or ``None`` when there is none or it has expired."""
        cmd = self._cmd.latest
        if cmd is None:
            return None
        return None if self.now() > cmd.expires_at_s else cmd

    def body_state(self) -> BodyState:
        """Measured base state in the world frame."""
        pos, quat = self.client.getBasePositionAndOrientation(self.robot.body_id)
        lin, ang = self.client.getBaseVelocity(self.robot.body_id)
        return BodyState(np.asarray(pos), quaternion_to_rpy(quat), np.asarray(lin), np.asarray(ang))

    # -- stepping ----------------------------------------------------------------------------------
    def step(self) -> None:
        """Advance the simulation by one physics step (running gait control when it is due)."""
        if self.clock.due(self.control_period):
            cpu = time.thread_time()
            self._control_tick()
            self.control_cpu_s += time.thread_time() - cpu
        if self.config.mode == "legged":
            self.client.stepSimulation()
        else:
            self._ideal_physics_step()
        self.clock.advance()

    def run_for(self, duration_s: float) -> None:
        """Advance by ``duration_s`` (rounded to whole physics steps)."""
        for _ in range(self.clock.steps_until(self.now() + duration_s)):
            self.step()

    def close(self) -> None:
        """Disconnect the physics client if this base created it."""
        if self._owns_client:
            try:
                self.client.disconnect()
            except pybullet.error:
                pass
            self._owns_client = False

    def __enter__(self) -> SimBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ---------------------------------------------------------------------------------
    def _settle(self, duration_s: float = 0.5) -> None:
        """Let the standing robot settle on its feet before the clock starts."""
        c = self.client
        for _ in range(round(duration_s / self.config.physics_step_s)):
            self._apply_joint_targets(self._q_target, np.zeros(12))
            c.stepSimulation()

    def _control_tick(self) -> None:
        cmd = self.active_command()
        commanded = cmd.twist if cmd is not None else Twist()
        ref = self.robot_shaper.step(commanded)
        body = self.body_state()
        self._check_fall(body)
        q, qd = self.gait.step(np.array(ref.as_tuple()), body)
        self._q_target, self._qd_target = q, qd
        if self.config.mode == "legged":
            self._apply_joint_targets(q, qd)
        else:
            self._set_joints_now(q)
        vx, vy, wz = body.horizontal_velocity()
        record = StepRecord(
            time_s=self.now(),
            commanded=commanded,
            reference=ref,
            measured=Twist(float(vx), float(vy), float(wz)),
            pose=Pose(*map(float, body.position), *map(float, body.rpy)),
            stance=tuple(bool(s) for s in self.gait.legs.stance),
        )
        self._last_record = record
        for callback in self.on_control:
            callback(record)

    def _check_fall(self, body: BodyState) -> None:
        """Flag a fall (tilt or base height past the limits); it ends only once upright again.

        The hysteresis (upright means tilt below half the limit and height above 80 % of standing)
        keeps a robot lying on the ground from counting as many falls.
        """
        cfg = self.config
        tilt = max(abs(body.rpy[0]), abs(body.rpy[1]))
        height = float(body.position[2])
        standing = self.kin.standing_height_m
        if not self._fallen:
            too_tilted = tilt > cfg.fall_tilt_rad
            if too_tilted or height < cfg.fall_height_fraction * standing:
                reason = f"tilt {tilt:.2f} rad" if too_tilted else f"height {height:.2f} m"
                self.falls.append(FallEvent(self.now(), reason))
                warnings.warn(f"{self.spec.name} fell at t={self.now():.2f} s ({reason})", stacklevel=3)
                self._fallen = True
        elif tilt < 0.5 * cfg.fall_tilt_rad and height > 0.8 * standing:
            self._fallen = False

    def _apply_joint_targets(self, q: np.ndarray, qd: np.ndarray) -> None:
        g = self.gait.params
        self.client.setJointMotorControlArray(
            self.robot.body_id,
            list(self.robot.joint_indices),
            pybullet.POSITION_CONTROL,
            targetPositions=q.tolist(),
            targetVelocities=qd.tolist(),
            positionGains=[g.position_gain] * 12,
            velocityGains=[g.velocity_gain] * 12,
            forces=list(self.robot.effort_limits),
        )

    def _set_joints_now(self, q: np.ndarray) -> None:
        self.client.resetJointStatesMultiDof(
            self.robot.body_id, list(self.robot.joint_indices), [[float(v)] for v in q]
        )

    def _ideal_physics_step(self) -> None:
        """Integrate the reference twist exactly and place the base; legs follow the gait."""
        ref = self.robot_shaper.current
        dt = self.config.physics_step_s
        x, y, yaw = self._ideal_pose
        c, s = math.cos(yaw), math.sin(yaw)
        vx_w = c * ref.v_x - s * ref.v_y
        vy_w = s * ref.v_x + c * ref.v_y
        self._ideal_pose = np.array([x + vx_w * dt, y + vy_w * dt, yaw + ref.w_z * dt])
        x, y, yaw = self._ideal_pose
        quat = self.client.getQuaternionFromEuler((0.0, 0.0, float(yaw)))
        self.client.resetBasePositionAndOrientation(
            self.robot.body_id, (float(x), float(y), self.kin.standing_height_m), quat
        )
        self.client.resetBaseVelocity(self.robot.body_id, (vx_w, vy_w, 0.0), (0.0, 0.0, ref.w_z))


__all__ = [
    "MODES",
    "ROBOT_SIDE_LIMITS",
    "CommandClampedWarning",
    "FallEvent",
    "SimBase",
    "SimConfig",
    "StepRecord",
]
