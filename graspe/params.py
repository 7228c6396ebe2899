"""The paper's parameter table (Appendix, "Parameters and default values") as frozen dataclasses.

Variants are made with :func:`dataclasses.replace`; every field is validated in ``__post_init__``
and a bad value raises :class:`~graspe.errors.ParameterError` naming the set and the field.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from graspe.errors import ParameterError
from graspe.validation import require_positive, require_positive_int, require_range


def _check_unit_interval(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        require_range(type(obj).__name__, name, getattr(obj, name), 0.0, 1.0)


@dataclass(frozen=True)
class InputParams:
    """Observation sizes (Section IV-A).

    Attributes:
        w: Image width [px] (320).
        h: Image height [px] (240).
        n_p: Point cloud length N_p (10000).
        velocity_history: Steps of (v, w) in V_t (50; 100 values).
    """

    w: int = 320
    h: int = 240
    n_p: int = 10_000
    velocity_history: int = 50

    def __post_init__(self) -> None:
        for f in fields(self):
            require_positive_int(type(self).__name__, f.name, getattr(self, f.name))


@dataclass(frozen=True)
class ReliabilityParams:
    """Sensor reliability (Section IV-C, Eq. 1-6).

    Attributes:
        alpha_b: Weight of brightness in r_img (0.67).
        alpha_c: Weight of corners in r_img (0.33).
        c_max: Smoothness above which a point is an edge point, C_max (0.65).
        c_min: Smoothness below which a point is a planar point, C_min (0.35).
        beta_e: Weight of edge features in r_point (0.55).
        beta_p: Weight of planar features in r_point (0.45).
        r_th: Point cloud reliability threshold r_th (0.4, Algorithm 1).
    """

    alpha_b: float = 0.67
    alpha_c: float = 0.33
    c_max: float = 0.65
    c_min: float = 0.35
    beta_e: float = 0.55
    beta_p: float = 0.45
    r_th: float = 0.4

    def __post_init__(self) -> None:
        _check_unit_interval(self, tuple(f.name for f in fields(self)))
        if self.c_min >= self.c_max:
            raise ParameterError(type(self).__name__, "c_min", self.c_min, f"expected < c_max = {self.c_max}")


@dataclass(frozen=True)
class GraphParams:
    """Reliability-aware feature graph and A-GNN (Section IV-D, IV-E, Eq. 7).

    Attributes:
        n: Length N of f_vec, the number of graph nodes (120 = 40 + 40 + 20 + 20).
        lambda_: Edge weight scale lambda (15), Eq. 7.
        horizon: Prediction horizon T (10): length of E_t.
        step_dt_s: Time step of the T-step extrapolation of a candidate (v, w) [s]. The paper does
            not give it; 0.3 s makes the horizon 3 s, about 3 m at 1 m/s: the reach of the camera's
            ground view and a stopping distance with margin.
    """

    n: int = 120
    lambda_: float = 15.0
    horizon: int = 10
    step_dt_s: float = 0.3

    def __post_init__(self) -> None:
        require_positive(type(self).__name__, "lambda_", self.lambda_)
        require_positive(type(self).__name__, "step_dt_s", self.step_dt_s)
        for name in ("n", "horizon"):
            require_positive_int(type(self).__name__, name, getattr(self, name))


@dataclass(frozen=True)
class PlannerParams:
    """Reliability-aware DWA (Section IV-G, Algorithm 1).

    The parameter table names gamma_2 the velocity weight and gamma_3 the obstacle weight;
    Algorithm 1 prints them the other way round. The table is followed.

    Attributes:
        d_th: Goal-reaching distance d_th [m] (0.5).
        gamma_1: Heading weight (2.4).
        gamma_2: Velocity weight (0.5).
        gamma_3: Obstacle-distance weight (3.2).
        e_th: Success probability threshold e_th (0.56).
    """

    d_th: float = 0.5
    gamma_1: float = 2.4
    gamma_2: float = 0.5
    gamma_3: float = 3.2
    e_th: float = 0.56

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("d_th", "gamma_1", "gamma_2", "gamma_3"):
            require_positive(name, f, getattr(self, f))
        require_range(name, "e_th", self.e_th, 0.0, 1.0)


@dataclass(frozen=True)
class TrainingParams:
    """Training setup (Appendix): Adam, MSE loss.

    Attributes:
        lr: Learning rate (0.002).
        weight_decay: Adam weight decay (0.00025).
        epochs: Epochs (1000 in the paper).
    """

    lr: float = 0.002
    weight_decay: float = 0.00025
    epochs: int = 1000

    def __post_init__(self) -> None:
        require_positive(type(self).__name__, "lr", self.lr)
        require_range(type(self).__name__, "weight_decay", self.weight_decay, 0.0, 1.0)
        require_positive_int(type(self).__name__, "epochs", self.epochs)


@dataclass(frozen=True)
class GraspeParams:
    """All of the paper's parameters in one value."""

    inputs: InputParams = InputParams()
    reliability: ReliabilityParams = ReliabilityParams()
    graph: GraphParams = GraphParams()
    planner: PlannerParams = PlannerParams()
    training: TrainingParams = TrainingParams()
