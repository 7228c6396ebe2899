"""``graspe bench inference`` (the prediction model for K candidates) and ``graspe bench planning``
(a whole planning cycle of Algorithm 1, sensor data to velocity command). Both report the host's
speed before and after their cycles (``host``, :mod:`graspe.hostprobe`)."""

from __future__ import annotations

import argparse
import json
from typing import Any


def _cmd_bench_inference(args: argparse.Namespace) -> int:
    import torch

    from graspe.fusion.bench import bench_inference
    from graspe.hostprobe import host_probe, host_report

    predictor = _predictor_from_args(args)
    threads = args.threads if args.threads is not None else INFERENCE_THREADS.get(predictor.profile.name, 1)
    torch.set_num_threads(threads)
    before = host_probe()
    result = bench_inference(predictor, args.candidates, args.repeats, args.warmup, args.seed)
    result["host"] = host_report(before, host_probe())
    result["checkpoint"] = args.checkpoint
    if predictor.precision != "float32" or predictor.runtime != "torch":
        from graspe.fusion.bench import compare_predictors

        reference = _predictor_from_args(args, "float32", "torch")
        result["against_float32"] = compare_predictors(predictor, reference, args.candidates, seed=args.seed)
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


INFERENCE_THREADS = {"paper": 2}
"""``bench inference``'s torch threads by profile when ``--threads`` is not given (1 for the others): on
two cores the paper profile's convolutions gain from a second thread, while the cpu profile's small
layers run about twice as fast on one as on two, whose hand-offs cost more than they share (the
predictor's own side thread computes the reliabilities and the geometry beside them)."""


def _predictor_from_args(
    args: argparse.Namespace, precision: str | None = None, runtime: str | None = None
) -> Any:
    from graspe.fusion.bench import untrained_predictor
    from graspe.fusion.checkpoint import load_checkpoint
    from graspe.fusion.errors import CheckpointError

    if args.checkpoint:
        ckpt = load_checkpoint(args.checkpoint)
        if args.profile is not None and args.profile != ckpt.profile:
            raise CheckpointError(args.checkpoint, f"holds profile {ckpt.profile!r}, not {args.profile!r}")
        return ckpt.predictor(precision=precision or args.precision, runtime=runtime or args.runtime)
    return untrained_predictor(
        args.profile or "cpu", args.variant, args.seed, precision or args.precision, runtime or args.runtime
    )


def _cmd_bench_planning(args: argparse.Namespace) -> int:
    import torch

    from graspe.hostprobe import host_probe, host_report
    from graspe.planner.bench import bench_planning
    from graspe.planner.dwa import DWAConfig, DWAPlanner

    torch.set_num_threads(args.threads)
    predictor = None if args.method == "dwa" else _predictor_from_args(args)
    result: dict[str, Any] = {"method": args.method}
    if predictor is not None:
        result.update(
            profile=predictor.profile.name, variant=predictor.net.variant, checkpoint=args.checkpoint,
            precision=predictor.precision, runtime=predictor.runtime,
        )
    result["threads"] = torch.get_num_threads()
    result["planner"] = "cautious" if args.cautious else args.planner
    config = DWAConfig.preset(result["planner"])
    before = host_probe()
    result.update(bench_planning(DWAPlanner(config), predictor, args.repeats, args.warmup, args.seed))
    result["host"] = host_report(before, host_probe())
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``bench inference`` and ``bench planning``."""
    from graspe.fusion.choices import PRECISIONS, RUNTIMES
    from graspe.fusion.profiles import PROFILES, VARIANTS
    from scenarios.commands.run import planner_arg

    precision_help = ("the encoders' precision (default float32; bfloat16: about twice as fast for the "
                      "paper profile on a CPU with bfloat16 instructions; int8: ImgNet's convolutions in "
                      "ONNX Runtime, calibrated on synthetic images; E_hat moves a little with either)")

    runtime_help = ("what runs ImgNet and PointNet (default torch, onnxruntime for int8; onnxruntime: ONNX "
                    "Runtime sessions, faster for the paper profile on a CPU without bfloat16 instructions)")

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
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads (default 2 for the paper profile, 1 for the others: the faster on "
                        "two cores)")
    p.add_argument("--precision", choices=PRECISIONS, default="float32",
                   help=precision_help + "; prints against_float32, how far E_hat moves")
    p.add_argument("--runtime", choices=RUNTIMES, default=None,
                   help=runtime_help + "; prints against_float32")
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="compact JSON")
    p.set_defaults(func=_cmd_bench_inference)

    p = bench.add_parser(
        "planning", help="median planning cycle (Algorithm 1), sensor data in to velocity command out"
    )
    p.add_argument("--method", choices=("graspe", "dwa"), default="graspe",
                   help="graspe: the planner with the predictor; dwa: the LiDAR-only DWA")
    p.add_argument("--profile", choices=tuple(PROFILES), default=None,
                   help="model profile (default cpu, or the checkpoint's)")
    p.add_argument("--variant", choices=VARIANTS, default="graspe", help="variant of an untrained model")
    p.add_argument("--checkpoint", default=None, help="a trained checkpoint (random weights otherwise)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1; the cycle's own second thread uses the other core)")
    p.add_argument("--precision", choices=PRECISIONS, default="float32", help=precision_help)
    p.add_argument("--runtime", choices=RUNTIMES, default=None, help=runtime_help)
    planner_arg(p)
    p.add_argument("--cautious", action="store_true", help="the same as --planner cautious")
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="compact JSON")
    p.set_defaults(func=_cmd_bench_planning)
