"""Properties of ``graspe scenario list|show``, ``graspe bench labeller`` and the scenario figure."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from scenarios.cli import main
from scenarios.maps import save_scenario_figure
from scenarios.registry import get_scenario, scenario_ids


def test_list_json_names_every_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    """`graspe scenario list --json` prints every registered id with its goal distance and conditions."""
    assert main(["scenario", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["id"] for r in rows] == list(scenario_ids())
    assert all(15.0 <= r["goal_distance_m"] <= 25.0 and r["conditions"] for r in rows)


def test_list_text_has_one_line_per_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    """`graspe scenario list` prints one line per scenario."""
    assert main(["scenario", "list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(scenario_ids())


def test_show_writes_map_and_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`graspe scenario show ID --out F.png --json` writes the map and prints counts and a free start."""
    out = tmp_path / "maps" / "s3.png"
    assert main(["scenario", "show", "s3-grass-v1", "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert out.stat().st_size > 20_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert result["plot"] == str(out) and result["start_collision"] is None
    assert result["objects"]["GRASS"] >= 1 and result["straight_line_in_grass_fraction"] > 0.1
    assert not list(out.parent.glob(".*"))  # no temporary file left behind


def test_show_unknown_id_exits_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """An unknown id makes `graspe scenario show` exit with code 2 and list the known ids."""
    assert main(["scenario", "show", "nope", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "nope" in err and "s1-trees-v1" in err


def test_figure_takes_extra_panels(tmp_path: Path) -> None:
    """save_scenario_figure lays out and draws each extra panel callable next to the map."""
    drawn: list[Any] = []

    def panel(ax: Any) -> None:
        ax.imshow([[0.0, 1.0], [1.0, 0.0]])
        drawn.append(ax)

    scenario = get_scenario("s1-trees-v1")
    path = save_scenario_figure(scenario, tmp_path / "fig.png", extra_panels=(panel, panel))
    assert path.exists() and len(drawn) == 2 and drawn[0] is not drawn[1]


def test_bench_labeller_prints_timing(capsys: pytest.CaptureFixture[str]) -> None:
    """`graspe bench labeller --json` prints the mean time per labelling call."""
    assert main(["bench", "labeller", "--scenario", "s1-trees-v1", "--poses", "20", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["candidates"] == 16 and 0.0 < result["mean_ms"] < 50.0
