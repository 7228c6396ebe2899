"""Properties of SimWorld: interfaces, sensor timing, determinism, ground truth, pliable vegetation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from graspe.interfaces import BaseController, SensorSource, Twist
from graspe.planner.shaping import CommandStreamer
from harness.errors import ClockConfigError
from harness.sensor_models.camera import CameraConfig
from harness.sensor_models.lidar import LidarConfig
from harness.sim_base import SimConfig
from harness.sim_world import RigConfig, SimWorld
from harness.worlds.objects import Tag, WorldObject
from harness.worlds.world import World

WORLD = World((
    WorldObject(Tag.TREE, "cylinder", (4.0, 1.5, 2.0), (0.2, 4.0, 0.0)),
    WorldObject(Tag.GRASS, "box", (3.0, -2.0, 0.4), (1.5, 1.0, 0.4)),
    WorldObject(Tag.ROCK, "sphere", (-3.0, 0.0, 0.1), (0.4, 0.0, 0.0)),
), seed=3)
IDEAL = SimConfig(mode="ideal", physics_dt_s=0.002, control_period_s=0.04)


def _walk(sim: SimWorld, twist: Twist, duration_s: float) -> None:
    period = sim.base.clock.declare("command stream", 0.05)
    streamer = CommandStreamer(sim)
    streamer.set_target(twist)
    for _ in range(sim.base.clock.steps_until(sim.now() + duration_s)):
        if sim.base.clock.due(period):
            streamer.tick()
        sim.step()


def test_sim_world_is_a_sensor_source_and_a_base_controller() -> None:
    """SimWorld implements graspe's SensorSource and BaseController protocols."""
    with SimWorld(WORLD, IDEAL) as sim:
        assert isinstance(sim, SensorSource) and isinstance(sim, BaseController)


def test_readings_arrive_at_their_period_plus_latency() -> None:
    """The first camera frame is captured at its period and seen after its latency; the LiDAR likewise."""
    camera = CameraConfig(period_s=0.066, latency_s=0.03)
    lidar = replace(LidarConfig(), latency_s=0.02)
    with SimWorld(WORLD, IDEAL, camera=camera, lidar=lidar) as sim:
        seen_camera, seen_lidar = {}, {}
        while sim.now() < 0.2:
            sim.step()
            obs = sim.observe()
            if obs.camera is not None and not seen_camera:
                seen_camera = {"at": sim.now(), "stamp": obs.camera.stamp_s}
            if obs.lidar is not None and not seen_lidar:
                seen_lidar = {"at": sim.now(), "stamp": obs.lidar.stamp_s}
        assert seen_camera["stamp"] == pytest.approx(0.066)
        assert seen_camera["at"] == pytest.approx(0.096)
        assert seen_lidar["stamp"] == pytest.approx(0.1)
        assert seen_lidar["at"] == pytest.approx(0.12)
        obs = sim.observe()
        assert obs.lidar is not None and obs.lidar.ranges_m.shape == (16, 1800)
        assert obs.camera is not None and obs.camera.image.shape == (240, 320, 3)


def test_periods_off_the_physics_grid_are_refused() -> None:
    """A camera period or a LiDAR latency that is not a multiple of the physics step is refused."""
    with pytest.raises(ClockConfigError, match="camera"):
        SimWorld(WORLD, IDEAL, camera=CameraConfig(period_s=0.0667))
    with pytest.raises(ClockConfigError, match="lidar latency"):
        SimWorld(WORLD, IDEAL, lidar=replace(LidarConfig(), latency_s=0.005))
    with pytest.raises(ClockConfigError, match="camera"):  # 0.066 s under the 10 ms ideal step
        SimWorld(WORLD, SimConfig(mode="ideal"), camera=CameraConfig())


def test_same_seed_same_first_scan_and_trajectory() -> None:
    """Two ideal-mode runs with the same seed give the same first scan, frame and trajectory; another seed
    gives other sensor noise."""
    def run(seed: int):  # type: ignore[no-untyped-def]
        with SimWorld(WORLD, IDEAL, seed=seed) as sim:
            sim.run_for(0.1)
            first = sim.last_lidar_capture
            assert first is not None
            _walk(sim, Twist(0.6, 0.0, 0.2), 1.0)
            obs = sim.observe()
            assert obs.camera is not None
            return first.scan.ranges_m.copy(), obs.camera.image.copy(), sim.true_pose(), obs.odometry.pose

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a[0], b[0], equal_nan=True)
    assert np.array_equal(a[1], b[1])
    assert a[2] == b[2] and a[3] == b[3]
    assert not np.array_equal(a[0], c[0], equal_nan=True)
    assert a[2] == c[2]  # the ideal base's trajectory does not depend on the sensor seed


def test_velocity_history_holds_the_last_50_planner_periods() -> None:
    """V_t has 50 (v, w) rows sampled every 0.1 s; after a forward walk the newest show the speed."""
    with SimWorld(WORLD, IDEAL, use_camera=False, use_lidar=False) as sim:
        _walk(sim, Twist(0.5, 0.0, 0.0), 3.0)
        vh = sim.observe().velocity_history
        assert vh.shape == (50, 2)
        assert np.all(vh[:20] == 0.0)  # 5 s of history, only 3 s walked
        assert np.mean(vh[-5:, 0]) == pytest.approx(0.5, abs=0.05)


def test_sensor_mounts_are_in_the_footprint_frame() -> None:
    """The camera looks ahead from the front of the body, the LiDAR sits above its rear, both in the
    footprint frame wherever the robot is."""
    with SimWorld(WORLD, replace(IDEAL, start_xy_yaw=(1.0, -1.0, 1.2))) as sim:
        sim.run_for(0.2)
        obs = sim.observe()
        assert obs.camera is not None and obs.lidar is not None
        cam, lid = obs.camera.mount, obs.lidar.mount
        assert cam.x > 0.4 and abs(cam.y) < 0.01 and cam.z > 0.4 and cam.pitch == pytest.approx(0.1, abs=0.02)
        assert abs(cam.yaw) < 0.01
        assert lid.x < 0.0 and lid.z > cam.z and abs(lid.yaw) < 0.01


def test_camera_segmentation_sees_the_trunk_and_the_robot_is_tagged() -> None:
    """Facing the trunk, the delivered capture has TREE pixels; the robot's body is registered as ROBOT."""
    with SimWorld(WORLD, replace(IDEAL, start_xy_yaw=(0.0, 1.5, 0.0))) as sim:
        sim.run_for(0.2)
        cap = sim.latest_camera
        assert cap is not None
        assert np.count_nonzero(cap.clean.tags == int(Tag.TREE)) > 500
        assert sim.built.tag_of_body[sim.base.robot.body_id] is Tag.ROBOT
        lidar = sim.latest_lidar
        assert lidar is not None and np.any(lidar.tags == int(Tag.TREE))


def test_touching_reports_non_pliable_contact() -> None:
    """A robot placed against the rock reports it; in the grass it touches nothing."""
    blind = {"use_camera": False, "use_lidar": False}
    with SimWorld(WORLD, replace(IDEAL, start_xy_yaw=(-2.3, 0.0, 0.0)), **blind) as sim:
        sim.step()
        assert Tag.ROCK in sim.touching().values()
    with SimWorld(WORLD, replace(IDEAL, start_xy_yaw=(3.0, -2.0, 0.0)), **blind) as sim:
        sim.step()
        assert sim.touching() == {}


@pytest.mark.slow
def test_legged_robot_walks_through_grass_with_all_sensors() -> None:
    """The trotting robot crosses a grass patch (pliable: no collision, only drag) without falling."""
    world = World((WorldObject(Tag.GRASS, "box", (2.0, 0.0, 0.4), (1.0, 1.5, 0.4)),))
    with SimWorld(world, SimConfig(), rig=RigConfig(pliable_drag_n_per_mps=15.0)) as sim:
        _walk(sim, Twist(0.5, 0.0, 0.0), 7.0)
        pose = sim.true_pose()
        assert not sim.base.falls
        assert pose.x > 2.5
        lidar = sim.latest_lidar
        assert lidar is not None and np.any(lidar.tags == int(Tag.GRASS))


def test_hiding_the_robot_from_its_camera_restores_its_colours() -> None:
    """The robot is left out of its own camera's frames, and its colours are back after each frame."""
    with SimWorld(WORLD, IDEAL, use_lidar=False) as sim:
        body = sim.base.robot.body_id
        before = [s[7] for s in sim.client.getVisualShapeData(body)]
        sim.run_for(0.2)
        after = [s[7] for s in sim.client.getVisualShapeData(body)]
        assert before == after and all(rgba[3] > 0 for rgba in after)
        cap = sim.latest_camera
        assert cap is not None and not np.any(cap.clean.tags == int(Tag.ROBOT))
