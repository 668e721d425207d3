"""One vehicle's telemetry as an autopilot sends it: MAVLink 2 messages from states and frames.

Each vehicle is its own system (``system``); its autopilot is component
:data:`~sim.telemetry.dialect.COMP_AUTOPILOT` and its camera component
:data:`~sim.telemetry.dialect.COMP_CAMERA`. Messages, in groups with their own rates:

========================  ===================================================================
group (default rate)       messages
========================  ===================================================================
heartbeat (1 Hz)           HEARTBEAT of the autopilot (fixed wing / ground rover, ArduPilot
                           AUTO mode) and of the camera, SYSTEM_TIME, HOME_POSITION,
                           GPS_GLOBAL_ORIGIN
attitude (10 Hz)           ATTITUDE
position (5 Hz)            GLOBAL_POSITION_INT, GPS_RAW_INT, VFR_HUD, WIND (UAV only)
local (every state)        LOCAL_POSITION_NED, ATTITUDE_QUATERNION and a DEBUG_FLOAT_ARRAY
                           named ``ANGPROF_HP`` holding what their float32 fields and
                           millisecond times round off (the replay round trip)
per frame                  CAMERA_TRIGGER and CAMERA_FEEDBACK from the camera; a dropped
                           pulse gets both, with CAMERA_FEEDBACK flags = BADEXPOSURE
========================  ===================================================================

A group is sent with the first state at or after each multiple of its period (the first at
``t = 0``). ``time_boot_ms`` is the simulation clock; ``time_usec`` / ``time_unix_usec`` are
the clock plus the scenario's UTC epoch. LOCAL_POSITION_NED is relative to the field origin
(sent as GPS_GLOBAL_ORIGIN, which is also HOME_POSITION). Heights are the simulation's
WGS-84 ellipsoidal heights, written in the MSL fields (no geoid model). VFR_HUD's throttle is
not modelled and is sent as 0.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from sim.telemetry.dialect import COMP_AUTOPILOT, COMP_CAMERA, MODE_AUTO, mavlink, new_link
from sim.telemetry.errors import TelemetryError
from vehicles.frames import NED_TO_ENU, LocalFrame, matrix_to_quaternion
from vehicles.state import VehicleState

#: Name and array id of the DEBUG_FLOAT_ARRAY holding the high-precision residuals of the
#: local group: ``[t - time_usec * 1e-6, x, y, z, vx, vy, vz, q1, q2, q3, q4, p, q, r]``, each
#: the exact value minus what LOCAL_POSITION_NED / ATTITUDE_QUATERNION carry (float32) and
#: ``time_usec`` (integer microseconds since boot).
HP_NAME = "ANGPROF_HP"
HP_ARRAY_ID = 1
#: MAVLink ids valid for a vehicle system (255 is the usual ground station).
MAX_SYSTEM_ID = 254
_ARMED_AUTO = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
               | mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED)


@dataclass(frozen=True)
class TelemetryRates:
    """Message rates (Hz).

    Parameters
    ----------
    heartbeat_hz, attitude_hz, position_hz : float
        Rates of the heartbeat, attitude and position groups (> 0).
    local_hz : float or None
        Rate of LOCAL_POSITION_NED + ATTITUDE_QUATERNION; None: with every vehicle state (the
        control rate), which is what a replay needs to reproduce the run.
    """

    heartbeat_hz: float = 1.0
    attitude_hz: float = 10.0
    position_hz: float = 5.0
    local_hz: float | None = None

    def __post_init__(self) -> None:
        for key in ("heartbeat_hz", "attitude_hz", "position_hz", "local_hz"):
            v = getattr(self, key)
            if v is None and key == "local_hz":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and 0 < v <= 1000):
                raise TelemetryError(f"telemetry rate {key}={v!r}: expected a number of Hz in "
                                     "(0, 1000]" + (" or None (every state)"
                                                    if key == "local_hz" else ""))


@dataclass(frozen=True)
class VehicleInfo:
    """What the telemetry of one vehicle needs to know about it (plain data).

    Parameters
    ----------
    name : str
    system : int
        MAVLink system id (1 .. 254).
    kind : str
        ``"uav"`` or ``"ugv"``.
    cam_to_body : (3, 3) float
        Camera mount rotation.
    lever_arm_body : (3,) float
        Camera centre in the body frame (m).
    focal_length_mm : float
    wind_enu : (3,) float
        Air velocity (m/s, where the air moves to), for WIND (UAV).
    """

    name: str
    system: int
    kind: str
    cam_to_body: np.ndarray
    lever_arm_body: np.ndarray
    focal_length_mm: float = 0.0
    wind_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (isinstance(self.system, int) and 1 <= self.system <= MAX_SYSTEM_ID):
            raise TelemetryError(f"vehicle {self.name!r}: MAVLink system id {self.system!r}, "
                                 f"expected an integer 1 .. {MAX_SYSTEM_ID}")
        if self.kind not in ("uav", "ugv"):
            raise TelemetryError(f"vehicle {self.name!r}: kind {self.kind!r}, expected 'uav' "
                                 "or 'ugv'")


def _e7(rad: float) -> int:
    return round(math.degrees(rad) * 1e7)


def _cdeg(rad: float) -> int:
    return round(math.degrees(rad) * 100.0) % 36000


def _cm_s(v: float) -> int:
    return max(-32768, min(32767, round(v * 100.0)))


def _f32(x: float) -> float:
    """``x`` rounded to float32 (what a MAVLink float field carries)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def euler_ned(r_body_to_ned: np.ndarray) -> tuple[float, float, float]:
    """Aerospace roll, pitch, yaw (rad) of a (3, 3) ``body_to_ned`` rotation."""
    r = r_body_to_ned
    return (math.atan2(r[2, 1], r[2, 2]), -math.asin(max(-1.0, min(1.0, r[2, 0]))),
            math.atan2(r[1, 0], r[0, 0]))


class _Every:
    """Due times ``k / rate``: :meth:`due` is True for the first time at or after each."""

    def __init__(self, rate_hz: float | None) -> None:
        self.rate = rate_hz
        self.k = 0

    def due(self, t: float) -> bool:
        if self.rate is None:
            return True
        if t + 1e-9 < self.k / self.rate:
            return False
        self.k = math.floor(t * self.rate + 1e-9) + 1
        return True


class VehicleTelemetry:
    """Encodes one vehicle's messages.

    Parameters
    ----------
    info : VehicleInfo
    frame : LocalFrame
        The field's ENU frame (origin = GPS_GLOBAL_ORIGIN = HOME_POSITION).
    epoch_usec : int
        Unix time (us) of simulation time 0.
    rates : TelemetryRates

    Every method returns a list of ``(unix_time_usec, packed_bytes)`` records.
    """

    def __init__(self, info: VehicleInfo, frame: LocalFrame, epoch_usec: int,
                 rates: TelemetryRates | None = None) -> None:
        self.info = info
        self.frame = frame
        self.epoch_usec = int(epoch_usec)
        self.rates = rates or TelemetryRates()
        self._ap = new_link(info.system, COMP_AUTOPILOT)
        self._cam = new_link(info.system, COMP_CAMERA)
        self._groups = {g: _Every(getattr(self.rates, f"{g}_hz"))
                        for g in ("heartbeat", "attitude", "position", "local")}
        self._last: VehicleState | None = None
        self.images = 0
        self.counts: dict[str, int] = {}

    # ------------------------------------------------------------------ helpers
    def _pack(self, link, msg, out: list, ts: int) -> None:
        out.append((ts, msg.pack(link)))
        link.seq = (link.seq + 1) % 256
        name = msg.get_type()
        self.counts[name] = self.counts.get(name, 0) + 1

    def _usec(self, t: float) -> int:
        return self.epoch_usec + round(t * 1e6)

    # ------------------------------------------------------------------ states
    def state(self, s: VehicleState) -> list[tuple[int, bytes]]:
        """The messages due at the vehicle state ``s``."""
        self._last = s
        out: list[tuple[int, bytes]] = []
        ts = self._usec(s.t)
        boot = round(s.t * 1000.0)
        ap, cam = self._ap, self._cam
        uav = self.info.kind == "uav"
        fr = self.frame
        if self._groups["heartbeat"].due(s.t):
            vtype = mavlink.MAV_TYPE_FIXED_WING if uav else mavlink.MAV_TYPE_GROUND_ROVER
            self._pack(ap, ap.heartbeat_encode(vtype, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                               _ARMED_AUTO, MODE_AUTO,
                                               mavlink.MAV_STATE_ACTIVE), out, ts)
            self._pack(cam, cam.heartbeat_encode(mavlink.MAV_TYPE_CAMERA,
                                                 mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 mavlink.MAV_STATE_ACTIVE), out, ts)
            self._pack(ap, ap.system_time_encode(ts, boot), out, ts)
            lat0, lon0, h0 = _e7(fr.lat0), _e7(fr.lon0), round(fr.h0 * 1000)
            self._pack(ap, ap.home_position_encode(lat0, lon0, h0, 0.0, 0.0, 0.0,
                                                   [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, ts),
                       out, ts)
            self._pack(ap, ap.gps_global_origin_encode(lat0, lon0, h0, ts), out, ts)
        r_b2n = NED_TO_ENU @ s.body_to_enu
        if self._groups["attitude"].due(s.t):
            roll, pitch, yaw = euler_ned(r_b2n)
            p, q, r = (float(x) for x in s.omega_body)
            self._pack(ap, ap.attitude_encode(boot, roll, pitch, yaw, p, q, r), out, ts)
        vn, ve, vd = float(s.v_enu[1]), float(s.v_enu[0]), -float(s.v_enu[2])
        if self._groups["position"].due(s.t):
            lat, lon, h = _e7(s.lat), _e7(s.lon), round(s.alt * 1000)
            rel = round((s.alt - fr.h0) * 1000)
            yaw = euler_ned(r_b2n)[2]
            gs = math.hypot(vn, ve)
            course = math.atan2(ve, vn)
            self._pack(ap, ap.global_position_int_encode(boot, lat, lon, h, rel, _cm_s(vn),
                                                         _cm_s(ve), _cm_s(vd), _cdeg(yaw)),
                       out, ts)
            self._pack(ap, ap.gps_raw_int_encode(ts, mavlink.GPS_FIX_TYPE_3D_FIX, lat, lon, h,
                                                 100, 100, min(65534, round(gs * 100)),
                                                 _cdeg(course), 12, h), out, ts)
            self._pack(ap, ap.vfr_hud_encode(float(s.airspeed), gs,
                                             round(math.degrees(yaw)) % 360, 0,
                                             float(s.alt), -vd), out, ts)
            if uav:
                wx, wy, wz = self.info.wind_enu
                speed = math.hypot(wx, wy)
                came_from = math.degrees(math.atan2(-wx, -wy)) % 360.0 if speed > 0 else 0.0
                self._pack(ap, ap.wind_encode(came_from, speed, wz), out, ts)
        if self._groups["local"].due(s.t):
            x, y, z = float(s.p_enu[1]), float(s.p_enu[0]), -float(s.p_enu[2])
            self._pack(ap, ap.local_position_ned_encode(boot, x, y, z, vn, ve, vd), out, ts)
            qw, qx, qy, qz = (float(v) for v in matrix_to_quaternion(r_b2n))
            p, q, r = (float(v) for v in s.omega_body)
            self._pack(ap, ap.attitude_quaternion_encode(boot, qw, qx, qy, qz, p, q, r),
                       out, ts)
            usec = round(s.t * 1e6)
            exact = (x, y, z, vn, ve, vd, qw, qx, qy, qz, p, q, r)
            res = [s.t - usec * 1e-6] + [v - _f32(v) for v in exact]
            self._pack(ap, ap.debug_float_array_encode(usec, HP_NAME.encode(), HP_ARRAY_ID,
                                                       res + [0.0] * (58 - len(res))), out, ts)
        return out

    # ------------------------------------------------------------------ camera
    def frame_taken(self, t_now: float, seq: int, pulse_index: int, t_stamp: float,
                    cam_to_enu: np.ndarray) -> list[tuple[int, bytes]]:
        """CAMERA_TRIGGER + CAMERA_FEEDBACK of a delivered frame.

        Parameters
        ----------
        t_now : float
            Simulation time at which the message is sent (the tlog timestamp).
        seq, pulse_index : int
            Image index and trigger pulse index.
        t_stamp : float
            Trigger timestamp (s, simulation clock).
        cam_to_enu : (4, 4) float
            Camera pose at mid-exposure.
        """
        self.images += 1
        r_c2e = np.asarray(cam_to_enu, dtype=float)[:3, :3]
        r_b2e = r_c2e @ self.info.cam_to_body.T
        p_cam = np.asarray(cam_to_enu, dtype=float)[:3, 3]
        return self._camera(t_now, pulse_index, seq, t_stamp, p_cam, r_b2e,
                            mavlink.CAMERA_FEEDBACK_PHOTO)

    def pulse_dropped(self, t_now: float, pulse_index: int,
                      t_trigger: float) -> list[tuple[int, bytes]]:
        """CAMERA_TRIGGER + CAMERA_FEEDBACK (flags BADEXPOSURE, no image) of a dropped pulse,
        at the last known vehicle pose (``img_idx`` = images taken so far)."""
        s = self._last
        p = np.zeros(3) if s is None else np.asarray(s.p_enu)
        r = np.eye(3) if s is None else s.body_to_enu
        return self._camera(t_now, pulse_index, self.images, t_trigger, p, r,
                            mavlink.CAMERA_FEEDBACK_BADEXPOSURE)

    def _camera(self, t_now, pulse_index, img_idx, t_stamp, p_enu, r_b2e, flags):
        out: list[tuple[int, bytes]] = []
        cam = self._cam
        ts = self._usec(t_now)
        stamp = self._usec(t_stamp)
        lat, lon, h = self.frame.enu_to_geodetic(np.asarray(p_enu, dtype=float))
        roll, pitch, yaw = (math.degrees(a) for a in euler_ned(NED_TO_ENU @ r_b2e))
        self._pack(cam, cam.camera_trigger_encode(stamp, int(pulse_index)), out, ts)
        self._pack(cam, cam.camera_feedback_encode(
            stamp, self.info.system, 0, int(img_idx) % 65536, _e7(float(lat)), _e7(float(lon)),
            float(h), float(h) - self.frame.h0, roll, pitch, yaw,
            float(self.info.focal_length_mm), flags, self.images % 65536), out, ts)
        return out
