"""Tests of scenario episodes and the run command."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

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


def test_an_episode_runs_its_model_in_onnx_runtime() -> None:
    """``runtime="onnxruntime"``: a short GrASPE episode records its runtime and, its encoders' output
    within 1e-4 of PyTorch's, drives as the PyTorch episode does (the first seconds' trajectory)."""
    a = run_episode(EpisodeTask("s1-trees-v1", "graspe", 0, 3, timeout_s=2.0))
    b = run_episode(EpisodeTask("s1-trees-v1", "graspe", 0, 3, timeout_s=2.0, runtime="onnxruntime"))
    assert (a["runtime"], b["runtime"]) == ("torch", "onnxruntime")
    assert len(b["trajectory"]) == len(a["trajectory"]) > 5
    assert max(abs(p - q) for u, w in zip(a["trajectory"], b["trajectory"], strict=True)
               for p, q in zip(u, w, strict=True)) < 0.05


def test_run_command_writes_results_and_tables(tmp_path: Path) -> None:
    """graspe run writes episodes.jsonl, table1.csv and summary.json, and a second call runs nothing new."""
    args = ["run", "--scenario", "s1-trees-v1", "--method", "dwa", "--trials", "1", "--timeout", "2",
            "--workers", "1", "--out", str(tmp_path), "--json", "--quiet"]
    assert main(args) == 0
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["method"] == "dwa"
    assert (tmp_path / "table1.csv").read_text().startswith("scenario,method,trials,success_rate")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failures"][0]["method"] == "dwa" and summary["failures"][0]["trials"] == 1
    assert "## How the episodes failed" in (tmp_path / "tables.md").read_text()
    assert main(args) == 0
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 1


def test_run_command_with_the_cautious_planner(tmp_path: Path) -> None:
    """``--planner cautious`` runs beside the default planner's episodes in one folder: its own key, its
    own row of Table I (the tables hold the command's episodes); resuming the same folder with another
    mode is refused with the setting named."""
    base = ["run", "--scenario", "s1-trees-v1", "--method", "dwa", "--trials", "1", "--timeout", "2",
            "--workers", "1", "--out", str(tmp_path), "--json", "--quiet"]
    assert main(base) == 0
    assert main([*base, "--planner", "cautious"]) == 0
    records = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert [(r["key"], r["planner"]) for r in records] == [("s1-trees-v1/dwa/0", "default"),
                                                           ("s1-trees-v1/dwa+cautious/0", "cautious")]
    rows = (tmp_path / "table1.csv").read_text().splitlines()[1:]
    assert [r.split(",")[1] for r in rows] == ["dwa+cautious"]
    assert main([*base, "--mode", "legged"]) == 2


def test_run_command_with_a_planner_field_set(tmp_path: Path) -> None:
    """A planner name with a field set keys its episodes and names its row of Table I as spelt once
    (the CSV quotes the comma)."""
    import csv

    assert main(["run", "--scenario", "s1-trees-v1", "--method", "dwa", "--trials", "1", "--timeout", "2",
                 "--workers", "1", "--out", str(tmp_path), "--json", "--quiet",
                 "--planner", "default,success_weight=2"]) == 0
    record = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    assert (record["key"], record["planner"]) == ("s1-trees-v1/dwa+default,success_weight=2.0/0",
                                                  "default,success_weight=2.0")
    with open(tmp_path / "table1.csv", newline="") as f:
        assert [row["method"] for row in csv.DictReader(f)] == ["dwa+default,success_weight=2.0"]


def test_unknown_method_is_a_clear_error(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """An unknown method name exits 2 and lists the known methods."""
    code = main(["run", "--scenario", "s1-trees-v1", "--method", "nope", "--out", str(tmp_path)])
    assert code == 2
    assert "graspe" in capsys.readouterr().err


def test_trace_writes_every_cycle_in_full(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """graspe trace writes one line per planner cycle with the decision, the labels and the nearest
    obstacles, then the episode record, and the record is the one graspe run gives for that trial."""
    out = tmp_path / "trace.jsonl"
    args = ["trace", "--scenario", "s3-grass-v1", "--method", "dwa", "--trial", "1", "--seed", "3",
            "--timeout", "2", "--out", str(out), "--last", "3"]
    assert main(args) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    cycles, record = lines[:-1], lines[-1]["episode"]
    assert len(cycles) == len(record["cycles"]) >= 15  # 10 Hz for 2 s
    again = run_episode(EpisodeTask("s3-grass-v1", "dwa", 1, 4, timeout_s=2.0))
    timed = ("wall_s", "cycle_ms")  # wall-clock figures
    assert {k: v for k, v in record.items() if k not in timed} == {
        k: v for k, v in again.items() if k not in timed}
    for c, compact in zip(cycles, record["cycles"], strict=True):
        d = c["decision"]
        assert d["mode"] == compact["mode"] and c["t"] == compact["t"]
        k = len(d["candidates"])
        assert k == 15 and len(c["labels"]) == k and all(len(lab) == 10 for lab in c["labels"])
        assert all(v in (0.0, 1.0) for lab in c["labels"] for v in lab)
        if d["chosen"] is not None:  # the LiDAR-only DWA chooses only admissible velocities
            assert d["candidates"][d["chosen"]]["admissible"]
        dist = [n["distance_m"] for n in c["nearest"]]
        assert len(dist) == 3 and dist == sorted(dist)
        assert all(n["tag"] not in ("grass", "plant", "leaves") for n in c["nearest"])
        assert "prior_free_steps" not in c  # no model, no prior
    shown = capsys.readouterr().out
    assert "s3-grass-v1 dwa trial 1 (seed 4)" in shown and len(shown.strip().splitlines()) == 1 + 1 + 3


def test_trace_table_shows_the_reliabilities_and_the_chosen_candidates_score() -> None:
    """The trace's table: one header and one line per cycle, r_img, r_point and the chosen candidate's
    min(E_hat) in their columns, ``-`` where the cycle has none (no predictor, no choice)."""
    from scenarios.commands.trace import summary_rows

    def cycle(chosen: int | None, e_min: float | None, r_img: float | None) -> dict[str, Any]:
        cand = [{"admissible": True, "passes_e_th": None if e_min is None else e_min >= 0.56,
                 "e_min": e_min} for _ in range(2)]
        if e_min is not None:
            cand[1].update(e_min=0.1, passes_e_th=False)
        decision = {"mode": "best_q", "v_mps": 0.5, "w_radps": 0.0, "r_img": r_img, "r_point": 0.25,
                    "lidar_trusted": False, "chosen": chosen, "candidates": cand}
        return {"t": 1.0, "true_pose": [0.0, 0.0, 0.0], "decision": decision, "labels": [[1.0], [0.0]],
                "nearest": [{"tag": "bush", "distance_m": 1.5}]}

    header, scored, unscored = summary_rows([cycle(0, 0.87, 0.42), cycle(None, None, None)])
    names = header.split()
    assert names[:11] == ["t", "x", "y", "yaw", "mode", "v", "w", "r_img", "r_point", "lidar", "e_min"]
    row = scored.split()
    assert row[7:11] == ["0.420", "0.250", "off", "0.870"] and "11 / 10 / 10" in scored
    assert unscored.split()[7:11] == ["-", "0.250", "off", "-"] and "/ - /" in unscored


def test_trace_runs_the_episode_of_the_planner_asked_for(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``graspe trace --planner cautious`` reruns the cautious planner's episode: its record is the one
    ``graspe run --planner cautious`` writes for that trial, and the summary line names the label."""
    out = tmp_path / "trace.jsonl"
    assert main(["trace", "--scenario", "s1-trees-v1", "--method", "dwa", "--trial", "0", "--timeout", "2",
                 "--planner", "cautious", "--out", str(out), "--last", "0"]) == 0
    record = json.loads(out.read_text().splitlines()[-1])["episode"]
    assert record["planner"] == "cautious" and record["key"] == "s1-trees-v1/dwa+cautious/0"
    again = run_episode(EpisodeTask("s1-trees-v1", "dwa", 0, 0, timeout_s=2.0, planner="cautious"))
    assert record["trajectory"] == again["trajectory"]
    assert "s1-trees-v1 dwa+cautious trial 0" in capsys.readouterr().out


def test_trace_of_a_prior_method_records_each_check_and_sums_them_up(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """For a method whose model takes the geometric prior, each traced cycle holds every check's free
    steps per candidate (the method's checks, in order, 0 to T), and the terminal shows each check and
    the model against the labels; the record is still the one ``graspe run`` writes."""
    from scenarios.commands.trace import prior_row_summary
    from scenarios.methods import get_method

    out = tmp_path / "trace.jsonl"
    assert main(["trace", "--scenario", "s4-lowlight-v1", "--method", "graspe-prior-layer", "--trial", "0",
                 "--timeout", "1.5", "--out", str(out), "--last", "0"]) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    cycles, record = lines[:-1], lines[-1]["episode"]
    checks = get_method("graspe-prior-layer").prior.checks
    assert cycles and all(list(c["prior_free_steps"]) == list(checks) for c in cycles)
    for c in cycles:
        k = len(c["decision"]["candidates"])
        assert all(len(v) == k and all(0 <= s <= 10 for s in v) for v in c["prior_free_steps"].values())
    summary = prior_row_summary(cycles)
    assert [r["row"] for r in summary] == [*checks, "model at e_th"]
    assert {r["free"] + r["blocked"] for r in summary} == {sum(len(c["labels"]) for c in cycles)}
    again = run_episode(EpisodeTask("s4-lowlight-v1", "graspe-prior-layer", 0, 0, timeout_s=1.5))
    assert record["trajectory"] == again["trajectory"] and record["fp"] == again["fp"]
    shown = capsys.readouterr().out
    assert "the prior's checks and the model against the labels" in shown
    assert all(name in shown for name in checks) and "model at e_th" in shown


def test_trace_scores_other_taggers_and_the_true_tags_beside_the_model(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``--tagger`` runs the prior's tagged check with another tagger on each scored cycle's scan: with the
    model's own tagger that is its ``tagged_returns`` row, step for step; ``--true-tags`` adds the check
    with the simulator's tags; the drive is the one without them, and the summary shows both rows."""
    from scenarios.commands.trace import prior_row_summary

    out = tmp_path / "trace.jsonl"
    assert main(["trace", "--scenario", "s4-lowlight-v1", "--method", "graspe-prior-layer", "--timeout",
                 "1.5", "--tagger", "own=scenarios/models/tagger-layer.npz", "--true-tags", "--out", str(out),
                 "--last", "0"]) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    cycles, record = lines[:-1], lines[-1]["episode"]
    assert cycles and all(list(c["tagger_free_steps"]) == ["own", "true tags"] for c in cycles)
    for c in cycles:
        assert c["tagger_free_steps"]["own"] == c["prior_free_steps"]["tagged_returns"]
        assert len(c["tagger_free_steps"]["true tags"]) == len(c["labels"])
    rows = [r["row"] for r in prior_row_summary(cycles)]
    assert rows[-3:] == ["own", "true tags", "model at e_th"]
    again = run_episode(EpisodeTask("s4-lowlight-v1", "graspe-prior-layer", 0, 0, timeout_s=1.5))
    assert record["trajectory"] == again["trajectory"]
    assert "true tags" in capsys.readouterr().out
    assert main(["trace", "--scenario", "s1-trees-v1", "--method", "dwa", "--true-tags", "--out",
                 str(tmp_path / "dwa.jsonl")]) == 2
    assert "method dwa has none" in capsys.readouterr().err
    assert main(["trace", "--scenario", "s4-lowlight-v1", "--method", "graspe-prior-layer", "--tagger",
                 "tagged_returns=scenarios/models/tagger-layer.npz", "--out", str(tmp_path / "x.jsonl")]) == 2
    assert "'tagged_returns' is a row of the summary already" in capsys.readouterr().err
    with pytest.raises(ValueError, match="need a trace"):
        run_episode(EpisodeTask("s4-lowlight-v1", "graspe-prior-layer", 0, 0, timeout_s=0.5), true_tags=True)


def test_the_prior_summary_counts_each_check_and_the_model_against_the_labels() -> None:
    """Per check, the free candidates it blocks within the horizon and the blocked ones it leaves free;
    the model's row is its gate's FNR and FPR; a region keeps only the cycles with the robot in it."""
    from scenarios.commands.trace import prior_row_summary, prior_summary_lines

    def cycle(x: float, steps: list[int], passes: list[bool]) -> dict[str, Any]:
        labels = [[1.0] * 10, [1.0] * 9 + [0.0], [0.0] * 10]  # free, blocked at the last step, blocked
        cand = [{"passes_e_th": p} for p in passes]
        return {"true_pose": [x, 0.0, 0.0], "labels": labels, "decision": {"candidates": cand},
                "prior_free_steps": {"a": steps, "b": [10, 10, 10]}}

    cycles = [cycle(1.0, [10, 9, 0], [True, True, False]), cycle(5.0, [3, 10, 0], [False, False, False]),
              {"true_pose": [1.0, 0.0, 0.0], "labels": [[1.0]], "decision": {"candidates": []}}]
    a, b, model = prior_row_summary(cycles)
    assert a == {"row": "a", "free": 2, "blocked": 4, "blocks_free": 0.5, "passes_blocked": 0.25}
    assert b["blocks_free"] == 0.0 and b["passes_blocked"] == 1.0
    assert model == {"row": "model at e_th", "free": 2, "blocked": 4, "blocks_free": 0.5,
                     "passes_blocked": 0.25}
    near, _, near_model = prior_row_summary(cycles, region=(0.0, 2.0, -1.0, 1.0))
    assert near["free"] == 1 and near["blocks_free"] == 0.0 and near["passes_blocked"] == 0.0
    assert near_model["passes_blocked"] == 0.5
    assert prior_row_summary(cycles, region=(10.0, 11.0, -1.0, 1.0)) == []
    unscored = [dict(cycles[0], decision={"candidates": [{"passes_e_th": None}] * 3})]
    assert prior_row_summary(unscored)[-1]["blocks_free"] is None
    header, *rows = prior_summary_lines(prior_row_summary(cycles))
    assert header.split()[:3] == ["check", "free", "blocked"] and rows[0].split() == ["a", "2", "4", "0.500",
                                                                                      "0.250"]


def test_trace_refuses_a_bad_region(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``--region`` takes four finite numbers, minimum before maximum; anything else exits 2 naming it."""
    out = tmp_path / "trace.jsonl"
    for bad in ("1,2,3", "1,2,x,4", "2,1,0,1", "0,1,0,nan"):
        args = ["trace", "--scenario", "s3-grass-v1", "--method", "dwa", "--region", bad, "--out", str(out)]
        assert main(args) == 2
        assert "--region" in capsys.readouterr().err
    assert not out.exists()


def test_trace_refuses_a_negative_trial(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A negative trial index exits 2 with a message that names it; nothing is written."""
    out = tmp_path / "trace.jsonl"
    args = ["trace", "--scenario", "s3-grass-v1", "--method", "dwa", "--trial", "-1", "--out", str(out)]
    assert main(args) == 2
    assert "--trial" in capsys.readouterr().err
    assert not out.exists()


def test_the_prior_method_is_extra_and_checks_its_checkpoint(tmp_path: Path) -> None:
    """``graspe-prior`` is registered beside the paper's four (not in reproduce's default), and its
    checkpoint must hold a model with the geometric prior: a missing one names the training options,
    a model without the prior is refused naming both."""
    import shutil

    from harness.errors import HarnessError
    from scenarios.methods import MODELS_DIR, get_method, method_names
    from scenarios.runner import load_predictor

    assert method_names(paper_only=True) == ("dwa", "graspe-no-agnn", "graspe-no-reliability", "graspe")
    assert "graspe-prior" in method_names() and get_method("graspe-prior").geometry_prior
    with pytest.raises(HarnessError, match="--variant graspe --geometry-prior"):
        load_predictor("graspe-prior", tmp_path)
    shutil.copy(MODELS_DIR / "graspe.pt", tmp_path / "graspe-prior.pt")
    with pytest.raises(HarnessError, match=r"prior of two rows, but .* without the geometric prior"):
        load_predictor("graspe-prior", tmp_path)
    # the wide row is part of what a method's model must hold
    assert get_method("graspe-prior-wide").prior_wide_m == 0.2
    shutil.copy(MODELS_DIR / "graspe-prior.pt", tmp_path / "graspe-prior-wide.pt")
    with pytest.raises(HarnessError, match=r"0.2 m wide row, but .* two rows; .*--geometry-prior-wide 0.2"):
        load_predictor("graspe-prior-wide", tmp_path)
    # so are the tagged rows
    assert get_method("graspe-prior-tagged").prior.tagged
    shutil.copy(MODELS_DIR / "graspe-prior-wide.pt", tmp_path / "graspe-prior-tagged.pt")
    with pytest.raises(HarnessError, match=r"wide row and tagged rows \(a tagger of 63 features\), but .* "
                                           r"wide row; .*--prior-tagger"):
        load_predictor("graspe-prior-tagged", tmp_path)
    # and the features its tagger takes: a model with the ring-feature tagger does not serve a metric method
    assert get_method("graspe-prior-metric").prior.tagger_features == 90
    shutil.copy(MODELS_DIR / "graspe-prior-camera.pt", tmp_path / "graspe-prior-metric.pt")
    with pytest.raises(HarnessError, match=r"a tagger of 90 features\) and camera rows, but .*\(a tagger of "
                                           r"63 features\) and camera rows"):
        load_predictor("graspe-prior-metric", tmp_path)
    # and the memory row: a model without it does not serve a method with it
    assert get_method("graspe-prior-memory").prior.memory_s == 5.0
    assert "--prior-memory 5" in get_method("graspe-prior-memory").train_flags
    # a method's level rows reach its prior and its training options
    from dataclasses import replace
    levelled = replace(get_method("graspe-prior-layer"), prior_tagged_levels=(0.5,))
    assert levelled.prior.tagged_levels == (0.5,) and levelled.prior != get_method("graspe-prior-layer").prior
    assert levelled.train_flags.endswith("--prior-memory 5 --prior-tagged-levels 0.5")
    shutil.copy(MODELS_DIR / "graspe-prior-metric.pt", tmp_path / "graspe-prior-memory.pt")
    with pytest.raises(HarnessError, match=r"camera rows and a memory row of 5 s, but .* camera rows; "):
        load_predictor("graspe-prior-memory", tmp_path)


def test_every_method_with_a_predictor_ships_a_model_that_fits_it() -> None:
    """Each registered method's checkpoint is shipped and holds the method's model (variant, prior)."""
    from scenarios.methods import get_method, method_names
    from scenarios.runner import load_predictor

    for name in method_names():
        method = get_method(name)
        predictor = load_predictor(name)
        assert (predictor is None) == (method.variant is None), name


def test_a_refused_checkpoint_names_how_its_prior_differs() -> None:
    """The refusal's words tell the method's prior from the checkpoint's: r_img and r_point beside the
    rows are named, and a difference the words do not show is named by its field."""
    import dataclasses

    from scenarios.methods import get_method
    from scenarios.runner import describe_prior, prior_difference

    wanted = get_method("graspe-prior-layer").prior
    with_r = dataclasses.replace(wanted, reliabilities=True)
    assert describe_prior(with_r) == describe_prior(wanted) + " and r_img and r_point beside the rows"
    assert prior_difference(wanted, with_r) == ""  # the words differ already
    assert prior_difference(wanted, wanted) == ""
    slower = dataclasses.replace(wanted, memory_period_s=1.0)
    assert describe_prior(slower) == describe_prior(wanted)
    assert prior_difference(wanted, slower) == " (GeometryPriorParams.memory_period_s: 0.5 wanted, 1.0 held)"
