"""Loading a registry robot into a PyBullet client, and reading its state back.

Always through a :class:`pybullet_utils.bullet_client.BulletClient`, never the global connection.
PyBullet reports the base pose and velocity of the base's centre of mass; :meth:`LoadedRobot.base_state`
converts them to the base *link* frame, the frame the kinematics (pinocchio) and the registry's
standing height refer to. For the Spot-like model the two coincide (its body's centre of mass is the
body origin); for the Unitree and ANYmal models they differ by a few centimetres.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from harness.errors import UrdfLoadError
from harness.robots.registry import RobotSpec

__all__ = ["BaseState", "LoadedRobot", "load_robot"]


class BaseState(NamedTuple):
    """Pose and twist of the base link frame, world frame.

    Attributes:
        position: (3,) [m].
        quaternion: (4,) x, y, z, w.
        linear_velocity: (3,) of the base link origin [m/s].
        angular_velocity: (3,) [rad/s].
    """

    position: np.ndarray
    quaternion: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray


@dataclass(frozen=True)
class LoadedRobot:
    """A robot in a PyBullet world, with the indices the harness needs.

    Attributes:
        client: The client the robot lives in.
        body_id: PyBullet body unique id.
        spec: The registry spec it was loaded from.
        joint_indices: PyBullet indices of the 12 leg joints, spec order.
        foot_links: PyBullet link indices of the 4 feet, FL, FR, HL, HR.
        camera_link: Link index of the camera mount, or None.
        lidar_link: Link index of the LiDAR mount, or None.
        joint_index: Joint name to PyBullet joint index, every joint of the body.
        link_index: Link name to PyBullet link index (the base link maps to -1).
        effort_limits: (12,) joint torque limits from the URDF [N m].
        velocity_limits: (12,) joint speed limits from the URDF [rad/s].
        q_lower: (12,) lower joint limits from the URDF [rad].
        q_upper: (12,) upper joint limits from the URDF [rad].
    """

    client: BulletClient
    body_id: int
    spec: RobotSpec
    joint_indices: tuple[int, ...]
    foot_links: tuple[int, int, int, int]
    camera_link: int | None
    lidar_link: int | None
    joint_index: Mapping[str, int]
    link_index: Mapping[str, int]
    effort_limits: tuple[float, ...]
    velocity_limits: tuple[float, ...]
    q_lower: tuple[float, ...]
    q_upper: tuple[float, ...]
    _inertial_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _inertial_orn: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def disable_default_motors(self) -> None:
        """Switch off PyBullet's default velocity motors on every movable joint (force 0).

        PyBullet starts each joint with a velocity motor holding it at zero speed; torque or custom PD
        control needs them off. Position control through ``setJointMotorControlArray`` replaces them
        for the joints it is called on, so this is only needed for torque control or passive joints.
        """
        movable = [
            j
            for j in self.joint_index.values()
            if self.client.getJointInfo(self.body_id, j)[2] != pybullet.JOINT_FIXED
        ]
        self.client.setJointMotorControlArray(
            self.body_id, movable, pybullet.VELOCITY_CONTROL, forces=[0.0] * len(movable)
        )

    def set_joint_positions(self, q12: Sequence[float], qd12: Sequence[float] | None = None) -> None:
        """Teleport the 12 leg joints (``resetJointState``; no dynamics).

        Args:
            q12: Joint angles (12,) [rad], spec order.
            qd12: Joint speeds (12,) [rad/s]; zero when None.
        """
        speeds = [0.0] * 12 if qd12 is None else [float(v) for v in qd12]
        for index, angle, speed in zip(self.joint_indices, q12, speeds, strict=True):
            self.client.resetJointState(self.body_id, index, float(angle), speed)

    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Leg joint angles and speeds.

        Returns:
            ``q`` (12,) [rad] and ``qd`` (12,) [rad/s], spec order.
        """
        states = self.client.getJointStates(self.body_id, self.joint_indices)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def joint_torques(self) -> np.ndarray:
        """Motor torques applied in the last step (12,) [N m], spec order (zero under torque control)."""
        states = self.client.getJointStates(self.body_id, self.joint_indices)
        return np.array([s[3] for s in states])

    def base_state(self) -> BaseState:
        """Pose and twist of the base link frame in the world frame (not of the centre of mass)."""
        c = self.client
        com_pos, com_orn = c.getBasePositionAndOrientation(self.body_id)
        inv_pos, inv_orn = c.invertTransform(self._inertial_pos, self._inertial_orn)
        pos, orn = c.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
        lin, ang = c.getBaseVelocity(self.body_id)
        position = np.array(pos)
        omega = np.array(ang)
        # v_link = v_com + omega x (p_link - p_com)
        linear = np.array(lin) + np.cross(omega, position - np.array(com_pos))
        return BaseState(position, np.array(orn), linear, omega)

    def foot_positions_world(self) -> np.ndarray:
        """Foot frame positions (4, 3) in the world frame [m] (link frames, not centres of mass)."""
        states = self.client.getLinkStates(self.body_id, self.foot_links, computeForwardKinematics=True)
        return np.array([s[4] for s in states])

    def foot_contacts(self, other_body: int | None = None) -> np.ndarray:
        """Which feet touch ``other_body`` (any body when None), after the last step.

        Returns:
            (4,) bool, FL, FR, HL, HR.
        """
        c = self.client
        result = np.zeros(4, dtype=bool)
        for leg, link in enumerate(self.foot_links):
            if other_body is None:
                points = c.getContactPoints(bodyA=self.body_id, linkIndexA=link)
            else:
                points = c.getContactPoints(bodyA=self.body_id, bodyB=other_body, linkIndexA=link)
            result[leg] = len(points) > 0
        return result


def _index_maps(client: BulletClient, body_id: int) -> tuple[dict[str, int], dict[str, int]]:
    joints: dict[str, int] = {}
    links: dict[str, int] = {client.getBodyInfo(body_id)[0].decode("utf-8"): -1}
    for j in range(client.getNumJoints(body_id)):
        info = client.getJointInfo(body_id, j)
        joints[info[1].decode("utf-8")] = j
        links[info[12].decode("utf-8")] = j
    return joints, links


def load_robot(
    client: BulletClient,
    spec: RobotSpec,
    base_position: Sequence[float] | None = None,
    yaw: float = 0.0,
    fixed_base: bool = False,
    foot_friction: float = 1.0,
    self_collision: bool = False,
    visual_shapes: bool = True,
) -> LoadedRobot:
    """Load a registry robot, stand it at its standing angles, and index it.

    Args:
        client: PyBullet client (never the global connection).
        spec: The robot.
        base_position: World position of the base link origin [m]; ``(0, 0, standing height)`` when
            None, which puts the standing feet on a ground plane at z = 0.
        yaw: Heading of the base about the world z axis [rad].
        fixed_base: Fix the base in the world (for kinematic checks).
        foot_friction: Lateral friction coefficient of the foot links.
        self_collision: Let the robot's own links collide (PyBullet's
            ``URDF_USE_SELF_COLLISION_EXCLUDE_PARENT``); off by default, as on most quadruped models.
        visual_shapes: Load the visual meshes (needed for camera images); without them loading the
            mesh-heavy example-robot-data models is 10-100x faster.

    Returns:
        The loaded robot, joints at ``spec.stand_q`` with zero velocity.

    Raises:
        UrdfLoadError: if the file is missing, PyBullet cannot load it, or a spec joint or link is absent.
    """
    path = Path(spec.urdf_path)
    if not path.is_file():
        raise UrdfLoadError(str(path), "file not found")
    position = (
        (0.0, 0.0, spec.standing_height_m) if base_position is None else tuple(map(float, base_position))
    )
    if len(position) != 3:
        raise ValueError(f"Expected base_position of length 3 (got {len(position)})")
    orientation = (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
    flags = pybullet.URDF_USE_INERTIA_FROM_FILE
    if self_collision:
        flags |= pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
    if not visual_shapes:
        flags |= pybullet.URDF_IGNORE_VISUAL_SHAPES
    try:
        body_id = client.loadURDF(
            str(path),
            basePosition=position,
            baseOrientation=orientation,
            useFixedBase=fixed_base,
            flags=flags,
        )
    except pybullet.error as exc:
        raise UrdfLoadError(str(path), f"pybullet: {exc}") from exc
    joints, links = _index_maps(client, body_id)

    def _require(table: Mapping[str, int], name: str, kind: str) -> int:
        if name not in table:
            client.removeBody(body_id)
            raise UrdfLoadError(str(path), f"no {kind} named {name!r}")
        return table[name]

    _require(links, spec.base_link, "base link")
    joint_indices = tuple(_require(joints, name, "joint") for name in spec.leg_joints)
    feet = tuple(_require(links, name, "foot link") for name in spec.foot_frames)
    camera = _require(links, spec.camera_link, "camera link") if spec.camera_link else None
    lidar = _require(links, spec.lidar_link, "lidar link") if spec.lidar_link else None

    infos = [client.getJointInfo(body_id, j) for j in joint_indices]
    for j, angle in zip(joint_indices, spec.stand_q, strict=True):
        client.resetJointState(body_id, j, float(angle), 0.0)
    for link in feet:
        client.changeDynamics(body_id, link, lateralFriction=float(foot_friction))
    dynamics = client.getDynamicsInfo(body_id, -1)
    return LoadedRobot(
        client=client,
        body_id=body_id,
        spec=spec,
        joint_indices=joint_indices,
        foot_links=(feet[0], feet[1], feet[2], feet[3]),
        camera_link=camera,
        lidar_link=lidar,
        joint_index=MappingProxyType(joints),
        link_index=MappingProxyType(links),
        effort_limits=tuple(float(i[10]) for i in infos),
        velocity_limits=tuple(float(i[11]) for i in infos),
        q_lower=tuple(float(i[8]) for i in infos),
        q_upper=tuple(float(i[9]) for i in infos),
        _inertial_pos=tuple(dynamics[3]),
        _inertial_orn=tuple(dynamics[4]),
    )
