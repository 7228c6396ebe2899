"""Sensor reliability r_img and r_point (Section IV-C, Eq. 1-6).

Both are classical, per-observation measures in [0, 1] that the reliability-aware graph (Eq. 7, 8)
uses to weaken the edges of an unreliable modality, and that the planner compares with r_th.

Decisions where the paper is ambiguous (DESIGN.md items 1-3):

1. **Brightness** (Eq. 1). ``RMS(hist(I_gray))`` read literally is the RMS of the bin counts, which
   does not measure brightness (a uniform black image scores highest). We take the RMS of the grey
   level distribution that the histogram describes, normalised to [0, 1]:
   ``b = sqrt(sum_k hist_k (k / 255)^2 / sum_k hist_k)``, and saturate it at a well-lit reference:
   ``r_bright = min(1, b / b_ref) * (1 - f_sat)``, where ``f_sat`` is the fraction of clipped
   (saturated) pixels, which carry no information. A black or a blown-out image gives 0.
2. **Corners** (Eq. 2). ``n_c / (w h)`` is far below 1 for any real image (a few thousandths); the
   text calls an image feature rich when n_c exceeds a threshold. We keep the corner density and
   saturate it smoothly at a reference density: ``r_corners = 1 - exp(-n_c / (w h) / rho_ref)``
   (0.63 at the reference, 0.95 at three times it; strictly increasing, so any loss of corners to
   blur, darkness or occlusion lowers it). FAST corners (OpenCV, 9-16 segment test, non-maximum
   suppression) on the grey image.
3. **Smoothness** (Eq. 3). ``c_l = ||sum_k (X_l - X_k)|| / (||X_l|| |M|)`` scales with the angular
   spacing of the scan (about 0.0035 rad for a VLP-16), so almost every point falls below
   C_min = 0.35. We replace the normaliser ``||X_l|| |M|`` (which is |M| times the range) by the sum
   of the neighbour distances ``sum_k ||X_l - X_k||``. By the triangle inequality the result lies in
   [0, 1] and is scale free: 0 on a straight, evenly sampled ring segment (a plane cut by the ring),
   ``cos(theta / 2)`` at the apex of a corner of opening angle theta, 1 for a one-sided
   neighbourhood. C_min = 0.35 then means openings above ~139 deg are planar, C_max = 0.65 openings
   below ~99 deg are edges. Neighbourhoods are taken along each ring of the organised scan, S = 5
   points on each side (LOAM's |M| = 10), spaced 0.6 deg apart (every third column of a VLP-16):
   at the scan's own 0.2 deg a range noise of 2-3 cm at 2-3 m, where neighbours lie a centimetre
   apart, would dominate c_l and turn the ground into spurious edges. An edge point must have
   planar points at both ends of its window (a corner between two surfaces, LOAM's sharp
   points), so a lone noisy point is no edge. As in LOAM, a point is rejected as a feature when its
   neighbourhood is unreliable: a missing return, or a range step between consecutive points larger
   than a surface at ``max_incidence_deg`` to the beam would produce (an occlusion boundary, or the
   scattering of tall grass). Scattered returns therefore count as neither edge nor plane and lower
   r_point.

   r_edge and r_planar are fractions of the points of P_t^lidar (Eq. 5), the front half-plane
   (x > 0 in the footprint frame) that the point encoder sees. Read literally r_edge + r_planar <= 1
   and r_point <= max(beta_e, beta_p) = 0.55, which would put r_th = 0.4 at the level of a perfect
   open field; as for corners we saturate each fraction at a reference (``planar_ref``,
   ``edge_ref``) so that a structured scene reaches 1. Setting both references to 1 gives Eq. 5
   exactly. The references are calibrated on the collected simulator data (train-v1): the median
   clear scene then scores about 0.5 and the median grass scene about 0.3, either side of r_th.

Everything is vectorised numpy; r_point of a full 16 x 1800 scan takes 2-3 ms on one core.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from graspe.errors import InvalidSensorDataError
from graspe.interfaces import LidarScan, MountPose, Observation
from graspe.params import ReliabilityParams
from graspe.validation import require_positive, require_positive_int, require_range

__all__ = [
    "ImageReliability",
    "ImageReliabilityParams",
    "PointReliability",
    "PointReliabilityParams",
    "covering_arc",
    "feature_masks",
    "image_reliability",
    "observation_reliability",
    "point_reliability",
    "ring_smoothness",
]


@dataclass(frozen=True)
class ImageReliabilityParams:
    """Normalisation of r_bright and r_corners (decisions 1-2 of the module docstring).

    Attributes:
        bright_ref: Normalised RMS grey level at and above which an image counts as fully lit (0.35).
        saturation_level: Grey level [0-255] at and above which a pixel counts as clipped (250).
        corner_density_ref: FAST corners per pixel at which r_corners reaches 1 - 1/e (0.002,
            about 150 corners at 320 x 240).
        fast_threshold: FAST intensity threshold [grey levels] (20).
    """

    bright_ref: float = 0.35
    saturation_level: int = 250
    corner_density_ref: float = 0.002
    fast_threshold: int = 20

    def __post_init__(self) -> None:
        name = type(self).__name__
        require_range(name, "bright_ref", self.bright_ref, 1e-6, 1.0)
        require_range(name, "saturation_level", self.saturation_level, 1, 255)
        require_positive(name, "corner_density_ref", self.corner_density_ref)
        require_positive_int(name, "fast_threshold", self.fast_threshold)


@dataclass(frozen=True)
class PointReliabilityParams:
    """Smoothness neighbourhoods and the normalisation of r_edge, r_planar (decision 3).

    Attributes:
        neighbours: S, points on each side of X_l along its ring (5; |M| = 2 S = 10 as in LOAM).
        neighbour_spacing_deg: Azimuth between consecutive neighbours [deg] (0.6: every third
            column of a 0.2 deg VLP-16 scan). Wider than the scan's own spacing so that a range
            noise of a few centimetres at 2-3 m does not dominate the smoothness.
        max_incidence_deg: Steepest surface, to the beam, accepted as a feature neighbourhood [deg]
            (80): a range step above ``tan(max_incidence) * d_azimuth * range`` between consecutive
            points of the window rejects the point.
        planar_ref: Fraction of planar points at which r_planar saturates (0.3: on the collected
            simulator data set the median planar fraction is 0.33 in clear scenes, 0.19-0.20 in
            grass and under hanging leaves).
        edge_ref: Fraction of edge points at which r_edge saturates (0.01).
    """

    neighbours: int = 5
    neighbour_spacing_deg: float = 0.6
    max_incidence_deg: float = 80.0
    planar_ref: float = 0.3
    edge_ref: float = 0.01

    def __post_init__(self) -> None:
        name = type(self).__name__
        require_positive_int(name, "neighbours", self.neighbours)
        require_positive(name, "neighbour_spacing_deg", self.neighbour_spacing_deg)
        require_range(name, "max_incidence_deg", self.max_incidence_deg, 0.0, 89.9)
        require_range(name, "planar_ref", self.planar_ref, 1e-6, 1.0)
        require_range(name, "edge_ref", self.edge_ref, 1e-6, 1.0)


@dataclass(frozen=True)
class ImageReliability:
    """r_img and its terms (Eq. 1, 2)."""

    r_img: float
    r_bright: float
    r_corners: float
    n_corners: int


@dataclass(frozen=True)
class PointReliability:
    """r_point and its terms (Eq. 4-6); counts are over the front half-plane points."""

    r_point: float
    r_edge: float
    r_planar: float
    n_points: int
    n_edge: int
    n_planar: int


_FAST_CACHE: dict[int, cv2.FastFeatureDetector] = {}


def _fast(threshold: int) -> cv2.FastFeatureDetector:
    det = _FAST_CACHE.get(threshold)
    if det is None:
        det = cv2.FastFeatureDetector_create(  # type: ignore[attr-defined]
            threshold=threshold, nonmaxSuppression=True, type=cv2.FAST_FEATURE_DETECTOR_TYPE_9_16
        )
        _FAST_CACHE[threshold] = det
    return det


def image_reliability(
    image: np.ndarray, params: ReliabilityParams | None = None, norm: ImageReliabilityParams | None = None
) -> ImageReliability:
    """r_img = alpha_b r_bright + alpha_c r_corners (Eq. 1, 2) of an RGB image.

    Args:
        image: ``(H, W, 3)`` uint8 RGB.
        params: alpha_b, alpha_c (the paper's table by default).
        norm: Brightness and corner normalisation (decisions 1-2).

    Raises:
        InvalidSensorDataError: If ``image`` is not a uint8 ``(H, W, 3)`` array.
    """
    params = params or ReliabilityParams()
    norm = norm or ImageReliabilityParams()
    if (
        not isinstance(image, np.ndarray)
        or image.dtype != np.uint8
        or image.ndim != 3
        or image.shape[2] != 3
        or min(image.shape[:2]) < 7
    ):
        got = f"{image.dtype} {image.shape}" if isinstance(image, np.ndarray) else type(image).__name__
        raise InvalidSensorDataError(
            "image",
            f"expected a uint8 RGB image of shape (H, W, 3), e.g. (240, 320, 3), with H, W >= 7 (got {got})",
        )
    gray = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    hist = np.bincount(gray.ravel(), minlength=256).astype(np.float64)
    levels = np.arange(256) / 255.0
    rms = math.sqrt(float(hist @ (levels * levels)) / float(hist.sum()))
    f_sat = float(hist[norm.saturation_level :].sum() / hist.sum())
    r_bright = min(1.0, rms / norm.bright_ref) * (1.0 - f_sat)
    n_c = len(_fast(norm.fast_threshold).detect(gray))
    h, w = gray.shape
    r_corners = 1.0 - math.exp(-n_c / (w * h) / norm.corner_density_ref)
    r_img = float(np.clip(params.alpha_b * r_bright + params.alpha_c * r_corners, 0.0, 1.0))
    return ImageReliability(r_img, float(r_bright), float(r_corners), int(n_c))


def _ring_pad(a: np.ndarray, pad: int, circular: bool) -> np.ndarray:
    """Pad axis 1 by ``pad`` on both sides: wrap around when the rings are full circles, else NaN."""
    cols = a.shape[1]
    if circular:
        return a[:, np.arange(-pad, cols + pad) % cols]
    fill = np.full((a.shape[0], pad, *a.shape[2:]), np.nan if a.dtype.kind == "f" else 0, a.dtype)
    return np.concatenate([fill, a, fill], axis=1)


def neighbour_stride(d_azimuth_rad: float, norm: PointReliabilityParams | None = None) -> int:
    """Columns between consecutive neighbours: the spacing closest to ``neighbour_spacing_deg``."""
    norm = norm or PointReliabilityParams()
    return max(1, round(math.radians(norm.neighbour_spacing_deg) / d_azimuth_rad))


def ring_smoothness(
    points: np.ndarray,
    ranges: np.ndarray,
    d_azimuth_rad: float,
    circular: bool,
    norm: PointReliabilityParams | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised smoothness c_l (Eq. 3, decision 3) of every point of an organised scan.

    ``c_l = ||sum_k (X_l - X_k)|| / sum_k ||X_l - X_k||`` over the S neighbours on each side along
    the ring, taken every ``q`` columns (:func:`neighbour_stride`).

    Args:
        points: ``(R, C, 3)`` points in the sensor frame [m] (NaN where no return).
        ranges: ``(R, C)`` ranges [m] (NaN where no return).
        d_azimuth_rad: Azimuth step between consecutive columns [rad].
        circular: Whether each ring is a full revolution (neighbourhoods wrap around).
        norm: Neighbourhood size S, spacing and the incidence limit.

    Returns:
        ``(c, ok)``: ``(R, C)`` float32 smoothness in [0, 1] (NaN where undefined), and a bool mask
        of the points whose neighbourhood is complete and free of depth discontinuities (only
        those can be features).
    """
    norm = norm or PointReliabilityParams()
    s, q = norm.neighbours, neighbour_stride(d_azimuth_rad, norm)
    rows, cols = ranges.shape
    pad = s * q
    xyz = np.ascontiguousarray(np.moveaxis(np.asarray(points, np.float32), -1, 0))  # (3, R, C)
    xyz_p = _ring_pad(xyz.reshape(3 * rows, cols), pad, circular).reshape(3, rows, cols + 2 * pad)
    r_p = _ring_pad(np.asarray(ranges, np.float32), pad, circular)
    steps = np.abs(r_p[:, q:] - r_p[:, :-q])  # range step between columns j and j + q (padded)
    sum_nb = np.zeros_like(xyz)
    sum_dist = np.zeros((rows, cols), np.float32)
    max_step = np.zeros((rows, cols), np.float32)
    diff = np.empty_like(xyz)
    dist = np.empty((rows, cols), np.float32)
    for o in range(-s, s + 1):
        lo = pad + o * q
        if o != 0:
            nb = xyz_p[:, :, lo : lo + cols]
            sum_nb += nb
            np.subtract(xyz, nb, out=diff)
            np.multiply(diff, diff, out=diff)
            np.sum(diff, axis=0, out=dist)
            np.sqrt(dist, out=dist)
            sum_dist += dist
        if o < s:  # range steps between consecutive window points o and o + 1
            np.maximum(max_step, steps[:, lo : lo + cols], out=max_step)
    np.multiply(xyz, np.float32(2 * s), out=diff)
    diff -= sum_nb  # sum_k (X_l - X_k)
    np.multiply(diff, diff, out=diff)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.sqrt(diff.sum(axis=0)) / sum_dist
        limit = np.float32(math.tan(math.radians(norm.max_incidence_deg)) * d_azimuth_rad * q) * ranges
        ok = np.isfinite(c) & (sum_dist > 0) & (max_step <= limit)
    # NaN anywhere in the window makes sum_dist and max_step NaN, so ``ok`` is False there.
    return np.where(ok, c, np.float32(np.nan)).astype(np.float32, copy=False), ok


def covering_arc(need: np.ndarray) -> tuple[int, int] | None:
    """``(start, length)`` of the shortest circular run of columns that holds every True of ``need``.

    ``need`` is ``(C,)`` bool over the columns of a full ring; ``None`` when it has no True. The
    run starts at ``start`` and wraps around past column ``C - 1``.
    """
    idx = np.flatnonzero(need)
    if idx.size == 0:
        return None
    cols = need.size
    gaps = np.diff(np.append(idx, idx[0] + cols))  # from each needed column to the next, circularly
    k = int(np.argmax(gaps))
    return int(idx[(k + 1) % idx.size]), int(cols - gaps[k] + 1)


def _masks_on_columns(
    points: np.ndarray,
    ranges: np.ndarray,
    step: float,
    circular: bool,
    params: ReliabilityParams,
    norm: PointReliabilityParams,
) -> tuple[np.ndarray, np.ndarray]:
    """``(edge, planar)`` of an organised (part of a) scan; see :func:`feature_masks`."""
    c, ok = ring_smoothness(points, ranges, step, circular, norm)
    with np.errstate(invalid="ignore"):
        planar = ok & (c <= params.c_min)
        edge = ok & (c >= params.c_max)
    reach = norm.neighbours * neighbour_stride(step, norm)
    padded = _ring_pad(planar.astype(np.uint8), reach, circular)
    cols = planar.shape[1]
    ends = (padded[:, :cols] == 1) & (padded[:, 2 * reach : 2 * reach + cols] == 1)
    return edge & ends, planar


def feature_masks(
    scan: LidarScan,
    params: ReliabilityParams | None = None,
    norm: PointReliabilityParams | None = None,
    front_only: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(valid, edge, planar)`` ``(R, C)`` bool masks of an organised scan (Eq. 4 sets).

    ``valid``: a return (finite, positive range), in the front half-plane of the footprint when
    ``front_only``. ``planar``: S_planar, ``c_l <= C_min``. ``edge``: S_edge, ``c_l >= C_max`` with
    planar points at both ends of the window (a corner between two surfaces; a lone noisy point
    is no edge). The smoothness always uses whole rings.

    With ``front_only`` on a full revolution, edge and planar points are only looked for in the
    arc of columns that holds the valid points (with the margin that their windows and the
    end test reach): the same masks on every valid point, for about half the work; outside that
    arc both masks are False.
    """
    params = params or ReliabilityParams()
    norm = norm or PointReliabilityParams()
    ranges = np.asarray(scan.ranges_m, np.float32)
    ranges = np.where(np.isfinite(ranges) & (ranges > 0), ranges, np.float32(np.nan))
    el = np.asarray(scan.elevation_rad, np.float32)
    az = np.asarray(scan.azimuth_rad, np.float32)
    ce, se = np.cos(el)[:, None], np.sin(el)[:, None]
    ca, sa = np.cos(az)[None, :], np.sin(az)[None, :]
    points = np.stack([ranges * ce * ca, ranges * ce * sa, ranges * se * np.ones_like(ca)], axis=-1)
    valid = np.isfinite(ranges)
    if front_only:
        valid &= front_mask(points, scan.mount)
    step, circular = scan.azimuth_step()
    cols = ranges.shape[1]
    arc = covering_arc(np.asarray(valid.any(axis=0))) if front_only and circular else None
    margin = 2 * norm.neighbours * neighbour_stride(step, norm)  # a window, then the end test
    if arc is None or arc[1] + 2 * margin >= cols:
        edge, planar = _masks_on_columns(points, ranges, step, circular, params, norm)
        return valid, edge, planar
    sel = (arc[0] - margin + np.arange(arc[1] + 2 * margin)) % cols
    edge_arc, planar_arc = _masks_on_columns(points[:, sel], ranges[:, sel], step, False, params, norm)
    inner = sel[margin:-margin]  # the arc itself, where the results equal the whole ring's
    edge = np.zeros_like(valid)
    planar = np.zeros_like(valid)
    edge[:, inner] = edge_arc[:, margin:-margin]
    planar[:, inner] = planar_arc[:, margin:-margin]
    return valid, edge, planar


def point_reliability(
    scan: LidarScan,
    params: ReliabilityParams | None = None,
    norm: PointReliabilityParams | None = None,
    front_only: bool = True,
) -> PointReliability:
    """r_point = beta_e r_edge + beta_p r_planar (Eq. 3-6) of an organised scan.

    Args:
        scan: The organised scan; NaN, infinite and non-positive ranges are no returns.
        params: C_min, C_max, beta_e, beta_p (the paper's table by default).
        norm: Neighbourhood and saturation settings (decision 3).
        front_only: Count the points of the front half-plane only (x > 0 in the footprint frame),
            P_t^lidar as the point encoder sees it; the smoothness still uses whole rings.

    Returns:
        r_point and its terms; all zero when no valid point remains.
    """
    params = params or ReliabilityParams()
    norm = norm or PointReliabilityParams()
    valid, edge, planar = feature_masks(scan, params, norm, front_only)
    n = int(valid.sum())
    if n == 0:
        return PointReliability(0.0, 0.0, 0.0, 0, 0, 0)
    n_edge = int((edge & valid).sum())
    n_planar = int((planar & valid).sum())
    r_edge = min(1.0, n_edge / n / norm.edge_ref)
    r_planar = min(1.0, n_planar / n / norm.planar_ref)
    r_point = float(np.clip(params.beta_e * r_edge + params.beta_p * r_planar, 0.0, 1.0))
    return PointReliability(r_point, r_edge, r_planar, n, n_edge, n_planar)


def observation_reliability(
    observation: Observation,
    params: ReliabilityParams | None = None,
    image_norm: ImageReliabilityParams | None = None,
    point_norm: PointReliabilityParams | None = None,
) -> tuple[float, float]:
    """``(r_img, r_point)`` of an observation; a modality that did not arrive has reliability 0."""
    r_img = (
        0.0
        if observation.camera is None
        else image_reliability(observation.camera.image, params, image_norm).r_img
    )
    r_point = (
        0.0 if observation.lidar is None else point_reliability(observation.lidar, params, point_norm).r_point
    )
    return r_img, r_point


def front_mask(points: np.ndarray, mount: MountPose) -> np.ndarray:
    """Bool mask of sensor-frame ``points`` (..., 3) in the front half-plane, x > 0 in the footprint frame."""
    rot, t = mount.rotation().astype(np.float32), mount.translation().astype(np.float32)
    with np.errstate(invalid="ignore"):
        return np.asarray((points @ rot[0] + t[0]) > 0)
