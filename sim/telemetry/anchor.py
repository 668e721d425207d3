"""From a logged track to the poses of a replay on the virtual field.

Anchoring: a log flown elsewhere is moved so that one of its points lands on a point of the
field, its local east-north-up axes kept (the log's ENU at the anchor point becomes the field's
ENU shifted to the target); heights are taken above the log's ground (home, else its lowest
sample). Modes:

- ``field``: the log was flown over this field (its origin or home within
  :data:`SAME_FIELD_M` of the field origin): positions are used as they are;
- ``orbit``: the centre of the longest circling segment goes to the field's first profiled
  object;
- ``home``: the home position goes to that object;
- ``LAT,LON`` (degrees): that point goes to that object.

The automatic camera mount is a lateral mount pointed at the circle centre from the segment's
mean geometry: the side the circle turns to and the depression of the mean line of sight in
the body frame. :func:`fraction_in_view` says how often a mount would see the centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sim.telemetry.circling import Circle, find_circles
from sim.telemetry.errors import TelemetryError
from sim.telemetry.trajectory import Track, Trajectory
from vehicles.frames import NED_TO_ENU, LocalFrame

#: A log whose origin (or home) is this close to the field origin is flown over the field (m).
SAME_FIELD_M = 2000.0
ANCHOR_MODES = ("field", "orbit", "home")


def parse_anchor(text: str) -> str | tuple[float, float]:
    """``--anchor`` value: a mode name, or ``LAT,LON`` in degrees (returned in degrees)."""
    t = text.strip().lower()
    if t in ANCHOR_MODES:
        return t
    parts = t.split(",")
    if len(parts) == 2:
        try:
            lat, lon = float(parts[0]), float(parts[1])
        except ValueError:
            lat = lon = math.nan
        if math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90 and abs(lon) <= 180:
            return (lat, lon)
    raise TelemetryError(f"--anchor {text!r}: expected one of {', '.join(ANCHOR_MODES)} or "
                         "LAT,LON in degrees (latitude -90..90, longitude -180..180)")


@dataclass(frozen=True)
class Placed:
    """A track placed on the field.

    Attributes
    ----------
    trajectory : Trajectory
        Poses on the field (replay clock).
    circles : list of Circle
        Circling segments, in the field's ENU (heights above the log's ground), replay clock.
    anchor : dict
        What was chosen (mode, log point in degrees, field target).
    """

    trajectory: Trajectory
    circles: list
    anchor: dict


def _log_frame(track: Track) -> LocalFrame:
    if track.home is not None:
        return LocalFrame(track.home[0], track.home[1], track.ground_h)
    return LocalFrame(float(track.lat[0]), float(track.lon[0]), track.ground_h)


def _distance_m(frame: LocalFrame, lat: float, lon: float) -> float:
    return float(np.linalg.norm(frame.geodetic_to_enu(lat, lon, frame.h0)[:2]))


def default_anchor(track: Track, field: LocalFrame, circles: list) -> str:
    """``field`` for a log flown over the field, else ``orbit`` when it circles, else ``home``."""
    ref = track.origin or track.home or (float(track.lat[0]), float(track.lon[0]), 0.0)
    if _distance_m(field, ref[0], ref[1]) <= SAME_FIELD_M:
        return "field"
    return "orbit" if circles else "home"


def place(track: Track, field: LocalFrame, target_xy: tuple[float, float], t0_us: int,
          anchor: str | tuple[float, float] | None = None) -> Placed:
    """Place ``track`` on the field.

    Parameters
    ----------
    track : Track
    field : LocalFrame
        The field's frame.
    target_xy : (2,) float
        Field ENU point (m) the anchor point goes to (the first profiled object).
    t0_us : int
        Unix time (us) of the replay clock's zero.
    anchor : str or (lat_deg, lon_deg), optional
        Mode (see the module); None: :func:`default_anchor`.
    """
    ts = (track.t_pos - t0_us) * 1e-6 + track.t_pos_res
    ta = (track.t_att - t0_us) * 1e-6 + track.t_att_res
    lf = _log_frame(track)
    p_log = np.atleast_2d(lf.geodetic_to_enu(track.lat, track.lon, track.h))
    v_enu = track.v_ned @ NED_TO_ENU.T
    r_b2n = Rotation.from_quat(track.q_b2n, scalar_first=True)
    bank = np.interp(ts, ta, r_b2n.as_euler("ZYX")[:, 2]) if len(ta) else np.zeros(len(ts))
    circles = find_circles(ts, p_log, v_enu, bank, 0.0, uav=track.kind == "uav")
    mode = default_anchor(track, field, circles) if anchor is None else anchor
    if mode == "orbit" and not circles:
        raise TelemetryError(f"--anchor orbit: MAVLink system {track.system} has no circling "
                             "segment (a steady turn over at least three-quarters of a turn); "
                             "use --anchor home or LAT,LON")
    tx, ty = float(target_xy[0]), float(target_xy[1])
    info: dict = {"mode": mode if isinstance(mode, str) else "point"}
    shift = np.zeros(3)
    if mode == "field":
        same = (track.origin is not None and track.local_ned is not None
                and all(abs(a - b) < 1e-9 for a, b in zip(track.origin[:2],
                                                          (field.lat0, field.lon0), strict=True))
                and abs(track.origin[2] - field.h0) < 1e-3)
        if same:  # our own log over this field: the local positions exactly
            p = track.local_ned @ NED_TO_ENU.T
        else:
            p = np.atleast_2d(field.geodetic_to_enu(track.lat, track.lon, track.h))
        af = field
    else:
        if mode == "orbit":
            c = max(circles, key=lambda c: c.duration)
            lat_a, lon_a, _ = lf.enu_to_geodetic(np.array([c.centre[0], c.centre[1], 0.0]))
        elif mode == "home":
            lat_a, lon_a = lf.lat0, lf.lon0
        else:
            lat_a, lon_a = math.radians(mode[0]), math.radians(mode[1])
        af = LocalFrame(float(lat_a), float(lon_a), track.ground_h)
        shift = np.array([tx, ty, 0.0])
        p = np.atleast_2d(af.geodetic_to_enu(track.lat, track.lon, track.h)) + shift
        info.update(log_point_deg=[round(math.degrees(float(lat_a)), 7),
                                   round(math.degrees(float(lon_a)), 7)],
                    ground_alt_m=round(track.ground_h, 3), field_target_enu_m=[tx, ty])
    q_b2e = (Rotation.from_matrix(NED_TO_ENU) * r_b2n).as_quat(scalar_first=True)
    traj = Trajectory(ts, p, v_enu, ta, q_b2e, track.omega, field)
    # the circles in field coordinates (heights stay above the log's ground)
    placed = []
    for c in circles:
        g = lf.enu_to_geodetic(np.array([c.centre[0], c.centre[1], 0.0]))
        e = (af.geodetic_to_enu(*g) + shift) if mode != "field" else field.geodetic_to_enu(*g)
        placed.append(Circle(c.t_start, c.t_end, (float(e[0]), float(e[1])), c.radius, c.height,
                             c.direction, c.bank, c.laps, c.residual))
    return Placed(traj, placed, info)


@dataclass(frozen=True)
class MountChoice:
    """The automatic lateral mount: ``side`` ('right' / 'left') and ``depression`` (rad), and
    the mean body-frame line of sight (3,) it came from."""

    side: str
    depression: float
    los_body: tuple[float, float, float]

    def describe(self) -> str:
        return (f"--mount auto: lateral {self.side} camera, depression "
                f"{math.degrees(self.depression):.1f} deg (mean line of sight to the circle "
                f"centre in the body frame {tuple(round(x, 3) for x in self.los_body)})")


def mean_line_of_sight(traj: Trajectory, t_start: float, t_end: float, target_enu,
                       lever_arm_body=(0.0, 0.0, 0.0), n: int = 200) -> np.ndarray:
    """Mean unit vector (3,) from the camera to ``target_enu`` in the body frame over a span."""
    tgt = np.asarray(target_enu, dtype=float)
    acc = np.zeros(3)
    for t in np.linspace(t_start, t_end, n):
        s = traj.state_at(float(t))
        r = s.body_to_enu
        d = r.T @ (tgt - (s.p_enu + r @ np.asarray(lever_arm_body, dtype=float)))
        acc += d / max(np.linalg.norm(d), 1e-9)
    return acc / max(np.linalg.norm(acc), 1e-12)


def auto_mount(traj: Trajectory, circle: Circle, target_enu,
               lever_arm_body=(0.0, 0.0, 0.0)) -> MountChoice:
    """The lateral mount pointed at ``target_enu`` from ``circle``'s mean geometry."""
    los = mean_line_of_sight(traj, circle.t_start, circle.t_end, target_enu, lever_arm_body)
    side = "right" if los[1] >= 0 else "left"
    dep = math.atan2(float(los[2]), math.hypot(float(los[0]), float(los[1])))
    dep = max(-math.radians(89.0), min(math.radians(89.0), dep))
    return MountChoice(side, dep, tuple(float(x) for x in los))


def fraction_in_view(traj: Trajectory, t_start: float, t_end: float, target_enu,
                     cam_to_body, lever_arm_body, fx: float, fy: float, cx: float, cy: float,
                     width: int, height: int, n: int = 200) -> float:
    """Fraction of ``n`` instants over a span at which ``target_enu`` projects inside a pinhole
    camera's image (no distortion) on the given mount."""
    tgt = np.asarray(target_enu, dtype=float)
    r_c2b = np.asarray(cam_to_body, dtype=float)
    arm = np.asarray(lever_arm_body, dtype=float)
    seen = 0
    for t in np.linspace(t_start, t_end, n):
        s = traj.state_at(float(t))
        r = s.body_to_enu
        d = r_c2b.T @ (r.T @ (tgt - (s.p_enu + r @ arm)))
        if d[2] > 0:
            u, v = fx * d[0] / d[2] + cx, fy * d[1] / d[2] + cy
            seen += bool(0 <= u < width and 0 <= v < height)
    return seen / n
