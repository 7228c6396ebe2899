"""The one description of a world's geometry and semantics.

A world is a tuple of :class:`WorldObject` primitives. PyBullet's bodies (physics, camera rendering,
segmentation) and the LiDAR's ray-casting mesh are both built from this tuple, so geometry and semantic
tags have a single source of truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

Shape = Literal["box", "cylinder", "sphere"]


class Tag(IntEnum):
    """Semantic class of a body (the per-pixel and per-ray ground truth)."""

    GROUND = 0
    TREE = 1
    BUSH = 2  # non-pliable bush
    ROCK = 3
    PLANT = 4  # pliable plant
    GRASS = 5  # pliable tall grass patch (a volume both sensors see into)
    LEAVES = 6  # hanging leaves (pliable)
    ROBOT = 7


PLIABLE: frozenset[Tag] = frozenset({Tag.PLANT, Tag.GRASS, Tag.LEAVES})
"""Classes the robot may push through; contact with any other class but the ground is a failure."""

NON_PLIABLE: frozenset[Tag] = frozenset({Tag.TREE, Tag.BUSH, Tag.ROCK})
"""Classes whose contact is a failure."""


@dataclass(frozen=True)
class WorldObject:
    """One primitive of a world, in the world frame (z up, ground at z = 0).

    Attributes:
        tag: Semantic class.
        shape: ``box`` (``size`` = half extents x, y, z), ``cylinder`` (``size`` = radius, height, 0;
            axis along z) or ``sphere`` (``size`` = radius, 0, 0).
        position: Centre of the primitive [m].
        size: Shape dimensions as above [m].
        yaw: Rotation about z [rad].
        rgba: Colour for the camera.
    """

    tag: Tag
    shape: Shape
    position: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    rgba: tuple[float, float, float, float] = (0.5, 0.5, 0.5, 1.0)

    @property
    def pliable(self) -> bool:
        """Whether the robot may push through this object."""
        return self.tag in PLIABLE


DEFAULT_RGBA: dict[Tag, tuple[float, float, float, float]] = {
    Tag.GROUND: (0.45, 0.40, 0.30, 1.0),
    Tag.TREE: (0.40, 0.26, 0.13, 1.0),  # trunk brown (canopies are drawn darker green)
    Tag.BUSH: (0.08, 0.28, 0.07, 1.0),  # dark green, dense
    Tag.ROCK: (0.50, 0.50, 0.47, 1.0),  # grey
    Tag.PLANT: (0.72, 0.85, 0.30, 1.0),  # light yellow-green
    Tag.GRASS: (0.62, 0.74, 0.32, 1.0),  # pale straw green
    Tag.LEAVES: (0.30, 0.58, 0.16, 1.0),  # mid green
    Tag.ROBOT: (0.85, 0.75, 0.10, 1.0),
}
"""Base colour of each class (the generator jitters it per object; maps use it for the legend)."""

CANOPY_RGBA: tuple[float, float, float, float] = (0.13, 0.38, 0.12, 1.0)
"""Base colour of a tree canopy (tag TREE, far above the body)."""
