"""Scenario assertions: the sensor effects and planner behaviour each scenario exists for."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

from graspe.fusion.reliability import image_reliability, point_reliability
from harness.sim_base import SimConfig
from harness.sim_world import SimWorld
from harness.worlds.world import Lighting
from scenarios.registry import get_scenario
from scenarios.runner import run_episode
from scenarios.sweep import EpisodeTask


def _reliabilities(world, start):  # type: ignore[no-untyped-def]
    with SimWorld(world, SimConfig(mode="ideal", start_xy_yaw=start), seed=0) as env:
        env.run_for(0.3)
        obs = env.observe()
    assert obs.camera is not None and obs.lidar is not None
    return image_reliability(obs.camera.image).r_img, point_reliability(obs.lidar).r_point


def test_scenario4_low_light_lowers_r_img_but_not_r_point() -> None:
    """In Scenario 4, r_img falls well below its value in the same world by day; r_point does not fall."""
    scenario = get_scenario("s4-lowlight-v1")
    night = scenario.build_world()
    day = dataclasses.replace(night, lighting=Lighting())
    r_img_night, r_point_night = _reliabilities(night, scenario.start)
    r_img_day, r_point_day = _reliabilities(day, scenario.start)
    assert r_img_night < 0.7 * r_img_day
    assert r_point_night >= 0.9 * r_point_day


@pytest.mark.slow
def test_scenario3_lidar_only_dwa_treats_the_grass_as_a_wall() -> None:
    """The LiDAR-only DWA never walks into Scenario 3's grass band, which lies across the straight line."""
    rec = run_episode(EpisodeTask("s3-grass-v1", "dwa", 0, 0, timeout_s=25.0))
    assert not rec["success"]
    xs = [p[0] for p in rec["trajectory"]]
    assert max(xs) < 8.2  # the band spans x = 8..12


@pytest.mark.slow
def test_scenario2_graspe_keeps_going_while_the_camera_is_occluded() -> None:
    """Walking into Scenario 2's first leaf curtain (x = 6 m) covers much of the lens and r_img falls
    from about 0.9 to below 0.6; GrASPE keeps commanding forward motion while it is low and comes
    out on the far side of the curtain instead of stopping in front of it."""
    rec = run_episode(EpisodeTask("s2-leaves-v1", "graspe", 0, 0, timeout_s=20.0))
    cycles = rec["cycles"]
    clear = [c["r_img"] for c in cycles if c["t"] < 2.0]
    occluded = [c for c in cycles if c["r_img"] is not None and c["r_img"] < 0.6]
    assert min(clear) > 0.85
    assert occluded, "the curtain never occluded the camera"
    moving = [c for c in occluded if c["v"] > 0.05]
    assert len(moving) >= 0.8 * len(occluded)
    last = cycles.index(occluded[-1])
    xs = [p[0] for p in rec["trajectory"]]
    assert max(xs[last:]) > 6.3  # through the curtain (x = 5.85-6.15)


@pytest.mark.slow
def test_scenario4_the_success_term_passes_the_bush_behind_the_grass() -> None:
    """In Scenario 4 the bush just beyond the tall grass (r 0.75 m at (15.0, -1.3)) is seen late and in
    part; under ``tracked-memory-tagged-distance`` the model's scores of the candidates that clip it stay
    above e_th and Q's heading term takes them: graspe-prior-layer drives into it in trial 0. With Q
    counting min(E_hat) (``tracked-memory-tagged-distance-success``) the robot turns by it and reaches
    the goal."""
    def episode(planner: str) -> dict[str, Any]:
        return run_episode(EpisodeTask("s4-lowlight-v1", "graspe-prior-layer", 0, 0, planner=planner))

    gated = episode("tracked-memory-tagged-distance")
    assert not gated["success"] and gated["failure"] == "collision:bush"
    weighted = episode("tracked-memory-tagged-distance-success")
    assert weighted["success"], weighted["failure"]
    # by it, not through it: the body's centre keeps more than its half width (0.3 m with the legs) off
    # the bush's outline all the way past it
    beside = [math.hypot(x - 15.0, y + 1.3) for x, y in weighted["trajectory"] if 14.0 <= x <= 16.0]
    assert beside and min(beside) > 0.75 + 0.3
