"""Errors of the simulated Spot server (all are :class:`~harness.errors.HarnessError`)."""

from __future__ import annotations

from harness.errors import HarnessError, WorldConfigError


class SpotSimConfigError(WorldConfigError):
    """A simulator setting outside its valid range (names the field, like the other config errors)."""


class RemoteBindRefusedError(HarnessError):
    """The simulator was asked to listen on a non-loopback address without ``allow_remote``.

    Args:
        host: The address asked for.
    """

    def __init__(self, host: str) -> None:
        self.host = host
        super().__init__(
            f"refusing to listen on {host!r}: it is not a loopback address, and the simulated robot "
            "accepts motion commands from anyone who can reach it; pass --allow-remote to do it anyway"
        )


class SpotSimStartError(HarnessError):
    """The gRPC server could not be started (for example, the port is taken)."""

    def __init__(self, address: str, reason: str) -> None:
        self.address = address
        self.reason = reason
        super().__init__(f"cannot start the simulated Spot at {address}: {reason}")
