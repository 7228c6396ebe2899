"""From an :class:`~graspe.interfaces.Observation` to the model's inputs (training and online alike).

One function, :meth:`Preprocessor.prepare`, turns an observation into a
:class:`PreparedObservation`: the reliabilities r_img, r_point (from the raw image and the
organised scan), the image resized to the profile's size, N_p points of the front half-plane and
the velocity history. Training runs it over the rows of the data set
(:func:`~graspe.fusion.dataset.observation_from_record`), the predictor over each live
observation, so both see exactly the same inputs.

Point selection (P_t^lidar, Section IV-B2): the valid returns with x > 0 in the footprint frame
and, when the profile sets ``point_range_m``, within that horizontal distance of the robot, in
ring-major order (the paper says "front half-plane" only; a VLP-16 sees 100 m, but the
candidates reach 5 m, and without the crop the far returns take most of the N_p points and
stretch PointNet's input range twenty-fold); with more than N_p of them, N_p evenly spaced ones
(index ``floor(i n / N_p)``); with fewer, repeated cyclically (max pooling is indifferent to
duplicates); with none, zeros.
Deterministic, so an observation always gives the same input.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from graspe.fusion.profiles import ModelProfile
from graspe.fusion.reliability import (
    ImageReliabilityParams,
    PointReliabilityParams,
    image_reliability,
    point_reliability,
)
from graspe.interfaces import CameraFrame, LidarScan, Observation
from graspe.params import ReliabilityParams

__all__ = ["PreparedObservation", "Preprocessor", "front_points", "prepare_velocity", "sample_points"]


@dataclass(frozen=True)
class PreparedObservation:
    """The model's per-observation inputs.

    Attributes:
        image: ``(3, h, w)`` uint8 RGB at the profile's size (zeros when no image).
        points: ``(N_p, 3)`` float32 front half-plane points in the footprint frame [m] (zeros when none).
        velocity: ``(steps, 2)`` float32 velocity history V_t, oldest first.
        r_img: Image reliability (0 when no image).
        r_point: Point cloud reliability (0 when no scan).
        timings_ms: Wall time of ``reliability`` and ``preprocess`` [ms].
    """

    image: np.ndarray
    points: np.ndarray
    velocity: np.ndarray
    r_img: float
    r_point: float
    timings_ms: dict[str, float] = field(default_factory=dict)


def front_points(scan: LidarScan, max_range_m: float | None = None) -> np.ndarray:
    """``(n, 3)`` float32 valid returns with x > 0 in the footprint frame, ring-major order; with
    ``max_range_m``, only those within that horizontal distance of the footprint origin."""
    r = np.asarray(scan.ranges_m, np.float32)
    el = np.asarray(scan.elevation_rad, np.float32)
    az = np.asarray(scan.azimuth_rad, np.float32)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r > 0)
    rr = r[ok]
    rows, cols = np.nonzero(ok)
    cos_e, sin_e = np.cos(el)[rows], np.sin(el)[rows]
    cos_a, sin_a = np.cos(az)[cols], np.sin(az)[cols]  # per column, then gathered: the same values
    pts = np.stack([rr * cos_e * cos_a, rr * cos_e * sin_a, rr * sin_e], axis=1)
    rot = scan.mount.rotation().astype(np.float32)
    pts = pts @ rot.T + scan.mount.translation().astype(np.float32)
    keep = pts[:, 0] > 0
    if max_range_m is not None:
        keep &= pts[:, 0] ** 2 + pts[:, 1] ** 2 <= np.float32(max_range_m) ** 2
    return np.ascontiguousarray(pts[keep], dtype=np.float32)


def sample_points(points: np.ndarray, n_p: int) -> np.ndarray:
    """Exactly ``n_p`` rows of ``points`` (n, 3), deterministically (see the module docstring)."""
    n = points.shape[0]
    if n == 0:
        return np.zeros((n_p, 3), np.float32)
    idx = (np.arange(n_p, dtype=np.int64) * n) // n_p if n >= n_p else np.arange(n_p) % n
    return np.ascontiguousarray(points[idx], dtype=np.float32)


def prepare_velocity(history: np.ndarray, steps: int = 50) -> np.ndarray:
    """The last ``steps`` rows of ``history`` (n, 2); a shorter history is padded at the front with
    its oldest entry (zeros when empty)."""
    h = np.asarray(history, np.float32).reshape(-1, 2)
    if h.shape[0] >= steps:
        return np.array(h[-steps:], dtype=np.float32)  # a copy: the observation's array is read-only
    fill = h[:1] if h.shape[0] else np.zeros((1, 2), np.float32)
    return np.concatenate([np.repeat(fill, steps - h.shape[0], axis=0), h]).astype(np.float32)


def _prepare_image(frame: CameraFrame | None, w: int, h: int) -> np.ndarray:
    if frame is None:
        return np.zeros((3, h, w), np.uint8)
    img = frame.image
    if img.shape[:2] != (h, w):
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img.transpose(2, 0, 1))


class Preprocessor:
    """Turns observations into :class:`PreparedObservation` for one model profile.

    Args:
        image_w, image_h: Image size of the model [px].
        n_p: N_p, points per cloud.
        history_steps: Steps of V_t (50).
        point_range_m: Horizontal range of the points kept [m] (``None``: the whole half-plane).
        reliability: alpha, beta, C thresholds (the paper's table by default).
        image_norm, point_norm: Reliability normalisations (see :mod:`graspe.fusion.reliability`).
    """

    def __init__(
        self,
        image_w: int,
        image_h: int,
        n_p: int,
        history_steps: int = 50,
        reliability: ReliabilityParams | None = None,
        image_norm: ImageReliabilityParams | None = None,
        point_norm: PointReliabilityParams | None = None,
        point_range_m: float | None = None,
    ) -> None:
        if point_range_m is not None and not point_range_m > 0:
            raise ValueError(f"Preprocessor: point_range_m must be positive (got {point_range_m})")
        self.image_w, self.image_h, self.n_p, self.history_steps = image_w, image_h, n_p, history_steps
        self.point_range_m = point_range_m
        self.reliability = reliability or ReliabilityParams()
        self.image_norm = image_norm or ImageReliabilityParams()
        self.point_norm = point_norm or PointReliabilityParams()

    @classmethod
    def for_profile(
        cls,
        profile: ModelProfile,
        history_steps: int = 50,
        reliability: ReliabilityParams | None = None,
        image_norm: ImageReliabilityParams | None = None,
        point_norm: PointReliabilityParams | None = None,
    ) -> Preprocessor:
        """The preprocessing of a model profile (image size, N_p, point range): the one place that
        training and the online predictor build it from, so both see the same inputs."""
        return cls(profile.image_w, profile.image_h, profile.n_p, history_steps, reliability, image_norm,
                   point_norm, profile.point_range_m)

    def reliabilities(self, observation: Observation) -> tuple[float, float]:
        """``(r_img, r_point)`` of an observation (0 for a modality that did not arrive)."""
        cam, scan = observation.camera, observation.lidar
        r_img = 0.0 if cam is None else image_reliability(cam.image, self.reliability, self.image_norm).r_img
        r_point = 0.0 if scan is None else point_reliability(scan, self.reliability, self.point_norm).r_point
        return float(r_img), float(r_point)

    def image_input(self, observation: Observation) -> np.ndarray:
        """``(3, h, w)`` uint8 image at the profile's size (zeros when no image)."""
        return _prepare_image(observation.camera, self.image_w, self.image_h)

    def point_input(self, observation: Observation) -> np.ndarray:
        """``(N_p, 3)`` float32 points of the front half-plane (zeros when no scan)."""
        scan = observation.lidar
        if scan is None:
            return np.zeros((self.n_p, 3), np.float32)
        return sample_points(front_points(scan, self.point_range_m), self.n_p)

    def velocity_input(self, observation: Observation) -> np.ndarray:
        """``(steps, 2)`` float32 velocity history V_t."""
        return prepare_velocity(observation.velocity_history, self.history_steps)

    def inputs(self, observation: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(image, points, velocity)``, the encoders' inputs (see :class:`PreparedObservation`)."""
        return self.image_input(observation), self.point_input(observation), self.velocity_input(observation)

    def prepare(self, observation: Observation) -> PreparedObservation:
        """Reliabilities and model inputs of one observation."""
        t0 = time.perf_counter()
        r_img, r_point = self.reliabilities(observation)
        t1 = time.perf_counter()
        image, points, velocity = self.inputs(observation)
        t2 = time.perf_counter()
        return PreparedObservation(
            image,
            points,
            velocity,
            r_img,
            r_point,
            {"reliability": (t1 - t0) * 1e3, "preprocess": (t2 - t1) * 1e3},
        )
