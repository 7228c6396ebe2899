"""Properties of the sensor reliabilities r_img and r_point (Section IV-C, Eq. 1-6)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from graspe.errors import InvalidSensorDataError
from graspe.fusion.reliability import (
    PointReliabilityParams,
    covering_arc,
    feature_masks,
    image_reliability,
    observation_reliability,
    point_reliability,
    ring_smoothness,
)
from graspe.fusion.synthetic import (
    Box,
    Cylinder,
    GrassVolume,
    synthetic_image,
    synthetic_observation,
    synthetic_scan,
)
from graspe.interfaces import LidarScan, MountPose, Observation
from graspe.params import ReliabilityParams

BOXES = tuple(Box(float(x), float(y), 0.5, 1.0, 1.0, 1.0) for x, y in [(3, 1), (5, -2), (8, 3), (4, 4)])


def _image(**kw: float) -> np.ndarray:
    return synthetic_image(np.random.default_rng(3), shapes=15, **kw)


def test_darker_images_are_less_reliable() -> None:
    """r_img falls strictly as the image gets darker, and a black image scores about 0."""
    scores = [image_reliability(_image(brightness=b)).r_img for b in (1.0, 0.5, 0.25, 0.1, 0.0)]
    assert all(a > b for a, b in itertools.pairwise(scores)), scores
    assert scores[-1] < 0.01


def test_blur_and_occlusion_lower_r_img() -> None:
    """Blurring or covering part of the lens lowers r_img, more blur or cover lowering it more."""
    clear = image_reliability(_image()).r_img
    blurred = [image_reliability(_image(blur_px=s)).r_img for s in (1.0, 2.0, 4.0)]
    occluded = [image_reliability(_image(occlusion=f)).r_img for f in (0.3, 0.6, 0.9)]
    assert clear > blurred[0] > blurred[1] >= blurred[2]
    assert clear > occluded[0] > occluded[1] > occluded[2]


def test_saturated_image_is_unreliable() -> None:
    """A blown-out (saturated white) image scores about 0, like a black one."""
    white = np.full((240, 320, 3), 255, np.uint8)
    assert image_reliability(white).r_img < 0.01
    assert image_reliability(np.zeros((240, 320, 3), np.uint8)).r_img < 0.01


@pytest.mark.parametrize(
    "bad",
    [np.zeros((240, 320), np.uint8), np.zeros((240, 320, 4), np.uint8), np.zeros((240, 320, 3), np.float32)],
    ids=["gray", "rgba", "float"],
)
def test_wrong_image_is_refused_naming_the_shape(bad: np.ndarray) -> None:
    """An image that is not uint8 (H, W, 3) raises InvalidSensorDataError naming the expected shape."""
    with pytest.raises(InvalidSensorDataError, match=r"\(H, W, 3\)"):
        image_reliability(bad)


def _ring(points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = np.concatenate([points_xy, np.zeros((points_xy.shape[0], 1))], axis=1)[None].astype(np.float32)
    return pts, np.linalg.norm(pts, axis=-1)


@pytest.mark.parametrize("opening_deg", [60.0, 90.0, 120.0, 150.0, 180.0])
def test_smoothness_at_a_corner_is_cos_half_opening(opening_deg: float) -> None:
    """At the apex of two straight, evenly sampled arms the normalised c_l is cos(theta / 2)."""
    theta = math.radians(opening_deg)
    apex = np.array([5.0, 0.0])
    a = np.array([math.cos(math.pi - theta / 2), math.sin(math.pi - theta / 2)])
    b = np.array([math.cos(math.pi + theta / 2), math.sin(math.pi + theta / 2)])
    s = np.arange(1, 30)[:, None] * 0.02
    pts, r = _ring(np.concatenate([apex + s[::-1] * a, apex[None], apex + s * b]))
    norm = PointReliabilityParams(neighbour_spacing_deg=0.2)
    c, _ = ring_smoothness(pts, r, math.radians(0.2), circular=False, norm=norm)
    mid = pts.shape[1] // 2
    assert c[0, mid] == pytest.approx(math.cos(theta / 2), abs=1e-4)
    params = ReliabilityParams()
    assert (c[0, mid] >= params.c_max) == (opening_deg <= 90.0)
    assert (c[0, mid] <= params.c_min) == (opening_deg >= 150.0)


def test_plane_counts_as_planar() -> None:
    """A scan of flat ground is almost all planar points and no edges; r_point is the planar term."""
    r = point_reliability(synthetic_scan(np.random.default_rng(0)))
    assert r.n_planar / r.n_points > 0.95 and r.n_edge == 0
    assert r.r_point == pytest.approx(ReliabilityParams().beta_p * r.r_planar)


def test_box_corners_count_as_edges() -> None:
    """The vertical edges of boxes give edge points, and they lie at the boxes' corners."""
    scan = synthetic_scan(np.random.default_rng(0), boxes=BOXES)
    _, edge, _ = feature_masks(scan)
    assert edge.sum() > 0
    pts = scan.points_sensor()[edge] @ scan.mount.rotation().T + scan.mount.translation()
    corners = np.array(
        [[b.x + sx * b.sx / 2, b.y + sy * b.sy / 2] for b in BOXES for sx in (-1, 1) for sy in (-1, 1)]
    )
    dist = np.linalg.norm(pts[:, None, :2] - corners[None], axis=-1).min(axis=1)
    assert np.median(dist) < 0.1
    assert (
        point_reliability(scan).r_point > point_reliability(synthetic_scan(np.random.default_rng(0))).r_point
    )


def test_scattering_lowers_r_point() -> None:
    """Tall grass ahead lowers r_point below a clean scan's and below r_th; denser grass lowers it more."""
    rng = np.random.default_rng(1)
    clean = point_reliability(synthetic_scan(rng, boxes=BOXES)).r_point
    light = point_reliability(
        synthetic_scan(rng, boxes=BOXES, grass=(GrassVolume(0.5, 10, -5, 5, 0.9, 0.5),))
    )
    dense = point_reliability(
        synthetic_scan(rng, boxes=BOXES, grass=(GrassVolume(0.5, 10, -5, 5, 0.9, 3.0),))
    )
    assert clean > ReliabilityParams().r_th > light.r_point > dense.r_point
    assert dense.n_edge <= light.n_edge + 2


def test_range_noise_of_a_few_centimetres_keeps_the_ground_planar() -> None:
    """With 2 cm range noise flat ground stays mostly planar and does not turn into edges."""
    r = point_reliability(synthetic_scan(np.random.default_rng(2), noise_m=0.02))
    assert r.n_planar / r.n_points > 0.8 and r.n_edge / r.n_points < 0.005


def test_invalid_points_are_dropped_and_empty_scan_is_zero() -> None:
    """NaN and inf returns are ignored; a scan without returns, or with none in front, has r_point = 0."""
    rng = np.random.default_rng(0)
    scan = synthetic_scan(rng, cylinders=(Cylinder(4.0, 0.0, 0.3, 3.0),))
    r = scan.ranges_m.copy()
    drop = rng.random(r.shape)
    r[drop < 0.01] = np.inf
    r[(drop >= 0.01) & (drop < 0.02)] = np.nan
    dirty = LidarScan(0.0, r, scan.elevation_rad, scan.azimuth_rad, scan.mount)
    clean = point_reliability(scan)
    result = point_reliability(dirty)
    assert result.n_points == pytest.approx(0.98 * clean.n_points, rel=0.02)
    assert 0.7 * clean.r_point < result.r_point <= clean.r_point
    empty = LidarScan(0.0, np.full_like(r, np.nan), scan.elevation_rad, scan.azimuth_rad, scan.mount)
    assert point_reliability(empty).r_point == 0.0 and point_reliability(empty).n_points == 0
    behind = LidarScan(0.0, scan.ranges_m, scan.elevation_rad, scan.azimuth_rad, MountPose(x=-200.0, z=0.75))
    assert point_reliability(behind).r_point == 0.0


def test_missing_modality_has_zero_reliability() -> None:
    """An observation without camera frame or scan gets reliability 0 for the missing sensor."""
    obs = synthetic_observation(np.random.default_rng(0))
    r_img, r_point = observation_reliability(obs)
    assert r_img > 0.5 and r_point > 0.0
    bare = Observation(0.0, obs.odometry, None, None, obs.velocity_history)
    assert observation_reliability(bare) == (0.0, 0.0)


@pytest.mark.parametrize(
    "mount",
    [
        MountPose(x=-0.2, z=0.75),
        MountPose(x=-0.2, z=0.75, yaw=math.pi),  # the front arc wraps around the ring's first column
        MountPose(x=0.6, z=0.75, yaw=0.4),  # a sensor ahead of the footprint: the arc exceeds 180 deg
        MountPose(x=-0.2, z=0.75, pitch=0.3),
    ],
    ids=["back", "wrapped", "ahead", "tilted"],
)
def test_front_arc_masks_equal_the_whole_ring_on_valid_points(mount: MountPose) -> None:
    """Looking for features only in the front arc gives the whole ring's edge and planar masks on
    every valid point, so r_point is unchanged."""
    rng = np.random.default_rng(11)
    scan = synthetic_scan(
        rng, mount=mount, boxes=BOXES, cylinders=(Cylinder(2.5, -1.0, 0.2, 2.0),),
        grass=(GrassVolume(1.0, 3.0, -6.0, -3.0, 0.9, 0.5),),
    )
    valid, edge, planar = feature_masks(scan)
    _, edge_ring, planar_ring = feature_masks(scan, front_only=False)
    assert valid.sum() > 1000 and (edge & valid).sum() > 0 and (planar & valid).sum() > 0
    np.testing.assert_array_equal(edge & valid, edge_ring & valid)
    np.testing.assert_array_equal(planar & valid, planar_ring & valid)


def test_covering_arc() -> None:
    """The shortest circular run of columns holding every needed column, wrapping when that is shorter."""
    need = np.zeros(20, bool)
    assert covering_arc(need) is None
    need[[3, 7]] = True
    assert covering_arc(need) == (3, 5)
    need[:] = False
    need[[1, 18]] = True
    assert covering_arc(need) == (18, 4)
    need[:] = True
    assert covering_arc(need)[1] == 20  # type: ignore[index]
