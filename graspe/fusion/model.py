"""GrASPE's prediction model psi: O_t -> E_hat (Section IV), its profiles and the online predictor.

:class:`GraspeNet` joins the encoders (ImgNet, PointNet, TrajNet, VelNet), the reliability-aware
graph (Eq. 7, 8) and the A-GNN. Image, points and velocity history are encoded once per
observation; each candidate adds only its trajectory image, so K candidates cost one TrajNet batch
and one A-GNN batch (:meth:`GraspeNet.forward` takes an ``obs_index`` that maps each candidate to
its observation).

Profiles (:mod:`graspe.fusion.profiles`, DESIGN item 10): ``paper`` is the paper's configuration
(ResNet18 at full width on 320 x 240 images, N_p = 10000), meant for a GPU; ``cpu`` keeps every
stage but thinner and smaller so that training and inference fit a 2-core CPU; ``tiny`` is for
tests and smoke runs.

Two additions to the paper's layers make the model learn in a few epochs instead of hundreds
(both measured on the collected simulator data and on a synthetic task where E_hat depends on one
node of f_vec): a batch norm on each encoder's logits before its sigmoid (else every feature sits
near 0.5 at the start, :mod:`graspe.fusion.encoders`) and a linear skip around the GAT layer (on a
complete graph the attention gives nearly every node the same average, and without the skip the
head could not learn even the one-node task, :mod:`graspe.fusion.agnn`).

Variants (the paper's ablations): ``graspe``; ``no-reliability`` (r_ij = 1 in Eq. 7);
``no-agnn`` (three 1-D convolutions over f_vec instead of the graph layers).

:class:`GraspePredictor` implements :class:`~graspe.interfaces.TraversabilityPredictor`.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from graspe.fusion.agnn import AGNN, ConvHead
from graspe.fusion.encoders import ImgNet, PointNet, TrajNet, VelNet, fold_batch_norms
from graspe.fusion.graph import FeatureLayout, adjacency, candidate_adjacency
from graspe.fusion.ort import ORT_ENCODERS, RUNTIMES, OrtEncoder
from graspe.fusion.preprocess import PreparedObservation, Preprocessor
from graspe.fusion.prior import GeometryPriorParams, PriorMemory, geometry_prior
from graspe.fusion.profiles import PROFILES, VARIANTS, ModelProfile, canonical_variant, get_profile
from graspe.fusion.reliability import ImageReliabilityParams, PointReliabilityParams
from graspe.fusion.runtime import PRECISIONS, CastEncoder, FrozenTraces, Traced, cpu_bf16, keep_heap_pad
from graspe.fusion.segmenter import SegmenterModule
from graspe.fusion.tagger import HIDDEN, RING_FEATURES, ReturnTagger
from graspe.fusion.trajectory_image import TrajectoryImageParams, TrajectoryRasteriser
from graspe.interfaces import CameraIntrinsics, LidarScan, MountPose, Observation, Prediction
from graspe.params import GraphParams, ReliabilityParams
from graspe.side_thread import SideThread

__all__ = [
    "CALIBRATION_OBSERVATIONS",
    "PROFILES",
    "VARIANTS",
    "GraspeNet",
    "GraspePredictor",
    "ModelProfile",
    "SensorGeometry",
    "canonical_variant",
    "flush_subnormal_weights_",
    "get_profile",
]


CALIBRATION_OBSERVATIONS = 16
"""Synthetic observations whose images calibrate an int8 ImgNet when no images are given."""


@dataclass(frozen=True)
class SensorGeometry:
    """The camera geometry the trajectory images are drawn with (recorded in checkpoints).

    Attributes:
        intrinsics: Camera pinhole model at its native size.
        mount: Camera pose in the footprint frame.
    """

    intrinsics: CameraIntrinsics
    mount: MountPose

    def to_dict(self) -> dict[str, Any]:
        """Plain-type form."""
        return {"intrinsics": dataclasses.asdict(self.intrinsics), "mount": dataclasses.asdict(self.mount)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SensorGeometry:
        """Inverse of :meth:`to_dict`."""
        return cls(CameraIntrinsics(**d["intrinsics"]), MountPose(**d["mount"]))


class TaggerBuffers(nn.Module):
    """The return tagger (:class:`~graspe.fusion.tagger.ReturnTagger`) as buffers of the model, so that
    a checkpoint carries the tagger its model was trained with. Not trained with the model: it is
    trained first (``graspe train-tagger``) and copied in (:meth:`load_tagger_`).

    Args:
        features: The features the tagger takes (:attr:`GeometryPriorParams.tagger_features`).
    """

    def __init__(self, features: int = RING_FEATURES) -> None:
        super().__init__()
        widths = [features, *HIDDEN, 1]
        self.register_buffer("mean", torch.zeros(features))
        self.register_buffer("std", torch.ones(features))
        self.register_buffer("threshold", torch.tensor(0.5))
        self.register_buffer("min_neighbours", torch.tensor(0.0))
        for i, (a, b) in enumerate(itertools.pairwise(widths)):
            self.register_buffer(f"w{i}", torch.zeros(a, b))
            self.register_buffer(f"b{i}", torch.zeros(b))

    def load_tagger_(self, tagger: ReturnTagger) -> None:
        """Copy ``tagger``'s arrays in.

        Raises:
            ValueError: If the tagger takes another number of features than the buffers hold.
        """
        held = int(self.get_buffer("mean").numel())
        if tagger.features != held:
            raise ValueError(f"TaggerBuffers: the tagger takes {tagger.features} features, the model's "
                             f"buffers hold a tagger of {held} (GeometryPriorParams.tagger_features)")
        with torch.no_grad():
            for name, value in tagger.arrays().items():
                getattr(self, name).copy_(torch.as_tensor(np.asarray(value, np.float32)))

    def tagger(self) -> ReturnTagger:
        """The tagger these buffers hold."""
        return ReturnTagger.from_arrays(dict(self.named_buffers()))


class GraspeNet(nn.Module):
    """Encoders, reliability-aware graph and head: ``E_hat = psi(O_t)`` for a batch of candidates.

    Args:
        profile: Layer and input sizes.
        variant: ``graspe``, ``no-reliability`` or ``no-agnn``.
        graph: lambda (Eq. 7) and the horizon T.
        history_steps: Steps of V_t (50).
        prior: Whether TrajNet takes the geometric prior (:mod:`graspe.fusion.prior`; not in the
            paper, off by default). With its tagged rows the model holds the return tagger
            (``return_tagger``, :class:`TaggerBuffers`), with its camera rows the obstacle segmenter
            (``obstacle_segmenter``, :class:`~graspe.fusion.segmenter.SegmenterModule`).

    Shapes (``B`` observations, ``S`` candidates over all of them):
        - images: ``(B, 3, h, w)`` uint8; points: ``(B, N_p, 3)``; velocity: ``(B, 50, 2)``
        - r_img, r_point: ``(B,)``
        - trajectories: ``(S, h_traj, w_traj)`` uint8 binary (the profile's ``trajectory_size``);
          obs_index: ``(S,)`` long in ``[0, B)``
        - prior (with ``prior`` enabled): ``(S, 2 T)`` float32, :func:`~graspe.fusion.prior.geometry_prior`
        - output: ``(S, T)`` E_hat in [0, 1]
    """

    def __init__(
        self,
        profile: ModelProfile,
        variant: str = "graspe",
        graph: GraphParams | None = None,
        history_steps: int = 50,
        prior: GeometryPriorParams | None = None,
    ) -> None:
        super().__init__()
        self.profile = profile
        self.variant = canonical_variant(variant)
        self.graph_params = graph or GraphParams()
        self.prior = prior or GeometryPriorParams()
        self.layout = FeatureLayout()
        if self.layout.n != self.graph_params.n:
            raise ValueError(
                f"GraspeNet: the feature layout has {self.layout.n} nodes, GraphParams.n = "
                f"{self.graph_params.n}"
            )
        p, lay, t = profile, self.layout, self.graph_params.horizon
        self.img_net = ImgNet(p.img_width, lay.n_img, cbam=p.cbam)
        self.point_net = PointNet(p.point_widths, lay.n_point)
        tw, th = p.trajectory_size
        self.traj_net = TrajNet(th, tw, p.traj_channels, lay.n_traj, self.prior.features(t))
        self.vel_net = VelNet(p.vel_channels, history_steps, lay.n_vel)
        self.return_tagger = TaggerBuffers(self.prior.tagger_features) if self.prior.tagged else None
        self.obstacle_segmenter = SegmenterModule(self.prior.camera_width) if self.prior.camera else None
        self.head: AGNN | ConvHead
        if self.variant == "no-agnn":
            self.head = ConvHead(lay.n, t, p.gnn_channels, p.dense_hidden, p.dropout)
        else:
            self.head = AGNN(lay.n, t, p.gnn_channels, p.gat_heads, p.dense_hidden, p.dropout, p.gat_residual)

    def reset_parameters(self) -> None:
        """Reset every sub-module."""
        for m in (self.img_net, self.point_net, self.traj_net, self.vel_net, self.head):
            m.reset_parameters()

    def encode_observations(
        self, images: Tensor, points: Tensor, velocity: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """``(f_img (B, 40), f_point (B, 40), f_vel (B, 20))``, once per observation."""
        return self.img_net(images), self.point_net(points), self.vel_net(velocity)

    def encode_trajectories(self, trajectories: Tensor, prior: Tensor | None = None,
                            r_img: Tensor | None = None, r_point: Tensor | None = None) -> Tensor:
        """f_traj ``(S, 20)`` of the candidates' trajectory images ``(S, h, w)`` (and their geometric
        prior ``(S, 2 T)``, for a model that takes it; with the prior's ``reliabilities``, the
        candidates' ``(S,)`` r_img and r_point too)."""
        extra = None if prior is None else self.trajectory_extra(prior, r_img, r_point)
        return self.traj_net(trajectories.unsqueeze(1), extra)

    def trajectory_extra(self, prior: Tensor, r_img: Tensor | float | None,
                         r_point: Tensor | float | None) -> Tensor:
        """TrajNet's extra input: the prior's rows ``(S, R T)``, and with the prior's ``reliabilities``
        two more columns, the variant's r_img and r_point (1 and 1 for ``no-reliability``)."""
        if not self.prior.reliabilities:
            return prior
        if r_img is None or r_point is None:
            raise ValueError("GraspeNet: this model's TrajNet takes r_img and r_point beside the prior")
        s = prior.shape[0]
        if self.variant == "no-reliability":
            r = prior.new_ones((s, 2))
        else:
            r = torch.stack([torch.as_tensor(v, dtype=prior.dtype).expand(s) for v in (r_img, r_point)],
                            dim=1)
        return torch.cat([prior, r], dim=1)

    def graph(self, f_vec: Tensor, r_img: Tensor, r_point: Tensor) -> Tensor | None:
        """W ``(S, N, N)`` (Eq. 7); r_ij = 1 for ``no-reliability``; ``None`` for ``no-agnn``."""
        if self.variant == "no-agnn":
            return None
        ri, rp = (None, None) if self.variant == "no-reliability" else (r_img, r_point)
        return adjacency(f_vec, ri, rp, self.graph_params.lambda_, self.layout)

    def candidate_graph(self, f_vec: Tensor, r_img: float, r_point: float) -> Tensor | None:
        """:meth:`graph` for the K candidates of one observation (rows of ``f_vec`` equal outside
        f_traj), through :func:`~graspe.fusion.graph.candidate_adjacency`: the same W, cheaper."""
        if self.variant == "no-agnn":
            return None
        ri, rp = (None, None) if self.variant == "no-reliability" else (r_img, r_point)
        return candidate_adjacency(f_vec, ri, rp, self.graph_params.lambda_, self.layout)

    def fuse(self, f_vec: Tensor, w: Tensor | None) -> Tensor:
        """E_hat ``(S, T)`` from f_vec ``(S, N)`` and W."""
        if isinstance(self.head, ConvHead):
            return self.head(f_vec)
        assert w is not None
        return self.head(f_vec, w)

    def forward(
        self,
        images: Tensor,
        points: Tensor,
        velocity: Tensor,
        r_img: Tensor,
        r_point: Tensor,
        trajectories: Tensor,
        obs_index: Tensor,
        prior: Tensor | None = None,
    ) -> Tensor:
        """E_hat of every candidate (see the class docstring for shapes)."""
        f_img, f_point, f_vel = self.encode_observations(images, points, velocity)
        f_traj = self.encode_trajectories(trajectories, prior, r_img[obs_index], r_point[obs_index])
        f_vec = torch.cat([f_img[obs_index], f_point[obs_index], f_traj, f_vel[obs_index]], dim=1)
        return self.fuse(f_vec, self.graph(f_vec, r_img[obs_index], r_point[obs_index]))

    def extra_repr(self) -> str:
        prior = ", geometry_prior" if self.prior.enabled else ""
        return f"profile={self.profile.name}, variant={self.variant}{prior}"


def flush_subnormal_weights_(module: nn.Module) -> int:
    """Set the subnormal (denormal) floating-point parameters and buffers of ``module`` to zero, in place.

    A weight that training has driven towards zero can end below the smallest normal float
    (1.2e-38 in float32). Such a weight is, for every purpose, zero, but x86 CPUs take a slow
    microcode path for every product with a subnormal operand. The shipped cpu-profile models
    held 716k subnormal weights of 876k (the weights of dead ImgNet channels): zeroing them left
    every prediction bit-identical and more than halved the encoder time of a cycle.

    Returns:
        How many values were set to zero.
    """
    flushed = 0
    with torch.no_grad():
        for t in (*module.parameters(), *module.buffers()):
            if t.is_floating_point():
                tiny = (t != 0) & (t.abs() < torch.finfo(t.dtype).tiny)
                n = int(tiny.sum())
                if n:
                    t.masked_fill_(tiny, 0.0)
                    flushed += n
    return flushed


class GraspePredictor:
    """Online traversability prediction with a :class:`GraspeNet` (a ``TraversabilityPredictor``).

    ``predict`` computes r_img, r_point, f_img, f_point and f_vel once per observation, then the
    trajectory images, f_traj, W and the head for all K candidates in one batch. The predictor
    takes ``net`` over: it is put in eval mode and its subnormal weights are set to zero
    (:func:`flush_subnormal_weights_`); ``predict`` runs ``inference_net``, a copy made at
    construction with the batch norms folded (:func:`~graspe.fusion.encoders.fold_batch_norms`),
    so a change to ``net``'s weights afterwards needs a new predictor.

    Args:
        net: The model (put in eval mode).
        camera: Camera geometry for the trajectory images (that of the training data).
        reliability: alpha, beta, C thresholds.
        image_norm, point_norm: Reliability normalisations.
        trajectory: Trajectory band geometry.
        overlap_reliability: Compute r_img and r_point on a second thread while the encoders run
            (the same results; on two cores the cycle is shorter by about the reliability time).
        trace_encoders: Run the four encoders of ``inference_net`` as frozen TorchScript traces,
            made on the first prediction of each input shape and kept only where bit-identical
            (:class:`~graspe.fusion.runtime.FrozenTraces`): they run without holding the interpreter
            lock, so the second thread's work no longer stalls them. The graph and the head, whose
            GAT layer branches on W's values, run as they are.
        precision: ``"float32"`` (the default), ``"bfloat16"`` or ``"int8"``. ``"bfloat16"``: the
            four encoders of ``inference_net`` run in bfloat16
            (:class:`~graspe.fusion.runtime.CastEncoder`; their outputs, the graph and the head stay
            in float32). About twice as fast for the ``paper`` profile on a CPU with bfloat16
            instructions; E_hat moves by up to a few hundredths (docs/measured.md, "Model"). On a CPU without
            them the kernels are emulated, about ten times slower, and a ``RuntimeWarning`` says so.
            ``"int8"`` (with ``runtime="onnxruntime"``, its default): ImgNet's convolutions in int8,
            weights per channel and activations calibrated on ``calibration``
            (:class:`~graspe.fusion.ort.OrtEncoder`); the rest as with ``runtime="onnxruntime"``.
            For the ``paper`` profile on an AVX2 CPU ImgNet takes about 0.6 of its float32 time in
            ONNX Runtime; E_hat moves a little (docs/measured.md, "Model").
        runtime: ``"torch"`` (the default but for int8) or ``"onnxruntime"``: ImgNet and PointNet, the
            encoders bound by arithmetic, run in ONNX Runtime sessions
            (:class:`~graspe.fusion.ort.OrtEncoder`, opened on the first prediction of each input
            layout and checked against PyTorch's output there), and so does the obstacle
            segmenter of a model with camera rows (then run on the caller's thread beside the
            scan's prior, :meth:`predict`); TrajNet, VelNet, the graph and the head stay in
            PyTorch. In float32 the ``paper`` profile's two encoders take about two thirds of
            PyTorch's time on an AVX2 CPU (docs/measured.md, "Model"). Not with ``precision="bfloat16"``.
        calibration: Observations whose images calibrate the int8 activations (the
            data set's ``val`` split, say); default: :data:`CALIBRATION_OBSERVATIONS` seeded
            synthetic observations.
    """

    def __init__(
        self,
        net: GraspeNet,
        camera: SensorGeometry,
        reliability: ReliabilityParams | None = None,
        image_norm: ImageReliabilityParams | None = None,
        point_norm: PointReliabilityParams | None = None,
        trajectory: TrajectoryImageParams | None = None,
        overlap_reliability: bool = True,
        trace_encoders: bool = True,
        precision: str = "float32",
        runtime: str | None = None,
        calibration: Sequence[Observation] | None = None,
    ) -> None:
        if precision not in PRECISIONS:
            raise ValueError(
                f"GraspePredictor: precision must be one of {', '.join(PRECISIONS)} (got {precision!r})"
            )
        runtime = runtime or ("onnxruntime" if precision == "int8" else "torch")
        if runtime not in RUNTIMES:
            raise ValueError(
                f"GraspePredictor: runtime must be one of {', '.join(RUNTIMES)} (got {runtime!r})"
            )
        needs = {"int8": "onnxruntime", "bfloat16": "torch"}.get(precision, runtime)
        if runtime != needs:
            raise ValueError(
                f"GraspePredictor: precision={precision!r} needs runtime={needs!r} (got runtime={runtime!r})"
            )
        keep_heap_pad()  # no page faults on the cycle's megabyte tensors (graspe.fusion.runtime)
        self.net = net.eval()
        flush_subnormal_weights_(self.net)
        # What predict runs: batch norms folded into their layers, ImgNet channels-last (the same
        # function, fewer and faster operations on a CPU; a test checks it against GraspeNet.forward).
        self.inference_net = fold_batch_norms(self.net)
        flush_subnormal_weights_(self.inference_net)
        self.inference_net.img_net.to(memory_format=torch.channels_last)
        self.precision = precision
        if precision == "bfloat16":
            if cpu_bf16() is False:
                warnings.warn(
                    f"GraspePredictor: precision={precision!r} on a CPU without bfloat16 instructions "
                    "(no avx512_bf16 or amx_bf16 in /proc/cpuinfo): the encoders' kernels are emulated "
                    "and slower than float32 (the paper profile's inference about ten times, "
                    "docs/measured.md, \"Model\"); use precision='float32' on this CPU",
                    RuntimeWarning,
                    stacklevel=2,
                )
            dtype = getattr(torch, precision)
            for name in ("img_net", "point_net", "traj_net", "vel_net"):
                setattr(self.inference_net, name, CastEncoder(getattr(self.inference_net, name), dtype))
        self.camera = camera
        p, g = net.profile, net.graph_params
        self.preprocessor = Preprocessor.for_profile(
            p, net.vel_net.steps, reliability, image_norm, point_norm
        )
        self.runtime = runtime
        if runtime == "onnxruntime":
            calib = self._calibration_images(calibration) if precision == "int8" else None
            for name in ORT_ENCODERS:
                encoder = getattr(self.inference_net, name)
                setattr(self.inference_net, name,
                        OrtEncoder(encoder, name, calibration=calib if name == "img_net" else None))
        self.rasteriser = TrajectoryRasteriser(
            camera.intrinsics, camera.mount, *p.trajectory_size, g.horizon, g.step_dt_s, trajectory
        )
        self.tagger = net.return_tagger.tagger() if net.return_tagger is not None else None
        self.segmenter = (net.obstacle_segmenter.segmenter() if net.obstacle_segmenter is not None
                          else None)
        # a model with the prior's memory row remembers the drive (reset() forgets it)
        self.prior_memory = PriorMemory(net.prior) if net.prior.memory_s is not None else None
        # the last predict's geometric prior, (K, C T) float32 (C = len(net.prior.checks)), for a trace
        self.last_prior: np.ndarray | None = None
        # the last predict's scan (None: the observation had none), for a trace that checks it otherwise
        self.last_scan: LidarScan | None = None
        self.overlap_reliability = overlap_reliability
        # the sessions release the interpreter lock themselves (and a trace would freeze their output)
        self.traces = FrozenTraces(trace_encoders, skip=ORT_ENCODERS if runtime == "onnxruntime" else ())
        if self.segmenter is not None and runtime == "onnxruntime":  # the camera rows' CNN, float32
            self.segmenter.runner = OrtEncoder(self.segmenter.net, "segmenter")
        elif self.segmenter is not None and trace_encoders:  # a trace too, without the lock
            self.segmenter.runner = Traced(self.traces, "segmenter", self.segmenter.net)
        self._side = SideThread("graspe-side")  # copies and forked children start their own

    def _calibration_images(self, observations: Sequence[Observation] | None) -> list[tuple[Tensor]]:
        """The int8 ImgNet's calibration inputs, prepared from ``observations`` (default:
        :data:`CALIBRATION_OBSERVATIONS` seeded synthetic ones): ImgNet's images, of the
        observations with a camera. (PointNet stays float32: in int8 its max pooling over N_p
        points picks the quantization's clipped extremes, and the trained cpu model's f_point
        moved by 0.19 on the first batch of the test set, past
        :data:`~graspe.fusion.ort.INT8_TOLERANCE`.)"""
        if observations is None:
            from graspe.fusion.synthetic import synthetic_observation

            rng = np.random.default_rng(0)
            observations = [synthetic_observation(rng) for _ in range(CALIBRATION_OBSERVATIONS)]
        pre = self.preprocessor
        rows = [(torch.from_numpy(pre.image_input(o)[None]),) for o in observations if o.camera]
        if not rows:
            raise ValueError(
                "GraspePredictor: int8 calibration needs observations with a camera image (got none)"
            )
        return rows

    def side_thread(self) -> ThreadPoolExecutor:
        """The predictor's second thread (one worker, started on first use), where
        ``overlap_reliability`` puts the points and reliabilities. A caller with work of its own
        that can run beside a prediction (the planner's LiDAR geometry) may queue it here too:
        one worker thread on the second core, rather than two threads sharing it."""
        return self._side.executor()

    @property
    def profile(self) -> ModelProfile:
        """The model's profile."""
        return self.net.profile

    def predict_prepared(
        self, prepared: PreparedObservation, candidates: np.ndarray, prior: np.ndarray | None = None
    ) -> Prediction:
        """E_hat for ``candidates`` ``(K, 2)`` from an already prepared observation (and, for a
        model that takes it, the candidates' ``(K, 2 T)`` geometric prior)."""
        if self.net.prior.enabled and prior is None:
            raise ValueError("predict_prepared: this model takes the geometric prior; pass prior=")
        return self._predict(
            prepared.image,
            lambda: prepared.points,
            prepared.velocity,
            lambda: (prepared.r_img, prepared.r_point),
            candidates,
            dict(prepared.timings_ms),
            (lambda: prior) if self.net.prior.enabled else None,
        )

    def _predict(
        self,
        image: np.ndarray,
        points: Callable[[], np.ndarray],
        velocity: np.ndarray,
        reliabilities: Callable[[], tuple[float, float]],
        candidates: np.ndarray,
        timings: dict[str, float],
        prior: Callable[[], np.ndarray | None] | None = None,
    ) -> Prediction:
        """The image and velocity encoders and TrajNet, then ``points()`` and PointNet, then
        ``reliabilities()``, W and the head (the callables may still be computing; ``prior()``, for
        a model that takes the geometric prior, is awaited before TrajNet)."""
        c = np.asarray(candidates, np.float32).reshape(-1, 2)
        net, run = self.inference_net, self.traces
        with torch.inference_mode():
            t0 = time.perf_counter()
            img = torch.from_numpy(image).unsqueeze(0).contiguous(memory_format=torch.channels_last)
            f_img = run("img_net", net.img_net, img)
            f_vel = run("vel_net", net.vel_net, torch.from_numpy(velocity).unsqueeze(0))
            t1 = time.perf_counter()
            marked = self.rasteriser.params.uses_points  # the bev-lidar view draws on the points
            pts = points() if marked else None
            tp = time.perf_counter()
            traj = torch.from_numpy(self.rasteriser.render(c, pts))
            t2 = time.perf_counter()
            if prior is None:
                f_traj = run("traj_net", net.traj_net, traj.unsqueeze(1))  # GraspeNet.encode_trajectories
            else:
                extra = torch.from_numpy(np.ascontiguousarray(prior(), dtype=np.float32))
                if net.prior.reliabilities:  # awaited here instead of before the graph (in traj_net's time)
                    extra = net.trajectory_extra(extra, *reliabilities())
                f_traj = run("traj_net", net.traj_net, traj.unsqueeze(1), extra)
            t3 = time.perf_counter()
            if pts is None:
                pts = points()
            t4 = time.perf_counter()
            f_point = run("point_net", net.point_net, torch.from_numpy(pts).unsqueeze(0))
            k = c.shape[0]
            f_vec = torch.cat(
                [f_img.expand(k, -1), f_point.expand(k, -1), f_traj, f_vel.expand(k, -1)], dim=1
            )
            t5 = time.perf_counter()
            r_img, r_point = reliabilities()
            t6 = time.perf_counter()
            w = net.candidate_graph(f_vec, r_img, r_point)
            t7 = time.perf_counter()
            e_hat = net.fuse(f_vec, w).numpy()
            t8 = time.perf_counter()
        timings.update(
            encoders=(t1 - t0 + t5 - t4) * 1e3,
            trajectory_image=(t2 - tp) * 1e3,
            traj_net=(t3 - t2) * 1e3,
            wait=(tp - t1 + t4 - t3 + t6 - t5) * 1e3,
            graph=(t7 - t6) * 1e3,
            gnn=(t8 - t7) * 1e3,
        )
        return Prediction(e_hat, r_img, r_point, timings)

    def reset(self) -> None:
        """Forget the drive: the prior's memory row starts empty (call at an episode's start, as
        :class:`~graspe.planner.navigator.Navigator` does). A predictor without that row holds no state."""
        if self.prior_memory is not None:
            self.prior_memory.clear()

    def predict(self, observation: Observation, candidates: np.ndarray) -> Prediction:
        """E_hat ``(K, T)`` for ``candidates`` ``(K, 2)`` of (v [m/s], w [rad/s]).

        With ``overlap_reliability`` (the default) the front points and then r_img and r_point are
        computed on a second thread while the image, velocity and trajectory encoders run (numpy,
        OpenCV and torch release the GIL), and awaited where PointNet and the graph need them.
        ``timings_ms``: ``points`` and ``reliability`` are then their own durations on that thread,
        ``wait`` how long the cycle waited for them; ``preprocess`` is the image and velocity input.
        A model that takes the geometric prior has it computed from the scan first on the same
        thread (``prior``), awaited before TrajNet; with ``runtime="onnxruntime"`` or ``trace_encoders``
        the image's ground contacts for its camera rows are computed on the caller's thread meanwhile
        (``contacts``, before the encoders). A model with the prior's memory row takes the observation
        into its memory (:class:`~graspe.fusion.prior.PriorMemory`; the same observation scored again
        gets the same answer). The prior stays in :attr:`last_prior` until the next call (``None``
        for a model without it), and the observation's scan in :attr:`last_scan`, for a reader of the
        cycle (``graspe trace``).
        """
        c = np.asarray(candidates, np.float32)
        if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 1:
            raise ValueError(f"predict: expected candidates of shape (K, 2) with K >= 1 (got {c.shape})")
        t0 = time.perf_counter()
        timings: dict[str, float] = {}
        pre = self.preprocessor
        self.last_prior = None
        self.last_scan = observation.lidar

        def timed_points() -> np.ndarray:
            t = time.perf_counter()
            p = pre.point_input(observation)
            timings["points"] = (time.perf_counter() - t) * 1e3
            return p

        def timed_reliabilities() -> tuple[float, float]:
            t = time.perf_counter()
            r = pre.reliabilities(observation)
            timings["reliability"] = (time.perf_counter() - t) * 1e3
            return r

        # The camera rows' ground contacts (the segmenter, a CNN) run on this thread while the second
        # one tags the scan: there the prior, the points, the reliabilities and the planner's geometry
        # queue up and are the cycle's longest path. That needs a segmenter that runs without the
        # interpreter lock (an ONNX Runtime session or a frozen trace): run as it is, its small PyTorch
        # operations would stall that thread's numpy, and it stays there.
        contacts: Future[np.ndarray] | None = None
        if (self.overlap_reliability and self.net.prior.camera and observation.camera is not None
                and self.segmenter is not None and self.segmenter.runner is not None):
            contacts = Future()

        def timed_prior() -> np.ndarray:
            t = time.perf_counter()
            g = self.net.graph_params
            o = observation.odometry.pose
            out = geometry_prior(observation.lidar, c, g.horizon, g.step_dt_s, params=self.net.prior,
                                 tagger=self.tagger, image=observation.camera, segmenter=self.segmenter,
                                 contacts=None if contacts is None else contacts.result,
                                 memory=self.prior_memory, stamp_s=observation.stamp_s,
                                 pose=(o.x, o.y, o.yaw))
            timings["prior"] = (time.perf_counter() - t) * 1e3
            self.last_prior = out
            return out

        points: Callable[[], np.ndarray]
        reliabilities: Callable[[], tuple[float, float]]
        prior: Callable[[], np.ndarray] | None = None
        if self.overlap_reliability:
            pool = self.side_thread()
            if self.net.prior.enabled:
                prior = pool.submit(timed_prior).result
            if self.net.prior.reliabilities:  # TrajNet awaits them, PointNet the points after it
                reliabilities = pool.submit(timed_reliabilities).result
                points = pool.submit(timed_points).result
            else:
                points = pool.submit(timed_points).result
                reliabilities = pool.submit(timed_reliabilities).result
            if contacts is not None:
                assert self.segmenter is not None and observation.camera is not None
                t = time.perf_counter()
                try:
                    contacts.set_result(self.segmenter.contact(observation.camera))
                except BaseException as exc:  # the second thread waits on it: never leave it waiting
                    contacts.set_exception(exc)
                    raise
                timings["contacts"] = (time.perf_counter() - t) * 1e3
        else:
            p, r = timed_points(), timed_reliabilities()
            points, reliabilities = (lambda: p), (lambda: r)
            if self.net.prior.enabled:
                prior = functools.partial(np.asarray, timed_prior())  # already computed
        t1 = time.perf_counter()
        image, velocity = pre.image_input(observation), pre.velocity_input(observation)
        timings["preprocess"] = (time.perf_counter() - t1) * 1e3
        prediction = self._predict(image, points, velocity, reliabilities, c, timings, prior)
        prediction.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
        return prediction
