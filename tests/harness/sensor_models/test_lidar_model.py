"""Properties of the VLP-16 model on small hand-built worlds (Embree only, no PyBullet)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from graspe.interfaces import MountPose
from harness.errors import WorldConfigError
from harness.sensor_models.lidar import LidarConfig, LidarModel, OrientedBox, ideal_lidar_noise
from harness.sensor_models.mounts import SensorPose
from harness.worlds.build import tessellate
from harness.worlds.objects import Tag, WorldObject
from harness.worlds.world import World

HEIGHT = 0.64  # the Spot model's VLP-16 above the ground [m]


def _model(objects: tuple[WorldObject, ...], config: LidarConfig | None = None) -> LidarModel:
    world = World(objects)
    return LidarModel(tessellate(world), world.objects, config)


def _scan(model: LidarModel, seed: int = 0, xy: tuple[float, float] = (0.0, 0.0),
          boxes: tuple[OrientedBox, ...] = ()):  # type: ignore[no-untyped-def]
    pose = SensorPose(np.array([xy[0], xy[1], HEIGHT]), np.eye(3))
    return model.capture(pose, pose, MountPose(z=HEIGHT), 0.1, np.random.default_rng(seed), boxes)


TRUNK = WorldObject(Tag.TREE, "cylinder", (0.0, 5.0, 2.0), (0.2, 4.0, 0.0))  # 5 m to the left (+y)


def test_scan_is_organised_by_ring_and_azimuth() -> None:
    """16 x 1800 = 28,800 rays; rings ascend -15..15 deg by 2 deg; columns run CCW from x by 0.2 deg."""
    model = _model((TRUNK,))
    cap = _scan(model)
    scan = cap.scan
    assert scan.ranges_m.shape == (16, 1800) and model.config.rays == 28800
    assert np.allclose(np.degrees(scan.elevation_rad), np.arange(-15, 16, 2))
    assert np.allclose(np.degrees(scan.azimuth_rad), np.arange(1800) * 0.2)
    # ground returns: lower rings hit the ground nearer
    ground_r = np.nanmedian(scan.ranges_m[:8, :], axis=1)
    assert np.all(np.diff(ground_r) > 0)
    assert ground_r[0] == pytest.approx(HEIGHT / math.sin(math.radians(15)), rel=0.02)
    # the trunk at +y (azimuth 90 deg CCW) appears at column 450, not at 1350 (-y)
    trunk_cols = np.flatnonzero((cap.tags == int(Tag.TREE)).any(axis=0))
    assert trunk_cols.size > 0 and np.all(np.abs(trunk_cols - 450) < 15)


def test_trunk_gives_a_tight_arc_of_returns() -> None:
    """The returns from a trunk lie on an arc at its distance with a small range spread."""
    cap = _scan(_model((TRUNK,)))
    on_trunk = cap.tags == int(Tag.TREE)
    assert np.count_nonzero(on_trunk) > 50
    pts = cap.scan.points_sensor()[on_trunk]
    horizontal = np.hypot(pts[:, 0], pts[:, 1])
    assert np.all((horizontal > 4.8 - 0.1) & (horizontal < 5.0 + 0.1))  # near face to tangent points
    for ring in np.flatnonzero(on_trunk.any(axis=1)):  # within one ring: the arc's depth, plus noise
        r = cap.scan.ranges_m[ring][on_trunk[ring]]
        assert float(np.ptp(r)) < 0.35 and float(np.std(r)) < 0.08
    dist_to_axis = np.hypot(pts[:, 0], pts[:, 1] - 5.0)
    assert np.all(np.abs(dist_to_axis - 0.2) < 0.1)


def test_grass_patch_spreads_returns_in_depth() -> None:
    """Returns from a grass patch spread in depth through the patch, not on its front face."""
    grass = WorldObject(Tag.GRASS, "box", (4.0, 0.0, 0.45), (1.5, 2.0, 0.45))  # x from 2.5 to 5.5 m
    cap = _scan(_model((grass,)))
    in_grass = cap.tags == int(Tag.GRASS)
    pts = cap.scan.points_sensor()[in_grass]
    assert pts.shape[0] > 200
    x = pts[:, 0]
    assert np.all((x > 2.5 - 0.1) & (x < 5.5 + 0.1))
    assert float(np.std(x)) > 0.2  # a front face would give a few cm
    assert float(np.mean(x)) > 2.5 + 0.2


def test_thin_grass_lets_rays_through_to_what_lies_behind() -> None:
    """Behind a thin patch of grass, a trunk still receives returns; behind a deep one, hardly any."""
    trunk = WorldObject(Tag.TREE, "cylinder", (6.0, 0.0, 2.0), (0.3, 4.0, 0.0))

    def trunk_returns(depth_m: float) -> int:
        grass = WorldObject(Tag.GRASS, "box", (3.0, 0.0, 0.6), (depth_m / 2.0, 1.5, 0.6))
        cap = _scan(_model((grass, trunk)))
        rings = cap.scan.elevation_rad <= math.radians(-1.0) + 1e-9  # rays below the grass top
        return int(np.count_nonzero(cap.tags[rings] == int(Tag.TREE)))

    thin, deep = trunk_returns(0.2), trunk_returns(2.5)
    assert thin > 10 and deep < 0.2 * thin


def test_ranges_are_quantised_to_2_mm() -> None:
    """Every reported range is a multiple of the 2 mm range unit."""
    r = _scan(_model((TRUNK,))).scan.ranges_m
    valid = r[np.isfinite(r)]
    steps = valid.astype(np.float64) / 0.002
    assert np.allclose(steps, np.round(steps), atol=2e-3)


def test_hit_tags_come_from_the_triangles() -> None:
    """Each return's tag is the tag of the object its ray met (ground, rock, leaves)."""
    rock = WorldObject(Tag.ROCK, "sphere", (3.0, -3.0, 0.3), (0.5, 0.0, 0.0))
    leaves = WorldObject(Tag.LEAVES, "box", (-3.0, 0.0, 1.5), (0.2, 1.0, 0.4))
    model = _model((rock, leaves), replace(LidarConfig(), noise=ideal_lidar_noise()))
    cap = _scan(model)
    az = np.degrees(cap.scan.azimuth_rad)
    rock_cols = np.abs(az - 315.0) < 3.0
    leaf_cols = np.abs(az - 180.0) < 5.0
    assert np.any(cap.tags[:, rock_cols] == int(Tag.ROCK))
    assert np.any(cap.tags[:, leaf_cols] == int(Tag.LEAVES))
    assert np.all(cap.tags[:3, ~(rock_cols | leaf_cols)] == int(Tag.GROUND))
    assert np.all(cap.tags[cap.scan.elevation_rad > math.radians(8)] != int(Tag.GROUND))


def test_self_occlusion_hides_the_body() -> None:
    """Rays that meet the robot's body box give no return (tagged ROBOT)."""
    body = OrientedBox(np.array([0.3, 0.0, HEIGHT - 0.2]), np.eye(3), np.array([0.5, 0.12, 0.08]))
    cap = _scan(_model((TRUNK,)), boxes=(body,))
    robot = cap.tags == int(Tag.ROBOT)
    assert robot.any()
    assert np.all(np.isnan(cap.scan.ranges_m[robot]))
    az = np.degrees(cap.scan.azimuth_rad)
    cols = np.flatnonzero(robot.any(axis=0))
    assert np.all((az[cols] < 60.0) | (az[cols] > 300.0))  # only ahead, where the body lies


def test_ray_bounds_change_no_return(monkeypatch: pytest.MonkeyPatch) -> None:
    """Casting only the rays that can reach the robot's box or a grass box gives the scan that casting
    every ray gives (grass near, far, and behind; the body box under and around the sensor)."""
    from harness.sensor_models import lidar

    body = OrientedBox(np.array([0.3, 0.0, HEIGHT - 0.2]), np.eye(3), np.array([0.5, 0.12, 0.08]))
    leg = OrientedBox(np.array([0.6, 0.15, 0.25]), np.eye(3), np.array([0.04, 0.04, 0.25]))
    worlds = [
        (WorldObject(Tag.GRASS, "box", (2.0, 0.5, 0.4), (0.5, 0.5, 0.4)), TRUNK),
        (WorldObject(Tag.GRASS, "box", (12.0, -3.0, 0.6), (1.0, 1.0, 0.6)),
         WorldObject(Tag.GRASS, "cylinder", (-20.0, 4.0, 0.5), (1.5, 1.0, 0.0)), TRUNK),
    ]
    for objects in worlds:
        model = _model(objects, replace(LidarConfig(), noise=ideal_lidar_noise()))
        start = SensorPose(np.array([0.0, 0.0, HEIGHT]), np.eye(3))
        end = SensorPose(np.array([0.05, 0.01, HEIGHT]), np.eye(3))
        origins, dirs = model.ray_directions(start, end)
        bounded = model.trace(origins, dirs, (body, leg))
        with monkeypatch.context() as m:
            m.setattr(lidar, "_rays_entering_box", lambda o, *_: np.arange(len(o)))
            m.setattr(lidar.LidarModel, "_rays_that_may_reach_grass", lambda self, o, *_: np.arange(len(o)))
            every = model.trace(origins, dirs, (body, leg))
        assert np.any(bounded.surface_tag == int(Tag.ROBOT))
        assert np.any(np.isfinite(bounded.grass_m))
        for field in ("surface_m", "surface_tag", "surface_object", "grass_m"):
            np.testing.assert_array_equal(getattr(bounded, field), getattr(every, field))


def test_motion_distortion_casts_columns_from_their_firing_pose() -> None:
    """With motion distortion the first and last columns leave from the start and end poses."""
    model = _model((TRUNK,))
    start = SensorPose(np.array([0.0, 0.0, HEIGHT]), np.eye(3))
    end = SensorPose(np.array([0.1, 0.0, HEIGHT]), np.eye(3))
    origins, dirs = model.ray_directions(start, end)
    o = origins.reshape(16, 1800, 3)
    frac = model.config.firing_fraction
    assert np.allclose(o[0, :, 0], 0.1 * frac)
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
    still, _ = _model((TRUNK,), replace(LidarConfig(), motion_distortion=False)).ray_directions(start, end)
    assert np.allclose(still[:, 0], 0.1)


def _rotation(rotvec: np.ndarray) -> np.ndarray:
    """A rotation matrix by the matrix form of Rodrigues' formula (the reference of the test below)."""
    angle = float(np.linalg.norm(rotvec))
    k = rotvec / angle if angle > 1e-12 else np.zeros(3)
    kmat = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kmat + (1.0 - math.cos(angle)) * (kmat @ kmat)


def test_motion_compensated_directions_rotate_each_column_from_the_start_pose() -> None:
    """Column m leaves along start.rotation @ R(f_m * rel) @ local (rel: the rotation over the scan)."""
    model = _model((TRUNK,))
    rng = np.random.default_rng(3)
    for _ in range(3):
        start_rot, rel = _rotation(rng.normal(size=3)), 0.2 * rng.normal(size=3)
        start = SensorPose(np.array([0.0, 0.0, HEIGHT]), start_rot)
        end = SensorPose(np.array([0.2, 0.1, HEIGHT]), start_rot @ _rotation(rel))
        _, dirs = model.ray_directions(start, end)
        dirs = dirs.reshape(16, 1800, 3)
        frac = model.config.firing_fraction
        local = model._local
        for m in (0, 1, 900, 1799):
            expected = local[:, m] @ (start_rot @ _rotation(frac[m] * rel)).T
            np.testing.assert_allclose(dirs[:, m], expected, atol=1e-12)


def test_same_seed_same_scan() -> None:
    """The scan is a pure function of the geometry and the generator seed."""
    grass = WorldObject(Tag.GRASS, "box", (4.0, 0.0, 0.45), (1.5, 2.0, 0.45))
    model = _model((grass, TRUNK))
    a, b, c = _scan(model, 3), _scan(model, 3), _scan(model, 4)
    assert np.array_equal(a.scan.ranges_m, b.scan.ranges_m, equal_nan=True)
    assert np.array_equal(a.tags, b.tags)
    assert not np.array_equal(a.scan.ranges_m, c.scan.ranges_m, equal_nan=True)


def test_config_validates_fields() -> None:
    """Bad LiDAR settings are refused with the field named."""
    with pytest.raises(WorldConfigError, match="rings"):
        LidarConfig(rings=0)
    with pytest.raises(WorldConfigError, match="max_range_m"):
        LidarConfig(max_range_m=-1.0)
