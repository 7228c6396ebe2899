"""``graspe walk`` and ``graspe bench locomotion``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from scenarios.io import sim_progress, write_json_atomic


def _cmd_walk(args: argparse.Namespace) -> int:
    import numpy as np

    from harness.locomotion import bench_locomotion, bench_profile, random_profile
    from harness.plots import plot_walk

    if args.profile == "bench":
        segments = bench_profile()
    else:
        segments = random_profile(args.duration, np.random.default_rng(args.seed))
    total = sum(s.duration_s for s in segments)
    with sim_progress(total, f"walk {args.robot} ({args.mode})", not args.quiet) as bar:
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
    with sim_progress(total, f"bench {args.robot} ({args.mode})", not args.json) as bar:
        result, _ = bench_locomotion(args.robot, args.mode, seed=args.seed, segments=segments,
                                     progress=bar.update)
    result["profile"] = "fixed" if args.duration is None else f"random {args.duration:g} s"
    if args.out:
        write_json_atomic(args.out, result)
    print(json.dumps(result, indent=2 if not args.json else None))
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``walk`` and ``bench locomotion``."""
    from harness.robots.registry import robot_names

    robots = ", ".join(robot_names())
    walk = sub.add_parser(
        "walk", help="drive a robot through a command profile and plot commanded vs achieved motion"
    )
    walk.add_argument("--robot", default="spot", help=f"registry robot ({robots}; default spot)")
    walk.add_argument("--mode", choices=("legged", "ideal"), default="legged")
    walk.add_argument("--profile", choices=("bench", "random"), default="bench",
                      help="the fixed benchmark profile or random shaped commands")
    walk.add_argument("--duration", type=float, default=60.0, help="random profile length [s]")
    walk.add_argument("--seed", type=int, default=0)
    walk.add_argument("--out", default="walk.png", help="plot to write (PNG)")
    walk.add_argument("--json", action="store_true", help="print the metrics as JSON")
    walk.add_argument("--quiet", action="store_true", help="no progress bar")
    walk.set_defaults(func=_cmd_walk)

    loco = bench.add_parser(
        "locomotion", help="tracking error, falls and real-time factor over the fixed profile"
    )
    loco.add_argument("--robot", default="spot", help=f"registry robot ({robots})")
    loco.add_argument("--mode", choices=("legged", "ideal"), default="legged")
    loco.add_argument("--seed", type=int, default=0)
    loco.add_argument("--duration", type=float, default=None,
                      help="instead of the fixed profile, random shaped commands for this long [s]")
    loco.add_argument("--out", default=None, help="also write the JSON object to this file")
    loco.add_argument("--json", action="store_true", help="compact JSON only, no progress bar")
    loco.set_defaults(func=_cmd_bench_locomotion)
