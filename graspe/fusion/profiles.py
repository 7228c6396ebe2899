"""Model profiles and variants (no torch import: the command line lists them cheaply).

Profiles (DESIGN item 10):

- ``paper``: the paper's configuration, meant for a GPU: ResNet18 (width 64) with CBAM on
  320 x 240 images, PointNet (64-128-256) over N_p = 10000 points, two GAT heads.
- ``cpu``: every stage kept, thinner and smaller, so that training on a few tens of thousands of
  samples and inference fit a 2-core CPU: the same ResNet18-shaped ImgNet at width 16 (1/4) on
  128 x 96 images (trajectory images at 64 x 48: TrajNet over the full size took 40 % of a
  training step, and a 0.5 m band is still 5 px wide), PointNet 32-64-128 over N_p = 1024 points,
  VelNet with 16 channels, one GAT head, 8 observations (x K candidates) per step. The A-GNN
  keeps the paper's 16 channels.
- ``tiny``: for tests and smoke runs.

The PointNet widths are not in the paper (PointNet's own 64-128-1024 costs about 40 ms over 10000
points on two cores); 256 keeps the paper profile near a real-time budget.

Variants (the paper's ablations): ``graspe``; ``no-reliability`` (r_ij = 1 in Eq. 7);
``no-agnn`` (three 1-D convolutions over f_vec instead of the graph layers).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from graspe.validation import require_positive_int, require_range

__all__ = ["PROFILES", "VARIANTS", "ModelProfile", "canonical_variant", "get_profile"]

VARIANTS: tuple[str, ...] = ("graspe", "no-reliability", "no-agnn")
"""The model and its two ablations."""


def canonical_variant(variant: str) -> str:
    """``variant`` in the hyphenated form of :data:`VARIANTS` (``no_agnn`` -> ``no-agnn``)."""
    v = variant.replace("_", "-").lower()
    if v not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {VARIANTS}")
    return v


@dataclass(frozen=True)
class ModelProfile:
    """Sizes of the model's inputs and layers.

    Attributes:
        name: Profile name.
        image_w, image_h: Size of the image fed to ImgNet [px].
        traj_w, traj_h: Size of the trajectory image fed to TrajNet [px] (``None``: the image size,
            as in the paper).
        img_width: Channels of ImgNet's first stage (64 = ResNet18).
        cbam: CBAM after each ImgNet stage.
        n_p: N_p, points fed to PointNet.
        point_range_m: Horizontal range of the points fed to PointNet [m] (``None``: the whole front
            half-plane; see :mod:`graspe.fusion.preprocess`).
        point_widths: PointNet's shared MLP widths.
        vel_channels: Channels of VelNet's convolutions.
        traj_channels: Channels of TrajNet's three convolutions.
        gnn_channels: Channels of the A-GNN graph layers (16).
        gat_heads: Attention heads of the GAT layer.
        gat_residual: A linear skip connection around the GAT layer (see ``HeadMajorDenseGATConv``).
        dense_hidden: Width of the first dense layer of the head.
        dropout: Dropout after the GAT layer.
        batch_observations: Observations per training step (each with its K candidates).
    """

    name: str
    image_w: int = 320
    image_h: int = 240
    traj_w: int | None = None
    traj_h: int | None = None
    img_width: int = 64
    cbam: bool = True
    n_p: int = 10_000
    point_range_m: float | None = 8.0
    point_widths: tuple[int, ...] = (64, 128, 256)
    vel_channels: int = 32
    traj_channels: tuple[int, int, int] = (8, 16, 16)
    gnn_channels: int = 16
    gat_heads: int = 2
    gat_residual: bool = True
    dense_hidden: int = 64
    dropout: float = 0.2
    batch_observations: int = 16

    def __post_init__(self) -> None:
        name = f"ModelProfile[{self.name}]"
        for f in (
            "image_w",
            "image_h",
            "img_width",
            "n_p",
            "vel_channels",
            "gnn_channels",
            "gat_heads",
            "dense_hidden",
            "batch_observations",
        ):
            require_positive_int(name, f, getattr(self, f))
        require_range(name, "dropout", self.dropout, 0.0, 0.95)
        if (self.traj_w is None) != (self.traj_h is None):
            raise ValueError(f"{name}: give both traj_w and traj_h or neither")
        for f in ("traj_w", "traj_h"):
            if getattr(self, f) is not None:
                require_positive_int(name, f, getattr(self, f))
        if self.point_range_m is not None and not self.point_range_m > 0:
            raise ValueError(f"{name}: point_range_m must be positive (got {self.point_range_m})")
        object.__setattr__(self, "point_widths", tuple(int(w) for w in self.point_widths))
        object.__setattr__(self, "traj_channels", tuple(int(w) for w in self.traj_channels))

    @property
    def trajectory_size(self) -> tuple[int, int]:
        """``(width, height)`` of the trajectory image [px]."""
        if self.traj_w is None or self.traj_h is None:
            return self.image_w, self.image_h
        return self.traj_w, self.traj_h

    def to_dict(self) -> dict[str, Any]:
        """Plain-type form (as stored in checkpoints)."""
        d = dataclasses.asdict(self)
        d["point_widths"] = list(self.point_widths)
        d["traj_channels"] = list(self.traj_channels)
        return d


PROFILES: dict[str, ModelProfile] = {
    "paper": ModelProfile("paper"),
    "cpu": ModelProfile(
        "cpu",
        image_w=128,
        image_h=96,
        traj_w=64,
        traj_h=48,
        img_width=16,
        n_p=1024,
        point_widths=(32, 64, 128),
        vel_channels=16,
        traj_channels=(8, 16, 16),
        gat_heads=1,
        batch_observations=8,
    ),
    "tiny": ModelProfile(
        "tiny",
        image_w=32,
        image_h=24,
        img_width=4,
        cbam=True,
        n_p=64,
        point_widths=(8, 16),
        vel_channels=4,
        traj_channels=(2, 4, 4),
        gnn_channels=4,
        gat_heads=1,
        dense_hidden=8,
        batch_observations=4,
    ),
}
"""Model profiles by name: ``paper`` (the paper's sizes, for a GPU), ``cpu``, ``tiny`` (tests)."""


def get_profile(name: str) -> ModelProfile:
    """The profile called ``name``."""
    if name not in PROFILES:
        raise ValueError(f"unknown model profile {name!r}; expected one of {tuple(PROFILES)}")
    return PROFILES[name]
