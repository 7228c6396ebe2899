"""The encoders in ONNX Runtime (``GraspePredictor(runtime="onnxruntime")``, :mod:`graspe.fusion.ort`)."""

from __future__ import annotations

import dataclasses
import logging
import pickle

import numpy as np
import pytest
import torch

from graspe.fusion.bench import compare_predictors, untrained_predictor
from graspe.fusion.encoders import ImgNet, PointNet, TrajNet
from graspe.fusion.model import CALIBRATION_OBSERVATIONS, GraspePredictor
from graspe.fusion.ort import INT8_TOLERANCE, ORT_ENCODERS, ORT_TOLERANCE, OrtEncoder
from graspe.fusion.synthetic import synthetic_observation
from tests.graspe.fusion.test_fusion_model import run_in_forked_child

torch.set_num_threads(1)


def test_an_ort_encoder_gives_the_module_output_with_one_session_for_every_batch() -> None:
    """ImgNet (uint8 image) and PointNet in a session agree with PyTorch within the tolerance for
    other inputs than the one they were exported on, and for other batch sizes, without a second
    session; an input of another size opens one."""
    torch.manual_seed(0)
    def image(b: int, s: int) -> torch.Tensor:
        return torch.randint(0, 256, (b, 3, 48, s), dtype=torch.uint8)

    for module, make in ((ImgNet(8, 40), image), (PointNet((8, 16), 40), lambda b, s: torch.randn(b, s, 3))):
        module.eval()
        enc = OrtEncoder(module, type(module).__name__)
        with torch.inference_mode():
            first = enc(make(1, 64))
            assert first.shape == (1, 40) and enc.sessions() == 1
            assert not module.training  # the export leaves the module in eval mode
            for b in (1, 3, 5):
                x = make(b, 64)
                got, ref = enc(x), module(x)
                assert got.dtype == torch.float32 and got.shape == ref.shape
                assert float((got - ref).abs().max()) <= ORT_TOLERANCE
            assert enc.sessions() == 1
            enc(make(2, 80))
            assert enc.sessions() == 2


def test_an_ort_encoder_keeps_each_layout_of_optional_inputs_apart() -> None:
    """TrajNet with its extra input and TrajNet without one (another module) each run in their
    own session and agree with PyTorch."""
    torch.manual_seed(1)
    with_extra = TrajNet(48, 64, (2, 4, 4), 20, extra_features=6).eval()
    enc = OrtEncoder(with_extra, "traj_net")
    img = torch.randint(0, 2, (4, 1, 48, 64), dtype=torch.uint8)
    extra = torch.rand(4, 6)
    with torch.inference_mode():
        for _ in range(2):
            got = enc(img, extra)
            assert float((got - with_extra(img, extra)).abs().max()) <= ORT_TOLERANCE
        plain = TrajNet(48, 64, (2, 4, 4), 20).eval()
        enc_plain = OrtEncoder(plain, "traj_net")
        for _ in range(2):
            assert float((enc_plain(img, None) - plain(img)).abs().max()) <= ORT_TOLERANCE
    assert enc.sessions() == 1 and enc_plain.sessions() == 1


def test_an_ort_encoder_falls_back_to_pytorch_when_the_export_fails(caplog: pytest.LogCaptureFixture) -> None:
    """A module the exporter cannot take keeps running in PyTorch, with the reason logged once."""

    class Eigen(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.linalg.eigvalsh(x @ x.transpose(-1, -2))

    x = torch.randn(2, 3, 3)
    enc = OrtEncoder(Eigen(), "eigen")
    with caplog.at_level(logging.WARNING, logger="graspe.fusion.ort"):
        a, b = enc(x), enc(x)
    assert torch.allclose(a, torch.linalg.eigvalsh(x @ x.transpose(-1, -2))) and torch.equal(a, b)
    assert enc.sessions() == 0
    assert sum("eigen runs in PyTorch" in r.getMessage() for r in caplog.records) == 1


@pytest.mark.parametrize("variant", ["graspe", "no-agnn"])
def test_an_onnxruntime_predictor_gives_the_pytorch_prediction(variant: str) -> None:
    """With ``runtime="onnxruntime"`` ImgNet and PointNet run in sessions and TrajNet and VelNet as
    frozen traces; E_hat agrees with the PyTorch predictor's within 1e-4, the reliabilities are
    the same, also without a camera or a scan and for other candidate counts; no gate decision
    flips; a pickled copy opens its own sessions and gives the same E_hat."""
    ort = untrained_predictor("tiny", variant, seed=5, runtime="onnxruntime")
    ref = untrained_predictor("tiny", variant, seed=5)
    assert ort.runtime == "onnxruntime" and ref.runtime == "torch"
    rng = np.random.default_rng(6)
    observations = [synthetic_observation(np.random.default_rng(s)) for s in range(3)]
    observations[1] = dataclasses.replace(observations[1], camera=None)
    observations[2] = dataclasses.replace(observations[2], lidar=None)
    for obs in observations:
        for k in (1, 6):
            cands = rng.uniform([0, -1], [1.5, 1], (k, 2)).astype(np.float32)
            a, b = ort.predict(obs, cands), ref.predict(obs, cands)
            assert np.abs(a.e_hat - b.e_hat).max() <= 1e-4
            assert (a.r_img, a.r_point) == (b.r_img, b.r_point)
    for name in ORT_ENCODERS:
        assert getattr(ort.inference_net, name).sessions() == 1
    assert set(ort.traces.traced()) == {"vel_net", "traj_net"}
    d = compare_predictors(ort, ref, candidates=4, n=2)
    assert d["max_abs_diff"] <= 1e-4 and d["gate_flips"] == 0
    copy_ = pickle.loads(pickle.dumps(ort))
    assert copy_.inference_net.img_net.sessions() == 0
    np.testing.assert_allclose(copy_.predict(obs, cands).e_hat, a.e_hat, atol=1e-6)


def test_a_bad_runtime_is_refused_by_name() -> None:
    """An unknown runtime, or ONNX Runtime with bfloat16 encoders, is refused naming what is known."""
    with pytest.raises(ValueError, match="runtime must be one of torch, onnxruntime"):
        untrained_predictor("tiny", runtime="tensorrt")
    with pytest.raises(ValueError, match="precision='bfloat16' needs runtime='torch'"):
        untrained_predictor("tiny", precision="bfloat16", runtime="onnxruntime")


def test_an_int8_encoder_quantizes_the_convolutions_and_stays_near_float32() -> None:
    """An ImgNet calibrated on a few images runs in an int8 session after its first call (which
    returns PyTorch's output, the session's checked against it): its features differ from float32's,
    within the int8 tolerance, on images it was not calibrated on."""
    torch.manual_seed(2)
    module = ImgNet(8, 40).eval()
    gen = torch.Generator().manual_seed(3)

    def image() -> torch.Tensor:
        return torch.randint(0, 256, (1, 3, 48, 64), dtype=torch.uint8, generator=gen)

    enc = OrtEncoder(module, "img_net", calibration=[(image(),) for _ in range(6)])
    assert enc.quantized
    with torch.inference_mode():
        first = image()
        assert torch.equal(enc(first), module(first))
        for _ in range(4):
            x = image()
            got, ref = enc(x), module(x)
            assert 0 < float((got - ref).abs().max()) <= INT8_TOLERANCE
    assert enc.sessions() == 1


def test_an_int8_predictor_calibrates_imgnet_on_the_given_observations() -> None:
    """``precision="int8"`` runs in ONNX Runtime by default with ImgNet calibrated (on synthetic
    observations, or on those given) and PointNet in float32; E_hat stays within a few hundredths of
    the PyTorch predictor's; calibration observations without a camera, or int8 in PyTorch, are
    refused by name."""
    ref = untrained_predictor("tiny", seed=5)
    q = untrained_predictor("tiny", seed=5, precision="int8")
    assert (q.precision, q.runtime) == ("int8", "onnxruntime")
    assert q.inference_net.img_net.quantized and not q.inference_net.point_net.quantized
    assert len(q.inference_net.img_net.calibration) == CALIBRATION_OBSERVATIONS
    obs = [synthetic_observation(np.random.default_rng(100 + s)) for s in range(3)]
    own = GraspePredictor(ref.net, ref.camera, precision="int8", calibration=obs)
    assert len(own.inference_net.img_net.calibration) == 3
    d = compare_predictors(q, ref, candidates=4, n=3)
    assert d["max_abs_diff"] <= 0.05
    with pytest.raises(ValueError, match="needs observations with a camera image"):
        GraspePredictor(ref.net, ref.camera, precision="int8",
                        calibration=[dataclasses.replace(o, camera=None) for o in obs])
    with pytest.raises(ValueError, match="precision='int8' needs runtime='onnxruntime'"):
        untrained_predictor("tiny", precision="int8", runtime="torch")


def test_a_forked_child_opens_its_own_sessions() -> None:
    """A process forked after the parent's (two-thread) sessions ran opens its own and predicts the
    same E_hat, without destroying the parent's (whose destructor would wait there for threads the
    fork did not copy)."""
    predictor = untrained_predictor("tiny", seed=4, runtime="onnxruntime")
    for name in ORT_ENCODERS:  # two-thread sessions: deleting one in the child would hang it
        getattr(predictor.inference_net, name).threads = 2
    obs = synthetic_observation(np.random.default_rng(6))
    cands = np.random.default_rng(7).uniform([0, -1], [1.5, 1], (3, 2)).astype(np.float32)
    predictor.predict(obs, cands)  # opens the sessions here (the first call's output is PyTorch's)
    expected = predictor.predict(obs, cands).e_hat

    def in_child() -> tuple[np.ndarray, int]:
        return predictor.predict(obs, cands).e_hat, predictor.inference_net.img_net.sessions()

    e_hat, sessions = run_in_forked_child(in_child)
    np.testing.assert_allclose(e_hat, expected, atol=1e-4)
    assert sessions == 1
