"""The adapter's pure parts: SDK errors become graspe's, robot state becomes graspe odometry."""

from __future__ import annotations

import math

import pytest
from bosdyn.api import auth_pb2, geometry_pb2, lease_pb2, robot_command_pb2, robot_state_pb2
from bosdyn.client import auth as sdk_auth
from bosdyn.client import exceptions as sdk_exc
from bosdyn.client import lease as sdk_lease
from bosdyn.client import power as sdk_power
from bosdyn.client import robot_command as sdk_command
from bosdyn.client.math_helpers import Quat, SE3Pose

from graspe.errors import (
    GraspeError,
    SpotAuthError,
    SpotCommandError,
    SpotConnectionError,
    SpotError,
    SpotEstopError,
    SpotLeaseError,
)
from graspe.robot.spot import odometry_from_state, quaternion_to_rpy
from graspe.robot.spot_errors import sdk_call, translate


class _FakeRpcError(Exception):
    """Stands in for a grpc.RpcError wrapped by the SDK (only ``details()`` is read)."""

    def __init__(self, details: str) -> None:
        super().__init__(details)
        self._details = details

    def details(self) -> str:
        return self._details


@pytest.mark.parametrize(
    ("exc", "expected", "words"),
    [
        (sdk_auth.InvalidLoginError(auth_pb2.GetAuthTokenResponse()), SpotAuthError, "user name or password"),
        (sdk_exc.UnauthenticatedError(_FakeRpcError("401")), SpotAuthError, "user token"),
        (
            sdk_lease.ResourceAlreadyClaimedError(
                lease_pb2.AcquireLeaseResponse(lease_owner=lease_pb2.LeaseOwner(client_name="tablet"))
            ),
            SpotLeaseError,
            "tablet",
        ),
        (
            sdk_exc.LeaseUseError(
                robot_command_pb2.RobotCommandResponse(),
                lease_pb2.LeaseUseResult(status=lease_pb2.LeaseUseResult.STATUS_OLDER),
            ),
            SpotLeaseError,
            "STATUS_OLDER",
        ),
        (sdk_power.EstoppedError(None, "estopped"), SpotEstopError, "e-stopped"),
        (sdk_command.NotPoweredOnError(robot_command_pb2.RobotCommandResponse()), SpotCommandError, "motors"),
        (
            sdk_command.ExpiredError(robot_command_pb2.RobotCommandResponse(message="0.2 s in the past")),
            SpotCommandError,
            "0.2 s in the past",
        ),
        (
            sdk_exc.UnableToConnectToRobotError(
                _FakeRpcError("Tls handshake failed: CERTIFICATE_VERIFY_FAILED")
            ),
            SpotConnectionError,
            "TLS handshake failed",
        ),
        (sdk_exc.TimedOutError(_FakeRpcError("deadline")), SpotConnectionError, "in time"),
        (ConnectionRefusedError("refused"), SpotConnectionError, "refused"),
    ],
    ids=lambda v: type(v).__name__ if isinstance(v, BaseException) else None,
)
def test_sdk_errors_become_graspe_errors(exc: BaseException, expected: type, words: str) -> None:
    """Each SDK failure maps to the graspe exception a caller can act on, with the cause kept."""
    err = translate("operation", exc)
    assert type(err) is expected and isinstance(err, GraspeError)
    assert err.cause is exc and err.operation == "operation"
    assert words in str(err)


def test_sdk_call_chains_the_cause() -> None:
    """An SDK exception leaving an sdk_call block is raised as a SpotError whose __cause__ is the SDK's."""
    original = sdk_auth.InvalidLoginError(auth_pb2.GetAuthTokenResponse())
    with pytest.raises(SpotAuthError) as info:
        with sdk_call("authenticate"):
            raise original
    assert info.value.__cause__ is original
    with pytest.raises(SpotError, match="already"):  # our own errors pass through unchanged
        with sdk_call("x"):
            raise SpotError("y", "already translated")


def test_quaternion_to_rpy_inverts_zyx_composition() -> None:
    """Roll, pitch, yaw are recovered from the quaternion qz(yaw) qy(pitch) qx(roll)."""
    roll, pitch, yaw = 0.1, -0.2, 2.5
    q = Quat.from_yaw(yaw) * Quat.from_pitch(pitch) * Quat.from_roll(roll)
    assert quaternion_to_rpy(q.w, q.x, q.y, q.z) == pytest.approx((roll, pitch, yaw), abs=1e-9)


def test_odometry_rotates_the_odom_velocity_into_the_body_frame() -> None:
    """A body facing +y (yaw 90 deg) moving along odom +y has a forward body twist; the pose comes from
    the frame tree whatever its root."""
    state = robot_state_pb2.RobotState()
    ks = state.kinematic_state
    odom_tform_body = SE3Pose(2.0, 3.0, 0.45, Quat.from_yaw(math.pi / 2))
    edges = ks.transforms_snapshot.child_to_parent_edge_map
    edges["body"].parent_frame_name = ""
    edges["odom"].parent_frame_name = "body"
    edges["odom"].parent_tform_child.CopyFrom(odom_tform_body.inverse().to_proto())
    ks.velocity_of_body_in_odom.linear.CopyFrom(geometry_pb2.Vec3(x=0.0, y=0.7, z=0.0))
    ks.velocity_of_body_in_odom.angular.CopyFrom(geometry_pb2.Vec3(z=0.3))
    odom = odometry_from_state(state, local_stamp_s=123.0)
    assert odom.stamp_s == 123.0
    assert (odom.pose.x, odom.pose.y, odom.pose.yaw) == pytest.approx((2.0, 3.0, math.pi / 2), abs=1e-9)
    assert odom.twist.as_tuple() == pytest.approx((0.7, 0.0, 0.3), abs=1e-9)
