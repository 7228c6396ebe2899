"""Tests of ``graspe compare``: paired trials, McNemar's exact test, Holm's adjustment, the CI gate."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from harness.errors import HarnessError
from scenarios.cli import main
from scenarios.compare import compare_records, comparison_markdown, holm, mcnemar_exact


def _rec(scenario: str, method: str, trial: int, success: bool, failure: str | None = None,
         planner: str | None = None) -> dict[str, Any]:
    rec: dict[str, Any] = {"key": f"{scenario}/{method}/{trial}", "scenario": scenario, "method": method,
                           "trial": trial, "success": success,
                           "failure": None if success else (failure or "timeout")}
    if planner is not None:
        rec["planner"] = planner
    return rec


def _write(folder: Path, records: list[dict[str, Any]]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return folder


def test_mcnemar_exact_known_values() -> None:
    """Two-sided exact p-values: no discordant pair is no evidence; 10 to 0 is 2 / 2^10."""
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(3, 3) == 1.0
    assert mcnemar_exact(0, 10) == pytest.approx(2 / 1024)
    assert mcnemar_exact(9, 1) == pytest.approx(2 * 11 / 1024)
    with pytest.raises(ValueError):
        mcnemar_exact(-1, 2)


def test_holm_adjustment_is_step_down_and_monotone() -> None:
    """Holm multiplies the i-th smallest p by (m - i + 1), keeps the order, and caps at 1."""
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.9]) == [1.0, 1.0]
    assert holm([]) == []


def test_cells_pair_the_same_trials_and_count_each_way() -> None:
    """Trials are paired by scenario, method and index; a trial only one sweep ran is left out; the
    default and the cautious planner's runs of a method are one cell, named by both labels."""
    base = [_rec("s1", "graspe", t, t < 6) for t in range(10)] + [_rec("s1", "graspe", 10, True)]
    new = [_rec("s1", "graspe", t, t >= 4, "collision:tree", planner="cautious") for t in range(10)]
    (cell,) = compare_records(base, new)
    assert (cell.pairs, cell.base_successes, cell.new_successes) == (10, 6, 6)
    assert (cell.lost, cell.gained) == (4, 4) and cell.p_value == 1.0 and cell.verdict(0.05) == "same"
    assert (cell.base_label, cell.new_label) == ("graspe", "graspe+cautious")
    assert cell.base_failures["timeout"] == 4 and cell.new_failures["collision"] == 4
    assert "| s1 | graspe -> graspe+cautious | 10 | 6 -> 6 | 4 / 4 |" in comparison_markdown([cell], 0.05)


def test_bad_inputs_are_refused_with_the_reason() -> None:
    """No common episode, a method under two planners in one sweep, pairs run with other seeds, an
    unknown correction."""
    with pytest.raises(HarnessError, match="share no episode"):
        compare_records([_rec("s1", "dwa", 0, True)], [_rec("s2", "dwa", 0, True)])
    mixed = [_rec("s1", "dwa", 0, True), {**_rec("s1", "dwa", 1, True, planner="cautious"),
                                          "key": "s1/dwa+cautious/1"}]
    with pytest.raises(HarnessError, match="under the planners cautious, default"):
        compare_records(mixed, mixed)
    with pytest.raises(HarnessError, match="seed 0 in base and 5 in new"):
        one = _rec("s1", "dwa", 0, True)
        compare_records([{**one, "seed": 0}], [{**one, "seed": 5}])
    with pytest.raises(HarnessError, match="unknown correction"):
        compare_records(mixed[:1], mixed[:1], correction="bonferroni")


def test_compare_command_is_a_ci_gate(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A clear regression (12 of 12 lost) fails the gate; the same results pass it; the results files
    are only read (a cut-off line stays in place); a missing folder is a clear error."""
    base = _write(tmp_path / "base", [_rec(s, "dwa", t, True) for s in ("s1", "s2") for t in range(12)])
    worse = _write(tmp_path / "worse", [_rec("s1", "dwa", t, False, "collision:rock") for t in range(12)]
                   + [_rec("s2", "dwa", t, True) for t in range(12)])
    with open(worse / "episodes.jsonl", "a") as f:
        f.write('{"key": "s2/dwa/12", "scen')  # an episode cut off mid-line
    before = (worse / "episodes.jsonl").read_bytes()
    assert main(["compare", str(base), str(worse), "--fail-on-regression", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    verdicts = {c["scenario"]: c["verdict"] for c in out["cells"]}
    assert verdicts == {"s1": "worse", "s2": "same"} and out["total"]["lost"] == 12
    assert out["total"]["unpaired"] == {"base": 0, "new": 0}  # the cut-off line is no episode
    assert out["cells"][0]["p_adjusted"] == pytest.approx(2 * 2 / 4096, abs=1e-6)  # 2 cells x 2^-11
    assert (worse / "episodes.jsonl").read_bytes() == before
    assert main(["compare", str(base), str(base), "--fail-on-regression", "--csv",
                 str(tmp_path / "c.csv")]) == 0
    assert (tmp_path / "c.csv").read_text().splitlines()[0].startswith("scenario,method,base_label")
    assert main(["compare", str(base), str(tmp_path / "nothing")]) == 2
    assert "holds no episodes.jsonl" in capsys.readouterr().err
