"""The trajectory image I_t^traj of a candidate velocity (Section IV-A).

A candidate ``(v, w)`` is extrapolated for T steps of ``step_dt_s`` along a unicycle arc from the
footprint origin; the band of the footprint's width swept along the arc, on the ground plane
z = 0, is projected by a ground-plane homography ("projected to a blank image using homography
projection") and rasterised as a binary image at the model's image size. Lines map to lines, so
the band polygon maps to a polygon. Three views (:class:`TrajectoryImageParams`):

- ``camera`` (default): through the camera intrinsics and mount, the band where the robot would
  drive in the RGB image; the part behind the camera is clipped at a near plane.
- ``bev``: a top-down view of the ground ahead of the robot, in which every candidate within
  reach is visible (the camera view misses the ground the camera does not see: with the camera
  tilted 0.1 rad down, the nearest visible ground lies 1.3 m ahead, and most slow or turning
  candidates draw an empty image).
- ``bev-lidar`` (not in the paper): the ``bev`` band, with the pixels of the band under a LiDAR
  return between ``mark_min_height_m`` and ``mark_max_height_m`` set to 2 instead of 1. The
  paper's I_traj knows nothing of the scene, so whether a band crosses what the scan shows must be
  learnt through the graph from PointNet's 40 global features; measured on the collected data,
  the shipped models ranked the candidates of one observation no better than "slower is safer",
  and worse than the planner's plain LiDAR collision check (``graspe evaluate
  --lidar-reference``). Here the crossing is in TrajNet's input, and the graph is left to weigh
  it against the camera (a return may be pliable grass).

For a turn tighter than half the footprint width (``|v / w| < width / 2``) the inner edge of the
band would cross the centre of rotation; it is clamped to the centre, so the band becomes the
sector the footprint sweeps. A candidate that does not move (``v = 0``) gives an empty image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from graspe.errors import ParameterError
from graspe.interfaces import CameraIntrinsics, MountPose
from graspe.validation import require_positive, require_positive_int

__all__ = ["VIEWS", "TrajectoryImageParams", "TrajectoryRasteriser", "extrapolate_arc"]


VIEWS = ("camera", "bev", "bev-lidar")


@dataclass(frozen=True)
class TrajectoryImageParams:
    """Geometry of the trajectory band and of the view it is drawn in.

    Attributes:
        footprint_width_m: Width of the band, the robot's footprint [m] (0.5: Spot's body width).
        samples_per_step: Arc samples per extrapolation step (4).
        near_m: Depth in front of the camera at which the band is clipped [m] (0.05).
        view: ``camera``: the ground-plane homography of the camera (its intrinsics and mount),
            so the band lies where the robot would drive in the RGB image; ``bev``: a top-down
            homography of the ground ahead (``bev_forward_m`` ahead, ``bev_back_m`` behind,
            ``bev_half_width_m`` to each side), in which every candidate's band is in view. A
            camera tilted only slightly down sees the ground from a metre or more ahead, so
            slow candidates and tight turns draw nothing in the camera view.
        bev_forward_m, bev_back_m, bev_half_width_m: Extent of the ``bev`` view [m].
        mark_min_height_m, mark_max_height_m: Heights above the ground (footprint z) between which
            a LiDAR return marks the band in the ``bev-lidar`` view [m] (the LiDAR-only DWA's
            obstacle heights).
    """

    footprint_width_m: float = 0.5
    samples_per_step: int = 4
    near_m: float = 0.05
    view: str = "camera"
    bev_forward_m: float = 4.0
    bev_back_m: float = 0.5
    bev_half_width_m: float = 3.0
    mark_min_height_m: float = 0.15
    mark_max_height_m: float = 1.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        require_positive(name, "footprint_width_m", self.footprint_width_m)
        require_positive_int(name, "samples_per_step", self.samples_per_step)
        require_positive(name, "near_m", self.near_m)
        if self.view not in VIEWS:
            raise ParameterError(name, "view", self.view, f"expected one of {VIEWS}")
        for f in ("bev_forward_m", "bev_back_m", "bev_half_width_m"):
            require_positive(name, f, getattr(self, f))
        if not self.mark_max_height_m > self.mark_min_height_m:
            raise ParameterError(name, "mark_max_height_m", self.mark_max_height_m,
                                 f"expected above mark_min_height_m ({self.mark_min_height_m})")

    @property
    def uses_points(self) -> bool:
        """Whether the images depend on the observation's points (the ``bev-lidar`` view)."""
        return self.view == "bev-lidar"


def extrapolate_arc(
    candidates: np.ndarray, horizon: int, step_dt_s: float, samples_per_step: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unicycle poses along each candidate's arc, from the origin, heading along x.

    ``x = sin(w tau) / w * v``, ``y = (1 - cos(w tau)) / w * v``, ``theta = w tau`` for
    ``tau`` in ``[0, T dt]`` (written with ``sinc`` so that ``w -> 0`` is the straight line).

    Args:
        candidates: ``(K, 2)`` (v [m/s], w [rad/s]).
        horizon: T, extrapolation steps.
        step_dt_s: Step [s].
        samples_per_step: Samples per step (the first sample is the origin).

    Returns:
        ``(x, y, theta)``, each ``(K, T * samples_per_step + 1)`` [m, m, rad].
    """
    c = np.asarray(candidates, np.float64).reshape(-1, 2)
    v, w = c[:, :1], c[:, 1:]
    tau = np.linspace(0.0, horizon * step_dt_s, horizon * samples_per_step + 1)[None, :]
    a = w * tau
    x = v * tau * np.sinc(a / np.pi)
    y = v * (w * tau * tau / 2.0) * np.sinc(a / (2.0 * np.pi)) ** 2
    return x, y, np.broadcast_to(a, x.shape)


def _clip_near(poly: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a polygon ``(m, 3)`` (camera frame) to depth ``x >= near``."""
    d = poly[:, 0] - near
    inside = d >= 0
    if inside.all():
        return poly
    if not inside.any():
        return poly[:0]
    nxt = np.roll(poly, -1, axis=0)
    dn = np.roll(d, -1)
    cross = inside != (dn >= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, d / (d - dn), 0.0)
    inter = poly + t[:, None] * (nxt - poly)
    out = np.stack([poly, inter], axis=1)
    keep = np.stack([inside, cross], axis=1)
    return out[keep]


class TrajectoryRasteriser:
    """Renders I_t^traj for a batch of candidates with one camera geometry.

    Args:
        intrinsics: The camera's pinhole model at its native size.
        mount: Camera pose in the footprint frame.
        out_w, out_h: Size of the rendered image [px] (the model profile's image size); the
            intrinsics are scaled to it.
        horizon: T, extrapolation steps.
        step_dt_s: Extrapolation step [s].
        params: Band geometry.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        mount: MountPose,
        out_w: int,
        out_h: int,
        horizon: int,
        step_dt_s: float,
        params: TrajectoryImageParams | None = None,
    ) -> None:
        self.params = params or TrajectoryImageParams()
        self.out_w, self.out_h = int(out_w), int(out_h)
        self.horizon, self.step_dt_s = int(horizon), float(step_dt_s)
        sx, sy = self.out_w / intrinsics.width, self.out_h / intrinsics.height
        self.fx, self.fy = intrinsics.fx * sx, intrinsics.fy * sy
        self.cx, self.cy = (intrinsics.cx + 0.5) * sx - 0.5, (intrinsics.cy + 0.5) * sy - 0.5
        self.rot_t = mount.rotation().T  # footprint -> camera
        self.origin = mount.translation()

    def band_polygons(self, candidates: np.ndarray) -> np.ndarray:
        """``(K, 2 n, 3)`` band outlines on the ground (footprint frame): left edge out, right edge back."""
        p = self.params
        c = np.asarray(candidates, np.float64).reshape(-1, 2)
        x, y, th = extrapolate_arc(c, self.horizon, self.step_dt_s, p.samples_per_step)
        hw = p.footprint_width_m / 2.0
        with np.errstate(divide="ignore", invalid="ignore"):
            radius = np.where(np.abs(c[:, 1]) > 1e-9, c[:, 0] / c[:, 1], np.inf)[:, None]  # centre (0, R)
        left = np.where(radius > 0, np.minimum(hw, radius), hw)  # inner side clamped at the centre
        right = np.where(radius < 0, np.minimum(hw, -radius), hw)
        nx, ny = -np.sin(th), np.cos(th)
        lx, ly = x + left * nx, y + left * ny
        rx, ry = x - right * nx, y - right * ny
        px = np.concatenate([lx, rx[:, ::-1]], axis=1)
        py = np.concatenate([ly, ry[:, ::-1]], axis=1)
        return np.stack([px, py, np.zeros_like(px)], axis=-1)

    def _bev_pixels(self, poly: np.ndarray) -> np.ndarray:
        """Top-down homography: ground (x, y) to pixels, forward up, left to the left."""
        p = self.params
        u = (p.bev_half_width_m - poly[..., 1]) / (2.0 * p.bev_half_width_m) * self.out_w - 0.5
        v = (p.bev_forward_m - poly[..., 0]) / (p.bev_forward_m + p.bev_back_m) * self.out_h - 0.5
        return np.stack([u, v], axis=-1)

    def obstacle_mask(self, points: np.ndarray) -> np.ndarray:
        """``(out_h, out_w)`` bool top-down mask of the pixels holding a return of ``points`` ``(n, 3)``
        (footprint frame) between the marking heights; non-finite points are ignored."""
        p = self.params
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        with np.errstate(invalid="ignore"):
            keep = np.isfinite(pts).all(axis=1) & (pts[:, 2] > p.mark_min_height_m) & (
                pts[:, 2] <= p.mark_max_height_m
            )
        uv = np.floor(self._bev_pixels(pts[keep, :2]) + 0.5)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < self.out_w) & (uv[:, 1] >= 0) & (uv[:, 1] < self.out_h)
        mask = np.zeros((self.out_h, self.out_w), bool)
        mask[uv[inside, 1].astype(np.int64), uv[inside, 0].astype(np.int64)] = True
        return mask

    def render(self, candidates: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
        """``(K, out_h, out_w)`` uint8 trajectory images of ``candidates`` ``(K, 2)``: 1 on the band
        (2 where the ``bev-lidar`` view marks a return of ``points`` ``(n, 3)``, footprint frame, on
        it; ``points`` is ignored by the other views, and ``None`` marks nothing: no scan)."""
        c = np.asarray(candidates, np.float64).reshape(-1, 2)
        out = np.zeros((c.shape[0], self.out_h, self.out_w), np.uint8)
        moving = np.abs(c[:, 0]) > 1e-6
        if not moving.any():
            return out
        polys = self.band_polygons(c)
        if self.params.view in ("bev", "bev-lidar"):
            uv_all = np.round(np.clip(self._bev_pixels(polys), -1e6, 1e6) * 16.0).astype(np.int32)
            for k in np.flatnonzero(moving):
                cv2.fillPoly(out[k], [uv_all[k]], 1, lineType=cv2.LINE_8, shift=4)
            if self.params.uses_points and points is not None:
                out[:, self.obstacle_mask(points)] *= 2
            return out
        cam = (polys - self.origin) @ self.rot_t.T  # (K, m, 3) camera frame: x depth, y left, z up
        limit = 1e6  # keeps the fixed-point coordinates in int32; the near plane bounds them anyway
        for k in np.flatnonzero(moving):
            poly = _clip_near(cam[k], self.params.near_m)
            if poly.shape[0] < 3:
                continue
            u = self.cx - self.fx * poly[:, 1] / poly[:, 0]
            v = self.cy - self.fy * poly[:, 2] / poly[:, 0]
            uv = np.clip(np.stack([u, v], axis=1), -limit, limit)
            pts = np.round(uv * 16.0).astype(np.int32)  # 4 fractional bits
            cv2.fillPoly(out[k], [pts], 1, lineType=cv2.LINE_8, shift=4)
        return out
