"""The simulated body behind the Spot API: any object with SimBase's interface.

The server drives a :class:`SimulatedBody` (``now/send/odometry/stop/step/body_state``): the
harness's :class:`~harness.sim_base.SimBase` on flat ground (:func:`flat_ground_body`), or a robot in
a world (:func:`world_body`, a :class:`~harness.sim_world.SimWorld` without its camera and LiDAR). It never
reaches into the body beyond this interface, except :func:`halt_body`, which an e-stop ``CUT`` uses
to stop the body at once rather than at the robot-side deceleration limit.

Robot-side limits: in ``ideal`` mode the body decelerates with the Spot SDK's slew limits
(4 m/s^2, 4 m/s^2, 2 rad/s^2, the figures ``RobotCommandBuilder.synchro_velocity_command`` puts in
every velocity command) and evaluates them every 10 ms, so a robot whose command expires stops
within a fraction of a second as Spot does; in ``legged`` mode it keeps
:data:`harness.sim_base.ROBOT_SIDE_LIMITS`, which the trot can follow without losing its footing
(from 0.5 m/s it stops in about 0.6 s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any, Protocol, runtime_checkable

from graspe.interfaces import Odometry, VelocityCommand
from graspe.planner.shaping import TwistLimits
from harness.robots.gait import BodyState
from harness.sim_base import ROBOT_SIDE_LIMITS, Mode, SimBase, SimConfig
from harness.worlds.world import World

# Spot SDK slew limits (the synchro velocity command's slew_rate_limit) with a jerk that reaches them
# in 0.05 s: the robot-side limits of the ideal body. From 0.8 m/s it stops in v/a + a/j = 0.25 s.
SDK_SLEW_LIMITS = replace(
    ROBOT_SIDE_LIMITS,
    max_a_x_mps2=4.0,
    max_a_y_mps2=4.0,
    max_a_w_radps2=2.0,
    max_j_x_mps3=80.0,
    max_j_y_mps3=80.0,
    max_j_w_radps3=40.0,
)
IDEAL_CONTROL_PERIOD_S = 0.01
"""Control period of the ideal body [s]: its robot-side profile (and the command expiry) is evaluated
every 10 ms rather than SimBase's 40 ms ideal default."""


@runtime_checkable
class SimulatedBody(Protocol):
    """What the server needs of the simulated robot (SimBase's interface)."""

    def now(self) -> float:
        """Simulated time [s]."""
        ...

    def send(self, command: VelocityCommand) -> None:
        """Accept a velocity command that holds until its expiry (simulated time)."""
        ...

    def odometry(self) -> Odometry:
        """Ground-truth odometry."""
        ...

    def stop(self) -> None:
        """Drop the current command: decelerate to rest within the robot-side limits."""
        ...

    def step(self) -> None:
        """Advance the simulation by one physics step."""
        ...

    def body_state(self) -> BodyState:
        """Measured base state in the world frame."""
        ...


def limits_for(mode: Mode) -> TwistLimits:
    """The robot-side twist limits of a body in ``mode`` (see the module docstring)."""
    return SDK_SLEW_LIMITS if mode == "ideal" else ROBOT_SIDE_LIMITS


def halt_body(body: SimulatedBody) -> None:
    """Stop ``body`` now: drop its command and, where it has one, zero its robot-side profile.

    A body with a ``halt()`` method is asked to halt itself; a :class:`SimBase` has its reference
    profile reset to rest (in ``ideal`` mode the base stops within one physics step; in ``legged``
    mode the gait stops tracking and the legs brake the body).
    """
    halt = getattr(body, "halt", None)
    if callable(halt):
        halt()
        return
    body.stop()
    shaper = getattr(body, "robot_shaper", None)
    if shaper is not None and hasattr(shaper, "reset"):
        shaper.reset()


def _sim_config(mode: Mode, seed: int, start_xy_yaw: tuple[float, float, float]) -> SimConfig:
    return SimConfig(
        robot="spot",
        mode=mode,
        seed=seed,
        limits=limits_for(mode),
        start_xy_yaw=start_xy_yaw,
        control_period_s=IDEAL_CONTROL_PERIOD_S if mode == "ideal" else None,
    )


def flat_ground_body(
    mode: Mode = "ideal", seed: int = 0, start_xy_yaw: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> tuple[SimBase, Callable[[], None]]:
    """A Spot-like :class:`SimBase` on flat ground; returns the body and its closer."""
    base = SimBase(_sim_config(mode, seed, start_xy_yaw))
    return base, base.close


class WorldBody:
    """A robot in a world (:class:`~harness.sim_world.SimWorld`) as a :class:`SimulatedBody`.

    Stepping goes through the world (its odometry and drag run as in any other use); the state the
    robot reports is its base's true state.

    Args:
        world_sim: The world simulation (a ``SimWorld``: ``step/now/send/stop`` and ``base``).
    """

    def __init__(self, world_sim: Any) -> None:
        self.world = world_sim
        self.base: SimBase = world_sim.base

    def now(self) -> float:
        """Simulated time [s]."""
        return float(self.world.now())

    def send(self, command: VelocityCommand) -> None:
        """Pass a velocity command to the world's robot."""
        self.world.send(command)

    def odometry(self) -> Odometry:
        """The base's true odometry."""
        return self.base.odometry()

    def stop(self) -> None:
        """Drop the current command (decelerate within the robot-side limits)."""
        self.world.stop()

    def step(self) -> None:
        """One physics step of the world."""
        self.world.step()

    def body_state(self) -> BodyState:
        """The base's measured state in the world frame."""
        return self.base.body_state()

    def halt(self) -> None:
        """Stop at once (see :func:`halt_body`)."""
        halt_body(self.base)


def world_body(
    world: World,
    mode: Mode = "ideal",
    seed: int = 0,
    start_xy_yaw: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[WorldBody, Callable[[], None]]:
    """A Spot-like robot in ``world`` (a :class:`~harness.sim_world.SimWorld` without camera and
    LiDAR: the simulated Spot serves no images or point clouds); returns the body and its closer.

    In ``legged`` mode the world's non-pliable objects stop the robot physically; the ``ideal`` base
    is placed kinematically and passes through them.
    """
    from harness.sim_world import SimWorld

    sim = SimWorld(
        world, sim=_sim_config(mode, seed, start_xy_yaw), seed=seed, use_camera=False, use_lidar=False
    )
    return WorldBody(sim), sim.close
