"""Properties of the trajectory image I_t^traj (Section IV-A)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspe.errors import ParameterError
from graspe.fusion.synthetic import DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT
from graspe.fusion.trajectory_image import TrajectoryImageParams, TrajectoryRasteriser, extrapolate_arc

RAST = TrajectoryRasteriser(
    DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT, 160, 120, horizon=10, step_dt_s=0.3
)


def test_arc_extrapolation_follows_the_unicycle() -> None:
    """The extrapolated arc ends where the closed-form unicycle motion ends, also for w -> 0."""
    x, y, th = extrapolate_arc(np.array([[1.0, 0.5], [1.0, 0.0], [1.0, 1e-9]]), 10, 0.3)
    t = 3.0
    assert (x[0, -1], y[0, -1]) == pytest.approx((math.sin(0.5 * t) / 0.5, (1 - math.cos(0.5 * t)) / 0.5))
    assert (x[1, -1], y[1, -1], th[1, -1]) == pytest.approx((3.0, 0.0, 0.0))
    assert (x[2, -1], y[2, -1]) == pytest.approx((3.0, 0.0), abs=1e-8)


def test_straight_band_is_centred_and_reaches_further_when_faster() -> None:
    """A straight candidate draws a band symmetric about the centre; a faster one reaches higher rows."""
    slow, fast = RAST.render(np.array([[0.6, 0.0], [1.5, 0.0]]))
    cols = np.nonzero(slow.any(axis=0))[0]
    assert abs((cols[0] + cols[-1]) / 2 - 79.5) <= 1.0
    top = [np.nonzero(img.any(axis=1))[0][0] for img in (slow, fast)]
    assert top[1] < top[0]
    assert set(np.unique(slow)) <= {0, 1}


def test_turns_bend_the_band_to_their_side() -> None:
    """A left turn puts the band's far end left of centre, a right turn right of it (mirror images)."""
    left, right = RAST.render(np.array([[1.2, 0.4], [1.2, -0.4]]))
    cols = np.arange(160)
    top_row = lambda img: np.nonzero(img.any(axis=1))[0][0]  # noqa: E731
    assert (cols[left[top_row(left)] == 1].mean() < 79.5) and (cols[right[top_row(right)] == 1].mean() > 79.5)
    assert abs(int(left.sum()) - int(right.sum())) <= 0.02 * left.sum()


def test_standing_still_and_tight_turns_behind_the_view_are_empty() -> None:
    """A candidate that does not move, or turns on the spot, draws nothing (its ground is out of view)."""
    imgs = RAST.render(np.array([[0.0, 0.0], [0.0, 1.0], [0.1, 1.5]]))
    assert imgs.sum() == 0


def test_batched_render_equals_one_at_a_time() -> None:
    """Rendering K candidates in one call gives the same images as rendering each alone."""
    cands = np.random.default_rng(0).uniform([0, -1], [1.5, 1], (12, 2))
    batch = RAST.render(cands)
    for k in range(12):
        np.testing.assert_array_equal(batch[k], RAST.render(cands[k : k + 1])[0])


def test_band_width_on_the_ground_is_the_footprint() -> None:
    """The band outline is footprint-wide (left edge minus right edge) all along a gentle arc."""
    poly = RAST.band_polygons(np.array([[1.0, 0.3]]))[0]
    n = poly.shape[0] // 2
    left, right = poly[:n], poly[n:][::-1]
    np.testing.assert_allclose(np.linalg.norm(left - right, axis=1), 0.5, atol=1e-9)


def test_bev_view_shows_every_moving_candidate() -> None:
    """In the top-down view every moving candidate draws a band, slow ones shorter, left turns to the left."""
    bev = TrajectoryRasteriser(
        DEFAULT_CAMERA_INTRINSICS,
        DEFAULT_CAMERA_MOUNT,
        128,
        96,
        horizon=10,
        step_dt_s=0.3,
        params=TrajectoryImageParams(view="bev"),
    )
    imgs = bev.render(np.array([[0.1, 0.0], [0.3, 1.0], [1.0, 0.0], [1.0, 0.5], [1.0, -0.5], [0.0, 0.5]]))
    area = imgs.reshape(6, -1).sum(axis=1)
    assert (area[:5] > 0).all() and area[5] == 0
    assert area[0] < area[2]
    cols = np.arange(128)[None, :]
    left_mean = (imgs[3] * cols).sum() / imgs[3].sum()
    right_mean = (imgs[4] * cols).sum() / imgs[4].sum()
    assert left_mean < 63.5 < right_mean
    with pytest.raises(ParameterError, match="view"):
        TrajectoryImageParams(view="sideways")


def test_bev_lidar_view_marks_the_band_where_a_return_stands_on_it() -> None:
    """The bev-lidar view is the bev band, with 2 where a return between the marking heights lies on
    the band; ground returns, returns off the band, above the robot or non-finite mark nothing, and
    no scan gives the plain bev images."""
    kwargs = dict(horizon=10, step_dt_s=0.3)
    bev = TrajectoryRasteriser(DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT, 64, 48,
                               params=TrajectoryImageParams(view="bev"), **kwargs)
    marked = TrajectoryRasteriser(DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT, 64, 48,
                                  params=TrajectoryImageParams(view="bev-lidar"), **kwargs)
    assert marked.params.uses_points and not bev.params.uses_points
    cands = np.array([[1.0, 0.0], [1.0, 0.8], [0.0, 0.0]])
    trunk = np.array([[2.0, 0.0, 0.5], [2.0, 0.05, 0.7]])  # straight ahead, at trunk height
    ignored = np.array([[2.5, 0.0, 0.02], [2.0, 2.5, 0.5], [3.0, 0.0, 1.6], [np.nan, 0.0, 0.5]])
    plain = bev.render(cands)
    np.testing.assert_array_equal(marked.render(cands), plain)  # no scan: nothing marked
    np.testing.assert_array_equal(marked.render(cands, ignored), plain)
    img = marked.render(cands, np.concatenate([trunk, ignored]))
    assert set(np.unique(img)) == {0, 1, 2}
    np.testing.assert_array_equal(img > 0, plain > 0)  # the same band, only marked
    assert (img[0] == 2).sum() >= 1  # the straight band crosses the trunk
    assert (img[1] == 2).sum() == 0 and (img[2] == 0).all()  # the left turn passes it; no motion, no band
    assert marked.obstacle_mask(trunk).sum() >= 1
    assert marked.obstacle_mask(ignored).sum() == 1  # only the return off the band, at trunk height
    with pytest.raises(ParameterError, match="mark_max_height_m"):
        TrajectoryImageParams(mark_min_height_m=1.0, mark_max_height_m=0.5)
