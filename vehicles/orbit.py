"""Orbit planner: the matched (R, h, phi) that keeps a ground target centred in a lateral camera.

A camera fixed on the lateral axis with a depression ``delta`` below the wing looks down at
``eps(phi) = asin(-(R_body_to_enu(phi, theta, 0) @ axis_body)_up)`` (``= phi + delta`` at zero
pitch). The target at the orbit's centre is centred when the line of sight to it has that same
depression, ``atan(h / R) = eps(phi)``, while the coordinated turn fixes
``tan(phi) = V^2 / (g R)``. One of ``radius``, ``height`` or ``bank`` may be given; with none
the planner takes the smallest feasible radius (the largest image of the target).

In wind the ground speed ``Vg`` and the crab angle vary around the ground circle, so the bank
needed, ``tan(phi) = Vg^2 / (g R cos(chi - psi))``, varies too; the planner checks the limits
on the whole band and predicts, by sampling one lap of the planned ground circle and projecting
the target with the pinhole model, the fraction of the lap in view.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np
from scipy.optimize import brentq

from vehicles.aircraft import AircraftLimits
from vehicles.errors import InfeasibleOrbitError, VehicleValueError
from vehicles.frames import body_to_enu_matrix
from vehicles.mounts import CameraMount, Pinhole

G0 = 9.80665


@dataclass(frozen=True)
class OrbitPlan:
    """A matched orbit and its predicted observation geometry (SI units, angles rad).

    Attributes
    ----------
    airspeed, radius, height : float
        True airspeed (m/s), ground radius (m), height above the target (m).
    bank : float
        Planned (calm-air) bank, signed: positive right (clockwise orbit).
    direction : str
        ``"cw"`` or ``"ccw"``.
    elevation : float
        Viewing elevation of the camera seen from the target, ``atan(h / R)``.
    elevation_band : (float, float)
        Predicted min / max elevation allowing the radius and height tolerances.
    slant_range : float
        Camera-target distance (m).
    object_px : float
        Predicted size of an object of ``object_size`` m in pixels at the slant range.
    gsd : float
        Ground sample distance at the target along the image x axis (m/pixel).
    fraction_in_view : float
        Predicted fraction of a lap with the target inside the image.
    bank_band : (float, float)
        Min / max bank magnitude over a lap in the wind (rad).
    ground_speed_band : (float, float)
        Min / max ground speed over a lap (m/s).
    load_factor : float
        Max load factor over a lap (g).
    min_airspeed : float
        Stall speed times margin at that load factor (m/s).
    """

    airspeed: float
    radius: float
    height: float
    bank: float
    direction: str
    depression: float
    pitch: float
    elevation: float
    elevation_band: tuple[float, float]
    slant_range: float
    object_size: float
    object_px: float
    gsd: float
    fraction_in_view: float
    bank_band: tuple[float, float]
    ground_speed_band: tuple[float, float]
    load_factor: float
    min_airspeed: float

    def to_dict(self) -> dict:
        """Plain dict for files and the CLI; angles in degrees (keys ending ``_deg``)."""
        out = {}
        for k, v in asdict(self).items():
            if k in ("bank", "depression", "pitch", "elevation"):
                out[f"{k}_deg"] = math.degrees(v)
            elif k in ("elevation_band", "bank_band"):
                out[f"{k}_deg"] = [math.degrees(x) for x in v]
            elif isinstance(v, tuple):
                out[k] = list(v)
            else:
                out[k] = v
        return out


def _axis_depression(mount: CameraMount, bank: float, pitch: float) -> float:
    axis = body_to_enu_matrix(bank, pitch, 0.0) @ (mount.cam_to_body @ np.array([0.0, 0.0, 1.0]))
    return math.asin(max(-1.0, min(1.0, -float(axis[2]))))


def _lap(airspeed: float, radius: float, wind: np.ndarray, lam: float, n: int):
    """Ground-circle lap samples: bearing, course, heading, ground speed, bank (signed)."""
    bearing = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    chi = bearing + lam * 0.5 * math.pi
    t = np.column_stack([np.sin(chi), np.cos(chi)])  # (east, north) unit tangent
    wt = t @ wind
    cross2 = float(wind @ wind) - wt * wt
    vg = wt + np.sqrt(np.maximum(airspeed**2 - cross2, 0.0))
    air = vg[:, None] * t - wind
    psi = np.arctan2(air[:, 0], air[:, 1])
    c = np.cos(chi - psi)
    bank = lam * np.arctan(vg * vg / (G0 * radius * c))
    return bearing, chi, psi, vg, bank


def _check(airspeed, radius, height, wind, lam, limits: AircraftLimits, mount, n) -> tuple:
    _b, _chi, _psi, vg, bank = _lap(airspeed, radius, wind, lam, n)
    bmax = float(np.max(np.abs(bank)))
    w = float(np.linalg.norm(wind))
    at = f" at {airspeed:.0f} m/s" + (
        f" (ground speed up to {vg.max():.1f} m/s in {w:.1f} m/s wind)" if w > 0 else ""
    )
    if bmax > limits.max_bank + 1e-9:
        raise InfeasibleOrbitError(
            f"bank {math.degrees(bmax):.0f} deg exceeds max {math.degrees(limits.max_bank):.0f} "
            f"deg{at} on a {radius:.0f} m radius"
        )
    nz = 1.0 / math.cos(bmax)
    if nz > limits.max_load_factor + 1e-9:
        raise InfeasibleOrbitError(
            f"load factor {nz:.2f} g exceeds max {limits.max_load_factor:.2f} g{at} "
            f"(bank {math.degrees(bmax):.0f} deg)"
        )
    vmin = limits.stall_margin * limits.stall_speed * math.sqrt(nz)
    if airspeed < vmin:
        raise InfeasibleOrbitError(
            f"airspeed {airspeed:.1f} m/s is below the stall speed with margin: "
            f"{limits.stall_margin:.2f} x {limits.stall_speed:.1f} m/s x sqrt({nz:.2f} g) = "
            f"{vmin:.1f} m/s"
        )
    if height > limits.max_alt:
        raise InfeasibleOrbitError(
            f"height {height:.0f} m exceeds max altitude {limits.max_alt:.0f} m "
            f"(radius {radius:.0f} m, bank {math.degrees(bmax):.0f} deg)"
        )
    if height < limits.min_alt:
        raise InfeasibleOrbitError(
            f"height {height:.0f} m is below min altitude {limits.min_alt:.0f} m "
            f"(radius {radius:.0f} m, bank {math.degrees(bmax):.0f} deg)"
        )
    return vg, bank, nz, vmin


def plan_orbit(
    airspeed: float,
    mount: CameraMount,
    camera: Pinhole,
    limits: AircraftLimits | None = None,
    wind=(0.0, 0.0),
    radius: float | None = None,
    height: float | None = None,
    bank: float | None = None,
    pitch: float = 0.0,
    object_size: float = 1.0,
    radius_tolerance: float = 0.03,
    height_tolerance: float = 2.0,
    n_samples: int = 360,
    bank_margin: float = math.radians(5.0),
) -> OrbitPlan:
    """Plan the matched orbit; raise :class:`InfeasibleOrbitError` with the reason if none.

    Parameters
    ----------
    airspeed : float
        True airspeed (m/s).
    mount : CameraMount
        Lateral mount (``side`` fixes the orbit sense; right -> clockwise).
    camera : Pinhole
        Camera intrinsics and image size (field of view).
    limits : AircraftLimits, optional
    wind : (2,) or (3,) float
        Air-mass velocity in ENU (m/s); the vertical part is ignored.
    radius, height, bank : float, optional
        At most one: the ground radius (m), the height above the target (m), or the calm-air
        bank magnitude (rad).
    pitch : float
        Expected pitch attitude in the turn (rad), used in the camera geometry.
    object_size : float
        Object size for the pixel-size prediction (m).
    radius_tolerance, height_tolerance : float
        Expected radius (fraction) and height (m) tracking errors for the elevation band.
    n_samples : int
        Samples per lap for the wind and in-view predictions.
    bank_margin : float
        When the planner chooses the orbit (``radius``, ``height`` and ``bank`` not given, or
        only ``height``), the lap's largest bank stays this far (rad) below ``max_bank`` so
        the guidance has bank authority left to hold the circle. Explicit ``radius`` / ``bank``
        requests are checked against ``max_bank`` itself.
    """
    limits = limits or AircraftLimits()
    if not (isinstance(airspeed, int | float) and math.isfinite(airspeed) and airspeed > 0):
        raise VehicleValueError(f"airspeed must be a positive number of m/s, got {airspeed!r}")
    if not isinstance(mount, CameraMount) or mount.side not in ("right", "left"):
        raise VehicleValueError(f"mount must be a lateral CameraMount, got {mount!r}")
    if not isinstance(camera, Pinhole):
        raise VehicleValueError(f"camera must be a Pinhole, got {type(camera).__name__}")
    given = [
        k for k, v in (("radius", radius), ("height", height), ("bank", bank)) if v is not None
    ]
    if len(given) > 1:
        raise VehicleValueError(f"give at most one of radius, height, bank; got {given}")
    w = np.asarray(wind, dtype=float).ravel()
    if w.shape not in ((2,), (3,)) or not np.all(np.isfinite(w)):
        raise VehicleValueError(f"wind must be a finite (2,) or (3,) ENU vector, got {wind!r}")
    w = w[:2].copy()
    wmag = float(np.linalg.norm(w))
    if wmag >= 0.8 * airspeed:
        raise InfeasibleOrbitError(
            f"wind {wmag:.1f} m/s is too strong for airspeed {airspeed:.1f} m/s "
            "(must be < 80 % of it)"
        )
    v1 = limits.stall_margin * limits.stall_speed
    if airspeed < v1:
        raise InfeasibleOrbitError(
            f"airspeed {airspeed:.1f} m/s is below {limits.stall_margin:.2f} x stall speed "
            f"{limits.stall_speed:.1f} m/s = {v1:.1f} m/s even in level flight"
        )
    if not (isinstance(n_samples, int) and n_samples >= 8):
        raise VehicleValueError(f"n_samples must be an int >= 8, got {n_samples!r}")
    if not object_size > 0:
        raise VehicleValueError(f"object_size must be > 0 m, got {object_size!r}")
    lam = 1.0 if mount.orbit_direction == "cw" else -1.0

    def radius_of_bank(b: float) -> float:
        return airspeed**2 / (G0 * math.tan(b))

    def height_of_radius(r: float) -> float:
        b = math.atan(airspeed**2 / (G0 * r))
        eps = _axis_depression(mount, lam * b, pitch)
        if eps <= 0.0 or eps >= 0.5 * math.pi - 1e-6:
            raise InfeasibleOrbitError(
                f"camera axis depression {math.degrees(eps):.1f} deg at bank "
                f"{math.degrees(b):.1f} deg does not reach the ground target "
                "(bank + depression must be between 0 and 90 deg)"
            )
        return r * math.tan(eps)

    if bank is not None:
        if not (0.0 < bank < 0.5 * math.pi):
            raise VehicleValueError(f"bank must be in (0, pi/2) rad, got {bank!r}")
        r = radius_of_bank(bank)
        h = height_of_radius(r)
        vg, banks, nz, vmin = _check(airspeed, r, h, w, lam, limits, mount, n_samples)
    elif radius is not None:
        if not (math.isfinite(radius) and radius > 0):
            raise VehicleValueError(f"radius must be > 0 m, got {radius!r}")
        r = float(radius)
        h = height_of_radius(r)
        vg, banks, nz, vmin = _check(airspeed, r, h, w, lam, limits, mount, n_samples)
    else:
        if height is not None and not (math.isfinite(height) and height > 0):
            raise VehicleValueError(f"height must be > 0 m, got {height!r}")
        grid = radius_of_bank(math.radians(85.0)) * np.geomspace(1.0, 400.0, 800)
        hs = []
        for rr in grid:
            try:
                hs.append(height_of_radius(float(rr)))
            except InfeasibleOrbitError:
                hs.append(math.nan)
        hs = np.array(hs)
        cands: list[float] = []
        if height is None:
            cands = [float(x) for x in grid]
        else:
            f = hs - height
            for i in range(len(grid) - 1):
                if np.isfinite(f[i]) and np.isfinite(f[i + 1]) and f[i] * f[i + 1] <= 0:
                    lo, hi = float(grid[i]), float(grid[i + 1])
                    cands.append(float(brentq(lambda rr: height_of_radius(rr) - height, lo, hi,
                                              xtol=1e-12 * hi, rtol=1e-14)))
            if not cands:
                raise InfeasibleOrbitError(
                    f"no orbit at height {height:.0f} m keeps the target centred at "
                    f"{airspeed:.0f} m/s with a {math.degrees(mount.depression):.0f} deg depression"
                )
        if not 0.0 <= bank_margin < limits.max_bank:
            raise VehicleValueError(
                f"bank_margin must be in [0, max_bank) rad, got {bank_margin!r}"
            )
        auto = replace(limits, max_bank=limits.max_bank - bank_margin)
        last: InfeasibleOrbitError | None = None

        def feasible(rr: float) -> bool:
            try:
                hh = height_of_radius(rr)
                _check(airspeed, rr, hh, w, lam, auto, mount, n_samples)
                _check(airspeed, rr, hh, w, lam, limits, mount, n_samples)
            except InfeasibleOrbitError:
                return False
            return True

        prev = None
        for rr in cands:
            try:
                hh = height_of_radius(rr)
                _check(airspeed, rr, hh, w, lam, auto, mount, n_samples)
                _check(airspeed, rr, hh, w, lam, limits, mount, n_samples)
            except InfeasibleOrbitError as exc:
                last = exc
                prev = rr
                continue
            r = rr
            if height is None and prev is not None:
                # refine the boundary between the last infeasible and this feasible radius
                # (a root of the feasibility sign), keeping the feasible side
                tol = 1e-9 * rr
                edge = float(brentq(lambda x: 1.0 if feasible(x) else -1.0, prev, rr, xtol=tol))
                r = edge
                while not feasible(r):  # brentq's root is within tol of the jump
                    r = min(r + tol, rr)
            h = height_of_radius(r)
            vg, banks, nz, vmin = _check(airspeed, r, h, w, lam, limits, mount, n_samples)
            break
        else:
            raise last if last is not None else InfeasibleOrbitError("no feasible orbit")
    b0 = math.atan(airspeed**2 / (G0 * r))
    eps = math.atan2(h, r)
    tol = float(radius_tolerance)
    band = (
        math.atan2(max(h - height_tolerance, 0.0), r * (1.0 + tol)),
        math.atan2(h + height_tolerance, r * max(1.0 - tol, 1e-6)),
    )
    slant = math.hypot(r, h)
    frac = _fraction_in_view(airspeed, r, h, w, lam, pitch, mount, camera, n_samples)
    return OrbitPlan(
        airspeed=float(airspeed),
        radius=r,
        height=h,
        bank=lam * b0,
        direction="cw" if lam > 0 else "ccw",
        depression=mount.depression,
        pitch=float(pitch),
        elevation=eps,
        elevation_band=band,
        slant_range=slant,
        object_size=float(object_size),
        object_px=camera.fx * object_size / slant,
        gsd=slant / camera.fx,
        fraction_in_view=frac,
        bank_band=(float(np.min(np.abs(banks))), float(np.max(np.abs(banks)))),
        ground_speed_band=(float(vg.min()), float(vg.max())),
        load_factor=nz,
        min_airspeed=vmin,
    )


def _fraction_in_view(airspeed, r, h, wind, lam, pitch, mount, camera, n) -> float:
    bearing, _chi, psi, _vg, bank = _lap(airspeed, r, wind, lam, n)
    inside = 0
    for b, ps, ph in zip(bearing, psi, bank, strict=True):
        rot = body_to_enu_matrix(float(ph), pitch, float(ps)) @ mount.cam_to_body
        p_cam_enu = np.array([r * math.sin(b), r * math.cos(b), h])
        p_cam_enu = (
            p_cam_enu + body_to_enu_matrix(float(ph), pitch, float(ps)) @ mount.lever_arm_body
        )
        _uv, ok = camera.project((-p_cam_enu) @ rot)
        inside += bool(ok[0])
    return inside / n
