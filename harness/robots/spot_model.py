"""The Spot-like quadruped: one frozen parameter set and the URDF generated from it.

Geometry follows the public Spot models (spot_ros2 description, MuJoCo Menagerie); the total mass
and the joint ranges are Boston Dynamics' published figures; collision shapes are primitives whose
inertias are computed here. See ``harness/robots/README.md`` for where every number comes from.

Frames (all links of the generated URDF):

- ``body``: base link, x forward, y left, z up; the origin is the centre of the body box and of the
  body's mass, at the height of the hip joints.
- ``{leg}_hip``, ``{leg}_uleg``, ``{leg}_lleg`` for ``leg`` in ``fl, fr, hl, hr``, moved by the joints
  ``{leg}_hx`` (abduction, about x), ``{leg}_hy`` (hip flexion, about y) and ``{leg}_kn`` (knee,
  about y). The knee angle is negative: the knee bends backwards, as on Spot.
- ``{leg}_foot``: fixed to the lower leg at the centre of the foot sphere; it carries the sphere.
- ``camera_link``: fixed at the front face; its +x axis is the optical axis, pitched down by
  ``camera_pitch_down_rad``.
- ``lidar_link``: fixed above the rear half of the body at the VLP-16's optical centre, z up.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from harness.errors import RobotParamError
from harness.robots.urdf import write_cached_text

__all__ = ["LEG_NAMES", "SpotParams", "build_spot_urdf", "spot_joint_names", "write_spot_urdf"]

LEG_NAMES: tuple[str, str, str, str] = ("fl", "fr", "hl", "hr")
"""Leg order used everywhere: front left, front right, hind left, hind right."""

_JOINT_SUFFIXES = ("hx", "hy", "kn")


@dataclass(frozen=True)
class SpotParams:
    """Every number of the Spot-like model (units in the field names).

    Attributes:
        total_mass_kg: Total mass, Spot's published 32.5 kg.
        ref_body_mass_kg: Body mass in the public models (32.9 kg); only its share of the reference
            total is used, to split ``total_mass_kg`` between body and legs.
        ref_hip_mass_kg: Hip link mass in the public models (1.68 kg), used as a share.
        ref_upper_leg_mass_kg: Upper leg mass in the public models (2.34 kg), used as a share.
        ref_lower_leg_mass_kg: Lower leg mass in the public models (0.35 kg), used as a share.
        body_length_m: Length of the body collision box (x). Shorter than the published 1.1 m
            overall length, which includes the legs and the knees that stick out behind the hips.
        body_width_m: Width of the body collision box (y); the legs are outside it.
        body_height_m: Height of the body collision box (z), centred on the hip joints.
        hip_x_m: x of the front hips (hind: minus this), public models.
        hip_y_m: y of the left hips (right: minus this), public models.
        upper_leg_y_m: y offset of the hip-flexion joint from the abduction joint, outwards.
        knee_x_m: x of the knee joint in the upper-leg frame (at zero angles).
        knee_z_m: z of the knee joint in the upper-leg frame (negative: below).
        foot_z_m: z of the foot sphere centre in the lower-leg frame (negative: below the knee).
        foot_radius_m: Radius of the foot collision sphere.
        hip_radius_m: Radius of the hip link's collision cylinder (axis y).
        upper_leg_radius_m: Radius of the upper leg's collision cylinder.
        lower_leg_radius_m: Radius of the lower leg's collision cylinder.
        hx_lower_rad: Lower limit of the abduction joints (published -45 deg).
        hx_upper_rad: Upper limit of the abduction joints (published +45 deg).
        hy_lower_rad: Lower limit of the hip-flexion joints (public models).
        hy_upper_rad: Upper limit of the hip-flexion joints (public models).
        kn_lower_rad: Lower knee limit (published: knee 160 deg, i.e. -160 deg).
        kn_upper_rad: Upper knee limit (published: knee 14 deg, i.e. -14 deg).
        hip_effort_nm: Torque limit of hx and hy (SDK: gear ratio 51 x 0.88 N m motor = 44.9 N m).
        knee_effort_nm: Torque limit of the knee (SDK knee table peak, about 113 N m; the real limit
            varies with the knee angle and is not modelled).
        joint_velocity_radps: Joint speed limit, all joints (estimate; no published figure).
        stand_hx_rad: Standing abduction angle.
        stand_hy_rad: Standing hip-flexion angle (public models' pose).
        stand_kn_rad: Standing knee angle (public models' pose).
        camera_x_from_front_m: x of the camera from the front face of the body box (+: ahead).
        camera_z_m: Height of the camera above the body origin.
        camera_pitch_down_rad: Downward pitch of the camera's optical axis.
        lidar_x_m: x of the VLP-16 in the body frame (rear half: negative).
        lidar_above_top_m: Height of the VLP-16's optical centre above the top of the body box.
        lidar_radius_m: Radius of the VLP-16 housing (103 mm diameter), visual only.
        lidar_housing_height_m: Height of the VLP-16 housing (72 mm), visual only.
    """

    total_mass_kg: float = 32.5
    ref_body_mass_kg: float = 32.9
    ref_hip_mass_kg: float = 1.68
    ref_upper_leg_mass_kg: float = 2.34
    ref_lower_leg_mass_kg: float = 0.35
    body_length_m: float = 0.96
    body_width_m: float = 0.24
    body_height_m: float = 0.16
    hip_x_m: float = 0.29785
    hip_y_m: float = 0.055
    upper_leg_y_m: float = 0.1108
    knee_x_m: float = 0.025
    knee_z_m: float = -0.3205
    foot_z_m: float = -0.3365
    foot_radius_m: float = 0.036
    hip_radius_m: float = 0.045
    upper_leg_radius_m: float = 0.04
    lower_leg_radius_m: float = 0.02
    hx_lower_rad: float = -math.radians(45.0)
    hx_upper_rad: float = math.radians(45.0)
    hy_lower_rad: float = -0.898845
    hy_upper_rad: float = 2.295108
    kn_lower_rad: float = -math.radians(160.0)
    kn_upper_rad: float = -math.radians(14.0)
    hip_effort_nm: float = 45.0
    knee_effort_nm: float = 113.0
    joint_velocity_radps: float = 15.0
    stand_hx_rad: float = 0.0
    stand_hy_rad: float = 1.04
    stand_kn_rad: float = -1.8
    camera_x_from_front_m: float = 0.0
    camera_z_m: float = 0.05
    camera_pitch_down_rad: float = 0.1
    lidar_x_m: float = -0.2
    lidar_above_top_m: float = 0.10
    lidar_radius_m: float = 0.0517
    lidar_housing_height_m: float = 0.0717

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise RobotParamError("SpotParams", f.name, value, "a finite number")
        positive = (
            "total_mass_kg", "ref_body_mass_kg", "ref_hip_mass_kg", "ref_upper_leg_mass_kg",
            "ref_lower_leg_mass_kg", "body_length_m", "body_width_m", "body_height_m", "hip_x_m",
            "hip_y_m", "upper_leg_y_m", "foot_radius_m", "hip_radius_m", "upper_leg_radius_m",
            "lower_leg_radius_m", "hip_effort_nm", "knee_effort_nm", "joint_velocity_radps",
            "lidar_above_top_m", "lidar_radius_m", "lidar_housing_height_m",
        )  # fmt: skip
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise RobotParamError("SpotParams", name, getattr(self, name), "> 0")
        if self.knee_z_m >= 0.0:
            raise RobotParamError("SpotParams", "knee_z_m", self.knee_z_m, "< 0 (knee below the hip)")
        if self.foot_z_m >= 0.0:
            raise RobotParamError("SpotParams", "foot_z_m", self.foot_z_m, "< 0 (foot below the knee)")
        if self.hip_x_m <= 0.0 or self.hip_x_m >= self.body_length_m / 2.0:
            raise RobotParamError("SpotParams", "hip_x_m", self.hip_x_m, "in (0, body_length_m / 2)")
        if abs(self.camera_pitch_down_rad) >= math.pi / 2.0:
            raise RobotParamError(
                "SpotParams", "camera_pitch_down_rad", self.camera_pitch_down_rad, "in (-pi/2, pi/2)"
            )
        if abs(self.lidar_x_m) >= self.body_length_m / 2.0:
            raise RobotParamError("SpotParams", "lidar_x_m", self.lidar_x_m, "within the body length")
        if self.lidar_above_top_m < self.lidar_housing_height_m / 2.0:
            raise RobotParamError(
                "SpotParams", "lidar_above_top_m", self.lidar_above_top_m,
                f">= lidar_housing_height_m / 2 = {self.lidar_housing_height_m / 2.0}",
            )  # fmt: skip
        for joint in _JOINT_SUFFIXES:
            lower = getattr(self, f"{joint}_lower_rad")
            upper = getattr(self, f"{joint}_upper_rad")
            stand = getattr(self, f"stand_{joint}_rad")
            if lower >= upper:
                raise RobotParamError(
                    "SpotParams", f"{joint}_lower_rad", lower, f"< {joint}_upper_rad = {upper}"
                )
            if not lower <= stand <= upper:
                raise RobotParamError("SpotParams", f"stand_{joint}_rad", stand, f"in [{lower}, {upper}]")
        if self.kn_upper_rad > 0.0:
            raise RobotParamError(
                "SpotParams", "kn_upper_rad", self.kn_upper_rad, "<= 0 (knee bends backwards)"
            )

    # -- derived figures ---------------------------------------------------------------------------
    @property
    def mass_scale(self) -> float:
        """Factor from the public models' masses (50.38 kg in all) to ``total_mass_kg``."""
        ref_leg = self.ref_hip_mass_kg + self.ref_upper_leg_mass_kg + self.ref_lower_leg_mass_kg
        return self.total_mass_kg / (self.ref_body_mass_kg + 4.0 * ref_leg)

    @property
    def body_mass_kg(self) -> float:
        """Body mass after scaling [kg]."""
        return self.ref_body_mass_kg * self.mass_scale

    @property
    def hip_mass_kg(self) -> float:
        """Hip link mass after scaling [kg]."""
        return self.ref_hip_mass_kg * self.mass_scale

    @property
    def upper_leg_mass_kg(self) -> float:
        """Upper leg mass after scaling [kg]."""
        return self.ref_upper_leg_mass_kg * self.mass_scale

    @property
    def lower_leg_mass_kg(self) -> float:
        """Lower leg mass after scaling [kg]."""
        return self.ref_lower_leg_mass_kg * self.mass_scale

    @property
    def stand_q(self) -> tuple[float, ...]:
        """Standing joint angles (12,) in FL, FR, HL, HR x (hx, hy, kn) order [rad]."""
        return (self.stand_hx_rad, self.stand_hy_rad, self.stand_kn_rad) * 4


def spot_joint_names() -> tuple[str, ...]:
    """The 12 leg joints of the Spot-like model in FL, FR, HL, HR x (hx, hy, kn) order."""
    return tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in _JOINT_SUFFIXES)


# -- inertia of primitives (about the centre of mass, in the shape's own axes) ------------------------
def _box_inertia(mass: float, sx: float, sy: float, sz: float) -> np.ndarray:
    return np.diag([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2]) * mass / 12.0


def _cylinder_inertia(mass: float, radius: float, length: float) -> np.ndarray:
    """Solid cylinder with its axis along z."""
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return np.diag([transverse, transverse, mass * radius**2 / 2.0])


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# -- XML helpers ------------------------------------------------------------------------------------
def _fmt(*values: float) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def _origin(parent: ET.Element, xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(*xyz), rpy=_fmt(*rpy))


def _geometry(parent: ET.Element, kind: str, **attrs: float | tuple[float, ...]) -> None:
    geometry = ET.SubElement(parent, "geometry")
    text = {k: _fmt(*v) if isinstance(v, tuple) else _fmt(v) for k, v in attrs.items()}
    ET.SubElement(geometry, kind, text)


def _inertial(link: ET.Element, mass: float, com: tuple[float, float, float], inertia: np.ndarray) -> None:
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, com, (0.0, 0.0, 0.0))
    ET.SubElement(inertial, "mass", value=_fmt(mass))
    i = np.where(np.abs(inertia) < 1e-15, 0.0, inertia)  # drop round-off of the rotations
    ET.SubElement(
        inertial, "inertia",
        ixx=_fmt(i[0, 0]), ixy=_fmt(i[0, 1]), ixz=_fmt(i[0, 2]),
        iyy=_fmt(i[1, 1]), iyz=_fmt(i[1, 2]), izz=_fmt(i[2, 2]),
    )  # fmt: skip


def _shape(
    link: ET.Element,
    kind: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float],
    material: str | None,
    collision: bool = True,
    **attrs: float | tuple[float, ...],
) -> None:
    """A visual (and, if asked, a collision) element of one primitive."""
    tags = ("visual", "collision") if collision else ("visual",)
    for tag in tags:
        element = ET.SubElement(link, tag)
        _origin(element, xyz, rpy)
        _geometry(element, kind, **attrs)
        if tag == "visual" and material is not None:
            ET.SubElement(element, "material", name=material)


def _joint(
    robot: ET.Element,
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
    axis: tuple[float, float, float] | None = None,
    limit: tuple[float, float, float, float] | None = None,
) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _origin(joint, xyz, rpy)
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=_fmt(*axis))
    if limit is not None:
        lower, upper, effort, velocity = limit
        ET.SubElement(
            joint, "limit", lower=_fmt(lower), upper=_fmt(upper), effort=_fmt(effort), velocity=_fmt(velocity)
        )


def _massless(link: ET.Element) -> None:
    """A link that only marks a frame: zero mass, zero inertia (pinocchio and PyBullet accept it)."""
    _inertial(link, 0.0, (0.0, 0.0, 0.0), np.zeros((3, 3)))


def _add_leg(robot: ET.Element, p: SpotParams, leg: str) -> None:
    """Hip, upper leg, lower leg and foot of one leg, with their three joints and the foot's."""
    sx = 1.0 if leg[0] == "f" else -1.0
    sy = 1.0 if leg[1] == "l" else -1.0
    zero = (0.0, 0.0, 0.0)
    hip_limit = (p.hip_effort_nm, p.joint_velocity_radps)

    # Hip link: motor housing between the abduction and flexion joints, a cylinder along y.
    hip = ET.SubElement(robot, "link", name=f"{leg}_hip")
    length = p.upper_leg_y_m
    com = (0.0, sy * length / 2.0, 0.0)
    rx = _rot_x(math.pi / 2.0)  # maps the cylinder's z axis onto -y
    inertia = rx @ _cylinder_inertia(p.hip_mass_kg, p.hip_radius_m, length) @ rx.T
    _inertial(hip, p.hip_mass_kg, com, inertia)
    _shape(hip, "cylinder", com, (math.pi / 2.0, 0.0, 0.0), "spot_grey", radius=p.hip_radius_m, length=length)
    origin = (sx * p.hip_x_m, sy * p.hip_y_m, 0.0)
    limit = (p.hx_lower_rad, p.hx_upper_rad, *hip_limit)
    _joint(robot, f"{leg}_hx", "revolute", "body", f"{leg}_hip", origin, axis=(1.0, 0.0, 0.0), limit=limit)

    # Upper leg: a cylinder from the flexion joint to the knee.
    uleg = ET.SubElement(robot, "link", name=f"{leg}_uleg")
    seg = np.array([p.knee_x_m, 0.0, p.knee_z_m])
    length = float(np.linalg.norm(seg))
    pitch = math.atan2(-seg[0], -seg[2])  # R_y(pitch) maps +z onto -seg / |seg|
    ry = _rot_y(pitch)
    com = (float(seg[0] / 2.0), 0.0, float(seg[2] / 2.0))
    inertia = ry @ _cylinder_inertia(p.upper_leg_mass_kg, p.upper_leg_radius_m, length) @ ry.T
    _inertial(uleg, p.upper_leg_mass_kg, com, inertia)
    radius = p.upper_leg_radius_m
    _shape(uleg, "cylinder", com, (0.0, pitch, 0.0), "spot_yellow", radius=radius, length=length)
    origin = (0.0, sy * p.upper_leg_y_m, 0.0)
    limit = (p.hy_lower_rad, p.hy_upper_rad, *hip_limit)
    _joint(
        robot, f"{leg}_hy", "revolute", f"{leg}_hip", f"{leg}_uleg", origin, axis=(0.0, 1.0, 0.0), limit=limit
    )

    # Lower leg: a thin cylinder from the knee to the foot centre.
    lleg = ET.SubElement(robot, "link", name=f"{leg}_lleg")
    length = -p.foot_z_m
    com = (0.0, 0.0, p.foot_z_m / 2.0)
    inertia = _cylinder_inertia(p.lower_leg_mass_kg, p.lower_leg_radius_m, length)
    _inertial(lleg, p.lower_leg_mass_kg, com, inertia)
    _shape(lleg, "cylinder", com, zero, "spot_grey", radius=p.lower_leg_radius_m, length=length)
    origin = (p.knee_x_m, 0.0, p.knee_z_m)
    limit = (p.kn_lower_rad, p.kn_upper_rad, p.knee_effort_nm, p.joint_velocity_radps)
    _joint(
        robot,
        f"{leg}_kn",
        "revolute",
        f"{leg}_uleg",
        f"{leg}_lleg",
        origin,
        axis=(0.0, 1.0, 0.0),
        limit=limit,
    )

    # Foot: frame at the sphere centre, carrying the sphere (its mass is part of the lower leg's).
    foot = ET.SubElement(robot, "link", name=f"{leg}_foot")
    _massless(foot)
    _shape(foot, "sphere", zero, zero, "spot_black", radius=p.foot_radius_m)
    _joint(robot, f"{leg}_foot_joint", "fixed", f"{leg}_lleg", f"{leg}_foot", (0.0, 0.0, p.foot_z_m))


def build_spot_urdf(params: SpotParams | None = None) -> str:
    """Generate the URDF text of the Spot-like model.

    Args:
        params: Model parameters; ``SpotParams()`` when None.

    Returns:
        URDF XML text (robot name ``spot``, base link ``body``).
    """
    p = params if params is not None else SpotParams()
    robot = ET.Element("robot", name="spot")
    for name, rgba in (
        ("spot_yellow", (0.96, 0.76, 0.07, 1.0)),
        ("spot_grey", (0.25, 0.25, 0.27, 1.0)),
        ("spot_black", (0.05, 0.05, 0.05, 1.0)),
    ):
        material = ET.SubElement(robot, "material", name=name)
        ET.SubElement(material, "color", rgba=_fmt(*rgba))

    body = ET.SubElement(robot, "link", name="body")
    size = (p.body_length_m, p.body_width_m, p.body_height_m)
    _inertial(body, p.body_mass_kg, (0.0, 0.0, 0.0), _box_inertia(p.body_mass_kg, *size))
    _shape(body, "box", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "spot_yellow", size=size)

    for leg in LEG_NAMES:
        _add_leg(robot, p, leg)

    # Camera: a small visual box at the front face; camera_link's +x is the optical axis.
    camera = ET.SubElement(robot, "link", name="camera_link")
    _massless(camera)
    zero = (0.0, 0.0, 0.0)
    _shape(camera, "box", (-0.015, 0.0, 0.0), zero, "spot_black", collision=False, size=(0.03, 0.08, 0.03))
    origin = (p.body_length_m / 2.0 + p.camera_x_from_front_m, 0.0, p.camera_z_m)
    pitch = (0.0, p.camera_pitch_down_rad, 0.0)
    _joint(robot, "camera_joint", "fixed", "body", "camera_link", origin, rpy=pitch)

    # VLP-16 on a mast above the rear half: visual only, so its rays never hit the robot itself.
    lidar = ET.SubElement(robot, "link", name="lidar_link")
    _massless(lidar)
    housing = {"radius": p.lidar_radius_m, "length": p.lidar_housing_height_m}
    _shape(lidar, "cylinder", zero, zero, "spot_black", collision=False, **housing)
    mast = p.lidar_above_top_m - p.lidar_housing_height_m / 2.0
    if mast > 1e-4:  # a thin post from the body top to the housing
        centre = (0.0, 0.0, -p.lidar_above_top_m + mast / 2.0)
        _shape(lidar, "cylinder", centre, zero, "spot_grey", collision=False, radius=0.015, length=mast)
    lidar_z = p.body_height_m / 2.0 + p.lidar_above_top_m
    _joint(robot, "lidar_joint", "fixed", "body", "lidar_link", (p.lidar_x_m, 0.0, lidar_z))

    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_spot_urdf(params: SpotParams | None = None, cache_dir: Path | None = None) -> Path:
    """Generate the URDF and write it to the cache, keyed by a hash of its content.

    The content is a pure function of ``params``, so the hash keys the file by the parameters; parallel
    processes with the same parameters share one file, written atomically (temp file + ``os.replace``).

    Args:
        params: Model parameters; ``SpotParams()`` when None.
        cache_dir: Directory for the file; the harness cache (:func:`default_cache_dir`) when None.

    Returns:
        Absolute path of the URDF file.
    """
    return write_cached_text(build_spot_urdf(params), "spot", ".urdf", cache_dir)
