"""Privileged ground truth: the labels E_t of candidate velocities, failures and sensing conditions.

The labeller answers the question the A-GNN learns (Section IV-A, V-B: E_t, a vector of length T of
0's for the failed portions of a trajectory and 1's for the successful ones): following candidate
(v, w) from the current pose for the T steps of the horizon, which steps succeed? ``E_t = 1`` for each
step before the first failure and ``0`` from it on. A failure is contact of the robot's footprint with
a non-pliable object (tree, non-pliable bush, rock) or the body leaving the world's bounds. Pliable
vegetation (plants, tall grass, hanging leaves) is walked through. The paper's other failures
(getting stuck, stumbling) depend on the gait, not on geometry alone: episodes detect them
(:class:`StuckDetector`, and the simulated base's fall detection).

Geometry is 2-D: the robot is an oriented rectangle (:class:`Footprint`); each non-pliable object is
reduced to its horizontal outline within the height band ``[0, footprint.height_m]`` (a canopy at 3 m
is no obstacle; a sphere crossing the band contributes its widest circle in the band). The outlines
sit in a uniform grid (:class:`WorldIndex`) so that a batch of poses is checked with a handful of
vectorised numpy operations.

Everything here is pure numpy: it labels every training sample and scores every planner prediction.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from harness.errors import WorldConfigError
from harness.worlds.objects import NON_PLIABLE, Tag, WorldObject
from harness.worlds.world import World

FloatArray = np.ndarray


def _require_positive(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise WorldConfigError(owner, name, value, "expected a finite number > 0")


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Footprint:
    """The robot's body seen from above: a rectangle centred on the pose (x, y), long axis along yaw.

    Spot's body is 1.1 x 0.5 m; with the legs out to the side the footprint is about 1.1 x 0.6 m.

    Attributes:
        half_length_m: Half length along the heading, legs included [m].
        half_width_m: Half width across the heading, legs included [m].
        margin_m: Safety margin added on every side [m].
        height_m: Top of the body [m]; only the parts of objects below it can be hit.
    """

    half_length_m: float = 0.55
    half_width_m: float = 0.30
    margin_m: float = 0.05
    height_m: float = 0.7

    def __post_init__(self) -> None:
        for name in ("half_length_m", "half_width_m", "height_m"):
            _require_positive("Footprint", name, getattr(self, name))
        if not (math.isfinite(self.margin_m) and 0.0 <= self.margin_m <= 1.0):
            raise WorldConfigError("Footprint", "margin_m", self.margin_m, "expected a number in [0, 1]")

    @property
    def half_extents_m(self) -> tuple[float, float]:
        """``(a, b)``: half length and half width with the margin [m]."""
        return self.half_length_m + self.margin_m, self.half_width_m + self.margin_m

    @property
    def circumradius_m(self) -> float:
        """Radius of the disc the footprint sweeps when turning in place [m]."""
        a, b = self.half_extents_m
        return math.hypot(a, b)


def _outline(obj: WorldObject, top_m: float) -> tuple[bool, float, float, float, float, float] | None:
    """The horizontal outline of ``obj`` within the height band ``[0, top_m]``.

    Returns ``(is_box, radius or half x, half y, yaw, x, y)``, or ``None`` when the object lies wholly
    above ``top_m`` or below the ground.
    """
    x, y, z = obj.position
    if obj.shape == "box":
        hx, hy, hz = obj.size
        if z + hz <= 0.0 or z - hz >= top_m:
            return None
        return True, hx, hy, obj.yaw, x, y
    if obj.shape == "cylinder":
        r, h = obj.size[0], obj.size[1]
        if z + h / 2.0 <= 0.0 or z - h / 2.0 >= top_m:
            return None
        return False, r, 0.0, 0.0, x, y
    r = obj.size[0]
    if z + r <= 0.0 or z - r >= top_m:
        return None
    dz = z - min(max(z, 0.0), top_m)  # height of the sphere's centre above/below the band
    rr = math.sqrt(max(r * r - dz * dz, 0.0))
    if rr <= 1e-6:
        return None
    return False, rr, 0.0, 0.0, x, y


class WorldIndex:
    """A 2-D index of a world's obstacles for fast footprint queries.

    Each obstacle (objects whose tag is in ``obstacle_tags``, reduced to their outline below the
    body's top) is listed in every grid cell from which a footprint centred in that cell could reach
    it, so a query looks at the one cell of each pose and tests the few obstacles listed there
    exactly (circle vs rectangle, and the separating-axis test for boxes).

    Args:
        world: The world.
        footprint: The robot's footprint (fixes the reach of a query).
        obstacle_tags: Tags that count as obstacles (default: the non-pliable classes). Pass every tag
            but GROUND to model a planner that takes every return above the ground for an obstacle.
        cell_m: Grid cell size [m].

    Attributes:
        world, footprint, obstacle_tags, cell_m: As given.
        bounds: The world's ``(x_min, x_max, y_min, y_max)`` [m].
        object_ids: (M,) index in ``world.objects`` of each obstacle outline.
        tags: (M,) tag of each obstacle.
        reach_m: The largest query radius the grid answers (the footprint's circumradius) [m].
    """

    def __init__(self, world: World, footprint: Footprint | None = None,
                 obstacle_tags: Collection[Tag] = NON_PLIABLE, cell_m: float = 0.5) -> None:
        _require_positive("WorldIndex", "cell_m", cell_m)
        self.world = world
        self.footprint = footprint if footprint is not None else Footprint()
        self.obstacle_tags = frozenset(obstacle_tags)
        self.cell_m = float(cell_m)
        self.bounds = tuple(float(b) for b in world.bounds)
        self.reach_m = self.footprint.circumradius_m

        rows: list[tuple[int, int, bool, float, float, float, float, float]] = []
        for i, obj in enumerate(world.objects):
            if obj.tag not in self.obstacle_tags:
                continue
            outline = _outline(obj, self.footprint.height_m)
            if outline is not None:
                is_box, size_a, size_b, angle, x, y = outline
                rows.append((i, int(obj.tag), is_box, x, y, size_a, size_b, angle))
        m = len(rows)
        self.object_ids = _read_only(np.array([r[0] for r in rows], dtype=np.int64))
        self.tags = _read_only(np.array([r[1] for r in rows], dtype=np.int64))
        self._is_box = _read_only(np.array([r[2] for r in rows], dtype=bool))
        self._cx = _read_only(np.array([r[3] for r in rows], dtype=float))
        self._cy = _read_only(np.array([r[4] for r in rows], dtype=float))
        hx = np.array([r[5] for r in rows], dtype=float)
        hy = np.array([r[6] for r in rows], dtype=float)
        yaw = np.array([r[7] for r in rows], dtype=float)
        self._r = _read_only(np.where(self._is_box, 0.0, hx))  # circle radius (0 for boxes)
        self._hx = _read_only(np.where(self._is_box, hx, 0.0))
        self._hy = _read_only(np.where(self._is_box, hy, 0.0))
        self._cos = _read_only(np.cos(yaw))
        self._sin = _read_only(np.sin(yaw))
        rho = np.where(self._is_box, np.hypot(hx, hy), hx)  # bounding radius of each outline

        x0, x1, y0, y1 = self.bounds
        pad = self.reach_m + self.cell_m
        if m:
            x0, x1 = min(x0, float(np.min(self._cx - rho))), max(x1, float(np.max(self._cx + rho)))
            y0, y1 = min(y0, float(np.min(self._cy - rho))), max(y1, float(np.max(self._cy + rho)))
        self._gx0, self._gy0 = x0 - pad, y0 - pad
        self._nx = math.ceil((x1 + pad - self._gx0) / self.cell_m)
        self._ny = math.ceil((y1 + pad - self._gy0) / self.cell_m)
        cells: list[list[int]] = [[] for _ in range(self._nx * self._ny)]
        for k in range(m):
            ext = rho[k] + self.reach_m
            ix0, ix1 = self._cell_range(self._cx[k] - ext, self._cx[k] + ext, self._gx0, self._nx)
            iy0, iy1 = self._cell_range(self._cy[k] - ext, self._cy[k] + ext, self._gy0, self._ny)
            for ix in range(ix0, ix1 + 1):
                for iy in range(iy0, iy1 + 1):
                    cells[ix * self._ny + iy].append(k)
        width = max(1, max((len(c) for c in cells), default=0))
        table = np.full((self._nx * self._ny + 1, width), -1, dtype=np.int64)  # last row: empty cell
        for c, ks in enumerate(cells):
            table[c, : len(ks)] = ks
        self._table = _read_only(table)

        grass = [o for o in world.objects if o.tag is Tag.GRASS]
        self._grass = _read_only(np.array(
            [(o.position[0], o.position[1], o.size[0], o.size[1], math.cos(o.yaw), math.sin(o.yaw))
             for o in grass] if grass else np.zeros((0, 6)), dtype=float).reshape(-1, 6))
        self._grass_boxes = [o for o in grass if o.shape == "box"]
        self.leaves: tuple[WorldObject, ...] = tuple(o for o in world.objects if o.tag is Tag.LEAVES)

    def _cell_range(self, lo: float, hi: float, origin: float, n: int) -> tuple[int, int]:
        a = math.floor((lo - origin) / self.cell_m)
        b = math.floor((hi - origin) / self.cell_m)
        return max(a, 0), min(b, n - 1)

    @property
    def n_obstacles(self) -> int:
        """Number of obstacle outlines in the index."""
        return int(self.object_ids.size)

    @property
    def max_per_cell(self) -> int:
        """Most obstacles listed in one cell (the width of a query's candidate table)."""
        return int(self._table.shape[1])

    def _candidates(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, C) candidate obstacle rows for the cells of points (x, y), and their validity mask."""
        ix = np.floor((x - self._gx0) / self.cell_m).astype(np.int64)
        iy = np.floor((y - self._gy0) / self.cell_m).astype(np.int64)
        inside = (ix >= 0) & (ix < self._nx) & (iy >= 0) & (iy < self._ny)
        cell = np.where(inside, ix * self._ny + iy, self._nx * self._ny)
        cand = self._table[cell]
        valid = cand >= 0
        return np.where(valid, cand, 0), valid

    def first_hits(self, poses: np.ndarray) -> np.ndarray:
        """Index in ``world.objects`` of an obstacle overlapping the footprint at each pose.

        Args:
            poses: (N, 3) or (3,) poses (x [m], y [m], yaw [rad]).

        Returns:
            (N,) int64: the lowest-numbered overlapping object of each pose, ``-1`` where none.
        """
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        hit_rows = self._hit_rows(p)
        out = np.full(p.shape[0], -1, dtype=np.int64)
        ok = hit_rows >= 0
        out[ok] = self.object_ids[hit_rows[ok]]
        return out

    def _hit_rows(self, p: np.ndarray) -> np.ndarray:
        out = np.full(p.shape[0], -1, dtype=np.int64)
        if self.n_obstacles == 0 or p.shape[0] == 0:
            return out
        k_all, valid = self._candidates(p[:, 0], p[:, 1])
        pose_of, _ = np.nonzero(valid)  # row-major: each pose's candidates contiguous, ascending
        if pose_of.size == 0:
            return out
        k = k_all[valid]
        px, py, yaw = p[pose_of, 0], p[pose_of, 1], p[pose_of, 2]
        a, b = self.footprint.half_extents_m
        c, s = np.cos(yaw), np.sin(yaw)
        dx = self._cx[k] - px
        dy = self._cy[k] - py
        lx = c * dx + s * dy  # obstacle centre in the footprint frame
        ly = c * dy - s * dx
        alx, aly = np.abs(lx), np.abs(ly)
        # circle vs rectangle: distance from the centre to the rectangle below the radius
        d2 = np.maximum(alx - a, 0.0) ** 2 + np.maximum(aly - b, 0.0) ** 2
        r = self._r[k]
        circle_hit = d2 < r * r
        # oriented box vs rectangle: separating axis theorem on the four edge normals
        oc, os_ = self._cos[k], self._sin[k]
        cr = np.abs(oc * c + os_ * s)  # |cos(phi - theta)|
        sr = np.abs(os_ * c - oc * s)  # |sin(phi - theta)|
        hx, hy = self._hx[k], self._hy[k]
        box_hit = (
            (alx < a + hx * cr + hy * sr)
            & (aly < b + hx * sr + hy * cr)
            & (np.abs(dx * oc + dy * os_) < hx + a * cr + b * sr)
            & (np.abs(dy * oc - dx * os_) < hy + a * sr + b * cr)
        )
        hit = np.where(self._is_box[k], box_hit, circle_hit)
        pose_hit, k_hit = pose_of[hit], k[hit]
        if pose_hit.size:
            first = np.ones(pose_hit.size, dtype=bool)
            first[1:] = pose_hit[1:] != pose_hit[:-1]
            out[pose_hit[first]] = k_hit[first]
        return out

    def overlaps(self, poses: np.ndarray) -> np.ndarray:
        """(N,) bool: whether the footprint at each pose (N, 3) overlaps an obstacle."""
        return self.first_hits(poses) >= 0

    def inside_bounds(self, poses: np.ndarray) -> np.ndarray:
        """(N,) bool: whether the whole footprint at each pose (N, 3) lies within the world's bounds."""
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        a, b = self.footprint.half_extents_m
        c, s = np.abs(np.cos(p[:, 2])), np.abs(np.sin(p[:, 2]))
        ex, ey = c * a + s * b, s * a + c * b  # half extents of the footprint's bounding box
        x0, x1, y0, y1 = self.bounds
        return (p[:, 0] - ex >= x0) & (p[:, 0] + ex <= x1) & (p[:, 1] - ey >= y0) & (p[:, 1] + ey <= y1)

    def free(self, poses: np.ndarray) -> np.ndarray:
        """(N,) bool: footprint within the bounds and clear of every obstacle."""
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        return self.inside_bounds(p) & ~self.overlaps(p)

    def disc_hits(self, xy: np.ndarray, radius_m: float) -> np.ndarray:
        """(N,) bool: whether a disc of ``radius_m`` at each point (N, 2) overlaps an obstacle.

        Raises:
            WorldConfigError: ``radius_m`` exceeds :attr:`reach_m` (the grid would miss obstacles).
        """
        if not 0.0 <= radius_m <= self.reach_m + 1e-9:
            raise WorldConfigError("WorldIndex", "radius_m", radius_m,
                                   f"expected in [0, reach_m = {self.reach_m:.3f}]")
        q = np.asarray(xy, dtype=float).reshape(-1, 2)
        if self.n_obstacles == 0 or q.shape[0] == 0:
            return np.zeros(q.shape[0], dtype=bool)
        k, valid = self._candidates(q[:, 0], q[:, 1])
        dx = q[:, 0, None] - self._cx[k]
        dy = q[:, 1, None] - self._cy[k]
        oc, os_ = self._cos[k], self._sin[k]
        lx = np.abs(oc * dx + os_ * dy) - self._hx[k]
        ly = np.abs(oc * dy - os_ * dx) - self._hy[k]
        box_d2 = np.maximum(lx, 0.0) ** 2 + np.maximum(ly, 0.0) ** 2
        circle_d = self._r[k] + radius_m
        hit = np.where(self._is_box[k], box_d2 < radius_m**2, dx * dx + dy * dy < circle_d * circle_d)
        return np.any(valid & hit, axis=1)

    def in_grass(self, xy: np.ndarray) -> np.ndarray:
        """(N,) bool: whether each point (N, 2) lies inside the outline of a tall-grass patch."""
        q = np.asarray(xy, dtype=float).reshape(-1, 2)
        g = self._grass
        if g.shape[0] == 0:
            return np.zeros(q.shape[0], dtype=bool)
        dx = q[:, 0, None] - g[:, 0]
        dy = q[:, 1, None] - g[:, 1]
        lx = g[:, 4] * dx + g[:, 5] * dy
        ly = g[:, 4] * dy - g[:, 5] * dx
        return np.any((np.abs(lx) <= g[:, 2]) & (np.abs(ly) <= g[:, 3]), axis=1)


# ----------------------------------------------------------------------------- extrapolation, E_t


def _check_candidates(candidates: np.ndarray) -> np.ndarray:
    c = np.asarray(candidates, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or not np.all(np.isfinite(c)):
        raise WorldConfigError("candidates", "shape", c.shape, "expected a finite (K, 2) array of (v, w)")
    return c


def _check_horizon(horizon: int, step_dt_s: float) -> None:
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise WorldConfigError("extrapolate", "horizon", horizon, "expected an integer >= 1")
    _require_positive("extrapolate", "step_dt_s", step_dt_s)


def extrapolate(pose: tuple[float, float, float] | np.ndarray, candidates: np.ndarray, horizon: int = 10,
                step_dt_s: float = 0.3, substeps: int = 1) -> np.ndarray:
    """Poses along the unicycle arcs of constant (v, w) candidates (exact integration).

    From ``(x0, y0, theta0)``, after time t the pose is (the chord of the arc, valid for w = 0 too)::

        x = x0 + v t sinc(w t / 2) cos(theta0 + w t / 2)
        y = y0 + v t sinc(w t / 2) sin(theta0 + w t / 2)
        theta = theta0 + w t,      sinc(u) = sin(u) / u

    Args:
        pose: Start pose (x [m], y [m], yaw [rad]).
        candidates: (K, 2) candidate velocities (v [m/s], w [rad/s]).
        horizon: T, steps of the prediction horizon (10, ``GraphParams.horizon``).
        step_dt_s: Duration of one step [s] (0.3, ``GraphParams.step_dt_s``).
        substeps: Poses per step; ``1`` gives the poses at the end of each step.

    Returns:
        (K, T * substeps, 3) poses at ``t_j = j * step_dt_s / substeps``, ``j = 1 .. T * substeps``;
        yaw wrapped to [-pi, pi).
    """
    c = _check_candidates(candidates)
    _check_horizon(horizon, step_dt_s)
    if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
        raise WorldConfigError("extrapolate", "substeps", substeps, "expected an integer >= 1")
    x0, y0, th0 = (float(v) for v in np.asarray(pose, dtype=float).reshape(3))
    n = int(horizon) * int(substeps)
    t = np.arange(1, n + 1, dtype=float) * (step_dt_s / substeps)
    v, w = c[:, 0, None], c[:, 1, None]
    half = w * t / 2.0
    chord = v * t * np.sinc(half / np.pi)
    heading = th0 + half
    out = np.empty((c.shape[0], n, 3))
    out[..., 0] = x0 + chord * np.cos(heading)
    out[..., 1] = y0 + chord * np.sin(heading)
    out[..., 2] = (th0 + w * t + np.pi) % (2.0 * np.pi) - np.pi
    return out


def auto_substeps(index: WorldIndex, candidates: np.ndarray, step_dt_s: float,
                  resolution_m: float = 0.1) -> int:
    """Checks per step so that no point of the footprint moves more than ``resolution_m`` between checks.

    A point at distance rho from the centre moves at most ``(|v| + |w| rho) dt``; with
    ``resolution_m`` half the thinnest trunk's diameter (0.2 m), no trunk slips between two checks.
    """
    c = np.asarray(candidates, dtype=float).reshape(-1, 2)
    if c.shape[0] == 0:
        return 1
    speed = float(np.max(np.abs(c[:, 0]) + np.abs(c[:, 1]) * index.footprint.circumradius_m))
    return int(min(max(math.ceil(speed * step_dt_s / resolution_m), 1), 64))


def label_candidates(index: WorldIndex, pose: tuple[float, float, float] | np.ndarray,
                     candidates: np.ndarray, horizon: int = 10, step_dt_s: float = 0.3,
                     substeps: int | None = None, resolution_m: float = 0.1) -> np.ndarray:
    """Ground-truth success labels E_t of candidate velocities (Section IV-F).

    Step t (1..T) covers the time ``((t - 1) dt, t dt]``. ``E_t = 1`` if the footprint is free (inside
    the bounds, clear of non-pliable obstacles) at the start pose and at every check up to the end of
    step t; ``0`` from the step holding the first failed check on. Checks are spaced so that no
    footprint point moves more than ``resolution_m`` between them (:func:`auto_substeps`).

    Args:
        index: The world's obstacle index (its footprint is the robot's).
        pose: Current pose (x [m], y [m], yaw [rad]).
        candidates: (K, 2) candidate velocities (v [m/s], w [rad/s]).
        horizon: T (10).
        step_dt_s: Extrapolation step [s] (0.3).
        substeps: Checks per step; ``None`` chooses them from the fastest candidate.
        resolution_m: Largest motion of a footprint point between checks when ``substeps`` is None [m].

    Returns:
        (K, T) float32 of 1 and 0, ones before the first failure.
    """
    c = _check_candidates(candidates)
    _check_horizon(horizon, step_dt_s)
    _require_positive("label_candidates", "resolution_m", resolution_m)
    n_sub = auto_substeps(index, c, step_dt_s, resolution_m) if substeps is None else substeps
    poses = extrapolate(pose, c, horizon, step_dt_s, n_sub)
    if not bool(index.free(np.asarray(pose, dtype=float).reshape(1, 3))[0]):
        return np.zeros((c.shape[0], horizon), dtype=np.float32)
    fail = ~index.free(poses.reshape(-1, 3)).reshape(c.shape[0], horizon, n_sub).all(axis=2)
    return (~np.logical_or.accumulate(fail, axis=1)).astype(np.float32)


# --------------------------------------------------------------------------------- episode failures


def collides(index: WorldIndex, x: float, y: float, yaw: float) -> Tag | None:
    """Tag of a non-pliable object that the footprint at (x, y, yaw) touches, or ``None``."""
    hit = int(index.first_hits(np.array([[x, y, yaw]]))[0])
    return None if hit < 0 else index.world.objects[hit].tag


@dataclass(frozen=True)
class StuckParams:
    """When a robot counts as stuck.

    Attributes:
        progress_m: Net displacement below which the robot made no progress [m] (0.1).
        window_s: Length of the window [s] (5).
        min_forward_mps: Forward command above which the robot is trying to move [m/s] (0.2).
    """

    progress_m: float = 0.1
    window_s: float = 5.0
    min_forward_mps: float = 0.2

    def __post_init__(self) -> None:
        for name in ("progress_m", "window_s", "min_forward_mps"):
            _require_positive("StuckParams", name, getattr(self, name))


class StuckDetector:
    """Stuck: commanded forward above ``min_forward_mps`` for the whole last ``window_s`` seconds, with
    a net displacement over that window below ``progress_m``.

    Feed it one sample per control cycle with :meth:`update`; a cycle whose forward command is at or
    below the threshold restarts the window.
    """

    def __init__(self, params: StuckParams | None = None) -> None:
        self.params = params if params is not None else StuckParams()
        self._samples: deque[tuple[float, float, float]] = deque()

    def reset(self) -> None:
        """Forget every sample."""
        self._samples.clear()

    def update(self, t_s: float, x: float, y: float, commanded_v_mps: float) -> bool:
        """Add the sample at time ``t_s`` (position [m], forward command [m/s]); whether stuck now."""
        p = self.params
        if commanded_v_mps <= p.min_forward_mps:
            self._samples.clear()
            return False
        samples = self._samples
        samples.append((t_s, x, y))
        # keep the newest sample at or before t - window as the window's anchor
        while len(samples) >= 2 and samples[1][0] <= t_s - p.window_s:
            samples.popleft()
        t0, x0, y0 = samples[0]
        if t_s - t0 < p.window_s:
            return False
        return math.hypot(x - x0, y - y0) < p.progress_m


# ------------------------------------------------------------------------------- sensing conditions


def _leaves_of(world_or_index: World | WorldIndex) -> tuple[WorldObject, ...]:
    if isinstance(world_or_index, WorldIndex):
        return world_or_index.leaves
    return tuple(o for o in world_or_index.objects if o.tag is Tag.LEAVES)


def _nearest_point(obj: WorldObject, p: np.ndarray) -> np.ndarray:
    """The point of the solid ``obj`` nearest to ``p`` (``p`` itself when inside)."""
    centre = np.asarray(obj.position, dtype=float)
    d = p - centre
    if obj.shape == "sphere":
        r = obj.size[0]
        n = float(np.linalg.norm(d))
        return p.copy() if n <= r else centre + d * (r / n)
    if obj.shape == "cylinder":
        r, h = obj.size[0], obj.size[1]
        rho = float(np.hypot(d[0], d[1]))
        scale = 1.0 if rho <= r else r / rho
        return centre + np.array([d[0] * scale, d[1] * scale, np.clip(d[2], -h / 2.0, h / 2.0)])
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    q = np.clip(local, -np.asarray(obj.size), np.asarray(obj.size))
    return centre + np.array([c * q[0] - s * q[1], s * q[0] + c * q[1], q[2]])


def leaf_occlusion(world_or_index: World | WorldIndex, camera_xyz: np.ndarray | tuple[float, float, float],
                   forward: np.ndarray | tuple[float, float, float], reach_m: float = 0.4) -> float:
    """Fraction of the lens that hanging leaves cover, in [0, 1].

    Model: for each LEAVES object, with ``d`` the distance from the lens to the object's nearest point
    and ``cos`` the cosine between the optical axis and the direction to that point,
    ``o = clip(1 - d / reach_m, 0, 1) * clip(cos, 0, 1)`` (``o = 1`` when the lens is inside the leaves);
    the result is the largest ``o``. Leaves touching the lens cover it; leaves ``reach_m`` (0.4 m) or
    more away, or beside or behind the lens, cover nothing of it (farther leaves are seen in the image,
    not on the lens).

    Args:
        world_or_index: The world (or its index, which keeps the leaves at hand).
        camera_xyz: Lens position in the world [m].
        forward: Optical axis in the world (need not be unit length).
        reach_m: Distance at which the cover falls to 0 [m].
    """
    cam = np.asarray(camera_xyz, dtype=float).reshape(3)
    f = np.asarray(forward, dtype=float).reshape(3)
    norm = float(np.linalg.norm(f))
    if norm == 0.0:
        raise WorldConfigError("leaf_occlusion", "forward", tuple(f), "expected a non-zero direction")
    f = f / norm
    best = 0.0
    for obj in _leaves_of(world_or_index):
        # cheap reject: farther than reach from the object's bounding sphere
        if float(np.linalg.norm(cam - np.asarray(obj.position))) > reach_m + float(np.linalg.norm(obj.size)):
            continue
        q = _nearest_point(obj, cam)
        v = q - cam
        d = float(np.linalg.norm(v))
        if d <= 1e-9:
            return 1.0
        o = max(0.0, 1.0 - d / reach_m) * max(0.0, float(v @ f) / d)
        best = max(best, o)
    return min(best, 1.0)


def in_grass(world_or_index: World | WorldIndex, xy: tuple[float, float] | np.ndarray) -> bool:
    """Whether the ground point (x, y) [m] lies inside a tall-grass patch."""
    index = world_or_index if isinstance(world_or_index, WorldIndex) else WorldIndex(
        world_or_index, obstacle_tags=())
    return bool(index.in_grass(np.asarray(xy, dtype=float).reshape(1, 2))[0])


def grass_ahead(index: WorldIndex, pose: tuple[float, float, float] | np.ndarray, distance_m: float = 3.0,
                step_m: float = 0.1) -> float:
    """Fraction in [0, 1] of the straight segment of ``distance_m`` ahead of ``pose`` that runs in grass."""
    _require_positive("grass_ahead", "distance_m", distance_m)
    _require_positive("grass_ahead", "step_m", step_m)
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float).reshape(3))
    n = math.ceil(distance_m / step_m)
    s = np.arange(1, n + 1) * (distance_m / n)
    pts = np.stack([x + s * math.cos(yaw), y + s * math.sin(yaw)], axis=1)
    return float(np.mean(index.in_grass(pts)))


# ---------------------------------------------------------------------------------- reachability


def route_exists(index: WorldIndex, start_xy: tuple[float, float], goal_xy: tuple[float, float],
                 clearance_m: float, resolution_m: float = 0.1) -> bool:
    """Whether a disc of radius ``clearance_m`` can move from start to goal clear of every obstacle.

    A grid flood fill (8-connected, cell size ``resolution_m``) over the world's bounds. With
    ``clearance_m = footprint.circumradius_m`` a route means the robot can follow it with any heading
    (a sufficient condition); with ``clearance_m = footprint.half_width_m`` no route means not even a
    body squeezing through sideways-aligned gaps passes (a necessary condition fails).

    Args:
        index: The obstacle index (choose its ``obstacle_tags`` for the question asked).
        start_xy, goal_xy: Points (x, y) [m].
        clearance_m: Disc radius, at most ``index.reach_m`` [m].
        resolution_m: Grid cell size [m].
    """
    _require_positive("route_exists", "resolution_m", resolution_m)
    x0, x1, y0, y1 = index.bounds
    xs = np.arange(x0 + resolution_m / 2.0, x1, resolution_m)
    ys = np.arange(y0 + resolution_m / 2.0, y1, resolution_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    inside = ((pts[:, 0] - clearance_m >= x0) & (pts[:, 0] + clearance_m <= x1)
              & (pts[:, 1] - clearance_m >= y0) & (pts[:, 1] + clearance_m <= y1))
    free = (inside & ~index.disc_hits(pts, clearance_m)).reshape(gx.shape)

    def cell(p: tuple[float, float]) -> tuple[int, int]:
        i = int(np.clip(round((p[0] - xs[0]) / resolution_m), 0, xs.size - 1))
        j = int(np.clip(round((p[1] - ys[0]) / resolution_m), 0, ys.size - 1))
        return i, j

    s, g = cell(start_xy), cell(goal_xy)
    if not (free[s] and free[g]):
        return False
    reached = np.zeros_like(free)
    reached[s] = True
    while True:
        grown = reached.copy()
        grown[1:, :] |= reached[:-1, :]
        grown[:-1, :] |= reached[1:, :]
        grown[:, 1:] |= reached[:, :-1]
        grown[:, :-1] |= reached[:, 1:]
        grown[1:, 1:] |= reached[:-1, :-1]
        grown[:-1, :-1] |= reached[1:, 1:]
        grown[1:, :-1] |= reached[:-1, 1:]
        grown[:-1, 1:] |= reached[1:, :-1]
        grown &= free
        if grown[g]:
            return True
        if np.array_equal(grown, reached):
            return False
        reached = grown
