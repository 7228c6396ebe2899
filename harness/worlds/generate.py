"""Procedural outdoor worlds: :func:`generate_world` turns a :class:`WorldConfig` into a :class:`World`.

What each class looks like (sizes in metres; the camera model tells the classes apart by colour and
shape, the labeller by tag):

- **tree** (TREE, non-pliable): a brown trunk cylinder, radius in ``tree_trunk_radius_m`` (0.1-0.3),
  reaching up into a dark green canopy sphere (radius 0.9-1.8) whose lower side is above 2.5 m, so
  only the trunk matters to the body;
- **rock** (ROCK, non-pliable): grey, a partly buried sphere or a low yawed box;
- **bush** (BUSH, non-pliable): a dark green, dense, round sphere resting on the ground;
- **pliable plant** (PLANT): a light yellow-green, tall (0.9-1.6) and thin (0.05-0.12) stem clump
  cylinder;
- **tall grass** (GRASS, pliable): one box volume per patch; the sensor models render blades and
  scatter LiDAR returns inside it;
- **hanging leaves** (LEAVES, pliable): a thin, wide curtain box whose lower edge hangs at camera and
  LiDAR height (0.35-0.9), under a tree canopy or free.

Placement, in this order: the explicit ``features``, the ``bands``, scattered trees, bushes and rocks
(each avoiding the other non-pliable objects, the band areas of plants and grass, and the keep-out
discs), scattered plants (avoiding non-pliable objects), grass patches, hanging leaves. Nothing but
tree canopies (above 2.5 m) enters a keep-out disc: scattered and band items that would are dropped
(or resampled), and an explicit feature or a grass band that would is a configuration error.

Every stage draws from its own child of ``np.random.default_rng(config.seed)``, so the same seed
gives the same world and, e.g., a change of the rock density leaves the trees where they were.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from harness.errors import WorldConfigError
from harness.worlds.config import Band, Range, WorldConfig
from harness.worlds.objects import CANOPY_RGBA, DEFAULT_RGBA, NON_PLIABLE, Tag, WorldObject
from harness.worlds.world import World

CANOPY_MIN_BOTTOM_M = 2.5
"""Lowest point of any tree canopy [m]: far above the body (~0.7 m) and the sensors."""

_STAGES = ("bands", "trees", "bushes", "rocks", "plants", "grass", "leaves")
_TRIES = 40  # rejection-sampling attempts per scattered object
_GAP_M = 0.05  # clearance kept between scattered non-pliable objects [m]


def _uniform(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1]))


def _jitter_rgba(rgba: Sequence[float], rng: np.random.Generator,
                 amount: float = 0.04) -> tuple[float, float, float, float]:
    rgb = np.clip(np.asarray(rgba[:3]) + rng.uniform(-amount, amount, 3), 0.0, 1.0)
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), float(rgba[3]))


def _colour(tag: Tag, rng: np.random.Generator) -> tuple[float, float, float, float]:
    return _jitter_rgba(DEFAULT_RGBA[tag], rng)


def _rect_disc_overlap(centre: tuple[float, float], half: tuple[float, float], yaw: float,
                       point: tuple[float, float], radius: float) -> bool:
    """Whether the disc (point, radius) overlaps the rectangle (centre, half extents, yaw)."""
    dx, dy = point[0] - centre[0], point[1] - centre[1]
    c, s = math.cos(yaw), math.sin(yaw)
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    qx, qy = min(max(lx, -half[0]), half[0]), min(max(ly, -half[1]), half[1])
    return (lx - qx) ** 2 + (ly - qy) ** 2 < radius**2


def ground_radius_m(obj: WorldObject) -> float:
    """Radius of a disc about ``obj``'s (x, y) that holds its top-down outline [m]."""
    if obj.shape == "box":
        return math.hypot(obj.size[0], obj.size[1])
    return obj.size[0]


def bottom_z_m(obj: WorldObject) -> float:
    """Height of the lowest point of ``obj`` [m]."""
    z = obj.position[2]
    if obj.shape == "box":
        return z - obj.size[2]
    if obj.shape == "cylinder":
        return z - obj.size[1] / 2.0
    return z - obj.size[0]


class _Placer:
    """Book-keeping of what scattered objects must avoid."""

    def __init__(self, config: WorldConfig) -> None:
        self.config = config
        self.keep_out = np.asarray(config.keep_out, dtype=float).reshape(-1, 2)
        self.occupied: list[tuple[float, float, float]] = []  # non-pliable discs (x, y, r)
        self.reserved: list[tuple[tuple[float, float], tuple[float, float], float]] = []  # band rects
        self._occ_cache: np.ndarray | None = None

    def in_keep_out_disc(self, x: float, y: float, r: float) -> bool:
        if self.keep_out.size == 0 or self.config.keep_out_radius_m <= 0.0:
            return False
        d2 = np.sum((self.keep_out - (x, y)) ** 2, axis=1)
        return bool(np.any(d2 < (self.config.keep_out_radius_m + r) ** 2))

    def in_keep_out(self, obj: WorldObject) -> bool:
        """Whether ``obj`` (other than a canopy high above) enters a keep-out disc."""
        if bottom_z_m(obj) >= CANOPY_MIN_BOTTOM_M:
            return False
        x, y = obj.position[0], obj.position[1]
        if obj.shape == "box":
            half = (obj.size[0], obj.size[1])
            radius = self.config.keep_out_radius_m
            return any(_rect_disc_overlap((x, y), half, obj.yaw, (float(p[0]), float(p[1])), radius)
                       for p in self.keep_out)
        return self.in_keep_out_disc(x, y, obj.size[0])

    def occupy(self, x: float, y: float, r: float) -> None:
        self.occupied.append((x, y, r))
        self._occ_cache = None

    def hits_occupied(self, x: float, y: float, r: float, gap: float = _GAP_M) -> bool:
        if not self.occupied:
            return False
        if self._occ_cache is None:
            self._occ_cache = np.asarray(self.occupied, dtype=float)
        occ = self._occ_cache
        d2 = (occ[:, 0] - x) ** 2 + (occ[:, 1] - y) ** 2
        return bool(np.any(d2 < (occ[:, 2] + r + gap) ** 2))

    def hits_reserved(self, x: float, y: float, r: float) -> bool:
        return any(_rect_disc_overlap(c, h, yaw, (x, y), r) for c, h, yaw in self.reserved)

    def sample_xy(self, rng: np.random.Generator, r: float, avoid_reserved: bool = True,
                  avoid_occupied: bool = True) -> tuple[float, float] | None:
        """A uniform free place for a disc of radius ``r`` inside the bounds, or ``None``."""
        x0, x1, y0, y1 = self.config.bounds
        if x1 - x0 <= 2 * r or y1 - y0 <= 2 * r:
            return None
        for _ in range(_TRIES):
            x, y = float(rng.uniform(x0 + r, x1 - r)), float(rng.uniform(y0 + r, y1 - r))
            if self.in_keep_out_disc(x, y, r):
                continue
            if avoid_occupied and self.hits_occupied(x, y, r):
                continue
            if avoid_reserved and self.hits_reserved(x, y, r):
                continue
            return x, y
        return None


# ----------------------------------------------------------------------------------------- makers


def make_tree(x: float, y: float, trunk_radius_m: float, rng: np.random.Generator) -> list[WorldObject]:
    """A tree at (x, y): trunk cylinder from the ground into a canopy sphere above 2.5 m (both TREE)."""
    canopy_r = float(rng.uniform(0.9, 1.8))
    canopy_z = CANOPY_MIN_BOTTOM_M + canopy_r + float(rng.uniform(0.2, 1.2))
    trunk = WorldObject(Tag.TREE, "cylinder", (x, y, canopy_z / 2.0), (trunk_radius_m, canopy_z, 0.0),
                        rgba=_colour(Tag.TREE, rng))
    canopy = WorldObject(Tag.TREE, "sphere", (x, y, canopy_z), (canopy_r, 0.0, 0.0),
                         rgba=_jitter_rgba(CANOPY_RGBA, rng))
    return [trunk, canopy]


def make_bush(x: float, y: float, radius_m: float, rng: np.random.Generator) -> WorldObject:
    """A non-pliable bush: a dark green sphere resting on (slightly sunk into) the ground."""
    return WorldObject(Tag.BUSH, "sphere", (x, y, 0.8 * radius_m), (radius_m, 0.0, 0.0),
                       rgba=_colour(Tag.BUSH, rng))


def make_rock(x: float, y: float, radius_m: float, rng: np.random.Generator) -> WorldObject:
    """A rock: a partly buried grey sphere (60 %) or a low yawed box (40 %)."""
    if rng.random() < 0.6:
        return WorldObject(Tag.ROCK, "sphere", (x, y, radius_m * float(rng.uniform(-0.4, 0.2))),
                           (radius_m, 0.0, 0.0), rgba=_colour(Tag.ROCK, rng))
    hy = radius_m * float(rng.uniform(0.5, 1.0))
    hz = radius_m * float(rng.uniform(0.4, 0.8))
    # half extents (radius_m, hy) keep the outline within a disc of radius_m * sqrt(2)
    return WorldObject(Tag.ROCK, "box", (x, y, hz * float(rng.uniform(0.5, 1.0))),
                       (radius_m / math.sqrt(2.0), hy / math.sqrt(2.0), hz),
                       yaw=float(rng.uniform(-math.pi, math.pi)), rgba=_colour(Tag.ROCK, rng))


def make_plant(x: float, y: float, height_m: float, radius_m: float, rng: np.random.Generator) -> WorldObject:
    """A pliable plant: a tall, thin, light yellow-green cylinder."""
    return WorldObject(Tag.PLANT, "cylinder", (x, y, height_m / 2.0), (radius_m, height_m, 0.0),
                       rgba=_colour(Tag.PLANT, rng))


def make_grass(x: float, y: float, half_x: float, half_y: float, height_m: float, yaw: float,
               rng: np.random.Generator) -> WorldObject:
    """A tall-grass patch: one GRASS box volume from the ground to ``height_m``."""
    return WorldObject(Tag.GRASS, "box", (x, y, height_m / 2.0), (half_x, half_y, height_m / 2.0), yaw=yaw,
                       rgba=_colour(Tag.GRASS, rng))


def make_leaves(x: float, y: float, lower_edge_m: float, length_m: float, yaw: float,
                rng: np.random.Generator) -> WorldObject:
    """A hanging-leaf curtain: a wide (0.6-1.2 m), thin (0.08-0.24 m) box from ``lower_edge_m`` up."""
    half = (float(rng.uniform(0.3, 0.6)), float(rng.uniform(0.04, 0.12)), length_m / 2.0)
    return WorldObject(Tag.LEAVES, "box", (x, y, lower_edge_m + length_m / 2.0), half, yaw=yaw,
                       rgba=_colour(Tag.LEAVES, rng))


# ------------------------------------------------------------------------------------------ bands


def _band_objects(band: Band, index: int, config: WorldConfig, rng: np.random.Generator,
                  placer: _Placer) -> list[WorldObject]:
    length = band.length_m
    heading = band.heading_rad
    ux, uy = math.cos(heading), math.sin(heading)
    nx, ny = -uy, ux
    sx, sy = band.start
    half_w = band.width_m / 2.0

    def at(s: float, t: float) -> tuple[float, float]:
        return sx + s * ux + t * nx, sy + s * uy + t * ny

    def jit() -> float:
        return float(rng.uniform(-band.jitter_m, band.jitter_m)) if band.jitter_m > 0.0 else 0.0

    centre = at(length / 2.0, 0.0)
    out: list[WorldObject] = []
    if band.kind == "grass":
        grass = make_grass(centre[0], centre[1], length / 2.0, half_w,
                           _uniform(rng, band.height_m or config.grass_height_m), heading, rng)
        if placer.in_keep_out(grass):
            raise WorldConfigError("WorldConfig", f"bands[{index}]", band,
                                   "the grass band enters a keep-out zone")
        placer.reserved.append((centre, (length / 2.0, half_w), heading))
        return [grass]
    if band.kind == "plants":
        n_along = max(1, round(length / band.spacing_m))
        n_across = max(1, round(band.width_m / band.spacing_m))
        for i in range(n_along):
            for j in range(n_across):
                s_along = (i + 0.5) * length / n_along + jit()
                t_across = -half_w + (j + 0.5) * band.width_m / n_across + jit()
                x, y = at(s_along, t_across)
                r = _uniform(rng, band.radius_m or config.plant_radius_m)
                h = _uniform(rng, band.height_m or config.plant_height_m)
                if placer.in_keep_out_disc(x, y, r) or placer.hits_occupied(x, y, r, gap=0.0):
                    continue
                out.append(make_plant(x, y, h, r, rng))
        placer.reserved.append((centre, (length / 2.0, half_w), heading))
        return out
    n_items = math.floor(length / band.spacing_m + 1e-9) + 1
    for i in range(n_items):
        offset = float(rng.uniform(-half_w, half_w)) if half_w > 0.0 else 0.0
        x, y = at(i * band.spacing_m + jit(), offset + jit())
        if band.kind == "trees":
            r = _uniform(rng, band.radius_m or config.tree_trunk_radius_m)
            if not placer.in_keep_out_disc(x, y, r):
                out.extend(make_tree(x, y, r, rng))
                placer.occupy(x, y, r)
        elif band.kind == "bushes":
            r = _uniform(rng, band.radius_m or config.bush_radius_m)
            if not placer.in_keep_out_disc(x, y, r):
                out.append(make_bush(x, y, r, rng))
                placer.occupy(x, y, r)
        elif band.kind == "rocks":
            r = _uniform(rng, band.radius_m or config.rock_radius_m)
            if not placer.in_keep_out_disc(x, y, r):
                out.append(make_rock(x, y, r, rng))
                placer.occupy(x, y, r)
        else:  # leaves
            leaves = make_leaves(x, y, _uniform(rng, band.lower_edge_m or config.leaves_lower_edge_m),
                                 _uniform(rng, band.height_m or config.leaves_length_m), heading, rng)
            if not placer.in_keep_out(leaves):
                out.append(leaves)
    return out


# -------------------------------------------------------------------------------------- the world


def generate_world(config: WorldConfig) -> World:
    """Generate the world described by ``config`` (same config and seed: the identical world).

    Args:
        config: Densities, sizes, hand-placed features and bands, light, keep-out zones.

    Returns:
        The :class:`World`; its ``bounds``, ``lighting`` and ``seed`` are those of ``config``.

    Raises:
        WorldConfigError: An explicit feature or a grass band enters a keep-out disc.
    """
    streams = dict(zip(_STAGES, np.random.default_rng(config.seed).spawn(len(_STAGES)), strict=True))
    placer = _Placer(config)
    objects: list[WorldObject] = []

    for i, obj in enumerate(config.features):
        if placer.in_keep_out(obj):
            raise WorldConfigError("WorldConfig", f"features[{i}]", obj, "enters a keep-out zone")
        objects.append(obj)
        if obj.tag in NON_PLIABLE and bottom_z_m(obj) < CANOPY_MIN_BOTTOM_M:
            placer.occupy(obj.position[0], obj.position[1], ground_radius_m(obj))

    for i, band in enumerate(config.bands):
        objects.extend(_band_objects(band, i, config, streams["bands"], placer))

    area_100 = config.area_m2 / 100.0
    rng = streams["trees"]
    for _ in range(int(rng.poisson(config.tree_density * area_100))):
        r = _uniform(rng, config.tree_trunk_radius_m)
        xy = placer.sample_xy(rng, r)
        if xy is not None:
            objects.extend(make_tree(xy[0], xy[1], r, rng))
            placer.occupy(xy[0], xy[1], r)
    rng = streams["bushes"]
    for _ in range(int(rng.poisson(config.bush_density * area_100))):
        r = _uniform(rng, config.bush_radius_m)
        xy = placer.sample_xy(rng, r)
        if xy is not None:
            objects.append(make_bush(xy[0], xy[1], r, rng))
            placer.occupy(xy[0], xy[1], r)
    rng = streams["rocks"]
    for _ in range(int(rng.poisson(config.rock_density * area_100))):
        r = _uniform(rng, config.rock_radius_m)
        xy = placer.sample_xy(rng, r)
        if xy is not None:
            objects.append(make_rock(xy[0], xy[1], r, rng))
            placer.occupy(xy[0], xy[1], r)

    rng = streams["plants"]
    for _ in range(int(rng.poisson(config.plant_density * area_100))):
        r = _uniform(rng, config.plant_radius_m)
        xy = placer.sample_xy(rng, r, avoid_reserved=False)
        if xy is not None:
            objects.append(make_plant(xy[0], xy[1], _uniform(rng, config.plant_height_m), r, rng))

    rng = streams["grass"]
    x0, x1, y0, y1 = config.bounds
    for _ in range(config.grass_patches):
        for _try in range(_TRIES):
            hx = _uniform(rng, config.grass_patch_size_m) / 2.0
            hy = _uniform(rng, config.grass_patch_size_m) / 2.0
            inset = min(hx, hy)
            if x1 - x0 <= 2 * inset or y1 - y0 <= 2 * inset:
                break
            gx = float(rng.uniform(x0 + inset, x1 - inset))
            gy = float(rng.uniform(y0 + inset, y1 - inset))
            height = _uniform(rng, config.grass_height_m)
            grass = make_grass(gx, gy, hx, hy, height, float(rng.uniform(-math.pi, math.pi)), rng)
            if not placer.in_keep_out(grass):
                objects.append(grass)
                break

    rng = streams["leaves"]
    trunks = [o for o in objects if o.tag is Tag.TREE and o.shape == "cylinder"]
    canopies = {(o.position[0], o.position[1]): o.size[0] for o in objects
                if o.tag is Tag.TREE and o.shape == "sphere"}
    for _ in range(config.hanging_leaves):
        for _try in range(_TRIES):
            lower = _uniform(rng, config.leaves_lower_edge_m)
            length = _uniform(rng, config.leaves_length_m)
            yaw = float(rng.uniform(-math.pi, math.pi))
            if trunks and rng.random() < config.leaves_on_trees:
                trunk = trunks[int(rng.integers(len(trunks)))]
                tx, ty = trunk.position[0], trunk.position[1]
                reach = max(canopies.get((tx, ty), 1.0) * 0.7, trunk.size[0] + 0.8)
                dist = float(rng.uniform(trunk.size[0] + 0.7, reach))
                angle = float(rng.uniform(-math.pi, math.pi))
                x, y = tx + dist * math.cos(angle), ty + dist * math.sin(angle)
                yaw = angle + math.pi / 2.0  # the curtain faces the trunk
                canopy_bottom = trunk.size[1] - canopies.get((tx, ty), 1.0)
                length = max(length, canopy_bottom - lower)  # it hangs from the canopy
            else:
                xy = placer.sample_xy(rng, 0.6, avoid_reserved=False, avoid_occupied=False)
                if xy is None:
                    continue
                x, y = xy
            if not (x0 <= x <= x1 and y0 <= y <= y1):
                continue
            leaves = make_leaves(x, y, lower, length, yaw, rng)
            if not placer.in_keep_out(leaves):
                objects.append(leaves)
                break

    return World(objects=tuple(objects), lighting=config.lighting, bounds=config.bounds, seed=config.seed)
