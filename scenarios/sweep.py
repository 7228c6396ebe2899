"""Resumable episode sweeps: tasks, a JSON-lines result file, local process or Ray execution.

Every finished episode is one JSON line appended (and flushed) to ``DIR/episodes.jsonl``. On a restart the
file is read back: complete lines count as done, a line cut off mid-write (the process was killed) is
detected, dropped (the file is rewritten atomically without it) and its episode runs again. So an
interrupted sweep loses at most the episodes in flight.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from harness.pool import worker_pool
from scenarios.io import write_bytes_atomic

RESULTS_FILE = "episodes.jsonl"


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run.

    Attributes:
        scenario: Scenario id.
        method: Method name (see :mod:`scenarios.methods`).
        trial: Trial index within the (scenario, method) cell.
        seed: Seed of the episode (sensor noise, start jitter).
        mode: Base mode, ``ideal`` or ``legged``.
        timeout_s: Simulated time limit of the episode [s].
        realtime: Whether the episode runs in real-time mode instead of lockstep.
        planner: The planner's configuration, a :data:`~graspe.planner.config.PLANNER_PRESETS` name.
        runtime: What runs the model's encoders, ``torch`` or ``onnxruntime``
            (:class:`~graspe.fusion.model.GraspePredictor`).
    """

    scenario: str
    method: str
    trial: int
    seed: int
    mode: str = "ideal"
    timeout_s: float = 90.0
    realtime: bool = False
    planner: str = "default"
    runtime: str = "torch"

    @property
    def label(self) -> str:
        """The method as the tables name it: ``method``, or ``method+planner`` for another planner."""
        return method_label(self.method, self.planner)

    @property
    def key(self) -> str:
        """Unique key of the episode in a sweep."""
        return f"{self.scenario}/{self.label}/{self.trial}"


_LABEL_SEP = "+"


def method_label(method: str, planner: str | None = "default") -> str:
    """``method``, or ``method+planner`` when the planner is not the default one."""
    return method if planner in (None, "default") else f"{method}{_LABEL_SEP}{planner}"


def label_method(label: str) -> str:
    """The method of a label (:func:`method_label`'s inverse in its first part)."""
    return label.split(_LABEL_SEP, 1)[0]


def record_label(record: Mapping[str, Any]) -> str:
    """The method label of an episode record (records written before ``planner`` existed are
    ``default``)."""
    return method_label(str(record["method"]), record.get("planner"))


# The task fields that change what an episode does; a record under the same key must agree on them.
_SETTINGS = ("seed", "mode", "timeout_s", "realtime", "runtime")
# What a record without the field ran with (records written before it existed).
_RECORD_DEFAULTS: dict[str, Any] = {"runtime": "torch"}


def make_tasks(scenarios: Sequence[str], methods: Sequence[str], trials: int, seed: int,
               **kwargs: Any) -> list[EpisodeTask]:
    """The cross product of scenarios, methods and trials; trial i uses seed ``seed + i`` for every method
    so that methods meet the same start jitter and sensor noise. Ordered trial by trial, so that an
    interrupted sweep has every cell equally far along."""
    return [EpisodeTask(s, m, i, seed + i, **kwargs)
            for i in range(trials) for s in scenarios for m in methods]


def read_results(path: Path, repair: bool = True) -> tuple[list[dict[str, Any]], int]:
    """Complete records of a results file and the number of cut-off lines dropped from it.

    A line that does not parse as a JSON object with a ``key`` is cut off; if any is found and
    ``repair`` is true, the file is rewritten (atomically) with the complete lines only.
    """
    if not path.exists():
        return [], 0
    records: list[dict[str, Any]] = []
    bad = 0
    raw = path.read_bytes()
    for line in raw.split(b"\n"):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(rec, dict) and "key" in rec:
            records.append(rec)
        else:
            bad += 1
    if repair and (bad or (raw and not raw.endswith(b"\n"))):
        text = "".join(json.dumps(r) + "\n" for r in records)
        write_bytes_atomic(path, text.encode())
    return records, bad


class ResultLog:
    """Appends episode records to a JSON-lines file, one flushed and fsynced line per episode."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(path, "a", encoding="utf-8")

    def append(self, record: dict[str, Any]) -> None:
        """Write one record as a line and make it durable."""
        self._f.write(json.dumps(record) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        """Close the file."""
        self._f.close()


def pending(tasks: Iterable[EpisodeTask], done: Iterable[dict[str, Any]]) -> list[EpisodeTask]:
    """Tasks whose key has no complete record yet."""
    keys = {r["key"] for r in done}
    return [t for t in tasks if t.key not in keys]


def check_settings(tasks: Iterable[EpisodeTask], done: Iterable[dict[str, Any]], where: str) -> None:
    """Refuse to resume into results run with other settings (the records would count as done).

    Raises:
        HarnessError: Naming the first episode, the setting and both values.
    """
    from harness.errors import HarnessError

    by_key = {t.key: t for t in tasks}
    for rec in done:
        task = by_key.get(rec["key"])
        if task is None:
            continue
        for name in _SETTINGS:
            if name not in rec and name not in _RECORD_DEFAULTS:
                continue
            value = rec.get(name, _RECORD_DEFAULTS.get(name))
            if value != getattr(task, name):
                raise HarnessError(
                    f"{where} holds episode {rec['key']} run with {name}={value!r}, and this sweep "
                    f"asks for {name}={getattr(task, name)!r}; use another output folder or the same "
                    "options")


def _run_local(fn: Callable[[EpisodeTask], dict[str, Any]], tasks: Sequence[EpisodeTask],
               workers: int) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        for t in tasks:
            yield fn(t)
        return
    with worker_pool(workers) as pool:
        queue = list(tasks)
        running: set[Future[dict[str, Any]]] = set()
        while queue or running:
            while queue and len(running) < workers:
                running.add(pool.submit(fn, queue.pop(0)))
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                yield fut.result()


def _run_ray(fn: Callable[[EpisodeTask], dict[str, Any]], tasks: Sequence[EpisodeTask],
             address: str | None) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the optional extra
        from harness.errors import HarnessError

        raise HarnessError("--backend ray needs the optional extra: pip install -e '.[ray]'") from exc
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(fn)
        refs = [remote.remote(t) for t in tasks]
        while refs:
            ready, refs = ray.wait(refs, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started:
            ray.shutdown()


def run_sweep(
    fn: Callable[[EpisodeTask], dict[str, Any]],
    tasks: Sequence[EpisodeTask],
    out_dir: str | os.PathLike[str],
    workers: int = 2,
    backend: str = "local",
    ray_address: str | None = None,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the tasks that have no record in ``out_dir`` yet and return all records.

    Args:
        fn: Runs one episode and returns its record (a picklable top-level function); the record gets
            the task's fields and ``key`` added.
        tasks: The whole sweep (finished ones are skipped).
        out_dir: Folder of ``episodes.jsonl``.
        workers: Local processes (``backend="local"``).
        backend: ``local`` or ``ray``.
        ray_address: Address of a Ray cluster (``None``: a local instance).
        on_record: Called with each new record (progress).

    Raises:
        HarnessError: If ``out_dir`` holds records of these episodes run with other settings.
    """
    path = Path(out_dir) / RESULTS_FILE
    done, _ = read_results(path)
    check_settings(tasks, done, str(path))
    todo = pending(tasks, done)
    log = ResultLog(path)
    try:
        runner = _run_ray(fn, todo, ray_address) if backend == "ray" else _run_local(fn, todo, workers)
        for rec in runner:
            log.append(rec)
            done.append(rec)
            if on_record is not None:
                on_record(rec)
    finally:
        log.close()
    wanted = {t.key for t in tasks}
    return [r for r in done if r["key"] in wanted]


def task_fields(task: EpisodeTask) -> dict[str, Any]:
    """The task as record fields (with its key)."""
    return {**asdict(task), "key": task.key}
