"""Properties of the world tessellation and the PyBullet bodies built from it."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest

from harness.errors import WorldConfigError
from harness.physics import direct_client
from harness.worlds.build import BuildConfig, build_world, contains, primitive_triangles, tessellate
from harness.worlds.objects import Tag, WorldObject
from harness.worlds.world import World

OBJECTS = (
    WorldObject(Tag.TREE, "cylinder", (3.0, 1.0, 2.0), (0.2, 4.0, 0.0)),
    WorldObject(Tag.ROCK, "box", (2.0, -2.0, 0.2), (0.4, 0.3, 0.2), yaw=0.5),
    WorldObject(Tag.BUSH, "sphere", (-2.0, 2.0, 0.4), (0.5, 0.0, 0.0)),
    WorldObject(Tag.PLANT, "cylinder", (-1.0, -2.0, 0.4), (0.25, 0.8, 0.0)),
    WorldObject(Tag.GRASS, "box", (5.0, -3.0, 0.4), (1.0, 0.5, 0.4), yaw=0.3),
    WorldObject(Tag.LEAVES, "box", (0.0, 4.0, 1.5), (0.3, 0.8, 0.3)),
)
WORLD = World(OBJECTS, seed=11)


@pytest.mark.parametrize("index", range(len(OBJECTS)))
def test_triangles_face_outward_and_enclose_the_primitive(index: int) -> None:
    """Every triangle of a primitive faces away from its centre and lies on its surface."""
    obj = OBJECTS[index]
    tris = primitive_triangles(obj).astype(np.float64)
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    centroid = tris.mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", n, centroid - np.asarray(obj.position)) > 0)
    # vertices lie on the surface: slightly grown, the primitive contains them; shrunk, it does not
    grown = WorldObject(obj.tag, obj.shape, obj.position, tuple(s * 1.001 for s in obj.size), obj.yaw)
    shrunk = WorldObject(obj.tag, obj.shape, obj.position, tuple(s * 0.95 for s in obj.size), obj.yaw)
    v = tris.reshape(-1, 3)
    assert contains(grown, v).all() and not contains(shrunk, v).any()


def test_tessellation_carries_tags_and_object_indices() -> None:
    """Each triangle names its object and that object's tag; triangle counts follow the settings."""
    cfg = BuildConfig(cylinder_segments=12, sphere_subdivisions=1)
    mesh = tessellate(WORLD, cfg)
    s = mesh.surfaces
    for i, obj in enumerate(OBJECTS):
        mine = s.object_index == i
        assert np.all(s.tag[mine] == int(obj.tag))
        expected = {"box": 12, "cylinder": 4 * 12, "sphere": 80}[obj.shape]
        assert np.count_nonzero(mine) == expected
    assert set(np.unique(mesh.blades.object_index)) == {4}
    assert np.all(mesh.blades.tag == int(Tag.GRASS))


def test_grass_blades_fill_the_volume_and_are_seeded() -> None:
    """Blades stand inside their grass volume, about density x area of them, the same for the same seed."""
    cfg = BuildConfig(grass_blades_per_m2=50.0)
    mesh = tessellate(WORLD, cfg)
    grass = OBJECTS[4]
    blades = mesh.blades.triangles.reshape(-1, 3)
    grown = WorldObject(grass.tag, grass.shape, grass.position, (1.3, 0.8, 0.4001), grass.yaw)
    assert contains(grown, blades).all()  # tips may lean a little beyond the footprint
    assert len(mesh.blades) == 2 * round(50.0 * 4 * 1.0 * 0.5)
    again = tessellate(WORLD, cfg)
    other = tessellate(World(OBJECTS, seed=12), cfg)
    assert np.array_equal(mesh.blades.triangles, again.blades.triangles)
    assert not np.array_equal(mesh.blades.triangles, other.blades.triangles)


def test_contains_tests_each_shape() -> None:
    """Point-in-primitive tests agree with the shapes' definitions (yaw included)."""
    box = OBJECTS[1]
    c, s = math.cos(0.5), math.sin(0.5)
    inside = np.array([[2.0 + 0.35 * c, -2.0 + 0.35 * s, 0.2]])  # along the box's own x axis
    outside = np.array([[2.0 - 0.35 * s, -2.0 + 0.35 * c, 0.2]])  # along its y axis (half 0.3)
    assert contains(box, inside).all() and not contains(box, outside).any()
    assert contains(OBJECTS[0], np.array([[3.1, 1.1, 3.9]])).all()
    assert not contains(OBJECTS[0], np.array([[3.0, 1.0, 4.1]])).any()
    assert contains(OBJECTS[2], np.array([[-2.0, 2.0, 0.85]])).all()


def _drop_ball(x: float, y: float) -> float:
    """Drop a ball onto the built world at (x, y); its height after one second."""
    client = direct_client()
    try:
        build_world(client, WORLD)
        client.setGravity(0.0, 0.0, -9.81)
        shape = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=0.05)
        ball = client.createMultiBody(1.0, shape, -1, [x, y, 2.0])
        for _ in range(240):
            client.stepSimulation()
        return float(client.getBasePositionAndOrientation(ball)[0][2])
    finally:
        client.disconnect()


@pytest.mark.parametrize(("index", "solid"), [(1, True), (2, True), (3, False), (4, False)])
def test_only_non_pliable_objects_collide(index: int, solid: bool) -> None:
    """A ball lands on rocks and bushes but falls through pliable plants and grass to the ground."""
    obj = OBJECTS[index]
    z = _drop_ball(obj.position[0], obj.position[1])
    top = obj.position[2] + (obj.size[0] if obj.shape == "sphere" else obj.size[2])
    if solid:
        assert z > top
    else:
        assert z == pytest.approx(0.05, abs=0.01)


def test_every_body_has_a_tag() -> None:
    """tag_of_body names every body of the client, and each object's tag appears among them."""
    client = direct_client()
    try:
        built = build_world(client, WORLD)
        ids = {client.getBodyUniqueId(i) for i in range(client.getNumBodies())}
        assert ids == set(built.tag_of_body)
        assert set(built.tag_of_body.values()) == {Tag.GROUND} | {o.tag for o in OBJECTS}
        assert {OBJECTS[i].tag for i in built.object_of_body.values()} == {Tag.TREE, Tag.ROCK, Tag.BUSH}
        built.register_robot(99)
        lut = built.segmentation_lut()
        assert lut[0] == -1 and lut[100] == int(Tag.ROBOT)
    finally:
        client.disconnect()


def test_build_config_validates_fields() -> None:
    """Bad build settings are refused with the field named."""
    with pytest.raises(WorldConfigError, match="cylinder_segments"):
        BuildConfig(cylinder_segments=2)
    with pytest.raises(WorldConfigError, match="blade_width_m"):
        BuildConfig(blade_width_m=0.0)
