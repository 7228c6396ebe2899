"""``graspe ceiling``: what perfect perception would give, on the observations a collection records."""

from __future__ import annotations

import argparse
import json
from typing import Any

from scenarios.commands.collect import add_collection_args, collect_config
from scenarios.io import progress


def _margins(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected metres, comma-separated: 0.1,0.2 (got {text!r})") from exc
    if not values or any(not (v >= 0.0) for v in values):
        raise argparse.ArgumentTypeError(f"expected non-negative margins (got {text!r})")
    return values


def _fmt(x: float | None) -> str:
    return "  n/a" if x is None else f"{x:5.3f}"


def _cmd_ceiling(args: argparse.Namespace) -> int:
    from harness.ceiling import CHECKS, ceiling_indices, perception_ceiling
    from scenarios.io import write_json_atomic

    cfg = collect_config(args)
    n = len(ceiling_indices(cfg, args.split)[: args.max_worlds])
    with progress(n, f"replay the {args.split} worlds", not args.quiet, unit="world") as bar:
        result = perception_ceiling(cfg, args.split, args.margins, args.max_worlds, args.workers,
                                    on_world=lambda _i: bar.update(1))
    if args.out:
        write_json_atomic(args.out, result)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{result['worlds']} {args.split} worlds, {result['observations']} observations, "
          f"{result['samples']} samples; the planner's collision check given:")
    print(f"{'margin':>6}  {'points':<26} {'condition':<10} {'FPR':>5} {'FNR':>5} {'AUC':>5} {'AUC-o':>5}")
    for margin, entries in result["margins"].items():
        for name in CHECKS:
            r = entries[name]
            for i, (cond, c) in enumerate([("all", r), *r["by_condition"].items()]):
                rates = " ".join(_fmt(c[k]) for k in ("fpr", "fnr", "auc", "auc_within_observation"))
                print(f"{margin if i == 0 else '':>6}  {name if i == 0 else '':<26} {cond:<10} {rates}")
            by_class = r["missed_by_obstacle"].items()
            missed = ", ".join(f"{k} {v['passed']} of {v['failing']}" for k, v in by_class)
            print(f"{'':>6}  {'':<26} failing candidates it passes, by the obstacle met first: {missed}")
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``ceiling``."""
    p = sub.add_parser(
        "ceiling",
        help="score the planner's collision check given the ground truth's obstacles (perfect perception) "
        "on the observations of a collection's split: how far any model of these sensors could get",
    )
    add_collection_args(p)
    p.add_argument("--split", choices=("train", "val", "test"), default="test")
    p.add_argument("--margins", type=_margins, default=(0.1,),
                   help="safety margins of the check's footprint [m], comma-separated (default 0.1, the "
                        "planner's)")
    p.add_argument("--max-worlds", type=int, default=None, help="only the first N worlds of the split")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--out", default=None, help="also write the JSON to this file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_ceiling)
