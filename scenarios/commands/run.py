"""``graspe run`` (episodes of one scenario and method), ``graspe reproduce`` (Tables I and II) and
``graspe tables`` (the tables of a result folder's episodes)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from scenarios.io import progress, write_bytes_atomic, write_json_atomic

QUICK_TRIALS = 2


def _methods_arg(value: str) -> list[str]:
    from scenarios.methods import get_method

    names = [v.strip() for v in value.split(",") if v.strip()]
    for n in names:
        get_method(n)
    return names


def _scenarios_arg(value: str) -> list[str]:
    from scenarios.registry import get_scenario

    ids = [v.strip() for v in value.split(",") if v.strip()]
    for i in ids:
        get_scenario(i)
    return ids


def _sweep(args: argparse.Namespace, scenarios: list[str], methods: list[str], trials: int,
           out: Path) -> list[dict[str, Any]]:
    from scenarios.runner import episode_worker
    from scenarios.sweep import make_tasks, record_label, run_sweep

    if args.models:
        os.environ["GRASPE_MODELS_DIR"] = str(Path(args.models).resolve())
    tasks = make_tasks(scenarios, methods, trials, args.seed, mode=args.mode, timeout_s=args.timeout,
                       realtime=args.realtime, planner=args.planner, runtime=args.runtime)
    with progress(len(tasks), f"episodes -> {out}", not args.quiet, unit="episode") as bar:
        from scenarios.sweep import RESULTS_FILE, pending, read_results

        done, dropped = read_results(out / RESULTS_FILE)
        if dropped:
            bar.write(f"{dropped} cut-off result line(s) dropped; their episodes run again")
        bar.update(len(tasks) - len(pending(tasks, done)))

        def on_record(rec: dict[str, Any]) -> None:
            bar.update(1)
            status = "ok" if rec["success"] else rec["failure"]
            bar.set_postfix_str(f"{rec['scenario']} {record_label(rec)} {status}")

        return run_sweep(episode_worker, tasks, out, workers=args.workers, backend=args.backend,
                         ray_address=args.ray_address, on_record=on_record)


def _write_tables(records: list[dict[str, Any]], out: Path) -> dict[str, Any]:
    from scenarios.tables import (
        failure_counts,
        failures_markdown,
        table1,
        table1_csv,
        table1_markdown,
        table2,
        table2_csv,
        table2_markdown,
    )

    rows = table1(records)
    failures = failure_counts(records)
    rates = table2(r for r in records if r.get("cycle_ms"))
    write_bytes_atomic(out / "table1.csv", table1_csv(rows).encode())
    write_bytes_atomic(out / "table2.csv", table2_csv(rates).encode())
    md = ("## Table I (ours beside the paper's)\n\n" + table1_markdown(rows)
          + "\n## How the episodes failed\n\n" + failures_markdown(failures)
          + "\n## Table II: inference rate, sensor data in to velocity out\n\n" + table2_markdown(rates))
    write_bytes_atomic(out / "tables.md", md.encode())
    summary = {"table1": [r.as_csv_row() for r in rows], "table2": {k: round(v, 2) for k, v in rates.items()},
               "failures": failures, "episodes": len(records)}
    write_json_atomic(out / "summary.json", summary)
    return {"markdown": md, **summary}


def _cmd_run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    records = _sweep(args, _scenarios_arg(args.scenario), _methods_arg(args.method), args.trials, out)
    result = _write_tables(records, out)
    if args.json:
        print(json.dumps({k: v for k, v in result.items() if k != "markdown"}))
    else:
        print(result["markdown"])
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from scenarios.methods import get_method, method_names
    from scenarios.registry import scenario_ids

    out = Path(args.out)
    trials = QUICK_TRIALS if args.quick and args.trials is None else (args.trials or 20)
    scenarios = _scenarios_arg(args.scenarios) if args.scenarios else list(scenario_ids())
    methods = _methods_arg(args.methods) if args.methods else list(method_names(paper_only=True))
    records = _sweep(args, scenarios, methods, trials, out)
    result = _write_tables(records, out)
    if not args.no_figures:
        from scenarios.figures import plot_prediction_overlays, plot_trajectories

        for scenario in scenarios:
            plot_trajectories(scenario, [r for r in records if r["scenario"] == scenario],
                              out / f"trajectories-{scenario}.png")
        for method in methods:
            if get_method(method).uses_predictor:
                plot_prediction_overlays(scenarios, method, out / f"predictions-{method}.png", args.models)
    _report(args, result, "tables" if args.no_figures else "tables and figures", out,
            "" if args.no_figures else ", trajectories-*.png, predictions-*.png")
    return 0


def _report(args: argparse.Namespace, result: dict[str, Any], what: str, out: Path, figures: str) -> None:
    """Print the summary as JSON (``--json``), or the tables and where they and ``figures`` were written."""
    if args.json:
        print(json.dumps({k: v for k, v in result.items() if k != "markdown"}))
    else:
        print(result["markdown"])
        print(f"{what} in {out}/ (table1.csv, table2.csv, tables.md, summary.json{figures})")


def _cmd_tables(args: argparse.Namespace) -> int:
    from harness.errors import HarnessError
    from scenarios.compare import load_sweep

    folder = Path(args.folder)
    records = load_sweep(folder)
    if not records:
        raise HarnessError(f"{folder / 'episodes.jsonl'} holds no complete episode record")
    result = _write_tables(records, folder)
    if not args.no_figures:
        from scenarios.figures import plot_trajectories

        for scenario in sorted({r["scenario"] for r in records}):
            plot_trajectories(scenario, [r for r in records if r["scenario"] == scenario],
                              folder / f"trajectories-{scenario}.png")
    _report(args, result, f"tables of {result['episodes']} episodes", folder,
            "" if args.no_figures else ", trajectories-*.png")
    return 0


def planner_type(text: str) -> str:
    """A ``--planner`` value, checked and spelt as the tables spell it
    (:func:`graspe.planner.config.planner_name`)."""
    from graspe.errors import ParameterError
    from graspe.planner.config import planner_name

    try:
        return planner_name(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def planner_arg(p: argparse.ArgumentParser) -> None:
    """``--planner``: the planner's configuration (:meth:`graspe.planner.config.DWAConfig.preset`)."""
    p.add_argument("--planner", type=planner_type, default="default", metavar="PRESET[,FIELD=VALUE...]",
                   help="planner configuration: default (Algorithm 1 with the parameter table), cautious "
                        "(the safety options, docs/measured.md), solid (only the solid LiDAR returns are "
                        "obstacles), tracked-turn (the fallback's turn checked against the last "
                        "second's solid returns and the scan's age), tracked-memory (the tracked "
                        "turn, and V_a kept against the remembered obstacles, a low rock in the "
                        "blind zone, while the scan is unreliable), tracked-memory-tagged (its "
                        "obstacles the returns the model's return tagger marks; for the methods whose "
                        "model has one), tracked-memory-tagged-distance (only its distance term's) or "
                        "tracked-memory-tagged-distance-success (that, with 5 min(E_hat) added to Q); "
                        "all but default are not in the paper, and the tables name the methods "
                        "METHOD+PRESET (METHOD+tracked-memory). After the preset, FIELD=VALUE pairs set "
                        "the planner's numbers and flags (DWAConfig's fields, weights.e_th and the "
                        "other weights): tracked-memory-tagged-distance-success,success_weight=3")


def runtime_arg(p: argparse.ArgumentParser) -> None:
    """``--runtime``: what runs the model's encoders (:class:`graspe.fusion.model.GraspePredictor`)."""
    from graspe.fusion.choices import RUNTIMES

    p.add_argument("--runtime", choices=RUNTIMES, default="torch",
                   help="what runs the model's ImgNet and PointNet (and a camera model's segmenter): torch "
                        "(default) or onnxruntime (ONNX Runtime sessions, float32; faster on a CPU without "
                        "bfloat16 instructions, E_hat within 1e-4); a sweep's folder keeps one runtime")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, help="base seed; trial i uses seed + i (default 0)")
    p.add_argument("--mode", choices=("ideal", "legged"), default="ideal",
                   help="simulated base (default ideal: fast; legged: the trot)")
    p.add_argument("--realtime", action="store_true",
                   help="real-time mode: the simulation keeps the wall clock while the planner computes")
    p.add_argument("--timeout", type=float, default=80.0, help="simulated time limit per episode [s]")
    planner_arg(p)
    runtime_arg(p)
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (default: a local instance)")
    p.add_argument("--models", default=None, help="folder of <method>.pt checkpoints (default: shipped)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def register(sub: Any, bench: Any) -> None:
    """Add ``run``, ``reproduce`` and ``tables``."""
    from scenarios.methods import method_names

    paper, every = method_names(paper_only=True), method_names()
    extra = [m for m in every if m not in paper]
    run = sub.add_parser("run", help="episodes of one method in one scenario; resumable")
    run.add_argument("--scenario", required=True, help="scenario id (graspe scenario list)")
    run.add_argument("--method", required=True, help=f"method name ({', '.join(every)})")
    run.add_argument("--trials", type=int, default=10)
    run.add_argument("--out", required=True, help="result folder (episodes.jsonl, summary.json, tables)")
    _common(run)
    run.set_defaults(func=_cmd_run)

    rep = sub.add_parser("reproduce", help="all scenarios x all methods, then Tables I and II and figures")
    rep.add_argument("--trials", type=int, default=None, help="trials per cell (default 20; --quick: 2)")
    rep.add_argument("--quick", action="store_true", help=f"{QUICK_TRIALS} trials per cell")
    rep.add_argument("--scenarios", default=None, help="comma-separated ids (default all)")
    rep.add_argument("--methods", default=None,
                     help=f"comma-separated names (default the paper's: {','.join(paper)}; "
                     f"also: {','.join(extra)})")
    rep.add_argument("--out", default="results", help="result folder (default results/)")
    rep.add_argument("--no-figures", action="store_true", help="skip the trajectory figures")
    _common(rep)
    rep.set_defaults(func=_cmd_reproduce)

    tab = sub.add_parser("tables", help="Tables I and II of every episode in a result folder (a sweep run in "
                         "parts: other methods, planners or scenarios into the same folder)")
    tab.add_argument("folder", help="result folder of graspe run or graspe reproduce (its episodes.jsonl)")
    tab.add_argument("--no-figures", action="store_true", help="skip the trajectory figures")
    tab.add_argument("--json", action="store_true", help="print the summary as JSON")
    tab.set_defaults(func=_cmd_tables)

