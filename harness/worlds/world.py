"""A generated world: its objects, its light and its extent."""

from __future__ import annotations

from dataclasses import dataclass

from harness.errors import WorldConfigError
from harness.worlds.objects import Tag, WorldObject


@dataclass(frozen=True)
class Lighting:
    """Scene light.

    Attributes:
        level: Overall light level in (0, 1]; 1 is daylight, about 0.1 a dusk scene. The camera
            model turns it into exposure, gain and noise on the image (PyBullet's light coefficients
            leave the sky bright, so low light is made on the image).
        sun_elevation_rad: Elevation of the sun above the horizon [rad].
        sun_azimuth_rad: Azimuth of the sun, counter-clockwise from world x [rad].
        ambient: Ambient light coefficient of the renderer in [0, 1].
    """

    level: float = 1.0
    sun_elevation_rad: float = 0.9
    sun_azimuth_rad: float = 0.6
    ambient: float = 0.6

    def __post_init__(self) -> None:
        if not 0.0 < self.level <= 1.0:
            raise WorldConfigError("Lighting", "level", self.level, "expected in (0, 1]")
        if not 0.0 <= self.ambient <= 1.0:
            raise WorldConfigError("Lighting", "ambient", self.ambient, "expected in [0, 1]")


@dataclass(frozen=True)
class World:
    """A world: objects (the one source of geometry and semantics), light, extent, seed.

    Attributes:
        objects: Every primitive of the world but the ground plane (z = 0).
        lighting: Scene light.
        bounds: ``(x_min, x_max, y_min, y_max)`` of the generated area [m].
        seed: Seed the world was generated from.
    """

    objects: tuple[WorldObject, ...]
    lighting: Lighting = Lighting()
    bounds: tuple[float, float, float, float] = (-10.0, 30.0, -15.0, 15.0)
    seed: int = 0

    def tag_counts(self) -> dict[str, int]:
        """Number of objects of each semantic class, by tag name (classes absent from the world: 0)."""
        counts = {tag.name: 0 for tag in Tag if tag not in (Tag.GROUND, Tag.ROBOT)}
        for obj in self.objects:
            counts[obj.tag.name] = counts.get(obj.tag.name, 0) + 1
        return counts
