"""Properties of the real-time runner: wall-clock tracking, command expiry in real time, clean shutdown."""

from __future__ import annotations

import math
import threading
import time

import pytest

from graspe.interfaces import BaseController, SensorSource, Twist, VelocityCommand
from graspe.planner.shaping import CommandStreamer
from harness.errors import WorldConfigError
from harness.realtime import LockedBase, RealTimeError, RealTimeRunner
from harness.sim_base import SimBase, SimConfig


class _SlowSim:
    """A simulation whose 10 ms step takes 20 ms of wall time: it cannot keep up."""

    def __init__(self) -> None:
        self.steps = 0

    def step(self) -> None:
        time.sleep(0.02)
        self.steps += 1

    def now(self) -> float:
        return self.steps * 0.01


class _FailingSim(_SlowSim):
    """A simulation that raises on its fifth step."""

    def step(self) -> None:
        if self.steps == 4:
            raise RuntimeError("physics blew up")
        self.steps += 1


class _ObservingSim(_SlowSim):
    """A simulation that can also assemble observations (a SensorSource)."""

    def observe(self) -> object:
        return ("observation", self.now())


def test_sim_time_tracks_wall_time() -> None:
    """Simulated time never runs ahead of the wall clock, and keeps it within a few percent unless the
    runner reports that it fell behind (on a loaded machine)."""
    with SimBase(SimConfig(mode="ideal")) as base, RealTimeRunner(base) as runner:
        t0_sim, t0_wall = runner.now(), time.perf_counter()
        time.sleep(1.5)
        sim, wall = runner.now() - t0_sim, time.perf_counter() - t0_wall
        stats = runner.stats()
    assert sim / wall <= 1.05
    if stats.overruns == 0:
        assert sim / wall == pytest.approx(1.0, rel=0.05)
        assert stats.achieved_factor == pytest.approx(1.0, rel=0.05)
    else:
        assert stats.lost_s > 0.0 or stats.max_lag_s > 0.0


def test_realtime_factor_scales_sim_time() -> None:
    """A real-time factor of 2 advances simulated time twice as fast as the wall clock."""
    with SimBase(SimConfig(mode="ideal")) as base, RealTimeRunner(base, realtime_factor=2.0) as runner:
        t0_sim, t0_wall = runner.now(), time.perf_counter()
        time.sleep(1.0)
        ratio = (runner.now() - t0_sim) / (time.perf_counter() - t0_wall)
        stats = runner.stats()
    assert ratio <= 2.1
    if stats.overruns == 0:  # a loaded machine may not keep twice real time; the runner then says so
        assert ratio == pytest.approx(2.0, rel=0.05)


def test_stopped_command_stream_halts_base_within_expiry() -> None:
    """When the command stream stops, the base comes to rest within expiry + braking + 0.3 s of wall time."""
    with SimBase(SimConfig(mode="ideal")) as base, RealTimeRunner(base) as runner:
        ctrl = runner.controller()
        streamer = CommandStreamer(ctrl, period_s=0.05, expiry_s=0.6)
        streamer.set_target(Twist(0.3, 0.0, 0.0))
        for k in range(1, 31):  # 1.5 s of commands at 20 Hz
            streamer.tick()
            runner.wait_until(k * 0.05)
        assert ctrl.odometry().twist.v_x == pytest.approx(0.3, abs=0.02)
        last_sent = time.perf_counter()
        while True:
            with runner.lock:
                moving = abs(base.robot_shaper.current.v_x) > 1e-6 or abs(base.odometry().twist.v_x) > 1e-3
            halted_after = time.perf_counter() - last_sent
            if not moving or halted_after > 3.0:
                break
            time.sleep(0.005)
    limits = base.config.limits
    braking = 0.3 / limits.max_a_x_mps2 + limits.max_a_x_mps2 / limits.max_j_x_mps3  # [s], as ruckig
    assert not moving
    assert halted_after <= 0.6 + braking + 0.3
    assert halted_after >= 0.6  # it keeps walking until the last command expires


def test_locked_wrappers_implement_graspe_protocols() -> None:
    """The wrapper is a BaseController, and also a SensorSource exactly when the simulation can observe."""
    with SimBase(SimConfig(mode="ideal")) as base:
        plain = RealTimeRunner(base).controller()
    assert isinstance(plain, BaseController) and isinstance(plain, LockedBase)
    assert not isinstance(plain, SensorSource)
    observing = RealTimeRunner(_ObservingSim()).controller()
    assert isinstance(observing, BaseController) and isinstance(observing, SensorSource)


def test_wrapper_calls_wait_for_the_step_lock() -> None:
    """A call through the wrapper waits while another thread holds the runner's lock."""
    with SimBase(SimConfig(mode="ideal")) as base, RealTimeRunner(base) as runner:
        ctrl = runner.controller()
        done = threading.Event()
        with runner.lock:
            t = threading.Thread(target=lambda: (ctrl.send(VelocityCommand(0.1, 0, 0, 10.0)), done.set()))
            t.start()
            time.sleep(0.1)
            assert not done.is_set()
        t.join(1.0)
        assert done.is_set()


def test_overruns_reported_when_sim_cannot_keep_up() -> None:
    """A simulation slower than real time reports overruns and an achieved factor below 1."""
    runner = RealTimeRunner(_SlowSim(), max_lag_s=0.05)
    with runner:
        time.sleep(0.6)
    stats = runner.stats()
    assert stats.overruns >= 1
    assert stats.lost_s > 0
    assert stats.achieved_factor == pytest.approx(0.5, abs=0.15)


def test_stop_joins_thread_and_is_idempotent() -> None:
    """stop() ends the stepping thread promptly; a second stop() is harmless and time no longer moves."""
    with SimBase(SimConfig(mode="ideal")) as base:
        runner = RealTimeRunner(base).start()
        time.sleep(0.2)
        t = time.perf_counter()
        runner.stop()
        assert time.perf_counter() - t < 0.5
        assert not runner.running
        frozen = base.now()
        time.sleep(0.1)
        runner.stop()
        assert base.now() == frozen


def test_simulation_failure_is_raised_on_stop() -> None:
    """An exception inside the simulation thread surfaces as RealTimeError from wait_until and stop."""
    runner = RealTimeRunner(_FailingSim()).start()
    with pytest.raises(RealTimeError) as err:
        runner.wait_until(10.0, timeout_s=2.0)
    assert isinstance(err.value.__cause__, RuntimeError)
    with pytest.raises(RealTimeError):
        runner.stop()


def test_wait_until_returns_when_reached() -> None:
    """wait_until blocks until the simulated time is reached and returns True."""
    with SimBase(SimConfig(mode="ideal")) as base, RealTimeRunner(base) as runner:
        target = runner.now() + 0.3
        assert runner.wait_until(target, timeout_s=2.0)
        assert runner.now() >= target - 1e-9
        assert not runner.wait_until(runner.now() + 100.0, timeout_s=0.05)


@pytest.mark.parametrize("factor", [0.0, -1.0, math.nan])
def test_bad_realtime_factor_is_refused(factor: float) -> None:
    """A real-time factor that is not a positive number raises an error naming the field."""
    with pytest.raises(WorldConfigError, match="realtime_factor"):
        RealTimeRunner(_SlowSim(), realtime_factor=factor)
