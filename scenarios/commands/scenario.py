"""``graspe scenario list|show`` and ``graspe bench labeller``."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any


def _summary(scenario: Any) -> dict[str, Any]:
    lighting = scenario.world_config.lighting
    return {
        "id": scenario.id,
        "title": scenario.title,
        "conditions": list(scenario.conditions),
        "start": list(scenario.start),
        "goal": list(scenario.goal),
        "goal_distance_m": round(scenario.goal_distance_m, 3),
        "light_level": lighting.level,
    }


def _cmd_list(args: argparse.Namespace) -> int:
    from scenarios.registry import get_scenario, scenario_ids

    rows = [_summary(get_scenario(i)) for i in scenario_ids()]
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for row in rows:
            print(f"{row['id']:<18} {row['goal_distance_m']:5.1f} m  light {row['light_level']:<5g} "
                  f"{row['title']}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    import numpy as np

    from harness.worlds.ground_truth import WorldIndex, collides
    from scenarios.maps import save_scenario_figure
    from scenarios.registry import get_scenario

    scenario = get_scenario(args.id)
    world = scenario.build_world()
    out = Path(args.out if args.out else f"{scenario.id}.png")
    save_scenario_figure(scenario, out, world=world)
    index = WorldIndex(world)
    n = max(2, math.ceil(scenario.goal_distance_m / 0.1))
    line = np.linspace((scenario.start[0], scenario.start[1]), scenario.goal, n)
    objects = world.tag_counts()
    result = _summary(scenario) | {
        "description": scenario.description,
        "seed": world.seed,
        "bounds": list(world.bounds),
        "lighting": {"level": world.lighting.level, "sun_elevation_rad": world.lighting.sun_elevation_rad,
                     "sun_azimuth_rad": world.lighting.sun_azimuth_rad, "ambient": world.lighting.ambient},
        "objects": objects,
        "n_objects": len(world.objects),
        "n_obstacle_outlines": index.n_obstacles,
        "start_collision": None if (tag := collides(index, *scenario.start)) is None else tag.name,
        "straight_line_in_grass_fraction": round(float(np.mean(index.in_grass(line))), 3),
        "plot": str(out),
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        counts = ", ".join(f"{k.lower()} {v}" for k, v in objects.items() if v)
        print(f"{scenario.id}: {scenario.title}\n  goal {scenario.goal_distance_m:.1f} m, "
              f"light {world.lighting.level:g}; objects: {counts}\n  plot: {out}")
    return 0


def _cmd_bench_labeller(args: argparse.Namespace) -> int:
    import numpy as np

    from harness.worlds.ground_truth import WorldIndex, auto_substeps, label_candidates
    from scenarios.registry import get_scenario

    scenario = get_scenario(args.scenario)
    world = scenario.build_world()
    t0 = time.perf_counter()
    index = WorldIndex(world)
    build_ms = (time.perf_counter() - t0) * 1e3
    rng = np.random.default_rng(args.seed)
    x0, x1, y0, y1 = world.bounds
    poses: list[np.ndarray] = []
    while len(poses) < args.poses:
        p = np.array([rng.uniform(x0 + 1, x1 - 1), rng.uniform(y0 + 1, y1 - 1), rng.uniform(-np.pi, np.pi)])
        if index.free(p[None])[0]:
            poses.append(p)
    cands = np.stack([rng.uniform(0.0, args.max_v, args.candidates),
                      rng.uniform(-args.max_w, args.max_w, args.candidates)], axis=1)
    label_candidates(index, poses[0], cands)  # warm-up
    times = []
    ones = 0.0
    for p in poses:
        t = time.perf_counter()
        e = label_candidates(index, p, cands)
        times.append((time.perf_counter() - t) * 1e3)
        ones += float(e.mean())
    arr = np.asarray(times)
    result = {
        "scenario": scenario.id,
        "n_obstacle_outlines": index.n_obstacles,
        "max_per_cell": index.max_per_cell,
        "index_build_ms": round(build_ms, 3),
        "candidates": args.candidates,
        "horizon": 10,
        "substeps": auto_substeps(index, cands, 0.3),
        "poses": args.poses,
        "mean_ms": round(float(arr.mean()), 4),
        "p50_ms": round(float(np.percentile(arr, 50)), 4),
        "p95_ms": round(float(np.percentile(arr, 95)), 4),
        "mean_label": round(ones / len(poses), 4),
    }
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``scenario list``, ``scenario show`` and ``bench labeller``."""
    scenario = sub.add_parser("scenario", help="list the test scenarios or draw one")
    ssub = scenario.add_subparsers(dest="scenario_command", required=True, metavar="ACTION")
    lst = ssub.add_parser("list", help="the scenario ids, titles and goal distances")
    lst.add_argument("--json", action="store_true", help="print a JSON list")
    lst.set_defaults(func=_cmd_list)
    show = ssub.add_parser("show", help="build a scenario's world and write its top-down map")
    show.add_argument("id", help="scenario id (see `graspe scenario list`)")
    show.add_argument("--out", default=None, help="PNG to write (default: <id>.png)")
    show.add_argument("--json", action="store_true", help="print the summary as JSON")
    show.set_defaults(func=_cmd_show)

    lab = bench.add_parser("labeller", help="time the ground-truth labeller (E_t of K candidates x T steps)")
    lab.add_argument("--scenario", default="s4-lowlight-v1", help="scenario whose world is used")
    lab.add_argument("--candidates", type=int, default=16, help="K candidates per call")
    lab.add_argument("--poses", type=int, default=300, help="random free poses timed")
    lab.add_argument("--max-v", type=float, default=1.6, help="largest candidate v [m/s]")
    lab.add_argument("--max-w", type=float, default=1.0, help="largest candidate |w| [rad/s]")
    lab.add_argument("--seed", type=int, default=0)
    lab.add_argument("--json", action="store_true", help="compact JSON")
    lab.set_defaults(func=_cmd_bench_labeller)
