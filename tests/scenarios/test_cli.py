"""Properties of the graspe command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from scenarios.cli import main


def test_help_lists_subcommands(capsys: pytest.CaptureFixture[str]) -> None:
    """graspe --help names the walk and bench subcommands."""
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "walk" in out and "bench" in out


def test_help_does_not_load_torch() -> None:
    """Building the parser (``graspe --help``, a command's ``--help``, a bad argument) imports no torch:
    the choices it lists come from torch-free modules."""
    code = ("import sys\nfrom scenarios.cli import build_parser\nbuild_parser()\n"
            "sys.exit(1 if 'torch' in sys.modules else 0)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def test_unknown_robot_lists_known_ones(capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown robot name fails with exit code 2 and a message that lists the registry."""
    code = main(["bench", "locomotion", "--robot", "robby", "--json"])
    assert code == 2
    err = capsys.readouterr().err
    assert "robby" in err and "spot" in err and "go2" in err


def test_walk_writes_plot_and_json(tmp_path: Path) -> None:
    """graspe walk in ideal mode over a short random profile writes the plot and prints metrics JSON."""
    out = tmp_path / "walk.png"
    proc = subprocess.run(
        [sys.executable, "-m", "scenarios.cli", "walk", "--mode", "ideal", "--profile", "random",
         "--duration", "4", "--out", str(out), "--json", "--quiet"],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout[proc.stdout.index("{"):])
    assert result["mode"] == "ideal" and result["falls"] == 0
    assert out.stat().st_size > 10_000


def test_bench_planning_names_its_planner(capsys: pytest.CaptureFixture[str]) -> None:
    """bench planning reports which planner configuration it timed (--cautious is --planner cautious)
    and the host's speed before and after its cycles."""
    cases = (([], "default"), (["--planner", "cautious"], "cautious"), (["--cautious"], "cautious"))
    for flags, name in cases:
        assert main(["bench", "planning", "--method", "dwa", "--repeats", "2", "--warmup", "1", "--json",
                     *flags]) == 0
        result = json.loads(capsys.readouterr().out)
        assert result["planner"] == name
        host = result["host"]
        assert host["logical_cpus"] >= 1 and host["cpu"]
        for probe in (host["probe_before"], host["probe_after"]):
            assert probe["python_ms"] > 0 and probe["conv_ms"] > 0


def test_a_planner_name_with_fields_on_the_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    """``--planner PRESET,FIELD=VALUE`` times that configuration under the name the tables use; a field
    that does not exist is an argparse error naming it and the fields there are."""
    assert main(["bench", "planning", "--method", "dwa", "--repeats", "2", "--warmup", "1", "--json",
                 "--planner", "default, weights.e_th=0.6,n_v=9"]) == 0
    assert json.loads(capsys.readouterr().out)["planner"] == "default,n_v=9,weights.e_th=0.6"
    with pytest.raises(SystemExit) as exc:
        main(["bench", "planning", "--method", "dwa", "--planner", "default,nv=9"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "'nv' is not a field a planner name sets" in err and "n_v" in err


def test_bench_sensors_reports_the_issue_fields(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """bench sensors prints the scan and frame times, the real-time factor, the ray count and where the
    CPU time went (the gait control a part of physics and rest), and writes the same object to --out."""
    out = tmp_path / "bench.json"
    assert main(["bench", "sensors", "--scenario", "s3-grass-v1", "--duration", "0.4", "--json",
                 "--out", str(out)]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result == json.loads(out.read_text())
    for key in ("lidar_scan_ms", "camera_frame_ms", "real_time_factor", "lidar_rays"):
        assert key in result
    assert result["lidar_rays"] == 28800 and result["scans"] >= 3 and result["frames"] >= 5
    shares = result["cpu_s_per_sim_s"]
    assert all(v > 0.0 for v in shares.values())
    assert shares["gait_control"] < shares["physics_and_rest"]
    assert result["mode"] == "legged" and result["falls"] == 0
    assert result["heading_deg"] == 0.0 and result["touched"] == []  # Scenario 3's start heading is clear


def test_bench_sensors_walks_a_heading_clear_of_non_pliable_bodies() -> None:
    """The bench keeps the start's heading when the walk is clear, turns to the nearest clear heading
    when a trunk stands on it (Scenario 4: a tree 2 m ahead), and finds none inside a ring of trunks."""
    import math

    import numpy as np

    from harness.worlds.ground_truth import Footprint, WorldIndex
    from harness.worlds.objects import Tag, WorldObject
    from harness.worlds.world import World
    from scenarios.commands.bench_sensors import clear_heading
    from scenarios.registry import get_scenario

    def trunk(x: float, y: float) -> WorldObject:
        return WorldObject(Tag.TREE, "cylinder", (x, y, 2.0), (0.2, 4.0, 0.0))

    bounds = (-10.0, 20.0, -10.0, 10.0)
    assert clear_heading(World((), bounds=bounds, seed=0), (0.0, 0.0, 0.3), 6.0) == 0.3
    ahead = World((trunk(3.0, 0.0), WorldObject(Tag.GRASS, "box", (1.5, 0.0, 0.4), (0.5, 0.5, 0.4))),
                  bounds=bounds, seed=0)
    yaw = clear_heading(ahead, (0.0, 0.0, 0.0), 6.0)
    assert yaw is not None and 0.0 < abs(yaw) < math.radians(45.0)
    index = WorldIndex(ahead, Footprint(margin_m=0.3))
    d = np.arange(0.0, 6.05, 0.05)
    walk = np.stack([d * math.cos(yaw), d * math.sin(yaw), np.full_like(d, yaw)], axis=1)
    assert np.all(index.first_hits(walk) < 0)
    ring = World(tuple(trunk(2.0 * math.cos(a), 2.0 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 40)),
                 bounds=bounds, seed=0)
    assert clear_heading(ring, (0.0, 0.0, 0.0), 6.0) is None
    s4 = get_scenario("s4-lowlight-v1")
    assert clear_heading(s4.build_world(), s4.start, 6.0) != s4.start[2]  # the tree at (2.0, -0.1)


def _episode(method: str, planner: str, trial: int, success: bool) -> dict:
    label = method if planner == "default" else f"{method}+{planner}"
    return {"key": f"s1-trees-v1/{label}/{trial}", "scenario": "s1-trees-v1", "method": method,
            "planner": planner, "trial": trial, "success": success,
            "failure": None if success else "collision",
            "fpr": 0.1, "fnr": 0.2, "norm_length": 1.0, "cycle_ms": [10.0, 12.0, 14.0],
            "trajectory": [[0.0, 0.0], [1.0, 0.5], [2.0, 0.4]]}


def test_tables_of_a_folder_filled_in_parts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """graspe tables writes Tables I and II of every complete record in a folder, whichever command
    and planner wrote them, and the scenario's trajectory figure; a cut-off last line is skipped and
    left in the file. A folder without episodes is refused by name."""
    lines = [json.dumps(_episode("graspe-prior-layer", "tracked-memory", t, t != 1)) for t in range(3)]
    lines += [json.dumps(_episode("dwa", "default", t, False)) for t in range(2)]
    text = "\n".join(lines) + '\n{"key": "s1-trees-v1/dwa/2", "scen'
    (tmp_path / "episodes.jsonl").write_text(text)
    assert main(["tables", str(tmp_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 5
    rows = {r["method"]: r for r in summary["table1"]}
    assert set(rows) == {"dwa", "graspe-prior-layer+tracked-memory"}
    assert rows["graspe-prior-layer+tracked-memory"]["trials"] == 3
    assert rows["graspe-prior-layer+tracked-memory"]["success_rate"] == pytest.approx(2 / 3, abs=1e-3)
    assert rows["dwa"]["success_rate"] == 0.0
    assert set(summary["table2"]) == set(rows)
    assert summary["table2"]["dwa"] == pytest.approx(1e3 / 12.0, abs=0.01)
    assert (tmp_path / "trajectories-s1-trees-v1.png").stat().st_size > 0
    assert "graspe-prior-layer+tracked-memory" in (tmp_path / "table1.csv").read_text()
    assert (tmp_path / "episodes.jsonl").read_text() == text
    assert main(["tables", str(tmp_path / "none")]) == 2
    assert "holds no episodes.jsonl" in capsys.readouterr().err
