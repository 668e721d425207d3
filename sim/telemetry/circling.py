"""Circling segments of a track: a steady turn over at least three-quarters of a turn.

Detection: the ground course (from the velocity, unwrapped) is differentiated and smoothed over
:data:`SMOOTH_S`; a segment is a maximal run of airborne samples turning the same way at
least :data:`MIN_RATE` (rad/s), kept when it turns through at least :data:`MIN_TURN` (rad) and
a circle fits its ground track (RMS residual below :data:`MAX_RESIDUAL` of the radius).
Fit: algebraic (Kasa) circle, refined by geometric least squares (scipy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.optimize import least_squares

#: Smallest turn rate of a circling segment (rad/s; 3 deg/s).
MIN_RATE = math.radians(3.0)
#: Smallest total turn of a circling segment (rad): three-quarters of a turn.
MIN_TURN = 1.5 * math.pi
#: Largest RMS distance of the track from the fitted circle, relative to its radius.
MAX_RESIDUAL = 0.15
#: Smoothing window of the turn rate (s).
SMOOTH_S = 2.0
#: Height above the ground (m) and ground speed (m/s) above which a UAV is airborne.
AIRBORNE_H = 5.0
AIRBORNE_SPEED = 3.0


@dataclass(frozen=True)
class Circle:
    """A fitted circling segment (local ENU of the track's frame; heights above the ground).

    Attributes
    ----------
    t_start, t_end : float
        Segment time span (s, the caller's clock).
    centre : (2,) float
        Centre (m, east, north).
    radius : float
        (m)
    height : float
        Mean height above the centre, which is on the ground (m).
    direction : str
        ``"cw"`` (right turns, seen from above) or ``"ccw"``.
    bank : float
        Mean bank (rad, positive right wing down).
    laps : float
        Turns flown.
    residual : float
        RMS distance of the track from the circle (m).
    """

    t_start: float
    t_end: float
    centre: tuple[float, float]
    radius: float
    height: float
    direction: str
    bank: float
    laps: float
    residual: float

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    def to_dict(self) -> dict:
        """JSON form (degrees at the edge)."""
        return {"t_start_s": round(self.t_start, 3), "t_end_s": round(self.t_end, 3),
                "centre_enu_m": [round(self.centre[0], 3), round(self.centre[1], 3)],
                "radius_m": round(self.radius, 3), "height_m": round(self.height, 3),
                "direction": self.direction, "mean_bank_deg": round(math.degrees(self.bank), 3),
                "laps": round(self.laps, 3), "fit_rms_m": round(self.residual, 3)}


def fit_circle(xy: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares circle through points.

    Parameters
    ----------
    xy : (n, 2) float, n >= 3

    Returns
    -------
    centre : (2,) float
    radius : float
    rms : float
        RMS of the geometric residuals.
    """
    xy = np.asarray(xy, dtype=float)
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    b = np.sum(xy * xy, axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c0 = sol[:2]
    r0 = math.sqrt(max(sol[2] + c0 @ c0, 1e-12))

    def res(p):
        return np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1]) - p[2]

    out = least_squares(res, np.array([c0[0], c0[1], r0]), method="lm")
    c, r = out.x[:2], abs(float(out.x[2]))
    return c, r, float(np.sqrt(np.mean(res(np.array([c[0], c[1], r])) ** 2)))


def find_circles(t: np.ndarray, p_enu: np.ndarray, v_enu: np.ndarray, bank: np.ndarray,
                 ground_z: float = 0.0, uav: bool = True) -> list[Circle]:
    """Circling segments of a track.

    Parameters
    ----------
    t : (n,) float
        Sample times (s), increasing.
    p_enu, v_enu : (n, 3) float
        Positions and velocities (m, m/s) in a local ENU frame.
    bank : (n,) float
        Bank (roll) at the samples (rad).
    ground_z : float
        Ground height in that frame (m).
    uav : bool
        Only airborne samples count (a ground vehicle's all do).

    Returns
    -------
    list of Circle, in time order
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(p_enu, dtype=float)
    v = np.asarray(v_enu, dtype=float)
    if len(t) < 5:
        return []
    speed = np.hypot(v[:, 0], v[:, 1])
    course = np.unwrap(np.arctan2(v[:, 0], v[:, 1]))  # from north, clockwise
    rate = np.gradient(course, t)
    dt = float(np.median(np.diff(t)))
    win = max(1, round(SMOOTH_S / max(dt, 1e-6)))
    rate = uniform_filter1d(rate, win, mode="nearest")
    moving = speed > AIRBORNE_SPEED
    if uav:
        moving &= (p[:, 2] - ground_z) > AIRBORNE_H
    sign = np.where(moving & (np.abs(rate) >= MIN_RATE), np.sign(rate), 0.0)
    out = []
    i = 0
    n = len(t)
    while i < n:
        if sign[i] == 0:
            i += 1
            continue
        j = i
        while j + 1 < n and sign[j + 1] == sign[i]:
            j += 1
        turn = abs(course[j] - course[i])
        if turn >= MIN_TURN and j - i >= 4:
            c, r, rms = fit_circle(p[i:j + 1, :2])
            if rms <= MAX_RESIDUAL * r:
                out.append(Circle(float(t[i]), float(t[j]), (float(c[0]), float(c[1])), r,
                                  float(np.mean(p[i:j + 1, 2]) - ground_z),
                                  "cw" if sign[i] > 0 else "ccw",
                                  float(np.mean(bank[i:j + 1])), float(turn / (2 * math.pi)), rms))
        i = j + 1
    return out
