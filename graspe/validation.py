"""Field checks shared by the frozen parameter sets (each names the set and the field)."""

from __future__ import annotations

import math

from graspe.errors import ParameterError


def require_positive(owner: str, field: str, value: float) -> None:
    """Raise :class:`ParameterError` unless ``value`` is finite and > 0."""
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise ParameterError(owner, field, value, "expected a finite number > 0")


def require_range(owner: str, field: str, value: float, low: float, high: float) -> None:
    """Raise :class:`ParameterError` unless ``low <= value <= high``."""
    if not (isinstance(value, int | float) and math.isfinite(value) and low <= value <= high):
        raise ParameterError(owner, field, value, f"expected a number in [{low}, {high}]")


def require_positive_int(owner: str, field: str, value: object) -> None:
    """Raise :class:`ParameterError` unless ``value`` is an integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ParameterError(owner, field, value, "expected a positive integer")
