"""The ``graspe`` command line: one entry point, one subcommand per job."""

from __future__ import annotations

import os

# Torch's OpenMP threads spin while they wait; on a machine whose cores the simulator shares that
# turned 35 ms inference cycles into 200-1000 ms ones. Set before any import loads the runtime.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

import scenarios.commands
from scenarios.io import write_json_atomic

__all__ = ["build_parser", "main", "write_json_atomic"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand (one module per command in ``scenarios.commands``)."""
    parser = argparse.ArgumentParser(prog="graspe", description=__doc__.split("\n")[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    bench = sub.add_parser("bench", help="benchmarks that print one JSON object")
    bench_sub = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    for info in sorted(pkgutil.iter_modules(scenarios.commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"scenarios.commands.{info.name}")
        module.register(sub, bench_sub)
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
