"""The time-sync service's bookkeeping: per-client clock identifiers and skew estimates.

A client calls ``TimeSyncUpdate`` repeatedly, each time sending the four stamps of its previous round
trip: client send ``t1`` (client clock), server receive ``t2`` and server reply ``t3`` (robot clock),
client receive ``t4`` (client clock). As in NTP,

    round trip = (t4 - t1) - (t3 - t2),      skew = ((t2 - t1) + (t3 - t4)) / 2,

where ``skew`` is robot clock minus client clock (the SDK converts a local time to robot time as
``local + skew``). The best estimate is the one with the shortest round trip among the latest
samples; a clock counts as synchronised after ``samples_needed`` round trips. Robot-command requests
carry the clock identifier, and a velocity command from an unsynchronised clock is refused.
"""

from __future__ import annotations

import itertools
import threading
from collections import deque
from dataclasses import dataclass, field

from bosdyn.api import time_sync_pb2

from harness.spot_sim.robot_clock import from_timestamp, to_duration, to_timestamp


@dataclass(frozen=True)
class SkewEstimate:
    """One round trip's estimate [s]."""

    round_trip_s: float
    skew_s: float


@dataclass
class _ClientClock:
    samples: deque[SkewEstimate] = field(default_factory=lambda: deque(maxlen=10))
    count: int = 0

    def best(self) -> SkewEstimate | None:
        return min(self.samples, key=lambda e: e.round_trip_s) if self.samples else None


class TimeSyncState:
    """Clock identifiers handed out by this robot and their skew estimates.

    Args:
        samples_needed: Round trips before a clock counts as synchronised.
    """

    def __init__(self, samples_needed: int = 3) -> None:
        self.samples_needed = int(samples_needed)
        self._clocks: dict[str, _ClientClock] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def is_synced(self, clock_identifier: str) -> bool:
        """Whether ``clock_identifier`` was handed out here and has enough round trips."""
        with self._lock:
            clock = self._clocks.get(clock_identifier)
            return clock is not None and clock.count >= self.samples_needed

    def update(
        self,
        request: time_sync_pb2.TimeSyncUpdateRequest,
        response: time_sync_pb2.TimeSyncUpdateResponse,
        now_robot_s: float,
    ) -> None:
        """Fill ``response`` (clock identifier, previous estimate, state) for ``request``."""
        state = time_sync_pb2.TimeSyncState
        with self._lock:
            clock_id = request.clock_identifier
            clock = self._clocks.get(clock_id) if clock_id else None
            if clock is None:
                clock_id = f"graspe-sim-clock-{next(self._ids)}"
                clock = self._clocks[clock_id] = _ClientClock()
            elif request.HasField("previous_round_trip"):
                trip = request.previous_round_trip
                stamps = (trip.client_tx, trip.server_rx, trip.server_tx, trip.client_rx)
                if all(s.seconds or s.nanos for s in stamps):
                    t1, t2, t3, t4 = (from_timestamp(s) for s in stamps)
                    estimate = SkewEstimate((t4 - t1) - (t3 - t2), ((t2 - t1) + (t3 - t4)) / 2.0)
                    clock.samples.append(estimate)
                    clock.count += 1
                    response.previous_estimate.round_trip_time.CopyFrom(to_duration(estimate.round_trip_s))
                    response.previous_estimate.clock_skew.CopyFrom(to_duration(estimate.skew_s))
            response.clock_identifier = clock_id
            best = clock.best()
            if best is not None and clock.count >= self.samples_needed:
                response.state.status = state.STATUS_OK
                response.state.best_estimate.round_trip_time.CopyFrom(to_duration(best.round_trip_s))
                response.state.best_estimate.clock_skew.CopyFrom(to_duration(best.skew_s))
                response.state.measurement_time.CopyFrom(to_timestamp(now_robot_s))
            else:
                response.state.status = state.STATUS_MORE_SAMPLES_NEEDED
