"""The geometric prior: the LiDAR collision check along each candidate, against all and solid returns."""

from __future__ import annotations

import numpy as np
import pytest

from graspe.fusion.prior import PRIOR_CHECKS, WIDE_CHECK, GeometryPriorParams, geometry_prior
from graspe.fusion.synthetic import Cylinder, GrassVolume, synthetic_scan_with_tags
from graspe.planner.dwa import DWAConfig, collision_index, obstacle_points, predict_trajectory

T, DT = 10, 0.3
AHEAD = np.array([[0.8, 0.0], [0.0, 0.0]])  # straight ahead at 0.8 m/s; standing still


def _flags(scan: object) -> tuple[np.ndarray, np.ndarray]:
    g = geometry_prior(scan, AHEAD, T, DT)  # type: ignore[arg-type]
    assert g.shape == (2, len(PRIOR_CHECKS) * T) and g.dtype == np.float32
    return g[:, :T], g[:, T:]


def test_a_trunk_ahead_ends_both_checks_at_the_same_step() -> None:
    scan, _ = synthetic_scan_with_tags(np.random.default_rng(0), cylinders=(Cylinder(3.0, 0.0, 0.2, 3.0),))
    every, solid = _flags(scan)
    # ones through the last free step, then zeros; the trunk is solid, so both agree
    first = int(np.argmin(every[0]))
    assert 0 < first < T and every[0, :first].all() and not every[0, first:].any()
    np.testing.assert_array_equal(every, solid)
    assert every[1].all()  # standing still meets nothing
    # the row is the planner's collision_index, step by step
    cfg = DWAConfig()
    poses = predict_trajectory(AHEAD, np.arange(1, T + 1) * DT)
    expected = collision_index(poses, obstacle_points(scan, cfg), cfg)
    assert first == int(expected[0])


def test_grass_is_a_wall_to_every_return_and_open_to_the_solid_ones() -> None:
    rng = np.random.default_rng(1)
    scan, _ = synthetic_scan_with_tags(rng, grass=(GrassVolume(1.0, 6.0, -3.0, 3.0),))
    every, solid = _flags(scan)
    assert not every[0, -1] and solid[0].all()


def test_no_scan_sees_nothing_and_the_params_count_the_inputs() -> None:
    every, solid = _flags(None)
    assert every.all() and solid.all()
    assert GeometryPriorParams().features(T) == 0 and GeometryPriorParams(enabled=True).features(T) == 2 * T
    assert geometry_prior(None, np.zeros((0, 2)), T, DT).shape == (0, 2 * T)


@pytest.mark.parametrize("columns", [1800, 900])
def test_an_open_scan_is_free_everywhere(columns: int) -> None:
    scan, _ = synthetic_scan_with_tags(np.random.default_rng(2), columns=columns)
    g = geometry_prior(scan, np.array([[0.5, 0.3], [1.0, -0.2], [0.2, 0.0]]), T, DT)
    assert g.all()


def test_the_wide_row_checks_the_solid_returns_with_its_own_margin() -> None:
    """A trunk whose surface passes 0.40 m beside a straight candidate (the footprint's half width
    with the planner's margin is 0.35 m) is out of reach of the two rows and in reach of a third with
    a 0.25 m margin; the first two rows are those of the two-row prior, and bad margins are refused."""
    scan, _ = synthetic_scan_with_tags(np.random.default_rng(3), cylinders=(Cylinder(3.0, 0.6, 0.2, 3.0),))
    params = GeometryPriorParams(enabled=True, wide_margin_m=0.25)
    assert params.checks == (*PRIOR_CHECKS, WIDE_CHECK) and params.features(T) == 3 * T
    g = geometry_prior(scan, AHEAD, T, DT, params=params)  # type: ignore[arg-type]
    assert g.shape == (2, 3 * T)
    np.testing.assert_array_equal(g[:, : 2 * T], geometry_prior(scan, AHEAD, T, DT))  # type: ignore[arg-type]
    assert g[0, : 2 * T].all()  # the narrow checks pass beside the trunk
    wide = g[0, 2 * T :]
    first = int(np.argmin(wide))
    assert 0 < first < T and wide[:first].all() and not wide[first:].any()
    assert g[1].all()  # standing still
    cfg = DWAConfig(safety_margin_m=0.25)
    poses = predict_trajectory(AHEAD, np.arange(1, T + 1) * DT)
    assert first == int(collision_index(poses, obstacle_points(scan, cfg), cfg)[0])
    assert geometry_prior(None, AHEAD, T, DT, params=params).shape == (2, 3 * T)
    for bad in (0.0, -0.1, 2.0, float("nan")):
        with pytest.raises(ValueError, match="wide_margin_m"):
            GeometryPriorParams(enabled=True, wide_margin_m=bad)
