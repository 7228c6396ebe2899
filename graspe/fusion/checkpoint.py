"""Model checkpoints: what was trained, how, on what, and how well.

A checkpoint is one ``torch.save`` file of plain types and tensors only, so that it loads with
``torch.load(weights_only=True)`` (no pickled code). It records the profile (name and every size),
the variant, the training config, the data set's schema and camera geometry, the reliability
settings, the train/val metrics per epoch, the latest weights and optimiser state (for resuming)
and the weights of the best validation epoch (for use). Writing is atomic.

A checkpoint is refused, with a message that says what differs, when its format version, the
data schema it was trained on, or its profile does not match this code.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from graspe.atomic import write_atomic
from graspe.fusion.dataset import SCHEMA_VERSION
from graspe.fusion.errors import CheckpointError
from graspe.fusion.model import (
    PROFILES,
    GraspeNet,
    GraspePredictor,
    SensorGeometry,
    canonical_variant,
    flush_subnormal_weights_,
)
from graspe.fusion.prior import GeometryPriorParams
from graspe.fusion.reliability import ImageReliabilityParams, PointReliabilityParams
from graspe.fusion.trajectory_image import TrajectoryImageParams
from graspe.interfaces import Observation
from graspe.params import GraphParams, ReliabilityParams

__all__ = ["CHECKPOINT_VERSION", "Checkpoint", "load_checkpoint", "save_checkpoint"]

CHECKPOINT_FORMAT = "graspe-checkpoint"
CHECKPOINT_VERSION = 1
"""Version of the checkpoint layout and of :class:`GraspeNet`'s architecture; bump on any change."""


@dataclass
class Checkpoint:
    """The contents of a checkpoint file.

    Attributes:
        profile: Profile name (a key of :data:`~graspe.fusion.model.PROFILES`).
        variant: ``graspe``, ``no-reliability`` or ``no-agnn``.
        state_dict: Latest weights.
        camera: Camera geometry of the training data (for the trajectory images).
        config: Training configuration and data set summary.
        graph: GraphParams used (lambda, horizon, step).
        reliability, image_norm, point_norm, trajectory: Preprocessing settings used.
        prior: Whether the model takes the geometric prior (a file without the entry predates it:
            off).
        epoch: Epochs completed.
        history: Per-epoch metrics (``train_loss``, ``val_loss``, ``val_fpr``, ``val_fnr``, ``seconds``).
        best_state_dict: Weights of the epoch with the lowest validation loss (or the latest).
        best_epoch: That epoch.
        optimizer: Optimiser state, for resuming.
        rng: Random generator states, for resuming.
    """

    profile: str
    variant: str
    state_dict: dict[str, torch.Tensor]
    camera: SensorGeometry
    config: dict[str, Any] = field(default_factory=dict)
    graph: GraphParams = field(default_factory=GraphParams)
    reliability: ReliabilityParams = field(default_factory=ReliabilityParams)
    image_norm: ImageReliabilityParams = field(default_factory=ImageReliabilityParams)
    point_norm: PointReliabilityParams = field(default_factory=PointReliabilityParams)
    trajectory: TrajectoryImageParams = field(default_factory=TrajectoryImageParams)
    epoch: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    best_state_dict: dict[str, torch.Tensor] | None = None
    best_epoch: int = 0
    optimizer: dict[str, Any] | None = None
    rng: dict[str, Any] | None = None
    prior: GeometryPriorParams = field(default_factory=GeometryPriorParams)

    def build_net(self, best: bool = True) -> GraspeNet:
        """The model with the best (or latest) weights, in eval mode, subnormal weights set to zero
        (:func:`~graspe.fusion.model.flush_subnormal_weights_`)."""
        net = GraspeNet(PROFILES[self.profile], self.variant, self.graph, prior=self.prior)
        state = self.best_state_dict if best and self.best_state_dict is not None else self.state_dict
        net.load_state_dict(state)
        flush_subnormal_weights_(net)
        return net.eval()

    def predictor(
        self, best: bool = True, precision: str = "float32", runtime: str | None = None,
        calibration: Sequence[Observation] | None = None,
    ) -> GraspePredictor:
        """A :class:`GraspePredictor` with this checkpoint's model and preprocessing, its encoders
        run in ``precision`` (``float32``, ``bfloat16`` or ``int8``) by ``runtime`` (``torch`` or
        ``onnxruntime``; default: the precision's), int8 calibrated on ``calibration``
        (:class:`GraspePredictor`)."""
        return GraspePredictor(
            self.build_net(best),
            self.camera,
            self.reliability,
            self.image_norm,
            self.point_norm,
            self.trajectory,
            precision=precision,
            runtime=runtime,
            calibration=calibration,
        )


def _asdict(obj: Any) -> dict[str, Any]:
    d = dataclasses.asdict(obj)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def save_checkpoint(path: str | os.PathLike[str], ckpt: Checkpoint) -> Path:
    """Write ``ckpt`` to ``path`` atomically (temporary file, then rename)."""
    path = Path(path)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "checkpoint_version": CHECKPOINT_VERSION,
        "schema_version": SCHEMA_VERSION,
        "profile": ckpt.profile,
        "profile_config": PROFILES[ckpt.profile].to_dict(),
        "variant": ckpt.variant,
        "state_dict": ckpt.state_dict,
        "best_state_dict": ckpt.best_state_dict,
        "best_epoch": ckpt.best_epoch,
        "camera": ckpt.camera.to_dict(),
        "config": ckpt.config,
        "graph": _asdict(ckpt.graph),
        "reliability": _asdict(ckpt.reliability),
        "image_norm": _asdict(ckpt.image_norm),
        "point_norm": _asdict(ckpt.point_norm),
        "trajectory": _asdict(ckpt.trajectory),
        "prior": _asdict(ckpt.prior),
        "epoch": ckpt.epoch,
        "history": ckpt.history,
        "optimizer": ckpt.optimizer,
        "rng": ckpt.rng,
    }
    return write_atomic(path, lambda f: torch.save(payload, f))


def _params(path: Path, cls: type, d: Any, what: str) -> Any:
    try:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in dict(d).items()})
    except (TypeError, ValueError) as exc:
        raise CheckpointError(path, f"its {what} settings do not fit this code ({exc}); retrain") from exc


def load_checkpoint(path: str | os.PathLike[str]) -> Checkpoint:
    """Read a checkpoint with ``torch.load(weights_only=True)`` and check it against this code.

    Raises:
        CheckpointError: If the file is missing or unreadable, or its format version, data schema,
            profile or variant does not match this code.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(path, "no such file")
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(path, f"not a loadable checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(d, dict) or d.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            path, f"not a GrASPE checkpoint (format {d.get('format') if isinstance(d, dict) else None!r})"
        )
    if d.get("checkpoint_version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            path,
            f"checkpoint version {d.get('checkpoint_version')!r}, this code reads "
            f"{CHECKPOINT_VERSION} (the architecture changed); retrain",
        )
    if d.get("schema_version") != SCHEMA_VERSION:
        raise CheckpointError(
            path,
            f"trained on data schema {d.get('schema_version')!r}, this code uses "
            f"{SCHEMA_VERSION}; retrain on data collected with this code",
        )
    name = d.get("profile")
    if name not in PROFILES:
        raise CheckpointError(path, f"unknown profile {name!r}; this code has {tuple(PROFILES)}")
    if d.get("profile_config") != PROFILES[name].to_dict():
        raise CheckpointError(
            path,
            f"profile {name!r} was {d.get('profile_config')} when trained, this code "
            f"defines {PROFILES[name].to_dict()}; retrain or use matching code",
        )
    try:
        variant = canonical_variant(str(d.get("variant")))
    except ValueError as exc:
        raise CheckpointError(path, str(exc)) from exc
    try:
        camera = SensorGeometry.from_dict(d["camera"])
    except (KeyError, TypeError) as exc:
        raise CheckpointError(path, f"malformed camera geometry ({exc!r})") from exc
    ckpt = Checkpoint(
        profile=name,
        variant=variant,
        state_dict=d["state_dict"],
        camera=camera,
        config=dict(d.get("config") or {}),
        graph=_params(path, GraphParams, d["graph"], "graph"),
        reliability=_params(path, ReliabilityParams, d["reliability"], "reliability"),
        image_norm=_params(path, ImageReliabilityParams, d["image_norm"], "image reliability"),
        point_norm=_params(path, PointReliabilityParams, d["point_norm"], "point reliability"),
        trajectory=_params(path, TrajectoryImageParams, d["trajectory"], "trajectory image"),
        epoch=int(d.get("epoch", 0)),
        history=list(d.get("history") or []),
        best_state_dict=d.get("best_state_dict"),
        best_epoch=int(d.get("best_epoch", 0)),
        optimizer=d.get("optimizer"),
        rng=d.get("rng"),
        prior=_params(path, GeometryPriorParams, d.get("prior") or {}, "geometric prior"),
    )
    try:
        ckpt.build_net(best=False)
    except RuntimeError as exc:
        raise CheckpointError(
            path, f"weights do not fit the {name!r} {variant} model ({exc}); retrain"
        ) from exc
    return ckpt


def slim_checkpoint(ckpt: Checkpoint, weights: str = "best") -> Checkpoint:
    """The checkpoint reduced to what inference needs: one set of weights, no optimiser or
    random-generator state (a quarter of the size; it can no longer be resumed).

    Args:
        ckpt: A training checkpoint.
        weights: ``best`` (the epoch of the lowest validation loss) or ``latest`` (the last epoch;
            ``best_epoch`` then records it).

    Raises:
        ValueError: For another ``weights``.
    """
    if weights == "best":
        best = ckpt.best_state_dict if ckpt.best_state_dict is not None else ckpt.state_dict
        return dataclasses.replace(ckpt, state_dict=best, best_state_dict=None, optimizer=None, rng=None)
    if weights == "latest":
        return dataclasses.replace(
            ckpt, best_state_dict=None, best_epoch=ckpt.epoch, optimizer=None, rng=None
        )
    raise ValueError(f"slim_checkpoint: weights must be 'best' or 'latest' (got {weights!r})")
