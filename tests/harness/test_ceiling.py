"""The perception ceiling: privileged collision checks on a replayed collection."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graspe.fusion.evaluate import lidar_reference
from harness.ceiling import CHECKS, ceiling_indices, perception_ceiling, score_world
from harness.collect import CollectConfig, collect
from scenarios.cli import main

CFG = CollectConfig(worlds=12, observations_per_world=3, candidates=6, seed=1)


def test_the_replay_scores_what_the_data_set_scores(tmp_path: Path) -> None:
    """The plain check on the replayed observations gives exactly the rates ``graspe evaluate
    --lidar-reference`` gives on the data set that collection writes, and the check without the
    pliable returns those of ``--lidar-reference-non-pliable``."""
    first = ceiling_indices(CFG, "test")[0]
    one = CollectConfig(worlds=first + 1, observations_per_world=3, candidates=6, seed=1)
    result = perception_ceiling(one, "test", workers=1)
    assert result["worlds"] == 1 and result["observations"] == 3 and result["samples"] == 18
    collect(one, tmp_path, workers=1)
    entries = result["margins"]["0.1"]
    assert set(entries) == set(CHECKS)
    for name, pliable in (("lidar", True), ("lidar-non-pliable", False)):
        expected = lidar_reference(tmp_path, "test", pliable_returns=pliable)
        got = entries[name]
        for key in ("fpr", "fnr", "samples", "negatives", "auc", "auc_within_observation"):
            assert got[key] == expected[key], (name, key)
        missed = got["missed_by_obstacle"]
        assert set(missed) == {"tree", "bush", "rock"}
        assert all(v["passed"] <= v["failing"] for v in missed.values())
        assert sum(v["failing"] for v in missed.values()) <= got["negatives"]


def test_more_points_and_wider_margins_only_add_collisions() -> None:
    """The camera's points can only make a candidate collide earlier, and so can a wider footprint and
    the drive's memory: the scores never rise from the LiDAR's truth to both sensors' or to its memory,
    from the solid returns to all of them, or from one margin to a wider one; at the drive's first
    observation the memory is that observation's own."""
    index = ceiling_indices(CFG, "train")[0]
    r = score_world(CFG, index, (0.1, 0.4))
    assert r["labels"].shape == (3, 6, 10) and r["obstacle"].shape == (3, 6)
    # an obstacle on the labeller's own poses means a failing candidate
    assert (r["labels"].min(axis=2)[r["obstacle"] >= 0] == 0.0).all()
    assert set(r["scores"]) == {(m, c) for m in (0.1, 0.4) for c in CHECKS}
    for m in (0.1, 0.4):
        assert (r["scores"][(m, "lidar-camera-non-pliable")] <= r["scores"][(m, "lidar-non-pliable")]).all()
        assert (r["scores"][(m, "lidar-camera-contact")] <= r["scores"][(m, "lidar-non-pliable")]).all()
        assert (r["scores"][(m, "lidar")] <= r["scores"][(m, "lidar-solid")]).all()  # the solid are a subset
        # the drive's memory holds this observation's non-pliable returns and the earlier ones
        assert (r["scores"][(m, "lidar-non-pliable-memory")] <= r["scores"][(m, "lidar-non-pliable")]).all()
    np.testing.assert_array_equal(r["scores"][(0.1, "lidar-non-pliable-memory")][0],
                                  r["scores"][(0.1, "lidar-non-pliable")][0])  # nothing earlier to remember
    for name in CHECKS:
        assert (r["scores"][(0.4, name)] <= r["scores"][(0.1, name)]).all()


def test_ceiling_command_and_its_refusals(capsys: pytest.CaptureFixture[str]) -> None:
    """``graspe ceiling --json`` prints every check at every margin; a bad margin list is refused."""
    argv = ["ceiling", "--worlds", "12", "--observations", "1", "--candidates", "3", "--seed", "1",
            "--split", "train", "--max-worlds", "1", "--margins", "0.1,0.3", "--workers", "1", "--json",
            "--quiet"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["split"] == "train" and set(out["margins"]) == {"0.1", "0.3"}
    for entries in out["margins"].values():
        assert set(entries) == set(CHECKS)
        assert all({"fpr", "fnr", "auc", "by_condition"} <= set(e) for e in entries.values())
    with pytest.raises(SystemExit):
        main([*argv[:-6], "--margins", "-0.1"])
    single = CollectConfig(worlds=1, seed=1)
    other = next(s for s in ("train", "val", "test") if not ceiling_indices(single, s))
    with pytest.raises(ValueError, match="none of the collection's 1 worlds"):
        perception_ceiling(single, other)
    with pytest.raises(ValueError, match="unknown split"):
        ceiling_indices(single, "holdout")
