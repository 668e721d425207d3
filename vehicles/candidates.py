"""Candidate orbits for information-driven planning, their cost and their predicted views.

A UAV with a lateral camera can keep a ground point centred only on a *matched* orbit
(:func:`vehicles.orbit.plan_orbit`): radius, height and bank are one family, so the radius
sets the height and the viewing elevation.  The candidates of a decision are every orbit the
planner deems feasible over

* each profiled object as the centre,
* a grid of radii (and so heights and elevation bands),
* the orbit direction (a lateral camera sees its centre only turning towards its side:
  the other sense is reported infeasible with the reason).

A UGV's candidates are a circle around each object at each of a few radii.

Cost.  One lap of the candidate, plus the transit to it from the current position:
``max(distance / speed, |climb| / climb_rate)`` (climbing while flying there), ``distance``
the ground distance to the nearest point of the new circle.

Predicted views.  :func:`predict_lap` samples the lap at the camera's trigger rate, following
the planner's wind model (ground speed, crab and bank vary around the circle), and projects
every object's centre through the pinhole at each trigger: the samples inside the image are
the predicted observations -- the same test as the planner's in-view fraction, for every
object, not only the centre.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from vehicles.aircraft import AircraftLimits
from vehicles.errors import InfeasibleOrbitError, VehicleValueError
from vehicles.frames import NED_TO_ENU
from vehicles.mounts import CameraMount, Pinhole
from vehicles.orbit import OrbitPlan, _lap, plan_orbit

__all__ = [
    "LapPrediction",
    "LapPredictions",
    "OrbitCandidate",
    "body_to_enu_matrices",
    "lap_time",
    "orbit_candidate",
    "plan_radii",
    "predict_lap",
    "predict_laps",
    "transit_time",
    "uav_candidates",
    "ugv_candidates",
]

#: Samples per lap of the fine lap model before resampling at the trigger rate.
LAP_SAMPLES = 720


@dataclass(frozen=True)
class OrbitCandidate:
    """One candidate orbit (SI units, angles rad).

    Attributes
    ----------
    vehicle : {"uav", "ugv"}
    target : str
        Id of the object at the centre.
    center : (float, float)
        Ground centre (east, north), m.
    radius : float
        Ground radius (m).
    height : float
        Camera height above the local ground (UAV: planned height above the target).
    direction : {"cw", "ccw"}
    speed : float
        Airspeed (UAV) or ground speed (UGV), m/s.
    elevation : float
        Planned viewing elevation of the centre.
    lap_s : float
        Duration of one lap (s).
    transit_s : float
        Time to reach the circle from the planning position (s).
    plan : OrbitPlan or None
        The planner's prediction (UAV).
    """

    vehicle: str
    target: str
    center: tuple[float, float]
    radius: float
    height: float
    direction: str
    speed: float
    elevation: float
    lap_s: float
    transit_s: float
    plan: OrbitPlan | None = None

    @property
    def cost_s(self) -> float:
        """Flight time of one lap plus the transit (s)."""
        return self.lap_s + self.transit_s

    @property
    def label(self) -> str:
        """Short human-readable name."""
        return (f"{self.target} R{self.radius:.0f} h{self.height:.0f} {self.direction} "
                f"el{math.degrees(self.elevation):.0f}")

    def to_dict(self) -> dict:
        """Plain dict for files (angles in degrees)."""
        return {
            "vehicle": self.vehicle,
            "target": self.target,
            "center": [float(self.center[0]), float(self.center[1])],
            "radius": float(self.radius),
            "height": float(self.height),
            "direction": self.direction,
            "speed": float(self.speed),
            "elevation_deg": math.degrees(self.elevation),
            "lap_s": float(self.lap_s),
            "transit_s": float(self.transit_s),
            "cost_s": float(self.cost_s),
        }


@dataclass(frozen=True)
class LapPrediction:
    """Camera samples of one lap at the trigger rate.

    Attributes
    ----------
    t : (m,) float
        Time of each trigger from the start of the lap (s).
    camera_enu : (m, 3) float
        Camera centre (ENU, m).
    visible : (m, k) bool
        Whether each of the ``k`` given points is inside the image.
    """

    t: np.ndarray
    camera_enu: np.ndarray
    visible: np.ndarray


def _check_position(position, name: str = "position") -> np.ndarray:
    p = np.asarray(position, dtype=float).ravel()
    if p.shape not in ((2,), (3,)) or not np.all(np.isfinite(p)):
        raise VehicleValueError(
            f"{name} must be a finite (2,) or (3,) ENU vector, got {position!r}"
        )
    return np.concatenate([p, [0.0]]) if p.size == 2 else p


def transit_time(
    position, center, radius: float, height: float, speed: float, climb_rate: float
) -> float:
    """Time (s) to reach a circle: ``max(ground distance / speed, |climb| / climb_rate)``.

    Parameters
    ----------
    position : (3,) float
        Current ENU position (m); the up component is compared with ``height``.
    center : (2,) float
    radius, height, speed, climb_rate : float
    """
    p = _check_position(position)
    if not (speed > 0 and climb_rate > 0):
        raise VehicleValueError(
            f"speed and climb_rate must be > 0, got {speed!r} and {climb_rate!r}"
        )
    dist = abs(math.hypot(p[0] - center[0], p[1] - center[1]) - radius)
    return max(dist / speed, abs(height - p[2]) / climb_rate)


def _check_radii(radii: Sequence[float]) -> list[float]:
    out = [float(r) for r in radii]
    if not out:
        raise VehicleValueError("radii: expected at least one radius, got none")
    for i, r in enumerate(out):
        if not (math.isfinite(r) and r > 0):
            raise VehicleValueError(f"radii[{i}]: expected a radius > 0 m, got {r!r}")
    return out


def uav_candidates(
    targets: Mapping[str, Sequence[float]],
    position,
    airspeed: float,
    mount: CameraMount,
    camera: Pinhole,
    radii: Sequence[float],
    limits: AircraftLimits | None = None,
    wind=(0.0, 0.0),
    directions: Sequence[str] = ("cw", "ccw"),
    climb_rate: float = 3.0,
    target_height: Mapping[str, float] | None = None,
    plans: Mapping[float, OrbitPlan | str] | None = None,
) -> tuple[list[OrbitCandidate], list[str]]:
    """Every feasible matched orbit over the targets, radii and directions.

    Parameters
    ----------
    targets : mapping id -> (east, north)
        Possible orbit centres (the profiled objects).
    position : (3,) float
        Where the UAV is when it decides (ENU, m; up = height above the origin).
    airspeed : float
    mount, camera : CameraMount, Pinhole
    radii : sequence of float
        Ground radii to try (m); each gives the matched height and elevation.
    limits : AircraftLimits, optional
    wind : (2,) float
        ENU wind (m/s).
    directions : sequence of {"cw", "ccw"}
        Orbit senses to try; the one the lateral camera cannot use is infeasible.
    climb_rate : float
        Sustained climb / descent rate for the transit (m/s).
    target_height : mapping id -> float, optional
        Ground height of each target above the origin (m); default 0.
    plans : mapping radius -> OrbitPlan or str, optional
        Matched orbits already planned for these settings (or the reason a radius is
        infeasible), e.g. from :func:`plan_radii`; the others are planned here.

    Returns
    -------
    candidates : list of OrbitCandidate
    rejected : list of str
        One line per infeasible combination, with the planner's reason.
    """
    radii = _check_radii(radii)
    pos = _check_position(position)
    cands: list[OrbitCandidate] = []
    rejected: list[str] = []
    for d in directions:
        if d not in ("cw", "ccw"):
            raise VehicleValueError(f"directions: expected 'cw' or 'ccw', got {d!r}")
    # the matched orbit of a radius does not depend on the centre: plan each radius once
    plans = dict(plans) if plans is not None else {}
    missing = [r for r in radii if r not in plans]
    if missing:
        plans.update(plan_radii(missing, airspeed, mount, camera, limits, wind))
    laps: dict[tuple[float, str], float] = {}  # a lap's duration does not depend on the centre
    for tid, c in targets.items():
        c2 = _check_position(c, f"targets[{tid!r}]")[:2]
        zt = float((target_height or {}).get(tid, 0.0))
        for d in directions:
            if d != mount.orbit_direction:
                rejected.append(
                    f"{tid} {d}: a {mount.side}-looking camera keeps the centre in view only "
                    f"turning {mount.orbit_direction}"
                )
                continue
            for r in radii:
                plan = plans[r]
                if isinstance(plan, str):
                    rejected.append(f"{tid} {d} R{r:.0f}: {plan}")
                    continue
                if plan.fraction_in_view <= 0.0:
                    rejected.append(f"{tid} {d} R{r:.0f}: centre never in view")
                    continue
                if (r, d) not in laps:
                    laps[r, d] = lap_time(airspeed, plan.radius, wind, d)
                cands.append(orbit_candidate(tid, c2, plan.radius, plan.height + zt, d, airspeed,
                                             pos, wind, climb_rate, plan, zt, lap_s=laps[r, d]))
    return cands, rejected


def plan_radii(
    radii: Sequence[float],
    airspeed: float,
    mount: CameraMount,
    camera: Pinhole,
    limits: AircraftLimits | None = None,
    wind=(0.0, 0.0),
) -> dict[float, OrbitPlan | str]:
    """The matched orbit of each radius, or the planner's reason it is infeasible."""
    out: dict[float, OrbitPlan | str] = {}
    for r in _check_radii(radii):
        try:
            out[r] = plan_orbit(airspeed, mount, camera, limits, wind, radius=r, n_samples=90)
        except InfeasibleOrbitError as exc:
            out[r] = str(exc)
    return out


def ugv_candidates(
    targets: Mapping[str, Sequence[float]],
    position,
    speed: float,
    radii: Sequence[float],
    camera_height: float,
    direction: str,
    target_centre_height: Mapping[str, float] | None = None,
    min_radius: float = 3.0,
) -> tuple[list[OrbitCandidate], list[str]]:
    """Circles of a ground vehicle around each target at each radius.

    Parameters
    ----------
    targets : mapping id -> (east, north)
    position : (2,) or (3,) float
        Current ENU position.
    speed : float
        Ground speed (m/s).
    radii : sequence of float
    camera_height : float
        Camera height above the ground (m).
    direction : {"cw", "ccw"}
        The sense its lateral camera needs.
    target_centre_height : mapping id -> float, optional
        Height of each object's centre above the ground (sets the elevation); default 0.
    min_radius : float
        Smallest circle the vehicle drives (m).

    Returns
    -------
    candidates, rejected
        As in :func:`uav_candidates`.
    """
    radii = _check_radii(radii)
    pos = _check_position(position)
    if not speed > 0:
        raise VehicleValueError(f"speed must be > 0 m/s, got {speed!r}")
    cands: list[OrbitCandidate] = []
    rejected: list[str] = []
    for tid, c in targets.items():
        c2 = _check_position(c, f"targets[{tid!r}]")[:2]
        zc = float((target_centre_height or {}).get(tid, 0.0))
        for r in radii:
            if r < min_radius:
                rejected.append(f"{tid} R{r:.0f}: below the minimum radius {min_radius:.0f} m")
                continue
            dist = abs(math.hypot(pos[0] - c2[0], pos[1] - c2[1]) - r)
            cands.append(OrbitCandidate(
                vehicle="ugv", target=tid, center=(float(c2[0]), float(c2[1])), radius=r,
                height=float(camera_height), direction=direction, speed=float(speed),
                elevation=math.atan2(camera_height - zc, r), lap_s=2 * math.pi * r / speed,
                transit_s=dist / speed,
            ))
    return cands, rejected


def lap_time(airspeed: float, radius: float, wind, direction: str) -> float:
    """Duration (s) of one lap over the ground in the wind (the planner's wind model)."""
    lam = 1.0 if direction == "cw" else -1.0
    w = np.asarray(wind, dtype=float).ravel()[:2]
    _b, _chi, _psi, vg, _bank = _lap(airspeed, radius, w, lam, LAP_SAMPLES)
    return float(np.sum(2 * math.pi * radius / LAP_SAMPLES / vg))


def orbit_candidate(
    target: str,
    center,
    radius: float,
    height: float,
    direction: str,
    airspeed: float,
    position,
    wind=(0.0, 0.0),
    climb_rate: float = 3.0,
    plan: OrbitPlan | None = None,
    ground_height: float = 0.0,
    lap_s: float | None = None,
) -> OrbitCandidate:
    """A UAV orbit as a candidate (a fixed mission's orbit, or one the planner matched).

    Parameters
    ----------
    target : str
        Id of the centre object ("" for a bare point).
    center : (2,) float
    radius, height : float
        Ground radius and altitude above the origin (m).
    direction : {"cw", "ccw"}
    airspeed : float
    position : (3,) float
        Where the UAV starts from (for the transit).
    wind : (2,) float
    climb_rate : float
    plan : OrbitPlan, optional
        The planner's prediction (its pitch is used for the camera geometry).
    ground_height : float
        Ground height under the centre (m above the origin), for the elevation.
    lap_s : float, optional
        The lap's duration, :func:`lap_time` of these settings, when already known.
    """
    if direction not in ("cw", "ccw"):
        raise VehicleValueError(f"direction must be 'cw' or 'ccw', got {direction!r}")
    c2 = _check_position(center, "center")[:2]
    return OrbitCandidate(
        vehicle="uav", target=target, center=(float(c2[0]), float(c2[1])), radius=float(radius),
        height=float(height), direction=direction, speed=float(airspeed),
        elevation=math.atan2(height - ground_height, radius),
        lap_s=lap_time(airspeed, radius, wind, direction) if lap_s is None else float(lap_s),
        transit_s=transit_time(position, c2, radius, height, airspeed, climb_rate), plan=plan,
    )


def body_to_enu_matrices(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(m, 3, 3) ``body_to_enu`` rotations of many aerospace Euler angles (rad, 3-2-1 from NED).

    The batched form of :func:`vehicles.frames.body_to_enu_matrix`.
    """
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    ned = np.stack([
        np.stack([cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy], axis=-1),
        np.stack([cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy], axis=-1),
        np.stack([-sp, sr * cp, cr * cp], axis=-1),
    ], axis=-2)
    return NED_TO_ENU @ ned


@dataclass(frozen=True)
class LapPredictions(LapPrediction):
    """Camera samples of many candidates' laps, packed end to end (the fields of
    :class:`LapPrediction` over all of them, ``t`` from the start of each one's lap).

    Candidate ``c`` owns rows ``offsets[c] : offsets[c] + counts[c]`` (``offsets`` the running
    sum of ``counts``).

    Attributes
    ----------
    counts : (n,) int
        Trigger samples of each candidate.
    """

    counts: np.ndarray

    def lap(self, i: int) -> LapPrediction:
        """The samples of candidate ``i``."""
        s0 = int(self.counts[:i].sum())
        s = slice(s0, s0 + int(self.counts[i]))
        return LapPrediction(t=self.t[s], camera_enu=self.camera_enu[s], visible=self.visible[s])


def predict_lap(
    candidate: OrbitCandidate,
    points_enu,
    mount: CameraMount,
    camera: Pinhole,
    rate_hz: float,
    wind=(0.0, 0.0),
    start_bearing: float = 0.0,
    ground_height: float = 0.0,
    duration: float | None = None,
) -> LapPrediction:
    """Camera positions at the trigger times of one lap (or ``duration`` s of laps) and which
    points are in the image.

    Parameters
    ----------
    candidate : OrbitCandidate
    points_enu : (k, 3) float
        Points to test (object centres, ENU).
    mount, camera : CameraMount, Pinhole
    rate_hz : float
        Trigger rate.
    wind : (2,) float
        ENU wind (UAV).
    start_bearing : float
        Bearing (rad, clockwise from north, seen from the centre) where the lap starts.
    ground_height : float
        Height of the ground under a UGV (m above the origin).
    duration : float, optional
        Seconds to predict (default one lap); later laps keep the trigger clock running, so
        their triggers fall between those of the first.

    Returns
    -------
    LapPrediction
    """
    return predict_laps([candidate], points_enu, mount, camera, rate_hz, wind, [start_bearing],
                        ground_height, duration).lap(0)


def predict_laps(
    candidates: Sequence[OrbitCandidate],
    points_enu,
    mount: CameraMount,
    camera: Pinhole,
    rate_hz: float,
    wind=(0.0, 0.0),
    start_bearings: Sequence[float] | None = None,
    ground_height: float = 0.0,
    duration: float | None = None,
) -> LapPredictions:
    """:func:`predict_lap` of many candidates of one vehicle, packed end to end.

    The fine lap model (wind, crab, bank) and the camera attitude at its samples are computed
    once per orbit shape (vehicle, speed, radius, sense, pitch), shared by the candidates about
    different centres; the camera positions and the pinhole test run once over all triggers.

    Parameters
    ----------
    candidates : sequence of OrbitCandidate
    points_enu, mount, camera, rate_hz, wind, ground_height, duration
        As in :func:`predict_lap`.
    start_bearings : sequence of float, optional
        Start bearing of each candidate's lap (default 0).

    Returns
    -------
    LapPredictions
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise VehicleValueError(f"rate_hz must be > 0, got {rate_hz!r}")
    pts = np.atleast_2d(np.asarray(points_enu, dtype=float))
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise VehicleValueError(f"points_enu must be finite (k, 3), got shape {pts.shape}")
    cands = list(candidates)
    sb = (np.zeros(len(cands)) if start_bearings is None
          else np.asarray(start_bearings, dtype=float).ravel())
    if sb.shape != (len(cands),) or not np.all(np.isfinite(sb)):
        raise VehicleValueError(
            f"start_bearings: expected {len(cands)} finite bearings, got {start_bearings!r}"
        )
    w = np.asarray(wind, dtype=float).ravel()[:2]
    step = 2 * math.pi / LAP_SAMPLES
    shapes: dict[tuple, int] = {}  # orbit shape -> index of its fine-sample tables
    tables = []  # per shape: (bearing, psi, vg, bank, pitch)
    counts = np.zeros(len(cands), dtype=np.int64)
    ts, picks = [], []
    for c, cand in enumerate(cands):
        lam = 1.0 if cand.direction == "cw" else -1.0
        r = cand.radius
        if cand.vehicle == "uav":
            pitch = cand.plan.pitch if cand.plan is not None else 0.0
            key = ("uav", cand.speed, r, lam, pitch)
            if key not in shapes:
                bearing, _chi, psi, vg, bank = _lap(cand.speed, r, w, lam, LAP_SAMPLES)
                shapes[key] = len(tables)
                tables.append((bearing, psi, vg, bank, pitch))
        else:
            key = ("ugv", cand.speed, lam)
            if key not in shapes:
                bearing = np.linspace(0.0, 2 * math.pi, LAP_SAMPLES, endpoint=False)
                shapes[key] = len(tables)
                tables.append((bearing, bearing + lam * 0.5 * math.pi,
                               np.full(LAP_SAMPLES, cand.speed), np.zeros(LAP_SAMPLES), 0.0))
        g = shapes[key]
        vg = tables[g][2]
        # the fine samples go round the lap in the flown sense from the start bearing
        order = np.mod(np.round((sb[c] + lam * step * np.arange(LAP_SAMPLES)) / step),
                       LAP_SAMPLES).astype(int)
        dt = r * step / vg[order]
        t_fine = np.concatenate([[0.0], np.cumsum(dt)[:-1]])
        lap_s = float(np.sum(dt))
        span = lap_s if duration is None else float(duration)
        t = np.arange(0.0, span, 1.0 / rate_hz)
        t_lap = np.mod(t, lap_s)  # laps after the first continue the trigger clock
        pick = order[np.minimum(np.searchsorted(t_fine, t_lap, side="right") - 1,
                                LAP_SAMPLES - 1)]
        counts[c] = t.size
        ts.append(t)
        picks.append(pick + g * LAP_SAMPLES)
    n_samples = int(counts.sum())
    if n_samples == 0:
        return LapPredictions(np.zeros(0), np.zeros((0, 3)),
                              np.zeros((0, len(pts)), dtype=bool), counts)
    # camera attitude and lever arm at every fine sample of every orbit shape
    bearing = np.concatenate([tb[0] for tb in tables])
    b2e = body_to_enu_matrices(np.concatenate([tb[3] for tb in tables]),
                               np.concatenate([np.full(LAP_SAMPLES, tb[4]) for tb in tables]),
                               np.concatenate([tb[1] for tb in tables]))
    lever = b2e @ mount.lever_arm_body
    rot_fine = b2e @ mount.cam_to_body  # (fine, 3, 3) camera -> ENU
    pick = np.concatenate(picks)
    owner = np.repeat(np.arange(len(cands)), counts)
    radius = np.array([c.radius for c in cands])[owner]
    centre = np.array([c.center for c in cands], dtype=float).reshape(-1, 2)[owner]
    z = np.array([c.height if c.vehicle == "uav" else ground_height for c in cands])[owner]
    p_body = np.column_stack([centre[:, 0] + radius * np.sin(bearing[pick]),
                              centre[:, 1] + radius * np.cos(bearing[pick]), z])
    cam = p_body + lever[pick]
    rot = rot_fine[pick]
    p_cam = np.matmul(pts[None, :, :] - cam[:, None, :], rot)  # (M, k, 3), camera frame
    vis = camera.project(p_cam.reshape(-1, 3))[1].reshape(n_samples, len(pts))
    return LapPredictions(np.concatenate(ts), cam, vis, counts)
