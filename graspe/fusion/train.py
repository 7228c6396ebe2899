"""Training of the prediction model (Appendix: Adam, lr 0.002, weight decay 0.00025, MSE loss).

The data set's rows go through the same preprocessing as live observations
(:func:`~graspe.fusion.dataset.observation_from_record`, then
:class:`~graspe.fusion.preprocess.Preprocessor`); the result, one compact array per input, is
cached next to the data (``DIR/.cache``) keyed by the shards, the profile and the preprocessing
settings, so that training the three variants prepares the data once.

Each step takes ``batch_observations`` observations with all their K candidates: images, points
and velocity histories are encoded once per observation and reused for its K candidates; only
the trajectory images (rendered on the fly) are per candidate. After each epoch the model is
scored on the validation split (MSE, FPR and FNR at e_th) and a checkpoint is written atomically
with the latest weights, the optimiser and generator states (to resume) and the weights of the
best validation epoch (to use). A run is seeded: the same data, config and seed give the same
weights on the same machine and thread count.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from graspe.atomic import write_atomic
from graspe.errors import ParameterError
from graspe.fusion.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from graspe.fusion.dataset import (
    MANIFEST_NAME,
    SCHEMA_VERSION,
    SPLITS,
    ShardMeta,
    iter_shards,
    observation_from_record,
    read_manifest,
)
from graspe.fusion.errors import CheckpointError, DatasetError
from graspe.fusion.evaluate import traversability_rates
from graspe.fusion.model import GraspeNet, SensorGeometry, canonical_variant, get_profile
from graspe.fusion.preprocess import Preprocessor
from graspe.fusion.prior import GeometryPriorParams
from graspe.fusion.reliability import ImageReliabilityParams, PointReliabilityParams
from graspe.fusion.segmenter import ObstacleSegmenter, load_segmenter
from graspe.fusion.tagger import RING_FEATURES, ReturnTagger, load_tagger
from graspe.fusion.trajectory_image import TrajectoryImageParams, TrajectoryRasteriser
from graspe.params import GraphParams, PlannerParams, ReliabilityParams, TrainingParams
from graspe.validation import require_positive, require_positive_int

__all__ = [
    "LR_SCHEDULES",
    "OPTIMIZERS",
    "PreparedSplit",
    "TrainConfig",
    "make_optimizer",
    "predict_split",
    "prepare_split",
    "scheduled_lr",
    "train",
]

OPTIMIZERS = ("adamw", "adam")
"""Optimisers of :class:`TrainConfig` (``adamw``: decoupled weight decay; ``adam``: L2 in the gradient)."""

LR_SCHEDULES = ("constant", "cosine")
"""Learning-rate schedules of :class:`TrainConfig`."""

_PREPARE_VERSION = 1  # bump when the preprocessing changes what it produces
_PRIOR_VERSION = 1  # bump when the geometric prior changes what it produces


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        profile: Model profile name (``paper``, ``cpu``, ``tiny``).
        variant: ``graspe``, ``no-reliability`` or ``no-agnn``.
        epochs: Epochs in total (a resumed run continues up to this many).
        seed: Seed of the weights, the dropout and the batch order.
        lr: Adam learning rate (0.002).
        weight_decay: Adam weight decay (0.00025).
        optimizer: ``adamw`` (default): Adam with the weight decay decoupled from the gradient
            (Loshchilov and Hutter), so that every weight shrinks by ``lr * weight_decay`` per
            step; ``adam``: the decay added to the gradient as an L2 term, the older reading of
            "Adam with weight decay". The Appendix does not say which. With the L2 term, Adam's
            per-weight normalisation turns the decay of a weight that gets no gradient (a dead
            ReLU channel) into a fast geometric decay: the cpu-profile models trained that way
            ended with 94 % of ImgNet's residual-stage weights below 1e-30 (subnormal floats,
            whole channels of the last stage dead), while decoupled decay at these settings
            shrinks such a weight by 5e-7 of itself per step.
        lr_schedule: ``constant`` (default; the Appendix gives one learning rate) or ``cosine``:
            ``lr * (1 + cos(pi * t)) / 2`` over the fraction ``t`` of all the run's steps, so the
            last epochs take small steps and the operating point settles instead of swinging
            from epoch to epoch. Computed from the step index, so a resumed run continues it
            (resuming with more ``epochs`` stretches the schedule over the new total).
        batch_observations: Observations per step (each with its K candidates); the profile's by default.
        e_th: Threshold for the validation FPR / FNR (0.56).
        trajectory_view: View of the trajectory images, ``camera``, ``bev`` or ``bev-lidar``
            (:class:`~graspe.fusion.trajectory_image.TrajectoryImageParams`).
        balanced: Weight each sample's squared error so that traversable and non-traversable
            candidates weigh equally in the loss (not in the paper; off by default). With few
            negatives plain MSE keeps most predictions above e_th early in training.
        rank_weight: Weight of a ranking term added to the MSE (not in the paper; 0, off, by
            default): over every pair of a traversable and a non-traversable candidate of the same
            observation, ``softplus(-(s_i - s_j) / rank_scale)`` with ``s = min_t E_hat_t``. The
            MSE rewards telling easy scenes from hard ones as much as telling the candidates of one
            scene apart; this term asks only for the second, which is what the planner's gate needs.
        rank_scale: Score difference at which the ranking term is about ``softplus(-1)`` (0.1).
        geometry_prior: TrajNet takes the planner's LiDAR collision check along each candidate beside
            its trajectory image (:mod:`graspe.fusion.prior`; not in the paper, off by default).
        geometry_prior_wide_m: With the prior, a third row: the solid returns' check with this
            margin around the footprint [m] (``None``, the default: the two rows).
        prior_tagger: With the prior, the path of a return tagger (``graspe train-tagger``): the
            prior gains its tagged rows (:class:`~graspe.fusion.prior.GeometryPriorParams`
            ``tagged``) and the model carries the tagger (``None``, the default: no tagged rows).
        prior_segmenter: With the tagger, the path of an obstacle segmenter (``graspe
            train-segmenter``): the prior gains its camera rows (``camera``) and the model carries the
            segmenter (``None``, the default: no camera rows).
        prior_reliabilities: With the prior, TrajNet also takes r_img and r_point beside its rows
            (:class:`~graspe.fusion.prior.GeometryPriorParams` ``reliabilities``; not in the paper).
        prior_tagged_levels: With the tagger, tagger thresholds that add one row each: the check
            against the returns tagged at that threshold (:class:`~graspe.fusion.prior.GeometryPriorParams`
            ``tagged_levels``; empty, the default: none).
        prior_near_body_m: With the segmenter, a last row: the camera check without the points within
            this distance of the body (:class:`~graspe.fusion.prior.GeometryPriorParams`
            ``near_body_m``; ``None``, the default: none).
        prior_memory_s: With the segmenter, a last row: the camera check joined by the remembered points
            of the drive's earlier observations (:class:`~graspe.fusion.prior.GeometryPriorParams`
            ``memory_s``; the data set's shards must carry ``odometry``; ``None``, the default: none).
        prior_memory_margin_m: With the memory row, one more: its points checked with this margin around
            the footprint (:class:`~graspe.fusion.prior.GeometryPriorParams` ``memory_margin_m``; ``None``,
            the default: none).
    """

    profile: str = "cpu"
    variant: str = "graspe"
    epochs: int = 10
    seed: int = 0
    lr: float = TrainingParams().lr
    weight_decay: float = TrainingParams().weight_decay
    batch_observations: int | None = None
    e_th: float = PlannerParams().e_th
    trajectory_view: str = TrajectoryImageParams().view
    balanced: bool = False
    optimizer: str = "adamw"
    lr_schedule: str = "constant"
    rank_weight: float = 0.0
    rank_scale: float = 0.1
    geometry_prior: bool = False
    geometry_prior_wide_m: float | None = None
    prior_tagger: str | None = None
    prior_segmenter: str | None = None
    prior_tagged_levels: tuple[float, ...] = ()
    prior_reliabilities: bool = False
    prior_near_body_m: float | None = None
    prior_memory_s: float | None = None
    prior_memory_margin_m: float | None = None

    def __post_init__(self) -> None:
        get_profile(self.profile)
        if self.prior_tagged_levels and self.prior_tagger is None:
            raise ValueError("TrainConfig.prior_tagged_levels: the level rows check tagged returns; "
                             "set prior_tagger too")
        if self.prior_segmenter is not None and self.prior_tagger is None:
            raise ValueError("TrainConfig.prior_segmenter: the camera rows join the tagged returns; "
                             "set prior_tagger too")
        if self.prior_tagger is not None and not self.geometry_prior:
            raise ValueError("TrainConfig.prior_tagger: the tagged rows are rows of the geometric prior; "
                             "set geometry_prior too")
        if self.prior_reliabilities and not self.geometry_prior:
            raise ValueError("TrainConfig.prior_reliabilities: the reliabilities join the geometric prior's "
                             "rows; set geometry_prior too")
        if self.prior_near_body_m is not None and self.prior_segmenter is None:
            raise ValueError("TrainConfig.prior_near_body_m: the row leaves points out of the camera rows' "
                             "check; set prior_segmenter too")
        if self.prior_memory_s is not None and self.prior_segmenter is None:
            raise ValueError("TrainConfig.prior_memory_s: the memory row joins the camera rows' points; "
                             "set prior_segmenter too")
        if self.prior_memory_margin_m is not None and self.prior_memory_s is None:
            raise ValueError("TrainConfig.prior_memory_margin_m: the row checks the memory row's points; "
                             "set prior_memory_s too")
        if self.geometry_prior_wide_m is not None and not self.geometry_prior:
            raise ValueError("TrainConfig.geometry_prior_wide_m: the wide row is a row of the geometric "
                             "prior; set geometry_prior too")
        levels = GeometryPriorParams(enabled=self.geometry_prior, wide_margin_m=self.geometry_prior_wide_m,
                                     tagged=self.prior_tagger is not None,
                                     camera=self.prior_segmenter is not None,
                                     tagged_levels=tuple(self.prior_tagged_levels),
                                     near_body_m=self.prior_near_body_m,
                                     memory_s=self.prior_memory_s,
                                     memory_margin_m=self.prior_memory_margin_m).tagged_levels
        object.__setattr__(self, "prior_tagged_levels", levels)
        if not (math.isfinite(self.rank_weight) and self.rank_weight >= 0.0):
            raise ParameterError(
                "TrainConfig", "rank_weight", self.rank_weight, "expected a finite value >= 0"
            )
        require_positive("TrainConfig", "rank_scale", self.rank_scale)
        if self.optimizer not in OPTIMIZERS:
            raise ParameterError("TrainConfig", "optimizer", self.optimizer, f"expected one of {OPTIMIZERS}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ParameterError(
                "TrainConfig", "lr_schedule", self.lr_schedule, f"expected one of {LR_SCHEDULES}"
            )
        TrajectoryImageParams(view=self.trajectory_view)
        object.__setattr__(self, "variant", canonical_variant(self.variant))
        require_positive_int("TrainConfig", "epochs", self.epochs)
        require_positive("TrainConfig", "lr", self.lr)
        if self.batch_observations is not None:
            require_positive_int("TrainConfig", "batch_observations", self.batch_observations)

    @property
    def batch(self) -> int:
        """Observations per step."""
        return self.batch_observations or get_profile(self.profile).batch_observations


@dataclass
class PreparedSplit:
    """The preprocessed rows of one split (``M`` observations, ``K`` candidates each).

    Attributes:
        images: ``(M, 3, h, w)`` uint8. points: ``(M, N_p, 3)`` float32. velocity: ``(M, 50, 2)``.
        r_img, r_point: ``(M,)`` float32 reliabilities.
        candidates: ``(M, K, 2)``. labels: ``(M, K, T)``. condition: ``(M,)`` int8.
        meta: Geometry of the data set.
        prior: ``(M, K, 2 T)`` uint8 geometric prior (:func:`prepare_prior`), or ``None`` when the
            model does not take it.
    """

    images: np.ndarray
    points: np.ndarray
    velocity: np.ndarray
    r_img: np.ndarray
    r_point: np.ndarray
    candidates: np.ndarray
    labels: np.ndarray
    condition: np.ndarray
    meta: ShardMeta
    prior: np.ndarray | None = None

    _ARRAYS = ("images", "points", "velocity", "r_img", "r_point", "candidates", "labels", "condition")

    def __len__(self) -> int:
        return int(self.images.shape[0])


def _cache_file(
    data_dir: Path, cache_dir: str | os.PathLike[str] | None, stem: str, split: str, settings: dict[str, Any]
) -> Path | None:
    """``CACHE/STEM-SPLIT-KEY.npz`` (``None`` when ``cache_dir`` is ``""``), KEY a hash of the data
    schema, the split, every shard's name, size and modification time, and ``settings``."""
    if cache_dir == "":
        return None
    shards = []
    for s in read_manifest(data_dir).shards:
        st = (data_dir / s.name).stat()
        shards.append([s.name, st.st_size, st.st_mtime_ns])
    key = {"schema": SCHEMA_VERSION, "split": split, "shards": shards, **settings}
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    root = Path(cache_dir) if cache_dir is not None else data_dir / ".cache"
    return root / f"{stem}-{split}-{digest}.npz"


def _prepare_settings(pre: Preprocessor) -> dict[str, Any]:
    """What a prepared split depends on beside the shards."""
    return {
        "prepare": _PREPARE_VERSION,
        "size": [pre.image_w, pre.image_h, pre.n_p, pre.history_steps],
        "point_range_m": pre.point_range_m,
        "reliability": dataclasses.asdict(pre.reliability),
        "image_norm": dataclasses.asdict(pre.image_norm),
        "point_norm": dataclasses.asdict(pre.point_norm),
    }


def prepare_split(
    data_dir: str | os.PathLike[str],
    split: str,
    pre: Preprocessor,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
) -> PreparedSplit | None:
    """Preprocess every row of ``split`` (``None`` when the split is empty).

    Args:
        data_dir: The data set.
        split: ``train``, ``val`` or ``test``.
        pre: The model's preprocessing.
        cache_dir: Where to cache the result (``data_dir/.cache`` by default; ``""`` disables it).
        progress: Show a progress bar on stderr.
    """
    from tqdm import tqdm

    data_dir = Path(data_dir)
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    cache = _cache_file(data_dir, cache_dir, "prepared", split, _prepare_settings(pre))
    if cache is not None and cache.is_file():
        with np.load(cache, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in PreparedSplit._ARRAYS}
            cached_meta = ShardMeta.from_dict(json.loads(str(npz["meta"])))
        return PreparedSplit(**arrays, meta=cached_meta)
    manifest = read_manifest(data_dir)
    total = sum(int(s.splits.get(split, {}).get("observations", 0)) for s in manifest.shards)
    parts: dict[str, list[Any]] = {k: [] for k in PreparedSplit._ARRAYS}
    meta: ShardMeta | None = None
    with tqdm(total=total, desc=f"prepare {split}", unit="obs", disable=not progress, file=sys.stderr) as bar:
        for shard in iter_shards(data_dir, split):
            meta = shard.meta
            for i in range(len(shard)):
                p = pre.prepare(observation_from_record(shard, i))
                parts["images"].append(p.image)
                parts["points"].append(p.points)
                parts["velocity"].append(p.velocity)
                parts["r_img"].append(np.float32(p.r_img))
                parts["r_point"].append(np.float32(p.r_point))
                bar.update(1)
            parts["candidates"].append(shard.candidates)
            parts["labels"].append(shard.labels)
            parts["condition"].append(shard.condition)
    if meta is None:
        return None
    stacked = {
        k: np.stack(v) if k in ("images", "points", "velocity", "r_img", "r_point") else np.concatenate(v)
        for k, v in parts.items()
    }
    out = PreparedSplit(**stacked, meta=meta)
    if cache is not None:
        payload: dict[str, Any] = {**stacked, "meta": np.array(json.dumps(meta.to_dict()))}
        write_atomic(cache, lambda f: np.savez(f, **payload))
    return out


def _plain(value: Any) -> Any:
    """A setting as JSON reads it back (a tuple as a list)."""
    return list(value) if isinstance(value, tuple) else value


def prepare_prior(
    data_dir: str | os.PathLike[str],
    split: str,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    params: GeometryPriorParams | None = None,
    tagger: ReturnTagger | None = None,
    segmenter: ObstacleSegmenter | None = None,
) -> np.ndarray | None:
    """The geometric prior (:func:`~graspe.fusion.prior.geometry_prior`, the rows of ``params``, the
    tagged ones with ``tagger``, the camera ones with ``segmenter``) of every candidate of ``split``:
    ``(M, K, C T)`` uint8 in the row order of :func:`prepare_split` (``None`` when the split is empty).
    Cached beside the prepared split (``prior-SPLIT-KEY.npz``), keyed by the shards, the rows and the
    tagger's and segmenter's weights."""
    from tqdm import tqdm

    from graspe.fusion.prior import PriorMemory, geometry_prior

    data_dir = Path(data_dir)
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    key: dict[str, Any] = {"prior": _PRIOR_VERSION}
    wide = None if params is None else params.wide_margin_m
    if wide is not None:  # the two-row prior keeps its cache key
        key["wide_margin_m"] = wide
    if params is not None and params.tagged:
        if tagger is None:
            raise ValueError("prepare_prior: the prior's tagged rows need the return tagger")
        key["tagger"] = tagger.digest()
    if params is not None and params.camera:
        if segmenter is None:
            raise ValueError("prepare_prior: the prior's camera rows need the obstacle segmenter")
        key["segmenter"] = segmenter.digest()
    if params is not None and params.tagged_levels:
        key["tagged_levels"] = list(params.tagged_levels)
    if params is not None and params.near_body_m is not None:
        key["near_body_m"] = params.near_body_m
    if params is not None and params.memory_s is not None:
        key["memory"] = [params.memory_s, params.memory_period_s]
        if params.memory_margin_m is not None:
            key["memory_margin_m"] = params.memory_margin_m
    cache = _cache_file(data_dir, cache_dir, "prior", split, key)
    if cache is not None and cache.is_file():
        with np.load(cache, allow_pickle=False) as npz:
            return np.asarray(npz["prior"])
    manifest = read_manifest(data_dir)
    total = sum(int(s.splits.get(split, {}).get("observations", 0)) for s in manifest.shards)
    rows: list[np.ndarray] = []
    with tqdm(total=total, desc=f"prior {split}", unit="obs", disable=not progress, file=sys.stderr) as bar:
        for shard in iter_shards(data_dir, split):
            t, dt = int(shard.meta.horizon), float(shard.meta.step_dt_s)
            memory = None
            if params is not None and params.memory_s is not None:  # one drive per shard, rows in time order
                if shard.odometry is None:
                    where = data_dir / (shard.sources[0] if shard.sources else MANIFEST_NAME)
                    raise DatasetError(where, "odometry", "the prior's memory row needs each row's odometry "
                                       "(collected by this version of graspe collect)")
                memory = PriorMemory(params)
            for i in range(len(shard)):
                obs = observation_from_record(shard, i)
                o = obs.odometry.pose
                g = geometry_prior(obs.lidar, shard.candidates[i], t, dt, params=params, tagger=tagger,
                                   image=obs.camera, segmenter=segmenter, memory=memory, stamp_s=obs.stamp_s,
                                   pose=(o.x, o.y, o.yaw))
                rows.append(g.astype(np.uint8))
                bar.update(1)
    if not rows:
        return None
    prior = np.stack(rows)
    if cache is not None:
        write_atomic(cache, lambda f: np.savez(f, prior=prior))
    return prior


def _batches(n: int, batch: int, order: np.ndarray | None = None) -> Iterator[np.ndarray]:
    idx = np.arange(n) if order is None else order
    for start in range(0, n, batch):
        yield idx[start : start + batch]


def _step_inputs(
    data: PreparedSplit, idx: np.ndarray, rasteriser: TrajectoryRasteriser
) -> tuple[tuple[torch.Tensor, ...], torch.Tensor]:
    """Model inputs of observations ``idx`` with all their candidates, and the labels ``(S, T)``."""
    k = data.candidates.shape[1]
    if rasteriser.params.uses_points:  # each observation's candidates marked with its own points
        traj = torch.from_numpy(
            np.concatenate([rasteriser.render(data.candidates[i], data.points[i]) for i in idx])
        )
    else:
        traj = torch.from_numpy(rasteriser.render(data.candidates[idx].reshape(-1, 2)))
    obs_index = torch.arange(len(idx)).repeat_interleave(k)
    inputs: tuple[torch.Tensor, ...] = (
        torch.from_numpy(data.images[idx]),
        torch.from_numpy(data.points[idx]),
        torch.from_numpy(data.velocity[idx]),
        torch.from_numpy(data.r_img[idx]),
        torch.from_numpy(data.r_point[idx]),
        traj,
        obs_index,
    )
    if data.prior is not None:
        inputs = (*inputs, torch.from_numpy(data.prior[idx].reshape(len(idx) * k, -1).astype(np.float32)))
    labels = torch.from_numpy(data.labels[idx].reshape(-1, data.labels.shape[-1]))
    return inputs, labels


def _rank_loss(e_hat: torch.Tensor, labels: torch.Tensor, k: int, scale: float) -> torch.Tensor:
    """Mean ``softplus(-(s_i - s_j) / scale)`` over the (traversable i, non-traversable j) pairs of
    candidates of one observation (rows in blocks of ``k``); 0 when no observation has both."""
    score = e_hat.min(dim=1).values.view(-1, k)
    positive = (labels >= 0.5).all(dim=1).view(-1, k)
    pairs = positive[:, :, None] & ~positive[:, None, :]
    if not bool(pairs.any()):
        return e_hat.sum() * 0.0
    diff = (score[:, :, None] - score[:, None, :])[pairs]
    return nn.functional.softplus(-diff / scale).mean()


def _loss(e_hat: torch.Tensor, labels: torch.Tensor, positive_fraction: float | None) -> torch.Tensor:
    """MSE over samples and steps (Appendix); class-balanced when ``positive_fraction`` is given."""
    if positive_fraction is None or not 0.0 < positive_fraction < 1.0:
        return nn.functional.mse_loss(e_hat, labels)
    positive = (labels >= 0.5).all(dim=1)
    weight = torch.where(positive, 0.5 / positive_fraction, 0.5 / (1.0 - positive_fraction))
    return (((e_hat - labels) ** 2).mean(dim=1) * weight).mean()


def predict_split(
    net: GraspeNet, rasteriser: TrajectoryRasteriser, data: PreparedSplit, batch_observations: int = 32
) -> np.ndarray:
    """E_hat ``(M, K, T)`` of every candidate of a prepared split (eval mode, batched)."""
    net.eval()
    m, k, t = data.labels.shape
    out = np.empty((m, k, t), np.float32)
    with torch.inference_mode():
        for idx in _batches(m, batch_observations):
            inputs, _ = _step_inputs(data, idx, rasteriser)
            out[idx] = net(*inputs).numpy().reshape(len(idx), k, t)
    return out


def _rng_state(np_rng: np.random.Generator) -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "numpy": json.dumps(np_rng.bit_generator.state)}


def _data_summary(data_dir: Path) -> dict[str, Any]:
    manifest = read_manifest(data_dir)
    return {
        "path": str(data_dir.resolve()),
        "shards": [s.name for s in manifest.shards],
        "observations": manifest.observations,
        "samples": manifest.samples,
        "positive": manifest.positive,
        "negative": manifest.negative,
        "splits": manifest.split_counts(),
    }


def scheduled_lr(config: TrainConfig, step: int, total_steps: int) -> float:
    """Learning rate of step ``step`` (0-based) of a run of ``total_steps`` (``config.lr_schedule``)."""
    if config.lr_schedule == "constant" or total_steps <= 0:
        return config.lr
    t = min(max(step / total_steps, 0.0), 1.0)
    return config.lr * 0.5 * (1.0 + math.cos(math.pi * t))


def make_optimizer(config: TrainConfig, params: Iterable[nn.Parameter]) -> torch.optim.Optimizer:
    """The optimiser of ``config`` (:attr:`TrainConfig.optimizer`) over ``params``."""
    opt_cls = torch.optim.AdamW if config.optimizer == "adamw" else torch.optim.Adam
    return opt_cls(params, lr=config.lr, weight_decay=config.weight_decay)


def train(
    data_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    config: TrainConfig,
    *,
    resume: bool = False,
    progress: bool = True,
    cache_dir: str | os.PathLike[str] | None = None,
    log: Callable[[str], None] | None = None,
) -> Checkpoint:
    """Train a model on ``data_dir`` and write its checkpoint to ``out`` after every epoch.

    Args:
        data_dir: The data set (train and val splits are used).
        out: Checkpoint path.
        config: Profile, variant, epochs, seed, optimiser settings.
        resume: Continue from ``out`` if it exists (same profile, variant, seed, data); otherwise
            an existing ``out`` is overwritten.
        progress: Progress bars on stderr.
        cache_dir: Cache of the prepared data (see :func:`prepare_split`).
        log: Called with one line per epoch.

    Returns:
        The final checkpoint.

    Raises:
        DatasetError: If the training split is empty.
        CheckpointError: If ``resume`` finds a checkpoint of another run.
    """
    with torch.random.fork_rng(devices=[]):  # dropout uses the global RNG: seeded inside, the caller's kept
        return _train(data_dir, out, config, resume=resume, progress=progress, cache_dir=cache_dir, log=log)


def _train(
    data_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    config: TrainConfig,
    *,
    resume: bool,
    progress: bool,
    cache_dir: str | os.PathLike[str] | None,
    log: Callable[[str], None] | None,
) -> Checkpoint:
    from tqdm import tqdm

    data_dir, out = Path(data_dir), Path(out)
    profile = get_profile(config.profile)
    pre = Preprocessor.for_profile(profile)
    train_set = prepare_split(data_dir, "train", pre, cache_dir, progress)
    if train_set is None:
        raise DatasetError(data_dir, "split", "no observations in the train split")
    val_set = prepare_split(data_dir, "val", pre, cache_dir, progress)
    tagger = None if config.prior_tagger is None else load_tagger(config.prior_tagger)
    segmenter = None if config.prior_segmenter is None else load_segmenter(config.prior_segmenter)
    prior = GeometryPriorParams(enabled=config.geometry_prior, wide_margin_m=config.geometry_prior_wide_m,
                                tagged=tagger is not None, camera=segmenter is not None,
                                camera_width=8 if segmenter is None else segmenter.net.width,
                                tagged_levels=config.prior_tagged_levels,
                                reliabilities=config.prior_reliabilities,
                                near_body_m=config.prior_near_body_m,
                                memory_s=config.prior_memory_s,
                                memory_margin_m=config.prior_memory_margin_m,
                                tagger_features=RING_FEATURES if tagger is None else tagger.features)
    if prior.enabled:
        train_set.prior = prepare_prior(data_dir, "train", cache_dir, progress, prior, tagger, segmenter)
        if val_set is not None:
            val_set.prior = prepare_prior(data_dir, "val", cache_dir, progress, prior, tagger, segmenter)
    meta = train_set.meta
    graph = GraphParams(horizon=int(meta.horizon), step_dt_s=float(meta.step_dt_s))
    camera = SensorGeometry(meta.camera_intrinsics, meta.camera_mount)
    traj_params = TrajectoryImageParams(view=config.trajectory_view)
    rasteriser = TrajectoryRasteriser(
        camera.intrinsics,
        camera.mount,
        *profile.trajectory_size,
        graph.horizon,
        graph.step_dt_s,
        traj_params,
    )
    run_config = {
        **dataclasses.asdict(config),
        "prior_tagged_levels": list(config.prior_tagged_levels),
        "batch_observations": config.batch,
        "threads": torch.get_num_threads(),
        "data": _data_summary(data_dir),
        "prior_tagger_digest": None if tagger is None else tagger.digest(),
        "prior_segmenter_digest": None if segmenter is None else segmenter.digest(),
    }

    torch.manual_seed(config.seed)
    np_rng = np.random.default_rng(config.seed)
    net = GraspeNet(profile, config.variant, graph, prior=prior)
    if tagger is not None:
        assert net.return_tagger is not None
        net.return_tagger.load_tagger_(tagger)
    if segmenter is not None:
        assert net.obstacle_segmenter is not None
        net.obstacle_segmenter.load_segmenter_(segmenter)
    opt = make_optimizer(config, [p for p in net.parameters() if p.requires_grad])
    ckpt = Checkpoint(
        profile.name,
        config.variant,
        net.state_dict(),
        camera,
        run_config,
        graph,
        ReliabilityParams(),
        ImageReliabilityParams(),
        PointReliabilityParams(),
        traj_params,
        prior=prior,
    )
    best_loss = float("inf")
    if resume and out.is_file():
        old = load_checkpoint(out)
        # settings added after a checkpoint was written count as their defaults
        defaults = {
            "trajectory_view": TrajectoryImageParams().view,
            "balanced": False,
            "optimizer": "adam",
            "lr_schedule": "constant",
            "rank_weight": 0.0,
            "rank_scale": 0.1,
            "geometry_prior": False,
            "geometry_prior_wide_m": None,
            "prior_tagger_digest": None,
            "prior_segmenter_digest": None,
            "prior_tagged_levels": [],
            "prior_reliabilities": False,
            "prior_near_body_m": None,
            "prior_memory_s": None,
            "prior_memory_margin_m": None,
        }
        keys = (
            "profile",
            "variant",
            "seed",
            "lr",
            "weight_decay",
            "batch_observations",
            "trajectory_view",
            "balanced",
            "optimizer",
            "lr_schedule",
            "rank_weight",
            "rank_scale",
            "geometry_prior",
            "geometry_prior_wide_m",
            "prior_tagger_digest",
            "prior_segmenter_digest",
            "prior_tagged_levels",
            "prior_reliabilities",
            "prior_near_body_m",
            "prior_memory_s",
            "prior_memory_margin_m",
        )
        same = {k: _plain(old.config.get(k, defaults.get(k))) == _plain(run_config.get(k)) for k in keys}
        same["data"] = old.config.get("data", {}).get("shards") == run_config["data"]["shards"]
        if not all(same.values()):
            raise CheckpointError(
                out,
                f"cannot resume: it was trained with other settings "
                f"({', '.join(k for k, v in same.items() if not v)} differ)",
            )
        net.load_state_dict(old.state_dict)
        if old.optimizer is not None:
            opt.load_state_dict(old.optimizer)
        if old.rng is not None:
            torch.set_rng_state(old.rng["torch"])
            np_rng.bit_generator.state = json.loads(old.rng["numpy"])
        ckpt = dataclasses.replace(old, config={**run_config, "resumed_at_epoch": old.epoch})
        best_loss = min(
            (h["val_loss"] for h in old.history if h.get("val_loss") is not None), default=float("inf")
        )
    positive_fraction = float((train_set.labels >= 0.5).all(axis=-1).mean())
    n_train = len(train_set)
    for epoch in range(ckpt.epoch, config.epochs):
        t0 = time.perf_counter()
        net.train()
        order = np_rng.permutation(n_train)
        epoch_set = train_set
        steps = -(-n_train // config.batch)
        total, count = 0.0, 0
        step = epoch * steps
        with tqdm(
            total=steps,
            desc=f"epoch {epoch + 1}/{config.epochs}",
            unit="step",
            disable=not progress,
            file=sys.stderr,
            leave=False,
        ) as bar:
            for idx in _batches(n_train, config.batch, order):
                if len(idx) < 2:  # batch norm needs two observations
                    continue
                inputs, labels = _step_inputs(epoch_set, idx, rasteriser)
                for group in opt.param_groups:
                    group["lr"] = scheduled_lr(config, step, config.epochs * steps)
                step += 1
                opt.zero_grad(set_to_none=True)
                e_hat = net(*inputs)
                loss = _loss(e_hat, labels, positive_fraction if config.balanced else None)
                if config.rank_weight > 0.0:
                    loss = loss + config.rank_weight * _rank_loss(
                        e_hat, labels, epoch_set.candidates.shape[1], config.rank_scale
                    )
                loss.backward()
                opt.step()
                total += loss.item() * labels.shape[0]
                count += labels.shape[0]
                bar.update(1)
                bar.set_postfix(loss=f"{total / max(count, 1):.4f}")
        record: dict[str, Any] = {"epoch": epoch + 1, "train_loss": total / max(count, 1)}
        if val_set is not None:
            e_hat = predict_split(net, rasteriser, val_set)
            rates = traversability_rates(e_hat, val_set.labels, config.e_th)
            record.update(
                val_loss=float(np.mean((e_hat - val_set.labels) ** 2)),
                val_fpr=rates.fpr,
                val_fnr=rates.fnr,
                val_samples=rates.samples,
            )
        record["seconds"] = time.perf_counter() - t0
        history = [*ckpt.history, record]
        val_loss = record.get("val_loss")
        # without a validation split the latest epoch counts as the best
        improved = val_loss is None or val_loss < best_loss or ckpt.best_state_dict is None
        if val_loss is not None and val_loss < best_loss:
            best_loss = float(val_loss)
        ckpt = dataclasses.replace(
            ckpt,
            state_dict=net.state_dict(),
            epoch=epoch + 1,
            history=history,
            best_state_dict=copy.deepcopy(net.state_dict()) if improved else ckpt.best_state_dict,
            best_epoch=epoch + 1 if improved else ckpt.best_epoch,
            optimizer=opt.state_dict(),
            rng=_rng_state(np_rng),
        )
        save_checkpoint(out, ckpt)
        if log is not None:
            fmt = {k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in record.items()}
            log(" ".join(f"{k}={v}" for k, v in fmt.items()))
    return ckpt
