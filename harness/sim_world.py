"""SimWorld: a world, a robot walking in it, and its camera, LiDAR and odometry at their own rates.

One DIRECT PyBullet client holds the world's bodies (:func:`harness.worlds.build.build_world`) and a
:class:`~harness.sim_base.SimBase` (built with ``ground=False``: the world brings its ground). One clock
(SimBase's) owns time. Every sensor is declared on it with its period and latency
(:func:`harness.sensor_models.timing.declare_sensor`), so a period that is not an integer multiple of
the physics step is refused with :class:`~harness.errors.ClockConfigError`:

============================ ================== =========================================================
activity                     default period     notes
============================ ================== =========================================================
camera                       0.066 s (15.15 Hz) latency 0.03 s; 0.07 s under the ideal base's 10 ms step
LiDAR                        0.1 s (10 Hz)      one revolution; latency 0.02 s
odometry                     0.01 s             dead reckoning of the true twist (noise, drift)
velocity history             0.1 s              the planner period; the last 50 (v, w) = V_t
============================ ================== =========================================================

A reading captured at step k is delivered at step k + latency; :meth:`SimWorld.observe` assembles the
latest delivered camera frame, LiDAR scan, odometry and the velocity history V_t: the odometry's
``(v_x, w_z)`` sampled every 0.1 s, the last 50 samples (5 s), oldest first, zeros before the start.

Conditions for the camera's corruptions come from the world and the ground truth: the light level from
``World.lighting.level``, the lens occlusion fraction from
:func:`harness.worlds.ground_truth.leaf_occlusion` at the lens, and the camera's angular rate from the
body's angular velocity.

Pliable vegetation has no collision shape (it never stops the robot); in legged mode an optional
linear drag ``-c v`` acts on the base while its centre or a point at knee height lies inside a pliable
object (``RigConfig.pliable_drag_n_per_mps``).

In lockstep use (:meth:`step`, :meth:`run_for`) a seeded run is deterministic: the same world, configs
and seed give the same scans, frames and trajectory.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
import pybullet

from graspe.interfaces import Observation, Odometry, Pose, Twist, VelocityCommand
from harness.errors import WorldConfigError
from harness.physics import direct_client
from harness.sensor_models.camera import CameraCapture, CameraConfig, CameraModel
from harness.sensor_models.corruptions import SensorConditions
from harness.sensor_models.lidar import LidarCapture, LidarConfig, LidarModel, OrientedBox
from harness.sensor_models.mounts import SensorPose, link_pose, mount_in_footprint, yaw_of
from harness.sensor_models.odometry import OdometryConfig, OdometryModel
from harness.sensor_models.timing import DelayLine, SensorSchedule, declare_sensor
from harness.sim_base import SimBase, SimConfig
from harness.worlds.build import BuildConfig, BuiltWorld, build_world, contains, tessellate
from harness.worlds.ground_truth import leaf_occlusion
from harness.worlds.objects import PLIABLE, Tag
from harness.worlds.world import World

__all__ = ["RigConfig", "SimWorld"]


@dataclass(frozen=True)
class RigConfig:
    """Settings of the sensor rig and the world's drawing that are not one sensor's.

    Attributes:
        velocity_history_period_s: Sampling period of V_t [s] (the planner period).
        velocity_history_steps: Length of V_t (the paper's 50 steps).
        pliable_drag_n_per_mps: Linear drag on the base inside pliable vegetation [N s/m] (legged mode
            only; 0 switches it off).
        drag_check_period_s: How often the robot is tested for being inside vegetation [s].
        build: Tessellation and drawing of the world.
        timing_window: How many timing samples of each sensor are kept for benchmarks
            (``SimWorld.timings_ms``: wall and CPU milliseconds per capture).
    """

    velocity_history_period_s: float = 0.1
    velocity_history_steps: int = 50
    pliable_drag_n_per_mps: float = 15.0
    drag_check_period_s: float = 0.02
    build: BuildConfig = field(default_factory=BuildConfig)
    timing_window: int = 10000

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("velocity_history_period_s", "drag_check_period_s"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0.0):
                raise WorldConfigError(name, f, v, "expected a finite number > 0")
        for f in ("velocity_history_steps", "timing_window"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise WorldConfigError(name, f, v, "expected a positive integer")
        if not (math.isfinite(self.pliable_drag_n_per_mps) and self.pliable_drag_n_per_mps >= 0.0):
            raise WorldConfigError(name, "pliable_drag_n_per_mps", self.pliable_drag_n_per_mps,
                                   "expected a finite number >= 0")


class SimWorld:
    """A robot in a world with its sensors: graspe's SensorSource and BaseController in one.

    Args:
        world: The world (its objects are the one source of geometry and tags).
        sim: The simulated base (robot, legged/ideal mode, start pose, physics step); ``None``:
            ``SimConfig()`` (Spot, legged, 2 ms).
        camera: The camera (``None``: :meth:`CameraConfig.for_physics_step` of the physics step).
        lidar: The LiDAR (``None``: ``LidarConfig()``).
        odometry: Odometry noise and drift (``None``: ``OdometryConfig()``).
        rig: Velocity history, drag, drawing (``None``: ``RigConfig()``).
        seed: Seed of every sensor's random generator (camera, LiDAR, odometry draw from independent
            streams spawned from it).
        use_camera: Capture camera frames.
        use_lidar: Capture LiDAR scans.

    Attributes:
        world: The world.
        client: The PyBullet client (DIRECT) holding everything.
        mesh: The world's tessellation (camera meshes and LiDAR scene).
        built: The world's bodies (``tag_of_body``, ``object_of_body``; the robot is Tag.ROBOT).
        base: The :class:`~harness.sim_base.SimBase` (its ``clock``, ``robot``, ``falls``, ...).
        camera_model, lidar_model: The sensor models (``None`` when switched off).
        camera_schedule, lidar_schedule: Their periods and latencies on the clock.
        odometry_model: The odometry model (``odometry_model.latest`` is :meth:`odometry`).
        last_camera_capture, last_lidar_capture: The newest captures, before their latency has passed
            (ground truth for labelling; the planner sees :meth:`observe`).
        timings_ms: Wall and CPU milliseconds of the recent captures (``camera``, ``lidar``,
            ``camera_cpu``, ``lidar_cpu``).

    Raises:
        ClockConfigError: A sensor period or latency is not an integer multiple of the physics step.
        WorldConfigError: A sensor is asked for on a robot without its mount link.
    """

    def __init__(
        self,
        world: World,
        sim: SimConfig | None = None,
        camera: CameraConfig | None = None,
        lidar: LidarConfig | None = None,
        odometry: OdometryConfig | None = None,
        rig: RigConfig | None = None,
        seed: int = 0,
        use_camera: bool = True,
        use_lidar: bool = True,
    ) -> None:
        sim = SimConfig() if sim is None else sim
        lidar = LidarConfig() if lidar is None else lidar
        odometry = OdometryConfig() if odometry is None else odometry
        rig = RigConfig() if rig is None else rig
        self.world = world
        self.rig = rig
        self.seed = int(seed)
        self.client = direct_client()
        try:
            self._setup(world, sim, camera, lidar, odometry, rig, use_camera, use_lidar)
        except BaseException:
            self.client.disconnect()
            raise

    def _setup(self, world: World, sim: SimConfig, camera: CameraConfig | None, lidar: LidarConfig,
               odometry: OdometryConfig, rig: RigConfig, use_camera: bool, use_lidar: bool) -> None:
        build = replace(rig.build, ground_friction=sim.ground_friction)
        self.mesh = tessellate(world, build)
        self.built: BuiltWorld = build_world(self.client, world, build, self.mesh)
        self.base = SimBase(sim, client=self.client, ground=False)
        robot = self.base.robot
        self.built.register_robot(robot.body_id)
        clock = self.base.clock
        camera_cfg = CameraConfig.for_physics_step(sim.physics_step_s) if camera is None else camera
        streams = np.random.SeedSequence(self.seed).spawn(3)
        self._rng_camera, self._rng_lidar, self._rng_odom = (np.random.default_rng(s) for s in streams)

        self.camera_model: CameraModel | None = None
        self.lidar_model: LidarModel | None = None
        self.camera_schedule: SensorSchedule | None = None
        self.lidar_schedule: SensorSchedule | None = None
        self._camera_line: DelayLine[CameraCapture] = DelayLine(0)
        self._lidar_line: DelayLine[LidarCapture] = DelayLine(0)
        if use_camera:
            if robot.camera_link is None:
                raise WorldConfigError("SimWorld", "use_camera", True,
                                       f"robot {sim.robot!r} has no camera_link; pass use_camera=False")
            self.camera_schedule = declare_sensor(clock, "camera", camera_cfg.period_s, camera_cfg.latency_s)
            self.camera_model = CameraModel(self.built, camera_cfg)
            if not camera_cfg.draw_robot:
                self.camera_model.hide_from_render(robot.body_id)
            self._camera_line = DelayLine(self.camera_schedule.latency_steps)
        if use_lidar:
            if robot.lidar_link is None:
                raise WorldConfigError("SimWorld", "use_lidar", True,
                                       f"robot {sim.robot!r} has no lidar_link; pass use_lidar=False")
            self.lidar_schedule = declare_sensor(clock, "lidar", lidar.period_s, lidar.latency_s)
            self.lidar_model = LidarModel(self.mesh, world.objects, lidar)
            self._lidar_line = DelayLine(self.lidar_schedule.latency_steps)
        self.odometry_period = clock.declare("odometry", odometry.period_s)
        self.history_period = clock.declare("velocity history", rig.velocity_history_period_s)
        self._drag_period = clock.declare("pliable drag check", rig.drag_check_period_s)

        self.odometry_model = OdometryModel(odometry, self.true_pose(), self._rng_odom)
        self._history: deque[tuple[float, float]] = deque(
            [(0.0, 0.0)] * rig.velocity_history_steps, maxlen=rig.velocity_history_steps)
        self._last_lidar_pose = self._lidar_pose() if use_lidar else None
        self._self_boxes = self._body_boxes()
        self._pliable = tuple(o for o in world.objects if o.tag in PLIABLE)
        self._pliable_radius = np.array([float(np.linalg.norm(o.size)) for o in self._pliable])
        self._pliable_centre = np.array([o.position for o in self._pliable], dtype=np.float64).reshape(-1, 3)
        self._in_pliable = False
        self.last_camera_capture: CameraCapture | None = None
        self.last_lidar_capture: LidarCapture | None = None
        self.timings_ms: dict[str, deque[float]] = {
            name: deque(maxlen=rig.timing_window)
            for name in ("camera", "lidar", "camera_cpu", "lidar_cpu")}

    # -- SensorSource ------------------------------------------------------------------------------
    def observe(self) -> Observation:
        """The latest delivered camera frame and LiDAR scan (``None`` until the first arrives), the
        latest odometry and the velocity history V_t ``(50, 2)`` of ``(v_x, w_z)``, oldest first."""
        cam = self._camera_line.latest
        lid = self._lidar_line.latest
        return Observation(
            stamp_s=self.now(),
            odometry=self.odometry_model.latest,
            camera=None if cam is None else cam.frame,
            lidar=None if lid is None else lid.scan,
            velocity_history=np.asarray(self._history, dtype=np.float32),
        )

    # -- BaseController ----------------------------------------------------------------------------
    def now(self) -> float:
        """Simulated time [s]."""
        return self.base.now()

    def send(self, command: VelocityCommand) -> None:
        """Send a velocity command to the base (it holds until its expiry)."""
        self.base.send(command)

    def odometry(self) -> Odometry:
        """The latest odometry reading (noisy and drifting as configured; see :meth:`true_pose`)."""
        return self.odometry_model.latest

    def stop(self) -> None:
        """Bring the base to a controlled stop."""
        self.base.stop()

    # -- stepping ----------------------------------------------------------------------------------
    def step(self) -> None:
        """One physics step; then every sensor that is due captures, and due readings are delivered."""
        clock = self.base.clock
        if self.rig.pliable_drag_n_per_mps > 0.0 and self.base.config.mode == "legged":
            if clock.due(self._drag_period):
                self._in_pliable = self._inside_pliable()
            if self._in_pliable:
                self._apply_drag()
        self.base.step()
        k = clock.step_count
        if clock.due(self.odometry_period):
            body = self.base.body_state()
            vx, vy, wz = body.horizontal_velocity()
            pose = Pose(*map(float, body.position), *map(float, body.rpy))
            self.odometry_model.update(self.now(), pose, Twist(float(vx), float(vy), float(wz)))
        if clock.due(self.history_period):
            tw = self.odometry_model.latest.twist
            self._history.append((tw.v_x, tw.w_z))
        if self.camera_schedule is not None:
            if clock.due(self.camera_schedule.period):
                self._capture_camera(k)
            self._camera_line.deliver(k)
        if self.lidar_schedule is not None:
            if clock.due(self.lidar_schedule.period):
                self._capture_lidar(k)
            self._lidar_line.deliver(k)

    def run_for(self, duration_s: float) -> None:
        """Advance by ``duration_s`` (rounded to whole physics steps)."""
        for _ in range(self.base.clock.steps_until(self.now() + duration_s)):
            self.step()

    # -- ground truth ------------------------------------------------------------------------------
    def true_pose(self) -> Pose:
        """The body's true pose in the world frame."""
        return self.base.odometry().pose

    def true_twist(self) -> Twist:
        """The body's true twist in its yaw-aligned frame."""
        return self.base.odometry().twist

    @property
    def latest_camera(self) -> CameraCapture | None:
        """The latest delivered camera capture with its ground truth (clean image, tags, depth)."""
        return self._camera_line.latest

    @property
    def latest_lidar(self) -> LidarCapture | None:
        """The latest delivered LiDAR capture with its ground truth (per-return tags)."""
        return self._lidar_line.latest

    def touching(self) -> dict[int, Tag]:
        """Objects the robot touches now: index in ``world.objects`` -> tag (non-pliable only; pliable
        objects have no collision shape)."""
        out: dict[int, Tag] = {}
        if self.base.config.mode == "ideal":  # the ideal base places the body without stepping physics
            self.client.performCollisionDetection()
        for point in self.client.getContactPoints(bodyA=self.base.robot.body_id):
            body = int(point[2])
            if body in self.built.object_of_body:
                out[self.built.object_of_body[body]] = self.built.tag_of_body[body]
        return out

    def camera_pose(self) -> SensorPose:
        """The camera frame in the world now (x optical axis, z up)."""
        return link_pose(self.client, self.base.robot.body_id, self.base.robot.camera_link)

    def close(self) -> None:
        """Disconnect the physics client."""
        try:
            self.client.disconnect()
        except pybullet.error:
            pass

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ---------------------------------------------------------------------------------
    def _lidar_pose(self) -> SensorPose:
        return link_pose(self.client, self.base.robot.body_id, self.base.robot.lidar_link)

    def _footprint(self) -> tuple[tuple[float, float], float]:
        pos, quat = self.client.getBasePositionAndOrientation(self.base.robot.body_id)
        rot = np.asarray(self.client.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return (float(pos[0]), float(pos[1])), yaw_of(rot)

    def _conditions(self, pose: SensorPose) -> SensorConditions:
        _, omega = self.client.getBaseVelocity(self.base.robot.body_id)
        w_cam = pose.rotation.T @ np.asarray(omega, dtype=np.float64)
        occlusion = leaf_occlusion(self.world, pose.position, pose.rotation[:, 0])
        return SensorConditions(
            light_level=self.world.lighting.level,
            occlusion_fraction=float(min(max(occlusion, 0.0), 1.0)),
            angular_rate_radps=(float(w_cam[0]), float(w_cam[1]), float(w_cam[2])),
        )

    def _capture_camera(self, step: int) -> None:
        assert self.camera_model is not None
        wall, cpu = time.perf_counter(), time.thread_time()
        pose = self.camera_pose()
        xy, yaw = self._footprint()
        capture = self.camera_model.capture(pose, mount_in_footprint(pose, xy, yaw), self.now(),
                                            self._conditions(pose), self._rng_camera)
        self.last_camera_capture = capture
        self._camera_line.push(step, capture)
        self.timings_ms["camera"].append((time.perf_counter() - wall) * 1e3)
        self.timings_ms["camera_cpu"].append((time.thread_time() - cpu) * 1e3)

    def _capture_lidar(self, step: int) -> None:
        assert self.lidar_model is not None and self._last_lidar_pose is not None
        wall, cpu = time.perf_counter(), time.thread_time()
        end = self._lidar_pose()
        xy, yaw = self._footprint()
        capture = self.lidar_model.capture(self._last_lidar_pose, end, mount_in_footprint(end, xy, yaw),
                                           self.now(), self._rng_lidar, self._current_boxes())
        self._last_lidar_pose = end
        self.last_lidar_capture = capture
        self._lidar_line.push(step, capture)
        self.timings_ms["lidar"].append((time.perf_counter() - wall) * 1e3)
        self.timings_ms["lidar_cpu"].append((time.thread_time() - cpu) * 1e3)

    def _body_boxes(self) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
        """Box collision shapes of the robot's base link: (local centre, local rotation, half extents)."""
        out = []
        for shape in self.client.getCollisionShapeData(self.base.robot.body_id, -1):
            if shape[2] == pybullet.GEOM_BOX:
                half = np.asarray(shape[3], dtype=np.float64) / 2.0
                rot = np.asarray(self.client.getMatrixFromQuaternion(shape[6])).reshape(3, 3)
                out.append((np.asarray(shape[5], dtype=np.float64), rot, half))
        return tuple(out)

    def _current_boxes(self) -> tuple[OrientedBox, ...]:
        if not self._self_boxes:
            return ()
        pos, quat = self.client.getBasePositionAndOrientation(self.base.robot.body_id)
        rot = np.asarray(self.client.getMatrixFromQuaternion(quat)).reshape(3, 3)
        p = np.asarray(pos)
        return tuple(OrientedBox(p + rot @ c, rot @ r, h) for c, r, h in self._self_boxes)

    def _inside_pliable(self) -> bool:
        if not self._pliable:
            return False
        pos, _ = self.client.getBasePositionAndOrientation(self.base.robot.body_id)
        centre = np.asarray(pos, dtype=np.float64)
        points = np.array([centre, [centre[0], centre[1], 0.4 * centre[2]]])
        near = np.linalg.norm(self._pliable_centre - centre, axis=1) <= self._pliable_radius + 1.0
        return any(bool(contains(self._pliable[i], points).any()) for i in np.flatnonzero(near))

    def _apply_drag(self) -> None:
        body = self.base.robot.body_id
        lin, _ = self.client.getBaseVelocity(body)
        pos, _ = self.client.getBasePositionAndOrientation(body)
        c = self.rig.pliable_drag_n_per_mps
        force = [-c * float(lin[0]), -c * float(lin[1]), 0.0]
        self.client.applyExternalForce(body, -1, force, list(pos), pybullet.WORLD_FRAME)
