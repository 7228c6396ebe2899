"""Tests of Table I/II aggregation."""

from __future__ import annotations

import csv
import io

import pytest

from scenarios.tables import (
    FAILURE_KINDS,
    TABLE1_COLUMNS,
    failure_counts,
    failures_markdown,
    table1,
    table1_csv,
    table1_markdown,
    table2,
    table2_csv,
    wilson_interval,
)


def test_wilson_interval_known_values() -> None:
    """The Wilson interval matches the textbook value for 7 of 10 and is (0, 1) with no trials."""
    lo, hi = wilson_interval(7, 10)
    assert lo == pytest.approx(0.3968, abs=1e-3)
    assert hi == pytest.approx(0.8922, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and 0.1 < hi < 0.2


def test_wilson_interval_rejects_impossible_counts() -> None:
    """More successes than trials is an error."""
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def _rec(scenario: str, method: str, success: bool, fpr: float | None, nl: float) -> dict:
    return {"scenario": scenario, "method": method, "success": success, "fpr": fpr, "fnr": None,
            "norm_length": nl, "cycle_ms": [10.0, 20.0, 30.0]}


def test_table1_aggregates_per_scenario_and_method() -> None:
    """Success rate, mean length and trial-averaged FPR are computed per (scenario, method)."""
    recs = [_rec("s1-a", "graspe", True, 0.1, 1.1), _rec("s1-a", "graspe", False, 0.3, 0.5),
            _rec("s1-a", "dwa", False, None, 0.2)]
    rows = {(r.scenario, r.method): r for r in table1(recs)}
    g = rows[("s1-a", "graspe")]
    assert g.trials == 2 and g.success_rate == 0.5
    assert g.fpr == pytest.approx(0.2) and g.norm_traj_length == pytest.approx(0.8)
    assert rows[("s1-a", "dwa")].fpr is None


def test_csv_has_the_issue_columns_and_markdown_shows_the_paper() -> None:
    """table1.csv carries exactly the required columns; the Markdown lists the paper's value beside ours."""
    rows = table1([_rec("s3-grass", "dwa", False, None, 0.3)])
    reader = csv.DictReader(io.StringIO(table1_csv(rows)))
    assert tuple(reader.fieldnames or ()) == TABLE1_COLUMNS
    assert next(reader)["fpr"] == ""
    md = table1_markdown(rows)
    assert "| s3-grass | dwa | 1 | 0 [0, 79] | 0 |" in md


def test_table2_rate_is_inverse_median_latency() -> None:
    """The inference rate is 1000 / median cycle latency."""
    rates = table2([_rec("s1", "graspe", True, None, 1.0)])
    assert rates["graspe"] == pytest.approx(50.0)
    assert "graspe,50.0" in table2_csv(rates)


def test_another_planner_is_its_own_row_beside_the_papers_method() -> None:
    """Records of the cautious planner form a ``METHOD+cautious`` row apart from the default planner's
    (records without a ``planner`` field are the default's), with the paper's row of the method beside it."""
    recs = [_rec("s3-grass", "graspe", True, 0.1, 1.0), {**_rec("s3-grass", "graspe", False, 0.2, 2.0),
                                                       "planner": "cautious"},
            {**_rec("s3-grass", "graspe", True, 0.1, 1.0), "planner": "default"}]
    rows = {r.method: r for r in table1(recs)}
    assert set(rows) == {"graspe", "graspe+cautious"}
    assert rows["graspe"].trials == 2 and rows["graspe+cautious"].trials == 1
    md = table1_markdown(list(rows.values()))
    assert "| s3-grass | graspe+cautious | 1 | 0 [0, 79] | 80 |" in md
    assert set(table2(recs)) == {"graspe", "graspe+cautious"}


def test_failure_counts_sort_every_failure_into_one_kind() -> None:
    """Each failed episode counts once, under its kind; successes count as trials only; the Markdown
    lists one row per scenario and method label."""
    base = _rec("s1", "graspe", True, None, 1.0)
    recs = [base] + [{**base, "success": False, "failure": f} for f in (
        "collision:tree", "collision:rock", "planner stalled: no candidate passed for 127 cycles",
        "timeout", "out of bounds", "fall", "not reached")]
    recs.append({**base, "planner": "cautious"})
    rows = failure_counts(recs)
    assert [r["method"] for r in rows] == ["graspe", "graspe+cautious"]
    assert rows[0] == {"scenario": "s1", "method": "graspe", "trials": 8, "collision": 2, "stalled": 1,
                       "timeout": 1, "out_of_bounds": 1, "other": 2}
    assert rows[1]["trials"] == 1 and sum(rows[1][k] for k in FAILURE_KINDS) == 0
    md = failures_markdown(rows)
    assert "| s1 | graspe | 8 | 2 | 1 | 1 | 1 | 2 |" in md and "out of bounds" in md.splitlines()[0]
