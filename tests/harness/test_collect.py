"""Tests of data collection."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from graspe.fusion.dataset import list_complete_shards, load_dataset
from harness.collect import CollectConfig, collect, random_world_config, world_seed
from harness.worlds.config import Band


def test_random_world_configs_are_seeded() -> None:
    """The same seed gives the same randomised world configuration, another seed another one."""
    cfg = CollectConfig()
    a = random_world_config(np.random.default_rng(5), 5, cfg)
    b = random_world_config(np.random.default_rng(5), 5, cfg)
    c = random_world_config(np.random.default_rng(6), 6, cfg)
    assert a == b and a != c
    assert world_seed(0, 3) != world_seed(1, 3)


def test_collection_writes_labelled_shards_and_resumes(tmp_path: Path) -> None:
    """One shard per world with labels in {0, 1}; a resumed run adds only the new worlds."""
    cfg = CollectConfig(worlds=1, observations_per_world=2, candidates=4, seed=3)
    manifest = collect(cfg, tmp_path, workers=1)
    assert len(manifest["shards"]) == 1
    data = load_dataset(tmp_path)
    assert data.labels.shape[1:] == (4, 10)
    assert set(np.unique(data.labels)) <= {0.0, 1.0}
    assert data.image.shape[1:] == (240, 320, 3) and data.ranges.shape[1:] == (16, 1800)
    # the scan's ground truth: every return tagged with a world class, -1 exactly where none came back
    from graspe.fusion.dataset import LidarTagNames
    from harness.worlds.objects import PLIABLE, Tag

    names = LidarTagNames.from_meta(data.meta)
    assert data.lidar_tags is not None and names is not None
    assert names.names[int(Tag.TREE)] == "tree" and set(names.pliable) == {int(t) for t in PLIABLE}
    np.testing.assert_array_equal(data.lidar_tags == -1, np.isnan(data.ranges))
    assert (data.lidar_tags == int(Tag.GROUND)).any() and (data.lidar_tags != int(Tag.ROBOT)).all()
    first = (tmp_path / "shard-00000.npz").stat().st_mtime_ns
    collect(CollectConfig(worlds=2, observations_per_world=2, candidates=4, seed=3), tmp_path, workers=1)
    assert list_complete_shards(tmp_path) == ["shard-00000.npz", "shard-00001.npz"]
    assert (tmp_path / "shard-00000.npz").stat().st_mtime_ns == first
    assert json.loads((tmp_path / "manifest.json").read_text())["seed"] == 3


def test_a_data_set_is_resumed_only_with_the_renderer_that_drew_it(tmp_path: Path) -> None:
    """The manifest records the camera's renderer; resuming with the other one is refused, and a data
    set from before the field (TinyRenderer's) resumes with ``camera_renderer="tinyrenderer"``."""
    import pytest

    from graspe.fusion.dataset import DatasetError
    from harness.errors import WorldConfigError

    cfg = CollectConfig(worlds=1, observations_per_world=1, candidates=2, seed=4)
    collect(cfg, tmp_path, workers=1)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["config"]["collect"]["camera_renderer"] == "embree"
    with pytest.raises(DatasetError, match="config"):
        collect(CollectConfig(worlds=1, observations_per_world=1, candidates=2, seed=4,
                              camera_renderer="tinyrenderer"), tmp_path, workers=1)
    # a manifest without the field, as the data sets collected before it
    del manifest["config"]["collect"]["camera_renderer"]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="config"):
        collect(cfg, tmp_path, workers=1)
    old = replace(cfg, camera_renderer="tinyrenderer")
    assert len(collect(old, tmp_path, workers=1)["shards"]) == 1
    with pytest.raises(WorldConfigError, match="camera_renderer"):
        CollectConfig(camera_renderer="opengl")


def test_low_light_worlds_draw_the_suns_azimuth_from_a_stream_of_their_own() -> None:
    """A low-light world's sun stands at an azimuth drawn over the whole circle, and every other draw of
    the world is the one with the azimuth fixed at the default 0.6 rad (the data sets before it); a
    daylight world is the same either way."""
    from harness.worlds.world import Lighting

    fixed = CollectConfig(random_low_light_azimuth=False)
    drawn, dark, day = [], 0, 0
    for s in range(40):
        a = random_world_config(np.random.default_rng(s), s, CollectConfig())
        b = random_world_config(np.random.default_rng(s), s, fixed)
        assert replace(a, lighting=replace(a.lighting, sun_azimuth_rad=b.lighting.sun_azimuth_rad)) == b
        if a.lighting.level < 0.4:
            dark += 1
            assert b.lighting.sun_azimuth_rad == Lighting().sun_azimuth_rad == 0.6
            drawn.append(a.lighting.sun_azimuth_rad)
        else:
            day += 1
            assert a == b
    assert dark >= 5 and day >= 5
    assert min(drawn) < -1.5 and max(drawn) > 1.5 and len(set(drawn)) == len(drawn)


def test_a_data_set_from_before_the_drawn_azimuth_resumes_with_the_fixed_one(tmp_path: Path) -> None:
    """The manifest records the azimuth setting; a data set from before the field resumes with
    ``random_low_light_azimuth=False`` and is refused with the default."""
    import pytest

    from graspe.fusion.dataset import DatasetError

    cfg = CollectConfig(worlds=1, observations_per_world=1, candidates=2, seed=4)
    collect(cfg, tmp_path, workers=1)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["config"]["collect"]["random_low_light_azimuth"] is True
    del manifest["config"]["collect"]["random_low_light_azimuth"]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="config"):
        collect(cfg, tmp_path, workers=1)
    old = replace(cfg, random_low_light_azimuth=False)
    assert len(collect(old, tmp_path, workers=1)["shards"]) == 1


def test_backed_grass_puts_a_row_beyond_each_grass_band_and_changes_nothing_else() -> None:
    """With ``backed_grass_fraction=1`` every band of tall grass gets a row of trees, bushes or rocks
    beyond its far edge (east of it: the robot walks east), appended after the world's own bands; the
    world's other draws are those without the option, and the default adds nothing."""
    from harness.collect import backing_row
    from harness.errors import WorldConfigError

    backed = CollectConfig(backed_grass_fraction=1.0)
    rows = 0
    for s in range(40):
        plain = random_world_config(np.random.default_rng(s), s, CollectConfig())
        a = random_world_config(np.random.default_rng(s), s, backed)
        grass = [b for b in plain.bands if b.kind == "grass"]
        assert a.bands[:len(plain.bands)] == plain.bands and replace(a, bands=plain.bands) == plain
        extra = a.bands[len(plain.bands):]
        assert len(extra) == len(grass)
        for g, row in zip(grass, extra, strict=True):
            assert row.kind in ("bushes", "trees", "rocks")
            for (gx, _), (rx, _) in ((g.start, row.start), (g.end, row.end)):
                assert g.width_m / 2 + 0.3 - 1e-9 <= rx - gx <= g.width_m / 2 + 1.5 + 0.2  # the band's slant
            rows += 1
    assert rows >= 5
    # a band drawn the other way round is backed on the same side
    flipped = Band(kind="grass", start=(5.0, 3.0), end=(5.0, -3.0), width_m=2.0)
    row = backing_row(flipped, np.random.default_rng(0))
    assert 6.3 <= row.start[0] <= 7.5 and 6.3 <= row.end[0] <= 7.5
    with pytest.raises(WorldConfigError, match="backed_grass_fraction"):
        CollectConfig(backed_grass_fraction=1.5)


def test_grass_crossing_lays_a_backed_band_across_the_way_and_changes_nothing_else() -> None:
    """With ``grass_crossing_fraction`` that share of the worlds gets a band of tall grass across the
    robot's way east, followed by a row just beyond it, appended after the world's own bands (and the
    backed-grass rows); every other draw of the world is the one without the option."""
    from harness.collect import crossing_band
    from harness.errors import WorldConfigError

    half = CollectConfig(grass_crossing_fraction=0.5)
    crossed = 0
    for s in range(60):
        plain = random_world_config(np.random.default_rng(s), s, CollectConfig())
        a = random_world_config(np.random.default_rng(s), s, half)
        assert a.bands[:len(plain.bands)] == plain.bands and replace(a, bands=plain.bands) == plain
        extra = a.bands[len(plain.bands):]
        assert len(extra) in (0, 2)
        if extra:
            crossed += 1
            grass, row = extra
            assert grass.kind == "grass" and row.kind in ("bushes", "trees", "rocks")
            assert 1.6 <= grass.start[0] - grass.width_m / 2 <= 3.5
            assert min(grass.start[1], grass.end[1]) < 0.0 < max(grass.start[1], grass.end[1])  # across y = 0
            assert row.start[0] > grass.start[0] + grass.width_m / 2  # beyond it, east
    assert 15 <= crossed <= 45
    every = CollectConfig(grass_crossing_fraction=1.0)
    assert all(len(random_world_config(np.random.default_rng(s), s, every).bands)
               == len(random_world_config(np.random.default_rng(s), s, CollectConfig()).bands) + 2
               for s in range(10))
    g1, r1 = crossing_band(np.random.default_rng(3))
    g2, r2 = crossing_band(np.random.default_rng(3))
    assert (g1, r1) == (g2, r2)
    with pytest.raises(WorldConfigError, match="grass_crossing_fraction"):
        CollectConfig(grass_crossing_fraction=-0.1)


def test_a_world_with_a_grass_crossing_is_built_and_collected(tmp_path: Path) -> None:
    """A world with the crossing is built and collected (its band clears the start's keep-out disc), a
    data set of another share is refused by the field's name, and one from before the field resumes
    without it."""
    cfg = CollectConfig(worlds=1, observations_per_world=2, candidates=2, seed=4, grass_crossing_fraction=1.0)
    collect(cfg, tmp_path, workers=1)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["config"]["collect"]["grass_crossing_fraction"] == 1.0
    with pytest.raises(Exception, match="grass_crossing_fraction"):
        collect(replace(cfg, worlds=2, grass_crossing_fraction=0.0), tmp_path, workers=1)
    plain = tmp_path / "plain"
    base = replace(cfg, grass_crossing_fraction=0.0)
    collect(base, plain, workers=1)
    manifest = json.loads((plain / "manifest.json").read_text())
    del manifest["config"]["collect"]["grass_crossing_fraction"]
    (plain / "manifest.json").write_text(json.dumps(manifest))
    assert len(collect(replace(base, worlds=2), plain, workers=1)["shards"]) == 2


def test_a_data_set_from_before_backed_grass_resumes_without_it(tmp_path: Path) -> None:
    """A manifest without ``backed_grass_fraction`` is one collected without rows behind the grass: it
    resumes with the default, and the field is recorded from then on."""
    cfg = CollectConfig(worlds=1, observations_per_world=1, candidates=2, seed=4)
    collect(cfg, tmp_path, workers=1)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["config"]["collect"]["backed_grass_fraction"] == 0.0
    del manifest["config"]["collect"]["backed_grass_fraction"]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    assert len(collect(replace(cfg, worlds=2), tmp_path, workers=1)["shards"]) == 2
