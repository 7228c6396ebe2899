"""``graspe trace``: one episode, every planner cycle in full, for reading a failure cycle by cycle.

The JSON lines file holds one object per cycle (:func:`scenarios.runner.cycle_trace`): the true pose,
the decision (mode, command, reliabilities, whether the LiDAR was trusted, each candidate's heading,
velocity and distance terms, Q, free path, admissibility, min(E_hat) and gate result, the whole E_hat,
the timings), each candidate's privileged label vector at the true pose, and the nearest non-pliable
objects, and for a method whose model takes the geometric prior each check's free steps per candidate.
The last line is the episode record, as ``graspe run`` writes it, under ``"episode"``.
The terminal shows the outcome and the last cycles as a table, and for such a method how each of the
prior's checks and the model itself agree with the labels over the episode (or over the cycles with the
robot in ``--region``): the share of the free candidates each blocks and of the blocked ones it passes.
``--tagger`` and ``--true-tags`` add rows to that summary: the prior's tagged check with another return
tagger, or with the simulator's own tags, on the same scans (``tagger_free_steps`` in each cycle).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from scenarios.io import write_bytes_atomic


def _bits(flags: list[bool]) -> str:
    return "".join("1" if f else "0" for f in flags)


def _number(v: float | None, width: int) -> str:
    return f"{'-' if v is None else f'{v:.3f}':>{width}}"


def summary_rows(cycles: list[dict[str, Any]]) -> list[str]:
    """One text line per cycle: time, true pose, mode, command, r_img, r_point and the LiDAR switch,
    the chosen candidate's min(E_hat) (``-`` without a predictor or a choice), and per candidate (in the
    planner's order) admissible, passing the gate and truly free as bit strings, then the nearest
    obstacle."""
    lines = [f"{'t':>6} {'x':>7} {'y':>7} {'yaw':>6} {'mode':<14} {'v':>5} {'w':>6} {'r_img':>6} "
             f"{'r_point':>7} lidar {'e_min':>6}  "
             "admissible / passes e_th / free (labels)   nearest obstacle"]
    for c in cycles:
        d = c["decision"]
        cands = d.get("candidates") or []
        adm = _bits([bool(k["admissible"]) for k in cands])
        scored = bool(cands) and cands[0]["passes_e_th"] is not None
        gate = _bits([bool(k["passes_e_th"]) for k in cands]) if scored else "-"
        free = _bits([min(lab) >= 1.0 for lab in c.get("labels", [])]) or "-"
        near = c["nearest"][0] if c.get("nearest") else None
        near_s = f"{near['tag']} at {near['distance_m']:.2f} m" if near else "-"
        chosen = d.get("chosen")
        e_min = None if chosen is None else cands[chosen]["e_min"]
        x, y, yaw = c["true_pose"]
        lines.append(
            f"{c['t']:6.1f} {x:7.2f} {y:7.2f} {yaw:6.2f} {d['mode']:<14} "
            f"{d['v_mps']:5.2f} {d['w_radps']:6.2f} {_number(d.get('r_img'), 6)} "
            f"{_number(d.get('r_point'), 7)} "
            f"{'on ' if d['lidar_trusted'] else 'off'}   {_number(e_min, 6)}  "
            f"{adm} / {gate} / {free}   {near_s}"
        )
    return lines


def prior_row_summary(cycles: list[dict[str, Any]],
                      region: tuple[float, float, float, float] | None = None) -> list[dict[str, Any]]:
    """How each check of the geometric prior, and the model at e_th, agree with the privileged labels
    over the traced ``cycles`` that hold the prior (those with the true pose inside ``region``,
    ``(x_min, x_max, y_min, y_max)`` [m], if given).

    One dict per check in the prior's order (then the rows of other taggers, ``tagger_free_steps``,
    :func:`scenarios.runner.tagger_free_steps`), then ``"model at e_th"``: ``row``, the counts of ``free``
    and ``blocked`` candidates (labels free through the horizon or not), ``blocks_free`` (the share of
    the free ones the row blocks somewhere on the horizon, or that fail the model's gate: its FNR) and
    ``passes_blocked`` (the share of the blocked ones it leaves free, or that pass the gate: its FPR);
    ``None`` for a share of no candidates. Empty when no cycle holds the prior.
    """
    counts: dict[str, list[int]] = {}  # row: free, blocked, blocks free, passes blocked
    model = [0, 0, 0, 0]
    for c in cycles:
        steps, labels = {**c.get("prior_free_steps", {}), **c.get("tagger_free_steps", {})}, c.get("labels")
        if not steps or not labels:
            continue
        if region is not None:
            x, y = c["true_pose"][0], c["true_pose"][1]
            if not (region[0] <= x <= region[1] and region[2] <= y <= region[3]):
                continue
        free = [min(lab) >= 1.0 for lab in labels]
        horizon = len(labels[0])
        for name, free_steps in steps.items():
            tally = counts.setdefault(name, [0, 0, 0, 0])
            for f, s in zip(free, free_steps, strict=True):
                tally[0 if f else 1] += 1
                tally[2 if f else 3] += (s < horizon) if f else (s >= horizon)
        for f, cand in zip(free, c["decision"].get("candidates") or [], strict=False):
            if cand["passes_e_th"] is None:
                continue
            model[0 if f else 1] += 1
            model[2 if f else 3] += (not cand["passes_e_th"]) if f else bool(cand["passes_e_th"])
    if not counts:
        return []

    def shares(name: str, t: list[int]) -> dict[str, Any]:
        return {"row": name, "free": t[0], "blocked": t[1],
                "blocks_free": t[2] / t[0] if t[0] else None,
                "passes_blocked": t[3] / t[1] if t[1] else None}

    return [*(shares(n, t) for n, t in counts.items()), shares("model at e_th", model)]


def prior_summary_lines(summary: list[dict[str, Any]]) -> list[str]:
    """:func:`prior_row_summary` as a text table."""
    width = max([len(r["row"]) for r in summary] + [5])
    lines = [f"{'check':<{width}} {'free':>6} {'blocked':>7}  blocks free  passes blocked"]
    for r in summary:
        lines.append(f"{r['row']:<{width}} {r['free']:>6} {r['blocked']:>7}  "
                     f"{_number(r['blocks_free'], 11)}  {_number(r['passes_blocked'], 14)}")
    return lines


def _region_arg(text: str | None) -> tuple[float, float, float, float] | None:
    from harness.errors import HarnessError

    if text is None:
        return None
    try:
        x0, x1, y0, y1 = (float(v) for v in text.split(","))
    except ValueError:
        raise HarnessError(f"--region: expected X_MIN,X_MAX,Y_MIN,Y_MAX in metres (got {text!r})") from None
    if not (x0 < x1 and y0 < y1) or not all(math.isfinite(v) for v in (x0, x1, y0, y1)):
        raise HarnessError(f"--region: expected finite X_MIN < X_MAX and Y_MIN < Y_MAX (got {text!r})")
    return (x0, x1, y0, y1)


def _taggers_arg(values: list[str]) -> dict[str, Any]:
    """``--tagger [NAME=]PATH`` options as ``{name: tagger}`` (the name defaults to the file's stem)."""
    from graspe.fusion.tagger import load_tagger
    from harness.errors import HarnessError

    out: dict[str, Any] = {}
    for v in values:
        name, _, path = v.rpartition("=")
        name = name or Path(path).stem
        if name in out:
            raise HarnessError(f"--tagger: the name {name!r} is given twice; name them NAME=PATH")
        out[name] = load_tagger(path)
    return out


def _cmd_trace(args: argparse.Namespace) -> int:
    from scenarios.commands.run import _methods_arg, _scenarios_arg
    from scenarios.methods import get_method
    from scenarios.runner import run_episode
    from scenarios.sweep import EpisodeTask

    scenario = _scenarios_arg(args.scenario)[0]
    method = _methods_arg(args.method)[0]
    region = _region_arg(args.region)
    if args.trial < 0:
        from harness.errors import HarnessError

        raise HarnessError(f"--trial must be >= 0 (got {args.trial})")
    task = EpisodeTask(scenario, method, args.trial, args.seed + args.trial, mode=args.mode,
                       timeout_s=args.timeout, planner=args.planner, runtime=args.runtime)
    cycles: list[dict[str, Any]] = []
    taggers = _taggers_arg(args.tagger or [])
    if taggers or args.true_tags:
        from harness.errors import HarnessError
        from scenarios.runner import TRUE_TAGS_ROW

        m = get_method(method)
        if m.variant is None:
            raise HarnessError(f"--tagger and --true-tags score rows beside a model's; method {method} has "
                               "none")
        taken = sorted(set(taggers) & {TRUE_TAGS_ROW, "model at e_th", *m.prior.checks})
        if taken:
            raise HarnessError(f"--tagger: the name {taken[0]!r} is a row of the summary already; name it "
                               "NAME=PATH")
    record = run_episode(task, models_dir=args.models, trace=cycles.append, taggers=taggers,
                         true_tags=args.true_tags)
    lines = [json.dumps(c, allow_nan=False) for c in cycles]
    lines.append(json.dumps({"episode": record}, allow_nan=False))
    out = write_bytes_atomic(Path(args.out), ("\n".join(lines) + "\n").encode())
    outcome = "goal reached" if record["success"] else f"failed: {record['failure']}"
    print(f"{scenario} {task.label} trial {args.trial} (seed {task.seed}): {outcome} after "
          f"{record['time_s']:.1f} s, {len(cycles)} cycles -> {out}")
    if args.last > 0:
        print("\n".join(summary_rows(cycles[-args.last:])))
    summary = prior_row_summary(cycles, region)
    if summary:
        where = "" if region is None else " with the robot in x {:g}..{:g}, y {:g}..{:g} m".format(*region)
        print(f"\nthe prior's checks and the model against the labels, over the cycles{where}:")
        print("\n".join(prior_summary_lines(summary)))
    elif region is not None:
        print(f"no cycle with the prior's rows had the robot in the region {args.region}")
    return 0


def register(sub: Any, bench: Any) -> None:
    """Add ``trace``."""
    from scenarios.commands.run import planner_arg, runtime_arg

    p = sub.add_parser("trace", help="one episode with every planner cycle in full (JSON lines), to read a "
                                     "failure cycle by cycle")
    p.add_argument("--scenario", required=True, help="scenario id (graspe scenario list)")
    from scenarios.methods import method_names

    p.add_argument("--method", required=True, help=f"method name ({', '.join(method_names())})")
    p.add_argument("--trial", type=int, default=0, help="trial index, as in graspe run (default 0)")
    p.add_argument("--seed", type=int, default=0, help="base seed; the episode uses seed + trial (default 0)")
    p.add_argument("--mode", choices=("ideal", "legged"), default="ideal",
                   help="simulated base (default ideal)")
    p.add_argument("--timeout", type=float, default=80.0, help="simulated time limit [s] (default 80)")
    planner_arg(p)
    runtime_arg(p)
    p.add_argument("--models", default=None, help="folder of <method>.pt checkpoints (default: shipped)")
    p.add_argument("--out", required=True, help="JSON lines file to write")
    p.add_argument("--last", type=int, default=20, help="cycles to show at the end (default 20; 0: none)")
    p.add_argument("--region", default=None, metavar="X_MIN,X_MAX,Y_MIN,Y_MAX",
                   help="for a method with the geometric prior: count only the cycles with the robot in "
                        "this box of the world [m] in the summary of the prior's checks against the labels")
    p.add_argument("--tagger", action="append", metavar="[NAME=]PATH",
                   help="for a method with a model: also run the prior's tagged check (the planner's margin, "
                        "the returns marked at the tagger's threshold) with this return tagger on each "
                        "scored cycle's scan, as a row of the summary named NAME (default: the file's "
                        "stem); repeatable; the robot's drive is unchanged")
    p.add_argument("--true-tags", action="store_true",
                   help="for a method with a model: also that check with the returns the simulator tags as "
                        "trees, bushes or rocks (a perfect tagger), as the row 'true tags'")
    p.set_defaults(func=_cmd_trace)
