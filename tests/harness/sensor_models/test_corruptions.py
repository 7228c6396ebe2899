"""Properties of the sensor corruptions: pure, seeded, and doing what the paper's conditions do."""

from __future__ import annotations

import itertools
import math

import cv2
import numpy as np
import pytest

from harness.errors import WorldConfigError
from harness.sensor_models.corruptions import (
    CameraCorruption,
    ExposureParams,
    GrassScatterParams,
    LidarNoiseParams,
    OcclusionParams,
    SensorConditions,
    corrupt_image,
    corrupt_ranges,
    exposure_time_s,
    grass_scatter,
    leaf_occlusion_alpha,
    low_light,
    motion_blur,
    occlude_lens,
    quantise_ranges,
    range_dropout,
    standard_normal_fast,
)
from harness.worlds.objects import Tag

FX = FY = 228.5  # 320 px over 70 deg


def _scene(seed: int = 0) -> np.ndarray:
    """A 240 x 320 textured test image: sky band, ground gradient, random boxes and discs."""
    rng = np.random.default_rng(seed)
    img = np.zeros((240, 320, 3), np.uint8)
    img[:80] = (200, 215, 230)
    img[80:] = np.linspace(90, 160, 160, dtype=np.uint8)[:, None, None]
    for _ in range(120):
        x, y = int(rng.integers(0, 300)), int(rng.integers(60, 230))
        colour = tuple(int(c) for c in rng.integers(20, 255, 3))
        if rng.uniform() < 0.5:
            w, h = int(rng.integers(4, 25)), int(rng.integers(4, 25))
            cv2.rectangle(img, (x, y), (x + w, y + h), colour, -1)
        else:
            cv2.circle(img, (x, y), int(rng.integers(3, 12)), colour, -1)
    return img


def _corners(img: np.ndarray) -> list[cv2.KeyPoint]:
    return list(cv2.FastFeatureDetector_create().detect(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)))


def test_camera_corruption_is_pure_and_seeded() -> None:
    """The same image, conditions and generator seed give the same output; the input is not modified."""
    img = _scene()
    before = img.copy()
    cond = SensorConditions(light_level=0.3, occlusion_fraction=0.4, angular_rate_radps=(0.0, 0.3, 0.8))
    a = corrupt_image(img, cond, FX, FY, CameraCorruption(), np.random.default_rng(5))
    b = corrupt_image(img, cond, FX, FY, CameraCorruption(), np.random.default_rng(5))
    c = corrupt_image(img, cond, FX, FY, CameraCorruption(), np.random.default_rng(6))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.array_equal(img, before)
    assert a.dtype == np.uint8 and a.shape == img.shape


def test_lidar_corruption_is_pure_and_seeded() -> None:
    """corrupt_ranges repeats with the same seed and leaves its input arrays unchanged."""
    surface = np.linspace(0.5, 30.0, 500)
    tags = np.full(500, int(Tag.TREE), np.int8)
    tags[::7] = int(Tag.LEAVES)
    grass = np.full((500, 2, 2), np.nan)
    grass[:100, 0] = (1.0, 3.0)
    copies = [a.copy() for a in (surface, tags, grass)]
    a = corrupt_ranges(surface, tags, grass, 100.0, LidarNoiseParams(), np.random.default_rng(1))
    b = corrupt_ranges(surface, tags, grass, 100.0, LidarNoiseParams(), np.random.default_rng(1))
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b, strict=True))
    for original, copy in zip((surface, tags, grass), copies, strict=True):
        assert np.array_equal(original, copy, equal_nan=True)


def test_low_light_lowers_brightness_and_corners_monotonically() -> None:
    """Mean brightness and the FAST corner count both fall as the light level falls."""
    img = _scene()
    levels = [1.0, 0.6, 0.35, 0.2, 0.1, 0.05]
    brightness, corners = [], []
    for level in levels:
        out = low_light(img, level, ExposureParams(), np.random.default_rng(0))
        brightness.append(float(cv2.cvtColor(out, cv2.COLOR_RGB2GRAY).mean()))
        corners.append(len(_corners(out)))
    assert all(b1 > b2 for b1, b2 in itertools.pairwise(brightness)), brightness
    assert all(c1 >= c2 for c1, c2 in itertools.pairwise(corners)), corners
    assert corners[-1] < 0.5 * corners[0]


def test_exposure_grows_as_light_falls_within_limits() -> None:
    """Auto exposure lengthens in the dark but stays between the base and the maximum exposure."""
    p = ExposureParams()
    times = [exposure_time_s(level, p) for level in (1.0, 0.5, 0.1, 0.01, 1e-4)]
    assert times[0] == p.base_exposure_s
    assert all(t1 <= t2 for t1, t2 in itertools.pairwise(times))
    assert times[-1] == p.max_exposure_s


def test_occlusion_removes_corners_inside_the_occluded_part() -> None:
    """Corners inside the leaf-covered part vanish while those in the clear part mostly stay."""
    img = _scene()
    params = OcclusionParams()
    fraction = 0.5
    alpha = leaf_occlusion_alpha(img.shape[:2], fraction, params, np.random.default_rng(3))
    out = occlude_lens(img, fraction, params, np.random.default_rng(3))

    def split(points: list[cv2.KeyPoint]) -> tuple[int, int]:
        a = [alpha[int(p.pt[1]), int(p.pt[0])] for p in points]
        return sum(v > 0.95 for v in a), sum(v < 0.05 for v in a)

    covered_before, clear_before = split(_corners(img))
    covered_after, clear_after = split(_corners(out))
    assert covered_before > 20
    assert covered_after <= 0.05 * covered_before
    assert clear_after >= 0.8 * clear_before
    assert abs(float(alpha.mean()) - fraction) < 0.05


@pytest.mark.parametrize("fraction", [0.0, 0.2, 0.7, 1.0])
def test_occlusion_covers_the_requested_fraction(fraction: float) -> None:
    """The leaf mask covers about the requested fraction of the image; 1 occludes it completely."""
    alpha = leaf_occlusion_alpha((240, 320), fraction, OcclusionParams(), np.random.default_rng(0))
    assert abs(float(alpha.mean()) - fraction) < 0.03
    if fraction == 1.0:
        out = occlude_lens(_scene(), 1.0, OcclusionParams(), np.random.default_rng(0))
        assert len(_corners(out)) == 0


def test_blur_grows_with_angular_rate() -> None:
    """Sharpness (variance of the Laplacian) falls as the yaw rate grows, and a fast turn costs corners."""
    img = _scene()
    sharpness, corners = [], []
    for rate in (0.0, 0.3, 1.0, 3.0):
        out = motion_blur(img, (0.0, 0.0, rate), 0.02, FX, FY)
        sharpness.append(float(cv2.Laplacian(cv2.cvtColor(out, cv2.COLOR_RGB2GRAY), cv2.CV_64F).var()))
        corners.append(len(_corners(out)))
    assert all(s1 > s2 for s1, s2 in itertools.pairwise(sharpness)), sharpness
    assert corners[-1] < 0.75 * corners[0]  # a slight blur can add corners; a strong one removes them


def test_blur_follows_the_image_motion() -> None:
    """A yaw rate blurs along image rows only; a pitch rate along columns only."""
    img = np.zeros((60, 60, 3), np.uint8)
    img[30, 30] = 255
    yaw = motion_blur(img, (0.0, 0.0, 2.0), 0.02, FX, FY)[..., 0]
    pitch = motion_blur(img, (0.0, 2.0, 0.0), 0.02, FX, FY)[..., 0]
    assert np.count_nonzero(yaw[30]) > 5 and np.count_nonzero(yaw[:, 30]) <= 2
    assert np.count_nonzero(pitch[:, 30]) > 5 and np.count_nonzero(pitch[30]) <= 2


def test_grass_scatter_follows_beer_lambert() -> None:
    """Rays cross a grass interval of depth d with probability exp(-sigma d) and otherwise return
    inside it; an infinite extinction returns every ray where it enters the grass."""
    n = 20000
    surface = np.full(n, 10.0)
    grass = np.full((n, 1, 2), np.nan)
    grass[:, 0] = (2.0, 2.5)
    params = GrassScatterParams(extinction_per_m=2.0)
    r, in_grass = grass_scatter(surface, grass, params, np.random.default_rng(0))
    assert abs(float(np.mean(~in_grass)) - math.exp(-2.0 * 0.5)) < 0.015
    assert np.all((r[in_grass] >= 2.0) & (r[in_grass] <= 2.5))
    assert np.all(r[~in_grass] == 10.0)
    r_inf, g_inf = grass_scatter(surface, grass, GrassScatterParams(math.inf), np.random.default_rng(0))
    assert g_inf.all() and np.all(r_inf == 2.0)


def test_grass_scatter_spans_several_patches_in_order() -> None:
    """A ray crosses grass patches in order; a patch behind the surface is ignored."""
    surface = np.full(5000, 6.0)
    grass = np.full((5000, 3, 2), np.nan)
    grass[:, 0] = (1.0, 1.2)
    grass[:, 1] = (3.0, 3.4)
    grass[:, 2] = (7.0, 9.0)  # behind the surface
    r, in_grass = grass_scatter(surface, grass, GrassScatterParams(2.0), np.random.default_rng(2))
    inside = ((r >= 1.0) & (r <= 1.2)) | ((r >= 3.0) & (r <= 3.4))
    assert np.all(inside == in_grass)
    assert np.all(r[~in_grass] == 6.0)
    assert np.any((r >= 3.0) & (r <= 3.4))


def test_ranges_are_quantised_and_dropped_near_the_sensor() -> None:
    """Returns are multiples of 2 mm; nothing comes back from the blind zone, and few from near it."""
    n = 20000
    surface = np.concatenate([np.full(n, 0.2), np.full(n, 0.5), np.full(n, 5.0)])
    tags = np.full(3 * n, int(Tag.TREE), np.int8)
    r, t = corrupt_ranges(surface, tags, np.zeros((3 * n, 0, 2)), 100.0, LidarNoiseParams(),
                          np.random.default_rng(0))
    valid = np.isfinite(r)
    steps = r[valid] / 0.002
    assert np.allclose(steps, np.round(steps), atol=1e-3)
    assert np.all(t[~valid] == -1)
    assert not valid[:n].any()
    near_lost = 1.0 - valid[n:2 * n].mean()
    far_lost = 1.0 - valid[2 * n:].mean()
    assert near_lost > 0.15 and far_lost < 0.01
    assert np.std(r[2 * n:][valid[2 * n:]]) == pytest.approx(0.02, rel=0.1)


def test_dropout_probability_is_the_configured_rate() -> None:
    """Far returns are lost at the random dropout rate."""
    params = LidarNoiseParams(dropout_probability=0.1)
    lost = range_dropout(np.full(50000, 20.0), params, np.random.default_rng(0))
    assert abs(float(lost.mean()) - 0.1) < 0.01


def test_quantise_keeps_nan() -> None:
    """Quantisation rounds to the resolution and keeps NaN for no return."""
    q = quantise_ranges(np.array([1.0011, np.nan, 2.9999]), 0.002)
    assert q[0] == pytest.approx(1.002) and np.isnan(q[1]) and q[2] == pytest.approx(3.0)


def test_conditions_and_params_validate_their_fields() -> None:
    """Bad settings are refused with the field named."""
    with pytest.raises(WorldConfigError, match="light_level"):
        SensorConditions(light_level=0.0)
    with pytest.raises(WorldConfigError, match="occlusion_fraction"):
        SensorConditions(occlusion_fraction=1.5)
    with pytest.raises(WorldConfigError, match="gain_compensation"):
        ExposureParams(exposure_compensation=0.6, gain_compensation=0.5)
    with pytest.raises(WorldConfigError, match="range_sigma_m"):
        LidarNoiseParams(range_sigma_m=-0.1)
    with pytest.raises(WorldConfigError, match="extinction_per_m"):
        GrassScatterParams(extinction_per_m=0.0)


def test_fast_normals_are_unit_gaussian_and_seeded() -> None:
    """The table-driven normals have the moments and quantiles of N(0, 1) and follow the generator."""
    z = standard_normal_fast(np.random.default_rng(3), (1000, 1000))
    assert z.dtype == np.float32 and z.shape == (1000, 1000)
    assert abs(float(z.mean())) < 0.005 and abs(float(z.std()) - 1.0) < 0.005
    quantiles = np.quantile(z, [0.0228, 0.1587, 0.5, 0.8413, 0.9772])
    np.testing.assert_allclose(quantiles, [-2, -1, 0, 1, 2], atol=0.01)
    assert float(np.abs(z).max()) < 4.33
    np.testing.assert_array_equal(z, standard_normal_fast(np.random.default_rng(3), (1000, 1000)))
