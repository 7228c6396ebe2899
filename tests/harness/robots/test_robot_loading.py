"""Tests of loading registry robots into PyBullet and of the agreement with pinocchio."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from harness.errors import UrdfLoadError
from harness.robots.kinematics import LegKinematics
from harness.robots.loading import LoadedRobot, load_robot
from harness.robots.registry import get_robot, robot_names

ROBOTS = robot_names()


@pytest.fixture
def client() -> Iterator[BulletClient]:
    c = BulletClient(connection_mode=pybullet.DIRECT)
    yield c
    c.disconnect()


def _base_frame_feet(robot: LoadedRobot) -> np.ndarray:
    """Foot frame positions (4, 3) from PyBullet, expressed in the base link frame."""
    base = robot.base_state()
    rotation = np.array(robot.client.getMatrixFromQuaternion(base.quaternion)).reshape(3, 3)
    return (robot.foot_positions_world() - base.position) @ rotation


@pytest.mark.parametrize("name", ROBOTS)
def test_pinocchio_feet_match_pybullet(client: BulletClient, name: str) -> None:
    """Pinocchio's foot positions equal PyBullet's link frames to 1e-6 m for random angles."""
    spec = get_robot(name)
    kin = LegKinematics.from_spec(spec)
    robot = load_robot(
        client, spec, base_position=(0.4, -0.3, 1.2), yaw=0.8, fixed_base=True, visual_shapes=False
    )
    rng = np.random.default_rng(7)
    lower, upper = np.maximum(kin.q_lower, -math.pi), np.minimum(kin.q_upper, math.pi)
    for _ in range(10):
        q = rng.uniform(lower, upper)
        robot.set_joint_positions(q)
        np.testing.assert_allclose(_base_frame_feet(robot), kin.foot_positions(q), atol=1e-6)


@pytest.mark.parametrize("name", ROBOTS)
def test_pybullet_mass_matches_pinocchio(client: BulletClient, name: str) -> None:
    """Both engines read the same total mass from the URDF."""
    spec = get_robot(name)
    robot = load_robot(client, spec, visual_shapes=False)
    masses = [
        client.getDynamicsInfo(robot.body_id, j)[0] for j in range(-1, client.getNumJoints(robot.body_id))
    ]
    assert sum(masses) == pytest.approx(LegKinematics.from_spec(spec).total_mass_kg, abs=1e-6)


@pytest.mark.parametrize("name", ROBOTS)
def test_standing_pose_puts_feet_on_the_ground(client: BulletClient, name: str) -> None:
    """Loaded at the default position the feet touch z = 0; held by joint PD the base stays at height."""
    spec = get_robot(name)
    client.setGravity(0.0, 0.0, -9.81)
    client.setTimeStep(1.0 / 500.0)
    ground = client.createMultiBody(0.0, client.createCollisionShape(pybullet.GEOM_PLANE))
    robot = load_robot(client, spec, visual_shapes=False)
    q, qd = robot.joint_states()
    np.testing.assert_allclose(q, spec.stand_q, atol=1e-9)
    np.testing.assert_allclose(qd, 0.0)
    feet_z = robot.foot_positions_world()[:, 2]
    np.testing.assert_allclose(feet_z, spec.foot_radius_m, atol=2e-3)
    for _ in range(250):
        client.setJointMotorControlArray(
            robot.body_id,
            robot.joint_indices,
            pybullet.POSITION_CONTROL,
            targetPositions=spec.stand_q,
            forces=robot.effort_limits,
            positionGains=[0.6] * 12,
            velocityGains=[1.0] * 12,
        )
        client.stepSimulation()
    assert robot.foot_contacts(ground).all()
    assert robot.base_state().position[2] == pytest.approx(spec.standing_height_m, abs=0.01)


def test_base_state_is_the_link_frame(client: BulletClient) -> None:
    """base_state reports the URDF base link frame, not PyBullet's centre of mass (go2: 2 cm apart)."""
    robot = load_robot(client, get_robot("go2"), base_position=(0.3, -0.2, 1.0), yaw=0.7, visual_shapes=False)
    base = robot.base_state()
    np.testing.assert_allclose(base.position, (0.3, -0.2, 1.0), atol=1e-9)
    np.testing.assert_allclose(base.quaternion, (0.0, 0.0, math.sin(0.35), math.cos(0.35)), atol=1e-9)
    com, _ = client.getBasePositionAndOrientation(robot.body_id)
    assert np.linalg.norm(np.array(com) - base.position) > 0.01


def test_base_velocity_is_of_the_link_origin(client: BulletClient) -> None:
    """A spinning base's link-origin velocity is v_com + w x (p_link - p_com)."""
    robot = load_robot(client, get_robot("go2"), base_position=(0.0, 0.0, 1.0), visual_shapes=False)
    client.resetBaseVelocity(robot.body_id, (0.0, 0.0, 0.0), (0.0, 0.0, 2.0))
    base = robot.base_state()
    com, _ = client.getBasePositionAndOrientation(robot.body_id)
    expected = np.cross((0.0, 0.0, 2.0), base.position - np.array(com))
    np.testing.assert_allclose(base.linear_velocity, expected, atol=1e-9)
    np.testing.assert_allclose(base.angular_velocity, (0.0, 0.0, 2.0))


def test_spot_sensor_links_are_indexed(client: BulletClient) -> None:
    """Loading spot resolves its camera and lidar links; the lidar rides above the camera's height."""
    robot = load_robot(client, get_robot("spot"))
    assert robot.camera_link is not None and robot.lidar_link is not None
    camera = client.getLinkState(robot.body_id, robot.camera_link, computeForwardKinematics=True)[4]
    lidar = client.getLinkState(robot.body_id, robot.lidar_link, computeForwardKinematics=True)[4]
    assert camera[0] > lidar[0] and lidar[2] > camera[2]
    assert robot.link_index["camera_link"] == robot.camera_link


def test_missing_urdf_raises_naming_the_file(client: BulletClient, tmp_path: Path) -> None:
    """A spec whose URDF does not exist raises UrdfLoadError naming the file."""
    missing = tmp_path / "nope.urdf"
    spec = dataclasses.replace(get_robot("spot"), urdf_path=missing)
    with pytest.raises(UrdfLoadError) as info:
        load_robot(client, spec)
    assert info.value.path == str(missing)
    assert str(missing) in str(info.value)


def test_broken_urdf_raises_naming_the_file(client: BulletClient, tmp_path: Path) -> None:
    """A URDF that PyBullet cannot parse raises UrdfLoadError (pybullet.error wrapped) naming it."""
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='body'>")
    spec = dataclasses.replace(get_robot("spot"), urdf_path=broken)
    with pytest.raises(UrdfLoadError, match="pybullet") as info:
        load_robot(client, spec)
    assert info.value.path == str(broken)


def test_spec_joint_missing_from_urdf_raises(client: BulletClient) -> None:
    """A spec naming a joint the URDF lacks raises UrdfLoadError and leaves no body behind."""
    spot = get_robot("spot")
    spec = dataclasses.replace(spot, leg_joints=("fl_hx_typo", *spot.leg_joints[1:]))
    with pytest.raises(UrdfLoadError, match="fl_hx_typo"):
        load_robot(client, spec)
    assert client.getNumBodies() == 0


def test_disabled_motors_let_the_legs_fall(client: BulletClient) -> None:
    """After disable_default_motors the legs of a hanging robot swing under gravity."""
    client.setGravity(0.0, 0.0, -9.81)
    robot = load_robot(client, get_robot("spot"), base_position=(0.0, 0.0, 1.5), fixed_base=True)
    robot.disable_default_motors()
    q0, _ = robot.joint_states()
    for _ in range(100):
        client.stepSimulation()
    q1, _ = robot.joint_states()
    assert np.max(np.abs(q1 - q0)) > 0.01
