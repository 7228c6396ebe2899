"""The gRPC services of the simulated Spot, on bosdyn-api's generated servicer classes.

Each servicer translates between protos and the robot-side objects (:mod:`.auth`, :mod:`.time_sync`,
:mod:`.leases`, :mod:`.estop`, :class:`~harness.spot_sim.robot.SimulatedSpot`); the behaviour lives
there. Every response status field is set (an unset status reads as ``STATUS_UNKNOWN`` and the SDK
raises on it), and every lease-bearing response carries its ``lease_use_result``.
"""

from __future__ import annotations

from typing import Any

import grpc
from bosdyn.api import (
    auth_pb2,
    auth_service_pb2_grpc,
    directory_pb2,
    directory_service_pb2_grpc,
    estop_pb2,
    estop_service_pb2_grpc,
    lease_pb2,
    lease_service_pb2_grpc,
    license_pb2,
    power_pb2,
    power_service_pb2_grpc,
    robot_command_pb2,
    robot_command_service_pb2_grpc,
    robot_id_pb2,
    robot_id_service_pb2_grpc,
    robot_state_pb2,
    robot_state_service_pb2_grpc,
    time_sync_pb2,
    time_sync_service_pb2_grpc,
)

from harness.spot_sim.auth import AuthStore
from harness.spot_sim.robot import CommandOutcome, SimulatedSpot
from harness.spot_sim.robot_clock import RobotClock, to_timestamp
from harness.spot_sim.rpc import SERVICES, ServiceBase, invalid_request, rpc

_RC = robot_command_pb2.RobotCommandResponse


class AuthService(ServiceBase, auth_service_pb2_grpc.AuthServiceServicer):
    """User name and password (or a valid token) for a user token."""

    @rpc(auth_pb2.GetAuthTokenResponse)
    def GetAuthToken(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        status = auth_pb2.GetAuthTokenResponse
        if request.token:
            token = self.auth.refresh(request.token, now_s)
            response.status = status.STATUS_OK if token else status.STATUS_INVALID_TOKEN
        else:
            token = self.auth.login(request.username, request.password, now_s)
            response.status = status.STATUS_OK if token else status.STATUS_INVALID_LOGIN
        response.token = token or ""


class DirectoryService(ServiceBase, directory_service_pb2_grpc.DirectoryServiceServicer):
    """The services of the robot and the TLS authority each is reached by."""

    def _entry(self, info: Any, now_s: float) -> directory_pb2.ServiceEntry:
        return directory_pb2.ServiceEntry(
            name=info.name,
            type=info.type,
            authority=info.authority,
            last_update=to_timestamp(now_s),
            user_token_required=info.user_token_required,
        )

    @rpc(directory_pb2.ListServiceEntriesResponse)
    def ListServiceEntries(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        response.service_entries.extend(self._entry(s, now_s) for s in SERVICES)

    @rpc(directory_pb2.GetServiceEntryResponse)
    def GetServiceEntry(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        status = directory_pb2.GetServiceEntryResponse
        info = next((s for s in SERVICES if s.name == request.service_name), None)
        if info is None:
            response.status = status.STATUS_NONEXISTENT_SERVICE
        else:
            response.service_entry.CopyFrom(self._entry(info, now_s))
            response.status = status.STATUS_OK


class RobotIdService(ServiceBase, robot_id_service_pb2_grpc.RobotIdServiceServicer):
    """Who the robot is.

    Args:
        serial_number: The simulated robot's serial number.
        nickname: Its nickname.
    """

    def __init__(self, clock: RobotClock, auth: AuthStore, serial_number: str, nickname: str) -> None:
        super().__init__(clock, auth)
        self.robot_id = robot_id_pb2.RobotId(
            serial_number=serial_number,
            species="spot",
            version="V3",
            nickname=nickname,
            computer_serial_number=f"{serial_number}-cpu",
        )
        release = self.robot_id.software_release
        release.version.major_version, release.version.minor_version = 5, 2
        release.name, release.type, release.api_version = "graspe-sim", "simulation", "5.2.0"

    @rpc(robot_id_pb2.RobotIdResponse)
    def GetRobotId(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        response.robot_id.CopyFrom(self.robot_id)


class TimeSyncService(ServiceBase, time_sync_service_pb2_grpc.TimeSyncServiceServicer):
    """Clock skew estimation for clients (see :mod:`harness.spot_sim.time_sync`)."""

    def __init__(self, clock: RobotClock, auth: AuthStore, spot: SimulatedSpot) -> None:
        super().__init__(clock, auth)
        self.spot = spot

    @rpc(time_sync_pb2.TimeSyncUpdateResponse)
    def TimeSyncUpdate(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        self.spot.time_sync.update(request, response, now_s)


class LeaseService(ServiceBase, lease_service_pb2_grpc.LeaseServiceServicer):
    """Body lease: acquire, take, return, retain, list."""

    def __init__(self, clock: RobotClock, auth: AuthStore, spot: SimulatedSpot) -> None:
        super().__init__(clock, auth)
        self.spot = spot

    def _owner(self, request: Any, context: grpc.ServicerContext) -> lease_pb2.LeaseOwner:
        caller = self.caller(context)
        return lease_pb2.LeaseOwner(
            client_name=request.header.client_name, user_name=caller.username if caller else ""
        )

    @rpc(lease_pb2.AcquireLeaseResponse)
    def AcquireLease(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        had_holder = self.spot.leases.holder(request.resource) is not None
        self.spot.leases.acquire(request.resource, self._owner(request, context), now_s, response)
        if had_holder and response.status == lease_pb2.AcquireLeaseResponse.STATUS_OK:
            self.spot.lease_changed_hands()  # a stale lease was acquired by a new client

    @rpc(lease_pb2.TakeLeaseResponse)
    def TakeLease(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        self.spot.leases.take(request.resource, self._owner(request, context), now_s, response)
        if response.status == lease_pb2.TakeLeaseResponse.STATUS_OK:
            self.spot.lease_changed_hands()

    @rpc(lease_pb2.ReturnLeaseResponse)
    def ReturnLease(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        self.spot.leases.return_lease(request.lease, response)

    @rpc(lease_pb2.RetainLeaseResponse)
    def RetainLease(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        self.spot.leases.use(request.lease, now_s, response.lease_use_result)

    @rpc(lease_pb2.ListLeasesResponse)
    def ListLeases(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        self.spot.leases.list_leases(now_s, response)


class EstopService(ServiceBase, estop_service_pb2_grpc.EstopServiceServicer):
    """Software e-stop: configuration, endpoints, check-ins, status."""

    def __init__(self, clock: RobotClock, auth: AuthStore, spot: SimulatedSpot) -> None:
        super().__init__(clock, auth)
        self.spot = spot

    @rpc(estop_pb2.GetEstopConfigResponse)
    def GetEstopConfig(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        response.request.CopyFrom(request)
        self.spot.estop.get_config(response)

    @rpc(estop_pb2.SetEstopConfigResponse)
    def SetEstopConfig(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        response.request.CopyFrom(request)
        self.spot.estop.set_config(request, response, motors_on=self.spot.motors_on)

    @rpc(estop_pb2.RegisterEstopEndpointResponse)
    def RegisterEstopEndpoint(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        response.request.CopyFrom(request)
        self.spot.estop.register(request, response)
        self.spot.tick(now_s)  # a new, not yet checked-in endpoint stops the robot at once

    @rpc(estop_pb2.DeregisterEstopEndpointResponse)
    def DeregisterEstopEndpoint(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        response.request.CopyFrom(request)
        self.spot.estop.deregister(request, response, motors_on=self.spot.motors_on)

    @rpc(estop_pb2.EstopCheckInResponse)
    def EstopCheckIn(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        response.request.CopyFrom(request)
        self.spot.estop.check_in(request, response, now_s)
        self.spot.tick(now_s)  # a STOP acts at once, not after the next physics step

    @rpc(estop_pb2.GetEstopSystemStatusResponse)
    def GetEstopSystemStatus(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        self.spot.estop.system_status(now_s, response.status)


class PowerService(ServiceBase, power_service_pb2_grpc.PowerServiceServicer):
    """Motor power on and off (needs the body lease)."""

    def __init__(self, clock: RobotClock, auth: AuthStore, spot: SimulatedSpot) -> None:
        super().__init__(clock, auth)
        self.spot = spot

    @rpc(power_pb2.PowerCommandResponse)
    def PowerCommand(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        response.license_status = license_pb2.LicenseInfo.STATUS_VALID
        if not self.spot.leases.use(request.lease, now_s, response.lease_use_result):
            response.status = power_pb2.STATUS_INTERNAL_ERROR  # the lease result says why
            return
        try:
            response.status, response.power_command_id = self.spot.power_command(request.request, now_s)
        except ValueError as exc:
            response.status = power_pb2.STATUS_INTERNAL_ERROR
            invalid_request(response, str(exc))

    @rpc(power_pb2.PowerCommandFeedbackResponse)
    def PowerCommandFeedback(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        status = self.spot.power_feedback(request.power_command_id)
        if status is None:
            response.status = power_pb2.STATUS_INTERNAL_ERROR
            invalid_request(response, f"unknown power command id {request.power_command_id}")
        else:
            response.status = status


class RobotStateService(ServiceBase, robot_state_service_pb2_grpc.RobotStateServiceServicer):
    """Power, e-stop and kinematic state (pose and velocity of the body in odom)."""

    def __init__(self, clock: RobotClock, auth: AuthStore, spot: SimulatedSpot) -> None:
        super().__init__(clock, auth)
        self.spot = spot

    @rpc(robot_state_pb2.RobotStateResponse)
    def GetRobotState(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        self.spot.robot_state(now_s, response.robot_state)


class RobotCommandService(ServiceBase, robot_command_service_pb2_grpc.RobotCommandServiceServicer):
    """Stand, sit, stop, synchro velocity, safe power off (needs the body lease)."""

    def __init__(self, clock: RobotClock, auth: AuthStore, spot: SimulatedSpot) -> None:
        super().__init__(clock, auth)
        self.spot = spot

    @rpc(robot_command_pb2.RobotCommandResponse)
    def RobotCommand(self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float) -> None:
        if not self.spot.leases.use(request.lease, now_s, response.lease_use_result):
            # Refused without touching the robot: it may be someone else's now.
            outcome = CommandOutcome(_RC.STATUS_INVALID_REQUEST, "the request's lease is not current")
        else:
            outcome = self.spot.command(request.command, request.clock_identifier, now_s)
        response.status = outcome.status
        response.message = outcome.message
        response.robot_command_id = outcome.command_id

    @rpc(robot_command_pb2.RobotCommandFeedbackResponse)
    def RobotCommandFeedback(
        self, request: Any, response: Any, context: grpc.ServicerContext, now_s: float
    ) -> None:
        if not self.spot.feedback(request.robot_command_id, now_s, response.feedback):
            invalid_request(response, f"unknown robot command id {request.robot_command_id}")


def add_services(
    server: grpc.Server,
    clock: RobotClock,
    auth: AuthStore,
    spot: SimulatedSpot,
    serial_number: str,
    nickname: str,
) -> None:
    """Register every service of the simulated robot with ``server``."""
    auth_service_pb2_grpc.add_AuthServiceServicer_to_server(AuthService(clock, auth), server)
    directory_service_pb2_grpc.add_DirectoryServiceServicer_to_server(DirectoryService(clock, auth), server)
    robot_id_service_pb2_grpc.add_RobotIdServiceServicer_to_server(
        RobotIdService(clock, auth, serial_number, nickname), server
    )
    time_sync_service_pb2_grpc.add_TimeSyncServiceServicer_to_server(
        TimeSyncService(clock, auth, spot), server
    )
    lease_service_pb2_grpc.add_LeaseServiceServicer_to_server(LeaseService(clock, auth, spot), server)
    estop_service_pb2_grpc.add_EstopServiceServicer_to_server(EstopService(clock, auth, spot), server)
    power_service_pb2_grpc.add_PowerServiceServicer_to_server(PowerService(clock, auth, spot), server)
    robot_state_service_pb2_grpc.add_RobotStateServiceServicer_to_server(
        RobotStateService(clock, auth, spot), server
    )
    robot_command_service_pb2_grpc.add_RobotCommandServiceServicer_to_server(
        RobotCommandService(clock, auth, spot), server
    )
