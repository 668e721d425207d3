"""Sony XCD-X710CR camera model: intrinsics, Brown-Conrady distortion, calibration files, modes.

Frames and conventions
----------------------
* Camera frame: OpenCV (x right, y down, z forward). Points are named ``p_cam``.
* Pixel coordinates: OpenCV convention, the centre of the top-left pixel is (0, 0); ``u`` grows to
  the right (columns), ``v`` downwards (rows).
* Distortion: Brown-Conrady / OpenCV "plumb_bob", coefficients ``(k1, k2, p1, p2, k3)``.

Documented defaults (:meth:`CameraModel.xcd_x710cr`)
---------------------------------------------------
* Sensor: 1/3-type progressive-scan interline CCD (Sony ICX204 class), 1024 x 768 square pixels of
  4.65 um (active area 4.76 x 3.57 mm).
* Lens: a 12 mm C-mount lens (:data:`DEFAULT_FOCAL_LENGTH_M`), giving ``f_px = 12 mm / 4.65 um =
  2580.6 px`` and a field of view of 22.4 x 16.9 deg. Chosen so that a 1 x 1 m white square seen
  face-on at 200 m still covers ~170 px, and the 5 m vehicle at 150 m spans ~86 px.
* Principal point: the image centre, ``((w - 1) / 2, (h - 1) / 2) = (511.5, 383.5)``.
* Distortion: mild barrel typical of a 12 mm C-mount lens, :data:`DEFAULT_DISTORTION`
  (about 3 px at the image corners). Replace with a real calibration via :func:`load_calibration`.

Settings: shutter 10 us .. 17.5 s, gain 0 .. 18 dB; sensor modes in :data:`XCD_X710CR_MODES`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from sensors.errors import SensorValueError

__all__ = [
    "DEFAULT_DISTORTION",
    "DEFAULT_FOCAL_LENGTH_M",
    "GAIN_RANGE_DB",
    "PIXEL_SIZE_M",
    "SHUTTER_RANGE_S",
    "XCD_X710CR_MODES",
    "CameraModel",
    "CameraSettings",
    "SensorMode",
    "check_pose",
    "load_calibration",
    "look_at",
    "save_calibration",
]

#: Pixel pitch of the XCD-X710CR's 1/3-type CCD (square pixels), metres.
PIXEL_SIZE_M = 4.65e-6
#: Full sensor resolution (width, height).
FULL_RESOLUTION = (1024, 768)
#: Chosen C-mount lens focal length, metres (see module docstring).
DEFAULT_FOCAL_LENGTH_M = 12.0e-3
#: Default Brown-Conrady coefficients (k1, k2, p1, p2, k3) of the modelled 12 mm lens.
DEFAULT_DISTORTION = (-0.08, 0.12, 0.0005, -0.0003, 0.0)
#: Shutter range of the XCD-X710CR, seconds (inclusive).
SHUTTER_RANGE_S = (10e-6, 17.5)
#: Gain range of the XCD-X710CR, dB (inclusive).
GAIN_RANGE_DB = (0.0, 18.0)
#: Modelled readout timing: per-line transfer time and fixed per-frame overhead (seconds), chosen so
#: a full 768-row frame takes exactly 1/30 s.
LINE_TIME_S = 40e-6
FRAME_OVERHEAD_S = 1.0 / 30.0 - 768 * LINE_TIME_S


@dataclass(frozen=True)
class SensorMode:
    """One readout mode of the sensor.

    Parameters
    ----------
    name : str
        Mode name (key of :data:`XCD_X710CR_MODES`).
    binning : int
        1 (none) or 2 (2 x 2 binning); output pixels are ``binning`` sensor pixels wide.
    roi : tuple of int
        Region of interest on the full sensor ``(x0, y0, width, height)`` in full-resolution pixels.
    max_fps : float
        Maximum frame rate of the mode, frames per second.
    """

    name: str
    binning: int
    roi: tuple[int, int, int, int]
    max_fps: float

    @property
    def width(self) -> int:
        """Output image width in pixels."""
        return self.roi[2] // self.binning

    @property
    def height(self) -> int:
        """Output image height in pixels."""
        return self.roi[3] // self.binning

    @property
    def min_frame_period_s(self) -> float:
        """Shortest time between two frames, seconds."""
        return 1.0 / self.max_fps


def _readout_fps(rows: int) -> float:
    return 1.0 / (FRAME_OVERHEAD_S + rows * LINE_TIME_S)


def partial_scan_mode(name: str, x0: int, y0: int, width: int, height: int) -> SensorMode:
    """Build a partial-scan (Format 7 style) mode reading only rows ``y0 .. y0 + height``.

    The frame rate limit follows the modelled readout ``1 / (overhead + rows * line_time)``.

    Raises
    ------
    SensorValueError
        If the region is not inside the 1024 x 768 sensor or not a multiple of 4 pixels.
    """
    fw, fh = FULL_RESOLUTION
    for key, val in (("x0", x0), ("y0", y0), ("width", width), ("height", height)):
        if not isinstance(val, int | np.integer) or val < 0 or val % 4:
            raise SensorValueError(
                f"partial_scan_mode: {key}={val!r}, expected a non-negative multiple of 4"
            )
    if width == 0 or height == 0 or x0 + width > fw or y0 + height > fh:
        raise SensorValueError(
            f"partial_scan_mode: roi (x0={x0}, y0={y0}, width={width}, height={height}) "
            f"is not a non-empty region inside the {fw}x{fh} sensor"
        )
    return SensorMode(name, 1, (int(x0), int(y0), int(width), int(height)), _readout_fps(height))


#: Modelled XCD-X710CR modes: full frame at 30 fps; 2x2 binning; a centred half-height partial scan.
XCD_X710CR_MODES: dict[str, SensorMode] = {
    "full": SensorMode("full", 1, (0, 0, 1024, 768), 30.0),
    "binning2x2": SensorMode("binning2x2", 2, (0, 0, 1024, 768), _readout_fps(384)),
    "partial_half": partial_scan_mode("partial_half", 0, 192, 1024, 384),
}


def _check_finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SensorValueError(f"{name}={value!r}, expected a finite number") from None
    if not math.isfinite(v):
        raise SensorValueError(f"{name}={value!r}, expected a finite number")
    return v


@dataclass(frozen=True)
class CameraSettings:
    """Exposure settings of the camera.

    Parameters
    ----------
    shutter_s : float
        Shutter (exposure) time, seconds, in :data:`SHUTTER_RANGE_S` (10 us .. 17.5 s).
    gain_db : float
        Analogue gain in dB, in :data:`GAIN_RANGE_DB` (0 .. 18 dB).
    mode : str
        Sensor mode name, a key of :data:`XCD_X710CR_MODES`.
    """

    shutter_s: float = 1.0e-3
    gain_db: float = 0.0
    mode: str = "full"

    def __post_init__(self) -> None:
        s = _check_finite("shutter_s", self.shutter_s)
        lo, hi = SHUTTER_RANGE_S
        if not lo <= s <= hi:
            raise SensorValueError(
                f"shutter_s={self.shutter_s!r} s is out of range, expected {lo:g} .. {hi:g} s"
            )
        g = _check_finite("gain_db", self.gain_db)
        lo, hi = GAIN_RANGE_DB
        if not lo <= g <= hi:
            raise SensorValueError(
                f"gain_db={self.gain_db!r} dB is out of range, expected {lo:g} .. {hi:g} dB"
            )
        if self.mode not in XCD_X710CR_MODES:
            raise SensorValueError(
                f"mode={self.mode!r} is unknown, expected one of {sorted(XCD_X710CR_MODES)}"
            )

    @property
    def sensor_mode(self) -> SensorMode:
        """The :class:`SensorMode` named by :attr:`mode`."""
        return XCD_X710CR_MODES[self.mode]

    @property
    def gain_linear(self) -> float:
        """Gain as an amplitude factor, ``10 ** (gain_db / 20)``."""
        return 10.0 ** (self.gain_db / 20.0)

    def max_frame_rate(self, exposure_s: float | None = None) -> float:
        """Highest trigger rate the camera follows with this exposure, frames per second.

        An interline CCD exposes the next frame while the previous one is read out, so the limit is
        ``1 / max(mode frame period, exposure + 1 ms)`` (1 ms: modelled transfer/reset time).

        Parameters
        ----------
        exposure_s : float, optional
            Exposure time; defaults to :attr:`shutter_s` (trigger mode 0).
        """
        e = self.shutter_s if exposure_s is None else float(exposure_s)
        return 1.0 / max(self.sensor_mode.min_frame_period_s, e + 1.0e-3)


def _as_points(name: str, arr: np.ndarray, ncols: int) -> np.ndarray:
    a = np.asarray(arr, dtype=np.float64)
    if a.ndim == 1 and a.shape[0] == ncols:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != ncols:
        raise SensorValueError(f"{name} has shape {np.shape(arr)}, expected (n, {ncols})")
    return a


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera with Brown-Conrady distortion (OpenCV conventions).

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    fx, fy : float
        Focal lengths in pixels (> 0).
    cx, cy : float
        Principal point in pixels (OpenCV convention: centre of pixel (0, 0) is (0, 0)).
    dist : tuple of 5 float
        Distortion ``(k1, k2, p1, p2, k3)``.
    pixel_size_m : float
        Pixel pitch in metres (of the output pixels, i.e. including binning).
    name : str
        Camera name written to calibration files.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    pixel_size_m: float = PIXEL_SIZE_M
    name: str = "xcd_x710cr"
    _K: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for key in ("width", "height"):
            val = getattr(self, key)
            if not isinstance(val, int | np.integer) or isinstance(val, bool) or val <= 0:
                raise SensorValueError(f"{key}={val!r}, expected a positive integer (pixels)")
        for key in ("fx", "fy", "pixel_size_m"):
            val = _check_finite(key, getattr(self, key))
            if val <= 0:
                raise SensorValueError(f"{key}={getattr(self, key)!r}, expected > 0")
        for key in ("cx", "cy"):
            _check_finite(key, getattr(self, key))
        d = tuple(float(_check_finite(f"dist[{i}]", x)) for i, x in enumerate(self.dist))
        if len(d) != 5:
            raise SensorValueError(
                f"dist has {len(d)} coefficients {self.dist!r}, expected 5 (k1, k2, p1, p2, k3)"
            )
        object.__setattr__(self, "dist", d)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        K = np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
        K.setflags(write=False)
        object.__setattr__(self, "_K", K)

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_physical(
        cls,
        focal_length_m: float,
        pixel_size_m: float = PIXEL_SIZE_M,
        width: int = FULL_RESOLUTION[0],
        height: int = FULL_RESOLUTION[1],
        principal_point: tuple[float, float] | None = None,
        dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0),
        name: str = "xcd_x710cr",
    ) -> CameraModel:
        """Intrinsics from the lens focal length and the pixel pitch (square pixels).

        Parameters
        ----------
        focal_length_m : float
            Lens focal length in metres (> 0).
        pixel_size_m : float
            Pixel pitch in metres (> 0).
        width, height : int
            Image size in pixels.
        principal_point : (2,) float, optional
            ``(cx, cy)``; defaults to the image centre ``((w - 1) / 2, (h - 1) / 2)``.
        dist : tuple of 5 float
            Distortion coefficients.
        name : str
            Camera name.

        Raises
        ------
        SensorValueError
            If the focal length or pixel size is not a positive finite number.
        """
        f = _check_finite("focal_length_m", focal_length_m)
        if f <= 0:
            raise SensorValueError(f"focal_length_m={focal_length_m!r}, expected > 0 (metres)")
        p = _check_finite("pixel_size_m", pixel_size_m)
        if p <= 0:
            raise SensorValueError(f"pixel_size_m={pixel_size_m!r}, expected > 0 (metres)")
        if principal_point is None:
            principal_point = ((width - 1) / 2.0, (height - 1) / 2.0)
        fpx = f / p
        return cls(width, height, fpx, fpx, principal_point[0], principal_point[1], dist, p, name)

    @classmethod
    def xcd_x710cr(
        cls,
        focal_length_m: float = DEFAULT_FOCAL_LENGTH_M,
        dist: tuple[float, float, float, float, float] = DEFAULT_DISTORTION,
        mode: str = "full",
    ) -> CameraModel:
        """The documented default XCD-X710CR with the chosen lens, in a sensor mode."""
        cam = cls.from_physical(focal_length_m, PIXEL_SIZE_M, *FULL_RESOLUTION, dist=dist)
        return cam.for_mode(mode)

    def for_mode(self, mode: str | SensorMode) -> CameraModel:
        """This full-resolution camera as seen through a sensor mode (ROI crop and binning).

        Raises
        ------
        SensorValueError
            If the mode is unknown or this camera is not the full 1024 x 768 resolution.
        """
        if isinstance(mode, str):
            if mode not in XCD_X710CR_MODES:
                raise SensorValueError(
                    f"mode={mode!r} is unknown, expected one of {sorted(XCD_X710CR_MODES)}"
                )
            mode = XCD_X710CR_MODES[mode]
        if mode.roi == (0, 0, *FULL_RESOLUTION) and mode.binning == 1:
            return self
        if (self.width, self.height) != FULL_RESOLUTION:
            raise SensorValueError(
                f"for_mode: camera is {self.width}x{self.height}, expected the full "
                f"{FULL_RESOLUTION[0]}x{FULL_RESOLUTION[1]} to apply mode {mode.name!r}"
            )
        b = mode.binning
        x0, y0 = mode.roi[:2]
        # Binned pixel j covers sensor pixels b*j .. b*j + b - 1, centred at b*j + (b - 1) / 2.
        cx = (self.cx - x0 - (b - 1) / 2.0) / b
        cy = (self.cy - y0 - (b - 1) / 2.0) / b
        return replace(
            self, width=mode.width, height=mode.height, fx=self.fx / b, fy=self.fy / b,
            cx=cx, cy=cy, pixel_size_m=self.pixel_size_m * b,
        )

    def window(self, x0: int, y0: int, width: int, height: int, scale: int = 1) -> CameraModel:
        """The window ``[x0, x0 + width) x [y0, y0 + height)`` of this camera's pixels, sampled
        ``scale`` times finer per side: the same rays (focal length, distortion), the principal
        point shifted (and scaled about pixel centres), the pixel pitch divided by ``scale``.

        A window renders exactly the part of the full frame it covers (the distortion and the
        pixel-area map are functions of the full frame's coordinates).
        """
        if isinstance(scale, bool) or not isinstance(scale, int) or scale < 1:
            raise SensorValueError(f"window: scale={scale!r}, expected an integer >= 1")
        return replace(self, width=int(width) * scale, height=int(height) * scale,
                       fx=self.fx * scale, fy=self.fy * scale,
                       cx=(self.cx - x0) * scale + (scale - 1) / 2.0,
                       cy=(self.cy - y0) * scale + (scale - 1) / 2.0,
                       pixel_size_m=self.pixel_size_m / scale)

    def with_size(self, width: int, height: int) -> CameraModel:
        """Same focal length and distortion, a ``width x height`` window centred on the axis.

        Useful for cheap renders of a centred object at full angular resolution.
        """
        return replace(self, width=int(width), height=int(height),
                       cx=(width - 1) / 2.0, cy=(height - 1) / 2.0)

    # ----------------------------------------------------------------- properties
    @property
    def K(self) -> np.ndarray:
        """(3, 3) float, camera matrix (read-only)."""
        return self._K

    @property
    def dist_coeffs(self) -> np.ndarray:
        """(5,) float, ``(k1, k2, p1, p2, k3)`` (a fresh copy)."""
        return np.array(self.dist, dtype=np.float64)

    @property
    def f_px(self) -> float:
        """Mean focal length in pixels, ``(fx + fy) / 2``."""
        return 0.5 * (self.fx + self.fy)

    @property
    def focal_length_m(self) -> float:
        """Lens focal length implied by ``fx`` and the pixel pitch, metres."""
        return self.fx * self.pixel_size_m

    @property
    def has_distortion(self) -> bool:
        """True if any distortion coefficient is non-zero."""
        return any(d != 0.0 for d in self.dist)

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Horizontal and vertical pinhole field of view, degrees."""
        return (
            math.degrees(2 * math.atan(self.width / 2 / self.fx)),
            math.degrees(2 * math.atan(self.height / 2 / self.fy)),
        )

    # ----------------------------------------------------------------- geometry
    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Apply distortion and the camera matrix to normalised coordinates.

        Parameters
        ----------
        xy : (n, 2) float
            Ideal normalised coordinates ``(X / Z, Y / Z)``.

        Returns
        -------
        (n, 2) float
            Pixel coordinates, identical to ``cv2.projectPoints`` (same formula).
        """
        xy = _as_points("xy", xy, 2)
        k1, k2, p1, p2, k3 = self.dist
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([self.fx * xd + self.cx, self.fy * yd + self.cy], axis=1)

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """Project camera-frame points to (distorted) pixel coordinates.

        Parameters
        ----------
        p_cam : (n, 3) float
            Points in the camera frame; must have ``z > 0``.

        Returns
        -------
        (n, 2) float
            Pixel coordinates ``(u, v)``.

        Raises
        ------
        SensorValueError
            If the shape is wrong or a point is not in front of the camera.
        """
        p = _as_points("p_cam", p_cam, 3)
        bad = np.flatnonzero(~(p[:, 2] > 0))
        if bad.size:
            raise SensorValueError(
                f"p_cam[{bad[0]}] = {p[bad[0]].tolist()} is not in front of the camera "
                f"(expected z > 0)"
            )
        return self.distort_normalized(p[:, :2] / p[:, 2:3])

    def undistort_pixels(self, uv: np.ndarray, iterations: int = 20) -> np.ndarray:
        """Invert :meth:`distort_normalized`: pixels to ideal normalised coordinates.

        Gauss-Newton on the exact forward model with the analytic 2 x 2 Jacobian, started at the
        linear undistortion; converges to ~1e-12 in a few steps for lens-like distortion.

        Parameters
        ----------
        uv : (n, 2) float
            Distorted pixel coordinates.
        iterations : int
            Maximum Newton steps.

        Returns
        -------
        (n, 2) float
            Normalised coordinates ``(X / Z, Y / Z)``.
        """
        uv = _as_points("uv", uv, 2)
        xd = (uv[:, 0] - self.cx) / self.fx
        yd = (uv[:, 1] - self.cy) / self.fy
        if not self.has_distortion:
            return np.stack([xd, yd], axis=1)
        k1, k2, p1, p2, k3 = self.dist
        x, y = xd.copy(), yd.copy()
        for _ in range(iterations):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
            fx_ = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
            fy_ = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
            j11 = radial + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
            j12 = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
            j21 = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
            j22 = radial + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
            det = j11 * j22 - j12 * j21
            dx = (j22 * fx_ - j12 * fy_) / det
            dy = (-j21 * fx_ + j11 * fy_) / det
            x -= dx
            y -= dy
            if max(np.max(np.abs(dx), initial=0.0), np.max(np.abs(dy), initial=0.0)) < 1e-15:
                break
        return np.stack([x, y], axis=1)

    def back_project(self, uv: np.ndarray) -> np.ndarray:
        """Unit viewing rays in the camera frame for distorted pixel coordinates.

        Parameters
        ----------
        uv : (n, 2) float
            Pixel coordinates.

        Returns
        -------
        (n, 3) float
            Unit vectors (z > 0) such that ``project(ray) == uv``.
        """
        xy = self.undistort_pixels(uv)
        rays = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)

    def world_to_pixels(self, p_enu: np.ndarray, cam_to_enu: np.ndarray) -> tuple[np.ndarray,
                                                                                 np.ndarray]:
        """Project ENU points through a camera pose.

        Parameters
        ----------
        p_enu : (n, 3) float
            Points in the local ENU frame.
        cam_to_enu : (4, 4) float
            Camera-to-ENU rigid transform (camera frame is OpenCV).

        Returns
        -------
        uv : (n, 2) float
            Pixel coordinates (NaN for points behind the camera).
        z : (n,) float
            Depth along the optical axis (camera z), metres.
        """
        p = _as_points("p_enu", p_enu, 3)
        T = check_pose("cam_to_enu", cam_to_enu)
        R, t = T[:3, :3], T[:3, 3]
        p_cam = (p - t) @ R
        z = p_cam[:, 2]
        uv = np.full((p.shape[0], 2), np.nan)
        ok = z > 1e-9
        if np.any(ok):
            uv[ok] = self.distort_normalized(p_cam[ok, :2] / z[ok, None])
        return uv, z

    def pixel_area_weights(self) -> np.ndarray:
        """(height, width) float32: area of each distorted pixel measured in pinhole pixels.

        ``w = |det d(undistorted px) / d(distorted px)|``, so ``sum(w[mask])`` is a blob's area in
        an ideal (undistorted) pinhole image with the same ``fx, fy``. All ones without distortion.
        """
        if not self.has_distortion:
            return np.ones((self.height, self.width), np.float32)
        u = np.arange(self.width + 1, dtype=np.float64) - 0.5
        v = np.arange(self.height + 1, dtype=np.float64) - 0.5
        uu, vv = np.meshgrid(u, v)
        xy = self.undistort_pixels(np.stack([uu.ravel(), vv.ravel()], axis=1))
        X = (xy[:, 0] * self.fx).reshape(uu.shape)
        Y = (xy[:, 1] * self.fy).reshape(uu.shape)
        # Area of each pixel's undistorted quad (corners 00, 10, 11, 01) by the shoelace formula.
        x00, x10, x11, x01 = X[:-1, :-1], X[:-1, 1:], X[1:, 1:], X[1:, :-1]
        y00, y10, y11, y01 = Y[:-1, :-1], Y[:-1, 1:], Y[1:, 1:], Y[1:, :-1]
        area = 0.5 * np.abs((x11 - x00) * (y01 - y10) - (x01 - x10) * (y11 - y00))
        return area.astype(np.float32)


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_LAST_ROW.setflags(write=False)
_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


def check_pose(name: str, T: np.ndarray) -> np.ndarray:
    """Validate a (4, 4) rigid transform; return it as float64.

    Raises
    ------
    SensorValueError
        If the shape is wrong, values are not finite, the last row is not ``[0, 0, 0, 1]`` or the
        rotation block is not orthonormal with determinant +1 (tolerance 1e-6).
    """
    a = np.asarray(T, dtype=np.float64)
    if a.shape != (4, 4):
        raise SensorValueError(f"{name} has shape {np.shape(T)}, expected (4, 4)")
    if not np.isfinite(a).all():
        raise SensorValueError(f"{name} has non-finite entries: {a.tolist()}")
    # np.allclose(a[3], [0, 0, 0, 1], atol=1e-9) without its overhead (called every frame)
    if not (np.abs(a[3] - _LAST_ROW) <= 1e-9 + 1e-5 * _LAST_ROW).all():
        raise SensorValueError(f"{name} last row is {a[3].tolist()}, expected [0, 0, 0, 1]")
    R = a[:3, :3]
    err = float(np.abs(R.T @ R - _EYE3).max())
    # with |R^T R - I| <= 1e-6 the determinant is +-1 to 1e-5: its sign by the triple product
    # (called every frame; np.linalg.det costs ten times more)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    det = r00 * (r11 * r22 - r12 * r21) - r01 * (r10 * r22 - r12 * r20) \
        + r02 * (r10 * r21 - r11 * r20)
    if err > 1e-6 or det < 0:
        raise SensorValueError(
            f"{name} rotation block is not a proper rotation (|R^T R - I|max = {err:.3g}, "
            f"det = {np.linalg.det(R):.6g}); expected orthonormal with det +1"
        )
    return a


# --------------------------------------------------------------------- calibration files
def _read_matrix(fs, key: str, path: str, shape: tuple[int, ...] | None) -> np.ndarray:
    node = fs.getNode(key)
    if node.empty() or node.isNone():
        raise SensorValueError(f"{path}: key {key!r} is missing")
    if node.isMap():
        data = node.getNode("data")
        if data.empty() or not data.isSeq():
            raise SensorValueError(f"{path}: {key}.data is missing or not a list")
        vals = np.array([data.at(i).real() for i in range(data.size())], dtype=np.float64)
        rows, cols = int(node.getNode("rows").real()), int(node.getNode("cols").real())
        if rows * cols != vals.size:
            raise SensorValueError(
                f"{path}: {key} declares rows={rows} cols={cols} but has {vals.size} values"
            )
        mat = vals.reshape(rows, cols)
    elif node.isSeq():
        mat = np.array([node.at(i).real() for i in range(node.size())], dtype=np.float64)
    else:
        raise SensorValueError(f"{path}: {key} is not a matrix (expected rows/cols/data)")
    if shape is not None and mat.size != int(np.prod(shape)):
        raise SensorValueError(
            f"{path}: {key} has {mat.size} values, expected {int(np.prod(shape))} (shape {shape})"
        )
    return mat.reshape(shape) if shape is not None else mat.ravel()


def load_calibration(
    path: str | os.PathLike, expected_size: tuple[int, int] | None = None,
    pixel_size_m: float = PIXEL_SIZE_M,
) -> CameraModel:
    """Read an OpenCV (FileStorage) or ROS ``camera_calibration`` YAML file.

    Keys used: ``image_width``, ``image_height``, ``camera_matrix`` (3 x 3),
    ``distortion_coefficients`` (4, 5 or 8 values; 4 means k3 = 0, terms past k3 must be 0) and
    optionally ``camera_name`` and ``distortion_model`` (must be ``plumb_bob`` if present).

    Parameters
    ----------
    path : path-like
        YAML file.
    expected_size : (2,) int, optional
        ``(width, height)`` the caller's sensor mode delivers; a mismatch is an error.
    pixel_size_m : float
        Pixel pitch to attach to the model (not stored in the file).

    Raises
    ------
    SensorValueError
        Missing file or key, malformed matrix, unsupported model, or resolution mismatch.
    """
    import cv2

    p = Path(path)
    if not p.is_file():
        what = "is not a regular file" if p.exists() else "does not exist"
        raise SensorValueError(f"calibration file {str(p)!r} {what}")
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except cv2.error as exc:
        raise SensorValueError(f"{p}: not a readable YAML calibration file ({exc})") from None
    except SystemError:  # what OpenCV's parser raises on some text that is not YAML
        raise SensorValueError(f"{p}: not a readable YAML calibration file") from None
    try:
        if not fs.isOpened():
            raise SensorValueError(f"{p}: could not be opened as a YAML calibration file")
        sizes = {}
        for key in ("image_width", "image_height"):
            node = fs.getNode(key)
            if node.empty() or not node.isInt():
                raise SensorValueError(f"{p}: key {key!r} is missing or not an integer")
            sizes[key] = int(node.real())
        model = fs.getNode("distortion_model")
        if not model.empty() and model.isString() and model.string() not in ("plumb_bob",
                                                                              "rational_polynomial"):
            raise SensorValueError(
                f"{p}: distortion_model={model.string()!r}, expected 'plumb_bob'"
            )
        K = _read_matrix(fs, "camera_matrix", str(p), (3, 3))
        d = _read_matrix(fs, "distortion_coefficients", str(p), None)
        name_node = fs.getNode("camera_name")
        name = name_node.string() if not name_node.empty() and name_node.isString() else "camera"
    finally:
        fs.release()
    if d.size not in (4, 5, 8, 12, 14):
        raise SensorValueError(
            f"{p}: distortion_coefficients has {d.size} values, expected 4, 5 or 8"
        )
    if d.size > 5 and np.any(d[5:] != 0):
        raise SensorValueError(
            f"{p}: distortion_coefficients[5:] = {d[5:].tolist()}, only k1 k2 p1 p2 k3 are "
            "modelled (expected zeros)"
        )
    d5 = np.zeros(5)
    d5[: min(5, d.size)] = d[:5]
    if K[0, 1] != 0 or np.any(K[2] != [0, 0, 1]) or K[1, 0] != 0:
        raise SensorValueError(f"{p}: camera_matrix {K.tolist()} is not of the form "
                               "[[fx,0,cx],[0,fy,cy],[0,0,1]]")
    w, h = sizes["image_width"], sizes["image_height"]
    if expected_size is not None and (w, h) != tuple(expected_size):
        raise SensorValueError(
            f"{p}: image_width x image_height = {w}x{h}, expected {expected_size[0]}x"
            f"{expected_size[1]} (the camera mode's resolution)"
        )
    return CameraModel(
        w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
        tuple(float(x) for x in d5), pixel_size_m, name,
    )


def _fmt(vals: np.ndarray) -> str:
    return "[" + ", ".join(repr(float(v)) for v in np.ravel(vals)) + "]"


def save_calibration(camera: CameraModel, path: str | os.PathLike, style: str = "ros") -> None:
    """Write a calibration YAML file.

    Parameters
    ----------
    camera : CameraModel
        The model to write.
    path : path-like
        Output file.
    style : {"ros", "opencv"}
        ``"ros"``: the ``camera_calibration_parsers`` layout (camera_name, image_width,
        image_height, camera_matrix, distortion_model, distortion_coefficients,
        rectification_matrix, projection_matrix). ``"opencv"``: ``cv2.FileStorage`` with
        ``!!opencv-matrix`` nodes. Both are read back by :func:`load_calibration`.
    """
    p = Path(path)
    if style == "ros":
        K = camera.K
        P = np.hstack([K, np.zeros((3, 1))])
        lines = [
            f"image_width: {camera.width}",
            f"image_height: {camera.height}",
            f"camera_name: {camera.name}",
            "camera_matrix:", "  rows: 3", "  cols: 3", f"  data: {_fmt(K)}",
            "distortion_model: plumb_bob",
            "distortion_coefficients:", "  rows: 1", "  cols: 5",
            f"  data: {_fmt(camera.dist_coeffs)}",
            "rectification_matrix:", "  rows: 3", "  cols: 3", f"  data: {_fmt(np.eye(3))}",
            "projection_matrix:", "  rows: 3", "  cols: 4", f"  data: {_fmt(P)}",
        ]
        p.write_text("\n".join(lines) + "\n")
    elif style == "opencv":
        import cv2

        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
        fs.write("camera_name", camera.name)
        fs.write("image_width", camera.width)
        fs.write("image_height", camera.height)
        fs.write("camera_matrix", camera.K.copy())
        fs.write("distortion_model", "plumb_bob")
        fs.write("distortion_coefficients", camera.dist_coeffs.reshape(1, 5))
        fs.release()
    else:
        raise SensorValueError(f"style={style!r}, expected 'ros' or 'opencv'")


def look_at(eye_enu: np.ndarray, target_enu: np.ndarray,
            up_enu: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-ENU transform of an OpenCV camera at ``eye`` looking at ``target``.

    Parameters
    ----------
    eye_enu, target_enu : (3,) float
        Camera position and the point on the optical axis, ENU metres.
    up_enu : (3,) float
        World direction that appears "up" in the image (image y points away from it).

    Returns
    -------
    (4, 4) float
        ``cam_to_enu``; columns 0..2 of the rotation are the camera x (right), y (down), z
        (forward) axes in ENU.

    Raises
    ------
    SensorValueError
        If eye == target or the view direction is parallel to ``up``.
    """
    eye = np.asarray(eye_enu, dtype=np.float64).reshape(3)
    tgt = np.asarray(target_enu, dtype=np.float64).reshape(3)
    z = tgt - eye
    n = np.linalg.norm(z)
    if not n > 0:
        raise SensorValueError(f"look_at: eye {eye.tolist()} equals target {tgt.tolist()}")
    z /= n
    x = np.cross(z, np.asarray(up_enu, dtype=np.float64))
    nx = np.linalg.norm(x)
    if nx < 1e-9:
        raise SensorValueError(
            f"look_at: view direction {z.tolist()} is parallel to up {list(up_enu)}"
        )
    x /= nx
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T
