"""numpy's float ``maximum``, ``minimum`` and ``clip`` on Python floats, with numpy's tie rules.

On arrays of three or four, numpy's per-call cost is most of the time; hot loops (the gait, the
velocity shaper) use these instead. The tie rules matter where two equal values differ in sign
(``0.0`` and ``-0.0``): these keep the one numpy keeps, so the scalar code gives the array code's
results to the bit. numpy's ``maximum`` and ``minimum`` keep the second operand of a tie, and so does
``clip`` with array bounds; ``clip`` with float bounds keeps the value. NaN is not handled (the
callers' values are finite).
"""

from __future__ import annotations


def np_maximum(a: float, b: float) -> float:
    """``np.maximum(a, b)``."""
    return a if a > b else b


def np_minimum(a: float, b: float) -> float:
    """``np.minimum(a, b)``."""
    return a if a < b else b


def np_clip(x: float, low: float, high: float) -> float:
    """``np.clip(x, low, high)`` with array bounds (an element of ``np.clip(xs, lows, highs)``)."""
    return np_minimum(np_maximum(x, low), high)


def np_clip_float_bounds(x: float, low: float, high: float) -> float:
    """``np.clip(x, low, high)`` with float bounds (an element of ``np.clip(xs, 0.0, 1.0)``)."""
    return low if x < low else high if x > high else x
