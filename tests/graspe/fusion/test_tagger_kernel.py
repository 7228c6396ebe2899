"""The return tagger's compiled features against plain numpy: the same float32 values, bit for bit.

:func:`_reference_features` is :func:`~graspe.fusion.tagger.return_features` written with numpy's array
operations, as it was before its loops were compiled; the compiled loop must give what it gives on
circular and part scans, with holes (NaN and inf ranges), for the ring, metric and layer features.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from graspe.fusion.synthetic import Cylinder, GrassVolume, synthetic_scan_with_tags
from graspe.fusion.tagger import (
    _LAYER_FAR_M,
    _LAYER_RING_WINDOW,
    _LAYER_SAME_M,
    _RUN_STEP_M,
    _SAME_OBJECT_M,
    _STEP_CLIP_M,
    _WINDOW,
    COLUMN_OFFSETS,
    LATERAL_OFFSETS_M,
    LAYER_WINDOWS,
    _n_features,
    _padded,
    _windows,
    return_features,
)
from graspe.interfaces import LidarScan
from graspe.planner.dwa import DWAConfig, obstacle_cells, solid_returns


def _reference_features(scan: LidarScan, rows: np.ndarray, cols: np.ndarray, solid: np.ndarray,
                    xy: np.ndarray, z: np.ndarray, metric: bool = True, layer: bool = False) -> np.ndarray:
    """The features as :func:`return_features` computed them in plain numpy (the specification)."""
    ranges = np.asarray(scan.ranges_m, dtype=np.float32)
    n_rings, n_cols = ranges.shape
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    n = rows.size
    out = np.empty((n, _n_features(n_rings, metric, layer)), dtype=np.float32)
    if n == 0:
        return out
    step, circular = scan.azimuth_step()
    r0 = ranges[rows, cols]
    out[:, 0] = r0
    out[:, 1] = z
    out[:, 2] = np.hypot(xy[:, 0], xy[:, 1])
    out[:, 3] = np.asarray(scan.elevation_rad, dtype=np.float32)[rows]
    out[:, 4] = solid

    def at(c: np.ndarray) -> np.ndarray:
        if circular:
            return ranges[rows, c % n_cols]
        r = np.full(n, np.nan, dtype=np.float32)
        inside = (c >= 0) & (c < n_cols)
        r[inside] = ranges[rows[inside], c[inside]]
        return r

    def steps(r: np.ndarray, into: int) -> None:
        there = np.isfinite(r)
        out[:, into] = np.where(there, np.clip(r - r0, -_STEP_CLIP_M, _STEP_CLIP_M), _STEP_CLIP_M)
        out[:, into + 1] = there

    k = 5
    for o in COLUMN_OFFSETS:
        for sign in (-1, 1):
            steps(at(cols + sign * o), k)
            k += 2
    window = np.stack([at(cols + o) for o in range(-_WINDOW, _WINDOW + 1)], axis=1)
    there = np.isfinite(window)
    count = there.sum(axis=1)
    with np.errstate(invalid="ignore"):
        mean = np.where(there, window, 0.0).sum(axis=1) / np.maximum(count, 1)
        var = np.where(there, (window - mean[:, None]) ** 2, 0.0).sum(axis=1) / np.maximum(count, 1)
    out[:, k] = np.minimum(np.sqrt(var), _STEP_CLIP_M)
    out[:, k + 1] = count / window.shape[1]
    k += 2
    column = ranges[:, cols].T  # (N, rings)
    there = np.isfinite(column)
    out[:, k : k + n_rings] = np.where(there, np.clip(column - r0[:, None], -_STEP_CLIP_M, _STEP_CLIP_M),
                                       _STEP_CLIP_M)
    out[:, k + n_rings : k + 2 * n_rings] = there
    if metric:
        _reference_metric(out, k + 2 * n_rings, ranges, np.asarray(scan.elevation_rad, np.float32), rows,
                         cols, r0, np.asarray(z, np.float32), step, lambda c, into: steps(at(c), into))
    if layer:
        _reference_layer(out, _n_features(n_rings, metric), ranges, rows, cols, r0, circular)
    return out


def _reference_layer(out: np.ndarray, k: int, ranges: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                    r0: np.ndarray, circular: bool) -> None:
    """The reference of the compiled loop (plain numpy)."""
    wide = max(LAYER_WINDOWS)
    padded = _padded(ranges, wide, circular)
    # NaN where there is no return: neither behind nor at it; column `wide` is the return itself
    step = _windows(padded, wide, rows, cols) - r0[:, None]
    with np.errstate(invalid="ignore"):
        far, same = step > _LAYER_FAR_M, np.abs(step) < _LAYER_SAME_M
    there = ~np.isnan(step)
    for w in LAYER_WINDOWS:
        inner = slice(wide - w, wide + w + 1)  # the return counts at its range and as there, not beside
        out[:, k] = np.count_nonzero(far[:, inner], axis=1) / (2 * w)
        out[:, k + 1] = (np.count_nonzero(same[:, inner], axis=1) - 1) / (2 * w)
        out[:, k + 2] = (np.count_nonzero(there[:, inner], axis=1) - 1) / (2 * w)
        k += 3
    n = _LAYER_RING_WINDOW
    sides = np.r_[wide - n : wide, wide + 1 : wide + n + 1]  # the return's column itself is left out
    beside = np.concatenate([_windows(padded, wide, rows + d, cols)[:, sides] for d in (-1, 1)], axis=1)
    beside -= r0[:, None]
    with np.errstate(invalid="ignore"):
        out[:, k] = np.count_nonzero(beside > _LAYER_FAR_M, axis=1) / (4 * n)
        out[:, k + 1] = np.count_nonzero(np.abs(beside) < _LAYER_SAME_M, axis=1) / (4 * n)
    # the farthest return of the widest window behind the return (the return itself at 0)
    out[:, k + 2] = np.minimum(np.fmax.reduce(step, axis=1), _STEP_CLIP_M)


def _reference_metric(out: np.ndarray, k: int, ranges: np.ndarray, elevation: np.ndarray, rows: np.ndarray,
                     cols: np.ndarray, r0: np.ndarray, z: np.ndarray, step: float,
                     steps_to: Callable[[np.ndarray, int], None]) -> None:
    """The reference of the compiled loop (plain numpy)."""
    n_rings, n_cols = ranges.shape
    # the arc a column spans at the return's horizontal distance (at least at 5 cm)
    arc = np.maximum(r0 * np.cos(elevation[rows]), 0.05) * np.float32(step)
    for d in LATERAL_OFFSETS_M:
        offset = np.clip(np.rint(d / arc), 1, n_cols // 4).astype(np.int64)
        for sign in (-1, 1):
            steps_to(cols + sign * offset, k)
            k += 2
    # the run along the ring: neighbours closer in range than _RUN_STEP_M continue it (not across the
    # ends of a circular ring: a run that long is wider than any width the features tell apart)
    with np.errstate(invalid="ignore"):
        breaks = ~(np.abs(ranges[:, 1:] - ranges[:, :-1]) < _RUN_STEP_M)  # between column j and j + 1
    j = np.arange(n_cols - 1)
    after = np.minimum.accumulate(np.where(breaks, j, n_cols - 1)[:, ::-1], axis=1)[:, ::-1]
    after = np.concatenate([after, np.full((n_rings, 1), n_cols - 1)], axis=1)
    before = np.maximum.accumulate(np.where(breaks, j, -1), axis=1)
    before = np.concatenate([np.full((n_rings, 1), -1), before], axis=1)
    left, right = cols - (before[rows, cols] + 1), after[rows, cols] - cols
    out[:, k] = np.minimum(left * arc, _STEP_CLIP_M)
    out[:, k + 1] = np.minimum(right * arc, _STEP_CLIP_M)
    out[:, k + 2] = np.minimum((left + right + 1) * arc, _STEP_CLIP_M)
    k += 3
    # the rings of the column that meet the same object: their heights (from the return's own, by the
    # elevations), their share, and whether a ring above the highest passes over the object
    column = ranges[:, cols].T  # (N, rings)
    with np.errstate(invalid="ignore"):
        same = np.abs(column - r0[:, None]) < _SAME_OBJECT_M
    sin = np.sin(elevation)
    rise = np.where(np.isfinite(column), column, 0.0) * sin[None, :] - (r0 * sin[rows])[:, None]
    heights = z[:, None] + rise
    out[:, k] = np.clip(np.where(same, heights, -np.inf).max(axis=1), -1.0, 3.0)
    out[:, k + 1] = np.clip(np.where(same, heights, np.inf).min(axis=1), -1.0, 3.0)
    out[:, k + 2] = same.sum(axis=1) / n_rings
    out[:, k + 3] = (n_rings - 1 - np.argmax(same[:, ::-1], axis=1)) < n_rings - 1


def _scans(seed: int) -> list[LidarScan]:
    """A trunk, a stem and a bush behind tall grass, the whole revolution and its front 900 columns
    (not circular), with holes: a run of NaN, scattered NaN and inf ranges."""
    rng = np.random.default_rng(seed)
    cylinders = (Cylinder(2.5, 0.8, 0.2, 2.0), Cylinder(0.9, -0.3, 0.06, 0.9), Cylinder(3.0, 0.0, 0.6, 2.0))
    grass = (GrassVolume(0.3, 2.3, -2.0, 2.0, 0.9, 1.0),)
    scan, _ = synthetic_scan_with_tags(rng, cylinders=cylinders, grass=grass)
    ranges = np.array(scan.ranges_m, dtype=np.float32)
    ranges[:, 40:47] = np.nan
    ranges[rng.random(ranges.shape) < 0.02] = np.nan
    ranges[rng.random(ranges.shape) < 0.005] = np.inf
    holed = dataclasses.replace(scan, ranges_m=ranges)
    front = np.asarray(scan.azimuth_rad)[:900]
    half = dataclasses.replace(holed, ranges_m=ranges[:, :900], azimuth_rad=front)
    return [scan, holed, half]


@pytest.mark.parametrize("seed", range(2))
def test_compiled_features_are_the_numpy_features(seed: int) -> None:
    cfg = DWAConfig()
    for scan in _scans(seed):
        rows, cols, xy, z = obstacle_cells(scan, cfg)
        solid = solid_returns(scan, rows, cols, cfg)
        assert rows.size > 100
        for metric, layer in ((False, False), (True, False), (True, True)):
            got = return_features(scan, rows, cols, solid, xy, z, metric, layer)
            want = _reference_features(scan, rows, cols, solid, xy, z, metric, layer)
            assert got.dtype == want.dtype == np.float32
            np.testing.assert_array_equal(got, want)


def test_cells_outside_the_scan_are_refused() -> None:
    """The compiled loop reads the scan at the given cells: a cell outside it is refused by name."""
    scan = _scans(0)[2]
    cfg = DWAConfig()
    rows, cols, xy, z = obstacle_cells(scan, cfg)
    solid = solid_returns(scan, rows, cols, cfg)
    def moved(a: np.ndarray, value: int) -> np.ndarray:
        b = a.copy()
        b[0] = value
        return b

    for bad_rows, bad_cols in ((rows, moved(cols, 900)), (moved(rows, -1), cols), (moved(rows, 16), cols),
                               (rows, moved(cols, -3)), (rows, cols[:-1])):
        with pytest.raises(ValueError, match="cells of the"):
            return_features(scan, bad_rows, bad_cols, solid, xy, z)
