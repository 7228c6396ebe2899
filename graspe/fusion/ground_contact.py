"""Where the obstacles a camera shows stand: the ground contact of each column's obstacle pixels.

A monocular image gives no depth, but an obstacle stands on the ground. Going up one image column,
the lowest pixel of a run of obstacle pixels is where the obstacle meets the ground (or where
something in front, grass, hides its foot); its ray, cut with the ground plane z = 0 of the footprint
frame, places the obstacle's near face. That is the stixel reading of a scene: one point per column
and run, from a per-pixel obstacle mask and the camera's intrinsics and mount alone.

Its errors go one way or the other: a foot hidden behind grass puts the point behind the obstacle
(a run that starts higher meets the ground farther away); a run cut off by the bottom edge of the
image puts it at the nearest ground the camera sees, in front of the obstacle. A run whose lowest
pixel looks above the horizon meets no ground and gives no point (a canopy whose trunk is hidden).

The mask may come from the simulator's ground truth (:mod:`harness.ceiling`: a perfect segmentation)
or from a learnt segmenter (:mod:`graspe.fusion.segmenter`); it may be smaller than the image, in
which case the intrinsics are scaled to it.
"""

from __future__ import annotations

import numpy as np

from graspe.interfaces import CameraIntrinsics, MountPose

__all__ = ["column_runs", "contact_points"]


def column_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the lowest pixel of every vertical run of ``True`` in ``mask`` ``(H, W)``.

    A pixel ends a run when it is set and the pixel below it is not (or it lies on the bottom row).
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise ValueError(f"column_runs: expected a 2-D mask (got shape {m.shape})")
    below = np.zeros_like(m)
    below[:-1] = m[1:]
    rows, cols = np.nonzero(m & ~below)
    return rows, cols


def contact_points(
    mask: np.ndarray,
    intrinsics: CameraIntrinsics,
    mount: MountPose,
    max_range_m: float = 15.0,
) -> np.ndarray:
    """``(N, 2)`` footprint-frame ground points [m] where the obstacle runs of ``mask`` meet the ground.

    Args:
        mask: ``(h, w)`` bool, the obstacle pixels of an image of ``intrinsics``' aspect (any size: the
            intrinsics are scaled to it; pixel ``(u, v)`` covers ``[u, u + 1) x [v, v + 1)``).
        intrinsics: The camera's pinhole model at its native size.
        mount: Camera pose in the footprint frame (x along the optical axis).
        max_range_m: Points farther than this from the camera are dropped (near the horizon a pixel
            spans metres of ground).

    Raises:
        ValueError: If ``mask`` is not 2-D or its aspect differs from the intrinsics' by more than a pixel.
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise ValueError(f"contact_points: expected a 2-D mask (got shape {m.shape})")
    h, w = m.shape
    sx, sy = w / intrinsics.width, h / intrinsics.height
    if abs(intrinsics.height * sx - h) > 1.0:
        raise ValueError(
            f"contact_points: mask {w}x{h} does not have the camera's aspect "
            f"({intrinsics.width}x{intrinsics.height})"
        )
    rows, cols = column_runs(m)
    if rows.size == 0:
        return np.zeros((0, 2))
    # the lower edge of the run's lowest pixel: the ray that grazes the foot of the obstacle
    uu = ((cols + 0.5) / sx - intrinsics.cx) / intrinsics.fx
    vv = ((rows + 1.0) / sy - intrinsics.cy) / intrinsics.fy
    rays = np.stack([np.ones_like(uu), -uu, -vv], axis=1) @ mount.rotation().T
    origin = mount.translation()
    down = rays[:, 2] < -1e-9
    t = np.where(down, -origin[2] / np.where(down, rays[:, 2], -1.0), np.inf)
    p = origin[None, :2] + t[:, None] * rays[:, :2]
    keep = down & (np.hypot(p[:, 0] - origin[0], p[:, 1] - origin[1]) <= max_range_m)
    return p[keep]
