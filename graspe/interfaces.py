"""Messages and protocols through which graspe talks to a robot.

graspe is robot-agnostic: the simulated base of the harness and the Spot SDK adapter both implement
:class:`BaseController`. Every message is a frozen dataclass; times are seconds on the robot's clock
(the clock that ``BaseController.now`` reads and that ``VelocityCommand.expires_at_s`` refers to).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from graspe.errors import InvalidCommandError


@dataclass(frozen=True, slots=True)
class Twist:
    """A planar body twist in the body frame (x forward, y left, z up).

    Attributes:
        v_x: Forward velocity [m/s].
        v_y: Lateral velocity, positive to the left [m/s].
        w_z: Yaw rate, positive counter-clockwise seen from above [rad/s].
    """

    v_x: float = 0.0
    v_y: float = 0.0
    w_z: float = 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        """The twist as ``(v_x, v_y, w_z)``."""
        return (self.v_x, self.v_y, self.w_z)

    def is_finite(self) -> bool:
        """Whether every component is a finite number."""
        return all(math.isfinite(c) for c in self.as_tuple())


@dataclass(frozen=True, slots=True)
class Pose:
    """A 6-DoF pose of the body in the odometry frame.

    Attributes:
        x, y, z: Position [m].
        roll, pitch, yaw: Orientation as intrinsic Z-Y-X (yaw, then pitch, then roll) angles [rad].
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class Odometry:
    """The body's pose in the odometry frame and its twist in the body frame.

    Attributes:
        stamp_s: Time of the measurement on the robot's clock [s].
        pose: Body pose in the odometry frame.
        twist: Body twist expressed in the (yaw-aligned) body frame.
    """

    stamp_s: float
    pose: Pose
    twist: Twist


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """A body velocity command with an expiry, as Spot's synchro velocity command.

    A robot that reaches ``expires_at_s`` without a newer command brings itself to a stop.

    Attributes:
        v_x: Forward velocity [m/s].
        v_y: Lateral velocity [m/s].
        w_z: Yaw rate [rad/s].
        expires_at_s: Robot-clock time after which the command no longer holds [s].

    Raises:
        InvalidCommandError: If a component is NaN or infinite.
    """

    v_x: float
    v_y: float
    w_z: float
    expires_at_s: float

    def __post_init__(self) -> None:
        for name in ("v_x", "v_y", "w_z", "expires_at_s"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise InvalidCommandError(name, value)

    @property
    def twist(self) -> Twist:
        """The commanded twist."""
        return Twist(self.v_x, self.v_y, self.w_z)

    @classmethod
    def from_twist(cls, twist: Twist, expires_at_s: float) -> VelocityCommand:
        """Build a command from a twist and an expiry time."""
        return cls(twist.v_x, twist.v_y, twist.w_z, expires_at_s)


@runtime_checkable
class BaseController(Protocol):
    """What graspe needs of a mobile base: a clock, velocity commands, odometry, a stop."""

    def now(self) -> float:
        """Current time on the robot's clock [s]."""
        ...

    def send(self, command: VelocityCommand) -> None:
        """Send a velocity command; it holds until ``command.expires_at_s``."""
        ...

    def odometry(self) -> Odometry:
        """The latest odometry of the body."""
        ...

    def stop(self) -> None:
        """Bring the base to a controlled stop now."""
        ...

