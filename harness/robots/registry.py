"""Robot registry: the Spot-like model and quadrupeds from example-robot-data.

``get_robot(name)`` returns a :class:`RobotSpec` whose URDF exists on disk (generated or patched into
the harness cache on first use) and whose derived figures (standing height, foot radius) were read from
that URDF through pinocchio. Specs are built once per process and per name.

Entries:

- ``spot``: generated from :class:`~harness.robots.spot_model.SpotParams` (primitives, 32.5 kg,
  camera and VLP-16 mounts).
- ``go2``, ``a1``: Unitree quadrupeds; ``anymal_c``: ANYbotics ANYmal C
  (``anymal_c_simple_description``). Standing angles come from each package's SRDF ``standing`` state.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from harness.errors import UnknownRobotError, UrdfLoadError
from harness.robots.kinematics import LegKinematics
from harness.robots.spot_model import SpotParams, spot_joint_names, write_spot_urdf
from harness.robots.urdf import (
    example_robot_data_dir,
    parse_srdf_group_state,
    patch_urdf,
    write_cached_text,
)

__all__ = ["RobotSpec", "get_robot", "robot_names"]


@dataclass(frozen=True)
class RobotSpec:
    """Everything the harness needs to load, stand and walk one quadruped.

    Attributes:
        name: Registry name.
        urdf_path: URDF file that both PyBullet and pinocchio load (mesh paths absolute).
        base_link: Name of the URDF root link (the floating base).
        foot_frames: Foot link names, FL, FR, HL, HR (their frames: see ``notes``).
        leg_joints: The 12 leg joints, FL, FR, HL, HR x (abduction, hip flexion, knee).
        stand_q: Standing joint angles (12,) [rad], order of ``leg_joints``.
        standing_height_m: Height of the base link origin above flat ground when standing level at
            ``stand_q``: ``-min z`` of the feet's collision geometry in the base frame (pinocchio FK).
        foot_radius_m: Height of the foot frames above the ground at the standing pose (the sphere
            radius for feet whose frame is the sphere's centre).
        gait: Suggested settings, keys as :class:`harness.robots.gait.GaitParams` fields
            (``period_s``, ``swing_height_m``, ``position_gain``, ...) plus ``max_forward_speed_mps``.
        camera_link: Camera mount link (+x optical axis), or None.
        lidar_link: LiDAR mount link (z up, at the optical centre), or None.
        package_dirs: Directories for ``package://`` URIs (empty: the URDF has absolute paths).
        source: Where the model comes from.
        notes: Collision geometry, frames and caveats.
    """

    name: str
    urdf_path: Path
    base_link: str
    foot_frames: tuple[str, str, str, str]
    leg_joints: tuple[str, ...]
    stand_q: tuple[float, ...]
    standing_height_m: float
    foot_radius_m: float
    gait: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}), compare=False)
    camera_link: str | None = None
    lidar_link: str | None = None
    package_dirs: tuple[Path, ...] = ()
    source: str = ""
    notes: str = ""

    def __post_init__(self) -> None:
        if len(self.leg_joints) != 12 or len(self.stand_q) != 12 or len(self.foot_frames) != 4:
            raise ValueError(
                f"RobotSpec {self.name!r}: expected 12 leg joints, 12 standing angles and 4 feet "
                f"(got {len(self.leg_joints)}, {len(self.stand_q)}, {len(self.foot_frames)})"
            )
        if not isinstance(self.gait, MappingProxyType):
            object.__setattr__(self, "gait", MappingProxyType(dict(self.gait)))


def _finish(
    name: str,
    urdf_path: Path,
    base_link: str,
    foot_frames: tuple[str, str, str, str],
    leg_joints: tuple[str, ...],
    stand_q: tuple[float, ...],
    gait: Mapping[str, float],
    source: str,
    notes: str,
    camera_link: str | None = None,
    lidar_link: str | None = None,
) -> RobotSpec:
    """Fill the URDF-derived figures through pinocchio and freeze the spec."""
    kin = LegKinematics(urdf_path, leg_joints, foot_frames, stand_q)
    root = kin.model.frames[1].name if len(kin.model.frames) > 1 else ""
    if root != base_link:
        raise UrdfLoadError(str(urdf_path), f"root link is {root!r}, expected {base_link!r}")
    return RobotSpec(
        name=name,
        urdf_path=urdf_path,
        base_link=base_link,
        foot_frames=foot_frames,
        leg_joints=leg_joints,
        stand_q=tuple(float(v) for v in stand_q),
        standing_height_m=kin.standing_height_m,
        foot_radius_m=kin.foot_radius_m,
        gait=gait,
        camera_link=camera_link,
        lidar_link=lidar_link,
        source=source,
        notes=notes,
    )


def _spot() -> RobotSpec:
    params = SpotParams()
    return _finish(
        name="spot",
        urdf_path=write_spot_urdf(params),
        base_link="body",
        foot_frames=("fl_foot", "fr_foot", "hl_foot", "hr_foot"),
        leg_joints=spot_joint_names(),
        stand_q=params.stand_q,
        # CHAMP uses a 0.06 m swing; 0.08 m clears grass tussocks better. Published top speed 1.6 m/s.
        # Checked with harness.robots.gait.TrotController: the fixed profile of `graspe bench
        # locomotion` (up to 1.5 m/s, +-0.8 rad/s) and random commands within Spot's limits (600 s)
        # without a fall (figures in harness/robots/README.md).
        gait={"period_s": 0.4, "duty": 0.55, "swing_height_m": 0.08, "max_forward_speed_mps": 1.6},
        camera_link="camera_link",
        lidar_link="lidar_link",
        source="generated from harness.robots.spot_model.SpotParams (see harness/robots/README.md)",
        notes=(
            "primitive collisions: body box, hip/upper/lower leg cylinders, foot spheres r 0.036 m; "
            "foot frames at the sphere centres; camera and lidar mounts are visual only"
        ),
    )


@dataclass(frozen=True)
class _ErdEntry:
    """One example-robot-data robot."""

    name: str
    package: str
    urdf: str
    srdf: str
    base_link: str
    prefixes: tuple[str, str, str, str]
    joint_pattern: tuple[str, str, str]
    foot_pattern: str
    gait: Mapping[str, float]
    source: str
    notes: str


def _erd(entry: _ErdEntry) -> RobotSpec:
    robots = example_robot_data_dir()
    package_root = robots / entry.package
    share = robots.parent.parent  # .../share, which holds the "example-robot-data" package
    original = package_root / entry.urdf
    patched = patch_urdf(original, (share, robots.parent, robots))
    urdf_path = write_cached_text(patched, entry.name, ".urdf")
    leg_joints = tuple(pattern.format(p) for p in entry.prefixes for pattern in entry.joint_pattern)
    standing = parse_srdf_group_state(package_root / entry.srdf, "standing")
    missing = [j for j in leg_joints if j not in standing]
    if missing:
        raise UrdfLoadError(str(package_root / entry.srdf), f"standing state lacks joints {missing}")
    feet = tuple(entry.foot_pattern.format(p) for p in entry.prefixes)
    return _finish(
        name=entry.name,
        urdf_path=urdf_path,
        base_link=entry.base_link,
        foot_frames=(feet[0], feet[1], feet[2], feet[3]),
        leg_joints=leg_joints,
        stand_q=tuple(standing[j] for j in leg_joints),
        gait=entry.gait,
        source=f"{entry.source}; example-robot-data {original}",
        notes=entry.notes,
    )


_UNITREE_JOINTS = ("{}_hip_joint", "{}_thigh_joint", "{}_calf_joint")
_ERD_ENTRIES: dict[str, _ErdEntry] = {
    "go2": _ErdEntry(
        name="go2",
        package="go2_description",
        urdf="urdf/go2.urdf",
        srdf="srdf/go2.srdf",
        base_link="base",
        prefixes=("FL", "FR", "RL", "RR"),
        joint_pattern=_UNITREE_JOINTS,
        foot_pattern="{}_foot",
        gait={"max_forward_speed_mps": 0.5},
        source="Unitree Go2 (unitree_ros, MPL-2.0)",
        notes=(
            "convex STL collision meshes (PyBullet: convex hulls); foot frames at the foot centres, "
            "about 0.023 m above the lowest mesh point; 15.0 kg of links plus 12 x 0.089 kg rotors"
        ),
    ),
    "a1": _ErdEntry(
        name="a1",
        package="a1_description",
        urdf="urdf/a1.urdf",
        srdf="srdf/a1.srdf",
        base_link="base",
        prefixes=("FL", "FR", "RL", "RR"),
        joint_pattern=_UNITREE_JOINTS,
        foot_pattern="{}_foot",
        gait={"max_forward_speed_mps": 0.4},
        source="Unitree A1 (unitree_ros)",
        notes="primitive collisions (boxes, cylinders, foot spheres r 0.02 m at the foot frames)",
    ),
    "anymal_c": _ErdEntry(
        name="anymal_c",
        package="anymal_c_simple_description",
        urdf="urdf/anymal.urdf",
        srdf="srdf/anymal.srdf",
        base_link="base",
        prefixes=("LF", "RF", "LH", "RH"),
        joint_pattern=("{}_HAA", "{}_HFE", "{}_KFE"),
        foot_pattern="{}_FOOT",
        gait={"max_forward_speed_mps": 0.8},
        source="ANYbotics ANYmal C simple description (BSD-3-Clause)",
        notes=(
            "primitive collisions; foot frames 0.0225 m below the foot sphere centres (r 0.03 m), "
            "so only 0.0075 m above the ground; HFE/KFE limits are +-3 pi (effectively none); "
            "hind knees bend the other way (KFE > 0)"
        ),
    ),
}

_BUILDERS: dict[str, Callable[[], RobotSpec]] = {
    "spot": _spot,
    **{name: functools.partial(_erd, entry) for name, entry in _ERD_ENTRIES.items()},
}


def robot_names() -> tuple[str, ...]:
    """Names of the robots in the registry, ``spot`` first."""
    return tuple(_BUILDERS)


@functools.cache
def _cached(name: str) -> RobotSpec:
    return _BUILDERS[name]()


def get_robot(name: str) -> RobotSpec:
    """The spec of a registry robot, its URDF written to the cache on first use.

    Args:
        name: One of :func:`robot_names`.

    Returns:
        The robot's spec (the same object on every call within a process).

    Raises:
        UnknownRobotError: if ``name`` is not in the registry (the message lists the known names).
        UrdfLoadError: if the robot's files are missing or unreadable.
        RobotDataNotFoundError: if an example-robot-data robot is asked for and the package is absent.
    """
    if name not in _BUILDERS:
        raise UnknownRobotError(name, robot_names())
    spec = _cached(name)
    if not spec.urdf_path.is_file():  # the cache directory was cleaned since: write the file again
        _cached.cache_clear()
        spec = _cached(name)
    return spec
