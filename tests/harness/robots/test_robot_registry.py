"""Tests of the robot registry and of the URDF helpers behind it."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from harness.errors import UnknownRobotError, UrdfLoadError
from harness.robots import registry
from harness.robots import urdf as urdf_module
from harness.robots.kinematics import LegKinematics
from harness.robots.registry import get_robot, robot_names
from harness.robots.urdf import (
    RobotDataNotFoundError,
    example_robot_data_dir,
    parse_srdf_group_state,
    patch_urdf,
)

ROBOTS = robot_names()


def _mass(link: ET.Element) -> float:
    mass = link.find("inertial/mass")
    assert mass is not None, f"link {link.get('name')} has no inertial mass"
    return float(mass.get("value", "nan"))


def test_registry_offers_spot_and_example_robot_data_quadrupeds() -> None:
    """The registry lists spot first and holds go2 and anymal_c."""
    assert ROBOTS[0] == "spot"
    assert {"go2", "anymal_c"} <= set(ROBOTS)


def test_unknown_robot_lists_known_names() -> None:
    """An unknown name raises UnknownRobotError whose message lists every known robot."""
    with pytest.raises(UnknownRobotError) as info:
        get_robot("spto")
    assert info.value.known == ROBOTS
    for name in ROBOTS:
        assert name in str(info.value)


@pytest.mark.parametrize("name", ROBOTS)
def test_spec_is_complete(name: str) -> None:
    """Each spec names 12 joints, 4 feet, standing angles within limits and a positive height."""
    spec = get_robot(name)
    kin = LegKinematics.from_spec(spec)
    assert spec.urdf_path.is_file()
    assert len(spec.leg_joints) == 12 and len(set(spec.leg_joints)) == 12
    assert len(spec.foot_frames) == 4
    q = np.array(spec.stand_q)
    assert np.all(q >= kin.q_lower) and np.all(q <= kin.q_upper)
    assert spec.standing_height_m == pytest.approx(kin.standing_height_m)
    assert 0.15 < spec.standing_height_m < 0.8
    assert get_robot(name) is spec


@pytest.mark.parametrize("name", ROBOTS)
def test_standing_feet_are_left_right_symmetric(name: str) -> None:
    """At the standing angles the feet form a left/right mirror pair, all at one height."""
    kin = LegKinematics.from_spec(get_robot(name))
    feet = kin.nominal_foot_positions
    np.testing.assert_allclose(feet[0::2, 1], -feet[1::2, 1], atol=1e-6)
    np.testing.assert_allclose(feet[:, 2], feet[0, 2], atol=1e-6)
    assert np.all(feet[:2, 0] > feet[2:, 0])


def test_only_spot_carries_sensor_mounts() -> None:
    """Spot names its camera and lidar links; the other robots carry None."""
    spot = get_robot("spot")
    assert (spot.camera_link, spot.lidar_link) == ("camera_link", "lidar_link")
    for name in ROBOTS[1:]:
        spec = get_robot(name)
        assert spec.camera_link is None and spec.lidar_link is None


def test_patched_urdf_has_absolute_existing_meshes() -> None:
    """The cached go2 URDF names every mesh by an absolute path that exists."""
    root = ET.parse(get_robot("go2").urdf_path).getroot()
    meshes = [m.get("filename", "") for m in root.iter("mesh")]
    assert meshes
    for filename in meshes:
        assert Path(filename).is_absolute() and Path(filename).is_file()


def test_patch_gives_inertial_to_links_without_one(tmp_path: Path) -> None:
    """A link without <inertial> gets an explicit one (tiny mass for the root, zero otherwise)."""
    source = tmp_path / "bare.urdf"
    source.write_text(
        '<robot name="r"><link name="base"/><link name="tip"/>'
        '<joint name="j" type="fixed"><parent link="base"/><child link="tip"/></joint></robot>'
    )
    root = ET.fromstring(patch_urdf(source, ()))
    masses = {link.get("name"): _mass(link) for link in root.iter("link")}
    assert masses == {"base": urdf_module.PLACEHOLDER_ROOT_MASS_KG, "tip": 0.0}


def test_patch_reports_missing_mesh(tmp_path: Path) -> None:
    """A mesh URI that resolves nowhere raises UrdfLoadError naming the file and the URI."""
    source = tmp_path / "broken.urdf"
    source.write_text(
        '<robot name="r"><link name="base"><visual><geometry>'
        '<mesh filename="package://nowhere/leg.stl"/></geometry></visual></link></robot>'
    )
    with pytest.raises(UrdfLoadError) as info:
        patch_urdf(source, (tmp_path,))
    assert info.value.path == str(source)
    assert "package://nowhere/leg.stl" in info.value.reason


def test_missing_example_robot_data_is_a_clear_error(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Without example-robot-data the error says which package to install and where it looked."""
    monkeypatch.setattr(urdf_module, "_erd_candidates", lambda: [tmp_path / "absent"])
    with pytest.raises(RobotDataNotFoundError, match="example-robot-data") as info:
        example_robot_data_dir()
    assert str(tmp_path / "absent") in info.value.searched


def test_srdf_standing_state_is_read() -> None:
    """The go2 SRDF's standing state gives one angle per leg joint, root joint skipped."""
    srdf = example_robot_data_dir() / "go2_description" / "srdf" / "go2.srdf"
    state = parse_srdf_group_state(srdf, "standing")
    assert len(state) == 12 and "root_joint" not in state
    assert state["FL_thigh_joint"] == pytest.approx(0.785)
    with pytest.raises(UrdfLoadError, match="no group_state"):
        parse_srdf_group_state(srdf, "sitting")


def test_registry_rewrites_a_deleted_cache_file(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """If the cached URDF disappears, get_robot writes it again instead of handing out a dead path."""
    monkeypatch.setenv(urdf_module.CACHE_DIR_ENV, str(tmp_path))
    registry._cached.cache_clear()  # specs built from here on use the private cache directory
    try:
        spec = get_robot("spot")
        assert spec.urdf_path.is_relative_to(tmp_path.resolve())
        spec.urdf_path.unlink()
        again = get_robot("spot")
        assert again.urdf_path.is_file()
        assert again.urdf_path == spec.urdf_path
    finally:
        registry._cached.cache_clear()
