"""One clock for the whole simulation: integer physics steps and declared periods.

Time is counted in physics steps, so a period is an exact integer number of steps and the
simulated time ``step * physics_dt_s`` never accumulates rounding drift. Every rate in the
simulation (gait control, command stream, each sensor) is declared here; a period that is not a
positive integer multiple of the physics step is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from harness.errors import ClockConfigError

_REL_TOL = 1e-9


@dataclass(frozen=True)
class Period:
    """A declared periodic activity.

    Attributes:
        name: What runs at this period.
        steps: Period in physics steps.
        offset: Phase offset in physics steps (``0 <= offset < steps``).
    """

    name: str
    steps: int
    offset: int = 0


class SimClock:
    """The simulation clock.

    Args:
        physics_dt_s: The physics step [s].

    Raises:
        ClockConfigError: If ``physics_dt_s`` is not a finite positive number.
    """

    def __init__(self, physics_dt_s: float) -> None:
        if not (math.isfinite(physics_dt_s) and physics_dt_s > 0):
            raise ClockConfigError("physics", physics_dt_s, physics_dt_s)
        self.physics_dt_s = float(physics_dt_s)
        self.step_count = 0
        self._periods: dict[str, Period] = {}

    def steps_for(self, name: str, period_s: float) -> int:
        """The number of physics steps in ``period_s``; raises unless it is a positive integer."""
        if not math.isfinite(period_s) or period_s <= 0:
            raise ClockConfigError(name, period_s, self.physics_dt_s)
        ratio = period_s / self.physics_dt_s
        steps = round(ratio)
        if steps < 1 or abs(ratio - steps) > _REL_TOL * max(1.0, ratio):
            raise ClockConfigError(name, period_s, self.physics_dt_s)
        return steps

    def declare(self, name: str, period_s: float, offset_s: float = 0.0) -> Period:
        """Declare a periodic activity; returns its :class:`Period`.

        Raises:
            ClockConfigError: If the period (or offset) is not an integer multiple of the step, or
                ``name`` was declared before with another period.
        """
        steps = self.steps_for(name, period_s)
        offset = 0 if offset_s == 0 else self.steps_for(f"{name} offset", offset_s) % steps
        period = Period(name, steps, offset)
        previous = self._periods.get(name)
        if previous is not None and previous != period:
            raise ClockConfigError(name, period_s, self.physics_dt_s)
        self._periods[name] = period
        return period

    def period(self, name: str) -> Period:
        """The declared period called ``name``."""
        return self._periods[name]

    @property
    def periods(self) -> dict[str, Period]:
        """All declared periods by name (a copy)."""
        return dict(self._periods)

    @property
    def time_s(self) -> float:
        """Simulated time [s]."""
        return self.step_count * self.physics_dt_s

    def due(self, period: Period) -> bool:
        """Whether ``period``'s activity runs at the current step."""
        return (self.step_count - period.offset) % period.steps == 0

    def advance(self) -> None:
        """Count one physics step."""
        self.step_count += 1

    def steps_until(self, time_s: float) -> int:
        """Physics steps from now until ``time_s`` (rounded to the nearest step, at least 0)."""
        return max(0, round(time_s / self.physics_dt_s) - self.step_count)
