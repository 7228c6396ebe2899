"""Velocity commands on the simulated Spot: end times, time sync, limits, the robot-side expiry."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from bosdyn.api import geometry_pb2, robot_command_pb2
from bosdyn.api.spot import robot_command_pb2 as spot_command_pb2
from bosdyn.client.robot_command import RobotCommandBuilder
from spot_sim_helpers import PASSWORD, USER, Driver, end_time_in, raw_robot_command, sdk_robot, wait_until

from harness.spot_sim.inprocess import simulated_spot
from harness.spot_sim.server import SpotSimServer

_RC = robot_command_pb2.RobotCommandResponse


def _velocity(
    v_x: float, end_time: object | None = None, frame: str = "body", params: object = None
) -> object:
    cmd = RobotCommandBuilder.synchro_velocity_command(v_x, 0.0, 0.0, params=params, frame_name=frame)
    if end_time is not None:
        cmd.synchronized_command.mobility_command.se2_velocity_request.end_time.CopyFrom(end_time)
    return cmd


def _moving_then(sim: SpotSimServer, driver: Driver) -> float:
    """Drive at 0.5 m/s for 0.5 s; returns the robot-clock time after."""
    for _ in range(5):
        driver.velocity(0.5)
        time.sleep(0.1)
    return sim.spot.clock.now()


def _at_rest_after(sim: SpotSimServer, t_robot: float, settle_s: float) -> bool:
    samples = [s for s in sim.spot.trace(t_robot + settle_s)]
    return bool(samples) and all(s.speed_mps < 0.02 for s in samples)


def test_refused_velocity_commands_say_why_and_stop_the_robot(sim: SpotSimServer) -> None:
    """A velocity command without time sync or end time, expired, too distant or in an unknown frame is
    refused with its status and a message; a refusal stops the moving robot."""
    robot = sdk_robot(sim)
    driver = Driver(robot)
    try:
        cases = [
            (_RC.STATUS_NO_TIMESYNC, _velocity(0.5, end_time_in(robot, 0.6)), "not-a-synchronised-clock"),
            (_RC.STATUS_INVALID_REQUEST, _velocity(0.5), None),
            (_RC.STATUS_EXPIRED, _velocity(0.5, end_time_in(robot, -0.2)), None),
            (_RC.STATUS_TOO_DISTANT, _velocity(0.5, end_time_in(robot, 60.0)), None),
            (_RC.STATUS_UNKNOWN_FRAME, _velocity(0.5, end_time_in(robot, 0.6), frame="hand"), None),
        ]
        for expected, command, clock_id in cases:
            response = raw_robot_command(robot, command, clock_identifier=clock_id)
            assert response.status == expected, response
            assert response.message
        t_robot = _moving_then(sim, driver)
        response = raw_robot_command(robot, _velocity(0.5, end_time_in(robot, -0.2)))
        assert response.status == _RC.STATUS_EXPIRED
        time.sleep(0.5)
        assert _at_rest_after(sim, t_robot, 0.3)
    finally:
        driver.close()


def test_velocity_beyond_the_robot_limit_is_clamped_with_a_message(sim: SpotSimServer) -> None:
    """A 3 m/s command is accepted at the robot's 1.6 m/s cap and the response says it was clamped."""
    robot = sdk_robot(sim)
    driver = Driver(robot)
    try:
        for i in range(12):
            response = raw_robot_command(robot, _velocity(3.0, end_time_in(robot, 0.6)))
            assert response.status == _RC.STATUS_OK
            if i == 0:
                assert "clamped" in response.message and "3.0" in response.message
            time.sleep(0.05)
        speeds = [s.twist.v_x for s in sim.spot.trace()]
        assert max(speeds) == pytest.approx(1.6, abs=0.02)
    finally:
        driver.close()


def test_velocity_is_capped_by_the_commands_vel_limit(sim: SpotSimServer) -> None:
    """MobilityParams.vel_limit caps the speed below the robot's own limit."""
    params = spot_command_pb2.MobilityParams(
        vel_limit=geometry_pb2.SE2VelocityLimit(
            max_vel=geometry_pb2.SE2Velocity(linear=geometry_pb2.Vec2(x=0.4, y=0.2), angular=0.5)
        )
    )
    robot = sdk_robot(sim)
    driver = Driver(robot)
    try:
        for _ in range(10):
            response = raw_robot_command(robot, _velocity(1.0, end_time_in(robot, 0.6), params=params))
            assert response.status == _RC.STATUS_OK and "clamped" in response.message
            time.sleep(0.05)
        assert max(s.twist.v_x for s in sim.spot.trace()) == pytest.approx(0.4, abs=0.01)
    finally:
        driver.close()


@pytest.mark.slow
def test_robot_stops_by_itself_when_commands_stop_arriving(sim: SpotSimServer) -> None:
    """After the last command's end time the robot is at rest within 0.3 s, without any stop command."""
    robot = sdk_robot(sim)
    driver = Driver(robot)
    try:
        for _ in range(7):
            driver.velocity(0.8)
            time.sleep(0.1)
        end = sim.spot.last_velocity_end_s
        assert end is not None
        assert wait_until(lambda: sim.spot.clock.now() > end + 0.5, 2.0)
        before = [s for s in sim.spot.trace() if s.robot_s < end - 0.1]
        assert before[-1].speed_mps > 0.75
        after = [s for s in sim.spot.trace(end + 0.3)]
        assert after and all(s.speed_mps < 0.02 for s in after)
    finally:
        driver.close()


def test_commands_are_refused_while_motors_are_off(sim: SpotSimServer) -> None:
    """Before power-on a velocity command is refused with STATUS_NOT_POWERED_ON."""
    from bosdyn.client.lease import LeaseClient

    robot = sdk_robot(sim)
    try:
        robot.ensure_client(LeaseClient.default_service_name).acquire()
        response = raw_robot_command(robot, _velocity(0.5, end_time_in(robot, 0.6)))
        assert response.status == _RC.STATUS_NOT_POWERED_ON
    finally:
        robot._shutdown()


def test_a_velocity_command_stands_a_sitting_robot_up_first(tmp_path: Path) -> None:
    """A velocity command to a powered but sitting robot is accepted, and it walks once it stands."""
    from bosdyn.client.lease import LeaseClient

    with simulated_spot(tmp_path, username=USER, password=PASSWORD, require_estop=False) as (sim, _):
        robot = sdk_robot(sim)
        try:
            robot.ensure_client(LeaseClient.default_service_name).acquire()
            robot.power_on(timeout_sec=5, update_frequency=50)
            assert sim.spot.posture == "sitting"
            response = raw_robot_command(robot, _velocity(0.5, end_time_in(robot, 1.0)))
            assert response.status == _RC.STATUS_OK
            assert wait_until(lambda: sim.spot.posture == "standing", 1.0)
            assert wait_until(lambda: any(s.speed_mps > 0.4 for s in sim.spot.trace()), 1.0)
        finally:
            robot._shutdown()
