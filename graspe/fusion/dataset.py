"""The training data set of the prediction model: observations O_t and labels E_t (Section V-B).

A data set is a directory::

    manifest.json        DatasetManifest: collector config, seed, one entry per complete shard
    shard-00000.npz      M observations, each with K candidate velocities and their labels
    shard-00001.npz      ...

One shard holds the arrays below (``np.savez_compressed``; ``M`` observations, ``K`` candidates,
``T`` = horizon, image and scan sizes from the shard's ``meta``):

=================== ================ ==========================================================
array               dtype, shape     meaning
=================== ================ ==========================================================
``image``           uint8 (M,H,W,3)  RGB image I_t^rgb (zeros where missing); H, W = 240, 320
``has_image``       bool (M,)        whether the camera frame arrived
``ranges``          float32 (M,R,C)  organised LiDAR ranges [m], NaN = no return; R, C = 16, 1800
``has_lidar``       bool (M,)        whether the scan arrived
``velocity_history`` float32 (M,50,2) V_t: past (v [m/s], w [rad/s]), oldest first
``candidates``      float32 (M,K,2)  candidate (v [m/s], w [rad/s])
``labels``          float32 (M,K,T)  E_t in {0, 1}: 1 for each step before the first failure
``condition``       int8 (M,)        index into :data:`CONDITIONS`
``world_seed``      int64 (M,)       seed of the procedural world the observation came from
``split``           int8 (M,)        index into :data:`SPLITS`, assigned by world seed
``meta``            0-d str          JSON of :class:`ShardMeta` (sensor geometry, T, step, schema)
``lidar_tags``      int8 (M,R,C)     optional ground truth: the semantic class of each return, -1
                                     where there is none (see :class:`LidarTagNames`)
``image_tags``      int8 (M,H,W)     optional ground truth: the semantic class of the surface each
                                     pixel shows, -1 for the sky and where there is no image (the
                                     same classes as ``lidar_tags``)
``odometry``        float64 (M,4)    optional: the observation's stamp [s] and the robot's odometry
                                     pose ``(x [m], y [m], yaw [rad])`` in the odometry frame
=================== ================ ==========================================================

``lidar_tags`` is what a simulator knows and a robot does not: the class of the surface (or the
vegetation) that gave each return. A shard that has it names its classes in ``meta.extra``
(:data:`LIDAR_TAGS_KEY`, a :class:`LidarTagNames`), which also says which of them are pliable. It
lets a reference check see what perfect point classification would give
(:func:`~graspe.fusion.evaluate.lidar_reference` with ``pliable_returns=False``), and lets point
segmentation be trained on the same data; ``image_tags`` does the same for the image (the classes of
the scene as rendered, before the camera's corruptions: a lens covered by leaves still has the scene's
classes behind it).

``odometry`` is what a robot knows too: where its odometry put it at each observation, and when.
The rows of a shard are one drive in time order, so it lets a model read an observation together
with the earlier ones (the geometric prior's memory row, :mod:`graspe.fusion.prior`). A shard without
it (collected before it) gives every row the origin, as before.

A *sample* is one (observation, candidate) pair; it is *positive* when all T labels are 1 (the
candidate is traversable over the whole horizon) and negative otherwise.

Files are written atomically (temporary file, then :func:`os.replace`), so a crash never leaves a
half-written shard or manifest; a shard counts as complete once the manifest lists it, which is
what :func:`list_complete_shards` reports for resuming a collection. Every read validates names,
dtypes, shapes and values and raises :class:`~graspe.fusion.errors.DatasetError` naming the file
and the array.

:func:`observation_from_record` rebuilds the :class:`~graspe.interfaces.Observation` of one row,
so that training and online inference go through the same preprocessing.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspe.atomic import write_atomic
from graspe.fusion.errors import DatasetError
from graspe.interfaces import (
    CameraFrame,
    CameraIntrinsics,
    LidarScan,
    MountPose,
    Observation,
    Odometry,
    Pose,
    Twist,
)

__all__ = [
    "CONDITIONS",
    "HISTORY_STEPS",
    "LIDAR_TAGS_KEY",
    "MANIFEST_NAME",
    "ODOMETRY_NAME",
    "SCHEMA_VERSION",
    "SPLITS",
    "DatasetManifest",
    "LidarTagNames",
    "ObservationRecord",
    "ShardData",
    "ShardInfo",
    "ShardMeta",
    "ShardWriter",
    "init_dataset",
    "iter_shards",
    "list_complete_shards",
    "load_dataset",
    "observation_from_record",
    "read_manifest",
    "read_shard",
    "record_from_observation",
    "shard_name",
    "split_for_world_seed",
    "update_manifest",
    "write_shard",
]

SCHEMA_VERSION = 1
"""Version of the shard and manifest layout; bumped on any incompatible change."""

CONDITIONS: tuple[str, ...] = ("clear", "low_light", "occlusion", "grass")
"""Names of the ``condition`` codes 0, 1, 2, 3."""

SPLITS: tuple[str, ...] = ("train", "val", "test")
"""Names of the ``split`` codes 0, 1, 2."""

HISTORY_STEPS = 50
"""Steps of (v, w) in the velocity history V_t (100 values)."""

MANIFEST_NAME = "manifest.json"
_FORMAT = "graspe-dataset"
_LOCK_NAME = ".manifest.lock"
LIDAR_TAGS_KEY = "lidar_tags"
"""Key of :class:`LidarTagNames` in ``ShardMeta.extra`` of a shard with ``lidar_tags`` or ``image_tags``."""
TAG_NAMES: tuple[str, ...] = ("lidar_tags", "image_tags")
"""The optional ground-truth arrays of a shard."""
ODOMETRY_NAME = "odometry"
"""The optional ``(M, 4)`` array of stamps and odometry poses."""

ARRAY_NAMES: tuple[str, ...] = (
    "image",
    "has_image",
    "ranges",
    "has_lidar",
    "velocity_history",
    "candidates",
    "labels",
    "condition",
    "world_seed",
    "split",
)


def shard_name(index: int) -> str:
    """File name of shard ``index`` (``shard-00000.npz``)."""
    return f"shard-{index:05d}.npz"


def _shard_index(name: str) -> int:
    return int(name[len("shard-") : -len(".npz")])


def _code(value: int | str, names: tuple[str, ...], what: str) -> int:
    if isinstance(value, str):
        if value not in names:
            raise ValueError(f"unknown {what} {value!r}; expected one of {names}")
        return names.index(value)
    code = int(value)
    if not 0 <= code < len(names):
        raise ValueError(f"{what} code {code} out of range; expected 0..{len(names) - 1} for {names}")
    return code


def split_for_world_seed(world_seed: int, fractions: Sequence[float] = (0.8, 0.1, 0.1)) -> int:
    """The split code (0 train, 1 val, 2 test) of every observation from one world.

    All observations of a world share a split, so the test set holds worlds that training never
    saw. The assignment hashes the seed (splitmix64), hence is stable and independent of the order
    of collection.

    Args:
        world_seed: Seed of the procedural world.
        fractions: Expected fractions of worlds in train, val and test (sum 1).
    """
    if len(fractions) != len(SPLITS) or any(f < 0 for f in fractions) or abs(sum(fractions) - 1) > 1e-9:
        raise ValueError(f"expected {len(SPLITS)} non-negative fractions summing to 1 (got {fractions})")
    mask = (1 << 64) - 1
    z = (int(world_seed) + 0x9E3779B97F4A7C15) & mask
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
    u = (z ^ (z >> 31)) / 2.0**64
    edges = np.cumsum(fractions)
    index = int(np.searchsorted(edges, u, side="right"))
    return min(index, len(SPLITS) - 1)


# -- shard meta -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShardMeta:
    """Sensor geometry and label horizon shared by the rows of a shard (its ``meta`` array).

    Attributes:
        camera_intrinsics: Pinhole model of ``image`` (its width and height fix H, W).
        camera_mount: Camera pose in the footprint frame.
        lidar_elevation_rad: Elevation of each ring, ascending (R values) [rad].
        lidar_azimuth_rad: Azimuth of each column, counter-clockwise from x (C values) [rad].
        lidar_mount: LiDAR pose in the footprint frame.
        horizon: T, the number of label steps.
        step_dt_s: Time step of the T-step extrapolation of a candidate [s].
        schema_version: Layout version (:data:`SCHEMA_VERSION`).
        extra: Free-form, JSON-serialisable collector information (robot, mode, ...).
    """

    camera_intrinsics: CameraIntrinsics
    camera_mount: MountPose
    lidar_elevation_rad: tuple[float, ...]
    lidar_azimuth_rad: tuple[float, ...]
    lidar_mount: MountPose
    horizon: int = 10
    step_dt_s: float = 0.3
    schema_version: int = SCHEMA_VERSION
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lidar_elevation_rad", tuple(float(v) for v in self.lidar_elevation_rad))
        object.__setattr__(self, "lidar_azimuth_rad", tuple(float(v) for v in self.lidar_azimuth_rad))
        if not self.lidar_elevation_rad or not self.lidar_azimuth_rad:
            raise ValueError("ShardMeta: expected non-empty lidar_elevation_rad and lidar_azimuth_rad")
        if int(self.horizon) < 1 or not self.step_dt_s > 0:
            raise ValueError(
                f"ShardMeta: expected horizon >= 1 and step_dt_s > 0 (got {self.horizon}, {self.step_dt_s})"
            )

    @property
    def image_shape(self) -> tuple[int, int, int]:
        """``(H, W, 3)`` of one image."""
        return (self.camera_intrinsics.height, self.camera_intrinsics.width, 3)

    @property
    def scan_shape(self) -> tuple[int, int]:
        """``(R, C)`` of one organised scan."""
        return (len(self.lidar_elevation_rad), len(self.lidar_azimuth_rad))

    def geometry_key(self) -> tuple[Any, ...]:
        """Everything but ``extra``: shards of one data set must agree on it.

        Mount poses are compared to 0.1 mm and 0.1 mrad: a simulator (or a robot) reports them with
        float noise from frame to frame.
        """

        def mount(m: MountPose) -> tuple[float, ...]:
            return tuple(round(float(v), 4) for v in dataclasses.astuple(m))

        return (
            self.camera_intrinsics,
            mount(self.camera_mount),
            self.lidar_elevation_rad,
            self.lidar_azimuth_rad,
            mount(self.lidar_mount),
            int(self.horizon),
            float(self.step_dt_s),
            int(self.schema_version),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (the ``meta`` array holds ``json.dumps`` of it)."""
        return {
            "schema_version": int(self.schema_version),
            "camera_intrinsics": dataclasses.asdict(self.camera_intrinsics),
            "camera_mount": dataclasses.asdict(self.camera_mount),
            "lidar_elevation_rad": list(self.lidar_elevation_rad),
            "lidar_azimuth_rad": list(self.lidar_azimuth_rad),
            "lidar_mount": dataclasses.asdict(self.lidar_mount),
            "horizon": int(self.horizon),
            "step_dt_s": float(self.step_dt_s),
            "extra": dict(self.extra),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ShardMeta:
        """Inverse of :meth:`to_dict`; raises ``KeyError``/``TypeError`` on a malformed mapping."""
        return cls(
            camera_intrinsics=CameraIntrinsics(**d["camera_intrinsics"]),
            camera_mount=MountPose(**d["camera_mount"]),
            lidar_elevation_rad=tuple(d["lidar_elevation_rad"]),
            lidar_azimuth_rad=tuple(d["lidar_azimuth_rad"]),
            lidar_mount=MountPose(**d["lidar_mount"]),
            horizon=int(d["horizon"]),
            step_dt_s=float(d["step_dt_s"]),
            schema_version=int(d["schema_version"]),
            extra=dict(d.get("extra", {})),
        )

    @classmethod
    def from_observation(
        cls,
        observation: Observation,
        horizon: int = 10,
        step_dt_s: float = 0.3,
        extra: Mapping[str, Any] | None = None,
    ) -> ShardMeta:
        """The geometry of an observation that carries both a camera frame and a scan."""
        cam, lidar = observation.camera, observation.lidar
        if cam is None or lidar is None:
            raise ValueError("ShardMeta.from_observation needs an observation with camera and lidar")
        return cls(
            cam.intrinsics,
            cam.mount,
            tuple(lidar.elevation_rad),
            tuple(lidar.azimuth_rad),
            lidar.mount,
            horizon,
            step_dt_s,
            SCHEMA_VERSION,
            dict(extra or {}),
        )


@dataclass(frozen=True)
class LidarTagNames:
    """The classes of a shard's ``lidar_tags``.

    Attributes:
        names: Class name of each code (codes 0 .. n - 1; -1 is "no return").
        pliable: The codes of pliable classes (vegetation the robot can walk through).
    """

    names: tuple[str, ...]
    pliable: tuple[int, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "pliable", tuple(sorted({int(c) for c in self.pliable})))
        if not self.names or len(self.names) > 127:
            raise ValueError(f"LidarTagNames: expected 1 to 127 class names (got {len(self.names)})")
        bad = [c for c in self.pliable if not 0 <= c < len(self.names)]
        if bad:
            raise ValueError(
                f"LidarTagNames: pliable codes {bad} are not class codes 0..{len(self.names) - 1}"
            )

    def to_dict(self) -> dict[str, Any]:
        """JSON form (stored in ``ShardMeta.extra[LIDAR_TAGS_KEY]``)."""
        return {"names": list(self.names), "pliable": list(self.pliable)}

    @classmethod
    def from_meta(cls, meta: ShardMeta) -> LidarTagNames | None:
        """The classes a shard's meta names, or ``None`` when it names none.

        Raises:
            ValueError: If the entry is malformed.
        """
        d = meta.extra.get(LIDAR_TAGS_KEY)
        if d is None:
            return None
        try:
            return cls(tuple(d["names"]), tuple(d["pliable"]))
        except (KeyError, TypeError) as exc:
            raise ValueError(
                f"extra[{LIDAR_TAGS_KEY!r}] is malformed ({exc!r}); expected names and pliable"
            ) from exc


# -- shard data -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShardData:
    """The validated arrays of one shard (or of several concatenated), as documented above."""

    image: np.ndarray
    has_image: np.ndarray
    ranges: np.ndarray
    has_lidar: np.ndarray
    velocity_history: np.ndarray
    candidates: np.ndarray
    labels: np.ndarray
    condition: np.ndarray
    world_seed: np.ndarray
    split: np.ndarray
    meta: ShardMeta
    sources: tuple[str, ...] = ()
    lidar_tags: np.ndarray | None = None
    image_tags: np.ndarray | None = None
    odometry: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.image.shape[0])

    @property
    def candidates_per_observation(self) -> int:
        """K."""
        return int(self.candidates.shape[1])

    def select(self, rows: np.ndarray) -> ShardData:
        """The rows ``rows`` (a boolean mask or integer indices)."""
        arrays = {name: getattr(self, name)[rows] for name in ARRAY_NAMES}
        tags = {name: None if getattr(self, name) is None else getattr(self, name)[rows]
                for name in TAG_NAMES}
        return ShardData(**arrays, meta=self.meta, sources=self.sources, lidar_tags=tags["lidar_tags"],
                         image_tags=tags["image_tags"],
                         odometry=None if self.odometry is None else self.odometry[rows])

    @staticmethod
    def concatenate(parts: Sequence[ShardData]) -> ShardData:
        """Rows of ``parts`` in order; they must share geometry and K."""
        if not parts:
            raise ValueError("ShardData.concatenate: nothing to concatenate")
        first = parts[0]
        for p in parts[1:]:
            src = p.sources[0] if p.sources else "?"
            if p.meta.geometry_key() != first.meta.geometry_key():
                raise DatasetError(src, "meta", "sensor geometry or horizon differs from the first shard's")
            if p.candidates.shape[1] != first.candidates.shape[1]:
                raise DatasetError(
                    src,
                    "candidates",
                    f"K = {p.candidates.shape[1]} differs from the "
                    f"first shard's K = {first.candidates.shape[1]}",
                )
        arrays = {name: np.concatenate([getattr(p, name) for p in parts]) for name in ARRAY_NAMES}
        # the ground-truth tags only where every part has them (and names the same classes)
        names = {repr(p.meta.extra.get(LIDAR_TAGS_KEY)) for p in parts}
        tags = {
            name: np.concatenate([getattr(p, name) for p in parts])
            if all(getattr(p, name) is not None for p in parts) and len(names) == 1
            else None
            for name in TAG_NAMES
        }
        sources = tuple(s for p in parts for s in p.sources)
        odometry = (np.concatenate([p.odometry for p in parts])
                    if all(p.odometry is not None for p in parts) else None)
        return ShardData(**arrays, meta=first.meta, sources=sources, lidar_tags=tags["lidar_tags"],
                         image_tags=tags["image_tags"], odometry=odometry)

    def positive(self) -> np.ndarray:
        """``(M, K)`` bool: the candidate's T labels are all 1."""
        return np.asarray((self.labels >= 0.5).all(axis=-1))


def _validate(
    arrays: Mapping[str, np.ndarray], meta: ShardMeta, path: str | os.PathLike[str], strict_dtypes: bool
) -> dict[str, np.ndarray]:
    """Check names, dtypes, shapes and values; return the arrays (cast when not strict)."""
    h, w, _ = meta.image_shape
    r, c = meta.scan_shape
    t = int(meta.horizon)
    out: dict[str, np.ndarray] = {}
    missing = [n for n in ARRAY_NAMES if n not in arrays]
    if missing:
        raise DatasetError(path, missing[0], f"array missing (a shard needs {', '.join(ARRAY_NAMES)})")
    m = int(np.shape(arrays["image"])[0]) if np.ndim(arrays["image"]) >= 1 else -1
    cand = np.asarray(arrays["candidates"])
    k = int(cand.shape[1]) if cand.ndim == 3 else -1
    specs: dict[str, tuple[type, tuple[int, ...], str]] = {
        "image": (np.uint8, (m, h, w, 3), "(M, H, W, 3)"),
        "has_image": (np.bool_, (m,), "(M,)"),
        "ranges": (np.float32, (m, r, c), "(M, R, C)"),
        "has_lidar": (np.bool_, (m,), "(M,)"),
        "velocity_history": (np.float32, (m, HISTORY_STEPS, 2), f"(M, {HISTORY_STEPS}, 2)"),
        "candidates": (np.float32, (m, k, 2), "(M, K, 2)"),
        "labels": (np.float32, (m, k, t), "(M, K, T)"),
        "condition": (np.int8, (m,), "(M,)"),
        "world_seed": (np.int64, (m,), "(M,)"),
        "split": (np.int8, (m,), "(M,)"),
    }
    for name, (dtype, shape, symbolic) in specs.items():
        a = np.asarray(arrays[name])
        if not strict_dtypes and a.dtype != dtype:
            try:
                a = a.astype(dtype, casting="same_kind" if dtype is not np.bool_ else "unsafe")
            except TypeError as exc:
                raise DatasetError(path, name, f"expected {np.dtype(dtype)} (got {a.dtype})") from exc
        if a.dtype != dtype or a.shape != shape or m < 1 or k < 1:
            raise DatasetError(
                path,
                name,
                f"expected {np.dtype(dtype)} {symbolic} = {shape} with M, K >= 1 "
                f"(got {a.dtype} {a.shape}; H, W, R, C, T from meta = {h}, {w}, {r}, {c}, {t})",
            )
        out[name] = a
    if not np.isin(out["labels"], (0.0, 1.0)).all():
        raise DatasetError(path, "labels", "expected values in {0, 1}")
    for name in ("velocity_history", "candidates"):
        if not np.isfinite(out[name]).all():
            raise DatasetError(path, name, "expected finite values")
    finite = out["ranges"][np.isfinite(out["ranges"])]
    if finite.size and finite.min() < 0:
        raise DatasetError(path, "ranges", f"expected ranges >= 0 or NaN (got {finite.min()})")
    if np.isinf(out["ranges"]).any():
        raise DatasetError(path, "ranges", "expected finite ranges or NaN for no return (got inf)")
    tag_specs = (("lidar_tags", (m, r, c), "(M, R, C)"), ("image_tags", (m, h, w), "(M, H, W)"))
    for name, shape, symbolic in tag_specs:
        if arrays.get(name) is not None:
            out[name] = _validate_tags(name, np.asarray(arrays[name]), meta, path, shape, symbolic,
                                       strict_dtypes)
    if arrays.get(ODOMETRY_NAME) is not None:
        odo = np.asarray(arrays[ODOMETRY_NAME])
        if not strict_dtypes and odo.dtype.kind in "fiu":
            odo = odo.astype(np.float64)
        if odo.dtype != np.float64 or odo.shape != (m, 4):
            raise DatasetError(path, ODOMETRY_NAME,
                               f"expected float64 (M, 4) = {(m, 4)} (got {odo.dtype} {odo.shape})")
        if not np.isfinite(odo).all():
            raise DatasetError(path, ODOMETRY_NAME, "expected finite stamps and poses")
        out[ODOMETRY_NAME] = odo
    for name, names in (("condition", CONDITIONS), ("split", SPLITS)):
        v = out[name]
        if v.size and (v.min() < 0 or v.max() >= len(names)):
            raise DatasetError(
                path,
                name,
                f"expected codes 0..{len(names) - 1} for {names} (got {int(v.min())}..{int(v.max())})",
            )
    return out


def _validate_tags(
    name: str, a: np.ndarray, meta: ShardMeta, path: str | os.PathLike[str], shape: tuple[int, ...],
    symbolic: str, strict_dtypes: bool,
) -> np.ndarray:
    """Check an optional tags array (``lidar_tags``, ``image_tags``) against its shape and the classes
    ``meta`` names."""
    if not strict_dtypes and a.dtype != np.int8 and a.dtype.kind in "iu":
        a = a.astype(np.int8)
    if a.dtype != np.int8 or a.shape != shape:
        raise DatasetError(path, name, f"expected int8 {symbolic} = {shape} (got {a.dtype} {a.shape})")
    try:
        names = LidarTagNames.from_meta(meta)
    except ValueError as exc:
        raise DatasetError(path, "meta", str(exc)) from exc
    if names is None:
        raise DatasetError(path, "meta", f"{name} needs its class names in extra[{LIDAR_TAGS_KEY!r}]")
    if a.size and (a.min() < -1 or a.max() >= len(names.names)):
        got = f"{int(a.min())}..{int(a.max())}"
        raise DatasetError(path, name, f"expected codes -1..{len(names.names) - 1} (got {got})")
    return a


# -- shard info and manifest ----------------------------------------------------------------------
def _counts(positive: np.ndarray) -> dict[str, int]:
    pos = int(positive.sum())
    return {
        "observations": int(positive.shape[0]),
        "samples": int(positive.size),
        "positive": pos,
        "negative": int(positive.size) - pos,
    }


@dataclass(frozen=True)
class ShardInfo:
    """Counts of one shard, as the manifest records them.

    Attributes:
        name: File name (``shard-00000.npz``).
        observations: M.
        candidates_per_observation: K.
        positive: Samples whose T labels are all 1.
        negative: Samples with at least one 0 label.
        splits: Per split name: observations, samples, positive, negative.
        conditions: Per condition name: observations, samples, positive, negative.
    """

    name: str
    observations: int
    candidates_per_observation: int
    positive: int
    negative: int
    splits: Mapping[str, Mapping[str, int]] = field(default_factory=dict)
    conditions: Mapping[str, Mapping[str, int]] = field(default_factory=dict)

    @property
    def samples(self) -> int:
        """M * K (observation, candidate) pairs."""
        return self.positive + self.negative

    @classmethod
    def from_arrays(
        cls, name: str, labels: np.ndarray, split: np.ndarray, condition: np.ndarray
    ) -> ShardInfo:
        """Counts from a shard's ``labels``, ``split`` and ``condition``."""
        positive = np.asarray((labels >= 0.5).all(axis=-1))
        total = _counts(positive)
        splits = {s: _counts(positive[split == i]) for i, s in enumerate(SPLITS) if (split == i).any()}
        conds = {
            c: _counts(positive[condition == i]) for i, c in enumerate(CONDITIONS) if (condition == i).any()
        }
        return cls(
            name,
            total["observations"],
            int(labels.shape[1]),
            total["positive"],
            total["negative"],
            splits,
            conds,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON form (with ``samples``)."""
        return {
            "name": self.name,
            "observations": self.observations,
            "candidates_per_observation": self.candidates_per_observation,
            "samples": self.samples,
            "positive": self.positive,
            "negative": self.negative,
            "splits": {k: dict(v) for k, v in self.splits.items()},
            "conditions": {k: dict(v) for k, v in self.conditions.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ShardInfo:
        """Inverse of :meth:`to_dict`."""
        return cls(
            str(d["name"]),
            int(d["observations"]),
            int(d["candidates_per_observation"]),
            int(d["positive"]),
            int(d["negative"]),
            dict(d.get("splits", {})),
            dict(d.get("conditions", {})),
        )


def _sum_counts(items: Sequence[Mapping[str, Mapping[str, int]]]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for item in items:
        for key, counts in item.items():
            acc = out.setdefault(key, {"observations": 0, "samples": 0, "positive": 0, "negative": 0})
            for c in acc:
                acc[c] += int(counts.get(c, 0))
    return out


@dataclass(frozen=True)
class DatasetManifest:
    """``manifest.json``: how the data set was made and which shards are complete.

    Attributes:
        config: The collector's configuration (JSON-serialisable), to detect a resumed collection
            with different settings.
        seed: The collection's master seed.
        shards: One entry per complete shard, in index order.
        schema_version: Layout version (:data:`SCHEMA_VERSION`).
    """

    config: Mapping[str, Any]
    seed: int
    shards: tuple[ShardInfo, ...] = ()
    schema_version: int = SCHEMA_VERSION

    @property
    def positive(self) -> int:
        """Positive samples over all shards."""
        return sum(s.positive for s in self.shards)

    @property
    def negative(self) -> int:
        """Negative samples over all shards."""
        return sum(s.negative for s in self.shards)

    @property
    def samples(self) -> int:
        """(observation, candidate) pairs over all shards."""
        return self.positive + self.negative

    @property
    def observations(self) -> int:
        """Observations over all shards."""
        return sum(s.observations for s in self.shards)

    def split_counts(self) -> dict[str, dict[str, int]]:
        """Per split: observations, samples, positive, negative."""
        return _sum_counts([s.splits for s in self.shards])

    def condition_counts(self) -> dict[str, dict[str, int]]:
        """Per condition: observations, samples, positive, negative."""
        return _sum_counts([s.conditions for s in self.shards])

    def to_dict(self) -> dict[str, Any]:
        """JSON form, with totals."""
        return {
            "format": _FORMAT,
            "schema_version": self.schema_version,
            "config": dict(self.config),
            "seed": int(self.seed),
            "shards": [s.to_dict() for s in self.shards],
            "totals": {
                "observations": self.observations,
                "samples": self.samples,
                "positive": self.positive,
                "negative": self.negative,
                "splits": self.split_counts(),
                "conditions": self.condition_counts(),
            },
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: str | os.PathLike[str] = MANIFEST_NAME) -> DatasetManifest:
        """Inverse of :meth:`to_dict`; raises :class:`DatasetError` naming ``path``."""
        if d.get("format") != _FORMAT:
            raise DatasetError(path, "format", f"expected {_FORMAT!r} (got {d.get('format')!r})")
        if d.get("schema_version") != SCHEMA_VERSION:
            raise DatasetError(
                path,
                "schema_version",
                f"this code reads schema {SCHEMA_VERSION} "
                f"(got {d.get('schema_version')!r}); collect the data again",
            )
        try:
            return cls(
                dict(d["config"]),
                int(d["seed"]),
                tuple(ShardInfo.from_dict(s) for s in d["shards"]),
                int(d["schema_version"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(path, "", f"malformed manifest ({exc!r})") from exc


def _write_atomic(path: Path, write: Any) -> None:
    """Call ``write(file)`` on a temporary file next to ``path``, flush it to disk, rename it into place."""
    write_atomic(path, write, fsync=True)


def _write_manifest(directory: Path, manifest: DatasetManifest) -> None:
    text = (json.dumps(manifest.to_dict(), indent=2) + "\n").encode()
    _write_atomic(directory / MANIFEST_NAME, lambda f: f.write(text))


@contextlib.contextmanager
def _manifest_lock(directory: Path) -> Iterator[None]:
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / _LOCK_NAME, "a+b") as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock.fileno(), fcntl.LOCK_UN)


def read_manifest(directory: str | os.PathLike[str]) -> DatasetManifest:
    """The manifest of the data set in ``directory``."""
    path = Path(directory) / MANIFEST_NAME
    if not path.is_file():
        raise DatasetError(path, "", "no manifest; is this a data set directory (graspe collect)?")
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(path, "", f"not valid JSON ({exc})") from exc
    return DatasetManifest.from_dict(d, path)


def _differing_settings(held: Mapping[str, Any], asked: Mapping[str, Any], prefix: str = "") -> list[str]:
    """The dotted names of the settings where two configs differ, each with both values (``missing``
    where one lacks it)."""
    out = []
    for key in sorted(set(held) | set(asked), key=str):
        a, b = held.get(key, "missing"), asked.get(key, "missing")
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out.extend(_differing_settings(a, b, f"{prefix}{key}."))
        elif a != b:
            out.append(f"{prefix}{key} ({a}, asked {b})")
    return out


def init_dataset(directory: str | os.PathLike[str], config: Mapping[str, Any], seed: int) -> DatasetManifest:
    """Create a data set directory with an empty manifest, or reopen one made with the same settings.

    Raises:
        DatasetError: If the directory holds a manifest with another config or seed.
    """
    directory = Path(directory)
    config = json.loads(json.dumps(dict(config)))  # normalise through JSON (tuples -> lists)
    with _manifest_lock(directory):
        if (directory / MANIFEST_NAME).exists():
            manifest = read_manifest(directory)
            if dict(manifest.config) != config or manifest.seed != int(seed):
                differ = _differing_settings(dict(manifest.config), config)
                if manifest.seed != int(seed):
                    differ.append(f"seed ({manifest.seed}, asked {int(seed)})")
                raise DatasetError(
                    directory / MANIFEST_NAME,
                    "config",
                    "the data set was made with another config or seed (" + "; ".join(differ)
                    + "); resume with the same settings or use a new directory",
                )
            return manifest
        manifest = DatasetManifest(config, int(seed))
        _write_manifest(directory, manifest)
        return manifest


def update_manifest(directory: str | os.PathLike[str], shard_info: ShardInfo) -> DatasetManifest:
    """Record ``shard_info`` as complete (replacing an entry of the same name), atomically.

    Concurrent writers are serialised by a lock file next to the manifest.
    """
    directory = Path(directory)
    with _manifest_lock(directory):
        manifest = read_manifest(directory)
        shards = {s.name: s for s in manifest.shards}
        shards[shard_info.name] = shard_info
        ordered = tuple(shards[n] for n in sorted(shards, key=_shard_index))
        manifest = dataclasses.replace(manifest, shards=ordered)
        _write_manifest(directory, manifest)
        return manifest


def list_complete_shards(directory: str | os.PathLike[str]) -> list[str]:
    """Names of the shards that the manifest lists and whose files exist, in index order.

    A shard written but not yet recorded (a crash between the two) is not complete: a resumed
    collection writes it again.
    """
    directory = Path(directory)
    if not (directory / MANIFEST_NAME).exists():
        return []
    return [s.name for s in read_manifest(directory).shards if (directory / s.name).is_file()]


# -- writing --------------------------------------------------------------------------------------
def write_shard(
    path: str | os.PathLike[str],
    *,
    image: np.ndarray,
    has_image: np.ndarray,
    ranges: np.ndarray,
    has_lidar: np.ndarray,
    velocity_history: np.ndarray,
    candidates: np.ndarray,
    labels: np.ndarray,
    condition: np.ndarray,
    world_seed: np.ndarray,
    split: np.ndarray,
    meta: ShardMeta,
    lidar_tags: np.ndarray | None = None,
    image_tags: np.ndarray | None = None,
    odometry: np.ndarray | None = None,
) -> ShardInfo:
    """Validate the arrays of one shard and write them atomically to ``path``.

    Arrays are cast to the documented dtypes where the cast is safe; rows without an image get
    zeros (and image tag -1) and rows without a scan get NaN (and tag -1). ``lidar_tags`` and
    ``image_tags`` are optional; with either, ``meta.extra`` must name the classes
    (:class:`LidarTagNames`); so is ``odometry`` (``(M, 4)``: stamp, x, y, yaw).
    Does not touch the manifest (see
    :func:`update_manifest`, or use :class:`ShardWriter`, which does both).

    Returns:
        The shard's counts for the manifest.
    """
    path = Path(path)
    given: dict[str, np.ndarray] = dict(
        image=image,
        has_image=has_image,
        ranges=ranges,
        has_lidar=has_lidar,
        velocity_history=velocity_history,
        candidates=candidates,
        labels=labels,
        condition=condition,
        world_seed=world_seed,
        split=split,
    )
    for name, tags in (("lidar_tags", lidar_tags), ("image_tags", image_tags)):
        if tags is not None:
            given[name] = tags
    if odometry is not None:
        given[ODOMETRY_NAME] = odometry
    arrays = _validate(
        given,
        meta,
        path,
        strict_dtypes=False,
    )
    arrays["image"] = np.where(arrays["has_image"][:, None, None, None], arrays["image"], np.uint8(0))
    arrays["ranges"] = np.where(arrays["has_lidar"][:, None, None], arrays["ranges"], np.float32(np.nan))
    if "lidar_tags" in arrays:
        arrays["lidar_tags"] = np.where(arrays["has_lidar"][:, None, None], arrays["lidar_tags"], np.int8(-1))
    if "image_tags" in arrays:
        arrays["image_tags"] = np.where(arrays["has_image"][:, None, None], arrays["image_tags"], np.int8(-1))
    meta_json = np.array(json.dumps(meta.to_dict()))
    payload: dict[str, Any] = {**arrays, "meta": meta_json}
    _write_atomic(path, lambda f: np.savez_compressed(f, **payload))
    return ShardInfo.from_arrays(path.name, arrays["labels"], arrays["split"], arrays["condition"])


@dataclass(frozen=True)
class ObservationRecord:
    """One row of a shard before it is written.

    Attributes:
        image: ``(H, W, 3)`` uint8 RGB, or ``None`` when the frame did not arrive.
        ranges: ``(R, C)`` ranges [m] with NaN for no return, or ``None`` when the scan did not arrive.
        velocity_history: ``(50, 2)`` past (v, w), oldest first.
        candidates: ``(K, 2)`` candidate (v, w).
        labels: ``(K, T)`` labels E_t in {0, 1}.
        condition: Condition name or code (:data:`CONDITIONS`).
        world_seed: Seed of the world.
        split: Split name or code (:data:`SPLITS`); see :func:`split_for_world_seed`.
        lidar_tags: ``(R, C)`` int8 ground-truth class of each return (-1: none), or ``None``.
        image_tags: ``(H, W)`` int8 ground-truth class of each pixel (-1: sky), or ``None``.
        odometry: ``(4,)`` the observation's stamp [s] and odometry pose (x, y, yaw), or ``None``.
    """

    image: np.ndarray | None
    ranges: np.ndarray | None
    velocity_history: np.ndarray
    candidates: np.ndarray
    labels: np.ndarray
    condition: int | str
    world_seed: int
    split: int | str
    lidar_tags: np.ndarray | None = None
    image_tags: np.ndarray | None = None
    odometry: np.ndarray | None = None


def record_from_observation(
    observation: Observation,
    candidates: np.ndarray,
    labels: np.ndarray,
    *,
    condition: int | str,
    world_seed: int,
    split: int | str,
    lidar_tags: np.ndarray | None = None,
    image_tags: np.ndarray | None = None,
) -> ObservationRecord:
    """The shard row of an :class:`~graspe.interfaces.Observation` and its labelled candidates
    (``lidar_tags``, ``image_tags``: the ground-truth classes of the scan's returns and of the image's
    pixels, where a simulator knows them). The row carries the observation's stamp and odometry pose."""
    if lidar_tags is not None and observation.lidar is None:
        raise ValueError("record_from_observation: lidar_tags given for an observation without a scan")
    if image_tags is not None and observation.camera is None:
        raise ValueError("record_from_observation: image_tags given for an observation without an image")
    return ObservationRecord(
        image=None if observation.camera is None else observation.camera.image,
        ranges=None if observation.lidar is None else observation.lidar.ranges_m,
        velocity_history=observation.velocity_history,
        candidates=np.asarray(candidates, np.float32),
        labels=np.asarray(labels, np.float32),
        condition=condition,
        world_seed=int(world_seed),
        split=split,
        lidar_tags=None if lidar_tags is None else np.asarray(lidar_tags),
        image_tags=None if image_tags is None else np.asarray(image_tags),
        odometry=np.array([observation.stamp_s, observation.odometry.pose.x, observation.odometry.pose.y,
                           observation.odometry.pose.yaw], np.float64),
    )


class ShardWriter:
    """Buffers :class:`ObservationRecord` rows and writes them as shards of ``shard_size`` rows.

    Each flush writes ``shard-NNNNN.npz`` atomically, then records it in the manifest, which
    :func:`init_dataset` must have created. A shard gets ``lidar_tags`` (``image_tags``) when its rows
    carry them (every row with a scan (an image), or none), and ``odometry`` when every row has it.
    Used as a context manager it flushes the last partial shard on a normal exit and drops it on an
    exception (a resumed run writes it again).

    Args:
        directory: The data set directory.
        meta: Sensor geometry and horizon of every row.
        shard_size: Rows per shard, M.
        start_index: Index of the first shard to write; by default one past the last complete one.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        meta: ShardMeta,
        shard_size: int = 256,
        start_index: int | None = None,
    ) -> None:
        self.directory = Path(directory)
        read_manifest(self.directory)
        if shard_size < 1:
            raise ValueError(f"ShardWriter: expected shard_size >= 1 (got {shard_size})")
        self.meta = meta
        self.shard_size = int(shard_size)
        if start_index is None:
            done = list_complete_shards(self.directory)
            start_index = _shard_index(done[-1]) + 1 if done else 0
        self.next_index = int(start_index)
        self._rows: list[ObservationRecord] = []
        self.written: list[ShardInfo] = []

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.flush()

    @property
    def pending(self) -> int:
        """Rows buffered and not yet written."""
        return len(self._rows)

    def add(self, record: ObservationRecord) -> ShardInfo | None:
        """Buffer one row; write a shard when ``shard_size`` rows are buffered (its info is returned)."""
        self._rows.append(record)
        return self.flush() if len(self._rows) >= self.shard_size else None

    def flush(self) -> ShardInfo | None:
        """Write the buffered rows as one shard and record it; ``None`` when nothing was buffered."""
        if not self._rows:
            return None
        rows, self._rows = self._rows, []
        h, w, _ = self.meta.image_shape
        r, c = self.meta.scan_shape
        name = shard_name(self.next_index)
        image = np.zeros((len(rows), h, w, 3), np.uint8)
        ranges = np.full((len(rows), r, c), np.nan, np.float32)
        tags: dict[str, np.ndarray | None] = {}
        for what, sensor, shape in (("lidar_tags", "ranges", (r, c)), ("image_tags", "image", (h, w))):
            data = "a scan" if sensor == "ranges" else "an image"
            tagged = [getattr(row, what) is not None for row in rows if getattr(row, sensor) is not None]
            if any(tagged) and not all(tagged):
                raise DatasetError(self.directory / name, what,
                                   f"{tagged.count(False)} of {len(tagged)} rows with {data} have no tags")
            tags[what] = np.full((len(rows), *shape), -1, np.int8) if tagged and all(tagged) else None
        for i, row in enumerate(rows):
            fields: list[tuple[str, np.ndarray | None, np.ndarray]] = [
                ("image", row.image, image),
                ("ranges", row.ranges, ranges),
            ]
            for what, dst in tags.items():
                if dst is not None:
                    fields.append((what, getattr(row, what), dst))
            for what, src, dst in fields:
                if src is None:
                    continue
                if np.shape(src) != dst.shape[1:]:
                    raise DatasetError(
                        self.directory / name,
                        what,
                        f"row {i}: expected shape {dst.shape[1:]} from meta (got {np.shape(src)})",
                    )
                dst[i] = src
        try:
            info = write_shard(
                self.directory / name,
                image=image,
                has_image=np.array([row.image is not None for row in rows]),
                ranges=ranges,
                has_lidar=np.array([row.ranges is not None for row in rows]),
                velocity_history=np.stack([np.asarray(row.velocity_history, np.float32) for row in rows]),
                candidates=np.stack([np.asarray(row.candidates, np.float32) for row in rows]),
                labels=np.stack([np.asarray(row.labels, np.float32) for row in rows]),
                condition=np.array([_code(row.condition, CONDITIONS, "condition") for row in rows], np.int8),
                world_seed=np.array([row.world_seed for row in rows], np.int64),
                split=np.array([_code(row.split, SPLITS, "split") for row in rows], np.int8),
                meta=self.meta,
                odometry=(np.stack([np.asarray(row.odometry, np.float64) for row in rows])
                          if all(row.odometry is not None for row in rows) else None),
                **tags,
            )
        except ValueError as exc:
            if isinstance(exc, DatasetError):
                raise
            raise DatasetError(self.directory / name, "rows", str(exc)) from exc
        update_manifest(self.directory, info)
        self.written.append(info)
        self.next_index += 1
        return info


# -- reading --------------------------------------------------------------------------------------
def _split_codes(splits: Sequence[str | int] | str | None) -> list[int] | None:
    if splits is None:
        return None
    if isinstance(splits, str | int):
        splits = [splits]
    return [_code(s, SPLITS, "split") for s in splits]


def read_shard(path: str | os.PathLike[str], splits: Sequence[str | int] | str | None = None) -> ShardData:
    """Read and validate one shard; keep only rows of ``splits`` (names or codes; all by default)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(path, "", "shard file missing")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (OSError, ValueError) as exc:
        raise DatasetError(path, "", f"not a readable .npz file ({exc})") from exc
    if "meta" not in arrays:
        raise DatasetError(path, "meta", "array missing")
    meta_arr = arrays.pop("meta")
    if meta_arr.ndim != 0 or meta_arr.dtype.kind != "U":
        raise DatasetError(path, "meta", f"expected a 0-d str array (got {meta_arr.dtype} {meta_arr.shape})")
    try:
        meta_dict = json.loads(str(meta_arr))
    except json.JSONDecodeError as exc:
        raise DatasetError(path, "meta", f"not valid JSON ({exc})") from exc
    if meta_dict.get("schema_version") != SCHEMA_VERSION:
        raise DatasetError(
            path,
            "meta",
            f"schema_version {meta_dict.get('schema_version')!r}; this code reads {SCHEMA_VERSION}",
        )
    try:
        meta = ShardMeta.from_dict(meta_dict)
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(path, "meta", f"malformed ({exc!r})") from exc
    valid = _validate(arrays, meta, path, strict_dtypes=True)
    data = ShardData(**valid, meta=meta, sources=(path.name,))
    codes = _split_codes(splits)
    return data if codes is None else data.select(np.isin(data.split, codes))


def iter_shards(
    directory: str | os.PathLike[str], splits: Sequence[str | int] | str | None = None
) -> Iterator[ShardData]:
    """The complete shards of a data set one at a time (rows of ``splits`` only), in index order.

    Shards whose rows all fall outside ``splits`` are skipped.
    """
    directory = Path(directory)
    manifest = read_manifest(directory)
    codes = _split_codes(splits)
    first: ShardMeta | None = None
    for info in manifest.shards:
        if codes is not None and info.splits and not any(SPLITS[c] in info.splits for c in codes):
            continue
        data = read_shard(directory / info.name, splits)
        expected = (
            info.observations
            if codes is None
            else sum(int(info.splits.get(SPLITS[c], {}).get("observations", 0)) for c in codes)
        )
        if info.splits and len(data) != expected:
            raise DatasetError(
                directory / info.name,
                "",
                f"holds {len(data)} rows of splits {splits!r}; the manifest says {expected}",
            )
        if first is None:
            first = data.meta
        elif data.meta.geometry_key() != first.geometry_key():
            raise DatasetError(
                directory / info.name,
                "meta",
                "sensor geometry or horizon differs from the "
                "first shard's; one data set holds one robot's geometry",
            )
        if len(data):
            yield data


def load_dataset(
    directory: str | os.PathLike[str], splits: Sequence[str | int] | str | None = ("train", "val", "test")
) -> ShardData:
    """All rows of ``splits`` from the complete shards of a data set, concatenated.

    Raises:
        DatasetError: If a file is missing or malformed, shards disagree on geometry or K, or no row
            belongs to ``splits``.
    """
    parts = list(iter_shards(directory, splits))
    if not parts:
        raise DatasetError(Path(directory) / MANIFEST_NAME, "split", f"no observations in splits {splits!r}")
    return ShardData.concatenate(parts)


def observation_from_record(data: ShardData, row: int, stamp_s: float | None = None) -> Observation:
    """Rebuild the :class:`~graspe.interfaces.Observation` of row ``row``.

    The camera frame and the scan carry the shard's geometry; a row without an image or scan
    gets ``None`` for it (as online, when a modality did not arrive). The odometry's twist is the
    latest entry of the velocity history; its pose and the stamp are the row's ``odometry`` where the
    shard has it, else the origin and 0 (``stamp_s``, when given, replaces the stamp either way).
    """
    meta = data.meta
    vh = data.velocity_history[row]
    odo = None if data.odometry is None else data.odometry[row]
    if stamp_s is None:
        stamp_s = 0.0 if odo is None else float(odo[0])
    pose = Pose() if odo is None else Pose(x=float(odo[1]), y=float(odo[2]), yaw=float(odo[3]))
    camera = (
        CameraFrame(stamp_s, data.image[row], meta.camera_intrinsics, meta.camera_mount)
        if data.has_image[row]
        else None
    )
    lidar = (
        LidarScan(
            stamp_s,
            data.ranges[row],
            np.asarray(meta.lidar_elevation_rad),
            np.asarray(meta.lidar_azimuth_rad),
            meta.lidar_mount,
        )
        if data.has_lidar[row]
        else None
    )
    odom = Odometry(stamp_s, pose, Twist(v_x=float(vh[-1, 0]), w_z=float(vh[-1, 1])))
    return Observation(stamp_s, odom, camera, lidar, vh)
