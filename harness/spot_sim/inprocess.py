"""A simulated Spot in this process, with the adapter settings that reach it (tests, benchmarks).

``with simulated_spot(tmp_dir) as (server, spot_config): SpotBase(spot_config)...`` starts a server on
a free loopback port with quick robot timings and yields the :class:`~graspe.robot.spot.SpotConfig`
that connects to it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from collections.abc import Iterator
from typing import Any

from graspe.robot.spot import SpotConfig
from harness.spot_sim.robot import SimSpotParams
from harness.spot_sim.server import BodyFactory, SpotSimConfig, SpotSimServer

QUICK_TIMINGS = SimSpotParams(power_on_s=0.05, stand_up_s=0.05, sit_down_s=0.05)
"""Power-on, stand-up and sit-down of 0.05 s each: a quick robot for tests and benchmarks."""


@contextlib.contextmanager
def simulated_spot(
    cert_dir: str | os.PathLike[str],
    *,
    username: str = "graspe",
    password: str = "graspe-sim-password",
    body_factory: BodyFactory | None = None,
    client: dict[str, Any] | None = None,
    **server: Any,
) -> Iterator[tuple[SpotSimServer, SpotConfig]]:
    """Start a simulated Spot (``ideal`` mode, quick timings unless overridden) and stop it after.

    Args:
        cert_dir: Folder for the generated certificates.
        username: Robot account user name.
        password: Its password.
        body_factory: Body of the robot (default: flat ground).
        client: Overrides of the yielded :class:`SpotConfig` fields.
        **server: Overrides of :class:`SpotSimConfig` fields.

    Yields:
        The running server and the adapter settings that reach it.
    """
    settings: dict[str, Any] = {"mode": "ideal", "robot": QUICK_TIMINGS}
    settings.update(server)
    config = SpotSimConfig(username=username, password=password, cert_dir=os.fspath(cert_dir), **settings)
    with SpotSimServer(config, body_factory=body_factory) as sim:
        spot_config = SpotConfig(
            host="127.0.0.1",
            port=sim.port,
            ca_cert=str(sim.ca_cert),
            username=username,
            password=password,
            poll_hz=50.0,
        )
        if client:
            spot_config = dataclasses.replace(spot_config, **client)
        yield sim, spot_config
