"""Sensor poses: reading a mount link from PyBullet, and expressing it in the footprint frame.

The footprint frame (graspe's :class:`~graspe.interfaces.MountPose`) lies on the ground (z = 0) below
the body, x along the body's heading, z up. A sensor's mount pose in it therefore carries the body's
height, roll and pitch at the capture, as a real robot's TF tree would.
"""

from __future__ import annotations

import math

import numpy as np
from pybullet_utils.bullet_client import BulletClient

from graspe.interfaces import MountPose

__all__ = ["SensorPose", "link_pose", "mount_in_footprint", "rotation_rpy", "yaw_of"]


class SensorPose:
    """A sensor frame in the world: origin ``position`` (3,) [m] and rotation ``rotation`` (3, 3).

    The rotation's columns are the sensor's x (optical axis / azimuth zero), y (left) and z (up) axes
    in the world frame.
    """

    __slots__ = ("position", "rotation")

    def __init__(self, position: np.ndarray, rotation: np.ndarray) -> None:
        self.position = np.asarray(position, dtype=np.float64)
        self.rotation = np.asarray(rotation, dtype=np.float64)


def link_pose(client: BulletClient, body: int, link: int | None) -> SensorPose:
    """World pose of a link frame (``None`` or -1: the base frame)."""
    if link is None or link < 0:
        pos, quat = client.getBasePositionAndOrientation(body)
    else:
        state = client.getLinkState(body, link, computeForwardKinematics=True)
        pos, quat = state[4], state[5]
    rot = np.asarray(client.getMatrixFromQuaternion(quat), dtype=np.float64).reshape(3, 3)
    return SensorPose(np.asarray(pos), rot)


def rotation_rpy(rotation: np.ndarray) -> tuple[float, float, float]:
    """Intrinsic Z-Y-X angles ``(roll, pitch, yaw)`` of ``rotation = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r = rotation
    pitch = math.asin(max(-1.0, min(1.0, -float(r[2, 0]))))
    roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
    yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    return roll, pitch, yaw


def yaw_of(rotation: np.ndarray) -> float:
    """Heading of a frame: the yaw of its x axis projected on the ground."""
    return math.atan2(float(rotation[1, 0]), float(rotation[0, 0]))


def mount_in_footprint(sensor: SensorPose, base_xy: tuple[float, float], base_yaw: float) -> MountPose:
    """The sensor's pose in the footprint frame at ``(base_xy, 0)`` with heading ``base_yaw``."""
    c, s = math.cos(base_yaw), math.sin(base_yaw)
    rz_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    offset = sensor.position - np.array([base_xy[0], base_xy[1], 0.0])
    p = rz_t @ offset
    roll, pitch, yaw = rotation_rpy(rz_t @ sensor.rotation)
    return MountPose(float(p[0]), float(p[1]), float(p[2]), roll, pitch, yaw)
