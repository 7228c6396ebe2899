"""SpotBase: graspe's :class:`~graspe.interfaces.BaseController` on a Spot, through the Spot SDK.

The adapter follows the SDK's standard flow (bosdyn-client 5.x)::

    create_standard_sdk(name, cert_resource_glob=CA) -> sdk.create_robot(host)
      -> robot.update_secure_channel_port(port)          (a simulator on another port than 443)
      -> robot.authenticate(user, password) -> robot.time_sync.wait_for_sync()
      -> EstopEndpoint(...).force_simple_setup() + EstopKeepAlive   (optional software e-stop)
      -> LeaseKeepAlive(lease_client, must_acquire=True, return_at_exit=True)
      -> robot.power_on() -> blocking_stand(command_client)
      -> synchro velocity commands with an end time ... -> robot.power_off(cut_immediately=False)

Time base: :meth:`SpotBase.now` is this machine's wall clock (``time.time()``, seconds since the
epoch), and a :class:`~graspe.interfaces.VelocityCommand`'s ``expires_at_s`` is read on that clock.
The SDK converts it to the robot's clock with the time-sync estimate
(``end_time_secs`` -> ``SE2VelocityCommand.Request.end_time``), and an odometry stamp comes back
from the robot's clock into this one. So a planner that stamps commands with ``base.now() + 0.6``
gets Spot's usual 0.6 s command expiry whatever the clocks' skew.

Velocity commands are checked against the adapter's :class:`~graspe.planner.shaping.TwistLimits`
before they are sent; one beyond them is not clamped silently: the robot is stopped and
:class:`~graspe.errors.SpotVelocityLimitError` is raised (the limits also travel in each command's
``MobilityParams.vel_limit``, so the robot caps the speed itself as well).

Errors of the SDK surface as graspe's own exceptions (:mod:`graspe.robot.spot_errors`), with the
SDK's exception chained. ``with SpotBase(config) as spot:`` connects, powers on and stands; leaving
the block (also on an exception) powers the robot off safely (stop, sit, cut), returns the lease
and stops the e-stop check-ins. If the connection is gone by then, the robot protects itself: its
commands expire within 0.6 s and the e-stop endpoint times out.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import bosdyn.client
from bosdyn.api import estop_pb2, geometry_pb2, robot_state_pb2
from bosdyn.api.spot import robot_command_pb2 as spot_command_pb2
from bosdyn.client.estop import EstopClient, EstopEndpoint, EstopKeepAlive
from bosdyn.client.frame_helpers import get_odom_tform_body
from bosdyn.client.lease import LeaseClient, LeaseKeepAlive
from bosdyn.client.robot_command import RobotCommandBuilder, RobotCommandClient, blocking_stand
from bosdyn.client.robot_state import RobotStateClient

from graspe.errors import (
    InvalidCommandError,
    ParameterError,
    SpotError,
    SpotEstopError,
    SpotVelocityLimitError,
)
from graspe.interfaces import Odometry, Pose, Twist, VelocityCommand
from graspe.planner.shaping import SPOT_LIMITS, TwistLimits
from graspe.robot.spot_errors import sdk_call, translate
from graspe.validation import require_positive

_LOG = logging.getLogger("graspe.robot.spot")


@dataclass(frozen=True)
class SpotConfig:
    """How to reach and drive a Spot.

    Attributes:
        host: The robot's address (``127.0.0.1`` for the simulator).
        username: Robot account user name.
        password: Its password (kept out of ``repr``).
        port: Secure channel port (``None``: the SDK's 443; the simulator prints its port).
        ca_cert: CA certificate file that signed the robot's certificate (``None``: the SDK's
            bundled Boston Dynamics root, for a real robot).
        client_name: Name prefix the robot sees (lease owner, logs).
        use_estop: Register a software e-stop endpoint and keep it checked in.
        estop_timeout_s: The endpoint's timeout: without a check-in for this long the robot cuts
            motor power [s].
        limits: Twist limits commands are checked against (and sent as ``vel_limit``).
        take_lease: Take the body lease even if another client holds it (instead of acquiring).
        rpc_timeout_s: Deadline of each call [s].
        time_sync_timeout_s: How long to wait for time sync [s].
        power_timeout_s: How long power on/off may take [s].
        stand_timeout_s: How long standing up may take [s].
        poll_hz: How often power and stand progress is polled [Hz].
    """

    host: str
    username: str
    password: str = field(repr=False)
    port: int | None = None
    ca_cert: str | None = None
    client_name: str = "graspe"
    use_estop: bool = True
    estop_timeout_s: float = 5.0
    limits: TwistLimits = SPOT_LIMITS
    take_lease: bool = False
    rpc_timeout_s: float = 2.0
    time_sync_timeout_s: float = 5.0
    power_timeout_s: float = 20.0
    stand_timeout_s: float = 10.0
    poll_hz: float = 10.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("host", "username", "client_name"):
            if not isinstance(getattr(self, f), str) or not getattr(self, f):
                raise ParameterError(name, f, getattr(self, f), "expected a non-empty string")
        if self.port is not None and not (isinstance(self.port, int) and 0 < self.port <= 65535):
            raise ParameterError(name, "port", self.port, "expected an integer in [1, 65535] or None")
        for f in (
            "estop_timeout_s",
            "rpc_timeout_s",
            "time_sync_timeout_s",
            "power_timeout_s",
            "stand_timeout_s",
            "poll_hz",
        ):
            require_positive(name, f, getattr(self, f))


def quaternion_to_rpy(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Intrinsic Z-Y-X angles ``(roll, pitch, yaw)`` of a unit quaternion [rad]."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def odometry_from_state(state: Any, local_stamp_s: float) -> Odometry:
    """graspe :class:`Odometry` from a ``RobotState``'s kinematic state.

    The pose is ``odom_tform_body`` from the frame tree; ``velocity_of_body_in_odom`` (expressed in
    odom) is rotated by the body's yaw into the yaw-aligned body frame.
    """
    ks = state.kinematic_state
    tform = get_odom_tform_body(ks.transforms_snapshot)
    roll, pitch, yaw = quaternion_to_rpy(tform.rot.w, tform.rot.x, tform.rot.y, tform.rot.z)
    vel = ks.velocity_of_body_in_odom
    c, s = math.cos(yaw), math.sin(yaw)
    twist = Twist(c * vel.linear.x + s * vel.linear.y, -s * vel.linear.x + c * vel.linear.y, vel.angular.z)
    return Odometry(local_stamp_s, Pose(tform.x, tform.y, tform.z, roll, pitch, yaw), twist)


class SpotBase:
    """A Spot (or the simulated Spot) as a :class:`~graspe.interfaces.BaseController`.

    Args:
        config: How to reach and drive the robot.

    Use as a context manager (connect, power on, stand; on exit power off safely and release
    everything), or call :meth:`connect` and :meth:`close` yourself.
    """

    def __init__(self, config: SpotConfig) -> None:
        self.config = config
        self.robot: Any = None
        self.cleanup_errors: list[SpotError] = []
        self._sdk: Any = None
        self._estop_client: Any = None
        self._estop_keepalive: Any = None
        self._lease_keepalive: Any = None
        self._command_client: Any = None
        self._state_client: Any = None
        lim = config.limits
        self._lower = (float(lim.lower[0]), float(lim.lower[1]), float(lim.lower[2]))
        self._upper = (float(lim.upper[0]), float(lim.upper[1]), float(lim.upper[2]))
        self._params = spot_command_pb2.MobilityParams(
            vel_limit=geometry_pb2.SE2VelocityLimit(
                max_vel=geometry_pb2.SE2Velocity(
                    linear=geometry_pb2.Vec2(x=self._upper[0], y=self._upper[1]), angular=self._upper[2]
                ),
                min_vel=geometry_pb2.SE2Velocity(
                    linear=geometry_pb2.Vec2(x=self._lower[0], y=self._lower[1]), angular=self._lower[2]
                ),
            ),
            locomotion_hint=spot_command_pb2.HINT_AUTO,
        )

    # -- connection ---------------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        """Whether :meth:`connect` completed and :meth:`close` has not run."""
        return self._command_client is not None

    def connect(self, power_on: bool = True, stand: bool = True) -> SpotBase:
        """Authenticate, time-sync, set up the e-stop, take the lease; then power on and stand.

        Raises:
            SpotConnectionError, SpotAuthError, SpotEstopError, SpotLeaseError, SpotCommandError:
                The step that failed (everything started before it is released again).
        """
        cfg = self.config
        try:
            with sdk_call("load the CA certificate"):
                self._sdk = bosdyn.client.create_standard_sdk(cfg.client_name, cert_resource_glob=cfg.ca_cert)
            robot = self._sdk.create_robot(cfg.host)
            if cfg.port is not None:
                robot.update_secure_channel_port(cfg.port)
            self.robot = robot
            with sdk_call("authenticate"):
                robot.authenticate(cfg.username, cfg.password, timeout=cfg.rpc_timeout_s)
            with sdk_call("time sync"):
                robot.time_sync.wait_for_sync(timeout_sec=cfg.time_sync_timeout_s)
            if cfg.use_estop:
                self._setup_estop()
            with sdk_call("acquire the body lease"):
                lease_client = robot.ensure_client(LeaseClient.default_service_name)
                if cfg.take_lease:
                    lease_client.take(timeout=cfg.rpc_timeout_s)
                self._lease_keepalive = LeaseKeepAlive(lease_client, must_acquire=True, return_at_exit=True)
            with sdk_call("connect to the command and state services"):
                self._command_client = robot.ensure_client(RobotCommandClient.default_service_name)
                self._state_client = robot.ensure_client(RobotStateClient.default_service_name)
            if power_on:
                self.power_on()
            if stand:
                self.stand()
        except BaseException:
            self.close()
            raise
        return self

    def _setup_estop(self) -> None:
        cfg = self.config
        with sdk_call("set up the software e-stop"):
            self._estop_client = self.robot.ensure_client(EstopClient.default_service_name)
            endpoint = EstopEndpoint(self._estop_client, f"{cfg.client_name}-estop", cfg.estop_timeout_s)
            endpoint.force_simple_setup()
            self._estop_keepalive = EstopKeepAlive(endpoint, rpc_timeout_seconds=cfg.rpc_timeout_s)
            status = self._estop_client.get_status(timeout=cfg.rpc_timeout_s)
        if status.stop_level != estop_pb2.ESTOP_LEVEL_NONE:
            raise SpotEstopError(
                "set up the software e-stop",
                f"the robot is still e-stopped: {status.stop_level_details or 'no reason given'}",
            )

    def close(self) -> None:
        """Power off safely, return the lease, stop the e-stop check-ins, close the channels.

        Never raises: a step that fails (the robot is unreachable, say) is logged and kept in
        :attr:`cleanup_errors`, and the remaining steps still run.
        """
        errors: list[SpotError] = []

        def attempt(operation: str, fn: Any) -> None:
            try:
                fn()
            except Exception as exc:
                err = translate(operation, exc)
                errors.append(err)
                _LOG.warning("Spot cleanup: %s", err)

        if self._lease_keepalive is not None and self._state_client is not None:
            attempt("safe power off", self._power_off_if_on)
        if self._lease_keepalive is not None:
            attempt("return the lease", self._lease_keepalive.shutdown)
            self._lease_keepalive = None
        if self._estop_keepalive is not None:
            attempt("stop the e-stop check-ins", self._estop_keepalive.shutdown)
            self._estop_keepalive = None
        if self.robot is not None:
            attempt("close the channels", self._shutdown_robot)
            self.robot = None
        self._command_client = self._state_client = self._estop_client = None
        self.cleanup_errors = errors

    def _power_off_if_on(self) -> None:
        state = self._state_client.get_robot_state(timeout=self.config.rpc_timeout_s)
        off = robot_state_pb2.PowerState.STATE_OFF
        if state.power_state.motor_power_state != off:
            self.power_off()

    def _shutdown_robot(self) -> None:
        robot = self.robot
        robot._shutdown()  # stops the SDK's time-sync and token-refresh threads
        robot.shutdown()  # closes the gRPC channels
        if self._sdk is not None:
            self._sdk.clear_robots()

    def __enter__(self) -> SpotBase:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- power, posture, e-stop ---------------------------------------------------------------------
    def power_on(self) -> None:
        """Power the motors on (blocks until on)."""
        cfg = self.config
        with sdk_call("power on"):
            self._require_robot().power_on(
                timeout_sec=cfg.power_timeout_s, update_frequency=cfg.poll_hz, timeout=cfg.rpc_timeout_s
            )

    def stand(self) -> None:
        """Stand up (blocks until the robot reports ``STATUS_IS_STANDING``)."""
        cfg = self.config
        with sdk_call("stand"):
            blocking_stand(
                self._require_command(), timeout_sec=cfg.stand_timeout_s, update_frequency=cfg.poll_hz
            )

    def power_off(self) -> None:
        """Power off safely: the robot stops, sits, then cuts motor power (blocks until off)."""
        cfg = self.config
        with sdk_call("safe power off"):
            self._require_robot().power_off(
                cut_immediately=False,
                timeout_sec=cfg.power_timeout_s,
                update_frequency=cfg.poll_hz,
                timeout=cfg.rpc_timeout_s,
            )

    def is_powered_on(self) -> bool:
        """Whether the motors are on."""
        with sdk_call("read power state"):
            state = self._require_state().get_robot_state(timeout=self.config.rpc_timeout_s)
        return bool(state.power_state.motor_power_state == robot_state_pb2.PowerState.STATE_ON)

    def estop(self) -> None:
        """Assert the software e-stop (``CUT``): the robot cuts motor power at once."""
        keepalive = self._require_estop()
        with sdk_call("e-stop"):
            keepalive.stop()

    def release_estop(self) -> None:
        """Release the software e-stop (the motors stay off until :meth:`power_on`)."""
        keepalive = self._require_estop()
        with sdk_call("release the e-stop"):
            keepalive.allow()

    # -- BaseController -----------------------------------------------------------------------------
    def now(self) -> float:
        """This machine's wall clock [s since the epoch]; command expiries are read on it."""
        return time.time()

    def send(self, command: VelocityCommand) -> None:
        """Send a synchro velocity command that holds until ``command.expires_at_s`` (local clock).

        Raises:
            InvalidCommandError: If ``command`` is not a :class:`VelocityCommand`.
            SpotVelocityLimitError: If it is beyond :attr:`SpotConfig.limits` (the robot is stopped).
            SpotCommandError, SpotLeaseError, SpotConnectionError: If the robot refused it or the
                call failed.
        """
        if not isinstance(command, VelocityCommand):
            raise InvalidCommandError("type", float("nan"))
        values = (command.v_x, command.v_y, command.w_z)
        if any(
            v < lo - 1e-9 or v > hi + 1e-9 for v, lo, hi in zip(values, self._lower, self._upper, strict=True)
        ):
            stop_error: SpotError | None = None
            try:
                self.stop()
            except SpotError as exc:  # the limit error is what the caller must see; keep the other
                stop_error = exc
            raise SpotVelocityLimitError(values, self._lower, self._upper) from stop_error
        client = self._require_command()
        cmd = RobotCommandBuilder.synchro_velocity_command(
            command.v_x, command.v_y, command.w_z, params=self._params
        )
        with sdk_call("send velocity"):
            client.robot_command(cmd, end_time_secs=command.expires_at_s, timeout=self.config.rpc_timeout_s)

    def odometry(self) -> Odometry:
        """Body pose in odom and body-frame twist, stamped on the local clock."""
        with sdk_call("read odometry"):
            state = self._require_state().get_robot_state(timeout=self.config.rpc_timeout_s)
            converter = self._require_robot().time_sync.get_robot_time_converter()
            stamp = converter.local_seconds_from_robot_timestamp(state.kinematic_state.acquisition_timestamp)
            return odometry_from_state(state, stamp)

    def stop(self) -> None:
        """Stop with minimal motion (a full-body stop command: the robot stands still)."""
        with sdk_call("stop"):
            self._require_command().robot_command(
                RobotCommandBuilder.stop_command(), timeout=self.config.rpc_timeout_s
            )

    # -- internals ----------------------------------------------------------------------------------
    def _require_robot(self) -> Any:
        if self.robot is None:
            raise SpotError("use the robot", "not connected: call connect() (or use `with SpotBase(...)`)")
        return self.robot

    def _require_command(self) -> Any:
        if self._command_client is None:
            raise SpotError(
                "command the robot", "not connected: call connect() (or use `with SpotBase(...)`)"
            )
        return self._command_client

    def _require_state(self) -> Any:
        if self._state_client is None:
            raise SpotError(
                "read the robot state", "not connected: call connect() (or use `with SpotBase(...)`)"
            )
        return self._state_client

    def _require_estop(self) -> Any:
        if self._estop_keepalive is None:
            raise SpotEstopError("e-stop", "no software e-stop endpoint (SpotConfig.use_estop is off)")
        return self._estop_keepalive
