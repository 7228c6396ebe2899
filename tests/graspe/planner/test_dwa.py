"""Properties of the reliability-aware DWA (Algorithm 1): windows, terms, gates, fallback, robustness."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from planner_fakes import (
    Box,
    Cylinder,
    FakePredictor,
    constant_e,
    empty_scan,
    observation,
    ray_cast_scan,
)

from graspe.errors import InvalidSensorDataError, ParameterError
from graspe.interfaces import (
    CameraFrame,
    CameraIntrinsics,
    LidarScan,
    MountPose,
    Observation,
    Odometry,
    Pose,
    Twist,
)
from graspe.params import PlannerParams
from graspe.planner.dwa import (
    Decision,
    DWAConfig,
    DWAPlanner,
    ObstacleMemory,
    admissible_velocities,
    braking_distance,
    collision_index,
    dynamic_window,
    footprint_samples,
    heading_term,
    obstacle_distance,
    obstacle_points,
    obstacle_returns,
    predict_trajectory,
    sample_window,
    select_candidate,
    turn_clearance,
    velocity_space,
)

CFG = DWAConfig()
SAFE = DWAConfig.cautious()  # the safety options (not in the paper)
GOAL_AHEAD = (10.0, 0.0)


def _assert_command_ok(decision: object, config: DWAConfig = CFG) -> None:
    v, w = decision.v_mps, decision.w_radps  # type: ignore[attr-defined]
    assert math.isfinite(v) and math.isfinite(w)
    assert config.v_min_mps <= v <= config.v_max_mps or v == 0.0
    assert abs(w) <= config.w_max_radps


# -- windows and trajectories -----------------------------------------------------------------------
@pytest.mark.parametrize("v, w", [(0.0, 0.0), (0.5, 0.2), (1.0, -1.0), (0.95, 0.9), (-0.4, 3.0)])
def test_dynamic_window_bounds(v: float, w: float) -> None:
    """V_s ∩ V_d lies inside V_s and within a·Δt of the current velocity (brought into V_s first)."""
    win = dynamic_window(v, w, CFG)
    vs = velocity_space(CFG)
    assert vs.v_lo <= win.v_lo <= win.v_hi <= vs.v_hi
    assert vs.w_lo <= win.w_lo <= win.w_hi <= vs.w_hi
    vc, wc = min(max(v, vs.v_lo), vs.v_hi), min(max(w, vs.w_lo), vs.w_hi)
    dv, dw = CFG.a_v_mps2 * CFG.window_dt_s, CFG.a_w_radps2 * CFG.window_dt_s
    assert win.v_lo >= vc - dv - 1e-12 and win.v_hi <= vc + dv + 1e-12
    assert win.w_lo >= wc - dw - 1e-12 and win.w_hi <= wc + dw + 1e-12
    cand = sample_window(win, CFG.n_v, CFG.n_w)
    assert cand.shape == (CFG.k, 2) == (15, 2)
    assert np.all((cand[:, 0] >= win.v_lo - 1e-12) & (cand[:, 0] <= win.v_hi + 1e-12))
    assert np.all((cand[:, 1] >= win.w_lo - 1e-12) & (cand[:, 1] <= win.w_hi + 1e-12))


def test_window_contains_current_turn_rate() -> None:
    """With an odd number of w samples the current yaw rate (straight on when straight) is a candidate."""
    cand = DWAPlanner().candidates(0.5, 0.0)
    assert np.any(np.isclose(cand[:, 1], 0.0) & np.isclose(cand[:, 0], 0.5))


def test_predicted_arc_matches_integration() -> None:
    """The closed-form constant-twist arc equals a fine numerical integration of the unicycle."""
    cand = np.array([[0.8, 0.0], [0.6, 0.7], [0.3, -1.0], [0.0, 0.5]])
    times = np.linspace(0.0, 3.0, 31)
    traj = predict_trajectory(cand, times)
    dt = 1e-4
    for k, (v, w) in enumerate(cand):
        x = y = yaw = 0.0
        for _ in range(round(3.0 / dt)):
            x += v * math.cos(yaw + 0.5 * w * dt) * dt
            y += v * math.sin(yaw + 0.5 * w * dt) * dt
            yaw += w * dt
        np.testing.assert_allclose(traj[k, -1], [x, y, yaw], atol=1e-6)


# -- terms of Q -------------------------------------------------------------------------------------
@pytest.mark.parametrize("goal_y, sign", [(4.0, 1.0), (-4.0, -1.0)])
def test_heading_prefers_goal_direction(goal_y: float, sign: float) -> None:
    """The heading term is highest for arcs turning towards the goal, and the planner turns that way."""
    cand = DWAPlanner().candidates(0.5, 0.0)
    traj = predict_trajectory(cand, np.linspace(0, 3.0, 31))
    h = heading_term(traj, np.array([4.0, goal_y]), 0.5)
    fastest = cand[:, 0] == cand[:, 0].max()
    assert np.sign(cand[fastest][np.argmax(h[fastest]), 1]) == sign
    d = DWAPlanner().plan(observation(v=0.5, lidar=empty_scan()), (4.0, goal_y))
    assert np.sign(d.w_radps) == sign
    assert d.mode == "best_q"


def test_ground_returns_are_not_obstacles() -> None:
    """A scan of flat ground only gives no obstacle points, and every moving candidate is admissible."""
    scan = ray_cast_scan([])
    assert scan.points_footprint().shape[0] > 1000
    assert obstacle_points(scan, CFG).shape == (0, 2)
    d = DWAPlanner().plan(observation(v=0.5, lidar=scan), GOAL_AHEAD)
    assert all(c.admissible for c in d.candidates)
    assert (d.v_mps, d.w_radps) == (0.8, 0.0)


def test_obstacle_ahead_removes_straight_candidate_and_planner_turns() -> None:
    """A post ahead (a little right) drops the straight candidate from V_a; the LiDAR-only DWA turns left."""
    scan = ray_cast_scan([Cylinder(1.3, -0.3, 0.1, 1.0)])
    d = DWAPlanner().plan(observation(v=1.0, lidar=scan), GOAL_AHEAD)
    straight = next(c for c in d.candidates if c.v_mps == 1.0 and c.w_radps == 0.0)
    assert not straight.admissible and not straight.in_search_space
    chosen = d.candidates[d.chosen]
    assert chosen.admissible and d.w_radps > 0.0
    assert chosen.distance > straight.distance
    assert d.lidar_trusted and d.e_hat is None and d.r_point is None


@pytest.mark.parametrize("seed", range(4))
def test_collision_prefilter_gives_the_brute_force_result(seed: int) -> None:
    """The summed-area-table prefilter only skips poses that cannot touch an occupied cell: the first
    collision of every trajectory is the one that checking every footprint sample gives."""
    rng = np.random.default_rng(seed)
    clusters = rng.uniform([-1.0, -4.0], [5.0, 4.0], (12, 2))
    pts = np.concatenate([c + rng.normal(0.0, 0.15, (40, 2)) for c in clusters])
    pts = np.concatenate([pts, rng.uniform([-6.0, -6.0], [6.0, 6.0], (30, 2))])  # scattered returns
    poses = np.zeros((24, 40, 3))
    ramp = np.linspace(0, 3, 40)[None]
    poses[..., 0] = rng.uniform(-1.0, 6.0, (24, 1)) + ramp * rng.uniform(-1, 1, (24, 1))
    poses[..., 1] = rng.uniform(-5.0, 5.0, (24, 1)) + ramp * rng.uniform(-1, 1, (24, 1))
    poses[..., 2] = rng.uniform(-math.pi, math.pi, (24, 40))
    poses[:3, :, :2] += 20.0  # far outside the grid
    fast = collision_index(poses, pts, CFG)
    brute = collision_index(poses, pts, CFG, prefilter=False)
    np.testing.assert_array_equal(fast, brute)
    assert 0 < int((brute < 40).sum()) < 24  # some trajectories collide, some do not


def _reference_collision_index(poses: np.ndarray, pts: np.ndarray, cfg: DWAConfig) -> np.ndarray:
    """collision_index written plainly: every footprint sample of every pose looked up in the grid
    (cells floor((p - lo) / cell) with lo one cell below the points' minimum), outside it free."""
    cell = cfg.grid_cell_m
    hx, hy = cfg.half_extent_m
    xs = np.linspace(-hx, hx, max(2, math.ceil(2 * hx / cell) + 1))
    ys = np.linspace(-hy, hy, max(2, math.ceil(2 * hy / cell) + 1))
    fp = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    lo = pts.min(axis=0) - cell
    size = np.floor((pts.max(axis=0) + cell - lo) / cell).astype(np.int64) + 1
    occupied = set(map(tuple, np.floor((pts - lo) / cell).astype(np.int64).tolist()))
    first = np.full(poses.shape[0], poses.shape[1], dtype=np.int64)
    for i in range(poses.shape[0]):
        for j in range(poses.shape[1]):
            c, s = np.cos(poses[i, j, 2:3]), np.sin(poses[i, j, 2:3])
            wx = poses[i, j, 0:1] + c * fp[:, 0] - s * fp[:, 1]
            wy = poses[i, j, 1:2] + s * fp[:, 0] + c * fp[:, 1]
            ix = np.floor((wx - lo[0]) / cell).astype(np.int64)
            iy = np.floor((wy - lo[1]) / cell).astype(np.int64)
            inside = (ix >= 0) & (ix < size[0]) & (iy >= 0) & (iy < size[1])
            if any((a, b) in occupied for a, b in zip(ix[inside].tolist(), iy[inside].tolist(), strict=True)):
                first[i] = j
                break
    return first


@pytest.mark.parametrize("seed", range(3))
def test_collision_index_is_the_plain_lookup(seed: int) -> None:
    """The vectorised check (bordered grid, one flat index, the cached footprint) gives, index for
    index, what looking every sample up one by one gives, with and without the prefilter, for the
    default and a wider margin."""
    rng = np.random.default_rng(100 + seed)
    pts = np.concatenate([rng.uniform([-1.0, -3.0], [4.0, 3.0], (60, 2)),
                          rng.normal([2.0, 0.5], 0.2, (40, 2))])
    poses = np.zeros((10, 12, 3))
    ramp = np.linspace(0, 2, 12)[None]
    poses[..., 0] = rng.uniform(-1.0, 4.0, (10, 1)) + ramp * rng.uniform(-1, 1, (10, 1))
    poses[..., 1] = rng.uniform(-3.0, 3.0, (10, 1))
    poses[..., 2] = rng.uniform(-math.pi, math.pi, (10, 12))
    poses[0, :, :2] += 15.0  # beyond the grid on every sample
    for cfg in (CFG, dataclasses.replace(CFG, safety_margin_m=0.3)):
        want = _reference_collision_index(poses, pts, cfg)
        np.testing.assert_array_equal(collision_index(poses, pts, cfg), want)
        np.testing.assert_array_equal(collision_index(poses, pts, cfg, prefilter=False), want)
        assert 0 < int((want < 12).sum()) < 10
    assert not footprint_samples(CFG).flags.writeable


def test_collision_index_refuses_non_finite_input() -> None:
    """The compiled loop indexes the grid by the poses and points: a NaN or an infinity is refused."""
    poses = np.zeros((2, 3, 3))
    pts = np.array([[0.3, 0.0], [2.0, 0.5]])  # one under the body
    assert collision_index(poses, pts, CFG).tolist() == [0, 0]
    for bad_poses, bad_pts in ((poses, np.array([[1.0, np.nan]])), (poses + np.inf, pts)):
        with pytest.raises(ValueError, match="finite"):
            collision_index(bad_poses, bad_pts, CFG)


def test_admissibility_is_stopping_distance() -> None:
    """At infinite jerk V_a admits v exactly when v·t_r + v²/(2a) fits in the free path (and turns in
    their free angle), as Fox et al. write it."""
    fox = dataclasses.replace(CFG, j_v_mps3=math.inf, j_w_radps3=math.inf)
    cand = np.array([[1.0, 0.0], [0.5, 0.0], [0.0, 0.5], [0.0, 0.5]])
    free_d = np.array([0.55, 0.55, 0.0, 0.0])
    free_a = np.array([np.inf, np.inf, 0.2, 0.1])
    adm = admissible_velocities(cand, free_d, free_a, fox)
    # 1.0: 0.1 + 0.5 = 0.6 > 0.55; 0.5: 0.05 + 0.125 <= 0.55; turn 0.5: 0.05 + 0.125 <= 0.2, > 0.1.
    assert adm.tolist() == [False, True, True, False]


def test_admissibility_brakes_with_the_shapers_jerk() -> None:
    """With the default jerk limit braking takes longer: the turn at 0.5 rad/s needs 0.05 + 0.208 rad."""
    cand = np.array([[0.0, 0.5], [0.0, 0.5], [0.5, 0.0], [0.5, 0.0]])
    free_d = np.array([0.0, 0.0, 0.26, 0.25])
    free_a = np.array([0.26, 0.2, np.inf, np.inf])
    assert admissible_velocities(cand, free_d, free_a, CFG).tolist() == [True, False, True, False]


@pytest.mark.parametrize("speed", [0.05, 0.2, 1.0 / 3.0, 0.37, 0.5, 1.0])
def test_braking_distance_is_the_shapers(speed: float) -> None:
    """braking_distance is the distance the ruckig shaper covers from steady ``speed`` to rest."""
    from graspe.planner.shaping import TwistLimits, VelocityShaper

    limits = TwistLimits()
    dt = 0.001
    shaper = VelocityShaper(limits, dt_s=dt)
    shaper.reset(Twist(speed, 0.0, 0.0))
    shaper.set_target(Twist())
    covered = 0.0
    for _ in range(5000):
        before = shaper.current.v_x
        covered += 0.5 * (before + shaper.step().v_x) * dt
        if shaper.current.v_x <= 0.0:
            break
    expected = braking_distance(np.array([speed]), limits.max_a_x_mps2, limits.max_j_x_mps3)[0]
    assert covered == pytest.approx(expected, rel=2e-3, abs=1e-6)
    assert braking_distance(np.array([speed]), 1.0, math.inf)[0] == pytest.approx(speed**2 / 2.0)
    assert expected >= speed**2 / 2.0


def test_obstacle_distance_ignores_speed_along_same_curve() -> None:
    """Two speeds on the same curvature see the same free path (slowing down does not hide an obstacle)."""
    pts = obstacle_points(ray_cast_scan([Cylinder(2.5, 0.0, 0.15, 1.0)]), CFG)
    free = obstacle_distance(np.array([[0.2, 0.0], [1.0, 0.0], [0.0, 0.3]]), pts, CFG)
    assert free[0] == free[1] == pytest.approx(2.5 - 0.15 - CFG.half_extent_m[0], abs=0.11)
    assert free[2] == 0.0  # turning in place has no path


def test_turn_clearance_sees_swept_corners() -> None:
    """An obstacle beside a front corner blocks the in-place turn towards it but not the other way."""
    hx, hy = CFG.half_extent_m
    pts = np.array([[hx - 0.05, hy + 0.1]])  # just left of the front-left corner
    left, right = turn_clearance(np.array([0.5, -0.5]), pts, CFG)
    assert left <= CFG.turn_step_rad and right > 1.5


def test_returns_inside_the_margin_block_only_motions_towards_them() -> None:
    """A return already inside the safety margin is checked with the contact margin: behind the
    robot it does not stop a forward motion, ahead of it it does, and a turn that would sweep the
    corner into it is refused (it used to be left out of the turn's check altogether)."""
    hx = SAFE.half_extent_m[0]
    cx = hx - SAFE.safety_margin_m + SAFE.contact_margin_m
    straight = np.array([[0.5, 0.0]])
    behind = np.array([[-0.5 * (hx + cx), 0.0], [-(cx - 0.01), 0.0]])
    ahead = np.array([[0.5 * (hx + cx), 0.0]])
    assert obstacle_distance(straight, behind, SAFE)[0] == math.inf
    assert obstacle_distance(straight, ahead, SAFE)[0] == 0.0
    front = np.array([[hx - 0.03, 0.2]])  # in the margin, ahead of the front edge's left half
    left, right = turn_clearance(np.array([0.5, -0.5]), front, SAFE)
    assert right < left < math.pi  # the front-left corner sweeps into it first turning right


# -- reliability gate (Algorithm 1, line 8) --------------------------------------------------------
def _grass_wall() -> LidarScan:
    return ray_cast_scan(grass=[Box((0.9, -3.0, 0.0), (3.0, 3.0, 0.9))], columns=1800)


def test_low_r_point_drops_va_and_distance_and_goes_straight() -> None:
    """With r_point <= r_th a grass wall the predictor calls traversable is driven through straight on."""
    predictor = FakePredictor(constant_e(0.9), r_point=0.2)
    d = DWAPlanner().plan(observation(v=0.5, lidar=_grass_wall()), GOAL_AHEAD, predictor)
    assert not d.lidar_trusted and d.r_point == pytest.approx(0.2)
    assert all(c.in_search_space for c in d.candidates if c.v_mps >= CFG.min_speed_mps)
    assert any(not c.admissible for c in d.candidates)  # V_a would have removed some
    for c in d.candidates:  # Q without the dist term
        assert c.q == pytest.approx(CFG.weights.gamma_1 * c.heading + CFG.weights.gamma_2 * c.velocity)
    assert (d.v_mps, d.w_radps) == (0.8, 0.0)
    safe = DWAPlanner(SAFE).plan(observation(v=0.5, lidar=_grass_wall()), GOAL_AHEAD, predictor)
    assert all(c.admissible for c in safe.candidates)  # grass has no solid return to keep V_a on
    assert (safe.v_mps, safe.w_radps) == (0.8, 0.0)


def test_reliable_point_cloud_keeps_va_before_grass_wall() -> None:
    """With r_point > r_th the same wall keeps V_a and the dist term: the full-speed straight is out."""
    predictor = FakePredictor(constant_e(0.9), r_point=0.8)
    d = DWAPlanner().plan(observation(v=0.5, lidar=_grass_wall()), GOAL_AHEAD, predictor)
    assert d.lidar_trusted
    fast = next(c for c in d.candidates if c.v_mps == 0.8 and c.w_radps == 0.0)
    assert not fast.in_search_space
    assert d.v_mps < 0.8
    for c in d.candidates:
        assert c.q == pytest.approx(
            CFG.weights.gamma_1 * c.heading + CFG.weights.gamma_2 * c.velocity
            + CFG.weights.gamma_3 * c.distance
        )


def test_solid_returns_keep_surfaces_and_drop_scattering() -> None:
    """Returns on a trunk or a wall are solid, even with the range noise of a VLP-16 at a metre; the
    returns scattered through a grass patch are not, nor is any return when the scan is all grass."""
    rng = np.random.default_rng(3)
    cases = [  # (shape, least solid share): a thin trunk at 2.5 m keeps only its middle
        (Cylinder(1.2, 0.0, 0.2, 1.0), 0.4), (Cylinder(2.5, 0.5, 0.1, 1.0), 0.03),
        (Box((1.0, -2, 0), (1.2, 2, 1)), 0.4),
    ]
    for shape, share in cases:
        scan = ray_cast_scan([shape], columns=1800)
        noisy = dataclasses.replace(scan, ranges_m=scan.ranges_m + rng.normal(0, 0.02, scan.ranges_m.shape))
        for s in (scan, noisy):
            points, solid, _ = obstacle_returns(s, CFG)
            assert points.shape[0] == solid.shape[0] > 0
            assert solid.mean() > share
    for seed in range(4):
        grass = ray_cast_scan(grass=[Box((0.9, -3.0, 0.0), (3.0, 3.0, 0.9))], columns=1800, seed=seed)
        points, solid, _ = obstacle_returns(grass, CFG)
        assert points.shape[0] > 1000 and not solid.any()
    wall = _grass_wall()
    np.testing.assert_array_equal(obstacle_returns(wall, CFG)[0], obstacle_points(wall, CFG))
    assert obstacle_returns(None, CFG)[1].shape == (0,)


def test_unreliable_scan_keeps_va_against_a_trunk() -> None:
    """r_point <= r_th drops the distance term, but with ``solid_va`` (``DWAConfig.cautious``) a
    trunk ahead still removes the velocities that cannot stop before it; Algorithm 1 as printed (the
    default) drives on."""
    scan = ray_cast_scan([Cylinder(1.6, 0.0, 0.2, 1.0)], columns=1800)
    predictor = FakePredictor(constant_e(0.9), r_point=0.2)
    d = DWAPlanner(SAFE).plan(observation(v=0.8, lidar=scan), GOAL_AHEAD, predictor)
    assert not d.lidar_trusted
    v_top = max(c.v_mps for c in d.candidates)
    fastest = [c for c in d.candidates if c.v_mps == v_top]  # 1.0 m/s: 0.7 m free, no stopping there
    assert fastest and all(not c.admissible and not c.in_search_space for c in fastest)
    assert d.v_mps < v_top
    for c in d.candidates:  # still no dist term
        assert c.q == pytest.approx(CFG.weights.gamma_1 * c.heading + CFG.weights.gamma_2 * c.velocity)
    printed = DWAPlanner(DWAConfig()).plan(
        observation(v=0.8, lidar=scan), GOAL_AHEAD, predictor)
    assert printed.w_radps == 0.0 and printed.v_mps == v_top


def _rock_ahead(x_robot: float, stamp_s: float, rock_x: float = 2.2, y_lo: float = -0.4,
                y_hi: float = 0.4) -> Observation:
    """A low rock (0.3 m, a box 0.3 m deep, from ``y_lo`` to ``y_hi``) ``rock_x`` m down the x axis,
    seen from ``x_robot``; by 1.35 m the rings pass over it."""
    rel = rock_x - x_robot
    scan = ray_cast_scan([Box((rel, y_lo, 0.0), (rel + 0.3, y_hi, 0.3))], columns=1800, stamp_s=stamp_s)
    return observation(v=0.3, pose=Pose(x=x_robot), lidar=scan, stamp_s=stamp_s)


def test_memory_keeps_a_low_rock_the_lidar_no_longer_sees() -> None:
    """At 2 m the rings below the horizon hit the rock; at 1 m the lowest ring passes over it, and
    only the remembered returns keep the straight candidates from driving into it."""
    far, farther, near = _rock_ahead(0.05, 0.0), _rock_ahead(0.0, 0.1), _rock_ahead(1.35, 1.0)
    assert obstacle_points(near.lidar, CFG).shape[0] == 0  # out of the scan's view
    assert obstacle_points(far.lidar, CFG).shape[0] > 0
    for predictor in (None, FakePredictor(constant_e(0.9), r_point=0.8),
                      FakePredictor(constant_e(0.9), r_point=0.2)):
        planner = DWAPlanner(SAFE)
        for obs in (far, farther):  # two scans confirm the rock's cells
            planner.plan(obs, GOAL_AHEAD, predictor)
        d = planner.plan(near, GOAL_AHEAD, predictor)
        straight = [c for c in d.candidates if c.w_radps == 0.0 and c.v_mps > 0]
        assert straight and not any(c.admissible for c in straight)
        assert d.w_radps != 0.0 or d.v_mps == 0.0
        forgetful = DWAPlanner(DWAConfig.cautious(memory_s=0.0))
        for obs in (far, farther):
            forgetful.plan(obs, GOAL_AHEAD, predictor)
        d = forgetful.plan(near, GOAL_AHEAD, predictor)
        assert all(c.admissible for c in d.candidates)
    once = DWAPlanner(SAFE)  # seen by one scan only: not confirmed
    once.plan(far, GOAL_AHEAD)
    assert all(c.admissible for c in once.plan(near, GOAL_AHEAD).candidates)
    planner = DWAPlanner(SAFE)  # too old to remember, and forgotten at a reset
    for obs in (far, farther):
        planner.plan(obs, GOAL_AHEAD)
    assert all(c.admissible for c in planner.plan(_rock_ahead(1.35, 9.0), GOAL_AHEAD).candidates)
    for obs in (far, farther):
        planner.plan(obs, GOAL_AHEAD)
    planner.reset()
    assert all(c.admissible for c in planner.plan(near, GOAL_AHEAD).candidates)


def test_memory_keeps_a_rock_the_body_hides_until_a_beam_sees_through() -> None:
    """Spot's body hides the rings under about -7 degrees ahead of the LiDAR on its back, so a low
    rock drops out of the scan well above the lowest ring's reach. Its remembered returns stay until a
    beam passes under them and comes back from beyond (the ground behind a rock that is not there)."""
    rock = [Box((2.2, -0.4, 0.0), (2.5, 0.4, 0.3))]
    moved = [Box((1.8, -0.4, 0.0), (2.1, 0.4, 0.3))]  # the same rock seen from x = 0.4
    memory = ObstacleMemory(SAFE)
    for x, stamp in ((0.0, 0.0), (0.0, 0.1)):  # two scans confirm the rock's cells
        scan = ray_cast_scan(rock, columns=1800, stamp_s=stamp)
        memory.update(stamp, (x, 0.0, 0.0), scan, *obstacle_returns(scan, SAFE))
    confirmed = int(np.sum(memory._seen >= SAFE.memory_confirm_scans))
    assert confirmed > 10
    hidden = ray_cast_scan(moved, columns=1800, stamp_s=0.5, body_shadow_deg=-7.0)
    assert obstacle_points(hidden, SAFE).shape[0] == 0  # the scan shows nothing of the rock
    kept = memory.update(0.5, (0.4, 0.0, 0.0), hidden, *obstacle_returns(hidden, SAFE))
    assert kept.shape[0] == confirmed
    assert np.all((kept[:, 0] > 1.7) & (kept[:, 0] < 2.2) & (np.abs(kept[:, 1]) < 0.45))
    nothing = ray_cast_scan([], columns=1800, stamp_s=0.6, body_shadow_deg=-7.0)  # hidden, not seen free
    still = memory.update(0.6, (0.4, 0.0, 0.0), nothing, *obstacle_returns(nothing, SAFE))
    assert still.shape[0] == confirmed
    over = ray_cast_scan(moved, columns=1800, stamp_s=0.7)  # every ring: they pass over it or hit it
    assert memory.update(0.7, (0.4, 0.0, 0.0), over, *obstacle_returns(over, SAFE)).shape[0] >= confirmed
    held = len(memory)
    gone = ray_cast_scan([], columns=1800, stamp_s=0.8)  # the ground behind it, where the rock was
    assert memory.update(0.8, (0.4, 0.0, 0.0), gone, *obstacle_returns(gone, SAFE)).shape[0] == 0
    assert len(memory) < held / 2  # seen free: forgotten (not those under the lowest ring's reach)


def test_memory_va_keeps_an_unreliable_scans_va_against_the_remembered_rock() -> None:
    """Under an unreliable scan Algorithm 1 drops V_a, and the robot drives into the rock the rings
    no longer see; with ``memory_va`` V_a is kept against the remembered returns alone (the scan's own
    returns stay out), with ``memory_margin_m`` more margin; with ``memory_trusted`` False a trusted
    scan's V_a leaves the memory out."""
    unreliable = FakePredictor(constant_e(0.9), r_point=0.2)
    far, farther, near = _rock_ahead(0.05, 0.0), _rock_ahead(0.0, 0.1), _rock_ahead(1.35, 1.0)

    def straight_on(config: DWAConfig, scans: tuple[Observation, ...]) -> bool:
        planner = DWAPlanner(config)
        for obs in scans[:-1]:
            planner.plan(obs, GOAL_AHEAD, unreliable)
        d = planner.plan(scans[-1], GOAL_AHEAD, unreliable)
        assert not d.lidar_trusted
        return any(c.in_search_space for c in d.candidates if c.w_radps == 0.0 and c.v_mps > 0)

    assert straight_on(DWAConfig(memory_s=5.0), (far, farther, near))  # Algorithm 1: V_a dropped
    assert not straight_on(DWAConfig(memory_s=5.0, memory_va=True), (far, farther, near))
    assert straight_on(DWAConfig(memory_s=5.0, memory_va=True), (near,))  # nothing remembered
    wall = observation(v=0.3, lidar=ray_cast_scan([Box((1.2, -1.0, 0.0), (1.5, 1.0, 1.0))], columns=1800))
    assert straight_on(DWAConfig(memory_s=5.0, memory_va=True), (wall,))  # the scan's own: not in V_a
    beside = tuple(_rock_ahead(x, t, y_lo=0.4, y_hi=0.8) for x, t in ((0.05, 0.0), (0.0, 0.1), (1.35, 1.0)))
    assert straight_on(DWAConfig(memory_s=5.0, memory_va=True), beside)  # 0.05 m clear of the margin
    assert not straight_on(DWAConfig(memory_s=5.0, memory_va=True, memory_margin_m=0.1), beside)
    trusting = DWAConfig(memory_s=5.0, memory_va=True)  # a trusted scan's V_a sees the memory too
    apart = dataclasses.replace(trusting, memory_trusted=False)  # and here it does not
    reliable = FakePredictor(constant_e(0.9), r_point=0.8)
    for config, blocked in ((trusting, True), (apart, False)):
        planner = DWAPlanner(config)
        for obs in (far, farther):
            planner.plan(obs, GOAL_AHEAD, reliable)
        d = planner.plan(near, GOAL_AHEAD, reliable)
        assert d.lidar_trusted
        straight = [c for c in d.candidates if c.w_radps == 0.0 and c.v_mps > 0]
        assert (not any(c.admissible for c in straight)) == blocked
    assert not straight_on(apart, (far, farther, near))  # the unreliable scan's V_a still sees it
    with pytest.raises(ParameterError, match="memory_va"):
        DWAConfig(memory_va=True)
    with pytest.raises(ParameterError, match="memory_trusted"):
        DWAConfig(memory_s=5.0, memory_trusted=False)
    with pytest.raises(ParameterError, match="memory_margin_m"):
        DWAConfig(memory_margin_m=-0.1)


def test_memory_va_does_not_hold_the_robot_beside_a_remembered_rock() -> None:
    """Standing 0.23 m beside a remembered rock (outside the plain margin, inside the memory's extra
    one, as a robot that came there under a trusted scan does), an unreliable scan's V_a still lets
    it drive on or turn away; only the turn that swings the body towards the rock is refused."""
    unreliable = FakePredictor(constant_e(0.9), r_point=0.2)
    planner = DWAPlanner(DWAConfig.preset("tracked-memory"))
    for x, t in ((0.05, 0.0), (0.0, 0.1), (1.35, 1.0), (2.0, 1.4)):
        planner.plan(_rock_ahead(x, t, y_lo=0.4, y_hi=0.8), GOAL_AHEAD, unreliable)
    d = planner.plan(_rock_ahead(2.35, 1.6, y_lo=0.4, y_hi=0.8), GOAL_AHEAD, unreliable)
    assert not d.lidar_trusted and d.mode == "best_q" and d.v_mps > 0
    moving = [c for c in d.candidates if c.v_mps > 0]
    assert all(c.in_search_space for c in moving if c.w_radps >= 0.0)  # on, or away from the rock
    assert not any(c.admissible for c in moving if c.w_radps < 0.0)  # the tail swings into it


def test_memory_defers_to_the_scan_where_the_scan_can_see() -> None:
    """A remembered trunk that the current scan sees is gone (the scan shows free space there) does
    not block: the memory fills the blind zone only, and holds solid returns only (no grass)."""
    trunk = observation(v=0.8, lidar=ray_cast_scan([Cylinder(1.6, 0.0, 0.2, 1.0)], columns=1800), stamp_s=0.0)
    gone = observation(v=0.8, lidar=ray_cast_scan([], columns=1800, stamp_s=0.1), stamp_s=0.1)
    planner = DWAPlanner(SAFE)
    assert not all(c.admissible for c in planner.plan(trunk, GOAL_AHEAD).candidates)
    assert all(c.admissible for c in planner.plan(gone, GOAL_AHEAD).candidates)
    memory = ObstacleMemory(CFG)
    points, solid, height = obstacle_returns(_grass_wall(), CFG)
    memory.update(0.0, (0.0, 0.0, 0.0), _grass_wall(), points, solid, height)
    assert len(memory) == 0 and points.shape[0] > 0


def test_returns_inside_the_body_are_not_obstacles() -> None:
    """A stem inside the body's outline is something the robot stands in (a hard object there would
    have been a collision): it blocks nothing; the same stem just ahead of the body does."""
    inside = ray_cast_scan([Cylinder(0.3, 0.0, 0.05, 1.0)], columns=1800)
    ahead = ray_cast_scan([Cylinder(SAFE.footprint_length_m / 2 + 0.15, 0.0, 0.05, 1.0)], columns=1800)
    pts = obstacle_points(inside, SAFE)
    assert not np.any((np.abs(pts[:, 0]) <= SAFE.footprint_length_m / 2)
                      & (np.abs(pts[:, 1]) <= SAFE.footprint_width_m / 2))
    d = DWAPlanner(SAFE).plan(observation(v=0.3, lidar=inside), GOAL_AHEAD)
    assert all(c.admissible for c in d.candidates)
    d = DWAPlanner(SAFE).plan(observation(v=0.3, lidar=ahead), GOAL_AHEAD)
    assert not any(c.admissible for c in d.candidates if c.w_radps == 0.0 and c.v_mps > 0)


def test_r_point_equal_to_r_th_is_unreliable() -> None:
    """Algorithm 1 tests r_point <= r_th: a point cloud exactly at the threshold is not trusted."""
    predictor = FakePredictor(constant_e(0.9), r_point=CFG.r_th)
    d = DWAPlanner().plan(observation(v=0.5, lidar=_grass_wall()), GOAL_AHEAD, predictor)
    assert not d.lidar_trusted


# -- e_th gate (lines 16-24) -----------------------------------------------------------------------
def test_e_th_gate_rejects_low_e_hat_and_picks_best_passing() -> None:
    """Candidates with min(E_hat) < e_th are skipped; the choice is the best Q among those that pass."""

    def e_fn(c: np.ndarray) -> np.ndarray:
        e = np.full((c.shape[0], 10), 0.9, np.float32)
        e[c[:, 1] >= 0.0, 7] = 0.3  # one late step below e_th fails the whole trajectory
        return e

    predictor = FakePredictor(e_fn, r_point=0.8)
    d = DWAPlanner().plan(observation(v=0.5, lidar=empty_scan()), GOAL_AHEAD, predictor)
    assert d.mode == "e_th_gate" and d.w_radps < 0
    passing = [c for c in d.candidates if c.in_search_space and c.passes_e_th]
    assert d.candidates[d.chosen].q == max(c.q for c in passing)
    better = [c for c in d.candidates if c.in_search_space and c.q > d.candidates[d.chosen].q]
    assert better and all(not c.passes_e_th for c in better)
    assert d.rejected_by_e_th == len(better)
    assert float(d.e_hat[d.chosen].min()) >= CFG.weights.e_th
    assert len(predictor.calls) == 1 and predictor.calls[0][1].shape == (CFG.k, 2)


def _sure_of_the_turns(c: np.ndarray) -> np.ndarray:
    """E_hat of a model unsure of the candidates that head for the goal (0.6, just above e_th) and sure
    of the left turns (0.9); the right turns fail the gate narrowly (0.55)."""
    e = np.full((c.shape[0], 10), 0.6, np.float32)
    e[c[:, 1] > 0.2] = 0.9
    e[c[:, 1] < -0.2] = 0.55
    return e


def test_success_weight_prefers_the_candidates_the_model_is_sure_of() -> None:
    """Algorithm 1 takes the best-Q candidate that passes e_th however narrowly; with ``success_weight``
    Q counts min(E_hat), so a left turn the model is sure of wins over heading straight for the goal,
    the reported Q is the ranking's, and the gate still keeps out the right turns below e_th."""
    obs = observation(v=0.5, lidar=empty_scan())
    plain = DWAPlanner().plan(obs, GOAL_AHEAD, FakePredictor(_sure_of_the_turns))
    assert plain.mode == "best_q" and abs(plain.w_radps) < 0.2
    weighted = DWAPlanner(DWAConfig(success_weight=5.0)).plan(obs, GOAL_AHEAD,
                                                              FakePredictor(_sure_of_the_turns))
    assert weighted.mode == "best_q" and weighted.w_radps > 0.2
    chosen = weighted.candidates[weighted.chosen]
    for a, b in zip(plain.candidates, weighted.candidates, strict=True):
        assert b.q == pytest.approx(a.q + 5.0 * a.e_min)
    assert chosen.q == max(c.q for c in weighted.candidates if c.in_search_space)
    # the weight never lets a candidate below e_th through: with the goal to the right and no left turn
    # the model is sure of, the right turns (0.55) lead Q even with the weight, and the gate passes them
    # over...
    unsure = FakePredictor(lambda c: np.minimum(_sure_of_the_turns(c), 0.6))
    right = DWAPlanner(DWAConfig(success_weight=5.0)).plan(obs, (2.0, -10.0), unsure)
    assert right.mode == "e_th_gate" and right.rejected_by_e_th > 0
    assert right.candidates[right.chosen].passes_e_th
    # ...and without a predictor (the LiDAR-only DWA) the weight changes nothing
    lidar_only = DWAPlanner(DWAConfig(success_weight=5.0)).plan(obs, GOAL_AHEAD)
    unweighted = DWAPlanner().plan(obs, GOAL_AHEAD)
    assert [c.q for c in lidar_only.candidates] == [c.q for c in unweighted.candidates]


def _algorithm1_one_at_a_time(
    decision: object, predictor: FakePredictor, obs: Observation, e_th: float
) -> int | None:
    """Algorithm 1 lines 16-24 as printed: argmax Q, score that one candidate, remove it, go to step 8."""
    cands = decision.candidates  # type: ignore[attr-defined]
    remaining = [i for i, c in enumerate(cands) if c.in_search_space]
    while remaining:
        best = max(remaining, key=lambda i: (cands[i].q, -i))  # argmax, first index on ties
        one = np.array([[cands[best].v_mps, cands[best].w_radps]])
        if predictor.predict(obs, one).e_hat.min() >= e_th:
            return best
        remaining.remove(best)
    return None


def test_batched_choice_equals_one_at_a_time_loop() -> None:
    """On random scenes, the one-batch choice equals Algorithm 1's one-candidate-at-a-time loop."""
    rng = np.random.default_rng(11)
    agreements = gated = 0
    for _ in range(120):
        a, b, phase = rng.uniform(-6, 6, 3)
        # E_hat depends on the candidate alone, as GrASPE's does.
        def e_fn(c: np.ndarray, a: float = a, b: float = b, phase: float = phase) -> np.ndarray:
            t = np.arange(10)[None, :]
            return (0.6 + 0.4 * np.sin(a * c[:, :1] + b * c[:, 1:] + phase + 0.1 * t)).astype(np.float32)

        posts = [
            Cylinder(*map(float, rng.uniform((0.8, -2.0, 0.05), (4.0, 2.0, 0.3))), 1.0)
            for _ in range(int(rng.integers(0, 6)))
        ]
        obs = observation(
            v=float(rng.uniform(0, 1)), w=float(rng.uniform(-1, 1)), lidar=ray_cast_scan(posts, columns=360)
        )
        goal = tuple(rng.uniform(-8, 8, 2))
        predictor = FakePredictor(e_fn, r_point=float(rng.choice([0.2, 0.8])))
        d = DWAPlanner().plan(obs, goal, predictor)
        if d.mode == "goal_reached":
            continue
        expected = _algorithm1_one_at_a_time(d, predictor, obs, CFG.weights.e_th)
        assert d.chosen == expected
        agreements += 1
        gated += d.mode == "e_th_gate"
    assert agreements > 100 and gated > 10


def test_geometry_beside_the_predictor_gives_the_same_decisions() -> None:
    """The LiDAR half on the second thread changes no decision (over a run with fallback turns),
    and a planner copy made with pickle works."""
    import pickle

    rng = np.random.default_rng(12)
    overlapped, serial = DWAPlanner(), DWAPlanner(overlap=False)
    for i in range(40):
        posts = [
            Cylinder(*map(float, rng.uniform((0.8, -2.0, 0.05), (4.0, 2.0, 0.3))), 1.0)
            for _ in range(int(rng.integers(0, 6)))
        ]
        obs = observation(
            v=float(rng.uniform(0, 1)), w=float(rng.uniform(-1, 1)), lidar=ray_cast_scan(posts, columns=360)
        )
        e = constant_e(float(rng.choice([0.3, 0.9])))
        predictor = FakePredictor(e, r_point=float(rng.choice([0.2, 0.8])))
        a = overlapped.plan(obs, (6.0, float(i % 5) - 2.0), predictor).to_dict()
        b = serial.plan(obs, (6.0, float(i % 5) - 2.0), predictor).to_dict()
        a.pop("timings_ms"), b.pop("timings_ms")
        assert a == b
    copy_ = pickle.loads(pickle.dumps(overlapped))
    assert copy_.plan(obs, (6.0, 0.0), predictor).mode == serial.plan(obs, (6.0, 0.0), predictor).mode


def test_select_candidate_without_gate_is_argmax() -> None:
    """Without a predictor the choice is the argmax of Q over V_r (first index on ties)."""
    q = np.array([1.0, 3.0, 3.0, 2.0])
    assert select_candidate(q, np.array([True, True, True, True]), None, 0.56) == (1, 0)
    assert select_candidate(q, np.array([True, False, True, True]), None, 0.56) == (2, 0)
    assert select_candidate(q, np.zeros(4, bool), None, 0.56) == (None, 0)


# -- fallback (DESIGN item 9) ----------------------------------------------------------------------
def test_no_candidate_passing_turns_towards_best_probability_then_stops() -> None:
    """Nothing passing: turn in place towards the best-E_hat side, keep that side, stop after N cycles."""

    def e_fn(c: np.ndarray) -> np.ndarray:
        return np.broadcast_to((0.3 + 0.2 * c[:, 1:]).astype(np.float32), (c.shape[0], 10)).copy()

    config = DWAConfig(fallback_max_cycles=4)
    planner = DWAPlanner(config)
    predictor = FakePredictor(e_fn, r_point=0.8)
    modes, ws = [], []
    for k in range(6):
        w_now = 0.0 if k == 0 else -0.2  # the robot turning the other way does not flip the direction
        d = planner.plan(observation(v=0.3, w=w_now, lidar=empty_scan()), GOAL_AHEAD, predictor)
        _assert_command_ok(d, config)
        modes.append(d.mode)
        ws.append(d.w_radps)
        assert d.chosen is None and d.v_mps == 0.0
    assert modes == ["fallback_turn"] * 4 + ["fallback_stop"] * 2
    assert ws[:4] == [config.recovery_w_radps] * 4 and ws[4:] == [0.0, 0.0]
    assert planner.stalled
    d = planner.plan(observation(v=0.0, lidar=empty_scan()), GOAL_AHEAD, FakePredictor(constant_e(0.9)))
    assert d.mode == "best_q" and not planner.stalled and planner.fallback_cycles == 0


def test_fallback_does_not_turn_into_an_obstacle() -> None:
    """Boxed in by posts that any in-place turn would hit, the LiDAR-only DWA stops instead of turning."""
    hx, hy = CFG.half_extent_m
    posts = [Cylinder(sx * (hx - 0.05), sy * (hy + 0.12), 0.04, 1.0) for sx in (-1, 1) for sy in (-1, 1)]
    posts.append(Cylinder(hx + 0.1, 0.0, 0.04, 1.0))  # and one right in front
    d = DWAPlanner().plan(observation(v=0.0, lidar=ray_cast_scan(posts, columns=1440)), GOAL_AHEAD)
    assert d.mode == "fallback_stop" and (d.v_mps, d.w_radps) == (0.0, 0.0)


def test_fallback_backs_off_when_neither_turn_is_safe() -> None:
    """Boxed in so that neither turn is safe, with ``backoff_mps`` the robot backs straight up while
    the way back is admissible, for at most ``backoff_max_m``, then stops; a wall behind it stops it
    at once; off by default; a passing candidate ends the run and restores the budget."""
    hx, hy = CFG.half_extent_m
    posts = [Cylinder(sx * (hx - 0.05), sy * (hy + 0.12), 0.04, 1.0) for sx in (-1, 1) for sy in (-1, 1)]
    posts.append(Cylinder(hx + 0.1, 0.0, 0.04, 1.0))
    boxed = observation(v=0.0, lidar=ray_cast_scan(posts, columns=1440))
    config = DWAConfig(backoff_mps=0.2, backoff_max_m=0.1)  # 0.02 m a cycle: five cycles
    planner = DWAPlanner(config)
    decisions = [planner.plan(boxed, GOAL_AHEAD) for _ in range(7)]
    assert [d.mode for d in decisions] == ["fallback_backoff"] * 5 + ["fallback_stop"] * 2
    assert all((d.v_mps, d.w_radps) == (-0.2, 0.0) for d in decisions[:5])
    wall = Box((-hx - 0.15, -2.0, 0.0), (-hx - 0.1, 2.0, 1.0))
    walled = observation(v=0.0, lidar=ray_cast_scan([*posts, wall], columns=1440))
    assert DWAPlanner(config).plan(walled, GOAL_AHEAD).mode == "fallback_stop"
    assert DWAPlanner().plan(boxed, GOAL_AHEAD).mode == "fallback_stop"
    free = observation(v=0.0, lidar=empty_scan())
    assert planner.plan(free, GOAL_AHEAD, FakePredictor(constant_e(0.9))).mode == "best_q"
    assert planner.plan(boxed, GOAL_AHEAD).mode == "fallback_backoff"
    with pytest.raises(ParameterError, match="backoff_mps"):
        DWAConfig(backoff_mps=2.0)


def test_untrusted_lidar_fallback_turn_is_checked_against_solid_returns() -> None:
    """When the point cloud is unreliable, solid returns (posts at the corners) still veto the
    fallback turn, scattered ones (grass all round) do not, by default (``solid_turn``) and with
    ``DWAConfig.cautious``; with ``solid_turn=False`` no return of an unreliable scan vetoes it."""
    hx, hy = SAFE.half_extent_m
    posts = [Cylinder(sx * (hx - 0.05), sy * (hy + 0.22), 0.12, 1.0) for sx in (-1, 1) for sy in (-1, 1)]
    obs = observation(v=0.0, lidar=ray_cast_scan(posts, columns=1800))
    failing = FakePredictor(constant_e(0.1), r_point=0.1)
    grass = ray_cast_scan(grass=[Box((-3.0, -3.0, 0.0), (3.0, 3.0, 0.9))], columns=1800)
    for config in (SAFE, DWAConfig()):
        d = DWAPlanner(config).plan(obs, GOAL_AHEAD, failing)
        assert d.mode == "fallback_stop" and (d.v_mps, d.w_radps) == (0.0, 0.0)
        d = DWAPlanner(config).plan(observation(v=0.0, lidar=grass), GOAL_AHEAD, failing)
        assert d.mode == "fallback_turn" and abs(d.w_radps) == CFG.recovery_w_radps
    d = DWAPlanner(DWAConfig(solid_turn=False)).plan(obs, GOAL_AHEAD, failing)
    assert d.mode == "fallback_turn" and abs(d.w_radps) == CFG.recovery_w_radps


def test_fallback_turn_remembers_solid_returns_for_turn_memory_s() -> None:
    """With ``turn_memory_s`` the solid returns that vetoed an unreliable scan's turn still veto it in
    a later scan that shows none (the solid test passes none of a trunk's returns in some scans),
    carried through the robot's motion in the odometry frame, until they are older than the window;
    without it only the current scan counts."""
    hx, hy = SAFE.half_extent_m
    posts = [Cylinder(sx * (hx - 0.05), sy * (hy + 0.22), 0.12, 1.0) for sx in (-1, 1) for sy in (-1, 1)]
    failing = FakePredictor(constant_e(0.1), r_point=0.1)
    pose0, pose1 = Pose(2.0, 1.0, 0.3), Pose(2.0, 1.0, 0.34)  # turned a little between the scans

    def cycle(planner: DWAPlanner, t: float, pose: Pose, shapes: list[Cylinder]) -> Decision:
        scan = ray_cast_scan(shapes, columns=1800, stamp_s=t)
        return planner.plan(observation(v=0.0, pose=pose, lidar=scan, stamp_s=t), (10.0, 4.0), failing)

    for memory_s, vetoed in ((1.0, True), (0.0, False)):
        planner = DWAPlanner(DWAConfig(turn_memory_s=memory_s))
        assert cycle(planner, 0.0, pose0, posts).mode == "fallback_stop"
        d = cycle(planner, 0.1, pose1, [])
        assert d.mode == ("fallback_stop" if vetoed else "fallback_turn"), memory_s
        assert cycle(planner, 1.5, pose1, []).mode == "fallback_turn"  # older than the window
    far = DWAPlanner(DWAConfig(turn_memory_s=1.0))  # the same posts 3 m away: no veto after the move
    assert cycle(far, 0.0, pose0, posts).mode == "fallback_stop"
    assert cycle(far, 0.1, Pose(-1.0, 1.0, 0.3), []).mode == "fallback_turn"
    with pytest.raises(ParameterError, match="turn_memory_s"):
        DWAConfig(turn_memory_s=-1.0)


def test_fallback_turn_with_turn_scan_age_counts_the_scans_age() -> None:
    """Posts that leave an in-place turn 0.295 rad either way: enough to stop from 0.5 rad/s
    (0.258 rad with the reaction time) with a fresh scan; with ``turn_scan_age`` a scan 0.1 s old
    adds the 0.05 rad turned since, too much, and the robot stops; without it the age is not counted."""
    t = math.radians(10.0)
    posts = [Cylinder(sx * 0.85 * math.cos(t), sy * 0.85 * math.sin(t), 0.1, 1.0)
             for sx in (-1, 1) for sy in (-1, 1)]
    scan = ray_cast_scan(posts, columns=1800, stamp_s=0.0)
    free = turn_clearance(np.array([-0.5, 0.5]), obstacle_points(scan, CFG), CFG)
    assert np.allclose(free, 3 * math.pi / 32)  # the precondition: 0.295 rad each way
    failing = FakePredictor(constant_e(0.1), r_point=0.8)  # a trusted scan: every return counts
    for age_on, stamp, mode in ((False, 0.1, "fallback_turn"), (True, 0.0, "fallback_turn"),
                                (True, 0.1, "fallback_stop")):
        d = DWAPlanner(DWAConfig(turn_scan_age=age_on)).plan(
            observation(v=0.0, lidar=scan, stamp_s=stamp), GOAL_AHEAD, failing)
        assert d.mode == mode, (age_on, stamp)


def test_lidar_blocked_at_a_creep_defers_to_the_gate() -> None:
    """A trusted scan that admits nothing (a wall of returns just ahead, jittering as pliable plants'
    do): at rest, GrASPE's gate picks a creep velocity without V_a; at speed, the robot brakes first;
    a gate that passes nothing still ends in the fallback; the LiDAR-only DWA never creeps; with the
    safety options, or ``solid_creep`` alone, a hard wall (solid returns) stops the creep, the
    jittering one does not."""
    hx, _ = CFG.half_extent_m
    wall = [Box((hx + 0.05, -3.0, 0.0), (hx + 0.1, 3.0, 1.0))]
    hard = ray_cast_scan(wall, columns=1800)
    jitter = np.random.default_rng(0).normal(0.0, 0.054, hard.ranges_m.shape)  # foliage: 5 cm + 2 cm
    scan = dataclasses.replace(hard, ranges_m=hard.ranges_m + jitter)
    passing = FakePredictor(constant_e(0.9), r_point=0.8)
    d = DWAPlanner().plan(observation(v=0.0, lidar=scan), GOAL_AHEAD, passing)
    assert d.mode == "lidar_blocked" and d.lidar_trusted
    assert 0.0 < d.v_mps <= CFG.blocked_creep_mps and d.chosen is not None
    assert not any(s.admissible for s in d.candidates if s.v_mps >= CFG.min_speed_mps)
    _assert_command_ok(d)
    fast = DWAPlanner().plan(observation(v=0.8, lidar=scan), GOAL_AHEAD, passing)
    assert fast.mode.startswith("fallback") and fast.v_mps == 0.0
    failing = DWAPlanner().plan(observation(v=0.0, lidar=scan), GOAL_AHEAD, FakePredictor(constant_e(0.2)))
    assert failing.mode.startswith("fallback") and failing.v_mps == 0.0
    off = DWAPlanner(DWAConfig(blocked_creep_mps=0.0)).plan(
        observation(v=0.0, lidar=scan), GOAL_AHEAD, passing)
    assert off.mode.startswith("fallback")
    assert DWAPlanner().plan(observation(v=0.0, lidar=scan), GOAL_AHEAD).mode.startswith("fallback")
    safe = DWAPlanner(SAFE).plan(observation(v=0.0, lidar=scan), GOAL_AHEAD, passing)
    assert safe.mode == "lidar_blocked"  # the jittering wall does not stop the creep
    hard_safe = DWAPlanner(SAFE).plan(observation(v=0.0, lidar=hard), GOAL_AHEAD, passing)
    assert hard_safe.mode.startswith("fallback")
    assert DWAPlanner().plan(observation(v=0.0, lidar=hard), GOAL_AHEAD, passing).mode == "lidar_blocked"
    creep_checked = DWAPlanner(DWAConfig(solid_creep=True))  # the creep's check alone, no solid V_a
    assert creep_checked.plan(observation(v=0.0, lidar=scan), GOAL_AHEAD, passing).mode == "lidar_blocked"
    assert creep_checked.plan(observation(v=0.0, lidar=hard), GOAL_AHEAD, passing).mode.startswith("fallback")


# -- goal -------------------------------------------------------------------------------------------
def test_goal_within_d_th_stops_without_prediction() -> None:
    """A goal closer than d_th gives a stop (Algorithm 1's loop ends) and no predictor call."""
    predictor = FakePredictor(constant_e(0.9))
    pose = Pose(x=2.0, y=1.0, yaw=0.3)
    d = DWAPlanner().plan(observation(v=0.7, pose=pose, lidar=empty_scan()), (2.3, 1.3), predictor)
    assert d.mode == "goal_reached" and d.is_stop and d.d_goal_m < 0.5
    assert not predictor.calls


def test_goal_is_taken_in_the_odometry_frame() -> None:
    """A goal straight ahead of a robot facing +y (odometry frame) is approached without turning."""
    pose = Pose(x=1.0, y=2.0, yaw=math.pi / 2)
    d = DWAPlanner().plan(observation(v=0.5, pose=pose, lidar=empty_scan()), (1.0, 9.0))
    assert d.w_radps == 0.0 and d.d_goal_m == pytest.approx(7.0)


# -- robustness -------------------------------------------------------------------------------------
def _nan_cases() -> dict[str, tuple[Observation, FakePredictor | None]]:
    nan = math.nan
    scan = ray_cast_scan([Cylinder(2.0, 0.2, 0.2, 1.0)])
    el, az = scan.elevation_rad, scan.azimuth_rad
    bad_ranges = np.array(scan.ranges_m)
    bad_ranges[::2, ::3] = np.inf
    bad_ranges[1::2, ::5] = -np.inf
    bad_scan = dataclasses.replace(scan, ranges_m=bad_ranges, elevation_rad=el, azimuth_rad=az)
    good = FakePredictor(constant_e(0.9))
    return {
        "nan pose": (observation(pose=Pose(x=nan), lidar=scan), good),
        "nan twist": (observation(v=nan, w=nan, lidar=scan), good),
        "inf twist": (observation(v=math.inf, w=-math.inf, lidar=scan), None),
        "nan stamp": (observation(stamp_s=nan, lidar=scan), good),
        "nan history": (observation(lidar=scan, history=np.full((50, 2), nan, np.float32)), good),
        "inf ranges": (observation(v=0.5, lidar=bad_scan), None),
        "nan e_hat": (observation(v=0.5, lidar=scan), FakePredictor(constant_e(nan))),
        "nan reliabilities": (observation(v=0.5, lidar=scan), FakePredictor(constant_e(0.9), nan, nan)),
        "huge twist": (observation(v=50.0, w=-40.0, lidar=scan), None),
    }


@pytest.mark.parametrize("case", list(_nan_cases()))
def test_non_finite_inputs_never_give_a_non_finite_command(case: str) -> None:
    """NaN or infinite odometry, stamps, history, ranges, E_hat or reliabilities give a finite command."""
    obs, predictor = _nan_cases()[case]
    planner = DWAPlanner()
    for _ in range(3):
        d = planner.plan(obs, GOAL_AHEAD, predictor)
        _assert_command_ok(d)
        json.dumps(d.to_dict())
    if case in ("nan pose", "nan twist", "inf twist", "nan stamp"):
        assert d.mode == "invalid_odometry" and d.is_stop
    if case == "nan e_hat":
        assert d.mode.startswith("fallback")
    if case == "nan history":
        assert np.isfinite(predictor.calls[-1][0].velocity_history).all()  # type: ignore[union-attr]


def test_non_finite_goal_is_refused() -> None:
    """A goal with NaN is a caller error: ParameterError naming goal_xy."""
    with pytest.raises(ParameterError, match="goal_xy"):
        DWAPlanner().plan(observation(lidar=empty_scan()), (math.nan, 1.0))


def test_stale_lidar_counts_as_missing() -> None:
    """A scan older than the max age is dropped: the predictor sees no LiDAR, r_point is 0, V_a is off."""
    predictor = FakePredictor(constant_e(0.9), r_point=0.95)
    obs = observation(stamp_s=10.0, v=0.5, lidar=ray_cast_scan([Cylinder(1.2, 0.0, 0.2, 1.0)], stamp_s=9.0))
    d = DWAPlanner().plan(obs, (20.0, 0.0), predictor)
    assert "lidar" in d.stale and d.r_point == 0.0 and not d.lidar_trusted
    assert predictor.calls[0][0].lidar is None
    fresh = dataclasses.replace(obs, lidar=dataclasses.replace(obs.lidar, stamp_s=9.8))
    d_fresh = DWAPlanner().plan(fresh, (20.0, 0.0), predictor)
    assert not d_fresh.stale and d_fresh.lidar_trusted


def test_stale_scan_stops_lidar_only_dwa() -> None:
    """The LiDAR-only DWA with a stale (or no) scan does not drive blind: it stops."""
    obs = observation(stamp_s=10.0, v=0.5, lidar=empty_scan(stamp_s=9.0))
    for o in (obs, dataclasses.replace(obs, lidar=None)):
        d = DWAPlanner().plan(o, GOAL_AHEAD)
        assert d.mode == "fallback_stop" and d.is_stop


def test_stale_camera_is_hidden_from_predictor() -> None:
    """A camera frame older than the max age reaches the predictor as no image (r_img 0)."""
    intr = CameraIntrinsics.from_hfov(8, 6, 1.2)
    frame = CameraFrame(4.0, np.zeros((6, 8, 3), np.uint8), intr, MountPose(x=0.4, z=0.6))
    base_obs = observation(stamp_s=5.0, v=0.3, lidar=empty_scan(stamp_s=5.0))
    obs = dataclasses.replace(base_obs, camera=frame)
    predictor = FakePredictor(constant_e(0.9), r_img=0.9)
    d = DWAPlanner().plan(obs, GOAL_AHEAD, predictor)
    assert predictor.calls[0][0].camera is None and d.r_img == 0.0 and "camera" in d.stale


def test_stale_odometry_stops() -> None:
    """Odometry older than the max age is no pose at all: the planner stops."""
    obs = observation(stamp_s=3.0, lidar=empty_scan(stamp_s=3.0))
    obs = dataclasses.replace(obs, odometry=Odometry(1.0, Pose(), Twist(0.5, 0.0, 0.0)))
    d = DWAPlanner().plan(obs, GOAL_AHEAD)
    assert d.mode == "invalid_odometry" and d.is_stop and "odometry" in d.stale


def test_prediction_with_wrong_row_count_is_refused() -> None:
    """An E_hat without one row per candidate is refused rather than guessed at."""
    predictor = FakePredictor(lambda c: np.full((c.shape[0] - 1, 10), 0.9, np.float32))
    with pytest.raises(InvalidSensorDataError, match="e_hat"):
        DWAPlanner().plan(observation(lidar=empty_scan()), GOAL_AHEAD, predictor)


# -- configuration and records ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "field, value",
    [("v_max_mps", 0.0), ("n_w", 0), ("r_th", 1.5), ("a_v_mps2", math.nan), ("v_min_mps", 2.0),
     ("obstacle_min_height_m", 1.5), ("recovery_w_radps", 3.0), ("min_speed_mps", -0.1),
     ("success_weight", -1.0), ("success_weight", math.nan)],
)
def test_config_rejects_bad_fields(field: str, value: float) -> None:
    """A DWAConfig field outside its range raises ParameterError naming that field."""
    with pytest.raises(ParameterError, match=field):
        DWAConfig(**{field: value})


def test_weights_follow_parameter_table() -> None:
    """Default weights are the table's: gamma_1 heading 2.4, gamma_2 velocity 0.5, gamma_3 obstacle 3.2."""
    w = DWAConfig().weights
    assert (w.gamma_1, w.gamma_2, w.gamma_3, w.e_th, w.d_th) == (2.4, 0.5, 3.2, 0.56, 0.5)
    assert w == PlannerParams()
    assert DWAConfig().horizon_s == pytest.approx(3.0) and DWAConfig().r_th == 0.4


def test_decision_records_terms_and_is_json_safe() -> None:
    """A decision carries every candidate's terms, E_hat, reliabilities and timings, and is JSON-safe."""
    d = DWAPlanner().plan(observation(v=0.5, lidar=_grass_wall()), GOAL_AHEAD, FakePredictor(constant_e(0.9)))
    out = json.loads(json.dumps(d.to_dict()))
    assert len(out["candidates"]) == CFG.k and np.array(out["e_hat"]).shape == (CFG.k, 10)
    assert {"window", "predict", "obstacles", "total"} <= set(out["timings_ms"])
    assert out["prediction_timings_ms"] == {"gnn": 0.1}
    assert d.e_hat is not None and not d.e_hat.flags.writeable


def test_planning_bench_reports_the_cycle_and_its_stages() -> None:
    """bench_planning times whole cycles, with and without a predictor, and counts their modes."""
    from graspe.fusion.bench import untrained_predictor
    from graspe.planner.bench import bench_planning

    for predictor in (None, untrained_predictor("tiny")):
        r = bench_planning(DWAPlanner(), predictor, repeats=3, warmup=1)
        assert r["cycle_ms"] > 0 and r["rate_hz"] == pytest.approx(1000 / r["cycle_ms"], rel=1e-2)
        assert sum(r["modes"].values()) == 3 and r["candidates"] > 0
        assert {"window", "obstacles", "total"} <= set(r["stages_ms"])
        assert ("predict" in r["stages_ms"]) == (predictor is not None)
        assert bool(r["prediction_stages_ms"]) == (predictor is not None)
    with pytest.raises(ValueError, match="repeats"):
        bench_planning(DWAPlanner(), None, repeats=0)


def test_presets_name_the_planner_configurations() -> None:
    """``DWAConfig.preset`` gives the default, cautious, solid, tracked-turn and tracked-memory
    configurations by name; an unknown name is refused with the known ones listed."""
    from graspe.planner.dwa import PLANNER_PRESETS

    assert PLANNER_PRESETS == ("default", "cautious", "solid", "tracked-turn", "tracked-memory",
                               "tracked-memory-tagged", "tracked-memory-tagged-distance",
                               "tracked-memory-tagged-distance-success")
    assert DWAConfig.preset("default") == DWAConfig()
    assert DWAConfig.preset("cautious") == DWAConfig.cautious()
    assert DWAConfig.preset("solid") == DWAConfig(solid_obstacles=True)
    assert DWAConfig.preset("tracked-turn") == DWAConfig(turn_memory_s=1.0, turn_scan_age=True)
    assert DWAConfig.preset("tracked-memory") == DWAConfig(
        turn_memory_s=1.0, turn_scan_age=True, memory_s=5.0, memory_va=True, memory_margin_m=0.1
    )
    assert DWAConfig.preset("tracked-memory-tagged") == dataclasses.replace(
        DWAConfig.preset("tracked-memory"), tagged_obstacles=True
    )
    assert DWAConfig.preset("tracked-memory-tagged-distance") == dataclasses.replace(
        DWAConfig.preset("tracked-memory"), tagged_distance=True
    )
    assert DWAConfig.preset("tracked-memory-tagged-distance-success") == dataclasses.replace(
        DWAConfig.preset("tracked-memory-tagged-distance"), success_weight=5.0
    )
    known = ", ".join(PLANNER_PRESETS)
    with pytest.raises(ParameterError, match=f"expected one of {known}"):
        DWAConfig.preset("bold")


def test_a_planner_name_sets_fields_after_its_preset() -> None:
    """``PRESET,FIELD=VALUE,...`` is the preset with those fields set (the weights as ``weights.NAME``),
    :func:`planner_name` spells it one way, and a bad field or value is refused by name."""
    from graspe.planner.dwa import planner_name

    base = DWAConfig.preset("tracked-memory-tagged-distance-success")
    got = DWAConfig.preset("tracked-memory-tagged-distance-success,success_weight=3")
    assert got == dataclasses.replace(base, success_weight=3.0)
    assert DWAConfig.preset("default,weights.e_th=0.6,n_v=9,solid_va=true,contact_margin_m=none") == (
        DWAConfig(weights=dataclasses.replace(DWAConfig().weights, e_th=0.6), n_v=9, solid_va=True,
                  contact_margin_m=None))
    assert planner_name(" default , weights.e_th = 0.6, n_v=9,solid_va=YES") == (
        "default,n_v=9,solid_va=true,weights.e_th=0.6")
    assert planner_name("tracked-memory") == "tracked-memory"
    for bad, message in (
        ("default,bogus=1", "'bogus' is not a field a planner name sets; those are"),
        ("default,success_weight", "expected FIELD=VALUE after the preset"),
        ("default,success_weight=high", "success_weight takes float, not 'high'"),
        ("default,n_v=2.5", "n_v takes int"),
        ("default,solid_va=maybe", "solid_va takes true or false"),
        ("default,success_weight=1,success_weight=2", "success_weight is set twice"),
        ("default,success_weight=nan", "success_weight takes float"),
        ("default,weights=1", "'weights' is not a field"),
        ("bold,success_weight=1", "expected one of default"),
    ):
        with pytest.raises(ParameterError, match=re.escape(message)):
            planner_name(bad)
    with pytest.raises(ParameterError, match="success_weight"):  # the configuration's own checks
        DWAConfig.preset("default,success_weight=-1")


def test_solid_obstacles_walk_the_lidar_only_dwa_through_grass_not_into_a_trunk() -> None:
    """With ``solid_obstacles`` the LiDAR-only DWA drives straight into a grass patch, whose scattered
    returns stop Fox's DWA, and still keeps out of a trunk's way (its returns are solid)."""
    grass = observation(v=0.5, lidar=_grass_wall())
    plain = DWAPlanner().plan(grass, GOAL_AHEAD)
    solid = DWAPlanner(DWAConfig.preset("solid")).plan(grass, GOAL_AHEAD)
    assert not any(c.admissible for c in plain.candidates if c.w_radps == 0.0 and c.v_mps >= 0.5)
    assert all(c.admissible for c in solid.candidates) and solid.w_radps == 0.0 and solid.v_mps > 0.5
    trunk = observation(v=0.8, lidar=ray_cast_scan([Cylinder(1.6, 0.0, 0.2, 1.0)], columns=1800))
    d = DWAPlanner(DWAConfig.preset("solid")).plan(trunk, GOAL_AHEAD)
    fastest = [c for c in d.candidates if c.w_radps == 0.0 and c.v_mps == max(x.v_mps for x in d.candidates)]
    assert fastest and not any(c.admissible for c in fastest)
    assert d.w_radps != 0.0 or d.v_mps < fastest[0].v_mps


def test_tagged_obstacles_are_the_returns_the_predictors_tagger_marks() -> None:
    """With ``tagged_obstacles`` a trusted grass wall is open when the predictor's tagger takes its
    returns for pliable, and the same wall as Algorithm 1's when it takes them all for obstacles;
    the option needs a predictor that carries a tagger."""
    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger as _sure_tagger

    grass = observation(v=0.5, lidar=_grass_wall())
    cfg = DWAConfig(tagged_obstacles=True)
    open_ = FakePredictor(constant_e(0.9))
    open_.tagger = _sure_tagger(False)  # type: ignore[attr-defined]
    wall = FakePredictor(constant_e(0.9))
    wall.tagger = _sure_tagger(True)  # type: ignore[attr-defined]
    d_open = DWAPlanner(cfg).plan(grass, GOAL_AHEAD, open_)
    d_wall = DWAPlanner(cfg).plan(grass, GOAL_AHEAD, wall)
    d_plain = DWAPlanner().plan(grass, GOAL_AHEAD, FakePredictor(constant_e(0.9)))
    assert d_open.lidar_trusted and all(c.admissible for c in d_open.candidates)
    assert d_open.w_radps == 0.0 and d_open.v_mps > 0.5
    assert [c.admissible for c in d_wall.candidates] == [c.admissible for c in d_plain.candidates]
    assert [c.distance for c in d_wall.candidates] == [c.distance for c in d_plain.candidates]
    assert any(not c.admissible for c in d_wall.candidates)
    with pytest.raises(ParameterError, match=r"tagged_obstacles.*return tagger"):
        DWAPlanner(cfg).plan(grass, GOAL_AHEAD, FakePredictor(constant_e(0.9)))
    with pytest.raises(ParameterError, match="tagged_obstacles"):
        DWAPlanner(cfg).plan(grass, GOAL_AHEAD)


def test_tagged_distance_changes_the_distance_term_alone() -> None:
    """With ``tagged_distance`` and a tagger that takes the grass for pliable, the distance term sees
    open ground while V_a still refuses what Algorithm 1's refuses."""
    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger

    grass = observation(v=0.5, lidar=_grass_wall())
    open_ = FakePredictor(constant_e(0.9))
    open_.tagger = _constant_tagger(False)  # type: ignore[attr-defined]
    d = DWAPlanner(DWAConfig(tagged_distance=True)).plan(grass, GOAL_AHEAD, open_)
    d_plain = DWAPlanner().plan(grass, GOAL_AHEAD, FakePredictor(constant_e(0.9)))
    d_open = DWAPlanner(DWAConfig(tagged_obstacles=True)).plan(grass, GOAL_AHEAD, open_)
    assert [c.admissible for c in d.candidates] == [c.admissible for c in d_plain.candidates]
    assert any(not c.admissible for c in d.candidates)
    assert [c.distance for c in d.candidates] == [c.distance for c in d_open.candidates]
    assert [c.distance for c in d.candidates] != [c.distance for c in d_plain.candidates]
    with pytest.raises(ParameterError, match="tagged_distance"):
        DWAPlanner(DWAConfig(tagged_distance=True)).plan(grass, GOAL_AHEAD, FakePredictor(constant_e(0.9)))


def test_va_brakes_from_the_current_speed_when_faster() -> None:
    """With ``brake_from_current`` a candidate slower than the robot is checked with the robot's own
    stopping distance (it has not slowed down yet); candidates faster than the robot are checked as
    before, and so is everything when the option is off."""
    off, on = DWAConfig(), DWAConfig(brake_from_current=True)
    cand = np.array([[0.7, 0.0], [1.0, 0.0]])
    free = np.array([0.45, 0.45])
    no_turn = np.full(2, np.inf)
    # 0.7 m/s stops in 0.07 + 0.36 m, 1.0 m/s in 0.1 + 0.67 m (a_v 1, jerk 3, reaction 0.1 s)
    assert admissible_velocities(cand, free, no_turn, off, current_v_mps=1.0).tolist() == [True, False]
    assert admissible_velocities(cand, free, no_turn, on, current_v_mps=1.0).tolist() == [False, False]
    assert admissible_velocities(cand, free, no_turn, on, current_v_mps=0.5).tolist() == [True, False]
    roomy = np.array([0.8, 0.8])
    assert admissible_velocities(cand, roomy, no_turn, on, current_v_mps=1.0).tolist() == [True, True]


def test_dwa_re_exports_the_planner_modules_public_names() -> None:
    """``graspe.planner.dwa`` still offers what its configuration, geometry and memory modules define
    (the names it held before they moved), as the same objects."""
    import graspe.planner.config as config
    import graspe.planner.dwa as dwa
    import graspe.planner.geometry as geometry
    import graspe.planner.memory as memory

    frames = {"nearest_column", "to_footprint", "to_odometry"}  # helpers, new with the geometry module
    for module in (config, geometry, memory):
        for name in set(module.__all__) - frames:
            assert name in dwa.__all__, name
            assert getattr(dwa, name) is getattr(module, name), name


def test_the_planner_package_loads_its_names_on_first_use() -> None:
    """Importing the geometry alone leaves the planner, the navigator and ruckig unloaded (a fresh
    interpreter); the package's names still resolve to their modules' objects."""
    import subprocess
    import sys

    probe = ("import sys, graspe.planner.geometry; "
             "print(sorted(m for m in ('graspe.planner.dwa', 'graspe.planner.navigator', 'ruckig') "
             "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"

    import graspe.planner as planner
    import graspe.planner.navigator as navigator
    import graspe.planner.shaping as shaping

    assert planner.Navigator is navigator.Navigator and planner.SPOT_LIMITS is shaping.SPOT_LIMITS
    assert set(planner.__all__) <= set(dir(planner))
    with pytest.raises(AttributeError, match="no attribute 'Planner'"):
        _ = planner.Planner  # type: ignore[attr-defined]
