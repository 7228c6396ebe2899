"""Properties of the navigator loop (Algorithm 1) on the real simulated base, lockstep and real time."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from planner_fakes import Cylinder, FakePredictor, OdometrySensors, constant_e, empty_scan, posts_scan

from graspe.errors import ParameterError
from graspe.interfaces import Observation, Prediction
from graspe.planner.dwa import DWAConfig, DWAPlanner
from graspe.planner.navigator import CycleRecord, Navigator
from harness.realtime import RealTimeRunner
from harness.sim_base import SimBase, SimConfig


def _lockstep(base: SimBase, sensors: OdometrySensors, predictor: object = None, **kw: object) -> Navigator:
    return Navigator(base, sensors, DWAPlanner(), predictor, advance=base.run_for, **kw)  # type: ignore[arg-type]


def _episode(seed: int = 0) -> tuple[object, list[tuple[float, ...]]]:
    with SimBase(SimConfig(mode="ideal", seed=seed)) as base:
        sensors = OdometrySensors(base, lambda odom: empty_scan(odom.stamp_s))
        result = _lockstep(base, sensors).run_episode((5.0, 0.0), timeout_s=20.0)
        trace = [(*r.pose_xy_yaw, r.decision.v_mps, r.decision.w_radps) for r in result.records]
    return result, trace


def test_lockstep_reaches_goal_ahead_and_is_deterministic() -> None:
    """Lockstep, ideal SimBase, empty scan: the DWA reaches a goal 5 m ahead, the same way twice."""
    first, trace_a = _episode()
    second, trace_b = _episode()
    assert first.reached and first.failure is None  # type: ignore[attr-defined]
    assert math.dist(first.final_xy, (5.0, 0.0)) < 0.5 + 0.1  # type: ignore[attr-defined]
    assert trace_a == trace_b
    assert first.cycles == second.cycles and first.time_s == second.time_s  # type: ignore[attr-defined]
    # One cycle per planner period of robot time; normalised path length close to 1.
    assert first.time_s == pytest.approx(first.cycles * 0.1 - 0.1, abs=1e-6)  # type: ignore[attr-defined]
    assert 0.85 < first.path_length_m / 5.0 < 1.05  # type: ignore[attr-defined]
    assert first.records[-1].decision.mode == "goal_reached"  # type: ignore[attr-defined]


def test_commands_sent_are_shaped_and_expire() -> None:
    """Every command sent is finite, within the shaping limits, and expires 0.6 s after it is sent."""
    sent = []
    with SimBase(SimConfig(mode="ideal")) as base:
        original = base.send

        def spy(command: object) -> None:
            sent.append((base.now(), command))
            original(command)  # type: ignore[arg-type]

        base.send = spy  # type: ignore[method-assign]
        sensors = OdometrySensors(base, lambda odom: empty_scan(odom.stamp_s))
        nav = _lockstep(base, sensors)
        nav.run_episode((3.0, 1.0), timeout_s=20.0)
        limits = nav.limits
    assert len(sent) > 20
    for t, cmd in sent:
        assert cmd.expires_at_s == pytest.approx(t + 0.6)
        assert limits.lower[0] <= cmd.v_x <= limits.upper[0] and abs(cmd.w_z) <= limits.upper[2]
    v = np.array([c.v_x for _, c in sent])
    assert np.all(np.abs(np.diff(v)) <= limits.max_a_x_mps2 * 0.05 + 1e-9)  # acceleration-limited


def test_lockstep_avoids_post_on_the_way() -> None:
    """The LiDAR-only DWA goes round a post between start and goal without touching it."""
    post = Cylinder(2.5, 0.1, 0.15, 1.0)
    with SimBase(SimConfig(mode="ideal")) as base:
        sensors = OdometrySensors(base, lambda odom: posts_scan([post], odom))
        clearance: list[float] = []

        def check() -> str | None:
            p = base.odometry().pose
            clearance.append(math.hypot(p.x - post.x, p.y - post.y) - post.radius)
            return "collision" if clearance[-1] < 0.25 else None  # half the body width

        result = _lockstep(base, sensors).run_episode((5.0, 0.0), timeout_s=30.0, check_failure=check)
    assert result.reached, result.failure
    assert min(clearance) > 0.25


def test_graspe_path_reaches_goal_with_fake_predictor() -> None:
    """With a predictor the navigator calls it once per cycle and reaches the goal."""
    predictor = FakePredictor(constant_e(0.9), r_point=0.2)
    with SimBase(SimConfig(mode="ideal")) as base:
        sensors = OdometrySensors(base, lambda odom: empty_scan(odom.stamp_s))
        result = _lockstep(base, sensors, predictor).run_episode((4.0, -2.0), timeout_s=30.0)
    assert result.reached
    assert len(predictor.calls) == result.cycles - 1  # the goal-reached cycle needs no prediction
    assert all(not r.decision.lidar_trusted for r in result.records[:-1])


class _ExplodingPredictor:
    """Fails on its third call."""

    def __init__(self) -> None:
        self.calls = 0

    def predict(self, observation: Observation, candidates: np.ndarray) -> Prediction:
        self.calls += 1
        if self.calls == 3:
            raise RuntimeError("GNN out of memory")
        return Prediction(np.full((candidates.shape[0], 10), 0.9, np.float32), 0.5, 0.5, {})


def test_planner_exception_stops_robot_and_reports_failure() -> None:
    """An exception inside a cycle ends the episode with a stop and a failure reason, not a crash."""
    with SimBase(SimConfig(mode="ideal")) as base:
        sensors = OdometrySensors(base, lambda odom: empty_scan(odom.stamp_s))
        result = _lockstep(base, sensors, _ExplodingPredictor()).run_episode((5.0, 0.0), timeout_s=10.0)
        assert base.active_command() is None  # stopped
        base.run_for(1.0)
        assert abs(base.odometry().twist.v_x) < 1e-6
    assert not result.reached and result.cycles == 2
    assert result.failure is not None and "RuntimeError" in result.failure and "GNN" in result.failure


def test_failure_check_and_timeout_end_episode() -> None:
    """A reason from check_failure ends the episode with it; without one the robot-clock timeout does."""
    with SimBase(SimConfig(mode="ideal")) as base:
        sensors = OdometrySensors(base, lambda odom: empty_scan(odom.stamp_s))
        nav = _lockstep(base, sensors)
        result = nav.run_episode((50.0, 0.0), 30.0, check_failure=lambda: "fell" if base.now() > 1 else None)
        assert result.failure == "fell" and not result.reached and 1.0 < result.time_s <= 1.2
        t0 = base.now()
        timed_out = nav.run_episode((50.0, 0.0), 2.0)
        assert timed_out.failure == "timeout" and timed_out.time_s == pytest.approx(2.0, abs=0.11)
        assert base.now() - t0 == pytest.approx(timed_out.time_s)


def test_stalled_planner_ends_episode() -> None:
    """When nothing ever passes e_th the robot turns for N cycles, then the episode ends as stalled."""
    planner = DWAPlanner(DWAConfig(fallback_max_cycles=5))
    with SimBase(SimConfig(mode="ideal")) as base:
        sensors = OdometrySensors(base, lambda odom: empty_scan(odom.stamp_s))
        nav = Navigator(base, sensors, planner, FakePredictor(constant_e(0.1)), advance=base.run_for)
        seen: list[CycleRecord] = []
        result = nav.run_episode((5.0, 0.0), 20.0, on_cycle=seen.append)
    assert result.failure is not None and result.failure.startswith("planner stalled")
    assert [r.decision.mode for r in seen] == ["fallback_turn"] * 5 + ["fallback_stop"]
    assert seen == list(result.records)


def test_navigator_rejects_inconsistent_setup() -> None:
    """Lockstep without advance, or a command period that does not divide the planner period, is refused."""
    with SimBase(SimConfig(mode="ideal")) as base:
        sensors = OdometrySensors(base)
        with pytest.raises(ParameterError, match="advance"):
            Navigator(base, sensors, DWAPlanner(), mode="lockstep")
        with pytest.raises(ParameterError, match="command_period_s"):
            Navigator(base, sensors, DWAPlanner(), advance=base.run_for, command_period_s=0.03)
        with pytest.raises(ParameterError, match="goal_xy"):
            Navigator(base, sensors, DWAPlanner(), advance=base.run_for).run_episode((math.nan, 0.0), 1.0)


# -- real time --------------------------------------------------------------------------------------
def test_realtime_navigation_reaches_goal() -> None:
    """In real time (SimBase stepped against the wall clock) the navigator reaches a goal 2 m ahead."""
    with SimBase(SimConfig(mode="ideal")) as base, RealTimeRunner(base) as runner:
        ctrl = runner.controller()
        sensors = OdometrySensors(ctrl, lambda odom: empty_scan(odom.stamp_s))
        nav = Navigator(ctrl, sensors, DWAPlanner(), mode="realtime", wait_until=runner.wait_until)
        result = nav.run_episode((2.0, 0.0), timeout_s=10.0)
    assert result.reached and result.mode == "realtime"
    assert result.wall_time_s == pytest.approx(result.time_s, rel=0.1)
    assert result.late_cycles <= 2  # tolerate a scheduling hiccup on a loaded machine
    assert result.inference_rate_hz > 10.0


class _StallingPredictor:
    """Passes everything, but its fifteenth call takes 1.8 s of wall time; it reads the speed around it."""

    def __init__(self, base: object) -> None:
        self.base = base
        self.calls = 0
        self.speeds: tuple[float, float] | None = None

    def predict(self, observation: Observation, candidates: np.ndarray) -> Prediction:
        self.calls += 1
        if self.calls == 15:
            before = self.base.odometry().twist.v_x  # type: ignore[attr-defined]
            time.sleep(1.8)  # > expiry 0.6 s + braking from 1 m/s (about 0.9 s)
            self.speeds = (before, self.base.odometry().twist.v_x)  # type: ignore[attr-defined]
        return Prediction(np.full((candidates.shape[0], 10), 0.9, np.float32), 0.5, 0.2, {})


def test_realtime_stall_lets_commands_expire() -> None:
    """A planner stall longer than the expiry halts the robot in real time; the navigator then resumes."""
    with SimBase(SimConfig(mode="ideal")) as base, RealTimeRunner(base) as runner:
        ctrl = runner.controller()
        sensors = OdometrySensors(ctrl, lambda odom: empty_scan(odom.stamp_s))
        predictor = _StallingPredictor(ctrl)
        nav = Navigator(ctrl, sensors, DWAPlanner(), predictor, mode="realtime", wait_until=runner.wait_until)
        result = nav.run_episode((4.0, 0.0), timeout_s=15.0)
    assert result.reached
    assert predictor.speeds is not None
    before, after = predictor.speeds
    assert before > 0.5 and abs(after) < 0.02  # the last command expired during the stall
    stalled = next(r for r in result.records if r.latency_s > 1.0)
    following = result.records[stalled.cycle + 1]
    assert following.time_s - stalled.time_s > 1.5  # robot time went on meanwhile (1.8 s stall)
    assert result.late_cycles >= 1
