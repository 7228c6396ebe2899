"""The obstacle segmenter: its input, training on ground-truth image tags, its file, the camera rows."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from graspe.fusion.prior import (
    CAMERA_CHECKS,
    MEMORY_CHECK,
    MEMORY_MARGIN_CHECK,
    NEAR_BODY_CHECK,
    TAGGED_CHECKS,
    GeometryPriorParams,
    PriorMemory,
    geometry_prior,
    off_body,
)
from graspe.fusion.segmenter import (
    ObstacleSegmenter,
    SegmenterConfig,
    SegmenterError,
    SegmenterModule,
    SegmenterNet,
    load_segmenter,
    long_runs,
    prepare_images,
    save_segmenter,
    train_segmenter,
)
from graspe.fusion.synthetic import (
    DEFAULT_CAMERA_INTRINSICS,
    DEFAULT_CAMERA_MOUNT,
    Box,
    Cylinder,
    synthetic_dataset,
    synthetic_scan_with_tags,
    synthetic_scene_image,
)
from graspe.interfaces import CameraFrame
from graspe.planner.dwa import DWAConfig

torch.set_num_threads(1)
T, DT = 10, 0.3


def _constant_segmenter(obstacle: bool) -> ObstacleSegmenter:
    """A segmenter whose verdict is the same for every pixel (zero head weights, a large bias)."""
    net = SegmenterNet(2)
    with torch.no_grad():
        net.head.weight.zero_()
        net.head.bias.fill_(10.0 if obstacle else -10.0)
    return ObstacleSegmenter(net, scale=2, threshold=0.5, min_run=2)


def test_long_runs_keep_the_foot_of_tall_runs_only() -> None:
    m = np.zeros((8, 3), bool)
    m[1:2, 0] = True  # one pixel tall
    m[2:6, 1] = True  # four tall
    m[6:8, 2] = True  # two tall, down to the bottom edge
    out = long_runs(m, 2)
    assert not out[:, 0].any() and out[5, 1] and out[7, 2]
    np.testing.assert_array_equal(long_runs(m, 1), m)
    assert not long_runs(m, 5).any()


def test_the_input_is_the_same_for_a_dark_and_a_bright_frame() -> None:
    """Standardised per image and channel, so low light is stretched before it is read."""
    img, _ = synthetic_scene_image(np.random.default_rng(0), cylinders=(Cylinder(3.0, 0.0, 0.3, 4.0),))
    dark = (img.astype(np.float32) * 0.2).astype(np.uint8)
    a, b = prepare_images(img, 2), prepare_images(dark, 2)
    assert a.shape == (1, 3, 120, 160)
    assert float(torch.corrcoef(torch.stack([a.flatten(), b.flatten()]))[0, 1]) > 0.9
    with pytest.raises(ValueError, match="uint8"):
        prepare_images(img.astype(np.float32), 2)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("segmenter-data")
    synthetic_dataset(str(d), np.random.default_rng(5), observations=48, candidates=6, shard_size=12,
                      worlds=48, image_tags=True)
    return d


@pytest.fixture(scope="module")
def segmenter_file(data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    cfg = SegmenterConfig(epochs=8, batch=8, width=4, train_every=1, lr=0.01)
    seg = train_segmenter(data, cfg, progress=False)
    return save_segmenter(tmp_path_factory.mktemp("segmenter") / "seg.pt", seg)


def test_a_trained_segmenter_finds_trunks_and_rocks(segmenter_file: Path) -> None:
    """Trained on the synthetic scenes' tags its loss falls, and on held-out scenes it finds most
    obstacle pixels with more hits than false alarms."""
    seg = load_segmenter(segmenter_file)
    history = seg.report["history"]
    assert history[-1]["train_loss"] < 0.7 * history[0]["train_loss"]
    px = seg.report["test"]["pixels"]
    assert px["recall"] > 0.6 and px["precision"] > 0.6
    by = seg.report["test"]["by_condition"]  # the same rates per condition, which add up to the whole
    assert by and set(by) <= {"clear", "low_light", "occlusion", "grass"}
    assert sum(c["pixels"] for c in by.values()) == px["pixels"]


def test_the_segmenter_file_round_trips_and_bad_files_are_named(segmenter_file: Path, tmp_path: Path) -> None:
    seg = load_segmenter(segmenter_file)
    again = load_segmenter(save_segmenter(tmp_path / "again.pt", seg))
    assert again.digest() == seg.digest() and again.report == seg.report
    assert again.settings() == seg.settings()
    with pytest.raises(SegmenterError, match="no such file"):
        load_segmenter(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(SegmenterError, match="not a readable"):
        load_segmenter(tmp_path / "junk.pt")
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(SegmenterError, match="format"):
        load_segmenter(tmp_path / "other.pt")
    torch.save({"format": "graspe-obstacle-segmenter-1", "settings": json.dumps(seg.settings()),
                "report": "{}", "state_dict": {}}, tmp_path / "empty.pt")
    with pytest.raises(SegmenterError, match="malformed"):
        load_segmenter(tmp_path / "empty.pt")


def test_the_module_holds_a_frozen_copy() -> None:
    """Inside a model the segmenter takes no gradients, stays in eval mode, and gives back the same
    segmenter it was given."""
    seg = _constant_segmenter(True)
    seg.threshold, seg.min_run = float(np.float32(0.7)), 3
    module = SegmenterModule(2)
    module.load_segmenter_(seg)
    module.train()
    assert not module.training and not any(p.requires_grad for p in module.parameters())
    back = module.segmenter()
    assert back.digest() == seg.digest()
    with pytest.raises(ValueError, match="width"):
        SegmenterModule(4).load_segmenter_(seg)


def test_the_camera_rows_add_the_ground_contacts_to_the_tagged_returns() -> None:
    """With a segmenter that marks no pixel the camera rows are the tagged rows; with one that marks
    every pixel an obstacle stands at the foot of the image and forward candidates are blocked; the
    rows need a segmenter and the tagged rows."""
    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger

    rng = np.random.default_rng(2)
    scan, _ = synthetic_scan_with_tags(rng, cylinders=(Cylinder(6.0, 3.0, 0.2, 2.0),))
    image, _ = synthetic_scene_image(rng, boxes=(Box(2.5, 0.0, 0.15, 0.4, 0.4, 0.3),))
    frame = CameraFrame(0.0, image, DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT)
    ahead = np.array([[0.8, 0.0], [0.3, 0.9]])
    params = GeometryPriorParams(enabled=True, wide_margin_m=0.2, tagged=True, camera=True, camera_width=2)
    assert params.checks[-4:] == TAGGED_CHECKS + CAMERA_CHECKS and params.features(T) == 7 * T
    tagger = _constant_tagger(False)
    none = geometry_prior(scan, ahead, T, DT, params=params, tagger=tagger, image=frame,  # type: ignore[arg-type]
                          segmenter=_constant_segmenter(False))
    every = geometry_prior(scan, ahead, T, DT, params=params, tagger=tagger, image=frame,  # type: ignore[arg-type]
                           segmenter=_constant_segmenter(True))
    np.testing.assert_array_equal(none[:, 5 * T :], none[:, 3 * T : 5 * T])
    assert none[:, 3 * T :].all() and not every[0, 5 * T :].all()
    np.testing.assert_array_equal(every[:, : 5 * T], none[:, : 5 * T])
    no_image = geometry_prior(scan, ahead, T, DT, params=params, tagger=tagger,  # type: ignore[arg-type]
                              segmenter=_constant_segmenter(True))
    np.testing.assert_array_equal(no_image, none)
    with pytest.raises(ValueError, match="segmenter"):
        geometry_prior(scan, ahead, T, DT, params=params, tagger=tagger, image=frame)  # type: ignore[arg-type]
    seg_every = _constant_segmenter(True)
    given = geometry_prior(scan, ahead, T, DT, params=params, tagger=tagger,  # type: ignore[arg-type]
                           image=frame, contacts=lambda: seg_every.contact(frame))
    np.testing.assert_array_equal(given, every)  # contacts computed elsewhere: the same rows
    calls: list[int] = []
    plain = GeometryPriorParams(enabled=True, wide_margin_m=0.2, tagged=True)
    geometry_prior(scan, ahead, T, DT, params=plain, tagger=tagger,  # type: ignore[arg-type]
                   contacts=lambda: calls.append(1))  # type: ignore[arg-type, func-returns-value]
    assert calls == []  # no camera rows: the contacts are not asked for
    with pytest.raises(ValueError, match="tagged"):
        GeometryPriorParams(enabled=True, camera=True)


def test_the_near_body_row_leaves_out_what_the_robot_stands_in() -> None:
    """With ``near_body_m`` a last row checks the camera rows' points without those within that
    distance of the body's outline: a leaf 0.07 m beside the body blocks every candidate, standing
    still too, in the camera row and none in the last; a trunk 2 m ahead blocks the forward
    candidate in both rows at the same step. The row needs the camera rows and a distance in (0, 0.5]."""
    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger

    scan, _ = synthetic_scan_with_tags(np.random.default_rng(3))  # open ground: no return in the way
    ahead = np.array([[0.8, 0.0], [0.0, 0.0], [0.3, 0.9]])
    params = GeometryPriorParams(enabled=True, tagged=True, camera=True, camera_width=2, near_body_m=0.1)
    assert params.checks[-2:] == (CAMERA_CHECKS[0], NEAR_BODY_CHECK) and params.features(T) == 5 * T
    tagger = _constant_tagger(False)
    leaf, trunk = np.array([[0.0, 0.32]]), np.array([[2.0, 0.0]])

    def rows(points: np.ndarray) -> np.ndarray:
        g = geometry_prior(scan, ahead, T, DT, params=params, tagger=tagger,  # type: ignore[arg-type]
                           contacts=lambda: points)
        return g.reshape(len(ahead), 5, T)

    g = rows(leaf)
    assert not g[:, 3].any() and g[:, 4].all()  # the camera row blocked from step 0, the last one free
    both, alone = rows(np.concatenate([leaf, trunk])), rows(trunk)
    np.testing.assert_array_equal(both[:, 4], alone[:, 3])
    first = int(np.argmin(alone[0, 3]))
    assert 0 < first < T and both[1:, 4].all()
    np.testing.assert_array_equal(off_body(np.array([[0.0, 0.32], [0.0, 0.36], [0.64, 0.0], [0.66, 0.0]]),
                                           DWAConfig(), 0.1), [False, True, False, True])
    with pytest.raises(ValueError, match="set camera"):
        GeometryPriorParams(enabled=True, tagged=True, near_body_m=0.1)
    for bad in (0.0, 0.6, float("nan"), True):
        with pytest.raises(ValueError, match="near_body_m"):
            GeometryPriorParams(enabled=True, tagged=True, camera=True, near_body_m=bad)  # type: ignore[arg-type]


def _online_is_batched(data: Path, ckpt: Any, predictor: Any) -> tuple[Any, Any, np.ndarray]:
    """The test split's first shard, its first observation and the online E_hat of its first candidates,
    after checking that E_hat against the batched evaluation of the split with the checkpoint's prior."""
    from graspe.fusion.dataset import iter_shards, observation_from_record
    from graspe.fusion.train import predict_split, prepare_prior, prepare_split

    split = prepare_split(data, "test", predictor.preprocessor, "", progress=False)
    assert split is not None
    split.prior = prepare_prior(data, "test", "", progress=False, params=ckpt.prior, tagger=predictor.tagger,
                                segmenter=predictor.segmenter)
    batched = predict_split(predictor.net, predictor.rasteriser, split)
    shard = next(iter_shards(data, "test"))
    obs0 = observation_from_record(shard, 0)
    online = predictor.predict(obs0, shard.candidates[0]).e_hat
    np.testing.assert_allclose(online, batched[0], atol=2e-5)
    return shard, obs0, online


def test_a_model_trained_with_the_segmenter_carries_it(data: Path, segmenter_file: Path,
                                                       tmp_path: Path) -> None:
    """The checkpoint holds the segmenter it was trained with, its predictor computes the camera rows
    with it, and the online prediction is the batched evaluation's."""
    from graspe.fusion.checkpoint import load_checkpoint
    from graspe.fusion.evaluate import evaluate_checkpoint
    from graspe.fusion.tagger import save_tagger
    from graspe.fusion.train import TrainConfig, train
    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger

    tagger_file = save_tagger(tmp_path / "tagger.npz", _constant_tagger(True))
    out = tmp_path / "camera.pt"
    cfg = TrainConfig(profile="tiny", epochs=1, seed=0, geometry_prior=True, prior_tagger=str(tagger_file),
                      prior_segmenter=str(segmenter_file))
    train(data, out, cfg, progress=False)
    ckpt = load_checkpoint(out)
    seg = load_segmenter(segmenter_file)
    assert ckpt.prior.camera and ckpt.config["prior_segmenter_digest"] == seg.digest()
    predictor = ckpt.predictor()
    assert predictor.segmenter is not None and predictor.segmenter.digest() == seg.digest()
    assert predictor.net.traj_net.extra_features == 4 * ckpt.graph.horizon
    shard, obs0, online = _online_is_batched(data, ckpt, predictor)
    # in ONNX Runtime the segmenter runs in a session on the caller's thread beside the scan's prior
    ort = ckpt.predictor(runtime="onnxruntime")
    assert ort.segmenter is not None and ort.segmenter.digest() == seg.digest()
    for _ in range(2):
        p = ort.predict(obs0, shard.candidates[0])
        np.testing.assert_allclose(p.e_hat, online, atol=1e-4)
        assert "contacts" in p.timings_ms
    # in PyTorch a frozen trace of it runs there too; run as it is, it stays in the prior's thread, and
    # the two give the same E_hat bit for bit
    traced = [predictor.predict(obs0, shard.candidates[0]) for _ in range(2)][-1]  # the second: the trace's
    assert "contacts" in traced.timings_ms and "segmenter" in predictor.traces.traced()
    eager = ckpt.predictor()
    assert eager.segmenter is not None
    eager.segmenter.runner = None
    untraced = eager.predict(obs0, shard.candidates[0])
    assert "contacts" not in untraced.timings_ms
    np.testing.assert_array_equal(traced.e_hat, untraced.e_hat)
    assert ort.segmenter.runner is not None and ort.segmenter.runner.sessions() == 1

    def broken(frame: object) -> np.ndarray:
        raise RuntimeError("segmenter broke")

    working = ort.segmenter.contact
    ort.segmenter.contact = broken  # type: ignore[method-assign]
    with pytest.raises(RuntimeError, match="segmenter broke"):
        ort.predict(obs0, shard.candidates[0])
    ort.segmenter.contact = working  # type: ignore[method-assign]
    np.testing.assert_allclose(ort.predict(obs0, shard.candidates[0]).e_hat, online, atol=1e-4)  # not stuck
    r = evaluate_checkpoint(out, data, "test", progress=False)
    assert math.isfinite(r["mse"])
    with pytest.raises(ValueError, match="prior_tagger"):
        TrainConfig(profile="tiny", geometry_prior=True, prior_segmenter=str(segmenter_file))


def test_the_train_segmenter_command(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``graspe train-segmenter`` writes a loadable segmenter with the settings given and prints its
    report (with the check's rates when given a tagger); a bad setting is an error that names it, and
    nothing is written; a data set without image tags is named."""
    from graspe.fusion.tagger import save_tagger
    from scenarios.cli import main
    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger

    tagger = save_tagger(tmp_path / "tagger.npz", _constant_tagger(True))
    out = tmp_path / "s.pt"
    args = ["train-segmenter", "--data", str(data), "--out", str(out), "--epochs", "1", "--width", "2",
            "--threshold", "0.6", "--min-run", "3", "--tagger", str(tagger), "--threads", "1", "--quiet",
            "--json"]
    assert main(args) == 0
    printed = json.loads(capsys.readouterr().out)
    seg = load_segmenter(out)
    assert printed["out"] == str(out) and seg.min_run == 3 and abs(seg.threshold - 0.6) < 1e-6
    check = printed["test"]["check"]["margin planner"]
    assert {"tagger", "tagger+segmenter", "tagger+perfect_segmentation"} <= set(check)
    assert "tagger+segmenter threshold 0.5, min_run 2" in printed["val"]["check"]["margin 0.2"]
    bad = tmp_path / "bad.pt"
    assert main(["train-segmenter", "--data", str(data), "--out", str(bad), "--threshold", "1.5"]) == 2
    assert "threshold" in capsys.readouterr().err and not bad.exists()
    plain = tmp_path / "plain"
    synthetic_dataset(str(plain), np.random.default_rng(1), observations=4, candidates=3, worlds=4)
    assert main(["train-segmenter", "--data", str(plain), "--out", str(bad), "--quiet"]) == 2
    assert "image_tags" in capsys.readouterr().err


def _train_with_a_last_row(data: Path, segmenter_file: Path, tmp_path: Path, check: str, rows: int = 5,
                           **row: Any) -> tuple[Any, Any, Any, Path]:
    """A tiny model trained on ``data`` with the camera rows and more (``row``: TrainConfig's options
    for them), whose last row is ``check`` (``rows`` rows in all): its config, checkpoint, predictor and
    the tagger file."""
    from graspe.fusion.checkpoint import load_checkpoint
    from graspe.fusion.tagger import save_tagger
    from graspe.fusion.train import TrainConfig, train
    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger

    tagger_file = save_tagger(tmp_path / "tagger.npz", _constant_tagger(True))
    out = tmp_path / f"{check}.pt"
    cfg = TrainConfig(profile="tiny", epochs=1, seed=0, geometry_prior=True, prior_tagger=str(tagger_file),
                      prior_segmenter=str(segmenter_file), **row)
    train(data, out, cfg, progress=False)
    ckpt = load_checkpoint(out)
    predictor = ckpt.predictor()
    assert ckpt.prior.checks[-1] == check
    assert predictor.net.traj_net.extra_features == rows * ckpt.graph.horizon
    return cfg, ckpt, predictor, tagger_file


def test_a_model_with_the_near_body_row(data: Path, segmenter_file: Path, tmp_path: Path) -> None:
    """``prior_near_body_m`` trains a model with the last row, its checkpoint records the distance, and
    its online prediction is the batched evaluation's; the option needs the segmenter."""
    from graspe.fusion.train import TrainConfig

    _, ckpt, predictor, tagger_file = _train_with_a_last_row(data, segmenter_file, tmp_path, NEAR_BODY_CHECK,
                                                             prior_near_body_m=0.1)
    assert ckpt.prior.near_body_m == 0.1
    _online_is_batched(data, ckpt, predictor)
    with pytest.raises(ValueError, match="prior_near_body_m"):
        TrainConfig(profile="tiny", geometry_prior=True, prior_tagger=str(tagger_file), prior_near_body_m=0.1)
    with pytest.raises(ValueError, match="near_body_m"):
        TrainConfig(profile="tiny", geometry_prior=True, prior_tagger=str(tagger_file),
                    prior_segmenter=str(segmenter_file), prior_near_body_m=0.7)


def test_the_memory_row_keeps_what_earlier_observations_showed() -> None:
    """With ``memory_s`` a last row checks the camera rows' points joined by the remembered ones: a
    trunk 2 m ahead seen by two observations still blocks the forward candidate when the next scan
    shows nothing (the lens and the rings covered by leaves) and the robot has walked on; the camera
    row does not see it. One observation is not enough; the same observation asked again gets the
    same rows; one within the memory's period is not taken in; the trunk is forgotten after
    ``memory_s`` and when time runs backwards (a new drive). The row
    needs a memory, the camera rows and a time in (0, 60] s."""
    import dataclasses

    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger

    trunk, _ = synthetic_scan_with_tags(np.random.default_rng(4), cylinders=(Cylinder(2.0, 0.0, 0.2, 2.0),))
    blind = dataclasses.replace(trunk, ranges_m=np.full_like(trunk.ranges_m, np.nan))
    ahead = np.array([[0.8, 0.0], [0.3, 0.9]])
    params = GeometryPriorParams(enabled=True, tagged=True, camera=True, camera_width=2, memory_s=5.0)
    assert params.checks[-2:] == (CAMERA_CHECKS[0], MEMORY_CHECK) and params.features(T) == 5 * T
    tagger = _constant_tagger(True)
    memory = PriorMemory(params)

    def rows(scan: object, stamp: float, x: float = 0.0) -> np.ndarray:
        g = geometry_prior(scan, ahead, T, DT, params=params, tagger=tagger,  # type: ignore[arg-type]
                           contacts=lambda: np.zeros((0, 2)), memory=memory, stamp_s=stamp,
                           pose=(x, 0.0, 0.0))
        return g.reshape(len(ahead), 5, T)

    def with_scan_stamp(scan: object, stamp: float) -> object:
        return dataclasses.replace(scan, stamp_s=stamp)  # type: ignore[type-var]

    for stamp in (0.5, 1.0):  # seen twice: nothing remembered yet at either
        g = rows(with_scan_stamp(trunk, stamp), stamp)
        assert not g[0, 3].all()
        np.testing.assert_array_equal(g[:, 4], g[:, 3])
    g = rows(with_scan_stamp(blind, 1.5), 1.5, 0.2)
    assert g[:, 3].all() and not g[0, 4].all()  # the camera row free, the memory row blocked ahead
    first = int(np.argmin(g[0, 4]))
    np.testing.assert_array_equal(rows(with_scan_stamp(blind, 1.5), 1.5, 0.2), g)  # asked again
    held = len(memory)
    np.testing.assert_array_equal(rows(with_scan_stamp(blind, 1.6), 1.6, 0.2)[:, 4], g[:, 4])
    assert len(memory) == held  # within the period: not taken in
    assert rows(with_scan_stamp(blind, 8.0), 8.0, 0.2)[:, 4].all()  # older than memory_s: forgotten
    assert 0 < first < T
    memory.clear()
    for stamp in (0.5, 1.0):
        rows(with_scan_stamp(trunk, stamp), stamp)
    assert not rows(with_scan_stamp(blind, 1.5), 1.5)[0, 4].all()
    assert rows(with_scan_stamp(blind, 0.5), 0.5)[:, 4].all()  # back in time: a new drive
    with pytest.raises(ValueError, match="PriorMemory"):
        geometry_prior(trunk, ahead, T, DT, params=params, tagger=tagger,  # type: ignore[arg-type]
                       contacts=lambda: np.zeros((0, 2)))
    with pytest.raises(ValueError, match="no memory row"):
        PriorMemory(GeometryPriorParams(enabled=True))
    with pytest.raises(ValueError, match="set camera"):
        GeometryPriorParams(enabled=True, tagged=True, memory_s=5.0)
    for bad in (0.0, 61.0, float("nan"), True):
        with pytest.raises(ValueError, match="memory_s"):
            GeometryPriorParams(enabled=True, tagged=True, camera=True, memory_s=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="memory_period_s"):
        GeometryPriorParams(enabled=True, tagged=True, camera=True, memory_s=5.0, memory_period_s=-1.0)


def test_the_memory_margin_row_checks_the_memory_rows_points_with_its_margin() -> None:
    """With ``memory_margin_m`` one more row checks the memory row's points with that margin: a trunk
    whose edge a straight candidate passes 9 cm beside the body blocks it at the planner's 0.1 m and
    leaves it free at 0.05 m; one 3 cm beside blocks it in both; the other rows are those without
    it. The row needs the memory row and a margin in [0, 1] m. (A far point fixes the check's grid, whose
    cells are 5 cm, so that neither edge falls on a cell boundary.)"""
    from tests.graspe.fusion.test_fusion_tagger import _constant_tagger

    tagger = _constant_tagger(True)
    cfg = DWAConfig()
    half_width = 0.5 * cfg.footprint_width_m
    base = GeometryPriorParams(enabled=True, tagged=True, camera=True, camera_width=2, memory_s=5.0)
    params = GeometryPriorParams(enabled=True, tagged=True, camera=True, camera_width=2, memory_s=5.0,
                                 memory_margin_m=0.05)
    assert params.checks == (*base.checks, MEMORY_MARGIN_CHECK) and params.features(T) == 6 * T
    ahead = np.array([[0.5, 0.0]])

    def rows(p: GeometryPriorParams, y: float) -> np.ndarray:
        g = geometry_prior(None, ahead, T, DT, cfg, params=p, tagger=tagger,
                           contacts=lambda: np.array([[1.0, y], [5.0, -3.013]]), memory=PriorMemory(p),
                           stamp_s=1.0)
        return g.reshape(len(ahead), len(p.checks), T)

    brushing = rows(params, half_width + 0.09)
    assert not brushing[0, -2].all() and brushing[0, -1].all()
    np.testing.assert_array_equal(brushing[:, :-1], rows(base, half_width + 0.09))
    touching = rows(params, half_width + 0.03)
    assert not touching[0, -2].all() and not touching[0, -1].all()
    with pytest.raises(ValueError, match="set memory_s"):
        GeometryPriorParams(enabled=True, tagged=True, camera=True, memory_margin_m=0.05)
    for bad in (-0.01, 1.5, float("nan"), True):
        with pytest.raises(ValueError, match="memory_margin_m"):
            GeometryPriorParams(enabled=True, tagged=True, camera=True, memory_s=5.0,
                                memory_margin_m=bad)  # type: ignore[arg-type]
    assert GeometryPriorParams(enabled=True, tagged=True, camera=True, memory_s=5.0,
                               memory_margin_m=0.0).checks[-1] == MEMORY_MARGIN_CHECK


def _drives(tmp_path: Path) -> Path:
    """A synthetic data set of drives 0.5 s apart (world 23's drive is the test split)."""
    drives = tmp_path / "drives"
    synthetic_dataset(str(drives), np.random.default_rng(6), observations=96, candidates=5, shard_size=4,
                      worlds=24, image_tags=True, drive_period_s=0.5)
    return drives


def _drive_is_batched(drives: Path, ckpt: Any, predictor: Any,
                      repeats: int = 1) -> tuple[Any, Any, np.ndarray]:
    """The test split (with the checkpoint's prior), its first shard and the batched E_hat, after checking
    that the observations of that drive scored online in order, each ``repeats`` times, give it."""
    from graspe.fusion.dataset import iter_shards, observation_from_record
    from graspe.fusion.train import predict_split, prepare_prior, prepare_split

    split = prepare_split(drives, "test", predictor.preprocessor, "", progress=False)
    assert split is not None
    split.prior = prepare_prior(drives, "test", "", progress=False, params=ckpt.prior,
                                tagger=predictor.tagger, segmenter=predictor.segmenter)
    assert split.prior is not None
    batched = predict_split(predictor.net, predictor.rasteriser, split)
    shard = next(iter_shards(drives, "test"))
    for row in range(len(shard)):
        obs = observation_from_record(shard, row)
        for _ in range(repeats):
            e_hat = predictor.predict(obs, shard.candidates[row]).e_hat
            np.testing.assert_allclose(e_hat, batched[row], atol=2e-5)
    return split, shard, batched


def test_a_model_with_the_memory_row_remembers_the_drive(segmenter_file: Path, tmp_path: Path) -> None:
    """``prior_memory_s`` trains a model with the memory row on a data set of drives; its checkpoint
    records the memory; online, the observations of a test drive scored in order (each twice) give the
    batched evaluation's E_hat, and after ``reset`` the first one again gives its own; a navigator
    resets it. A data set without odometry is refused by name."""
    from graspe.fusion.dataset import observation_from_record
    from graspe.fusion.errors import DatasetError
    from graspe.fusion.train import TrainConfig, train

    drives = _drives(tmp_path)
    cfg, ckpt, predictor, tagger_file = _train_with_a_last_row(drives, segmenter_file, tmp_path, MEMORY_CHECK,
                                                               prior_memory_s=5.0)
    assert ckpt.prior.memory_s == 5.0
    split, shard, batched = _drive_is_batched(drives, ckpt, predictor, repeats=2)
    k = 5
    remembered = split.prior.reshape(len(split.prior), k, -1, ckpt.graph.horizon)
    assert (remembered[:, :, -1] != remembered[:, :, -2]).any()  # the memory row adds something
    predictor.reset()
    assert predictor.prior_memory is not None and len(predictor.prior_memory) == 0
    first = predictor.predict(observation_from_record(shard, 0), shard.candidates[0])
    np.testing.assert_allclose(first.e_hat, batched[0], atol=2e-5)
    with pytest.raises(ValueError, match="prior_memory_s"):
        TrainConfig(profile="tiny", geometry_prior=True, prior_tagger=str(tagger_file), prior_memory_s=5.0)
    plain = tmp_path / "plain"
    synthetic_dataset(str(plain), np.random.default_rng(6), observations=8, candidates=5, shard_size=4,
                      worlds=2, image_tags=True)
    for f in sorted(plain.glob("shard-*.npz")):
        with np.load(f) as npz:
            arrays = {n: npz[n] for n in npz.files if n != "odometry"}
        np.savez_compressed(f, **arrays)
    with pytest.raises(DatasetError, match="odometry"):
        train(plain, tmp_path / "refused.pt", cfg, progress=False)


def test_a_model_with_the_memory_margin_row(segmenter_file: Path, tmp_path: Path) -> None:
    """``prior_memory_margin_m`` trains a model with the memory row and its margin row, its checkpoint
    records the margin, online prediction remembers as the batched evaluation does; the option needs the
    memory row."""
    from graspe.fusion.train import TrainConfig

    drives = _drives(tmp_path)
    _, ckpt, predictor, tagger_file = _train_with_a_last_row(drives, segmenter_file, tmp_path,
                                                             MEMORY_MARGIN_CHECK, rows=6, prior_memory_s=5.0,
                                                             prior_memory_margin_m=0.05)
    assert ckpt.prior.memory_margin_m == 0.05 and ckpt.config["prior_memory_margin_m"] == 0.05
    _drive_is_batched(drives, ckpt, predictor)
    with pytest.raises(ValueError, match="prior_memory_margin_m"):
        TrainConfig(profile="tiny", geometry_prior=True, prior_tagger=str(tagger_file),
                    prior_segmenter=str(segmenter_file), prior_memory_margin_m=0.05)
