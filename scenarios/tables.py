"""Tables I and II of the paper from episode records: aggregation, Wilson intervals, Markdown and CSV.

An episode record is one JSON object per episode (see :mod:`scenarios.runner`); the fields used here are
``scenario``, ``method``, ``success``, ``norm_length``, ``fpr``, ``fnr`` (``None`` for a method without a
predictor or a trial that met no candidate of that class) and ``cycle_ms`` (per-cycle latencies).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from scenarios.sweep import label_method, record_label

# Table I of the paper (success rate in %, normalised trajectory length, FPR, FNR) per scenario 1-4.
PAPER_TABLE1: dict[str, dict[str, tuple[float | None, ...]]] = {
    "dwa": {"success": (0, 20, 0, 70), "norm_length": (0.38, 0.56, 0.33, 1.32),
            "fpr": (None, None, None, None), "fnr": (None, None, None, None)},
    "graspe-no-agnn": {"success": (10, 20, 10, 0), "norm_length": (0.42, 0.63, 0.38, 0.43),
                       "fpr": (0.42, 0.58, 0.53, 0.55), "fnr": (0.48, 0.55, 0.59, 0.61)},
    "graspe-no-reliability": {"success": (50, 40, 40, 60), "norm_length": (0.89, 1.25, 0.96, 0.77),
                              "fpr": (0.28, 0.31, 0.25, 0.36), "fnr": (0.22, 0.25, 0.29, 0.19)},
    "graspe": {"success": (70, 70, 80, 80), "norm_length": (1.11, 1.09, 1.15, 1.23),
               "fpr": (0.15, 0.18, 0.12, 0.21), "fnr": (0.09, 0.16, 0.17, 0.19)},
}
"""The paper's Table I for the methods this project implements (GA-Nav, NMFNet, PAAD come later)."""

PAPER_TABLE2_HZ: dict[str, float] = {
    "graspe-no-agnn": 19.415, "graspe-no-reliability": 9.167, "graspe": 8.873,
}
"""The paper's Table II (inference rate on the robot's computer) [Hz]."""

TABLE1_COLUMNS = ("scenario", "method", "trials", "success_rate", "success_ci_low", "success_ci_high",
                  "norm_traj_length", "fpr", "fnr")
TABLE2_COLUMNS = ("method", "rate_hz")


FAILURE_KINDS = ("collision", "stalled", "timeout", "out_of_bounds", "other")
"""How an episode failed, coarsely: :func:`failure_kind`."""


def failure_kind(record: Mapping[str, Any]) -> str | None:
    """``None`` for a success, else one of :data:`FAILURE_KINDS` (``stalled``: no candidate passed for
    the fallback's whole turn; ``other``: a fall, stuck, not reached, a planner error)."""
    if record.get("success"):
        return None
    failure = str(record.get("failure") or "")
    if failure.startswith("collision"):
        return "collision"
    if failure.startswith("planner stalled"):
        return "stalled"
    if failure == "timeout":
        return "timeout"
    if failure == "out of bounds":
        return "out_of_bounds"
    return "other"


def failure_counts(records: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Failures by kind per scenario and method label, one row each, ordered by scenario then method:
    ``scenario``, ``method``, ``trials`` and a count per :data:`FAILURE_KINDS` (what Table I's success
    rate leaves out)."""
    counts: dict[tuple[str, str], dict[str, Any]] = {}
    for r in records:
        key = (str(r["scenario"]), record_label(r))
        empty = {"scenario": key[0], "method": key[1], "trials": 0, **dict.fromkeys(FAILURE_KINDS, 0)}
        cell = counts.setdefault(key, empty)
        cell["trials"] += 1
        kind = failure_kind(r)
        if kind is not None:
            cell[kind] += 1
    return [counts[k] for k in sorted(counts)]


def failures_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """:func:`failure_counts` as a Markdown table."""
    head = " | ".join(k.replace("_", " ") for k in FAILURE_KINDS)
    lines = [f"| scenario | method | trials | {head} |", "|---|---|---:|" + "---:|" * len(FAILURE_KINDS)]
    for c in rows:
        kinds = " | ".join(str(c[k]) for k in FAILURE_KINDS)
        lines.append(f"| {c['scenario']} | {c['method']} | {c['trials']} | {kinds} |")
    return "\n".join(lines) + "\n"


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default).

    Args:
        successes: Number of successes k.
        trials: Number of trials n (0 gives the uninformative interval (0, 1)).
        z: Standard normal quantile of the confidence level.

    Returns:
        ``(low, high)`` in [0, 1].
    """
    if trials < 0 or not 0 <= successes <= trials:
        raise ValueError(f"expected 0 <= successes <= trials (got {successes} of {trials})")
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def _mean(values: Iterable[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return sum(vals) / len(vals) if vals else None


def _median(values: Sequence[float]) -> float | None:
    if not values:
        return None
    s = sorted(values)
    mid = len(s) // 2
    return s[mid] if len(s) % 2 else 0.5 * (s[mid - 1] + s[mid])


@dataclass(frozen=True)
class Table1Row:
    """One cell group of Table I: a scenario and a method over its trials."""

    scenario: str
    method: str
    trials: int
    successes: int
    success_ci: tuple[float, float]
    norm_traj_length: float | None
    fpr: float | None
    fnr: float | None

    @property
    def success_rate(self) -> float:
        """Fraction of successful trials."""
        return self.successes / self.trials if self.trials else 0.0

    def as_csv_row(self) -> dict[str, Any]:
        """The row with the columns of ``table1.csv``."""
        return {
            "scenario": self.scenario, "method": self.method, "trials": self.trials,
            "success_rate": round(self.success_rate, 4),
            "success_ci_low": round(self.success_ci[0], 4), "success_ci_high": round(self.success_ci[1], 4),
            "norm_traj_length": _round(self.norm_traj_length), "fpr": _round(self.fpr),
            "fnr": _round(self.fnr),
        }


def _round(v: float | None, nd: int = 4) -> float | str:
    return "" if v is None else round(v, nd)


def table1(records: Iterable[Mapping[str, Any]]) -> list[Table1Row]:
    """Aggregate episode records into Table I rows, ordered by scenario then method.

    FPR and FNR are averaged over the trials that met candidates of the class (the paper's
    definition: per trial, then the mean over trials).
    """
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault((str(r["scenario"]), record_label(r)), []).append(r)
    rows = []
    for (scenario, method), rs in sorted(groups.items()):
        k = sum(1 for r in rs if r["success"])
        rows.append(Table1Row(
            scenario=scenario, method=method, trials=len(rs), successes=k,
            success_ci=wilson_interval(k, len(rs)),
            norm_traj_length=_mean(r.get("norm_length") for r in rs),
            fpr=_mean(r.get("fpr") for r in rs), fnr=_mean(r.get("fnr") for r in rs),
        ))
    return rows


def table2(records: Iterable[Mapping[str, Any]]) -> dict[str, float]:
    """Inference rate per method: 1000 / median cycle latency over all its cycles [Hz]."""
    lat: dict[str, list[float]] = {}
    for r in records:
        lat.setdefault(record_label(r), []).extend(float(x) for x in r.get("cycle_ms", []))
    out = {}
    for method, values in sorted(lat.items()):
        med = _median(values)
        if med is not None and med > 0:
            out[method] = 1000.0 / med
    return out


def _scenario_index(scenario: str) -> int | None:
    """Index 0-3 of a scenario id ``s1-...`` .. ``s4-...`` (for the paper's column)."""
    if len(scenario) >= 2 and scenario[0] == "s" and scenario[1].isdigit():
        i = int(scenario[1]) - 1
        return i if 0 <= i < 4 else None
    return None


def _fmt(v: float | None, pct: bool = False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.0f}" if pct else f"{v:.2f}"


def table1_markdown(rows: Sequence[Table1Row]) -> str:
    """Table I as Markdown, ours beside the paper's (success %, 95 % Wilson interval, n)."""
    lines = [
        "| scenario | method | trials | success % [95% CI] | paper | norm. length | paper | FPR | paper "
        "| FNR | paper |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        i = _scenario_index(r.scenario)
        paper = PAPER_TABLE1.get(label_method(r.method))

        def p(key: str, pct: bool = False, paper: Any = paper, i: int | None = i) -> str:
            if paper is None or i is None:
                return "n/a"
            v = paper[key][i]
            return "-" if v is None else (f"{v:.0f}" if pct else f"{v:.2f}")

        lo, hi = r.success_ci
        lines.append(
            f"| {r.scenario} | {r.method} | {r.trials} | {100 * r.success_rate:.0f} "
            f"[{100 * lo:.0f}, {100 * hi:.0f}] | {p('success', True)} | {_fmt(r.norm_traj_length)} "
            f"| {p('norm_length')} | {_fmt(r.fpr)} | {p('fpr')} | {_fmt(r.fnr)} | {p('fnr')} |"
        )
    return "\n".join(lines) + "\n"


def table2_markdown(rates: Mapping[str, float]) -> str:
    """Table II as Markdown, ours beside the paper's."""
    lines = ["| method | rate [Hz] | paper [Hz] |", "|---|---:|---:|"]
    for method, hz in rates.items():
        paper = PAPER_TABLE2_HZ.get(label_method(method))
        lines.append(f"| {method} | {hz:.1f} | {'-' if paper is None else f'{paper:.2f}'} |")
    return "\n".join(lines) + "\n"


def table1_csv(rows: Sequence[Table1Row]) -> str:
    """``table1.csv`` text with :data:`TABLE1_COLUMNS`."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=TABLE1_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r.as_csv_row())
    return buf.getvalue()


def table2_csv(rates: Mapping[str, float]) -> str:
    """``table2.csv`` text with :data:`TABLE2_COLUMNS`."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=TABLE2_COLUMNS, lineterminator="\n")
    w.writeheader()
    for method, hz in rates.items():
        w.writerow({"method": method, "rate_hz": round(hz, 3)})
    return buf.getvalue()
