"""Properties of the camera model: geometry, segmentation, analytic ground, sky, conditions, and the
agreement of its two renderers (TinyRenderer and the Embree ray caster)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from graspe.interfaces import MountPose
from harness.errors import WorldConfigError
from harness.physics import direct_client
from harness.sensor_models.camera import RENDERERS, CameraConfig, CameraModel
from harness.sensor_models.corruptions import SensorConditions
from harness.sensor_models.mounts import SensorPose
from harness.worlds.build import build_world
from harness.worlds.objects import DEFAULT_RGBA, Tag, WorldObject
from harness.worlds.world import World

EYE = np.array([0.0, 0.0, 0.5])
TRUNK = WorldObject(Tag.TREE, "cylinder", (3.0, 0.0, 2.0), (0.2, 4.0, 0.0), rgba=(0.4, 0.26, 0.13, 1.0))


@pytest.fixture(scope="module", params=RENDERERS)
def camera(request):  # type: ignore[no-untyped-def]
    client = direct_client()
    built = build_world(client, World((TRUNK,)))
    yield CameraModel(built, CameraConfig(renderer=request.param))
    client.disconnect()


def _level() -> SensorPose:
    return SensorPose(EYE, np.eye(3))


def test_intrinsics_follow_the_horizontal_field_of_view() -> None:
    """320 x 240 at 70 deg horizontal: square pixels; the vertical field of view follows (about 55 deg)."""
    k = CameraConfig().intrinsics
    assert (k.width, k.height) == (320, 240)
    assert k.fx == pytest.approx(160.0 / math.tan(math.radians(35.0)))
    assert k.fx == k.fy
    assert math.degrees(k.vfov_rad) == pytest.approx(55.4, abs=0.2)


def test_trunk_pixels_are_tagged_tree_where_the_trunk_is(camera: CameraModel) -> None:
    """A frame facing a trunk has TREE pixels in the columns the trunk spans, and nowhere else."""
    clean = camera.render(_level())
    k = camera.intrinsics
    half_px = k.fx * math.tan(math.asin(0.2 / 3.0))
    cols = np.flatnonzero((clean.tags == int(Tag.TREE)).any(axis=0))
    assert cols.size > 0
    assert cols.min() >= k.cx - half_px - 2 and cols.max() <= k.cx + half_px + 2
    assert cols.max() - cols.min() >= 2 * half_px - 3
    centre = clean.tags[:, int(k.cx)]
    assert np.all(centre[: int(k.cy)] == int(Tag.TREE))  # above the horizon: the trunk fills the column
    assert np.mean(clean.depth_m[:, int(k.cx)][centre == int(Tag.TREE)]) == pytest.approx(2.8, abs=0.1)


def test_surface_points_lie_on_the_surfaces_drawn(camera: CameraModel) -> None:
    """The trunk's pixels back-projected with their depth lie on the trunk's surface (within 2 cm of its
    radius, on the side facing the camera), from a pose turned and tilted towards it; no other tag
    gives points there."""
    yaw, pitch = math.radians(10.0), math.radians(8.0)
    rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    ry = np.array([[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0], [-math.sin(pitch), 0, math.cos(pitch)]])
    pose = SensorPose(EYE, rz @ ry)
    clean = camera.render(pose)
    pts = camera.surface_points(clean, [int(Tag.TREE)])
    assert len(pts) == int((clean.tags == int(Tag.TREE)).sum()) > 500
    world = pts @ pose.rotation.T + pose.position
    radial = np.hypot(world[:, 0] - TRUNK.position[0], world[:, 1] - TRUNK.position[1])
    assert np.abs(radial - TRUNK.size[0]).max() < 0.02 and (world[:, 0] < TRUNK.position[0]).all()
    assert len(camera.surface_points(clean, [int(Tag.ROCK), int(Tag.BUSH)])) == 0


def test_ground_and_sky_fill_the_rest(camera: CameraModel) -> None:
    """Below the horizon the ground (at its analytic depth), above it the sky (tag -1, infinite depth)."""
    clean = camera.render(_level())
    k = camera.intrinsics
    col = 20  # away from the trunk
    v = np.arange(k.height)
    below = v + 0.5 > k.cy + 1
    above = v + 0.5 < k.cy - 1
    assert np.all(clean.tags[below, col] == int(Tag.GROUND))
    assert np.all(clean.tags[above, col] == -1)
    expected = EYE[2] * k.fy / (v[below] + 0.5 - k.cy)
    assert np.allclose(clean.depth_m[below, col], expected, rtol=1e-3)
    assert np.all(np.isinf(clean.depth_m[above, col]))
    sky = clean.image[above, col].astype(float)
    assert np.all(sky[:, 2] > sky[:, 0])  # blue sky


@pytest.mark.parametrize("renderer", RENDERERS)
def test_ground_is_in_front_of_buried_geometry(renderer: str) -> None:
    """The analytic ground hides the part of an object below z = 0 (depth test against the renderer)."""
    client = direct_client()
    try:
        rock = WorldObject(Tag.ROCK, "sphere", (2.0, 0.0, -0.3), (0.5, 0.0, 0.0))
        cam = CameraModel(build_world(client, World((rock,))), CameraConfig(renderer=renderer))
        pitched = SensorPose(EYE, np.array([[math.cos(0.4), 0.0, math.sin(0.4)], [0.0, 1.0, 0.0],
                                             [-math.sin(0.4), 0.0, math.cos(0.4)]]))
        clean = cam.render(pitched)
        rock_px = clean.tags == int(Tag.ROCK)
        assert rock_px.any()
        # every rock pixel lies where the ray meets the rock above the ground
        v, u = np.nonzero(rock_px)
        k = cam.intrinsics
        rays = np.stack([np.ones(len(u)), -(u + 0.5 - k.cx) / k.fx, -(v + 0.5 - k.cy) / k.fy], axis=1)
        world = rays @ pitched.rotation.T
        z = EYE[2] + clean.depth_m[v, u] * world[:, 2]
        assert np.all(z > -0.02)
    finally:
        client.disconnect()


def test_render_is_deterministic(camera: CameraModel) -> None:
    """The same pose renders the same image, tags and depth."""
    a, b = camera.render(_level()), camera.render(_level())
    assert np.array_equal(a.image, b.image) and np.array_equal(a.tags, b.tags)


def test_frustum_culling_changes_no_pixel() -> None:
    """Trees all round the camera, in 6 m tiles: looking along +x leaves the tiles behind out of the
    frame, and the image, tags and depth equal those of the same frame with every tile drawn; turning
    round draws them again."""
    trees = tuple(
        WorldObject(Tag.TREE, "cylinder", (x, y, 1.5), (0.15, 3.0, 0.0), rgba=(0.4, 0.26, 0.13, 1.0))
        for x in (-14.0, -8.0, -2.5, 2.5, 8.0, 14.0) for y in (-9.0, -3.0, 3.0, 9.0)
    )
    client = direct_client()
    try:
        built = build_world(client, World(trees))
        cam = CameraModel(built, CameraConfig(renderer="tinyrenderer"))
        forward, back = _level(), SensorPose(EYE, np.diag([-1.0, -1.0, 1.0]))
        culled_view = cam.render(forward)
        culled = built.visual_culled.copy()
        assert 0 < culled.sum() < len(culled)
        box = built.visual_boxes
        assert np.all(culled[box[:, 1, 0] < EYE[0]])  # every tile behind is left out
        ahead = (box[:, 0, 0] > 5.0) & (box[:, 1, 0] < 11.0) & (np.abs(box[:, :, 1]).max(axis=1) < 4.0)
        assert ahead.any() and not np.any(culled[ahead])  # the trees 8 m ahead are drawn
        back_view = cam.render(back)
        assert np.any(culled & ~built.visual_culled)  # turning round draws the tiles behind again
        assert np.any(back_view.tags == int(Tag.TREE))
        for body, rgba in zip(built.visual_bodies, built.visual_rgba, strict=True):
            client.changeVisualShape(body, -1, rgbaColor=list(rgba))
        built.visual_culled[:] = False
        cam._cull = lambda eye, rot: None  # type: ignore[method-assign]
        full_view = cam.render(forward)
        assert np.array_equal(culled_view.image, full_view.image)
        assert np.array_equal(culled_view.tags, full_view.tags)
        assert np.array_equal(culled_view.depth_m, full_view.depth_m)
    finally:
        client.disconnect()


def test_low_light_darkens_the_whole_frame_sky_included(camera: CameraModel) -> None:
    """Under a low light level the captured frame is darker everywhere, the sky as well."""
    mount = MountPose(z=0.5)
    bright = camera.capture(_level(), mount, 0.0, SensorConditions(1.0), np.random.default_rng(0))
    dark = camera.capture(_level(), mount, 0.0, SensorConditions(0.1), np.random.default_rng(0))
    sky = bright.clean.tags == -1
    assert dark.frame.image[sky].mean() < 0.5 * bright.frame.image[sky].mean()
    assert dark.frame.image.mean() < 0.5 * bright.frame.image.mean()
    assert dark.exposure_s > bright.exposure_s
    assert bright.frame.intrinsics == camera.intrinsics and bright.frame.mount == mount


def test_clean_camera_returns_the_render(camera: CameraModel) -> None:
    """Without corruption the frame is the clean render."""
    clean_cam = CameraModel(camera.built, replace(CameraConfig(), corruption=None))
    cap = clean_cam.capture(_level(), MountPose(), 1.0, SensorConditions(0.1), np.random.default_rng(0))
    assert np.array_equal(cap.frame.image, cap.clean.image)


def test_period_follows_the_physics_step() -> None:
    """The default 0.066 s period suits the 2 ms step; the 10 ms step gets 0.07 s; latency stays 0.03 s."""
    assert CameraConfig.for_physics_step(0.002).period_s == 0.066
    ideal = CameraConfig.for_physics_step(0.01)
    assert ideal.period_s == pytest.approx(0.07) and ideal.latency_s == pytest.approx(0.03)


def test_config_validates_fields() -> None:
    """Bad camera settings are refused with the field named."""
    with pytest.raises(WorldConfigError, match="hfov_deg"):
        CameraConfig(hfov_deg=0.0)
    with pytest.raises(WorldConfigError, match="latency_s"):
        CameraConfig(latency_s=-0.01)
    with pytest.raises(WorldConfigError, match="far_m"):
        CameraConfig(near_m=1.0, far_m=0.5)


def _mixed_world() -> World:
    """Every drawn kind of object: trunks, a rock, a bush, a plant, tall grass and hanging leaves,
    some of them at negative coordinates (where the textures repeat the other way)."""
    rgba = {t: DEFAULT_RGBA[t] for t in Tag}
    return World((
        WorldObject(Tag.TREE, "cylinder", (4.0, 1.0, 2.0), (0.25, 4.0, 0.0), rgba=rgba[Tag.TREE]),
        WorldObject(Tag.TREE, "cylinder", (7.0, -2.5, 2.5), (0.3, 5.0, 0.0), rgba=rgba[Tag.TREE]),
        WorldObject(Tag.ROCK, "sphere", (3.0, -1.2, 0.1), (0.35, 0.0, 0.0), rgba=rgba[Tag.ROCK]),
        WorldObject(Tag.BUSH, "sphere", (5.0, 2.5, 0.4), (0.6, 0.0, 0.0), rgba=rgba[Tag.BUSH]),
        WorldObject(Tag.PLANT, "cylinder", (2.5, 0.6, 0.3), (0.2, 0.6, 0.0), rgba=rgba[Tag.PLANT]),
        WorldObject(Tag.GRASS, "box", (6.0, 0.0, 0.4), (1.0, 1.5, 0.4), rgba=rgba[Tag.GRASS]),
        WorldObject(Tag.LEAVES, "box", (3.5, -0.5, 1.2), (0.05, 0.6, 0.35), yaw=0.3, rgba=rgba[Tag.LEAVES]),
    ), bounds=(-10.0, 20.0, -10.0, 10.0), seed=3)


def test_embree_renderer_draws_what_tinyrenderer_draws() -> None:
    """The ray caster and TinyRenderer, over the same bodies and from the same poses, agree on the
    tag of nearly every pixel, and where they agree, on its colour and depth."""
    client = direct_client()
    try:
        built = build_world(client, _mixed_world())
        tiny = CameraModel(built, CameraConfig(renderer="tinyrenderer"))
        ray = CameraModel(built, CameraConfig(renderer="embree"))
        for x, y, yaw in ((0.0, 0.0, 0.0), (-1.0, -3.0, 0.5), (1.0, 3.0, -0.6)):
            rot = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0],
                            [0.0, 0.0, 1.0]])
            pose = SensorPose(np.array([x, y, 0.6]), rot)
            a, b = tiny.render(pose), ray.render(pose)
            assert np.mean(a.tags == b.tags) > 0.99
            objects = (a.tags == b.tags) & (a.tags > int(Tag.GROUND))
            assert objects.sum() > 2000  # the frame sees the objects
            drawn = {int(t) for t in np.unique(a.tags[objects])}
            assert {int(Tag.TREE), int(Tag.GRASS)} <= drawn
            colour = np.abs(a.image[objects].astype(int) - b.image[objects].astype(int))
            assert colour.mean() < 1.0  # the same shading and texels (most pixels exactly)
            assert np.mean(colour.max(axis=1) == 0) > 0.9
            rel = np.abs(a.depth_m[objects] - b.depth_m[objects]) / a.depth_m[objects]
            assert np.median(rel) < 0.01  # TinyRenderer's depth buffer is quantised
    finally:
        client.disconnect()


@pytest.mark.parametrize("renderer", RENDERERS)
def test_nothing_nearer_than_the_near_plane_is_drawn(renderer: str) -> None:
    """A leaf 2-4 cm in front of the lens is clipped away (near plane 5 cm): the trunk behind it shows."""
    leaf = WorldObject(Tag.LEAVES, "box", (EYE[0] + 0.03, 0.0, EYE[2]), (0.01, 0.3, 0.3),
                       rgba=DEFAULT_RGBA[Tag.LEAVES])
    client = direct_client()
    try:
        cam = CameraModel(build_world(client, World((TRUNK, leaf))), CameraConfig(renderer=renderer))
        clean = cam.render(_level())
        k = cam.intrinsics
        assert clean.tags[int(k.cy) - 5, int(k.cx)] == int(Tag.TREE)
        assert not np.any(clean.tags == int(Tag.LEAVES))
    finally:
        client.disconnect()


@pytest.mark.parametrize("objects", [(), (TRUNK,)])
def test_a_frame_without_bodies_in_view_is_ground_and_sky(objects: tuple[WorldObject, ...]) -> None:
    """An empty world, or one whose only body is behind the camera: every pixel is ground or sky."""
    client = direct_client()
    try:
        cam = CameraModel(build_world(client, World(objects)), CameraConfig(renderer="embree"))
        clean = cam.render(SensorPose(EYE, np.diag([-1.0, -1.0, 1.0])))  # looking along -x
        assert set(np.unique(clean.tags).tolist()) == {-1, int(Tag.GROUND)}
    finally:
        client.disconnect()


def test_rays_left_out_by_the_bounds_would_have_met_nothing() -> None:
    """The ray caster traces only the pixels inside the image rectangles of the objects' bounding
    boxes; frames with every ray traced are the same, also with objects beside and behind the camera
    and one reaching across the near plane."""
    client = direct_client()
    try:
        built = build_world(client, _mixed_world())
        cam = CameraModel(built, CameraConfig(renderer="embree"))
        everything = CameraModel(built, CameraConfig(renderer="embree"))
        k = cam.intrinsics
        everything._ray_mask = lambda eye, rot: np.arange(k.width * k.height)  # type: ignore[method-assign]
        poses = [(0.0, 0.0, 0.0), (-1.0, -3.0, 0.5), (4.0, 1.5, -1.4), (6.0, 3.0, math.pi), (3.3, -0.5, 0.2)]
        left_out = []
        for x, y, yaw in poses:
            rot = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0],
                            [0.0, 0.0, 1.0]])
            pose = SensorPose(np.array([x, y, 0.6]), rot)
            left_out.append(k.width * k.height - len(cam._ray_mask(pose.position, rot)))
            a, b = cam.render(pose), everything.render(pose)
            assert np.array_equal(a.image, b.image) and np.array_equal(a.tags, b.tags)
            assert np.array_equal(a.depth_m, b.depth_m)
        assert max(left_out) > 10_000  # the bounds do leave rays out
    finally:
        client.disconnect()


def test_embree_renderer_refuses_what_it_cannot_draw() -> None:
    """Shadows and the robot's own body are TinyRenderer's alone; an unknown renderer is named."""
    with pytest.raises(WorldConfigError, match="shadows"):
        CameraConfig(renderer="embree", shadows=True)
    with pytest.raises(WorldConfigError, match="draw_robot"):
        CameraConfig(renderer="embree", draw_robot=True)
    with pytest.raises(WorldConfigError, match="renderer"):
        CameraConfig(renderer="opengl")
