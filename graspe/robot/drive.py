"""Drive any :class:`~graspe.interfaces.BaseController` to a goal: a loop with a swappable policy.

:func:`drive_to_goal` runs the command loop every ``period_s``: read odometry, stop when the goal is
within ``tolerance_m``, otherwise ask the *policy* (odometry -> target twist) and stream the target
through :class:`~graspe.planner.shaping.CommandStreamer` (ruckig shaping, commands that expire
``expiry_s`` after they are sent). The default policy, :class:`GoToGoal`, turns towards the goal and
drives at a speed proportional to the distance; GrASPE's navigator takes its place once it reads the
camera and the LiDAR. The loop works for the simulated base in lockstep (pass
``wait=base.run_for``) and for a robot in real time (the default ``wait`` sleeps to the next tick).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from graspe.interfaces import BaseController, Odometry, Twist
from graspe.planner.shaping import SPOT_LIMITS, CommandStreamer, TwistLimits
from graspe.validation import require_positive

Policy = Callable[[Odometry], Twist]


def wrap_angle(angle_rad: float) -> float:
    """``angle_rad`` wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class GoToGoal:
    """Turn towards the goal, drive at a speed proportional to the distance.

    ``w_z = clip(k_heading * e_psi)``; ``v_x = clip(k_distance * d) * max(cos e_psi, 0)``, and 0 while
    ``|e_psi| > turn_in_place_rad`` (the robot turns on the spot first), with ``d`` the distance to
    the goal and ``e_psi`` the heading error.

    Attributes:
        goal_xy: Goal in the odometry frame [m].
        k_heading: Yaw-rate gain [1/s].
        k_distance: Speed gain [1/s].
        max_speed_mps: Speed cap [m/s].
        max_yaw_rate_radps: Yaw-rate cap [rad/s].
        turn_in_place_rad: Heading error beyond which the robot only turns [rad].
    """

    goal_xy: tuple[float, float]
    k_heading: float = 1.5
    k_distance: float = 0.8
    max_speed_mps: float = 0.8
    max_yaw_rate_radps: float = 0.8
    turn_in_place_rad: float = 0.9

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("k_heading", "k_distance", "max_speed_mps", "max_yaw_rate_radps", "turn_in_place_rad"):
            require_positive(name, f, getattr(self, f))

    def distance_m(self, odometry: Odometry) -> float:
        """Straight-line distance from the body to the goal [m]."""
        return math.hypot(self.goal_xy[0] - odometry.pose.x, self.goal_xy[1] - odometry.pose.y)

    def __call__(self, odometry: Odometry) -> Twist:
        """The target twist for the body at ``odometry``."""
        dx, dy = self.goal_xy[0] - odometry.pose.x, self.goal_xy[1] - odometry.pose.y
        error = wrap_angle(math.atan2(dy, dx) - odometry.pose.yaw)
        w = max(-self.max_yaw_rate_radps, min(self.max_yaw_rate_radps, self.k_heading * error))
        if abs(error) > self.turn_in_place_rad:
            return Twist(0.0, 0.0, w)
        v = min(self.max_speed_mps, self.k_distance * math.hypot(dx, dy)) * max(math.cos(error), 0.0)
        return Twist(v, 0.0, w)


@dataclass(frozen=True)
class DriveResult:
    """How a drive ended.

    Attributes:
        reached: Whether the goal came within the tolerance.
        reason: ``"reached"`` or ``"timeout"``.
        final: The last odometry read.
        distance_to_goal_m: Distance left [m].
        elapsed_s: Time on the base's clock [s].
        path_length_m: Length of the driven path (odometry samples) [m].
        ticks: Command cycles run.
    """

    reached: bool
    reason: str
    final: Odometry
    distance_to_goal_m: float
    elapsed_s: float
    path_length_m: float
    ticks: int


def _real_time_pacer(period_s: float) -> Callable[[float], None]:
    deadline = [time.monotonic()]

    def wait(dt_s: float) -> None:
        deadline[0] += dt_s
        delay = deadline[0] - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:  # late: start the next period from now rather than bursting to catch up
            deadline[0] = time.monotonic()

    return wait


def drive_to_goal(
    base: BaseController,
    goal_xy: tuple[float, float],
    *,
    policy: Policy | None = None,
    tolerance_m: float = 0.3,
    period_s: float = 0.1,
    timeout_s: float = 120.0,
    limits: TwistLimits = SPOT_LIMITS,
    expiry_s: float = 0.6,
    wait: Callable[[float], None] | None = None,
    on_tick: Callable[[Odometry, Twist], None] | None = None,
) -> DriveResult:
    """Drive ``base`` until it is within ``tolerance_m`` of ``goal_xy`` or ``timeout_s`` passes.

    Args:
        base: The robot (simulated base, Spot adapter...).
        goal_xy: Goal in the odometry frame [m].
        policy: Odometry -> target twist (default: :class:`GoToGoal` to ``goal_xy``).
        tolerance_m: Goal radius [m].
        period_s: Command period [s] (10 Hz by default).
        timeout_s: Give up after this long on the base's clock [s].
        limits: Twist limits of the shaped command stream.
        expiry_s: Each command's expiry after it is sent [s].
        wait: Called with ``period_s`` between cycles (default: sleep to the next tick in real time;
            for a lockstep simulation pass its ``run_for``).
        on_tick: Called with the odometry and the target of each cycle (logging, plots).

    Returns:
        How the drive ended; the base has been told to stop either way.
    """
    for name, value in (("tolerance_m", tolerance_m), ("period_s", period_s), ("timeout_s", timeout_s)):
        require_positive("drive_to_goal", name, value)
    policy = policy if policy is not None else GoToGoal(goal_xy)
    wait = wait if wait is not None else _real_time_pacer(period_s)
    streamer = CommandStreamer(base, limits, period_s, expiry_s)
    start_s = base.now()
    odom = base.odometry()
    path_m, ticks = 0.0, 0
    try:
        while True:
            distance = math.hypot(goal_xy[0] - odom.pose.x, goal_xy[1] - odom.pose.y)
            elapsed = base.now() - start_s
            if distance <= tolerance_m or elapsed >= timeout_s:
                base.stop()
                reason = "reached" if distance <= tolerance_m else "timeout"
                return DriveResult(reason == "reached", reason, odom, distance, elapsed, path_m, ticks)
            target = policy(odom)
            if on_tick is not None:
                on_tick(odom, target)
            streamer.set_target(target)
            streamer.tick()
            ticks += 1
            wait(period_s)
            previous, odom = odom, base.odometry()
            path_m += math.hypot(odom.pose.x - previous.pose.x, odom.pose.y - previous.pose.y)
    except BaseException:
        with contextlib.suppress(Exception):  # the original error is the one to report
            base.stop()
        raise
