"""Properties of the simulated base: command contract, determinism, safety, walking."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from graspe.errors import CommandClampedWarning, InvalidCommandError, ParameterError
from graspe.interfaces import BaseController, Twist, VelocityCommand
from graspe.planner.shaping import CommandStreamer
from harness.sim_base import SimBase, SimConfig


def _walk(config: SimConfig, target: Twist, duration_s: float) -> SimBase:
    base = SimBase(config)
    period = base.clock.declare("command stream", 0.05)
    streamer = CommandStreamer(base)
    streamer.set_target(target)
    for _ in range(base.clock.steps_until(duration_s)):
        if base.clock.due(period):
            streamer.tick()
        base.step()
    return base


def test_sim_base_is_a_base_controller() -> None:
    """SimBase implements graspe's BaseController protocol."""
    with SimBase(SimConfig(mode="ideal")) as base:
        assert isinstance(base, BaseController)


@pytest.mark.parametrize("mode", ["legged", "ideal"])
def test_seeded_lockstep_run_repeats_exactly(mode: str) -> None:
    """Two lockstep runs with the same seed and commands give the same base trajectory bit for bit."""
    poses = []
    for _ in range(2):
        base = _walk(SimConfig(mode=mode, seed=7), Twist(0.6, 0.0, 0.3), 2.0)  # type: ignore[arg-type]
        pos, quat = base.client.getBasePositionAndOrientation(base.robot.body_id)
        q, _ = base.robot.joint_states()
        poses.append((pos, quat, q.tobytes()))
        base.close()
    assert poses[0] == poses[1]


@pytest.mark.parametrize("mode", ["legged", "ideal"])
def test_expired_command_stops_robot_within_deceleration(mode: str) -> None:
    """After the last command expires the robot decelerates at the robot-side limit and comes to rest."""
    with _walk(SimConfig(mode=mode), Twist(0.8, 0.0, 0.0), 3.0) as base:  # type: ignore[arg-type]
        last = base.active_command()
        assert last is not None and last.v_x > 0.7
        expiry = last.expires_at_s
        base.run_for(expiry - base.now())
        speed_at_expiry = base.robot_shaper.current.v_x
        # The reference falls to zero within v / a_max plus the jerk ramp.
        a = base.config.limits.max_a_x_mps2
        j = base.config.limits.max_j_x_mps3
        base.run_for(speed_at_expiry / a + a / j + 0.05)
        assert np.allclose(base.robot_shaper.current.as_tuple(), 0.0, atol=1e-9)
        base.run_for(1.0)
        odom = base.odometry()
        assert math.hypot(odom.twist.v_x, odom.twist.v_y) < 0.1
        assert not base.falls


def test_stop_drops_the_command() -> None:
    """stop() brings the reference to rest even though the command has not expired."""
    with _walk(SimConfig(mode="ideal"), Twist(1.0, 0.0, 0.0), 2.0) as base:
        base.stop()
        base.run_for(1.5)
        assert np.allclose(base.robot_shaper.current.as_tuple(), 0.0, atol=1e-9)


def test_command_beyond_limits_is_clamped_with_warning() -> None:
    """A received command beyond the robot's limits is clamped (with a warning), never applied as is."""
    with SimBase(SimConfig(mode="ideal")) as base:
        with pytest.warns(CommandClampedWarning):
            base.send(VelocityCommand(5.0, 0.0, -4.0, base.now() + 0.6))
        cmd = base.active_command()
        assert cmd is not None
        assert cmd.v_x == base.config.limits.max_v_x_mps
        assert cmd.w_z == -base.config.limits.max_w_z_radps


def test_non_finite_command_never_reaches_the_robot() -> None:
    """A NaN command cannot be built, and a non-command object is refused by send()."""
    with SimBase(SimConfig(mode="ideal")) as base:
        with pytest.raises(InvalidCommandError):
            base.send(VelocityCommand(math.nan, 0.0, 0.0, 1.0))
        with pytest.raises(InvalidCommandError):
            base.send((1.0, 0.0, 0.0))  # type: ignore[arg-type]
        assert base.active_command() is None


def test_short_walk_does_not_fall() -> None:
    """The Spot-like robot trots forward and turning for a few seconds without falling, near the command."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a fall warns
        base = _walk(SimConfig(), Twist(0.8, 0.0, 0.4), 5.0)
    with base:
        assert not base.falls
        odom = base.odometry()
        assert odom.pose.z > 0.8 * base.kin.standing_height_m
        assert abs(odom.twist.v_x - 0.8) < 0.25
        assert abs(odom.pose.yaw) > 0.5  # it turned


def test_standing_robot_stays_put() -> None:
    """Without commands the legged robot stands still on four feet."""
    with SimBase(SimConfig()) as base:
        start = base.odometry().pose
        base.run_for(2.0)
        end = base.odometry().pose
        assert not base.gait.stepping
        assert math.hypot(end.x - start.x, end.y - start.y) < 0.02
        assert abs(end.z - start.z) < 0.03


def test_fall_is_detected() -> None:
    """A robot tipped onto its side is reported as fallen."""
    with SimBase(SimConfig()) as base:
        quat = base.client.getQuaternionFromEuler((1.4, 0.0, 0.0))
        base.client.resetBasePositionAndOrientation(base.robot.body_id, (0.0, 0.0, 0.3), quat)
        with pytest.warns(UserWarning, match="fell"):
            base.run_for(0.1)
        assert base.falls and base.fallen


def test_config_validates_fields() -> None:
    """A bad configuration names the field; a control period off the physics grid is refused."""
    from harness.errors import ClockConfigError

    with pytest.raises(ParameterError, match="mode"):
        SimConfig(mode="flying")  # type: ignore[arg-type]
    with pytest.raises(ClockConfigError, match="gait control"):
        SimBase(SimConfig(physics_dt_s=0.002, control_period_s=0.005))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["go2", "a1", "anymal_c"])
def test_registry_robots_walk_with_the_same_gait(robot: str) -> None:
    """Every registry robot trots forward with the controller written against its URDF, without falling."""
    base = _walk(SimConfig(robot=robot), Twist(0.3, 0.0, 0.0), 4.0)
    with base:
        assert not base.falls
        pos = np.array(base.client.getBasePositionAndOrientation(base.robot.body_id)[0])
        assert pos[0] > 0.4
