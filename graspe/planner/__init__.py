"""graspe/planner: the reliability-aware DWA (Algorithm 1), velocity shaping, and the navigator loop."""

from graspe.planner.dwa import CandidateScore, Decision, DecisionMode, DWAConfig, DWAPlanner
from graspe.planner.navigator import CycleRecord, EpisodeResult, Navigator, NavigatorMode
from graspe.planner.shaping import SPOT_LIMITS, CommandStreamer, TwistLimits, VelocityShaper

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
