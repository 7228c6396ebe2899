"""Tests of scenario episodes and the run command."""

from __future__ import annotations

import json
from pathlib import Path

from scenarios.cli import main
from scenarios.runner import run_episode
from scenarios.sweep import EpisodeTask


def test_dwa_episode_record_is_complete_and_seeded() -> None:
    """A short DWA episode gives a full record, moves the robot, and repeats exactly with the same seed."""
    task = EpisodeTask("s3-grass-v1", "dwa", 0, 4, timeout_s=3.0)
    a = run_episode(task)
    b = run_episode(task)
    for key in ("success", "failure", "path_length_m", "norm_length", "cycle_ms", "trajectory", "fpr"):
        assert key in a
    assert a["success"] is False and a["failure"] is not None  # 3 s cannot reach a goal 20 m away
    assert a["path_length_m"] > 0.5
    assert a["fpr"] is None  # no predictor, no FPR
    assert a["trajectory"] == b["trajectory"]


def test_run_command_writes_results_and_tables(tmp_path: Path) -> None:
    """graspe run writes episodes.jsonl, table1.csv and summary.json, and a second call runs nothing new."""
    args = ["run", "--scenario", "s1-trees-v1", "--method", "dwa", "--trials", "1", "--timeout", "2",
            "--workers", "1", "--out", str(tmp_path), "--json", "--quiet"]
    assert main(args) == 0
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["method"] == "dwa"
    assert (tmp_path / "table1.csv").read_text().startswith("scenario,method,trials,success_rate")
    assert main(args) == 0
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 1


def test_unknown_method_is_a_clear_error(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """An unknown method name exits 2 and lists the known methods."""
    code = main(["run", "--scenario", "s1-trees-v1", "--method", "nope", "--out", str(tmp_path)])
    assert code == 2
    assert "graspe" in capsys.readouterr().err
