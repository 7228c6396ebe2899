"""Safety of the simulated Spot: e-stop, lease ownership, loopback binding, TLS material."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from bosdyn.client.exceptions import LeaseUseError
from bosdyn.client.lease import LeaseClient, ResourceAlreadyClaimedError
from bosdyn.client.power import EstoppedError
from bosdyn.client.robot_command import NotPoweredOnError
from cryptography import x509
from spot_sim_helpers import PASSWORD, USER, Driver, sdk_robot, wait_until

from harness.spot_sim.certs import generate_certificates
from harness.spot_sim.errors import RemoteBindRefusedError
from harness.spot_sim.server import SpotSimConfig, SpotSimServer, is_loopback
from scenarios.cli import main


@pytest.mark.slow
def test_estop_cut_halts_at_once_and_refuses_commands_until_released(sim: SpotSimServer) -> None:
    """An e-stop CUT stops the body within 0.5 s and cuts power; commands and power-on are refused until
    the stop is released, after which the robot powers on and drives again."""
    robot = sdk_robot(sim)
    driver = Driver(robot)
    try:
        for _ in range(6):
            driver.velocity(1.0)
            time.sleep(0.1)
        t_stop = sim.spot.clock.now()
        driver.estop.stop()
        assert wait_until(lambda: sim.spot.clock.now() > t_stop + 0.6, 2.0)
        after = sim.spot.trace(t_stop + 0.5)
        assert after and all(s.speed_mps < 0.02 and not s.motors_on for s in after)
        with pytest.raises(NotPoweredOnError):
            driver.velocity(0.5)
        with pytest.raises(EstoppedError):
            robot.power_on(timeout_sec=2, update_frequency=50)
        driver.estop.allow()
        robot.power_on(timeout_sec=5, update_frequency=50)
        from bosdyn.client.robot_command import blocking_stand

        blocking_stand(driver.command, timeout_sec=5, update_frequency=50)
        for _ in range(5):
            driver.velocity(0.5)
            time.sleep(0.1)
        assert sim.spot.trace()[-1].speed_mps > 0.4
    finally:
        driver.close()


def test_estop_endpoint_that_stops_checking_in_halts_the_robot(sim: SpotSimServer) -> None:
    """An e-stop endpoint silent past its 0.5 s timeout cuts motor power and halts the body."""
    robot = sdk_robot(sim)
    driver = Driver(robot, estop_timeout_s=0.5)
    try:
        driver.estop.shutdown()  # the check-ins stop; commands still arrive
        t0 = sim.spot.clock.now()
        for _ in range(12):
            try:
                driver.velocity(0.8)
            except NotPoweredOnError:
                break
            time.sleep(0.1)
        assert wait_until(lambda: not sim.spot.motors_on, 2.0)
        cut = next(s for s in sim.spot.trace(t0) if not s.motors_on)
        assert cut.robot_s - t0 < 0.5 + 0.2
        assert wait_until(lambda: sim.spot.clock.now() > cut.robot_s + 0.3, 2.0)
        later = sim.spot.trace(cut.robot_s + 0.05)
        assert later and all(s.speed_mps < 0.02 for s in later)
    finally:
        driver.lease.shutdown()
        robot._shutdown()


def test_lease_held_by_another_client_is_refused_and_a_take_revokes_it(sim: SpotSimServer) -> None:
    """A second client's acquire is refused while the first holds the lease; after a take, the first
    client's commands are refused as using an older lease, and the robot is stopped."""
    first = sdk_robot(sim, name="first")
    driver = Driver(first)
    second = sdk_robot(sim, name="second")
    try:
        for _ in range(4):
            driver.velocity(0.5)
            time.sleep(0.1)
        second_lease = second.ensure_client(LeaseClient.default_service_name)
        with pytest.raises(ResourceAlreadyClaimedError):
            second_lease.acquire()
        assert sim.spot.trace()[-1].speed_mps > 0.4  # the refused acquire changed nothing
        t_take = sim.spot.clock.now()
        second_lease.take()
        with pytest.raises(LeaseUseError):
            driver.velocity(0.5)
        time.sleep(0.4)
        assert all(s.speed_mps < 0.02 for s in sim.spot.trace(t_take + 0.3))
        holder = sim.spot.leases.holder()
        assert holder is not None and holder.client_name.startswith("second")
    finally:
        driver.close()
        second._shutdown()


def test_a_stale_lease_can_be_acquired_by_another_client(tmp_path: Path) -> None:
    """A lease unused for longer than lease_stale_s may be acquired without a take."""
    from harness.spot_sim.inprocess import simulated_spot

    with simulated_spot(tmp_path, username=USER, password=PASSWORD, lease_stale_s=0.3) as (sim, _):
        first, second = sdk_robot(sim, name="first"), sdk_robot(sim, name="second")
        try:
            first.ensure_client(LeaseClient.default_service_name).acquire()
            time.sleep(0.5)
            lease = second.ensure_client(LeaseClient.default_service_name).acquire()
            assert lease.lease_proto.sequence[0] == 2
        finally:
            first._shutdown()
            second._shutdown()


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.0.2.10"])
def test_server_refuses_a_non_loopback_address_without_the_flag(tmp_path: Path, host: str) -> None:
    """A non-loopback listen address is refused before anything starts, unless allow_remote is set."""
    config = SpotSimConfig(username=USER, password=PASSWORD, cert_dir=str(tmp_path), host=host)
    with pytest.raises(RemoteBindRefusedError, match="--allow-remote"):
        SpotSimServer(config)
    assert not (tmp_path / "ca.pem").exists()
    SpotSimServer(
        SpotSimConfig(username=USER, password=PASSWORD, cert_dir=str(tmp_path), host=host, allow_remote=True)
    )  # accepted (not started)


def test_loopback_detection() -> None:
    """127.0.0.0/8, ::1 and localhost count as loopback; wildcard and routable addresses do not."""
    assert is_loopback("127.0.0.1") and is_loopback("127.3.2.1") and is_loopback("::1")
    assert is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("::") and not is_loopback("10.0.0.1")


def test_spot_sim_command_refuses_remote_host(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """graspe spot-sim --host 0.0.0.0 exits with code 2 and names the --allow-remote flag."""
    code = main(
        [
            "spot-sim",
            "--host",
            "0.0.0.0",
            "--cert-dir",
            str(tmp_path),
            "--username",
            USER,
            "--password",
            PASSWORD,
            "--mode",
            "ideal",
        ]
    )
    assert code == 2
    assert "--allow-remote" in capsys.readouterr().err


def test_certificates_chain_to_the_ca_and_cover_every_spot_authority(tmp_path: Path) -> None:
    """The server certificate is signed by the written CA, names *.spot.robot, and its key is private."""
    paths = generate_certificates(tmp_path)
    ca = x509.load_pem_x509_certificate(paths.ca_cert.read_bytes())
    server = x509.load_pem_x509_certificate(paths.server_cert.read_bytes())
    server.verify_directly_issued_by(ca)
    names = server.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "*.spot.robot" in names.get_values_for_type(x509.DNSName)
    assert os.stat(paths.server_key).st_mode & 0o077 == 0
