"""``graspe compare BASE NEW``: two sweeps episode by episode, per scenario and method, with McNemar's
exact test on the paired trials; ``--fail-on-regression`` makes it a CI gate."""

from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path
from typing import Any

from scenarios.io import write_bytes_atomic


def _cmd_compare(args: argparse.Namespace) -> int:
    from harness.errors import HarnessError
    from scenarios.compare import (
        compare_records,
        comparison_markdown,
        comparison_total,
        load_sweep,
    )

    if not 0.0 < args.alpha < 1.0:
        raise HarnessError(f"--alpha must be in (0, 1) (got {args.alpha})")
    base = load_sweep(args.base, args.base_planner)
    new = load_sweep(args.new, args.new_planner)
    cells = compare_records(base, new, str(args.base), str(args.new), args.correction)
    total = comparison_total(cells, args.alpha)
    total["unpaired"] = {"base": len(base) - total["pairs"], "new": len(new) - total["pairs"]}
    rows = [c.to_dict(args.alpha) for c in cells]
    if args.csv:
        buf = io.StringIO()
        fields = [k for k in rows[0] if not k.endswith("_failures")]  # then one column per kind
        kinds = list(rows[0]["base_failures"])
        w = csv.DictWriter(buf, fieldnames=fields + [f"{s}_{k}" for s in ("base", "new") for k in kinds],
                           lineterminator="\n")
        w.writeheader()
        for r in rows:
            flat = {k: v for k, v in r.items() if not k.endswith("_failures")}
            flat.update({f"{s}_{k}": r[f"{s}_failures"][k] for s in ("base", "new") for k in kinds})
            w.writerow(flat)
        write_bytes_atomic(Path(args.csv), buf.getvalue().encode())
    worse = [r for r in rows if r["verdict"] == "worse"]
    if args.json:
        print(json.dumps({"base": str(args.base), "new": str(args.new), "alpha": args.alpha, "cells": rows,
                          "total": total}))
    else:
        print(comparison_markdown(cells, args.alpha))
        print(f"{len(worse)} cell(s) significantly worse, "
              f"{sum(r['verdict'] == 'better' for r in rows)} better at alpha = {args.alpha} "
              f"(McNemar's exact test on the trials both sweeps ran, {args.correction} correction); "
              f"left out, without a pair: {total['unpaired']['base']} episode(s) of BASE, "
              f"{total['unpaired']['new']} of NEW")
    return 1 if args.fail_on_regression and (worse or total["verdict"] == "worse") else 0


def register(sub: Any, bench: Any) -> None:
    """Add ``compare``."""
    from scenarios.commands.run import planner_type

    p = sub.add_parser("compare", help="two sweeps episode by episode (same trials, same seeds): which "
                                       "scenario and method got better or worse; a CI gate")
    p.add_argument("base", help="result folder of the reference sweep (its episodes.jsonl)")
    p.add_argument("new", help="result folder of the sweep to judge")
    p.add_argument("--alpha", type=float, default=0.05,
                   help="significance level of the per-cell and total tests (default 0.05)")
    p.add_argument("--correction", choices=("holm", "none"), default="holm",
                   help="adjustment of the cells' p-values for testing many cells (default holm: the "
                        "chance of any false 'worse' stays at alpha); the total is one test")
    p.add_argument("--base-planner", type=planner_type, default=None,
                   help="only BASE's episodes of this planner (a --planner name of graspe run)")
    p.add_argument("--new-planner", type=planner_type, default=None,
                   help="only NEW's episodes of this planner (a --planner name of graspe run)")
    p.add_argument("--fail-on-regression", action="store_true",
                   help="exit 1 when a cell, or all cells together, are significantly worse")
    p.add_argument("--csv", default=None, help="also write the per-cell comparison as CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_compare)
