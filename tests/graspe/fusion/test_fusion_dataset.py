"""Properties of the data set format (graspe.fusion.dataset)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graspe.fusion.dataset import (
    CONDITIONS,
    LIDAR_TAGS_KEY,
    SCHEMA_VERSION,
    LidarTagNames,
    ShardData,
    ShardMeta,
    ShardWriter,
    init_dataset,
    iter_shards,
    list_complete_shards,
    load_dataset,
    observation_from_record,
    read_manifest,
    read_shard,
    record_from_observation,
    shard_name,
    split_for_world_seed,
    update_manifest,
    write_shard,
)
from graspe.fusion.errors import DatasetError
from graspe.fusion.preprocess import Preprocessor
from graspe.fusion.synthetic import synthetic_observation
from graspe.interfaces import CameraIntrinsics, LidarScan, MountPose, Observation

INTR = CameraIntrinsics.from_hfov(32, 24, 1.2)
EL = np.radians([-15.0, -5.0, 5.0, 15.0])
AZ = np.linspace(-np.pi, np.pi, 60, endpoint=False)
META = ShardMeta(
    INTR,
    MountPose(x=0.4, z=0.5, pitch=0.3),
    tuple(EL),
    tuple(AZ),
    MountPose(x=-0.2, z=0.7),
    horizon=5,
    step_dt_s=0.3,
)


def _arrays(m: int = 6, k: int = 3, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    ranges = rng.uniform(1.0, 20.0, (m, 4, 60)).astype(np.float32)
    ranges[:, 0, :5] = np.nan
    labels = (np.arange(5)[None, None, :] < rng.integers(0, 6, (m, k, 1))).astype(np.float32)
    return dict(
        image=rng.integers(0, 256, (m, 24, 32, 3), dtype=np.uint8),
        has_image=np.ones(m, bool),
        ranges=ranges,
        has_lidar=np.ones(m, bool),
        velocity_history=rng.normal(size=(m, 50, 2)).astype(np.float32),
        candidates=rng.uniform(-1, 1, (m, k, 2)).astype(np.float32),
        labels=labels,
        condition=(np.arange(m) % 4).astype(np.int8),
        world_seed=np.arange(m, dtype=np.int64),
        split=(np.arange(m) % 3).astype(np.int8),
    )


def test_write_read_round_trip(tmp_path: Path) -> None:
    """Arrays written with write_shard read back bit for bit, with the same meta and counts."""
    arrays = _arrays()
    info = write_shard(tmp_path / "shard-00000.npz", **arrays, meta=META)
    data = read_shard(tmp_path / "shard-00000.npz")
    for name, a in arrays.items():
        np.testing.assert_array_equal(getattr(data, name), a)
    assert data.meta == META
    positive = (arrays["labels"] == 1).all(axis=-1)
    assert (info.positive, info.negative, info.samples) == (positive.sum(), (~positive).sum(), positive.size)
    assert sum(v["samples"] for v in info.conditions.values()) == info.samples


def test_manifest_counts_and_resume_listing(tmp_path: Path) -> None:
    """Only shards recorded in the manifest whose files exist are complete; counts add up over shards."""
    init_dataset(tmp_path, {"worlds": 3}, seed=7)
    infos = [write_shard(tmp_path / shard_name(i), **_arrays(seed=i), meta=META) for i in range(3)]
    update_manifest(tmp_path, infos[0])
    update_manifest(tmp_path, infos[2])
    assert list_complete_shards(tmp_path) == [shard_name(0), shard_name(2)]  # shard 1 written, not recorded
    (tmp_path / shard_name(2)).unlink()
    assert list_complete_shards(tmp_path) == [shard_name(0)]
    update_manifest(tmp_path, infos[1])
    m = read_manifest(tmp_path)
    assert m.positive == infos[0].positive + infos[1].positive + infos[2].positive
    assert m.seed == 7 and m.config == {"worlds": 3}
    assert json.loads((tmp_path / "manifest.json").read_text())["totals"]["samples"] == m.samples


def test_init_refuses_other_config(tmp_path: Path) -> None:
    """Reopening a data set with another config or seed is refused, naming each setting that differs
    with both values; the same settings are accepted."""
    init_dataset(tmp_path, {"a": 1, "collect": {"b": 0.0, "c": "x"}}, 0)
    init_dataset(tmp_path, {"a": 1, "collect": {"b": 0.0, "c": "x"}}, 0)
    with pytest.raises(DatasetError, match=r"another config.*\(a \(1, asked 2\)\)"):
        init_dataset(tmp_path, {"a": 2, "collect": {"b": 0.0, "c": "x"}}, 0)
    both = r"collect\.b \(0\.0, asked 0\.5\); collect\.d \(missing, asked 1\)"
    with pytest.raises(DatasetError, match=both):
        init_dataset(tmp_path, {"a": 1, "collect": {"b": 0.5, "c": "x", "d": 1}}, 0)
    with pytest.raises(DatasetError, match=r"\(seed \(0, asked 1\)\)"):
        init_dataset(tmp_path, {"a": 1, "collect": {"b": 0.0, "c": "x"}}, 1)


def _observations() -> tuple[Observation, Observation]:
    """A synthetic observation without a scan, and the same with a random 4 x 60 scan."""
    rng = np.random.default_rng(0)
    obs = synthetic_observation(rng, intrinsics=INTR, lidar=False)
    scan = LidarScan(0.0, rng.uniform(1, 5, (4, 60)).astype(np.float32), EL, AZ, META.lidar_mount)
    return obs, Observation(0.0, obs.odometry, obs.camera, scan, obs.velocity_history)


def test_shard_writer_flushes_and_resumes(tmp_path: Path) -> None:
    """ShardWriter writes and records shards of shard_size rows; a new writer continues the numbering."""
    init_dataset(tmp_path, {}, 0)
    obs, full = _observations()
    labels = np.ones((3, 5), np.float32)
    with ShardWriter(tmp_path, META, shard_size=2) as w:
        for i in range(5):
            o = full if i != 3 else Observation(0.0, obs.odometry, None, None, obs.velocity_history)
            w.add(
                record_from_observation(o, np.zeros((3, 2)), labels, condition="grass", world_seed=i, split=0)
            )
    assert list_complete_shards(tmp_path) == [shard_name(i) for i in range(3)]
    assert [s.observations for s in read_manifest(tmp_path).shards] == [2, 2, 1]
    assert ShardWriter(tmp_path, META).next_index == 3
    data = load_dataset(tmp_path, "train")
    assert len(data) == 5 and data.has_image.tolist() == [True, True, True, False, True]
    assert np.isnan(data.ranges[3]).all() and not data.image[3].any()
    assert (data.condition == CONDITIONS.index("grass")).all()


def test_observation_from_record_matches_the_original(tmp_path: Path) -> None:
    """A row rebuilt as an Observation preprocesses exactly like the observation it was made from."""
    init_dataset(tmp_path, {}, 0)
    rng = np.random.default_rng(1)
    obs = synthetic_observation(rng)
    meta = ShardMeta.from_observation(obs, horizon=5)
    with ShardWriter(tmp_path, meta, shard_size=4) as w:
        w.add(
            record_from_observation(obs, np.ones((2, 2)), np.ones((2, 5)), condition=0, world_seed=0, split=0)
        )
        w.add(
            record_from_observation(
                Observation(0.0, obs.odometry, None, obs.lidar, obs.velocity_history),
                np.ones((2, 2)),
                np.zeros((2, 5)),
                condition=1,
                world_seed=0,
                split=0,
            )
        )
    data = load_dataset(tmp_path, ["train"])
    pre = Preprocessor(64, 48, 256)
    a, b = pre.prepare(obs), pre.prepare(observation_from_record(data, 0))
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.velocity, b.velocity)
    assert (a.r_img, a.r_point) == (b.r_img, b.r_point)
    missing = observation_from_record(data, 1)
    assert missing.camera is None and missing.lidar is not None


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [
        ("labels", lambda a: a["labels"] * 0.5, "labels"),
        ("image", lambda a: a["image"][:, :10], "image"),
        ("candidates", lambda a: a["candidates"][..., :1], "candidates"),
        ("ranges", lambda a: -a["ranges"], "ranges"),
        ("split", lambda a: a["split"] + 5, "split"),
        ("velocity_history", lambda a: a["velocity_history"][:, :20], "velocity_history"),
    ],
    ids=[
        "labels-not-binary",
        "image-shape",
        "candidates-shape",
        "negative-range",
        "split-code",
        "history-length",
    ],
)
def test_invalid_arrays_are_refused_naming_file_and_array(
    tmp_path: Path, name: str, value, match: str
) -> None:
    """A malformed array raises DatasetError that names the shard file and the array."""
    arrays = _arrays()
    arrays[name] = value(arrays)
    with pytest.raises(DatasetError, match=match) as exc:
        write_shard(tmp_path / "shard-00000.npz", **arrays, meta=META)
    assert "shard-00000.npz" in str(exc.value)
    assert not (tmp_path / "shard-00000.npz").exists()


def test_read_refuses_corrupt_or_foreign_files(tmp_path: Path) -> None:
    """Reading a shard with a missing array, wrong dtype or another schema raises DatasetError naming it."""
    arrays = _arrays()
    meta_json = json.dumps(META.to_dict())
    np.savez(
        tmp_path / "a.npz", **{k: v for k, v in arrays.items() if k != "labels"}, meta=np.array(meta_json)
    )
    with pytest.raises(DatasetError, match=r"a\.npz: labels"):
        read_shard(tmp_path / "a.npz")
    np.savez(
        tmp_path / "b.npz",
        **{**arrays, "ranges": arrays["ranges"].astype(np.float64)},
        meta=np.array(meta_json),
    )
    with pytest.raises(DatasetError, match=r"b\.npz: ranges.*float32"):
        read_shard(tmp_path / "b.npz")
    other = json.dumps({**META.to_dict(), "schema_version": SCHEMA_VERSION + 1})
    np.savez(tmp_path / "c.npz", **arrays, meta=np.array(other))
    with pytest.raises(DatasetError, match=r"c\.npz: meta.*schema_version"):
        read_shard(tmp_path / "c.npz")
    (tmp_path / "d.npz").write_bytes(b"not a zip")
    with pytest.raises(DatasetError, match=r"d\.npz"):
        read_shard(tmp_path / "d.npz")


def test_split_filter_and_geometry_consistency(tmp_path: Path) -> None:
    """load_dataset keeps only the requested splits, and shards of different geometry are refused."""
    init_dataset(tmp_path, {}, 0)
    update_manifest(tmp_path, write_shard(tmp_path / shard_name(0), **_arrays(), meta=META))
    test = load_dataset(tmp_path, "test")
    assert (test.split == 2).all() and len(test) == 2
    other = ShardMeta(
        INTR, META.camera_mount, tuple(EL), tuple(AZ), META.lidar_mount, horizon=5, step_dt_s=0.2
    )
    update_manifest(tmp_path, write_shard(tmp_path / shard_name(1), **_arrays(), meta=other))
    with pytest.raises(DatasetError, match=r"shard-00001\.npz: meta"):
        list(iter_shards(tmp_path))


TAG_NAMES = LidarTagNames(("ground", "trunk", "grass"), (2,))
TAGGED_META = ShardMeta(
    INTR, META.camera_mount, tuple(EL), tuple(AZ), META.lidar_mount, horizon=5, step_dt_s=0.3,
    extra={LIDAR_TAGS_KEY: TAG_NAMES.to_dict()},
)


def _tags(arrays: dict[str, np.ndarray], seed: int = 1) -> np.ndarray:
    tags = np.random.default_rng(seed).integers(0, 3, arrays["ranges"].shape).astype(np.int8)
    return np.where(np.isfinite(arrays["ranges"]), tags, np.int8(-1)).astype(np.int8)


def test_lidar_tags_round_trip_and_are_optional(tmp_path: Path) -> None:
    """The optional ground-truth tags read back bit for bit with the classes meta names, a row
    without a scan gets -1, and a shard without them reads as before (``lidar_tags`` None); rows
    and concatenations keep them only where every part has them."""
    arrays = _arrays()
    arrays["has_lidar"][1] = False
    tags = _tags(arrays)
    write_shard(tmp_path / "a.npz", **arrays, meta=TAGGED_META, lidar_tags=tags)
    tagged = read_shard(tmp_path / "a.npz")
    assert tagged.lidar_tags is not None and LidarTagNames.from_meta(tagged.meta) == TAG_NAMES
    np.testing.assert_array_equal(tagged.lidar_tags[[0, *range(2, 6)]], tags[[0, *range(2, 6)]])
    assert (tagged.lidar_tags[1] == -1).all()
    np.testing.assert_array_equal(tagged.select(np.array([2, 4])).lidar_tags, tagged.lidar_tags[[2, 4]])
    write_shard(tmp_path / "b.npz", **_arrays(seed=2), meta=TAGGED_META)
    plain = read_shard(tmp_path / "b.npz")
    assert plain.lidar_tags is None and LidarTagNames.from_meta(read_shard(tmp_path / "b.npz").meta)
    assert ShardData.concatenate([tagged, plain]).lidar_tags is None
    both = ShardData.concatenate([tagged, tagged])
    assert both.lidar_tags is not None and both.lidar_tags.shape == (12, 4, 60)


def test_lidar_tags_are_refused_without_names_or_outside_them(tmp_path: Path) -> None:
    """Tags need their class names in meta, codes within them, the scan's shape; a shard writer
    refuses rows of which only some carry tags."""
    arrays = _arrays()
    tags = _tags(arrays)
    with pytest.raises(DatasetError, match="meta: lidar_tags needs its class names"):
        write_shard(tmp_path / "a.npz", **arrays, meta=META, lidar_tags=tags)
    bad = tags.copy()
    bad[0, 1, 1] = 3
    with pytest.raises(DatasetError, match=r"lidar_tags: expected codes -1\.\.2"):
        write_shard(tmp_path / "a.npz", **arrays, meta=TAGGED_META, lidar_tags=bad)
    with pytest.raises(DatasetError, match="lidar_tags: expected int8"):
        write_shard(tmp_path / "a.npz", **arrays, meta=TAGGED_META, lidar_tags=tags[:, :2])
    with pytest.raises(ValueError, match="pliable codes"):
        LidarTagNames(("ground",), (1,))
    init_dataset(tmp_path, {}, 0)
    obs, full = _observations()
    labels = np.ones((3, 5), np.float32)
    with pytest.raises(ValueError, match="without a scan"):
        record_from_observation(obs, np.zeros((3, 2)), labels, condition=0, world_seed=0, split=0,
                                lidar_tags=np.zeros((4, 60), np.int8))
    w = ShardWriter(tmp_path, TAGGED_META, shard_size=2)
    w.add(record_from_observation(full, np.zeros((3, 2)), labels, condition=0, world_seed=0, split=0,
                                  lidar_tags=np.zeros((4, 60), np.int8)))
    with pytest.raises(DatasetError, match="1 of 2 rows with a scan have no tags"):
        w.add(record_from_observation(full, np.zeros((3, 2)), labels, condition=0, world_seed=1, split=0))


def test_image_tags_round_trip_through_the_writer_and_are_checked(tmp_path: Path) -> None:
    """The image's ground-truth classes travel with their row (-1 where a row has no image), read back
    bit for bit, survive select and concatenate, and are refused with the wrong shape or classes."""
    init_dataset(tmp_path, {}, 0)
    _, full = _observations()
    labels = np.ones((3, 5), np.float32)
    rng = np.random.default_rng(3)
    pix = [rng.integers(-1, 3, (24, 32)).astype(np.int8) for _ in range(3)]
    no_image = Observation(0.0, full.odometry, None, full.lidar, full.velocity_history)
    with ShardWriter(tmp_path, TAGGED_META, shard_size=3) as w:
        for i, o in enumerate((full, no_image, full)):
            w.add(record_from_observation(o, np.zeros((3, 2)), labels, condition=0, world_seed=i, split=0,
                                          image_tags=pix[i] if o.camera is not None else None))
    data = read_shard(tmp_path / shard_name(0))
    assert data.image_tags is not None and data.lidar_tags is None
    np.testing.assert_array_equal(data.image_tags[[0, 2]], np.stack([pix[0], pix[2]]))
    assert (data.image_tags[1] == -1).all()
    np.testing.assert_array_equal(data.select(np.array([2])).image_tags, pix[2][None])
    assert ShardData.concatenate([data, data]).image_tags.shape == (6, 24, 32)  # type: ignore[union-attr]
    arrays = _arrays()
    good = np.zeros(arrays["image"].shape[:3], np.int8)
    with pytest.raises(DatasetError, match=r"image_tags: expected int8 \(M, H, W\)"):
        write_shard(tmp_path / "a.npz", **arrays, meta=TAGGED_META, image_tags=good[:, :5])
    with pytest.raises(DatasetError, match="meta: image_tags needs its class names"):
        write_shard(tmp_path / "a.npz", **arrays, meta=META, image_tags=good)
    with pytest.raises(ValueError, match="without an image"):
        record_from_observation(no_image, np.zeros((3, 2)), labels, condition=0, world_seed=0, split=0,
                                image_tags=pix[0])
    w = ShardWriter(tmp_path, TAGGED_META, shard_size=2)
    w.add(record_from_observation(full, np.zeros((3, 2)), labels, condition=0, world_seed=0, split=0,
                                  image_tags=pix[0]))
    with pytest.raises(DatasetError, match="1 of 2 rows with an image have no tags"):
        w.add(record_from_observation(full, np.zeros((3, 2)), labels, condition=0, world_seed=1, split=0))


def test_split_for_world_seed_is_stable_and_proportional() -> None:
    """The split of a world depends only on its seed, and the fractions hold over many worlds."""
    splits = np.array([split_for_world_seed(s) for s in range(5000)])
    assert [split_for_world_seed(s) for s in range(20)] == splits[:20].tolist()
    frac = np.bincount(splits, minlength=3) / splits.size
    np.testing.assert_allclose(frac, [0.8, 0.1, 0.1], atol=0.02)
    assert {split_for_world_seed(s, (0.0, 0.0, 1.0)) for s in range(50)} == {2}


def test_odometry_travels_with_its_row_and_is_optional(tmp_path: Path) -> None:
    """A row's stamp and odometry pose are written by the writer, read back bit for bit, kept by
    ``select`` and ``concatenate`` (only where every part has them) and put into the rebuilt
    observation; a shard without them gives the origin and stamp 0 as before; a malformed array is
    refused by name."""
    from graspe.interfaces import Odometry, Pose, Twist

    init_dataset(tmp_path, {}, 0)
    _, full = _observations()
    labels = np.ones((3, 5), np.float32)
    poses = [(0.5 * i, 2.0 + 0.1 * i, -0.3 * i) for i in range(3)]
    with ShardWriter(tmp_path, META, shard_size=3) as w:
        for i, (x, y, yaw) in enumerate(poses):
            odom = Odometry(1.0 + 0.5 * i, Pose(x=x, y=y, yaw=yaw), Twist())
            o = Observation(1.0 + 0.5 * i, odom, full.camera, full.lidar, full.velocity_history)
            w.add(record_from_observation(o, np.zeros((3, 2)), labels, condition=0, world_seed=7, split=0))
    data = read_shard(tmp_path / shard_name(0))
    assert data.odometry is not None
    np.testing.assert_array_equal(data.odometry, [[1.0 + 0.5 * i, *p] for i, p in enumerate(poses)])
    obs = observation_from_record(data, 2)
    assert obs.stamp_s == 2.0 and obs.lidar is not None and obs.lidar.stamp_s == 2.0
    assert (obs.odometry.pose.x, obs.odometry.pose.y, obs.odometry.pose.yaw) == poses[2]
    assert observation_from_record(data, 2, stamp_s=5.0).stamp_s == 5.0
    np.testing.assert_array_equal(data.select(np.array([0, 2])).odometry, data.odometry[[0, 2]])  # type: ignore[index]
    write_shard(tmp_path / "plain.npz", **_arrays(), meta=META)
    plain = read_shard(tmp_path / "plain.npz")
    assert plain.odometry is None and observation_from_record(plain, 0).odometry.pose == Pose()
    assert observation_from_record(plain, 0).stamp_s == 0.0
    assert ShardData.concatenate([data, plain]).odometry is None
    assert ShardData.concatenate([data, data]).odometry.shape == (6, 4)  # type: ignore[union-attr]
    arrays = _arrays()
    for bad, match in ((np.zeros((len(arrays["image"]), 3)), r"odometry: expected float64 \(M, 4\)"),
                       (np.full((len(arrays["image"]), 4), np.nan), "odometry: expected finite")):
        with pytest.raises(DatasetError, match=match):
            write_shard(tmp_path / "bad.npz", **arrays, meta=META, odometry=bad)
