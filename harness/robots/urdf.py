"""URDF files on disk: the cache directory, atomic writes, example-robot-data, mesh paths, SRDF poses.

Every URDF the harness loads goes through this module, so that PyBullet and pinocchio read the very
same file. Generated files (the Spot-like model) and patched copies (example-robot-data robots with
their ``package://`` mesh URIs made absolute) are written into a cache directory under a name that
holds a hash of their content: parallel processes that write the same model write the same bytes to
the same name, through a temporary file and ``os.replace``, so no reader ever sees half a file.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import sysconfig
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from graspe.atomic import write_atomic
from harness.errors import HarnessError, UrdfLoadError

__all__ = [
    "RobotDataNotFoundError",
    "default_cache_dir",
    "example_robot_data_dir",
    "parse_srdf_group_state",
    "patch_urdf",
    "write_cached_text",
]

CACHE_DIR_ENV = "GRASPE_CACHE_DIR"
_ERD_RELATIVE = Path("cmeel.prefix") / "share" / "example-robot-data" / "robots"
PLACEHOLDER_ROOT_MASS_KG = 1e-6
"""Mass given to a root link that has no ``<inertial>`` (PyBullet makes a zero-mass base static)."""


class RobotDataNotFoundError(HarnessError, FileNotFoundError):
    """The example-robot-data ``robots`` directory could not be found in this environment."""

    def __init__(self, searched: tuple[str, ...]) -> None:
        self.searched = searched
        super().__init__(
            "cannot find the example-robot-data 'robots' directory; is the 'example-robot-data' "
            f"package installed (pip install example-robot-data)? searched: {', '.join(searched)}"
        )


def default_cache_dir() -> Path:
    """Directory for generated and patched URDF files.

    Returns:
        ``$GRASPE_CACHE_DIR/robots`` when that variable is set, otherwise
        ``<system temp>/graspe-<uid>/robots``. The directory is not created here.
    """
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
        return Path(env) / "robots"
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"graspe-{uid}" / "robots"


def write_cached_text(text: str, stem: str, suffix: str = ".urdf", cache_dir: Path | None = None) -> Path:
    """Write ``text`` to ``<cache_dir>/<stem>-<hash>.<suffix>`` atomically, once.

    The hash is taken over the text, so the same content always maps to the same file and different
    content never overwrites it. A file that already exists with this name is left as it is.

    Args:
        text: File content.
        stem: Readable part of the file name, e.g. ``"spot"``.
        suffix: File name suffix including the dot.
        cache_dir: Target directory; :func:`default_cache_dir` when None. Created if missing.

    Returns:
        Absolute path of the file.
    """
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
    path = (directory / f"{stem}-{digest}{suffix}").resolve()
    if path.is_file():
        return path
    return write_atomic(path, lambda f: f.write(text.encode("utf-8")))


def _erd_candidates() -> list[Path]:
    """Places where example-robot-data may have put its ``robots`` directory."""
    candidates: list[Path] = []
    try:  # example-robot-data < 5 shipped a python module that knows its model directory
        from example_robot_data.path import EXAMPLE_ROBOT_DATA_MODEL_DIR

        candidates.append(Path(EXAMPLE_ROBOT_DATA_MODEL_DIR))
    except ImportError:
        pass
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        candidates.append(Path(str(dist.locate_file(_ERD_RELATIVE))))
    except importlib.metadata.PackageNotFoundError:
        pass
    for key in ("purelib", "platlib"):
        candidates.append(Path(sysconfig.get_paths()[key]) / _ERD_RELATIVE)
    try:
        import pinocchio

        for parent in Path(pinocchio.__file__).resolve().parents:
            if parent.name == "cmeel.prefix":
                candidates.append(parent / "share" / "example-robot-data" / "robots")
                break
    except ImportError:
        pass
    for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "CONDA_PREFIX"):
        for prefix in os.environ.get(var, "").split(os.pathsep):
            if prefix:
                candidates.append(Path(prefix) / "share" / "example-robot-data" / "robots")
    return candidates


def example_robot_data_dir() -> Path:
    """The ``robots`` directory of the installed example-robot-data package.

    Returns:
        Absolute path of ``.../share/example-robot-data/robots``.

    Raises:
        RobotDataNotFoundError: if no candidate location holds it.
    """
    candidates = _erd_candidates()
    for candidate in candidates:
        if candidate.is_dir():
            return candidate.resolve()
    raise RobotDataNotFoundError(tuple(str(c) for c in candidates))


def _resolve_uri(uri: str, urdf_dir: Path, package_dirs: Sequence[Path]) -> Path | None:
    """Absolute path of one mesh URI, or None when it cannot be found."""
    if uri.startswith("package://"):
        rest = uri[len("package://") :]
        for base in package_dirs:
            candidate = Path(base) / rest
            if candidate.is_file():
                return candidate.resolve()
        return None
    if uri.startswith("file://"):
        uri = uri[len("file://") :]
    candidate = Path(uri) if Path(uri).is_absolute() else urdf_dir / uri
    return candidate.resolve() if candidate.is_file() else None


def _add_placeholder_inertial(link: ET.Element, root: bool) -> None:
    """Give a link without ``<inertial>`` an explicit (near) zero one.

    PyBullet gives such a link 1 kg and a 1 kg m^2 inertia, pinocchio gives it nothing; with an
    explicit inertial both agree. A root link gets 1e-6 kg (PyBullet makes a zero-mass base static).
    """
    mass = PLACEHOLDER_ROOT_MASS_KG if root else 0.0
    inertia = 1e-9 if root else 0.0
    inertial = ET.Element("inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(mass))
    ET.SubElement(
        inertial,
        "inertia",
        ixx=repr(inertia),
        ixy="0",
        ixz="0",
        iyy=repr(inertia),
        iyz="0",
        izz=repr(inertia),
    )
    link.insert(0, inertial)


def patch_urdf(urdf_path: Path, package_dirs: Sequence[Path]) -> str:
    """The text of a URDF made loadable alike by PyBullet and pinocchio.

    1. Every mesh ``filename`` becomes an absolute path: PyBullet resolves ``package://`` URIs only
       against its own search path, pinocchio only against ``package_dirs``.
    2. Every link without ``<inertial>`` gets an explicit near-zero one (see
       :func:`_add_placeholder_inertial`), so that both engines see the same masses.

    Args:
        urdf_path: Original URDF file.
        package_dirs: Directories that hold the packages named in ``package://<package>/...``
            (for example-robot-data: the ``share`` directory above ``example-robot-data``).

    Returns:
        The patched URDF text.

    Raises:
        UrdfLoadError: if the file is missing or malformed, or a mesh cannot be found.
    """
    path = Path(urdf_path)
    if not path.is_file():
        raise UrdfLoadError(str(path), "file not found")
    try:
        robot = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise UrdfLoadError(str(path), f"malformed XML: {exc}") from exc
    missing: list[str] = []
    for mesh in robot.iter("mesh"):
        uri = mesh.get("filename", "")
        resolved = _resolve_uri(uri, path.parent, package_dirs)
        if resolved is None:
            missing.append(uri)
        else:
            mesh.set("filename", str(resolved))
    if missing:
        raise UrdfLoadError(str(path), f"mesh files not found: {', '.join(sorted(set(missing)))}")
    children = {child.get("link") for child in robot.findall("joint/child")}
    for link in robot.findall("link"):
        if link.find("inertial") is None:
            _add_placeholder_inertial(link, root=link.get("name") not in children)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def parse_srdf_group_state(srdf_path: Path, state: str = "standing") -> dict[str, float]:
    """Single-valued joint values of a named ``group_state`` in an SRDF file.

    Args:
        srdf_path: SRDF file.
        state: Name of the group state.

    Returns:
        Joint name to value (rad) for every one-dimensional joint of the state; multi-valued entries
        such as a floating ``root_joint`` are skipped.

    Raises:
        UrdfLoadError: if the file is missing, malformed or has no such state.
    """
    path = Path(srdf_path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise UrdfLoadError(str(path), f"cannot read SRDF: {exc}") from exc
    for element in root.iter("group_state"):
        if element.get("name") != state:
            continue
        values: dict[str, float] = {}
        for joint in element.iter("joint"):
            fields = (joint.get("value") or "").split()
            name = joint.get("name")
            if name and len(fields) == 1:
                values[name] = float(fields[0])
        return values
    raise UrdfLoadError(str(path), f"SRDF has no group_state named {state!r}")
