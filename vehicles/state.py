"""The vehicle state handed to the rest of the program (plain, immutable data)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicles.frames import quaternion_to_matrix


def readonly_copy(a) -> np.ndarray:
    """A read-only float64 copy of ``a``."""
    arr = np.array(a, dtype=float)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class VehicleState:
    """State of one vehicle at one simulation time.

    Attributes
    ----------
    t : float
        Simulation time (s).
    lat, lon : float
        Geodetic WGS-84 latitude and longitude of the body origin (rad).
    alt : float
        Height above the WGS-84 ellipsoid (m).
    p_enu : (3,) float
        Position in the local ENU frame of the vehicle's origin (m).
    v_enu : (3,) float
        Velocity over the ground in ENU (m/s).
    q_body_to_enu : (4,) float
        Attitude quaternion ``(w, x, y, z)``, rotating body vectors into ENU.
    euler : (3,) float
        Roll, pitch, yaw (rad): aerospace 3-2-1 relative to local NED, yaw from north clockwise.
    omega_body : (3,) float
        Body rates p, q, r (rad/s).
    airspeed : float
        True airspeed (m/s); for a ground vehicle its speed.
    bank : float
        Bank (roll) angle (rad), positive right wing down.
    load_factor : float
        Normal load factor (g), 1 in level flight.
    alpha : float
        Angle of attack (rad); 0 for a ground vehicle.
    """

    t: float
    lat: float
    lon: float
    alt: float
    p_enu: np.ndarray
    v_enu: np.ndarray
    q_body_to_enu: np.ndarray
    euler: np.ndarray
    omega_body: np.ndarray
    airspeed: float
    bank: float
    load_factor: float
    alpha: float = 0.0

    def __post_init__(self) -> None:
        for name, shape in (
            ("p_enu", (3,)),
            ("v_enu", (3,)),
            ("q_body_to_enu", (4,)),
            ("euler", (3,)),
            ("omega_body", (3,)),
        ):
            arr = readonly_copy(getattr(self, name))
            if arr.shape != shape:
                from vehicles.errors import VehicleValueError

                raise VehicleValueError(
                    f"VehicleState.{name} must have shape {shape}, got {arr.shape}"
                )
            object.__setattr__(self, name, arr)

    @classmethod
    def _fast(cls, t, lat, lon, alt, p_enu, v_enu, q, euler, omega, airspeed, bank, nz, alpha):
        """Unchecked constructor from float tuples (the per-step path of the vehicles)."""
        buf = np.array((*p_enu, *v_enu, *q, *euler, *omega), dtype=float)
        buf.flags.writeable = False
        obj = object.__new__(cls)
        d = obj.__dict__
        d.update(
            t=t,
            lat=lat,
            lon=lon,
            alt=alt,
            p_enu=buf[0:3],
            v_enu=buf[3:6],
            q_body_to_enu=buf[6:10],
            euler=buf[10:13],
            omega_body=buf[13:16],
            airspeed=airspeed,
            bank=bank,
            load_factor=nz,
            alpha=alpha,
        )
        return obj

    @property
    def body_to_enu(self) -> np.ndarray:
        """(3, 3) rotation with ``v_enu = R @ v_body``."""
        return quaternion_to_matrix(self.q_body_to_enu)

    @property
    def ground_speed(self) -> float:
        """Horizontal speed over the ground (m/s)."""
        return math.hypot(float(self.v_enu[0]), float(self.v_enu[1]))

    @property
    def course(self) -> float:
        """Ground course (rad) from north, clockwise."""
        return math.atan2(float(self.v_enu[0]), float(self.v_enu[1]))
