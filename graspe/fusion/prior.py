"""The geometric prior: the planner's LiDAR collision check along each candidate, as model input.

Not in the paper. :func:`geometry_prior` runs the check of the LiDAR-only DWA
(:func:`~graspe.planner.geometry.collision_index` over the footprint and its margin) along a candidate's
T labelled poses twice, once against every obstacle return of the scan
(:func:`~graspe.planner.geometry.obstacle_points`: pliable vegetation counts as a wall) and once against
the solid returns alone (:func:`~graspe.planner.geometry.solid_returns`: scattered grass and jittering
foliage left out), and gives, per check and step t, 1 where the footprint is still free of the
check's points through step t and 0 from the first contact on: two label-like vectors of length T.

With :class:`GeometryPriorParams` ``enabled``, TrajNet takes these ``2 T`` values beside its
trajectory image (:class:`~graspe.fusion.encoders.TrajNet`'s ``extra_features``), so f_traj carries
what the geometry says about the candidate and the graph weighs it against the camera's features and
the reliabilities. With ``wide_margin_m`` set, a third check follows: the solid returns again, with
that margin around the footprint instead of the planner's ``safety_margin_m`` (a LiDAR sees only the
top of a low rock, which lies inside the return it shows; the wider margin reaches the rock's flank).
With ``tagged`` set, the same check follows against the returns the model's return tagger
(:mod:`graspe.fusion.tagger`, learnt from the collection's ground-truth tags) takes for trees, bushes
and rocks, and, with ``wide_margin_m`` too, once more with the wide margin. With ``camera`` set (and
``tagged``), the tagged returns once more, joined by the points where the obstacles the model's
obstacle segmenter (:mod:`graspe.fusion.segmenter`) finds in the camera image meet the ground
(:func:`~graspe.fusion.ground_contact.contact_points`): a rock under the lowest beam, a trunk the
scan sees only through leaves; at the planner's margin, and with ``wide_margin_m`` at that one too.
With ``tagged_levels``, one more row per level: the check at the planner's margin against the returns
the tagger marks at that threshold instead of its own (joined by the camera's contacts with
``camera``), so that the model sees how sure the tagger is of what blocks a candidate: a trunk blocks
it at every level, a curtain of leaves the tagger half takes for one only at the low ones.
With ``near_body_m`` (and ``camera``), a last row: the camera rows' check at the planner's margin
without the points that lie within ``near_body_m`` of the body's outline where the robot stands now.
Nothing hard can be there (the robot would already be touching it; the failure detector's margin is
0.05 m): what the scan shows so close is the grass and the leaves it walks through, which block every
candidate from its first step in the other rows, whichever way it turns.
With ``memory_s`` (and ``camera``), a last row: the camera rows' check at the planner's margin joined by
what the earlier observations of the drive showed (:class:`PriorMemory`: their tagged returns and
ground contacts, carried by the odometry, confirmed by two of them, forgotten after ``memory_s``, when
farther than the memory's radius, or when a beam of the scan passes through them). Under a curtain of
leaves the lens is covered and the scan stops at the leaves; the trunk a metre on was seen on the way
in. A model with the row is stateful: its predictor remembers (``GraspePredictor.reset`` forgets, the
navigator calls it at an episode's start), and its data must carry the rows' ``odometry``
(:mod:`graspe.fusion.dataset`).
With ``memory_margin_m`` (and ``memory_s``), one more row: the memory row's points checked with that margin
around the footprint instead of the planner's. Beside a trunk the planner's margin blocks candidates that
pass it by a few centimetres (the collection's labels allow 0.05 m); the row tells the model which of the
blocked ones brush the margin and which meet the obstacle.
What the checks can reach with a perfect classification of the points is
``graspe ceiling``'s to measure; what they reach as they are is ``graspe evaluate --lidar-reference``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from graspe.fusion.tagger import FEATURE_COUNTS, RING_FEATURES

if TYPE_CHECKING:
    from collections.abc import Callable

    from graspe.fusion.segmenter import ObstacleSegmenter
    from graspe.fusion.tagger import ReturnTagger
    from graspe.interfaces import CameraFrame, LidarScan
    from graspe.planner.config import DWAConfig

__all__ = ["CAMERA_CHECKS", "MEMORY_CHECK", "MEMORY_MARGIN_CHECK", "NEAR_BODY_CHECK", "PRIOR_CHECKS",
           "TAGGED_CHECKS", "WIDE_CHECK", "GeometryPriorParams", "PriorMemory", "geometry_prior", "off_body"]

PRIOR_CHECKS: tuple[str, ...] = ("all_returns", "solid_returns")
"""The checks of the prior, in the order of its rows (without ``wide_margin_m``)."""

WIDE_CHECK = "solid_returns_wide"
"""The third row's check, with ``wide_margin_m``."""

TAGGED_CHECKS: tuple[str, str] = ("tagged_returns", "tagged_returns_wide")
"""The tagged rows' checks: the tagger's non-pliable returns at the planner's margin, and (with
``wide_margin_m``) at the wide margin."""

CAMERA_CHECKS: tuple[str, str] = ("camera_contact", "camera_contact_wide")
"""The camera rows' checks: the tagged returns and the segmenter's ground contacts together, at the
planner's margin and (with ``wide_margin_m``) at the wide margin."""

NEAR_BODY_CHECK = "camera_contact_off_body"
"""The ``near_body_m`` row's check: the camera rows' points beyond ``near_body_m`` of the body."""

MEMORY_CHECK = "camera_contact_memory"
"""The ``memory_s`` row's check: the camera rows' points and the remembered ones of earlier observations."""

MEMORY_MARGIN_CHECK = "camera_contact_memory_margin"
"""The ``memory_margin_m`` row's check: the memory row's points with that margin around the footprint."""


@dataclass(frozen=True)
class GeometryPriorParams:
    """Whether the model takes the geometric prior (recorded in checkpoints; off: the paper's model).

    Attributes:
        enabled: TrajNet takes :func:`geometry_prior`'s values beside the trajectory image.
        wide_margin_m: ``None`` (checkpoints before it): two rows. A margin [m]: a third row, the
            solid returns' check with this margin around the footprint.
        tagged: Rows for the returns the model's return tagger (:mod:`graspe.fusion.tagger`) takes
            for non-pliable: at the planner's margin, and with ``wide_margin_m`` at that margin too.
        camera: Rows for the tagged returns and the ground contacts of the obstacles the model's
            obstacle segmenter (:mod:`graspe.fusion.segmenter`) finds in the image (needs ``tagged``).
        camera_width: The segmenter's network width (its weights are the model's).
        tagged_levels: Tagger thresholds in (0, 1), one row each (needs ``tagged``): the check against
            the returns tagged at that threshold (and the segmenter's contacts with ``camera``).
        reliabilities: TrajNet also takes the observation's r_img and r_point beside the rows (two
            more inputs; the variant's reliabilities, so 1 and 1 for ``no-reliability``): the rows
            read the sensors too (the camera rows the image, the others the scan), and without the
            reliabilities the model cannot tell a check made on a covered lens or a scattered scan
            from one it may trust.
        near_body_m: ``None`` (the default): no such row. A distance in (0, 0.5] m (needs ``camera``):
            a last row, the camera check at the planner's margin without the points within this
            distance of the body's outline at the current pose (:func:`off_body`).
        tagger_features: How many features the model's return tagger takes (with ``tagged``):
            :data:`~graspe.fusion.tagger.RING_FEATURES` (63, the default: the first taggers)
            or :data:`~graspe.fusion.tagger.FEATURES` (90, with the metric features) or
            :data:`~graspe.fusion.tagger.LAYERED_FEATURES` (99, with the layer features too).
        memory_s: ``None`` (the default): no memory. A time in (0, 60] s (needs ``camera``): a last row,
            the camera check joined by the remembered points of the observations of the last
            ``memory_s`` (:class:`PriorMemory`).
        memory_period_s: The memory takes in one observation per this time [s] (0.5: the collection's
            sample period, so that a robot's 10 Hz scans fill it as the training data did).
        memory_margin_m: ``None`` (the default): no such row. A margin in [0, 1] m (needs ``memory_s``):
            a last row, the memory row's check with this margin around the footprint.
    """

    enabled: bool = False
    wide_margin_m: float | None = None
    tagged: bool = False
    camera: bool = False
    camera_width: int = 8
    tagged_levels: tuple[float, ...] = ()
    reliabilities: bool = False
    near_body_m: float | None = None
    tagger_features: int = RING_FEATURES
    memory_s: float | None = None
    memory_period_s: float = 0.5
    memory_margin_m: float | None = None

    def __post_init__(self) -> None:
        m = self.wide_margin_m
        if m is not None and not (isinstance(m, int | float) and 0.0 < m <= 1.0):
            raise ValueError(f"GeometryPriorParams.wide_margin_m: expected None or a margin in (0, 1] m, "
                             f"got {m!r}")
        if self.reliabilities and not self.enabled:
            raise ValueError("GeometryPriorParams.reliabilities: the reliabilities join the prior's rows; "
                             "set enabled")
        if self.tagged and not self.enabled:
            raise ValueError("GeometryPriorParams.tagged: the tagged rows are rows of the prior; set enabled")
        if self.camera and not self.tagged:
            raise ValueError("GeometryPriorParams.camera: the camera rows join the tagged returns; "
                             "set tagged")
        try:
            levels = tuple(float(v) for v in self.tagged_levels)
        except (TypeError, ValueError):
            raise ValueError(f"GeometryPriorParams.tagged_levels: expected thresholds in (0, 1), "
                             f"got {self.tagged_levels!r}") from None
        if not all(0.0 < v < 1.0 for v in levels) or len(set(levels)) != len(levels):
            raise ValueError(f"GeometryPriorParams.tagged_levels: expected distinct thresholds in (0, 1), "
                             f"got {self.tagged_levels!r}")
        if levels and not self.tagged:
            raise ValueError("GeometryPriorParams.tagged_levels: the level rows check tagged returns; "
                             "set tagged")
        object.__setattr__(self, "tagged_levels", levels)  # a JSON list read back is the same tuple
        for name, high, unit, why in (
            ("near_body_m", 0.5, "m", "the row leaves points out of the camera rows' check"),
            ("memory_s", 60.0, "s", "the memory row joins the camera rows' points"),
        ):
            v = getattr(self, name)
            if v is None:
                continue
            if not (isinstance(v, int | float) and not isinstance(v, bool) and 0.0 < v <= high):
                raise ValueError(f"GeometryPriorParams.{name}: expected None or a value in "
                                 f"(0, {high:g}] {unit}, got {v!r}")
            if not self.camera:
                raise ValueError(f"GeometryPriorParams.{name}: {why}; set camera")
        mm = self.memory_margin_m
        if mm is not None:
            if not (isinstance(mm, int | float) and not isinstance(mm, bool) and 0.0 <= mm <= 1.0):
                raise ValueError(f"GeometryPriorParams.memory_margin_m: expected None or a margin in "
                                 f"[0, 1] m, got {mm!r}")
            if self.memory_s is None:
                raise ValueError("GeometryPriorParams.memory_margin_m: the row checks the memory row's "
                                 "points; set memory_s")
        per = self.memory_period_s
        if not (isinstance(per, int | float) and not isinstance(per, bool) and 0.0 <= per <= 10.0):
            raise ValueError(f"GeometryPriorParams.memory_period_s: expected a time in [0, 10] s, "
                             f"got {per!r}")
        if self.tagger_features not in FEATURE_COUNTS:
            raise ValueError(f"GeometryPriorParams.tagger_features: expected one of {FEATURE_COUNTS}, "
                             f"got {self.tagger_features!r}")
        if not (isinstance(self.camera_width, int) and self.camera_width >= 1):
            raise ValueError(f"GeometryPriorParams.camera_width: expected a positive int, "
                             f"got {self.camera_width!r}")

    @property
    def checks(self) -> tuple[str, ...]:
        """The checks, in the order of the rows."""
        wide = self.wide_margin_m is not None
        tagged = TAGGED_CHECKS[: 1 + int(wide)] if self.tagged else ()
        camera = CAMERA_CHECKS[: 1 + int(wide)] if self.camera else ()
        stem = CAMERA_CHECKS[0] if self.camera else TAGGED_CHECKS[0]
        levels = tuple(f"{stem}_at_{v:.3g}" for v in self.tagged_levels)
        near = (NEAR_BODY_CHECK,) if self.near_body_m is not None else ()
        memory: tuple[str, ...] = (MEMORY_CHECK,) if self.memory_s is not None else ()
        memory += (MEMORY_MARGIN_CHECK,) if self.memory_margin_m is not None else ()
        return PRIOR_CHECKS + ((WIDE_CHECK,) if wide else ()) + tagged + camera + levels + near + memory

    def features(self, horizon: int) -> int:
        """Extra TrajNet inputs for a horizon of ``horizon`` steps (0 when off): the rows, and the two
        reliabilities with ``reliabilities``."""
        if not self.enabled:
            return 0
        return len(self.checks) * int(horizon) + 2 * int(self.reliabilities)


def geometry_prior(
    scan: LidarScan | None,
    candidates: np.ndarray,
    horizon: int,
    step_dt_s: float,
    config: DWAConfig | None = None,
    params: GeometryPriorParams | None = None,
    tagger: ReturnTagger | None = None,
    image: CameraFrame | None = None,
    segmenter: ObstacleSegmenter | None = None,
    contacts: Callable[[], np.ndarray | None] | None = None,
    memory: PriorMemory | None = None,
    stamp_s: float = 0.0,
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """``(K, C T)`` float32: per candidate, the all-returns check's T free flags, then the
    solid-returns check's (1 through the last free step, 0 from the first contact on), then, with
    ``params.wide_margin_m``, the solid-returns check's with that margin, then with ``params.tagged``
    the tagged returns' check (and with the wide margin), then with ``params.camera`` the check of the
    tagged returns and the image's ground contacts (and with the wide margin), then one row per
    ``params.tagged_levels``, then with ``params.near_body_m`` the camera check without the points
    near the body, then with ``params.memory_s`` the camera check joined by ``memory``'s remembered
    points (the memory takes this observation's in), then with ``params.memory_margin_m`` those points
    with that margin; C is ``len(params.checks)``.

    Args:
        scan: The observation's scan (``None``: nothing in the way, all ones).
        candidates: ``(K, 2)`` of (v [m/s], w [rad/s]).
        horizon: T, label steps.
        step_dt_s: Time between label steps [s]; step t is at ``(t + 1) step_dt_s``.
        config: Footprint, margin and obstacle heights (``DWAConfig()``, the planner's default).
        params: Which rows (``None``: the two of :data:`PRIOR_CHECKS`).
        tagger: The return tagger, for ``params.tagged``.
        image: The observation's camera frame, for ``params.camera`` (``None``: no contacts, the camera
            rows check the tagged returns alone).
        segmenter: The obstacle segmenter, for ``params.camera``.
        contacts: Where the image's ground contacts come from instead of ``segmenter.contact(image)``
            (computed elsewhere, the predictor's main thread, meanwhile): a callable giving the
            ``(M, 2)`` contacts (or ``None``: no image), called only once the scan's rows are done.
        memory: The drive's :class:`PriorMemory`, for ``params.memory_s``.
        stamp_s: The observation's stamp [s], for the memory.
        pose: The robot's odometry pose ``(x [m], y [m], yaw [rad])`` at the observation, for the memory.

    Raises:
        ValueError: If ``params.tagged`` is set and no ``tagger`` is given, ``params.camera`` and
            neither ``segmenter`` nor ``contacts``, or ``params.memory_s`` and no ``memory``.
    """
    from dataclasses import replace

    from graspe.planner.config import DWAConfig
    from graspe.planner.geometry import collision_index, obstacle_returns, predict_trajectory

    cfg = DWAConfig() if config is None else config
    p = GeometryPriorParams(enabled=True) if params is None else params
    wide = p.wide_margin_m
    if p.tagged and tagger is None:
        raise ValueError("geometry_prior: the prior's tagged rows need the model's return tagger")
    if p.camera and segmenter is None and contacts is None:
        raise ValueError("geometry_prior: the prior's camera rows need the model's obstacle segmenter")
    if p.memory_s is not None and memory is None:
        raise ValueError("geometry_prior: the prior's memory row needs the drive's PriorMemory")
    provided = contacts is not None
    rows = len(p.checks)
    cand = np.asarray(candidates, dtype=np.float64).reshape(-1, 2)
    t = int(horizon)
    out = np.ones((cand.shape[0], rows, t), dtype=np.float32)
    if contacts is None:
        contacts = (lambda: None) if image is None else (lambda: segmenter.contact(image))  # type: ignore[union-attr]
    if cand.shape[0] == 0 or (scan is None and not (p.camera and (image is not None or provided))
                              and p.memory_s is None):
        return out.reshape(cand.shape[0], rows * t)
    trajectories = predict_trajectory(cand, np.arange(1, t + 1) * float(step_dt_s))
    steps = np.arange(t)
    wide_cfg = None if wide is None else replace(cfg, safety_margin_m=float(wide))
    levels = np.zeros((len(p.tagged_levels), 0), bool)
    heights = np.zeros(0)
    if scan is None:
        points, solid, tagged = np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0, bool)
    elif p.tagged:
        assert tagger is not None
        points, heights, solid, marks = tagger.tag_scan_heights(scan, cfg, p.tagged_levels)
        tagged, levels = marks[0], marks[1:]
    else:
        points, solid, _ = obstacle_returns(scan, cfg, with_solid=True)
    checks = [(points, cfg), (points[solid], cfg)]
    if wide_cfg is not None:
        checks.append((checks[1][0], wide_cfg))
    if p.tagged:
        checks.append((points[tagged], cfg))
        if wide_cfg is not None:
            checks.append((points[tagged], wide_cfg))
    found = contacts() if p.camera else None
    camera_points = np.zeros((0, 2))
    if p.camera:
        camera_points = points[tagged] if found is None else np.concatenate([points[tagged], found])
        checks.append((camera_points, cfg))
        if wide_cfg is not None:
            checks.append((camera_points, wide_cfg))
    for marked in levels:
        seen = points[marked] if found is None else np.concatenate([points[marked], found])
        checks.append((seen, cfg))
    if p.near_body_m is not None:
        checks.append((camera_points[off_body(camera_points, cfg, p.near_body_m)], cfg))
    if p.memory_s is not None:
        assert memory is not None
        z = np.concatenate([heights[tagged], np.zeros(0 if found is None else len(found))])
        earlier = memory.earlier(stamp_s, pose, scan, camera_points, z)
        remembered = np.concatenate([camera_points, earlier])
        checks.append((remembered, cfg))
        if p.memory_margin_m is not None:
            checks.append((remembered, replace(cfg, safety_margin_m=float(p.memory_margin_m))))
    for row, (pts, check) in enumerate(checks):
        first = collision_index(trajectories, pts, check)
        out[:, row] = (steps[None, :] < first[:, None]).astype(np.float32)
    return out.reshape(cand.shape[0], rows * t)


def off_body(points_xy: np.ndarray, config: DWAConfig, distance_m: float) -> np.ndarray:
    """``(N,)`` bool: which of the footprint-frame points ``(N, 2)`` [m] lie more than ``distance_m``
    beyond the body's outline (``footprint_length_m`` x ``footprint_width_m``, without the margin) on
    either axis."""
    hx = 0.5 * config.footprint_length_m + float(distance_m)
    hy = 0.5 * config.footprint_width_m + float(distance_m)
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    return (np.abs(pts[:, 0]) > hx) | (np.abs(pts[:, 1]) > hy)


class PriorMemory:
    """The memory row's state over one drive: the camera rows' points (tagged returns and ground
    contacts) of earlier observations, kept in the odometry frame (``GeometryPriorParams.memory_s``).

    It is :class:`~graspe.planner.memory.ObstacleMemory` (a point joins once two observations saw its grid
    cell; forgotten after ``memory_s``, beyond the memory's radius, or when a beam of a later scan
    passes through it) fed one observation per ``memory_period_s``: the collection's observations come
    0.5 s apart, a robot's scans at 10 Hz, and the row should mean online what it meant in training.
    Between two observations it takes in, a newer scan still makes it forget what it sees through.
    The same observation asked again (the same stamp, pose, scan stamp and points) gets the same
    answer; an observation older than the last one starts a new drive (the memory is cleared).
    """

    def __init__(self, params: GeometryPriorParams, config: DWAConfig | None = None) -> None:
        from dataclasses import replace

        from graspe.planner.config import DWAConfig
        from graspe.planner.memory import ObstacleMemory

        if params.memory_s is None:
            raise ValueError("PriorMemory: the prior has no memory row (GeometryPriorParams.memory_s is "
                             "None)")
        cfg = DWAConfig() if config is None else config
        self.period_s = float(params.memory_period_s)
        self._memory = ObstacleMemory(replace(cfg, memory_s=float(params.memory_s), memory_confirm_scans=2))
        self.clear()

    def clear(self) -> None:
        """Forget everything (the start of a drive)."""
        self._memory.clear()
        self._added_scan_s = -np.inf
        self._stamp_s = -np.inf
        self._last: tuple[tuple[float, tuple[float, ...], float | None], np.ndarray, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self._memory)

    def earlier(self, stamp_s: float, pose: tuple[float, float, float], scan: LidarScan | None,
                points: np.ndarray, heights: np.ndarray) -> np.ndarray:
        """``(M, 2)`` the remembered points of earlier observations, in the footprint frame at ``pose``
        [m]; then (once per ``memory_period_s`` of scan time) this observation's ``points`` ``(N, 2)``
        (footprint frame, heights ``(N,)`` [m]) are taken in."""
        pts = np.asarray(points, np.float64).reshape(-1, 2)
        at = (float(pose[0]), float(pose[1]), float(pose[2]))
        key = (float(stamp_s), at, None if scan is None else float(scan.stamp_s))
        if self._last is not None and self._last[0] == key and np.array_equal(self._last[1], pts):
            return self._last[2]
        if stamp_s < self._stamp_s:
            self.clear()
        self._stamp_s = float(stamp_s)
        remember = scan is not None and scan.stamp_s - self._added_scan_s >= self.period_s - 1e-6
        out = self._memory.update(float(stamp_s), at, scan, pts, np.ones(len(pts), bool),
                                  np.asarray(heights, np.float64).reshape(-1), remember=remember)
        if remember:
            assert scan is not None
            self._added_scan_s = float(scan.stamp_s)
        out.setflags(write=False)
        self._last = (key, pts, out)
        return out
