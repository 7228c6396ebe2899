"""Messages and protocols through which graspe talks to a robot.

graspe is robot-agnostic: the simulated base of the harness and the Spot SDK adapter both implement
:class:`BaseController`. Every message is a frozen dataclass; times are seconds on the robot's clock
(the clock that ``BaseController.now`` reads and that ``VelocityCommand.expires_at_s`` refers to).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from graspe.errors import InvalidCommandError, InvalidSensorDataError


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



# -- sensor messages ------------------------------------------------------------------------------
def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, slots=True)
class MountPose:
    """Pose of a sensor in the robot's footprint frame.

    The footprint frame lies on the ground below the body: x forward, y left, z up, z = 0 on the
    ground plane. Sensor frames share the axes convention: x is the camera's optical axis (forward)
    and the LiDAR's azimuth zero.

    Attributes:
        x, y, z: Position [m].
        roll, pitch, yaw: Intrinsic Z-Y-X angles [rad]; a positive pitch tilts the x axis down.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def rotation(self) -> np.ndarray:
        """The 3x3 rotation from the sensor frame to the footprint frame."""
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        return rz @ ry @ rx

    def translation(self) -> np.ndarray:
        """The sensor origin in the footprint frame [m]."""
        return np.array([self.x, self.y, self.z])


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """A pinhole camera model (pixels; u to the right, v down, optical axis through (cx, cy)).

    Attributes:
        width, height: Image size [px].
        fx, fy: Focal lengths [px].
        cx, cy: Principal point [px].
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_rad: float) -> CameraIntrinsics:
        """Square pixels, centred principal point, horizontal field of view ``hfov_rad``."""
        f = (width / 2.0) / math.tan(hfov_rad / 2.0)
        return cls(width, height, f, f, width / 2.0, height / 2.0)

    @property
    def vfov_rad(self) -> float:
        """Vertical field of view [rad]."""
        return 2.0 * math.atan((self.height / 2.0) / self.fy)


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One RGB image.

    Attributes:
        stamp_s: Capture time on the robot's clock [s].
        image: ``(height, width, 3)`` uint8 RGB, read-only.
        intrinsics: The pinhole model of the image.
        mount: Camera pose in the footprint frame (x along the optical axis).
    """

    stamp_s: float
    image: np.ndarray
    intrinsics: CameraIntrinsics
    mount: MountPose

    def __post_init__(self) -> None:
        img = self.image
        expected = (self.intrinsics.height, self.intrinsics.width, 3)
        if img.dtype != np.uint8 or img.shape != expected:
            raise InvalidSensorDataError(
                "CameraFrame.image", f"expected uint8 {expected} (got {img.dtype} {img.shape})"
            )
        object.__setattr__(self, "image", _readonly(img))


@dataclass(frozen=True, slots=True)
class LidarScan:
    """One revolution of a multi-ring LiDAR, organised by ring and azimuth (LOAM's order).

    Attributes:
        stamp_s: Time of the scan (end of the revolution) on the robot's clock [s].
        ranges_m: ``(rings, columns)`` float32 ranges [m]; NaN where a ray gave no return.
        elevation_rad: ``(rings,)`` elevation of each ring, ascending [rad].
        azimuth_rad: ``(columns,)`` azimuth of each column, counter-clockwise from x [rad].
        mount: LiDAR pose in the footprint frame.
    """

    stamp_s: float
    ranges_m: np.ndarray
    elevation_rad: np.ndarray
    azimuth_rad: np.ndarray
    mount: MountPose

    def __post_init__(self) -> None:
        r = np.asarray(self.ranges_m, dtype=np.float32)
        el = np.asarray(self.elevation_rad, dtype=np.float64)
        az = np.asarray(self.azimuth_rad, dtype=np.float64)
        if r.ndim != 2 or r.shape != (el.size, az.size):
            raise InvalidSensorDataError(
                "LidarScan.ranges_m",
                f"expected shape (rings, columns) = ({el.size}, {az.size}) (got {r.shape})",
            )
        object.__setattr__(self, "ranges_m", _readonly(r))
        object.__setattr__(self, "elevation_rad", _readonly(el))
        object.__setattr__(self, "azimuth_rad", _readonly(az))

    def azimuth_step(self) -> tuple[float, bool]:
        """``(step, circular)``: the median azimuth step between columns [rad], and whether the
        columns make a full revolution (so that neighbourhoods along a ring wrap around)."""
        d = np.abs(np.diff(self.azimuth_rad))
        step = float(np.median(d)) if d.size else 2 * math.pi
        return step, abs(step * self.azimuth_rad.size - 2 * math.pi) < step / 2

    def points_sensor(self) -> np.ndarray:
        """``(rings, columns, 3)`` float32 points in the sensor frame; NaN rows where no return."""
        ce, se = np.cos(self.elevation_rad)[:, None], np.sin(self.elevation_rad)[:, None]
        ca, sa = np.cos(self.azimuth_rad)[None, :], np.sin(self.azimuth_rad)[None, :]
        r = self.ranges_m.astype(np.float64)
        pts = np.stack([r * ce * ca, r * ce * sa, r * se * np.ones_like(ca)], axis=-1)
        return pts.astype(np.float32)

    def points_footprint(self) -> np.ndarray:
        """``(N, 3)`` float32 valid points in the footprint frame (ring-major order)."""
        pts = self.points_sensor().reshape(-1, 3).astype(np.float64)
        pts = pts[np.isfinite(pts).all(axis=1)]
        out = pts @ self.mount.rotation().T + self.mount.translation()
        return out.astype(np.float32)


@dataclass(frozen=True, slots=True)
class Observation:
    """Everything the planner sees at one cycle, O_t of the paper.

    A modality that did not arrive is ``None`` (an explicit input state, not an error).

    Attributes:
        stamp_s: Time the observation was assembled on the robot's clock [s].
        odometry: Latest odometry.
        camera: Latest camera frame, or ``None``.
        lidar: Latest LiDAR scan, or ``None``.
        velocity_history: ``(steps, 2)`` float32 past ``(v, w)`` [m/s, rad/s], oldest first
            (V_t: 50 steps).
    """

    stamp_s: float
    odometry: Odometry
    camera: CameraFrame | None
    lidar: LidarScan | None
    velocity_history: np.ndarray

    def __post_init__(self) -> None:
        vh = np.asarray(self.velocity_history, dtype=np.float32)
        if vh.ndim != 2 or vh.shape[1] != 2:
            raise InvalidSensorDataError(
                "Observation.velocity_history", f"expected shape (steps, 2) (got {vh.shape})"
            )
        object.__setattr__(self, "velocity_history", _readonly(vh))


@runtime_checkable
class SensorSource(Protocol):
    """What graspe needs of a robot's sensors: the latest observation."""

    def observe(self) -> Observation:
        """Assemble the latest camera frame, LiDAR scan, odometry and velocity history."""
        ...


# -- traversability prediction --------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Prediction:
    """Success probabilities of K candidate velocities for one observation.

    Attributes:
        e_hat: ``(K, T)`` float32 in [0, 1]: E_hat, the probability that the robot is still free of
            failure at each of the T extrapolation steps of each candidate.
        r_img: Camera reliability r_img in [0, 1] (0 when no image).
        r_point: Point cloud reliability r_point in [0, 1] (0 when no scan).
        timings_ms: Wall time of the stages (for example ``reliability``, ``encoders``, ``gnn``) [ms].
    """

    e_hat: np.ndarray
    r_img: float
    r_point: float
    timings_ms: dict[str, float]

    def __post_init__(self) -> None:
        e = np.asarray(self.e_hat, dtype=np.float32)
        if e.ndim != 2:
            raise InvalidSensorDataError("Prediction.e_hat", f"expected shape (K, T) (got {e.shape})")
        object.__setattr__(self, "e_hat", _readonly(e))


@runtime_checkable
class TraversabilityPredictor(Protocol):
    """Scores candidate velocities ``(v [m/s], w [rad/s])`` for one observation in one batch."""

    def predict(self, observation: Observation, candidates: np.ndarray) -> Prediction:
        """E_hat for ``candidates`` of shape ``(K, 2)``; image and point features computed once."""
        ...
