"""Properties of training, checkpoints, evaluation and their commands."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from graspe.errors import ParameterError
from graspe.fusion.checkpoint import load_checkpoint
from graspe.fusion.errors import CheckpointError
from graspe.fusion.evaluate import (
    evaluate_checkpoint,
    evaluate_predictions,
    lidar_reference,
    operating_points,
    roc_auc,
    traversability_rates,
    within_observation_auc,
)
from graspe.fusion.synthetic import synthetic_dataset
from graspe.fusion.train import OPTIMIZERS, TrainConfig, _rank_loss, make_optimizer, scheduled_lr, train
from scenarios.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("synthetic")
    synthetic_dataset(
        str(d), np.random.default_rng(0), observations=48, candidates=6, shard_size=16, worlds=48
    )
    return d


@pytest.fixture(scope="module")
def trained(data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    train(data, out, TrainConfig(profile="tiny", epochs=4, seed=0), progress=False)
    return out


def test_training_with_the_bev_lidar_view(data: Path, tmp_path: Path) -> None:
    """A model trained on bev-lidar trajectory images (here with the ranking term) records the view
    and the term's weight, and its predictor and the evaluation draw the bands with each
    observation's points."""
    out = tmp_path / "marked.pt"
    config = TrainConfig(profile="tiny", epochs=1, seed=0, trajectory_view="bev-lidar", rank_weight=0.5)
    train(data, out, config, progress=False)
    ckpt = load_checkpoint(out)
    assert ckpt.trajectory.view == "bev-lidar" and ckpt.predictor().rasteriser.params.uses_points
    assert ckpt.config["rank_weight"] == 0.5 and math.isfinite(ckpt.history[0]["train_loss"])
    r = evaluate_checkpoint(out, data, "test", progress=False)
    assert r["samples"] > 0 and r["auc_within_observation"] is not None


def test_rank_loss_looks_only_at_pairs_within_an_observation() -> None:
    """The ranking term is small when each observation's traversable candidates score above its
    non-traversable ones, however the observations' levels differ, large when they are swapped,
    zero without a mixed observation; its gradient raises the traversable and lowers the other."""
    labels = torch.tensor([[1.0, 1.0], [0.0, 0.0], [1.0, 1.0], [1.0, 0.0]])  # 2 observations x 2
    right = torch.tensor([[0.3, 0.3], [0.1, 0.1], [0.95, 0.95], [0.9, 0.9]])
    swapped = right[[1, 0, 3, 2]]
    assert _rank_loss(right, labels, 2, 0.001) < 1e-6 < 0.5 < _rank_loss(swapped, labels, 2, 0.001)
    assert _rank_loss(right, torch.ones(4, 2), 2, 0.1) == 0.0
    e = torch.full((4, 2), 0.5, requires_grad=True)
    _rank_loss(e, labels, 2, 0.1).backward()
    assert e.grad is not None and e.grad[0].sum() < 0 < e.grad[1].sum()  # descent raises row 0
    with pytest.raises(ParameterError, match="rank_weight"):
        TrainConfig(rank_weight=-1.0)


def test_training_lowers_the_loss(trained: Path) -> None:
    """Four epochs on a small synthetic data set lower the training loss, and every epoch is validated."""
    history = load_checkpoint(trained).history
    assert len(history) == 4
    assert history[-1]["train_loss"] < 0.8 * history[0]["train_loss"]
    assert all(h["val_loss"] is not None and h["val_samples"] > 0 for h in history)


def test_training_with_the_geometric_prior(data: Path, tmp_path: Path) -> None:
    """A model that takes the geometric prior records it, is refused a forward pass without it,
    and its online predictor (which computes the prior from the scan) gives the batched
    evaluation's predictions."""
    from graspe.fusion.dataset import iter_shards, observation_from_record
    from graspe.fusion.prior import geometry_prior
    from graspe.fusion.train import predict_split, prepare_prior, prepare_split

    out = tmp_path / "prior.pt"
    train(data, out, TrainConfig(profile="tiny", epochs=1, seed=0, geometry_prior=True), progress=False)
    ckpt = load_checkpoint(out)
    assert ckpt.prior.enabled and ckpt.config["geometry_prior"] is True
    predictor = ckpt.predictor()
    assert predictor.net.traj_net.extra_features == 2 * ckpt.graph.horizon
    split = prepare_split(data, "test", predictor.preprocessor, "", progress=False)
    assert split is not None
    split.prior = prepare_prior(data, "test", "", progress=False)
    assert split.prior is not None and split.prior.shape == (*split.labels.shape[:2], 2 * ckpt.graph.horizon)
    batched = predict_split(predictor.net, predictor.rasteriser, split)
    shard = next(iter_shards(data, "test"))
    obs = observation_from_record(shard, 0)
    online = predictor.predict(obs, shard.candidates[0]).e_hat
    np.testing.assert_allclose(online, batched[0], atol=2e-5)
    g = geometry_prior(obs.lidar, shard.candidates[0], ckpt.graph.horizon, ckpt.graph.step_dt_s)
    np.testing.assert_array_equal(g, split.prior[0])
    # without the prior the model says what it misses
    net = ckpt.build_net()
    with pytest.raises(ValueError, match="geometric prior"):
        net.traj_net(torch.zeros(2, 1, 24, 32))
    r = evaluate_checkpoint(out, data, "test", progress=False)
    assert r["samples"] == split.labels.shape[0] * split.labels.shape[1]
    # a checkpoint written before the prior existed (no entry) loads as a model without it
    assert not load_checkpoint(_plain_checkpoint(data, tmp_path)).prior.enabled
    # one written before the wide row (no wide_margin_m) loads as the two-row prior
    d = torch.load(out, weights_only=True)
    del d["prior"]["wide_margin_m"]
    torch.save(d, tmp_path / "two-rows.pt")
    assert load_checkpoint(tmp_path / "two-rows.pt").prior == ckpt.prior


def test_training_with_the_wide_prior_row(data: Path, tmp_path: Path) -> None:
    """With a wide row the model takes 3 T prior values, records the margin, and its online
    predictor computes the same rows as the batched evaluation; the row needs the prior."""
    from graspe.fusion.dataset import iter_shards, observation_from_record
    from graspe.fusion.train import predict_split, prepare_prior, prepare_split

    out = tmp_path / "wide.pt"
    cfg = TrainConfig(profile="tiny", epochs=1, seed=0, geometry_prior=True, geometry_prior_wide_m=0.25)
    train(data, out, cfg, progress=False)
    ckpt = load_checkpoint(out)
    assert ckpt.prior.wide_margin_m == 0.25 and ckpt.config["geometry_prior_wide_m"] == 0.25
    predictor = ckpt.predictor()
    assert predictor.net.traj_net.extra_features == 3 * ckpt.graph.horizon
    split = prepare_split(data, "test", predictor.preprocessor, "", progress=False)
    assert split is not None
    split.prior = prepare_prior(data, "test", "", progress=False, params=ckpt.prior)
    assert split.prior is not None and split.prior.shape[2] == 3 * ckpt.graph.horizon
    batched = predict_split(predictor.net, predictor.rasteriser, split)
    shard = next(iter_shards(data, "test"))
    online = predictor.predict(observation_from_record(shard, 0), shard.candidates[0]).e_hat
    np.testing.assert_allclose(online, batched[0], atol=2e-5)
    samples = split.labels.shape[0] * split.labels.shape[1]
    assert evaluate_checkpoint(out, data, "test", progress=False)["samples"] == samples
    with pytest.raises(ValueError, match="geometry_prior"):
        TrainConfig(profile="tiny", geometry_prior_wide_m=0.25)


def test_training_with_the_reliabilities_beside_the_prior(data: Path, tmp_path: Path) -> None:
    """With ``prior_reliabilities`` TrajNet takes r_img and r_point after the prior's rows: the model
    records it, its online predictor (with and without the second thread) gives the batched
    evaluation's predictions, GrASPE's trajectory features move with r_img while the no-reliability
    variant's extra columns are ones; the option needs the prior, and a checkpoint written before it
    loads as a model without it."""
    from graspe.fusion.dataset import iter_shards, observation_from_record
    from graspe.fusion.model import GraspeNet, get_profile
    from graspe.fusion.prior import GeometryPriorParams
    from graspe.fusion.train import predict_split, prepare_prior, prepare_split

    out = tmp_path / "reliable.pt"
    cfg = TrainConfig(profile="tiny", epochs=1, seed=0, geometry_prior=True, prior_reliabilities=True)
    train(data, out, cfg, progress=False)
    ckpt = load_checkpoint(out)
    t = ckpt.graph.horizon
    assert ckpt.prior.reliabilities and ckpt.config["prior_reliabilities"] is True
    predictor = ckpt.predictor()
    assert predictor.net.traj_net.extra_features == 2 * t + 2
    split = prepare_split(data, "test", predictor.preprocessor, "", progress=False)
    assert split is not None
    split.prior = prepare_prior(data, "test", "", progress=False, params=ckpt.prior)
    assert split.prior is not None and split.prior.shape[2] == 2 * t  # the cached rows are the rows
    batched = predict_split(predictor.net, predictor.rasteriser, split)
    shard = next(iter_shards(data, "test"))
    obs = observation_from_record(shard, 0)
    online = predictor.predict(obs, shard.candidates[0]).e_hat
    np.testing.assert_allclose(online, batched[0], atol=2e-5)
    serial_predictor = ckpt.predictor()
    serial_predictor.overlap_reliability = False
    serial = serial_predictor.predict(obs, shard.candidates[0]).e_hat
    np.testing.assert_allclose(serial, online, atol=1e-6)

    net = ckpt.build_net().eval()
    traj = torch.zeros(3, *reversed(net.profile.trajectory_size), dtype=torch.uint8)
    prior = torch.ones(3, 2 * t)
    with torch.no_grad():
        dark = net.encode_trajectories(traj, prior, torch.zeros(3), torch.ones(3))
        lit = net.encode_trajectories(traj, prior, torch.ones(3), torch.ones(3))
    assert not torch.allclose(dark, lit)
    with pytest.raises(ValueError, match="r_img and r_point"):
        net.encode_trajectories(traj, prior)
    plain = GraspeNet(get_profile("tiny"), "no-reliability", prior=ckpt.prior)
    extra = plain.trajectory_extra(prior, torch.zeros(3), torch.full((3,), 0.3))
    assert extra.shape == (3, 2 * t + 2) and torch.equal(extra[:, -2:], torch.ones(3, 2))
    with pytest.raises(ValueError, match="prior_reliabilities"):
        TrainConfig(profile="tiny", prior_reliabilities=True)
    with pytest.raises(ValueError, match="reliabilities"):
        GeometryPriorParams(reliabilities=True)
    before = tmp_path / "before.pt"  # a prior model as written before the option: no entry
    train(data, before, TrainConfig(profile="tiny", epochs=1, seed=0, geometry_prior=True), progress=False)
    d = torch.load(before, weights_only=True)
    del d["prior"]["reliabilities"]
    torch.save(d, before)
    assert load_checkpoint(before).prior == GeometryPriorParams(enabled=True)


def _plain_checkpoint(data: Path, tmp_path: Path) -> Path:
    """A tiny checkpoint with its ``prior`` entry removed, as written before the prior existed."""
    out = tmp_path / "plain.pt"
    train(data, out, TrainConfig(profile="tiny", epochs=1, seed=0), progress=False)
    d = torch.load(out, weights_only=True)
    del d["prior"]
    torch.save(d, out)
    return out


def test_checkpoint_round_trip_reproduces_predictions(trained: Path, data: Path) -> None:
    """A loaded checkpoint records what was trained and predicts the same as the saved model's weights."""
    ckpt = load_checkpoint(trained)
    assert (ckpt.profile, ckpt.variant, ckpt.epoch) == ("tiny", "graspe", 4)
    assert 1 <= ckpt.best_epoch <= 4 and ckpt.config["data"]["samples"] == 48 * 6
    net = ckpt.build_net()
    again = load_checkpoint(trained).build_net()
    x = [
        torch.randint(0, 256, (2, 3, 24, 32), dtype=torch.uint8),
        torch.randn(2, 64, 3),
        torch.randn(2, 50, 2),
        torch.rand(2),
        torch.rand(2),
        torch.randint(0, 2, (4, 24, 32), dtype=torch.uint8),
        torch.tensor([0, 0, 1, 1]),
    ]
    with torch.no_grad():
        torch.testing.assert_close(net(*x), again(*x))


@pytest.mark.parametrize("weights", ["best", "latest"])
def test_export_model_writes_the_chosen_weights_alone(
    trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], weights: str
) -> None:
    """export-model keeps one set of weights (the best or the last epoch's) and no optimiser state."""
    out = tmp_path / f"{weights}.pt"
    assert main(["export-model", "--checkpoint", str(trained), "--out", str(out), "--weights", weights]) == 0
    report = json.loads(capsys.readouterr().out)
    full, slim = load_checkpoint(trained), load_checkpoint(out)
    expected = full.best_state_dict if weights == "best" else full.state_dict
    assert expected is not None and slim.optimizer is None and slim.best_state_dict is None
    assert all(torch.equal(slim.state_dict[k], v) for k, v in expected.items())
    epoch = full.best_epoch if weights == "best" else full.epoch
    assert slim.best_epoch == report["weights_epoch"] == epoch
    with pytest.raises(SystemExit):
        main(["export-model", "--checkpoint", str(trained), "--out", str(out), "--weights", "median"])


def test_mismatched_checkpoints_are_refused(trained: Path, tmp_path: Path) -> None:
    """Checkpoints of another profile definition, schema or format version, or no checkpoint, are refused."""
    raw = torch.load(trained, weights_only=True)
    cases = {
        "profile": {**raw, "profile_config": {**raw["profile_config"], "n_p": 65}},
        "schema": {**raw, "schema_version": raw["schema_version"] + 1},
        "version": {**raw, "checkpoint_version": 99},
        "unknown": {**raw, "profile": "huge"},
    }
    for name, payload in cases.items():
        torch.save(payload, tmp_path / f"{name}.pt")
        with pytest.raises(CheckpointError, match=name if name != "version" else "checkpoint version"):
            load_checkpoint(tmp_path / f"{name}.pt")
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(CheckpointError, match="not a loadable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")


def test_resume_continues_to_the_same_weights(data: Path, trained: Path, tmp_path: Path) -> None:
    """Training 2 epochs and resuming to 4 gives the same weights as training 4 epochs at once; training
    leaves the caller's global torch RNG as it found it."""
    out = tmp_path / "resumed.pt"
    torch.manual_seed(123)
    before = torch.get_rng_state()
    train(data, out, TrainConfig(profile="tiny", epochs=2, seed=0), progress=False)
    assert torch.equal(torch.get_rng_state(), before)
    train(data, out, TrainConfig(profile="tiny", epochs=4, seed=0), resume=True, progress=False)
    a, b = load_checkpoint(out), load_checkpoint(trained)
    assert a.epoch == 4 and [h["epoch"] for h in a.history] == [1, 2, 3, 4]
    for k in b.state_dict:
        torch.testing.assert_close(a.state_dict[k], b.state_dict[k])
    with pytest.raises(CheckpointError, match="cannot resume"):
        train(data, out, TrainConfig(profile="tiny", epochs=5, seed=1), resume=True, progress=False)


def test_optimizer_is_recorded_validated_and_decouples_the_decay(
    data: Path, trained: Path, tmp_path: Path
) -> None:
    """AdamW by default (recorded in the checkpoint; a resume with the other optimiser is refused);
    a weight that gets no gradient keeps its size under AdamW, while Adam's L2 term drives it to zero."""
    assert load_checkpoint(trained).config["optimizer"] == "adamw"
    with pytest.raises(ParameterError, match="optimizer"):
        TrainConfig(profile="tiny", optimizer="sgd")
    out = tmp_path / "adam.pt"
    train(data, out, TrainConfig(profile="tiny", epochs=1, seed=0, optimizer="adam"), progress=False)
    with pytest.raises(CheckpointError, match="optimizer"):
        train(data, out, TrainConfig(profile="tiny", epochs=2, seed=0), resume=True, progress=False)
    kept = {}
    for name in OPTIMIZERS:
        w = torch.nn.Parameter(torch.full((4,), 0.1))
        opt = make_optimizer(TrainConfig(profile="tiny", optimizer=name), [w])
        for _ in range(2000):  # a dead channel: its data gradient is zero
            opt.zero_grad()
            (w * 0.0).sum().backward()
            opt.step()
        kept[name] = float(w.detach().abs().max()) / 0.1
    assert kept["adamw"] > 0.99 and kept["adam"] < 1e-3


def test_cosine_schedule_decays_and_resumes_to_the_same_weights(data: Path, tmp_path: Path) -> None:
    """The cosine schedule starts at lr, halves at mid-run, ends near 0; a run resumed halfway
    continues the schedule and ends with the weights of an uninterrupted run."""
    cfg = TrainConfig(profile="tiny", epochs=4, seed=0, lr_schedule="cosine")
    assert scheduled_lr(cfg, 0, 100) == cfg.lr and scheduled_lr(cfg, 50, 100) == pytest.approx(cfg.lr / 2)
    assert scheduled_lr(cfg, 99, 100) < 0.001 * cfg.lr
    assert scheduled_lr(TrainConfig(profile="tiny"), 99, 100) == cfg.lr
    with pytest.raises(ParameterError, match="lr_schedule"):
        TrainConfig(profile="tiny", lr_schedule="step")
    whole, halves = tmp_path / "whole.pt", tmp_path / "halves.pt"
    train(data, whole, cfg, progress=False)

    class Interrupted(Exception):
        pass

    def stop_after_two(line: str) -> None:
        if line.startswith("epoch=2 "):
            raise Interrupted

    with pytest.raises(Interrupted):  # the run stopped after its 2nd epoch's checkpoint
        train(data, halves, cfg, progress=False, log=stop_after_two)
    assert load_checkpoint(halves).epoch == 2
    with pytest.raises(CheckpointError, match="lr_schedule"):
        train(data, halves, TrainConfig(profile="tiny", epochs=4, seed=0), resume=True, progress=False)
    train(data, halves, cfg, resume=True, progress=False)
    a, b = load_checkpoint(halves), load_checkpoint(whole)
    assert a.config["lr_schedule"] == "cosine" and a.epoch == 4
    for k in b.state_dict:
        torch.testing.assert_close(a.state_dict[k], b.state_dict[k])


def test_rates_follow_the_definitions() -> None:
    """FPR counts non-traversable candidates predicted traversable (min E_hat >= e_th), FNR the converse."""
    labels = np.array([[1, 1], [1, 0], [0, 0], [1, 1]], np.float32)
    e_hat = np.array([[0.9, 0.6], [0.9, 0.57], [0.2, 0.1], [0.9, 0.5]], np.float32)
    r = traversability_rates(e_hat, labels, 0.56)
    assert (r.negatives, r.false_positives, r.positives, r.false_negatives) == (2, 1, 2, 1)
    assert r.fpr == 0.5 and r.fnr == 0.5
    out = evaluate_predictions(e_hat[:, None], labels[:, None], np.array([0, 0, 3, 3]), 0.56)
    assert out["by_condition"]["clear"]["fpr"] == 1.0 and out["by_condition"]["grass"]["fnr"] == 1.0
    assert (
        out["by_condition"]["low_light"]["samples"] == 0 and out["by_condition"]["low_light"]["fpr"] is None
    )


def test_auc_ranks_traversable_above_non_traversable() -> None:
    """The AUC is the share of (traversable, non-traversable) pairs ranked right by min E_hat, ties half."""
    e_hat = np.array([[0.9], [0.8], [0.8], [0.1]])
    labels = np.array([[1.0], [0.0], [1.0], [0.0]])
    assert roc_auc(e_hat, labels) == 0.875
    assert roc_auc(e_hat[:1], labels[:1]) is None


def test_operating_points_read_the_curve_at_the_target_rates() -> None:
    """With 20 traversable candidates scoring 0.05, 0.10, ..., 1.00 and 10 non-traversable ones scoring
    0.03, 0.13, ..., 0.93: the threshold for an FNR of at most 0.15 is the 4th traversable score (3
    below it), where 8 of the 10 non-traversable ones pass; the threshold for an FPR of at most 0.10 lies
    just above the 2nd-highest non-traversable score (one passes), where 16 traversable ones fail.
    The rates there agree with :func:`traversability_rates` at those thresholds."""
    pos = np.arange(1, 21) * 0.05
    neg = np.arange(10) * 0.1 + 0.03
    e_hat = np.concatenate([pos, neg])[:, None] * np.ones(2)
    labels = np.concatenate([np.ones(20), np.zeros(10)])[:, None] * np.ones(2)
    op = operating_points(e_hat, labels)
    assert op["fnr"] == 0.15 and op["fpr"] == 0.10
    assert op["e_th_at_fnr"] == pytest.approx(0.20) and op["fpr_at_fnr"] == pytest.approx(0.8)
    assert 0.83 < op["e_th_at_fpr"] < 0.8300001 and op["fnr_at_fpr"] == pytest.approx(16 / 20)
    for th, rate_fpr, rate_fnr in ((op["e_th_at_fnr"], op["fpr_at_fnr"], None),
                                   (op["e_th_at_fpr"], None, op["fnr_at_fpr"])):
        r = traversability_rates(e_hat, labels, th)
        assert (rate_fpr is None or r.fpr == pytest.approx(rate_fpr)) and (rate_fnr is None or
                                                                            r.fnr == pytest.approx(rate_fnr))
    assert operating_points(e_hat[:20], labels[:20])["fpr_at_fnr"] is None  # one class only
    every = operating_points(e_hat, labels, fnr=1.0, fpr=1.0)  # all may fail, all may pass
    assert every["fpr_at_fnr"] == 0.0 and every["fnr_at_fpr"] == 0.0
    assert json.loads(json.dumps(every, allow_nan=False)) == every  # finite thresholds: valid JSON
    out = evaluate_predictions(e_hat[:, None], labels[:, None], np.zeros(30, int))
    assert out["operating_points"] == op and out["by_condition"]["clear"]["operating_points"] == op
    with pytest.raises(ValueError, match="fnr"):
        operating_points(e_hat, labels, fnr=1.5)


def test_within_observation_auc_compares_candidates_of_one_observation_only() -> None:
    """A score that separates the observations but not their candidates has a high AUC over all
    candidates and 0.5 within observations; a score that orders each observation's candidates right
    has 1.0 within, however its levels differ between observations."""
    labels = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 0.0]])[:, :, None] * np.ones(3)  # (M=3, K=2, T=3)
    per_scene = np.array([[0.2, 0.2], [0.9, 0.9], [0.2, 0.2]])[:, :, None] * np.ones(3)
    assert roc_auc(per_scene, labels) == 0.75  # 4 of 8 pairs right, 4 tied
    assert within_observation_auc(per_scene, labels) == 0.5
    per_candidate = np.array([[0.3, 0.1], [0.5, 0.5], [0.95, 0.9]])[:, :, None] * np.ones(3)
    assert within_observation_auc(per_candidate, labels) == 1.0
    assert roc_auc(per_candidate, labels) < 1.0
    assert within_observation_auc(per_scene[1:2], labels[1:2]) is None  # no observation of both classes
    with pytest.raises(ValueError, match="one shape"):
        within_observation_auc(per_scene[:, :, 0], labels[:, :, 0])


def test_lidar_reference_sees_every_obstacle_and_takes_grass_for_a_wall(data: Path) -> None:
    """The LiDAR collision check, scored as a model on the synthetic scenes, passes no candidate that
    hits a trunk or rock (FPR 0), and rejects most candidates through pliable grass (the LiDAR-only
    DWA's failure); its scores rank the candidates of one observation better than chance."""
    r = lidar_reference(data, "train")
    assert r["split"] == "train" and r["samples"] == sum(c["samples"] for c in r["by_condition"].values())
    assert r["negatives"] > 0 and r["fpr"] == 0.0
    grass, clear = r["by_condition"]["grass"], r["by_condition"]["clear"]
    assert grass["fnr"] > 0.5 > clear["fnr"]
    assert r["auc_within_observation"] > 0.5


def test_lidar_reference_without_pliable_returns_walks_through_the_grass(data: Path, tmp_path: Path) -> None:
    """Given only the returns the ground truth tags as non-pliable, the check stops taking the grass
    for a wall (its grass FNR falls from above 0.5 to below 0.1) and is the same check elsewhere;
    a data set without the tags is refused, naming them."""
    from graspe.fusion.dataset import init_dataset, read_shard, update_manifest, write_shard
    from graspe.fusion.errors import DatasetError

    plain, truth = lidar_reference(data, "train"), lidar_reference(data, "train", pliable_returns=False)
    assert plain["pliable_returns"] and not truth["pliable_returns"]
    assert truth["by_condition"]["grass"]["fnr"] < 0.1 < 0.5 < plain["by_condition"]["grass"]["fnr"]
    assert truth["fpr"] == 0.0 and truth["negatives"] == plain["negatives"] > 0
    for cond in ("clear", "low_light", "occlusion"):
        assert truth["by_condition"][cond] == plain["by_condition"][cond]
    shard = read_shard(data / "shard-00000.npz")
    init_dataset(tmp_path, {}, 0)
    arrays = {n: getattr(shard, n) for n in ("image", "has_image", "ranges", "has_lidar", "velocity_history",
                                             "candidates", "labels", "condition", "world_seed", "split")}
    update_manifest(tmp_path, write_shard(tmp_path / "shard-00000.npz", **arrays, meta=shard.meta))
    split = ("train", "val", "test")[int(shard.split[0])]
    with pytest.raises(DatasetError, match="lidar_tags"):
        lidar_reference(tmp_path, split, pliable_returns=False)


def test_evaluate_checkpoint_by_condition(trained: Path, data: Path) -> None:
    """Evaluating a checkpoint on the test split reports FPR, FNR and samples overall and by condition."""
    r = evaluate_checkpoint(trained, data, "test", progress=False)
    assert r["samples"] == sum(c["samples"] for c in r["by_condition"].values()) > 0
    assert set(r["by_condition"]) == {"clear", "low_light", "occlusion", "grass"}
    assert r["variant"] == "graspe" and 0.0 <= r["mse"] <= 1.0
    for scores in (r, r["slower_is_safer"]):
        assert "auc_within_observation" in scores and "auc" in scores
    half = evaluate_checkpoint(trained, data, "test", progress=False, precision="bfloat16")
    assert half["precision"] == "bfloat16" and r["precision"] == "float32"
    assert half["samples"] == r["samples"] and abs(half["mse"] - r["mse"]) < 0.01
    q = evaluate_checkpoint(trained, data, "test", progress=False, precision="int8")
    assert q["precision"] == "int8" and q["samples"] == r["samples"] and abs(q["mse"] - r["mse"]) < 0.01


def test_calibration_observations_come_from_the_val_split_with_both_modalities(data: Path) -> None:
    """The int8 calibration draws up to n observations of the val split, each with camera and scan,
    the same for the same seed; an unknown split is refused by name."""
    from graspe.fusion.evaluate import calibration_observations

    a, b = calibration_observations(data, n=4), calibration_observations(data, n=4)
    assert 1 <= len(a) <= 4 and all(o.camera is not None and o.lidar is not None for o in a)
    assert all(np.array_equal(x.camera.image, y.camera.image) for x, y in zip(a, b, strict=True))  # type: ignore[union-attr]
    with pytest.raises(ValueError, match="unknown split 'nosuch'"):
        calibration_observations(data, split="nosuch")


def test_commands_train_evaluate_bench(
    data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """graspe train, evaluate and bench inference run and print JSON (evaluate keyed by method name)."""
    out = tmp_path / "cli.pt"
    assert (
        main(
            [
                "train",
                "--data",
                str(data),
                "--profile",
                "tiny",
                "--variant",
                "no-agnn",
                "--epochs",
                "1",
                "--out",
                str(out),
                "--threads",
                "1",
                "--json",
                "--quiet",
            ]
        )
        == 0
    )
    trained = json.loads(capsys.readouterr().out)
    assert trained["variant"] == "no-agnn" and trained["epochs"] == 1 and out.is_file()
    assert (
        main(
            [
                "evaluate",
                "--data",
                str(data),
                "--split",
                "test",
                "--checkpoint",
                f"ablation={out}",
                "--threads",
                "1",
                "--lidar-reference",
                "--lidar-reference-non-pliable",
                "--json",
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"ablation", "lidar-collision-check", "lidar-check-non-pliable"}
    for entry in result.values():
        assert {"fpr", "fnr", "samples", "auc", "auc_within_observation", "by_condition"} <= set(entry)
    name = "an-ablation-with-a-name-longer-than-the-column"
    assert main(["evaluate", "--data", str(data), "--split", "test", "--checkpoint", f"{name}={out}",
                 "--threads", "1", "--quiet"]) == 0
    shown = capsys.readouterr()
    header, first = shown.out.splitlines()[:2]
    assert first.startswith(name + " all") and header.index("condition") == len(name) + 1
    assert "%|" not in shown.err  # --quiet: no progress bar
    assert (
        main(
            [
                "bench",
                "inference",
                "--profile",
                "tiny",
                "--candidates",
                "4",
                "--repeats",
                "2",
                "--warmup",
                "1",
                "--threads",
                "1",
                "--json",
            ]
        )
        == 0
    )
    bench = json.loads(capsys.readouterr().out)
    assert bench["candidates"] == 4 and bench["threads"] == 1 and bench["cycle_ms"] > 0
    tiny = ["bench", "inference", "--profile", "tiny", "--candidates", "4", "--repeats", "2", "--warmup", "1"]
    assert main([*tiny, "--threads", "1", "--precision", "bfloat16", "--json"]) == 0
    bench = json.loads(capsys.readouterr().out)
    assert bench["precision"] == "bfloat16" and bench["against_float32"]["gate_candidates"] == 8 * 4
    torch.set_num_threads(2)
    assert main([*tiny, "--json"]) == 0  # without --threads: one thread for the small profiles
    assert json.loads(capsys.readouterr().out)["threads"] == 1 == torch.get_num_threads()
    assert (
        main(["evaluate", "--data", str(data), "--checkpoint", f"x={tmp_path / 'missing.pt'}", "--json"]) == 2
    )


def test_balanced_loss_weighs_the_classes_equally() -> None:
    """The balanced MSE gives the traversable and the non-traversable candidates half of the loss each."""
    from graspe.fusion.train import _loss

    labels = torch.tensor([[1.0, 1.0]] * 3 + [[1.0, 0.0]])
    e_hat = torch.full((4, 2), 0.5)
    torch.testing.assert_close(_loss(e_hat, labels, None), torch.nn.functional.mse_loss(e_hat, labels))
    per_sample = ((e_hat - labels) ** 2).mean(dim=1)
    expected = 0.5 * per_sample[:3].mean() + 0.5 * per_sample[3]
    torch.testing.assert_close(_loss(e_hat, labels, 0.75), expected)
