"""``graspe bench inference``: cycle time of the prediction model for K candidates."""

from __future__ import annotations

import argparse
import json
from typing import Any


def _cmd_bench_inference(args: argparse.Namespace) -> int:
    import torch

    from graspe.fusion.bench import bench_inference, untrained_predictor
    from graspe.fusion.checkpoint import load_checkpoint
    from graspe.fusion.errors import CheckpointError

    torch.set_num_threads(args.threads)
    if args.checkpoint:
        ckpt = load_checkpoint(args.checkpoint)
        if args.profile is not None and args.profile != ckpt.profile:
            raise CheckpointError(args.checkpoint, f"holds profile {ckpt.profile!r}, not {args.profile!r}")
        predictor = ckpt.predictor()
    else:
        predictor = untrained_predictor(args.profile or "cpu", args.variant, args.seed)
    result = bench_inference(predictor, args.candidates, args.repeats, args.warmup, args.seed)
    result["checkpoint"] = args.checkpoint
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``bench inference``."""
    from graspe.fusion.profiles import PROFILES, VARIANTS

    p = bench.add_parser("inference", help="median cycle time of the prediction model from a raw observation")
    p.add_argument(
        "--profile",
        choices=tuple(PROFILES),
        default=None,
        help="model profile (default cpu, or the checkpoint's)",
    )
    p.add_argument("--variant", choices=VARIANTS, default="graspe", help="variant of an untrained model")
    p.add_argument("--candidates", type=int, default=16, help="K candidates per cycle (default 16)")
    p.add_argument("--checkpoint", default=None, help="a trained checkpoint (random weights otherwise)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="compact JSON")
    p.set_defaults(func=_cmd_bench_inference)
