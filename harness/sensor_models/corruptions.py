"""Sensor corruptions: pure functions of (clean reading, conditions, rng).

In dm_control's manner a reading is a physics query followed by a *corruptor*; when a reading is taken
and when it is delivered (period, latency) is a separate concern (:mod:`harness.sensor_models.timing`).
Every function here takes the clean reading, the :class:`SensorConditions` (or plain numbers) and a
:class:`numpy.random.Generator`, returns a new array and never mutates its inputs, so the same inputs
and the same generator state give the same output, without PyBullet.

Camera (applied in the order light reaches the sensor, :func:`corrupt_image`):

1. :func:`motion_blur`: the image moves during the exposure by the image motion that the body's
   angular rate implies (a yaw rate w_z moves the image by about f_x w_z t_exp pixels); the image is
   convolved with a line kernel of that length and direction (OpenCV ``filter2D``).
2. :func:`occlude_lens`: leaves on the lens cover a given fraction of the image with a defocused
   green-brown blob (partial up to complete occlusion).
3. :func:`low_light`: exposure, shot and read noise, quantisation. The rendered image is taken as the
   irradiance at daylight (light level 1) and the base exposure. Auto exposure only partly compensates
   a darker scene (t_exp grows as level^-a, capped), optional gain as level^-b, so the recorded
   brightness scales as level^(1-a-b): strictly increasing in the light level, as in the paper's dusk
   images, and the whole image darkens, sky included (PyBullet's light coefficients cannot darken the
   background, hence on the image). Shot noise is Poisson in electrons, drawn through its Gaussian
   approximation N(n, n) (exact enough above a few electrons, and several times faster); read noise is
   Gaussian; the result is quantised to ``bits``. The unit normals come from 16-bit uniform integers
   through a table of the inverse normal CDF at 65,536 quantiles (:func:`standard_normal_fast`):
   a quarter of the cost of ``Generator.standard_normal`` per frame, Gaussian to within 1/65,536 in
   probability out to 4.3 sigma, which the 8-bit quantisation that follows cannot tell apart.

LiDAR (:func:`corrupt_ranges`):

- grass scattering (:func:`grass_scatter`): a ray inside a GRASS volume returns after an exponential
  free path with extinction coefficient sigma [1/m] (Beer-Lambert: the probability of crossing a depth
  d of grass is exp(-sigma d)), or passes a thin patch to what lies behind;
- foliage jitter: returns from pliable plants and leaves lie a little inside or in front of the
  modelled surface (Gaussian);
- range noise (Gaussian, sigma about 0.01-0.03 m for a VLP-16), random dropout and near-range dropout
  (the blind zone below ``min_range_m``, then a falling dropout probability out to
  ``near_dropout_range_m``), and quantisation to the range resolution (2 mm for the VLP-16).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from statistics import NormalDist

import cv2
import numpy as np

from harness.errors import WorldConfigError
from harness.worlds.objects import Tag

__all__ = [
    "CameraCorruption",
    "ExposureParams",
    "GrassScatterParams",
    "LidarNoiseParams",
    "OcclusionParams",
    "SensorConditions",
    "blur_kernel",
    "corrupt_image",
    "corrupt_ranges",
    "exposure_time_s",
    "grass_scatter",
    "image_motion_px",
    "leaf_occlusion_alpha",
    "low_light",
    "motion_blur",
    "occlude_lens",
    "quantise_ranges",
    "range_dropout",
    "standard_normal_fast",
]


def _finite(owner: str, name: str, value: float, low: float = -math.inf, high: float = math.inf,
            low_open: bool = False) -> None:
    ok = isinstance(value, int | float) and math.isfinite(value) and value <= high
    ok = ok and (value > low if low_open else value >= low)
    if not ok:
        bound = f"> {low}" if low_open else f">= {low}"
        raise WorldConfigError(owner, name, value, f"expected a finite number {bound}" +
                               (f" and <= {high}" if math.isfinite(high) else ""))


@dataclass(frozen=True)
class SensorConditions:
    """What the world does to the sensors at one capture.

    Attributes:
        light_level: Scene light level in (0, 1] (:attr:`harness.worlds.world.Lighting.level`).
        occlusion_fraction: Fraction of the camera image covered by leaves on the lens, in [0, 1].
        angular_rate_radps: Angular velocity of the camera in its own frame (x optical axis, y left,
            z up) during the exposure [rad/s].
    """

    light_level: float = 1.0
    occlusion_fraction: float = 0.0
    angular_rate_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        name = type(self).__name__
        if not (math.isfinite(self.light_level) and 0.0 < self.light_level <= 1.0):
            raise WorldConfigError(name, "light_level", self.light_level, "expected in (0, 1]")
        _finite(name, "occlusion_fraction", self.occlusion_fraction, 0.0, 1.0)
        if len(self.angular_rate_radps) != 3 or not all(math.isfinite(w) for w in self.angular_rate_radps):
            raise WorldConfigError(name, "angular_rate_radps", self.angular_rate_radps,
                                   "expected three finite numbers")


# -- camera ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExposureParams:
    """Exposure, gain and noise of the colour sensor.

    Attributes:
        base_exposure_s: Exposure time at daylight (level 1) [s].
        max_exposure_s: Longest exposure auto exposure may choose [s].
        exposure_compensation: a: the exposure grows as level^-a (0: fixed exposure; 1: full).
        gain_compensation: b: the analog gain grows as level^-b, up to ``max_gain``.
        max_gain: Highest analog gain.
        full_well_e: Electrons of a full-scale pixel at daylight, base exposure, gain 1.
        read_noise_e: Standard deviation of the read noise [electrons].
        bits: Bit depth of the output (the image is returned as uint8 on a 0-255 scale).
    """

    base_exposure_s: float = 0.008
    max_exposure_s: float = 0.033
    exposure_compensation: float = 0.3
    gain_compensation: float = 0.0
    max_gain: float = 8.0
    full_well_e: float = 6000.0
    read_noise_e: float = 8.0
    bits: int = 8

    def __post_init__(self) -> None:
        name = type(self).__name__
        _finite(name, "base_exposure_s", self.base_exposure_s, 0.0, low_open=True)
        _finite(name, "max_exposure_s", self.max_exposure_s, self.base_exposure_s)
        _finite(name, "exposure_compensation", self.exposure_compensation, 0.0, 1.0)
        _finite(name, "gain_compensation", self.gain_compensation, 0.0, 1.0)
        if self.exposure_compensation + self.gain_compensation >= 1.0:
            raise WorldConfigError(name, "gain_compensation", self.gain_compensation,
                                   "exposure_compensation + gain_compensation must stay below 1 "
                                   "(brightness must grow with the light level)")
        _finite(name, "max_gain", self.max_gain, 1.0)
        _finite(name, "full_well_e", self.full_well_e, 0.0, low_open=True)
        _finite(name, "read_noise_e", self.read_noise_e, 0.0)
        if isinstance(self.bits, bool) or not isinstance(self.bits, int) or not 1 <= self.bits <= 8:
            raise WorldConfigError(name, "bits", self.bits, "expected an integer in [1, 8]")


@dataclass(frozen=True)
class OcclusionParams:
    """Shape and look of leaves on the lens.

    Attributes:
        blob_scale_px: Size of the leaf blobs [px].
        top_bias: How strongly leaves gather at the top of the image (hanging leaves brush the lens
            from above): weight of a vertical ramp added to the blob field.
        defocus_px: Gaussian blur of the mask edges (the leaves are far inside the focus distance) [px].
        green_rgb: Leaf colour, lit side, in [0, 1].
        brown_rgb: Colour of dry leaves and stems, in [0, 1].
    """

    blob_scale_px: float = 28.0
    top_bias: float = 1.0
    defocus_px: float = 6.0
    green_rgb: tuple[float, float, float] = (0.22, 0.36, 0.10)
    brown_rgb: tuple[float, float, float] = (0.33, 0.25, 0.12)

    def __post_init__(self) -> None:
        name = type(self).__name__
        _finite(name, "blob_scale_px", self.blob_scale_px, 1.0)
        _finite(name, "top_bias", self.top_bias, 0.0)
        _finite(name, "defocus_px", self.defocus_px, 0.0)
        for f in ("green_rgb", "brown_rgb"):
            v = getattr(self, f)
            if len(v) != 3 or not all(math.isfinite(c) and 0.0 <= c <= 1.0 for c in v):
                raise WorldConfigError(name, f, v, "expected three numbers in [0, 1]")


@dataclass(frozen=True)
class CameraCorruption:
    """Which camera corruptions apply, and their parameters.

    Attributes:
        exposure: Exposure, gain and noise (low light).
        occlusion: Leaves on the lens.
        motion_blur: Whether the image is blurred by the body's angular rate.
        noise: Whether shot and read noise are drawn (``False``: only exposure and quantisation).
    """

    exposure: ExposureParams = field(default_factory=ExposureParams)
    occlusion: OcclusionParams = field(default_factory=OcclusionParams)
    motion_blur: bool = True
    noise: bool = True


def exposure_time_s(light_level: float, params: ExposureParams) -> float:
    """Auto exposure: t_exp = clip(t_base level^-a, t_base, t_max) [s]."""
    t = params.base_exposure_s * light_level ** (-params.exposure_compensation)
    return float(min(max(t, params.base_exposure_s), params.max_exposure_s))


def _gain(light_level: float, params: ExposureParams) -> float:
    return float(min(max(light_level ** (-params.gain_compensation), 1.0), params.max_gain))


@functools.cache
def _inverse_normal_table(bits: int = 16) -> np.ndarray:
    """Built on first use (about 25 ms), not at import."""
    n = 1 << bits
    inv = NormalDist().inv_cdf
    table = np.array([inv((i + 0.5) / n) for i in range(n)], dtype=np.float32)
    table.setflags(write=False)
    return table


def standard_normal_fast(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """float32 unit normals of ``shape``: a uniform 16-bit integer per value, mapped through the
    inverse normal CDF at the midpoints of 65,536 equal-probability bins (mean 0, variance 1 - 1e-5,
    tails cut at 4.32 sigma). Seeded and pure like ``rng.standard_normal``, about four times faster."""
    return np.take(_inverse_normal_table(), rng.integers(0, 1 << 16, size=shape, dtype=np.uint16))


def low_light(image: np.ndarray, light_level: float, params: ExposureParams, rng: np.random.Generator,
              noise: bool = True) -> np.ndarray:
    """Record ``image`` at ``light_level``: exposure, gain, shot and read noise, quantisation.

    Args:
        image: ``(h, w, 3)`` uint8 clean image (the irradiance at daylight and base exposure).
        light_level: Light level in (0, 1].
        params: Sensor parameters.
        rng: Random generator (noise).
        noise: Draw shot and read noise.

    Returns:
        A new ``(h, w, 3)`` uint8 image whose mean brightness grows with the light level as
        level^(1 - a - b) (until it saturates).
    """
    t = exposure_time_s(light_level, params)
    g = _gain(light_level, params)
    electrons = image.astype(np.float32) * np.float32(
        params.full_well_e * light_level * t / params.base_exposure_s / 255.0)
    if noise:
        # shot (variance n) and read (variance r^2) noise are independent Gaussians: one draw of
        # variance n + r^2
        sigma = np.sqrt(electrons + np.float32(params.read_noise_e**2))
        electrons = electrons + sigma * standard_normal_fast(rng, image.shape)
    levels = float(2**params.bits - 1)
    dn = np.clip(electrons * np.float32(g * levels / params.full_well_e), 0.0, levels)
    if params.bits == 8:
        return (dn + np.float32(0.5)).astype(np.uint8)
    return (np.round(dn) * np.float32(255.0 / levels)).astype(np.uint8)


def image_motion_px(angular_rate_radps: tuple[float, float, float], exposure_s: float,
                    fx: float, fy: float) -> tuple[float, float]:
    """Image motion ``(du, dv)`` [px] during an exposure, for a rotating camera.

    A rotation w_z about the camera's up axis moves the image horizontally by f_x w_z t_exp; one about
    its left axis (w_y) moves it vertically by f_y w_y t_exp. Roll about the optical axis blurs
    rotationally and is left out (it is small at the image centre and on a walking robot).
    """
    _, wy, wz = angular_rate_radps
    return (float(fx * wz * exposure_s), float(-fy * wy * exposure_s))


def blur_kernel(du: float, dv: float) -> np.ndarray:
    """A normalised line kernel along ``(du, dv)`` [px] (anti-aliased by bilinear splatting)."""
    length = math.hypot(du, dv)
    size = 2 * math.ceil(length / 2.0) + 3
    kernel = np.zeros((size, size), dtype=np.float32)
    centre = (size - 1) / 2.0
    samples = max(2, math.ceil(4 * length))
    for s in np.linspace(-0.5, 0.5, samples):
        x, y = centre + s * du, centre + s * dv
        x0, y0 = math.floor(x), math.floor(y)
        fx, fy = x - x0, y - y0
        kernel[y0, x0] += (1 - fx) * (1 - fy)
        kernel[y0, x0 + 1] += fx * (1 - fy)
        kernel[y0 + 1, x0] += (1 - fx) * fy
        kernel[y0 + 1, x0 + 1] += fx * fy
    return kernel / kernel.sum()


def motion_blur(image: np.ndarray, angular_rate_radps: tuple[float, float, float], exposure_s: float,
                fx: float, fy: float) -> np.ndarray:
    """Blur ``image`` along the image motion of a camera rotating during the exposure.

    Returns a copy of ``image`` when the motion is below half a pixel.
    """
    du, dv = image_motion_px(angular_rate_radps, exposure_s, fx, fy)
    if math.hypot(du, dv) < 0.5:
        return image.copy()
    return cv2.filter2D(image, -1, blur_kernel(du, dv), borderType=cv2.BORDER_REFLECT)


def _smooth_field(shape: tuple[int, int], scale_px: float, rng: np.random.Generator) -> np.ndarray:
    h, w = shape
    gh, gw = max(2, math.ceil(h / scale_px) + 1), max(2, math.ceil(w / scale_px) + 1)
    coarse = rng.standard_normal((gh, gw)).astype(np.float32)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)


def leaf_occlusion_alpha(shape: tuple[int, int], fraction: float, params: OcclusionParams,
                         rng: np.random.Generator) -> np.ndarray:
    """Coverage ``(h, w)`` float32 in [0, 1] of leaves on the lens; its mean is about ``fraction``.

    A smooth random field plus a ramp towards the top is thresholded at its ``1 - fraction`` quantile
    (so the blob covers the requested fraction of pixels), then defocused by a Gaussian.
    """
    h, _w = shape
    if fraction <= 0.0:
        return np.zeros(shape, dtype=np.float32)
    if fraction >= 1.0:
        return np.ones(shape, dtype=np.float32)
    f = _smooth_field(shape, params.blob_scale_px, rng)
    ramp = np.linspace(1.0, -1.0, h, dtype=np.float32)[:, None]
    f = f + np.float32(params.top_bias) * ramp
    threshold = np.quantile(f, 1.0 - fraction)
    mask = (f > threshold).astype(np.float32)
    if params.defocus_px > 0:
        mask = cv2.GaussianBlur(mask, (0, 0), params.defocus_px)
    return mask


def occlude_lens(image: np.ndarray, fraction: float, params: OcclusionParams,
                 rng: np.random.Generator) -> np.ndarray:
    """Cover ``fraction`` of ``image`` with defocused leaves on the lens (1: complete occlusion)."""
    if fraction <= 0.0:
        return image.copy()
    h, w = image.shape[:2]
    alpha = leaf_occlusion_alpha((h, w), fraction, params, rng)
    mix = 1.0 / (1.0 + np.exp(-2.0 * _smooth_field((h, w), params.blob_scale_px / 2.0, rng)))
    green, brown = np.asarray(params.green_rgb, np.float32), np.asarray(params.brown_rgb, np.float32)
    leaf = green * (1.0 - mix[..., None]) + brown * mix[..., None]
    light = 0.8 + 0.4 * (1.0 / (1.0 + np.exp(-_smooth_field((h, w), params.blob_scale_px, rng))))
    leaf = leaf * light[..., None] * np.float32(255.0)
    if params.defocus_px > 0:
        leaf = cv2.GaussianBlur(leaf, (0, 0), 2.0 * params.defocus_px)
    out = image.astype(np.float32) * (1.0 - alpha[..., None]) + leaf * alpha[..., None]
    return np.clip(np.round(out), 0.0, 255.0).astype(np.uint8)


def corrupt_image(image: np.ndarray, conditions: SensorConditions, fx: float, fy: float,
                  params: CameraCorruption, rng: np.random.Generator) -> np.ndarray:
    """Motion blur, lens occlusion and low light, in that order (see the module docstring).

    Args:
        image: ``(h, w, 3)`` uint8 clean render.
        conditions: Light level, occlusion fraction and angular rate at the capture.
        fx, fy: Focal lengths [px] (for the image motion).
        params: Which corruptions apply.
        rng: Random generator.

    Returns:
        A new ``(h, w, 3)`` uint8 image.
    """
    out = image
    if params.motion_blur:
        t = exposure_time_s(conditions.light_level, params.exposure)
        out = motion_blur(out, conditions.angular_rate_radps, t, fx, fy)
    out = occlude_lens(out, conditions.occlusion_fraction, params.occlusion, rng)
    return low_light(out, conditions.light_level, params.exposure, rng, noise=params.noise)


# -- LiDAR ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GrassScatterParams:
    """Scattering of LiDAR rays in tall grass (a homogeneous medium, Beer-Lambert).

    Attributes:
        extinction_per_m: sigma, the density of the grass as an extinction coefficient [1/m]: the free
            path inside grass is exponential with mean 1/sigma (2.0: a ray crosses 0.3 m of grass with
            probability 0.55, 1 m with 0.14). ``math.inf``: every ray returns where it enters the grass.
    """

    extinction_per_m: float = 2.0

    def __post_init__(self) -> None:
        v = self.extinction_per_m
        if not (isinstance(v, int | float) and v > 0.0 and not math.isnan(v)):
            raise WorldConfigError(type(self).__name__, "extinction_per_m", v,
                                   "expected a number > 0 (inf allowed)")


@dataclass(frozen=True)
class LidarNoiseParams:
    """Range noise, dropout, quantisation and the vegetation models of a VLP-16-like LiDAR.

    Attributes:
        range_sigma_m: Standard deviation of the Gaussian range noise [m].
        dropout_probability: Probability that any return is lost.
        min_range_m: Blind zone: returns nearer than this are always lost [m].
        near_dropout_range_m: Out to this range returns are lost with a probability falling linearly
            from ``near_dropout_probability`` at ``min_range_m`` to 0 [m].
        near_dropout_probability: Dropout probability at ``min_range_m``.
        foliage_jitter_m: Standard deviation of the extra range jitter of returns from pliable plants
            and hanging leaves [m].
        range_resolution_m: Range quantisation step [m] (the VLP-16 reports 2 mm units).
        grass: Scattering in GRASS volumes.
    """

    range_sigma_m: float = 0.02
    dropout_probability: float = 0.002
    min_range_m: float = 0.4
    near_dropout_range_m: float = 1.0
    near_dropout_probability: float = 0.3
    foliage_jitter_m: float = 0.05
    range_resolution_m: float = 0.002
    grass: GrassScatterParams = field(default_factory=GrassScatterParams)

    def __post_init__(self) -> None:
        name = type(self).__name__
        _finite(name, "range_sigma_m", self.range_sigma_m, 0.0)
        _finite(name, "dropout_probability", self.dropout_probability, 0.0, 1.0)
        _finite(name, "min_range_m", self.min_range_m, 0.0)
        _finite(name, "near_dropout_range_m", self.near_dropout_range_m, self.min_range_m)
        _finite(name, "near_dropout_probability", self.near_dropout_probability, 0.0, 1.0)
        _finite(name, "foliage_jitter_m", self.foliage_jitter_m, 0.0)
        _finite(name, "range_resolution_m", self.range_resolution_m, 0.0, low_open=True)


def grass_scatter(surface_m: np.ndarray, intervals_m: np.ndarray, params: GrassScatterParams,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Where rays that cross grass volumes return.

    A single exponential free path s ~ Exp(1 / sigma) is walked through the ray's grass intervals in
    order (the medium is homogeneous, so the intervals simply concatenate); the ray returns at the
    point where the walked in-grass length reaches s, or at its surface behind the grass.

    Args:
        surface_m: ``(N,)`` range of the first solid surface (``inf`` where none) [m].
        intervals_m: ``(N, K, 2)`` grass intervals ``[enter, exit]`` along each ray in order, NaN
            where unused [m].
        params: Grass density.
        rng: Random generator.

    Returns:
        ``(range_m (N,), in_grass (N,) bool)``: the return range (``surface_m`` for rays that cross
        all their grass) and whether the ray returned from inside grass.
    """
    n = surface_m.shape[0]
    out = surface_m.astype(np.float64, copy=True)
    in_grass = np.zeros(n, dtype=bool)
    if intervals_m.size == 0:
        return out, in_grass
    first = intervals_m[:, 0, 0]
    with np.errstate(invalid="ignore"):
        rows = np.flatnonzero(first < surface_m)  # NaN (no grass) compares false
    if len(rows) == 0:
        return out, in_grass
    iv = intervals_m[rows]
    t0 = np.nan_to_num(iv[..., 0], nan=np.inf)
    t1 = np.minimum(np.nan_to_num(iv[..., 1], nan=np.inf), surface_m[rows, None])
    with np.errstate(invalid="ignore"):
        lengths = np.where(t0 < t1, t1 - t0, 0.0)
    cum = np.cumsum(lengths, axis=1)
    if math.isinf(params.extinction_per_m):
        s = np.zeros(len(rows))
    else:
        s = rng.exponential(1.0 / params.extinction_per_m, len(rows))
    reached = (cum >= s[:, None]) & (lengths > 0.0)
    hit_rows = reached.any(axis=1)
    k = np.argmax(reached, axis=1)
    r = np.arange(len(rows))
    before = np.where(k > 0, cum[r, np.maximum(k - 1, 0)], 0.0)
    with np.errstate(invalid="ignore"):
        hit = t0[r, k] + (s - before)
    out[rows[hit_rows]] = hit[hit_rows]
    in_grass[rows[hit_rows]] = True
    return out, in_grass


def range_dropout(ranges_m: np.ndarray, params: LidarNoiseParams, rng: np.random.Generator) -> np.ndarray:
    """``(N,)`` bool: which returns are lost (random dropout, blind zone, near-range dropout)."""
    u = rng.uniform(0.0, 1.0, ranges_m.shape)
    near = params.near_dropout_range_m - params.min_range_m
    with np.errstate(invalid="ignore"):
        ramp = np.clip((params.near_dropout_range_m - ranges_m) / near, 0.0, 1.0) if near > 0 else 0.0
        p_near = params.near_dropout_probability * ramp
        p = 1.0 - (1.0 - params.dropout_probability) * (1.0 - p_near)
        return (u < p) | (ranges_m < params.min_range_m)


def quantise_ranges(ranges_m: np.ndarray, resolution_m: float) -> np.ndarray:
    """Round ranges to multiples of ``resolution_m`` (float32; NaN stays NaN)."""
    return (np.round(ranges_m / resolution_m) * resolution_m).astype(np.float32)


def corrupt_ranges(surface_m: np.ndarray, surface_tag: np.ndarray, grass_m: np.ndarray, max_range_m: float,
                   params: LidarNoiseParams, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """From clean ray geometry to the ranges a VLP-16-like sensor reports.

    Args:
        surface_m: ``(N,)`` range of the first solid surface along each ray (``inf``: none) [m].
        surface_tag: ``(N,)`` int8 tag of that surface (-1: none).
        grass_m: ``(N, K, 2)`` grass intervals along each ray before the surface (NaN: unused) [m].
        max_range_m: Returns beyond this are lost [m].
        params: Noise, dropout, vegetation and quantisation parameters.
        rng: Random generator.

    Returns:
        ``(ranges_m (N,) float32 with NaN for no return, tags (N,) int8 of the returning surface,
        GRASS for scattered returns, -1 for none)``.
    """
    r, in_grass = grass_scatter(surface_m, grass_m, params.grass, rng)
    tags = np.where(in_grass, np.int8(Tag.GRASS), surface_tag).astype(np.int8)
    pliable_surface = (surface_tag == int(Tag.PLANT)) | (surface_tag == int(Tag.LEAVES))
    foliage = np.flatnonzero(~in_grass & pliable_surface)
    r = r + rng.standard_normal(r.shape) * params.range_sigma_m
    if len(foliage):
        r[foliage] += rng.standard_normal(len(foliage)) * params.foliage_jitter_m
    lost = range_dropout(r, params, rng) | ~np.isfinite(r) | (r > max_range_m) | (r <= 0.0)
    r = np.where(lost, np.nan, r)
    tags = np.where(lost, np.int8(-1), tags).astype(np.int8)
    return quantise_ranges(r, params.range_resolution_m), tags
