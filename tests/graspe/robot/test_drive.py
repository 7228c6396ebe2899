"""The drive loop reaches a goal through any BaseController: the simulated base and the Spot adapter."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from graspe.errors import ParameterError
from graspe.interfaces import Odometry, Pose, Twist
from graspe.robot.drive import GoToGoal, drive_to_goal, wrap_angle
from harness.sim_base import SimBase, SimConfig
from harness.spot_sim.inprocess import simulated_spot
from scenarios.cli import main


def _odom(x: float, y: float, yaw: float) -> Odometry:
    return Odometry(0.0, Pose(x, y, 0.0, 0.0, 0.0, yaw), Twist())


def test_go_to_goal_turns_in_place_when_facing_away() -> None:
    """With the goal behind the robot the policy only turns (towards the goal); facing it, it drives."""
    policy = GoToGoal((-3.0, 0.1))
    behind = policy(_odom(0.0, 0.0, 0.0))
    assert behind.v_x == 0.0 and behind.w_z > 0.0
    ahead = GoToGoal((3.0, 0.0))(_odom(0.0, 0.0, 0.0))
    assert ahead.v_x == pytest.approx(0.8) and ahead.w_z == pytest.approx(0.0)
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    with pytest.raises(ParameterError, match="max_speed_mps"):
        GoToGoal((1.0, 0.0), max_speed_mps=0.0)


def test_drive_reaches_goal_on_the_simulated_base_in_lockstep() -> None:
    """In lockstep (wait = run_for) the ideal simulated base reaches a goal off to its side."""
    with SimBase(SimConfig(mode="ideal")) as base:
        result = drive_to_goal(base, (2.0, 1.5), wait=base.run_for, timeout_s=30.0)
        assert result.reached and result.reason == "reached"
        assert result.distance_to_goal_m <= 0.3
        assert result.path_length_m >= math.hypot(2.0, 1.5) - 0.3
        base.run_for(1.0)
        assert abs(base.odometry().twist.v_x) < 0.05  # stopped at the goal


def test_drive_gives_up_at_the_timeout_and_stops() -> None:
    """A goal out of reach within the timeout ends with reason 'timeout' and a stopped base."""
    with SimBase(SimConfig(mode="ideal")) as base:
        result = drive_to_goal(base, (50.0, 0.0), wait=base.run_for, timeout_s=2.0)
        assert not result.reached and result.reason == "timeout"
        base.run_for(1.0)
        assert abs(base.odometry().twist.v_x) < 0.05


@pytest.mark.slow
def test_graspe_drive_reaches_goal_through_the_spot_sdk(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """graspe drive connects to the simulated Spot through the SDK and reaches a goal 1.2 m off (JSON)."""
    with simulated_spot(tmp_path) as (sim, config):
        code = main(
            [
                "drive",
                "--spot",
                f"127.0.0.1:{sim.port}",
                "--ca",
                str(sim.ca_cert),
                "--username",
                config.username,
                "--password",
                config.password,
                "--goal",
                "1.5,0.5",
                "--timeout",
                "15",
                "--json",
            ]
        )
        result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert code == 0 and result["reached"]
        assert result["distance_to_goal_m"] <= 0.3
        assert not sim.spot.motors_on  # powered off safely at the end
