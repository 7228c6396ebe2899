"""Properties of the procedural world generator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.errors import WorldConfigError
from harness.worlds.config import Band, WorldConfig
from harness.worlds.generate import CANOPY_MIN_BOTTOM_M, bottom_z_m, generate_world
from harness.worlds.objects import Tag, WorldObject

RICH = WorldConfig(
    seed=5, bounds=(-5.0, 20.0, -8.0, 8.0), tree_density=3.0, rock_density=2.0, bush_density=2.0,
    plant_density=4.0, grass_patches=4, hanging_leaves=10, keep_out=((0.0, 0.0), (15.0, 0.0)),
    keep_out_radius_m=2.0,
    bands=(Band("plants", (8.0, -3.0), (8.0, 3.0), width_m=2.0, spacing_m=0.4, jitter_m=0.05),
           Band("trees", (12.0, -6.0), (12.0, 6.0), spacing_m=2.0),
           Band("leaves", (4.0, -2.0), (4.0, 2.0), spacing_m=0.8, lower_edge_m=(0.4, 0.5))),
)


def _box_outline(obj: WorldObject, n: int = 9) -> np.ndarray:
    u = np.linspace(-1.0, 1.0, n)
    gu, gv = np.meshgrid(u * obj.size[0], u * obj.size[1])
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    return np.stack([obj.position[0] + c * gu - s * gv, obj.position[1] + s * gu + c * gv], -1).reshape(-1, 2)


def test_same_seed_same_world() -> None:
    """Generating the same configuration twice gives the identical world."""
    assert generate_world(RICH) == generate_world(RICH)


def test_different_seed_different_world() -> None:
    """Another seed moves the scattered objects."""
    a, b = generate_world(RICH), generate_world(WorldConfig(**{**RICH.__dict__, "seed": 6}))
    assert a.objects != b.objects
    assert a.seed == 5 and b.seed == 6


def test_nothing_but_canopies_enters_keep_out() -> None:
    """No object below the canopy height overlaps a keep-out disc."""
    world = generate_world(RICH)
    keep = np.asarray(RICH.keep_out)
    for obj in world.objects:
        if bottom_z_m(obj) >= CANOPY_MIN_BOTTOM_M:
            continue
        if obj.shape == "box":
            pts = _box_outline(obj)
            d = np.min(np.linalg.norm(pts[:, None, :] - keep[None], axis=-1))
            assert d >= RICH.keep_out_radius_m - 1e-9, obj
        else:
            d = np.min(np.linalg.norm(keep - obj.position[:2], axis=1))
            assert d >= RICH.keep_out_radius_m + obj.size[0] - 1e-9, obj


def test_objects_inside_bounds() -> None:
    """Every object's centre lies within the world's bounds."""
    world = generate_world(RICH)
    x0, x1, y0, y1 = world.bounds
    assert all(x0 <= o.position[0] <= x1 and y0 <= o.position[1] <= y1 for o in world.objects)


def test_classes_have_their_shapes_sizes_and_colours() -> None:
    """Trees have canopies above 2.5 m, bushes are dark and round, plants light, tall and thin, leaves low."""
    world = generate_world(RICH)
    by = {t: [o for o in world.objects if o.tag is t] for t in Tag}
    trunks = [o for o in by[Tag.TREE] if o.shape == "cylinder"]
    canopies = [o for o in by[Tag.TREE] if o.shape == "sphere"]
    assert trunks and len(trunks) == len(canopies)
    assert all(0.1 <= o.size[0] <= 0.3 for o in trunks)
    assert all(o.position[2] - o.size[0] >= CANOPY_MIN_BOTTOM_M for o in canopies)
    bushes, plants = by[Tag.BUSH], by[Tag.PLANT]
    assert bushes and all(o.shape == "sphere" for o in bushes)
    assert plants and all(o.shape == "cylinder" and o.size[1] > 5 * o.size[0] for o in plants)
    bush_rgb = np.mean([o.rgba[:3] for o in bushes], axis=0)
    plant_rgb = np.mean([o.rgba[:3] for o in plants], axis=0)
    assert np.linalg.norm(plant_rgb - bush_rgb) > 0.5  # a camera tells them apart
    assert all(o.shape == "box" and 0.6 <= 2 * o.size[2] <= 1.0 for o in by[Tag.GRASS])
    leaves = by[Tag.LEAVES]
    assert len(leaves) >= 10
    assert all(0.35 - 1e-9 <= bottom_z_m(o) <= 0.9 + 1e-9 for o in leaves)


def test_density_sets_the_mean_count() -> None:
    """The number of scattered trees averages density x area / 100 over seeds."""
    counts = []
    for seed in range(12):
        world = generate_world(WorldConfig(seed=seed, bounds=(0.0, 20.0, 0.0, 20.0), tree_density=5.0,
                                           rock_density=0.0, bush_density=0.0, plant_density=0.0))
        counts.append(sum(o.tag is Tag.TREE and o.shape == "cylinder" for o in world.objects))
    assert 15.0 <= np.mean(counts) <= 25.0


def test_bands_fill_their_strips() -> None:
    """A plants band fills its rectangle at its pitch; a grass band is one box covering its strip."""
    config = WorldConfig(seed=1, tree_density=0.0, rock_density=0.0, bush_density=0.0, plant_density=0.0,
                         bands=(Band("plants", (5.0, -2.0), (5.0, 2.0), width_m=1.2, spacing_m=0.4),
                                Band("grass", (10.0, -3.0), (10.0, 3.0), width_m=2.0, height_m=(0.9, 0.9))))
    world = generate_world(config)
    plants = [o for o in world.objects if o.tag is Tag.PLANT]
    assert len(plants) == 10 * 3
    xy = np.array([o.position[:2] for o in plants])
    assert np.all(np.abs(xy[:, 0] - 5.0) <= 0.6) and np.all(np.abs(xy[:, 1]) <= 2.0)
    (grass,) = [o for o in world.objects if o.tag is Tag.GRASS]
    assert grass.position[:2] == pytest.approx((10.0, 0.0))
    assert sorted(grass.size[:2]) == pytest.approx([1.0, 3.0]) and grass.size[2] == pytest.approx(0.45)


def test_scattered_obstacles_avoid_pliable_bands() -> None:
    """Scattered trees, bushes and rocks keep out of the plants band (its route stays pliable only)."""
    world = generate_world(WorldConfig(seed=2, bounds=(0.0, 10.0, -5.0, 5.0), tree_density=30.0,
                                       bands=(Band("plants", (5.0, -5.0), (5.0, 5.0), width_m=2.0),)))
    for o in world.objects:
        if o.tag in (Tag.TREE, Tag.BUSH, Tag.ROCK) and bottom_z_m(o) < 1.0:
            assert abs(o.position[0] - 5.0) >= 1.0, o


def test_feature_in_keep_out_is_an_error() -> None:
    """An explicit feature placed inside a keep-out disc is a configuration error naming it."""
    config = WorldConfig(keep_out=((0.0, 0.0),),
                         features=(WorldObject(Tag.ROCK, "sphere", (0.5, 0.0, 0.1), (0.3, 0.0, 0.0)),))
    with pytest.raises(WorldConfigError, match=r"features\[0\]"):
        generate_world(config)
