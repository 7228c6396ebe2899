"""Scenarios 1-4 of the paper (Section V-D) as versioned, validated data files.

Each scenario lives in ``scenarios/data/<id>.json``::

    {"id": "s1-trees-v1", "title": "...", "description": "...",
     "start": [x, y, yaw], "goal": [x, y], "conditions": ["trees", ...],
     "world": {<WorldConfig fields>}}

An id is versioned (``s1-trees-v1``): a changed layout gets a new id next to the old one, so results
stay comparable. The world is generated from the ``world`` settings with the start and the goal
added to its keep-out points, so that neither is ever inside an object.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import HarnessError, WorldConfigError
from harness.worlds.config import WorldConfig, world_config_from_dict
from harness.worlds.generate import generate_world
from harness.worlds.ground_truth import WorldIndex
from harness.worlds.world import World

DATA_DIR = Path(__file__).resolve().parent / "data"
"""Where the scenario files live."""

CONDITIONS: tuple[str, ...] = (
    "trees", "bushes", "rocks", "pliable_plants", "tall_grass", "hanging_leaves", "camera_occlusion",
    "lidar_occlusion", "open_ground", "low_light",
)
"""Vocabulary of the conditions a scenario exercises."""

GOAL_DISTANCE_RANGE_M = (15.0, 25.0)
"""Allowed straight-line start-goal distance [m]."""

_ID_PATTERN = re.compile(r"^s[0-9]+-[a-z0-9]+(-[a-z0-9]+)*-v[0-9]+$")
_KEYS = ("id", "title", "description", "start", "goal", "conditions", "world")


class UnknownScenarioError(HarnessError, KeyError):
    """A scenario id that is not in the registry."""

    def __init__(self, scenario_id: str, known: tuple[str, ...]) -> None:
        self.scenario_id = scenario_id
        self.known = known
        super().__init__(f"unknown scenario {scenario_id!r}; known scenarios: {', '.join(known)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class Scenario:
    """A test scenario: where the robot starts, where it must go, and the world around it.

    Attributes:
        id: Versioned id, ``s<n>-<name>-v<k>``.
        title: One line.
        description: What the scenario exercises and how its layout does it.
        start: Start pose (x [m], y [m], yaw [rad]).
        goal: Goal (x, y) [m], 15-25 m from the start.
        world_config: Settings of the world (start and goal are added to its keep-out points when
            the world is built).
        conditions: The conditions exercised (words of :data:`CONDITIONS`).
    """

    id: str
    title: str
    description: str
    start: tuple[float, float, float]
    goal: tuple[float, float]
    world_config: WorldConfig
    conditions: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        owner = "Scenario"
        if not (isinstance(self.id, str) and _ID_PATTERN.match(self.id)):
            raise WorldConfigError(owner, "id", self.id, "expected a versioned id like 's1-trees-v1'")
        for name in ("title", "description"):
            value = getattr(self, name)
            if not (isinstance(value, str) and value.strip()):
                raise WorldConfigError(owner, name, value, "expected a non-empty string")
        if not (isinstance(self.start, tuple) and len(self.start) == 3
                and all(_finite(v) for v in self.start)):
            raise WorldConfigError(owner, "start", self.start, "expected finite (x, y, yaw)")
        if not (isinstance(self.goal, tuple) and len(self.goal) == 2 and all(_finite(v) for v in self.goal)):
            raise WorldConfigError(owner, "goal", self.goal, "expected finite (x, y)")
        if not isinstance(self.world_config, WorldConfig):
            raise WorldConfigError(owner, "world_config", self.world_config, "expected a WorldConfig")
        low, high = GOAL_DISTANCE_RANGE_M
        if not low <= self.goal_distance_m <= high:
            raise WorldConfigError(owner, "goal", self.goal,
                                   f"expected {low:g}-{high:g} m from the start "
                                   f"(got {self.goal_distance_m:.2f} m)")
        x0, x1, y0, y1 = self.world_config.bounds
        for name, point in (("start", self.start), ("goal", self.goal)):
            if not (x0 + 1.0 <= point[0] <= x1 - 1.0 and y0 + 1.0 <= point[1] <= y1 - 1.0):
                raise WorldConfigError(owner, name, point, "expected at least 1 m inside world.bounds")
        if not isinstance(self.conditions, tuple):
            raise WorldConfigError(owner, "conditions", self.conditions, "expected a tuple of strings")
        for i, cond in enumerate(self.conditions):
            if cond not in CONDITIONS:
                raise WorldConfigError(owner, f"conditions[{i}]", cond,
                                       f"expected one of {', '.join(CONDITIONS)}")

    @property
    def goal_distance_m(self) -> float:
        """Straight-line distance from the start to the goal [m]."""
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])

    @property
    def effective_world_config(self) -> WorldConfig:
        """The world settings with the start and the goal added to the keep-out points."""
        extra = ((self.start[0], self.start[1]), (self.goal[0], self.goal[1]))
        return replace(self.world_config, keep_out=self.world_config.keep_out + extra)

    def build_world(self) -> World:
        """Generate the scenario's world (deterministic; cached, worlds are immutable).

        Raises:
            WorldConfigError: The start pose or the goal (with any heading) is not collision-free,
                which a keep-out radius below the footprint's reach allows.
        """
        return _build(self)


@functools.lru_cache(maxsize=16)
def _build(scenario: Scenario) -> World:
    world = generate_world(scenario.effective_world_config)
    index = WorldIndex(world)
    if not index.free(np.array([scenario.start]))[0]:
        raise WorldConfigError(scenario.id, "start", scenario.start, "the start pose is not collision-free")
    if index.disc_hits(np.array([scenario.goal]), index.reach_m)[0]:
        raise WorldConfigError(scenario.id, "goal", scenario.goal, "the goal is not collision-free")
    return world


def _numbers(value: Any, n: int, owner: str, name: str) -> tuple[float, ...]:
    if not (isinstance(value, list) and len(value) == n and all(_finite(v) for v in value)):
        raise WorldConfigError(owner, name, value, f"expected a list of {n} finite numbers")
    return tuple(float(v) for v in value)


def scenario_from_dict(data: Mapping[str, Any], owner: str = "Scenario") -> Scenario:
    """A :class:`Scenario` from its JSON form (see the module docstring).

    Raises:
        WorldConfigError: A missing or unknown key, or a bad value; ``owner`` (the file) and the full
            field path (``world.bands[1].kind``) are named.
    """
    if not isinstance(data, Mapping):
        raise WorldConfigError(owner, "<root>", data, "expected a JSON object")
    for key in data:
        if key not in _KEYS:
            raise WorldConfigError(owner, key, data[key], f"unknown key; expected one of {', '.join(_KEYS)}")
    for key in ("id", "title", "description", "start", "goal", "world"):
        if key not in data:
            raise WorldConfigError(owner, key, None, "missing")
    conditions = data.get("conditions", [])
    if not (isinstance(conditions, list) and all(isinstance(c, str) for c in conditions)):
        raise WorldConfigError(owner, "conditions", conditions, "expected a list of strings")
    start = _numbers(data["start"], 3, owner, "start")
    goal = _numbers(data["goal"], 2, owner, "goal")
    world = world_config_from_dict(data["world"], owner, "world.")
    try:
        return Scenario(id=data["id"], title=data["title"], description=data["description"],
                        start=(start[0], start[1], start[2]), goal=(goal[0], goal[1]),
                        world_config=world, conditions=tuple(conditions))
    except WorldConfigError as exc:
        field = "world" if exc.field == "world_config" else exc.field
        raise WorldConfigError(owner, field, exc.value, exc.reason) from None


def load_scenario_file(path: str | Path) -> Scenario:
    """Load and validate one scenario file.

    Raises:
        WorldConfigError: The file cannot be read or parsed, or a field is malformed; the message names
            the file, the field and the reason.
    """
    path = Path(path)
    owner = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise WorldConfigError(owner, "<file>", None, f"cannot read: {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise WorldConfigError(owner, "<json>", None, f"invalid JSON at line {exc.lineno}, "
                                                      f"column {exc.colno}: {exc.msg}") from None
    return scenario_from_dict(data, owner)


@functools.lru_cache(maxsize=1)
def _registry() -> dict[str, Scenario]:
    out: dict[str, Scenario] = {}
    for path in sorted(DATA_DIR.glob("*.json")):
        scenario = load_scenario_file(path)
        if scenario.id != path.stem:
            raise WorldConfigError(str(path), "id", scenario.id, f"expected the file's name, {path.stem!r}")
        out[scenario.id] = scenario
    return out


def scenario_ids() -> tuple[str, ...]:
    """Ids of the shipped scenarios, sorted."""
    return tuple(sorted(_registry()))


def get_scenario(scenario_id: str) -> Scenario:
    """The shipped scenario ``scenario_id``.

    Raises:
        UnknownScenarioError: No such id; the message lists the known ids.
    """
    registry = _registry()
    if scenario_id not in registry:
        raise UnknownScenarioError(scenario_id, tuple(sorted(registry)))
    return registry[scenario_id]
