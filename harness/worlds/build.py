"""From a :class:`~harness.worlds.world.World` to triangles and PyBullet bodies.

One tessellation (:func:`tessellate`) turns the world's :class:`~harness.worlds.objects.WorldObject`
tuple into triangles, each carrying its semantic tag and the index of the object it came from. Both
sensors read geometry from it: :func:`build_world` makes the camera's PyBullet meshes from it and keeps
the same drawn triangles, colours, textures and tags as :class:`VisualMesh` (the ray-cast camera's
scene), and the LiDAR's Embree scene (:mod:`harness.sensor_models.lidar`) is built over the same
triangles. Geometry and tags therefore have one source of truth, the object tuple.

What the tessellation holds:

- ``surfaces``: every object's primitive surface (box: 12 triangles; cylinder: ``cylinder_segments``
  facets; sphere: an icosphere), outward-facing (counter-clockwise seen from outside). A GRASS object's
  surface is the boundary of its *volume*: the LiDAR treats it as a scattering medium, the camera does
  not draw it.
- ``blades``: the thin, double-sided blades that fill each GRASS volume (seeded by the world seed and
  the object's index), which the camera draws so that it sees grass, not a green box.

PyBullet bodies (:func:`build_world`):

- a ground plane (Tag.GROUND): a collision plane, plus a procedural tileable texture (soil, dry grass,
  pebbles) that the camera model draws analytically on z = 0 (faster than TinyRenderer, no aliasing);
- per tag and colour group, one static visual-only mesh body (chunks of at most
  ``max_mesh_vertices`` vertices), textured with a procedural greyscale detail texture times the
  group's colour, so thousands of grass blades cost a handful of bodies;
- per non-pliable object (TREE, BUSH, ROCK), one static body with the exact primitive collision shape
  (PyBullet's compound shapes hold at most 16 children, so one body each). Its visual is a 1 mm box at
  the object's centre, hidden inside the mesh and transparent (TinyRenderer draws the collision shape
  of a body that has no visual at all, and skips fully transparent visuals at almost no cost);
- pliable objects (PLANT, GRASS, LEAVES) get **no collision shape**: they are visual-only, so they can
  never stop the robot. (:mod:`harness.sim_world` adds an optional drag on the base inside them.)

Every world body is static and made with maximal coordinates (a Bullet rigid body, not a multibody):
as multibodies, 200 trunks added about 60 us to each 2 ms physics step; as rigid bodies about 10 us.

``BuiltWorld.tag_of_body`` maps every body id (the camera's segmentation buffer value) to its tag; the
robot is added as Tag.ROBOT by :meth:`BuiltWorld.register_robot`.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from harness.errors import WorldConfigError
from harness.worlds.objects import DEFAULT_RGBA, NON_PLIABLE, Tag, WorldObject
from harness.worlds.world import World

__all__ = [
    "BuildConfig",
    "BuiltWorld",
    "TriangleSet",
    "VisualMesh",
    "WorldMesh",
    "box_triangles",
    "build_world",
    "contains",
    "grass_blades",
    "primitive_triangles",
    "tessellate",
]


@dataclass(frozen=True)
class BuildConfig:
    """How finely a world is tessellated and how it is drawn.

    Attributes:
        cylinder_segments: Facets around a cylinder.
        sphere_subdivisions: Subdivisions of the icosahedron of a sphere (0: 20 faces, 1: 80, 2: 320).
        grass_blades_per_m2: Blades per square metre of a GRASS volume's footprint (each blade stands
            for a tuft; the camera's cost grows with the blade area it has to fill).
        blade_width_m: Mean width of a blade at its base [m].
        blade_min_height_fraction: Shortest blade as a fraction of the volume's height.
        blade_lean: Standard deviation of a blade tip's horizontal offset, as a fraction of its height.
        ground_texture_tile_m: Size of one tile of the ground texture [m].
        ground_texture_px: Side of the ground texture [px].
        detail_texture_tile_m: Size of one tile of the objects' detail textures [m].
        max_colour_groups: Most colour groups (bodies) per tag; more object colours are clustered.
        max_mesh_vertices: Most vertices in one PyBullet mesh (PyBullet refuses about 131k).
        mesh_tile_m: Side of the square ground tiles the visual meshes are split by [m]: each body
            holds the triangles of one tile, so that the camera can leave the bodies outside its view
            out of a frame (TinyRenderer transforms every vertex of every body it is given).
        ground_friction: Lateral friction of the ground plane.
    """

    cylinder_segments: int = 16
    sphere_subdivisions: int = 1
    grass_blades_per_m2: float = 40.0
    blade_width_m: float = 0.03
    blade_min_height_fraction: float = 0.55
    blade_lean: float = 0.12
    ground_texture_tile_m: float = 4.0
    ground_texture_px: int = 512
    detail_texture_tile_m: float = 1.0
    max_colour_groups: int = 8
    max_mesh_vertices: int = 60000
    mesh_tile_m: float = 6.0
    ground_friction: float = 1.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        ints = {"cylinder_segments": 3, "sphere_subdivisions": 0, "ground_texture_px": 16,
                "max_colour_groups": 1, "max_mesh_vertices": 3}
        for f, low in ints.items():
            value = getattr(self, f)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise WorldConfigError(name, f, value, f"expected an integer >= {low}")
        if self.sphere_subdivisions > 4:
            raise WorldConfigError(name, "sphere_subdivisions", self.sphere_subdivisions, "expected <= 4")
        for f in ("blade_width_m", "ground_texture_tile_m", "detail_texture_tile_m", "mesh_tile_m",
                  "ground_friction"):
            if not (math.isfinite(getattr(self, f)) and getattr(self, f) > 0.0):
                raise WorldConfigError(name, f, getattr(self, f), "expected a finite number > 0")
        for f in ("grass_blades_per_m2", "blade_lean"):
            if not (math.isfinite(getattr(self, f)) and getattr(self, f) >= 0.0):
                raise WorldConfigError(name, f, getattr(self, f), "expected a finite number >= 0")
        if not 0.0 < self.blade_min_height_fraction <= 1.0:
            raise WorldConfigError(name, "blade_min_height_fraction", self.blade_min_height_fraction,
                                   "expected in (0, 1]")


# -- triangles ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TriangleSet:
    """Triangles in the world frame, each with its tag and source object.

    Attributes:
        triangles: ``(N, 3, 3)`` float32 vertices [m], counter-clockwise seen from the front.
        tag: ``(N,)`` int8 :class:`Tag` value of each triangle.
        object_index: ``(N,)`` int32 index of the source object in ``World.objects``.
    """

    triangles: np.ndarray
    tag: np.ndarray
    object_index: np.ndarray

    def __post_init__(self) -> None:
        for name in ("triangles", "tag", "object_index"):
            getattr(self, name).setflags(write=False)

    def __len__(self) -> int:
        return int(self.tag.shape[0])

    def select(self, mask: np.ndarray) -> TriangleSet:
        """The triangles where ``mask`` is true."""
        return TriangleSet(self.triangles[mask].copy(), self.tag[mask].copy(), self.object_index[mask].copy())

    def normals(self) -> np.ndarray:
        """``(N, 3)`` unit face normals (zero for degenerate triangles)."""
        t = self.triangles.astype(np.float64)
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


@dataclass(frozen=True)
class WorldMesh:
    """The tessellation of a world: object surfaces (both sensors) and grass blades (camera).

    Attributes:
        surfaces: Every object's primitive surface; for GRASS the boundary of its volume.
        blades: Grass blades inside the GRASS volumes (double-sided: two triangles per blade).
    """

    surfaces: TriangleSet
    blades: TriangleSet


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_triangles() -> np.ndarray:
    """The 12 outward-facing triangles ``(12, 3, 3)`` of the box [-1, 1]^3 (scale by the half extents)."""
    return _box_local(1.0, 1.0, 1.0)


def object_boxes(triangles: np.ndarray, object_index: np.ndarray) -> np.ndarray:
    """``(B, 2, 3)`` (min, max) bounding boxes of the triangles ``(N, 3, 3)`` of each object, in the
    order of the objects' indices (``object_index`` ``(N,)``: the object of each triangle)."""
    if not len(triangles):
        return np.zeros((0, 2, 3))
    order = np.argsort(object_index, kind="stable")
    obj = object_index[order]
    starts = np.flatnonzero(np.r_[True, obj[1:] != obj[:-1]])
    points = triangles[order].astype(np.float64)
    return np.stack([np.minimum.reduceat(points.min(axis=1), starts),
                     np.maximum.reduceat(points.max(axis=1), starts)], axis=1)


def _box_local(hx: float, hy: float, hz: float) -> np.ndarray:
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    # corner index = ix + 2 iy + 4 iz; each face as two counter-clockwise triangles seen from outside
    faces = [
        (0, 2, 3), (0, 3, 1),  # -z
        (4, 5, 7), (4, 7, 6),  # +z
        (0, 1, 5), (0, 5, 4),  # -y
        (2, 6, 7), (2, 7, 3),  # +y
        (0, 4, 6), (0, 6, 2),  # -x
        (1, 3, 7), (1, 7, 5),  # +x
    ]
    return corners[np.array(faces)]


def _cylinder_local(r: float, h: float, segments: int) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    lo = np.column_stack([ring, np.full(segments + 1, -h / 2.0)])
    hi = np.column_stack([ring, np.full(segments + 1, h / 2.0)])
    k, k1 = np.arange(segments), np.arange(1, segments + 1)
    side_a = np.stack([lo[k], lo[k1], hi[k1]], axis=1)
    side_b = np.stack([lo[k], hi[k1], hi[k]], axis=1)
    top_c = np.broadcast_to([0.0, 0.0, h / 2.0], (segments, 3))
    bot_c = np.broadcast_to([0.0, 0.0, -h / 2.0], (segments, 3))
    top = np.stack([top_c, hi[k], hi[k1]], axis=1)
    bottom = np.stack([bot_c, lo[k1], lo[k]], axis=1)
    return np.concatenate([side_a, side_b, top, bottom])


def _icosphere(subdivisions: int) -> np.ndarray:
    """Unit icosphere triangles ``(20 * 4**subdivisions, 3, 3)``, outward counter-clockwise."""
    g = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array([[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g], [0, -1, -g],
                  [0, 1, -g], [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]], dtype=np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    tris = v[f]
    tris /= np.linalg.norm(tris, axis=2, keepdims=True)
    for _ in range(subdivisions):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = a + b, b + c, c + a
        for m in (ab, bc, ca):
            m /= np.linalg.norm(m, axis=1, keepdims=True)
        quads = ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))
        tris = np.concatenate([np.stack(t, axis=1) for t in quads])
    return tris


def primitive_triangles(obj: WorldObject, config: BuildConfig = BuildConfig()) -> np.ndarray:
    """The surface of one primitive as ``(n, 3, 3)`` triangles in the world frame [m].

    Raises:
        WorldConfigError: If the shape is unknown or a dimension is not positive.
    """
    if obj.shape == "box":
        hx, hy, hz = obj.size
        _require_positive_dims(obj, (hx, hy, hz))
        local = _box_local(hx, hy, hz)
    elif obj.shape == "cylinder":
        r, h = obj.size[0], obj.size[1]
        _require_positive_dims(obj, (r, h))
        local = _cylinder_local(r, h, config.cylinder_segments)
    elif obj.shape == "sphere":
        r = obj.size[0]
        _require_positive_dims(obj, (r,))
        local = _icosphere(config.sphere_subdivisions) * r
    else:
        raise WorldConfigError("WorldObject", "shape", obj.shape, "expected box, cylinder or sphere")
    world = local @ _yaw_matrix(obj.yaw).T + np.asarray(obj.position, dtype=np.float64)
    return world.astype(np.float32)


def _require_positive_dims(obj: WorldObject, dims: tuple[float, ...]) -> None:
    if not all(math.isfinite(d) and d > 0.0 for d in dims):
        raise WorldConfigError("WorldObject", "size", obj.size,
                               f"expected positive dimensions for a {obj.shape}")


def grass_blades(obj: WorldObject, config: BuildConfig, rng: np.random.Generator) -> np.ndarray:
    """Thin double-sided blades standing inside a GRASS volume, ``(2 n, 3, 3)`` world-frame triangles.

    Blades stand on the volume's bottom, spread uniformly over its footprint (a box's rectangle, a
    cylinder's or sphere's disc), reach between ``blade_min_height_fraction`` and 1 of its height and
    lean by a Gaussian tip offset. Each blade is one triangle (base left, base right, tip) and its
    reverse, so it is seen from both sides.
    """
    pos = np.asarray(obj.position, dtype=np.float64)
    if obj.shape == "box":
        hx, hy, hz = obj.size
        area = 4.0 * hx * hy
    else:
        r = obj.size[0]
        hz = obj.size[1] / 2.0 if obj.shape == "cylinder" else r
        area = math.pi * r * r
    n = round(config.grass_blades_per_m2 * area)
    if n == 0:
        return np.zeros((0, 3, 3), dtype=np.float32)
    if obj.shape == "box":
        local = np.column_stack([rng.uniform(-hx, hx, n), rng.uniform(-hy, hy, n)])
    else:
        rad = r * np.sqrt(rng.uniform(0.0, 1.0, n))
        ang = rng.uniform(0.0, 2.0 * math.pi, n)
        local = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    xy = local @ _yaw_matrix(obj.yaw)[:2, :2].T + pos[:2]
    bottom = max(0.0, pos[2] - hz)
    height = (pos[2] + hz - bottom) * rng.uniform(config.blade_min_height_fraction, 1.0, n)
    width = config.blade_width_m * rng.uniform(0.7, 1.3, n)
    heading = rng.uniform(0.0, math.pi, n)
    half = 0.5 * width[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
    lean = rng.normal(0.0, config.blade_lean, (n, 2)) * height[:, None]
    base_z = np.full(n, bottom)
    left = np.column_stack([xy - half, base_z])
    right = np.column_stack([xy + half, base_z])
    tip = np.column_stack([xy + lean, bottom + height])
    front = np.stack([left, right, tip], axis=1)
    back = front[:, [0, 2, 1]]
    return np.concatenate([front, back]).astype(np.float32)


def tessellate(world: World, config: BuildConfig = BuildConfig()) -> WorldMesh:
    """Triangles of every object of ``world`` with their tags and object indices.

    Args:
        world: The world (its objects are the one source of geometry and tags).
        config: Tessellation settings.

    Returns:
        The object surfaces and the grass blades. Blades are seeded by ``(world.seed, object index)``,
        so a world always has the same blades and one object's blades do not depend on the others.
    """
    surf, surf_tag, surf_obj = [], [], []
    blade, blade_tag, blade_obj = [], [], []
    for i, obj in enumerate(world.objects):
        tris = primitive_triangles(obj, config)
        surf.append(tris)
        surf_tag.append(np.full(len(tris), int(obj.tag), dtype=np.int8))
        surf_obj.append(np.full(len(tris), i, dtype=np.int32))
        if obj.tag is Tag.GRASS:
            b = grass_blades(obj, config, np.random.default_rng([world.seed, i]))
            blade.append(b)
            blade_tag.append(np.full(len(b), int(Tag.GRASS), dtype=np.int8))
            blade_obj.append(np.full(len(b), i, dtype=np.int32))

    def _set(t: list[np.ndarray], g: list[np.ndarray], o: list[np.ndarray]) -> TriangleSet:
        if not t:
            return TriangleSet(np.zeros((0, 3, 3), np.float32), np.zeros(0, np.int8), np.zeros(0, np.int32))
        return TriangleSet(np.concatenate(t), np.concatenate(g), np.concatenate(o))

    return WorldMesh(_set(surf, surf_tag, surf_obj), _set(blade, blade_tag, blade_obj))


def contains(obj: WorldObject, points: np.ndarray) -> np.ndarray:
    """Which of ``points`` ``(N, 3)`` [m] lie inside the primitive ``obj`` (``(N,)`` bool)."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64)) - np.asarray(obj.position)
    if obj.shape == "sphere":
        return np.einsum("ij,ij->i", p, p) <= obj.size[0] ** 2
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    lx = c * p[:, 0] + s * p[:, 1]
    ly = -s * p[:, 0] + c * p[:, 1]
    if obj.shape == "box":
        hx, hy, hz = obj.size
        return (np.abs(lx) <= hx) & (np.abs(ly) <= hy) & (np.abs(p[:, 2]) <= hz)
    r, h = obj.size[0], obj.size[1]
    return (lx * lx + ly * ly <= r * r) & (np.abs(p[:, 2]) <= h / 2.0)


# -- textures -------------------------------------------------------------------------------------
def _tileable_noise(rng: np.random.Generator, shape: tuple[int, int],
                    sigma_px: tuple[float, float]) -> np.ndarray:
    """Zero-mean unit-variance noise that wraps at the borders, smoothed by ``sigma_px`` (x, y)."""
    n = rng.standard_normal(shape)
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.fftfreq(shape[1])[None, :]
    # A Gaussian blur is a Gaussian in frequency; filtering in the Fourier domain is circular, so the
    # result tiles seamlessly.
    transfer = np.exp(-2.0 * math.pi**2 * ((fx * sigma_px[0]) ** 2 + (fy * sigma_px[1]) ** 2))
    n = np.fft.ifft2(np.fft.fft2(n) * transfer).real
    return ((n - n.mean()) / max(float(n.std()), 1e-9)).astype(np.float32)


def ground_texture(rng: np.random.Generator, size_px: int, rgb: tuple[float, float, float]) -> np.ndarray:
    """A tileable ground texture ``(size, size, 3)`` uint8 RGB: soil and dry grass patches with grain
    and pebbles (fine structure, so the camera finds corners on the ground as on a real field)."""
    s = (size_px, size_px)
    base = np.asarray(rgb, dtype=np.float32)
    soil = base * np.array([1.0, 0.9, 0.8], dtype=np.float32)
    dry = base * np.array([0.95, 1.15, 0.7], dtype=np.float32)
    patches = 1.0 / (1.0 + np.exp(-2.0 * _tileable_noise(rng, s, (size_px / 12, size_px / 12))))
    img = soil * (1.0 - patches[..., None]) + dry * patches[..., None]
    shade = 1.0 + 0.12 * _tileable_noise(rng, s, (size_px / 40, size_px / 40))
    grain = 1.0 + 0.10 * _tileable_noise(rng, s, (1.0, 1.0))
    img = img * (shade * grain)[..., None]
    pebbles = rng.uniform(0.0, 1.0, s) > 0.998
    pebbles = cv2.dilate(pebbles.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    tone = rng.uniform(0.55, 1.35, s).astype(np.float32)
    img[pebbles] = img[pebbles] * tone[pebbles, None]
    return np.clip(img * 255.0, 0.0, 255.0).astype(np.uint8)


def detail_texture(rng: np.random.Generator, tag: Tag, size_px: int = 128) -> np.ndarray:
    """A tileable greyscale detail texture (values about 0.6-1.0, multiplied by a body's colour)."""
    s = (size_px, size_px)
    if tag is Tag.TREE:  # bark: vertical furrows
        g = 0.82 + 0.12 * _tileable_noise(rng, s, (1.0, 12.0)) + 0.05 * _tileable_noise(rng, s, (1.5, 1.5))
    elif tag is Tag.ROCK:  # mottled stone
        g = 0.85 + 0.08 * _tileable_noise(rng, s, (8.0, 8.0)) + 0.05 * _tileable_noise(rng, s, (1.0, 1.0))
    elif tag is Tag.GRASS:  # along a blade: darker at the base (v = 0), lighter at the tip
        v = np.linspace(0.55, 1.0, size_px, dtype=np.float32)[:, None]
        g = np.broadcast_to(v, s) + 0.04 * _tileable_noise(rng, s, (1.0, 6.0))
    else:  # foliage: leaf-sized blotches
        g = 0.8 + 0.13 * _tileable_noise(rng, s, (2.5, 2.5)) + 0.05 * _tileable_noise(rng, s, (1.0, 1.0))
    grey = np.clip(np.asarray(g) * 255.0, 0.0, 255.0).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)


def _load_texture(client: BulletClient, rgb: np.ndarray, folder: Path, name: str) -> int:
    path = folder / f"{name}.png"
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return int(client.loadTexture(str(path)))


# -- PyBullet bodies ------------------------------------------------------------------------------
@dataclass(frozen=True)
class VisualMesh:
    """What the camera draws, triangle by triangle: the same arrays the PyBullet meshes are made of.

    The ray-cast camera (:mod:`harness.sensor_models.camera`, ``renderer="embree"``) shades from
    these, so both renderers draw one geometry with one set of colours, textures and tags.

    Attributes:
        triangles: ``(M, 3, 3)`` float32 vertices [m] (object surfaces but GRASS volumes, then blades).
        normals: ``(M, 3)`` float32 unit face normals (each vertex's normal in the PyBullet mesh).
        uv: ``(M, 3, 2)`` float32 texture coordinates of the vertices (the texture repeats).
        rgb: ``(M, 3)`` float32 colour of each triangle's colour group, in [0, 1].
        tag: ``(M,)`` int8 :class:`Tag` of each triangle.
        textures: Tag value -> ``(n, n, 3)`` uint8 detail texture (multiplied by ``rgb``).
        object_index: ``(M,)`` int32 index of each triangle's object in ``World.objects``.
    """

    triangles: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    rgb: np.ndarray
    tag: np.ndarray
    textures: dict[int, np.ndarray]
    object_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))

    def __len__(self) -> int:
        return int(self.tag.shape[0])


def _empty_visual() -> VisualMesh:
    return VisualMesh(np.zeros((0, 3, 3), np.float32), np.zeros((0, 3), np.float32),
                      np.zeros((0, 3, 2), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.int8), {})


@dataclass
class BuiltWorld:
    """A world's bodies in one PyBullet client.

    Attributes:
        client: The client the bodies live in.
        world: The world that was built.
        mesh: Its tessellation (the LiDAR builds its scene over ``mesh.surfaces``).
        ground_body: Body id of the ground plane (collision only; z = 0).
        ground_texture: ``(n, n, 3)`` uint8 RGB tileable texture of the ground, drawn by the camera.
        ground_tile_m: Side of one ground texture tile on the ground [m].
        tag_of_body: Body id -> tag of every body (the camera's segmentation buffer holds body ids);
            the robot appears once registered.
        object_of_body: Collision body id -> index of its object in ``world.objects``.
        visual_bodies: Ids of the visual-only mesh bodies.
        visual_boxes: ``(len(visual_bodies), 2, 3)`` world-frame bounding box (min, max corner) of each.
        visual_rgba: The colour each was given.
        visual_culled: Whether each is transparent now (left out of the frame being drawn).
        visual: The drawn triangles with their colours, textures and tags (the ray-cast camera's scene).
    """

    client: BulletClient
    world: World
    mesh: WorldMesh
    ground_body: int
    ground_texture: np.ndarray
    ground_tile_m: float
    tag_of_body: dict[int, Tag] = field(default_factory=dict)
    object_of_body: dict[int, int] = field(default_factory=dict)
    visual_bodies: tuple[int, ...] = ()
    visual_boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    visual_rgba: tuple[tuple[float, float, float, float], ...] = ()
    visual_culled: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    visual: VisualMesh = field(default_factory=_empty_visual)

    def __post_init__(self) -> None:
        if len(self.visual_culled) != len(self.visual_bodies):
            self.visual_culled = np.zeros(len(self.visual_bodies), dtype=bool)

    def register_robot(self, body_id: int) -> None:
        """Label ``body_id`` as Tag.ROBOT in the segmentation."""
        self.tag_of_body[int(body_id)] = Tag.ROBOT

    def segmentation_lut(self) -> np.ndarray:
        """A lookup ``lut[body_id + 1] -> tag`` (int8; ``lut[0] = -1`` for the sky, -1 for unknown ids)."""
        top = max(self.tag_of_body, default=0)
        lut = np.full(top + 2, -1, dtype=np.int8)
        for body, tag in self.tag_of_body.items():
            lut[body + 1] = int(tag)
        return lut


def _colour_groups(rgb: np.ndarray, k_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Cluster colours ``(n, 3)`` into at most ``k_max`` groups; returns (labels (n,), centres (k, 3)).

    Deterministic: exact colours when there are few, else Lloyd iterations from farthest-point seeds.
    """
    uniq, inverse = np.unique(np.round(rgb, 4), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    if len(uniq) <= k_max:
        return inverse, uniq
    centres = [uniq.mean(axis=0)]
    for _ in range(k_max - 1):
        d = np.min(np.linalg.norm(uniq[:, None] - np.array(centres)[None], axis=2), axis=1)
        centres.append(uniq[int(np.argmax(d))])
    c = np.array(centres)
    for _ in range(10):
        lab = np.argmin(np.linalg.norm(uniq[:, None] - c[None], axis=2), axis=1)
        c = np.array([uniq[lab == j].mean(axis=0) if np.any(lab == j) else c[j] for j in range(len(c))])
    lab = np.argmin(np.linalg.norm(uniq[:, None] - c[None], axis=2), axis=1)
    return lab[inverse], c


def _surface_uv(tris: np.ndarray, normals: np.ndarray, tile_m: float) -> np.ndarray:
    """World-space texture coordinates ``(N, 3, 2)``: each triangle projected on the axis plane most
    facing it (the texture wraps, so the scale is the same on every object)."""
    axis = np.argmax(np.abs(normals), axis=1)
    uv = np.empty((*tris.shape[:2], 2), dtype=np.float64)
    planes = {0: (1, 2), 1: (0, 2), 2: (0, 1)}
    for a, (i, j) in planes.items():
        m = axis == a
        uv[m, :, 0] = tris[m, :, i] / tile_m
        uv[m, :, 1] = tris[m, :, j] / tile_m
    return uv


def _blade_uv(n_tris: int) -> np.ndarray:
    uv = np.empty((n_tris, 3, 2))
    uv[:, 0] = (0.0, 0.0)
    uv[:, 1] = (1.0, 0.0)
    uv[:, 2] = (0.5, 1.0)
    front = n_tris // 2
    uv[front:] = uv[front:][:, [0, 2, 1]]  # the reversed copies keep each vertex's coordinates
    return uv


def _chunks(n: int, size: int) -> Iterator[slice]:
    for start in range(0, n, size):
        yield slice(start, min(n, start + size))


def _tiles(tris: np.ndarray, tile_m: float) -> Iterator[np.ndarray]:
    """Indices of ``tris`` grouped by the ground tile of their centroid, tile by tile (row-major)."""
    cell = np.floor(tris.mean(axis=1)[:, :2] / tile_m).astype(np.int64)
    _, keys = np.unique(cell, axis=0, return_inverse=True)
    keys = keys.reshape(-1)
    order = np.argsort(keys, kind="stable")
    bounds = np.flatnonzero(np.diff(keys[order])) + 1
    yield from np.split(order, bounds)


def _mesh_bodies(client: BulletClient, tris: np.ndarray, normals: np.ndarray, uv: np.ndarray,
                 rgba: tuple[float, float, float, float], texture: int, max_vertices: int,
                 tile_m: float) -> list[tuple[int, np.ndarray]]:
    """One body per ground tile (or more, at most ``max_vertices`` each): ``(body id, (2, 3) box)``."""
    bodies = []
    for tile in _tiles(tris, tile_m):
        for chunk in _chunks(len(tile), max(1, max_vertices // 3)):
            part = tile[chunk]
            t = tris[part]
            n = len(t)
            vertices = t.reshape(-1, 3).astype(np.float64).tolist()
            vnormals = np.repeat(normals[part], 3, axis=0).tolist()
            visual = client.createVisualShape(
                pybullet.GEOM_MESH, vertices=vertices, indices=list(range(3 * n)),
                uvs=uv[part].reshape(-1, 2).tolist(), normals=vnormals, rgbaColor=list(rgba),
            )
            body = client.createMultiBody(baseMass=0.0, baseVisualShapeIndex=visual,
                                          useMaximalCoordinates=True)
            client.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=list(rgba))
            flat = t.reshape(-1, 3)
            bodies.append((int(body), np.stack([flat.min(axis=0), flat.max(axis=0)]).astype(np.float64)))
    return bodies


def _collision_body(client: BulletClient, obj: WorldObject, hidden_visual: int) -> int:
    if obj.shape == "box":
        shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=list(obj.size))
    elif obj.shape == "cylinder":
        shape = client.createCollisionShape(pybullet.GEOM_CYLINDER, radius=obj.size[0], height=obj.size[1])
    else:
        shape = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=obj.size[0])
    quat = (0.0, 0.0, math.sin(obj.yaw / 2.0), math.cos(obj.yaw / 2.0))
    body = int(client.createMultiBody(0.0, shape, hidden_visual, list(obj.position), quat,
                                      useMaximalCoordinates=True))
    client.changeVisualShape(body, -1, rgbaColor=[0.0, 0.0, 0.0, 0.0])  # TinyRenderer skips it
    return body


def build_world(
    client: BulletClient, world: World, config: BuildConfig = BuildConfig(), mesh: WorldMesh | None = None
) -> BuiltWorld:
    """Create the ground and a body for every object of ``world`` in ``client``.

    Args:
        client: The PyBullet client to build in (never the global connection).
        world: The world.
        config: Tessellation and drawing settings.
        mesh: Its tessellation, if already made (``None``: :func:`tessellate`).

    Returns:
        The bodies, the tessellation and the body -> tag map.
    """
    mesh = tessellate(world, config) if mesh is None else mesh
    rng = np.random.default_rng([world.seed, 0x7E87])
    tags: dict[int, Tag] = {}
    objects: dict[int, int] = {}
    visual_bodies: list[int] = []
    visual_boxes: list[np.ndarray] = []
    visual_rgba: list[tuple[float, float, float, float]] = []
    with tempfile.TemporaryDirectory(prefix="graspe-tex-") as tmp:
        folder = Path(tmp)
        # Ground: an infinite collision plane. The camera draws its texture analytically (ray-plane
        # intersection with a mip-mapped lookup, harness.sensor_models.camera): TinyRenderer spends about
        # 10 ms filling a ground quad, the analytic ground about 2 ms and without aliasing. Its visual
        # is a 1 mm box below the plane (a body without a visual would be drawn as its collision shape).
        ground_rgb = DEFAULT_RGBA[Tag.GROUND][:3]
        texture = ground_texture(rng, config.ground_texture_px, ground_rgb)
        below = client.createVisualShape(pybullet.GEOM_BOX, halfExtents=[0.0005] * 3,
                                         visualFramePosition=[0.0, 0.0, -1.0])
        plane = client.createCollisionShape(pybullet.GEOM_PLANE)
        ground = int(client.createMultiBody(0.0, plane, below, useMaximalCoordinates=True))
        client.changeVisualShape(ground, -1, rgbaColor=[0.0, 0.0, 0.0, 0.0])
        client.changeDynamics(ground, -1, lateralFriction=config.ground_friction)
        tags[ground] = Tag.GROUND

        images = {tag: detail_texture(rng, tag)
                  for tag in (Tag.TREE, Tag.BUSH, Tag.ROCK, Tag.PLANT, Tag.GRASS, Tag.LEAVES)}
        textures = {tag: _load_texture(client, rgb, folder, tag.name.lower()) for tag, rgb in images.items()}
        drawn_parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Tag, np.ndarray]] = []
        colours = np.array([o.rgba[:3] for o in world.objects], dtype=np.float64).reshape(-1, 3)
        normals = mesh.surfaces.normals()
        uv = _surface_uv(mesh.surfaces.triangles.astype(np.float64), normals, config.detail_texture_tile_m)
        drawn = [(mesh.surfaces, normals, uv)]
        if len(mesh.blades):
            drawn.append((mesh.blades, mesh.blades.normals(), _blade_uv(len(mesh.blades))))
        for tset, tnormals, tuv in drawn:
            for tag in (Tag.TREE, Tag.BUSH, Tag.ROCK, Tag.PLANT, Tag.GRASS, Tag.LEAVES):
                sel = tset.tag == int(tag)
                if tset is mesh.surfaces and tag is Tag.GRASS:
                    continue  # a grass volume is drawn as its blades
                if not np.any(sel):
                    continue
                obj_idx = tset.object_index[sel]
                labels, centres = _colour_groups(colours[obj_idx], config.max_colour_groups)
                for g, centre in enumerate(centres):
                    part = np.flatnonzero(sel)[labels == g]
                    if part.size == 0:
                        continue
                    members = np.unique(tset.object_index[part])
                    alpha = float(np.mean([world.objects[i].rgba[3] for i in members]))
                    rgba = (float(centre[0]), float(centre[1]), float(centre[2]), alpha)
                    drawn_parts.append((tset.triangles[part], tnormals[part], tuv[part],
                                        np.broadcast_to(np.asarray(rgba[:3]), (len(part), 3)), tag,
                                        tset.object_index[part]))
                    for body, box in _mesh_bodies(client, tset.triangles[part], tnormals[part], tuv[part],
                                                  rgba, textures[tag], config.max_mesh_vertices,
                                                  config.mesh_tile_m):
                        tags[body] = tag
                        visual_bodies.append(body)
                        visual_boxes.append(box)
                        visual_rgba.append(rgba)

        hidden = client.createVisualShape(pybullet.GEOM_BOX, halfExtents=[0.0005] * 3, rgbaColor=[0, 0, 0, 1])
        for i, obj in enumerate(world.objects):
            if obj.tag in NON_PLIABLE:
                body = _collision_body(client, obj, hidden)
                tags[body] = obj.tag
                objects[body] = i
    if drawn_parts:
        visual = VisualMesh(
            np.concatenate([p[0] for p in drawn_parts]).astype(np.float32),
            np.concatenate([p[1] for p in drawn_parts]).astype(np.float32),
            np.concatenate([p[2] for p in drawn_parts]).astype(np.float32),
            np.concatenate([p[3] for p in drawn_parts]).astype(np.float32),
            np.concatenate([np.full(len(p[0]), int(p[4]), np.int8) for p in drawn_parts]),
            {int(tag): rgb for tag, rgb in images.items()},
            np.concatenate([p[5] for p in drawn_parts]).astype(np.int32),
        )
    else:
        visual = replace(_empty_visual(), textures={int(tag): rgb for tag, rgb in images.items()})
    for a in (visual.triangles, visual.normals, visual.uv, visual.rgb, visual.tag, visual.object_index,
              *visual.textures.values()):
        a.setflags(write=False)
    return BuiltWorld(client, world, mesh, ground, texture, config.ground_texture_tile_m, tags, objects,
                      tuple(visual_bodies),
                      np.array(visual_boxes, dtype=np.float64).reshape(-1, 2, 3),
                      tuple(visual_rgba), visual=visual)
