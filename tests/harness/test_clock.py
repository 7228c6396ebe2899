"""Properties of the simulation clock."""

from __future__ import annotations

import pytest

from harness.clock import SimClock
from harness.errors import ClockConfigError


def test_period_must_be_multiple_of_physics_step() -> None:
    """A period that is not an integer multiple of the physics step is refused, naming it."""
    clock = SimClock(0.002)
    assert clock.declare("gait", 0.004).steps == 2
    with pytest.raises(ClockConfigError, match="camera"):
        clock.declare("camera", 1 / 15)


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan")])
def test_non_positive_period_refused(bad: float) -> None:
    """Zero, negative and NaN periods are refused."""
    with pytest.raises(ClockConfigError):
        SimClock(0.002).declare("x", bad)


def test_due_fires_at_period_and_time_has_no_drift() -> None:
    """An activity of period n steps is due every n steps; time is step count times dt."""
    clock = SimClock(0.002)
    lidar = clock.declare("lidar", 0.1)
    fired = []
    for _ in range(1000):
        if clock.due(lidar):
            fired.append(clock.step_count)
        clock.advance()
    assert fired == list(range(0, 1000, 50))
    assert clock.time_s == 1000 * 0.002


def test_redeclaring_with_other_period_refused() -> None:
    """The same name cannot be declared twice with different periods."""
    clock = SimClock(0.001)
    clock.declare("cmd", 0.05)
    clock.declare("cmd", 0.05)
    with pytest.raises(ClockConfigError):
        clock.declare("cmd", 0.1)
