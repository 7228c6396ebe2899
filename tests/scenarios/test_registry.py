"""Properties of the scenario registry and of the layouts of Scenarios 1-4 (Section V-D)."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.errors import HarnessError, WorldConfigError
from harness.worlds.ground_truth import Footprint, WorldIndex, collides, leaf_occlusion, route_exists
from harness.worlds.objects import Tag
from scenarios.registry import (
    DATA_DIR,
    Scenario,
    UnknownScenarioError,
    get_scenario,
    load_scenario_file,
    scenario_ids,
)

FP = Footprint()
EVERY_TAG = frozenset(Tag) - {Tag.GROUND, Tag.ROBOT}


def _line(s: Scenario, step_m: float = 0.05) -> np.ndarray:
    n = math.ceil(s.goal_distance_m / step_m) + 1
    return np.linspace(s.start[:2], s.goal, n)


def test_the_four_scenarios_are_registered() -> None:
    """The registry holds one versioned scenario per paper scenario, s1 to s4."""
    ids = scenario_ids()
    assert [i.split("-")[0] for i in ids] == ["s1", "s2", "s3", "s4"]
    assert all(i.endswith("-v1") for i in ids)


@pytest.mark.parametrize("scenario_id", scenario_ids())
def test_scenario_builds_with_free_start_and_goal(scenario_id: str) -> None:
    """Each scenario builds; its start pose and goal (any heading) are collision-free and 15-25 m apart."""
    s = get_scenario(scenario_id)
    world = s.build_world()
    assert world.objects and world.seed == s.world_config.seed
    index = WorldIndex(world, FP)
    assert collides(index, *s.start) is None
    assert index.free(np.array([s.start]))[0]
    assert not index.disc_hits(np.array([s.goal]), FP.circumradius_m)[0]
    assert 15.0 <= s.goal_distance_m <= 25.0
    assert s.build_world() == world


@pytest.mark.parametrize("scenario_id", scenario_ids())
def test_scenario_goal_reachable_through_pliable_vegetation(scenario_id: str) -> None:
    """A robot turning freely (disc of its circumradius) reaches the goal touching only pliable vegetation."""
    s = get_scenario(scenario_id)
    index = WorldIndex(s.build_world(), FP)
    assert route_exists(index, s.start[:2], s.goal, FP.circumradius_m)


def test_s1_lidar_only_planner_is_blocked() -> None:
    """In s1, with every object above ground an obstacle, not even a body 0.6 m wide gets to the goal."""
    s = get_scenario("s1-trees-v1")
    world = s.build_world()
    assert route_exists(WorldIndex(world, FP), s.start[:2], s.goal, FP.circumradius_m)
    lidar_view = WorldIndex(world, FP, obstacle_tags=EVERY_TAG)
    assert not route_exists(lidar_view, s.start[:2], s.goal, FP.half_width_m)
    counts = world.tag_counts()
    assert counts["PLANT"] >= 50 and counts["BUSH"] >= 10 and counts["TREE"] >= 10


def test_s2_leaves_occlude_completely_and_partly() -> None:
    """On s2's straight line the first curtains cover the camera lens fully, the second ones partly."""
    s = get_scenario("s2-leaves-v1")
    index = WorldIndex(s.build_world(), FP)
    xs = _line(s)[:, 0]
    camera = [leaf_occlusion(index, (x + 0.5, 0.0, 0.6), (1.0, 0.0, 0.0)) for x in xs]
    lidar = [leaf_occlusion(index, (x - 0.3, 0.0, 0.75), (1.0, 0.0, 0.0)) for x in xs]
    first = [o for o, x in zip(camera, xs, strict=True) if 4.0 <= x + 0.5 <= 8.0]
    second = [o for o, x in zip(camera, xs, strict=True) if 10.0 <= x + 0.5 <= 14.0]
    assert max(first) == 1.0
    assert 0.0 < max(second) < 1.0
    assert max(lidar) == 1.0


def test_s3_grass_band_cannot_be_walked_around() -> None:
    """s3's straight line crosses tall grass, and with grass counted as an obstacle no route remains."""
    s = get_scenario("s3-grass-v1")
    world = s.build_world()
    index = WorldIndex(world, FP)
    inside = index.in_grass(_line(s))
    assert inside.mean() >= 0.15
    lidar_view = WorldIndex(world, FP, obstacle_tags=EVERY_TAG)
    assert not route_exists(lidar_view, s.start[:2], s.goal, FP.half_width_m)
    grass = [o for o in world.objects if o.tag is Tag.GRASS]
    assert max(2 * o.size[2] for o in grass) > 0.75  # taller than the LiDAR


def test_s4_is_low_light() -> None:
    """s4 runs at a light level of about 0.15."""
    s = get_scenario("s4-lowlight-v1")
    assert s.build_world().lighting.level == pytest.approx(0.15)
    assert "low_light" in s.conditions


def test_unknown_id_lists_known_ids() -> None:
    """An unknown scenario id raises an error (a HarnessError and KeyError) listing every known id."""
    with pytest.raises(UnknownScenarioError) as exc:
        get_scenario("s9-moon-v1")
    assert isinstance(exc.value, HarnessError) and isinstance(exc.value, KeyError)
    for known in scenario_ids():
        assert known in str(exc.value)


def _s1_data() -> dict[str, Any]:
    return json.loads((DATA_DIR / "s1-trees-v1.json").read_text())


def _mutated(path: Path, change: Any) -> Path:
    data = copy.deepcopy(_s1_data())
    change(data)
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("change", "field", "reason"),
    [
        (lambda d: d["world"]["bands"][0].__setitem__("kind", "lake"), "world.bands[0].kind",
         "expected one of"),
        (lambda d: d["world"].__setitem__("tree_densty", 1.0), "world.tree_densty", "unknown key"),
        (lambda d: d.__setitem__("speed", 1.0), "speed", "unknown key"),
        (lambda d: d.pop("goal"), "goal", "missing"),
        (lambda d: d.__setitem__("goal", [5.0, 0.0]), "goal", "15-25 m"),
        (lambda d: d.__setitem__("start", [0.0, 0.0]), "start", "3 finite numbers"),
        (lambda d: d["world"].__setitem__("grass_height_m", [1.2, 0.4]), "world.grass_height_m",
         "min <= max"),
        (lambda d: d["world"]["lighting"].__setitem__("level", 2.0) if "lighting" in d["world"]
         else d["world"].__setitem__("lighting", {"level": 2.0}), "world.lighting.level", "(0, 1]"),
        (lambda d: d.__setitem__("conditions", ["fog"]), "conditions[0]", "expected one of"),
        (lambda d: d.__setitem__("id", "scenario one"), "id", "versioned id"),
    ],
)
def test_malformed_file_error_names_file_field_and_reason(tmp_path: Path, change: Any, field: str,
                                                          reason: str) -> None:
    """A malformed scenario file raises WorldConfigError naming the file, the field and the reason."""
    path = _mutated(tmp_path / "bad.json", change)
    with pytest.raises(WorldConfigError) as exc:
        load_scenario_file(path)
    assert exc.value.owner == str(path)
    assert exc.value.field == field
    assert reason in exc.value.reason
    assert str(path) in str(exc.value) and field in str(exc.value)


def test_invalid_json_names_line(tmp_path: Path) -> None:
    """A file that is not JSON is reported with the file and the line of the syntax error."""
    path = tmp_path / "broken.json"
    path.write_text('{\n  "id": "s1-x-v1",\n  "title": \n}\n')
    with pytest.raises(WorldConfigError, match=r"broken\.json.*line 4"):
        load_scenario_file(path)


def test_shipped_file_loads_as_registered() -> None:
    """Loading a shipped file directly gives the registered scenario."""
    assert load_scenario_file(DATA_DIR / "s3-grass-v1.json") == get_scenario("s3-grass-v1")


def test_start_inside_an_object_is_refused(tmp_path: Path) -> None:
    """A scenario whose zero keep-out radius lets a rock sit on the start fails to build, naming start."""
    def change(d: dict[str, Any]) -> None:
        d["world"]["keep_out_radius_m"] = 0.0
        d["world"]["features"] = [{"tag": "ROCK", "shape": "sphere", "position": [0.3, 0.0, 0.1],
                                   "size": [0.3, 0.0, 0.0]}]
    scenario = load_scenario_file(_mutated(tmp_path / "rock.json", change))
    with pytest.raises(WorldConfigError) as exc:
        scenario.build_world()
    assert exc.value.field == "start"
