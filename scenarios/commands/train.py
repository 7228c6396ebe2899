"""``graspe train``: train the prediction model (or an ablation) on a collected data set."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any


def _levels(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected thresholds, comma-separated: 0.5,0.98 (got {text!r})"
        ) from exc
    if not all(0.0 < v < 1.0 for v in values) or len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"expected distinct thresholds in (0, 1) (got {text!r})")
    return values


def _cmd_train(args: argparse.Namespace) -> int:
    import torch

    from graspe.fusion.train import TrainConfig, train

    torch.set_num_threads(args.threads)
    config = TrainConfig(
        profile=args.profile,
        variant=args.variant,
        epochs=args.epochs,
        seed=args.seed,
        batch_observations=args.batch,
        trajectory_view=args.trajectory_view,
        balanced=args.balanced,
        optimizer=args.optimizer,
        lr_schedule=args.lr_schedule,
        rank_weight=args.rank_weight,
        rank_scale=args.rank_scale,
        geometry_prior=args.geometry_prior
        or args.geometry_prior_wide is not None
        or args.prior_tagger is not None,
        geometry_prior_wide_m=args.geometry_prior_wide,
        prior_tagger=args.prior_tagger,
        prior_segmenter=args.prior_segmenter,
        prior_tagged_levels=args.prior_tagged_levels,
        prior_reliabilities=args.prior_reliabilities,
        prior_near_body_m=args.prior_near_body,
        prior_memory_s=args.prior_memory,
        prior_memory_margin_m=args.prior_memory_margin,
    )
    t0 = time.perf_counter()
    ckpt = train(
        args.data,
        args.out,
        config,
        resume=args.resume,
        progress=not args.quiet,
        cache_dir="" if args.no_cache else args.cache_dir,
        log=None if args.json else (lambda line: print(line, file=sys.stderr)),
    )
    seconds = time.perf_counter() - t0
    epochs = [h["seconds"] for h in ckpt.history]
    result = {
        "checkpoint": args.out,
        "profile": ckpt.profile,
        "variant": ckpt.variant,
        "epochs": ckpt.epoch,
        "best_epoch": ckpt.best_epoch,
        "trajectory_view": ckpt.trajectory.view,
        "balanced": bool(ckpt.config.get("balanced", False)),
        "optimizer": ckpt.config.get("optimizer", "adam"),
        "lr_schedule": ckpt.config.get("lr_schedule", "constant"),
        "threads": args.threads,
        "seconds": round(seconds, 1),
        "seconds_per_epoch": round(sum(epochs) / len(epochs), 1) if epochs else None,
        "last": ckpt.history[-1] if ckpt.history else None,
        "train_samples": ckpt.config.get("data", {}).get("splits", {}).get("train", {}).get("samples"),
    }
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``train``, ``train-tagger``, ``train-segmenter`` and ``export-model``."""
    register_export(sub)
    _register_train(sub)
    _register_train_tagger(sub)
    _register_train_segmenter(sub)


def _cmd_train_segmenter(args: argparse.Namespace) -> int:
    from graspe.fusion.segmenter import SegmenterConfig, save_segmenter, train_segmenter
    from graspe.fusion.tagger import load_tagger

    config = SegmenterConfig(epochs=args.epochs, width=args.width, threshold=args.threshold,
                             min_run=args.min_run, train_every=args.train_every, seed=args.seed)
    tagger = None if args.tagger is None else load_tagger(args.tagger)
    t0 = time.perf_counter()
    segmenter = train_segmenter(args.data, config, tagger, progress=not args.quiet, threads=args.threads)
    return _print_trained(args, save_segmenter(args.out, segmenter), t0, segmenter.report)


def _print_trained(args: argparse.Namespace, out: Path, t0: float, report: dict[str, Any]) -> int:
    """Print what a perception model's training wrote and measured (``--json``: one line)."""
    result = {"out": str(out), "seconds": round(time.perf_counter() - t0, 1), **report}
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """``--seed``, ``--threads``, ``--json``, ``--quiet`` of the perception models' trainings."""
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--json", action="store_true", help="compact JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _register_train_segmenter(sub: Any) -> None:
    """Add ``train-segmenter``."""
    p = sub.add_parser(
        "train-segmenter",
        help="train the obstacle segmenter (which image pixels are trees, bushes, rocks) on a data set's "
        "ground-truth image_tags, for the geometric prior's camera rows (not in the paper)",
    )
    p.add_argument("--data", required=True, help="data set directory (graspe collect, with image_tags)")
    p.add_argument("--out", required=True, help="segmenter file to write (.pt)")
    p.add_argument("--tagger", default=None,
                   help="a return tagger (graspe train-tagger): the report then scores the collision check "
                   "with its returns, with and without the segmenter's ground contacts")
    p.add_argument("--epochs", type=int, default=6, help="passes over the train images (default 6)")
    p.add_argument("--width", type=int, default=8, help="channels of the first stage (default 8)")
    p.add_argument("--threshold", type=float, default=0.5,
                   help="probability from which a pixel counts as an obstacle (default 0.5)")
    p.add_argument("--min-run", type=int, default=2,
                   help="pixels a column's run of obstacle pixels must be tall to count (default 2)")
    p.add_argument("--train-every", type=int, default=2,
                   help="use every N-th train image (default 2: neighbouring observations look alike)")
    _add_run_options(p)
    p.set_defaults(func=_cmd_train_segmenter)


def _cmd_train_tagger(args: argparse.Namespace) -> int:
    from graspe.fusion.tagger import TaggerConfig, save_tagger, train_tagger

    config = TaggerConfig(epochs=args.epochs, returns_per_scan=args.returns_per_scan, seed=args.seed,
                          threshold=args.threshold, min_neighbours=args.min_neighbours,
                          metric=not args.ring_features_only,
                          layer=not (args.ring_features_only or args.without_layer_features),
                          behind_weight=args.behind_weight)
    t0 = time.perf_counter()
    tagger = train_tagger(args.data, config, progress=not args.quiet, threads=args.threads)
    return _print_trained(args, save_tagger(args.out, tagger), t0, tagger.report)


def _register_train_tagger(sub: Any) -> None:
    """Add ``train-tagger``."""
    p = sub.add_parser(
        "train-tagger",
        help="train the return tagger (which LiDAR returns are trees, bushes, rocks) on a data set's "
        "ground-truth lidar_tags, for the geometric prior's tagged rows (not in the paper)",
    )
    p.add_argument("--data", required=True, help="data set directory (graspe collect, with lidar_tags)")
    p.add_argument("--out", required=True, help="tagger file to write (.npz)")
    p.add_argument("--epochs", type=int, default=8, help="passes over the sampled returns (default 8)")
    p.add_argument("--returns-per-scan", type=int, default=512,
                   help="obstacle returns drawn from each training scan (default 512)")
    p.add_argument("--threshold", type=float, default=0.9,
                   help="probability from which a return counts as non-pliable (default 0.9)")
    p.add_argument("--min-neighbours", type=int, default=2,
                   help="marked returns within 2 columns on its ring a return needs to count (default 2)")
    p.add_argument("--ring-features-only", action="store_true",
                   help="without the metric features (the neighbourhood at fixed lateral distances): the "
                   "63 ring features of the first taggers, scenarios/models/tagger.npz among them")
    p.add_argument("--behind-weight", type=float, default=1.0,
                   help="loss weight of the non-pliable returns behind grass or leaves (default 1: as every "
                   "other return)")
    p.add_argument("--without-layer-features", action="store_true",
                   help="without the layer features (where a return lies in range among those around it: "
                   "a bush behind tall grass): the 90 features of scenarios/models/tagger-metric.npz")
    _add_run_options(p)
    p.set_defaults(func=_cmd_train_tagger)


def _register_train(sub: Any) -> None:
    """Add ``train``."""
    from graspe.fusion.profiles import PROFILES, VARIANTS

    p = sub.add_parser("train", help="train the GrASPE prediction model (AdamW, MSE) and write a checkpoint")
    p.add_argument("--data", required=True, help="data set directory (graspe collect)")
    p.add_argument("--profile", choices=tuple(PROFILES), default="cpu", help="model profile (default cpu)")
    p.add_argument("--variant", choices=VARIANTS, default="graspe", help="the model or an ablation")
    p.add_argument("--epochs", type=int, default=10, help="epochs in total (default 10)")
    p.add_argument("--out", required=True, help="checkpoint file to write (after every epoch)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--batch", type=int, default=None, help="observations per step (the profile's by default)")
    p.add_argument(
        "--trajectory-view",
        choices=("camera", "bev", "bev-lidar"),
        default="camera",
        help="trajectory image drawn in the camera's view (default) or top-down; bev-lidar: top-down "
        "with the band's pixels under a LiDAR return marked (not in the paper)",
    )
    p.add_argument(
        "--balanced",
        action="store_true",
        help="weigh traversable and non-traversable candidates equally in the MSE (not in the paper)",
    )
    p.add_argument(
        "--rank-weight",
        type=float,
        default=0.0,
        help="weight of a ranking term over the candidates of each observation (not in the paper; "
        "default 0: off)",
    )
    p.add_argument(
        "--rank-scale", type=float, default=0.1, help="score difference the ranking term is scaled by (0.1)"
    )
    p.add_argument(
        "--geometry-prior",
        action="store_true",
        help="TrajNet also takes the planner's LiDAR collision check along each candidate, against all "
        "and against the solid returns (not in the paper; see graspe.fusion.prior)",
    )
    p.add_argument(
        "--geometry-prior-wide",
        type=float,
        default=None,
        metavar="M",
        help="the geometric prior with a third row: the solid returns' check with M m of margin around "
        "the footprint instead of the planner's 0.1 (implies --geometry-prior)",
    )
    p.add_argument(
        "--prior-tagger",
        default=None,
        metavar="FILE",
        help="the geometric prior with tagged rows: the check against the returns this return tagger "
        "(graspe train-tagger) takes for trees, bushes and rocks; the checkpoint carries the tagger "
        "(implies --geometry-prior; not in the paper)",
    )
    p.add_argument(
        "--prior-segmenter",
        default=None,
        metavar="FILE",
        help="with --prior-tagger, the prior's camera rows: the check against the tagged returns and the "
        "ground contacts of the obstacles this segmenter (graspe train-segmenter) finds in the image; "
        "the checkpoint carries the segmenter (not in the paper)",
    )
    p.add_argument(
        "--prior-tagged-levels",
        type=_levels,
        default=(),
        metavar="P,P",
        help="with --prior-tagger, one more row per tagger threshold (comma-separated, in (0, 1)): the "
        "check against the returns tagged at that threshold (with the camera's contacts when "
        "--prior-segmenter is given); the rows tell the model how sure the tagger is (not in the paper)",
    )
    p.add_argument(
        "--prior-reliabilities",
        action="store_true",
        help="TrajNet also takes r_img and r_point beside the geometric prior's rows, so that a check read "
        "off a covered lens or a scattered scan can be discounted (needs the prior; not in the paper)",
    )
    p.add_argument(
        "--prior-near-body",
        type=float,
        default=None,
        metavar="M",
        help="with --prior-segmenter, a last row: the camera check without the points within M metres of "
        "the body where the robot stands (0.1, the planner's margin: what is that close is what the robot "
        "walks through, grass and leaves, never a trunk it has not touched; not in the paper)",
    )
    p.add_argument(
        "--prior-memory",
        type=float,
        default=None,
        metavar="S",
        help="with --prior-segmenter, a last row: the camera check joined by what the drive's earlier "
        "observations showed over the last S seconds (tagged returns and ground contacts carried by the "
        "odometry; a trunk behind the leaves that cover the lens was seen on the way in). Needs a data set "
        "whose shards carry odometry; the model remembers online (not in the paper)",
    )
    p.add_argument(
        "--prior-memory-margin",
        type=float,
        default=None,
        metavar="M",
        help="with --prior-memory, one more row: the memory row's points checked with a margin of M metres "
        "around the footprint instead of the planner's 0.1 (0.05, the labels' margin: the row tells a "
        "candidate that brushes the planner's margin beside a trunk from one that meets the trunk; not in "
        "the paper)",
    )
    p.add_argument(
        "--optimizer",
        choices=("adamw", "adam"),
        default="adamw",
        help="adamw: weight decay decoupled from the gradient (default); adam: decay as an L2 term",
    )
    p.add_argument(
        "--lr-schedule",
        choices=("constant", "cosine"),
        default="constant",
        help="constant learning rate (default, the paper's) or cosine decay to 0 over all --epochs",
    )
    p.add_argument("--resume", action="store_true", help="continue from --out if it exists")
    p.add_argument("--no-cache", action="store_true", help="do not cache the preprocessed data")
    p.add_argument("--cache-dir", default=None, help="cache of the preprocessed data (default DATA/.cache)")
    p.add_argument("--json", action="store_true", help="compact JSON only, no per-epoch lines")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_train)


def _cmd_export(args: argparse.Namespace) -> int:
    from graspe.fusion.checkpoint import load_checkpoint, save_checkpoint, slim_checkpoint

    ckpt = load_checkpoint(args.checkpoint)
    slim = slim_checkpoint(ckpt, args.weights)
    out = save_checkpoint(args.out, slim)
    print(
        json.dumps(
            {
                "out": str(out),
                "bytes": out.stat().st_size,
                "profile": ckpt.profile,
                "variant": ckpt.variant,
                "weights": args.weights,
                "weights_epoch": slim.best_epoch,
                "best_epoch": ckpt.best_epoch,
                "epochs": ckpt.epoch,
            }
        )
    )
    return 0


def register_export(sub: Any) -> None:
    """Add ``export-model``."""
    p = sub.add_parser("export-model", help="write a checkpoint's best weights alone, for shipping")
    p.add_argument("--checkpoint", required=True, help="training checkpoint")
    p.add_argument("--weights", choices=("best", "latest"), default="best",
                   help="best: the epoch of the lowest validation loss (default); latest: the last epoch")
    p.add_argument("--out", required=True, help="slim checkpoint to write")
    p.set_defaults(func=_cmd_export)
