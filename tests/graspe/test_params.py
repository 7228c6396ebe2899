"""Properties of the paper's parameter sets."""

from __future__ import annotations

import dataclasses

import pytest

from graspe.errors import ParameterError
from graspe.params import GraphParams, GraspeParams, PlannerParams, ReliabilityParams


def test_defaults_are_the_papers_table() -> None:
    """The defaults are the Appendix table's values."""
    p = GraspeParams()
    assert (p.inputs.w, p.inputs.h, p.inputs.n_p) == (320, 240, 10_000)
    assert (p.graph.n, p.graph.horizon, p.graph.lambda_) == (120, 10, 15.0)
    r = p.reliability
    assert (r.alpha_b, r.alpha_c, r.c_max, r.c_min, r.r_th, r.beta_e, r.beta_p) == (
        0.67, 0.33, 0.65, 0.35, 0.4, 0.55, 0.45)
    pl = p.planner
    assert (pl.d_th, pl.gamma_1, pl.gamma_2, pl.gamma_3, pl.e_th) == (0.5, 2.4, 0.5, 3.2, 0.56)
    assert (p.training.lr, p.training.weight_decay) == (0.002, 0.00025)


def test_parameter_sets_are_frozen() -> None:
    """A parameter set cannot be mutated; variants come from dataclasses.replace."""
    p = PlannerParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.e_th = 0.9  # type: ignore[misc]
    assert dataclasses.replace(p, e_th=0.9).e_th == 0.9


@pytest.mark.parametrize(
    ("factory", "field"),
    [
        (lambda: ReliabilityParams(alpha_b=1.5), "alpha_b"),
        (lambda: ReliabilityParams(c_min=0.7), "c_min"),
        (lambda: GraphParams(horizon=0), "horizon"),
        (lambda: PlannerParams(gamma_3=-1.0), "gamma_3"),
    ],
)
def test_bad_value_names_the_field(factory, field: str) -> None:  # type: ignore[no-untyped-def]
    """A value out of range raises ParameterError naming the field."""
    with pytest.raises(ParameterError, match=field):
        factory()
