"""The scalar twins of numpy's float maximum, minimum and clip keep what numpy keeps, signed zeros too."""

from __future__ import annotations

import itertools
import math

import numpy as np

from graspe.floats import np_clip, np_clip_float_bounds, np_maximum, np_minimum

VALUES = (-1.5, -0.0, 0.0, 1e-300, 0.2, 0.2 + 1e-17, 3.0, -math.inf, math.inf)


def _same(a: float, b: float) -> bool:
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def test_maximum_and_minimum_match_numpy_bit_for_bit() -> None:
    for a, b in itertools.product(VALUES, repeat=2):
        assert _same(np_maximum(a, b), float(np.maximum(np.float64(a), np.float64(b)))), (a, b)
        assert _same(np_minimum(a, b), float(np.minimum(np.float64(a), np.float64(b)))), (a, b)
        # and on arrays, where numpy takes its vectorised loops
        arr_a, arr_b = np.full(16, a), np.full(16, b)
        assert _same(np_maximum(a, b), float(np.maximum(arr_a, arr_b)[0])), (a, b)
        assert _same(np_minimum(a, b), float(np.minimum(arr_a, arr_b)[0])), (a, b)


def test_clip_matches_numpy_bit_for_bit() -> None:
    for x, lo, hi in itertools.product(VALUES, repeat=3):
        if lo > hi:
            continue
        # array bounds
        bounds = np.full(16, lo), np.full(16, hi)
        assert _same(np_clip(x, lo, hi), float(np.clip(np.full(16, x), *bounds)[0])), (x, lo, hi)
        short = np.clip(np.full(3, x), bounds[0][:3], bounds[1][:3])
        assert _same(np_clip(x, lo, hi), float(short[0])), (x, lo, hi)
        # float bounds
        assert _same(np_clip_float_bounds(x, lo, hi), float(np.clip(np.full(16, x), lo, hi)[0])), (x, lo, hi)
        assert _same(np_clip_float_bounds(x, lo, hi), float(np.clip(np.full(4, x), lo, hi)[0])), (x, lo, hi)
        assert _same(np_clip_float_bounds(x, lo, hi), float(np.clip(np.float64(x), lo, hi))), (x, lo, hi)
