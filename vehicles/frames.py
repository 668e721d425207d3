"""Geodetic (WGS-84) and local ENU frames, and attitude conversions.

Conventions (DESIGN.md):

- local frame ENU: x east, y north, z up, at a geodetic origin (WGS-84 ellipsoid);
- body frame: x forward, y right, z down;
- Euler angles (roll, pitch, yaw) are the aerospace 3-2-1 sequence of the body relative to
  local NED (yaw from north, clockwise seen from above);
- quaternions are scalar first ``(w, x, y, z)``;
- ``body_to_enu`` is the rotation matrix ``R`` with ``v_enu = R @ v_body``.

The geodesy is closed form (no pymap3d at run time); the tests check it against pymap3d.
Scalar helpers (``*_scalar``) use :mod:`math` only: they are the ones called in the control loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicles.errors import VehicleValueError

#: WGS-84 semi-major axis (m).
WGS84_A = 6378137.0
#: WGS-84 flattening.
WGS84_F = 1.0 / 298.257223563
#: WGS-84 first eccentricity squared.
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_B = WGS84_A * (1.0 - WGS84_F)
_EP2 = (WGS84_A**2 - WGS84_B**2) / WGS84_B**2

#: Rotation taking NED vectors to ENU vectors (its own inverse).
NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def geodetic_to_ecef(lat, lon, h):
    """Geodetic WGS-84 coordinates to ECEF.

    Parameters
    ----------
    lat, lon : float or (n,) float
        Geodetic latitude and longitude (rad).
    h : float or (n,) float
        Height above the ellipsoid (m).

    Returns
    -------
    (3,) or (n, 3) float
        ECEF position (m).
    """
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    h = np.asarray(h, dtype=float)
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    x = (n + h) * cl * np.cos(lon)
    y = (n + h) * cl * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * sl
    return np.stack([x, y, z], axis=-1)


def ecef_to_geodetic(p_ecef):
    """ECEF to geodetic WGS-84 coordinates (Bowring start, two Newton refinements).

    Parameters
    ----------
    p_ecef : (3,) or (n, 3) float
        ECEF position (m).

    Returns
    -------
    lat, lon, h : float or (n,) float
        Geodetic latitude, longitude (rad) and ellipsoidal height (m).
    """
    p = np.asarray(p_ecef, dtype=float)
    if p.shape[-1] != 3:
        raise VehicleValueError(f"p_ecef must have shape (3,) or (n, 3), got {p.shape}")
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    lon = np.arctan2(y, x)
    r = np.hypot(x, y)
    # Bowring's initial parametric latitude, then iterate the exact relation.
    beta = np.arctan2(z * WGS84_A, r * WGS84_B)
    lat = np.arctan2(
        z + _EP2 * WGS84_B * np.sin(beta) ** 3, r - WGS84_E2 * WGS84_A * np.cos(beta) ** 3
    )
    for _ in range(3):
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
        lat = np.arctan2(
            z + _EP2 * WGS84_B * np.sin(beta) ** 3, r - WGS84_E2 * WGS84_A * np.cos(beta) ** 3
        )
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    h = r * cl + z * sl - WGS84_A * WGS84_A / n
    return lat, lon, h


def _ecef_to_enu_matrix(lat0: float, lon0: float) -> np.ndarray:
    sl, cl = math.sin(lat0), math.cos(lat0)
    so, co = math.sin(lon0), math.cos(lon0)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


@dataclass(frozen=True)
class LocalFrame:
    """Local ENU frame at a WGS-84 geodetic origin.

    Parameters
    ----------
    lat0, lon0 : float
        Origin geodetic latitude and longitude (rad).
    h0 : float
        Origin ellipsoidal height (m).
    """

    lat0: float
    lon0: float
    h0: float = 0.0

    def __post_init__(self) -> None:
        for name, val in (("lat0", self.lat0), ("lon0", self.lon0), ("h0", self.h0)):
            if not math.isfinite(val):
                raise VehicleValueError(f"LocalFrame.{name} must be finite, got {val!r}")
        if abs(self.lat0) > math.pi / 2:
            raise VehicleValueError(
                f"LocalFrame.lat0 must be in [-pi/2, pi/2] rad, got {self.lat0!r} "
                "(did you pass degrees? use LocalFrame.from_degrees)"
            )
        object.__setattr__(self, "_r", _ecef_to_enu_matrix(self.lat0, self.lon0))
        object.__setattr__(self, "_o", geodetic_to_ecef(self.lat0, self.lon0, self.h0))
        sl, cl = math.sin(self.lat0), math.cos(self.lat0)
        so, co = math.sin(self.lon0), math.cos(self.lon0)
        object.__setattr__(self, "_trig", (sl, cl, so, co))

    @classmethod
    def from_degrees(cls, lat0_deg: float, lon0_deg: float, h0: float = 0.0) -> LocalFrame:
        """Build a frame from an origin in degrees (and metres)."""
        return cls(math.radians(lat0_deg), math.radians(lon0_deg), float(h0))

    @property
    def ecef_to_enu(self) -> np.ndarray:
        """(3, 3) rotation with ``v_enu = R @ v_ecef``."""
        return self._r.copy()

    def geodetic_to_enu(self, lat, lon, h) -> np.ndarray:
        """Geodetic (rad, rad, m) to ENU (m); scalars give (3,), arrays (n,) give (n, 3)."""
        d = geodetic_to_ecef(lat, lon, h) - self._o
        return d @ self._r.T

    def enu_to_geodetic(self, p_enu):
        """ENU (3,) or (n, 3) in m to geodetic ``(lat, lon, h)`` (rad, rad, m)."""
        p = np.asarray(p_enu, dtype=float)
        if p.shape[-1] != 3:
            raise VehicleValueError(f"p_enu must have shape (3,) or (n, 3), got {p.shape}")
        return ecef_to_geodetic(p @ self._r + self._o)

    def geodetic_to_enu_scalar(
        self, lat: float, lon: float, h: float
    ) -> tuple[float, float, float]:
        """Scalar, allocation-free version of :meth:`geodetic_to_enu` (control loop)."""
        sl = math.sin(lat)
        cl = math.cos(lat)
        n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * sl * sl)
        x = (n + h) * cl * math.cos(lon) - self._o[0]
        y = (n + h) * cl * math.sin(lon) - self._o[1]
        z = (n * (1.0 - WGS84_E2) + h) * sl - self._o[2]
        sl0, cl0, so0, co0 = self._trig
        e = -so0 * x + co0 * y
        nn = -sl0 * co0 * x - sl0 * so0 * y + cl0 * z
        u = cl0 * co0 * x + cl0 * so0 * y + sl0 * z
        return e, nn, u


def euler_to_matrix_ned(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) ``body_to_ned`` rotation from aerospace 3-2-1 Euler angles (rad)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
            [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
            [-sp, sr * cp, cr * cp],
        ]
    )


def body_to_enu_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) ``body_to_enu`` rotation from aerospace Euler angles relative to NED (rad)."""
    return NED_TO_ENU @ euler_to_matrix_ned(roll, pitch, yaw)


def euler_to_quaternion_enu(
    roll: float, pitch: float, yaw: float
) -> tuple[float, float, float, float]:
    """``body_to_enu`` quaternion ``(w, x, y, z)``, ``w >= 0``, from aerospace Euler angles (rad)
    relative to NED (scalar arithmetic only: the fast path of the vehicle state)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    # left-multiply by the NED -> ENU rotation, quaternion (0, 1/sqrt2, 1/sqrt2, 0)
    h = math.sqrt(0.5)
    qw, qx, qy, qz = -h * (x + y), h * (w + z), h * (w - z), h * (y - x)
    if qw < 0.0:
        return -qw, -qx, -qy, -qz
    return qw, qx, qy, qz


def matrix_to_quaternion(r: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) to unit quaternion (4,) ``(w, x, y, z)`` with ``w >= 0``."""
    m = np.asarray(r, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return qa if qa[0] >= 0.0 else -qa


def quaternion_to_matrix(q) -> np.ndarray:
    """Unit quaternion (4,) ``(w, x, y, z)`` to rotation matrix (3, 3)."""
    w, x, y, z = (float(v) for v in np.asarray(q, dtype=float) / np.linalg.norm(q))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def wrap_pi(a: float) -> float:
    """Wrap an angle (rad) to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
