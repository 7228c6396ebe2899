"""False positive and false negative rates of traversability predictions (Section V-C).

A candidate is *non-traversable* when any of its T labels is 0 and *traversable* when all are 1.
It is *predicted traversable* when ``min_t E_hat_t >= e_th`` (the planner's test, Algorithm 1).
FPR = non-traversable candidates predicted traversable / all non-traversable candidates; FNR =
traversable candidates predicted non-traversable / all traversable candidates. A rate whose
denominator is empty is reported as ``None``.

Two threshold-free scores come with them (not in the paper): ``auc``, the ROC area over all
candidates, and ``auc_within_observation``, the same area over pairs of candidates *of one
observation* only. The first rewards a model that tells easy scenes from hard ones; the second asks
what a planner needs, which of the candidates in front of it are safe. A model that has learnt only
that slower candidates fail less often scores as well as the ``slower_is_safer`` reference that
:func:`evaluate_checkpoint` reports beside it (score ``-v``). :func:`lidar_reference` scores the
planner's own LiDAR collision check on the same candidates: what a learned model has to beat;
with ``pliable_returns=False`` it gets the ground truth's non-pliable returns only, which bounds what
any reading of the scan alone could reach.

``operating_points`` reads the same curve at the target rates (not in the paper): the FPR where the
threshold is set for an FNR of 0.15, and the FNR where it is set for an FPR of 0.10, with those
thresholds. Two models whose rates at e_th differ may lie on one curve; these
figures tell a model that moves along it from one that moves it.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from graspe.fusion.dataset import CONDITIONS
from graspe.params import PlannerParams

if TYPE_CHECKING:
    from graspe.interfaces import LidarScan, Observation
    from graspe.planner.config import DWAConfig

__all__ = [
    "Rates",
    "calibration_observations",
    "collision_check_scores",
    "evaluate_checkpoint",
    "evaluate_predictions",
    "lidar_reference",
    "operating_points",
    "roc_auc",
    "scan_without",
    "traversability_rates",
    "within_observation_auc",
]


@dataclass(frozen=True)
class Rates:
    """Confusion counts and rates of one set of candidates.

    Attributes:
        samples: Candidates scored.
        positives: Traversable candidates (all labels 1).
        negatives: Non-traversable candidates.
        false_positives: Non-traversable candidates predicted traversable.
        false_negatives: Traversable candidates predicted non-traversable.
    """

    samples: int
    positives: int
    negatives: int
    false_positives: int
    false_negatives: int

    @property
    def fpr(self) -> float | None:
        """False positive rate, or ``None`` without negatives."""
        return self.false_positives / self.negatives if self.negatives else None

    @property
    def fnr(self) -> float | None:
        """False negative rate, or ``None`` without positives."""
        return self.false_negatives / self.positives if self.positives else None

    def to_dict(self) -> dict[str, Any]:
        """``fpr``, ``fnr``, ``samples`` and the counts."""
        return {
            "fpr": self.fpr,
            "fnr": self.fnr,
            "samples": self.samples,
            "positives": self.positives,
            "negatives": self.negatives,
            "false_positives": self.false_positives,
            "false_negatives": self.false_negatives,
        }


def _candidate_scores(e_hat: np.ndarray, labels: np.ndarray, caller: str) -> tuple[np.ndarray, np.ndarray]:
    """Each candidate's score ``min_t E_hat_t`` and whether it is traversable (every label 1), both
    ``(N,)``, from ``e_hat`` and ``labels`` of one shape ``(..., T)``; a ``ValueError`` naming
    ``caller`` otherwise."""
    e = np.asarray(e_hat, np.float64)
    y = np.asarray(labels)
    if e.shape != y.shape or e.ndim < 1:
        raise ValueError(f"{caller}: expected e_hat and labels of one shape (..., T) "
                         f"(got {e.shape} and {y.shape})")
    return e.reshape(-1, e.shape[-1]).min(axis=1), np.asarray((y.reshape(-1, y.shape[-1]) >= 0.5).all(axis=1))


def traversability_rates(e_hat: np.ndarray, labels: np.ndarray, e_th: float = PlannerParams().e_th) -> Rates:
    """Rates of predictions ``e_hat`` against ``labels``, both ``(..., T)``."""
    score, positive = _candidate_scores(e_hat, labels, "traversability_rates")
    predicted = score >= e_th
    return Rates(
        int(positive.size),
        int(positive.sum()),
        int((~positive).sum()),
        int((predicted & ~positive).sum()),
        int((~predicted & positive).sum()),
    )


def roc_auc(e_hat: np.ndarray, labels: np.ndarray) -> float | None:
    """Area under the ROC curve of ``min_t E_hat_t`` as a traversability score (threshold free).

    The probability that a traversable candidate scores higher than a non-traversable one (ties
    count half); ``None`` when either class is absent. Not in the paper: it tells whether a model
    ranks candidates well even when its probabilities sit on one side of e_th.
    """
    score, positive = _candidate_scores(e_hat, labels, "roc_auc")
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    order = np.argsort(score, kind="mergesort")
    ranks = np.empty(score.size)
    ranks[order] = np.arange(1, score.size + 1)
    sorted_scores = score[order]  # average ranks over ties
    _, start, counts = np.unique(sorted_scores, return_index=True, return_counts=True)
    for s0, c in zip(start[counts > 1], counts[counts > 1], strict=True):
        ranks[order[s0 : s0 + c]] = s0 + (c + 1) / 2.0
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


TARGET_FNR, TARGET_FPR = 0.15, 0.10
"""The rates :func:`operating_points` reads the ROC curve at (the test-set targets: FNR <= 0.15 and
FPR <= 0.10)."""


def operating_points(e_hat: np.ndarray, labels: np.ndarray, fnr: float = TARGET_FNR,
                     fpr: float = TARGET_FPR) -> dict[str, Any]:
    """The ROC curve of ``min_t E_hat_t`` at a chosen FNR and at a chosen FPR.

    ``e_th_at_fnr`` is the highest threshold whose FNR (traversable candidates scoring below it) is at
    most ``fnr``, and ``fpr_at_fnr`` the FPR there (non-traversable candidates scoring at or above
    it); ``e_th_at_fpr`` is the lowest threshold whose FPR is at most ``fpr``, and ``fnr_at_fpr`` the
    FNR there. The values are ``None`` when a class is absent.

    Args:
        e_hat, labels: Predictions and labels of one shape ``(..., T)``.
        fnr, fpr: The rates to read the curve at, in [0, 1].
    """
    for name, v in (("fnr", fnr), ("fpr", fpr)):
        if not (isinstance(v, int | float) and 0.0 <= v <= 1.0):
            raise ValueError(f"operating_points: expected {name} in [0, 1] (got {v!r})")
    score, positive = _candidate_scores(e_hat, labels, "operating_points")
    pos, neg = np.sort(score[positive]), np.sort(score[~positive])[::-1]
    out: dict[str, Any] = {"fnr": float(fnr), "e_th_at_fnr": None, "fpr_at_fnr": None,
                           "fpr": float(fpr), "e_th_at_fpr": None, "fnr_at_fpr": None}
    if pos.size == 0 or neg.size == 0:
        return out
    k = int(np.floor(fnr * pos.size + 1e-9))  # at most k traversable candidates below the threshold
    # (above every traversable score when all may be missed: a finite threshold keeps the JSON valid)
    th = float(np.nextafter(pos[-1], math.inf)) if k >= pos.size else float(pos[k])
    out["e_th_at_fnr"] = th
    out["fpr_at_fnr"] = float((neg >= th).mean())
    m = int(np.floor(fpr * neg.size + 1e-9))  # at most m non-traversable candidates at or above it
    th = float(neg[-1]) if m >= neg.size else float(np.nextafter(neg[m], math.inf))
    out["e_th_at_fpr"] = th
    out["fnr_at_fpr"] = float((pos < th).mean())
    return out


def within_observation_auc(e_hat: np.ndarray, labels: np.ndarray) -> float | None:
    """ROC area of ``min_t E_hat_t`` over the pairs of candidates of one observation.

    The probability that, of a traversable and a non-traversable candidate of the *same* observation,
    the traversable one scores higher (ties count half), pooled over all such pairs; ``None`` when no
    observation has candidates of both classes.

    Args:
        e_hat: ``(M, K, T)`` predictions of ``M`` observations with ``K`` candidates each.
        labels: ``(M, K, T)`` labels.
    """
    e = np.asarray(e_hat, np.float64)
    y = np.asarray(labels)
    if e.shape != y.shape or e.ndim != 3:
        raise ValueError(
            f"within_observation_auc: expected e_hat and labels of one shape (M, K, T) "
            f"(got {e.shape} and {y.shape})"
        )
    score = e.min(axis=2)
    positive = np.asarray((y >= 0.5).all(axis=2))
    pairs = positive[:, :, None] & ~positive[:, None, :]  # (M, K, K): traversable i, non-traversable j
    n = int(pairs.sum())
    if n == 0:
        return None
    diff = (score[:, :, None] - score[:, None, :])[pairs]
    return float(((diff > 0).sum() + 0.5 * (diff == 0).sum()) / n)


def _scores(e_hat: np.ndarray, labels: np.ndarray, e_th: float) -> dict[str, Any]:
    return {
        **traversability_rates(e_hat, labels, e_th).to_dict(),
        "auc": roc_auc(e_hat, labels),
        "auc_within_observation": within_observation_auc(e_hat, labels) if e_hat.ndim == 3 else None,
        "operating_points": operating_points(e_hat, labels),
    }


def evaluate_predictions(
    e_hat: np.ndarray, labels: np.ndarray, condition: np.ndarray, e_th: float = PlannerParams().e_th
) -> dict[str, Any]:
    """Overall and per-condition rates.

    Args:
        e_hat: ``(M, K, T)`` predictions.
        labels: ``(M, K, T)`` labels.
        condition: ``(M,)`` condition codes (:data:`~graspe.fusion.dataset.CONDITIONS`).
        e_th: Success probability threshold.

    Returns:
        ``{"fpr", "fnr", "samples", ..., "auc", "auc_within_observation", "by_condition": {name:
        {...}}}`` (every condition listed, with zero samples where absent).
    """
    e, y = np.asarray(e_hat), np.asarray(labels)
    out = _scores(e, y, e_th)
    cond = np.asarray(condition)
    out["by_condition"] = {
        name: _scores(e[cond == i], y[cond == i], e_th) for i, name in enumerate(CONDITIONS)
    }
    out["e_th"] = float(e_th)
    return out


def evaluate_checkpoint(
    checkpoint: str | os.PathLike[str],
    data_dir: str | os.PathLike[str],
    split: str = "test",
    e_th: float = PlannerParams().e_th,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    best: bool = True,
    precision: str = "float32",
) -> dict[str, Any]:
    """FPR and FNR of a checkpoint's model on one split of a data set (overall and by condition).

    The rows go through the checkpoint's own preprocessing (profile sizes, reliability settings);
    the model is the best validation epoch's unless ``best`` is False. Beside the model's scores,
    ``slower_is_safer`` holds the two ROC areas of the score ``-v`` on the same candidates. With
    ``precision="bfloat16"`` the predictor's inference copy, its encoders in bfloat16, scores the
    rows (:class:`~graspe.fusion.model.GraspePredictor`); ``float32`` scores them with the model as
    trained. ``precision="int8"`` scores them with the inference copy's ImgNet convolutions in
    int8, calibrated on observations of the ``val`` split
    (:func:`calibration_observations`).

    Raises:
        DatasetError: If the split is empty.
        CheckpointError: If the checkpoint does not fit this code.
    """
    from graspe.fusion.checkpoint import load_checkpoint
    from graspe.fusion.errors import DatasetError
    from graspe.fusion.train import predict_split, prepare_prior, prepare_split

    ckpt = load_checkpoint(checkpoint)
    calibration = calibration_observations(data_dir) if precision == "int8" else None
    predictor = ckpt.predictor(best, precision, calibration=calibration)
    data = prepare_split(data_dir, split, predictor.preprocessor, cache_dir, progress)
    if data is None:
        raise DatasetError(data_dir, "split", f"no observations in the {split} split")
    if ckpt.prior.enabled:
        data.prior = prepare_prior(data_dir, split, cache_dir, progress, ckpt.prior, predictor.tagger,
                                   predictor.segmenter)
    net = predictor.net if precision == "float32" else predictor.inference_net
    e_hat = predict_split(net, predictor.rasteriser, data)
    out = evaluate_predictions(e_hat, data.labels, data.condition, e_th)
    # the reference a model must beat to be using the scene at all: slower candidates fail less often
    slower = np.repeat(-data.candidates[:, :, :1].astype(np.float64), data.labels.shape[2], axis=2)
    out["slower_is_safer"] = {
        "auc": roc_auc(slower, data.labels),
        "auc_within_observation": within_observation_auc(slower, data.labels),
    }
    out.update(
        checkpoint=str(checkpoint),
        profile=ckpt.profile,
        variant=ckpt.variant,
        split=split,
        epoch=ckpt.best_epoch if best else ckpt.epoch,
        mse=float(np.mean((e_hat - data.labels) ** 2)),
        precision=precision,
    )
    return out


def calibration_observations(
    data_dir: str | os.PathLike[str], n: int = 64, seed: int = 0, split: str = "val"
) -> list[Observation]:
    """Up to ``n`` observations of ``split`` with camera and scan (of ``2 n`` rows drawn with
    ``seed`` over the split), to calibrate an int8 predictor on
    (:class:`~graspe.fusion.model.GraspePredictor`).

    Raises:
        DatasetError: If the split has no observation with both modalities.
    """
    from graspe.fusion.dataset import iter_shards, observation_from_record, read_manifest
    from graspe.fusion.errors import DatasetError

    total = sum(int(s.splits.get(split, {}).get("observations", 0)) for s in read_manifest(data_dir).shards)
    wanted = set(np.random.default_rng(seed).choice(total, size=min(2 * n, total), replace=False).tolist())
    out: list[Observation] = []
    row = 0
    for shard in iter_shards(data_dir, split):  # one shard in memory at a time
        for i in range(len(shard)):
            if row in wanted and shard.has_image[i] and shard.has_lidar[i]:
                out.append(observation_from_record(shard, i))
            row += 1
        if len(out) >= n:  # the later shards are not read
            break
    out = out[:n]
    if not out:
        raise DatasetError(data_dir, "split", f"no observation with camera and scan in the {split} split")
    return out


def collision_check_scores(trajectories: np.ndarray, points: np.ndarray, config: DWAConfig,
                           v: np.ndarray, t: int) -> np.ndarray:
    """``(K, T)`` scores of the planner's collision check as a model: 1 for a collision-free horizon,
    half the free fraction of it otherwise, less ``1e-3 v`` (the slower of two equal candidates first),
    the same at every step (see :func:`lidar_reference`).

    Args:
        trajectories: ``(K, S, 3)`` poses of the candidates
            (:func:`~graspe.planner.geometry.predict_trajectory`).
        points: ``(N, 2)`` obstacle points in the footprint frame [m].
        config: The check's footprint and grid.
        v: ``(K,)`` the candidates' forward speeds [m/s].
        t: T, label steps.
    """
    from graspe.planner.geometry import collision_index

    first = collision_index(trajectories, points, config)
    score = np.where(first >= t, 1.0, 0.5 * (np.minimum(first, t) / t)) - 1e-3 * v
    return np.repeat(score[:, None], t, axis=1)


def scan_without(scan: LidarScan, drop: np.ndarray) -> LidarScan:
    """``scan`` with the returns where ``drop`` ``(R, C)`` is set removed (NaN: no return)."""
    kept = np.where(drop, np.float32(np.nan), scan.ranges_m).astype(np.float32)
    return dataclasses.replace(scan, ranges_m=kept)


def lidar_reference(
    data_dir: str | os.PathLike[str],
    split: str = "test",
    e_th: float = PlannerParams().e_th,
    step_dt_s: float | None = None,
    pliable_returns: bool = True,
) -> dict[str, Any]:
    """Rates and ROC areas of the planner's LiDAR collision check on one split, as a reference model.

    Each candidate's labelled horizon (T steps of ``step_dt_s``) is checked against the obstacle
    returns of its observation's scan with the LiDAR-only DWA's rules (:func:`~graspe.planner.geometry.
    obstacle_points`, :func:`~graspe.planner.geometry.collision_index`: every return between the ground
    and the robot's top is an obstacle, pliable or not). Its score is 1 for a collision-free horizon
    and half the free fraction of the horizon otherwise, less ``1e-3 v`` (the slower of two equal
    candidates first), the same at every step; so at ``e_th`` it predicts traversable exactly the
    collision-free candidates. A row without a scan sees nothing in the way.

    With ``pliable_returns=False`` the check is given the returns of the non-pliable classes only,
    taken from the shards' ground-truth ``lidar_tags``: what the check would do with a perfect
    classification of the points into pliable vegetation and obstacles. What it still misses is what
    the scan does not show (obstacles hidden behind vegetation, or below the lowest beam).

    Returns:
        The fields of :func:`evaluate_predictions`, plus ``split`` and ``pliable_returns``.

    Raises:
        DatasetError: If the split is empty, or (``pliable_returns=False``) a shard has no
            ``lidar_tags``.
    """
    from graspe.fusion.dataset import LidarTagNames, iter_shards, observation_from_record
    from graspe.fusion.errors import DatasetError
    from graspe.params import GraphParams
    from graspe.planner.config import DWAConfig
    from graspe.planner.geometry import obstacle_points, predict_trajectory

    config = DWAConfig()
    dt = GraphParams().step_dt_s if step_dt_s is None else float(step_dt_s)
    scores, labels, conditions = [], [], []
    for part in iter_shards(data_dir, (split,)):
        t = part.labels.shape[2]
        times = np.arange(1, t + 1) * dt
        pliable = None
        if not pliable_returns:
            names = LidarTagNames.from_meta(part.meta)
            if part.lidar_tags is None or names is None:
                raise DatasetError(part.sources[0] if part.sources else data_dir, "lidar_tags",
                                   "the check without pliable returns needs the ground-truth lidar_tags "
                                   "(collected by this version of graspe collect)")
            pliable = np.isin(part.lidar_tags, names.pliable)
        for row in range(len(part)):
            obs = observation_from_record(part, row)
            if pliable is not None and obs.lidar is not None:
                obs = dataclasses.replace(obs, lidar=scan_without(obs.lidar, pliable[row]))
            cand = part.candidates[row].astype(np.float64)
            points = obstacle_points(obs.lidar, config)
            trajectories = predict_trajectory(cand, times)
            scores.append(collision_check_scores(trajectories, points, config, cand[:, 0], t))
            labels.append(part.labels[row])
            conditions.append(part.condition[row])
    if not scores:
        raise DatasetError(data_dir, "split", f"no observations in the {split} split")
    out = evaluate_predictions(np.stack(scores), np.stack(labels), np.asarray(conditions), e_th)
    out["split"] = split
    out["pliable_returns"] = bool(pliable_returns)
    return out
