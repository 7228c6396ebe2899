"""The obstacle segmenter: which pixels of the camera image show trees, bushes and rocks (not in the paper).

``graspe ceiling`` puts the planner's collision check, given the LiDAR's non-pliable returns alone, at
FPR 0.21 / FNR 0.07 on the test worlds (0.2 m margin): a quarter of the failing candidates meet an
obstacle no non-pliable return shows (a rock under the lowest beam, a trunk behind a curtain of
leaves). The same check with the image's tree, bush and rock pixels added where each column's run of
them meets the ground (:func:`graspe.fusion.ground_contact.contact_points`, no depth needed) reaches
0.11 / 0.07. The segmenter learns those pixels from the collection's ground-truth ``image_tags``:
a small encoder-decoder over the image at half its size (three stride-2 stages, dilated convolutions
at the bottom, skip connections back up), one logit a pixel. Its input is standardised per image and
channel, so a frame in low light is stretched before it is read.

Its masks are cleaned as the tagger's marks are: a pixel counts from :attr:`ObstacleSegmenter.threshold`,
and a run only when ``min_run`` pixels tall (a lone false pixel in grass would put an obstacle on the
ground in front of the robot). It trains in minutes on two cores (:func:`train_segmenter`); its
contact points feed the geometric prior's camera rows (:class:`~graspe.fusion.prior.GeometryPriorParams`
``camera``), and its weights travel inside the model's checkpoint.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from graspe.atomic import write_atomic
from graspe.errors import ParameterError
from graspe.fusion.errors import SegmenterError
from graspe.fusion.ground_contact import contact_points
from graspe.validation import require_positive, require_positive_int

if TYPE_CHECKING:
    from graspe.fusion.tagger import ReturnTagger
    from graspe.interfaces import CameraFrame, CameraIntrinsics, MountPose

__all__ = [
    "SEGMENTER_FORMAT",
    "ObstacleSegmenter",
    "SegmenterConfig",
    "SegmenterError",
    "SegmenterModule",
    "SegmenterNet",
    "load_segmenter",
    "long_runs",
    "save_segmenter",
    "train_segmenter",
]

SEGMENTER_FORMAT = "graspe-obstacle-segmenter-1"
"""Format of a saved segmenter (a change of the network or its input bumps it)."""


def _block(a: int, b: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(a, b, 3, stride, padding=dilation, dilation=dilation, bias=False),
                         nn.BatchNorm2d(b), nn.ReLU(inplace=True))


class SegmenterNet(nn.Module):
    """Encoder-decoder of ``width`` channels at full input size, doubling twice on the way down.

    ``forward`` takes ``(B, 3, h, w)`` standardised images (h, w multiples of 8) and gives ``(B, h, w)``
    logits of "tree, bush or rock".
    """

    def __init__(self, width: int = 8) -> None:
        super().__init__()
        w = int(width)
        self.width = w
        self.stem = _block(3, w)
        self.down1 = nn.Sequential(_block(w, 2 * w, 2), _block(2 * w, 2 * w))
        self.down2 = nn.Sequential(_block(2 * w, 4 * w, 2), _block(4 * w, 4 * w, dilation=2))
        self.down3 = nn.Sequential(_block(4 * w, 4 * w, 2), _block(4 * w, 4 * w, dilation=2))
        self.up2 = _block(8 * w, 4 * w)
        self.up1 = _block(6 * w, 2 * w)
        self.up0 = _block(3 * w, w)
        self.head = nn.Conv2d(w, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s0 = self.stem(x)
        s1 = self.down1(s0)
        s2 = self.down2(s1)
        s3 = self.down3(s2)
        u = self.up2(torch.cat([F.interpolate(s3, size=s2.shape[-2:], mode="nearest"), s2], 1))
        u = self.up1(torch.cat([F.interpolate(u, size=s1.shape[-2:], mode="nearest"), s1], 1))
        u = self.up0(torch.cat([F.interpolate(u, size=s0.shape[-2:], mode="nearest"), s0], 1))
        return self.head(u)[:, 0]


def prepare_images(images: np.ndarray, scale: int) -> torch.Tensor:
    """``(B, 3, H / scale, W / scale)`` float32 input of ``(B, H, W, 3)`` uint8 images: area-averaged,
    then standardised per image and channel."""
    import cv2

    a = np.asarray(images)
    if a.ndim == 3:
        a = a[None]
    if a.ndim != 4 or a.shape[-1] != 3 or a.dtype != np.uint8:
        raise ValueError(f"prepare_images: expected uint8 (B, H, W, 3) images (got {a.dtype} {a.shape})")
    h, w = a.shape[1] // scale, a.shape[2] // scale
    small = a if scale == 1 else np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) for im in a])
    x = torch.from_numpy(np.ascontiguousarray(small)).permute(0, 3, 1, 2).float()
    mean = x.mean(dim=(2, 3), keepdim=True)
    std = x.std(dim=(2, 3), keepdim=True)
    return (x - mean) / (std + 4.0)


def long_runs(mask: np.ndarray, min_run: int) -> np.ndarray:
    """``mask`` ``(..., h, w)`` with the vertical runs shorter than ``min_run`` pixels cleared at their
    foot: a pixel stays when it and the ``min_run - 1`` above it are set (so a long run keeps its foot,
    which is all :func:`~graspe.fusion.ground_contact.contact_points` reads)."""
    m = np.asarray(mask, dtype=bool)
    out = m.copy()
    for k in range(1, int(min_run)):
        out[..., k:, :] &= m[..., :-k, :]
        out[..., :k, :] = False
    return out


@dataclass(frozen=True)
class SegmenterConfig:
    """Training of :func:`train_segmenter`.

    Attributes:
        epochs: Passes over the train split's images (6).
        batch: Images per step (32).
        lr: Adam's learning rate, cosine-annealed to 0 (0.003).
        width: Channels of the network's first stage (8).
        scale: The image is read at 1 / scale of its size (2: 160 x 120 for the 320 x 240 camera).
        threshold: Probability from which a pixel counts (chosen on val; 0.5).
        min_run: Pixels a run must be tall to count (2).
        max_range_m: Contact points farther than this from the camera are dropped [m] (15).
        train_every: Every this many of the train split's images are used (2: consecutive observations
            of a world, half a second apart, show much the same scene).
        seed: Initial weights and batch order.
    """

    epochs: int = 6
    batch: int = 32
    lr: float = 0.003
    width: int = 8
    scale: int = 2
    threshold: float = 0.5
    min_run: int = 2
    max_range_m: float = 15.0
    train_every: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("epochs", "batch", "width", "scale", "min_run", "train_every"):
            require_positive_int("SegmenterConfig", name, getattr(self, name))
        require_positive("SegmenterConfig", "lr", self.lr)
        require_positive("SegmenterConfig", "max_range_m", self.max_range_m)
        if not 0.0 < self.threshold < 1.0:
            raise ParameterError("SegmenterConfig", "threshold", self.threshold,
                                 "expected a probability in (0, 1)")


class ObstacleSegmenter:
    """A trained :class:`SegmenterNet` and how its output is read.

    Args:
        net: The network (put in eval mode).
        scale, threshold, min_run, max_range_m: As in :class:`SegmenterConfig`.
        report: What training measured (plain JSON types).
    """

    def __init__(self, net: SegmenterNet, scale: int = 2, threshold: float = 0.5, min_run: int = 2,
                 max_range_m: float = 15.0, report: dict[str, Any] | None = None) -> None:
        if not 0.0 < float(threshold) < 1.0:
            raise ValueError(f"ObstacleSegmenter.threshold: expected a probability in (0, 1), "
                             f"got {threshold}")
        if int(scale) < 1 or int(min_run) < 1:
            raise ValueError(f"ObstacleSegmenter: expected scale, min_run >= 1 (got {scale}, {min_run})")
        self.net = net.eval()
        self.scale, self.min_run = int(scale), int(min_run)
        self.threshold = float(np.float32(threshold))
        self.max_range_m = float(max_range_m)
        self.report = report or {}
        self.runner: nn.Module | None = None  # what runs ``net`` when not ``net`` itself (an OrtEncoder)

    def settings(self) -> dict[str, Any]:
        """The reading's settings, as stored with the weights."""
        return {"width": self.net.width, "scale": self.scale, "threshold": self.threshold,
                "min_run": self.min_run, "max_range_m": self.max_range_m}

    def probabilities(self, images: np.ndarray) -> np.ndarray:
        """``(B, H / scale, W / scale)`` float32 probability of "tree, bush or rock" per pixel."""
        net = self.net if self.runner is None else self.runner
        with torch.inference_mode():
            return torch.sigmoid(net(prepare_images(images, self.scale))).numpy()

    def mask(self, probabilities: np.ndarray, threshold: float | None = None,
             min_run: int | None = None) -> np.ndarray:
        """The obstacle pixels of ``probabilities``: at the threshold, in runs of ``min_run`` or more."""
        p = self.threshold if threshold is None else float(threshold)
        return long_runs(np.asarray(probabilities) >= p, self.min_run if min_run is None else int(min_run))

    def contact(self, frame: CameraFrame) -> np.ndarray:
        """``(N, 2)`` footprint-frame ground points [m] where the frame's obstacles stand."""
        m = self.mask(self.probabilities(np.asarray(frame.image))[0])
        return contact_points(m, frame.intrinsics, frame.mount, self.max_range_m)

    def digest(self) -> str:
        """A short hash of the weights and settings (cache keys)."""
        h = hashlib.sha256(json.dumps(self.settings(), sort_keys=True).encode())
        for k, v in sorted(self.net.state_dict().items()):
            h.update(k.encode())
            h.update(np.ascontiguousarray(v.detach().cpu().numpy()).tobytes())
        return h.hexdigest()[:16]


class SegmenterModule(nn.Module):
    """An obstacle segmenter inside a model, so that a checkpoint carries the segmenter its model was
    trained with: the network, and its reading's settings as buffers. Not trained with the model (its
    weights do not take gradients): it is trained first (``graspe train-segmenter``) and copied in
    (:meth:`load_segmenter_`)."""

    def __init__(self, width: int = 8) -> None:
        super().__init__()
        self.net = SegmenterNet(width).requires_grad_(False)
        for name, value in (("scale", 2.0), ("threshold", 0.5), ("min_run", 2.0), ("max_range_m", 15.0)):
            self.register_buffer(name, torch.tensor(value))

    def train(self, mode: bool = True) -> SegmenterModule:
        """Stays in eval mode (its batch norms keep the statistics it was trained with)."""
        super().train(False)
        return self

    def load_segmenter_(self, segmenter: ObstacleSegmenter) -> None:
        """Copy ``segmenter``'s weights and settings in."""
        if segmenter.net.width != self.net.width:
            raise ValueError(f"SegmenterModule: width {self.net.width}, the segmenter's is "
                             f"{segmenter.net.width}")
        self.net.load_state_dict(segmenter.net.state_dict())
        with torch.no_grad():
            for name in ("scale", "threshold", "min_run", "max_range_m"):
                getattr(self, name).fill_(float(getattr(segmenter, name)))

    def segmenter(self) -> ObstacleSegmenter:
        """The segmenter this module holds (sharing its network)."""
        b = {name: float(getattr(self, name)) for name in ("scale", "threshold", "min_run", "max_range_m")}
        return ObstacleSegmenter(self.net, round(b["scale"]), b["threshold"], round(b["min_run"]),
                                 b["max_range_m"])


def save_segmenter(path: str | os.PathLike[str], segmenter: ObstacleSegmenter) -> Path:
    """Write ``segmenter`` to ``path`` (a torch file of plain tensors and JSON) atomically."""
    payload = {"format": SEGMENTER_FORMAT, "settings": json.dumps(segmenter.settings()),
               "report": json.dumps(segmenter.report, sort_keys=True),
               "state_dict": segmenter.net.state_dict()}
    return write_atomic(Path(path), lambda f: torch.save(payload, f))


def segmenter_from_state(settings: dict[str, Any], state: dict[str, torch.Tensor],
                         report: dict[str, Any] | None = None) -> ObstacleSegmenter:
    """The segmenter of stored settings and weights.

    Raises:
        KeyError, RuntimeError, TypeError, ValueError: If they do not fit together.
    """
    net = SegmenterNet(int(settings["width"]))
    net.load_state_dict(state)
    return ObstacleSegmenter(net, settings["scale"], settings["threshold"], settings["min_run"],
                             settings["max_range_m"], report)


def load_segmenter(path: str | os.PathLike[str]) -> ObstacleSegmenter:
    """Read a segmenter written by :func:`save_segmenter` (``torch.load(weights_only=True)``).

    Raises:
        SegmenterError: If the file is missing, unreadable, of another format, or malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise SegmenterError(path, "no such file")
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise SegmenterError(path, f"not a readable torch file ({type(exc).__name__}: {exc})") from exc
    fmt = d.get("format") if isinstance(d, dict) else None
    if fmt != SEGMENTER_FORMAT:
        raise SegmenterError(path, f"format {fmt!r}, this code reads {SEGMENTER_FORMAT!r}; retrain it "
                                   "(graspe train-segmenter)")
    try:
        return segmenter_from_state(json.loads(d["settings"]), d["state_dict"], json.loads(d["report"]))
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        raise SegmenterError(path, f"malformed ({exc})") from exc


# -- training -------------------------------------------------------------------------------------
def _targets(tags: np.ndarray, names: tuple[str, ...], pliable: tuple[int, ...],
             scale: int) -> tuple[np.ndarray, np.ndarray]:
    """``(target, usable)`` at 1 / scale: the pixel at the centre of each block, 1 for a tree, bush or
    rock, 0 for ground, sky and pliable vegetation; the robot's own pixels are not usable."""
    from graspe.fusion.tagger import tagger_targets

    t = np.asarray(tags)[..., scale // 2 :: scale, scale // 2 :: scale]
    sky = t < 0
    target, usable = tagger_targets(np.where(sky, 0, t), names, pliable)
    return target & ~sky, usable | sky


@dataclass
class _Split:
    images: np.ndarray  # (M, H, W, 3) uint8
    target: np.ndarray  # (M, h, w) bool
    usable: np.ndarray  # (M, h, w) bool
    condition: np.ndarray  # (M,) index into graspe.fusion.dataset.CONDITIONS


def _load_split(data_dir: Path, split: str, scale: int, progress: bool, every: int = 1) -> _Split:
    from tqdm import tqdm

    from graspe.fusion.dataset import LidarTagNames, iter_shards, read_manifest

    shards = read_manifest(data_dir).shards
    total = sum(int(s.splits.get(split, {}).get("observations", 0)) for s in shards)
    images, targets, usable, condition = [], [], [], []
    with tqdm(total=total, desc=f"images {split}", unit="obs", disable=not progress, file=sys.stderr) as bar:
        for part in iter_shards(data_dir, (split,)):
            names = LidarTagNames.from_meta(part.meta)
            if part.image_tags is None or names is None:
                raise SegmenterError(part.sources[0] if part.sources else data_dir,
                                     "the segmenter learns from the ground-truth image_tags (collected by "
                                     "this version of graspe collect)")
            keep = np.flatnonzero(part.has_image)[::every]
            t, u = _targets(part.image_tags[keep], names.names, names.pliable, scale)
            images.append(part.image[keep])
            targets.append(t)
            usable.append(u)
            condition.append(part.condition[keep])
            bar.update(len(part))
    if not images:
        empty = np.zeros((0, 1, 1), bool)
        return _Split(np.zeros((0, 1, 1, 3), np.uint8), empty, empty, np.zeros(0, np.int8))
    return _Split(np.concatenate(images), np.concatenate(targets), np.concatenate(usable),
                  np.concatenate(condition))


def _batches(n: int, batch: int) -> Iterator[slice]:
    for s in range(0, n, batch):
        yield slice(s, min(n, s + batch))


def _pixel_rates(predicted: np.ndarray, target: np.ndarray) -> dict[str, Any]:
    tp = int((predicted & target).sum())
    fp = int((predicted & ~target).sum())
    fn = int((~predicted & target).sum())
    return {"pixels": int(target.size), "obstacle_fraction": float(target.mean()) if target.size else None,
            "precision": tp / (tp + fp) if tp + fp else None, "recall": tp / (tp + fn) if tp + fn else None,
            "iou": tp / (tp + fp + fn) if tp + fp + fn else None}


def train_segmenter(data_dir: str | os.PathLike[str], config: SegmenterConfig | None = None,
                    tagger: ReturnTagger | None = None, progress: bool = True,
                    threads: int | None = None) -> ObstacleSegmenter:
    """Train a segmenter on the ``train`` split's images; its report scores the ``val`` and ``test``
    images per pixel (precision, recall, IoU; also ``by_condition``: clear, low light, occlusion, grass)
    and, with ``tagger``, the planner's collision check given
    the tagger's non-pliable returns alone, with the segmenter's contact points, and with the contact
    points of a perfect segmentation (on val also for other thresholds and run lengths).

    Raises:
        SegmenterError: If a shard has no ``image_tags`` or the train split has no image.
    """
    from tqdm import tqdm

    from graspe.fusion.dataset import CONDITIONS

    cfg = config or SegmenterConfig()
    data_dir = Path(data_dir)
    if threads is not None:
        torch.set_num_threads(int(threads))
    train = _load_split(data_dir, "train", cfg.scale, progress, cfg.train_every)
    if not len(train.images):
        raise SegmenterError(data_dir, "no image in the train split")
    gen = torch.Generator().manual_seed(cfg.seed)
    with torch.random.fork_rng(devices=[]):  # seeded initial weights; the caller's global RNG untouched
        torch.manual_seed(cfg.seed)
        net = SegmenterNet(cfg.width)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    pos = float(train.target[train.usable].mean())
    n = len(train.images)
    steps = -(-n // cfg.batch)
    history = []
    for epoch in range(cfg.epochs):
        net.train()
        order = torch.randperm(n, generator=gen).numpy()
        total = 0.0
        for s in tqdm(range(steps), desc=f"segmenter epoch {epoch + 1}/{cfg.epochs}", disable=not progress,
                      file=sys.stderr, leave=False):
            lr = cfg.lr * 0.5 * (1.0 + math.cos(math.pi * (epoch * steps + s) / (cfg.epochs * steps)))
            for g in opt.param_groups:
                g["lr"] = lr
            idx = np.sort(order[s * cfg.batch : (s + 1) * cfg.batch])
            x = prepare_images(train.images[idx], cfg.scale)
            y = torch.from_numpy(train.target[idx]).float()
            w = torch.from_numpy(train.usable[idx]).float()
            opt.zero_grad(set_to_none=True)
            loss = (F.binary_cross_entropy_with_logits(net(x), y, reduction="none") * w).sum() / w.sum()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        history.append({"epoch": epoch + 1, "train_loss": total / n})
    seg = ObstacleSegmenter(net, cfg.scale, cfg.threshold, cfg.min_run, cfg.max_range_m)
    report: dict[str, Any] = {"config": dataclasses.asdict(cfg), "train_images": n,
                              "train_obstacle_fraction": pos, "history": history}
    del train
    for split in ("val", "test"):
        data = _load_split(data_dir, split, cfg.scale, progress)
        if not len(data.images):
            continue
        prob = np.concatenate([seg.probabilities(data.images[b]) for b in _batches(len(data.images), 64)])
        marked = prob >= seg.threshold
        entry: dict[str, Any] = {"pixels": _pixel_rates(marked[data.usable], data.target[data.usable])}
        entry["by_condition"] = {
            name: _pixel_rates(marked[m][data.usable[m]], data.target[m][data.usable[m]])
            for i, name in enumerate(CONDITIONS) if (m := data.condition == i).any()
        }
        if tagger is not None:
            entry["check"] = _check_report(data_dir, split, seg, prob, tagger, settings=split == "val")
        report[split] = entry
    seg.report = report
    return seg


def _check_report(data_dir: Path, split: str, seg: ObstacleSegmenter, prob: np.ndarray,
                  tagger: ReturnTagger, settings: bool) -> dict[str, Any]:
    """Rates of the collision check (planner's margin and 0.2 m) with the tagger's returns alone, with
    the segmenter's contact points and with a perfect segmentation's, per observation of ``split``."""
    from dataclasses import replace

    from graspe.fusion.dataset import LidarTagNames, iter_shards, observation_from_record
    from graspe.fusion.evaluate import collision_check_scores, evaluate_predictions
    from graspe.params import PlannerParams
    from graspe.planner.config import DWAConfig
    from graspe.planner.geometry import predict_trajectory

    base = DWAConfig()
    margins = {"planner": base, "0.2": replace(base, safety_margin_m=0.2)}
    readings: dict[str, Any] = {"tagger": None, "tagger+segmenter": (None, None),
                                "tagger+perfect_segmentation": "perfect"}
    if settings:
        for p in (0.3, 0.5, 0.7, 0.9):
            for r in (1, 2, 4):
                readings[f"tagger+segmenter threshold {p:g}, min_run {r}"] = (p, r)
    scores: dict[tuple[str, str], list[np.ndarray]] = {(m, k): [] for m in margins for k in readings}
    labels, conditions = [], []
    i = 0
    for part in iter_shards(data_dir, (split,)):
        names = LidarTagNames.from_meta(part.meta)
        assert part.image_tags is not None and names is not None
        for row in range(len(part)):
            if not part.has_image[row]:
                continue
            obs = observation_from_record(part, row)
            assert obs.camera is not None
            p_map = prob[i]
            perfect, _ = _targets(part.image_tags[row], names.names, names.pliable, 1)
            i += 1
            cand = part.candidates[row].astype(np.float64)
            t = part.labels.shape[2]
            traj = predict_trajectory(cand, np.arange(1, t + 1) * float(part.meta.step_dt_s))
            lidar = np.zeros((0, 2))
            if obs.lidar is not None:
                xy, _, tagged = tagger.tag_scan(obs.lidar, base)
                lidar = xy[tagged]
            k, mount = obs.camera.intrinsics, obs.camera.mount
            for name, how in readings.items():
                if how is None:
                    cam = np.zeros((0, 2))
                elif how == "perfect":
                    cam = contact_points(perfect, k, mount, seg.max_range_m)
                else:
                    cam = _contact(seg, p_map, k, mount, how[0], how[1])
                pts = np.concatenate([lidar, cam])
                for m, cfg in margins.items():
                    scores[(m, name)].append(collision_check_scores(traj, pts, cfg, cand[:, 0], t))
            labels.append(part.labels[row])
            conditions.append(int(part.condition[row]))
    e_th = PlannerParams().e_th
    keys = ("fpr", "fnr", "samples", "auc", "auc_within_observation", "by_condition")
    out: dict[str, Any] = {}
    for (m, name), s in scores.items():
        rates = evaluate_predictions(np.stack(s), np.stack(labels), np.array(conditions), e_th)
        out.setdefault(f"margin {m}", {})[name] = {k: rates.get(k) for k in keys}
    return out


def _contact(seg: ObstacleSegmenter, prob: np.ndarray, k: CameraIntrinsics, mount: MountPose,
             threshold: float | None, min_run: int | None) -> np.ndarray:
    return contact_points(seg.mask(prob, threshold, min_run), k, mount, seg.max_range_m)
