"""graspe spot-sim and graspe bench spot-rtt."""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path

import bosdyn.client
import pytest
from spot_sim_helpers import PASSWORD, USER

from scenarios.cli import main


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_spot_sim_command_serves_the_sdk_with_its_ca(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """graspe spot-sim writes DIR/ca.pem, prints its address, and an SDK client trusting that CA logs in."""
    port, cert_dir = _free_port(), tmp_path / "certs"
    argv = [
        "spot-sim",
        "--port",
        str(port),
        "--cert-dir",
        str(cert_dir),
        "--username",
        USER,
        "--password",
        PASSWORD,
        "--mode",
        "ideal",
        "--duration",
        "3",
    ]
    codes: list[int] = []
    thread = threading.Thread(target=lambda: codes.append(main(argv)))
    thread.start()
    try:
        deadline = time.monotonic() + 10.0
        while f"127.0.0.1:{port}" not in capsys.readouterr().out and time.monotonic() < deadline:
            time.sleep(0.05)
        sdk = bosdyn.client.create_standard_sdk("cli-test", cert_resource_glob=str(cert_dir / "ca.pem"))
        robot = sdk.create_robot("127.0.0.1")
        robot.update_secure_channel_port(port)
        robot.authenticate(USER, PASSWORD, timeout=5)
        assert robot.get_id().species == "spot"
        robot._shutdown()
    finally:
        thread.join(15.0)
    assert codes == [0]


@pytest.mark.slow
def test_bench_spot_rtt_prints_round_trip_json(capsys: pytest.CaptureFixture[str]) -> None:
    """graspe bench spot-rtt --json prints one JSON object with the round-trip figures."""
    assert main(["bench", "spot-rtt", "--samples", "20", "--rate", "50", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["samples"] == 20 and result["mode"] == "ideal"
    assert 0.0 < result["median_ms"] <= result["p90_ms"] <= result["max_ms"]
    assert result["odometry_median_ms"] > 0.0
