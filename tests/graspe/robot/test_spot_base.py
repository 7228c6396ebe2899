"""SpotBase drives the simulated Spot through the unmodified Spot SDK client, and fails clearly."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from graspe.errors import (
    ParameterError,
    SpotAuthError,
    SpotCommandError,
    SpotConnectionError,
    SpotEstopError,
    SpotLeaseError,
    SpotVelocityLimitError,
)
from graspe.interfaces import BaseController, VelocityCommand
from graspe.robot.spot import SpotBase, SpotConfig
from harness.spot_sim.certs import generate_certificates
from harness.spot_sim.inprocess import simulated_spot
from harness.spot_sim.link import TcpLink
from harness.spot_sim.server import SpotSimServer

CLOCK_OFFSET_S = -5000.0  # the robot's clock is far from ours: only time sync makes commands valid


@pytest.fixture
def spot_sim(tmp_path: Path) -> Iterator[tuple[SpotSimServer, SpotConfig]]:
    """A simulated Spot (ideal body) and the adapter settings that reach it."""
    with simulated_spot(tmp_path / "certs", clock_offset_s=CLOCK_OFFSET_S) as pair:
        yield pair


def _wait(predicate: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return bool(predicate())


def _stream(spot: SpotBase, v_x: float, seconds: float, rate_hz: float = 10.0) -> tuple[float, float]:
    """Send v_x at rate_hz for `seconds` (0.6 s expiry); returns local times of the first and last send."""
    first = last = spot.now()
    for i in range(round(seconds * rate_hz)):
        last = spot.now()
        first = last if i == 0 else first
        spot.send(VelocityCommand(v_x, 0.0, 0.0, last + 0.6))
        time.sleep(1.0 / rate_hz)
    return first, last


def _at_rest_from(sim: SpotSimServer, robot_time_s: float) -> bool:
    samples = sim.spot.trace(robot_time_s)
    return bool(samples) and all(s.speed_mps < 0.02 for s in samples)


def test_standard_flow_moves_the_commanded_distance(spot_sim: tuple[SpotSimServer, SpotConfig]) -> None:
    """Connect, e-stop, lease, power on, stand, 10 Hz velocity stream, odometry, safe power off: the
    body covers the commanded distance within 10 % and everything is released at the end."""
    sim, config = spot_sim
    with SpotBase(config) as spot:
        assert isinstance(spot, BaseController)
        start = spot.odometry()
        assert abs(start.stamp_s - spot.now()) < 0.5  # stamped on the local clock despite the offset
        t_first, _ = _stream(spot, 0.5, 1.5)
        t_stop = spot.now()
        spot.stop()
        assert _wait(lambda: sim.spot.at_rest(), 2.0)
        end = spot.odometry()
        commanded = 0.5 * (t_stop - t_first)
        moved = math.hypot(end.pose.x - start.pose.x, end.pose.y - start.pose.y)
        assert moved == pytest.approx(commanded, rel=0.10)
        assert end.stamp_s > start.stamp_s
    assert spot.cleanup_errors == []
    assert not sim.spot.motors_on
    assert sim.spot.leases.holder() is None  # lease returned


def test_robot_comes_to_rest_when_the_client_stops_sending(
    spot_sim: tuple[SpotSimServer, SpotConfig],
) -> None:
    """After the last command's expiry (0.6 s after it was sent) the body is at rest within 0.3 s."""
    sim, config = spot_sim
    with SpotBase(config) as spot:
        _stream(spot, 0.8, 0.7)
        expiry = sim.spot.last_velocity_end_s
        assert expiry is not None
        assert _wait(lambda: sim.spot.clock.now() > expiry + 0.5, 2.0)
        moving = [s for s in sim.spot.trace() if s.robot_s < expiry - 0.1]
        assert moving[-1].speed_mps > 0.7
        assert _at_rest_from(sim, expiry + 0.3)


def test_estop_halts_and_commands_are_refused_until_released(
    spot_sim: tuple[SpotSimServer, SpotConfig],
) -> None:
    """estop() puts the body at rest within 0.5 s; sending and powering on fail with our errors until
    release_estop(), after which the robot powers on, stands and drives again."""
    sim, config = spot_sim
    with SpotBase(config) as spot:
        _stream(spot, 0.8, 0.6)
        t_stop = sim.spot.clock.now()
        spot.estop()
        assert _wait(lambda: sim.spot.clock.now() > t_stop + 0.6, 2.0)
        assert _at_rest_from(sim, t_stop + 0.5)
        with pytest.raises(SpotCommandError, match="motors are off") as err:
            spot.send(VelocityCommand(0.5, 0.0, 0.0, spot.now() + 0.6))
        assert err.value.__cause__ is err.value.cause is not None
        with pytest.raises(SpotEstopError):
            spot.power_on()
        spot.release_estop()
        spot.power_on()
        spot.stand()
        _stream(spot, 0.5, 0.5)
        assert sim.spot.trace()[-1].speed_mps > 0.4
    assert not sim.spot.motors_on


def test_wrong_password_raises_auth_error(spot_sim: tuple[SpotSimServer, SpotConfig]) -> None:
    """Wrong credentials raise SpotAuthError (the SDK's InvalidLoginError chained); the robot stays off."""
    sim, config = spot_sim
    with pytest.raises(SpotAuthError, match="user name or password") as err:
        SpotBase(replace(config, password="wrong")).connect()
    assert type(err.value.__cause__).__name__ == "InvalidLoginError"
    assert not sim.spot.motors_on and sim.spot.at_rest()


def test_wrong_ca_certificate_raises_connection_error(
    spot_sim: tuple[SpotSimServer, SpotConfig], tmp_path: Path
) -> None:
    """A CA that did not sign the robot's certificate fails the TLS handshake: SpotConnectionError."""
    sim, config = spot_sim
    other = generate_certificates(tmp_path / "other-ca")
    t0 = time.monotonic()
    with pytest.raises(SpotConnectionError, match="TLS handshake failed"):
        SpotBase(replace(config, ca_cert=str(other.ca_cert))).connect()
    assert time.monotonic() - t0 < 5.0
    assert not sim.spot.motors_on and sim.spot.at_rest()


def test_lease_held_by_another_client_raises_lease_error(spot_sim: tuple[SpotSimServer, SpotConfig]) -> None:
    """A second adapter cannot acquire the lease the first holds (SpotLeaseError); the robot stays at rest
    and the first client keeps control."""
    sim, config = spot_sim
    with SpotBase(replace(config, client_name="first")) as first:
        with pytest.raises(SpotLeaseError, match="held by another client"):
            SpotBase(replace(config, client_name="second", use_estop=False)).connect()
        assert sim.spot.at_rest() and sim.spot.motors_on
        _stream(first, 0.5, 0.5)
        assert sim.spot.trace()[-1].speed_mps > 0.4


def test_velocity_beyond_limits_raises_and_stops_the_robot(
    spot_sim: tuple[SpotSimServer, SpotConfig],
) -> None:
    """A command beyond the twist limits is not sent: SpotVelocityLimitError names the limits and the
    robot is brought to rest."""
    sim, config = spot_sim
    with SpotBase(config) as spot:
        _stream(spot, 0.8, 0.5)
        t0 = sim.spot.clock.now()
        with pytest.raises(SpotVelocityLimitError, match=r"v_x in \[-0.8, 1.6\]") as err:
            spot.send(VelocityCommand(3.0, 0.0, 0.0, spot.now() + 0.6))
        assert err.value.command == (3.0, 0.0, 0.0)
        time.sleep(0.5)
        assert _at_rest_from(sim, t0 + 0.3)


def test_dropped_connection_stops_the_robot_and_raises(spot_sim: tuple[SpotSimServer, SpotConfig]) -> None:
    """When the link drops mid-stream the next send raises SpotConnectionError, the body is at rest
    within the command expiry + 0.5 s, the e-stop timeout cuts motor power, and close() does not hang."""
    sim, config = spot_sim
    with TcpLink("127.0.0.1", sim.port) as link:
        spot = SpotBase(replace(config, port=link.port, estop_timeout_s=1.0, rpc_timeout_s=1.0)).connect()
        try:
            _stream(spot, 0.8, 0.6)
            link.cut()
            time.sleep(0.2)  # a command already in flight may still land: the last one received counts
            expiry = sim.spot.last_velocity_end_s
            assert expiry is not None
            with pytest.raises(SpotConnectionError):
                spot.send(VelocityCommand(0.8, 0.0, 0.0, spot.now() + 0.6))
            assert _wait(lambda: sim.spot.clock.now() > expiry + 0.7, 2.0)
            # braking from 0.8 m/s after a cut link; 0.5 s leaves room for a command landing during the cut
            assert _at_rest_from(sim, expiry + 0.5)
            assert _wait(lambda: not sim.spot.motors_on, 2.0)  # the e-stop endpoint timed out
        finally:
            t0 = time.monotonic()
            spot.close()
            assert time.monotonic() - t0 < 10.0
    assert spot.cleanup_errors  # the robot could not be reached to power off: recorded, not raised


def test_config_is_validated() -> None:
    """SpotConfig names the offending field."""
    with pytest.raises(ParameterError, match="rpc_timeout_s"):
        SpotConfig(host="127.0.0.1", username="u", password="p", rpc_timeout_s=0.0)
    with pytest.raises(ParameterError, match="port"):
        SpotConfig(host="127.0.0.1", username="u", password="p", port=70000)
    assert "hunter2" not in repr(SpotConfig(host="h", username="u", password="hunter2"))
