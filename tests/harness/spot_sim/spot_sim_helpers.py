"""Helpers for the simulated Spot tests: the unmodified Spot SDK client connected to a server."""

from __future__ import annotations

import time
from typing import Any

import bosdyn.client
from bosdyn.api import header_pb2

from harness.spot_sim.server import SpotSimServer

USER, PASSWORD = "operator", "correct horse battery staple"
CLOCK_OFFSET_S = 1000.0  # the robot's clock runs 1000 s ahead: a client must time-sync


class HeaderCheck:
    """An SDK response processor that records every response whose header is not ``CODE_OK``."""

    def __init__(self) -> None:
        self.seen = 0
        self.bad: list[str] = []

    def mutate(self, response: Any) -> None:
        self.seen += 1
        if response.header.error.code != header_pb2.CommonError.CODE_OK:
            self.bad.append(f"{type(response).__name__}: {response.header.error}")


def sdk_robot(server: SpotSimServer, headers: HeaderCheck | None = None, name: str = "test-client") -> Any:
    """An SDK ``Robot`` for ``server``: authenticated and time-synchronised."""
    sdk = bosdyn.client.create_standard_sdk(name, cert_resource_glob=str(server.ca_cert))
    if headers is not None:
        sdk.response_processors.append(headers)
    robot = sdk.create_robot("127.0.0.1")
    robot.update_secure_channel_port(server.port)
    robot.authenticate(USER, PASSWORD, timeout=5)
    robot.time_sync.wait_for_sync(timeout_sec=5)
    return robot


def wait_until(predicate: Any, timeout_s: float, poll_s: float = 0.02) -> bool:
    """Poll ``predicate`` until it is true or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


def end_time_in(robot: Any, seconds: float) -> Any:
    """A robot-clock ``Timestamp`` ``seconds`` from now (converted with the time-sync estimate)."""
    return robot.time_sync.robot_timestamp_from_local_secs(time.time() + seconds)


def raw_robot_command(robot: Any, command: Any, clock_identifier: str | None = None) -> Any:
    """Send a ``RobotCommand`` through the generated stub and return the whole response.

    The request carries the wallet's lease and (unless given) the robot's time-sync clock id; end
    times in ``command`` must already be on the robot's clock.
    """
    from bosdyn.api import robot_command_pb2, robot_command_service_pb2_grpc

    stub = robot_command_service_pb2_grpc.RobotCommandServiceStub(robot.ensure_channel("robot-command"))
    clock_id = robot.time_sync.endpoint.clock_identifier if clock_identifier is None else clock_identifier
    request = robot_command_pb2.RobotCommandRequest(
        lease=robot.lease_wallet.advance().lease_proto, command=command, clock_identifier=clock_id
    )
    request.header.client_name = "raw-test-client"
    request.header.request_timestamp.GetCurrentTime()
    return stub.RobotCommand(request, timeout=5)


class Driver:
    """The SDK's standard flow on ``robot``: e-stop endpoint, lease, power on, stand.

    Args:
        robot: An authenticated, time-synchronised SDK robot.
        estop_timeout_s: Timeout of the e-stop endpoint [s].
    """

    def __init__(self, robot: Any, estop_timeout_s: float = 5.0) -> None:
        from bosdyn.client.estop import EstopClient, EstopEndpoint, EstopKeepAlive
        from bosdyn.client.lease import LeaseClient, LeaseKeepAlive
        from bosdyn.client.robot_command import RobotCommandClient, blocking_stand
        from bosdyn.client.robot_state import RobotStateClient

        self.robot = robot
        self.estop_client = robot.ensure_client(EstopClient.default_service_name)
        self.endpoint = EstopEndpoint(self.estop_client, "test-estop", estop_timeout_s)
        self.endpoint.force_simple_setup()
        self.estop = EstopKeepAlive(self.endpoint)
        self.lease_client = robot.ensure_client(LeaseClient.default_service_name)
        self.lease = LeaseKeepAlive(self.lease_client, must_acquire=True, return_at_exit=True)
        self.command = robot.ensure_client(RobotCommandClient.default_service_name)
        self.state = robot.ensure_client(RobotStateClient.default_service_name)
        robot.power_on(timeout_sec=5, update_frequency=50)
        blocking_stand(self.command, timeout_sec=5, update_frequency=50)

    def velocity(self, v_x: float, v_y: float = 0.0, w_z: float = 0.0, expiry_s: float = 0.6) -> int:
        """Send a synchro velocity command through the SDK; returns its id."""
        from bosdyn.client.robot_command import RobotCommandBuilder

        cmd = RobotCommandBuilder.synchro_velocity_command(v_x, v_y, w_z)
        return int(self.command.robot_command(cmd, end_time_secs=time.time() + expiry_s, timeout=5))

    def close(self) -> None:
        """Stop the keep-alives (lease returned) and the SDK's threads."""
        self.lease.shutdown()
        self.estop.shutdown()
        self.robot._shutdown()
