"""``graspe bench sensors``: LiDAR scan time, camera frame time and real-time factor of the sensor rig.

The robot walks straight ahead at 0.5 m/s (commands streamed at 20 Hz through graspe's shaper) with
the camera at its period and the LiDAR at 10 Hz, in one process on one core (the rig's hot paths avoid
BLAS, so numpy's thread pool stays idle; TinyRenderer, Embree's ray queries and the physics run on the
calling thread). It walks the start's heading if that walk is clear of every non-pliable body, and
otherwise the nearest heading that is (``--heading clear``, the default: a walk into a trunk would time
a camera pressed against the bark and a body held by contacts, frames no episode renders, since an
episode ends at the first contact; ``--heading start`` walks the start's heading regardless). The
world is a scenario's (``--scenario ID``) or a synthetic Scenario-3-like world (``--synthetic``): open
ground, 200 tree trunks, and a 20 m long band of tall grass along the path.

Wall-clock figures (``*_ms``, ``real_time_factor``) depend on what else the machine runs; the CPU-time
figures (``*_cpu_ms``, ``real_time_factor_cpu``: this process's CPU time) measure what the rig itself
costs, and ``load_average`` says how busy the machine was. ``cpu_s_per_sim_s`` splits the CPU time per
simulated second into the camera, the LiDAR, and physics and the rest; ``gait_control`` is the part of
the last spent in the gait controller's ticks (gait, leg IK, robot-side shaping).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from typing import Any

from harness.sensor_models import RENDERERS
from scenarios.io import sim_progress, write_json_atomic


def synthetic_world(seed: int = 0) -> Any:
    """A Scenario-3-like test world: 200 trunks beside a 4 m wide corridor along +x, and a 20 m long
    grass band (five patches of 4 m, 0.5-0.9 m tall) on the corridor from x = 3 m to 23 m."""
    import numpy as np

    from harness.worlds.objects import DEFAULT_RGBA, Tag, WorldObject
    from harness.worlds.world import World

    rng = np.random.default_rng(seed)
    bounds = (-10.0, 40.0, -20.0, 20.0)
    objects: list[WorldObject] = []
    while len(objects) < 200:
        x, y = float(rng.uniform(bounds[0], bounds[1])), float(rng.uniform(bounds[2], bounds[3]))
        if abs(y) < 3.0 and -3.0 < x < 35.0:  # keep the corridor and the start clear
            continue
        radius = float(rng.uniform(0.1, 0.3))
        height = float(rng.uniform(3.0, 6.0))
        objects.append(WorldObject(Tag.TREE, "cylinder", (x, y, height / 2.0), (radius, height, 0.0),
                                   rgba=DEFAULT_RGBA[Tag.TREE]))
    for i in range(5):
        height = float(rng.uniform(0.5, 0.9))
        objects.append(WorldObject(Tag.GRASS, "box", (5.0 + 4.0 * i, 0.0, height / 2.0),
                                   (2.0, 2.0, height / 2.0), rgba=DEFAULT_RGBA[Tag.GRASS]))
    return World(tuple(objects), bounds=bounds, seed=seed)


def clear_heading(world: Any, start: tuple[float, float, float], length_m: float,
                  margin_m: float = 0.3, max_turn_deg: int = 90) -> float | None:
    """The heading [rad] nearest the start's on which a straight walk of ``length_m`` keeps the robot's
    footprint (with ``margin_m`` on every side) clear of every non-pliable body and inside the world's
    bounds; headings are tried in 1 degree steps, left before right, up to ``max_turn_deg`` each way.
    ``None`` when there is none."""
    import numpy as np

    from harness.worlds.ground_truth import Footprint, WorldIndex

    index = WorldIndex(world, Footprint(margin_m=margin_m))
    a, _ = index.footprint.half_extents_m
    x0, y0, yaw0 = start
    bx0, bx1, by0, by1 = world.bounds
    d = np.arange(0.0, length_m + 0.05, 0.05)
    for k in range(max_turn_deg + 1):
        for side in ((1,) if k == 0 else (1, -1)):
            yaw = yaw0 + side * math.radians(k)
            x, y = x0 + d * math.cos(yaw), y0 + d * math.sin(yaw)
            inside = x.min() - a >= bx0 and x.max() + a <= bx1 and y.min() - a >= by0 and y.max() + a <= by1
            if inside and bool(np.all(index.first_hits(np.stack([x, y, np.full_like(d, yaw)], axis=1)) < 0)):
                return yaw
    return None


def _percentile(values: list[float], q: float) -> float:
    import numpy as np

    return round(float(np.percentile(values, q)), 2) if values else float("nan")


def bench_sensors(world: Any, start: tuple[float, float, float], mode: str, duration_s: float,
                  speed_mps: float, seed: int, progress: Any = None,
                  camera_renderer: str | None = None) -> dict[str, Any]:
    """Walk ahead in ``world`` with all sensors at their rates; timings and the real-time factor.

    ``camera_renderer``: the camera's renderer (``None``: the camera's default).
    """
    from dataclasses import replace

    from graspe.interfaces import Twist
    from graspe.planner.shaping import CommandStreamer
    from harness.sensor_models.camera import CameraConfig
    from harness.sim_base import SimConfig
    from harness.sim_world import SimWorld

    wall0 = time.perf_counter()
    sim_cfg = SimConfig(mode=mode, start_xy_yaw=start, seed=seed)  # type: ignore[arg-type]
    camera = CameraConfig.for_physics_step(sim_cfg.physics_step_s)
    if camera_renderer is not None:
        camera = replace(camera, renderer=camera_renderer)
    sim = SimWorld(world, sim_cfg, camera=camera, seed=seed)
    build_s = time.perf_counter() - wall0
    with sim:
        clock = sim.base.clock
        command = clock.declare("command stream", 0.05)
        streamer = CommandStreamer(sim)
        streamer.set_target(Twist(speed_mps, 0.0, 0.0))
        steps = clock.steps_until(sim.now() + duration_s)
        load0 = os.getloadavg()[0]
        control0 = sim.base.control_cpu_s
        wall0, cpu0 = time.perf_counter(), time.process_time()
        touched: set[str] = set()
        for i in range(steps):
            if clock.due(command):
                streamer.tick()
                touched.update(tag.name.lower() for tag in sim.touching().values())
            sim.step()
            if progress is not None and i % 50 == 0:
                progress.update(50 * clock.physics_dt_s)
        wall_s = time.perf_counter() - wall0
        cpu_s = time.process_time() - cpu0
        load1 = os.getloadavg()[0]
        sim_s = steps * clock.physics_dt_s
        t = {k: list(v) for k, v in sim.timings_ms.items()}
        pose = sim.true_pose()
        assert sim.lidar_model is not None
        cam_cpu, lid_cpu = sum(t["camera_cpu"]) / 1e3, sum(t["lidar_cpu"]) / 1e3
        return {
            "lidar_scan_ms": _percentile(t["lidar"], 50),
            "lidar_scan_ms_p90": _percentile(t["lidar"], 90),
            "camera_frame_ms": _percentile(t["camera"], 50),
            "camera_frame_ms_p90": _percentile(t["camera"], 90),
            "real_time_factor": round(sim_s / wall_s, 2) if wall_s > 0 else math.inf,
            "lidar_rays": sim.lidar_model.config.rays,
            "camera_renderer": camera.renderer,
            # CPU time of this process (what the rig costs, whatever else the machine runs)
            "lidar_scan_cpu_ms": _percentile(t["lidar_cpu"], 50),
            "camera_frame_cpu_ms": _percentile(t["camera_cpu"], 50),
            "real_time_factor_cpu": round(sim_s / cpu_s, 2) if cpu_s > 0 else math.inf,
            "cpu_s_per_sim_s": {
                "camera": round(cam_cpu / sim_s, 3),
                "lidar": round(lid_cpu / sim_s, 3),
                "physics_and_rest": round((cpu_s - cam_cpu - lid_cpu) / sim_s, 3),
                # of physics_and_rest: the gait controller's ticks (gait, leg IK, shaping)
                "gait_control": round((sim.base.control_cpu_s - control0) / sim_s, 3),
            },
            "load_average": [round(load0, 2), round(load1, 2)],
            "scans": len(t["lidar"]),
            "frames": len(t["camera"]),
            "sim_s": round(sim_s, 3),
            "wall_s": round(wall_s, 3),
            "cpu_s": round(cpu_s, 3),
            "mode": mode,
            "robot": sim.base.config.robot,
            "speed_mps": speed_mps,
            "distance_m": round(math.hypot(pose.x - start[0], pose.y - start[1]), 2),
            "falls": len(sim.base.falls),
            "heading_deg": round(math.degrees(start[2]), 1),
            # non-pliable classes the body touched (sampled with the commands): a clear walk touches none
            "touched": sorted(touched),
            "objects": len(world.objects),
            "triangles": len(sim.mesh.surfaces),
            "grass_blade_triangles": len(sim.mesh.blades),
            "build_s": round(build_s, 3),
        }


def _cmd_bench_sensors(args: argparse.Namespace) -> int:
    if args.synthetic:
        world = synthetic_world(args.seed)
        start = (0.0, 0.0, 0.0)
        label = "synthetic"
    else:
        from scenarios.registry import get_scenario

        scenario = get_scenario(args.scenario)
        world = scenario.build_world()
        start = scenario.start
        label = scenario.id
    if args.heading == "clear":
        yaw = clear_heading(world, start, args.speed * args.duration + 1.0)
        if yaw is None:
            raise SystemExit(f"bench sensors: no heading within 90 degrees of the start's in {label} keeps a "
                             f"{args.speed * args.duration + 1.0:.1f} m walk clear; use --heading start")
        start = (start[0], start[1], yaw)
    with sim_progress(args.duration, f"bench sensors ({label}, {args.mode})", not args.json) as bar:
        result = bench_sensors(world, start, args.mode, args.duration, args.speed, args.seed, progress=bar,
                               camera_renderer=args.camera_renderer)
    result = {"world": label, **result}
    if args.out:
        write_json_atomic(args.out, result)
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``bench sensors``."""
    del sub
    p = bench.add_parser("sensors", help="LiDAR scan and camera frame times and real-time factor of the rig")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--scenario", metavar="ID", help="a shipped scenario id (graspe scenario list)")
    which.add_argument("--synthetic", action="store_true",
                       help="a synthetic Scenario-3-like world: 200 trunks and a 20 m grass band")
    p.add_argument("--mode", choices=("legged", "ideal"), default="legged")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds [s]")
    p.add_argument("--speed", type=float, default=0.5, help="forward speed [m/s]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--heading", choices=("clear", "start"), default="clear",
                   help="clear: the start's heading, or the nearest one whose walk touches no "
                        "non-pliable body (default); start: the start's heading regardless")
    p.add_argument("--camera-renderer", choices=RENDERERS, default=None,
                   help="the camera's renderer (default: the camera's own, embree)")
    p.add_argument("--out", default=None, help="also write the JSON object to this file")
    p.add_argument("--json", action="store_true", help="compact JSON only, no progress bar")
    p.set_defaults(func=_cmd_bench_sensors)
