"""Two sweeps side by side, episode by episode: did a change make a method better or worse?

The episodes of a sweep are seeded by trial (start jitter, sensor noise), so trial ``i`` of a cell in
one sweep and trial ``i`` of the same cell in another met the same start and the same noise: the pairs
are matched, and a cell's change is judged by its *discordant* pairs alone (McNemar's exact test): of
the pairs where exactly one sweep succeeded, how many went each way. Under "no change" each such pair
is a fair coin, so the two-sided p-value is the binomial tail of the smaller count, doubled. With
many cells some would cross any level by chance, so the cells' verdicts use Holm's step-down
adjustment of their p-values by default (the family-wise error rate stays at ``alpha``); the total
over all pairs is one test and is not adjusted.

A cell is the scenario and the method (the record's ``method``, whatever its planner), so a sweep of
the cautious planner compares with one of the default planner; a folder holding one method under two
planners is refused unless a planner is chosen for it.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scenarios.sweep import RESULTS_FILE, read_results
from scenarios.tables import FAILURE_KINDS, failure_kind

__all__ = ["CellComparison", "compare_records", "comparison_markdown", "comparison_total", "holm",
           "load_sweep", "mcnemar_exact"]


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for ``b`` pairs that went one way and ``c`` the other."""
    if b < 0 or c < 0:
        raise ValueError(f"discordant counts must be >= 0 (got {b}, {c})")
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


@dataclass(frozen=True)
class CellComparison:
    """One scenario and method in both sweeps, over the trials both ran.

    Attributes:
        scenario, method: The cell.
        base_label, new_label: The method as each sweep's tables name it (``graspe+cautious``, ...).
        pairs: Trials run in both.
        base_successes, new_successes: Successes among them.
        lost: Pairs that succeeded in the base and failed in the new sweep.
        gained: Pairs that failed in the base and succeeded in the new sweep.
        p_value: McNemar's exact two-sided p-value of ``lost`` against ``gained``.
        p_adjusted: ``p_value`` after Holm's adjustment over the compared cells (or the same, without
            a correction); the verdict uses it.
        base_failures, new_failures: Failures by kind (:data:`FAILURE_KINDS`).
    """

    scenario: str
    method: str
    base_label: str
    new_label: str
    pairs: int
    base_successes: int
    new_successes: int
    lost: int
    gained: int
    p_value: float
    p_adjusted: float
    base_failures: dict[str, int]
    new_failures: dict[str, int]

    def verdict(self, alpha: float) -> str:
        """``worse`` or ``better`` when the change is significant at ``alpha``, else ``same``."""
        return _verdict(self.lost, self.gained, self.p_adjusted, alpha)

    def to_dict(self, alpha: float) -> dict[str, Any]:
        """The comparison as plain JSON types, with its verdict at ``alpha``."""
        return {
            "scenario": self.scenario, "method": self.method, "base_label": self.base_label,
            "new_label": self.new_label, "pairs": self.pairs, "base_successes": self.base_successes,
            "new_successes": self.new_successes, "lost": self.lost, "gained": self.gained,
            "p_value": round(self.p_value, 6), "p_adjusted": round(self.p_adjusted, 6),
            "verdict": self.verdict(alpha),
            "base_failures": self.base_failures, "new_failures": self.new_failures,
        }


def load_sweep(folder: str | Path, planner: str | None = None) -> list[dict[str, Any]]:
    """The complete episode records of a sweep folder (read only; a cut-off line is skipped), those of
    ``planner`` alone when given.

    Raises:
        HarnessError: If the folder has no ``episodes.jsonl``, or no record of ``planner``.
    """
    from harness.errors import HarnessError

    path = Path(folder) / RESULTS_FILE
    if not path.is_file():
        raise HarnessError(f"{folder} holds no {RESULTS_FILE}: expected a folder written by graspe run "
                           "or graspe reproduce")
    records, _ = read_results(path, repair=False)
    if planner is not None:
        records = [r for r in records if r.get("planner", "default") == planner]
        if not records:
            raise HarnessError(f"{path} holds no episode of the {planner!r} planner")
    return records


def _index(records: Iterable[Mapping[str, Any]], where: str) -> dict[tuple[str, str, int], Mapping[str, Any]]:
    """Records by (scenario, method, trial); a method under two planners is refused."""
    from harness.errors import HarnessError

    planners: dict[tuple[str, str], set[str]] = {}
    out: dict[tuple[str, str, int], Mapping[str, Any]] = {}
    for r in records:
        cell = (str(r["scenario"]), str(r["method"]))
        planners.setdefault(cell, set()).add(str(r.get("planner", "default")))
        out[(*cell, int(r["trial"]))] = r
    for (scenario, method), names in planners.items():
        if len(names) > 1:
            raise HarnessError(
                f"{where} holds {method} in {scenario} under the planners {', '.join(sorted(names))}; "
                "choose one with --base-planner / --new-planner")
    return out


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given."""
    order = sorted(range(len(p_values)), key=lambda i: p_values[i])
    out = [1.0] * len(p_values)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p_values) - rank) * p_values[i]))
        out[i] = running
    return out


def compare_records(base: Sequence[Mapping[str, Any]], new: Sequence[Mapping[str, Any]],
                    base_name: str = "base", new_name: str = "new",
                    correction: str = "holm") -> list[CellComparison]:
    """Every cell both sweeps ran, over the trials both ran, ordered by scenario then method.

    Args:
        base, new: Episode records of the two sweeps.
        base_name, new_name: How errors name them.
        correction: ``holm`` (Holm's adjustment of the cells' p-values) or ``none``.

    Raises:
        HarnessError: If the sweeps share no episode, one holds a method under two planners, a pair
            ran with different seeds, or the correction is unknown.
    """
    from harness.errors import HarnessError
    from scenarios.sweep import record_label

    if correction not in ("holm", "none"):
        raise HarnessError(f"unknown correction {correction!r}: expected holm or none")
    a, b = _index(base, base_name), _index(new, new_name)
    common = sorted(set(a) & set(b))
    if not common:
        raise HarnessError(f"{base_name} and {new_name} share no episode (same scenario, method and trial)")
    cells: dict[tuple[str, str], list[tuple[Mapping[str, Any], Mapping[str, Any]]]] = {}
    for key in common:
        seeds = (a[key].get("seed"), b[key].get("seed"))
        if seeds[0] != seeds[1]:  # the pairing rests on the same start jitter and sensor noise
            raise HarnessError(
                f"{key[0]}/{key[1]} trial {key[2]} ran with seed {seeds[0]} in {base_name} and "
                f"{seeds[1]} in {new_name}: paired trials need the same seed (the same --seed)")
        cells.setdefault(key[:2], []).append((a[key], b[key]))
    out = []
    for (scenario, method), pairs in sorted(cells.items()):
        ok_a = [bool(x["success"]) for x, _ in pairs]
        ok_b = [bool(y["success"]) for _, y in pairs]
        lost = sum(1 for x, y in zip(ok_a, ok_b, strict=True) if x and not y)
        gained = sum(1 for x, y in zip(ok_a, ok_b, strict=True) if y and not x)
        p = mcnemar_exact(lost, gained)
        fa = Counter(k for k in (failure_kind(x) for x, _ in pairs) if k)
        fb = Counter(k for k in (failure_kind(y) for _, y in pairs) if k)
        out.append(CellComparison(
            scenario=scenario, method=method, base_label=record_label(pairs[0][0]),
            new_label=record_label(pairs[0][1]), pairs=len(pairs), base_successes=sum(ok_a),
            new_successes=sum(ok_b), lost=lost, gained=gained, p_value=p,
            p_adjusted=p, base_failures={k: fa.get(k, 0) for k in FAILURE_KINDS},
            new_failures={k: fb.get(k, 0) for k in FAILURE_KINDS},
        ))
    if correction == "holm":
        adjusted = holm([c.p_value for c in out])
        out = [dataclasses.replace(c, p_adjusted=p) for c, p in zip(out, adjusted, strict=True)]
    return out


def _verdict(lost: int, gained: int, p_value: float, alpha: float) -> str:
    if p_value < alpha and lost != gained:
        return "worse" if lost > gained else "better"
    return "same"


def comparison_total(cells: Sequence[CellComparison], alpha: float) -> dict[str, Any]:
    """All the cells' pairs together: counts, McNemar's p-value over every pair, the verdict."""
    lost, gained = sum(c.lost for c in cells), sum(c.gained for c in cells)
    fa, fb = Counter[str](), Counter[str]()
    for c in cells:
        fa.update(c.base_failures)
        fb.update(c.new_failures)
    p = mcnemar_exact(lost, gained)
    return {
        "pairs": sum(c.pairs for c in cells), "base_successes": sum(c.base_successes for c in cells),
        "new_successes": sum(c.new_successes for c in cells), "lost": lost, "gained": gained,
        "p_value": round(p, 6), "verdict": _verdict(lost, gained, p, alpha),
        "base_failures": {k: fa.get(k, 0) for k in FAILURE_KINDS},
        "new_failures": {k: fb.get(k, 0) for k in FAILURE_KINDS},
    }


def _adjusted(d: Mapping[str, Any]) -> str:
    p = d.get("p_adjusted")
    return "" if p is None or p == d["p_value"] else f"; {p:.3f}"


def _failures(counts: Mapping[str, int]) -> str:
    return " / ".join(str(counts.get(k, 0)) for k in FAILURE_KINDS)


def comparison_markdown(cells: Sequence[CellComparison], alpha: float) -> str:
    """The comparison as a Markdown table, one row per cell and a total row (:func:`comparison_total`)."""
    lines = [
        "| scenario | method | pairs | successes base -> new | lost / gained | p (McNemar; Holm) | verdict "
        "| failures base: collision / stalled / timeout / out of bounds / other | new |",
        "|---|---|---:|---|---|---:|---|---|---|",
    ]
    rows = [(c.scenario, c.method if c.base_label == c.new_label else f"{c.base_label} -> {c.new_label}",
             c.to_dict(alpha)) for c in cells]
    rows.append(("all", "all", comparison_total(cells, alpha)))
    for scenario, method, d in rows:
        lines.append(
            f"| {scenario} | {method} | {d['pairs']} | {d['base_successes']} -> {d['new_successes']} "
            f"| {d['lost']} / {d['gained']} | {d['p_value']:.3f}{_adjusted(d)} | {d['verdict']} "
            f"| {_failures(d['base_failures'])} | {_failures(d['new_failures'])} |"
        )
    return "\n".join(lines) + "\n"
