"""The return tagger: which of a scan's obstacle returns lie on trees, bushes and rocks (not in the paper).

The planner's collision check treats every return between the ground and the robot's top as an
obstacle (:func:`~graspe.planner.geometry.obstacle_returns`), so tall grass and hanging leaves are walls
to it; the solid-returns test (:func:`~graspe.planner.geometry.solid_returns`) is a hand-made reading of
the scan that drops most scattered returns. ``graspe ceiling`` measures what a perfect split of the
returns into pliable and non-pliable would give the check (the FNR of the solid check, 0.11, falls
to 0.03 at the same margin). The tagger learns that split from the collection's ground-truth
``lidar_tags``: a small perceptron over a neighbourhood of each obstacle return in the organised scan,

- the return itself: range, height, horizontal distance, elevation, the solid test's verdict;
- its ring: the range steps to the returns 1, 2, 3, 5, 8 and 12 columns to each side (and whether
  they exist), and the spread and density of the returns within 6 columns;
- its column: the range step to the return of every ring (a curtain of leaves lets the lower beams
  through; a trunk stops all of them at the same range);
- with the metric features (the default; a tagger of the 63 ring features above alone reads and tags
  as before): the same neighbourhood at fixed lateral distances instead of fixed columns. A column is
  0.2 degrees, so 12 columns span 4 cm at 1 m and 42 cm at 10 m; near the robot, where a false mark
  blocks most, the ring features see a plant stem, a trunk and a leaf curtain all as a flat surface.
  The metric features are the range steps to the returns 0.05, 0.1, 0.2, 0.35 and 0.5 m to each side
  (and whether they exist), the width of the run of returns continuous with this one along its ring
  (to either side and in all, in metres), and of the rings in its column that meet the same object, the
  highest and lowest height, their share, and whether a ring above passes over it;
- with the layer features (the default of ``graspe train-tagger``; a tagger of the 90 features above
  reads and tags as before): where the return lies in range among the returns around it. A ray into
  tall grass returns from a random depth of it or passes through to what stands behind, so the returns
  of a bush behind grass are scattered among the grass's: no return lies behind them and several
  share their range, while most grass returns have returns behind them (:func:`_neighbourhoods`).
  Such returns are about one in a hundred non-pliable returns of a collection; ``TaggerConfig``'s
  ``behind_weight`` weighs them up in the loss (:func:`behind_vegetation` finds them by the ground
  truth), and a layered tagger's run of marks is counted in the return's layer, not side by side
  (:meth:`ReturnTagger.marks`).

Its features are a compiled loop over the returns (numba) and its products run in torch on the
caller's threads (a few thousand returns a scan); it trains in about three minutes on two cores
(:func:`train_tagger`). Its verdicts feed the geometric prior's tagged rows
(:class:`~graspe.fusion.prior.GeometryPriorParams` ``tagged``); the weights travel inside the model's
checkpoint (:class:`~graspe.fusion.model.TaggerBuffers`), so a checkpoint carries the tagger it was
trained with.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from graspe.atomic import write_atomic
from graspe.errors import ParameterError
from graspe.fusion.errors import TaggerError
from graspe.jit import kernel
from graspe.validation import require_positive, require_positive_int

if TYPE_CHECKING:
    from graspe.interfaces import LidarScan
    from graspe.planner.config import DWAConfig

__all__ = [
    "COLUMN_OFFSETS",
    "FEATURES",
    "FEATURE_COUNTS",
    "HIDDEN",
    "LATERAL_OFFSETS_M",
    "LAYERED_FEATURES",
    "LAYER_FEATURES",
    "LAYER_RUN_COLUMNS",
    "LAYER_WINDOWS",
    "METRIC_FEATURES",
    "RING_FEATURES",
    "TAGGER_FORMAT",
    "ReturnTagger",
    "TaggerConfig",
    "TaggerError",
    "behind_vegetation",
    "load_tagger",
    "return_features",
    "save_tagger",
    "tagger_targets",
    "train_tagger",
]

TAGGER_FORMAT = "graspe-return-tagger-1"
"""Format and feature version of a saved tagger (a change of :func:`return_features` bumps it)."""

COLUMN_OFFSETS: tuple[int, ...] = (1, 2, 3, 5, 8, 12)
"""Columns to each side whose range step is a feature."""

_WINDOW = 6  # columns to each side for the spread and density
RUN_COLUMNS = 2
"""Columns to each side of a return whose marks :attr:`ReturnTagger.min_neighbours` counts."""
LAYER_RUN_COLUMNS = 6
"""Columns to each side of a return, on its ring and the rings above and below, whose marks in its layer
:attr:`ReturnTagger.min_neighbours` counts for a tagger of the layer features."""
_LAYER_RUN_M = 0.3  # marked returns within this range of a return lie in its layer
_STEP_CLIP_M = 3.0  # range steps are clipped to +-3 m; a missing return counts as +3 m
HIDDEN: tuple[int, ...] = (64, 64)
"""Widths of the perceptron's hidden layers."""

_NON_OBSTACLE_NAMES = ("ground", "robot")


LATERAL_OFFSETS_M: tuple[float, ...] = (0.05, 0.1, 0.2, 0.35, 0.5)
"""Lateral distances to each side of a return whose range step is a metric feature [m]."""

_RUN_STEP_M = 0.15  # neighbours along a ring closer in range than this continue the return's run
_SAME_OBJECT_M = 0.3  # rings of the column within this range of the return meet the same object
METRIC_FEATURES = 4 * len(LATERAL_OFFSETS_M) + 3 + 4
"""The metric features' count (:func:`return_features` with ``metric``)."""


LAYER_WINDOWS: tuple[int, ...] = (6, 24)
"""Columns to each side of a return over which the layer features count its ring's returns."""
_LAYER_FAR_M = 0.15  # a neighbour this much farther in range lies behind the return
_LAYER_SAME_M = 0.05  # a neighbour within this range of the return lies in its layer
_LAYER_RING_WINDOW = 6  # columns to each side counted on the rings above and below
LAYER_FEATURES = 3 * len(LAYER_WINDOWS) + 2 + 1
"""The layer features' count (:func:`return_features` with ``layer``)."""


def _n_features(rings: int, metric: bool = True, layer: bool = False) -> int:
    return (5 + 4 * len(COLUMN_OFFSETS) + 2 + 2 * rings + (METRIC_FEATURES if metric else 0)
            + (LAYER_FEATURES if layer else 0))


FEATURES = _n_features(16)
"""Features of a return of a 16-ring scan (:func:`return_features`), the metric ones included."""
RING_FEATURES = _n_features(16, metric=False)
"""Features of a return of a 16-ring scan without the metric ones (the first taggers)."""
LAYERED_FEATURES = _n_features(16, layer=True)
"""Features of a return of a 16-ring scan with the metric and the layer ones."""
FEATURE_COUNTS: tuple[int, ...] = (RING_FEATURES, FEATURES, LAYERED_FEATURES)
"""The feature counts a tagger of a 16-ring scan may take: ring, metric, layer."""


def return_features(scan: LidarScan, rows: np.ndarray, cols: np.ndarray, solid: np.ndarray,
                    xy: np.ndarray, z: np.ndarray, metric: bool = True, layer: bool = False) -> np.ndarray:
    """``(N, F)`` float32 features of the returns at ``(rows, cols)`` (see the module docstring).

    The neighbourhoods are read by a compiled loop over the returns (:func:`graspe.jit.kernel`, without
    the interpreter lock), with numpy's arithmetic to the bit: float32 range steps, float64 spreads
    summed in numpy's pairwise order; the sines and cosines of the rings' elevations come from numpy.

    Args:
        scan: The organised scan.
        rows, cols: ``(N,)`` the returns' cells (:func:`~graspe.planner.geometry.obstacle_cells`).
        solid: ``(N,)`` the solid test's verdicts.
        xy, z: ``(N, 2)`` and ``(N,)`` the returns in the footprint frame [m].
        metric: Append the metric features (:data:`METRIC_FEATURES` columns after the ring ones,
            which are the same either way).
        layer: Append the layer features (:data:`LAYER_FEATURES` columns after the metric ones;
            needs ``metric``).

    Raises:
        ValueError: If ``layer`` is asked for without ``metric``, or a cell lies outside the scan.
    """
    if layer and not metric:
        raise ValueError("return_features: the layer features follow the metric ones; set metric")
    ranges = np.ascontiguousarray(scan.ranges_m, dtype=np.float32)
    n_rings = ranges.shape[0]
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    cols = np.ascontiguousarray(cols, dtype=np.int64)
    n = rows.size
    out = np.empty((n, _n_features(n_rings, metric, layer)), dtype=np.float32)
    if n == 0:
        return out
    if (rows.ndim != 1 or cols.shape != rows.shape or min(rows.min(), cols.min()) < 0
            or rows.max() >= n_rings or cols.max() >= ranges.shape[1]):  # the compiled loop indexes by them
        raise ValueError(f"return_features: expected rows and cols of one shape, cells of the "
                         f"{ranges.shape} scan (got rows {rows.min()}..{rows.max()}, cols "
                         f"{cols.min()}..{cols.max()}, shapes {rows.shape} and {cols.shape})")
    step, circular = scan.azimuth_step()
    elevation = np.ascontiguousarray(scan.elevation_rad, dtype=np.float32)
    out[:, 0] = ranges[rows, cols]
    out[:, 1] = z
    out[:, 2] = np.hypot(xy[:, 0], xy[:, 1])
    out[:, 3] = elevation[rows]
    out[:, 4] = solid
    _neighbourhoods(out, ranges, rows, cols, np.cos(elevation), np.sin(elevation),
                    np.ascontiguousarray(out[:, 1]), np.float32(step), bool(circular), metric, layer)
    return out


_COLUMN_OFFSETS = np.array(COLUMN_OFFSETS, dtype=np.int64)
_LATERAL_OFFSETS = np.array(LATERAL_OFFSETS_M, dtype=np.float32)  # as numpy divides them: float32
_LAYER_WINDOWS = np.array(LAYER_WINDOWS, dtype=np.int64)


@kernel
def _pairwise_sum(a: np.ndarray) -> Any:
    """numpy's ``add.reduce`` of a contiguous row of at most 128 values, in its order and precision
    (eight partial sums from eight values on)."""
    n = a.shape[0]
    if n < 8:
        res = a[0] if n else a.dtype.type(0)
        for i in range(1, n):
            res += a[i]
        return res
    r = a[:8].copy()
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += a[i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[i]
        i += 1
    return res


@kernel
def _at(ranges: np.ndarray, row: int, col: int, circular: bool) -> Any:
    """The range at ``(row, col)``: the column wraps round a circular ring; NaN off a ring's ends and
    off the first and last rings."""
    n_rings, n_cols = ranges.shape
    if row < 0 or row >= n_rings:
        return np.float32(np.nan)
    if circular:
        c = col + n_cols if col < 0 else (col - n_cols if col >= n_cols else col)
        return ranges[row, c] if 0 <= c < n_cols else ranges[row, col % n_cols]
    if col < 0 or col >= n_cols:
        return np.float32(np.nan)
    return ranges[row, col]


@kernel
def _step_to(out: np.ndarray, i: int, k: int, r: Any, r0: Any) -> None:
    """Columns ``k, k + 1`` of row ``i``: the range step from ``r0`` to ``r`` (clipped; +clip where
    there is no return) and whether there is one."""
    clip = np.float32(_STEP_CLIP_M)
    if np.isfinite(r):
        out[i, k] = min(max(r - r0, -clip), clip)
        out[i, k + 1] = 1.0
    else:
        out[i, k] = clip
        out[i, k + 1] = 0.0


@kernel
def _neighbourhoods(out: np.ndarray, ranges: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                    cos_el: np.ndarray, sin_el: np.ndarray, z: np.ndarray, step: Any, circular: bool,
                    metric: bool, layer: bool) -> None:
    """Columns 5 on of :func:`return_features`: the ring, column, metric and layer features.

    The metric features: the range steps at :data:`LATERAL_OFFSETS_M` to each side (the arc a column
    spans at the return's horizontal distance, at least at 5 cm, gives the columns); the run along the
    ring (neighbours closer in range than ``_RUN_STEP_M`` continue it, not across the ends of a circular
    ring: a run that long is wider than any width the features tell apart) to the left, to the right
    and in all [m]; of the rings of the column within ``_SAME_OBJECT_M`` of the return (the same
    object), the highest and lowest height (from the return's own, by the elevations), their share, and
    whether a ring above the highest passes over it.

    The layer features, where the return lies among the returns around it in range: a ray into tall
    grass returns from a random depth of it, or passes through to what stands behind, so the returns of
    a bush behind grass are the farthest of their neighbourhood and share one range, and the grass's
    have returns behind them. For each of :data:`LAYER_WINDOWS`: the shares of the window's columns on
    the ring whose returns lie behind the return (by ``_LAYER_FAR_M``), at its range (within
    ``_LAYER_SAME_M``), and that have a return at all (the return itself left out); then the shares
    behind it and at its range among the returns of the rings above and below within
    ``_LAYER_RING_WINDOW`` columns (the return's column left out); then how far behind it the farthest
    return of the widest window lies (clipped to 3 m)."""
    n_rings, n_cols = ranges.shape
    n = rows.shape[0]
    clip = np.float32(_STEP_CLIP_M)
    run_step = np.float32(_RUN_STEP_M)
    same_m = np.float32(_SAME_OBJECT_M)
    far_m, layer_same_m = np.float32(_LAYER_FAR_M), np.float32(_LAYER_SAME_M)
    # the runs along each ring: a break between columns j and j + 1 where the ranges differ by
    # run_step or more (or either is missing); first and last column of the run through each column
    start = np.empty((n_rings, n_cols), dtype=np.int64)
    end = np.empty((n_rings, n_cols), dtype=np.int64)
    if metric:
        for ring in range(n_rings):
            start[ring, 0] = 0
            for c in range(1, n_cols):
                joined = abs(ranges[ring, c] - ranges[ring, c - 1]) < run_step
                start[ring, c] = start[ring, c - 1] if joined else c
            end[ring, n_cols - 1] = n_cols - 1
            for c in range(n_cols - 2, -1, -1):
                joined = abs(ranges[ring, c + 1] - ranges[ring, c]) < run_step
                end[ring, c] = end[ring, c + 1] if joined else c
    window = np.empty(2 * _WINDOW + 1, dtype=np.float32)
    spread = np.empty(2 * _WINDOW + 1, dtype=np.float64)
    present = np.empty(2 * _WINDOW + 1, dtype=np.bool_)
    wide = _LAYER_WINDOWS.max()
    layer_steps = np.empty(2 * wide + 1, dtype=np.float32)
    for i in range(n):
        row, col = rows[i], cols[i]
        r0 = ranges[row, col]
        k = 5
        for o in _COLUMN_OFFSETS:
            _step_to(out, i, k, _at(ranges, row, col - o, circular), r0)
            _step_to(out, i, k + 2, _at(ranges, row, col + o, circular), r0)
            k += 4
        # the spread and density within _WINDOW columns
        count = 0
        for o in range(-_WINDOW, _WINDOW + 1):
            r = _at(ranges, row, col + o, circular)
            there = np.isfinite(r)
            window[o + _WINDOW] = r if there else np.float32(0.0)
            present[o + _WINDOW] = there
            count += there
        mean = np.float64(_pairwise_sum(window)) / max(count, 1)
        for o in range(2 * _WINDOW + 1):
            dev = np.float64(window[o]) - mean
            spread[o] = dev * dev if present[o] else 0.0
        out[i, k] = min(np.sqrt(_pairwise_sum(spread) / max(count, 1)), _STEP_CLIP_M)
        out[i, k + 1] = count / (2 * _WINDOW + 1)
        k += 2
        for ring in range(n_rings):
            r = ranges[ring, col]
            if np.isfinite(r):
                out[i, k + ring] = min(max(r - r0, -clip), clip)
                out[i, k + n_rings + ring] = 1.0
            else:
                out[i, k + ring] = clip
                out[i, k + n_rings + ring] = 0.0
        k += 2 * n_rings
        if not metric:
            continue
        arc = max(r0 * cos_el[row], np.float32(0.05)) * step
        for d in _LATERAL_OFFSETS:
            offset = np.int64(min(max(np.rint(d / arc), np.float32(1)), np.float32(n_cols // 4)))
            _step_to(out, i, k, _at(ranges, row, col - offset, circular), r0)
            _step_to(out, i, k + 2, _at(ranges, row, col + offset, circular), r0)
            k += 4
        left, right = col - start[row, col], end[row, col] - col
        out[i, k] = min(left * np.float64(arc), _STEP_CLIP_M)
        out[i, k + 1] = min(right * np.float64(arc), _STEP_CLIP_M)
        out[i, k + 2] = min((left + right + 1) * np.float64(arc), _STEP_CLIP_M)
        k += 3
        base = r0 * sin_el[row]
        top, bottom, same, highest = -np.inf, np.inf, 0, -1
        for ring in range(n_rings):
            r = ranges[ring, col]
            if abs(r - r0) < same_m:
                height = z[i] + ((r if np.isfinite(r) else np.float32(0.0)) * sin_el[ring] - base)
                top, bottom = max(top, height), min(bottom, height)
                same += 1
                highest = ring
        out[i, k] = min(max(top, -1.0), 3.0)
        out[i, k + 1] = min(max(bottom, -1.0), 3.0)
        out[i, k + 2] = same / n_rings
        out[i, k + 3] = 1.0 if 0 <= highest < n_rings - 1 else 0.0
        k += 4
        if not layer:
            continue
        for o in range(-wide, wide + 1):
            layer_steps[o + wide] = _at(ranges, row, col + o, circular) - r0
        for w in _LAYER_WINDOWS:
            far, level, there = 0, 0, 0
            for o in range(wide - w, wide + w + 1):
                s = layer_steps[o]
                far += s > far_m
                level += abs(s) < layer_same_m
                there += not np.isnan(s)
            out[i, k] = far / (2 * w)
            out[i, k + 1] = (level - 1) / (2 * w)
            out[i, k + 2] = (there - 1) / (2 * w)
            k += 3
        far, level = 0, 0
        for d in (-1, 1):
            for o in range(-_LAYER_RING_WINDOW, _LAYER_RING_WINDOW + 1):
                if o != 0:
                    s = _at(ranges, row + d, col + o, circular) - r0
                    far += s > far_m
                    level += abs(s) < layer_same_m
        out[i, k] = far / (4 * _LAYER_RING_WINDOW)
        out[i, k + 1] = level / (4 * _LAYER_RING_WINDOW)
        farthest = np.float32(np.nan)
        for o in range(2 * wide + 1):
            s = layer_steps[o]
            if not np.isnan(s) and (np.isnan(farthest) or s > farthest):
                farthest = s
        out[i, k + 2] = min(farthest, clip)


def _padded(ranges: np.ndarray, w: int, circular: bool) -> np.ndarray:
    """``ranges`` with ``w`` columns more on each side (the ring's other end where it is circular, NaN
    where not) and a NaN ring below the first and above the last: ring r, column c at r + 1, c + w."""
    cols = ((0, 0), (w, w))
    inner = np.pad(ranges, cols, mode="wrap") if circular else np.pad(ranges, cols, constant_values=np.nan)
    return np.pad(inner, ((1, 1), (0, 0)), constant_values=np.nan)


def _windows(padded: np.ndarray, w: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``(N, 2 w + 1)`` the ranges of the columns ``-w .. w`` about ``(rows, cols)`` (rings of the
    unpadded scan, -1 and its ring count allowed) in a scan :func:`_padded` by ``w``."""
    view = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1, axis=1)
    out: np.ndarray = view[rows + 1, cols]
    return out


@dataclass(frozen=True, eq=False)
class ReturnTagger:
    """The trained perceptron: standardisation, then ``len(HIDDEN)`` ReLU layers and a logistic output.

    Attributes:
        mean, std: ``(F,)`` feature standardisation.
        weights: ``(in, out)`` matrices, one per layer. biases: ``(out,)`` vectors.
        threshold: Probability from which a return counts as non-pliable.
        min_neighbours: A return counts only if at least this many of the returns within
            :data:`RUN_COLUMNS` columns to either side on its ring count too (a trunk, a bush or a
            rock shows as a run of returns; a lone false mark in grass is enough to block a
            candidate's footprint, and most false marks are lone).
        report: What training measured (plain JSON types).

    Two taggers are equal when their arrays are (:meth:`digest`), whatever their reports.
    """

    mean: np.ndarray
    std: np.ndarray
    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    threshold: float = 0.5
    min_neighbours: int = 0
    report: dict[str, Any] = dataclasses.field(default_factory=dict, compare=False)
    # The last scan's tags (tag_returns): in a planning cycle the prior and the planner's distance
    # term tag the same scan's same returns, one after the other on the same thread.
    _last: list[Any] = dataclasses.field(default_factory=list, init=False, compare=False, repr=False)

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_last": []}  # pickle restores the dict as it is (frozen or not)

    def __post_init__(self) -> None:
        f = int(np.asarray(self.mean).size)
        shapes = [np.asarray(w).shape for w in self.weights]
        expected = list(zip([f, *HIDDEN], [*HIDDEN, 1], strict=True))
        if shapes != expected or [np.asarray(b).shape for b in self.biases] != [(o,) for _, o in expected]:
            raise ValueError(f"ReturnTagger: layer shapes {shapes} do not fit {f} features and hidden "
                             f"{HIDDEN}")
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"ReturnTagger.threshold: expected a probability in (0, 1), "
                             f"got {self.threshold}")
        if not 0 <= int(self.min_neighbours) <= 2 * RUN_COLUMNS:
            raise ValueError(f"ReturnTagger.min_neighbours: expected 0 to {2 * RUN_COLUMNS}, "
                             f"got {self.min_neighbours}")
        # stored as float32: the tagger read back from a file decides as the one written
        object.__setattr__(self, "threshold", float(np.float32(self.threshold)))
        object.__setattr__(self, "min_neighbours", int(self.min_neighbours))
        for name in ("mean", "std"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float32))
        object.__setattr__(self, "weights", tuple(np.asarray(w, np.float32) for w in self.weights))
        object.__setattr__(self, "biases", tuple(np.asarray(b, np.float32) for b in self.biases))

    @property
    def features(self) -> int:
        """F, the features it takes."""
        return int(self.mean.size)

    def feature_set(self, scan: LidarScan) -> tuple[bool, bool]:
        """``(metric, layer)``: whether it takes the metric and the layer features of
        :func:`return_features` for ``scan``.

        Raises:
            ValueError: If it takes none of the counts of features for the scan's rings.
        """
        rings = int(np.asarray(scan.ranges_m).shape[0])
        kinds = ((False, False), (True, False), (True, True))
        sets = {_n_features(rings, m, lay): (m, lay) for m, lay in kinds}
        if self.features not in sets:
            raise ValueError(f"ReturnTagger: takes {self.features} features; for a scan of {rings} rings "
                             f"this code computes {', '.join(map(str, sorted(sets)))} (ring, metric, layer)")
        return sets[self.features]

    def logits(self, features: np.ndarray) -> np.ndarray:
        """``(N,)`` log-odds of non-pliable for ``(N, F)`` features.

        The products run in torch, on the caller's torch threads: numpy's BLAS would start a thread
        pool of its own beside torch's, and on a planner's side thread or in a sweep's workers the
        two pools fight over the cores (a scenario sweep ran at a third of its speed).
        """
        import torch

        x = torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32))
        mean, std, *layers = self._tensors()
        with torch.inference_mode():
            h = (x - mean) / std
            for i in range(0, len(layers) - 2, 2):
                h = torch.relu(torch.addmm(layers[i + 1], h, layers[i]))
            return torch.addmm(layers[-1], h, layers[-2])[:, 0].numpy()

    def _tensors(self) -> list[Any]:
        """The arrays as tensors sharing their memory: mean, std, then each layer's weight and bias."""
        cached = self.__dict__.get("_torch")
        if cached is None:
            import torch

            cached = [torch.from_numpy(self.mean), torch.from_numpy(self.std)]
            for w, b in zip(self.weights, self.biases, strict=True):
                cached += [torch.from_numpy(w), torch.from_numpy(b)]
            object.__setattr__(self, "_torch", cached)
        return cached

    def marks(self, logits: np.ndarray, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int],
              circular: bool, threshold: float | None = None,
              min_neighbours: int | None = None, ranges: np.ndarray | None = None) -> np.ndarray:
        """``(N,)`` bool: the returns at ``(rows, cols)`` of a scan of ``shape`` whose ``logits`` reach
        the threshold and that have ``min_neighbours`` such returns beside them (:attr:`threshold` and
        :attr:`min_neighbours` unless given).

        Beside them: within :data:`RUN_COLUMNS` columns on the return's ring; with the scan's
        ``ranges`` (a tagger of the layer features is given them), in the return's layer: within
        :data:`LAYER_RUN_COLUMNS` columns on its ring and the rings above and below, within
        ``_LAYER_RUN_M`` of its range. The rays that reach a bush through grass are scattered among
        those the grass stops, so its returns are seldom side by side.
        """
        p = self.threshold if threshold is None else float(threshold)
        need = self.min_neighbours if min_neighbours is None else int(min_neighbours)
        marked = np.asarray(logits) >= math.log(p / (1.0 - p))
        if need <= 0 or marked.size == 0:
            return marked
        grid = np.zeros(shape, dtype=bool)
        grid[rows[marked], cols[marked]] = True
        if ranges is not None:
            marked_ranges = np.where(grid, np.asarray(ranges, np.float32), np.float32(np.nan))
            padded = _padded(marked_ranges, LAYER_RUN_COLUMNS, circular)
            got = np.concatenate([_windows(padded, LAYER_RUN_COLUMNS, rows + d, cols) for d in (-1, 0, 1)],
                                 axis=1)
            with np.errstate(invalid="ignore"):  # unmarked neighbours are NaN
                near = np.abs(got - marked_ranges[rows, cols][:, None]) < _LAYER_RUN_M
            # a marked return counts itself once
            return marked & (np.count_nonzero(near, axis=1) - 1 >= need)
        count = np.zeros(rows.size, dtype=np.int64)
        for o in range(-RUN_COLUMNS, RUN_COLUMNS + 1):
            if o == 0:
                continue
            c = cols + o
            if circular:
                count += grid[rows, c % shape[1]]
            else:
                inside = (c >= 0) & (c < shape[1])
                count[inside] += grid[rows[inside], c[inside]]
        return marked & (count >= need)

    def tag_scan(self, scan: LidarScan, config: DWAConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(xy (N, 2), solid (N,), non_pliable (N,))`` of the scan's obstacle returns
        (:func:`~graspe.planner.geometry.obstacle_returns`' points and solid verdicts, and the tags)."""
        xy, solid, marks = self.tag_scan_levels(scan, config)
        return xy, solid, marks[0]

    def tag_scan_levels(self, scan: LidarScan, config: DWAConfig,
                        levels: tuple[float, ...] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`tag_scan`, with the tags at the tagger's threshold and then at each of ``levels``
        (other thresholds, the same run cleaning) as ``(1 + L, N)`` bool: one pass of the perceptron."""
        xy, _, solid, marks = self.tag_scan_heights(scan, config, levels)
        return xy, solid, marks

    def tag_scan_heights(self, scan: LidarScan, config: DWAConfig, levels: tuple[float, ...] = ()
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`tag_scan_levels`, with the returns' heights [m] ``(N,)`` after their xy."""
        from graspe.planner.geometry import obstacle_cells, solid_returns

        rows, cols, xy, z = obstacle_cells(scan, config)
        solid = solid_returns(scan, rows, cols, config)
        return xy, z, solid, self.tag_returns(scan, rows, cols, xy, z, solid, levels)

    def tag_returns(self, scan: LidarScan, rows: np.ndarray, cols: np.ndarray, xy: np.ndarray,
                    z: np.ndarray, solid: np.ndarray, levels: tuple[float, ...] = ()) -> np.ndarray:
        """``(1 + L, N)`` bool tags of the obstacle returns at ``(rows, cols)`` of ``scan``
        (:func:`~graspe.planner.geometry.obstacle_cells`' cells, ``xy`` and heights ``z``, and their solid
        verdicts), at the tagger's threshold and then at each of ``levels``. The same call again for
        the same scan object gives the same (read-only) array without recomputing it."""
        levels = tuple(float(v) for v in levels)
        given = (rows, cols, xy, z, solid)
        last = self._last[0] if self._last else None
        if (last is not None and last[0] is scan and last[1] == levels
                and all(np.array_equal(a, b) for a, b in zip(last[2], given, strict=True))):
            out: np.ndarray = last[3]
            return out
        metric, layer = self.feature_set(scan)
        logits = self.logits(return_features(scan, rows, cols, solid, xy, z, metric, layer))
        shape = np.asarray(scan.ranges_m).shape
        grid, circular = (shape[0], shape[1]), scan.azimuth_step()[1]
        layered = np.asarray(scan.ranges_m) if layer else None
        marks = [self.marks(logits, rows, cols, grid, circular, p, ranges=layered) for p in (None, *levels)]
        out = np.stack(marks).reshape(len(marks), rows.size)
        out.setflags(write=False)
        self._last[:] = [(scan, levels, tuple(np.array(a) for a in given), out)]
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays by name (as stored in a file or in :class:`TaggerBuffers`)."""
        out = {"mean": self.mean, "std": self.std, "threshold": np.array(self.threshold, np.float32),
               "min_neighbours": np.array(self.min_neighbours, np.float32)}
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            out[f"w{i}"], out[f"b{i}"] = w, b
        return out

    @classmethod
    def from_arrays(cls, d: Any, report: dict[str, Any] | None = None) -> ReturnTagger:
        """The tagger of :meth:`arrays`' form (numpy arrays or tensors)."""
        def arr(k: str) -> np.ndarray:
            v = d[k]
            return np.asarray(v.detach().cpu().numpy() if hasattr(v, "detach") else v, np.float32)

        layers = len(HIDDEN) + 1
        return cls(arr("mean"), arr("std"), tuple(arr(f"w{i}") for i in range(layers)),
                   tuple(arr(f"b{i}") for i in range(layers)), float(arr("threshold")),
                   round(float(arr("min_neighbours"))), report or {})

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ReturnTagger) and self.digest() == other.digest()

    def __hash__(self) -> int:
        return hash(self.digest())

    def digest(self) -> str:
        """A short hash of the weights (cache keys)."""
        h = hashlib.sha256()
        for k, v in sorted(self.arrays().items()):
            h.update(k.encode())
            h.update(np.ascontiguousarray(v, np.float32).tobytes())
        return h.hexdigest()[:16]


def save_tagger(path: str | os.PathLike[str], tagger: ReturnTagger) -> Path:
    """Write ``tagger`` to ``path`` (an ``.npz``) atomically."""
    import json

    arrays: dict[str, Any] = {**tagger.arrays(), "format": np.array(TAGGER_FORMAT),
              "report": np.array(json.dumps(tagger.report, sort_keys=True))}
    return write_atomic(Path(path), lambda f: np.savez(f, **arrays))


def load_tagger(path: str | os.PathLike[str]) -> ReturnTagger:
    """Read a tagger written by :func:`save_tagger`.

    Raises:
        TaggerError: If the file is missing, unreadable, of another format, or malformed.
    """
    import json

    path = Path(path)
    if not path.is_file():
        raise TaggerError(path, "no such file")
    try:
        with np.load(path, allow_pickle=False) as npz:
            d = {k: np.asarray(npz[k]) for k in npz.files}
    except Exception as exc:
        raise TaggerError(path, f"not a readable .npz ({type(exc).__name__}: {exc})") from exc
    fmt = str(d.get("format", ""))
    if fmt != TAGGER_FORMAT:
        raise TaggerError(path, f"format {fmt!r}, this code reads {TAGGER_FORMAT!r}; retrain it "
                                "(graspe train-tagger)")
    try:
        report = json.loads(str(d.get("report", "{}")))
        tagger = ReturnTagger.from_arrays(d, report)
    except (KeyError, ValueError, TypeError) as exc:
        raise TaggerError(path, f"malformed ({exc})") from exc
    if tagger.features not in FEATURE_COUNTS:
        raise TaggerError(path, f"takes {tagger.features} features, this code computes {LAYERED_FEATURES} "
                                f"({FEATURES} without the layer ones, {RING_FEATURES} without the metric "
                                "ones)")
    return tagger


def tagger_targets(tags: np.ndarray, names: tuple[str, ...], pliable: tuple[int, ...]) -> tuple[np.ndarray,
                                                                                                np.ndarray]:
    """``(target, usable)`` of ground-truth return tags: 1 for a non-pliable obstacle class (neither
    pliable nor ground nor the robot), 0 for pliable vegetation and the ground; returns of the robot
    itself and missing ones are not usable."""
    tags = np.asarray(tags)
    codes = np.arange(len(names))
    obstacle = np.array([n not in _NON_OBSTACLE_NAMES and c not in pliable for c, n in zip(codes, names,
                                                                                        strict=True)])
    robot = np.array([n == "robot" for n in names])
    valid = (tags >= 0) & (tags < len(names))
    safe = np.where(valid, tags, 0)
    return obstacle[safe] & valid, valid & ~robot[safe]


BEHIND_WINDOW = 6
"""Columns to each side on its ring among which :func:`behind_vegetation` looks for vegetation."""
BEHIND_MIN = 3
"""Nearer pliable returns among them that put a return behind vegetation."""


def behind_vegetation(scan: LidarScan, tags: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                      pliable: tuple[int, ...]) -> np.ndarray:
    """``(N,)`` bool: whether the returns at ``(rows, cols)`` lie behind pliable vegetation by the
    ground truth ``tags`` of the scan's cells: at least :data:`BEHIND_MIN` of the
    :data:`BEHIND_WINDOW` columns to each side on the return's ring hold pliable returns (codes
    ``pliable``) nearer than it by more than ``_LAYER_FAR_M`` (0.15 m): the rays beside it stopped in
    grass or leaves, its own passed through."""
    ranges = np.asarray(scan.ranges_m, dtype=np.float32)
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    vegetation = np.where(np.isin(np.asarray(tags), np.asarray(pliable)), ranges, np.float32(np.nan))
    win = _windows(_padded(vegetation, BEHIND_WINDOW, scan.azimuth_step()[1]), BEHIND_WINDOW, rows, cols)
    with np.errstate(invalid="ignore"):  # the return's own column is never nearer than itself
        nearer = win < ranges[rows, cols][:, None] - _LAYER_FAR_M
    out: np.ndarray = np.count_nonzero(nearer, axis=1) >= BEHIND_MIN
    return out


@dataclass(frozen=True)
class TaggerConfig:
    """Training of the tagger.

    Attributes:
        epochs: Passes over the sampled returns.
        returns_per_scan: At most this many obstacle returns drawn from each training scan (all of
            each validation and test scan are scored).
        lr: Adam's learning rate. batch: returns per step.
        seed: Sampling, initialisation and order.
        threshold: Probability from which a return counts as non-pliable (0.9).
        min_neighbours: Marked returns it needs beside it to count (:class:`ReturnTagger`; 2).
        metric: Learn from the metric features too (:func:`return_features`; ``False``: the ring
            features alone, as the first taggers, ``scenarios/models/tagger.npz`` among them).
        layer: Learn from the layer features too (needs ``metric``; ``False``: as the taggers
            before them, ``scenarios/models/tagger-metric.npz`` among them).
        behind_weight: Weight in the loss of the non-pliable returns behind pliable vegetation
            (:func:`behind_vegetation`; 1: as every other return). They are about one in a hundred
            non-pliable returns of a collection, and where the robot stands in tall grass they are
            all it sees of a bush behind it.
    """

    epochs: int = 8
    returns_per_scan: int = 512
    lr: float = 2e-3
    batch: int = 4096
    seed: int = 0
    threshold: float = 0.9
    min_neighbours: int = 2
    metric: bool = True
    layer: bool = True
    behind_weight: float = 1.0

    def __post_init__(self) -> None:
        require_positive("TaggerConfig", "behind_weight", self.behind_weight)
        if self.layer and not self.metric:
            raise ParameterError("TaggerConfig", "layer", self.layer,
                                 "the layer features follow the metric ones; set metric too")
        require_positive_int("TaggerConfig", "epochs", self.epochs)
        require_positive_int("TaggerConfig", "returns_per_scan", self.returns_per_scan)
        require_positive_int("TaggerConfig", "batch", self.batch)
        require_positive("TaggerConfig", "lr", self.lr)
        if not 0.0 < self.threshold < 1.0:
            raise ParameterError("TaggerConfig", "threshold", self.threshold,
                                 "expected a probability in (0, 1)")
        if not 0 <= self.min_neighbours <= 2 * RUN_COLUMNS:
            raise ParameterError("TaggerConfig", "min_neighbours", self.min_neighbours,
                                 f"expected 0 to {2 * RUN_COLUMNS}")


@dataclass(frozen=True)
class _ScanReturns:
    """One observation's obstacle returns, with what scoring the check on it needs."""

    features: np.ndarray
    target: np.ndarray
    usable: np.ndarray
    behind: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    shape: tuple[int, int]
    circular: bool
    xy: np.ndarray
    candidates: np.ndarray
    trajectories: np.ndarray
    labels: np.ndarray
    condition: int
    layer_ranges: np.ndarray | None  # the scan's ranges, for a layered tagger's marks


def _split_returns(data_dir: Path, split: str, per_scan: int | None, rng: np.random.Generator | None,
                   progress: bool, metric: bool = True, layer: bool = False) -> Iterator[_ScanReturns]:
    """The obstacle returns of each observation of ``split`` that has a scan (a random ``per_scan``
    of them when given), with the metric features when ``metric`` and the layer ones when ``layer``."""
    from tqdm import tqdm

    from graspe.fusion.dataset import LidarTagNames, iter_shards, observation_from_record, read_manifest
    from graspe.fusion.errors import DatasetError
    from graspe.planner.config import DWAConfig
    from graspe.planner.geometry import obstacle_cells, predict_trajectory, solid_returns

    config = DWAConfig()
    shards = read_manifest(data_dir).shards
    total = sum(int(s.splits.get(split, {}).get("observations", 0)) for s in shards)
    with tqdm(total=total, desc=f"returns {split}", unit="obs", disable=not progress, file=sys.stderr) as bar:
        for part in iter_shards(data_dir, (split,)):
            names = LidarTagNames.from_meta(part.meta)
            if part.lidar_tags is None or names is None:
                raise DatasetError(part.sources[0] if part.sources else data_dir, "lidar_tags",
                                   "the tagger learns from the ground-truth lidar_tags (collected by this "
                                   "version of graspe collect)")
            for row in range(len(part)):
                bar.update(1)
                scan = observation_from_record(part, row).lidar
                if scan is None:
                    continue
                rows, cols, xy, z = obstacle_cells(scan, config)
                if per_scan is not None and rows.size > per_scan:
                    assert rng is not None
                    pick = np.sort(rng.choice(rows.size, per_scan, replace=False))
                    rows, cols, xy, z = rows[pick], cols[pick], xy[pick], z[pick]
                solid = solid_returns(scan, rows, cols, config)
                target, usable = tagger_targets(part.lidar_tags[row][rows, cols], names.names, names.pliable)
                behind = target & behind_vegetation(scan, part.lidar_tags[row], rows, cols, names.pliable)
                features = return_features(scan, rows, cols, solid, xy, z, metric, layer)
                r, c = np.asarray(scan.ranges_m).shape
                cand = part.candidates[row].astype(np.float64)
                times = np.arange(1, part.labels.shape[2] + 1) * float(part.meta.step_dt_s)
                yield _ScanReturns(features, target, usable, behind, rows, cols, (r, c),
                                   scan.azimuth_step()[1], xy, cand, predict_trajectory(cand, times),
                                   part.labels[row], int(part.condition[row]),
                                   np.asarray(scan.ranges_m) if layer else None)


def _check_rates(scans: list[_ScanReturns], obstacle: list[np.ndarray]) -> dict[str, Any]:
    """FPR, FNR and ROC areas of the planner's collision check given, per observation, the returns
    that ``obstacle`` marks (scored as :func:`~graspe.fusion.evaluate.lidar_reference` scores it)."""
    from graspe.fusion.evaluate import collision_check_scores, evaluate_predictions
    from graspe.params import PlannerParams
    from graspe.planner.config import DWAConfig

    config = DWAConfig()
    scores = [collision_check_scores(s.trajectories, s.xy[keep], config, s.candidates[:, 0],
                                     s.labels.shape[1]) for s, keep in zip(scans, obstacle, strict=True)]
    rates = evaluate_predictions(np.stack(scores), np.stack([s.labels for s in scans]),
                                 np.array([s.condition for s in scans]), PlannerParams().e_th)
    keys = ("fpr", "fnr", "samples", "auc", "auc_within_observation")
    return {k: rates.get(k) for k in keys}


def _point_rates(predicted: np.ndarray, target: np.ndarray) -> dict[str, Any]:
    tp = int((predicted & target).sum())
    fp = int((predicted & ~target).sum())
    fn = int((~predicted & target).sum())
    return {
        "returns": int(target.size),
        "non_pliable": int(target.sum()),
        "accuracy": float((predicted == target).mean()) if target.size else None,
        "precision": tp / (tp + fp) if tp + fp else None,
        "recall": tp / (tp + fn) if tp + fn else None,
    }


def _behind_recall(tagger: ReturnTagger, scans: list[_ScanReturns],
                   logits: list[np.ndarray]) -> dict[str, Any]:
    """How many non-pliable returns of ``scans`` lie behind vegetation, and the share the tagger marks."""
    behind = np.concatenate([s.behind & s.usable for s in scans])
    marked = np.concatenate([tagger.marks(lg, s.rows, s.cols, s.shape, s.circular, ranges=s.layer_ranges)
                             & s.usable for lg, s in zip(logits, scans, strict=True)])
    n = int(behind.sum())
    return {"returns": n, "recall": float((marked & behind).sum() / n) if n else None}


def _tagger_rates(tagger: ReturnTagger, scans: list[_ScanReturns], logits: list[np.ndarray],
                  target: np.ndarray, threshold: float | None = None,
                  min_neighbours: int | None = None) -> dict[str, Any]:
    """The tagger's point rates against ``target`` (the usable returns' targets of ``scans`` in order)
    and its check's rates on ``scans`` (its own settings unless given)."""
    marked = [tagger.marks(lg, s.rows, s.cols, s.shape, s.circular, threshold, min_neighbours, s.layer_ranges)
              for lg, s in zip(logits, scans, strict=True)]
    e = _point_rates(np.concatenate([m[s.usable] for m, s in zip(marked, scans, strict=True)]), target)
    e["check"] = _check_rates(scans, marked)
    return e


def train_tagger(data_dir: str | os.PathLike[str], config: TaggerConfig | None = None,
                 progress: bool = True, threads: int | None = None) -> ReturnTagger:
    """Train a tagger on the ``train`` split's obstacle returns; its report scores every return of
    the ``val`` and ``test`` splits (accuracy, precision and recall of non-pliable, and the FPR and
    FNR of the planner's collision check given the marked returns), with the solid test's verdict
    and every return as references, and on ``val`` a few other thresholds and ``min_neighbours``.

    Raises:
        DatasetError: If the train split is empty or a shard has no ``lidar_tags``.
    """
    import torch
    from torch import nn

    from graspe.fusion.errors import DatasetError

    cfg = config or TaggerConfig()
    data_dir = Path(data_dir)
    rng = np.random.default_rng(cfg.seed)
    xs, ys, bs = [], [], []
    for s in _split_returns(data_dir, "train", cfg.returns_per_scan, rng, progress, cfg.metric, cfg.layer):
        xs.append(s.features[s.usable])
        ys.append(s.target[s.usable])
        bs.append(s.behind[s.usable])
    if not xs or not sum(len(y) for y in ys):
        raise DatasetError(data_dir, "split", "no obstacle returns in the train split")
    x = np.concatenate(xs)
    y = np.concatenate(ys).astype(np.float32)
    behind = np.concatenate(bs)
    mean = x.mean(axis=0)
    std = np.maximum(x.std(axis=0), 1e-3).astype(np.float32)
    if threads is not None:
        torch.set_num_threads(int(threads))
    gen = torch.Generator().manual_seed(cfg.seed)
    widths = [x.shape[1], *HIDDEN, 1]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(widths)):
        lin = nn.Linear(a, b)
        with torch.no_grad():  # He-uniform from the run's own generator
            lin.weight.uniform_(-math.sqrt(6.0 / a), math.sqrt(6.0 / a), generator=gen)
            lin.bias.zero_()
        layers.append(lin)
        if i < len(widths) - 2:
            layers.append(nn.ReLU())
    net = nn.Sequential(*layers)
    xt = torch.from_numpy((x - mean) / std)
    yt = torch.from_numpy(y)
    pos = float(y.mean())
    loss_fn = nn.BCEWithLogitsLoss()
    weight = None if cfg.behind_weight == 1.0 else torch.from_numpy(
        np.where(behind, np.float32(cfg.behind_weight), np.float32(1.0)))
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    steps = -(-len(yt) // cfg.batch)
    history = []
    from tqdm import tqdm

    for epoch in range(cfg.epochs):
        order = torch.randperm(len(yt), generator=gen)
        total = 0.0
        for s in tqdm(range(steps), desc=f"tagger epoch {epoch + 1}/{cfg.epochs}", disable=not progress,
                      file=sys.stderr, leave=False):
            lr = cfg.lr * 0.5 * (1.0 + math.cos(math.pi * (epoch * steps + s) / (cfg.epochs * steps)))
            for g in opt.param_groups:
                g["lr"] = lr
            idx = order[s * cfg.batch : (s + 1) * cfg.batch]
            opt.zero_grad(set_to_none=True)
            if weight is None:
                loss = loss_fn(net(xt[idx])[:, 0], yt[idx])
            else:
                w = weight[idx]
                loss = nn.functional.binary_cross_entropy_with_logits(net(xt[idx])[:, 0], yt[idx], weight=w,
                                                                      reduction="sum") / w.sum()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        history.append({"epoch": epoch + 1, "train_loss": total / len(yt)})
    linears = [m for m in net if isinstance(m, nn.Linear)]
    tagger = ReturnTagger(mean, std, tuple(m.weight.detach().numpy().T.copy() for m in linears),
                          tuple(m.bias.detach().numpy().copy() for m in linears), cfg.threshold,
                          cfg.min_neighbours)
    report: dict[str, Any] = {
        "config": dataclasses.asdict(cfg),
        "train_returns": len(y),
        "train_non_pliable_fraction": pos,
        "train_behind_vegetation": int(behind.sum()),
        "history": history,
    }
    for split in ("val", "test"):
        scans = list(_split_returns(data_dir, split, None, None, progress, cfg.metric, cfg.layer))
        if not scans:
            continue
        t = np.concatenate([s.target[s.usable] for s in scans])
        logits = [tagger.logits(s.features) for s in scans]
        entry: dict[str, Any] = {"solid_test": _point_rates(np.concatenate([s.features[s.usable, 4] > 0.5
                                                                           for s in scans]), t)}
        entry["solid_test"]["check"] = _check_rates(scans, [s.features[:, 4] > 0.5 for s in scans])
        entry["every_return_check"] = _check_rates(scans, [np.ones(len(s.xy), bool) for s in scans])
        entry["tagger"] = _tagger_rates(tagger, scans, logits, t)
        entry["tagger"]["behind_vegetation"] = _behind_recall(tagger, scans, logits)
        if split == "val":  # what other settings would give (a tagger's settings are chosen on val)
            entry["settings"] = {f"threshold {p:g}, min_neighbours {n}": _tagger_rates(tagger, scans, logits,
                                                                                        t, p, n)
                                 for p in (0.5, 0.9, 0.97, 0.99) for n in (0, 2)}
        report[split] = entry
    return dataclasses.replace(tagger, report=report)
