"""Exception hierarchy of the harness: one root, specific subclasses carrying the offending data."""

from __future__ import annotations


class HarnessError(Exception):
    """Root of every error the harness raises on purpose."""


class UnknownRobotError(HarnessError, KeyError):
    """A robot name that the registry does not hold."""

    def __init__(self, name: str, known: tuple[str, ...]) -> None:
        self.name = name
        self.known = known
        super().__init__(f"unknown robot {name!r}; known robots: {', '.join(known)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


class UrdfLoadError(HarnessError):
    """A URDF that PyBullet or pinocchio could not load."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"cannot load URDF {path}: {reason}")


class ClockConfigError(HarnessError, ValueError):
    """A declared period that is not a positive integer multiple of the physics step."""

    def __init__(self, name: str, period_s: float, physics_dt_s: float) -> None:
        self.name = name
        self.period_s = period_s
        self.physics_dt_s = physics_dt_s
        super().__init__(
            f"period of {name!r} is {period_s!r} s, which is not a positive integer multiple "
            f"of the physics step {physics_dt_s!r} s"
        )


class IKError(HarnessError):
    """Leg inverse kinematics that did not converge to the requested foot position."""

    def __init__(self, leg: str, residual_m: float) -> None:
        self.leg = leg
        self.residual_m = residual_m
        super().__init__(f"IK for leg {leg} did not converge (residual {residual_m:.4f} m)")


class RobotParamError(HarnessError, ValueError):
    """A robot model parameter outside its valid range."""

    def __init__(self, owner: str, field: str, value: float, expected: str) -> None:
        self.owner = owner
        self.field = field
        self.value = value
        self.expected = expected
        super().__init__(f"{owner}.{field}: expected {expected} (got {value!r})")


class WorldConfigError(HarnessError, ValueError):
    """A world, scenario or sensor setting outside its valid range.

    Args:
        owner: The configuration (dataclass or file) holding the field.
        field: The offending field.
        value: The value given.
        reason: What was expected.
    """

    def __init__(self, owner: str, field: str, value: object, reason: str) -> None:
        self.owner = owner
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{owner}.{field} = {value!r}: {reason}")

    def __reduce__(self) -> tuple[type, tuple[str, str, object, str]]:
        return (type(self), (self.owner, self.field, self.value, self.reason))
