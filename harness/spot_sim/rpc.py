"""What every service of the simulated Spot shares: response headers, the token check, the directory.

Every response carries a header as the SDK expects it: the request's header echoed, the robot-clock
times the request was received and answered (time sync is built on them), and
``error.code = CODE_OK`` unless the handler set another code. A handler that raises answers
``CODE_INTERNAL_SERVER_ERROR`` with the exception's text (and it is logged), never a bare gRPC error.

The token check is a gRPC server interceptor: every method except the bootstrap ones (auth and
robot-id, which a client calls before it has a token) needs ``authorization: Bearer TOKEN``
metadata with a token the auth service issued; otherwise the call ends with ``UNAUTHENTICATED``,
which the SDK raises as ``UnauthenticatedError``.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import grpc
from bosdyn.api import header_pb2
from bosdyn.client.auth import AuthClient
from bosdyn.client.directory import DirectoryClient
from bosdyn.client.estop import EstopClient
from bosdyn.client.lease import LeaseClient
from bosdyn.client.power import PowerClient
from bosdyn.client.robot_command import RobotCommandClient
from bosdyn.client.robot_id import RobotIdClient
from bosdyn.client.robot_state import RobotStateClient
from bosdyn.client.time_sync import TimeSyncClient

from harness.spot_sim.auth import AuthStore, TokenInfo
from harness.spot_sim.robot_clock import RobotClock, to_timestamp

_LOG = logging.getLogger("harness.spot_sim")


@dataclass(frozen=True)
class ServiceInfo:
    """One directory entry: the service's name, gRPC type and TLS authority."""

    name: str
    type: str
    authority: str
    user_token_required: bool = True


# The services of the simulated robot; names and types are the SDK clients' own.
SERVICES: tuple[ServiceInfo, ...] = (
    ServiceInfo(AuthClient.default_service_name, AuthClient.service_type, "auth.spot.robot", False),
    ServiceInfo(DirectoryClient.default_service_name, DirectoryClient.service_type, "api.spot.robot"),
    ServiceInfo(RobotIdClient.default_service_name, RobotIdClient.service_type, "id.spot.robot", False),
    ServiceInfo(TimeSyncClient.default_service_name, TimeSyncClient.service_type, "time-sync.spot.robot"),
    ServiceInfo(LeaseClient.default_service_name, LeaseClient.service_type, "lease.spot.robot"),
    ServiceInfo(EstopClient.default_service_name, EstopClient.service_type, "estop.spot.robot"),
    ServiceInfo(PowerClient.default_service_name, PowerClient.service_type, "power.spot.robot"),
    ServiceInfo(RobotStateClient.default_service_name, RobotStateClient.service_type, "state.spot.robot"),
    ServiceInfo(
        RobotCommandClient.default_service_name, RobotCommandClient.service_type, "command.spot.robot"
    ),
)
_OPEN_TYPES = frozenset(s.type for s in SERVICES if not s.user_token_required)


def bearer_token(metadata: Any) -> str:
    """The token of an ``authorization: Bearer TOKEN`` metadata entry, or ``""``."""
    for key, value in metadata or ():
        if key == "authorization" and isinstance(value, str) and value.startswith("Bearer "):
            return value[len("Bearer ") :]
    return ""


class TokenInterceptor(grpc.ServerInterceptor):
    """Refuse calls without a valid user token (except to the bootstrap services).

    Args:
        auth: The token store.
        clock: The robot's clock (tokens expire on it).
    """

    def __init__(self, auth: AuthStore, clock: RobotClock) -> None:
        self._auth = auth
        self._clock = clock

        def refuse(request: Any, context: grpc.ServicerContext) -> None:
            context.abort(grpc.StatusCode.UNAUTHENTICATED, "401: missing, invalid or expired user token")

        self._refuse = grpc.unary_unary_rpc_method_handler(refuse)

    def intercept_service(
        self,
        continuation: Callable[[grpc.HandlerCallDetails], Any],
        handler_call_details: grpc.HandlerCallDetails,
    ) -> Any:
        service = handler_call_details.method.lstrip("/").split("/")[0]
        if service in _OPEN_TYPES:
            return continuation(handler_call_details)
        token = bearer_token(handler_call_details.invocation_metadata)
        if token and self._auth.check(token, self._clock.now()) is not None:
            return continuation(handler_call_details)
        return self._refuse


class ServiceBase:
    """What the servicers share: the robot's clock and the token store.

    Args:
        clock: The robot's clock.
        auth: The token store.
    """

    def __init__(self, clock: RobotClock, auth: AuthStore) -> None:
        self.clock = clock
        self.auth = auth

    def caller(self, context: grpc.ServicerContext) -> TokenInfo | None:
        """The token owner of the call (``None`` for a bootstrap call without a token)."""
        return self.auth.check(bearer_token(context.invocation_metadata()), self.clock.now())


def rpc(response_type: type) -> Callable[[Callable[..., None]], Callable[..., Any]]:
    """Wrap a handler ``fn(self, request, response, context, now_s)`` into a servicer method.

    The wrapper makes the response, fills its header (see the module docstring) and turns an
    exception of the handler into ``CODE_INTERNAL_SERVER_ERROR``.
    """

    def decorate(fn: Callable[..., None]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def handler(self: ServiceBase, request: Any, context: grpc.ServicerContext) -> Any:
            received_s = self.clock.now()
            response = response_type()
            header = response.header
            header.request_header.CopyFrom(request.header)
            header.request_received_timestamp.CopyFrom(to_timestamp(received_s))
            try:
                fn(self, request, response, context, received_s)
            except Exception as exc:
                _LOG.exception("simulated Spot: %s failed", fn.__name__)
                header.error.code = header_pb2.CommonError.CODE_INTERNAL_SERVER_ERROR
                header.error.message = f"{type(exc).__name__}: {exc}"
            if header.error.code == header_pb2.CommonError.CODE_UNSPECIFIED:
                header.error.code = header_pb2.CommonError.CODE_OK
            header.response_timestamp.CopyFrom(to_timestamp(self.clock.now()))
            return response

        return handler

    return decorate


def invalid_request(response: Any, message: str) -> None:
    """Mark ``response`` as ``CODE_INVALID_REQUEST`` with ``message``."""
    response.header.error.code = header_pb2.CommonError.CODE_INVALID_REQUEST
    response.header.error.message = message
