"""``graspe collect``: record (observation, privileged label) pairs in randomised worlds."""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path
from typing import Any

from harness.sensor_models import RENDERERS
from scenarios.io import progress


def collect_config(args: argparse.Namespace) -> Any:
    """The :class:`~harness.collect.CollectConfig` of :func:`add_collection_args`' options."""
    from harness.collect import CollectConfig

    return CollectConfig(worlds=args.worlds, observations_per_world=args.observations,
                         candidates=args.candidates, mode=args.mode, seed=args.seed,
                         camera_renderer=args.camera_renderer,
                         random_low_light_azimuth=not args.fixed_low_light_azimuth,
                         backed_grass_fraction=args.backed_grass,
                         grass_crossing_fraction=args.grass_crossing)


def add_collection_args(p: argparse.ArgumentParser) -> None:
    """The options that fix what a collection records (shared by ``collect`` and ``ceiling``)."""
    p.add_argument("--worlds", type=int, default=160, help="world episodes, one shard each (default 160)")
    p.add_argument("--observations", type=int, default=20, help="observations per world (default 20)")
    p.add_argument("--candidates", type=int, default=16, help="labelled candidates per observation, K")
    p.add_argument("--mode", choices=("ideal", "legged"), default="ideal")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--camera-renderer", choices=RENDERERS, default="embree",
                   help="the camera's renderer (default embree; the shipped models' data set was drawn "
                        "by tinyrenderer, before embree was the default)")
    p.add_argument("--fixed-low-light-azimuth", action="store_true",
                   help="every low-light world's sun at the default azimuth, 0.6 rad, ahead of the way "
                        "(the data sets collected before the azimuth was drawn; default: drawn over the "
                        "whole circle)")
    p.add_argument("--backed-grass", type=float, default=0.0, metavar="FRACTION",
                   help="share of the worlds' bands of tall grass with a row of trees, bushes or rocks just "
                        "beyond them, seen by the LiDAR only through the grass (default 0, as the data sets "
                        "before the option)")
    p.add_argument("--grass-crossing", type=float, default=0.0, metavar="FRACTION",
                   help="share of the worlds with one more band of tall grass across the way and a row of "
                        "trees, bushes or rocks just beyond it: the drive walks into the grass and the "
                        "LiDAR sees the row through it (default 0, as the data sets before the option)")


def _cmd_collect(args: argparse.Namespace) -> int:
    from graspe.fusion.dataset import list_complete_shards
    from harness.collect import collect

    cfg = collect_config(args)
    conditions: Counter[str] = Counter()
    with progress(cfg.worlds, f"collect into {args.out}", not args.quiet, unit="world") as bar:
        done = len(list_complete_shards(Path(args.out))) if Path(args.out, "manifest.json").exists() else 0
        bar.update(done)

        def on_world(summary: dict[str, Any]) -> None:
            if "error" in summary:
                bar.write(f"world {summary['index']} failed (run again to retry it): {summary['error']}")
            conditions.update(summary.get("conditions", []))
            bar.update(1)

        manifest = collect(cfg, args.out, workers=args.workers, on_world=on_world)
    total = manifest_counts(manifest)
    print(json.dumps(total, indent=None if args.json else 2))
    return 0


def manifest_counts(manifest: dict[str, Any]) -> dict[str, Any]:
    """Observation and sample counts of a manifest, with the positive fraction."""
    shards = manifest.get("shards", [])
    pos = sum(int(s.get("positive", 0)) for s in shards)
    neg = sum(int(s.get("negative", 0)) for s in shards)
    obs = sum(int(s.get("observations", 0)) for s in shards)
    conditions: dict[str, int] = {}
    for s in shards:
        for name, counts in s.get("conditions", {}).items():
            conditions[name] = conditions.get(name, 0) + int(counts.get("samples", 0))
    return {"shards": len(shards), "observations": obs, "positive": pos, "negative": neg,
            "positive_fraction": round(pos / max(pos + neg, 1), 4), "samples_by_condition": conditions}


def register(sub: Any, bench: Any) -> None:
    """Add ``collect``."""
    p = sub.add_parser("collect", help="drive a randomised planner through randomised worlds and record "
                                       "(observation, label) pairs; resumable")
    p.add_argument("--out", required=True, help="data set directory (resumed if it exists)")
    add_collection_args(p)
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--json", action="store_true", help="compact JSON summary")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_collect)
