"""Image formation: exposure, gain, Bayer mosaic, shot/read noise, 8-bit ADC, demosaic.

Model (per pixel, linear, no gamma: the XCD-X710CR's gamma is off)
---------------------------------------------------------------
``rgb`` from the renderer is scene radiance with 255 = a white Lambertian surface facing the sun.
With exposure ``t`` (s), signal rate ``S`` (electrons/s at radiance 1), full well ``Q`` (e-):

* optional motion blur: the radiance is averaged along the image-plane displacement during the
  exposure (a line kernel, :func:`motion_blur`);
* colour-filter mosaic (RGGB: R at even rows/even columns, B at odd/odd; :data:`BAYER_CODE`);
* electrons ``e = rgb / 255 * S * t * qe[c] + dark * t``;
* shot plus read noise ``e + sqrt(e + read^2) * n`` (Gaussian approximation of Poisson plus
  Gaussian read noise), then clipped at the full well ``Q``; ``n ~ N(0, 1)`` is a 16-bit
  uniform mapped through the normal inverse CDF (65536 equiprobable quantile midpoints, tails
  at +-4.3 sigma). The uniforms are counter based: one 64-bit key per frame is drawn from the
  passed Generator and pixel ``(i, j)`` of a ``w``-wide frame takes 16 bits of the SplitMix64
  output for the counter ``i * w + j`` under that key (:func:`_pixel_bits`), so any window of
  the frame is exposed with its own pixels' noise without drawing the rest
  (:func:`expose_windows` equals :func:`expose` bit for bit);
* ADC: ``DN = round(e * g * 255 / E_fs)`` with ``g = 10 ** (gain_db / 20)`` and the ADC full
  scale ``E_fs`` (default 95% of the full well, so a saturated pixel reads 255), clipped 0..255;
* demosaic: ``cv2.cvtColor(raw, cv2.COLOR_BayerBG2RGB)`` (bilinear) or the edge-aware variant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from sensors.camera import CameraModel, CameraSettings
from sensors.errors import SensorValueError

__all__ = [
    "BAYER_CODE",
    "SensorResponse",
    "demosaic",
    "expected_dn",
    "expose",
    "expose_windows",
    "image_motion_px",
    "mosaic",
    "motion_blur",
]

#: OpenCV conversion code for the RGGB layout produced by :func:`mosaic` (OpenCV names Bayer
#: patterns from the second row, so an RGGB sensor is "BayerBG").
BAYER_CODE = "COLOR_BayerBG2RGB"


@dataclass(frozen=True)
class SensorResponse:
    """Photometric parameters of the CCD (ICX204-class defaults).

    Parameters
    ----------
    signal_e_per_s : float
        Electrons per second collected by a pixel seeing radiance 1.0 (255 in the render).
        Default: a sunlit white square reaches ~70% of the full well at the default 1 ms shutter.
    full_well_e : float
        Full-well capacity, electrons.
    read_noise_e : float
        Read noise, electrons rms.
    dark_e_per_s : float
        Dark current, electrons per second.
    qe : (3,) float
        Relative quantum efficiency of the R, G, B filters.
    adc_full_scale_e : float, optional
        Electrons giving 255 DN at 0 dB gain; default ``0.95 * full_well_e``.
    """

    signal_e_per_s: float = 1.0e7
    full_well_e: float = 12000.0
    read_noise_e: float = 12.0
    dark_e_per_s: float = 50.0
    qe: tuple[float, float, float] = (1.0, 1.0, 1.0)
    adc_full_scale_e: float | None = None

    @property
    def full_scale_e(self) -> float:
        """ADC full scale in electrons (255 DN at 0 dB)."""
        return 0.95 * self.full_well_e if self.adc_full_scale_e is None else self.adc_full_scale_e

    def __post_init__(self) -> None:
        for key in ("signal_e_per_s", "full_well_e"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise SensorValueError(f"SensorResponse.{key}={v!r}, expected a finite value > 0")
        for key in ("read_noise_e", "dark_e_per_s"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise SensorValueError(f"SensorResponse.{key}={v!r}, expected a finite value >= 0")
        if len(self.qe) != 3 or any(not (q > 0) for q in self.qe):
            raise SensorValueError(f"SensorResponse.qe={self.qe!r}, expected 3 values > 0")
        if self.adc_full_scale_e is not None and not (
            math.isfinite(self.adc_full_scale_e) and self.adc_full_scale_e > 0
        ):
            raise SensorValueError(
                f"SensorResponse.adc_full_scale_e={self.adc_full_scale_e!r}, expected > 0"
            )


@lru_cache(maxsize=1)
def _normal_table() -> np.ndarray:
    from scipy.special import ndtri

    p = (np.arange(65536, dtype=np.float64) + 0.5) / 65536.0
    t = ndtri(p).astype(np.float32)
    t.setflags(write=False)
    return t


def standard_normal_fast(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Approximate N(0, 1) float32 samples: 16-bit uniforms through the inverse normal CDF.

    About 5x faster than ``rng.standard_normal(dtype=float32)``; the distribution is the normal
    quantised to 65536 equiprobable levels (|n| <= 4.3).
    """
    n = int(np.prod(shape))
    u = np.frombuffer(rng.bytes(2 * n), dtype=np.uint16)
    return np.take(_normal_table(), u).reshape(shape)


def _check_rgb(rgb: np.ndarray) -> np.ndarray:
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise SensorValueError(
            f"rgb has shape {a.shape} dtype {a.dtype}, expected (h, w, 3) uint8"
        )
    return a


def motion_blur(rgb: np.ndarray, displacement_px: tuple[float, float]) -> np.ndarray:
    """Average the image along a straight image-plane displacement (the motion in the exposure).

    Parameters
    ----------
    rgb : (h, w, 3) uint8
    displacement_px : (2,) float
        ``(du, dv)`` pixel displacement of the scene during the exposure.

    Returns
    -------
    (h, w, 3) uint8
        Blurred copy (the input if the displacement is below 0.25 px).
    """
    import cv2

    rgb = _check_rgb(rgb)
    du, dv = (float(x) for x in displacement_px)
    if not (math.isfinite(du) and math.isfinite(dv)):
        raise SensorValueError(f"displacement_px={displacement_px!r}, expected finite numbers")
    length = math.hypot(du, dv)
    if length < 0.25:
        return rgb
    n = math.ceil(length) | 1
    size = n + 2
    k = np.zeros((size, size), np.float32)
    c = size // 2
    steps = max(8, 4 * n)
    for s in np.linspace(-0.5, 0.5, steps):
        x, y = c + s * du, c + s * dv
        x0, y0 = math.floor(x), math.floor(y)
        fx, fy = x - x0, y - y0
        k[y0, x0] += (1 - fx) * (1 - fy)
        k[y0, x0 + 1] += fx * (1 - fy)
        k[y0 + 1, x0] += (1 - fx) * fy
        k[y0 + 1, x0 + 1] += fx * fy
    k /= k.sum()
    return cv2.filter2D(rgb, -1, k, borderType=cv2.BORDER_REPLICATE)


def image_motion_px(camera: CameraModel, cam_to_enu_start: np.ndarray,
                    cam_to_enu_end: np.ndarray, p_enu: np.ndarray) -> tuple[float, float]:
    """Image displacement of a scene point between the start and end of an exposure.

    Feed the result to :func:`expose` as ``motion_blur_px``.

    Parameters
    ----------
    camera : CameraModel
    cam_to_enu_start, cam_to_enu_end : (4, 4) float
        Camera poses at the start and end of the exposure.
    p_enu : (3,) float
        A representative scene point (e.g. the ground point at the image centre).

    Returns
    -------
    (du, dv) : tuple of float
        Pixel displacement (0, 0 if the point is behind the camera at either pose).
    """
    p = np.asarray(p_enu, dtype=np.float64).reshape(1, 3)
    uv0, z0 = camera.world_to_pixels(p, cam_to_enu_start)
    uv1, z1 = camera.world_to_pixels(p, cam_to_enu_end)
    if not (z0[0] > 0 and z1[0] > 0):
        return (0.0, 0.0)
    d = uv1[0] - uv0[0]
    return (float(d[0]), float(d[1]))


def mosaic(rgb: np.ndarray) -> np.ndarray:
    """Sample an RGB image through the RGGB colour-filter array.

    Parameters
    ----------
    rgb : (h, w, 3) array

    Returns
    -------
    (h, w) array, same dtype: R at (even, even), G at (even, odd) and (odd, even), B at (odd, odd).
    """
    a = np.asarray(rgb)
    out = np.empty(a.shape[:2], dtype=a.dtype)
    out[0::2, 0::2] = a[0::2, 0::2, 0]
    out[0::2, 1::2] = a[0::2, 1::2, 1]
    out[1::2, 0::2] = a[1::2, 0::2, 1]
    out[1::2, 1::2] = a[1::2, 1::2, 2]
    return out


def expose(
    rgb: np.ndarray,
    settings: CameraSettings,
    rng: np.random.Generator,
    exposure_s: float | None = None,
    response: SensorResponse | None = None,
    motion_blur_px: tuple[float, float] | None = None,
) -> np.ndarray:
    """Form the raw 8-bit Bayer frame from rendered radiance.

    Parameters
    ----------
    rgb : (h, w, 3) uint8
        Rendered linear radiance (:attr:`sensors.render.RenderOutput.rgb`).
    settings : CameraSettings
        Shutter and gain.
    rng : numpy.random.Generator
        Source of the noise: the frame's 64-bit noise key is drawn from it (module notes).
    exposure_s : float, optional
        Actual exposure (trigger mode 1 uses the pulse width); defaults to ``settings.shutter_s``.
    response : SensorResponse, optional
        CCD parameters.
    motion_blur_px : (2,) float, optional
        Image-plane displacement during the exposure (see :func:`motion_blur`).

    Returns
    -------
    (h, w) uint8
        Raw RGGB frame.
    """
    rgb = _check_rgb(rgb)
    params = _exposure_params(settings, rng, exposure_s, response)
    if motion_blur_px is not None:
        rgb = motion_blur(rgb, motion_blur_px)
    key = _frame_key(rng)
    return _expose_kernel(np.ascontiguousarray(rgb), key, 0, 0, rgb.shape[1], _normal_table(),
                          *params)


def _frame_key(rng: np.random.Generator) -> np.uint64:
    """The frame's noise key: one 64-bit draw from ``rng`` (what a frame advances it by)."""
    return np.frombuffer(rng.bytes(8), dtype=np.uint64)[0]


def _exposure_params(settings: CameraSettings, rng: np.random.Generator,
                     exposure_s: float | None, response: SensorResponse | None) -> tuple:
    """Validated ``(qe, scale, dark, read2, full_well, to_dn)`` arguments of the kernel."""
    if not isinstance(rng, np.random.Generator):
        raise SensorValueError(f"rng={rng!r}, expected a numpy.random.Generator")
    resp = response or SensorResponse()
    t = settings.shutter_s if exposure_s is None else float(exposure_s)
    if not (math.isfinite(t) and t > 0):
        raise SensorValueError(f"exposure_s={exposure_s!r}, expected a finite value > 0")
    return (np.asarray(resp.qe, dtype=np.float32), np.float32(resp.signal_e_per_s * t / 255.0),
            np.float32(resp.dark_e_per_s * t), np.float32(resp.read_noise_e**2),
            np.float32(resp.full_well_e),
            np.float32(settings.gain_linear * 255.0 / resp.full_scale_e))


def expose_windows(
    patches,
    windows,
    frame_shape: tuple[int, int],
    settings: CameraSettings,
    rng: np.random.Generator,
    exposure_s: float | None = None,
    response: SensorResponse | None = None,
) -> list[np.ndarray]:
    """Form the raw Bayer frame in windows of it only.

    The frame's noise key is drawn from ``rng`` exactly as :func:`expose` draws it and each
    window's pixels get their own counter-based noise (module notes): every returned window
    equals the same window of ``expose(full_rgb, settings, rng)`` bit for bit, ``rng`` advances
    the same way, and no noise is computed outside the windows.

    Parameters
    ----------
    patches : sequence of (y1 - y0, x1 - x0, 3) uint8
        Rendered radiance of the windows.
    windows : sequence of (x0, y0, x1, y1) int
        Half-open windows of the frame, with even ``x0`` and ``y0`` (the RGGB phase).
    frame_shape : (height, width)
        The whole frame.
    settings, rng, exposure_s, response
        As :func:`expose` (no motion blur: it needs the whole frame).

    Returns
    -------
    list of (y1 - y0, x1 - x0) uint8
        Raw RGGB windows.
    """
    params = _exposure_params(settings, rng, exposure_s, response)
    h, w = (int(v) for v in frame_shape)
    if len(patches) != len(windows):
        raise SensorValueError(f"expose_windows: {len(patches)} patches for {len(windows)} windows")
    key = _frame_key(rng)
    out = []
    for i, (p, win) in enumerate(zip(patches, windows, strict=True)):
        x0, y0, x1, y1 = (int(v) for v in win)
        a = _check_rgb(p)
        if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h) or x0 % 2 or y0 % 2:
            raise SensorValueError(
                f"expose_windows: window {i} = {tuple(win)} must lie in the {w} x {h} frame "
                "with an even origin (RGGB phase)"
            )
        if a.shape[:2] != (y1 - y0, x1 - x0):
            raise SensorValueError(
                f"expose_windows: patch {i} has shape {a.shape}, expected "
                f"({y1 - y0}, {x1 - x0}, 3) for window {tuple(win)}"
            )
        out.append(_expose_kernel_serial(np.ascontiguousarray(a), key, y0, x0, w,
                                         _normal_table(), *params))
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _pixel_bits(key, k):  # pragma: no cover
    """16 noise bits of pixel counter ``k`` under the frame ``key``: the top bits of the
    SplitMix64 output ``mix(key + (k + 1) * 0x9E3779B97F4A7C15)`` (uint64 arithmetic modulo
    2**64)."""
    z = key + (np.uint64(k) + np.uint64(1)) * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return z >> np.uint64(48)


@numba.njit(cache=True, nogil=True, inline="always")
def _expose_row(rgb, key, y0, x0, width, table, qe, scale, dark, read2, full_well, to_dn, i,
                out):  # pragma: no cover
    """Fused RGGB sampling, photon + read noise, full-well clip and 8-bit quantisation of row i
    of a region whose top-left pixel is ``(y0, x0)`` in a ``width``-wide frame.

    Per pixel, with ``x`` the rendered value of the pixel's filter colour and ``n`` the normal
    sample ``table[_pixel_bits(key, frame row * width + frame column)]``:
    ``e = x * qe * scale + dark``; ``e += sqrt(e + read2) * n``; ``e = min(e, full_well)``;
    ``dn = clip(e * to_dn + 0.5, 0, 255.5)`` truncated to uint8.
    """
    base = (y0 + i) * width + x0
    for j in range(out.shape[1]):
        c = (i & 1) + (j & 1)  # 0 = R, 1 = G, 2 = B on RGGB (the region's origin is even)
        e = np.float32(rgb[i, j, c]) * (qe[c] * scale) + dark
        e += np.sqrt(e + read2) * table[_pixel_bits(key, base + j)]
        e = min(e, full_well)
        v = e * to_dn + np.float32(0.5)
        v = min(max(v, np.float32(0.0)), np.float32(255.5))
        out[i, j] = np.uint8(v)


@numba.njit(cache=True, nogil=True, parallel=True)
def _expose_kernel(rgb, key, y0, x0, width, table, qe, scale, dark, read2, full_well,
                   to_dn):  # pragma: no cover
    """The exposure of a region, rows on numba's threads (:func:`_expose_row`)."""
    out = np.empty(rgb.shape[:2], np.uint8)
    for i in numba.prange(rgb.shape[0]):
        _expose_row(rgb, key, y0, x0, width, table, qe, scale, dark, read2, full_well, to_dn, i,
                    out)
    return out


@numba.njit(cache=True, nogil=True)
def _expose_kernel_serial(rgb, key, y0, x0, width, table, qe, scale, dark, read2, full_well,
                          to_dn):  # pragma: no cover
    """The same on the calling thread only (windows: too small to pay for the threads)."""
    out = np.empty(rgb.shape[:2], np.uint8)
    for i in range(rgb.shape[0]):
        _expose_row(rgb, key, y0, x0, width, table, qe, scale, dark, read2, full_well, to_dn, i,
                    out)
    return out


def expected_dn(radiance: float, settings: CameraSettings, exposure_s: float | None = None,
                response: SensorResponse | None = None) -> float:
    """Noise-free DN of a surface of linear radiance ``radiance`` (1.0 = 255 in the render).

    Use it to scale segmentation thresholds to the exposure, e.g.
    ``default_rules(white_level_dn=expected_dn(0.96 * (ambient + sun * sun_up), settings))``.
    """
    resp = response or SensorResponse()
    t = settings.shutter_s if exposure_s is None else float(exposure_s)
    e = min(radiance * resp.signal_e_per_s * t + resp.dark_e_per_s * t, resp.full_well_e)
    return float(min(255.0, e * settings.gain_linear * 255.0 / resp.full_scale_e))


def demosaic(raw: np.ndarray, method: str = "bilinear") -> np.ndarray:
    """Demosaic an RGGB raw frame with OpenCV.

    Parameters
    ----------
    raw : (h, w) uint8
    method : {"bilinear", "ea", "vng"}
        OpenCV's bilinear, edge-aware or variable-number-of-gradients interpolation.

    Returns
    -------
    (h, w, 3) uint8 RGB.
    """
    import cv2

    a = np.asarray(raw)
    if a.ndim != 2 or a.dtype != np.uint8:
        raise SensorValueError(f"raw has shape {a.shape} dtype {a.dtype}, expected (h, w) uint8")
    codes = {"bilinear": BAYER_CODE, "ea": "COLOR_BayerBG2RGB_EA", "vng": "COLOR_BayerBG2RGB_VNG"}
    if method not in codes:
        raise SensorValueError(f"method={method!r}, expected one of {sorted(codes)}")
    return cv2.cvtColor(a, getattr(cv2, codes[method]))
