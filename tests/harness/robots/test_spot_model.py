"""Tests of the Spot-like model: parameters, generated URDF, masses, sensor mounts."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from harness.errors import RobotParamError
from harness.robots.kinematics import LegKinematics
from harness.robots.spot_model import SpotParams, build_spot_urdf, spot_joint_names, write_spot_urdf

FEET = ("fl_foot", "fr_foot", "hl_foot", "hr_foot")


@pytest.fixture
def client() -> Iterator[BulletClient]:
    c = BulletClient(connection_mode=pybullet.DIRECT)
    yield c
    c.disconnect()


@pytest.fixture(scope="module")
def spot_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_spot_urdf(SpotParams(), cache_dir=tmp_path_factory.mktemp("spot"))


def _kin(path: Path) -> LegKinematics:
    return LegKinematics(path, spot_joint_names(), FEET, SpotParams().stand_q)


def test_generated_urdf_loads_in_pybullet(client: BulletClient, spot_urdf: Path) -> None:
    """PyBullet loads the generated URDF with 12 revolute joints named fl_hx ... hr_kn."""
    body = client.loadURDF(str(spot_urdf), flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    infos = [client.getJointInfo(body, j) for j in range(client.getNumJoints(body))]
    revolute = [i[1].decode() for i in infos if i[2] == pybullet.JOINT_REVOLUTE]
    assert sorted(revolute) == sorted(spot_joint_names())


def test_generated_urdf_loads_in_pinocchio(spot_urdf: Path) -> None:
    """Pinocchio builds a 12-dof fixed-base model with every foot, camera and lidar frame."""
    model = pin.buildModelFromUrdf(str(spot_urdf))
    assert model.nq == 12
    for frame in (*FEET, "camera_link", "lidar_link", "body"):
        assert model.existFrame(frame)


def test_total_mass_is_published_figure(client: BulletClient, spot_urdf: Path) -> None:
    """The model weighs Spot's published 32.5 kg in pinocchio and in PyBullet."""
    assert _kin(spot_urdf).total_mass_kg == pytest.approx(32.5, abs=1e-6)
    body = client.loadURDF(str(spot_urdf), flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    masses = [client.getDynamicsInfo(body, j)[0] for j in range(-1, client.getNumJoints(body))]
    assert sum(masses) == pytest.approx(32.5, abs=1e-6)


def test_mass_split_follows_public_model_shares() -> None:
    """Body and leg masses keep the public models' ratios (body 32.9 : hip 1.68 : 2.34 : 0.35)."""
    p = SpotParams()
    assert p.body_mass_kg / p.hip_mass_kg == pytest.approx(32.9 / 1.68)
    assert p.upper_leg_mass_kg / p.lower_leg_mass_kg == pytest.approx(2.34 / 0.35)
    total = p.body_mass_kg + 4 * (p.hip_mass_kg + p.upper_leg_mass_kg + p.lower_leg_mass_kg)
    assert total == pytest.approx(p.total_mass_kg)


def test_inertias_are_physical(spot_urdf: Path) -> None:
    """Every massive link's inertia is positive definite and obeys the triangle inequality."""
    model = pin.buildModelFromUrdf(str(spot_urdf))
    for inertia in model.inertias[1:]:
        eig = np.linalg.eigvalsh(inertia.inertia)
        assert np.all(eig > 0.0)
        assert eig[0] + eig[1] >= eig[2] - 1e-12


def test_leg_geometry_matches_public_models(spot_urdf: Path) -> None:
    """Hips sit at (+-0.29785, +-0.055, 0) and the standing pose is about 0.46 m tall."""
    kin = _kin(spot_urdf)
    expected = np.array(
        [[0.29785, 0.055, 0.0], [0.29785, -0.055, 0.0], [-0.29785, 0.055, 0.0], [-0.29785, -0.055, 0.0]]
    )
    np.testing.assert_allclose(kin.hip_positions, expected, atol=1e-9)
    assert 0.45 <= kin.standing_height_m <= 0.50
    assert kin.foot_radius_m == pytest.approx(0.036, abs=1e-9)
    np.testing.assert_allclose(kin.q_lower[2::3], -math.radians(160.0))
    np.testing.assert_allclose(kin.q_upper[2::3], -math.radians(14.0))
    np.testing.assert_allclose(kin.q_upper[0::3], math.radians(45.0))


def test_standing_footprint_is_near_published_size(client: BulletClient, spot_urdf: Path) -> None:
    """The standing robot's collision footprint is within 10 % of the published 1.1 m length."""
    body = client.loadURDF(str(spot_urdf), flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    joints = {client.getJointInfo(body, j)[1].decode(): j for j in range(client.getNumJoints(body))}
    for name, angle in zip(spot_joint_names(), SpotParams().stand_q, strict=True):
        client.resetJointState(body, joints[name], angle)
    boxes = np.array([client.getAABB(body, j) for j in range(-1, client.getNumJoints(body))])
    size = boxes[:, 1].max(axis=0) - boxes[:, 0].min(axis=0)
    assert size[0] == pytest.approx(1.1, rel=0.1)
    assert 0.35 <= size[1] <= 0.5


def test_camera_and_lidar_mounts(spot_urdf: Path) -> None:
    """The camera sits on the front face looking forward; the lidar sits above the rear half."""
    p = SpotParams()
    model = pin.buildModelFromUrdf(str(spot_urdf))
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    camera = data.oMf[model.getFrameId("camera_link")]
    lidar = data.oMf[model.getFrameId("lidar_link")]
    assert camera.translation[0] == pytest.approx(p.body_length_m / 2.0)
    optical_axis = camera.rotation[:, 0]
    assert optical_axis[0] > 0.9 and optical_axis[2] == pytest.approx(-math.sin(p.camera_pitch_down_rad))
    assert lidar.translation[0] < 0.0
    assert lidar.translation[2] == pytest.approx(p.body_height_m / 2.0 + p.lidar_above_top_m)


def test_sensor_mounts_have_no_collision_shapes(spot_urdf: Path) -> None:
    """Camera and lidar are visual only, so sensor rays never hit the robot's own mounts."""
    root = ET.parse(spot_urdf).getroot()
    for link in root.iter("link"):
        if link.get("name") in ("camera_link", "lidar_link"):
            assert link.find("collision") is None
            assert link.find("visual") is not None


def test_invalid_parameter_names_the_field() -> None:
    """An invalid parameter raises RobotParamError naming the offending field."""
    with pytest.raises(RobotParamError, match="foot_radius_m"):
        SpotParams(foot_radius_m=-0.01)
    with pytest.raises(RobotParamError, match="stand_kn_rad"):
        SpotParams(stand_kn_rad=0.5)
    with pytest.raises(RobotParamError, match="total_mass_kg"):
        SpotParams(total_mass_kg=float("nan"))


def test_cache_file_is_keyed_by_parameters(tmp_path: Path) -> None:
    """Equal parameters share one cache file, different parameters get another, content intact."""
    a = write_spot_urdf(SpotParams(), cache_dir=tmp_path)
    b = write_spot_urdf(SpotParams(), cache_dir=tmp_path)
    varied = dataclasses.replace(SpotParams(), camera_pitch_down_rad=0.3)
    c = write_spot_urdf(varied, cache_dir=tmp_path)
    assert a == b and a != c
    assert a.read_text() == build_spot_urdf(SpotParams())
    assert c.read_text() == build_spot_urdf(varied)
    assert not list(tmp_path.glob("*.tmp"))
