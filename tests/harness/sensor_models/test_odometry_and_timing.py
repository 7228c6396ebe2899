"""Properties of the odometry model and of the sensor timing (period, latency)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspe.interfaces import Pose, Twist
from harness.clock import SimClock
from harness.errors import ClockConfigError, WorldConfigError
from harness.sensor_models.odometry import OdometryConfig, OdometryModel
from harness.sensor_models.timing import DelayLine, declare_sensor


def _drive(config: OdometryConfig, seed: int, seconds: float = 20.0) -> tuple[Pose, Pose]:
    """Drive a 0.5 m/s, 0.1 rad/s arc; returns (odometry pose, true pose) at the end."""
    rng = np.random.default_rng(seed)
    model = OdometryModel(config, Pose(), rng)
    x = y = yaw = 0.0
    dt = config.period_s
    twist = Twist(0.5, 0.0, 0.1)
    for i in range(round(seconds / dt)):
        yaw += twist.w_z * dt
        x += math.cos(yaw) * twist.v_x * dt
        y += math.sin(yaw) * twist.v_x * dt
        model.update((i + 1) * dt, Pose(x, y, 0.46, 0.0, 0.0, yaw), twist)
    return model.latest.pose, Pose(x, y, 0.46, 0.0, 0.0, yaw)


def test_perfect_odometry_is_the_truth() -> None:
    """Without noise or drift the odometry reports the true pose."""
    odom, true = _drive(OdometryConfig.perfect(), 0)
    assert odom == true


def test_default_odometry_drifts_a_little_and_repeats_with_its_seed() -> None:
    """The default model drifts by centimetres to decimetres over 10 m, the same way for the same seed."""
    a, true = _drive(OdometryConfig(), 1)
    b, _ = _drive(OdometryConfig(), 1)
    c, _ = _drive(OdometryConfig(), 2)
    drift = math.hypot(a.x - true.x, a.y - true.y)
    assert 0.0 < drift < 0.5
    assert a == b and a != c
    assert a.z == true.z  # height (and tilt) do not drift


def test_yaw_bias_turns_the_odometry_frame() -> None:
    """A yaw-rate bias makes the odometry heading drift by bias x time."""
    cfg = OdometryConfig(linear_noise_mps=0.0, yaw_rate_noise_radps=0.0, linear_scale_sigma=0.0,
                         yaw_scale_sigma=0.0, yaw_rate_bias_radps=0.01)
    odom, true = _drive(cfg, 0, seconds=10.0)
    assert odom.yaw - true.yaw == pytest.approx(0.1, abs=1e-6)


def test_odometry_config_validates_fields() -> None:
    """Negative noise is refused with the field named."""
    with pytest.raises(WorldConfigError, match="linear_noise_mps"):
        OdometryConfig(linear_noise_mps=-1.0)


def test_sensor_periods_off_the_physics_grid_are_refused() -> None:
    """A period or latency that is not an integer multiple of the 2 ms step raises ClockConfigError."""
    clock = SimClock(0.002)
    schedule = declare_sensor(clock, "camera", 0.066, 0.03)
    assert schedule.period.steps == 33 and schedule.latency_steps == 15
    with pytest.raises(ClockConfigError, match="lidar"):
        declare_sensor(clock, "lidar", 0.0667, 0.0)
    with pytest.raises(ClockConfigError, match="latency"):
        declare_sensor(clock, "lidar", 0.1, 0.003)
    assert declare_sensor(clock, "odometry", 0.01, 0.0).latency_steps == 0


def test_delay_line_delivers_after_the_latency() -> None:
    """A reading captured at step k arrives at step k + latency, in order."""
    line: DelayLine[str] = DelayLine(3)
    line.push(10, "a")
    assert line.deliver(12) is None
    line.push(12, "b")
    assert line.deliver(13) == "a"
    assert line.deliver(14) == "a"
    assert line.deliver(15) == "b" and len(line) == 0
    instant: DelayLine[str] = DelayLine(0)
    instant.push(5, "now")
    assert instant.latest == "now"
