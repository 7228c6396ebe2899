"""Legged odometry: the true body twist with noise and scale error, dead-reckoned into a drifting pose.

A real legged robot's odometry (Spot's ``odom`` frame) integrates kinematic velocity estimates: it is
smooth, locally accurate and drifts. The model here, at each update of period dt:

    v_meas = (1 + k_v) v_true + n_v,   w_meas = (1 + k_w) w_true + b_w + n_w,
    yaw_odom += w_meas dt,   xy_odom += R(yaw_odom) v_meas dt,

with scale errors k_v, k_w drawn once per run (seeded), a yaw-rate bias b_w, and white noise n_v, n_w.
Height, roll and pitch come from the true pose (an IMU observes gravity, so they do not drift). The
reported twist is ``v_meas``/``w_meas`` in the body frame. The defaults are small (about 1 % scale,
0.005 rad/s white noise, no bias); :meth:`OdometryConfig.perfect` gives the true pose and twist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graspe.interfaces import Odometry, Pose, Twist
from harness.errors import WorldConfigError

__all__ = ["OdometryConfig", "OdometryModel"]


@dataclass(frozen=True)
class OdometryConfig:
    """Noise and drift of the odometry.

    Attributes:
        period_s: Update period of the dead reckoning [s] (an integer multiple of the physics step).
        linear_noise_mps: Standard deviation of the white noise on v_x and v_y [m/s].
        yaw_rate_noise_radps: Standard deviation of the white noise on w_z [rad/s].
        linear_scale_sigma: Standard deviation of the linear scale error k_v, drawn once per run.
        yaw_scale_sigma: Standard deviation of the yaw-rate scale error k_w, drawn once per run.
        yaw_rate_bias_radps: Constant yaw-rate bias b_w [rad/s].
    """

    period_s: float = 0.01
    linear_noise_mps: float = 0.01
    yaw_rate_noise_radps: float = 0.005
    linear_scale_sigma: float = 0.01
    yaw_scale_sigma: float = 0.01
    yaw_rate_bias_radps: float = 0.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise WorldConfigError(name, "period_s", self.period_s, "expected a finite number > 0")
        for f in ("linear_noise_mps", "yaw_rate_noise_radps", "linear_scale_sigma", "yaw_scale_sigma"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0.0):
                raise WorldConfigError(name, f, v, "expected a finite number >= 0")
        if not math.isfinite(self.yaw_rate_bias_radps):
            raise WorldConfigError(name, "yaw_rate_bias_radps", self.yaw_rate_bias_radps, "expected finite")

    @classmethod
    def perfect(cls) -> OdometryConfig:
        """No noise, no drift: the odometry is the true pose and twist."""
        return cls(linear_noise_mps=0.0, yaw_rate_noise_radps=0.0, linear_scale_sigma=0.0,
                   yaw_scale_sigma=0.0, yaw_rate_bias_radps=0.0)

    @property
    def is_perfect(self) -> bool:
        """Whether the odometry equals the truth."""
        return (self.linear_noise_mps == 0.0 and self.yaw_rate_noise_radps == 0.0
                and self.linear_scale_sigma == 0.0 and self.yaw_scale_sigma == 0.0
                and self.yaw_rate_bias_radps == 0.0)


class OdometryModel:
    """Dead reckoning of the true body twist under :class:`OdometryConfig`.

    Args:
        config: Noise and drift.
        start: True pose at the start (the odometry frame coincides with the world there).
        rng: Random generator (scale errors are drawn here, noise at each update).
    """

    def __init__(self, config: OdometryConfig, start: Pose, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self.k_v = float(rng.normal(0.0, config.linear_scale_sigma)) if config.linear_scale_sigma else 0.0
        self.k_w = float(rng.normal(0.0, config.yaw_scale_sigma)) if config.yaw_scale_sigma else 0.0
        self._xy = np.array([start.x, start.y])
        self._yaw = start.yaw
        self._latest = Odometry(0.0, start, Twist())

    def update(self, stamp_s: float, true_pose: Pose, true_twist: Twist) -> Odometry:
        """Integrate one period of the true twist; returns the new odometry reading."""
        cfg = self.config
        if cfg.is_perfect:
            self._latest = Odometry(stamp_s, true_pose, true_twist)
            return self._latest
        nv = self.rng.normal(0.0, cfg.linear_noise_mps, 2) if cfg.linear_noise_mps else np.zeros(2)
        nw = float(self.rng.normal(0.0, cfg.yaw_rate_noise_radps)) if cfg.yaw_rate_noise_radps else 0.0
        vx = (1.0 + self.k_v) * true_twist.v_x + float(nv[0])
        vy = (1.0 + self.k_v) * true_twist.v_y + float(nv[1])
        wz = (1.0 + self.k_w) * true_twist.w_z + cfg.yaw_rate_bias_radps + nw
        dt = cfg.period_s
        self._yaw += wz * dt
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        self._xy = self._xy + dt * np.array([c * vx - s * vy, s * vx + c * vy])
        yaw = math.atan2(math.sin(self._yaw), math.cos(self._yaw))
        pose = Pose(float(self._xy[0]), float(self._xy[1]), true_pose.z, true_pose.roll, true_pose.pitch, yaw)
        self._latest = Odometry(stamp_s, pose, Twist(vx, vy, wz))
        return self._latest

    @property
    def latest(self) -> Odometry:
        """The latest reading."""
        return self._latest
