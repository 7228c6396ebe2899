"""Properties of the encoders, the model and the online predictor."""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch
import torchvision

from graspe.errors import InvalidSensorDataError
from graspe.fusion.bench import bench_inference, untrained_predictor
from graspe.fusion.encoders import ImgNet, MaxPool2x2, PointNet, TrajNet, VelNet, fold_batch_norms
from graspe.fusion.model import (
    PROFILES,
    VARIANTS,
    GraspeNet,
    GraspePredictor,
    SensorGeometry,
    canonical_variant,
    flush_subnormal_weights_,
)
from graspe.fusion.preprocess import front_points, prepare_velocity, sample_points
from graspe.fusion.synthetic import DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT, synthetic_observation
from graspe.interfaces import LidarScan, MountPose, Observation, TraversabilityPredictor

torch.set_num_threads(1)


def test_imgnet_at_width_64_is_resnet18() -> None:
    """ImgNet without CBAM at width 64 has exactly torchvision ResNet18's convolution and norm parameters."""
    ours = ImgNet(64, 40, cbam=False)
    ref = torchvision.models.resnet18(weights=None)
    n_ours = sum(p.numel() for n, p in ours.named_parameters() if not n.startswith(("fc.", "out_norm.")))
    n_ref = sum(p.numel() for n, p in ref.named_parameters() if not n.startswith("fc."))
    assert n_ours == n_ref


@pytest.mark.parametrize(
    "module, inputs, out",
    [
        (ImgNet(8, 40), torch.randint(0, 256, (2, 3, 48, 64), dtype=torch.uint8), 40),
        (PointNet((8, 16), 40), torch.randn(2, 100, 3), 40),
        (VelNet(4, 50, 20), torch.randn(2, 50, 2), 20),
        (TrajNet(48, 64, (2, 4, 4), 20), torch.randint(0, 2, (2, 1, 48, 64), dtype=torch.uint8), 20),
    ],
    ids=["imgnet", "pointnet", "velnet", "trajnet"],
)
def test_encoders_output_features_in_unit_interval(
    module: torch.nn.Module, inputs: torch.Tensor, out: int
) -> None:
    """Each encoder maps a batch to feature vectors of its length with values in [0, 1]."""
    module.eval()
    f = module(inputs)
    assert f.shape == (2, out) and ((f >= 0) & (f <= 1)).all()
    assert type(module).__name__ in repr(module)


def test_cbam_is_channel_then_spatial_attention() -> None:
    """CBAM's gates, with its shared MLP as 1x1 convolutions on the pooled maps (the textbook form)."""
    from graspe.fusion.cbam import CBAM

    torch.manual_seed(2)
    cbam = CBAM(32).eval()
    x = torch.randn(3, 32, 6, 8)
    with torch.no_grad():
        gate_c = torch.sigmoid(
            cbam.mlp(x.mean(dim=(2, 3), keepdim=True)) + cbam.mlp(x.amax(dim=(2, 3), keepdim=True))
        )
        y = x * gate_c
        s = torch.cat([y.mean(dim=1, keepdim=True), y.amax(dim=1, keepdim=True)], dim=1)
        expected = y * torch.sigmoid(cbam.spatial(s))
        torch.testing.assert_close(cbam(x), expected)


def test_folded_batch_norms_compute_the_same_function() -> None:
    """Each encoder with its batch norms folded into the layers before them: no norm left, the same
    outputs (with trained-looking running statistics), and the original untouched."""
    torch.manual_seed(1)
    p = PROFILES["tiny"]
    tw, th = p.trajectory_size
    cases = [
        (ImgNet(8, 40), torch.randint(0, 256, (2, 3, 48, 64), dtype=torch.uint8)),
        (PointNet((8, 16), 40), torch.randn(2, 50, 3) * 5),
        (VelNet(4, 50, 20), torch.randn(2, 50, 2)),
        (TrajNet(th, tw, (2, 4, 4), 20), torch.randint(0, 2, (2, 1, th, tw), dtype=torch.uint8)),
    ]
    for enc, x in cases:
        for m in enc.modules():
            if isinstance(m, torch.nn.BatchNorm1d | torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.data.uniform_(0.5, 1.5)
                m.bias.data.uniform_(-0.3, 0.3)
        enc.eval()
        keys = set(enc.state_dict())
        folded = fold_batch_norms(enc)
        assert not any(isinstance(m, torch.nn.modules.batchnorm._BatchNorm) for m in folded.modules())
        with torch.no_grad():
            torch.testing.assert_close(folded(x), enc(x), atol=1e-5, rtol=1e-4)
        assert set(enc.state_dict()) == keys


def test_point_sampling_is_deterministic_and_pads() -> None:
    """N_p points are taken evenly from a large cloud, repeated from a small one, zeros from an empty one."""
    pts = np.arange(30, dtype=np.float32).reshape(10, 3)
    np.testing.assert_array_equal(sample_points(pts, 5), pts[[0, 2, 4, 6, 8]])
    np.testing.assert_array_equal(sample_points(pts[:3], 5), pts[[0, 1, 2, 0, 1]])
    assert not sample_points(pts[:0], 4).any()
    assert prepare_velocity(np.ones((3, 2)), 5).shape == (5, 2)
    np.testing.assert_array_equal(
        prepare_velocity(np.arange(20).reshape(10, 2), 4), np.arange(12, 20).reshape(4, 2)
    )


def test_front_points_keep_the_front_half_plane_within_range() -> None:
    """Returns behind the robot are dropped, and with a range only those within it are kept."""
    az = np.radians(np.array([0.0, 45.0, 80.0, 180.0, -45.0]), dtype=np.float32)
    el = np.zeros(1, np.float32)
    ranges = np.array([[2.0, 20.0, 3.0, 2.0, 7.9]], np.float32)
    scan = LidarScan(0.0, ranges, el, az, MountPose())
    pts = front_points(scan)
    assert len(pts) == 4 and (pts[:, 0] >= 0).all()  # the return straight behind is gone
    near = front_points(scan, max_range_m=8.0)
    np.testing.assert_allclose(np.hypot(near[:, 0], near[:, 1]), [2.0, 3.0, 7.9], rtol=1e-5)


@pytest.fixture(scope="module")
def predictor():
    return untrained_predictor("tiny", "graspe", seed=0)


def test_predictor_is_a_traversability_predictor(predictor) -> None:
    """GraspePredictor satisfies the TraversabilityPredictor protocol and returns (K, T) probabilities."""
    assert isinstance(predictor, TraversabilityPredictor)
    obs = synthetic_observation(np.random.default_rng(0))
    p = predictor.predict(obs, np.array([[1.0, 0.0], [0.5, 0.5], [0.2, -0.3]]))
    assert p.e_hat.shape == (3, 10) and ((p.e_hat >= 0) & (p.e_hat <= 1)).all()
    assert 0 < p.r_img <= 1 and 0 <= p.r_point <= 1
    assert {"reliability", "encoders", "trajectory_image", "traj_net", "graph", "gnn", "total"} <= set(
        p.timings_ms
    )


def test_batched_equals_one_at_a_time(predictor) -> None:
    """Predicting K candidates in one batch gives the same E_hat as predicting each candidate alone."""
    obs = synthetic_observation(np.random.default_rng(1))
    cands = np.random.default_rng(2).uniform([0, -1], [1.5, 1], (9, 2)).astype(np.float32)
    batch = predictor.predict(obs, cands).e_hat
    single = np.concatenate([predictor.predict(obs, cands[k : k + 1]).e_hat for k in range(9)])
    np.testing.assert_allclose(batch, single, atol=1e-5, rtol=0)


def _training_forward(
    net: GraspeNet, predictor: GraspePredictor, obs: Observation, cands: np.ndarray
) -> np.ndarray:
    """E_hat of ``net`` through GraspeNet.forward (the training path) on the predictor's inputs."""
    prepared = predictor.preprocessor.prepare(obs)
    with torch.no_grad():
        return net(
            torch.from_numpy(prepared.image).unsqueeze(0),
            torch.from_numpy(prepared.points).unsqueeze(0),
            torch.from_numpy(prepared.velocity).unsqueeze(0),
            torch.tensor([prepared.r_img]),
            torch.tensor([prepared.r_point]),
            torch.from_numpy(predictor.rasteriser.render(cands, prepared.points)),
            torch.zeros(len(cands), dtype=torch.long),
        ).numpy()


@pytest.mark.parametrize("variant", ["graspe", "no-reliability", "no-agnn"])
def test_predictor_equals_the_training_forward(variant: str) -> None:
    """The online predictor's shortcuts (one graph block shared by the candidates, the inference form
    of the encoders) give the probabilities of GraspeNet.forward, the path that training uses."""
    before = torch.get_rng_state()
    predictor = untrained_predictor("tiny", variant, seed=7)
    assert torch.equal(torch.get_rng_state(), before)  # seeded on its own, the global RNG untouched
    torch.manual_seed(7)  # the same weights, built as untrained_predictor builds them
    reference = GraspeNet(PROFILES["tiny"], variant).eval()
    obs = synthetic_observation(np.random.default_rng(8))
    cands = np.random.default_rng(9).uniform([0, -1], [1.5, 1], (5, 2)).astype(np.float32)
    expected = _training_forward(reference, predictor, obs, cands)
    np.testing.assert_allclose(predictor.predict(obs, cands).e_hat, expected, atol=1e-5, rtol=0)


def test_bev_lidar_predictor_equals_the_training_forward() -> None:
    """With the bev-lidar trajectory view the predictor marks the bands with the observation's own
    points, as training does (the points are awaited before the trajectory images)."""
    from graspe.fusion.trajectory_image import TrajectoryImageParams

    torch.manual_seed(11)
    net = GraspeNet(PROFILES["tiny"], "graspe").eval()
    reference = copy.deepcopy(net)
    camera = SensorGeometry(DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT)
    predictor = GraspePredictor(net, camera, trajectory=TrajectoryImageParams(view="bev-lidar"))
    obs = synthetic_observation(np.random.default_rng(12))
    cands = np.random.default_rng(13).uniform([0, -1], [1.5, 1], (6, 2)).astype(np.float32)
    prepared = predictor.preprocessor.prepare(obs)
    assert (predictor.rasteriser.render(cands, prepared.points) == 2).any()  # the scene marks some band
    expected = _training_forward(reference, predictor, obs, cands)
    np.testing.assert_allclose(predictor.predict(obs, cands).e_hat, expected, atol=1e-5, rtol=0)


def test_overlapped_reliability_gives_the_same_prediction() -> None:
    """Computing r_img and r_point on the second thread changes nothing but the timings, and errors
    in the observation still reach the caller."""
    import pickle

    overlapped = untrained_predictor("tiny", "graspe", seed=2)
    serial = untrained_predictor("tiny", "graspe", seed=2)
    serial.overlap_reliability = False
    cands = np.random.default_rng(3).uniform([0, -1], [1.5, 1], (4, 2)).astype(np.float32)
    for seed in range(3):
        obs = synthetic_observation(np.random.default_rng(seed))
        a, b = overlapped.predict(obs, cands), serial.predict(obs, cands)
        np.testing.assert_array_equal(a.e_hat, b.e_hat)
        assert (a.r_img, a.r_point) == (b.r_img, b.r_point)
        assert {"reliability", "points", "wait", "preprocess", "encoders"} <= set(a.timings_ms)
    copy_ = pickle.loads(pickle.dumps(overlapped))  # the thread pool does not travel; the copy works
    np.testing.assert_array_equal(copy_.predict(obs, cands).e_hat, a.e_hat)

    def broken(observation: Observation) -> tuple[float, float]:
        raise InvalidSensorDataError("lidar", "a scan the reliability cannot read")

    overlapped.preprocessor.reliabilities = broken  # type: ignore[method-assign]
    with pytest.raises(InvalidSensorDataError, match="cannot read"):
        overlapped.predict(obs, cands)


@pytest.mark.parametrize("variant", ["graspe", "no-agnn"])
def test_traced_encoders_give_the_same_prediction(variant: str) -> None:
    """With the encoders as frozen traces the probabilities and reliabilities are bit-identical to
    the untraced predictor's, for several observations (one without a camera, one without a scan)
    and candidate counts; the graph and the head stay untraced; a copy makes its own traces."""
    import pickle

    traced = untrained_predictor("tiny", variant, seed=5)
    plain = untrained_predictor("tiny", variant, seed=5)
    plain.traces.enabled = False
    rng = np.random.default_rng(6)
    observations = [synthetic_observation(np.random.default_rng(s)) for s in range(3)]
    observations[1] = dataclasses.replace(observations[1], camera=None)
    observations[2] = dataclasses.replace(observations[2], lidar=None)
    for obs in observations:
        for k in (1, 4, 4, 15):
            cands = rng.uniform([0, -1], [1.5, 1], (k, 2)).astype(np.float32)
            a, b = traced.predict(obs, cands), plain.predict(obs, cands)
            np.testing.assert_array_equal(a.e_hat, b.e_hat)
            assert (a.r_img, a.r_point) == (b.r_img, b.r_point)
    assert set(traced.traces.traced()) == {"img_net", "vel_net", "point_net", "traj_net"}
    assert traced.traces.traced().count("traj_net") == 3  # one trace per candidate count
    assert plain.traces.traced() == []
    copy_ = pickle.loads(pickle.dumps(traced))
    assert copy_.traces.traced() == []
    np.testing.assert_array_equal(copy_.predict(obs, cands).e_hat, a.e_hat)


@pytest.mark.parametrize("variant", ["graspe", "no-agnn"])
def test_bfloat16_encoders_stay_near_float32_and_run_as_traces(variant: str) -> None:
    """With ``precision="bfloat16"`` the four encoders run in bfloat16 (each as one trace, casts
    included), their outputs and everything after them in float32; E_hat stays within a few
    thousandths of the float32 predictor's (the trained cpu models: under 0.005), also without a
    camera or a scan; the training net is left in float32."""
    from graspe.fusion.bench import compare_predictors

    half = untrained_predictor("tiny", variant, seed=5, precision="bfloat16")
    full = untrained_predictor("tiny", variant, seed=5)
    assert half.precision == "bfloat16" and full.precision == "float32"
    rng = np.random.default_rng(6)
    for obs in (synthetic_observation(np.random.default_rng(3)),
                dataclasses.replace(synthetic_observation(np.random.default_rng(4)), camera=None),
                dataclasses.replace(synthetic_observation(np.random.default_rng(5)), lidar=None)):
        cands = rng.uniform([0, -1], [1.5, 1], (6, 2)).astype(np.float32)
        a, b = half.predict(obs, cands), full.predict(obs, cands)
        assert a.e_hat.dtype == b.e_hat.dtype and np.all(np.isfinite(a.e_hat))
        assert np.abs(a.e_hat - b.e_hat).max() < 0.02
        assert (a.r_img, a.r_point) == (b.r_img, b.r_point)
    assert set(half.traces.traced()) == {"img_net", "vel_net", "point_net", "traj_net"}
    assert half.inference_net.img_net.module.fc.weight.dtype == torch.bfloat16
    assert half.net.img_net.fc.weight.dtype == torch.float32
    d = compare_predictors(half, full, candidates=4, n=2)
    assert 0 < d["max_abs_diff"] < 0.02 and d["mean_abs_diff"] <= d["max_abs_diff"]
    assert 0 <= d["gate_flips"] <= d["gate_candidates"] == 8


def test_cast_encoder_passes_integer_inputs_and_refuses_an_unknown_precision() -> None:
    """A uint8 image reaches ImgNet as it is (ImgNet scales it in its own dtype), the output is
    float32; an unknown precision is refused with the known ones named."""
    from graspe.fusion.runtime import CastEncoder, cpu_bf16

    net = ImgNet(width=4, out_features=5).eval()
    image = torch.randint(0, 256, (1, 3, 24, 32), dtype=torch.uint8)
    with torch.inference_mode():
        ref = net(image)
        got = CastEncoder(copy.deepcopy(net), torch.bfloat16)(image)
    assert got.dtype == torch.float32 and torch.allclose(got, ref, atol=0.02)
    with pytest.raises(ValueError, match="precision must be one of float32, bfloat16"):
        untrained_predictor("tiny", precision="float16")
    assert cpu_bf16() in (True, False, None)


@pytest.mark.parametrize(("has_bf16", "warns"), [(False, True), (True, False), (None, False)])
def test_bfloat16_on_a_cpu_without_bfloat16_instructions_warns(
    monkeypatch: pytest.MonkeyPatch, has_bf16: bool | None, warns: bool
) -> None:
    """A bfloat16 predictor on a CPU known to lack bfloat16 instructions warns that its kernels are
    emulated (about ten times slower); a CPU with them, or one that cannot be asked, does not, and
    float32 never does."""
    import warnings

    import graspe.fusion.model as model

    monkeypatch.setattr(model, "cpu_bf16", lambda: has_bf16)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        untrained_predictor("tiny", precision="bfloat16")
        untrained_predictor("tiny")
    msgs = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len([m for m in msgs if "without bfloat16 instructions" in m]) == int(warns)
    if warns:
        assert "precision='float32'" in msgs[0]


def test_frozen_traces_keep_a_module_untraced_when_its_trace_fails_or_differs() -> None:
    """A module that cannot be traced, or whose trace does not give its own output, keeps running
    as it is; past ``max_traces`` shapes, new shapes run untraced."""
    from graspe.fusion.runtime import FrozenTraces

    class Counting(torch.nn.Module):  # Python state the trace freezes: the trace's output differs
        def __init__(self) -> None:
            super().__init__()
            self.calls = 0

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            self.calls += 1
            return x + self.calls

    class Untraceable(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return x.numpy().sum()  # type: ignore[return-value]

    traces = FrozenTraces(max_traces=2)
    x = torch.ones(3)
    counting = Counting()
    assert torch.equal(traces("counting", counting, x), x + 1)
    assert torch.equal(traces("counting", counting, x), x + counting.calls)  # still counting: untraced
    assert counting.calls == 3  # the module's own call, tracing's, this one
    assert traces("untraceable", Untraceable(), x) == 3.0
    assert traces.traced() == []
    linear = torch.nn.Linear(3, 2)
    y = traces("linear", linear, torch.ones(1, 3))  # a third shape, beyond max_traces
    assert torch.equal(y, linear(torch.ones(1, 3))) and traces.traced() == []


def run_in_forked_child(fn: Callable[..., Any], *args: Any, timeout_s: float = 60.0) -> Any:
    """``fn(*args)``'s result, computed in a forked child process (skipped where there is no fork)."""
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        pytest.skip("no fork on this platform")
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()

    def target() -> None:
        # one torch thread: GNU OpenMP's pool of a parent that ran parallel operations (earlier tests)
        # does not survive the fork, and a parallel region in the child would wait for it (harness.pool)
        torch.set_num_threads(1)
        child.send(fn(*args))

    proc = ctx.Process(target=target)
    proc.start()
    try:
        assert parent.poll(timeout_s), "the forked child did not complete"
        return parent.recv()
    finally:
        proc.join(10)
        if proc.is_alive():
            proc.kill()


def test_a_forked_child_starts_its_own_side_thread() -> None:
    """A process forked after the predictor's side thread started (a worker pool) does not inherit a
    dead thread: its prediction completes and equals the parent's."""
    predictor = untrained_predictor("tiny", "graspe", seed=4)
    obs = synthetic_observation(np.random.default_rng(6))
    cands = np.random.default_rng(7).uniform([0, -1], [1.5, 1], (3, 2)).astype(np.float32)
    expected = predictor.predict(obs, cands).e_hat  # starts the side thread here
    np.testing.assert_array_equal(run_in_forked_child(lambda: predictor.predict(obs, cands).e_hat), expected)


def test_subnormal_weights_are_zeroed_and_predictions_unchanged() -> None:
    """The predictor sets subnormal weights (the slow float path of a CPU) to zero; every weight
    that small contributes nothing, so the probabilities stay the same."""
    torch.manual_seed(3)
    net = GraspeNet(PROFILES["tiny"], "graspe").eval()
    tiny = torch.finfo(torch.float32).tiny

    def subnormals(m: torch.nn.Module) -> int:
        return sum(int(((t != 0) & (t.abs() < tiny)).sum()) for t in (*m.parameters(), *m.buffers()))

    with torch.no_grad():  # dead channels, as Adam with an L2 decay leaves them
        conv = net.img_net.stages[-1][0].conv1.weight
        conv[: conv.shape[0] // 2] *= 1e-39
        net.head.fc1.weight[:, ::3] *= 1e-40
    n_sub = subnormals(net)
    assert n_sub > 0
    camera = SensorGeometry(DEFAULT_CAMERA_INTRINSICS, DEFAULT_CAMERA_MOUNT)
    obs = synthetic_observation(np.random.default_rng(4))
    cands = np.random.default_rng(5).uniform([0, -1], [1.5, 1], (6, 2)).astype(np.float32)
    reference = copy.deepcopy(net)  # keeps its subnormals
    predictor = GraspePredictor(net, camera)
    assert subnormals(net) == 0 and subnormals(predictor.inference_net) == 0
    assert subnormals(reference) == n_sub
    expected = _training_forward(reference, predictor, obs, cands)
    np.testing.assert_allclose(predictor.predict(obs, cands).e_hat, expected, atol=1e-6, rtol=0)
    assert flush_subnormal_weights_(net) == 0  # nothing left to flush


def test_training_batch_equals_per_observation_forward() -> None:
    """The network on a batch of observations (shared encoders) equals running each observation alone."""
    torch.manual_seed(0)
    net = GraspeNet(PROFILES["tiny"]).eval()
    b, k, p = 3, 4, PROFILES["tiny"]
    images = torch.randint(0, 256, (b, 3, p.image_h, p.image_w), dtype=torch.uint8)
    points, vel = torch.randn(b, p.n_p, 3), torch.randn(b, 50, 2)
    r_img, r_point = torch.rand(b), torch.rand(b)
    tw, th = p.trajectory_size
    traj = torch.randint(0, 2, (b * k, th, tw), dtype=torch.uint8)
    idx = torch.arange(b).repeat_interleave(k)
    with torch.no_grad():
        together = net(images, points, vel, r_img, r_point, traj, idx)
        alone = torch.cat(
            [
                net(
                    images[i : i + 1],
                    points[i : i + 1],
                    vel[i : i + 1],
                    r_img[i : i + 1],
                    r_point[i : i + 1],
                    traj[i * k : (i + 1) * k],
                    torch.zeros(k, dtype=torch.long),
                )
                for i in range(b)
            ]
        )
    torch.testing.assert_close(together, alone, atol=1e-5, rtol=0)


@pytest.mark.parametrize(
    "camera, lidar", [(False, True), (True, False), (False, False)], ids=["no-camera", "no-lidar", "neither"]
)
def test_missing_modality_works(predictor, camera: bool, lidar: bool) -> None:
    """Without camera frame and/or scan the predictions stay finite and the missing reliability is 0."""
    obs = synthetic_observation(np.random.default_rng(3), camera=camera, lidar=lidar)
    p = predictor.predict(obs, np.array([[1.0, 0.1]]))
    assert np.isfinite(p.e_hat).all()
    assert (p.r_img == 0.0) == (not camera) and (p.r_point == 0.0) == (not lidar)


def test_variants_differ_only_in_the_fusion(predictor) -> None:
    """The three variants run on one input; only graspe depends on the reliabilities."""
    obs = synthetic_observation(np.random.default_rng(4))
    dark = Observation(obs.stamp_s, obs.odometry, None, obs.lidar, obs.velocity_history)
    cands = np.array([[1.0, 0.0], [0.6, 0.4]])
    for variant in VARIANTS:
        pred = untrained_predictor("tiny", variant, seed=1)
        prepared = pred.preprocessor.prepare(obs)
        base = pred.predict_prepared(prepared, cands).e_hat
        changed = pred.predict_prepared(
            type(prepared)(prepared.image, prepared.points, prepared.velocity, 0.0, 0.0), cands
        ).e_hat
        assert pred.predict(dark, cands).e_hat.shape == (2, 10)
        assert np.allclose(base, changed) == (variant != "graspe")
    assert canonical_variant("no_agnn") == "no-agnn"
    with pytest.raises(ValueError, match="unknown variant"):
        canonical_variant("graspe2")


def test_bench_reports_cycle_and_stages() -> None:
    """The inference benchmark reports a median cycle time, a rate and per-stage times."""
    r = bench_inference(untrained_predictor("tiny"), candidates=4, repeats=3, warmup=1)
    assert r["cycle_ms"] > 0 and r["rate_hz"] == pytest.approx(1000 / r["cycle_ms"], rel=0.01)
    assert r["threads"] == 1 and r["candidates"] == 4 and "gnn" in r["stages_ms"]
    assert r["precision"] == "float32" and r["cpu_bf16"] in (True, False, None)


def test_paper_profile_builds_and_predicts() -> None:
    """The paper profile (ResNet18 at 320 x 240, N_p = 10000) predicts K candidates from a raw observation."""
    pred = untrained_predictor("paper")
    p = pred.predict(synthetic_observation(np.random.default_rng(5)), np.array([[1.0, 0.0], [0.5, -0.5]]))
    assert p.e_hat.shape == (2, 10)
    assert pred.net.img_net.width == 64 and pred.profile.n_p == 10_000


@pytest.mark.parametrize("shape", [(2, 3, 8, 10), (1, 1, 7, 9)], ids=["even", "odd"])
def test_max_pool_2x2_equals_torch_max_pool(shape: tuple[int, int, int, int]) -> None:
    """MaxPool2x2 gives nn.MaxPool2d(2)'s output, for float maps and binary uint8 images alike."""
    x = torch.randn(shape)
    torch.testing.assert_close(MaxPool2x2()(x), torch.nn.MaxPool2d(2)(x))
    u = torch.randint(0, 2, shape, dtype=torch.uint8)
    torch.testing.assert_close(MaxPool2x2()(u).float(), torch.nn.MaxPool2d(2)(u.float()))
