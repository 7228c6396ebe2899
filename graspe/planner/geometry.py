"""The planner's geometry: velocity windows, trajectories, obstacle returns and collision checks.

Pure functions of numpy arrays and a :class:`~graspe.planner.config.DWAConfig`: V_s and V_d
(:func:`velocity_space`, :func:`dynamic_window`, :func:`sample_window`), the candidates' arcs
(:func:`predict_trajectory`, :func:`predict_path`), the LiDAR's obstacle returns and their solid
subset (:func:`obstacle_points`, :func:`obstacle_returns`, :func:`obstacle_cells`,
:func:`solid_returns`), the footprint's collision check (:func:`collision_index`), free paths and
V_a (:func:`obstacle_distance`, :func:`turn_clearance`, :func:`admissible_velocities`), and the frame
changes between the footprint and the odometry frame. The planner (:mod:`graspe.planner.dwa`) and
the model's geometric prior (:mod:`graspe.fusion.prior`) share them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from graspe.interfaces import LidarScan
from graspe.jit import kernel
from graspe.planner.config import DWAConfig


# -- Algorithm 1, step by step --------------------------------------------------------------------
@dataclass(frozen=True)
class Window:
    """A rectangle of velocities ``[v_lo, v_hi] x [w_lo, w_hi]`` [m/s, rad/s]."""

    v_lo: float
    v_hi: float
    w_lo: float
    w_hi: float


def velocity_space(config: DWAConfig) -> Window:
    """V_s (Algorithm 1, line 4): every velocity the robot may be asked for."""
    return Window(config.v_min_mps, config.v_max_mps, -config.w_max_radps, config.w_max_radps)


def dynamic_window(v_mps: float, w_radps: float, config: DWAConfig) -> Window:
    """V_s ∩ V_d (line 6): the velocities reachable from ``(v, w)`` within Δt, inside V_s.

    ``V_d = [v - v̇ Δt, v + v̇ Δt] x [w - ω̇ Δt, w + ω̇ Δt]``. A current velocity outside V_s (reversing,
    turning faster than w_max) is first brought into V_s, so the window is never empty.
    """
    vs = velocity_space(config)
    v = min(max(v_mps, vs.v_lo), vs.v_hi)
    w = min(max(w_radps, vs.w_lo), vs.w_hi)
    dv = config.a_v_mps2 * config.window_dt_s  # [m/s]
    dw = config.a_w_radps2 * config.window_dt_s  # [rad/s]
    return Window(max(vs.v_lo, v - dv), min(vs.v_hi, v + dv), max(vs.w_lo, w - dw), min(vs.w_hi, w + dw))


def _axis(lo: float, hi: float, n: int) -> np.ndarray:
    return np.linspace(lo, hi, n) if n > 1 else np.array([(lo + hi) / 2.0])


def sample_window(window: Window, n_v: int, n_w: int) -> np.ndarray:
    """The ``(n_v n_w, 2)`` candidates ``(v [m/s], w [rad/s])`` on an even grid over ``window``.

    Ordered v-major (all w for the lowest v first). A single sample sits at the window's centre.
    """
    vs = _axis(window.v_lo, window.v_hi, n_v)  # [m/s]
    ws = _axis(window.w_lo, window.w_hi, n_w)  # [rad/s]
    grid = np.stack(np.meshgrid(vs, ws, indexing="ij"), axis=-1).reshape(-1, 2)
    return np.ascontiguousarray(grid, dtype=np.float64)


def predict_trajectory(candidates: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Poses ``(K, S, 3)`` of ``(x [m], y [m], yaw [rad])`` for each candidate held constant.

    The robot starts at the origin of the footprint frame facing +x; a constant ``(v, w)`` drives the
    arc ``x = v/w sin(w t)``, ``y = v/w (1 - cos(w t))``, ``yaw = w t`` (a straight line when w = 0).

    Args:
        candidates: ``(K, 2)`` velocities ``(v, w)``.
        times_s: ``(S,)`` sample times [s].
    """
    v = candidates[:, 0:1]
    w = candidates[:, 1:2]
    t = np.asarray(times_s, dtype=np.float64)[None, :]
    yaw = w * t
    straight = np.abs(w) < 1e-9
    w_safe = np.where(straight, 1.0, w)
    x = np.where(straight, v * t, v / w_safe * np.sin(yaw))
    y = np.where(straight, 0.5 * v * w * t * t, v / w_safe * (1.0 - np.cos(yaw)))
    return np.stack([x, y, yaw], axis=-1)


def obstacle_points(scan: LidarScan | None, config: DWAConfig) -> np.ndarray:
    """``(N, 2)`` xy [m] of the LiDAR returns that are obstacles to the footprint.

    A return is an obstacle when its footprint-frame height lies in
    ``(obstacle_min_height_m, obstacle_max_height_m]`` (above the ground, below the robot's top) and it
    lies within reach of any candidate trajectory (and, with ``ignore_inside_body``, outside the
    body's outline). Non-finite points are dropped.
    See :func:`obstacle_returns` for the arithmetic.
    """
    return obstacle_returns(scan, config, with_solid=False)[0]


def obstacle_returns(
    scan: LidarScan | None, config: DWAConfig, with_solid: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(points, solid, height)``: the obstacle returns' ``(N, 2)`` xy [m] (:func:`obstacle_points`),
    ``(N,)`` bool, whether each lies on a locally consistent surface (:func:`solid_returns`; all
    False without ``with_solid``), and ``(N,)`` their heights z [m], all in the footprint frame.
    Their cells of the organised scan are :func:`obstacle_cells`'.
    """
    if scan is None:
        return np.zeros((0, 2)), np.zeros(0, dtype=bool), np.zeros(0)
    rows, cols, xy, z = obstacle_cells(scan, config)
    solid = solid_returns(scan, rows, cols, config) if with_solid else np.zeros(rows.size, dtype=bool)
    return xy, solid, z


def obstacle_cells(
    scan: LidarScan, config: DWAConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, cols, xy, z)`` of the obstacle returns (:func:`obstacle_points`): their ring and
    column in the organised scan, ``(N, 2)`` xy and ``(N,)`` height z in the footprint frame [m].

    Only the returns that can pass both of :func:`obstacle_points`' tests are turned into points, in
    the arithmetic of :meth:`~graspe.interfaces.LidarScan.points_footprint`: a point of range r lies at
    least ``r - |t|`` from the footprint origin (t the mount's offset), so with a height of at most
    ``z_max`` in magnitude its horizontal distance is at least ``sqrt((r - |t|)^2 - z_max^2)``.
    """
    reach = config.v_max_mps * config.horizon_s + math.hypot(*config.half_extent_m) + 0.1  # [m]
    z_abs = max(abs(config.obstacle_min_height_m), abs(config.obstacle_max_height_m))
    t = scan.mount.translation()
    r_max = float(np.linalg.norm(t)) + math.hypot(reach, z_abs) + 1e-6
    ranges = np.asarray(scan.ranges_m)
    with np.errstate(invalid="ignore"):
        rows, cols = np.nonzero(np.isfinite(ranges) & (ranges <= r_max))
    el, az = scan.elevation_rad, scan.azimuth_rad
    ce, se, ca, sa = np.cos(el)[rows], np.sin(el)[rows], np.cos(az)[cols], np.sin(az)[cols]
    r = ranges[rows, cols].astype(np.float64)
    sensor = np.stack([r * ce * ca, r * ce * sa, r * se], axis=-1)
    sensor = sensor.astype(np.float32).astype(np.float64)  # as LidarScan.points_sensor rounds them
    pts = (sensor @ scan.mount.rotation().T + t).astype(np.float32).astype(np.float64)
    z = pts[:, 2]
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(pts).all(axis=1)
        keep &= (z > config.obstacle_min_height_m) & (z <= config.obstacle_max_height_m)
        keep &= np.hypot(pts[:, 0], pts[:, 1]) <= reach
        if config.ignore_inside_body:  # only what the robot stands in, or its legs, can be there
            keep &= (np.abs(pts[:, 0]) > 0.5 * config.footprint_length_m) | (
                np.abs(pts[:, 1]) > 0.5 * config.footprint_width_m
            )
    return rows[keep], cols[keep], np.ascontiguousarray(pts[keep, :2]), np.ascontiguousarray(pts[keep, 2])


def solid_returns(scan: LidarScan, rows: np.ndarray, cols: np.ndarray, config: DWAConfig) -> np.ndarray:
    """Whether the returns at ``(rows, cols)`` of an organised scan lie on locally consistent surfaces.

    A return is *solid* when of the ``solid_neighbours`` returns on each side of it along its ring,
    spaced ``solid_spacing_deg`` apart, all but at most one exist (a VLP-16 loses many returns within
    a metre) and no range step between consecutive ones exceeds both what a surface at
    ``solid_max_incidence_deg`` to the beam gives and ``solid_noise_steps`` standard deviations of
    the difference of two returns with the range noise ``solid_range_noise_m``; and the returns of
    the ``solid_run`` next columns on both sides pass too (a consistent neighbourhood among
    scattered or jittering returns is chance, five side by side are not). Trunks, rocks, bushes and
    walls are solid; the returns scattered through tall grass (a random depth inside the patch at
    every ray) are not, nor, mostly, the jittering returns of foliage, nor the returns at an
    occlusion boundary. This is the neighbourhood test of LOAM's feature selection (and of r_point's), with a
    noise floor, so that a surface a metre away keeps its returns.
    """
    ranges = np.asarray(scan.ranges_m, dtype=np.float64)
    n_cols = ranges.shape[1]
    if rows.size == 0:
        return np.zeros(0, dtype=bool)
    step, circular = scan.azimuth_step()
    q = max(1, round(math.radians(config.solid_spacing_deg) / step))
    s = config.solid_neighbours
    r0 = ranges[rows, cols]
    limit = np.maximum(
        math.tan(math.radians(config.solid_max_incidence_deg)) * step * q * r0,
        config.solid_noise_steps * math.sqrt(2.0) * config.solid_range_noise_m,
    )
    solid = np.ones(rows.size, dtype=bool)
    for sign in (-1, 1):
        prev, found = r0, np.zeros(rows.size, dtype=np.int64)
        for o in range(1, s + 1):
            c = cols + sign * o * q
            if circular:
                c = c % n_cols
                r = ranges[rows, c]
            else:
                inside = (c >= 0) & (c < n_cols)
                r = np.full(rows.size, np.nan)
                r[inside] = ranges[rows[inside], c[inside]]
            with np.errstate(invalid="ignore"):
                there = np.isfinite(r) & (r > 0)
                solid &= ~there | (np.abs(r - prev) <= limit)
            prev = np.where(there, r, prev)
            found += there
        solid &= found >= max(1, s - 1)  # a lost return (near-range dropout) is passed over
    # A consistent neighbourhood inside scattering or foliage is chance; a run of them is not: keep
    # the returns whose ``solid_run`` columns on each side pass too.
    grid = np.zeros(ranges.shape, dtype=bool)
    grid[rows[solid], cols[solid]] = True
    run = solid.copy()
    for o in range(1, config.solid_run + 1):
        for c in (cols - o, cols + o):
            if circular:
                run &= grid[rows, c % n_cols]
            else:
                run &= grid[rows, np.clip(c, 0, n_cols - 1)] & (c >= 0) & (c < n_cols)
    return run


def footprint_samples(config: DWAConfig) -> np.ndarray:
    """``(M, 2)`` points [m] covering the footprint (with its margin) at most one grid cell apart
    (read-only: one array per footprint, shared by every check)."""
    hx, hy = config.half_extent_m
    return _footprint(float(hx), float(hy), float(config.grid_cell_m))[0]


@functools.lru_cache(maxsize=64)
def _footprint(hx: float, hy: float, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The samples of :func:`footprint_samples`, their x and y as contiguous rows, and the reach ``r``
    [cells] of :func:`collision_index`'s prefilter."""
    xs = np.linspace(-hx, hx, max(2, math.ceil(2 * hx / cell) + 1))
    ys = np.linspace(-hy, hy, max(2, math.ceil(2 * hy / cell) + 1))
    fp = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    r = math.floor(float(np.max(np.hypot(fp[:, 0], fp[:, 1]))) / cell + 1e-6) + 1  # rounding-safe
    fx, fy = np.ascontiguousarray(fp[:, 0]), np.ascontiguousarray(fp[:, 1])
    for a in (fp, fx, fy):
        a.setflags(write=False)
    return fp, fx, fy, r


def collision_index(
    trajectories: np.ndarray, points_xy: np.ndarray, config: DWAConfig, prefilter: bool = True
) -> np.ndarray:
    """Index of the first pose of each trajectory whose footprint covers an obstacle.

    The obstacle points are rasterised into an occupancy grid of ``grid_cell_m`` cells around the
    robot (as a costmap) and the footprint is sampled at the same spacing, so a check costs the same
    for any number of points; contact is found to within about 0.7 cell (covered by the margin).

    The loops are compiled (:func:`graspe.jit.kernel`: without the interpreter lock, each trajectory's
    poses in order until the first contact). With ``prefilter`` (the same result, faster) the footprint
    samples are only looked up for the poses near an obstacle: every sample of a pose lies within
    ``r = floor(R / cell) + 1`` cells of the pose centre's cell on each axis (R the footprint's
    circumradius), so a pose whose ``(2 r + 1)``-cell square holds no occupied cell, counted in O(1)
    from the grid's summed-area table, cannot cover one.

    Args:
        trajectories: ``(K, S, 3)`` poses.
        points_xy: ``(N, 2)`` obstacle points in the footprint frame [m].
        config: Footprint, margin and grid cell.
        prefilter: Skip the poses that the summed-area table clears.

    Returns:
        ``(K,)`` int: the first colliding sample, or ``S`` (one past the end) when none collides.

    Raises:
        ValueError: If a pose or an obstacle point is not finite.
    """
    k, s, _ = trajectories.shape
    first = np.full(k, s, dtype=np.int64)
    if points_xy.shape[0] == 0 or k * s == 0:
        return first
    cell = float(config.grid_cell_m)
    hx, hy = config.half_extent_m
    _, fx, fy, r = _footprint(float(hx), float(hy), cell)
    poses = np.ascontiguousarray(trajectories, dtype=np.float64).reshape(-1, 3)
    points = np.ascontiguousarray(points_xy, dtype=np.float64)
    if not (np.isfinite(poses).all() and np.isfinite(points).all()):  # the compiled loop indexes by them
        raise ValueError("collision_index: expected finite poses and obstacle points")
    heading = poses[:, 2]
    _first_contacts(poses, np.cos(heading), np.sin(heading), s, points, cell, fx, fy, r, prefilter, first)
    return first


@kernel
def _first_contacts(poses: np.ndarray, cos: np.ndarray, sin: np.ndarray, s: int, points: np.ndarray,
                    cell: float, fx: np.ndarray, fy: np.ndarray, r: int, prefilter: bool,
                    first: np.ndarray) -> None:
    """:func:`collision_index`'s loops: ``first[c]`` the first of the ``s`` poses of trajectory ``c``
    (rows ``c s .. c s + s - 1`` of ``poses``, headings' ``cos`` and ``sin`` given) whose footprint
    samples ``(fx, fy)`` meet a cell of the grid of ``points``; left as it is where none does. The grid
    spans the points with one cell to spare on each side, and a free border around it takes every
    sample that falls outside."""
    n = points.shape[0]
    lo0, lo1, hi0, hi1 = points[0, 0], points[0, 1], points[0, 0], points[0, 1]
    for i in range(1, n):
        lo0, hi0 = min(lo0, points[i, 0]), max(hi0, points[i, 0])
        lo1, hi1 = min(lo1, points[i, 1]), max(hi1, points[i, 1])
    lo0 -= cell
    lo1 -= cell
    nx = math.floor((hi0 + cell - lo0) / cell) + 1
    ny = math.floor((hi1 + cell - lo1) / cell) + 1
    grid = np.zeros((nx + 2, ny + 2), dtype=np.bool_)
    for i in range(n):
        grid[math.floor((points[i, 0] - lo0) / cell) + 1,
             math.floor((points[i, 1] - lo1) / cell) + 1] = True
    sat = np.zeros((nx + 1, ny + 1), dtype=np.int32)  # summed-area table of the grid inside the border
    if prefilter:
        for x in range(nx):
            row = 0
            for y in range(ny):
                row += grid[x + 1, y + 1]
                sat[x + 1, y + 1] = sat[x, y + 1] + row
    for c in range(first.shape[0]):
        for t in range(s):
            i = c * s + t
            px, py = poses[i, 0], poses[i, 1]
            if prefilter:
                # the (2 r + 1)-cell square about the pose centre's cell, clipped to the grid
                cx, cy = math.floor((px - lo0) / cell), math.floor((py - lo1) / cell)
                x0, x1 = min(max(cx - r, 0), nx), min(max(cx + r + 1, 0), nx)
                y0, y1 = min(max(cy - r, 0), ny), min(max(cy + r + 1, 0), ny)
                if x1 <= x0 or y1 <= y0 or sat[x1, y1] - sat[x0, y1] - sat[x1, y0] + sat[x0, y0] <= 0:
                    continue
            hit = False
            for j in range(fx.shape[0]):
                wx = px + cos[i] * fx[j] - sin[i] * fy[j]
                wy = py + sin[i] * fx[j] + cos[i] * fy[j]
                ix = min(max(math.floor((wx - lo0) / cell), -1), nx)
                iy = min(max(math.floor((wy - lo1) / cell), -1), ny)
                if grid[ix + 1, iy + 1]:
                    hit = True
                    break
            if hit:
                first[c] = t
                break


def predict_path(candidates: np.ndarray, lengths_m: np.ndarray) -> np.ndarray:
    """Poses ``(K, P, 3)`` along each candidate's curve, by arc length (Fox et al.'s curvature).

    A candidate with ``v > 0`` follows a circle of curvature ``κ = w / v`` whatever its speed; the
    obstacle distance is measured along this curve, so slowing down never hides an obstacle beyond the
    time horizon. A candidate with ``v <= 0`` has no path: its poses all sit at the origin.

    Args:
        candidates: ``(K, 2)`` velocities ``(v, w)``.
        lengths_m: ``(P,)`` arc lengths [m].
    """
    v = candidates[:, 0:1]
    kappa = np.where(v > 0, candidates[:, 1:2] / np.where(v > 0, v, 1.0), 0.0)  # [1/m]
    s = np.asarray(lengths_m, dtype=np.float64)[None, :] * (v > 0)
    yaw = kappa * s
    straight = np.abs(kappa) < 1e-9
    k_safe = np.where(straight, 1.0, kappa)
    x = np.where(straight, s, np.sin(yaw) / k_safe)
    y = np.where(straight, 0.5 * kappa * s * s, (1.0 - np.cos(yaw)) / k_safe)
    return np.stack([x, y, yaw], axis=-1)


def obstacle_distance(candidates: np.ndarray, points_xy: np.ndarray, config: DWAConfig) -> np.ndarray:
    """dist: the free path along each candidate's curve before the footprint meets an obstacle [m].

    The curve is checked for ``distance_cap_m`` every ``path_step_m``; the free path is the arc length
    of the last free sample (0 when the footprint covers an obstacle now, ``inf`` when the checked curve
    is free). A candidate with ``v <= 0`` has no path: 0.

    Returns:
        ``(K,)`` free path lengths [m].
    """
    n = max(1, math.ceil(config.distance_cap_m / config.path_step_m - 1e-9))
    lengths = np.linspace(0.0, config.distance_cap_m, n + 1)
    path = predict_path(candidates, lengths)
    if config.contact_margin_m is None:
        first = collision_index(path, points_xy, config)
    else:
        first = _first_contact(path, points_xy, config)
    free = np.where(first > n, np.inf, lengths[np.maximum(first - 1, 0)])
    free = np.where(first == 0, 0.0, free)
    return np.where(candidates[:, 0] > 0, free, 0.0)


def _first_contact(path: np.ndarray, points_xy: np.ndarray, config: DWAConfig) -> np.ndarray:
    """:func:`collision_index` with ``contact_margin_m`` for the points already inside the margin."""
    clear, band = _contact_split(points_xy, config)
    contact = _contact_config(config)
    hx, hy = (h + config.grid_cell_m for h in contact.half_extent_m)  # the grid's rounding included
    touching = (np.abs(band[:, 0]) <= hx) & (np.abs(band[:, 1]) <= hy)
    first = np.full(path.shape[0], path.shape[1], dtype=np.int64)
    if clear.shape[0]:
        first = np.minimum(first, collision_index(path, clear, config))
    if np.any(~touching):
        first = np.minimum(first, collision_index(path, band[~touching], contact))
    if np.any(touching):  # within the contact margin now: only a motion towards them is refused
        first = np.minimum(first, collision_index(path[:, 1:], band[touching], contact) + 1)
    return first


def _contact_split(points_xy: np.ndarray, config: DWAConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(clear, band)``: the points outside the footprint with its margin, and those already inside
    the margin (checked with ``contact_margin_m`` only, so that a return beside or behind the robot
    that is already within the margin does not block every motion, while the body still may not
    touch it). "Within" includes the grid's rounding (one cell), as :func:`collision_index` finds
    contact to within a cell: a return just outside the margin would otherwise count as clear and
    still be hit at the first pose."""
    hx, hy = (h + config.grid_cell_m for h in config.half_extent_m)
    band = (np.abs(points_xy[:, 0]) <= hx) & (np.abs(points_xy[:, 1]) <= hy)
    return points_xy[~band], points_xy[band]


@functools.lru_cache(maxsize=8)
def _contact_config(config: DWAConfig) -> DWAConfig:
    return dataclasses.replace(config, safety_margin_m=config.contact_margin_m or 0.0)


def turn_clearance(w_radps: np.ndarray, points_xy: np.ndarray, config: DWAConfig) -> np.ndarray:
    """The free angle of an in-place turn in the direction of each ``w`` before the footprint sweeps
    into an obstacle [rad] (``inf`` when a half turn is free, 0 when in contact now).

    Points already inside the footprint (with its margin) are left out: they are in contact
    whatever the robot does, and only new contacts are a reason not to turn. With
    ``contact_margin_m`` they are checked with that smaller margin instead, and only the points
    inside that are left out.
    """
    w = np.asarray(w_radps, dtype=np.float64).reshape(-1)
    n = max(1, math.ceil(math.pi / config.turn_step_rad - 1e-9))
    angles = np.linspace(0.0, math.pi, n + 1)
    poses = np.zeros((w.size, n + 1, 3))
    poses[..., 2] = np.sign(w)[:, None] * angles[None, :]
    first = np.full(w.size, n + 1, dtype=np.int64)
    groups = [(points_xy, config)]  # points inside the margin: left out
    if config.contact_margin_m is not None:
        groups = list(zip(_contact_split(points_xy, config), (config, _contact_config(config)), strict=True))
    for pts, cfg in groups:
        hx, hy = cfg.half_extent_m
        pts = pts[(np.abs(pts[:, 0]) > hx) | (np.abs(pts[:, 1]) > hy)]
        if pts.shape[0]:
            first = np.minimum(first, collision_index(poses, pts, cfg))
    free = np.where(first > n, np.inf, angles[np.maximum(first - 1, 0)])
    return np.where(first == 0, 0.0, free)


def admissible_velocities(
    candidates: np.ndarray, free_distance_m: np.ndarray, free_angle_rad: np.ndarray, config: DWAConfig,
    current_v_mps: float = 0.0,
) -> np.ndarray:
    """V_a (line 12): velocities from which the robot stops before the nearest obstacle on its curve.

    Fox et al.'s ``v <= sqrt(2 dist v̇_b)``, with the path covered during one reaction time added and
    the braking jerk-limited as the shaper brakes (:func:`braking_distance`): ``v t_r + b(v) <= dist``,
    which is ``v t_r + v^2 / (2 v̇) <= dist`` at infinite jerk. With ``config.brake_from_current`` the
    speed braked from is ``max(v, current_v_mps)``: a candidate slower than the robot is a speed the
    robot has not reached yet. An in-place turn (``v = 0``) must stop within its free angle:
    ``|w| t_r + b(|w|) <= angle``.

    Args:
        candidates: ``(K, 2)`` velocities.
        free_distance_m: ``(K,)`` from :func:`obstacle_distance`.
        free_angle_rad: ``(K,)`` from :func:`turn_clearance` (used where ``v <= 0``).
        config: Accelerations and reaction time.
        current_v_mps: The robot's forward speed now (odometry) [m/s].

    Returns:
        ``(K,)`` bool.
    """
    v, w = candidates[:, 0], np.abs(candidates[:, 1])
    if config.brake_from_current:
        v = np.maximum(v, current_v_mps)
    tr = config.reaction_time_s
    stop_d = v * tr + braking_distance(v, config.a_v_mps2, config.j_v_mps3)  # [m]
    stop_a = w * tr + braking_distance(w, config.a_w_radps2, config.j_w_radps3)  # [rad]
    return np.where(v > 0, stop_d <= free_distance_m, stop_a <= free_angle_rad)


def braking_distance(speed: np.ndarray, accel: float, jerk: float) -> np.ndarray:
    """Distance (or angle) covered while braking from ``speed`` to rest with the deceleration limited
    to ``accel`` and its rate of change to ``jerk``, starting at zero deceleration (the profile the
    jerk-limited shaper follows).

    The deceleration ramps up at ``jerk``, holds at ``accel`` when the speed allows, and ramps down;
    the speed curve is point-symmetric about the braking's midpoint, so the distance is
    ``speed * duration / 2`` with the duration ``speed / accel + accel / jerk`` when ``speed >=
    accel^2 / jerk`` and ``2 sqrt(speed / jerk)`` below it. ``jerk = inf`` gives ``speed^2 / (2 accel)``.
    """
    s = np.abs(np.asarray(speed, dtype=np.float64))
    if math.isinf(jerk):
        return s * s / (2.0 * accel)
    duration = np.where(s >= accel * accel / jerk, s / accel + accel / jerk, 2.0 * np.sqrt(s / jerk))
    return s * duration / 2.0


# -- frames ---------------------------------------------------------------------------------------
def to_odometry(pose: tuple[float, float, float], xy: np.ndarray) -> np.ndarray:
    """``(N, 2)`` points in the footprint frame at ``pose`` -> the odometry frame."""
    x, y, yaw = pose
    cos, sin = math.cos(yaw), math.sin(yaw)
    return np.stack([x + cos * xy[:, 0] - sin * xy[:, 1], y + sin * xy[:, 0] + cos * xy[:, 1]], axis=1)


def to_footprint(pose: tuple[float, float, float], xy: np.ndarray) -> np.ndarray:
    """``(N, 2)`` points in the odometry frame -> the footprint frame at ``pose``."""
    x, y, yaw = pose
    cos, sin = math.cos(yaw), math.sin(yaw)
    d = xy - (x, y)
    return np.stack([cos * d[:, 0] + sin * d[:, 1], -sin * d[:, 0] + cos * d[:, 1]], axis=1)


def nearest_column(azimuth_rad: np.ndarray, query_rad: np.ndarray) -> np.ndarray:
    """Index of the column whose azimuth is nearest to each query angle (any order, wrapping)."""
    az = np.mod(np.asarray(azimuth_rad, dtype=np.float64), 2 * math.pi)
    order = np.argsort(az)
    srt = az[order]
    q = np.mod(query_rad, 2 * math.pi)
    hi = np.searchsorted(srt, q) % srt.size
    lo = (hi - 1) % srt.size
    gap_lo = np.abs((srt[lo] - q + math.pi) % (2 * math.pi) - math.pi)
    gap_hi = np.abs((srt[hi] - q + math.pi) % (2 * math.pi) - math.pi)
    return order[np.where(gap_lo <= gap_hi, lo, hi)]


__all__ = [
    "Window",
    "admissible_velocities",
    "braking_distance",
    "collision_index",
    "dynamic_window",
    "footprint_samples",
    "nearest_column",
    "obstacle_cells",
    "obstacle_distance",
    "obstacle_points",
    "obstacle_returns",
    "predict_path",
    "predict_trajectory",
    "sample_window",
    "solid_returns",
    "to_footprint",
    "to_odometry",
    "turn_clearance",
    "velocity_space",
]
