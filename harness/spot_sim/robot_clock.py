"""The simulated robot's own clock, and protobuf time conversions.

Spot's API speaks the robot's system clock (epoch seconds in ``google.protobuf.Timestamp``): a
client learns the skew between its clock and the robot's by time sync and converts every end time it
sends. The simulated robot's clock is

    t_robot = t_robot0 + (monotonic() - monotonic0),   t_robot0 = time.time() + offset_s at start,

an epoch clock that never jumps, with an optional deliberate ``offset_s`` so that a client which
forgets time sync fails as it would on a real robot. The simulation is stepped in real time beside
it; an end time becomes a body command expiry by the time it leaves: ``t_sim_now + (t_end - t_robot_now)``.
"""

from __future__ import annotations

import time

from google.protobuf.duration_pb2 import Duration
from google.protobuf.timestamp_pb2 import Timestamp


class RobotClock:
    """The robot's clock (epoch seconds, robot time).

    Args:
        offset_s: Deliberate offset of the robot's clock from this machine's wall clock [s].
    """

    def __init__(self, offset_s: float = 0.0) -> None:
        self.offset_s = float(offset_s)
        self._mono0 = time.monotonic()
        self.robot_time0_s = time.time() + self.offset_s

    def now(self) -> float:
        """Robot time now [s since the epoch, robot clock]."""
        return self.robot_time0_s + (time.monotonic() - self._mono0)


def to_timestamp(seconds: float) -> Timestamp:
    """A ``Timestamp`` proto of ``seconds`` since the epoch (nanosecond resolution)."""
    nanos_total = round(seconds * 1e9)
    return Timestamp(seconds=nanos_total // 1_000_000_000, nanos=nanos_total % 1_000_000_000)


def from_timestamp(stamp: Timestamp) -> float:
    """Seconds since the epoch of a ``Timestamp`` proto."""
    return stamp.seconds + stamp.nanos * 1e-9


def to_duration(seconds: float) -> Duration:
    """A ``Duration`` proto of ``seconds`` (may be negative)."""
    nanos_total = round(seconds * 1e9)
    sec = int(nanos_total / 1_000_000_000)  # truncates towards zero, as Duration wants
    return Duration(seconds=sec, nanos=nanos_total - sec * 1_000_000_000)


def from_duration(duration: Duration) -> float:
    """Seconds of a ``Duration`` proto."""
    return duration.seconds + duration.nanos * 1e-9
