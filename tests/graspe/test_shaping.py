"""Properties of the ruckig velocity shaper and the command streamer."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from graspe.errors import CommandClampedWarning, InvalidCommandError, ParameterError
from graspe.interfaces import Odometry, Pose, Twist, VelocityCommand
from graspe.planner.shaping import SPOT_LIMITS, CommandStreamer, TwistLimits, VelocityShaper


def _profile(targets: list[tuple[float, Twist]], dt: float = 0.05) -> np.ndarray:
    shaper = VelocityShaper(SPOT_LIMITS, dt)
    out = [shaper.current.as_tuple()]
    for duration, target in targets:
        for _ in range(round(duration / dt)):
            out.append(shaper.step(target).as_tuple())
    return np.array(out)


def test_shaped_profile_never_exceeds_limits() -> None:
    """Random step targets (some beyond the limits) give a profile within velocity, acceleration, jerk."""
    rng = np.random.default_rng(3)
    dt = 0.05
    targets = [(float(rng.uniform(0.2, 2.0)), Twist(*(rng.uniform(-2, 2, 3) * SPOT_LIMITS.velocity)))
               for _ in range(40)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CommandClampedWarning)
        v = _profile(targets, dt)
    assert np.all(v <= SPOT_LIMITS.upper + 1e-9) and np.all(v >= SPOT_LIMITS.lower - 1e-9)
    acc = np.diff(v, axis=0) / dt
    assert np.all(np.abs(acc) <= SPOT_LIMITS.acceleration + 1e-6)
    jerk = np.diff(acc, axis=0) / dt
    # Sampled jerk can exceed the continuous limit by at most one sample's worth of the change.
    assert np.all(np.abs(jerk) <= SPOT_LIMITS.jerk * 2 + 1e-6)


def test_shaper_reaches_target() -> None:
    """A reachable target is reached and held exactly."""
    v = _profile([(4.0, Twist(1.2, -0.3, 0.5))])
    assert np.allclose(v[-1], (1.2, -0.3, 0.5), atol=1e-9)


def test_target_beyond_limits_is_clamped_with_warning() -> None:
    """A target beyond the limits warns and is clamped, never passed on as is."""
    shaper = VelocityShaper()
    with pytest.warns(CommandClampedWarning, match="clamped"):
        got = shaper.set_target(Twist(5.0, 0.0, -3.0))
    assert got == Twist(SPOT_LIMITS.max_v_x_mps, 0.0, -SPOT_LIMITS.max_w_z_radps)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_target_is_refused(bad: float) -> None:
    """A NaN or infinite target raises an error naming the component."""
    with pytest.raises(InvalidCommandError, match="w_z"):
        VelocityShaper().set_target(Twist(0.1, 0.0, bad))


def test_velocity_command_rejects_non_finite() -> None:
    """A VelocityCommand cannot be built with a non-finite component."""
    with pytest.raises(InvalidCommandError, match="v_y"):
        VelocityCommand(0.0, math.nan, 0.0, 1.0)


def test_limits_validate_fields() -> None:
    """A non-positive limit names the field."""
    with pytest.raises(ParameterError, match="max_a_x_mps2"):
        TwistLimits(max_a_x_mps2=0.0)


class _RecordingBase:
    def __init__(self) -> None:
        self.t = 0.0
        self.sent: list[VelocityCommand] = []

    def now(self) -> float:
        return self.t

    def send(self, command: VelocityCommand) -> None:
        self.sent.append(command)

    def odometry(self) -> Odometry:
        return Odometry(self.t, Pose(), Twist())

    def stop(self) -> None:
        self.sent.clear()


def test_streamer_commands_carry_expiry() -> None:
    """Each streamed command expires expiry_s after the robot-clock time it was sent."""
    base = _RecordingBase()
    streamer = CommandStreamer(base, period_s=0.05, expiry_s=0.6)
    streamer.set_target(Twist(1.0, 0.0, 0.0))
    for k in range(10):
        base.t = 0.05 * k
        streamer.tick()
    assert len(base.sent) == 10
    assert all(math.isclose(c.expires_at_s, 0.05 * k + 0.6) for k, c in enumerate(base.sent))
    assert 0.0 < base.sent[-1].v_x < 1.0
