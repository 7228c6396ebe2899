"""Exception hierarchy of graspe: one root, specific subclasses carrying the offending data."""

from __future__ import annotations


class GraspeError(Exception):
    """Root of every error graspe raises on purpose."""


class ParameterError(GraspeError, ValueError):
    """A parameter outside its valid range.

    Args:
        owner: Name of the parameter set (a dataclass name).
        field: Name of the offending field.
        value: The value that was given.
        reason: What the value should have been.
    """

    def __init__(self, owner: str, field: str, value: object, reason: str) -> None:
        self.owner = owner
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{owner}.{field} = {value!r}: {reason}")


class InvalidCommandError(GraspeError, ValueError):
    """A velocity command that cannot be sent on (non-finite components or expiry)."""

    def __init__(self, component: str, value: float) -> None:
        self.component = component
        self.value = value
        super().__init__(f"velocity command component {component} = {value!r} is not finite; refused")


class ShapingError(GraspeError):
    """ruckig reported an error while shaping a velocity profile."""


class CommandClampedWarning(UserWarning):
    """A command beyond the limits was clamped to them before it was sent on."""


class InvalidSensorDataError(GraspeError, ValueError):
    """Sensor data of the wrong shape or type.

    Args:
        what: The message field that was wrong.
        reason: What was expected and what was given.
    """

    def __init__(self, what: str, reason: str) -> None:
        self.what = what
        self.reason = reason
        super().__init__(f"{what}: {reason}")


# -- Spot SDK adapter (graspe.robot.spot) ---------------------------------------------------------
class SpotError(GraspeError):
    """An operation of the Spot SDK adapter failed; the SDK's exception is chained as ``__cause__``.

    Args:
        operation: What the adapter was doing (for example ``"authenticate"``, ``"send velocity"``).
        reason: Why it failed, in words a user can act on.
        cause: The underlying exception (a ``bosdyn.client`` error, an ``OSError``...), or ``None``.
    """

    def __init__(self, operation: str, reason: str, cause: BaseException | None = None) -> None:
        self.operation = operation
        self.reason = reason
        self.cause = cause
        super().__init__(f"{operation}: {reason}")


class SpotConnectionError(SpotError):
    """The robot cannot be reached: network, TLS (wrong CA certificate), time sync, RPC timeout."""


class SpotAuthError(SpotError):
    """The robot refused the credentials or the user token."""


class SpotLeaseError(SpotError):
    """The body lease is held by another client, or was taken away while in use."""


class SpotEstopError(SpotError):
    """The robot is e-stopped (or the software e-stop endpoint could not be set up)."""


class SpotCommandError(SpotError):
    """The robot refused a power or motion command (not powered on, expired, no time sync...)."""


class SpotVelocityLimitError(SpotCommandError):
    """A velocity command beyond the adapter's twist limits; the robot was stopped instead.

    Args:
        command: The ``(v_x, v_y, w_z)`` that was asked for [m/s, m/s, rad/s].
        lower: Lower bounds of ``(v_x, v_y, w_z)``.
        upper: Upper bounds of ``(v_x, v_y, w_z)``.
    """

    def __init__(
        self,
        command: tuple[float, float, float],
        lower: tuple[float, float, float],
        upper: tuple[float, float, float],
    ) -> None:
        self.command = command
        self.lower = lower
        self.upper = upper
        bounds = ", ".join(
            f"{n} in [{lo:g}, {hi:g}]" for n, lo, hi in zip(("v_x", "v_y", "w_z"), lower, upper, strict=True)
        )
        super().__init__(
            "send velocity", f"command {command} is beyond the twist limits ({bounds}); robot stopped"
        )
