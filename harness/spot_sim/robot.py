"""The robot side of the simulated Spot: motor power, posture, commands, e-stop reactions, state.

:class:`SimulatedSpot` is the one object the gRPC services and the real-time runner share. Every
method takes its lock, which is the runner's: the runner holds it while it steps the body, so the
body, the command records and the robot's state machine always change together.

Behaviour (as Spot's, in what a client can observe):

* Motors start off with the robot sitting. Power-on takes ``power_on_s``; a stand command takes
  ``stand_up_s`` to stand up. A velocity command to a sitting robot stands it up first.
* A velocity command needs time sync (its clock identifier), an end time in the future but not more
  than ``max_end_time_horizon_s`` ahead, and the ``body``/``flat_body`` frame. It holds until its end
  time, translated into simulated time as the body's command expiry; the body then decelerates to
  rest by itself. A velocity beyond the robot's caps, or beyond the command's
  ``MobilityParams.vel_limit``, is clamped to them and the response's ``message`` says so.
* A refused mobility command (no time sync, expired, too distant, bad frame) also stops the robot:
  a client whose commands are refused has lost control of it, and stopping is the safe reading.
  (This is the simulator's choice; Spot's behaviour here is not documented.)
* An e-stop ``CUT`` halts the body at once and cuts motor power; ``SETTLE_THEN_CUT`` stops, sits and
  then cuts. Later commands are refused (``STATUS_NOT_POWERED_ON``) until the e-stop is released and
  the motors are powered on again; power-on is refused while e-stopped.
* Safe power off stops the robot, sits it down and then cuts motor power.
* A take of the lease by another client stops the robot.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from bosdyn.api import (
    basic_command_pb2,
    full_body_command_pb2,
    geometry_pb2,
    mobility_command_pb2,
    power_pb2,
    robot_command_pb2,
    robot_state_pb2,
)
from bosdyn.api.spot import robot_command_pb2 as spot_command_pb2

from graspe.interfaces import Twist, VelocityCommand
from graspe.planner.shaping import TwistLimits
from harness.spot_sim import estop as estop_levels
from harness.spot_sim.body import SimulatedBody, halt_body
from harness.spot_sim.estop import EstopSystem
from harness.spot_sim.frames import fill_frame_tree
from harness.spot_sim.leases import LeaseManager
from harness.spot_sim.robot_clock import RobotClock, from_timestamp, to_timestamp
from harness.spot_sim.time_sync import TimeSyncState

Motor = Literal["off", "powering_on", "on"]
Posture = Literal["sitting", "standing_up", "standing", "sitting_down"]
CommandKind = Literal["velocity", "stand", "sit", "stop", "safe_power_off"]

_FB = basic_command_pb2.RobotCommandFeedbackStatus
_RC = robot_command_pb2.RobotCommandResponse
_MOTOR_PROTO = {
    "off": robot_state_pb2.PowerState.STATE_OFF,
    "powering_on": robot_state_pb2.PowerState.STATE_POWERING_ON,
    "on": robot_state_pb2.PowerState.STATE_ON,
}
VELOCITY_FRAMES = ("body", "flat_body")


@dataclass(frozen=True)
class SimSpotParams:
    """Timings and thresholds of the simulated robot.

    Attributes:
        power_on_s: Motor power-on duration [s].
        stand_up_s: Time to stand up from sitting [s].
        sit_down_s: Time to sit down once at rest [s].
        max_end_time_horizon_s: Largest accepted ``end_time - now`` of a velocity command [s].
        rest_speed_mps: Body speed below which the robot counts as at rest [m/s].
        rest_yaw_rate_radps: Yaw rate below which the robot counts as at rest [rad/s].
        trace_length: Body-state samples kept (one per physics step).
    """

    power_on_s: float = 0.5
    stand_up_s: float = 0.5
    sit_down_s: float = 0.5
    max_end_time_horizon_s: float = 10.0
    rest_speed_mps: float = 0.02
    rest_yaw_rate_radps: float = 0.02
    trace_length: int = 30_000

    def __post_init__(self) -> None:
        from harness.spot_sim.errors import SpotSimConfigError

        for name in ("power_on_s", "stand_up_s", "sit_down_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise SpotSimConfigError(type(self).__name__, name, value, "expected a finite number >= 0")
        for name in ("max_end_time_horizon_s", "rest_speed_mps", "rest_yaw_rate_radps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise SpotSimConfigError(type(self).__name__, name, value, "expected a finite number > 0")
        if self.trace_length < 1:
            raise SpotSimConfigError(type(self).__name__, "trace_length", self.trace_length, "expected >= 1")


@dataclass(frozen=True)
class TraceSample:
    """The body after one physics step.

    Attributes:
        sim_s: Simulated time [s].
        robot_s: The same instant on the robot's clock [s].
        x, y, yaw: Body pose in odom [m, m, rad].
        twist: Measured body twist (yaw-aligned body frame).
        motors_on: Whether motor power was on.
        estop_level: The robot's e-stop level (``bosdyn.api.EstopStopLevel``).
    """

    sim_s: float
    robot_s: float
    x: float
    y: float
    yaw: float
    twist: Twist
    motors_on: bool
    estop_level: int

    @property
    def speed_mps(self) -> float:
        """Planar speed [m/s]."""
        return math.hypot(self.twist.v_x, self.twist.v_y)


@dataclass
class _Command:
    kind: CommandKind
    full_body: bool
    end_s: float | None = None
    request: basic_command_pb2.SE2VelocityCommand.Request | None = None
    overridden: bool = False
    frozen: bool = False


@dataclass
class _PowerCommand:
    status: int


@dataclass
class CommandOutcome:
    """What a robot command's response says."""

    status: int
    message: str = ""
    command_id: int = 0


@dataclass
class _Power:
    motor: Motor = "off"
    on_at_s: float = 0.0
    pending_id: int | None = None


@dataclass
class _Motion:
    posture: Posture = "sitting"
    posture_done_s: float = 0.0
    pending_velocity: VelocityCommand | None = None
    safe_off: bool = False
    settling: bool = False
    commands: dict[int, _Command] = field(default_factory=dict)
    current: list[int] = field(default_factory=list)


class SimulatedSpot:
    """The simulated robot's state machine over a :class:`SimulatedBody`.

    Args:
        body: The simulated body.
        limits: The robot's twist limits (its velocity caps; the body's robot-side limits).
        params: Timings and thresholds.
        clock: The robot's clock (anchored to the body's time).
        estop: The e-stop system.
        leases: The lease bookkeeping.
        time_sync: The time-sync bookkeeping.
        lock: The lock shared with whatever steps the body (default: a new one).
    """

    def __init__(
        self,
        body: SimulatedBody,
        limits: TwistLimits,
        params: SimSpotParams,
        clock: RobotClock,
        estop: EstopSystem,
        leases: LeaseManager,
        time_sync: TimeSyncState,
        lock: threading.RLock | None = None,
    ) -> None:
        self.body = body
        self.limits = limits
        self.params = params
        self.clock = clock
        self.estop = estop
        self.leases = leases
        self.time_sync = time_sync
        self.lock = lock if lock is not None else threading.RLock()
        self._power = _Power()
        self._motion = _Motion()
        self._power_commands: dict[int, _PowerCommand] = {}
        self._ids = itertools.count(1)
        self._trace: deque[TraceSample] = deque(maxlen=params.trace_length)
        self.last_estop_level = estop_levels.NONE
        self._last_velocity_end_s: float | None = None

    # -- queries ----------------------------------------------------------------------------------
    @property
    def motors_on(self) -> bool:
        """Whether motor power is on (or coming on)."""
        with self.lock:
            return self._power.motor != "off"

    @property
    def posture(self) -> Posture:
        """Sitting, standing up, standing or sitting down."""
        with self.lock:
            return self._motion.posture

    @property
    def last_velocity_end_s(self) -> float | None:
        """End time (robot clock) of the latest accepted velocity command, or ``None``."""
        with self.lock:
            return self._last_velocity_end_s

    def trace(self, since_robot_s: float = -math.inf) -> list[TraceSample]:
        """Body-state samples from ``since_robot_s`` on (robot clock)."""
        with self.lock:
            return [s for s in self._trace if s.robot_s >= since_robot_s]

    def at_rest(self) -> bool:
        """Whether the body is at rest now."""
        with self.lock:
            vx, vy, wz = self.body.body_state().horizontal_velocity()
        p = self.params
        return math.hypot(vx, vy) < p.rest_speed_mps and abs(wz) < p.rest_yaw_rate_radps

    # -- power ------------------------------------------------------------------------------------
    def power_command(self, request: int, now_s: float) -> tuple[int, int]:
        """Start a power request; returns ``(PowerCommandStatus, power_command_id)``.

        Raises:
            ValueError: For a request the simulated robot does not implement.
        """
        req = power_pb2.PowerCommandRequest
        with self.lock:
            cid = next(self._ids)
            if request in (req.REQUEST_ON_MOTORS, req.REQUEST_ON):
                level, _ = self.estop.level(now_s)
                if level != estop_levels.NONE:
                    status = power_pb2.STATUS_ESTOPPED
                elif self._power.motor == "on":
                    status = power_pb2.STATUS_SUCCESS
                else:
                    if self._power.motor == "off":
                        self._power = _Power("powering_on", now_s + self.params.power_on_s, cid)
                    else:
                        cid = self._power.pending_id or cid
                    status = power_pb2.STATUS_IN_PROGRESS
                    self._advance_power(now_s)
                    if self._power.motor == "on":
                        status = power_pb2.STATUS_SUCCESS
            elif request in (req.REQUEST_OFF_MOTORS, req.REQUEST_OFF):
                self._cut_power("power off requested")
                status = power_pb2.STATUS_SUCCESS
            else:
                raise ValueError(f"power request {req.Request.Name(request)} is not simulated")
            self._power_commands.setdefault(cid, _PowerCommand(status))
            self._power_commands[cid].status = status
            return status, cid

    def power_feedback(self, command_id: int) -> int | None:
        """The ``PowerCommandStatus`` of a power command, or ``None`` if the id is unknown."""
        with self.lock:
            cmd = self._power_commands.get(command_id)
            return None if cmd is None else cmd.status

    def _advance_power(self, now_s: float) -> None:
        p = self._power
        if p.motor == "powering_on" and now_s >= p.on_at_s:
            self._power = _Power("on")
            if p.pending_id is not None:
                self._power_commands.setdefault(p.pending_id, _PowerCommand(power_pb2.STATUS_SUCCESS))
                self._power_commands[p.pending_id].status = power_pb2.STATUS_SUCCESS

    def _cut_power(self, reason: str, estopped: bool = False) -> None:
        """Halt the body, cut motor power, freeze every running command."""
        halt_body(self.body)
        p = self._power
        if p.motor == "powering_on" and p.pending_id is not None:
            self._power_commands[p.pending_id] = _PowerCommand(
                power_pb2.STATUS_ESTOPPED if estopped else power_pb2.STATUS_OVERRIDDEN
            )
        self._power = _Power("off")
        m = self._motion
        for cid in m.current:
            cmd = m.commands[cid]
            if cmd.kind != "safe_power_off":
                cmd.frozen = True
        m.current = []
        m.posture, m.pending_velocity, m.safe_off, m.settling = "sitting", None, False, False

    # -- commands ---------------------------------------------------------------------------------
    def _new_command(self, cmd: _Command) -> int:
        m = self._motion
        cid = next(self._ids)
        for old in m.current:
            m.commands[old].overridden = True
        m.current = [cid]
        m.commands[cid] = cmd
        if len(m.commands) > 10_000:  # keep feedback for the latest commands only
            for old_id in sorted(m.commands)[:5_000]:
                m.commands.pop(old_id, None)
        return cid

    def _stop_motion(self) -> None:
        self.body.stop()
        self._motion.pending_velocity = None

    def refuse_mobility(self, status: int, message: str) -> CommandOutcome:
        """A refused mobility command: stop the robot and say why."""
        with self.lock:
            self._stop_motion()
            for cid in self._motion.current:
                self._motion.commands[cid].overridden = True
        return CommandOutcome(status, message)

    def command(self, command: robot_command_pb2.RobotCommand, clock_id: str, now_s: float) -> CommandOutcome:
        """Execute a ``RobotCommand`` (the lease was checked by the service)."""
        with self.lock:
            self._advance_power(now_s)
            which = command.WhichOneof("command")
            if which == "full_body_command":
                return self._full_body(command.full_body_command, now_s)
            if which != "synchronized_command":
                return CommandOutcome(_RC.STATUS_INVALID_REQUEST, "the command holds no command")
            sync = command.synchronized_command
            if sync.HasField("arm_command") or sync.HasField("gripper_command"):
                return CommandOutcome(_RC.STATUS_UNSUPPORTED, "the simulated robot has no arm or gripper")
            if not sync.HasField("mobility_command"):
                return CommandOutcome(_RC.STATUS_INVALID_REQUEST, "the synchronized command is empty")
            return self._mobility(sync.mobility_command, clock_id, now_s)

    def _full_body(
        self, full_body: full_body_command_pb2.FullBodyCommand.Request, now_s: float
    ) -> CommandOutcome:
        which = full_body.WhichOneof("command")
        if which == "safe_power_off_request":
            if self._power.motor == "off":
                cid = self._new_command(_Command("safe_power_off", True))
                return CommandOutcome(_RC.STATUS_OK, "motors already off", cid)
            self._stop_motion()
            m = self._motion
            m.safe_off = True
            if m.posture != "sitting":
                m.posture, m.posture_done_s = "sitting_down", now_s + self.params.sit_down_s
            return CommandOutcome(_RC.STATUS_OK, "", self._new_command(_Command("safe_power_off", True)))
        if which == "stop_request":
            if self._power.motor != "on":
                return CommandOutcome(_RC.STATUS_NOT_POWERED_ON, "motor power is off")
            self._stop_motion()
            return CommandOutcome(_RC.STATUS_OK, "", self._new_command(_Command("stop", True)))
        return CommandOutcome(_RC.STATUS_UNSUPPORTED, f"full-body command {which} is not simulated")

    def _mobility(
        self, mobility: mobility_command_pb2.MobilityCommand.Request, clock_id: str, now_s: float
    ) -> CommandOutcome:
        which = mobility.WhichOneof("command")
        params = spot_command_pb2.MobilityParams()
        if mobility.HasField("params") and not mobility.params.Unpack(params):
            return self.refuse_mobility(_RC.STATUS_INVALID_REQUEST, "params are not spot.MobilityParams")
        if self._power.motor != "on":
            return self.refuse_mobility(_RC.STATUS_NOT_POWERED_ON, "motor power is off; power on first")
        m = self._motion
        if which == "stand_request":
            self._stop_motion()
            if m.posture != "standing":
                m.posture, m.posture_done_s = "standing_up", now_s + self.params.stand_up_s
            return CommandOutcome(_RC.STATUS_OK, "", self._new_command(_Command("stand", False)))
        if which == "sit_request":
            self._stop_motion()
            if m.posture != "sitting":
                m.posture, m.posture_done_s = "sitting_down", now_s + self.params.sit_down_s
            return CommandOutcome(_RC.STATUS_OK, "", self._new_command(_Command("sit", False)))
        if which == "stop_request":
            self._stop_motion()
            return CommandOutcome(_RC.STATUS_OK, "", self._new_command(_Command("stop", False)))
        if which == "se2_velocity_request":
            return self._velocity(mobility.se2_velocity_request, params, clock_id, now_s)
        return self.refuse_mobility(_RC.STATUS_UNSUPPORTED, f"mobility command {which} is not simulated")

    def _caps(self, params: spot_command_pb2.MobilityParams) -> tuple[np.ndarray, np.ndarray]:
        lower, upper = self.limits.lower.copy(), self.limits.upper.copy()
        if params.HasField("vel_limit"):
            lim = params.vel_limit
            if lim.HasField("max_vel"):
                mx = np.array([lim.max_vel.linear.x, lim.max_vel.linear.y, lim.max_vel.angular])
                upper = np.minimum(upper, mx)
                if not lim.HasField("min_vel"):
                    lower = np.maximum(lower, -mx)
            if lim.HasField("min_vel"):
                mn = np.array([lim.min_vel.linear.x, lim.min_vel.linear.y, lim.min_vel.angular])
                lower = np.maximum(lower, mn)
        return lower, np.maximum(upper, lower)

    def _velocity(
        self,
        req: basic_command_pb2.SE2VelocityCommand.Request,
        params: spot_command_pb2.MobilityParams,
        clock_id: str,
        now_s: float,
    ) -> CommandOutcome:
        if not self.time_sync.is_synced(clock_id):
            return self.refuse_mobility(
                _RC.STATUS_NO_TIMESYNC,
                f"clock identifier {clock_id!r} is not time-synchronised with the robot",
            )
        if not req.HasField("end_time"):
            return self.refuse_mobility(_RC.STATUS_INVALID_REQUEST, "a velocity command needs an end_time")
        end_s = from_timestamp(req.end_time)
        if end_s <= now_s:
            return self.refuse_mobility(
                _RC.STATUS_EXPIRED, f"end_time is {now_s - end_s:.3f} s in the past on the robot's clock"
            )
        if end_s - now_s > self.params.max_end_time_horizon_s:
            return self.refuse_mobility(
                _RC.STATUS_TOO_DISTANT,
                f"end_time is {end_s - now_s:.1f} s ahead (at most {self.params.max_end_time_horizon_s:g} s)",
            )
        if req.se2_frame_name not in VELOCITY_FRAMES:
            return self.refuse_mobility(
                _RC.STATUS_UNKNOWN_FRAME,
                f"velocity frame {req.se2_frame_name!r} is not supported (use one of {VELOCITY_FRAMES})",
            )
        v = np.array([req.velocity.linear.x, req.velocity.linear.y, req.velocity.angular])
        if not np.all(np.isfinite(v)):
            return self.refuse_mobility(_RC.STATUS_INVALID_REQUEST, f"velocity {tuple(v)} is not finite")
        lower, upper = self._caps(params)
        clipped = np.clip(v, lower, upper)
        message = ""
        if np.any(clipped != v):
            message = (
                f"velocity {tuple(float(c) for c in v)} clamped to {tuple(float(c) for c in clipped)} "
                f"(limits: lower {tuple(float(c) for c in lower)}, upper {tuple(float(c) for c in upper)})"
            )
        # The end time becomes the body's expiry on the simulation's clock, by the time left.
        expires_sim_s = self.body.now() + (end_s - now_s)
        command = VelocityCommand(float(clipped[0]), float(clipped[1]), float(clipped[2]), expires_sim_s)
        m = self._motion
        if m.posture == "standing":
            self.body.send(command)
        else:
            m.pending_velocity = command
            if m.posture != "standing_up":
                m.posture, m.posture_done_s = "standing_up", now_s + self.params.stand_up_s
        record = basic_command_pb2.SE2VelocityCommand.Request()
        record.CopyFrom(req)
        cid = self._new_command(_Command("velocity", False, end_s, record))
        self._last_velocity_end_s = end_s
        return CommandOutcome(_RC.STATUS_OK, message, cid)

    def feedback(self, command_id: int, now_s: float, fb: robot_command_pb2.RobotCommandFeedback) -> bool:
        """Fill the feedback of a command; ``False`` if the id is unknown."""
        with self.lock:
            cmd = self._motion.commands.get(command_id)
            if cmd is None:
                return False
            if cmd.frozen:
                status = _FB.STATUS_ROBOT_FROZEN
            elif cmd.overridden:
                status = _FB.STATUS_COMMAND_OVERRIDDEN
            elif cmd.end_s is not None and now_s > cmd.end_s:
                status = _FB.STATUS_COMMAND_TIMED_OUT
            else:
                status = _FB.STATUS_PROCESSING
            posture = self._motion.posture
            if cmd.full_body:
                body_fb = fb.full_body_feedback
                body_fb.status = status
                if cmd.kind == "safe_power_off":
                    off = self._power.motor == "off"
                    body_fb.safe_power_off_feedback.status = (
                        basic_command_pb2.SafePowerOffCommand.Feedback.STATUS_POWERED_OFF
                        if off
                        else basic_command_pb2.SafePowerOffCommand.Feedback.STATUS_IN_PROGRESS
                    )
                else:
                    body_fb.stop_feedback.SetInParent()
                return True
            mob = fb.synchronized_feedback.mobility_command_feedback
            mob.status = status
            if cmd.kind == "stand":
                stand = basic_command_pb2.StandCommand.Feedback
                mob.stand_feedback.status = (
                    stand.STATUS_IS_STANDING if posture == "standing" else stand.STATUS_IN_PROGRESS
                )
                mob.stand_feedback.standing_state = stand.STANDING_CONTROLLED
            elif cmd.kind == "sit":
                sit = basic_command_pb2.SitCommand.Feedback
                mob.sit_feedback.status = (
                    sit.STATUS_IS_SITTING if posture == "sitting" else sit.STATUS_IN_PROGRESS
                )
            elif cmd.kind == "velocity":
                mob.se2_velocity_feedback.request_information.CopyFrom(cmd.request)
            else:
                mob.stop_feedback.SetInParent()
            return True

    def lease_changed_hands(self) -> None:
        """Another client took the lease: stop the robot."""
        with self.lock:
            self._stop_motion()
            for cid in self._motion.current:
                self._motion.commands[cid].overridden = True

    # -- the robot's own cycle -------------------------------------------------------------------
    def tick(self, now_s: float) -> None:
        """Advance the state machine (called after each physics step)."""
        with self.lock:
            level, why = self.estop.level(now_s)
            self.last_estop_level = level
            if level == estop_levels.CUT and self._power.motor != "off":
                self._cut_power(why, estopped=True)
            elif level == estop_levels.SETTLE_THEN_CUT and self._power.motor != "off":
                m = self._motion
                if not m.settling:
                    self._stop_motion()
                    m.settling, m.posture, m.posture_done_s = (
                        True,
                        "sitting_down",
                        now_s + self.params.sit_down_s,
                    )
            self._advance_power(now_s)
            self._advance_posture(now_s)
            self._record(now_s)

    def _advance_posture(self, now_s: float) -> None:
        m = self._motion
        if m.posture == "standing_up" and now_s >= m.posture_done_s:
            m.posture = "standing"
            pending, m.pending_velocity = m.pending_velocity, None
            if pending is not None and pending.expires_at_s > self.body.now():
                self.body.send(pending)
        elif m.posture == "sitting_down" and now_s >= m.posture_done_s and self.at_rest():
            m.posture = "sitting"
            if m.safe_off or m.settling:
                self._cut_power("safe power off" if m.safe_off else "e-stop settle then cut")

    def _record(self, now_s: float) -> None:
        body = self.body.body_state()
        vx, vy, wz = body.horizontal_velocity()
        self._trace.append(
            TraceSample(
                sim_s=self.body.now(),
                robot_s=now_s,
                x=float(body.position[0]),
                y=float(body.position[1]),
                yaw=float(body.rpy[2]),
                twist=Twist(float(vx), float(vy), float(wz)),
                motors_on=self._power.motor == "on",
                estop_level=self.last_estop_level,
            )
        )

    # -- robot state ------------------------------------------------------------------------------
    def robot_state(self, now_s: float, state: robot_state_pb2.RobotState) -> None:
        """Fill a ``RobotState``: power, e-stop, and the body's pose and velocity in odom."""
        with self.lock:
            self._advance_power(now_s)
            body = self.body.body_state()
            stamp = to_timestamp(now_s)
            motor = self._power.motor
        ps = robot_state_pb2.PowerState
        state.power_state.timestamp.CopyFrom(stamp)
        state.power_state.motor_power_state = _MOTOR_PROTO[motor]
        state.power_state.shore_power_state = ps.STATE_OFF_SHORE_POWER
        state.power_state.robot_power_state = ps.ROBOT_POWER_STATE_ON
        state.power_state.payload_ports_power_state = ps.PAYLOAD_PORTS_POWER_STATE_ON
        state.power_state.wifi_radio_power_state = ps.WIFI_RADIO_POWER_STATE_ON
        state.power_state.locomotion_charge_percentage.value = 100.0
        state.estop_states.extend(self.estop.robot_states(now_s))
        ks = state.kinematic_state
        ks.acquisition_timestamp.CopyFrom(stamp)
        fill_frame_tree(ks.transforms_snapshot, body.position, body.rpy)
        for vel in (ks.velocity_of_body_in_odom, ks.velocity_of_body_in_vision):
            vel.linear.CopyFrom(
                geometry_pb2.Vec3(
                    x=float(body.linear_velocity[0]),
                    y=float(body.linear_velocity[1]),
                    z=float(body.linear_velocity[2]),
                )
            )
            vel.angular.CopyFrom(
                geometry_pb2.Vec3(
                    x=float(body.angular_velocity[0]),
                    y=float(body.angular_velocity[1]),
                    z=float(body.angular_velocity[2]),
                )
            )
