"""Tests of the resumable sweep machinery."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from scenarios.sweep import RESULTS_FILE, EpisodeTask, make_tasks, read_results, run_sweep, task_fields


def _episode(task: EpisodeTask) -> dict[str, Any]:
    return {**task_fields(task), "success": task.trial % 2 == 0}


def test_sweep_runs_every_task_once_and_resumes(tmp_path: Path) -> None:
    """A second run of the same sweep runs nothing new and returns the same records."""
    tasks = make_tasks(["s1", "s2"], ["a", "b"], 3, seed=10)
    assert len(tasks) == 12 and tasks[4].seed == 11 and tasks[3].seed == 10
    first = run_sweep(_episode, tasks, tmp_path, workers=1)
    assert sorted(r["key"] for r in first) == sorted(t.key for t in tasks)
    calls: list[str] = []

    def counting(task: EpisodeTask) -> dict[str, Any]:
        calls.append(task.key)
        return _episode(task)

    again = run_sweep(counting, tasks, tmp_path, workers=1)
    assert calls == [] and len(again) == 12


def test_cut_off_line_is_detected_and_its_episode_rerun(tmp_path: Path) -> None:
    """A results line cut off mid-write is dropped from the file and only that episode runs again."""
    tasks = make_tasks(["s1"], ["a"], 3, seed=0)
    run_sweep(_episode, tasks, tmp_path, workers=1)
    path = tmp_path / RESULTS_FILE
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:2]) + "\n" + lines[2][: len(lines[2]) // 2])
    records, bad = read_results(path)
    assert bad == 1 and len(records) == 2
    assert all(json.loads(line) for line in path.read_text().splitlines())
    calls: list[str] = []

    def counting(task: EpisodeTask) -> dict[str, Any]:
        calls.append(task.key)
        return _episode(task)

    out = run_sweep(counting, tasks, tmp_path, workers=1)
    assert calls == [tasks[2].key] and len(out) == 3


def test_parallel_local_backend_gives_the_same_records(tmp_path: Path) -> None:
    """Two worker processes produce the same set of records as one."""
    tasks = make_tasks(["s1"], ["a", "b"], 2, seed=0)
    par = run_sweep(_episode, tasks, tmp_path / "p", workers=2)
    seq = run_sweep(_episode, tasks, tmp_path / "s", workers=1)
    assert sorted(json.dumps(r, sort_keys=True) for r in par) == sorted(
        json.dumps(r, sort_keys=True) for r in seq)
