"""Ground vehicle: kinematic bicycle with speed, acceleration and steering limits, following a
:class:`~vehicles.paths.LegPath` (a circle about a point, or arc legs) by pure pursuit.

Flat terrain at the local frame's origin height. Same stepping interface as
:class:`vehicles.uav.UAV` (``physics_dt``, ``control_dt``, ``step(dt)``, ``state``, ``t``).
The body frame is x forward, y right, z down; the camera sits on a mount whose lever arm holds
its height (``CameraMount.lateral(..., lever_arm_body=(0, 0, -height))``).
"""

from __future__ import annotations

import math

import numpy as np

from vehicles.errors import VehicleValueError
from vehicles.frames import LocalFrame, body_to_enu_matrix, matrix_to_quaternion
from vehicles.paths import LegPath
from vehicles.state import VehicleState


def _pos(name: str, v: float) -> float:
    if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
        raise VehicleValueError(f"{name} must be a positive finite number, got {v!r}")
    return float(v)


class UGV:
    """Kinematic bicycle ground vehicle with pure-pursuit path following.

    Parameters
    ----------
    frame : LocalFrame
    path : LegPath
        Path to follow (e.g. :func:`vehicles.paths.circle`).
    start : (2,) float
        Start position (ENU east, north; m).
    heading : float
        Start heading (rad from north, clockwise).
    speed : float
        Commanded speed (m/s) on legs that give none (``leg.speed``). Once the path is done
        (its cycles flown) and it has no ``final`` leg, the vehicle stops.
    wheelbase : float
        Axle distance (m).
    max_speed, max_accel, max_steer, max_steer_rate : float
        Limits (m/s, m/s^2, rad, rad/s).
    lookahead : float
        Pure-pursuit lookahead distance (m).
    physics_hz, control_hz : float
    start_speed : float
        Speed (m/s) at the start, along ``heading``; at most ``max_speed``.
    """

    def __init__(
        self,
        frame: LocalFrame,
        path: LegPath,
        start=(0.0, 0.0),
        heading: float = 0.0,
        speed: float = 4.0,
        wheelbase: float = 2.7,
        max_speed: float = 8.0,
        max_accel: float = 1.5,
        max_steer: float = math.radians(30.0),
        max_steer_rate: float = math.radians(40.0),
        lookahead: float = 6.0,
        physics_hz: float = 100.0,
        control_hz: float = 20.0,
        start_speed: float = 0.0,
    ) -> None:
        if not isinstance(frame, LocalFrame):
            raise VehicleValueError(f"frame must be a LocalFrame, got {type(frame).__name__}")
        if not isinstance(path, LegPath):
            raise VehicleValueError(f"path must be a LegPath, got {type(path).__name__}")
        st = np.asarray(start, dtype=float)
        if st.shape != (2,) or not np.all(np.isfinite(st)):
            raise VehicleValueError(f"start must be a finite (2,) ENU position, got {start!r}")
        self.frame = frame
        self.path = path
        self.wheelbase = _pos("wheelbase", wheelbase)
        self.max_speed = _pos("max_speed", max_speed)
        self.max_accel = _pos("max_accel", max_accel)
        self.max_steer = _pos("max_steer", max_steer)
        self.max_steer_rate = _pos("max_steer_rate", max_steer_rate)
        self.lookahead = _pos("lookahead", lookahead)
        self.speed = _pos("speed", speed)
        self.speed_cmd = min(self.speed, self.max_speed)
        ratio = _pos("physics_hz", physics_hz) / _pos("control_hz", control_hz)
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise VehicleValueError(
                f"physics_hz / control_hz must be a whole number >= 1, got {physics_hz} / "
                f"{control_hz}"
            )
        self.physics_dt = 1.0 / physics_hz
        self.substeps = round(ratio)
        self.control_dt = self.substeps * self.physics_dt
        self.x, self.y = float(st[0]), float(st[1])
        self.yaw = float(heading)  # from north, clockwise
        v0 = float(start_speed) if isinstance(start_speed, int | float) else math.nan
        if not (math.isfinite(v0) and 0.0 <= v0 <= self.max_speed):
            raise VehicleValueError(f"start_speed must be in [0, max_speed = {self.max_speed:g}] "
                                    f"m/s, got {start_speed!r}")
        self.v = v0
        self.steer = 0.0
        self.steer_cmd = 0.0
        self._k = 0  # physics steps taken
        self._last = (0.0, 0.0)  # (accel, yaw rate)

    @property
    def t(self) -> float:
        """Simulation time (s)."""
        return self._k * self.physics_dt

    def set_path(self, path: LegPath) -> None:
        """Follow ``path`` from now on (a re-planned mission)."""
        if not isinstance(path, LegPath):
            raise VehicleValueError(f"path must be a LegPath, got {type(path).__name__}")
        self.path = path

    def _control(self) -> None:
        path = self.path
        s, _xt, _crs, leg = path.update(self.x, self.y, self.yaw)
        if path.done and path.final is None:
            self.speed_cmd = 0.0  # the mission is over: stop
        else:
            self.speed_cmd = min(self.speed if leg.speed is None else leg.speed, self.max_speed)
        tx, ty = self.path.lookahead(s, self.lookahead)
        dx, dy = tx - self.x, ty - self.y
        ld = max(math.hypot(dx, dy), 1e-6)
        alpha = math.atan2(dx, dy) - self.yaw
        alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
        curvature = 2.0 * math.sin(alpha) / ld
        self.steer_cmd = max(
            -self.max_steer, min(self.max_steer, math.atan(self.wheelbase * curvature))
        )

    def _physics(self, dt: float) -> None:
        dv = max(-self.max_accel * dt, min(self.max_accel * dt, self.speed_cmd - self.v))
        ds = max(
            -self.max_steer_rate * dt, min(self.max_steer_rate * dt, self.steer_cmd - self.steer)
        )
        self._last = (dv / dt, 0.0)
        self.v += dv
        self.steer += ds
        w = self.v * math.tan(self.steer) / self.wheelbase
        # exact integration of a constant-curvature step (rear-axle reference point)
        y0 = self.yaw
        y1 = y0 + w * dt
        if abs(w) > 1e-9:
            rr = self.v / w
            self.x += rr * (math.cos(y0) - math.cos(y1))
            self.y += rr * (math.sin(y1) - math.sin(y0))
        else:
            self.x += self.v * dt * math.sin(y0)
            self.y += self.v * dt * math.cos(y0)
        self.yaw = y1
        self._last = (dv / dt, w)

    def step(self, dt: float | None = None) -> None:
        """Advance by ``dt`` s (default ``control_dt``), a whole multiple of ``control_dt``."""
        if dt is None:
            n = 1
        else:
            k = dt / self.control_dt
            if not (math.isfinite(k) and k >= 1 and abs(k - round(k)) < 1e-6):
                raise VehicleValueError(
                    f"dt must be a positive whole multiple of control_dt={self.control_dt:.6g} s, "
                    f"got {dt!r}"
                )
            n = round(k)
        for _ in range(n):
            self._control()
            for _ in range(self.substeps):
                self._physics(self.physics_dt)
                self._k += 1

    @property
    def state(self) -> VehicleState:
        """The current :class:`VehicleState` (on flat ground at the origin height)."""
        lat, lon, h = self.frame.enu_to_geodetic(np.array([self.x, self.y, 0.0]))
        r = body_to_enu_matrix(0.0, 0.0, self.yaw)
        _a, w = self._last
        # the unchecked constructor (every field is built here with its shape)
        return VehicleState._fast(
            self.t,
            float(lat),
            float(lon),
            float(h),
            (self.x, self.y, 0.0),
            (self.v * math.sin(self.yaw), self.v * math.cos(self.yaw), 0.0),
            matrix_to_quaternion(r),
            (0.0, 0.0, (self.yaw + math.pi) % (2 * math.pi) - math.pi),
            (0.0, 0.0, w),
            self.v,
            0.0,
            1.0,
            0.0,
        )
