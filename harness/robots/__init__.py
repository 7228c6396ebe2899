"""Robots of the harness: the Spot-like model, the robot registry, leg kinematics and loading.

Typical use::

    spec = get_robot("spot")
    kin = LegKinematics.from_spec(spec)            # pinocchio, base frame
    robot = load_robot(client, spec)               # PyBullet, standing on z = 0
    q = kin.inverse_kinematics(foot_targets, q_prev)

The gait controller lives in :mod:`harness.robots.gait` and is imported from there.
"""

from harness.robots.kinematics import LEG_LABELS, LegKinematics
from harness.robots.loading import BaseState, LoadedRobot, load_robot
from harness.robots.registry import RobotSpec, get_robot, robot_names
from harness.robots.spot_model import (
    LEG_NAMES,
    SpotParams,
    build_spot_urdf,
    spot_joint_names,
    write_spot_urdf,
)
from harness.robots.urdf import (
    RobotDataNotFoundError,
    default_cache_dir,
    example_robot_data_dir,
    parse_srdf_group_state,
    patch_urdf,
    write_cached_text,
)

__all__ = [
    "LEG_LABELS",
    "LEG_NAMES",
    "BaseState",
    "LegKinematics",
    "LoadedRobot",
    "RobotDataNotFoundError",
    "RobotSpec",
    "SpotParams",
    "build_spot_urdf",
    "default_cache_dir",
    "example_robot_data_dir",
    "get_robot",
    "load_robot",
    "parse_srdf_group_state",
    "patch_urdf",
    "robot_names",
    "spot_joint_names",
    "write_cached_text",
    "write_spot_urdf",
]
