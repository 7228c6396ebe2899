"""Tests of the pinocchio leg kinematics: joint mapping, Jacobians, IK."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from harness.errors import IKError
from harness.robots.kinematics import LegKinematics
from harness.robots.registry import get_robot, robot_names

ROBOTS = robot_names()


@functools.cache
def _kin(name: str) -> LegKinematics:
    return LegKinematics.from_spec(get_robot(name))


def _random_q(kin: LegKinematics, rng: np.random.Generator, spread_rad: float) -> np.ndarray:
    """Angles within limits, uniformly within ``spread_rad`` of the standing pose."""
    return np.clip(kin.stand_q + rng.uniform(-spread_rad, spread_rad, 12), kin.q_lower, kin.q_upper)


@pytest.mark.parametrize("name", ROBOTS)
def test_each_spec_joint_moves_only_its_own_foot(name: str) -> None:
    """Turning spec joint i moves foot i // 3 and no other: the name-based q mapping is right."""
    kin = _kin(name)
    base = kin.foot_positions(kin.stand_q)
    for i in range(12):
        q = np.array(kin.stand_q)
        q[i] += 0.05 if q[i] + 0.05 <= kin.q_upper[i] else -0.05
        moved = np.linalg.norm(kin.foot_positions(q) - base, axis=1) > 1e-6
        assert moved.tolist() == [leg == i // 3 for leg in range(4)]


@pytest.mark.parametrize("name", ROBOTS)
def test_foot_jacobians_match_finite_differences(name: str) -> None:
    """Each 3x3 Jacobian block equals the central difference of the foot positions."""
    kin = _kin(name)
    q = _random_q(kin, np.random.default_rng(3), 0.3)
    jac = kin.foot_jacobians(q)
    eps = 1e-6
    for i in range(12):
        dq = np.zeros(12)
        dq[i] = eps
        column = (kin.foot_positions(q + dq) - kin.foot_positions(q - dq)) / (2 * eps)
        np.testing.assert_allclose(jac[i // 3, :, i % 3], column[i // 3], atol=1e-7)


@pytest.mark.parametrize("name", ROBOTS)
def test_ik_round_trips_reachable_targets(name: str) -> None:
    """IK warm-started near the answer reaches FK targets of random poses to < 1e-4 m."""
    kin = _kin(name)
    rng = np.random.default_rng(11)
    for _ in range(30):
        q_true = _random_q(kin, rng, 0.5)
        targets = kin.foot_positions(q_true)
        q_init = np.clip(q_true + rng.uniform(-0.15, 0.15, 12), kin.q_lower, kin.q_upper)
        q = kin.inverse_kinematics(targets, q_init, strict=True)
        assert np.max(np.linalg.norm(kin.foot_positions(q) - targets, axis=1)) < 1e-4


@pytest.mark.parametrize("name", ROBOTS)
def test_ik_tracks_a_gait_like_trajectory(name: str) -> None:
    """Following slowly moving targets from the previous solution needs no more than 8 iterations."""
    kin = _kin(name)
    rng = np.random.default_rng(5)
    phase = rng.uniform(0.0, 2 * np.pi, 12)
    q = np.array(kin.stand_q)
    for t in np.linspace(0.0, 1.0, 50):
        q_true = np.clip(kin.stand_q + 0.3 * np.sin(2 * np.pi * t + phase), kin.q_lower, kin.q_upper)
        targets = kin.foot_positions(q_true)
        q = kin.inverse_kinematics(targets, q, max_iters=8, strict=True)
    assert np.max(np.linalg.norm(kin.foot_positions(q) - targets, axis=1)) < 1e-4


def test_ik_respects_limits_for_unreachable_targets() -> None:
    """A target out of reach gives angles within limits, and IKError naming the leg if strict."""
    kin = _kin("spot")
    targets = np.array(kin.nominal_foot_positions)
    targets[2] += (0.0, 0.0, -1.0)  # HL foot a metre below its standing point
    q = kin.inverse_kinematics(targets, kin.stand_q)
    assert np.all(q >= kin.q_lower) and np.all(q <= kin.q_upper)
    np.testing.assert_allclose(kin.foot_positions(q)[[0, 1, 3]], targets[[0, 1, 3]], atol=1e-4)
    with pytest.raises(IKError) as info:
        kin.inverse_kinematics(targets, kin.stand_q, strict=True)
    assert info.value.leg == "HL"
    assert info.value.residual_m > 0.3


def test_ik_rejects_badly_shaped_targets() -> None:
    """Targets that are not (4, 3) raise a ValueError saying what was expected."""
    kin = _kin("spot")
    with pytest.raises(ValueError, match=r"Expected targets of shape \(4, 3\)"):
        kin.inverse_kinematics(np.zeros(12), kin.stand_q)


@pytest.mark.parametrize("name", ROBOTS)
def test_derived_properties_are_consistent(name: str) -> None:
    """Nominal feet are FK at the standing angles, within reach of the hips, above the ground plane."""
    kin = _kin(name)
    np.testing.assert_allclose(kin.nominal_foot_positions, kin.foot_positions(kin.stand_q))
    reach = np.linalg.norm(kin.nominal_foot_positions - kin.hip_positions, axis=1)
    assert np.all(reach < kin.leg_reach_m)
    feet_height = kin.nominal_foot_positions[:, 2] + kin.standing_height_m
    np.testing.assert_allclose(feet_height, kin.foot_radius_m, atol=2e-3)
    assert kin.nominal_foot_positions.flags.writeable is False
    assert kin.q_lower.shape == kin.q_upper.shape == (12,)
