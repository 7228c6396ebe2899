"""The ``graspe`` command line: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as JSON through a temporary file in the same folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as f:
        json.dump(obj, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)
    return path


def _progress(total_s: float, desc: str, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total_s, desc=desc, unit="sim s", disable=not enabled, file=sys.stderr,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")


def _cmd_walk(args: argparse.Namespace) -> int:
    import numpy as np

    from harness.locomotion import bench_locomotion, bench_profile, random_profile
    from harness.plots import plot_walk

    if args.profile == "bench":
        segments = bench_profile()
    else:
        segments = random_profile(args.duration, np.random.default_rng(args.seed))
    total = sum(s.duration_s for s in segments)
    with _progress(total, f"walk {args.robot} ({args.mode})", not args.quiet) as bar:
        result, log = bench_locomotion(args.robot, args.mode, seed=args.seed, segments=segments,
                                       progress=bar.update)
    out = Path(args.out)
    plot_walk(log, out, title=f"{args.robot}, {args.mode}, profile {args.profile}")
    result["plot"] = str(out)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{args.robot} ({args.mode}): linear RMS {result['rms_linear_error_mps']:.3f} m/s, "
              f"yaw RMS {result['rms_yaw_error_rad_s']:.3f} rad/s, falls {result['falls']}, "
              f"real-time factor {result['real_time_factor']}; plot: {out}")
    return 0


def _cmd_bench_locomotion(args: argparse.Namespace) -> int:
    import numpy as np

    from harness.locomotion import bench_locomotion, bench_profile, random_profile

    segments = bench_profile() if args.duration is None else random_profile(
        args.duration, np.random.default_rng(args.seed))
    total = sum(s.duration_s for s in segments)
    with _progress(total, f"bench {args.robot} ({args.mode})", not args.json) as bar:
        result, _ = bench_locomotion(args.robot, args.mode, seed=args.seed, segments=segments,
                                     progress=bar.update)
    result["profile"] = "fixed" if args.duration is None else f"random {args.duration:g} s"
    if args.out:
        write_json_atomic(args.out, result)
    print(json.dumps(result, indent=2 if not args.json else None))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    from harness.robots.registry import robot_names

    robots = robot_names()
    parser = argparse.ArgumentParser(prog="graspe", description=__doc__.split("\n")[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    walk = sub.add_parser(
        "walk", help="drive a robot through a command profile and plot commanded vs achieved motion"
    )
    walk.add_argument("--robot", default="spot", help=f"registry robot ({', '.join(robots)}; default spot)")
    walk.add_argument("--mode", choices=("legged", "ideal"), default="legged")
    walk.add_argument("--profile", choices=("bench", "random"), default="bench",
                      help="the fixed benchmark profile or random shaped commands")
    walk.add_argument("--duration", type=float, default=60.0, help="random profile length [s]")
    walk.add_argument("--seed", type=int, default=0)
    walk.add_argument("--out", default="walk.png", help="plot to write (PNG)")
    walk.add_argument("--json", action="store_true", help="print the metrics as JSON")
    walk.add_argument("--quiet", action="store_true", help="no progress bar")
    walk.set_defaults(func=_cmd_walk)

    bench = sub.add_parser("bench", help="benchmarks that print one JSON object")
    bench_sub = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    loco = bench_sub.add_parser(
        "locomotion", help="tracking error, falls and real-time factor over the fixed profile"
    )
    loco.add_argument("--robot", default="spot", help=f"registry robot ({', '.join(robots)})")
    loco.add_argument("--mode", choices=("legged", "ideal"), default="legged")
    loco.add_argument("--seed", type=int, default=0)
    loco.add_argument("--duration", type=float, default=None,
                      help="instead of the fixed profile, random shaped commands for this long [s]")
    loco.add_argument("--out", default=None, help="also write the JSON object to this file")
    loco.add_argument("--json", action="store_true", help="compact JSON only, no progress bar")
    loco.set_defaults(func=_cmd_bench_locomotion)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``graspe`` console script."""
    from graspe.errors import GraspeError
    from harness.errors import HarnessError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (GraspeError, HarnessError) as exc:
        print(f"graspe {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
