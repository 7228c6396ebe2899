"""The return tagger: features, training on ground-truth tags, its file, the prior's tagged rows."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from graspe.errors import ParameterError
from graspe.fusion.prior import TAGGED_CHECKS, GeometryPriorParams, geometry_prior
from graspe.fusion.synthetic import Cylinder, GrassVolume, synthetic_dataset, synthetic_scan_with_tags
from graspe.fusion.tagger import (
    FEATURES,
    HIDDEN,
    LAYER_FEATURES,
    LAYERED_FEATURES,
    METRIC_FEATURES,
    RING_FEATURES,
    ReturnTagger,
    TaggerConfig,
    TaggerError,
    behind_vegetation,
    load_tagger,
    return_features,
    save_tagger,
    tagger_targets,
    train_tagger,
)
from graspe.planner.dwa import DWAConfig, obstacle_cells, obstacle_returns, solid_returns

torch.set_num_threads(1)
T, DT = 10, 0.3


def _constant_tagger(non_pliable: bool, features: int = FEATURES) -> ReturnTagger:
    """A tagger whose verdict is the same for every return (zero weights, a large output bias)."""
    widths = [features, *HIDDEN, 1]
    weights = tuple(np.zeros((a, b), np.float32) for a, b in itertools.pairwise(widths))
    biases = [np.zeros(b, np.float32) for b in widths[1:]]
    biases[-1][:] = 10.0 if non_pliable else -10.0
    return ReturnTagger(np.zeros(features), np.ones(features), weights, tuple(biases))


def _scene(rng: np.random.Generator) -> tuple[object, np.ndarray]:
    return synthetic_scan_with_tags(rng, cylinders=(Cylinder(2.5, 0.8, 0.2, 2.0),),
                                    grass=(GrassVolume(1.0, 4.0, -2.5, 0.0),))


def test_features_describe_a_trunk_and_grass_apart() -> None:
    """One row of FEATURES finite values per obstacle return; along a trunk's ring the range steps to
    the neighbouring returns are small, through grass they are large."""
    scan, tags = _scene(np.random.default_rng(0))
    cfg = DWAConfig()
    rows, cols, xy, z = obstacle_cells(scan, cfg)  # type: ignore[arg-type]
    solid = solid_returns(scan, rows, cols, cfg)  # type: ignore[arg-type]
    f = return_features(scan, rows, cols, solid, xy, z)  # type: ignore[arg-type]
    assert f.shape == (rows.size, FEATURES) and f.dtype == np.float32 and np.isfinite(f).all()
    np.testing.assert_array_equal(f[:, 4], solid)
    # obstacle_cells gives obstacle_returns' points in the same order
    np.testing.assert_array_equal(xy, obstacle_returns(scan, cfg, with_solid=False)[0])  # type: ignore[arg-type]
    t = tags[rows, cols]
    trunk, grass = t == 2, t == 3
    assert trunk.sum() > 20 and grass.sum() > 20
    step = np.abs(f[:, 5:7:2]).mean(axis=1)  # the range step to the next column on either side
    assert np.median(step[trunk]) < 0.05 < np.median(step[grass])
    assert return_features(scan, rows[:0], cols[:0], solid[:0], xy[:0], z[:0]).shape == (0, FEATURES)  # type: ignore[arg-type]
    # the ring features are the same with the metric ones after them or without
    ring = return_features(scan, rows, cols, solid, xy, z, metric=False)  # type: ignore[arg-type]
    assert ring.shape == (rows.size, RING_FEATURES) and FEATURES == RING_FEATURES + METRIC_FEATURES
    np.testing.assert_array_equal(f[:, :RING_FEATURES], ring)
    width = f[:, RING_FEATURES + 4 * 5 + 2]  # the run along the ring, in metres
    assert np.median(width[trunk]) > 0.2 > 0.1 > np.median(width[grass])


def test_the_metric_features_tell_a_stem_from_a_trunk_near_the_robot() -> None:
    """0.9 m ahead a column spans 3 mm: the ring features of a stem's and a trunk's middle returns are
    nearly the same flat surface (every step within 12 columns under 3 cm); the metric ones see the stem's
    sides 5-10 cm away (range steps beyond it), the trunk's run nearly 0.4 m wide, and the stem's top."""
    cfg = DWAConfig()
    middles = []
    for cyl in (Cylinder(0.9, 0.0, 0.06, 0.9), Cylinder(0.9, 0.0, 0.25, 3.0)):
        scan, _ = synthetic_scan_with_tags(np.random.default_rng(0), cylinders=(cyl,))
        rows, cols, xy, z = obstacle_cells(scan, cfg)
        solid = solid_returns(scan, rows, cols, cfg)
        f = return_features(scan, rows, cols, solid, xy, z)
        ring = int(np.flatnonzero(np.asarray(scan.elevation_rad) >= 0.0)[0])  # the lowest ring at or above 0
        on_ring = np.flatnonzero(rows == ring)
        middles.append(f[on_ring[np.argmin(np.abs(xy[on_ring, 1]))]])
    stem, trunk = middles
    steps = slice(5, 5 + 4 * 6, 2)
    assert np.abs(stem[steps]).max() < 0.03 and np.abs(trunk[steps]).max() < 0.03
    lateral = stem[RING_FEATURES : RING_FEATURES + 20 : 2]  # range steps at 0.05 ... 0.5 m to each side
    assert lateral[2:].min() > 0.5 and np.abs(trunk[RING_FEATURES : RING_FEATURES + 8 : 2]).max() < 0.1
    k = RING_FEATURES + 20
    assert stem[k + 2] < 0.15 < 0.3 < trunk[k + 2]  # the run's width [m]
    assert stem[k + 6] == 1.0 and trunk[k + 6] == 0.0  # a ring above passes over the stem's top


def test_the_layer_features_find_a_bush_behind_grass() -> None:
    """A wide trunk 2.5 m ahead behind 2 m of tall grass: the rays that pass through the grass give
    the trunk's returns, scattered among the grass's. No return lies behind the trunk's and many share
    its range; behind most grass returns lie others. The layer features follow the metric ones, which
    are the same either way, and need them."""
    cfg = DWAConfig()
    scan, tags = synthetic_scan_with_tags(np.random.default_rng(0), cylinders=(Cylinder(3.0, 0.0, 0.6, 2.0),),
                                          grass=(GrassVolume(0.3, 2.3, -2.0, 2.0, 0.9, 1.0),))
    rows, cols, xy, z = obstacle_cells(scan, cfg)
    solid = solid_returns(scan, rows, cols, cfg)
    f = return_features(scan, rows, cols, solid, xy, z, layer=True)
    assert f.shape == (rows.size, LAYERED_FEATURES) == (rows.size, FEATURES + LAYER_FEATURES)
    assert np.isfinite(f).all()
    np.testing.assert_array_equal(f[:, :FEATURES], return_features(scan, rows, cols, solid, xy, z))
    t = tags[rows, cols]
    trunk, grass = t == 2, t == 3
    assert trunk.sum() > 20 and grass.sum() > 20
    far_6, same_24 = f[:, FEATURES], f[:, FEATURES + 4]
    assert np.quantile(far_6[trunk], 0.9) == 0.0 < 0.2 < np.median(far_6[grass])
    assert np.median(same_24[trunk]) > np.median(same_24[grass])
    assert np.median(f[trunk, -1]) < 0.2 < np.median(f[grass, -1])  # the farthest return around lies behind
    # by the ground truth, most of the trunk's returns lie behind the grass; without the grass none
    behind = behind_vegetation(scan, tags, rows, cols, (3,))
    assert behind[trunk].mean() > 0.5
    trunk_only = (Cylinder(3.0, 0.0, 0.6, 2.0),)
    alone, alone_tags = synthetic_scan_with_tags(np.random.default_rng(0), cylinders=trunk_only)
    r2, c2, _, _ = obstacle_cells(alone, cfg)
    assert r2.size > 20 and not behind_vegetation(alone, alone_tags, r2, c2, (3,)).any()
    with pytest.raises(ValueError, match="set metric"):
        return_features(scan, rows, cols, solid, xy, z, metric=False, layer=True)
    with pytest.raises(ValueError, match="layer"):
        TaggerConfig(metric=False)


def test_targets_are_the_non_pliable_classes() -> None:
    names = ("ground", "rock", "trunk", "grass", "robot")
    target, usable = tagger_targets(np.array([0, 1, 2, 3, 4, -1]), names, (3,))
    np.testing.assert_array_equal(target, [False, True, True, False, False, False])
    np.testing.assert_array_equal(usable, [True, True, True, True, False, False])


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("tagger-data")
    rng = np.random.default_rng(3)
    synthetic_dataset(str(d), rng, observations=40, candidates=6, shard_size=10, worlds=40)
    return d


@pytest.fixture(scope="module")
def tagger_file(data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    tagger = train_tagger(data, TaggerConfig(epochs=6, returns_per_scan=400, batch=1024), progress=False)
    return save_tagger(tmp_path_factory.mktemp("tagger") / "tagger.npz", tagger)


def test_a_trained_tagger_tells_obstacles_from_grass(tagger_file: Path) -> None:
    """Trained on the synthetic scans' tags it classifies the held-out returns better than the
    majority class and finds most obstacle returns; the report scores the check with its returns."""
    tagger = load_tagger(tagger_file)
    r = tagger.report["test"]
    rates = r["tagger"]
    majority = max(rates["non_pliable"], rates["returns"] - rates["non_pliable"]) / rates["returns"]
    assert rates["accuracy"] > majority and rates["recall"] > 0.8
    assert 0.0 <= rates["check"]["fpr"] <= 1.0 and rates["check"]["samples"] > 0
    assert tagger.report["history"][-1]["train_loss"] < tagger.report["history"][0]["train_loss"]


def test_the_tagger_file_round_trips_and_bad_files_are_named(tagger_file: Path, tmp_path: Path) -> None:
    tagger = load_tagger(tagger_file)
    again = load_tagger(save_tagger(tmp_path / "again.npz", tagger))
    assert again == tagger and again.digest() == tagger.digest() and again.report == tagger.report
    with pytest.raises(TaggerError, match="no such file"):
        load_tagger(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(TaggerError, match="not a readable"):
        load_tagger(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", format=np.array("something-else"))
    with pytest.raises(TaggerError, match="format"):
        load_tagger(tmp_path / "other.npz")
    # a tagger of the ring features alone (before stop 33) reads back and takes them alone
    ring = load_tagger(save_tagger(tmp_path / "ring.npz", _constant_tagger(True, RING_FEATURES)))
    scan, _ = _scene(np.random.default_rng(1))
    metric = _constant_tagger(True, FEATURES)
    assert ring.features == RING_FEATURES and ring.feature_set(scan) == (False, False)  # type: ignore[arg-type]
    assert metric.feature_set(scan) == (True, False) and tagger.feature_set(scan) == (True, True)  # type: ignore[arg-type]
    assert load_tagger(save_tagger(tmp_path / "metric.npz", metric)).features == FEATURES
    assert ring.tag_scan(scan, DWAConfig())[2].all()  # type: ignore[arg-type]
    odd = save_tagger(tmp_path / "odd.npz", _constant_tagger(True, 40))
    with pytest.raises(TaggerError, match="takes 40 features"):
        load_tagger(odd)
    with pytest.raises(ValueError, match="takes 40 features"):
        _constant_tagger(True, 40).feature_set(scan)  # type: ignore[arg-type]


def test_the_tagged_rows_check_the_returns_the_tagger_marks() -> None:
    """A tagger that marks every return gives the all-returns row; one that marks none, a free row;
    the rows need a tagger and the prior."""
    scan, _ = _scene(np.random.default_rng(1))
    ahead = np.array([[0.8, 0.0], [0.5, 0.4]])
    params = GeometryPriorParams(enabled=True, wide_margin_m=0.2, tagged=True)
    assert params.checks[-2:] == TAGGED_CHECKS and params.features(T) == 5 * T
    every = geometry_prior(scan, ahead, T, DT, params=params, tagger=_constant_tagger(True))  # type: ignore[arg-type]
    none = geometry_prior(scan, ahead, T, DT, params=params, tagger=_constant_tagger(False))  # type: ignore[arg-type]
    assert every.shape == (2, 5 * T)
    np.testing.assert_array_equal(every[:, 3 * T : 4 * T], every[:, :T])
    assert not every[0, :T].all()  # the grass ahead is a wall to every return
    assert none[:, 3 * T :].all()
    np.testing.assert_array_equal(none[:, : 3 * T], every[:, : 3 * T])
    with pytest.raises(ValueError, match="tagger"):
        geometry_prior(scan, ahead, T, DT, params=params)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="enabled"):
        GeometryPriorParams(tagged=True)


def _sure_tagger(p: float) -> ReturnTagger:
    """A tagger that gives every return probability ``p`` of non-pliable; its own threshold 0.9."""
    t = _constant_tagger(True)
    biases = (*t.biases[:-1], np.full(1, math.log(p / (1.0 - p)), np.float32))
    return ReturnTagger(t.mean, t.std, t.weights, biases, threshold=0.9)


def test_the_level_rows_check_the_returns_tagged_at_their_thresholds(tagger_file: Path) -> None:
    """A return the tagger gives 0.7 counts at the level 0.5 and not at its own 0.9 or the level
    0.95; the first set of marks of tag_scan_levels is tag_scan's; with a trained tagger a lower level
    marks more, so its row is never freer."""
    scan, _ = _scene(np.random.default_rng(1))
    ahead = np.array([[0.8, 0.0], [0.5, 0.4], [0.3, -0.3]])
    params = GeometryPriorParams(enabled=True, tagged=True, tagged_levels=(0.5, 0.95))
    assert params.checks[-2:] == ("tagged_returns_at_0.5", "tagged_returns_at_0.95")
    assert params.features(T) == 5 * T
    g = geometry_prior(scan, ahead, T, DT, params=params, tagger=_sure_tagger(0.7))  # type: ignore[arg-type]
    np.testing.assert_array_equal(g[:, 3 * T : 4 * T], g[:, :T])  # every return, as the all-returns row
    assert not g[0, 3 * T : 4 * T].all()
    assert g[:, 2 * T : 3 * T].all() and g[:, 4 * T :].all()  # 0.7 is below 0.9 and 0.95
    trained = load_tagger(tagger_file)
    xy, solid, marks = trained.tag_scan_levels(scan, DWAConfig(), (0.2, 0.99))  # type: ignore[arg-type]
    xy1, solid1, own = trained.tag_scan(scan, DWAConfig())  # type: ignore[arg-type]
    assert marks.shape == (3, xy.shape[0])
    np.testing.assert_array_equal(marks[0], own)
    np.testing.assert_array_equal(xy, xy1)
    np.testing.assert_array_equal(solid, solid1)
    assert (marks[1] >= marks[2]).all() and marks[1].sum() > marks[2].sum()
    fan = np.stack(np.meshgrid(np.linspace(0.2, 1.0, 5), np.linspace(-0.6, 0.6, 5)), -1).reshape(-1, 2)
    levels = GeometryPriorParams(enabled=True, tagged=True, tagged_levels=(0.2, 0.99))
    rows = geometry_prior(scan, fan, T, DT, params=levels, tagger=trained).reshape(fan.shape[0], -1, T)  # type: ignore[arg-type]
    assert (rows[:, 3] <= rows[:, 4]).all()
    with pytest.raises(ValueError, match="distinct thresholds"):
        GeometryPriorParams(enabled=True, tagged=True, tagged_levels=(0.5, 0.5))
    with pytest.raises(ValueError, match="set tagged"):
        GeometryPriorParams(enabled=True, tagged_levels=(0.5,))
    assert GeometryPriorParams(enabled=True, tagged=True, tagged_levels=[0.5]).tagged_levels == (0.5,)


def test_a_model_trained_with_the_tagger_carries_it(data: Path, tagger_file: Path, tmp_path: Path) -> None:
    """The checkpoint holds the tagger it was trained with, its predictor computes the prior's rows
    with it, and the online prediction is the batched evaluation's."""
    from graspe.fusion.checkpoint import load_checkpoint
    from graspe.fusion.dataset import iter_shards, observation_from_record
    from graspe.fusion.evaluate import evaluate_checkpoint
    from graspe.fusion.model import TaggerBuffers
    from graspe.fusion.train import TrainConfig, predict_split, prepare_prior, prepare_split, train

    out = tmp_path / "tagged.pt"
    cfg = TrainConfig(profile="tiny", epochs=1, seed=0, geometry_prior=True, prior_tagger=str(tagger_file))
    train(data, out, cfg, progress=False)
    ckpt = load_checkpoint(out)
    tagger = load_tagger(tagger_file)
    assert ckpt.prior.tagged and ckpt.config["prior_tagger_digest"] == tagger.digest()
    assert ckpt.prior.tagger_features == LAYERED_FEATURES == tagger.features
    predictor = ckpt.predictor()
    assert predictor.tagger == tagger and predictor.net.traj_net.extra_features == 3 * ckpt.graph.horizon
    split = prepare_split(data, "test", predictor.preprocessor, "", progress=False)
    assert split is not None
    split.prior = prepare_prior(data, "test", "", progress=False, params=ckpt.prior, tagger=tagger)
    batched = predict_split(predictor.net, predictor.rasteriser, split)
    shard = next(iter_shards(data, "test"))
    online = predictor.predict(observation_from_record(shard, 0), shard.candidates[0]).e_hat
    np.testing.assert_allclose(online, batched[0], atol=2e-5)
    r = evaluate_checkpoint(out, data, "test", progress=False)
    assert r["samples"] == split.labels.shape[0] * split.labels.shape[1] and math.isfinite(r["mse"])
    with pytest.raises(ValueError, match="buffers hold a tagger of 63"):
        TaggerBuffers().load_tagger_(tagger)
    with pytest.raises(ValueError, match="tagger_features"):
        GeometryPriorParams(enabled=True, tagged=True, tagger_features=64)
    with pytest.raises(ValueError, match="geometry_prior"):
        TrainConfig(profile="tiny", prior_tagger=str(tagger_file))
    with pytest.raises(ValueError, match="prior_tagger"):
        TrainConfig(profile="tiny", geometry_prior=True, prior_tagged_levels=(0.5,))


def test_a_model_trained_with_level_rows_records_them(data: Path, tagger_file: Path, tmp_path: Path) -> None:
    """The levels travel in the checkpoint and size TrajNet's input; a resume with other levels is
    refused by name; the predictor's rows are the cached ones."""
    from graspe.fusion.checkpoint import CheckpointError, load_checkpoint
    from graspe.fusion.dataset import iter_shards, observation_from_record
    from graspe.fusion.train import TrainConfig, predict_split, prepare_prior, prepare_split, train

    out = tmp_path / "levels.pt"
    cfg = TrainConfig(profile="tiny", epochs=1, seed=0, geometry_prior=True, prior_tagger=str(tagger_file),
                      prior_tagged_levels=(0.5, 0.98))
    train(data, out, cfg, progress=False)
    ckpt = load_checkpoint(out)
    assert ckpt.prior.tagged_levels == (0.5, 0.98)
    assert ckpt.config["prior_tagged_levels"] == [0.5, 0.98]
    predictor = ckpt.predictor()
    assert predictor.net.traj_net.extra_features == 5 * ckpt.graph.horizon
    split = prepare_split(data, "test", predictor.preprocessor, "", progress=False)
    assert split is not None
    split.prior = prepare_prior(data, "test", "", progress=False, params=ckpt.prior, tagger=predictor.tagger)
    plain = GeometryPriorParams(enabled=True, tagged=True)
    three = prepare_prior(data, "test", "", progress=False, params=plain, tagger=predictor.tagger)
    assert split.prior is not None and three is not None
    assert split.prior.shape[2] == three.shape[2] + 2 * ckpt.graph.horizon
    shard = next(iter_shards(data, "test"))
    online = predictor.predict(observation_from_record(shard, 0), shard.candidates[0]).e_hat
    batched = predict_split(predictor.net, predictor.rasteriser, split)
    np.testing.assert_allclose(online, batched[0], atol=2e-5)
    other = TrainConfig(profile="tiny", epochs=2, seed=0, geometry_prior=True, prior_tagger=str(tagger_file),
                        prior_tagged_levels=(0.5,))
    with pytest.raises(CheckpointError, match="prior_tagged_levels"):
        train(data, out, other, resume=True, progress=False)
    train(data, out, dataclasses.replace(cfg, epochs=2), resume=True, progress=False)
    assert load_checkpoint(out).epoch == 2


def test_a_lone_mark_does_not_count_and_a_run_does() -> None:
    """With min_neighbours 2 a marked return counts only beside two more on its ring (within two
    columns, across the seam of a full revolution); without, every mark counts."""
    tagger = _constant_tagger(True)
    rows = np.array([0, 0, 0, 0, 3, 3, 3])
    cols = np.array([10, 11, 12, 40, 1798, 1799, 0])
    logits = np.array([5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0])
    runs = tagger.marks(logits, rows, cols, (16, 1800), circular=True, threshold=0.9, min_neighbours=2)
    np.testing.assert_array_equal(runs, [True, True, True, False, True, True, True])
    seam = tagger.marks(logits, rows, cols, (16, 1800), circular=False, threshold=0.9, min_neighbours=2)
    assert not seam[4:].any() and seam[:3].all()  # without wrapping the three at the seam are apart
    every = tagger.marks(logits, rows, cols, (16, 1800), circular=True, threshold=0.9, min_neighbours=0)
    assert every.all()
    low = tagger.marks(np.ones(7), rows, cols, (16, 1800), circular=True, threshold=0.9, min_neighbours=0)
    assert not low.any()  # 1.0 is below the log-odds of 0.9
    with pytest.raises(ValueError, match="min_neighbours"):
        ReturnTagger(tagger.mean, tagger.std, tagger.weights, tagger.biases, 0.9, 5)


def test_the_train_tagger_command(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``graspe train-tagger`` writes a loadable tagger with the settings given and prints its
    report; a bad setting is an error that names it, and nothing is written."""
    import json

    from scenarios.cli import main

    out = tmp_path / "t.npz"
    args = ["train-tagger", "--data", str(data), "--out", str(out), "--epochs", "1",
            "--returns-per-scan", "100", "--threshold", "0.8", "--min-neighbours", "1", "--threads", "1",
            "--quiet", "--json"]
    assert main(args) == 0
    printed = json.loads(capsys.readouterr().out)
    tagger = load_tagger(out)
    assert printed["out"] == str(out) and "check" in printed["test"]["tagger"]
    assert tagger.min_neighbours == 1 and abs(tagger.threshold - 0.8) < 1e-6
    assert tagger.features == LAYERED_FEATURES
    assert printed["config"]["metric"] is printed["config"]["layer"] is True
    ring = tmp_path / "ring.npz"
    assert main([*args[:4], str(ring), *args[5:], "--ring-features-only"]) == 0
    capsys.readouterr()
    assert load_tagger(ring).features == RING_FEATURES
    metric = tmp_path / "metric.npz"
    assert main([*args[:4], str(metric), *args[5:], "--without-layer-features", "--behind-weight", "5"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert load_tagger(metric).features == FEATURES and report["config"]["behind_weight"] == 5.0
    behind = report["test"]["tagger"]["behind_vegetation"]
    assert report["train_behind_vegetation"] >= 0 and behind["returns"] >= 0
    assert behind["recall"] is None or 0.0 <= behind["recall"] <= 1.0
    with pytest.raises(ParameterError, match="behind_weight"):
        TaggerConfig(behind_weight=0.0)
    bad = tmp_path / "bad.npz"
    assert main(["train-tagger", "--data", str(data), "--out", str(bad), "--threshold", "1.5"]) == 2
    assert "threshold" in capsys.readouterr().err and not bad.exists()


def test_the_tags_of_the_last_scan_are_kept_for_the_same_call(tagger_file: Path) -> None:
    """tag_returns called again for the same scan object and returns gives the same read-only array
    without recomputing it (the prior and the planner tag one scan per cycle); another scan, other
    returns or other levels are tagged anew, as a fresh tagger tags them; a pickled copy starts empty."""
    import pickle

    trained = load_tagger(tagger_file)
    fresh = load_tagger(tagger_file)
    scan, _ = _scene(np.random.default_rng(1))
    other, _ = _scene(np.random.default_rng(2))
    c = DWAConfig()
    rows, cols, xy, z = obstacle_cells(scan, c)  # type: ignore[arg-type]
    solid = solid_returns(scan, rows, cols, c)  # type: ignore[arg-type]
    first = trained.tag_returns(scan, rows, cols, xy, z, solid)  # type: ignore[arg-type]
    assert not first.flags.writeable
    assert trained.tag_returns(scan, rows.copy(), cols, xy, z, solid) is first  # type: ignore[arg-type]
    assert trained.tag_returns(scan, rows, cols, xy, z, solid, (0.3,)) is not first  # type: ignore[arg-type]
    part = (rows[1:], cols[1:], xy[1:], z[1:], solid[1:])
    np.testing.assert_array_equal(trained.tag_returns(scan, *part), fresh.tag_returns(scan, *part))  # type: ignore[arg-type]
    o_rows, o_cols, o_xy, o_z = obstacle_cells(other, c)  # type: ignore[arg-type]
    o_solid = solid_returns(other, o_rows, o_cols, c)  # type: ignore[arg-type]
    np.testing.assert_array_equal(trained.tag_returns(other, o_rows, o_cols, o_xy, o_z, o_solid),  # type: ignore[arg-type]
                                  fresh.tag_returns(other, o_rows, o_cols, o_xy, o_z, o_solid))  # type: ignore[arg-type]
    copy_ = pickle.loads(pickle.dumps(trained))
    assert copy_ == trained and copy_._last == []


def test_a_layered_taggers_run_counts_the_marks_in_the_returns_layer() -> None:
    """The rays that reach a bush through grass are scattered: marks every third column of a ring
    have no marked neighbour within two columns, so the ring's run drops them; in their layer (the
    same range, six columns to each side, on the ring and the rings beside it) they have four and
    stay. A lone mark, or marks at other ranges, still go."""
    tagger = _constant_tagger(True, LAYERED_FEATURES)
    shape = (16, 120)
    ranges = np.full(shape, np.nan, np.float32)
    cols = np.arange(30, 60, 3)
    rows = np.full(cols.size, 8)
    ranges[8, cols] = 2.5
    lone_r, lone_c = np.array([3]), np.array([90])
    ranges[3, 90] = 4.0
    far_r, far_c = np.array([8, 8]), np.array([70, 73])
    ranges[8, [70, 73]] = [1.0, 3.0]  # three columns apart, but 2 m apart in range
    rows, cols = np.concatenate([rows, lone_r, far_r]), np.concatenate([cols, lone_c, far_c])
    logits = np.full(rows.size, 10.0)
    ring = tagger.marks(logits, rows, cols, shape, True, min_neighbours=2)
    layer = tagger.marks(logits, rows, cols, shape, True, min_neighbours=2, ranges=ranges)
    assert not ring.any()
    np.testing.assert_array_equal(layer, [True] * 10 + [False] * 3)
    assert tagger.marks(logits, rows, cols, shape, True, min_neighbours=0, ranges=ranges).all()
