"""Real-time mode: a simulation stepped in a background thread so that its clock tracks the wall clock.

:class:`RealTimeRunner` steps any object with ``step()`` and ``now()`` (:class:`~harness.sim_base.SimBase`,
a world simulation) so that ``sim.now()`` follows ``realtime_factor`` times the wall time since
:meth:`RealTimeRunner.start`. A planner on another thread then sees its own latency act on the robot:
while it computes, simulated time passes and its last command runs towards its expiry.

Every access to the simulation from another thread must go through :attr:`RealTimeRunner.lock`; the
wrappers from :meth:`RealTimeRunner.controller` implement graspe's
:class:`~graspe.interfaces.BaseController` (and :class:`~graspe.interfaces.SensorSource` when the
simulation has ``observe()``) with every call under that lock.

When a step takes longer than the wall time it stands for, the simulation falls behind. Behind by more
than ``max_lag_s`` of simulated time, the runner counts an *overrun*, gives up the lost time (the
simulation runs slower than the wall clock for that while, rather than racing to catch up) and carries
on; :meth:`RealTimeRunner.stats` reports the overruns, the time given up and the achieved factor.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol, runtime_checkable

from graspe.interfaces import Observation, Odometry, VelocityCommand
from harness.errors import HarnessError, WorldConfigError

logger = logging.getLogger(__name__)


@runtime_checkable
class Steppable(Protocol):
    """A simulation that advances by one fixed step per call and tells its time."""

    def step(self) -> None:
        """Advance by one physics step."""
        ...

    def now(self) -> float:
        """Simulated time [s]."""
        ...


@dataclass(frozen=True)
class RealTimeStats:
    """How well the simulation kept up with the wall clock.

    Attributes:
        steps: Simulation steps taken by the runner.
        sim_elapsed_s: Simulated time advanced by the runner [s].
        wall_elapsed_s: Wall time since start (until stop, if stopped) [s].
        realtime_factor: The requested factor.
        overruns: Times the simulation fell more than ``max_lag_s`` behind and gave the time up.
        lost_s: Simulated time given up in overruns [s].
        max_lag_s: Largest lag behind the schedule seen [s].
    """

    steps: int
    sim_elapsed_s: float
    wall_elapsed_s: float
    realtime_factor: float
    overruns: int
    lost_s: float
    max_lag_s: float

    @property
    def achieved_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_elapsed_s / self.wall_elapsed_s if self.wall_elapsed_s > 0 else math.nan


class RealTimeError(HarnessError):
    """The simulation thread failed (the original exception is the ``__cause__``)."""


class RealTimeRunner:
    """Steps a simulation in a background thread so that its time tracks the wall clock.

    Args:
        sim: The simulation (``step()`` and ``now()``).
        realtime_factor: Simulated seconds per wall second (1.0: real time).
        max_lag_s: Simulated lag behind the schedule beyond which an overrun is counted and the lost
            time given up [s].

    Use as a context manager (``with RealTimeRunner(base) as runner: ...``) or call :meth:`start` and
    :meth:`stop`. Not restartable: one runner, one run.

    Raises:
        WorldConfigError: If ``realtime_factor`` or ``max_lag_s`` is not a positive number.
    """

    def __init__(self, sim: Steppable, realtime_factor: float = 1.0, *, max_lag_s: float = 0.1) -> None:
        for name, value in (("realtime_factor", realtime_factor), ("max_lag_s", max_lag_s)):
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise WorldConfigError(type(self).__name__, name, value, "expected a finite number > 0")
        self.sim = sim
        self.realtime_factor = float(realtime_factor)
        self.max_lag_s = float(max_lag_s)
        self.lock = threading.RLock()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._sim_time = float(sim.now())
        self._sim_start = self._sim_time
        self._wall_start = math.nan
        self._wall_end = math.nan
        self._steps = 0
        self._overruns = 0
        self._lost_s = 0.0
        self._max_lag_s = 0.0

    # -- lifecycle ---------------------------------------------------------------------------------
    def start(self) -> RealTimeRunner:
        """Start stepping in the background (returns ``self``)."""
        if self._thread is not None:
            raise RealTimeError("RealTimeRunner.start: this runner was started before; make a new one")
        with self.lock:
            self._sim_time = self._sim_start = float(self.sim.now())
        self._wall_start = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="realtime-sim", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> RealTimeStats:
        """Stop stepping and join the thread; re-raise a failure of the simulation thread.

        Raises:
            RealTimeError: If the simulation raised in the thread, or the thread did not end.
        """
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        thread = self._thread
        if thread is not None and thread.is_alive():
            thread.join(timeout_s)
            if thread.is_alive():
                raise RealTimeError(f"the simulation thread did not stop within {timeout_s} s")
        if math.isnan(self._wall_end):
            self._wall_end = time.perf_counter()
        self._raise_if_failed()
        return self.stats()

    @property
    def running(self) -> bool:
        """Whether the simulation thread is stepping."""
        return self._thread is not None and self._thread.is_alive() and not self._stop.is_set()

    def __enter__(self) -> RealTimeRunner:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is None:
            self.stop()
            return
        try:  # an exception is already on its way out: stop cleanly, never mask it
            self.stop()
        except RealTimeError:
            logger.exception("the simulation thread failed as well")

    # -- queries -----------------------------------------------------------------------------------
    def now(self) -> float:
        """Simulated time after the latest step [s] (no lock needed)."""
        return self._sim_time

    def stats(self) -> RealTimeStats:
        """Steps, elapsed times, overruns so far."""
        end = self._wall_end if not math.isnan(self._wall_end) else time.perf_counter()
        wall = 0.0 if math.isnan(self._wall_start) else end - self._wall_start
        return RealTimeStats(
            steps=self._steps,
            sim_elapsed_s=self._sim_time - self._sim_start,
            wall_elapsed_s=wall,
            realtime_factor=self.realtime_factor,
            overruns=self._overruns,
            lost_s=self._lost_s,
            max_lag_s=self._max_lag_s,
        )

    def wait_until(self, sim_time_s: float, timeout_s: float | None = None) -> bool:
        """Block until the simulation reaches ``sim_time_s`` (do not hold :attr:`lock` meanwhile).

        Returns:
            ``True`` when reached, ``False`` on timeout or when the runner stopped first.

        Raises:
            RealTimeError: If the simulation thread failed.
        """
        deadline = None if timeout_s is None else time.perf_counter() + timeout_s
        with self._cond:
            while self._sim_time < sim_time_s - 1e-12:
                if self._error is not None or self._stop.is_set() or self._thread is None:
                    break
                remaining = 0.05 if deadline is None else min(0.05, deadline - time.perf_counter())
                if remaining <= 0:
                    break
                self._cond.wait(remaining)
        self._raise_if_failed()
        return self._sim_time >= sim_time_s - 1e-12

    def wait_for(self, duration_s: float) -> bool:
        """Block until ``duration_s`` of simulated time has passed from now."""
        return self.wait_until(self._sim_time + duration_s)

    def controller(self) -> LockedBase:
        """A BaseController (and SensorSource, when the simulation has ``observe()``) under the lock."""
        if callable(getattr(self.sim, "observe", None)):
            return LockedSensorBase(self)
        return LockedBase(self)

    # -- the stepping thread -----------------------------------------------------------------------
    def _run(self) -> None:
        anchor_wall = self._wall_start
        anchor_sim = self._sim_start
        try:
            while not self._stop.is_set():
                target = anchor_sim + self.realtime_factor * (time.perf_counter() - anchor_wall)
                lag = target - self._sim_time
                if lag < 0:  # ahead of the schedule: sleep until the next step is due
                    self._stop.wait(min(-lag / self.realtime_factor, 0.01))
                    continue
                self._max_lag_s = max(self._max_lag_s, lag)
                if lag > self.max_lag_s:
                    self._overruns += 1
                    self._lost_s += lag
                    anchor_wall, anchor_sim = time.perf_counter(), self._sim_time
                    logger.debug("simulation %.3f s behind the wall clock; time given up", lag)
                with self.lock:
                    self.sim.step()
                    t = float(self.sim.now())
                with self._cond:
                    self._sim_time = t
                    self._steps += 1
                    self._cond.notify_all()
        except BaseException as exc:  # reported to the caller by stop() / wait_until()
            self._error = exc
            logger.exception("the simulation thread failed")
        finally:
            self._wall_end = time.perf_counter()
            with self._cond:
                self._cond.notify_all()

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise RealTimeError(f"the simulation thread failed: {self._error!r}") from self._error


class LockedBase:
    """graspe's BaseController for a simulation stepped by a :class:`RealTimeRunner`.

    Every call takes the runner's lock, so it never interleaves with a simulation step.
    """

    def __init__(self, runner: RealTimeRunner) -> None:
        self.runner = runner
        self._sim = runner.sim

    def now(self) -> float:
        """Simulated time [s] (the robot's clock)."""
        with self.runner.lock:
            return float(self._sim.now())

    def send(self, command: VelocityCommand) -> None:
        """Send a velocity command to the simulated base."""
        with self.runner.lock:
            self._sim.send(command)  # type: ignore[attr-defined]

    def odometry(self) -> Odometry:
        """The simulated base's odometry."""
        with self.runner.lock:
            return self._sim.odometry()  # type: ignore[attr-defined]

    def stop(self) -> None:
        """Bring the simulated base to a stop."""
        with self.runner.lock:
            self._sim.stop()  # type: ignore[attr-defined]


class LockedSensorBase(LockedBase):
    """A :class:`LockedBase` that is also graspe's SensorSource (the simulation has ``observe()``)."""

    def observe(self) -> Observation:
        """The simulation's latest observation, assembled under the lock."""
        with self.runner.lock:
            return self._sim.observe()  # type: ignore[attr-defined]


__all__ = [
    "LockedBase",
    "LockedSensorBase",
    "RealTimeError",
    "RealTimeRunner",
    "RealTimeStats",
    "Steppable",
]
