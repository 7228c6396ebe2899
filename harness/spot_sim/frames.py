"""The frame tree of the simulated Spot's robot state (``KinematicState.transforms_snapshot``)."""

from __future__ import annotations

import numpy as np
from bosdyn.api import geometry_pb2
from bosdyn.client.math_helpers import Quat, SE3Pose


def _quat_zyx(roll: float, pitch: float, yaw: float) -> Quat:
    return Quat.from_yaw(yaw) * Quat.from_pitch(pitch) * Quat.from_roll(roll)


def fill_frame_tree(snapshot: geometry_pb2.FrameTreeSnapshot, position: np.ndarray, rpy: np.ndarray) -> None:
    """A single-rooted frame tree as Spot's: ``body`` is the root; ``odom``, ``vision`` and
    ``flat_body`` hang from it (odom and vision coincide: the simulated odometry does not drift)."""
    x, y, z = (float(c) for c in position)
    roll, pitch, yaw = (float(a) for a in rpy)
    odom_tform_body = SE3Pose(x, y, z, _quat_zyx(roll, pitch, yaw))
    odom_tform_flat = SE3Pose(x, y, z, Quat.from_yaw(yaw))
    body_tform_odom = odom_tform_body.inverse()
    body_tform_flat = body_tform_odom * odom_tform_flat
    edges = snapshot.child_to_parent_edge_map
    edges["body"].parent_frame_name = ""
    edges["body"].parent_tform_child.rotation.w = 1.0
    for name in ("odom", "vision"):
        edges[name].parent_frame_name = "body"
        edges[name].parent_tform_child.CopyFrom(body_tform_odom.to_proto())
    edges["flat_body"].parent_frame_name = "body"
    edges["flat_body"].parent_tform_child.CopyFrom(body_tform_flat.to_proto())
