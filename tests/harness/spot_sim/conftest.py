"""Fixtures: a simulated Spot in this process on a free loopback port."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from spot_sim_helpers import CLOCK_OFFSET_S, PASSWORD, USER

from harness.spot_sim.inprocess import simulated_spot
from harness.spot_sim.server import SpotSimServer


@pytest.fixture
def sim(tmp_path: Path) -> Iterator[SpotSimServer]:
    """A simulated Spot (ideal body, robot clock offset by 1000 s) on a free loopback port."""
    with simulated_spot(
        tmp_path / "certs", username=USER, password=PASSWORD, clock_offset_s=CLOCK_OFFSET_S
    ) as (server, _):
        yield server
