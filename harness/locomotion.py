"""Command profiles for a walking robot, and the tracking metrics of ``graspe bench locomotion``.

A profile is a list of :class:`Segment`: a target twist held for a duration and streamed through
graspe's ruckig shaper as expiring commands, or (``stream=False``) a silence in which no command is
sent, so that the last one expires and the robot must halt on its own.

Tracking error follows the issue's definition: the measured base twist averaged over a trailing
0.5 s window, against the shaped command delayed by half that window, skipping 1 s after the start
of each segment and the whole of each silent segment.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from graspe.interfaces import Twist
from graspe.planner.shaping import SPOT_LIMITS, CommandStreamer, TwistLimits
from harness.sim_base import SimBase, SimConfig, StepRecord

REST = Twist()


@dataclass(frozen=True)
class Segment:
    """One piece of a command profile.

    Attributes:
        label: Name shown in plots and reports.
        duration_s: How long the segment lasts [s].
        target: Target twist streamed during the segment.
        stream: ``False`` for a silence: no command is sent and the last one expires.
    """

    label: str
    duration_s: float
    target: Twist = REST
    stream: bool = True


def bench_profile() -> list[Segment]:
    """The fixed profile of ``graspe bench locomotion`` (34 s).

    Ruckig-shaped steps through 0.5, 1.0 and 1.5 m/s forward, yaw rates of +-0.8 rad/s at 0.8 m/s,
    0.3 m/s sideways, a stop, then a command stream that goes silent: the last command expires and
    the robot must halt.
    """
    return [
        Segment("stand", 1.0),
        Segment("forward 0.5", 4.0, Twist(0.5, 0.0, 0.0)),
        Segment("forward 1.0", 4.0, Twist(1.0, 0.0, 0.0)),
        Segment("forward 1.5", 4.0, Twist(1.5, 0.0, 0.0)),
        Segment("turn left", 4.0, Twist(0.8, 0.0, 0.8)),
        Segment("turn right", 4.0, Twist(0.8, 0.0, -0.8)),
        Segment("lateral 0.3", 4.0, Twist(0.0, 0.3, 0.0)),
        Segment("stop", 3.0, Twist()),
        Segment("walk", 3.0, Twist(0.5, 0.0, 0.0)),
        Segment("silence (expiry)", 3.0, stream=False),
    ]


def random_profile(
    duration_s: float,
    rng: np.random.Generator,
    limits: TwistLimits = SPOT_LIMITS,
    hold_s: tuple[float, float] = (1.5, 4.0),
) -> list[Segment]:
    """Random targets within ``limits``, each held for a random time in ``hold_s``."""
    segments: list[Segment] = [Segment("stand", 1.0)]
    total = 1.0
    while total < duration_s:
        hold = float(rng.uniform(*hold_s))
        kind = rng.integers(0, 4)
        v = rng.uniform(limits.lower, limits.upper)
        if kind == 0:  # straight
            v[1:] = 0.0
        elif kind == 1:  # arc
            v[1] = 0.0
        elif kind == 2:  # stop
            v[:] = 0.0
        segments.append(Segment(f"random {len(segments)}", hold, Twist(*map(float, v))))
        total += hold
    return segments


@dataclass
class WalkLog:
    """The control-rate trace of a walk.

    Attributes:
        t: Times [s], (N,).
        commanded: The shaped command in force at each tick (zero when none), (N, 3).
        measured: Base twist in the body frame, (N, 3).
        xy_yaw: Base pose, (N, 3).
        segment: Index of the profile segment at each tick, (N,).
    """

    t: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    xy_yaw: np.ndarray
    segment: np.ndarray
    segments: list[Segment] = field(default_factory=list)
    segment_starts: list[float] = field(default_factory=list)
    falls: int = 0
    wall_s: float = 0.0
    command_xy_yaw: np.ndarray | None = None

    @property
    def sim_s(self) -> float:
        """Simulated duration [s]."""
        return float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0


def run_profile(
    config: SimConfig,
    segments: Sequence[Segment],
    *,
    command_period_s: float = 0.05,
    expiry_s: float = 0.6,
    progress: Callable[[float], None] | None = None,
) -> WalkLog:
    """Drive a fresh :class:`SimBase` through ``segments`` in lockstep and log it."""
    records: list[StepRecord] = []
    seg_index: list[int] = []
    with SimBase(config) as base:
        stream_period = base.clock.declare("command stream", command_period_s)
        streamer = CommandStreamer(base, period_s=command_period_s, expiry_s=expiry_s)
        current = [0]

        def log_tick(record: StepRecord) -> None:
            records.append(record)
            seg_index.append(current[0])

        base.on_control.append(log_tick)
        starts: list[float] = []
        wall0 = time.perf_counter()
        for i, seg in enumerate(segments):
            current[0] = i
            starts.append(base.now())
            streamer.set_target(seg.target)
            steps = base.clock.steps_until(base.now() + seg.duration_s)
            for _ in range(steps):
                if seg.stream and base.clock.due(stream_period):
                    streamer.tick()
                base.step()
            if progress is not None:
                progress(seg.duration_s)
            if not seg.stream:
                streamer.shaper.reset()
        wall = time.perf_counter() - wall0
        falls = len(base.falls)
    return WalkLog(
        t=np.array([r.time_s for r in records]),
        commanded=np.array([r.commanded.as_tuple() for r in records]),
        measured=np.array([r.measured.as_tuple() for r in records]),
        xy_yaw=np.array([(r.pose.x, r.pose.y, r.pose.yaw) for r in records]),
        segment=np.array(seg_index),
        segments=list(segments),
        segment_starts=starts,
        falls=falls,
        wall_s=wall,
    )


def integrate_twist(t: np.ndarray, twist: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Dead-reckon body twists ``(v_x, v_y, w_z)`` into poses ``(x, y, yaw)`` from ``start``."""
    out = np.empty((len(t), 3))
    x, y, yaw = map(float, start)
    out[0] = (x, y, yaw)
    for i in range(1, len(t)):
        dt = t[i] - t[i - 1]
        vx, vy, wz = twist[i - 1]
        c, s = math.cos(yaw), math.sin(yaw)
        x += (c * vx - s * vy) * dt
        y += (s * vx + c * vy) * dt
        yaw += wz * dt
        out[i] = (x, y, yaw)
    return out


def trailing_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Mean over the trailing ``n`` samples (shorter at the start), per column."""
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - n, 0)
    return (c[idx] - c[lo]) / (idx - lo)[:, None]


def tracking_metrics(log: WalkLog, window_s: float = 0.5, skip_s: float = 1.0) -> dict[str, float]:
    """RMS tracking errors of a walk, per the definition in the module docstring."""
    dt = float(np.median(np.diff(log.t)))
    n = max(1, round(window_s / dt))
    half = n // 2
    meas = trailing_mean(log.measured, n)
    idx = np.arange(len(log.t))
    delayed = log.commanded[np.maximum(idx - half, 0)]
    starts = np.array(log.segment_starts)[log.segment]
    streamed = np.array([log.segments[s].stream for s in log.segment])
    valid = (log.t - starts >= skip_s) & (idx >= n) & streamed
    err = meas - delayed
    lin = np.hypot(err[valid, 0], err[valid, 1])
    yaw = err[valid, 2]
    per_segment: dict[str, dict[str, float]] = {}
    for s, seg in enumerate(log.segments):
        m = valid & (log.segment == s)
        if np.any(m):
            per_segment[seg.label] = {
                "rms_linear_error_mps": float(np.sqrt(np.mean(np.hypot(err[m, 0], err[m, 1]) ** 2))),
                "rms_yaw_error_rad_s": float(np.sqrt(np.mean(err[m, 2] ** 2))),
            }
    return {
        "rms_linear_error_mps": float(np.sqrt(np.mean(lin**2))) if lin.size else float("nan"),
        "rms_yaw_error_rad_s": float(np.sqrt(np.mean(yaw**2))) if yaw.size else float("nan"),
        "samples": int(valid.sum()),
        "per_segment": per_segment,  # type: ignore[dict-item]
    }


def expiry_metrics(log: WalkLog, expiry_s: float, rest_speed_mps: float = 0.05) -> dict[str, float | bool]:
    """How the robot halted in each silent segment: time from expiry to rest, and final speed."""
    out: dict[str, float | bool] = {}
    for s, seg in enumerate(log.segments):
        if seg.stream:
            continue
        m = log.segment == s
        t = log.t[m]
        speed = np.hypot(log.measured[m, 0], log.measured[m, 1])
        n = max(1, round(0.2 / float(np.median(np.diff(log.t)))))
        smooth = trailing_mean(np.column_stack([speed]), n)[:, 0]
        expired_at = log.segment_starts[s] + expiry_s
        after = t >= expired_at
        moving = np.nonzero(after & (smooth > rest_speed_mps))[0]
        rest_t = t[moving[-1]] if moving.size else expired_at
        out["halt_after_expiry_s"] = float(max(0.0, rest_t - expired_at))
        out["final_speed_mps"] = float(smooth[-1]) if smooth.size else float("nan")
        out["halted"] = bool(smooth.size and smooth[-1] < rest_speed_mps)
    return out


def bench_locomotion(
    robot: str = "spot",
    mode: str = "legged",
    *,
    seed: int = 0,
    segments: Sequence[Segment] | None = None,
    progress: Callable[[float], None] | None = None,
) -> tuple[dict[str, object], WalkLog]:
    """Run the fixed profile (or ``segments``) and return the benchmark JSON object and the log."""
    config = SimConfig(robot=robot, mode=mode, seed=seed)  # type: ignore[arg-type]
    segments = list(segments) if segments is not None else bench_profile()
    expiry_s = 0.6
    log = run_profile(config, segments, expiry_s=expiry_s, progress=progress)
    result: dict[str, object] = {
        "robot": robot,
        "mode": mode,
        "seed": seed,
        **tracking_metrics(log),
        "falls": log.falls,
        "sim_s": round(log.sim_s, 3),
        "wall_s": round(log.wall_s, 3),
        "real_time_factor": round(log.sim_s / log.wall_s, 2) if log.wall_s > 0 else float("inf"),
        "physics_dt_s": config.physics_step_s,
        "control_period_s": config.control_step_s,
        "expiry": expiry_metrics(log, expiry_s),
    }
    return result, log
