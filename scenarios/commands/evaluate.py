"""``graspe evaluate``: FPR and FNR of trained models on a data set split, overall and by condition."""

from __future__ import annotations

import argparse
import json
from typing import Any


def _checkpoint_arg(text: str) -> tuple[str, str]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"expected NAME=PATH (got {text!r})")
    return name, path


def _fmt(x: float | None) -> str:
    return "  n/a" if x is None else f"{x:5.3f}"


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import torch

    from graspe.fusion.evaluate import evaluate_checkpoint, lidar_reference
    from scenarios.io import write_json_atomic

    torch.set_num_threads(args.threads)
    results: dict[str, Any] = {}
    for name, path in args.checkpoint:
        results[name] = evaluate_checkpoint(
            path,
            args.data,
            args.split,
            args.e_th,
            cache_dir="" if args.no_cache else args.cache_dir,
            progress=not (args.json or args.quiet),
            precision=args.precision,
        )
    if args.lidar_reference:
        results["lidar-collision-check"] = lidar_reference(args.data, args.split, args.e_th)
    if args.lidar_reference_non_pliable:
        results["lidar-check-non-pliable"] = lidar_reference(args.data, args.split, args.e_th,
                                                             pliable_returns=False)
    if args.out:
        write_json_atomic(args.out, results)
    if args.json:
        print(json.dumps(results))
        return 0
    w = max([len(name) for name in results] + [len("slower is safer (-v)")])
    print(f"{'method':<{w}} {'condition':<10} {'FPR':>5} {'FNR':>5} {'AUC':>5} {'AUC-o':>5} {'FPR*':>5} "
          f"{'FNR*':>5} {'samples':>8}")
    for name, r in results.items():
        rows = [("all", r), *r["by_condition"].items()]
        for i, (cond, c) in enumerate(rows):
            op = c.get("operating_points") or {}
            print(f"{name if i == 0 else '':<{w}} {cond:<10} {_fmt(c['fpr'])} {_fmt(c['fnr'])} "
                  f"{_fmt(c['auc'])} {_fmt(c['auc_within_observation'])} {_fmt(op.get('fpr_at_fnr'))} "
                  f"{_fmt(op.get('fnr_at_fpr'))} {c['samples']:>8}")
    ref = results[args.checkpoint[0][0]]["slower_is_safer"]
    print(f"{'slower is safer (-v)':<{w}} {'all':<10} {'':>5} {'':>5} {_fmt(ref['auc'])} "
          f"{_fmt(ref['auc_within_observation'])}")
    print("AUC-o: ROC area over pairs of candidates of one observation (which of the candidates in front of "
          "the robot are safe)")
    print("FPR*: the FPR with the threshold set for an FNR of 0.15; FNR*: the FNR with it set for an FPR of "
          "0.10 (the curve at the targets, whatever e_th does)")
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``evaluate``."""
    p = sub.add_parser("evaluate", help="FPR / FNR of trained models at e_th on a data set split")
    p.add_argument("--data", required=True, help="data set directory")
    p.add_argument("--split", choices=("train", "val", "test"), default="test")
    p.add_argument(
        "--checkpoint",
        type=_checkpoint_arg,
        action="append",
        required=True,
        metavar="NAME=PATH",
        help="a method name and its checkpoint (repeatable)",
    )
    p.add_argument("--e-th", type=float, default=0.56, help="success probability threshold e_th (0.56)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--precision", choices=("float32", "bfloat16", "int8"), default="float32",
                   help="the encoders' precision (default float32; bfloat16: as `graspe bench inference "
                        "--precision bfloat16` runs them; int8: ImgNet's convolutions in ONNX Runtime, "
                        "calibrated on 64 observations of the val split)")
    p.add_argument("--no-cache", action="store_true", help="do not cache the preprocessed data")
    p.add_argument("--cache-dir", default=None, help="cache of the preprocessed data (default DATA/.cache)")
    p.add_argument(
        "--lidar-reference",
        action="store_true",
        help="also score the LiDAR-only DWA's collision check on the same candidates "
        "(entry lidar-collision-check)",
    )
    p.add_argument(
        "--lidar-reference-non-pliable",
        action="store_true",
        help="also score that check given only the returns the ground truth tags as non-pliable: a "
        "perfect point classification (entry lidar-check-non-pliable; needs a data set with lidar_tags)",
    )
    p.add_argument("--out", default=None, help="also write the JSON to this file")
    p.add_argument("--json", action="store_true", help="print JSON keyed by method name")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_evaluate)
