"""Tests of the resumable sweep machinery."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from harness.errors import HarnessError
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


def test_another_planner_has_its_own_keys(tmp_path: Path) -> None:
    """The default planner keeps the plain key (older sweeps resume); another planner's episodes have
    their own keys, so they run beside the default's in one folder."""
    plain = make_tasks(["s1"], ["a"], 2, seed=0)
    cautious = make_tasks(["s1"], ["a"], 2, seed=0, planner="cautious")
    assert plain[1].key == "s1/a/1" and cautious[1].key == "s1/a+cautious/1"
    run_sweep(_episode, plain, tmp_path, workers=1)
    records = run_sweep(_episode, cautious, tmp_path, workers=1)
    assert [r["planner"] for r in records] == ["cautious", "cautious"]
    assert len(read_results(tmp_path / RESULTS_FILE)[0]) == 4


def test_resuming_with_other_settings_is_refused(tmp_path: Path) -> None:
    """Records under the same keys run with another mode, seed or timeout are not taken as done: the
    sweep stops with an error naming the episode, the setting and both values, and writes nothing."""
    run_sweep(_episode, make_tasks(["s1"], ["a"], 2, seed=0, mode="ideal"), tmp_path, workers=1)
    before = (tmp_path / RESULTS_FILE).read_bytes()
    for kwargs, named in (({"mode": "legged"}, "mode='ideal'"), ({"timeout_s": 30.0}, "timeout_s=90.0")):
        with pytest.raises(HarnessError, match=f"s1/a/0 run with {named}"):
            run_sweep(_episode, make_tasks(["s1"], ["a"], 2, seed=0, **kwargs), tmp_path, workers=1)
    with pytest.raises(HarnessError, match="seed=0, and this sweep asks for seed=5"):
        run_sweep(_episode, make_tasks(["s1"], ["a"], 2, seed=5), tmp_path, workers=1)
    with pytest.raises(HarnessError, match="runtime='torch', and this sweep asks for runtime='onnxruntime'"):
        run_sweep(_episode, make_tasks(["s1"], ["a"], 2, seed=0, runtime="onnxruntime"), tmp_path, workers=1)
    assert (tmp_path / RESULTS_FILE).read_bytes() == before


def test_a_record_without_a_runtime_ran_in_pytorch(tmp_path: Path) -> None:
    """Records written before tasks had a runtime count as PyTorch's: they resume a PyTorch sweep and
    refuse an ONNX Runtime one."""
    run_sweep(_episode, make_tasks(["s1"], ["a"], 1, seed=0), tmp_path, workers=1)
    path = tmp_path / RESULTS_FILE
    old = [json.loads(line) for line in path.read_text().splitlines()]
    path.write_text("".join(json.dumps({k: v for k, v in r.items() if k != "runtime"}) + "\n" for r in old))
    resumed = run_sweep(_episode, make_tasks(["s1"], ["a"], 1, seed=0), tmp_path, workers=1)
    assert [r["key"] for r in resumed] == ["s1/a/0"] and "runtime" not in resumed[0]  # taken as done
    with pytest.raises(HarnessError, match="runtime='torch'"):
        run_sweep(_episode, make_tasks(["s1"], ["a"], 1, seed=0, runtime="onnxruntime"), tmp_path, workers=1)


def _parallel_sum(task: EpisodeTask) -> dict[str, Any]:
    import torch

    return {**task_fields(task), "success": bool(torch.ones(64, 64, 64, 64).exp().sum() > 0)}


def test_workers_do_not_inherit_the_callers_openmp_pool(tmp_path: Path) -> None:
    """A caller that ran a parallel torch operation (it trained a model, say) and then starts a
    parallel sweep gets its records: the workers do not fork from it (a forked child's first
    parallel operation would wait for the parent's OpenMP threads, which it does not have)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        assert torch.ones(64, 64, 64, 64).exp().sum() > 0
        records = run_sweep(_parallel_sum, make_tasks(["s1"], ["a"], 2, seed=0), tmp_path, workers=2)
    finally:
        torch.set_num_threads(threads)
    assert [r["success"] for r in records] == [True, True]
