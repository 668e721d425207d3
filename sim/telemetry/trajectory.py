"""A logged vehicle's track and its poses at any time.

Conventions converted: MAVLink positions are NED (LOCAL_POSITION_NED, relative to
GPS_GLOBAL_ORIGIN) or geodetic (GLOBAL_POSITION_INT, 1e-7 deg, mm); attitude is the body
(forward-right-down) relative to NED, as Euler angles (ATTITUDE) or a scalar-first quaternion
(ATTITUDE_QUATERNION). The project's frames are ENU at the field origin and the same body FRD,
so ``body_to_enu = NED_TO_ENU @ body_to_ned``. LOCAL_POSITION_NED and ATTITUDE_QUATERNION are
preferred when present (float32 metres instead of centimetre-rounded degrees).

Time. Messages carry the autopilot's ``time_boot_ms``; the tlog carries the ground station's
receive time. Each boot session of a system (a reboot restarts ``time_boot_ms``) gets its offset
to the tlog clock as the median of ``tlog_us - boot_us``, so a few bad tlog stamps do not move
it; a message whose two clocks disagree by more than :data:`MAX_CLOCK_DISAGREEMENT_S` is
dropped as a time jump. A reboot is a drop of ``time_boot_ms`` by more than
:data:`REBOOT_DROP_S` below the last credible value (a single backward glitch also counts
as one; its few messages are then dropped as time jumps). Samples are then sorted on that
common clock and duplicates dropped.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.spatial.transform import Rotation, Slerp

from sim.telemetry.dialect import COMP_CAMERA, VEHICLE_TYPES, mavlink
from sim.telemetry.encode import HP_ARRAY_ID, HP_NAME, euler_ned
from sim.telemetry.errors import TelemetryLogError
from sim.telemetry.tlog import TlogContents
from vehicles.frames import NED_TO_ENU, LocalFrame
from vehicles.state import VehicleState

#: A message whose boot time and tlog time disagree by more than this is a time jump (s).
MAX_CLOCK_DISAGREEMENT_S = 5.0
#: Largest |residual| accepted from an ``ANGPROF_HP`` array (beyond: not ours, ignored).
MAX_HP_RESIDUAL = 1e-2
#: Largest plausible LOCAL_POSITION_NED coordinate (m), height (m) and velocity (m/s).
MAX_LOCAL_M = 1.0e6
MAX_HEIGHT_M = 1.0e5
MAX_SPEED = 1.0e3
#: A drop of ``time_boot_ms`` by more than this is a reboot (s).
REBOOT_DROP_S = 5.0
#: A jump of ``time_boot_ms`` forward by more than this is not trusted as the new boot time (s).
FORWARD_JUMP_S = 60.0
_G = 9.80665


@dataclass(frozen=True)
class SystemInfo:
    """One MAVLink system seen in a log.

    Attributes
    ----------
    system : int
    mav_type : int or None
        HEARTBEAT type of its autopilot component (None: no heartbeat).
    kind : str or None
        ``"uav"`` / ``"ugv"`` for vehicle types, else None.
    n_messages : int
    """

    system: int
    mav_type: int | None
    kind: str | None
    n_messages: int

    @property
    def type_name(self) -> str:
        if self.mav_type is None:
            return "no HEARTBEAT"
        e = mavlink.enums["MAV_TYPE"].get(self.mav_type)
        return e.name if e is not None else f"MAV_TYPE {self.mav_type}"


def list_systems(log: TlogContents) -> dict[int, SystemInfo]:
    """Every system in the log, with the vehicle type its HEARTBEATs say (camera, gimbal and
    other components' heartbeats do not count)."""
    n: Counter = Counter()
    types: dict[int, int] = {}
    for _, m in log.records:
        s = m.get_srcSystem()
        n[s] += 1
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() != COMP_CAMERA:
            if m.type in VEHICLE_TYPES or s not in types:
                types[s] = m.type
    return {s: SystemInfo(s, types.get(s), VEHICLE_TYPES.get(types.get(s, -1)), n[s])
            for s in sorted(n)}


@dataclass
class Track:
    """The usable samples of one system, on the log's common clock.

    Attributes
    ----------
    system : int
    kind : str
    t_pos : (n,) int64
        Position sample times (Unix us).
    t_pos_res : (n,) float
        What the times round off (s; from ``ANGPROF_HP`` arrays, else 0).
    lat, lon, h : (n,) float
        Geodetic position (rad, rad, m).
    v_ned : (n, 3) float
        Velocity (m/s, NED).
    local_ned : (n, 3) float or None
        LOCAL_POSITION_NED (m) when that was the source, with ``origin`` its geodetic origin.
    origin : (lat, lon, h) or None
    home : (lat, lon, h) or None
    t_att : (m,) int64
    t_att_res : (m,) float
    q_b2n : (m, 4) float
        ``body_to_ned`` quaternions, scalar first.
    omega : (m, 3) float
        Body rates (rad/s).
    camera : list of (int, int, int, int)
        ``(t_stamp unix us, pulse index, image index, flags)`` from CAMERA_TRIGGER /
        CAMERA_FEEDBACK.
    sources : dict
        Message type used for ``"position"`` and ``"attitude"``.
    skipped : Counter
        Messages of this system not used, and why.
    boot_us : int
        The boot time (``time_boot_ms = 0``) of the first position sample's session on the
        common clock (Unix us).
    """

    system: int
    kind: str
    t_pos: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    v_ned: np.ndarray
    local_ned: np.ndarray | None
    origin: tuple[float, float, float] | None
    home: tuple[float, float, float] | None
    t_att: np.ndarray
    q_b2n: np.ndarray
    omega: np.ndarray
    t_pos_res: np.ndarray = None  # type: ignore[assignment]
    t_att_res: np.ndarray = None  # type: ignore[assignment]
    camera: list = field(default_factory=list)
    sources: dict = field(default_factory=dict)
    skipped: Counter = field(default_factory=Counter)
    boot_us: int = 0

    def __post_init__(self) -> None:
        if self.t_pos_res is None:
            self.t_pos_res = np.zeros(len(self.t_pos))
        if self.t_att_res is None:
            self.t_att_res = np.zeros(len(self.t_att))

    @property
    def ground_h(self) -> float:
        """Height of the ground (m): home's, else the lowest position sample's."""
        return float(self.home[2]) if self.home is not None else float(np.min(self.h))


def _clock(stamps: list[tuple[int, int]], skipped: Counter, what: str,
           boot_zero: np.ndarray | None = None) -> np.ndarray:
    """Common-clock times (Unix us) of ``(tlog_us, boot_ms)`` pairs; -1 where rejected.
    ``boot_zero`` (n,) is filled with each sample's boot time on the common clock."""
    if not stamps:
        return np.zeros(0, dtype=np.int64)
    ts = np.array([a for a, _ in stamps], dtype=np.int64)
    boot = np.array([b for _, b in stamps], dtype=np.int64) * 1000
    # sessions: a drop of the boot clock by more than REBOOT_DROP_S below the last credible
    # boot time starts a new one; a jump forward by more than FORWARD_JUMP_S is not credible
    # (not taken as the last boot time) until the clocks say otherwise below
    new = np.zeros(len(boot), dtype=bool)
    drop, jump = int(REBOOT_DROP_S * 1e6), int(FORWARD_JUMP_S * 1e6)
    last = int(boot[0])
    for i in range(1, len(boot)):
        b = int(boot[i])
        if b < last - drop:
            new[i] = True
            last = b
        elif b <= last + jump:
            last = max(last, b)
    session = np.cumsum(new)
    out = np.full(len(boot), -1, dtype=np.int64)
    zero = np.zeros(len(boot), dtype=np.int64)
    for s in np.unique(session):
        idx = np.flatnonzero(session == s)
        timed = idx[ts[idx] >= 0]
        if len(timed) == 0:
            skipped[f"{what}: time jump"] += len(idx)
            continue
        off = int(np.median(ts[timed] - boot[timed]))
        common = boot[idx] + off
        good = (ts[idx] >= 0) & (np.abs(ts[idx] - common)
                                 <= int(MAX_CLOCK_DISAGREEMENT_S * 1e6))
        skipped[f"{what}: time jump"] += int(np.count_nonzero(~good))
        out[idx[good]] = common[good]
        zero[idx] = off
    if what == "position":  # (the attitude stream sees the same reboots)
        skipped["reboots (boot time restarted)"] += int(np.count_nonzero(new))
    if boot_zero is not None:
        boot_zero[:] = zero
    return out


def _sorted_unique(t: np.ndarray, cols: list[np.ndarray], skipped: Counter, what: str):
    keep = t >= 0
    t = t[keep]
    cols = [c[keep] for c in cols]
    order = np.argsort(t, kind="stable")
    t = t[order]
    cols = [c[order] for c in cols]
    if len(t):
        u = np.ones(len(t), dtype=bool)
        u[1:] = np.diff(t) > 0
        skipped[f"{what}: duplicate time"] += int(np.count_nonzero(~u))
        t = t[u]
        cols = [c[u] for c in cols]
    return t, cols


def extract_track(log: TlogContents, system: int) -> Track:
    """The track of ``system`` in ``log``.

    Raises
    ------
    TelemetryLogError
        No usable position for the system (naming the file and what was missing).
    """
    info = list_systems(log).get(system)
    if info is None:
        raise TelemetryLogError(f"{log.path}: no messages from MAVLink system {system} "
                                f"(systems in the log: {sorted(list_systems(log))})")
    skipped: Counter = Counter()
    gpi, lpn, att, attq = [], [], [], []
    hp: dict[int, tuple] = {}
    origin = home = None
    camera_trig: dict[int, int] = {}
    feedback: list[tuple[int, int, int]] = []
    for ts, m in log.records:
        if m.get_srcSystem() != system:
            continue
        name = m.get_type()
        try:
            if name == "GLOBAL_POSITION_INT":
                if m.lat == 0 and m.lon == 0:
                    skipped["GLOBAL_POSITION_INT: no fix"] += 1
                    continue
                gpi.append((ts, m.time_boot_ms, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3,
                            m.vx * 0.01, m.vy * 0.01, m.vz * 0.01))
            elif name == "LOCAL_POSITION_NED":
                lpn.append((ts, m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz))
            elif name == "ATTITUDE":
                att.append((ts, m.time_boot_ms, m.roll, m.pitch, m.yaw, m.rollspeed,
                            m.pitchspeed, m.yawspeed))
            elif name == "ATTITUDE_QUATERNION":
                attq.append((ts, m.time_boot_ms, m.q1, m.q2, m.q3, m.q4, m.rollspeed,
                             m.pitchspeed, m.yawspeed))
            elif name == "DEBUG_FLOAT_ARRAY":
                if m.name == HP_NAME and m.array_id == HP_ARRAY_ID:
                    d = tuple(float(v) for v in m.data[:14])
                    if all(math.isfinite(v) and abs(v) <= MAX_HP_RESIDUAL for v in d):
                        hp[round(m.time_usec / 1000)] = (m.time_usec, d)
                    else:
                        skipped["ANGPROF_HP: out of range"] += 1
            elif name in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
                g = (math.radians(m.latitude * 1e-7), math.radians(m.longitude * 1e-7),
                     m.altitude * 1e-3)
                if abs(g[0]) > math.pi / 2 or abs(g[1]) > math.pi or abs(g[2]) > MAX_HEIGHT_M:
                    skipped[f"{name}: out of range"] += 1
                elif name == "HOME_POSITION":
                    home = g
                else:
                    origin = g
            elif name == "CAMERA_TRIGGER":
                camera_trig[m.time_usec] = m.seq
            elif name == "CAMERA_FEEDBACK":
                feedback.append((m.time_usec, m.img_idx, m.flags))
        except AttributeError:
            skipped[f"{name}: missing fields"] += 1
    def finite_rows(rows, what):
        if not rows:
            return []
        arr = np.array([r[2:] for r in rows], dtype=float).reshape(len(rows), -1)
        ok = np.all(np.isfinite(arr), axis=1)
        skipped[f"{what}: not finite"] += int(np.count_nonzero(~ok))
        return [r for r, g in zip(rows, ok, strict=True) if g]

    # high-precision residuals of our own logs (matched on the boot millisecond); each row
    # gets a last column: its time's residual (s) relative to time_boot_ms
    def refine(rows, first):
        out = []
        for r in rows:
            got = hp.get(r[1])
            if got is None:
                out.append((*r, 0.0))
                continue
            usec, d = got
            vals = [v + d[first + i] for i, v in enumerate(r[2:])]
            out.append((r[0], r[1], *vals, (usec - r[1] * 1000) * 1e-6 + d[0]))
        return out

    lpn = refine(lpn, 1)
    attq = refine(attq, 7)
    gpi = [(*r, 0.0) for r in gpi]
    att = [(*r, 0.0) for r in att]
    # positions: LOCAL_POSITION_NED with a known origin, else GLOBAL_POSITION_INT
    local_ned = None
    use_local = bool(lpn) and origin is not None
    if lpn and origin is None:
        skipped["LOCAL_POSITION_NED: no GPS_GLOBAL_ORIGIN"] += len(lpn)
    rows = finite_rows(lpn if use_local else gpi, "position")
    if not rows:
        have = ("LOCAL_POSITION_NED without GPS_GLOBAL_ORIGIN" if lpn else
                "no GLOBAL_POSITION_INT or LOCAL_POSITION_NED")
        raise TelemetryLogError(
            f"{log.path}: MAVLink system {system} has no usable position ({have}; "
            f"{len(gpi)} GLOBAL_POSITION_INT with a fix, {len(lpn)} LOCAL_POSITION_NED)")
    zero = np.zeros(len(rows), dtype=np.int64)
    t = _clock([(r[0], r[1]) for r in rows], skipped, "position", zero)
    arr = np.array([r[2:] for r in rows], dtype=float)
    t, (arr, zero) = _sorted_unique(t, [arr, zero], skipped, "position")
    if len(t) == 0:
        raise TelemetryLogError(f"{log.path}: MAVLink system {system} has no usable position "
                                "(every position message had an inconsistent time)")
    # plausible values only: the earth's surface +- MAX_HEIGHT_M, speeds below MAX_SPEED
    if use_local:
        bad = (np.abs(arr[:, :3]) > MAX_LOCAL_M).any(axis=1)
    else:
        bad = (np.abs(arr[:, 0]) > 90) | (np.abs(arr[:, 1]) > 180) | (
            np.abs(arr[:, 2]) > MAX_HEIGHT_M)
    bad |= (np.abs(arr[:, 3:6]) > MAX_SPEED).any(axis=1)
    if bad.any():
        skipped["position: out of range"] += int(np.count_nonzero(bad))
        t, arr, zero = t[~bad], arr[~bad], zero[~bad]
        if len(t) == 0:
            raise TelemetryLogError(f"{log.path}: MAVLink system {system} has no usable "
                                    "position (every position or velocity out of range)")
    if use_local:
        local_ned = arr[:, :3]
        of = LocalFrame(*origin)
        lat, lon, h = of.enu_to_geodetic(local_ned @ NED_TO_ENU.T)
        lat, lon, h = np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(h)
    else:
        lat, lon, h = np.radians(arr[:, 0]), np.radians(arr[:, 1]), arr[:, 2]
    v_ned = arr[:, 3:6]
    t_res = arr[:, 6]
    sources = {"position": "LOCAL_POSITION_NED" if use_local else "GLOBAL_POSITION_INT"}

    # attitude: ATTITUDE_QUATERNION, else ATTITUDE, else from the velocity
    ta = np.zeros(0, dtype=np.int64)
    rows_q = finite_rows(attq, "attitude")
    if rows_q:
        ta = _clock([(r[0], r[1]) for r in rows_q], skipped, "attitude")
        a = np.array([r[2:] for r in rows_q], dtype=float)
        norm = np.linalg.norm(a[:, :4], axis=1)
        bad = np.abs(norm - 1.0) > 1e-3
        skipped["ATTITUDE_QUATERNION: not unit"] += int(np.count_nonzero(bad))
        ta[bad] = -1
        ta, (a,) = _sorted_unique(ta, [a], skipped, "attitude")
        if len(ta):
            q, omega = a[:, :4] / np.linalg.norm(a[:, :4], axis=1, keepdims=True), a[:, 4:7]
            ta_res = a[:, 7]
            sources["attitude"] = "ATTITUDE_QUATERNION"
    if not len(ta):
        rows_e = finite_rows(att, "attitude")
        ta = _clock([(r[0], r[1]) for r in rows_e], skipped, "attitude")
        a = np.array([r[2:] for r in rows_e], dtype=float).reshape(len(rows_e), 7)
        ta, (a,) = _sorted_unique(ta, [a], skipped, "attitude")
        if len(ta):
            q = Rotation.from_euler("ZYX", a[:, [2, 1, 0]]).as_quat(scalar_first=True)
            omega = a[:, 3:6]
            ta_res = a[:, 6]
            sources["attitude"] = "ATTITUDE"
    if not len(ta):
        ta, q, omega = _attitude_from_velocity(t, v_ned)
        ta_res = arr[:, 6].copy()
        skipped["no attitude: from the velocity (coordinated flight)"] += 1
        sources["attitude"] = "velocity"
    camera = []
    for stamp, img, flags in feedback:
        if stamp in camera_trig:
            camera.append((stamp, camera_trig[stamp], img, flags))
        else:
            skipped["CAMERA_FEEDBACK without CAMERA_TRIGGER"] += 1
    kind = info.kind or "uav"
    if hp and use_local:
        sources["precision"] = "ANGPROF_HP"
    return Track(system, kind, t, lat, lon, h, v_ned, local_ned, origin, home, ta, q, omega,
                 t_res, ta_res, camera, sources, skipped, int(zero[0]))


def _attitude_from_velocity(t_us: np.ndarray, v_ned: np.ndarray):
    """Yaw = course, pitch = flight-path angle, roll = coordinated-turn bank (FRD / NED)."""
    ts = t_us * 1e-6
    course = np.unwrap(np.arctan2(v_ned[:, 1], v_ned[:, 0]))
    vh = np.hypot(v_ned[:, 0], v_ned[:, 1])
    rate = np.gradient(course, ts) if len(ts) > 1 else np.zeros_like(course)
    roll = np.arctan2(vh * rate, _G)
    pitch = np.arctan2(-v_ned[:, 2], np.maximum(vh, 1e-6))
    q = Rotation.from_euler("ZYX", np.column_stack([course, pitch, roll])).as_quat(
        scalar_first=True)
    return t_us.copy(), q, np.column_stack([np.zeros_like(rate), np.zeros_like(rate), rate])


class Trajectory:
    """Poses of a track in the field's ENU frame, interpolated at any time.

    Position: cubic Hermite through the samples with their velocities (exact at the samples);
    attitude: slerp between the samples; body rates: linear. Before the first sample and after
    the last, the end sample moves on at its velocity with its attitude held.

    Parameters
    ----------
    t : (n,) float
        Position sample times (s, replay clock).
    p_enu : (n, 3) float
    v_enu : (n, 3) float
    t_att : (m,) float
    q_body_to_enu : (m, 4) float
        Scalar first.
    omega : (m, 3) float
    frame : LocalFrame
        The field frame (for the states' geodetic fields).
    """

    def __init__(self, t, p_enu, v_enu, t_att, q_body_to_enu, omega, frame: LocalFrame):
        self.t = np.asarray(t, dtype=float)
        self.p = np.asarray(p_enu, dtype=float)
        self.v = np.asarray(v_enu, dtype=float)
        self.t_att = np.asarray(t_att, dtype=float)
        self.omega = np.asarray(omega, dtype=float)
        self.frame = frame
        rot = Rotation.from_quat(np.asarray(q_body_to_enu, dtype=float), scalar_first=True)
        self._rot = rot
        self._slerp = Slerp(self.t_att, rot) if len(self.t_att) > 1 else None
        self._spline = CubicHermiteSpline(self.t, self.p, self.v) if len(self.t) > 1 else None

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])

    def position(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """ENU position (3,) and velocity (3,) at ``t`` (outside the samples: the end sample
        moved on at its velocity)."""
        if self._spline is None or t <= self.t[0] or t >= self.t[-1]:
            i = 0 if (self._spline is None or t <= self.t[0]) else -1
            return self.p[i] + self.v[i] * (t - self.t[i]), self.v[i].copy()
        i = int(np.searchsorted(self.t, t))
        if self.t[i] == t:
            return self.p[i].copy(), self.v[i].copy()
        return self._spline(t), self._spline(t, 1)

    def attitude(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``body_to_enu`` quaternion (4,) scalar first and body rates (3,) at ``t``."""
        ta = self.t_att
        if self._slerp is None or t <= ta[0]:
            r, w = self._rot[0], self.omega[0]
        elif t >= ta[-1]:
            r, w = self._rot[-1], self.omega[-1]
        else:
            i = int(np.searchsorted(ta, t))
            if ta[i] == t:
                r, w = self._rot[i], self.omega[i]
            else:
                r = self._slerp(t)
                f = (t - ta[i - 1]) / (ta[i] - ta[i - 1])
                w = (1 - f) * self.omega[i - 1] + f * self.omega[i]
        q = r.as_quat(scalar_first=True)
        if q[0] < 0:
            q = -q
        return q, np.asarray(w, dtype=float)

    def state_at(self, t: float) -> VehicleState:
        """The :class:`~vehicles.state.VehicleState` at ``t``."""
        p, v = self.position(t)
        q, w = self.attitude(t)
        roll, pitch, yaw = euler_ned(NED_TO_ENU @ Rotation.from_quat(q, scalar_first=True)
                                     .as_matrix())
        lat, lon, h = self.frame.enu_to_geodetic(p)
        speed = float(np.linalg.norm(v))
        return VehicleState(t=float(t), lat=float(lat), lon=float(lon), alt=float(h), p_enu=p,
                            v_enu=v, q_body_to_enu=q, euler=(roll, pitch, yaw), omega_body=w,
                            airspeed=speed, bank=roll,
                            load_factor=1.0 / max(math.cos(roll), 0.05))
