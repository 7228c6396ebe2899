"""Properties of the world settings: validation names the field, the JSON form round-trips."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest

from harness.errors import WorldConfigError
from harness.worlds.config import (
    Band,
    WorldConfig,
    world_config_from_dict,
    world_config_to_dict,
    world_object_from_dict,
)
from harness.worlds.objects import Tag, WorldObject
from harness.worlds.world import Lighting


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("seed", -1),
        ("seed", 1.5),
        ("bounds", (1.0, 0.0, 0.0, 1.0)),
        ("tree_density", -0.1),
        ("rock_density", float("nan")),
        ("grass_height_m", (1.0, 0.5)),
        ("tree_trunk_radius_m", (0.0, 0.0)),
        ("hanging_leaves", 2.5),
        ("grass_patches", -1),
        ("leaves_on_trees", 1.5),
        ("keep_out_radius_m", -1.0),
        ("lighting", "dusk"),
        ("keep_out", ((0.0, float("inf")),)),
    ],
)
def test_bad_world_setting_names_field(field: str, value: Any) -> None:
    """Each out-of-range WorldConfig setting raises WorldConfigError naming that field."""
    with pytest.raises(WorldConfigError) as exc:
        replace(WorldConfig(), **{field: value})
    assert exc.value.field.startswith(field)
    assert field in str(exc.value)


def test_bad_feature_names_its_index_and_attribute() -> None:
    """A malformed explicit feature is reported as features[i].<attribute>."""
    bad = WorldObject(Tag.ROCK, "sphere", (1.0, 1.0, 0.0), (-0.3, 0.0, 0.0))
    with pytest.raises(WorldConfigError) as exc:
        WorldConfig(features=(WorldObject(Tag.TREE, "cylinder", (3, 3, 1), (0.2, 2.0, 0.0)), bad))
    assert exc.value.field == "features[1].size"
    ground = WorldObject(Tag.GROUND, "box", (1.0, 1.0, 0.0), (1.0, 1.0, 0.1))
    with pytest.raises(WorldConfigError, match=r"features\[0\]\.tag"):
        WorldConfig(features=(ground,))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kind": "lake"}, "kind"),
        ({"end": (0.0, 0.0)}, "end"),
        ({"spacing_m": 0.0}, "spacing_m"),
        ({"kind": "plants", "width_m": 0.0}, "width_m"),
        ({"kind": "trees", "lower_edge_m": (0.4, 0.5)}, "lower_edge_m"),
        ({"height_m": (2.0, 1.0)}, "height_m"),
    ],
)
def test_bad_band_names_field(kwargs: dict[str, Any], field: str) -> None:
    """A Band with a bad value raises WorldConfigError naming the offending field."""
    base: dict[str, Any] = {"kind": "grass", "start": (0.0, 0.0), "end": (0.0, 4.0)}
    with pytest.raises(WorldConfigError) as exc:
        Band(**(base | kwargs))
    assert exc.value.field == field


def test_json_form_round_trips() -> None:
    """world_config_from_dict(world_config_to_dict(c)) gives back c, features and bands included."""
    config = WorldConfig(
        seed=7, bounds=(-2.0, 18.0, -5.0, 5.0), hanging_leaves=3, lighting=Lighting(level=0.2),
        keep_out=((0.0, 0.0),),
        features=(WorldObject(Tag.ROCK, "box", (4.0, 1.0, 0.2), (0.3, 0.2, 0.2), yaw=0.4),),
        bands=(Band("leaves", (6.0, -2.0), (6.0, 2.0), lower_edge_m=(0.4, 0.5)),
               Band("plants", (9.0, -2.0), (9.0, 2.0), width_m=1.0, spacing_m=0.4)),
    )
    assert world_config_from_dict(world_config_to_dict(config)) == config


def test_unknown_key_and_bad_type_name_the_path() -> None:
    """Unknown keys and wrongly typed values in the JSON form are errors naming the full field path."""
    with pytest.raises(WorldConfigError) as exc:
        world_config_from_dict({"tree_densty": 1.0}, owner="f.json", prefix="world.")
    assert exc.value.owner == "f.json" and exc.value.field == "world.tree_densty"
    with pytest.raises(WorldConfigError) as exc:
        world_config_from_dict({"bands": [{"kind": "grass", "start": [0, 0], "end": [0, 2], "colour": 1}]},
                               prefix="world.")
    assert exc.value.field == "world.bands[0].colour"
    with pytest.raises(WorldConfigError) as exc:
        world_config_from_dict({"lighting": {"level": 0.0}}, prefix="world.")
    assert exc.value.field == "world.lighting.level"
    with pytest.raises(WorldConfigError) as exc:
        world_config_from_dict({"seed": "one"})
    assert exc.value.field == "seed"


def test_feature_dict_defaults_to_class_colour() -> None:
    """A feature dict without rgba takes its class colour and a yaw of 0."""
    obj = world_object_from_dict({"tag": "bush", "shape": "sphere", "position": [1, 2, 0.4],
                                  "size": [0.5, 0, 0]})
    assert obj.tag is Tag.BUSH and obj.yaw == 0.0 and obj.rgba[1] < 0.4


def test_features_and_bands_accept_json_dicts() -> None:
    """WorldConfig turns feature and band dicts (and lists) into WorldObject and Band values."""
    kwargs: dict[str, Any] = {
        "features": [{"tag": "TREE", "shape": "cylinder", "position": [3, 0, 2], "size": [0.2, 4, 0]}],
        "bands": [{"kind": "grass", "start": [5, -1], "end": [5, 1], "width_m": 2.0}],
        "keep_out": [[0.0, 0.0]],
    }
    config = WorldConfig(**kwargs)
    assert isinstance(config.features, tuple) and config.features[0].tag is Tag.TREE
    assert config.bands == (Band("grass", (5.0, -1.0), (5.0, 1.0), width_m=2.0),)
    assert config.keep_out == ((0.0, 0.0),)
    bad: dict[str, Any] = {"bands": [{"kind": "grass", "start": [5, -1]}]}
    with pytest.raises(WorldConfigError) as exc:
        WorldConfig(**bad)
    assert exc.value.field == "bands[0].end"
