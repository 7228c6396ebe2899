"""Small implementations of graspe's protocols for the planner tests.

``ray_cast_scan`` casts a VLP-16-like ring pattern against analytic geometry (ground plane, vertical
cylinders, axis-aligned boxes, and boxes of scattering "grass" in which each ray returns at a random
depth), so the planner sees a real organised scan with ground returns.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from graspe.interfaces import (
    BaseController,
    LidarScan,
    MountPose,
    Observation,
    Odometry,
    Pose,
    Prediction,
    Twist,
)

VLP16_ELEVATIONS_RAD = np.deg2rad(np.arange(-15.0, 16.0, 2.0))
LIDAR_MOUNT = MountPose(x=-0.2, z=0.7)


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the ground (a trunk or a post), footprint frame [m]."""

    x: float
    y: float
    radius: float
    height: float


@dataclass(frozen=True)
class Box:
    """An axis-aligned box, footprint frame [m]."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


def ray_cast_scan(
    shapes: Sequence[Cylinder | Box] = (),
    *,
    stamp_s: float = 0.0,
    columns: int = 720,
    max_range_m: float = 30.0,
    ground: bool = True,
    grass: Sequence[Box] = (),
    free_path_m: float = 0.5,
    seed: int = 0,
    body_shadow_deg: float | None = None,
) -> LidarScan:
    """An organised scan of ``shapes`` (and the ground plane) from :data:`LIDAR_MOUNT`.

    A ray that enters a ``grass`` box returns after an exponential free path of mean ``free_path_m``
    inside it (seeded), or passes it to what lies behind. With ``body_shadow_deg``, the rays under
    that elevation in the front half give no return, as the body ahead of a LiDAR on Spot's back
    hides them.
    """
    el = VLP16_ELEVATIONS_RAD
    az = np.linspace(-math.pi, math.pi, columns, endpoint=False)
    d = np.stack(
        [np.cos(el)[:, None] * np.cos(az)[None, :], np.cos(el)[:, None] * np.sin(az)[None, :],
         np.sin(el)[:, None] * np.ones_like(az)[None, :]], axis=-1,
    ).reshape(-1, 3)
    o = LIDAR_MOUNT.translation()
    best = np.full(d.shape[0], np.inf)
    if ground:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[2] / d[:, 2]
        best = np.where((d[:, 2] < 0) & (t > 0), np.minimum(best, t), best)
    for shape in shapes:
        if isinstance(shape, Cylinder):
            ox, oy = o[0] - shape.x, o[1] - shape.y
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = 2 * (ox * d[:, 0] + oy * d[:, 1])
            cc = ox * ox + oy * oy - shape.radius ** 2
            disc = b * b - 4 * a * cc
            with np.errstate(invalid="ignore", divide="ignore"):
                t = (-b - np.sqrt(disc)) / (2 * a)
            z = o[2] + t * d[:, 2]
            ok = (disc >= 0) & (t > 0) & (z >= 0) & (z <= shape.height)
            best = np.where(ok, np.minimum(best, t), best)
        else:
            tmin, tmax = _slab(o, d, shape)
            ok = (tmax >= tmin) & (tmin > 0)
            best = np.where(ok, np.minimum(best, tmin), best)
    rng = np.random.default_rng(seed)
    for patch in grass:
        tmin, tmax = _slab(o, d, patch)
        tmin = np.maximum(tmin, 0.0)
        t = tmin + rng.exponential(free_path_m, d.shape[0])
        best = np.where((tmax >= tmin) & (t <= tmax), np.minimum(best, t), best)
    ranges = np.where(best <= max_range_m, best, np.nan).reshape(el.size, az.size)
    if body_shadow_deg is not None:
        ranges[np.ix_(el < math.radians(body_shadow_deg), np.abs(az) < math.pi / 2)] = np.nan
    return LidarScan(stamp_s, ranges.astype(np.float32), el, az, LIDAR_MOUNT)


def _slab(o: np.ndarray, d: np.ndarray, box: Box) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit distances of the rays ``o + t d`` through an axis-aligned box."""
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    return np.nanmax(np.minimum(t1, t2), axis=1), np.nanmin(np.maximum(t1, t2), axis=1)


def posts_scan(posts_world: Sequence[Cylinder], odom: Odometry) -> LidarScan:
    """A scan of vertical posts given in the odometry frame, from the robot's odometry pose."""
    x, y, yaw = odom.pose.x, odom.pose.y, odom.pose.yaw
    c, s = math.cos(yaw), math.sin(yaw)
    local = [
        Cylinder(c * (p.x - x) + s * (p.y - y), -s * (p.x - x) + c * (p.y - y), p.radius, p.height)
        for p in posts_world
    ]
    return ray_cast_scan(local, stamp_s=odom.stamp_s, columns=360)


def empty_scan(stamp_s: float = 0.0, columns: int = 360) -> LidarScan:
    """A scan with no return at all (open sky, no ground in range)."""
    el = VLP16_ELEVATIONS_RAD
    az = np.linspace(-math.pi, math.pi, columns, endpoint=False)
    return LidarScan(stamp_s, np.full((el.size, az.size), np.nan, np.float32), el, az, LIDAR_MOUNT)


def observation(
    *,
    v: float = 0.0,
    w: float = 0.0,
    pose: Pose | None = None,
    lidar: LidarScan | None = None,
    stamp_s: float = 0.0,
    history: np.ndarray | None = None,
) -> Observation:
    """An observation at ``stamp_s`` with the given twist, pose and scan (no camera)."""
    odom = Odometry(stamp_s, pose if pose is not None else Pose(), Twist(v, 0.0, w))
    vh = history if history is not None else np.zeros((50, 2), np.float32)
    return Observation(stamp_s, odom, None, lidar, vh)


class FakePredictor:
    """A TraversabilityPredictor whose E_hat is a function of each candidate alone.

    Args:
        e_fn: Maps ``(K, 2)`` candidates to ``(K, T)`` E_hat.
        r_img, r_point: The reliabilities it reports (``r_point`` is 0 without a scan, as the contract
            says).
    """

    def __init__(
        self, e_fn: Callable[[np.ndarray], np.ndarray], r_img: float = 0.8, r_point: float = 0.8
    ) -> None:
        self.e_fn = e_fn
        self.r_img = r_img
        self.r_point = r_point
        self.calls: list[tuple[Observation, np.ndarray]] = []

    def predict(self, observation: Observation, candidates: np.ndarray) -> Prediction:
        self.calls.append((observation, np.array(candidates)))
        r_point = self.r_point if observation.lidar is not None else 0.0
        r_img = self.r_img if observation.camera is not None else 0.0
        return Prediction(self.e_fn(np.asarray(candidates)), r_img, r_point, {"gnn": 0.1})


def constant_e(value: float, horizon: int = 10) -> Callable[[np.ndarray], np.ndarray]:
    """An E_hat function giving every candidate ``value`` at every step."""
    return lambda c: np.full((c.shape[0], horizon), value, np.float32)


class OdometrySensors:
    """A SensorSource built from a base's odometry and a scan factory (no camera).

    Args:
        base: The base whose odometry and clock it reads.
        scan: Called with the odometry to make each cycle's scan (``None``: no LiDAR).
    """

    def __init__(self, base: BaseController, scan: Callable[[Odometry], LidarScan] | None = None) -> None:
        self.base = base
        self.scan = scan
        self.history: deque[tuple[float, float]] = deque([(0.0, 0.0)] * 50, maxlen=50)

    def observe(self) -> Observation:
        odom = self.base.odometry()
        self.history.append((odom.twist.v_x, odom.twist.w_z))
        lidar = self.scan(odom) if self.scan is not None else None
        return Observation(odom.stamp_s, odom, None, lidar, np.array(self.history, np.float32))
