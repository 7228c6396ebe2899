"""Synthetic sensor data for tests and benchmarks of the prediction model (no simulator needed).

An analytic ray caster gives a VLP-16-like organised scan of a scene made of the ground plane,
axis-aligned boxes, vertical cylinders (trunks) and tall-grass volumes whose returns scatter
(an exponential free path inside the volume); a procedural image generator gives textured RGB
frames with a brightness factor, blur and occlusion. The default geometry is that of the paper's
robot: a camera at the front of a Spot-like body and a VLP-16 on its back.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import ParamSpec

import cv2
import numpy as np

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

_P = ParamSpec("_P")

__all__ = [
    "DEFAULT_CAMERA_INTRINSICS",
    "DEFAULT_CAMERA_MOUNT",
    "DEFAULT_LIDAR_MOUNT",
    "SYNTHETIC_LIDAR_TAGS",
    "Box",
    "Cylinder",
    "GrassVolume",
    "synthetic_image",
    "synthetic_observation",
    "synthetic_scan",
    "synthetic_scan_with_tags",
    "synthetic_scene_image",
    "vlp16_angles",
]

DEFAULT_CAMERA_INTRINSICS = CameraIntrinsics.from_hfov(320, 240, math.radians(70.0))
"""320 x 240 pinhole camera with a 70 deg horizontal field of view (RealSense L515 RGB)."""
DEFAULT_CAMERA_MOUNT = MountPose(x=0.45, y=0.0, z=0.55, pitch=math.radians(20.0))
"""Front camera of a Spot-like body, 0.55 m above the ground, tilted 20 deg down."""
DEFAULT_LIDAR_MOUNT = MountPose(x=-0.2, y=0.0, z=0.75)
"""VLP-16 on the back of a Spot-like body, level, 0.75 m above the ground."""


def vlp16_angles(columns: int = 1800) -> tuple[np.ndarray, np.ndarray]:
    """``(elevation (16,), azimuth (columns,))`` of a VLP-16 [rad]: -15..15 deg by 2, full turn."""
    elevation = np.radians(np.arange(-15.0, 16.0, 2.0))
    azimuth = np.linspace(-math.pi, math.pi, columns, endpoint=False)
    return elevation, azimuth


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in the footprint frame: centre (x, y, z) and size (sx, sy, sz) [m]."""

    x: float
    y: float
    z: float
    sx: float
    sy: float
    sz: float


@dataclass(frozen=True)
class Cylinder:
    """Vertical cylinder standing on the ground: axis at (x, y), radius and height [m]."""

    x: float
    y: float
    radius: float
    height: float


@dataclass(frozen=True)
class GrassVolume:
    """Tall grass: an axis-aligned volume on the ground that scatters rays.

    Attributes:
        x0, x1, y0, y1: Extent in the footprint frame [m].
        height: Grass height [m].
        density_per_m: Blades hit per metre of ray inside the volume (mean free path 1 / density).
    """

    x0: float
    x1: float
    y0: float
    y1: float
    height: float = 0.9
    density_per_m: float = 3.0


def _slab(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit ray parameters of an axis-aligned box (inf where missed)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1, t2 = (lo - o) * inv, (hi - o) * inv
    tn = np.nanmax(np.minimum(t1, t2), axis=-1)
    tf = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = tf >= np.maximum(tn, 0.0)
    return np.where(hit, np.maximum(tn, 0.0), np.inf), np.where(hit, tf, np.inf)


SYNTHETIC_LIDAR_TAGS = ("ground", "rock", "trunk", "grass")
"""Classes of :func:`synthetic_scan_with_tags`' tags, by code (grass is the pliable one)."""


def synthetic_scan_with_tags(
    rng: np.random.Generator,
    *,
    boxes: tuple[Box, ...] = (),
    cylinders: tuple[Cylinder, ...] = (),
    grass: tuple[GrassVolume, ...] = (),
    mount: MountPose = DEFAULT_LIDAR_MOUNT,
    columns: int = 1800,
    max_range_m: float = 100.0,
    noise_m: float = 0.0,
    stamp_s: float = 0.0,
) -> tuple[LidarScan, np.ndarray]:
    """A VLP-16-like organised scan of a synthetic scene (ground plane z = 0 plus objects), and the
    ``(R, C)`` int8 class of each return (codes of :data:`SYNTHETIC_LIDAR_TAGS`; -1 where there is none).

    Args:
        rng: Random generator (grass scattering and range noise).
        boxes, cylinders, grass: Scene objects in the footprint frame.
        mount: LiDAR pose in the footprint frame.
        columns: Azimuth columns per revolution.
        max_range_m: Returns beyond this range are NaN [m].
        noise_m: Standard deviation of Gaussian range noise [m].
    """
    el, az = vlp16_angles(columns)
    ce, se = np.cos(el)[:, None], np.sin(el)[:, None]
    d_s = np.stack([ce * np.cos(az)[None], ce * np.sin(az)[None], se * np.ones((1, columns))], axis=-1)
    d = d_s.reshape(-1, 3) @ mount.rotation().T
    o = mount.translation()
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
    tag = np.zeros(t.shape, np.int8)
    for b in boxes:
        c, half = np.array([b.x, b.y, b.z]), np.array([b.sx, b.sy, b.sz]) / 2
        tn, _ = _slab(o, d, c - half, c + half)
        tag[tn < t] = 1
        t = np.minimum(t, tn)
    for cy in cylinders:
        ox, oy = o[0] - cy.x, o[1] - cy.y
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        bq = 2 * (ox * d[:, 0] + oy * d[:, 1])
        cq = ox * ox + oy * oy - cy.radius**2
        disc = bq * bq - 4 * a * cq
        with np.errstate(invalid="ignore", divide="ignore"):
            tc = (-bq - np.sqrt(disc)) / (2 * a)
        z = o[2] + tc * d[:, 2]
        ok = (disc >= 0) & (tc > 0) & (z >= 0) & (z <= cy.height)
        tag[ok & (tc < t)] = 2
        t = np.where(ok, np.minimum(t, tc), t)
    for g in grass:
        tn, tf = _slab(o, d, np.array([g.x0, g.y0, 0.0]), np.array([g.x1, g.y1, g.height]))
        tg = tn + rng.exponential(1.0 / g.density_per_m, size=tn.shape)
        scatter = np.isfinite(tn) & (tg < tf) & (tg < t)
        tag[scatter] = 3
        t = np.where(scatter, tg, t)
    if noise_m > 0:
        t = t + rng.normal(0.0, noise_m, size=t.shape)
    valid = (t > 0) & (t <= max_range_m)
    t = np.where(valid, t, np.nan)
    tag[~valid] = -1
    scan = LidarScan(stamp_s, t.reshape(el.size, columns).astype(np.float32), el, az, mount)
    return scan, tag.reshape(el.size, columns)


def _without_tags(scan: Callable[_P, tuple[LidarScan, np.ndarray]]) -> Callable[_P, LidarScan]:
    @functools.wraps(scan)
    def scan_only(*args: _P.args, **kwargs: _P.kwargs) -> LidarScan:
        return scan(*args, **kwargs)[0]

    scan_only.__name__ = scan_only.__qualname__ = "synthetic_scan"
    scan_only.__doc__ = "The scan of :func:`synthetic_scan_with_tags` (same arguments), without the tags."
    return scan_only


synthetic_scan = _without_tags(synthetic_scan_with_tags)


def synthetic_image(
    rng: np.random.Generator,
    intrinsics: CameraIntrinsics = DEFAULT_CAMERA_INTRINSICS,
    *,
    brightness: float = 1.0,
    blur_px: float = 0.0,
    occlusion: float = 0.0,
    shapes: int = 40,
) -> np.ndarray:
    """A textured outdoor-like RGB image: sky, ground, random shapes and fine texture.

    Args:
        rng: Random generator.
        intrinsics: Image size.
        brightness: Multiplies the intensities (low light below 1).
        blur_px: Standard deviation of a Gaussian (motion/defocus) blur [px].
        occlusion: Fraction of the image, from the top, covered by a dark, smooth leaf.
        shapes: Number of random rectangles and circles.

    Returns:
        ``(height, width, 3)`` uint8 RGB.
    """
    h, w = intrinsics.height, intrinsics.width
    img: np.ndarray = np.empty((h, w, 3), np.float32)
    horizon = int(h * 0.35)
    img[:horizon] = (170, 200, 235)
    img[horizon:] = (95, 120, 70)
    for _ in range(shapes):
        colour = tuple(float(c) for c in rng.uniform(20, 235, size=3))
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        if rng.random() < 0.5:
            x2, y2 = x + int(rng.integers(4, w // 4)), y + int(rng.integers(4, h // 4))
            cv2.rectangle(img, (x, y), (x2, y2), colour, thickness=-1)
        else:
            cv2.circle(img, (x, y), int(rng.integers(3, h // 6)), colour, thickness=-1)
    img += rng.normal(0.0, 12.0, size=(h, w, 1)).astype(np.float32)
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    if occlusion > 0:
        rows = round(h * min(occlusion, 1.0))
        img[:rows] = cv2.GaussianBlur(img[:rows], (0, 0), 12.0) * 0.25 + np.array((10, 40, 10), np.float32)
    img *= brightness
    return np.clip(img, 0, 255).astype(np.uint8)


def synthetic_scene_image(
    rng: np.random.Generator,
    boxes: Sequence[Box] = (),
    cylinders: Sequence[Cylinder] = (),
    grass: Sequence[GrassVolume] = (),
    intrinsics: CameraIntrinsics = DEFAULT_CAMERA_INTRINSICS,
    mount: MountPose = DEFAULT_CAMERA_MOUNT,
    *,
    brightness: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The scene of :func:`synthetic_scan_with_tags` as the camera sees it, with each pixel's class.

    Painted far to near: sky above the horizon, ground below, each trunk, rock (box) and grass volume
    as the convex hull of its projected corners (grass as scattered blades over its hull).

    Returns:
        ``(image (h, w, 3) uint8, tags (h, w) int8)``, the tags coded as :data:`SYNTHETIC_LIDAR_TAGS`
        (-1: sky).
    """
    h, w = intrinsics.height, intrinsics.width
    k = intrinsics
    rot, origin = mount.rotation(), mount.translation()
    uu, vv = np.meshgrid((np.arange(w) + 0.5 - k.cx) / k.fx, (np.arange(h) + 0.5 - k.cy) / k.fy)
    down = (np.stack([np.ones_like(uu), -uu, -vv], axis=-1) @ rot.T)[..., 2] < 0
    img = np.where(down[..., None], np.array((95, 120, 70), np.float32),
                   np.array((170, 200, 235), np.float32)).astype(np.float32)
    tags = np.where(down, SYNTHETIC_LIDAR_TAGS.index("ground"), -1).astype(np.int8)

    def hull(corners: np.ndarray) -> np.ndarray | None:
        c = (corners - origin) @ rot  # footprint -> camera frame
        if (c[:, 0] < 0.1).any():
            return None
        uv = np.stack([k.cx - k.fx * c[:, 1] / c[:, 0], k.cy - k.fy * c[:, 2] / c[:, 0]], axis=1)
        return cv2.convexHull(np.round(uv).astype(np.int32))

    shapes: list[tuple[float, np.ndarray, str]] = []
    for b in boxes:
        xs, ys = (b.x - b.sx / 2, b.x + b.sx / 2), (b.y - b.sy / 2, b.y + b.sy / 2)
        zs = (b.z - b.sz / 2, b.z + b.sz / 2)
        shapes.append((math.hypot(b.x, b.y), np.array(list(itertools.product(xs, ys, zs))), "rock"))
    for c in cylinders:
        d = math.hypot(c.x, c.y)
        side = np.array([-c.y, c.x]) / max(d, 1e-9) * c.radius  # across the line of sight
        trunk = [(c.x + sg * side[0], c.y + sg * side[1], z) for sg in (-1, 1) for z in (0.0, c.height)]
        shapes.append((d, np.array(trunk), "trunk"))
    for g in grass:
        blades = np.array(list(itertools.product((g.x0, g.x1), (g.y0, g.y1), (0.0, g.height))))
        shapes.append((math.hypot((g.x0 + g.x1) / 2, (g.y0 + g.y1) / 2), blades, "grass"))
    colours = {"rock": (125, 118, 112), "trunk": (85, 58, 38), "grass": (70, 150, 55)}
    for _, corners, name in sorted(shapes, key=lambda s: -s[0]):
        poly = hull(corners)
        if poly is None:
            continue
        m = np.zeros((h, w), np.uint8)
        cv2.fillConvexPoly(m, poly, 1)
        paint = m.astype(bool)
        if name == "grass":
            paint &= rng.random((h, w)) < 0.5
        img[paint] = colours[name]
        tags[paint] = SYNTHETIC_LIDAR_TAGS.index(name)
    img += rng.normal(0.0, 8.0, size=(h, w, 1)).astype(np.float32)
    img *= brightness
    return np.clip(img, 0, 255).astype(np.uint8), tags


def synthetic_observation(
    rng: np.random.Generator,
    *,
    camera: bool = True,
    lidar: bool = True,
    intrinsics: CameraIntrinsics = DEFAULT_CAMERA_INTRINSICS,
    camera_mount: MountPose = DEFAULT_CAMERA_MOUNT,
    lidar_mount: MountPose = DEFAULT_LIDAR_MOUNT,
    history_steps: int = 50,
    stamp_s: float = 0.0,
) -> Observation:
    """A realistic-sized observation: textured image, 16 x 1800 scan of trees, rocks and grass.

    The scene is random (trunks, boxes and a grass patch in front of the robot); the velocity
    history is a smooth random walk.
    """
    n_trees = int(rng.integers(3, 9))
    cylinders = tuple(
        Cylinder(float(rng.uniform(1.5, 15)), float(rng.uniform(-8, 8)), float(rng.uniform(0.1, 0.35)), 4.0)
        for _ in range(n_trees)
    )
    boxes = tuple(
        Box(
            float(rng.uniform(-10, 12)),
            float(rng.uniform(-8, 8)),
            0.3,
            float(rng.uniform(0.3, 1.2)),
            float(rng.uniform(0.3, 1.2)),
            0.6,
        )
        for _ in range(4)
    )
    gx = float(rng.uniform(2, 6))
    grass = (GrassVolume(gx, gx + 3.0, -1.5, 1.5),)
    frame = (
        CameraFrame(stamp_s, synthetic_image(rng, intrinsics), intrinsics, camera_mount) if camera else None
    )
    scan = (
        synthetic_scan(rng, boxes=boxes, cylinders=cylinders, grass=grass, mount=lidar_mount, stamp_s=stamp_s)
        if lidar
        else None
    )
    v = np.clip(np.cumsum(rng.normal(0, 0.05, history_steps)) + 0.6, 0.0, 1.5)
    wz = np.clip(np.cumsum(rng.normal(0, 0.05, history_steps)), -1.0, 1.0)
    vh = np.stack([v, wz], axis=1).astype(np.float32)
    odom = Odometry(stamp_s, Pose(), Twist(v_x=float(v[-1]), w_z=float(wz[-1])))
    return Observation(stamp_s, odom, frame, scan, vh)


def label_candidates(
    candidates: np.ndarray,
    boxes: tuple[Box, ...],
    cylinders: tuple[Cylinder, ...],
    horizon: int = 10,
    step_dt_s: float = 0.3,
    half_width_m: float = 0.25,
) -> np.ndarray:
    """Labels E_t ``(K, T)`` of candidates in a synthetic scene: 1 before the first collision, 0 from it.

    The footprint centre is followed along each candidate's arc (sampled four times a step); a
    step fails when the centre comes within ``half_width_m`` of a box's footprint or a trunk.
    Grass is pliable and never fails.
    """
    from graspe.fusion.trajectory_image import extrapolate_arc

    sub = 4
    x, y, _ = extrapolate_arc(candidates, horizon, step_dt_s, sub)
    hit = np.zeros(x.shape, bool)
    for b in boxes:
        dx = np.maximum(np.abs(x - b.x) - b.sx / 2, 0.0)
        dy = np.maximum(np.abs(y - b.y) - b.sy / 2, 0.0)
        hit |= np.hypot(dx, dy) < half_width_m
    for c in cylinders:
        hit |= np.hypot(x - c.x, y - c.y) < c.radius + half_width_m
    # step t (1..T) covers samples up to t * sub; a failure at sample s fails steps ceil(s / sub)..T
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), x.shape[1])
    first_step = np.ceil(first / sub).astype(int)  # index of the first failed step, 1-based
    steps = np.arange(1, horizon + 1)[None, :]
    return (steps < first_step[:, None]).astype(np.float32)


def synthetic_dataset(
    directory: str,
    rng: np.random.Generator,
    *,
    observations: int,
    candidates: int = 10,
    shard_size: int = 64,
    worlds: int = 8,
    horizon: int = 10,
    step_dt_s: float = 0.3,
    image_tags: bool = False,
    drive_period_s: float | None = None,
) -> None:
    """Write a synthetic data set in the collector's format (:mod:`graspe.fusion.dataset`).

    Each observation is a random scene of trunks, rocks and grass in front of the robot, with its
    camera image, scan and velocity history; its candidates are random ``(v, w)`` labelled by
    :func:`label_candidates`. Observations are spread over ``worlds`` world seeds (and splits by
    :func:`~graspe.fusion.dataset.split_for_world_seed`); conditions follow the scene (grass when
    the grass patch is near, low light and occlusion at random, with darker or occluded images).
    The shards carry each return's class (``lidar_tags``, :data:`SYNTHETIC_LIDAR_TAGS`); with
    ``image_tags`` the image is the scene's (:func:`synthetic_scene_image`) and the shards carry each
    pixel's class too. Every row is stamped 0 at the odometry origin, or with ``drive_period_s`` the
    observations of a world are a drive: stamped that far apart (the first at ``drive_period_s``) and
    0.3 m further along x each (the scenes themselves stay independent draws).
    """
    from graspe.fusion.dataset import (
        CONDITIONS,
        LIDAR_TAGS_KEY,
        LidarTagNames,
        ShardMeta,
        ShardWriter,
        init_dataset,
        record_from_observation,
        split_for_world_seed,
    )

    init_dataset(directory, {"synthetic": {"observations": observations, "candidates": candidates}}, 0)
    el, az = vlp16_angles()
    meta = ShardMeta(
        DEFAULT_CAMERA_INTRINSICS,
        DEFAULT_CAMERA_MOUNT,
        tuple(el),
        tuple(az),
        DEFAULT_LIDAR_MOUNT,
        horizon,
        step_dt_s,
        extra={
            "source": "graspe.fusion.synthetic",
            LIDAR_TAGS_KEY: LidarTagNames(
                SYNTHETIC_LIDAR_TAGS, (SYNTHETIC_LIDAR_TAGS.index("grass"),)
            ).to_dict(),
        },
    )
    with ShardWriter(directory, meta, shard_size) as writer:
        step, last_world = 0, -1  # step: the row's place in its world's drive
        for i in range(observations):
            world = int(i * worlds // observations)
            step, last_world = (step + 1 if world == last_world else 0), world
            cond = int(rng.integers(0, len(CONDITIONS)))
            cylinders = tuple(
                Cylinder(
                    float(rng.uniform(1.0, 6.0)),
                    float(rng.uniform(-2.5, 2.5)),
                    float(rng.uniform(0.1, 0.3)),
                    4.0,
                )
                for _ in range(int(rng.integers(1, 4)))
            )
            boxes = tuple(
                Box(
                    float(rng.uniform(1.0, 6.0)),
                    float(rng.uniform(-2.5, 2.5)),
                    0.3,
                    float(rng.uniform(0.3, 1.0)),
                    float(rng.uniform(0.3, 1.0)),
                    0.6,
                )
                for _ in range(int(rng.integers(0, 3)))
            )
            grass = (GrassVolume(1.0, 4.0, -2.0, 2.0),) if CONDITIONS[cond] == "grass" else ()
            scan, tags = synthetic_scan_with_tags(rng, boxes=boxes, cylinders=cylinders, grass=grass)
            pixel_tags = None
            if image_tags:
                image, pixel_tags = synthetic_scene_image(
                    rng, boxes, cylinders, grass, brightness=0.15 if CONDITIONS[cond] == "low_light" else 1.0)
            else:
                image = synthetic_image(
                    rng,
                    brightness=0.15 if CONDITIONS[cond] == "low_light" else 1.0,
                    occlusion=0.6 if CONDITIONS[cond] == "occlusion" else 0.0,
                )
            frame = CameraFrame(0.0, image, DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT)
            vh = np.stack(
                [
                    np.clip(np.cumsum(rng.normal(0, 0.05, 50)) + 0.6, 0, 1.5),
                    np.clip(np.cumsum(rng.normal(0, 0.05, 50)), -1, 1),
                ],
                axis=1,
            ).astype(np.float32)
            stamp = 0.0 if drive_period_s is None else (step + 1) * float(drive_period_s)
            pose = Pose() if drive_period_s is None else Pose(x=0.3 * step)
            obs = Observation(
                stamp, Odometry(stamp, pose, Twist(float(vh[-1, 0]), 0.0, float(vh[-1, 1]))), frame, scan, vh
            )
            cand = np.column_stack([rng.uniform(0.0, 1.5, candidates), rng.uniform(-1.0, 1.0, candidates)])
            labels = label_candidates(cand, boxes, cylinders, horizon, step_dt_s)
            writer.add(
                record_from_observation(
                    obs,
                    cand,
                    labels,
                    condition=cond,
                    world_seed=world,
                    split=split_for_world_seed(world),
                    lidar_tags=tags,
                    image_tags=pixel_tags,
                )
            )
