"""Properties of the trot controller: parameters, swing and stance rules, and walking in PyBullet."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from graspe.errors import ParameterError
from graspe.interfaces import Twist, VelocityCommand
from harness.physics import direct_client, quiet_stdout
from harness.robots.gait import BodyState, GaitParams, TrotController, centre_of_mass
from harness.robots.kinematics import LegKinematics
from harness.robots.loading import load_robot
from harness.robots.registry import get_robot, robot_names
from harness.sim_base import SimBase, SimConfig

ROBOTS = robot_names()
DT_S = 0.004


@functools.cache
def _kin(name: str) -> LegKinematics:
    return LegKinematics.from_spec(get_robot(name))


def _controller(name: str = "spot", **overrides: float) -> TrotController:
    spec, kin = get_robot(name), _kin(name)
    params = dataclasses.replace(GaitParams.for_robot(spec, kin), **overrides)
    return TrotController(spec, kin, DT_S, params)


def _level_body(twist: tuple[float, float, float]) -> BodyState:
    """A level body at the origin moving at ``twist`` (body frame = world frame at zero yaw)."""
    vx, vy, wz = twist
    return BodyState(np.zeros(3), np.zeros(3), np.array([vx, vy, 0.0]), np.array([0.0, 0.0, wz]))


def _run_commands(base: SimBase, twist: Twist, duration_s: float) -> None:
    """Stream ``twist`` at 20 Hz with 0.6 s expiry for ``duration_s``."""
    for _ in range(base.clock.steps_until(base.now() + duration_s)):
        if base.clock.step_count % 25 == 0:
            base.send(VelocityCommand.from_twist(twist, base.now() + 0.6))
        base.step()


def test_params_validation_names_the_field() -> None:
    """An out-of-range gait setting raises ParameterError naming the field."""
    with pytest.raises(ParameterError, match="duty"):
        GaitParams(duty=0.95)
    with pytest.raises(ParameterError, match="max_feedback_error_mps"):
        GaitParams(max_feedback_error_mps=0.0)
    with pytest.raises(ParameterError, match="position_gain"):
        GaitParams(position_gain=1.5)


def test_for_robot_takes_the_registry_hints() -> None:
    """Per-robot hints override the scaled defaults; hints that are not gait fields are ignored."""
    spec, kin = get_robot("spot"), _kin("spot")
    params = GaitParams.for_robot(spec, kin)
    assert params.period_s == spec.gait["period_s"]
    assert params.swing_height_m == spec.gait["swing_height_m"]
    assert "max_forward_speed_mps" in spec.gait and not hasattr(params, "max_forward_speed_mps")


@pytest.mark.parametrize("name", ROBOTS)
def test_centre_of_mass_matches_pybullet(name: str) -> None:
    """The whole-robot centre of mass from pinocchio (base link included) is PyBullet's, within 1 mm."""
    client = direct_client()
    try:
        with quiet_stdout():
            # Free base: PyBullet reports a fixed base's mass as 0. No step is taken, so it stays put.
            robot = load_robot(client, get_robot(name), visual_shapes=False)
        body = robot.body_id
        masses = [client.getDynamicsInfo(body, -1)[0]]
        points = [np.array(client.getBasePositionAndOrientation(body)[0])]
        for link in range(client.getNumJoints(body)):
            masses.append(client.getDynamicsInfo(body, link)[0])
            points.append(np.array(client.getLinkState(body, link, computeForwardKinematics=True)[0]))
        com_world = np.average(np.array(points), axis=0, weights=np.array(masses))
        state = robot.base_state()
        rotation = np.array(client.getMatrixFromQuaternion(state.quaternion)).reshape(3, 3)
        com_base = rotation.T @ (com_world - state.position)
    finally:
        client.disconnect()
    assert np.allclose(centre_of_mass(_kin(name)), com_base, atol=1e-3)


@pytest.mark.parametrize("name", ROBOTS)
def test_nominal_feet_are_centred_under_the_centre_of_mass(name: str) -> None:
    """The standing feet's centre lies below the centre of mass, and the nominal stance keeps its shape."""
    gait = _controller(name)
    kin = _kin(name)
    assert np.allclose(gait.nominal_h[:, :2].mean(axis=0), centre_of_mass(kin)[:2], atol=1e-9)
    shape = kin.nominal_foot_positions[:, :2] - kin.nominal_foot_positions[:, :2].mean(axis=0)
    assert np.allclose(gait.nominal_h[:, :2] - gait.nominal_h[:, :2].mean(axis=0), shape)


def test_swing_foot_leaves_and_lands_at_ground_speed() -> None:
    """A swing foot moves relative to the body as a stance foot does at lift-off and touchdown, and lands on
    the touchdown point."""
    v = 0.8
    gait = _controller("spot")
    p = gait.params
    body = _level_body((v, 0.0, 0.0))
    track, stance, touchdown = [], [], []
    for _ in range(round(3 * p.period_s / DT_S)):
        gait.step(np.array([v, 0.0, 0.0]), body)
        track.append(gait.legs.feet_h[0].copy())
        stance.append(bool(gait.legs.stance[0]))
        touchdown.append(gait.legs.touchdown_h[0].copy())
    track_arr = np.array(track)
    # The second swing of the run (the gait is in its steady state there): its first and last ticks.
    swing = np.flatnonzero(~np.array(stance))
    swings = np.split(swing, np.flatnonzero(np.diff(swing) > 1) + 1)
    first, last = int(swings[1][0]), int(swings[1][-1])
    velocity = np.diff(track_arr[:, 0]) / DT_S  # velocity[i]: from tick i to tick i + 1
    # Over one 4 ms tick the Hermite's speed changes by about 0.15 m/s: no jump beyond that at either end.
    assert velocity[first - 1] == pytest.approx(-v, abs=0.15)  # into the first swing tick
    assert velocity[last - 1] == pytest.approx(-v, abs=0.15)  # into the last swing tick
    assert velocity[last] == pytest.approx(-v, abs=0.05)  # first stance tick: the stance foot's speed
    assert velocity[first:last].max() > 2 * v  # in between, the foot swings forward
    assert np.allclose(track_arr[last, :2], touchdown[last][:2])
    lift = track_arr[first : last + 1, 2] - gait.nominal_h[0, 2]
    assert lift.max() == pytest.approx(p.swing_height_m, rel=0.05)


def test_stance_correction_is_bounded_when_the_error_is_large() -> None:
    """With the body far slower than the reference, stance feet move at most ref + k e_max + the integral
    bound, not at a speed that chases the whole error."""
    ref = np.array([0.5, 0.0, 0.0])
    gait = _controller("spot")
    p = gait.params
    body = _level_body((-1.0, 0.0, 0.0))  # a push backwards: error 1.5 m/s
    speeds = []
    for _ in range(round(3 * p.period_s / DT_S)):
        before = gait.legs.feet_h.copy()
        gait.step(ref, body)
        stance = gait.legs.stance
        if stance.all() or not stance.any():
            continue
        speeds.append(float(np.max(-(gait.legs.feet_h[stance, 0] - before[stance, 0]) / DT_S)))
    bound = ref[0] + p.stance_feedback_gain * p.max_feedback_error_mps + p.max_stance_correction * ref[0]
    assert speeds and max(speeds) <= bound + 1e-9
    assert max(speeds) > ref[0]  # the correction still acts in the right direction


def test_stops_stepping_when_only_sway_remains() -> None:
    """At zero reference, a body swaying sideways at the gait frequency (no drift) is let stand."""
    gait = _controller("go2")
    p = gait.params
    gait.step(np.array([0.3, 0.0, 0.0]), _level_body((0.3, 0.0, 0.0)))
    assert gait.stepping
    t = 0.0
    for _ in range(round(3.0 / DT_S)):
        sway = 0.1 * math.sin(2.0 * math.pi * t / p.period_s)
        gait.step(np.zeros(3), _level_body((0.0, sway, 0.0)))
        t += DT_S
    assert not gait.stepping and gait.legs.stance.all()


@pytest.mark.parametrize("name", ROBOTS)
def test_registry_robot_walks_without_falling(name: str) -> None:
    """Each registry robot walks 0.3 m/s with the controller written against its URDF, without a fall."""
    with SimBase(SimConfig(robot=name)) as base:
        _run_commands(base, Twist(0.3, 0.0, 0.0), 3.0)
        assert not base.falls
        odom = base.odometry()
        assert odom.pose.x > 0.5
        assert odom.pose.z > 0.8 * base.kin.standing_height_m


def test_spot_follows_a_turn() -> None:
    """Spot walking an arc at 0.6 m/s and 0.6 rad/s reaches both within 0.1 of the command."""
    with SimBase(SimConfig()) as base:
        speeds: list[tuple[float, float]] = []
        base.on_control.append(
            lambda r: speeds.append((r.measured.v_x, r.measured.w_z)) if r.time_s > 2.5 else None
        )
        _run_commands(base, Twist(0.6, 0.0, 0.6), 4.0)
        assert not base.falls
    v, w = np.mean(speeds, axis=0)
    assert v == pytest.approx(0.6, abs=0.1)
    assert w == pytest.approx(0.6, abs=0.1)


def test_spot_recovers_from_a_sideways_push() -> None:
    """A 250 N sideways shove for 0.1 s (about 0.8 m/s) while walking at 0.8 m/s does not bring Spot down."""
    with SimBase(SimConfig()) as base:
        _run_commands(base, Twist(0.8, 0.0, 0.0), 2.0)
        for _ in range(50):  # 0.1 s of 2 ms steps
            base.client.applyExternalForce(base.robot.body_id, -1, (0.0, 250.0, 0.0), (0.0, 0.0, 0.0), 1)
            if base.clock.step_count % 25 == 0:
                base.send(VelocityCommand(0.8, 0.0, 0.0, base.now() + 0.6))
            base.step()
        _run_commands(base, Twist(0.8, 0.0, 0.0), 2.5)
        assert not base.falls
        assert base.odometry().twist.v_x == pytest.approx(0.8, abs=0.2)
