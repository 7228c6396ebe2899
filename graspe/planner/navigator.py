"""The navigation loop of Algorithm 1: observe, plan, shape, command, until the goal or a failure.

Each planner cycle the :class:`Navigator` takes the latest observation from its
:class:`~graspe.interfaces.SensorSource`, asks the planner for a velocity (one call of
:meth:`~graspe.planner.dwa.DWAPlanner.plan`), makes it the target of the ruckig
:class:`~graspe.planner.shaping.CommandStreamer`, and streams shaped, expiring
:class:`~graspe.interfaces.VelocityCommand` s to the :class:`~graspe.interfaces.BaseController` until
the next cycle. Two ways to run it:

* **lockstep** (``mode="lockstep"``): deterministic. Planning takes no robot time; between cycles the
  navigator calls the caller's ``advance(duration_s)`` (the simulator's step function) once per
  command period, for one planner period in all. The same seed gives the same episode bit for bit.
* **real-time** (``mode="realtime"``): the robot's clock runs on its own (a real robot, or a simulation
  stepped by :class:`harness.realtime.RealTimeRunner`). The navigator schedules cycles and command ticks
  on the robot clock and waits with ``wait_until(t_s)``; planning takes real time, and a cycle that
  overruns sends nothing meanwhile, so a stall acts on the robot through command expiry (after
  ``expiry_s`` without a command, the robot stops).

Any exception from the sensors or the planner ends the episode with a stop and a logged failure,
never a crash; the base is always told to stop when an episode ends.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from graspe.errors import ParameterError
from graspe.interfaces import (
    BaseController,
    Observation,
    SensorSource,
    TraversabilityPredictor,
    Twist,
    VelocityCommand,
)
from graspe.planner.dwa import Decision, DWAConfig
from graspe.planner.shaping import SPOT_LIMITS, CommandStreamer, TwistLimits
from graspe.validation import require_positive

logger = logging.getLogger(__name__)

NavigatorMode = Literal["lockstep", "realtime"]


class Planner(Protocol):
    """What the navigator needs of a planner (:class:`~graspe.planner.dwa.DWAPlanner` is one)."""

    config: DWAConfig

    def reset(self) -> None:
        """Forget per-episode state."""
        ...

    @property
    def stalled(self) -> bool:
        """Whether the planner has given up moving (held stopped by its fallback)."""
        ...

    def plan(
        self, observation: Observation, goal_xy: tuple[float, float] | np.ndarray,
        predictor: TraversabilityPredictor | None = None,
    ) -> Decision:
        """One planning cycle."""
        ...


@dataclass(frozen=True)
class CycleRecord:
    """What one navigator cycle saw and did.

    Attributes:
        cycle: Cycle index from 0.
        time_s: Robot-clock time the cycle began [s].
        pose_xy_yaw: Odometry pose of the observation ``(x [m], y [m], yaw [rad])``.
        decision: The planner's decision.
        command: The first command sent after the decision (``None`` if the episode ended instead).
        latency_s: Wall time from asking for the observation to sending that command [s] ("sensor
            data in to velocity out").
        late_s: How late the cycle began against its schedule on the robot clock [s] (0 in lockstep).
    """

    cycle: int
    time_s: float
    pose_xy_yaw: tuple[float, float, float]
    decision: Decision
    command: VelocityCommand | None
    latency_s: float
    late_s: float


@dataclass(frozen=True)
class EpisodeResult:
    """The outcome of :meth:`Navigator.run_episode`.

    Attributes:
        reached: Whether the planner found the goal within d_th.
        time_s: Robot-clock time from the start to the end of the episode [s].
        wall_time_s: Wall time of the episode [s].
        cycles: Planner cycles run.
        failure: Why the episode ended without reaching the goal (``timeout``, the caller's failure
            check, ``planner stalled ...``, ``planner error ...``), or ``None``.
        records: Every cycle's :class:`CycleRecord` (empty when records were not kept).
        goal_xy: The goal in the odometry frame [m].
        start_xy: Position at the start [m].
        final_xy: Position at the end (last odometry read) [m].
        path_length_m: Length of the path through the cycles' odometry positions [m].
        mode: ``lockstep`` or ``realtime``.
        late_cycles: Real-time cycles that began later than one planner period behind schedule.
    """

    reached: bool
    time_s: float
    wall_time_s: float
    cycles: int
    failure: str | None
    records: tuple[CycleRecord, ...]
    goal_xy: tuple[float, float]
    start_xy: tuple[float, float]
    final_xy: tuple[float, float]
    path_length_m: float
    mode: NavigatorMode
    late_cycles: int

    @property
    def mean_latency_s(self) -> float:
        """Mean sensor-in to velocity-out wall time over the recorded cycles [s] (``nan`` if none)."""
        lat = [r.latency_s for r in self.records if r.command is not None]
        return float(np.mean(lat)) if lat else math.nan

    @property
    def inference_rate_hz(self) -> float:
        """``1 / mean_latency_s`` [Hz] (the paper's inference rate)."""
        lat = self.mean_latency_s
        return 1.0 / lat if lat > 0 else math.nan


class Navigator:
    """Algorithm 1's loop around a planner, a base and a sensor source.

    Args:
        base: The robot (:class:`~graspe.interfaces.BaseController`).
        sensors: Where observations come from.
        planner: The planner (its ``config.period_s`` is the cycle period).
        predictor: GrASPE (or another predictor) handed to every plan call; ``None`` for the LiDAR-only
            DWA. One with a ``reset()`` (a model that remembers the drive) is reset at each episode's
            start, as the planner is.
        limits: Twist limits of the command shaping.
        mode: ``lockstep`` or ``realtime``.
        advance: Lockstep: advances the simulation by a duration [s] (required in lockstep).
        wait_until: Real-time: blocks until the robot clock reaches a time [s] (default: sleep in
            small steps while ``base.now()`` is earlier).
        command_period_s: Period of the command stream [s]; the planner period must be an integer
            multiple of it.
        expiry_s: How long each command holds after it is sent [s].
        end_on_stall: End the episode with a failure once the planner's fallback has stopped the robot
            for good (it would otherwise stand until the timeout).
        keep_records: Keep every cycle's record in the result.

    Raises:
        ParameterError: On an inconsistent setup (periods, a missing ``advance`` in lockstep).
    """

    def __init__(
        self,
        base: BaseController,
        sensors: SensorSource,
        planner: Planner,
        predictor: TraversabilityPredictor | None = None,
        limits: TwistLimits = SPOT_LIMITS,
        *,
        mode: NavigatorMode = "lockstep",
        advance: Callable[[float], None] | None = None,
        wait_until: Callable[[float], None] | None = None,
        command_period_s: float = 0.05,
        expiry_s: float = 0.6,
        end_on_stall: bool = True,
        keep_records: bool = True,
    ) -> None:
        name = type(self).__name__
        if mode not in ("lockstep", "realtime"):
            raise ParameterError(name, "mode", mode, "expected 'lockstep' or 'realtime'")
        if mode == "lockstep" and advance is None:
            raise ParameterError(
                name, "advance", advance, "lockstep needs the simulator's advance(duration_s)"
            )
        require_positive(name, "command_period_s", command_period_s)
        require_positive(name, "expiry_s", expiry_s)
        period = planner.config.period_s
        ticks = round(period / command_period_s)
        if ticks < 1 or abs(ticks * command_period_s - period) > 1e-9 * max(1.0, period):
            raise ParameterError(
                name, "command_period_s", command_period_s,
                f"expected a divisor of the planner period {period} s",
            )
        self.base = base
        self.sensors = sensors
        self.planner = planner
        self.predictor = predictor
        self.limits = limits
        self.mode: NavigatorMode = mode
        self.command_period_s = float(command_period_s)
        self.expiry_s = float(expiry_s)
        self.ticks_per_cycle = ticks
        self.end_on_stall = end_on_stall
        self.keep_records = keep_records
        self._advance = advance
        self._wait_until = wait_until if wait_until is not None else self._poll_until

    # -- episode -------------------------------------------------------------------------------------
    def run_episode(
        self,
        goal_xy: tuple[float, float] | np.ndarray,
        timeout_s: float,
        on_cycle: Callable[[CycleRecord], None] | None = None,
        check_failure: Callable[[], str | None] | None = None,
    ) -> EpisodeResult:
        """Drive to ``goal_xy`` (odometry frame) until it is reached, a failure, or ``timeout_s``.

        Args:
            goal_xy: Goal ``(x, y)`` in the odometry frame [m].
            timeout_s: Robot-clock time budget [s].
            on_cycle: Called with each cycle's record after its first command is sent (in real time
                it runs inside the cycle: keep it short).
            check_failure: Called at the start of every cycle; a returned string ends the episode as a
                failure with that reason (collision, fall, stuck: the caller's ground truth). In real
                time it runs on the navigator's thread: read the simulation under the runner's lock.

        Returns:
            The :class:`EpisodeResult`. The base has been told to stop.

        Raises:
            ParameterError: If ``goal_xy`` is not two finite numbers or ``timeout_s`` is not positive.
        """
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(-1)
        if goal.shape != (2,) or not np.isfinite(goal).all():
            raise ParameterError(type(self).__name__, "goal_xy", goal_xy, "expected two finite numbers [m]")
        require_positive(type(self).__name__, "timeout_s", timeout_s)
        goal_t = (float(goal[0]), float(goal[1]))
        period = self.planner.config.period_s
        self.planner.reset()
        forget = getattr(self.predictor, "reset", None)  # a predictor that remembers the drive forgets it
        if callable(forget):
            forget()
        streamer = CommandStreamer(self.base, self.limits, self.command_period_s, self.expiry_s)
        start_odom = self.base.odometry()
        streamer.shaper.reset(self._start_twist(start_odom.twist))
        t_start = self.base.now()
        wall_start = time.perf_counter()
        start_xy = (float(start_odom.pose.x), float(start_odom.pose.y))
        last_xy = start_xy
        path = 0.0
        records: list[CycleRecord] = []
        reached = False
        failure: str | None = None
        cycle = 0
        late_cycles = 0
        schedule = t_start
        last_tick_t = t_start
        try:
            while True:
                now = self.base.now()
                if now - t_start >= timeout_s:
                    failure = "timeout"
                    break
                if check_failure is not None:
                    reason = check_failure()
                    if reason:
                        failure = str(reason)
                        break
                late = 0.0
                if self.mode == "realtime":
                    late = max(0.0, now - schedule)
                    if late > period:  # behind by more than a cycle: start the schedule afresh
                        late_cycles += 1
                        schedule = now
                w0 = time.perf_counter()
                try:
                    observation = self.sensors.observe()
                    decision = self.planner.plan(observation, goal_t, self.predictor)
                except Exception as exc:  # the loop's safety boundary: stop, log, report
                    logger.exception("planner cycle %d failed; stopping the robot", cycle)
                    failure = f"planner error: {type(exc).__name__}: {exc}"
                    break
                pose = observation.odometry.pose
                xy = (float(pose.x), float(pose.y))
                if all(math.isfinite(c) for c in xy):
                    path += math.hypot(xy[0] - last_xy[0], xy[1] - last_xy[1])
                    last_xy = xy
                pose_t = (xy[0], xy[1], float(pose.yaw))
                if decision.mode == "goal_reached":
                    reached = True
                    self._record(records, on_cycle, CycleRecord(
                        cycle, now, pose_t, decision, None, time.perf_counter() - w0, late))
                    cycle += 1
                    break
                streamer.set_target(decision.twist)
                if self.mode == "lockstep":
                    first = streamer.tick()
                    latency = time.perf_counter() - w0
                    self._record(records, on_cycle, CycleRecord(
                        cycle, now, pose_t, decision, first, latency, 0.0))
                    assert self._advance is not None
                    self._advance(self.command_period_s)
                    for _ in range(self.ticks_per_cycle - 1):
                        streamer.tick()
                        self._advance(self.command_period_s)
                else:
                    last_tick_t = self._catch_up(streamer, last_tick_t, decision.twist)
                    first = streamer.tick()
                    latency = time.perf_counter() - w0
                    self._record(records, on_cycle, CycleRecord(
                        cycle, now, pose_t, decision, first, latency, late))
                    for k in range(1, self.ticks_per_cycle):
                        self._wait_until(schedule + k * self.command_period_s)
                        last_tick_t = self._catch_up(streamer, last_tick_t, decision.twist)
                        streamer.tick()
                    schedule += period
                    self._wait_until(schedule)
                cycle += 1
                if self.end_on_stall and self.planner.stalled:
                    failure = (
                        f"planner stalled: no candidate passed for {decision.fallback_cycles} cycles"
                    )
                    break
        finally:
            self._stop_base()
        final = self._final_xy(last_xy)
        return EpisodeResult(
            reached=reached,
            time_s=self.base.now() - t_start,
            wall_time_s=time.perf_counter() - wall_start,
            cycles=cycle,
            failure=None if reached else failure,
            records=tuple(records),
            goal_xy=goal_t,
            start_xy=start_xy,
            final_xy=final,
            path_length_m=path + math.hypot(final[0] - last_xy[0], final[1] - last_xy[1]),
            mode=self.mode,
            late_cycles=late_cycles,
        )

    # -- internals -----------------------------------------------------------------------------------
    def _record(
        self, records: list[CycleRecord], on_cycle: Callable[[CycleRecord], None] | None, record: CycleRecord
    ) -> None:
        if self.keep_records:
            records.append(record)
        if on_cycle is not None:
            on_cycle(record)

    def _start_twist(self, twist: Twist) -> Twist:
        """The measured twist, within the shaping limits (a non-finite one counts as rest)."""
        if not twist.is_finite():
            return Twist()
        lo, hi = self.limits.lower, self.limits.upper
        v = np.clip(twist.as_tuple(), lo, hi)
        return Twist(float(v[0]), float(v[1]), float(v[2]))

    def _catch_up(self, streamer: CommandStreamer, last_tick_t: float, target: Twist) -> float:
        """Real-time: bring the shaped profile to the robot clock before the next tick.

        The profile advances one command period per tick. After a late tick it is advanced by the
        missed periods; after a gap longer than the expiry (the robot has stopped on its own) it
        restarts from the measured twist, so the stream resumes from where the robot really is.
        """
        now = self.base.now()
        gap = now - last_tick_t
        if gap > self.expiry_s:
            streamer.shaper.reset(self._start_twist(self.base.odometry().twist))
            streamer.set_target(target)
        else:
            missed = math.floor(gap / self.command_period_s + 1e-9) - 1
            for _ in range(max(0, missed)):
                streamer.shaper.step()
        return now

    def _poll_until(self, t_s: float) -> None:
        """Default real-time wait: sleep in small steps until ``base.now() >= t_s``."""
        while True:
            remaining = t_s - self.base.now()
            if remaining <= 0:
                return
            time.sleep(min(remaining, 0.002))

    def _stop_base(self) -> None:
        try:
            self.base.stop()
        except Exception:  # stopping is best effort at the end of an episode; never mask the result
            logger.exception("base.stop() failed at the end of an episode")

    def _final_xy(self, fallback: tuple[float, float]) -> tuple[float, float]:
        try:
            pose = self.base.odometry().pose
        except Exception:
            logger.exception("odometry failed at the end of an episode")
            return fallback
        xy = (float(pose.x), float(pose.y))
        return xy if all(math.isfinite(c) for c in xy) else fallback


__all__ = ["CycleRecord", "EpisodeResult", "Navigator", "NavigatorMode", "Planner"]
