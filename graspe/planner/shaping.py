"""Velocity shaping: a target twist becomes a jerk- and acceleration-limited stream of commands.

The planner decides a target twist at its own rate; :class:`VelocityShaper` turns it into a smooth
profile with ruckig's velocity control interface (each of ``v_x``, ``v_y``, ``w_z`` is one degree of
freedom whose *position* is unused), sampled at the command period. :class:`CommandStreamer` wraps
each sample into a :class:`~graspe.interfaces.VelocityCommand` with an expiry, as a Spot client does.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig

from graspe.errors import CommandClampedWarning, InvalidCommandError, ShapingError
from graspe.floats import np_clip
from graspe.interfaces import BaseController, Twist, VelocityCommand
from graspe.validation import require_positive

_COMPONENTS = ("v_x", "v_y", "w_z")


@dataclass(frozen=True)
class TwistLimits:
    """Velocity, acceleration and jerk limits of a body twist (the defaults are Spot's).

    Spot's top speed is 1.6 m/s (published). The other figures are this project's choices for a
    robot that walks smoothly: backwards at half the forward speed; sideways and yaw as the gait
    settings of public Spot controllers (0.5 m/s, 1.0 rad/s); accelerations of 1.0 m/s^2 and
    1.0 rad/s^2, gentler than the Spot SDK's fixed slew limits (4 m/s^2, 2 rad/s^2), so a trot keeps
    its footing; jerks of 3.0 that reach full acceleration in about 0.3 s.

    Attributes:
        max_v_x_mps: Forward speed limit [m/s].
        max_reverse_v_x_mps: Backward speed limit, as a positive number [m/s].
        max_v_y_mps: Lateral speed limit |v_y| [m/s].
        max_w_z_radps: Yaw-rate limit |w_z| [rad/s].
        max_a_x_mps2: |dv_x/dt| [m/s^2].
        max_a_y_mps2: |dv_y/dt| [m/s^2].
        max_a_w_radps2: |dw_z/dt| [rad/s^2].
        max_j_x_mps3: |d^2 v_x/dt^2| [m/s^3].
        max_j_y_mps3: |d^2 v_y/dt^2| [m/s^3].
        max_j_w_radps3: |d^2 w_z/dt^2| [rad/s^3].
    """

    max_v_x_mps: float = 1.6
    max_reverse_v_x_mps: float = 0.8
    max_v_y_mps: float = 0.5
    max_w_z_radps: float = 1.0
    max_a_x_mps2: float = 1.0
    max_a_y_mps2: float = 1.0
    max_a_w_radps2: float = 1.0
    max_j_x_mps3: float = 3.0
    max_j_y_mps3: float = 3.0
    max_j_w_radps3: float = 3.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            require_positive(type(self).__name__, name, getattr(self, name))

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of ``(v_x, v_y, w_z)``."""
        return np.array([self.max_v_x_mps, self.max_v_y_mps, self.max_w_z_radps])

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of ``(v_x, v_y, w_z)``."""
        return -np.array([self.max_reverse_v_x_mps, self.max_v_y_mps, self.max_w_z_radps])

    @functools.cached_property
    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """``(lower, upper)`` as float tuples (:attr:`lower` and :attr:`upper`, for scalar code)."""
        lo, hi = self.lower.tolist(), self.upper.tolist()
        return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])

    @property
    def velocity(self) -> np.ndarray:
        """Largest magnitude per component (for ruckig's bookkeeping)."""
        return np.maximum(self.upper, -self.lower)

    @property
    def acceleration(self) -> np.ndarray:
        """Acceleration limits per component."""
        return np.array([self.max_a_x_mps2, self.max_a_y_mps2, self.max_a_w_radps2])

    @property
    def jerk(self) -> np.ndarray:
        """Jerk limits per component."""
        return np.array([self.max_j_x_mps3, self.max_j_y_mps3, self.max_j_w_radps3])


SPOT_LIMITS = TwistLimits()


def clamp_twist(twist: Twist, limits: TwistLimits, *, source: str = "command") -> Twist:
    """Return ``twist`` within ``limits``; warn with :class:`CommandClampedWarning` if it was not.

    Raises:
        InvalidCommandError: If a component is NaN or infinite (never clamped: refused).
    """
    values = twist.as_tuple()
    for name, value in zip(_COMPONENTS, values, strict=True):
        if not math.isfinite(value):
            raise InvalidCommandError(name, value)
    lower, upper = limits.bounds
    if all(lo <= v <= hi for lo, v, hi in zip(lower, values, upper, strict=True)):
        return twist  # within the limits (the common case, without numpy's per-call cost)
    clipped = np.clip(values, limits.lower, limits.upper)
    if np.any(clipped != values):
        ranges = zip(_COMPONENTS, limits.lower, limits.upper, strict=True)
        bounds = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, lo, hi in ranges)
        warnings.warn(
            f"{source} {values} is beyond the twist limits ({bounds}); clamped to {tuple(clipped)}",
            CommandClampedWarning,
            stacklevel=2,
        )
        return Twist(float(clipped[0]), float(clipped[1]), float(clipped[2]))
    return twist


class VelocityShaper:
    """Jerk- and acceleration-limited tracking of a target twist with ruckig (velocity interface).

    Args:
        limits: The twist limits the profile respects.
        dt_s: Sampling period of the profile [s] (the command period).

    Each :meth:`step` advances the profile by ``dt_s`` towards the latest target and returns the
    shaped twist. A target beyond the velocity limits is clamped (with a warning); a non-finite one
    is refused with :class:`InvalidCommandError`.
    """

    def __init__(self, limits: TwistLimits = SPOT_LIMITS, dt_s: float = 0.05) -> None:
        require_positive(type(self).__name__, "dt_s", dt_s)
        self.limits = limits
        self.dt_s = float(dt_s)
        self._otg = Ruckig(3, self.dt_s)
        self._inp = InputParameter(3)
        self._out = OutputParameter(3)
        self._inp.control_interface = ControlInterface.Velocity
        self._inp.max_acceleration = list(limits.acceleration)
        self._inp.max_jerk = list(limits.jerk)
        # Positions are unused in the velocity interface but must be finite.
        self._inp.max_velocity = list(limits.velocity)
        self.reset()

    def reset(self, twist: Twist | None = None) -> None:
        """Restart the profile at ``twist`` (default: at rest) with zero acceleration."""
        twist = twist if twist is not None else Twist()
        self._inp.current_position = [0.0, 0.0, 0.0]
        self._inp.current_velocity = list(twist.as_tuple())
        self._inp.current_acceleration = [0.0, 0.0, 0.0]
        self._inp.target_velocity = list(twist.as_tuple())
        self._inp.target_acceleration = [0.0, 0.0, 0.0]

    @property
    def current(self) -> Twist:
        """The twist the profile is at now."""
        v = self._inp.current_velocity
        return Twist(float(v[0]), float(v[1]), float(v[2]))

    @property
    def current_acceleration(self) -> np.ndarray:
        """The profile's acceleration now, per component."""
        return np.asarray(self._inp.current_acceleration, dtype=float)

    def set_target(self, target: Twist) -> Twist:
        """Set the twist the profile heads to; returns it after clamping to the limits."""
        target = clamp_twist(target, self.limits, source="target twist")
        self._inp.target_velocity = list(target.as_tuple())
        return target

    def step(self, target: Twist | None = None) -> Twist:
        """Advance the profile by one period towards ``target`` (or the last target)."""
        if target is not None:
            self.set_target(target)
        result = self._otg.update(self._inp, self._out)
        if result not in (Result.Working, Result.Finished):
            raise ShapingError(f"ruckig failed with {result!r} for input {self._inp}")
        self._out.pass_to_input(self._inp)
        # Clip the tiny numerical overshoot ruckig may leave at the limits.
        v = self._inp.current_velocity
        lo, hi = self.limits.bounds
        v = [np_clip(v[0], lo[0], hi[0]), np_clip(v[1], lo[1], hi[1]), np_clip(v[2], lo[2], hi[2])]
        self._inp.current_velocity = v
        return Twist(v[0], v[1], v[2])


class CommandStreamer:
    """Streams a shaped twist to a :class:`BaseController` as expiring velocity commands.

    Args:
        base: The robot to command.
        limits: Twist limits of the shaped profile.
        period_s: Command period [s]; call :meth:`tick` once per period.
        expiry_s: How long each command holds after it is sent [s] (Spot clients use 0.6 s).
    """

    def __init__(
        self,
        base: BaseController,
        limits: TwistLimits = SPOT_LIMITS,
        period_s: float = 0.05,
        expiry_s: float = 0.6,
    ) -> None:
        require_positive(type(self).__name__, "expiry_s", expiry_s)
        self.base = base
        self.shaper = VelocityShaper(limits, period_s)
        self.expiry_s = float(expiry_s)
        self.last_command: VelocityCommand | None = None

    def set_target(self, target: Twist) -> Twist:
        """Set the target twist the stream heads to (clamped to the limits)."""
        return self.shaper.set_target(target)

    def tick(self) -> VelocityCommand:
        """Advance the profile by one period and send the shaped command."""
        twist = self.shaper.step()
        command = VelocityCommand.from_twist(twist, self.base.now() + self.expiry_s)
        self.base.send(command)
        self.last_command = command
        return command
