"""graspe/planner: the reliability-aware DWA (Algorithm 1), velocity shaping, and the navigator loop.

The names below are loaded on first use (PEP 562), so that importing one of the package's modules
(``graspe.planner.geometry`` for the model's prior, ``graspe.planner.config`` for a preset) does not
also import the planner, the navigator and ruckig.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from graspe.planner.dwa import CandidateScore, Decision, DecisionMode, DWAConfig, DWAPlanner
    from graspe.planner.navigator import CycleRecord, EpisodeResult, Navigator, NavigatorMode
    from graspe.planner.shaping import SPOT_LIMITS, CommandStreamer, TwistLimits, VelocityShaper

_HOMES: dict[str, str] = {
    **dict.fromkeys(("CandidateScore", "Decision", "DecisionMode", "DWAConfig", "DWAPlanner"), "dwa"),
    **dict.fromkeys(("CycleRecord", "EpisodeResult", "Navigator", "NavigatorMode"), "navigator"),
    **dict.fromkeys(("SPOT_LIMITS", "CommandStreamer", "TwistLimits", "VelocityShaper"), "shaping"),
}

__all__ = [
    "SPOT_LIMITS",
    "CandidateScore",
    "CommandStreamer",
    "CycleRecord",
    "DWAConfig",
    "DWAPlanner",
    "Decision",
    "DecisionMode",
    "EpisodeResult",
    "Navigator",
    "NavigatorMode",
    "TwistLimits",
    "VelocityShaper",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
