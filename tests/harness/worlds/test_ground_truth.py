"""Properties of the ground-truth labeller, the obstacle index and the condition helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.errors import WorldConfigError
from harness.worlds.config import WorldConfig
from harness.worlds.generate import generate_world
from harness.worlds.ground_truth import (
    Footprint,
    StuckDetector,
    StuckParams,
    WorldIndex,
    collides,
    extrapolate,
    grass_ahead,
    in_grass,
    label_candidates,
    leaf_occlusion,
    route_exists,
)
from harness.worlds.objects import Tag, WorldObject
from harness.worlds.world import World

BOUNDS = (-10.0, 30.0, -10.0, 10.0)


def _world(*objects: WorldObject) -> World:
    return World(objects=tuple(objects), bounds=BOUNDS)


def _trunk(x: float, y: float, r: float) -> WorldObject:
    return WorldObject(Tag.TREE, "cylinder", (x, y, 2.0), (r, 4.0, 0.0))


# ------------------------------------------------------------------------------------ extrapolation


def test_straight_extrapolation_matches_closed_form() -> None:
    """With w = 0 the poses advance by v t along the heading, the yaw unchanged."""
    poses = extrapolate((1.0, 2.0, 0.5), np.array([[0.8, 0.0]]), horizon=10, step_dt_s=0.3)
    t = 0.3 * np.arange(1, 11)
    assert poses.shape == (1, 10, 3)
    np.testing.assert_allclose(poses[0, :, 0], 1.0 + 0.8 * t * math.cos(0.5), atol=1e-12)
    np.testing.assert_allclose(poses[0, :, 1], 2.0 + 0.8 * t * math.sin(0.5), atol=1e-12)
    np.testing.assert_allclose(poses[0, :, 2], 0.5, atol=1e-12)


def test_turning_extrapolation_matches_circular_arc() -> None:
    """With w != 0 the poses lie on the circle of radius v / w: x = x0 + v/w (sin(th0 + wt) - sin th0)."""
    v, w, th0 = 1.2, -0.7, 2.8
    cands = np.array([[v, w], [0.0, 1.0]])
    poses = extrapolate((0.5, -1.0, th0), cands, horizon=10, step_dt_s=0.3, substeps=3)
    t = 0.1 * np.arange(1, 31)
    x = 0.5 + v / w * (np.sin(th0 + w * t) - math.sin(th0))
    y = -1.0 - v / w * (np.cos(th0 + w * t) - math.cos(th0))
    np.testing.assert_allclose(poses[0, :, 0], x, atol=1e-12)
    np.testing.assert_allclose(poses[0, :, 1], y, atol=1e-12)
    yaw = np.angle(np.exp(1j * (th0 + w * t)))
    np.testing.assert_allclose(np.angle(np.exp(1j * (poses[0, :, 2] - yaw))), 0.0, atol=1e-12)
    np.testing.assert_allclose(poses[1, :, :2], [[0.5, -1.0]] * 30, atol=1e-12)  # turning in place


def test_tiny_turn_rate_is_continuous_with_straight_line() -> None:
    """A yaw rate of 1e-12 rad/s gives the straight-line poses (no division by w)."""
    a = extrapolate((0.0, 0.0, 0.3), np.array([[1.0, 1e-12]]))
    b = extrapolate((0.0, 0.0, 0.3), np.array([[1.0, 0.0]]))
    assert np.all(np.isfinite(a))
    np.testing.assert_allclose(a, b, atol=1e-9)


# ---------------------------------------------------------------------------------------- labeller


def test_open_ground_labels_all_ones() -> None:
    """On open ground every candidate is traversable at every step."""
    index = WorldIndex(_world())
    cands = np.array([[v, w] for v in (0.0, 0.5, 1.0, 1.5) for w in (-1.0, -0.3, 0.0, 0.3, 1.0)])
    labels = label_candidates(index, (0.0, 0.0, 0.0), cands)
    assert labels.dtype == np.float32 and labels.shape == (20, 10)
    assert np.all(labels == 1.0)


def test_trunk_ahead_fails_from_the_contact_step() -> None:
    """A trunk whose near side is 1.85 m ahead of the body's front is hit during step 5 at 1 m/s."""
    # front of the footprint at x + 0.6; trunk x=2.05, r=0.2: contact when x > 1.25, t > 1.25 s, step 5
    index = WorldIndex(_world(_trunk(2.05, 0.0, 0.2)))
    labels = label_candidates(index, (0.0, 0.0, 0.0), np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 0.0]]))
    np.testing.assert_array_equal(labels[0], [1, 1, 1, 1, 0, 0, 0, 0, 0, 0])
    assert labels[1].min() == 1.0  # turning away at 1 rad/s clears it
    assert np.all(labels[2] == 1.0)  # standing still


def test_substeps_never_skip_a_thin_trunk() -> None:
    """A thin trunk that fits between two step-end footprints is still caught by the sub-step checks."""
    # at 5 m/s the step-end footprints cover x in [0.9, 2.1] and [2.4, 3.6]; the trunk spans [2.15, 2.35]
    index = WorldIndex(_world(_trunk(2.25, 0.0, 0.1)))
    cand = np.array([[5.0, 0.0]])
    coarse = label_candidates(index, (0.0, 0.0, 0.0), cand, substeps=1)
    assert np.all(coarse == 1.0)  # what a labeller without sub-steps would wrongly report
    fine = label_candidates(index, (0.0, 0.0, 0.0), cand)
    np.testing.assert_array_equal(fine[0], [1, 0, 0, 0, 0, 0, 0, 0, 0, 0])


def test_pliable_vegetation_and_canopies_are_walked_through() -> None:
    """Grass, pliable plants, hanging leaves and a canopy high above leave the labels at one."""
    world = _world(
        WorldObject(Tag.GRASS, "box", (2.0, 0.0, 0.45), (1.0, 2.0, 0.45)),
        WorldObject(Tag.PLANT, "cylinder", (1.5, 0.1, 0.7), (0.08, 1.4, 0.0)),
        WorldObject(Tag.PLANT, "cylinder", (2.5, -0.1, 0.7), (0.08, 1.4, 0.0)),
        WorldObject(Tag.LEAVES, "box", (3.0, 0.0, 1.0), (0.5, 0.05, 0.6)),
        WorldObject(Tag.TREE, "sphere", (2.0, 0.0, 4.0), (1.4, 0.0, 0.0)),
    )
    labels = label_candidates(WorldIndex(world), (0.0, 0.0, 0.0), np.array([[1.0, 0.0], [1.5, 0.2]]))
    assert np.all(labels == 1.0)


def test_rock_ahead_gives_zeros() -> None:
    """A low, partly buried rock on the path fails the candidate from the step of contact on."""
    rock = WorldObject(Tag.ROCK, "sphere", (1.5, 0.0, -0.1), (0.35, 0.0, 0.0))  # 0.34 m wide at the ground
    labels = label_candidates(WorldIndex(_world(rock)), (0.0, 0.0, 0.0), np.array([[1.0, 0.0]]))
    # contact when x + 0.6 > 1.5 - sqrt(0.35^2 - 0.1^2) = 1.165, t > 0.565 s: step 2
    np.testing.assert_array_equal(labels[0], [1, 0, 0, 0, 0, 0, 0, 0, 0, 0])


def test_leaving_bounds_and_starting_in_collision_fail() -> None:
    """Leaving the world's bounds is a failure, and a start pose in collision labels everything zero."""
    world = World(objects=(_trunk(0.0, 0.0, 0.2),), bounds=(-5.0, 2.0, -5.0, 5.0))
    index = WorldIndex(world)
    out = label_candidates(index, (-3.0, 0.0, 0.0), np.array([[1.0, 0.0], [1.0, 0.0]]))
    assert out[0, 0] == 1.0 and out[0, -1] == 0.0
    start_hit = label_candidates(index, (0.0, 0.0, 0.0), np.array([[0.0, 0.0]]))
    assert np.all(start_hit == 0.0)
    off_y = label_candidates(index, (-3.0, 3.0, math.pi / 2), np.array([[1.0, 0.0]]))
    # body's left edge (y + 0.6 along the heading) leaves y = 5 when y > 4.4: t > 1.4 s, step 5
    np.testing.assert_array_equal(off_y[0], [1, 1, 1, 1, 0, 0, 0, 0, 0, 0])


# ------------------------------------------------------------------------------------- index vs brute


def _rect(cx: float, cy: float, hx: float, hy: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return np.array([cx, cy]) + local @ np.array([[c, s], [-s, c]])


def _inside(poly: np.ndarray, p: np.ndarray) -> bool:
    edges = np.roll(poly, -1, axis=0) - poly
    cross = edges[:, 0] * (p[1] - poly[:, 1]) - edges[:, 1] * (p[0] - poly[:, 0])
    return bool(np.all(cross > 0) or np.all(cross < 0))


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * (b - a))))


def _segments_cross(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))
    return (orient(a, b, c) * orient(a, b, d) < 0) and (orient(c, d, a) * orient(c, d, b) < 0)


def _brute_overlap(obj: WorldObject, pose: np.ndarray, fp: Footprint, grow: float) -> bool:
    """Independent check: polygon/circle intersection of the object's slice below the body's top."""
    a, b = fp.half_extents_m
    body = _rect(pose[0], pose[1], a + grow, b + grow, pose[2])
    x, y, z = obj.position
    if obj.shape == "box":
        if z + obj.size[2] <= 0.0 or z - obj.size[2] >= fp.height_m:
            return False
        other = _rect(x, y, obj.size[0], obj.size[1], obj.yaw)
        if any(_inside(body, q) for q in other) or any(_inside(other, q) for q in body):
            return True
        return any(_segments_cross(body[i], body[(i + 1) % 4], other[j], other[(j + 1) % 4])
                   for i in range(4) for j in range(4))
    if obj.shape == "cylinder":
        if z + obj.size[1] / 2 <= 0.0 or z - obj.size[1] / 2 >= fp.height_m:
            return False
        r = obj.size[0]
    else:
        zs = np.linspace(0.0, fp.height_m, 2001)
        r2 = obj.size[0] ** 2 - (zs - z) ** 2
        if np.max(r2) <= 0.0:
            return False
        r = math.sqrt(np.max(r2))
    centre = np.array([x, y])
    if _inside(body, centre):
        return True
    return min(_seg_dist(centre, body[i], body[(i + 1) % 4]) for i in range(4)) < r


def test_index_agrees_with_brute_force() -> None:
    """The grid index finds an overlap at exactly the random poses where a brute-force polygon check does."""
    config = WorldConfig(seed=11, bounds=(0.0, 12.0, 0.0, 12.0), tree_density=8.0, rock_density=8.0,
                         bush_density=6.0, plant_density=0.0)
    world = generate_world(config)
    fp = Footprint()
    index = WorldIndex(world, fp)
    rng = np.random.default_rng(3)
    poses = np.stack([rng.uniform(0.0, 12.0, 400), rng.uniform(0.0, 12.0, 400), rng.uniform(-4, 4, 400)], 1)
    got = index.first_hits(poses)
    checked = 0
    for pose, hit in zip(poses, got, strict=True):
        solid = [(i, o) for i, o in enumerate(world.objects) if o.tag is not Tag.PLANT]
        lo = [i for i, o in solid if _brute_overlap(o, pose, fp, -1e-6)]
        hi = [i for i, o in solid if _brute_overlap(o, pose, fp, 1e-6)]
        if lo != hi:
            continue  # touching within 1e-6 m: either answer is right
        checked += 1
        assert hit == (lo[0] if lo else -1), (pose, lo, hit)
    assert checked >= 390
    assert np.mean(got >= 0) > 0.2  # the sample does exercise overlaps


def test_collides_names_the_class() -> None:
    """collides returns the tag of the touched non-pliable object, None when clear or in pliable plants."""
    world = _world(WorldObject(Tag.BUSH, "sphere", (1.0, 0.0, 0.4), (0.5, 0.0, 0.0)),
                   WorldObject(Tag.PLANT, "cylinder", (5.0, 0.0, 0.6), (0.1, 1.2, 0.0)))
    index = WorldIndex(world)
    assert collides(index, 0.0, 0.0, 0.0) is Tag.BUSH
    assert collides(index, 5.0, 0.0, 0.0) is None
    assert collides(index, -3.0, 0.0, 0.0) is None


# ---------------------------------------------------------------------------------------- episodes


def test_stuck_after_window_without_progress() -> None:
    """Commanded 0.5 m/s without moving is stuck after 5 s, not before; moving or idling never is."""
    det = StuckDetector(StuckParams())
    flags = [det.update(0.1 * i, 1.0, 2.0, 0.5) for i in range(61)]
    assert not any(flags[:50]) and all(flags[50:])
    moving = StuckDetector()
    assert not any(moving.update(0.1 * i, 0.05 * i, 0.0, 0.5) for i in range(100))
    idle = StuckDetector()
    assert not any(idle.update(0.1 * i, 0.0, 0.0, 0.1) for i in range(100))
    det.update(6.1, 1.0, 2.0, 0.0)  # a stop command restarts the window
    assert not det.update(6.2, 1.0, 2.0, 0.5)


def test_stuck_params_validated() -> None:
    """A non-positive stuck window is refused, naming the field."""
    with pytest.raises(WorldConfigError, match="window_s"):
        StuckParams(window_s=0.0)


def test_footprint_validated() -> None:
    """A negative footprint margin is refused, naming the field."""
    with pytest.raises(WorldConfigError, match="margin_m"):
        Footprint(margin_m=-0.1)


# -------------------------------------------------------------------------------------- conditions


def test_leaf_occlusion_model() -> None:
    """Leaves cover the lens fully from inside, half at 0.2 m ahead, nothing at 0.4 m or behind the lens."""
    leaves = WorldObject(Tag.LEAVES, "box", (2.0, 0.0, 1.0), (0.05, 0.6, 0.6))  # faces x, lower edge 0.4 m
    world = _world(leaves)
    fwd = (1.0, 0.0, 0.0)
    assert leaf_occlusion(world, (2.0, 0.0, 0.6), fwd) == 1.0
    assert leaf_occlusion(world, (1.75, 0.0, 0.6), fwd) == pytest.approx(0.5)
    assert leaf_occlusion(world, (1.5, 0.0, 0.6), fwd) == 0.0
    assert leaf_occlusion(world, (2.25, 0.0, 0.6), fwd) == 0.0  # just walked through, looking away
    index = WorldIndex(world)
    assert leaf_occlusion(index, (1.85, 0.0, 0.6), fwd) == pytest.approx(0.75)
    assert leaf_occlusion(world, (1.85, 0.0, 0.2), fwd) < 0.75  # below the curtain, seen at an angle


def test_grass_queries() -> None:
    """in_grass is true inside a yawed patch only; grass_ahead is the fraction of the segment in it."""
    # yawed by 90 deg: x from 1 to 5 m, y from -1 to 1 m
    grass = WorldObject(Tag.GRASS, "box", (3.0, 0.0, 0.4), (1.0, 2.0, 0.4), yaw=math.pi / 2)
    world = _world(grass)
    assert in_grass(world, (4.8, 0.0)) and not in_grass(world, (3.0, 1.5))
    index = WorldIndex(world)
    assert grass_ahead(index, (-2.0, 0.0, 0.0), 2.0) == 0.0
    assert grass_ahead(index, (-2.0, 0.0, 0.0), 8.0) == pytest.approx(0.5, abs=0.02)
    assert grass_ahead(index, (3.0, 0.0, math.pi), 1.0) == 1.0


def test_route_exists_through_gap_only_when_wide_enough() -> None:
    """A wall of trunks with a 0.8 m gap lets a 0.35 m disc through but not a 0.45 m one."""
    side = 0.55 + 0.3 * np.arange(33)  # touching trunks of r 0.15 from |y| = 0.55 out: a 0.8 m gap
    ys = np.concatenate([side, -side])
    world = World(objects=tuple(_trunk(5.0, float(y), 0.15) for y in ys), bounds=(0.0, 10.0, -10.0, 10.0))
    index = WorldIndex(world)
    assert route_exists(index, (1.0, 0.0), (9.0, 0.0), 0.35)
    assert not route_exists(index, (1.0, 0.0), (9.0, 0.0), 0.45)
    with pytest.raises(WorldConfigError, match="radius_m"):
        index.disc_hits(np.zeros((1, 2)), 5.0)


def test_bad_labeller_inputs_are_refused() -> None:
    """Badly shaped or non-finite candidates, a zero horizon or zero sub-steps raise WorldConfigError."""
    index = WorldIndex(_world())
    with pytest.raises(WorldConfigError, match="candidates"):
        label_candidates(index, (0.0, 0.0, 0.0), np.array([1.0, 0.0, 0.5]))
    with pytest.raises(WorldConfigError, match="candidates"):
        label_candidates(index, (0.0, 0.0, 0.0), np.array([[np.nan, 0.0]]))
    with pytest.raises(WorldConfigError, match="horizon"):
        label_candidates(index, (0.0, 0.0, 0.0), np.array([[1.0, 0.0]]), horizon=0)
    with pytest.raises(WorldConfigError, match="substeps"):
        label_candidates(index, (0.0, 0.0, 0.0), np.array([[1.0, 0.0]]), substeps=0)
