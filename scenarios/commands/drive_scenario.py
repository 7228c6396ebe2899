"""``graspe drive-scenario``: the GrASPE navigator through the Spot SDK against a simulated Spot, in real
time, in one of the scenarios (camera and LiDAR read from the same simulation)."""

from __future__ import annotations

import argparse
import json
import tempfile
from typing import Any


def _cmd(args: argparse.Namespace) -> int:
    from scenarios.methods import get_method
    from scenarios.registry import get_scenario
    from scenarios.sdk_drive import drive_scenario_over_sdk

    get_scenario(args.scenario)
    get_method(args.method)
    with tempfile.TemporaryDirectory(prefix="graspe-spot-certs-") as tmp:
        result = drive_scenario_over_sdk(args.scenario, args.method, args.cert_dir or tmp, args.timeout,
                                         args.mode, args.seed, args.models, args.planner, args.runtime)
    print(json.dumps(result, indent=None if args.json else 2))
    return 0 if result["reached"] else 1


def register(sub: Any, bench: Any) -> None:
    """Add ``drive-scenario``."""
    from scenarios.commands.run import planner_arg, runtime_arg

    p = sub.add_parser("drive-scenario", help="a method drives a scenario through the Spot SDK against a "
                                              "simulated Spot, in real time")
    p.add_argument("--scenario", required=True, help="scenario id")
    p.add_argument("--method", default="graspe", help="method name (default graspe)")
    p.add_argument("--mode", choices=("ideal", "legged"), default="ideal")
    p.add_argument("--timeout", type=float, default=90.0, help="time limit [s]")
    p.add_argument("--seed", type=int, default=0)
    planner_arg(p)
    runtime_arg(p)
    p.add_argument("--cert-dir", default=None, help="certificate folder (default: temporary)")
    p.add_argument("--models", default=None, help="folder of <method>.pt checkpoints (default: shipped)")
    p.add_argument("--json", action="store_true", help="compact JSON")
    p.set_defaults(func=_cmd)
