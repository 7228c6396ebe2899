"""The GrASPE navigator through the Spot SDK path."""

from __future__ import annotations

from pathlib import Path

import pytest

from scenarios.sdk_drive import drive_scenario_over_sdk


@pytest.mark.slow
def test_graspe_reaches_scenario3_goal_through_the_spot_sdk_in_real_time(tmp_path: Path) -> None:
    """Over TLS gRPC and the unmodified bosdyn-client, GrASPE crosses s3's grass and reaches the goal."""
    result = drive_scenario_over_sdk("s3-grass-v1", "graspe", tmp_path, timeout_s=70.0)
    assert result["reached"] and result["failure"] is None
    assert result["distance_m"] < 0.8
    assert result["cycles"] > 50
