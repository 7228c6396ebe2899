"""A VLP-16-like LiDAR: 16 rings x 1800 columns per revolution, cast by Embree over the world's triangles.

Geometry (Velodyne VLP-16): 16 rings from -15 to +15 deg elevation, 2 deg apart; 1800 columns of
0.2 deg per revolution at 10 Hz (600 rpm); 28,800 rays per scan; 100 m range; ranges reported in 2 mm
units. The scan is organised as graspe's :class:`~graspe.interfaces.LidarScan` expects: rings ascending
by elevation, columns by azimuth counter-clockwise from the sensor's x axis.

Ray engine: Embree (``embreex``) over the triangles of :func:`harness.worlds.build.tessellate`, the
same tessellation the camera's meshes come from; each triangle's tag gives the per-ray hit tag. PyBullet's
``rayTestBatch`` needed 65 ms per scan among 200 trunks and far more among grass; Embree needs a few ms.
The ground plane z = 0 is intersected analytically.

Two Embree scenes:

- *solid*: every object but GRASS; the first hit is the surface a ray meets;
- *grass*: the boundaries of the GRASS volumes. Every volume a ray crosses before its surface (up to
  ``max_grass_layers``) gives an exact ``[enter, exit]`` interval from the primitive's analytic ray
  intersection; :func:`harness.sensor_models.corruptions.grass_scatter` then draws where in the grass
  the ray returns, or lets it pass a thin patch to what lies behind.

Timing within a revolution: the head spins clockwise seen from above (as the real VLP-16), starting at
azimuth 0, and the scan is stamped at the end of the revolution. With ``motion_distortion`` each
column is cast from the sensor pose at its firing time (interpolated between the previous scan's pose
and the current one), so a moving or pitching robot distorts the cloud as a real one does; the scan
carries the mount pose at the stamp, as a driver without de-skewing reports it.

Self-occlusion: rays that meet the robot's own body box (the base link's collision box) give no
return, as a VLP-16 mounted on the back of Spot loses the rays that meet the body in front of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from embreex import mesh_construction, rtcore_scene

from graspe.interfaces import LidarScan, MountPose
from harness.errors import WorldConfigError
from harness.sensor_models.corruptions import GrassScatterParams, LidarNoiseParams, corrupt_ranges
from harness.sensor_models.mounts import SensorPose
from harness.worlds.build import WorldMesh, box_triangles, object_boxes
from harness.worlds.objects import Tag, WorldObject

__all__ = ["LidarCapture", "LidarConfig", "LidarModel", "OrientedBox", "RayHits", "ideal_lidar_noise"]

_SHAPES = {"box": 0, "cylinder": 1, "sphere": 2}
_EPS_M = 1e-4


def ideal_lidar_noise() -> LidarNoiseParams:
    """No noise, no dropout, no blind zone; grass returns where a ray enters it (an opaque volume)."""
    return LidarNoiseParams(range_sigma_m=0.0, dropout_probability=0.0, min_range_m=0.0,
                            near_dropout_range_m=0.0, near_dropout_probability=0.0, foliage_jitter_m=0.0,
                            grass=GrassScatterParams(extinction_per_m=math.inf))


@dataclass(frozen=True)
class LidarConfig:
    """The LiDAR.

    Attributes:
        rings: Number of rings (lasers).
        min_elevation_deg, max_elevation_deg: Elevation of the lowest and highest ring [deg].
        columns: Firings per revolution (1800: 0.2 deg at 10 Hz).
        period_s: Revolution period [s] (an integer multiple of the physics step).
        latency_s: From the end of a revolution to delivery [s] (zero or a multiple of the step).
        max_range_m: Farthest return [m].
        max_grass_layers: Most grass volumes traced along one ray.
        motion_distortion: Cast each column from the pose at its firing time.
        self_occlusion: Rays that meet the robot's body box give no return.
        noise: Noise, dropout, quantisation and vegetation parameters.
    """

    rings: int = 16
    min_elevation_deg: float = -15.0
    max_elevation_deg: float = 15.0
    columns: int = 1800
    period_s: float = 0.1
    latency_s: float = 0.02
    max_range_m: float = 100.0
    max_grass_layers: int = 4
    motion_distortion: bool = True
    self_occlusion: bool = True
    noise: LidarNoiseParams = field(default_factory=LidarNoiseParams)

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("rings", "columns", "max_grass_layers"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise WorldConfigError(name, f, v, "expected a positive integer")
        if not (-90.0 <= self.min_elevation_deg <= self.max_elevation_deg <= 90.0):
            raise WorldConfigError(name, "max_elevation_deg", self.max_elevation_deg,
                                   f"expected min_elevation_deg = {self.min_elevation_deg} <= it <= 90")
        if self.rings > 1 and self.max_elevation_deg == self.min_elevation_deg:
            raise WorldConfigError(name, "max_elevation_deg", self.max_elevation_deg,
                                   "several rings need distinct elevations")
        for f in ("period_s", "max_range_m"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0.0):
                raise WorldConfigError(name, f, v, "expected a finite number > 0")
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0.0):
            raise WorldConfigError(name, "latency_s", self.latency_s, "expected a finite number >= 0")

    @property
    def elevation_rad(self) -> np.ndarray:
        """``(rings,)`` ring elevations, ascending [rad]."""
        return np.radians(np.linspace(self.min_elevation_deg, self.max_elevation_deg, self.rings))

    @property
    def azimuth_rad(self) -> np.ndarray:
        """``(columns,)`` column azimuths, counter-clockwise from x, starting at 0 [rad]."""
        return np.arange(self.columns) * (2.0 * math.pi / self.columns)

    @property
    def firing_fraction(self) -> np.ndarray:
        """``(columns,)`` firing time of each column as a fraction of the revolution, in [0, 1).

        The head turns clockwise from azimuth 0: column 0 fires first, then column ``columns - 1``
        (azimuth -0.2 deg), and so on to column 1 last.
        """
        j = np.arange(self.columns)
        return ((self.columns - j) % self.columns) / self.columns

    @property
    def rays(self) -> int:
        """Rays per scan."""
        return self.rings * self.columns


@dataclass(frozen=True)
class OrientedBox:
    """A box in the world: centre (3,) [m], rotation (3, 3) (box axes as columns), half extents (3,) [m]."""

    centre: np.ndarray
    rotation: np.ndarray
    half_extents: np.ndarray


@dataclass(frozen=True)
class RayHits:
    """The clean geometry along each ray.

    Attributes:
        surface_m: ``(N,)`` range of the first solid surface (``inf``: none within range) [m].
        surface_tag: ``(N,)`` int8 its tag (-1: none; Tag.ROBOT: the robot's own body).
        surface_object: ``(N,)`` int32 index of its object in the world (-1: ground, robot or none).
        grass_m: ``(N, K, 2)`` ``[enter, exit]`` of the grass volumes crossed before the surface
            (NaN: unused) [m].
    """

    surface_m: np.ndarray
    surface_tag: np.ndarray
    surface_object: np.ndarray
    grass_m: np.ndarray


@dataclass(frozen=True)
class LidarCapture:
    """One LiDAR scan with its ground truth.

    Attributes:
        scan: The scan as the planner sees it.
        tags: ``(rings, columns)`` int8 tag of each return (GRASS for returns from inside grass; -1:
            no return; ROBOT: blocked by the robot's own body, no return).
        surface_range_m: ``(rings, columns)`` float32 clean range of the first thing each ray meets,
            grass volume boundaries included (``inf``: nothing) [m].
    """

    scan: LidarScan
    tags: np.ndarray
    surface_range_m: np.ndarray


def _rotate(vectors: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """``vectors @ rot.T`` for ``(N, 3)`` vectors without BLAS (no thread pool on a shared machine)."""
    return (vectors[:, 0:1] * rot[:, 0] + vectors[:, 1:2] * rot[:, 1] + vectors[:, 2:3] * rot[:, 2])


def _axis_angle(rot: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a rotation matrix."""
    cos = max(-1.0, min(1.0, (float(np.trace(rot)) - 1.0) / 2.0))
    angle = math.acos(cos)
    if angle < 1e-9:
        return np.zeros(3)
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    norm = np.linalg.norm(axis)
    if norm < 1e-12:  # angle near pi: axis from the symmetric part
        sym = (rot + np.eye(3)) / 2.0
        axis = sym[:, int(np.argmax(np.diag(sym)))]
        norm = np.linalg.norm(axis)
    return axis / norm * angle


def _rodrigues_elements(rotvecs: np.ndarray) -> list[list[np.ndarray]]:
    """The nine ``(M,)`` elements ``R[i][j]`` of the rotation matrices of ``(M, 3)`` rotation vectors.

    ``R = I + sin(a) K + (1 - cos(a)) K K`` with ``K`` the cross-product matrix of the unit axis,
    element by element: each element of ``K K`` is one product or the sum of two (the others are
    exact zeros), so this gives the matrix formula's results to the bit (the zero of ``I`` is kept
    in the sums for the sign of a zero result).
    """
    angle = np.linalg.norm(rotvecs, axis=1)
    safe = np.where(angle > 1e-12, angle, 1.0)
    k = rotvecs / safe[:, None]
    kx, ky, kz = k[:, 0], k[:, 1], k[:, 2]
    nx, ny, nz = -kx, -ky, -kz
    s = np.sin(angle)
    c = 1.0 - np.cos(angle)
    off = [  # (i, j, K[i][j], (K K)[i][j]) off the diagonal
        (0, 1, nz, ky * kx), (0, 2, ky, nz * nx), (1, 0, kz, nx * ny),
        (1, 2, nx, kz * ky), (2, 0, ny, kx * kz), (2, 1, kx, ny * nz),
    ]
    diag = [nz * kz + ky * ny, kz * nz + nx * kx, ny * ky + kx * nx]
    rot: list[list[np.ndarray]] = [[np.empty(0)] * 3 for _ in range(3)]
    for i in range(3):
        rot[i][i] = (1.0 + s * 0.0) + c * diag[i]
    for i, j, kij, kk in off:
        rot[i][j] = (0.0 + s * kij) + c * kk
    return rot


def _slab(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ray-box ``[t0, t1]`` of rays ``o + t d`` with an axis-aligned box centred at 0 (NaN-free)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        ta = (-half - o) * inv
        tb = (half - o) * inv
    return np.minimum(ta, tb).max(axis=1), np.maximum(ta, tb).min(axis=1)


def _rays_entering_box(o: np.ndarray, d: np.ndarray, limit: np.ndarray, low: np.ndarray,
                       high: np.ndarray) -> np.ndarray:
    """Indices of the rays ``o + t d``, ``0 <= t <= limit``, that meet the axis-aligned box [low, high]."""
    t0 = np.zeros(len(o))
    t1 = limit.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in range(3):
            dc = d[:, axis]
            inv = 1.0 / np.where(np.abs(dc) < 1e-12, 1e-12, dc)
            a = (low[axis] - o[:, axis]) * inv
            b = (high[axis] - o[:, axis]) * inv
            t0 = np.maximum(t0, np.minimum(a, b))
            t1 = np.minimum(t1, np.maximum(a, b))
    return np.flatnonzero(t0 <= t1)


def _axis_slab(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ray-slab ``[t0, t1]`` of ``o + t d`` with ``|x| <= half`` along one axis."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        a = (-half - o) * inv
        b = (half - o) * inv
    return np.minimum(a, b), np.maximum(a, b)


def _quadratic(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roots of a t^2 + b t + c = 0 as an interval (empty: t0 > t1); a = 0 handled as inside/outside."""
    disc = b * b - 4.0 * a * c
    ok = (disc >= 0.0) & (a > 1e-12)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    a_safe = np.where(a > 1e-12, a, 1.0)
    t0 = np.where(ok, (-b - sq) / (2.0 * a_safe), np.inf)
    t1 = np.where(ok, (-b + sq) / (2.0 * a_safe), -np.inf)
    parallel_inside = (a <= 1e-12) & (c <= 0.0)
    return np.where(parallel_inside, -np.inf, t0), np.where(parallel_inside, np.inf, t1)


class LidarModel:
    """Casts and corrupts VLP-16 scans in one world.

    Args:
        mesh: The world's tessellation (``BuiltWorld.mesh``).
        objects: The world's objects (for the analytic grass volumes).
        config: The LiDAR.
    """

    def __init__(self, mesh: WorldMesh, objects: tuple[WorldObject, ...],
                 config: LidarConfig | None = None) -> None:
        config = LidarConfig() if config is None else config
        self.config = config
        surfaces = mesh.surfaces
        grass = surfaces.tag == int(Tag.GRASS)
        self._solid_tag = surfaces.tag[~grass].copy()
        self._solid_obj = surfaces.object_index[~grass].copy()
        self._grass_obj = surfaces.object_index[grass].copy()
        self._solid = self._scene(surfaces.triangles[~grass])
        self._grass = self._scene(surfaces.triangles[grass])
        # the bounding box of each grass object's triangles, and the top of all of them
        self._grass_boxes = object_boxes(surfaces.triangles[grass], self._grass_obj)
        self._grass_top = float(self._grass_boxes[:, 1, 2].max()) if len(self._grass_boxes) else -np.inf
        n = len(objects)
        self._shape = np.array([_SHAPES[o.shape] for o in objects], dtype=np.int8).reshape(n)
        self._centre = np.array([o.position for o in objects], dtype=np.float64).reshape(n, 3)
        self._size = np.array([o.size for o in objects], dtype=np.float64).reshape(n, 3)
        yaw = np.array([o.yaw for o in objects], dtype=np.float64).reshape(n)
        self._cos, self._sin = np.cos(yaw), np.sin(yaw)
        grass_shapes = self._shape[np.unique(self._grass_obj)] if len(self._grass_obj) else self._shape[:0]
        self._all_boxes = bool(np.all(grass_shapes == 0))
        el, az = config.elevation_rad, config.azimuth_rad
        ce, se = np.cos(el)[:, None], np.sin(el)[:, None]
        self._local = np.stack([ce * np.cos(az)[None], ce * np.sin(az)[None],
                                np.broadcast_to(se, (config.rings, config.columns))], axis=-1)
        self._fraction = config.firing_fraction
        self._local_planes = tuple(np.ascontiguousarray(self._local[:, :, b]) for b in range(3))

    @staticmethod
    def _scene(triangles: np.ndarray) -> rtcore_scene.EmbreeScene | None:
        if len(triangles) == 0:
            return None
        scene = rtcore_scene.EmbreeScene()
        mesh_construction.TriangleMesh(scene, np.ascontiguousarray(triangles, dtype=np.float32))
        return scene

    # -- geometry ---------------------------------------------------------------------------------
    def ray_directions(self, start: SensorPose, end: SensorPose) -> tuple[np.ndarray, np.ndarray]:
        """Origins and unit directions ``(rings * columns, 3)`` of one revolution (ring-major).

        With motion distortion each column is cast from the pose at its firing time, interpolated
        between ``start`` (the previous scan) and ``end`` (now); without it every ray leaves ``end``.
        """
        cfg = self.config
        local = self._local
        if not cfg.motion_distortion or (
            np.allclose(start.position, end.position) and np.allclose(start.rotation, end.rotation)
        ):
            dirs = _rotate(local.reshape(-1, 3), end.rotation)
            origins = np.broadcast_to(end.position, dirs.shape)
            return np.ascontiguousarray(origins), dirs
        f = self._fraction
        rel = _axis_angle(start.rotation.T @ end.rotation)
        a = start.rotation
        r = _rodrigues_elements(f[:, None] * rel[None])
        # rots[m] = a @ r[m] (an einsum's, summed in its order), then dirs[r, m] = rots[m] @ local[r, m],
        # summed in the order that einsum sums it, (b0 + b2) + b1: the scans are the same to the bit.
        # Component by component on (rings, columns) planes, the arrays stay contiguous.
        lx, ly, lz = self._local_planes
        comps = []
        for i in range(3):
            rots_i = [(a[i, 0] * r[0][k] + a[i, 1] * r[1][k]) + a[i, 2] * r[2][k] for k in range(3)]
            comps.append((rots_i[0] * lx + rots_i[2] * lz) + rots_i[1] * ly)
        dirs = np.stack(comps, axis=-1).reshape(-1, 3)
        pos = start.position[None] + f[:, None] * (end.position - start.position)[None]
        origins = np.broadcast_to(pos[None], (cfg.rings, cfg.columns, 3)).reshape(-1, 3)
        return np.ascontiguousarray(origins), dirs

    def _object_interval(self, obj: np.ndarray, o: np.ndarray,
                         d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic ``[t0, t1]`` of rays ``o + t d`` with the primitives ``obj`` (one per ray)."""
        centre, size = self._centre[obj], self._size[obj]
        c, s = self._cos[obj], self._sin[obj]
        rx, ry, rz = o[:, 0] - centre[:, 0], o[:, 1] - centre[:, 1], o[:, 2] - centre[:, 2]
        lx, ly = c * rx + s * ry, c * ry - s * rx
        dx, dy, dz = c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0], d[:, 2]
        # box: the slab test, axis by axis
        t0, t1 = _axis_slab(lx, dx, size[:, 0])
        for lc, dc, h in ((ly, dy, size[:, 1]), (rz, dz, size[:, 2])):
            a, b = _axis_slab(lc, dc, h)
            t0, t1 = np.maximum(t0, a), np.minimum(t1, b)
        if self._all_boxes:
            return t0, t1
        shape = self._shape[obj]
        cyl = np.flatnonzero(shape == 1)
        if len(cyl):
            r, h = size[cyl, 0], size[cyl, 1]
            ox, oy, ddx, ddy = lx[cyl], ly[cyl], dx[cyl], dy[cyl]
            q0, q1 = _quadratic(ddx**2 + ddy**2, 2.0 * (ox * ddx + oy * ddy), ox**2 + oy**2 - r * r)
            z0, z1 = _axis_slab(rz[cyl], dz[cyl], h / 2.0)
            t0[cyl], t1[cyl] = np.maximum(q0, z0), np.minimum(q1, z1)
        sph = np.flatnonzero(shape == 2)
        if len(sph):
            r = size[sph, 0]
            ox, oy, oz, ddx, ddy, ddz = lx[sph], ly[sph], rz[sph], dx[sph], dy[sph], dz[sph]
            t0[sph], t1[sph] = _quadratic(ddx**2 + ddy**2 + ddz**2, 2.0 * (ox * ddx + oy * ddy + oz * ddz),
                                          ox**2 + oy**2 + oz**2 - r * r)
        return t0, t1

    def trace(self, origins: np.ndarray, directions: np.ndarray,
              self_boxes: tuple[OrientedBox, ...] = ()) -> RayHits:
        """Clean ray geometry: first solid surface, its tag and object, and the grass crossed before it.

        Args:
            origins: ``(N, 3)`` ray origins [m].
            directions: ``(N, 3)`` unit directions.
            self_boxes: Boxes of the robot itself (rays that meet them stop there, tag ROBOT).
        """
        n = len(origins)
        max_range = self.config.max_range_m
        o32 = np.ascontiguousarray(origins, dtype=np.float32)
        d32 = np.ascontiguousarray(directions, dtype=np.float32)
        surface = np.full(n, np.inf)
        tag = np.full(n, -1, dtype=np.int8)
        obj = np.full(n, -1, dtype=np.int32)
        if self._solid is not None:
            res = self._solid.run(o32, d32, dists=np.full(n, max_range, np.float32), output=1)
            prim = res["primID"]
            hit = prim >= 0
            surface[hit] = res["tfar"][hit]
            tag[hit] = self._solid_tag[prim[hit]]
            obj[hit] = self._solid_obj[prim[hit]]
        dz = directions[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_ground = np.where((dz < 0.0) & (origins[:, 2] > 0.0), -origins[:, 2] / dz, np.inf)
        ground = t_ground < surface
        surface[ground] = t_ground[ground]
        tag[ground] = int(Tag.GROUND)
        obj[ground] = -1
        if self_boxes:
            # The robot moves: its boxes go into a small Embree scene made for this scan.
            scene = rtcore_scene.EmbreeScene()
            local = box_triangles()
            tris = [np.einsum("tvj,ij->tvi", local * np.asarray(b.half_extents), b.rotation) + b.centre
                    for b in self_boxes]
            robot = np.ascontiguousarray(np.concatenate(tris), dtype=np.float32)
            mesh_construction.TriangleMesh(scene, robot)
            limit = np.minimum(surface, max_range).astype(np.float32)
            # only the rays that enter the robot's bounding box (a centimetre wider than its triangles,
            # far more than float rounding) can meet it: most rays point away from the body
            vertices = robot.reshape(-1, 3).astype(np.float64)
            near = _rays_entering_box(origins, directions, limit, vertices.min(axis=0) - 0.01,
                                      vertices.max(axis=0) + 0.01)
            if len(near):
                res = scene.run(o32[near], d32[near], dists=limit[near], output=1)
                met = res["primID"] >= 0
                blocked = near[met]
                surface[blocked] = res["tfar"][met]
                tag[blocked] = int(Tag.ROBOT)
                obj[blocked] = -1
        surface[surface > max_range] = np.inf
        tag[~np.isfinite(surface)] = -1
        grass = self._grass_intervals(origins, directions, surface, o32, d32)
        return RayHits(surface, tag, obj, grass)

    def _rays_that_may_reach_grass(self, origins: np.ndarray, directions: np.ndarray,
                                   limit: np.ndarray) -> np.ndarray:
        """Indices of the rays that may meet a grass triangle before ``limit``; the others end (at their
        surface, or where they rise above the tallest grass) nearer than any grass box is to any origin
        (exact bounds, with a centimetre to spare for float rounding)."""
        n = len(origins)
        low = np.array([origins[:, i].min() for i in range(3)])  # per column: far faster than axis=0
        high = np.array([origins[:, i].max() for i in range(3)])
        boxes = self._grass_boxes
        gap = np.maximum(np.maximum(boxes[:, 0] - high, low - boxes[:, 1]), 0.0)
        nearest = float(np.sqrt((gap * gap).sum(axis=1)).min()) - 0.01
        if nearest <= 0.0:
            return np.arange(n)
        reach = limit.copy()
        dz = directions[:, 2]
        up = dz > 0.0
        reach[up] = np.minimum(reach[up], (self._grass_top - origins[up, 2]) / dz[up])
        return np.flatnonzero(reach >= nearest)

    def _grass_intervals(self, origins: np.ndarray, directions: np.ndarray, surface: np.ndarray,
                         origins32: np.ndarray, directions32: np.ndarray) -> np.ndarray:
        n, k_max = len(origins), self.config.max_grass_layers
        out = np.full((n, k_max, 2), np.nan)
        if self._grass is None:
            return out
        limit = np.minimum(surface, self.config.max_range_m)
        t_cur = np.zeros(n)
        idx = self._rays_that_may_reach_grass(origins, directions, limit)
        for layer in range(k_max):
            idx = idx[t_cur[idx] < limit[idx]]
            if len(idx) == 0:
                break
            if layer == 0:  # from the origins
                o32, d32 = (origins32, directions32) if len(idx) == n else (origins32[idx], directions32[idx])
            else:
                o32 = (origins[idx] + t_cur[idx, None] * directions[idx]).astype(np.float32)
                d32 = directions32[idx]
            res = self._grass.run(o32, d32, dists=(limit[idx] - t_cur[idx]).astype(np.float32), output=1)
            hit = res["primID"] >= 0
            idx = idx[hit]
            t_hit = t_cur[idx] + res["tfar"][hit]
            objects = self._grass_obj[res["primID"][hit]]
            t0, t1 = self._object_interval(objects, origins[idx], directions[idx])
            t0 = np.maximum(t0, t_cur[idx])
            t1 = np.minimum(t1, limit[idx])
            valid = t1 > t0
            out[idx[valid], layer, 0] = t0[valid]
            out[idx[valid], layer, 1] = t1[valid]
            t_cur[idx] = np.maximum(np.where(valid, t1, t_hit), t_hit) + _EPS_M
        return out

    # -- capture ----------------------------------------------------------------------------------
    def capture(self, start: SensorPose, end: SensorPose, mount: MountPose, stamp_s: float,
                rng: np.random.Generator, self_boxes: tuple[OrientedBox, ...] = ()) -> LidarCapture:
        """Cast one revolution and corrupt it.

        Args:
            start: LiDAR pose at the start of the revolution (the previous scan's ``end``).
            end: LiDAR pose at the end of the revolution (now).
            mount: ``end`` in the footprint frame (carried by the scan).
            stamp_s: End of the revolution [s].
            rng: Random generator of the LiDAR's noise.
            self_boxes: Boxes of the robot's own body.
        """
        cfg = self.config
        origins, dirs = self.ray_directions(start, end)
        hits = self.trace(origins, dirs, self_boxes if cfg.self_occlusion else ())
        ranges, tags = corrupt_ranges(hits.surface_m, hits.surface_tag, hits.grass_m, cfg.max_range_m,
                                      cfg.noise, rng)
        ranges[tags == int(Tag.ROBOT)] = np.nan  # the body blocks the ray: no return
        first = np.fmin(hits.surface_m, np.nan_to_num(hits.grass_m[:, 0, 0], nan=np.inf))
        shape = (cfg.rings, cfg.columns)
        scan = LidarScan(stamp_s=stamp_s, ranges_m=ranges.reshape(shape), elevation_rad=cfg.elevation_rad,
                         azimuth_rad=cfg.azimuth_rad, mount=mount)
        tags2 = tags.reshape(shape)
        first2 = first.astype(np.float32).reshape(shape)
        tags2.setflags(write=False)
        first2.setflags(write=False)
        return LidarCapture(scan, tags2, first2)
