"""Spot SDK exceptions translated into graspe's (:class:`~graspe.errors.SpotError` and subclasses).

The adapter catches SDK exceptions at its boundary and raises one of graspe's, chaining the SDK's
as ``__cause__`` (and keeping it in ``.cause``), with a reason a user can act on:

* credentials or token refused -> :class:`~graspe.errors.SpotAuthError`
* lease held by another client, lost or not current -> :class:`~graspe.errors.SpotLeaseError`
* e-stopped, e-stop endpoint refused -> :class:`~graspe.errors.SpotEstopError`
* TLS, network, timeouts, time sync -> :class:`~graspe.errors.SpotConnectionError`
* a refused power or motion command -> :class:`~graspe.errors.SpotCommandError`
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from bosdyn.client import auth as sdk_auth
from bosdyn.client import estop as sdk_estop
from bosdyn.client import exceptions as sdk_exc
from bosdyn.client import lease as sdk_lease
from bosdyn.client import power as sdk_power
from bosdyn.client import robot_command as sdk_command
from bosdyn.client import time_sync as sdk_time_sync

from graspe.errors import (
    SpotAuthError,
    SpotCommandError,
    SpotConnectionError,
    SpotError,
    SpotEstopError,
    SpotLeaseError,
)


def _robot_message(exc: BaseException) -> str:
    """The robot's own words in a response error (``message`` field or error text), if any."""
    response = getattr(exc, "response", None)
    message = getattr(response, "message", "") if response is not None else ""
    detail = getattr(exc, "error_message", "") or ""
    parts = [p for p in (detail, message) if p]
    return f" ({'; '.join(parts)})" if parts else ""


def _lease_status(exc: sdk_exc.LeaseUseError) -> str:
    result = getattr(exc, "lease_use_result", None)
    if result is None:
        return "not current"
    owner = result.owner.client_name or result.owner.user_name
    name = type(result).Status.Name(result.status)
    return f"{name}" + (f", held by {owner!r}" if owner else "")


def _transport_detail(exc: sdk_exc.RpcError) -> str:
    """gRPC's own description of a transport failure (``details()`` of the wrapped error), if any."""
    error = getattr(exc, "error", None)
    details = getattr(error, "details", None)
    try:
        text = details() if callable(details) else ""
    except Exception:  # a wrapped error without details
        text = ""
    return str(text or "").removesuffix(": OK")


def translate(operation: str, exc: BaseException) -> SpotError:
    """The graspe exception for an SDK (or OS) exception raised during ``operation``."""
    if isinstance(exc, SpotError):
        return exc
    if isinstance(exc, sdk_auth.InvalidLoginError):
        return SpotAuthError(operation, "the robot refused the user name or password", exc)
    if isinstance(exc, sdk_auth.TemporarilyLockedOutError):
        return SpotAuthError(operation, "too many failed logins: the user is locked out for a while", exc)
    if isinstance(exc, (sdk_auth.InvalidTokenError, sdk_exc.UnauthenticatedError)):
        return SpotAuthError(
            operation, "the robot refused the user token (expired or revoked); log in again", exc
        )
    if isinstance(exc, sdk_exc.PermissionDeniedError):
        return SpotAuthError(operation, "the user may not use this service", exc)
    if isinstance(exc, sdk_lease.ResourceAlreadyClaimedError):
        owner = getattr(getattr(exc, "response", None), "lease_owner", None)
        who = (
            f" ({owner.client_name or owner.user_name})"
            if owner is not None and (owner.client_name or owner.user_name)
            else ""
        )
        return SpotLeaseError(
            operation,
            f"the body lease is held by another client{who}; ask it to return the lease, "
            "or take it (take_lease=True) if you may",
            exc,
        )
    if isinstance(exc, sdk_exc.LeaseUseError):
        return SpotLeaseError(operation, f"the robot refused the lease: {_lease_status(exc)}", exc)
    if isinstance(exc, (sdk_lease.LeaseResponseError, sdk_lease.Error)):
        return SpotLeaseError(operation, f"lease error: {type(exc).__name__}{_robot_message(exc)}", exc)
    if isinstance(exc, sdk_power.EstoppedError):
        return SpotEstopError(
            operation, "the robot is e-stopped; release the e-stop, then power on again", exc
        )
    if isinstance(exc, sdk_estop.EstopResponseError):
        return SpotEstopError(
            operation, f"the e-stop service refused: {type(exc).__name__}{_robot_message(exc)}", exc
        )
    if isinstance(exc, sdk_command.NoTimeSyncError):
        return SpotCommandError(
            operation, f"the robot says this client is not time-synchronised{_robot_message(exc)}", exc
        )
    if isinstance(exc, sdk_time_sync.TimeSyncError):
        return SpotConnectionError(operation, f"time sync with the robot failed: {type(exc).__name__}", exc)
    if isinstance(exc, (sdk_exc.InvalidClientCertificateError, sdk_exc.NonexistentAuthorityError)):
        return SpotConnectionError(
            operation,
            "TLS handshake failed: the robot's certificate is not signed by the CA certificate "
            "given (--ca), or does not cover the service's authority",
            exc,
        )
    if isinstance(exc, sdk_exc.TimedOutError):
        return SpotConnectionError(
            operation, "the robot did not answer in time (network down or robot busy)", exc
        )
    if isinstance(exc, sdk_exc.RpcError):
        detail = _transport_detail(exc)
        if "handshake" in detail.lower() or "certificate" in detail.lower():
            return SpotConnectionError(
                operation,
                "TLS handshake failed: the robot's certificate is not signed by the CA certificate given "
                f"(--ca) ({detail})",
                exc,
            )
        return SpotConnectionError(
            operation,
            f"cannot reach the robot: {type(exc).__name__}" + (f" ({detail})" if detail else ""),
            exc,
        )
    if isinstance(exc, sdk_command.NotPoweredOnError):
        return SpotCommandError(
            operation, "the robot's motors are off (powered off or e-stopped); power on first", exc
        )
    if isinstance(exc, sdk_command.ExpiredError):
        return SpotCommandError(
            operation, f"the command had expired when it reached the robot{_robot_message(exc)}", exc
        )
    if isinstance(
        exc,
        (sdk_command.CommandFailedError, sdk_command.CommandTimedOutError, sdk_power.CommandTimedOutError),
    ):
        return SpotCommandError(operation, f"the robot did not complete the command: {exc}", exc)
    if isinstance(exc, sdk_exc.ResponseError):
        return SpotCommandError(
            operation, f"the robot refused: {type(exc).__name__}{_robot_message(exc)}", exc
        )
    if isinstance(exc, OSError):
        return SpotConnectionError(operation, f"{type(exc).__name__}: {exc}", exc)
    return SpotError(operation, f"{type(exc).__name__}: {exc}", exc)


@contextlib.contextmanager
def sdk_call(operation: str) -> Iterator[None]:
    """Run a block of SDK calls; any exception leaves as the matching :class:`SpotError`."""
    try:
        yield
    except SpotError:
        raise
    except Exception as exc:
        raise translate(operation, exc) from exc
