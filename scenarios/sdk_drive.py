"""The GrASPE navigator driving a scenario through the Spot SDK path, in real time.

One process holds both sides: the simulated Spot (TLS gRPC server, real-time stepping of a ``SimWorld``
with its camera and LiDAR) and the client side (the unmodified bosdyn-client through
:class:`graspe.robot.spot.SpotBase`). Velocity commands travel over gRPC exactly as to a real Spot; the
camera frames and scans, which the simulated Spot does not serve, are read from the same simulation
under the real-time runner's lock (a side channel standing in for the robot's payload sensors).
"""

from __future__ import annotations

import math
import os
from typing import Any

from graspe.interfaces import Observation

__all__ = ["drive_scenario_over_sdk"]


class _LockedSensors:
    """The simulation's SensorSource, read under the real-time runner's lock."""

    def __init__(self, world_sim: Any, server: Any) -> None:
        self.world_sim = world_sim
        self.server = server

    def observe(self) -> Observation:
        with self.server.runner.lock:
            return self.world_sim.observe()


def drive_scenario_over_sdk(scenario_id: str, method: str, cert_dir: str | os.PathLike[str],
                            timeout_s: float = 90.0, mode: str = "ideal", seed: int = 0,
                            models_dir: str | None = None, planner: str = "default",
                            runtime: str = "torch") -> dict[str, Any]:
    """Drive ``scenario_id`` with ``method`` through the Spot SDK in real time; returns a summary.

    ``planner`` names the planner's configuration (:meth:`~graspe.planner.config.DWAConfig.preset`),
    ``runtime`` what runs the model's encoders (``torch`` or ``onnxruntime``).

    Returns:
        ``reached``, ``failure``, ``time_s`` (wall), ``cycles``, ``final_xy``, ``goal``, ``distance_m``
        (true final distance to the goal) and ``rate_hz`` (planner cycles per second).
    """
    from graspe.planner.dwa import DWAConfig, DWAPlanner
    from graspe.planner.navigator import Navigator
    from graspe.robot.spot import SpotBase
    from harness.sensor_models.camera import CameraConfig
    from harness.sim_base import SimConfig
    from harness.sim_world import SimWorld
    from harness.spot_sim.body import WorldBody
    from harness.spot_sim.inprocess import simulated_spot
    from scenarios.registry import get_scenario
    from scenarios.runner import load_predictor

    scenario = get_scenario(scenario_id)
    world = scenario.build_world()
    config = DWAConfig.preset(planner)
    predictor = load_predictor(method, models_dir, runtime=runtime)
    holder: dict[str, Any] = {}

    def factory() -> tuple[WorldBody, Any]:
        sim = SimWorld(world, SimConfig(robot="spot", mode=mode, start_xy_yaw=scenario.start,  # type: ignore[arg-type]
                                        seed=seed),
                       camera=CameraConfig(period_s=0.1, latency_s=0.03), seed=seed,
                       use_camera=predictor is not None)
        holder["sim"] = sim
        return WorldBody(sim), sim.close

    with simulated_spot(cert_dir, body_factory=factory, mode=mode) as (server, spot_config):
        with SpotBase(spot_config) as spot:  # connects: auth, time sync, e-stop, lease, power, stand
            sensors = _LockedSensors(holder["sim"], server)
            nav = Navigator(spot, sensors, DWAPlanner(config), predictor, mode="realtime",
                            keep_records=False)
            result = nav.run_episode(scenario.goal, timeout_s)
            assert server.runner is not None  # running inside the context
            with server.runner.lock:
                p = holder["sim"].true_pose()
    final = (float(p.x), float(p.y))
    return {
        "scenario": scenario_id, "method": method, "planner": planner, "mode": mode,
        "reached": bool(result.reached),
        "failure": result.failure, "time_s": round(result.time_s, 2), "cycles": result.cycles,
        "final_xy": [round(final[0], 3), round(final[1], 3)], "goal": list(scenario.goal),
        "distance_m": round(math.dist(final, scenario.goal), 3),
        "rate_hz": round(result.cycles / max(result.wall_time_s, 1e-9), 2),
    }
