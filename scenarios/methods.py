"""The registry of navigation methods compared in Table I.

A method is a planner configuration plus, for the GrASPE variants, a trained predictor checkpoint. The
registry is open: the paper's other baselines (PAAD, NMFNet, GA-Nav) are added here as new entries.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from graspe.fusion.prior import GeometryPriorParams
from graspe.fusion.tagger import FEATURES, LAYERED_FEATURES, RING_FEATURES
from harness.errors import HarnessError

MODELS_DIR = Path(__file__).resolve().parent / "models"
"""Where the shipped checkpoints live (``<method>.pt``)."""


class UnknownMethodError(HarnessError, KeyError):
    """A method name that is not in the registry."""

    def __init__(self, name: str, known: tuple[str, ...]) -> None:
        self.name = name
        self.known = known
        super().__init__(f"unknown method {name!r}; known methods: {', '.join(known)}")

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Method:
    """A navigation method.

    Attributes:
        name: Registry name (the row name in the tables).
        title: The paper's name of the method.
        variant: Model variant of the predictor (``graspe``, ``no-reliability``, ``no-agnn``), or ``None``
            for a planner without a learned predictor.
        description: One line on what it is.
        in_paper: Whether the paper's Table I has the method (``graspe reproduce`` runs these by
            default; the others on ``--methods``).
        geometry_prior: Whether its model takes the geometric prior (:mod:`graspe.fusion.prior`).
        prior_wide_m: The margin of the prior's wide row [m] (``None``: the two-row prior, or none).
        prior_tagged: Whether the prior has the tagged rows (:mod:`graspe.fusion.tagger`; the model
            carries its tagger).
        prior_camera: Whether the prior has the camera rows (:mod:`graspe.fusion.segmenter`; the model
            carries its obstacle segmenter).
        prior_tagger_features: The features its model's return tagger takes (with ``prior_tagged``):
            :data:`~graspe.fusion.tagger.RING_FEATURES` (the first taggers) or
            :data:`~graspe.fusion.tagger.FEATURES` (with the metric features).
        prior_memory_s: The memory of the prior's memory row [s] (``None``: no such row; the model
            remembers the drive, :class:`~graspe.fusion.prior.PriorMemory`).
        prior_memory_margin_m: The margin of the row that checks the memory row's points once more [m]
            (``None``: no such row).
        prior_tagged_levels: The tagger thresholds of the prior's level rows (``GeometryPriorParams``
            ``tagged_levels``; empty: none).
    """

    name: str
    title: str
    variant: str | None
    description: str
    in_paper: bool = True
    geometry_prior: bool = False
    prior_wide_m: float | None = None
    prior_tagged: bool = False
    prior_camera: bool = False
    prior_tagger_features: int = RING_FEATURES
    prior_memory_s: float | None = None
    prior_memory_margin_m: float | None = None
    prior_tagged_levels: tuple[float, ...] = ()

    @property
    def train_flags(self) -> str:
        """The ``graspe train`` options that make the method's model (variant and prior)."""
        flags = f"--variant {self.variant}" + (" --geometry-prior" if self.geometry_prior else "")
        if self.prior_wide_m is not None:
            flags += f" --geometry-prior-wide {self.prior_wide_m:g}"
        if self.prior_tagged:
            flags += " --prior-tagger TAGGER.npz"
        if self.prior_camera:
            flags += " --prior-segmenter SEGMENTER.pt"
        if self.prior_memory_s is not None:
            flags += f" --prior-memory {self.prior_memory_s:g}"
        if self.prior_memory_margin_m is not None:
            flags += f" --prior-memory-margin {self.prior_memory_margin_m:g}"
        if self.prior_tagged_levels:
            flags += " --prior-tagged-levels " + ",".join(f"{v:g}" for v in self.prior_tagged_levels)
        return flags

    @property
    def prior(self) -> GeometryPriorParams:
        """The geometric prior its model must take (rows and margin; off for the paper's models)."""
        return GeometryPriorParams(enabled=self.geometry_prior, wide_margin_m=self.prior_wide_m,
                                   tagged=self.prior_tagged, camera=self.prior_camera,
                                   tagger_features=self.prior_tagger_features, memory_s=self.prior_memory_s,
                                   memory_margin_m=self.prior_memory_margin_m,
                                   tagged_levels=self.prior_tagged_levels)

    @property
    def uses_predictor(self) -> bool:
        """Whether the planner gates candidates with a learned predictor."""
        return self.variant is not None

    def checkpoint(self, models_dir: Path | None = None) -> Path | None:
        """The checkpoint file of the method (``None`` without a predictor)."""
        if self.variant is None:
            return None
        return (models_dir or MODELS_DIR) / f"{self.name}.pt"


_METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("dwa", "DWA (Fox et al.)", None,
               "LiDAR-only dynamic window: every return above the ground is an obstacle"),
        Method("graspe-no-agnn", "GrASPE without A-GNN", "no-agnn",
               "reliability-aware fusion with 1-D convolutions over f_vec instead of the graph"),
        Method("graspe-no-reliability", "GrASPE without Reliability", "no-reliability",
               "the A-GNN on a graph with every r_ij = 1"),
        Method("graspe", "GrASPE (ours)", "graspe", "reliability-aware graph, A-GNN and Algorithm 1"),
        Method("graspe-prior-no-agnn", "GrASPE with the geometric prior, without A-GNN", "no-agnn",
               "the no-agnn ablation with the geometric prior (not in the paper)", in_paper=False,
               geometry_prior=True),
        Method("graspe-prior-no-reliability", "GrASPE with the geometric prior, without Reliability",
               "no-reliability", "the no-reliability ablation with the geometric prior (not in the paper)",
               in_paper=False, geometry_prior=True),
        Method("graspe-prior", "GrASPE with the geometric prior", "graspe",
               "GrASPE whose TrajNet also takes the LiDAR collision check along each candidate "
               "(graspe.fusion.prior; not in the paper)", in_paper=False, geometry_prior=True),
        Method("graspe-prior-wide", "GrASPE with the geometric prior and its wide row", "graspe",
               "graspe-prior whose prior also checks the solid returns with a 0.2 m margin (not in the "
               "paper)", in_paper=False, geometry_prior=True, prior_wide_m=0.2),
        Method("graspe-prior-tagged-no-agnn", "GrASPE with the tagged geometric prior, without A-GNN",
               "no-agnn", "the no-agnn ablation with the tagged prior (not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True),
        Method("graspe-prior-tagged-no-reliability",
               "GrASPE with the tagged geometric prior, without Reliability", "no-reliability",
               "the no-reliability ablation with the tagged prior (not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True),
        Method("graspe-prior-tagged", "GrASPE with the tagged geometric prior", "graspe",
               "graspe-prior-wide whose prior also checks the returns its return tagger takes for trees, "
               "bushes and rocks (graspe.fusion.tagger; not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True),
        Method("graspe-prior-camera-no-agnn", "GrASPE with the camera-aided geometric prior, without A-GNN",
               "no-agnn", "the no-agnn ablation with the camera-aided prior (not in the paper)",
               in_paper=False, geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True),
        Method("graspe-prior-camera-no-reliability",
               "GrASPE with the camera-aided geometric prior, without Reliability", "no-reliability",
               "the no-reliability ablation with the camera-aided prior (not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True),
        Method("graspe-prior-camera", "GrASPE with the camera-aided geometric prior", "graspe",
               "graspe-prior-tagged whose prior also checks where the obstacles its segmenter finds in the "
               "image meet the ground (graspe.fusion.segmenter; not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True),
        Method("graspe-prior-metric-no-agnn",
               "GrASPE with the camera-aided prior and the metric tagger, without A-GNN", "no-agnn",
               "the no-agnn ablation with the camera-aided prior and the metric tagger (not in the paper)",
               in_paper=False, geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=FEATURES),
        Method("graspe-prior-metric-no-reliability",
               "GrASPE with the camera-aided prior and the metric tagger, without Reliability",
               "no-reliability",
               "the no-reliability ablation with the camera-aided prior and the metric tagger (not in the "
               "paper)", in_paper=False, geometry_prior=True, prior_wide_m=0.2, prior_tagged=True,
               prior_camera=True, prior_tagger_features=FEATURES),
        Method("graspe-prior-metric", "GrASPE with the camera-aided prior and the metric tagger", "graspe",
               "graspe-prior-camera whose return tagger also reads each return's neighbourhood at fixed "
               "lateral distances (graspe.fusion.tagger; not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=FEATURES),
        Method("graspe-prior-memory-no-agnn",
               "GrASPE with the camera-aided prior, the metric tagger and the memory row, without A-GNN",
               "no-agnn", "the no-agnn ablation of graspe-prior-memory (not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=FEATURES, prior_memory_s=5.0),
        Method("graspe-prior-memory-no-reliability",
               "GrASPE with the camera-aided prior, the metric tagger and the memory row, without "
               "Reliability", "no-reliability",
               "the no-reliability ablation of graspe-prior-memory (not in the paper)",
               in_paper=False, geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=FEATURES, prior_memory_s=5.0),
        Method("graspe-prior-memory",
               "GrASPE with the camera-aided prior, the metric tagger and the memory row", "graspe",
               "graspe-prior-metric whose prior also checks what the drive's earlier observations showed, "
               "carried by the odometry (graspe.fusion.prior.PriorMemory; not in the paper)",
               in_paper=False, geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=FEATURES, prior_memory_s=5.0),
        Method("graspe-prior-sun-no-agnn",
               "GrASPE with the memory row, trained with the low sun on every side, without A-GNN",
               "no-agnn",
               "the no-agnn ablation of graspe-prior-sun (not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=FEATURES, prior_memory_s=5.0),
        Method("graspe-prior-sun-no-reliability",
               "GrASPE with the memory row, trained with the low sun on every side, without Reliability",
               "no-reliability", "the no-reliability ablation of graspe-prior-sun (not in the paper)",
               in_paper=False, geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=FEATURES, prior_memory_s=5.0),
        Method("graspe-prior-sun", "GrASPE with the memory row, trained with the low sun on every side",
               "graspe", "graspe-prior-memory trained, with its obstacle segmenter, on a collection whose "
               "low-light worlds have the sun at any azimuth, not only ahead (not in the paper)",
               in_paper=False, geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=FEATURES, prior_memory_s=5.0),
        Method("graspe-prior-layer-no-agnn",
               "GrASPE with the layer tagger, without A-GNN", "no-agnn",
               "the no-agnn ablation of graspe-prior-layer (not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=LAYERED_FEATURES, prior_memory_s=5.0),
        Method("graspe-prior-layer-no-reliability",
               "GrASPE with the layer tagger, without Reliability", "no-reliability",
               "the no-reliability ablation of graspe-prior-layer (not in the paper)", in_paper=False,
               geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=LAYERED_FEATURES, prior_memory_s=5.0),
        Method("graspe-prior-layer", "GrASPE with the layer tagger", "graspe",
               "graspe-prior-sun whose return tagger also reads where each return lies in range among those "
               "around it and was trained to find what stands behind tall grass (not in the paper)",
               in_paper=False, geometry_prior=True, prior_wide_m=0.2, prior_tagged=True, prior_camera=True,
               prior_tagger_features=LAYERED_FEATURES, prior_memory_s=5.0),
    )
}


def method_names(*, paper_only: bool = False) -> tuple[str, ...]:
    """Registered method names, in table order (``paper_only``: those of the paper's Table I)."""
    return tuple(name for name, m in _METHODS.items() if m.in_paper or not paper_only)


def get_method(name: str) -> Method:
    """The method called ``name``.

    Raises:
        UnknownMethodError: Listing the known names.
    """
    try:
        return _METHODS[name]
    except KeyError:
        raise UnknownMethodError(name, method_names()) from None
