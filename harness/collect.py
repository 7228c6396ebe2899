"""Data collection: a randomised planner drives the robot through randomised worlds and records
observation and privileged-label pairs ``(O_t, E_t)`` (Section IV-F of the paper).

Each *world episode* ``i`` is one randomised world (seed ``world_seed(seed, i)``), a robot starting at
its west edge, and ``observations_per_world`` observations taken every ``sample_period_s``. For each
observation, ``candidates`` velocities ``(v, w)`` are drawn over the planner's velocity space and labelled
by the privileged labeller (:func:`harness.worlds.ground_truth.label_candidates`) at the robot's true
pose. The robot then follows one of them: with probability ``p_safe`` the candidate that is free over the
whole horizon and heads closest to east (so the robot walks on through grass, plants and leaves), otherwise
a random one (which makes it meet obstacles). An episode ends early when the body touches a non-pliable
object.

Episode ``i`` is written as shard ``i`` (one shard per world), atomically; a restarted collection skips
the shards already in the manifest, so a killed run loses only the worlds in flight. The worlds are
never the evaluation layouts of Scenarios 1-4 (those are hand-built; here only scattered vegetation and
random bands).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from graspe.fusion.dataset import (
    CONDITIONS,
    LIDAR_TAGS_KEY,
    MANIFEST_NAME,
    LidarTagNames,
    ShardInfo,
    ShardMeta,
    init_dataset,
    list_complete_shards,
    read_manifest,
    record_from_observation,
    shard_name,
    split_for_world_seed,
    update_manifest,
    write_shard,
)
from graspe.interfaces import VelocityCommand
from graspe.params import GraphParams
from harness.errors import WorldConfigError
from harness.pool import worker_pool
from harness.sensor_models import RENDERERS
from harness.sim_base import SimConfig
from harness.worlds.config import Band, WorldConfig
from harness.worlds.generate import generate_world
from harness.worlds.ground_truth import WorldIndex, collides, grass_ahead, in_grass, label_candidates
from harness.worlds.objects import PLIABLE, Tag
from harness.worlds.world import Lighting, World

if TYPE_CHECKING:
    from graspe.interfaces import Observation
    from harness.sensor_models.lidar import LidarCapture
    from harness.sim_world import SimWorld

__all__ = ["CollectConfig", "collect", "collect_world", "random_world_config", "world_seed"]

_WORLD_SEED_BASE = 1_000_000
"""Collection worlds use seeds from here on, apart from the scenario layouts' small seeds."""


@dataclass(frozen=True)
class CollectConfig:
    """Settings of a data collection.

    Attributes:
        worlds: Number of world episodes (one shard each).
        observations_per_world: Observations recorded per world episode.
        candidates: Candidate velocities labelled per observation, K.
        sample_period_s: Time between observations [s].
        v_range_mps: Range of candidate forward velocities [m/s].
        w_range_radps: Range of candidate yaw rates [rad/s].
        p_safe: Probability of following the free candidate closest to the heading east.
        mode: Base mode (``ideal`` is the default: labels do not depend on the gait, and it is ~10x faster).
        seed: Seed of the collection (world seeds, candidate draws, sensor noise).
        low_light_fraction: Fraction of worlds in low light (level 0.06-0.3).
        occlusion_threshold: Lens occlusion above which an observation's condition is ``occlusion``.
        low_light_threshold: Light level below which it is ``low_light``.
        grass_lookahead_m: An observation is ``grass`` when grass lies within this distance ahead [m].
        camera_renderer: The camera's renderer (:data:`harness.sensor_models.RENDERERS`). A data
            set whose manifest predates this field was drawn by ``"tinyrenderer"``.
        random_low_light_azimuth: Whether a low-light world's sun stands at an azimuth drawn over the
            whole circle (True, the default), from a stream of its own so that every other draw of the
            world is the one of before; False: at the default 0.6 rad, ahead of the robot's way east,
            as in every data set whose manifest predates this field. A camera trained on those alone
            has only seen dusk against the light.
        backed_grass_fraction: The share of the worlds' bands of tall grass that get a row of trees,
            bushes or rocks just beyond their far edge (0.3-1.5 m behind the grass; drawn from a stream
            of its own, so every other draw of the world is the one without them). The LiDAR sees such
            a row only through the grass, among the grass's own returns; 0, the default, as every data
            set whose manifest predates this field.
        grass_crossing_fraction: The share of the worlds that get one more band of tall grass across the
            robot's way east (its near edge 1.6-3.5 m ahead, 1.5-3 m wide), with a row of trees, bushes
            or rocks just beyond it (:func:`backing_row`), drawn from a stream of its own as
            ``backed_grass_fraction``'s rows are: the drive walks into the grass, and from inside it the
            LiDAR sees the row only through the grass. A band drawn at random lies across the way in
            only some worlds, and a backed one in fewer. 0, the default, as every data set whose manifest
            predates this field.
    """

    worlds: int = 160
    observations_per_world: int = 20
    candidates: int = 16
    sample_period_s: float = 0.5
    v_range_mps: tuple[float, float] = (0.1, 1.0)
    w_range_radps: tuple[float, float] = (-1.0, 1.0)
    p_safe: float = 0.5
    mode: str = "ideal"
    seed: int = 0
    low_light_fraction: float = 0.3
    occlusion_threshold: float = 0.15
    low_light_threshold: float = 0.4
    grass_lookahead_m: float = 3.0
    camera_renderer: str = "embree"
    random_low_light_azimuth: bool = True
    backed_grass_fraction: float = 0.0
    grass_crossing_fraction: float = 0.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("worlds", "observations_per_world", "candidates"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise WorldConfigError(name, f, v, "expected a positive integer")
        for f in ("sample_period_s", "grass_lookahead_m"):
            if not getattr(self, f) > 0:
                raise WorldConfigError(name, f, getattr(self, f), "expected > 0")
        for f in ("p_safe", "low_light_fraction", "occlusion_threshold", "low_light_threshold",
                  "backed_grass_fraction", "grass_crossing_fraction"):
            if not 0.0 <= getattr(self, f) <= 1.0:
                raise WorldConfigError(name, f, getattr(self, f), "expected in [0, 1]")
        if self.mode not in ("ideal", "legged"):
            raise WorldConfigError(name, "mode", self.mode, "expected 'ideal' or 'legged'")
        if self.seed < 0:
            raise WorldConfigError(name, "seed", self.seed, "expected >= 0")
        if self.camera_renderer not in RENDERERS:
            raise WorldConfigError(name, "camera_renderer", self.camera_renderer,
                                   f"expected one of {RENDERERS}")


def _predates(out: Path, field: str) -> bool:
    """Whether the data set in ``out`` has a manifest whose collect settings lack ``field``."""
    if not (out / MANIFEST_NAME).exists():
        return False
    return field not in read_manifest(out).config.get("collect", {})


def world_seed(seed: int, index: int) -> int:
    """Seed of world episode ``index`` of a collection seeded ``seed``."""
    return _WORLD_SEED_BASE + 100_000 * seed + index


def backing_row(grass: Band, rng: np.random.Generator) -> Band:
    """A row of trees, bushes or rocks (bushes one time in two) along a grass band, 0.3-1.5 m beyond its far
    edge: the side away from the robot, which starts west of the band and walks east."""
    sx, sy = grass.start
    ex, ey = grass.end
    heading = math.atan2(ey - sy, ex - sx)
    nx, ny = -math.sin(heading), math.cos(heading)  # the band's normal; beyond is the side of -n
    if nx > 0.0:  # a band drawn the other way round: beyond is then the side of +n
        nx, ny = -nx, -ny
    d = grass.width_m / 2.0 + float(rng.uniform(0.3, 1.5))
    kind = str(rng.choice(["bushes", "trees", "rocks"], p=[0.5, 0.25, 0.25]))
    return Band(kind=kind, start=(sx - nx * d, sy - ny * d), end=(ex - nx * d, ey - ny * d), width_m=0.6,
                spacing_m=float(rng.uniform(1.0, 2.5)), jitter_m=0.1)


def crossing_band(rng: np.random.Generator) -> tuple[Band, Band]:
    """A band of tall grass across the robot's way east (its near edge at x 1.6-3.5 m, just past the start's
    keep-out disc, so that the drive spends its observations in and beyond the grass; 1.5-3 m wide, 4-10 m
    long about a centre y within 1.5 m of the start's) and the row of trees, bushes or rocks just beyond
    it."""
    width = float(rng.uniform(1.5, 3.0))
    x = float(rng.uniform(1.6, 3.5)) + width / 2.0
    yc = float(rng.uniform(-1.5, 1.5))
    half = float(rng.uniform(2.0, 5.0))
    grass = Band(kind="grass", start=(x, yc - half), end=(x, yc + half), width_m=width, jitter_m=0.1)
    return grass, backing_row(grass, rng)


def random_world_config(rng: np.random.Generator, seed: int, cfg: CollectConfig) -> WorldConfig:
    """A randomised world: densities, light, hanging leaves, grass patches, and sometimes a band of grass,
    plants or leaves across the robot's way east.

    The robot starts near (0, 0) facing east; the world spans x in [-3, 16], y in [-7, 7] (an episode
    walks about 10 m).
    """
    u = rng.uniform
    if u() < cfg.low_light_fraction:
        lighting = Lighting(level=float(u(0.06, 0.3)), sun_elevation_rad=float(u(0.05, 0.3)),
                            ambient=float(u(0.15, 0.35)))
        if cfg.random_low_light_azimuth:  # its own stream: the world's other draws stay as they were
            azimuth = np.random.default_rng([seed, 17]).uniform(-math.pi, math.pi)
            lighting = replace(lighting, sun_azimuth_rad=float(azimuth))
    else:
        lighting = Lighting(level=float(u(0.6, 1.0)), sun_elevation_rad=float(u(0.4, 1.3)),
                            sun_azimuth_rad=float(u(-math.pi, math.pi)), ambient=float(u(0.45, 0.7)))
    bands: list[Band] = []
    n_bands = int(rng.integers(0, 3))
    if u() < 0.7:  # lines of leaf curtains across the way: the camera walks through them
        for x in (float(u(2.0, 4.5)), float(u(5.0, 8.0))):
            bands.append(Band(kind="leaves", start=(x, -5.0), end=(x + float(u(-1.0, 1.0)), 5.0),
                              spacing_m=float(u(0.5, 1.0)), jitter_m=0.1, lower_edge_m=(0.3, 0.6)))
    for _ in range(n_bands):
        kinds = ["grass", "plants", "leaves", "trees", "bushes"]
        kind = str(rng.choice(kinds, p=[0.3, 0.25, 0.25, 0.1, 0.1]))
        x = float(u(2.5, 9.0))
        half = float(u(2.0, 7.0))
        yc = float(u(-3.0, 3.0))
        width = {"grass": u(1.5, 4.0), "plants": u(1.0, 2.5)}.get(kind, 0.0)
        bands.append(Band(kind=kind, start=(x, yc - half), end=(x + float(u(-1.0, 1.0)), yc + half),
                          width_m=float(width),
                          spacing_m=float(u(0.35, 0.6) if kind == "plants" else u(0.8, 2.5)),
                          jitter_m=0.1))
    if cfg.backed_grass_fraction > 0.0:  # its own stream: the world's other draws stay as they were
        extra = np.random.default_rng([seed, 23])
        for band in [b for b in bands if b.kind == "grass"]:
            if extra.random() < cfg.backed_grass_fraction:
                bands.append(backing_row(band, extra))
    if cfg.grass_crossing_fraction > 0.0:  # its own stream too
        cross = np.random.default_rng([seed, 29])
        if cross.random() < cfg.grass_crossing_fraction:
            bands.extend(crossing_band(cross))
    return WorldConfig(
        seed=seed,
        bounds=(-3.0, 16.0, -7.0, 7.0),
        tree_density=float(u(1.0, 4.5)),
        rock_density=float(u(0.2, 1.5)),
        bush_density=float(u(0.5, 3.0)),
        plant_density=float(u(0.5, 6.0)),
        grass_patches=int(rng.integers(0, 7)),
        hanging_leaves=int(rng.integers(0, 12)),
        lighting=lighting,
        keep_out=((0.0, 0.0),),
        keep_out_radius_m=1.5,
        bands=tuple(bands),
    )


LIDAR_TAG_NAMES = LidarTagNames(tuple(t.name.lower() for t in sorted(Tag)), tuple(int(t) for t in PLIABLE))
"""The classes of a collected shard's ``lidar_tags``: the world's tags, by code."""


def dataset_lidar_tags(capture: LidarCapture) -> np.ndarray:
    """``(R, C)`` int8 ``lidar_tags`` of a capture: each return's tag, -1 where the scan has no return
    (including the rays the robot's own body blocks)."""
    return np.where(np.isfinite(capture.scan.ranges_m), capture.tags, np.int8(-1)).astype(np.int8)


def _condition(cfg: CollectConfig, world: World, index: WorldIndex, pose: tuple[float, float, float],
               occlusion: float) -> int:
    """Condition code of an observation; precedence occlusion, low light, grass, clear."""
    if occlusion > cfg.occlusion_threshold:
        return CONDITIONS.index("occlusion")
    if world.lighting.level < cfg.low_light_threshold:
        return CONDITIONS.index("low_light")
    if in_grass(index, pose[:2]) or grass_ahead(index, pose, cfg.grass_lookahead_m) > 0.0:
        return CONDITIONS.index("grass")
    return CONDITIONS.index("clear")


def _follow(labels: np.ndarray, candidates: np.ndarray, yaw: float, rng: np.random.Generator,
            p_safe: float) -> int:
    """Index of the candidate to follow: the free one heading closest to east, or a random one."""
    free = np.flatnonzero(labels.min(axis=1) >= 1.0)
    if free.size and rng.uniform() < p_safe:
        # heading after one second of the arc, relative to east; prefer faster among near-equal headings
        heading = np.abs(np.angle(np.exp(1j * (yaw + candidates[free, 1]))))
        score = heading - 0.2 * candidates[free, 0]
        return int(free[int(np.argmin(score))])
    return int(rng.integers(0, len(candidates)))


ObservationHook = Callable[["SimWorld", "Observation", np.ndarray, np.ndarray, int], None]
"""Called with (environment, observation, candidates, labels, condition code) for each recorded row."""


def collect_world(cfg: CollectConfig, index: int, out_dir: str | Path | None = None,
                  on_observation: ObservationHook | None = None) -> dict[str, Any]:
    """Run world episode ``index`` and, with ``out_dir``, write it as shard ``index``.

    ``on_observation`` sees each recorded row while its environment is live (the sensors' ground
    truth: ``env.latest_camera``, ``env.latest_lidar``), which is how :mod:`harness.ceiling` scores
    privileged checks on exactly the observations a collection records.

    Returns:
        A summary: world seed, observations, positive and negative samples, conditions, and
        the shard's info when written.
    """
    from harness.sensor_models.camera import CameraConfig
    from harness.sensor_models.lidar import LidarConfig
    from harness.sim_world import SimWorld

    wseed = world_seed(cfg.seed, index)
    rng = np.random.default_rng(wseed)
    for _ in range(20):  # a random band may fall into the start's keep-out disc: draw again
        try:
            world = generate_world(random_world_config(rng, wseed, cfg))
            break
        except WorldConfigError:
            continue
    else:
        raise WorldConfigError("collect", "world", wseed, "no valid random world in 20 draws")
    gindex = WorldIndex(world)
    graph = GraphParams()
    start = (0.0, float(rng.uniform(-1.0, 1.0)), float(rng.uniform(-0.4, 0.4)))
    sim = SimConfig(robot="spot", mode=cfg.mode, start_xy_yaw=start, seed=wseed)  # type: ignore[arg-type]
    split = split_for_world_seed(wseed)
    rows = []
    # Sensors fire once per sample period (the frames in between are never recorded), phased so that a
    # frame and a scan are delivered just before each observation.
    camera = CameraConfig(period_s=cfg.sample_period_s, latency_s=0.03, renderer=cfg.camera_renderer)
    lidar = LidarConfig(period_s=cfg.sample_period_s)
    with SimWorld(world, sim, camera=camera, lidar=lidar, seed=wseed) as env:
        # observations at 0.05 s past each capture: as fresh as the online pipeline sees them
        env.run_for(cfg.sample_period_s + 0.05)
        for _ in range(cfg.observations_per_world):
            obs = env.observe()
            p = env.true_pose()
            pose = (p.x, p.y, p.yaw)
            cand = np.stack([rng.uniform(*cfg.v_range_mps, cfg.candidates),
                             rng.uniform(*cfg.w_range_radps, cfg.candidates)], axis=1).astype(np.float32)
            labels = label_candidates(gindex, pose, cand, graph.horizon, graph.step_dt_s)
            cap = env.latest_camera
            occlusion = 0.0 if cap is None else cap.conditions.occlusion_fraction
            cond = _condition(cfg, world, gindex, pose, occlusion)
            lid = env.latest_lidar
            if (obs.camera is not None and obs.lidar is not None and lid is not None and lid.scan is obs.lidar
                    and cap is not None and cap.frame is obs.camera):
                rows.append(record_from_observation(obs, cand, labels, condition=cond, world_seed=wseed,
                                                    split=split, lidar_tags=dataset_lidar_tags(lid),
                                                    image_tags=np.asarray(cap.clean.tags, np.int8)))
                if on_observation is not None:
                    on_observation(env, obs, cand, labels, cond)
            k = _follow(labels, cand, p.yaw, rng, cfg.p_safe)
            v, w = float(cand[k, 0]), float(cand[k, 1])
            t_end = env.now() + cfg.sample_period_s
            while env.now() < t_end - 1e-9:
                env.send(VelocityCommand(v, 0.0, w, env.now() + 0.6))
                env.run_for(0.1)
            q = env.true_pose()
            if collides(gindex, q.x, q.y, q.yaw) is not None or env.base.fallen:
                break
        extra = {LIDAR_TAGS_KEY: LIDAR_TAG_NAMES.to_dict()}
        meta = ShardMeta.from_observation(obs, graph.horizon, graph.step_dt_s, extra) if rows else None
    summary: dict[str, Any] = {"index": index, "world_seed": wseed, "observations": len(rows)}
    if not rows:
        return summary
    labels_all = np.stack([r.labels for r in rows])
    pos = labels_all.min(axis=2) >= 1.0
    summary.update(positive=int(pos.sum()), negative=int((~pos).sum()),
                   conditions=[CONDITIONS[int(r.condition)] for r in rows])
    if out_dir is not None:
        assert meta is not None
        info = write_shard(
            Path(out_dir) / shard_name(index),
            image=np.stack([np.asarray(r.image) for r in rows]), has_image=np.ones(len(rows), bool),
            ranges=np.stack([np.asarray(r.ranges) for r in rows]), has_lidar=np.ones(len(rows), bool),
            velocity_history=np.stack([r.velocity_history for r in rows]),
            candidates=np.stack([r.candidates for r in rows]), labels=labels_all,
            condition=np.array([int(r.condition) for r in rows], np.int8),
            world_seed=np.full(len(rows), wseed, np.int64),
            split=np.full(len(rows), split, np.int8), meta=meta,
            lidar_tags=np.stack([np.asarray(r.lidar_tags) for r in rows]),
            image_tags=np.stack([np.asarray(r.image_tags) for r in rows]),
            odometry=np.stack([np.asarray(r.odometry) for r in rows]))
        summary["shard"] = info.to_dict()
    return summary


def _collect_one(args: tuple[CollectConfig, int, str]) -> dict[str, Any]:
    cfg, index, out_dir = args
    try:
        return collect_world(cfg, index, out_dir)
    except Exception as exc:  # reported, and the world is collected again on the next resume
        return {"index": index, "error": f"{type(exc).__name__}: {exc}"}


def _pending_indices(cfg: CollectConfig, out_dir: Path) -> list[int]:
    done = set(list_complete_shards(out_dir))
    return [i for i in range(cfg.worlds) if shard_name(i) not in done]


def collect(cfg: CollectConfig, out_dir: str | Path, workers: int = 2,
            on_world: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Collect (or resume collecting) a data set into ``out_dir``; returns the manifest as a dict.

    Args:
        cfg: What to collect.
        out_dir: Data set directory (created; a manifest of another configuration is refused).
        workers: Worker processes.
        on_world: Called with each finished world's summary (progress).
    """
    out = Path(out_dir)
    settings = asdict(cfg)
    settings.pop("worlds")  # a resumed collection may ask for more worlds of the same kind
    if cfg.camera_renderer == "tinyrenderer" and _predates(out, "camera_renderer"):
        settings.pop("camera_renderer")  # a data set from before the field: TinyRenderer drew it
    if not cfg.random_low_light_azimuth and _predates(out, "random_low_light_azimuth"):
        settings.pop("random_low_light_azimuth")  # from before the field: the sun at 0.6 rad
    if cfg.backed_grass_fraction == 0.0 and _predates(out, "backed_grass_fraction"):
        settings.pop("backed_grass_fraction")  # from before the field: no rows behind the grass
    if cfg.grass_crossing_fraction == 0.0 and _predates(out, "grass_crossing_fraction"):
        settings.pop("grass_crossing_fraction")  # from before the field: no band across the way
    init_dataset(out, {"collect": settings}, cfg.seed)
    todo = _pending_indices(cfg, out)

    def results() -> Iterator[dict[str, Any]]:
        if workers <= 1:
            for i in todo:
                yield _collect_one((cfg, i, str(out)))
            return
        with worker_pool(workers) as pool:
            queue = list(todo)
            running: set[Future[dict[str, Any]]] = set()
            while queue or running:
                while queue and len(running) < 2 * workers:
                    running.add(pool.submit(_collect_one, (cfg, queue.pop(0), str(out))))
                finished, running = wait(running, return_when=FIRST_COMPLETED)
                for fut in finished:
                    yield fut.result()

    for summary in results():
        if "shard" in summary:
            update_manifest(out, ShardInfo.from_dict(summary["shard"]))
        if on_world is not None:
            on_world(summary)
    return read_manifest(out).to_dict()
