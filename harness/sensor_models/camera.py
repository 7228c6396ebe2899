"""The RGB camera: the world's bodies ray-cast by Embree (or drawn by PyBullet's TinyRenderer), an
analytic ground and a sky.

Geometry: 320 x 240 pixels, horizontal field of view 70 deg (the paper's RealSense L515 colour camera is
about 70 x 43 deg; at 4:3 with square pixels the vertical field of view follows,
:meth:`graspe.interfaces.CameraIntrinsics.from_hfov`: about 55 deg), at the robot's ``camera_link``
(+x the optical axis).

One frame:

1. The world's bodies are drawn with the world's sun (:class:`~harness.worlds.world.Lighting`:
   direction from its elevation and azimuth, ambient coefficient ``ambient``, diffuse
   ``1 - ambient``, so a surface facing the sun shows its full colour), giving colour, depth and a tag
   per pixel. Two renderers (:attr:`CameraConfig.renderer`) draw the same triangles:

   - ``"embree"`` (the default): :class:`RayCastRenderer`, one Embree ray per pixel over
     :attr:`~harness.worlds.build.BuiltWorld.visual` (the arrays the PyBullet meshes are made of),
     shaded by TinyRenderer's formula at TinyRenderer's sample positions; the tag is the hit
     triangle's. In Scenario 1 about 17 ms a frame against 28 ms (``graspe bench sensors
     --camera-renderer``, corruptions included; in grass 5-15 % less). Along walks in
     Scenarios 1-4 the two renderers agree on 99.9 % of the tags and, where the tags agree, on all
     but a few pixels in a thousand (grass under a low sun aside, see :class:`RayCastRenderer`).
   - ``"tinyrenderer"``: PyBullet's TinyRenderer (``ER_TINY_RENDERER``), with its segmentation
     buffer (body ids, turned into tags through :attr:`~harness.worlds.build.BuiltWorld.tag_of_body`)
     and view-frustum culling of the mesh bodies; it alone draws shadows or the robot.
2. The ground plane z = 0 is drawn analytically where it is nearer than what the renderer drew: each
   pixel's ray meets the plane, the ground texture is looked up in a mip-map pyramid chosen by the
   pixel's footprint, and shaded with TinyRenderer's own formula (colour (ambient + diffuse n.l)).
   This is exact for a plane, free of the aliasing TinyRenderer shows on far ground, and about 8 ms
   cheaper per frame than letting TinyRenderer fill a ground quad.
3. Pixels that see neither are sky, a gradient from the horizon to the zenith (tag -1); far ground
   fades into the horizon colour (aerial perspective).
4. The clean image goes through :func:`harness.sensor_models.corruptions.corrupt_image` (motion blur,
   lens occlusion, low light), which darkens the whole image, sky included.

Timing: the default period is 0.066 s (15.15 Hz): 15 Hz (0.0667 s) is not a multiple of the 2 ms
physics step, 33 steps are. Under a 10 ms step (the ideal base) use 0.07 s
(:meth:`CameraConfig.for_physics_step`). Latency 0.03 s. Both are validated against the simulation
clock when the camera is declared (:func:`harness.sensor_models.timing.declare_sensor`).
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
import pybullet
from embreex import mesh_construction, rtcore_scene
from pybullet_utils.bullet_client import BulletClient

from graspe.interfaces import CameraFrame, CameraIntrinsics, MountPose
from harness.errors import WorldConfigError
from harness.sensor_models import RENDERERS
from harness.sensor_models.corruptions import (
    CameraCorruption,
    SensorConditions,
    corrupt_image,
    exposure_time_s,
)
from harness.sensor_models.mounts import SensorPose
from harness.worlds.build import BuiltWorld, VisualMesh, object_boxes
from harness.worlds.objects import Tag
from harness.worlds.world import Lighting

__all__ = ["RENDERERS", "CameraCapture", "CameraConfig", "CameraModel", "CleanImage", "RayCastRenderer"]


_SKY = -1
# One RGB pixel as a single 3-byte item: gathering and scattering whole pixels by index this way is
# several times faster than numpy's fancy indexing over ``(N, 3)`` rows.
_PIXEL = np.dtype((np.void, 3))


def _pixels(rgb: np.ndarray) -> np.ndarray:
    """A contiguous ``(N, 3)`` uint8 array viewed as ``(N,)`` whole pixels."""
    return rgb.view(_PIXEL).reshape(-1)


_ROW3F = np.dtype((np.void, 12))


def _lerp_u8(a: np.ndarray, b: np.ndarray, w: np.ndarray, a_scale: np.float32 | None = None) -> np.ndarray:
    """``(a + (b - a) w)`` as ``(N, 3)`` uint8 (truncated), for colours ``a`` (``(N, 3)`` uint8 taken
    as float32 times ``a_scale``, or ``(3,)`` float32) and ``b`` ``(3,)`` float32, and float32
    weights ``w`` ``(N,)``. Channel by channel, which is faster than broadcasting over rows of three
    and gives the same values."""
    out = np.empty((len(w), 3), dtype=np.uint8)
    for c in range(3):
        ac = a[..., c] if a_scale is None else a[:, c].astype(np.float32) * a_scale
        out[:, c] = ac + (b[c] - ac) * w
    return out


def _rows(vectors: np.ndarray) -> np.ndarray:
    """A contiguous ``(N, 3)`` float32 array viewed as ``(N,)`` whole rows (gathers them faster)."""
    return np.ascontiguousarray(vectors, dtype=np.float32).view(_ROW3F).reshape(-1)


@dataclass(frozen=True)
class CameraConfig:
    """The colour camera.

    Attributes:
        width, height: Image size [px] (the paper's w x h = 320 x 240).
        hfov_deg: Horizontal field of view [deg].
        period_s: Capture period [s]; an integer multiple of the physics step.
        latency_s: From capture to delivery [s]; zero or an integer multiple of the physics step.
        near_m, far_m: Clipping distances of the renderer [m] (the ground is drawn to the horizon).
        shadows: Let TinyRenderer cast shadows (about 15 ms more per frame).
        draw_robot: Draw the robot carrying the camera (``False``: it is left out of the frames; the
            Spot model's front camera never sees its own body, and drawing it costs milliseconds).
        visibility_m: Distance over which far ground fades into the horizon colour [m].
        sky_horizon_rgb, sky_zenith_rgb: Sky colours at the horizon and overhead, in [0, 1].
        corruption: The corruptions, or ``None`` for clean images.
        renderer: What draws the world's bodies: ``"tinyrenderer"`` (PyBullet's TinyRenderer and its
            segmentation buffer) or ``"embree"`` (one Embree ray per pixel over the same triangles,
            colours, textures and tags, :class:`RayCastRenderer`; the ground and sky are the same).
    """

    width: int = 320
    height: int = 240
    hfov_deg: float = 70.0
    period_s: float = 0.066
    latency_s: float = 0.03
    near_m: float = 0.05
    far_m: float = 100.0
    shadows: bool = False
    draw_robot: bool = False
    visibility_m: float = 400.0
    sky_horizon_rgb: tuple[float, float, float] = (0.80, 0.85, 0.90)
    sky_zenith_rgb: tuple[float, float, float] = (0.42, 0.58, 0.85)
    corruption: CameraCorruption | None = field(default_factory=CameraCorruption)
    renderer: str = "embree"

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.renderer not in RENDERERS:
            raise WorldConfigError(name, "renderer", self.renderer, f"expected one of {RENDERERS}")
        if self.renderer == "embree":
            for f in ("shadows", "draw_robot"):
                if getattr(self, f):
                    raise WorldConfigError(name, f, True, "the embree renderer draws the world's triangles "
                                           "without shadows or the robot; use renderer='tinyrenderer'")
        for f in ("width", "height"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 8:
                raise WorldConfigError(name, f, v, "expected an integer >= 8")
        if not (math.isfinite(self.hfov_deg) and 1.0 <= self.hfov_deg <= 170.0):
            raise WorldConfigError(name, "hfov_deg", self.hfov_deg, "expected in [1, 170]")
        for f in ("period_s", "near_m", "visibility_m"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0.0):
                raise WorldConfigError(name, f, v, "expected a finite number > 0")
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0.0):
            raise WorldConfigError(name, "latency_s", self.latency_s, "expected a finite number >= 0")
        if not (math.isfinite(self.far_m) and self.far_m > self.near_m):
            raise WorldConfigError(name, "far_m", self.far_m, f"expected > near_m = {self.near_m}")
        for f in ("sky_horizon_rgb", "sky_zenith_rgb"):
            v = getattr(self, f)
            if len(v) != 3 or not all(0.0 <= c <= 1.0 for c in v):
                raise WorldConfigError(name, f, v, "expected three numbers in [0, 1]")

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The pinhole model (square pixels, centred principal point)."""
        return CameraIntrinsics.from_hfov(self.width, self.height, math.radians(self.hfov_deg))

    @classmethod
    def for_physics_step(cls, physics_dt_s: float) -> CameraConfig:
        """The default camera, its period and latency put on the grid of ``physics_dt_s``.

        0.066 s and 0.03 s where they are multiples of the step (2 ms, 3 ms, 6 ms, ...), else the
        multiples nearest to 15 Hz and 0.03 s (0.07 s and 0.03 s for the ideal base's 10 ms).
        """
        base = cls()
        steps = max(1, round(base.period_s / physics_dt_s))
        period = base.period_s if abs(steps * physics_dt_s - base.period_s) < 1e-12 else steps * physics_dt_s
        lat_steps = round(base.latency_s / physics_dt_s)
        latency = lat_steps * physics_dt_s
        return replace(base, period_s=round(period, 9), latency_s=round(latency, 9))


@dataclass(frozen=True)
class CleanImage:
    """A render before corruption.

    Attributes:
        image: ``(h, w, 3)`` uint8 RGB.
        tags: ``(h, w)`` int8 tag of each pixel (-1: sky).
        depth_m: ``(h, w)`` float32 depth along the optical axis (``inf``: sky) [m].
    """

    image: np.ndarray
    tags: np.ndarray
    depth_m: np.ndarray


@dataclass(frozen=True)
class CameraCapture:
    """One camera reading with its ground truth.

    Attributes:
        frame: The (corrupted) frame, as the planner sees it.
        clean: The render before corruption, with per-pixel tags and depth.
        conditions: The conditions the frame was corrupted under.
        exposure_s: Exposure time of the frame [s].
    """

    frame: CameraFrame
    clean: CleanImage
    conditions: SensorConditions
    exposure_s: float


class _GroundPyramid:
    """The ground texture as a mip-map pyramid in one flat array, for per-pixel nearest lookups."""

    def __init__(self, texture: np.ndarray, tile_m: float) -> None:
        levels: list[np.ndarray] = [texture.astype(np.float32)]
        while levels[-1].shape[0] > 1:
            t = levels[-1]
            levels.append(cv2.resize(t, (t.shape[1] // 2, t.shape[0] // 2), interpolation=cv2.INTER_AREA))
        self.sizes = np.array([lv.shape[0] for lv in levels], dtype=np.int32)
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes**2)[:-1]]).astype(np.int32)
        flat = np.concatenate([lv.reshape(-1, 3) for lv in levels])
        self.flat = np.clip(np.round(flat), 0, 255).astype(np.uint8)  # a quarter of the memory traffic
        self.pow2 = all(int(s_) & (int(s_) - 1) == 0 for s_ in self.sizes)
        self.tile_m = float(tile_m)
        self.texel_m = self.tile_m / float(texture.shape[0])

    def lookup(self, x: np.ndarray, y: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
        """Texture colour ``(N, 3)`` uint8 at ground points ``(x, y)`` [m], at the mip level whose
        texel matches the pixel footprint [m]."""
        ratio = np.maximum(footprint_m * np.float32(1.0 / self.texel_m), np.float32(1.0))
        level = np.minimum(np.log2(ratio).astype(np.int32), len(self.sizes) - 1)
        size = self.sizes[level]
        scale = size.astype(np.float32) * np.float32(1.0 / self.tile_m)
        ix = np.floor(x * scale).astype(np.int32)
        iy = np.floor(y * scale).astype(np.int32)
        if self.pow2:  # wrap by masking (two's complement wraps negatives too)
            mask = size - 1
            ix &= mask
            iy &= mask
        else:
            ix %= size
            iy %= size
        texels = _pixels(self.flat)[self.offsets[level] + iy * size + ix]
        return texels.view(np.uint8).reshape(-1, 3)


def _light(lighting: Lighting) -> tuple[list[float], float, float, float]:
    el, az = lighting.sun_elevation_rad, lighting.sun_azimuth_rad
    direction = [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
    ambient = float(lighting.ambient)
    diffuse = max(0.0, 1.0 - ambient)
    ground_shade = ambient + diffuse * max(0.0, math.sin(el))
    return direction, ambient, diffuse, ground_shade


class RayCastRenderer:
    """Draws a world's visual triangles with one Embree ray per pixel, shaded as TinyRenderer shades.

    The scene is :attr:`~harness.worlds.build.BuiltWorld.visual`, the arrays the PyBullet meshes are
    made of, so the two renderers draw the same triangles with the same colours, textures and tags.
    Per pixel: the nearest triangle along the pixel's ray (stopped at the ground, which the camera
    draws itself), its tag, its depth along the optical axis, and its colour by TinyRenderer's formula
    for a flat-shaded, textured triangle without specular light: the texel (nearest, the texture
    repeating, rows flipped as PyBullet stores them) times the triangle's colour, truncated to an
    integer, times ``ambient + min(diffuse n.l, 1 - ambient)`` of the face the ray sees, truncated
    again (the order that reproduces TinyRenderer's pixels: where both renderers see the same tag,
    all but a few pixels in a thousand are equal). Both faces of a triangle are drawn, as TinyRenderer
    draws them.

    The rays sample the pixel grid where TinyRenderer samples it (column i at x = i, row j at y = j + 1
    in the intrinsics' pixel coordinates, found by comparing frames), so edges fall on the same pixels:
    along walks in Scenarios 1-4 the two agree on the tag of 99.9 % of the pixels.

    What differs from TinyRenderer: a grass blade is two coincident triangles facing opposite ways;
    TinyRenderer shows one or the other pixel by pixel, as the rounding of its depth interpolation
    decides, while the ray caster lights the face toward the camera. Under a low sun the two faces
    differ in light, so grass pixels differ there (Scenario 4: about half of them by more than 8
    levels). Bodies that are not in the world's tessellation (the robot) are not drawn. As in
    TinyRenderer, nothing nearer than the near plane is drawn: each ray starts on it.

    :class:`CameraModel` casts only the rays of the pixels that lie inside the image rectangle of
    some object's bounding box (``CameraModel._ray_mask``, conservative: the frames are the same as
    with every ray cast); in Scenarios 1-3 that is 26-48 % of them.

    Args:
        visual: The world's drawn triangles.
        light: ``(direction, ambient, diffuse)`` of the world's sun (world frame, unit direction).
    """

    def __init__(self, visual: VisualMesh, light: tuple[list[float], float, float]) -> None:
        self._scene: rtcore_scene.EmbreeScene | None = None
        if len(visual):
            self._scene = rtcore_scene.EmbreeScene()
            triangles = np.ascontiguousarray(visual.triangles, dtype=np.float32)
            mesh_construction.TriangleMesh(self._scene, triangles)
        direction, ambient, diffuse = light
        normals = visual.normals.astype(np.float32)
        n_dot_l = normals @ np.asarray(direction, dtype=np.float32)

        def intensity(cos: np.ndarray) -> np.ndarray:
            lit = np.minimum(np.float32(diffuse) * np.maximum(cos, np.float32(0.0)),
                             np.float32(1.0 - ambient))
            return (np.float32(ambient) + lit).astype(np.float32)

        uv = visual.uv.astype(np.float32)
        # per triangle, in one row (one gather per frame): uv0, uv1 - uv0, uv2 - uv0, the intensity of
        # its front and of its back face, rgb, normal
        attrs = np.concatenate([uv[:, 0], uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0],
                                intensity(n_dot_l)[:, None], intensity(-n_dot_l)[:, None],
                                visual.rgb.astype(np.float32), normals], axis=1)
        self._attrs_t = np.ascontiguousarray(attrs.T, dtype=np.float32)  # (attribute, triangle)
        self._tag = visual.tag
        # every tag's texture in one flat texel array, rows flipped (PyBullet flips loaded textures)
        tags = sorted(visual.textures)
        size = np.zeros(max(tags, default=0) + 1, dtype=np.int32)
        offset = np.zeros_like(size)
        flat, start = [], 0
        for t in tags:
            tex = visual.textures[t][::-1]
            if tex.shape[0] != tex.shape[1]:
                raise ValueError(f"RayCastRenderer: the texture of tag {t} is not square: {tex.shape}")
            size[t], offset[t] = tex.shape[0], start
            flat.append(np.ascontiguousarray(tex).reshape(-1, 3))
            start += tex.shape[0] * tex.shape[1]
        self._tex_size, self._tex_offset = size, offset
        self._texels = np.concatenate(flat) if flat else np.zeros((1, 3), np.uint8)

    def draw(self, eye: np.ndarray, directions: np.ndarray, limit: np.ndarray, near: float = 0.0
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The triangles each ray meets between the near plane and ``limit``.

        Args:
            eye: ``(3,)`` camera position [m].
            directions: ``(N, 3)`` float32 world-frame ray directions with a unit forward component.
            limit: ``(N,)`` float32 farthest depth to look at [m] (the ground, or the far plane).
            near: Depth of the near plane [m]: nothing nearer is drawn (TinyRenderer's clipping).

        Returns:
            ``(hit, colour, tag, depth)``: the indices of the rays that met a triangle, and for each of
            them its ``(n, 3)`` uint8 colour, int8 tag and float32 axis depth [m].
        """
        if self._scene is None:
            empty = np.zeros(0, dtype=np.intp)
            return empty, np.zeros((0, 3), np.uint8), np.zeros(0, np.int8), np.zeros(0, np.float32)
        # each ray starts on the near plane (a unit forward component makes t the axis depth)
        origins = np.asarray(eye, dtype=np.float32) + np.float32(near) * directions
        res = self._scene.run(origins, directions, dists=(limit - np.float32(near)).astype(np.float32),
                              output=1)
        prim = res["primID"]
        hit = np.flatnonzero(prim >= 0)
        p = prim[hit]
        # the hit triangles' attributes, one contiguous row per attribute (column access is then
        # contiguous; the element-wise arithmetic is that of the row formulas)
        a = self._attrs_t.take(p, axis=1)
        u = res["u"][hit]
        v = res["v"][hit]
        tag = self._tag[p]
        size = self._tex_size[tag]
        # uv = uv0 + u (uv1 - uv0) + v (uv2 - uv0); the texture repeats
        s_ = a[0] + u * a[2] + v * a[4]
        t_ = a[1] + u * a[3] + v * a[5]
        s_ -= np.floor(s_)
        t_ -= np.floor(t_)
        ix = np.minimum((s_ * size).astype(np.int32), size - 1)
        iy = np.minimum((t_ * size).astype(np.int32), size - 1)
        texel = _pixels(self._texels)[self._tex_offset[tag] + iy * size + ix]
        texel = texel.view(np.uint8).reshape(-1, 3)
        # the face the ray meets is lit: of a blade's two coincident, opposite faces, the one toward
        # the camera (Embree may report either)
        d = _rows(directions)[hit].view(np.float32).reshape(-1, 3)
        back = d[:, 0] * a[11] + d[:, 1] * a[12] + d[:, 2] * a[13] > 0.0
        light = np.where(back, a[7], a[6])
        # floor(texel x rgb) x light, channel by channel; the assignment truncates as astype(uint8)
        colour = np.empty((len(p), 3), dtype=np.uint8)
        for c in range(3):
            colour[:, c] = np.floor(texel[:, c].astype(np.float32) * a[8 + c]) * light
        return hit, colour, tag, (res["tfar"][hit] + np.float32(near)).astype(np.float32)


def _box_corners(box: np.ndarray) -> np.ndarray:
    """``(B, 8, 3)`` corners of ``(B, 2, 3)`` (min, max) boxes; corner i takes the max of x, y, z where
    its bits 4, 2, 1 are set."""
    if not len(box):
        return np.zeros((0, 8, 3))
    pick = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)])
    return box[:, pick, [0, 1, 2]]


# the 12 edges of a box whose 8 corners are numbered by (x, y, z) bits, as _box_corners orders them
_BOX_EDGES = np.array([(i, i | bit) for i in range(8) for bit in (1, 2, 4) if not i & bit])


def _object_corners(visual: VisualMesh) -> np.ndarray:
    """``(B, 8, 3)`` corners of the bounding box of each object's drawn triangles."""
    if not len(visual):
        return np.zeros((0, 8, 3))
    return _box_corners(object_boxes(visual.triangles, visual.object_index))


class CameraModel:
    """Renders and corrupts frames of one camera in one built world.

    Args:
        built: The world's bodies (segmentation lookup, ground texture).
        config: The camera.
    """

    def __init__(self, built: BuiltWorld, config: CameraConfig = CameraConfig()) -> None:
        self.built = built
        self.client: BulletClient = built.client
        self.config = config
        self.intrinsics = config.intrinsics
        k = self.intrinsics
        self._projection = self.client.computeProjectionMatrixFOV(
            math.degrees(k.vfov_rad), k.width / k.height, config.near_m, config.far_m)
        u = (np.arange(k.width) + 0.5 - k.cx) / k.fx
        v = (np.arange(k.height) + 0.5 - k.cy) / k.fy
        uu, vv = np.meshgrid(u, v)
        # camera frame: x optical axis, y left, z up; a unit forward component makes t the axis depth
        self._rays = np.stack([np.ones_like(uu), -uu, -vv], axis=-1).reshape(-1, 3).astype(np.float32)
        uu, vv = np.meshgrid((np.arange(k.width) - k.cx) / k.fx, (np.arange(k.height) + 1.0 - k.cy) / k.fy)
        self._sample_rays = np.stack([np.ones_like(uu), -uu, -vv], axis=-1).reshape(-1, 3).astype(np.float32)
        self._ray_norm = np.linalg.norm(self._rays, axis=1).astype(np.float32)
        self._ray_planes = tuple(np.ascontiguousarray(self._rays[:, i]) for i in range(3))
        self._ground = _GroundPyramid(built.ground_texture, built.ground_tile_m)
        self._lut = self._tag_lut()
        self._lut_size = len(built.tag_of_body)
        self._light = _light(built.world.lighting)
        self._raycaster = (RayCastRenderer(built.visual, self._light[:3]) if config.renderer == "embree"
                           else None)
        self._object_corners = _object_corners(built.visual)
        self._hidden: list[tuple[int, int, list[float]]] = []
        # view-frustum culling of the world's visual bodies (one per ground tile, see BuildConfig)
        box = built.visual_boxes
        self._corners = _box_corners(box)
        self._tan_h = 1.02 * max(k.cx, k.width - k.cx) / k.fx
        self._tan_v = 1.02 * max(k.cy, k.height - k.cy) / k.fy

    def _cull(self, eye: np.ndarray, rot: np.ndarray) -> None:
        """Make the visual bodies wholly outside the view frustum transparent (TinyRenderer then skips
        them) and give the others back their colours; only bodies whose state changes are touched."""
        if not len(self._corners):
            return
        q = (self._corners - eye) @ rot  # camera frame: x depth, y left, z up
        depth, lateral, up = q[..., 0], q[..., 1], q[..., 2]
        outside = (
            np.all(depth < self.config.near_m, axis=1)
            | np.all(depth > self.config.far_m, axis=1)
            | np.all(lateral > self._tan_h * depth, axis=1)
            | np.all(lateral < -self._tan_h * depth, axis=1)
            | np.all(up > self._tan_v * depth, axis=1)
            | np.all(up < -self._tan_v * depth, axis=1)
        )
        bodies, colours = self.built.visual_bodies, self.built.visual_rgba
        culled = self.built.visual_culled  # shared by every camera of the world
        for i in np.flatnonzero(outside != culled):
            rgba = [0.0, 0.0, 0.0, 0.0] if outside[i] else list(colours[i])
            self.client.changeVisualShape(bodies[i], -1, rgbaColor=rgba)
        culled[:] = outside

    def _tag_lut(self) -> np.ndarray:
        """The world's ``body_id + 1 -> tag`` lookup with a sky entry appended, so that ids beyond it
        clip onto the sky (:meth:`render`)."""
        return np.append(self.built.segmentation_lut(), np.int8(_SKY))

    def hide_from_render(self, body_id: int) -> None:
        """Leave ``body_id`` out of the frames (its links made transparent while TinyRenderer draws,
        then given their colours back; a link whose shapes differ in colour stays drawn).

        For the robot carrying the camera: Spot's front camera never sees its own body (no ROBOT pixel
        over walks and turns), yet TinyRenderer spends several milliseconds a frame on its 20 primitive
        shapes.
        """
        colours: dict[int, set[tuple[float, ...]]] = {}
        for shape in self.client.getVisualShapeData(body_id):
            colours.setdefault(int(shape[1]), set()).add(tuple(shape[7]))
        for link, rgba in colours.items():
            # PyBullet colours a link's shapes all at once: a link whose shapes differ in colour
            # could not be restored, so it stays drawn (on the Spot model, the LiDAR's housing)
            if len(rgba) == 1:
                self._hidden.append((int(body_id), link, list(next(iter(rgba)))))

    def _ray_mask(self, eye: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Indices of the pixels whose ray may meet a drawn triangle: those inside the image rectangle
        of some object's bounding box (with a pixel's margin), the whole image for a box that reaches
        behind the near plane, none for a box wholly behind it. Conservative, so leaving the other
        rays out changes no pixel; it saves their Embree queries and directions."""
        k, near = self.intrinsics, self.config.near_m
        corners = self._object_corners
        if not len(corners):
            return np.zeros(0, dtype=np.intp)
        q = (corners - eye) @ rot  # camera frame: x depth, y left, z up
        depth = q[..., 0]
        front = depth > near
        ahead = np.all(front, axis=1)
        across = np.flatnonzero(~ahead & np.any(front, axis=1))
        pts = q[ahead]
        if len(across):
            # a box across the near plane: what lies in front of it is bounded by its corners in front
            # and the points where its edges cross the plane
            b = q[across]
            a_end, b_end = b[:, _BOX_EDGES[:, 0]], b[:, _BOX_EDGES[:, 1]]  # (S, 12, 3)
            da, db = a_end[..., 0], b_end[..., 0]
            crossing = ((da - near) * (db - near) < 0.0)[..., None]
            with np.errstate(divide="ignore", invalid="ignore"):  # edges parallel to the plane
                f = (near - da) / (db - da)
                cut = np.where(crossing, a_end + f[..., None] * (b_end - a_end), np.nan)
            cut[..., 0] = np.where(crossing[..., 0], near, np.nan)  # on the plane, not a hair behind it
            kept = np.where(front[across][..., None], b, np.nan)
            pts = np.concatenate([np.concatenate([kept, cut], axis=1),
                                  np.concatenate([pts, np.full((len(pts), 12, 3), np.nan)], axis=1)])
        if not len(pts):
            return np.zeros(0, dtype=np.intp)
        q, depth = pts, pts[..., 0]
        # the sample grid: column i at x = i, row j at y = j + 1 (see RayCastRenderer)
        col = k.cx - k.fx * q[..., 1] / depth  # NaN where a point was left out
        row = k.cy - k.fy * q[..., 2] / depth - 1.0
        big = 4.0 * (k.width + k.height)  # points on the near plane can project far off the image
        c0 = np.clip(np.floor(np.nanmin(col, axis=1)) - 1, -1, big).clip(0, k.width).astype(np.intp)
        c1 = np.clip(np.ceil(np.nanmax(col, axis=1)) + 2, -1, big).clip(0, k.width).astype(np.intp)
        r0 = np.clip(np.floor(np.nanmin(row, axis=1)) - 1, -1, big).clip(0, k.height).astype(np.intp)
        r1 = np.clip(np.ceil(np.nanmax(row, axis=1)) + 2, -1, big).clip(0, k.height).astype(np.intp)
        keep = (c1 > c0) & (r1 > r0)
        covered = np.zeros((k.height, k.width), dtype=bool)
        # a slice per rectangle (a few hundred of them) costs less than summed corner marks
        for a, b, c, d in zip(r0[keep].tolist(), r1[keep].tolist(), c0[keep].tolist(), c1[keep].tolist(),
                              strict=True):
            covered[a:b, c:d] = True
        return np.flatnonzero(covered)

    def _tiny_render(self, eye: np.ndarray, rot: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """TinyRenderer's ``(N, 3)`` colours, tags, axis depths and drawn mask of the world's bodies."""
        cfg, k, c = self.config, self.intrinsics, self.client
        if len(self.built.tag_of_body) != self._lut_size:  # a body (the robot) registered since
            self._lut = self._tag_lut()
            self._lut_size = len(self.built.tag_of_body)
        view = c.computeViewMatrix(eye.tolist(), (eye + rot[:, 0]).tolist(), rot[:, 2].tolist())
        direction, ambient, diffuse, _ = self._light
        self._cull(eye, rot)
        for body, link, _ in self._hidden:
            c.changeVisualShape(body, link, rgbaColor=[0.0, 0.0, 0.0, 0.0])
        try:
            _, _, rgba, depth_buf, seg = c.getCameraImage(
                k.width, k.height, view, self._projection, renderer=pybullet.ER_TINY_RENDERER,
                lightDirection=direction, lightColor=[1.0, 1.0, 1.0], lightAmbientCoeff=ambient,
                lightDiffuseCoeff=diffuse, lightSpecularCoeff=0.0, shadow=int(cfg.shadows),
            )
        finally:
            for body, link, saved in self._hidden:
                c.changeVisualShape(body, link, rgbaColor=saved)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)
        out = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB).reshape(-1, 3)  # a contiguous copy, drops alpha
        seg = np.asarray(seg, dtype=np.int32).reshape(-1)
        d = np.asarray(depth_buf, dtype=np.float32).reshape(-1)
        n, f = cfg.near_m, cfg.far_m
        drawn = seg >= 0
        depth = np.full(d.shape, np.inf, dtype=np.float32)
        depth[drawn] = (f * n) / (f - (f - n) * d[drawn])
        # ids beyond the lookup clip onto its final sky entry (none is below -1)
        tags = np.take(self._lut, seg + 1, mode="clip")
        return out, tags, depth, drawn

    def surface_points(self, clean: CleanImage, tags: Collection[int]) -> np.ndarray:
        """``(N, 3)`` camera-frame points [m] (x optical axis, y left, z up) of the pixels of ``clean``
        whose tag is one of ``tags``: each pixel's ray scaled by its depth, so the points lie on the
        surfaces drawn (ground truth: a depth camera that classifies every pixel right). The rays are
        the bodies' sample positions, which both renderers share."""
        pick = np.isin(clean.tags.reshape(-1), np.asarray(list(tags), dtype=np.int64))
        pick &= np.isfinite(clean.depth_m.reshape(-1))
        return self._sample_rays[pick].astype(np.float64) * clean.depth_m.reshape(-1)[pick, None]

    def render(self, pose: SensorPose) -> CleanImage:
        """The clean image, per-pixel tags and depth seen from ``pose`` (x optical axis, z up)."""
        cfg, k = self.config, self.intrinsics
        eye, rot = pose.position, pose.rotation
        ground_shade = self._light[3]
        # Each pixel's world-frame ray (unit forward component), written out without BLAS: a BLAS
        # thread pool fighting other processes for two cores costs more than the product.
        r = self._rays
        rx, ry, rz = self._ray_planes
        m = rot.astype(np.float32)
        dz = rx * m[2, 0] + ry * m[2, 1] + rz * m[2, 2]
        height = float(eye[2])
        t_ground = np.full(dz.shape, np.inf, dtype=np.float32)
        if height > 0.0:
            below = dz < 0.0
            t_ground[below] = np.float32(-height) / dz[below]
        if self._raycaster is not None:
            # TinyRenderer's samples: column i at x = i, row j at y = j + 1 (its pixel grid, measured
            # against its frames), so that both renderers put edges and texels on the same pixels
            mask = self._ray_mask(eye, rot)  # the pixels whose ray may meet a body
            # most of them: gathering the rays would cost more than it saves
            sel: np.ndarray | slice = slice(None) if len(mask) > 0.75 * len(r) else mask
            q = self._sample_rays[sel] if isinstance(sel, slice) else (
                _rows(self._sample_rays)[sel].view(np.float32).reshape(-1, 3))
            dirs = np.empty((len(q), 3), dtype=np.float32)
            dirs[:, 0] = q[:, 0] * m[0, 0] + q[:, 1] * m[0, 1] + q[:, 2] * m[0, 2]
            dirs[:, 1] = q[:, 0] * m[1, 0] + q[:, 1] * m[1, 1] + q[:, 2] * m[1, 2]
            dirs[:, 2] = q[:, 0] * m[2, 0] + q[:, 1] * m[2, 1] + q[:, 2] * m[2, 2]
            limit = np.full(len(q), np.float32(cfg.far_m), dtype=np.float32)
            if height > 0.0:
                down = dirs[:, 2] < 0.0
                limit[down] = np.minimum(limit[down], np.float32(-height) / dirs[down, 2])
            hit, colour, hit_tag, hit_depth = self._raycaster.draw(eye, dirs, limit, cfg.near_m)
            if isinstance(sel, np.ndarray):
                hit = sel[hit]
            out = np.zeros((len(r), 3), dtype=np.uint8)
            pixels = _pixels(out)
            pixels[hit] = _pixels(colour)
            tags = np.full(len(r), _SKY, dtype=np.int8)
            tags[hit] = hit_tag
            depth = np.full(len(r), np.inf, dtype=np.float32)
            depth[hit] = hit_depth
            drawn = np.zeros(len(r), dtype=bool)
            drawn[hit] = True
        else:
            out, tags, depth, drawn = self._tiny_render(eye, rot)
            pixels = _pixels(out)
        ground = np.flatnonzero(t_ground < depth)
        sky_h = np.asarray(cfg.sky_horizon_rgb, dtype=np.float32) * np.float32(255.0)
        if len(ground):
            tg = t_ground[ground]
            gx, gy, gz = rx[ground], ry[ground], rz[ground]
            dx = gx * m[0, 0] + gy * m[0, 1] + gz * m[0, 2]
            dy = gx * m[1, 0] + gy * m[1, 1] + gz * m[1, 2]
            x = np.float32(eye[0]) + tg * dx
            y = np.float32(eye[1]) + tg * dy
            norm = self._ray_norm[ground]
            dist = tg * norm
            sin_graze = np.maximum(np.abs(dz[ground]) / norm, np.float32(0.02))
            footprint = dist / np.float32(k.fx) / np.sqrt(sin_graze)
            texel = self._ground.lookup(x, y, footprint)
            haze = np.float32(1.0) - np.exp(-dist / np.float32(cfg.visibility_m))
            pixels[ground] = _pixels(_lerp_u8(texel, sky_h, haze, np.float32(ground_shade)))
            tags[ground] = int(Tag.GROUND)
            depth[ground] = tg
        sky = np.flatnonzero(~drawn & ~np.isfinite(t_ground))
        if len(sky):
            el = np.arcsin(np.clip(dz[sky] / self._ray_norm[sky], 0.0, 1.0))
            w = np.sqrt(el * np.float32(2.0 / math.pi))
            sky_z = np.asarray(cfg.sky_zenith_rgb, dtype=np.float32) * np.float32(255.0)
            pixels[sky] = _pixels(_lerp_u8(sky_h, sky_z, w))
        image = out.reshape(k.height, k.width, 3)
        tags2 = tags.reshape(k.height, k.width)
        depth2 = depth.reshape(k.height, k.width)
        for a in (image, tags2, depth2):
            a.setflags(write=False)
        return CleanImage(image, tags2, depth2)

    def capture(self, pose: SensorPose, mount: MountPose, stamp_s: float, conditions: SensorConditions,
                rng: np.random.Generator) -> CameraCapture:
        """Render from ``pose`` and corrupt under ``conditions``.

        Args:
            pose: Camera frame in the world.
            mount: The same pose in the footprint frame (carried by the frame).
            stamp_s: Capture time [s].
            conditions: Light, occlusion and angular rate at the capture.
            rng: Random generator of the camera's noise.
        """
        clean = self.render(pose)
        params = self.config.corruption
        if params is None:
            image = clean.image.copy()
            exposure = 0.0
        else:
            k = self.intrinsics
            image = corrupt_image(clean.image, conditions, k.fx, k.fy, params, rng)
            exposure = exposure_time_s(conditions.light_level, params.exposure)
        frame = CameraFrame(stamp_s=stamp_s, image=image, intrinsics=self.intrinsics, mount=mount)
        return CameraCapture(frame, clean, conditions, exposure)
