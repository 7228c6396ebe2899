"""Settings of a procedural outdoor world (:class:`WorldConfig`) and their JSON form.

A world is scattered vegetation at given densities, plus hand-placed content that scenario files use
to build their layouts: explicit :class:`~harness.worlds.objects.WorldObject` primitives
(``features``) and :class:`Band` strips (a band of pliable plants or tall grass across a segment, a
row of trees, bushes or rocks, a curtain of hanging leaves). Every setting is validated on
construction; a bad value raises :class:`~harness.errors.WorldConfigError` naming the field.

Heights are those that matter for the sensors of the harness' Spot: camera about 0.6 m and LiDAR
about 0.75 m above the ground, body top about 0.7 m.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Literal, get_args

from harness.errors import WorldConfigError
from harness.worlds.objects import DEFAULT_RGBA, Tag, WorldObject
from harness.worlds.world import Lighting

BandKind = Literal["plants", "grass", "trees", "bushes", "rocks", "leaves"]
BAND_KINDS: tuple[str, ...] = get_args(BandKind)

Range = tuple[float, float]
XY = tuple[float, float]

_PLACEABLE_TAGS = frozenset(Tag) - {Tag.GROUND, Tag.ROBOT}
_SHAPES = ("box", "cylinder", "sphere")


def _finite(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _check_number(owner: str, name: str, value: object, low: float, high: float) -> None:
    if not (_finite(value) and low <= value <= high):  # type: ignore[operator]
        raise WorldConfigError(owner, name, value, f"expected a number in [{low}, {high}]")


def _check_count(owner: str, name: str, value: object, high: int = 10_000) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= high:
        raise WorldConfigError(owner, name, value, f"expected an integer in [0, {high}]")


def _check_range(owner: str, name: str, value: object, low: float, high: float) -> None:
    """A ``(min, max)`` pair with ``low <= min <= max <= high`` and ``max > 0``."""
    ok = (
        isinstance(value, tuple) and len(value) == 2 and all(_finite(v) for v in value)
        and low <= value[0] <= value[1] <= high and value[1] > 0.0
    )
    if not ok:
        raise WorldConfigError(owner, name, value, f"expected (min, max) with {low} <= min <= max <= {high}")


def _check_xy(owner: str, name: str, value: object) -> None:
    if not (isinstance(value, tuple) and len(value) == 2 and all(_finite(v) for v in value)):
        raise WorldConfigError(owner, name, value, "expected a finite (x, y) pair [m]")


def check_world_object(obj: object, owner: str, name: str) -> None:
    """Raise :class:`WorldConfigError` unless ``obj`` is a well-formed placeable :class:`WorldObject`.

    Args:
        obj: The object to check.
        owner: Configuration holding it (for the message).
        name: Field name of the object (for the message), e.g. ``features[3]``.
    """
    if not isinstance(obj, WorldObject):
        raise WorldConfigError(owner, name, obj, "expected a WorldObject")
    if obj.tag not in _PLACEABLE_TAGS:
        raise WorldConfigError(owner, f"{name}.tag", obj.tag, "ground and robot are not placeable")
    if obj.shape not in _SHAPES:
        raise WorldConfigError(owner, f"{name}.shape", obj.shape, f"expected one of {', '.join(_SHAPES)}")
    if not (len(obj.position) == 3 and all(_finite(v) for v in obj.position)):
        raise WorldConfigError(owner, f"{name}.position", obj.position, "expected finite (x, y, z) [m]")
    used = {"box": 3, "cylinder": 2, "sphere": 1}[obj.shape]
    if not (len(obj.size) == 3 and all(_finite(v) for v in obj.size)
            and all(0.0 < v <= 50.0 for v in obj.size[:used])):
        raise WorldConfigError(owner, f"{name}.size", obj.size,
                               f"expected {used} dimension(s) in (0, 50] m for a {obj.shape}")
    if not _finite(obj.yaw):
        raise WorldConfigError(owner, f"{name}.yaw", obj.yaw, "expected a finite angle [rad]")
    if not (len(obj.rgba) == 4 and all(_finite(v) and 0.0 <= v <= 1.0 for v in obj.rgba)):
        raise WorldConfigError(owner, f"{name}.rgba", obj.rgba, "expected four numbers in [0, 1]")


@dataclass(frozen=True)
class Band:
    """A strip of hand-placed vegetation along the segment ``start -> end``.

    Kinds:
        - ``plants``: pliable plants on a jittered grid of pitch ``spacing_m`` filling the
          ``length x width_m`` rectangle (a band across a path makes a LiDAR wall that a robot can walk
          through);
        - ``grass``: one tall-grass volume (a GRASS box) covering the rectangle;
        - ``trees``, ``bushes``, ``rocks``: a row, one item every ``spacing_m`` along the segment,
          offset across it uniformly within ``width_m`` (``0``: on the line);
        - ``leaves``: hanging-leaf curtains every ``spacing_m``, facing across the segment.

    Attributes:
        kind: One of the kinds above.
        start: Start of the centre line (x, y) [m].
        end: End of the centre line (x, y) [m].
        width_m: Full width across the centre line [m].
        spacing_m: Pitch between items along the line (and across it, for plants) [m]; unused by grass.
        jitter_m: Uniform random offset of each item about its nominal place, in [-jitter, jitter] [m].
        height_m: ``(min, max)`` height of the items [m]; ``None``: the world's default for the kind
            (for leaves: the curtain's vertical length; for trees: ignored).
        radius_m: ``(min, max)`` radius of the items [m] (trunk radius for trees, half width for
            rocks); ``None``: the world's default. Unused by grass and leaves.
        lower_edge_m: ``(min, max)`` height of the lower edge of leaf curtains [m]; leaves only
            (``None``: the world's default).
    """

    kind: str
    start: XY
    end: XY
    width_m: float = 1.0
    spacing_m: float = 1.0
    jitter_m: float = 0.0
    height_m: Range | None = None
    radius_m: Range | None = None
    lower_edge_m: Range | None = None

    def __post_init__(self) -> None:
        owner = "Band"
        if self.kind not in BAND_KINDS:
            raise WorldConfigError(owner, "kind", self.kind, f"expected one of {', '.join(BAND_KINDS)}")
        _check_xy(owner, "start", self.start)
        _check_xy(owner, "end", self.end)
        if self.length_m < 0.05:
            raise WorldConfigError(owner, "end", self.end, "expected at least 0.05 m from start")
        low_width = 0.05 if self.kind in ("plants", "grass") else 0.0
        _check_number(owner, "width_m", self.width_m, low_width, 200.0)
        _check_number(owner, "spacing_m", self.spacing_m, 0.05, 200.0)
        _check_number(owner, "jitter_m", self.jitter_m, 0.0, 10.0)
        if self.height_m is not None:
            _check_range(owner, "height_m", self.height_m, 0.01, 30.0)
        if self.radius_m is not None:
            _check_range(owner, "radius_m", self.radius_m, 0.01, 5.0)
        if self.lower_edge_m is not None:
            if self.kind != "leaves":
                raise WorldConfigError(owner, "lower_edge_m", self.lower_edge_m, "applies to leaves only")
            _check_range(owner, "lower_edge_m", self.lower_edge_m, 0.0, 5.0)

    @property
    def length_m(self) -> float:
        """Length of the centre line [m]."""
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    @property
    def heading_rad(self) -> float:
        """Direction of the centre line, counter-clockwise from world x [rad]."""
        return math.atan2(self.end[1] - self.start[1], self.end[0] - self.start[0])


@dataclass(frozen=True)
class WorldConfig:
    """Settings of a procedural outdoor world; :func:`harness.worlds.generate.generate_world` builds it.

    Densities are mean counts per 100 m^2 of the world's extent (the count is Poisson-distributed).
    Ranges are ``(min, max)`` and sampled uniformly.

    Attributes:
        seed: Seed of the world's ``np.random.default_rng``.
        bounds: ``(x_min, x_max, y_min, y_max)`` of the world [m]; leaving them is a failure.
        tree_density: Trees (trunk cylinder + canopy) per 100 m^2.
        rock_density: Rocks per 100 m^2.
        bush_density: Non-pliable bushes per 100 m^2.
        plant_density: Pliable plants per 100 m^2.
        tree_trunk_radius_m: Trunk radius range [m].
        rock_radius_m: Rock radius (half width) range [m].
        bush_radius_m: Bush radius range [m].
        plant_height_m: Pliable plant height range [m].
        plant_radius_m: Pliable plant (stem clump) radius range [m].
        grass_patches: Number of scattered tall-grass patches (one GRASS box each).
        grass_patch_size_m: Side length range of a grass patch [m].
        grass_height_m: Tall grass height range [m] (above the LiDAR at ~0.75 m when high).
        hanging_leaves: Number of scattered hanging-leaf curtains.
        leaves_lower_edge_m: Height range of a curtain's lower edge [m]: at camera (~0.6 m) and LiDAR
            (~0.75 m) height, so that the sensors are occluded when the robot walks through.
        leaves_length_m: Vertical length range of a curtain [m].
        leaves_on_trees: Fraction of scattered curtains hung under a tree canopy (the rest hang free).
        lighting: Scene light.
        keep_out: Points (x, y) [m] around which nothing is generated (start, goal).
        keep_out_radius_m: Radius of the keep-out discs [m].
        features: Hand-placed objects, generated as given (they must not enter the keep-out zones).
            Entries may also be given as dicts in the JSON form (:func:`world_object_from_dict`).
        bands: Hand-placed strips of vegetation (see :class:`Band`); entries may be dicts of its fields.
    """

    seed: int = 0
    bounds: tuple[float, float, float, float] = (-5.0, 25.0, -10.0, 10.0)
    tree_density: float = 1.0
    rock_density: float = 0.5
    bush_density: float = 1.0
    plant_density: float = 2.0
    tree_trunk_radius_m: Range = (0.1, 0.3)
    rock_radius_m: Range = (0.15, 0.45)
    bush_radius_m: Range = (0.35, 0.75)
    plant_height_m: Range = (0.9, 1.6)
    plant_radius_m: Range = (0.05, 0.12)
    grass_patches: int = 0
    grass_patch_size_m: Range = (1.5, 4.0)
    grass_height_m: Range = (0.6, 1.0)
    hanging_leaves: int = 0
    leaves_lower_edge_m: Range = (0.35, 0.9)
    leaves_length_m: Range = (0.6, 1.4)
    leaves_on_trees: float = 0.7
    lighting: Lighting = field(default_factory=Lighting)
    keep_out: tuple[XY, ...] = ()
    keep_out_radius_m: float = 1.5
    features: tuple[WorldObject, ...] = ()
    bands: tuple[Band, ...] = ()

    def __post_init__(self) -> None:
        owner = "WorldConfig"
        # Convenience: lists for tuples, and dicts (the JSON form) for features and bands.
        for name in ("bounds", "keep_out", "features", "bands"):
            if isinstance(getattr(self, name), list):
                object.__setattr__(self, name, tuple(getattr(self, name)))
        if isinstance(self.keep_out, tuple):
            object.__setattr__(self, "keep_out", tuple(tuple(p) if isinstance(p, list) else p
                                                       for p in self.keep_out))
        if isinstance(self.features, tuple):
            object.__setattr__(self, "features", tuple(
                world_object_from_dict(o, owner, f"features[{i}].") if isinstance(o, Mapping) else o
                for i, o in enumerate(self.features)))
        if isinstance(self.bands, tuple):
            object.__setattr__(self, "bands", tuple(
                band_from_dict(b, owner, f"bands[{i}].") if isinstance(b, Mapping) else b
                for i, b in enumerate(self.bands)))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise WorldConfigError(owner, "seed", self.seed, "expected an integer >= 0")
        b = self.bounds
        if not (isinstance(b, tuple) and len(b) == 4 and all(_finite(v) for v in b)
                and b[0] < b[1] and b[2] < b[3] and (b[1] - b[0]) * (b[3] - b[2]) <= 1e5):
            raise WorldConfigError(owner, "bounds", b,
                                   "expected (x_min, x_max, y_min, y_max) with min < max, area <= 1e5 m^2")
        for name in ("tree_density", "rock_density", "bush_density", "plant_density"):
            _check_number(owner, name, getattr(self, name), 0.0, 100.0)
        for name, low, high in (("tree_trunk_radius_m", 0.02, 2.0), ("rock_radius_m", 0.02, 3.0),
                                ("bush_radius_m", 0.05, 3.0), ("plant_height_m", 0.05, 5.0),
                                ("plant_radius_m", 0.01, 0.5), ("grass_patch_size_m", 0.1, 50.0),
                                ("grass_height_m", 0.05, 3.0), ("leaves_lower_edge_m", 0.0, 5.0),
                                ("leaves_length_m", 0.05, 5.0)):
            _check_range(owner, name, getattr(self, name), low, high)
        _check_count(owner, "grass_patches", self.grass_patches)
        _check_count(owner, "hanging_leaves", self.hanging_leaves)
        _check_number(owner, "leaves_on_trees", self.leaves_on_trees, 0.0, 1.0)
        if not isinstance(self.lighting, Lighting):
            raise WorldConfigError(owner, "lighting", self.lighting, "expected a Lighting")
        if not isinstance(self.keep_out, tuple):
            raise WorldConfigError(owner, "keep_out", self.keep_out, "expected a tuple of (x, y)")
        for i, point in enumerate(self.keep_out):
            _check_xy(owner, f"keep_out[{i}]", point)
        _check_number(owner, "keep_out_radius_m", self.keep_out_radius_m, 0.0, 100.0)
        if not isinstance(self.features, tuple):
            raise WorldConfigError(owner, "features", self.features, "expected a tuple of WorldObject")
        for i, obj in enumerate(self.features):
            check_world_object(obj, owner, f"features[{i}]")
        if not (isinstance(self.bands, tuple) and all(isinstance(x, Band) for x in self.bands)):
            raise WorldConfigError(owner, "bands", self.bands, "expected a tuple of Band")

    @property
    def area_m2(self) -> float:
        """Area of the world's extent [m^2]."""
        x0, x1, y0, y1 = self.bounds
        return (x1 - x0) * (y1 - y0)


# ---------------------------------------------------------------------------------------------------
# JSON form: plain dicts whose keys are the field names; unknown keys are errors.


def _prefixed(exc: WorldConfigError, owner: str, prefix: str) -> WorldConfigError:
    return WorldConfigError(owner, f"{prefix}{exc.field}", exc.value, exc.reason)


def _reject_unknown(data: Mapping[str, Any], known: Sequence[str], owner: str, prefix: str) -> None:
    if not isinstance(data, Mapping):
        raise WorldConfigError(owner, prefix.rstrip(".") or "<root>", data, "expected a JSON object")
    for key in data:
        if key not in known:
            raise WorldConfigError(owner, f"{prefix}{key}", data[key],
                                   f"unknown key; expected one of {', '.join(known)}")


def _tuple_of_numbers(value: Any, n: int | None, owner: str, name: str) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or (n is not None and len(value) != n):
        raise WorldConfigError(owner, name, value, f"expected a list of {n or 'some'} numbers")
    if not all(_finite(v) for v in value):
        raise WorldConfigError(owner, name, value, "expected finite numbers")
    return tuple(float(v) for v in value)


def _number(value: Any, owner: str, name: str) -> float:
    if not _finite(value):
        raise WorldConfigError(owner, name, value, "expected a finite number")
    return float(value)


def _integer(value: Any, owner: str, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise WorldConfigError(owner, name, value, "expected an integer")
    return value


def lighting_from_dict(data: Mapping[str, Any], owner: str = "Lighting", prefix: str = "") -> Lighting:
    """A :class:`Lighting` from a dict of its fields (missing fields take their defaults)."""
    names = [f.name for f in fields(Lighting)]
    _reject_unknown(data, names, owner, prefix)
    values = {k: _number(v, owner, f"{prefix}{k}") for k, v in data.items()}
    try:
        return Lighting(**values)
    except WorldConfigError as exc:
        raise _prefixed(exc, owner, prefix) from None


def world_object_from_dict(data: Mapping[str, Any], owner: str = "WorldObject",
                           prefix: str = "") -> WorldObject:
    """A :class:`WorldObject` from ``{"tag": "TREE", "shape": ..., "position": [x, y, z], "size": [...],
    "yaw": 0.0, "rgba": [...]}``; ``yaw`` defaults to 0 and ``rgba`` to the class colour."""
    names = ("tag", "shape", "position", "size", "yaw", "rgba")
    _reject_unknown(data, names, owner, prefix)
    for key in ("tag", "shape", "position", "size"):
        if key not in data:
            raise WorldConfigError(owner, f"{prefix}{key}", None, "missing")
    tag_name = data["tag"]
    if not isinstance(tag_name, str) or tag_name.upper() not in Tag.__members__:
        raise WorldConfigError(owner, f"{prefix}tag", tag_name,
                               f"expected one of {', '.join(t.name for t in sorted(_PLACEABLE_TAGS))}")
    tag = Tag[tag_name.upper()]
    rgba = data.get("rgba")
    obj = WorldObject(
        tag=tag,
        shape=data["shape"],
        position=_tuple_of_numbers(data["position"], 3, owner, f"{prefix}position"),  # type: ignore[arg-type]
        size=_tuple_of_numbers(data["size"], 3, owner, f"{prefix}size"),  # type: ignore[arg-type]
        yaw=_number(data.get("yaw", 0.0), owner, f"{prefix}yaw"),
        rgba=(DEFAULT_RGBA[tag] if rgba is None
              else _tuple_of_numbers(rgba, 4, owner, f"{prefix}rgba")),  # type: ignore[arg-type]
    )
    check_world_object(obj, owner, prefix.rstrip(".") or "object")
    return obj


def world_object_to_dict(obj: WorldObject) -> dict[str, Any]:
    """The JSON form of a :class:`WorldObject` (inverse of :func:`world_object_from_dict`)."""
    return {"tag": obj.tag.name, "shape": obj.shape, "position": list(obj.position), "size": list(obj.size),
            "yaw": obj.yaw, "rgba": list(obj.rgba)}


def band_from_dict(data: Mapping[str, Any], owner: str = "Band", prefix: str = "") -> Band:
    """A :class:`Band` from a dict of its fields (lists for pairs)."""
    names = [f.name for f in fields(Band)]
    _reject_unknown(data, names, owner, prefix)
    for key in ("kind", "start", "end"):
        if key not in data:
            raise WorldConfigError(owner, f"{prefix}{key}", None, "missing")
    values: dict[str, Any] = {"kind": data["kind"]}
    for key, value in data.items():
        if key in ("start", "end"):
            values[key] = _tuple_of_numbers(value, 2, owner, f"{prefix}{key}")
        elif key in ("height_m", "radius_m", "lower_edge_m"):
            values[key] = None if value is None else _tuple_of_numbers(value, 2, owner, f"{prefix}{key}")
        elif key != "kind":
            values[key] = _number(value, owner, f"{prefix}{key}")
    try:
        return Band(**values)
    except WorldConfigError as exc:
        raise _prefixed(exc, owner, prefix) from None


def _list_of(value: Any, owner: str, name: str) -> list[Any]:
    if not isinstance(value, list):
        raise WorldConfigError(owner, name, value, "expected a list")
    return value


_RANGE_FIELDS = ("tree_trunk_radius_m", "rock_radius_m", "bush_radius_m", "plant_height_m",
                 "plant_radius_m", "grass_patch_size_m", "grass_height_m", "leaves_lower_edge_m",
                 "leaves_length_m")
_FLOAT_FIELDS = ("tree_density", "rock_density", "bush_density", "plant_density", "leaves_on_trees",
                 "keep_out_radius_m")
_INT_FIELDS = ("seed", "grass_patches", "hanging_leaves")


def world_config_from_dict(data: Mapping[str, Any], owner: str = "WorldConfig",
                           prefix: str = "") -> WorldConfig:
    """A :class:`WorldConfig` from a dict whose keys are its field names (missing: defaults).

    Args:
        data: The dict (e.g. the ``world`` object of a scenario file).
        owner: Named as the owner in errors (a scenario file's path).
        prefix: Prepended to field names in errors (e.g. ``world.``).

    Raises:
        WorldConfigError: An unknown key, a value of the wrong type or out of range; the field is
            named with its full path (``world.bands[2].spacing_m``).
    """
    names = [f.name for f in fields(WorldConfig)]
    _reject_unknown(data, names, owner, prefix)
    values: dict[str, Any] = {}
    parsers: dict[str, Callable[[Any, str], Any]] = {
        "bounds": lambda v, n: _tuple_of_numbers(v, 4, owner, n),
        "lighting": lambda v, n: lighting_from_dict(v, owner, f"{n}."),
        "keep_out": lambda v, n: tuple(_tuple_of_numbers(p, 2, owner, f"{n}[{i}]")
                                       for i, p in enumerate(_list_of(v, owner, n))),
        "features": lambda v, n: tuple(world_object_from_dict(d, owner, f"{n}[{i}].")
                                       for i, d in enumerate(_list_of(v, owner, n))),
        "bands": lambda v, n: tuple(band_from_dict(d, owner, f"{n}[{i}].")
                                    for i, d in enumerate(_list_of(v, owner, n))),
    }
    for key, value in data.items():
        name = f"{prefix}{key}"
        if key in parsers:
            values[key] = parsers[key](value, name)
        elif key in _RANGE_FIELDS:
            values[key] = _tuple_of_numbers(value, 2, owner, name)
        elif key in _FLOAT_FIELDS:
            values[key] = _number(value, owner, name)
        elif key in _INT_FIELDS:
            values[key] = _integer(value, owner, name)
    try:
        return WorldConfig(**values)
    except WorldConfigError as exc:
        raise _prefixed(exc, owner, prefix) from None


def world_config_to_dict(config: WorldConfig) -> dict[str, Any]:
    """The JSON form of a :class:`WorldConfig` (inverse of :func:`world_config_from_dict`)."""
    out: dict[str, Any] = {}
    for f in fields(WorldConfig):
        value = getattr(config, f.name)
        if f.name == "lighting":
            out[f.name] = {g.name: getattr(value, g.name) for g in fields(Lighting)}
        elif f.name == "features":
            out[f.name] = [world_object_to_dict(o) for o in value]
        elif f.name == "bands":
            out[f.name] = [{g.name: (list(getattr(b, g.name)) if isinstance(getattr(b, g.name), tuple)
                                     else getattr(b, g.name)) for g in fields(Band)} for b in value]
        elif f.name == "keep_out":
            out[f.name] = [list(p) for p in value]
        elif isinstance(value, tuple):
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out
