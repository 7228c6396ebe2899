"""Ground contact of a mask's obstacle runs: the stixel reading of a camera image."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspe.fusion.ground_contact import column_runs, contact_points
from graspe.interfaces import CameraIntrinsics, MountPose

K = CameraIntrinsics.from_hfov(320, 240, math.radians(70.0))
MOUNT = MountPose(x=0.4, y=0.05, z=0.7, pitch=0.1)


def project(points: np.ndarray, k: CameraIntrinsics = K, mount: MountPose = MOUNT) -> np.ndarray:
    """Pixel coordinates (u, v) of footprint-frame points."""
    c = (points - mount.translation()) @ mount.rotation()
    return np.stack([k.cx - k.fx * c[:, 1] / c[:, 0], k.cy - k.fy * c[:, 2] / c[:, 0]], axis=1)


def test_column_runs_finds_the_lowest_pixel_of_each_run() -> None:
    m = np.zeros((6, 3), bool)
    m[1:3, 0] = True  # one run ending at row 2
    m[0, 1] = m[4:6, 1] = True  # two runs, the lower one cut by the bottom edge
    rows, cols = column_runs(m)
    assert sorted(zip(cols.tolist(), rows.tolist(), strict=True)) == [(0, 2), (1, 0), (1, 5)]
    with pytest.raises(ValueError, match="2-D"):
        column_runs(np.zeros(4, bool))


def test_a_box_standing_on_the_ground_is_placed_at_its_foot() -> None:
    # a box 1 m wide standing 4 m ahead: fill the pixels between its foot and 1 m up
    foot = np.array([[4.0 + MOUNT.x, y, 0.0] for y in np.linspace(-0.5, 0.5, 11)])
    top = foot + np.array([0.0, 0.0, 1.0])
    uv_foot, uv_top = project(foot), project(top)
    mask = np.zeros((240, 320), bool)
    u0, u1 = int(np.ceil(uv_foot[:, 0].min())), int(np.floor(uv_foot[:, 0].max()))
    v_top, v_foot = int(np.floor(uv_top[:, 1].min())), int(np.floor(uv_foot[:, 1].max()))
    mask[v_top:v_foot, u0:u1] = True  # rows above the foot's row: the foot at the lower pixel edge
    pts = contact_points(mask, K, MOUNT)
    assert len(pts) == u1 - u0  # one point per column
    assert np.all(np.abs(pts[:, 0] - (4.0 + MOUNT.x)) < 0.15)
    assert pts[:, 1].min() > -0.6 and pts[:, 1].max() < 0.6


def test_scaled_masks_agree_and_runs_above_the_horizon_give_nothing() -> None:
    mask = np.zeros((240, 320), bool)
    mask[150:180, 100:140] = True
    full = contact_points(mask, K, MOUNT)
    half = contact_points(mask[::2, ::2], K, MOUNT)
    assert np.allclose(np.median(full, axis=0), np.median(half, axis=0), atol=0.1)
    sky = np.zeros((240, 320), bool)
    sky[10:40, :] = True  # the camera looks 0.1 rad down: row 40 is above the horizon
    assert contact_points(sky, K, MOUNT).shape == (0, 2)
    far = contact_points(mask, K, MOUNT, max_range_m=1.0)
    assert far.shape == (0, 2)
    with pytest.raises(ValueError, match="aspect"):
        contact_points(np.zeros((100, 320), bool), K, MOUNT)
