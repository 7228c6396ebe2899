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
