"""``graspe spot-sim``, ``graspe drive`` and ``graspe bench spot-rtt``.

``spot-sim`` serves a simulated Spot that the unmodified Spot SDK drives (TLS with a CA it makes at
start, user name and password from the command line); ``drive`` connects to a Spot (real or
simulated) through graspe's Spot SDK adapter and drives it to a goal; ``bench spot-rtt`` times the
command round trip against an in-process simulator.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from harness.sim_base import Mode

PASSWORD_ENV = "GRASPE_SPOT_PASSWORD"


def _password(args: argparse.Namespace) -> str:
    from graspe.errors import ParameterError

    password = args.password if args.password is not None else os.environ.get(PASSWORD_ENV, "")
    if not password:
        raise ParameterError(args.command, "password", None, f"give --password or set {PASSWORD_ENV}")
    return str(password)


def _scenario_body_factory(scenario_id: str, mode: Mode, seed: int) -> tuple[Callable[[], Any], str]:
    """The robot at a scenario's start pose in the scenario's world, and a line describing it."""
    from harness.spot_sim.body import world_body
    from scenarios.registry import get_scenario

    scenario = get_scenario(scenario_id)
    x, y, yaw = (float(v) for v in scenario.start)
    world = scenario.build_world()
    note = (
        f"scenario {scenario.id}: {len(world.objects)} objects, start ({x:g}, {y:g}, {yaw:g}), "
        f"goal {tuple(scenario.goal)}"
    )
    return (lambda: world_body(world, mode, seed, (x, y, yaw))), note


def _cmd_spot_sim(args: argparse.Namespace) -> int:
    from harness.spot_sim.server import SpotSimConfig, SpotSimServer

    config = SpotSimConfig(
        username=args.username,
        password=_password(args),
        cert_dir=args.cert_dir,
        host=args.host,
        port=args.port,
        mode=args.mode,
        seed=args.seed,
        allow_remote=args.allow_remote,
        require_estop=not args.no_estop_required,
        clock_offset_s=args.clock_offset,
    )
    factory, note = (
        (None, "flat ground")
        if args.scenario is None
        else _scenario_body_factory(args.scenario, args.mode, args.seed)
    )
    server = SpotSimServer(config, body_factory=factory)
    stop = threading.Event()
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():  # Ctrl-C and SIGTERM end the run cleanly
        previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.start()
        print(f"simulated Spot listening on {server.address} (mode {args.mode}, {note})", flush=True)
        print(f"CA certificate: {server.ca_cert}", flush=True)
        stop.wait(args.duration)
    finally:
        server.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def _parse_goal(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres (got {text!r})") from exc
    return x, y


def _parse_spot(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected HOST:PORT (got {text!r})")
    return host.strip("[]"), int(port)


def _cmd_drive(args: argparse.Namespace) -> int:
    from graspe.robot.drive import GoToGoal, drive_to_goal
    from graspe.robot.spot import SpotBase, SpotConfig

    host, port = args.spot
    config = SpotConfig(
        host=host,
        port=port,
        ca_cert=args.ca,
        username=args.username,
        password=_password(args),
        take_lease=args.take_lease,
    )
    policy = GoToGoal(args.goal, max_speed_mps=args.max_speed)
    with SpotBase(config) as spot:
        start = spot.odometry()
        result = drive_to_goal(
            spot, args.goal, policy=policy, tolerance_m=args.tolerance, timeout_s=args.timeout
        )
    out = {
        "goal": list(args.goal),
        "reached": result.reached,
        "reason": result.reason,
        "start_xy": [round(start.pose.x, 3), round(start.pose.y, 3)],
        "final_xy": [round(result.final.pose.x, 3), round(result.final.pose.y, 3)],
        "distance_to_goal_m": round(result.distance_to_goal_m, 3),
        "path_length_m": round(result.path_length_m, 3),
        "elapsed_s": round(result.elapsed_s, 2),
        "ticks": result.ticks,
        "controller": "go-to-goal",
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{'reached' if result.reached else 'did not reach'} {args.goal} in {out['elapsed_s']} s "
            f"(distance left {out['distance_to_goal_m']} m, path {out['path_length_m']} m)"
        )
    return 0 if result.reached else 1


def _cmd_bench_spot_rtt(args: argparse.Namespace) -> int:
    from harness.spot_sim.bench import bench_command_rtt

    result = bench_command_rtt(samples=args.samples, rate_hz=args.rate, mode=args.mode)
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``spot-sim``, ``drive`` and ``bench spot-rtt``."""
    sim = sub.add_parser("spot-sim", help="serve a simulated Spot that the Spot SDK can drive over gRPC")
    sim.add_argument(
        "--scenario", default=None, help="scenario id: its world and start pose (default: flat ground)"
    )
    sim.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    sim.add_argument("--port", type=int, default=0, help="TCP port (default 0: any free port, printed)")
    sim.add_argument(
        "--cert-dir", required=True, help="folder for the generated CA (DIR/ca.pem) and certificate"
    )
    sim.add_argument("--username", required=True)
    sim.add_argument("--password", default=None, help=f"robot password (or set {PASSWORD_ENV})")
    sim.add_argument("--mode", choices=("legged", "ideal"), default="legged")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a non-loopback --host (anyone who reaches it can command the robot)",
    )
    sim.add_argument(
        "--no-estop-required",
        action="store_true",
        help="start without a required e-stop endpoint (clients without an e-stop can drive)",
    )
    sim.add_argument(
        "--clock-offset",
        type=float,
        default=0.0,
        help="offset of the robot's clock from this machine's [s] (exercises time sync)",
    )
    sim.add_argument(
        "--duration", type=float, default=None, help="serve this long [s] (default: until Ctrl-C)"
    )
    sim.set_defaults(func=_cmd_spot_sim)

    drive = sub.add_parser("drive", help="drive a Spot (real or simulated) to a goal through the Spot SDK")
    drive.add_argument("--spot", type=_parse_spot, required=True, metavar="HOST:PORT")
    drive.add_argument("--ca", default=None, help="CA certificate of the robot (the simulator's DIR/ca.pem)")
    drive.add_argument("--username", required=True)
    drive.add_argument("--password", default=None, help=f"robot password (or set {PASSWORD_ENV})")
    drive.add_argument("--goal", type=_parse_goal, required=True, metavar="X,Y", help="goal in odom [m]")
    drive.add_argument("--tolerance", type=float, default=0.3, help="goal radius [m]")
    drive.add_argument("--max-speed", type=float, default=0.8, help="speed cap [m/s]")
    drive.add_argument("--timeout", type=float, default=120.0, help="give up after [s]")
    drive.add_argument("--take-lease", action="store_true", help="take the lease from another client")
    drive.add_argument("--json", action="store_true", help="print the result as one JSON object")
    drive.set_defaults(func=_cmd_drive)

    rtt = bench.add_parser(
        "spot-rtt", help="command round trip through the Spot SDK to an in-process simulator"
    )
    rtt.add_argument("--samples", type=int, default=200)
    rtt.add_argument("--rate", type=float, default=50.0, help="command rate [Hz]")
    rtt.add_argument("--mode", choices=("legged", "ideal"), default="ideal")
    rtt.add_argument("--json", action="store_true", help="compact JSON")
    rtt.set_defaults(func=_cmd_bench_spot_rtt)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("run through the graspe entry point: graspe spot-sim | drive | bench spot-rtt")
