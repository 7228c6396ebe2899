"""The simulated Spot speaks the Spot API as the unmodified SDK client expects it."""

from __future__ import annotations

import math
import time
from pathlib import Path

import bosdyn.client
import pytest
from bosdyn.api import robot_state_pb2
from bosdyn.client.auth import InvalidLoginError, InvalidTokenError
from bosdyn.client.exceptions import UnauthenticatedError
from bosdyn.client.frame_helpers import get_odom_tform_body, validate_frame_tree_snapshot
from bosdyn.client.robot_command import RobotCommandBuilder
from bosdyn.client.robot_state import RobotStateClient
from bosdyn.util import duration_to_seconds
from spot_sim_helpers import CLOCK_OFFSET_S, PASSWORD, USER, Driver, HeaderCheck, sdk_robot, wait_until

from harness.spot_sim.server import SpotSimServer


def test_standard_flow_answers_every_call_with_code_ok(sim: SpotSimServer) -> None:
    """Auth, directory, time sync, e-stop, lease, power, stand, velocity, state and safe power off all
    complete, and every response header says CODE_OK."""
    headers = HeaderCheck()
    robot = sdk_robot(sim, headers)
    driver = Driver(robot)
    try:
        for _ in range(5):
            driver.velocity(0.3)
            time.sleep(0.1)
        state = driver.state.get_robot_state(timeout=5)
        assert state.power_state.motor_power_state == robot_state_pb2.PowerState.STATE_ON
        robot.power_off(cut_immediately=False, timeout_sec=5, update_frequency=50)
        assert not robot.is_powered_on()
    finally:
        driver.close()
    assert headers.seen > 20
    assert headers.bad == []


def test_time_sync_estimates_the_robot_clock_offset(sim: SpotSimServer) -> None:
    """The SDK's time sync finds the robot's 1000 s clock offset to within 10 ms."""
    robot = sdk_robot(sim)
    try:
        skew_s = duration_to_seconds(robot.time_sync.get_robot_clock_skew())
        assert skew_s == pytest.approx(CLOCK_OFFSET_S, abs=0.01)
    finally:
        robot._shutdown()


def test_wrong_password_is_refused(sim: SpotSimServer) -> None:
    """A wrong password gets STATUS_INVALID_LOGIN, which the SDK raises as InvalidLoginError."""
    sdk = bosdyn.client.create_standard_sdk("wrong-password", cert_resource_glob=str(sim.ca_cert))
    robot = sdk.create_robot("127.0.0.1")
    robot.update_secure_channel_port(sim.port)
    with pytest.raises(InvalidLoginError):
        robot.authenticate(USER, PASSWORD + "x", timeout=5)


def test_calls_without_a_valid_token_are_refused(sim: SpotSimServer) -> None:
    """A forged token is refused with UNAUTHENTICATED on the services and INVALID_TOKEN on re-mint."""
    robot = sdk_robot(sim)
    try:
        state_client = robot.ensure_client(RobotStateClient.default_service_name)
        state_client.get_robot_state(timeout=5)  # the real token works
        real = robot.user_token
        robot.user_token = "forged-token"
        with pytest.raises(UnauthenticatedError):
            state_client.get_robot_state(timeout=5)
        with pytest.raises(InvalidTokenError):
            robot.authenticate_with_token("forged-token", timeout=5)
        robot.authenticate_with_token(real, timeout=5)  # a valid token is re-minted
        state_client.get_robot_state(timeout=5)
    finally:
        robot._shutdown()


def test_robot_state_has_a_single_rooted_frame_tree_with_the_body_pose(sim: SpotSimServer) -> None:
    """The state's frame tree validates as one tree and odom_tform_body and the odom velocity are the
    simulated body's."""
    robot = sdk_robot(sim)
    driver = Driver(robot)
    try:
        for _ in range(8):
            driver.velocity(0.6, 0.0, 0.5)
            time.sleep(0.1)
        state = driver.state.get_robot_state(timeout=5)
        with sim.spot.lock:
            body = sim.spot.body.body_state()
        ks = state.kinematic_state
        assert validate_frame_tree_snapshot(ks.transforms_snapshot)
        tform = get_odom_tform_body(ks.transforms_snapshot)
        assert (tform.x, tform.y) == pytest.approx(tuple(body.position[:2]), abs=0.05)
        assert tform.rot.to_yaw() == pytest.approx(body.rpy[2], abs=0.05)
        vel = ks.velocity_of_body_in_odom
        assert math.hypot(vel.linear.x, vel.linear.y) == pytest.approx(0.6, abs=0.05)
        assert vel.angular.z == pytest.approx(0.5, abs=0.05)
        software = [e for e in state.estop_states if e.type == robot_state_pb2.EStopState.TYPE_SOFTWARE]
        assert software and all(e.state == robot_state_pb2.EStopState.STATE_NOT_ESTOPPED for e in software)
    finally:
        driver.close()


def test_stand_feedback_reports_standing_and_velocity_feedback_times_out(sim: SpotSimServer) -> None:
    """blocking_stand ends on STATUS_IS_STANDING; a velocity command's feedback turns from PROCESSING to
    COMMAND_TIMED_OUT after its end time, and an older command reads COMMAND_OVERRIDDEN."""
    from bosdyn.api import basic_command_pb2

    status = basic_command_pb2.RobotCommandFeedbackStatus
    robot = sdk_robot(sim)
    driver = Driver(robot)
    try:
        first = driver.velocity(0.2, expiry_s=0.3)
        second = driver.velocity(0.2, expiry_s=0.3)
        fb = driver.command.robot_command_feedback(first, timeout=5)
        assert (
            fb.feedback.synchronized_feedback.mobility_command_feedback.status
            == status.STATUS_COMMAND_OVERRIDDEN
        )
        fb = driver.command.robot_command_feedback(second, timeout=5)
        assert fb.feedback.synchronized_feedback.mobility_command_feedback.status == status.STATUS_PROCESSING
        time.sleep(0.4)
        fb = driver.command.robot_command_feedback(second, timeout=5)
        assert (
            fb.feedback.synchronized_feedback.mobility_command_feedback.status
            == status.STATUS_COMMAND_TIMED_OUT
        )
        stand_id = driver.command.robot_command(RobotCommandBuilder.synchro_stand_command(), timeout=5)
        fb = driver.command.robot_command_feedback(stand_id, timeout=5)
        stand = fb.feedback.synchronized_feedback.mobility_command_feedback.stand_feedback
        assert stand.status == basic_command_pb2.StandCommand.Feedback.STATUS_IS_STANDING
    finally:
        driver.close()


def test_safe_power_off_sits_then_cuts_power(sim: SpotSimServer) -> None:
    """Safe power off stops the moving robot, and motor power goes off only once it is at rest."""
    robot = sdk_robot(sim)
    driver = Driver(robot)
    try:
        for _ in range(6):
            driver.velocity(0.8)
            time.sleep(0.1)
        t0 = sim.spot.clock.now()
        robot.power_off(cut_immediately=False, timeout_sec=5, update_frequency=50)
        trace = sim.spot.trace(t0)
        off = next(s for s in trace if not s.motors_on)
        assert off.speed_mps < 0.02
        assert any(s.speed_mps > 0.3 for s in trace if s.motors_on)
        assert wait_until(lambda: sim.spot.posture == "sitting", 1.0)
    finally:
        driver.close()


def test_directory_lists_every_service_with_its_authority(sim: SpotSimServer) -> None:
    """ListServiceEntries names each service the standard flow uses under a *.spot.robot authority, and
    GetServiceEntry answers one by name or says it does not exist."""
    from bosdyn.client.directory import DirectoryClient, NonexistentServiceError

    robot = sdk_robot(sim)
    try:
        directory = robot.ensure_client(DirectoryClient.default_service_name)
        entries = {e.name: e for e in directory.list(timeout=5)}
        needed = {
            "auth",
            "directory",
            "robot-id",
            "time-sync",
            "lease",
            "estop",
            "power",
            "robot-state",
            "robot-command",
        }
        assert needed <= set(entries)
        assert all(e.authority.endswith(".spot.robot") for e in entries.values())
        assert directory.get_entry("robot-command", timeout=5).type == "bosdyn.api.RobotCommandService"
        with pytest.raises(NonexistentServiceError):
            directory.get_entry("arm-surface-contact", timeout=5)
    finally:
        robot._shutdown()


def test_a_robot_in_a_world_is_driven_like_the_flat_ground_one(tmp_path: Path) -> None:
    """With a world body (SimWorld, a rock off to the side) the SDK flow drives the robot from the start
    pose it was given, and the e-stop halts it."""
    from harness.spot_sim.body import world_body
    from harness.spot_sim.inprocess import simulated_spot
    from harness.worlds.objects import Tag, WorldObject
    from harness.worlds.world import World

    world = World((WorldObject(Tag.ROCK, "box", (3.0, 3.0, 0.3), (0.3, 0.3, 0.3)),), bounds=(-5, 5, -5, 5))
    factory = lambda: world_body(world, "ideal", 0, (1.0, -1.0, math.pi / 2))  # noqa: E731
    with simulated_spot(tmp_path, username=USER, password=PASSWORD, body_factory=factory) as (sim, _):
        robot = sdk_robot(sim)
        driver = Driver(robot)
        try:
            for _ in range(6):
                driver.velocity(0.5)
                time.sleep(0.1)
            last = sim.spot.trace()[-1]
            assert last.x == pytest.approx(1.0, abs=0.05) and last.y > -0.9  # walked along +y (yaw 90 deg)
            driver.estop.stop()
            assert wait_until(lambda: not sim.spot.motors_on and sim.spot.at_rest(), 1.0)
        finally:
            driver.close()
