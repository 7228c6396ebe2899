"""When a sensor reads and when its reading arrives: period and latency on the simulation clock.

Timing is kept apart from the corruptions (dm_control's update interval and delay are separate from
its corruptor). A sensor is declared on the :class:`~harness.clock.SimClock` with its period, which must
be an integer multiple of the physics step (otherwise :class:`~harness.errors.ClockConfigError`), and
its latency, likewise a whole number of steps (or zero). A reading captured at step k is delivered at
step k + latency; :class:`DelayLine` holds the readings in flight.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

from harness.clock import Period, SimClock

__all__ = ["DelayLine", "SensorSchedule", "declare_sensor"]

T = TypeVar("T")


@dataclass(frozen=True)
class SensorSchedule:
    """A sensor's capture period and latency in physics steps.

    Attributes:
        name: Sensor name on the clock.
        period: The declared capture period.
        latency_steps: Steps from capture to delivery (0: at once).
    """

    name: str
    period: Period
    latency_steps: int


def declare_sensor(clock: SimClock, name: str, period_s: float, latency_s: float) -> SensorSchedule:
    """Declare ``name`` on ``clock`` with its period and latency.

    Raises:
        ClockConfigError: If the period is not a positive integer multiple of the physics step, or
            the latency is neither zero nor such a multiple.
    """
    period = clock.declare(name, period_s)
    latency = 0 if latency_s == 0 else clock.steps_for(f"{name} latency", latency_s)
    return SensorSchedule(name, period, latency)


class DelayLine(Generic[T]):
    """Readings in flight from capture to delivery, oldest first."""

    def __init__(self, latency_steps: int) -> None:
        self.latency_steps = latency_steps
        self._queue: deque[tuple[int, T]] = deque()
        self.latest: T | None = None

    def push(self, step: int, reading: T) -> None:
        """A reading captured at ``step``; it is delivered at ``step + latency_steps``."""
        self._queue.append((step + self.latency_steps, reading))
        self.deliver(step)

    def deliver(self, step: int) -> T | None:
        """Deliver every reading due at or before ``step``; returns the newest delivered reading."""
        while self._queue and self._queue[0][0] <= step:
            self.latest = self._queue.popleft()[1]
        return self.latest

    def __len__(self) -> int:
        return len(self._queue)
