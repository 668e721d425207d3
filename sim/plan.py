"""The run as plain data: a scenario resolved once into a frozen :class:`RunPlan`.

:func:`plan_run` reads the validated scenario in one pass and resolves everything a run needs:
the field and its integer ids, the mesh, the profiled objects, and per vehicle the camera
model, mount, trigger, resolved mission (:func:`sim.mission.resolve_mission`) and dynamics
settings, then the DDF links. The runner (:class:`sim.runner.Runner`) consumes the plan and
never goes back to the scenario; its observers receive the same plan at start as the frozen
description of the run. :func:`check_scenario` runs the same resolution, so what the check
approves is what is run.

Contract (kept stable for the observers, replay, batch and telemetry): :class:`RunPlan`,
:class:`VehiclePlan`, :class:`LinkPlan` and :class:`FusionSettings` are frozen dataclasses of
plain values (numbers, strings, tuples, read-only mappings, frozen dataclasses of the
``vehicles`` / ``sensors`` / ``fusion`` packages). Fields may be added; none is removed or
renamed without a note in the README.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

from fusion import icosphere, ring
from fusion.ddf import LinkModel, Topology, load_key
from fusion.errors import FusionError
from fusion.files import read_regular_file
from fusion.mesh import Mesh
from sensors.camera import CameraModel, CameraSettings, load_calibration
from sensors.errors import SensorError, SensorValueError
from sensors.observe import KnownObject
from sensors.render import Lighting
from sensors.trigger import TriggerConfig
from sim.errors import ScenarioError
from sim.mission import MissionError, ResolvedMission, resolve_mission
from sim.scenario import Problem, Scenario, ScenarioValidationError
from sim.scenario.base import suggest
from sim.scenario.settings import RC_AUTO_START
from sim.scenario.vehicles import Uav
from sim.world import Field, IdMap, build_field
from vehicles.aircraft import project_aircraft, shipped_aircraft
from vehicles.errors import VehicleError
from vehicles.frames import LocalFrame
from vehicles.mounts import CameraMount

#: Largest lock-step rate the runner accepts (Hz).
MAX_TICK_HZ = 2000
#: Largest camera calibration file read (bytes).
MAX_CALIBRATION_BYTES = 1 << 20


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle of the run, resolved.

    Attributes
    ----------
    name : str
        The scenario id (also the fusion node's name).
    node_id : int
        Integer id of its fusion node (1, 2, ... in file order).
    kind : ``"uav"`` or ``"ugv"``
    start_enu : (3,) tuple of float
        Start position, ENU m (a UGV's z is 0).
    heading : float
        Start compass heading (rad, clockwise from north).
    start_speed : float
        Start airspeed (UAV) or ground speed (UGV), m/s.
    physics_hz, control_hz : int
        Dynamics and control rates.
    aircraft : str or None
        JSBSim model (UAV).
    max_speed : float or None
        Speed limit (UGV), m/s.
    mission : ResolvedMission
        What the vehicle follows (the same object the scenario check approved).
    mount : CameraMount
        Camera mount (a UGV's lever arm includes the camera height).
    camera : CameraModel
        Camera intrinsics and distortion (calibration applied).
    settings : CameraSettings
        Shutter and gain.
    trigger : TriggerConfig
        Hardware trigger.
    """

    name: str
    node_id: int
    kind: Literal["uav", "ugv"]
    start_enu: tuple[float, float, float]
    heading: float
    start_speed: float
    physics_hz: int
    control_hz: int
    aircraft: str | None
    max_speed: float | None
    mission: ResolvedMission
    mount: CameraMount
    camera: CameraModel
    settings: CameraSettings
    trigger: TriggerConfig


@dataclass(frozen=True)
class LinkPlan:
    """One DDF link between two fusion nodes (ids), with its model (both directions)."""

    a: int
    b: int
    kind: Literal["channel", "ci"]
    model: LinkModel


@dataclass(frozen=True)
class FusionSettings:
    """How every node (and the central reference) builds and feeds its profiles.

    ``rc`` is the consistency variance the profiles are built with; with ``rc_auto`` (scenario
    ``fusion.rc = "auto"``) it is the starting value and the run's end re-estimates it
    (:mod:`sim.consistency`). ``trend`` is the prior's trend (:mod:`fusion.trend`), given to
    every profile of the run (each node's, the central reference's, each vehicle's own).
    ``pass_bias`` (``none`` or ``calibrated``) says whether the end-of-run sigma considers each
    vehicle's relative bias per object (:func:`sim.evaluate.pass_bias_sources`);
    ``direction_bias`` whether it considers the part of the errors one direction repeats
    (:func:`sim.reference.direction_information`).
    """

    rc: float
    rc_scaling: str
    observation: str
    rc_auto: bool = False
    trend: str = "none"
    pass_bias: str = "none"
    direction_bias: str = "none"


@dataclass(frozen=True)
class RunPlan:
    """Everything a run needs, resolved once from a scenario (see the module notes).

    Attributes
    ----------
    name : str
    seed : int
        Seed of every generator of the run.
    duration : float
        Simulated seconds.
    epoch_usec : int
        UTC time of t = 0, microseconds since 1970 (MAVLink ``time_usec`` at t = 0).
    source : str or None
        The scenario file.
    scenario : Mapping
        Every scenario value, defaults included (JSON-compatible; ``scenario.resolved.json``).
    enu_frame : LocalFrame
        The ENU frame at the scenario's geodetic origin.
    field : Field
        The placed objects and the ground.
    ids : IdMap
        Scenario ids -> integer ids of the renderer and the DDF.
    mesh : Mesh
        The mesh over viewing directions of every profile.
    profiled : Mapping of int -> str
        Integer id -> scenario id of each profiled object, in scenario order.
    known : tuple of KnownObject
        The observer's knowledge of the profiled objects (for association).
    vehicles : tuple of VehiclePlan
        In file order.
    links : tuple of LinkPlan
    topology : Topology
        The DDF topology of the links.
    network_period_s : float
        Interval between a node's sends on each link.
    network_key : bytes or None
        HMAC-SHA256 key of the DDF links (``network.key_file``); None: unauthenticated.
    fusion : FusionSettings
    wind_enu : (3,) tuple of float
        Air-mass velocity, ENU m/s.
    turbulence : str
        ``none``, ``light``, ``moderate`` or ``severe``.
    lighting : Lighting
    tick_hz : int
        Lock-step rate: least common multiple of the vehicles' control rates.
    frames_every : int
        Save every k-th frame of each camera (0: none).
    plots, telemetry : bool
        Whether the run writes plots / a telemetry log.
    sensing : str
        ``windows``, ``full_frame`` or ``analytic`` (the scenario's ``sensing``).
    """

    name: str
    seed: int
    duration: float
    epoch_usec: int
    source: str | None
    scenario: Mapping[str, Any]
    enu_frame: LocalFrame
    field: Field
    ids: IdMap
    mesh: Mesh
    profiled: Mapping[int, str]
    known: tuple[KnownObject, ...]
    vehicles: tuple[VehiclePlan, ...]
    links: tuple[LinkPlan, ...]
    topology: Topology
    network_period_s: float
    fusion: FusionSettings
    wind_enu: tuple[float, float, float]
    turbulence: str
    lighting: Lighting
    tick_hz: int
    frames_every: int
    plots: bool
    telemetry: bool
    sensing: str = "windows"
    network_key: bytes | None = None

    def vehicle(self, name: str) -> VehiclePlan:
        """The vehicle with this scenario id (KeyError if none)."""
        for v in self.vehicles:
            if v.name == name:
                return v
        raise KeyError(f"no vehicle {name!r}; have {[v.name for v in self.vehicles]}")

    def missions(self) -> dict[str, dict[str, Any]]:
        """Every vehicle's resolved mission as plain data (``summary.json`` ``plans``)."""
        return {v.name: v.mission.to_dict() for v in self.vehicles}


def build_camera(spec, scenario: Scenario) -> CameraModel:
    """The camera model of a vehicle's camera spec (a calibration file replaces intrinsics)."""
    if spec.calibration is not None:
        path = scenario.resolve_path(spec.calibration)
        read_regular_file(path, MAX_CALIBRATION_BYTES,
                          lambda why: SensorValueError(f"calibration file {str(path)!r}: {why}"))
        return load_calibration(path, expected_size=(spec.width, spec.height),
                                pixel_size_m=spec.pixel_size_um * 1e-6)
    return CameraModel.from_physical(
        focal_length_m=spec.focal_length_mm * 1e-3,
        pixel_size_m=spec.pixel_size_um * 1e-6,
        width=spec.width,
        height=spec.height,
        dist=tuple(spec.distortion),
    )


def build_mount(spec, camera_height: float = 0.0) -> CameraMount:
    """The lateral camera mount of a mount spec (lever arm raised by ``camera_height``)."""
    x, y, z = (float(c) for c in spec.lever_arm)
    return CameraMount.lateral(spec.side, spec.depression_rad, (x, y, z - camera_height))


def _trigger(cam) -> TriggerConfig:
    trig = cam.trigger
    return TriggerConfig(
        rate_hz=trig.rate_hz, mode=trig.mode,
        pulse_width_s=trig.pulse_width_s if trig.pulse_width_s is not None else cam.shutter_s,
        latency_s=trig.latency_s, jitter_std_s=trig.jitter_s, start_s=trig.phase_s,
    )


class _RefusedValue(ScenarioError):
    """A value the vehicles / sensors packages refuse, at its key path below the vehicle."""

    def __init__(self, path: str, value: Any, reason: str) -> None:
        self.path, self.value, self.reason = path, value, reason
        super().__init__(f"{path}: {reason}")


def _vehicle(scenario: Scenario, spec, node_id: int, aim_z: Mapping[str, float]) -> VehiclePlan:
    is_uav = isinstance(spec, Uav)
    try:
        camera = build_camera(spec.camera, scenario)
    except (SensorError, OSError) as exc:
        if spec.camera.calibration is not None:
            raise _RefusedValue("camera.calibration", spec.camera.calibration, str(exc)) from None
        raise _RefusedValue("camera", spec.camera.model, str(exc)) from None
    try:
        mount = build_mount(spec.mount, camera_height=0.0 if is_uav else spec.camera_height)
    except VehicleError as exc:
        raise _RefusedValue("mount", spec.mount.depression_deg, str(exc)) from None
    try:
        settings = CameraSettings(shutter_s=spec.camera.shutter_s, gain_db=spec.camera.gain_db)
        trigger = _trigger(spec.camera)
    except SensorError as exc:
        raise _RefusedValue("camera.trigger", spec.camera.trigger.rate_hz, str(exc)) from None
    mission = resolve_mission(scenario, spec, camera, mount, aim_z)
    start = tuple(float(c) for c in spec.start.position)
    return VehiclePlan(
        name=spec.id,
        node_id=node_id,
        kind="uav" if is_uav else "ugv",
        start_enu=start,  # type: ignore[arg-type]
        heading=spec.start.heading_rad,
        start_speed=spec.start.airspeed if is_uav else spec.start.speed,
        physics_hz=spec.physics_hz,
        control_hz=spec.control_hz,
        aircraft=spec.aircraft if is_uav else None,
        max_speed=None if is_uav else spec.max_speed,
        mission=mission,
        mount=mount,
        camera=camera,
        settings=settings,
        trigger=trigger,
    )


def plan_run(scenario: Scenario) -> RunPlan:
    """Resolve ``scenario`` into a :class:`RunPlan` (see the module notes).

    Raises
    ------
    ScenarioValidationError
        Every vehicle whose mission, camera or mount cannot be resolved, each at its key path
        (``vehicles[1].mission``), and a lock-step clock faster than ``MAX_TICK_HZ``.
    """
    source = str(scenario.source) if scenario.source is not None else "<scenario>"
    problems: list[Problem] = []
    rates = [v.control_hz for v in scenario.vehicles]
    tick_hz = math.lcm(*rates)
    if tick_hz > MAX_TICK_HZ:
        problems.append(Problem(
            "vehicles", [f"control_hz = {r}" for r in rates],
            f"control rates whose least common multiple (the lock-step clock, {tick_hz} Hz) is "
            f"at most {MAX_TICK_HZ} Hz"))
    if scenario.network.key_file is not None:
        try:
            network_key = load_key(scenario.resolve_path(scenario.network.key_file))
        except FusionError as exc:
            problems.append(Problem("network.key_file", scenario.network.key_file, str(exc)))
    else:
        network_key = None
    unknown_aircraft = set()
    for i, spec in enumerate(scenario.vehicles):
        if isinstance(spec, Uav) and (bad := _aircraft_problems(i, spec.aircraft)):
            problems += bad
            unknown_aircraft.add(i)  # its mission cannot be resolved without its limits
    field, ids = build_field(scenario)
    aim_z = {name: float(field.by_id(oid).centre_enu[2]) for name, oid in ids.objects.items()}
    vehicles = []
    for i, spec in enumerate(scenario.vehicles):
        if i in unknown_aircraft:
            continue
        try:
            vehicles.append(_vehicle(scenario, spec, ids.vehicles[spec.id], aim_z))
        except MissionError as exc:
            value = spec.mission.kind
            problems.append(Problem(f"vehicles[{i}].{exc.path}", value,
                                    f"infeasible orbit: {exc.reason}"))
        except _RefusedValue as exc:
            problems.append(Problem(f"vehicles[{i}].{exc.path}", exc.value, exc.reason))
        except (VehicleError, SensorError) as exc:  # camera and mount are wrapped: the mission
            problems.append(Problem(f"vehicles[{i}].mission", spec.mission.kind, str(exc)))
    if problems:
        raise ScenarioValidationError(source, problems)
    fz = scenario.fusion
    try:
        mesh = icosphere(fz.level) if fz.mesh == "icosphere" else ring(fz.ring_nodes)
    except FusionError as exc:
        raise ScenarioValidationError(source, [Problem("fusion", fz.mesh, str(exc))]) from None
    profiled = {ids.objects[n]: n for n in scenario.profiled_object_ids()}
    known = tuple(field.by_id(oid).known_object() for oid in profiled)
    links = []
    for ln in scenario.network_links():
        links.append(LinkPlan(ids.vehicles[ln.a], ids.vehicles[ln.b], ln.kind,
                              LinkModel(latency_s=ln.latency_s, jitter_s=ln.jitter_s,
                                        loss=ln.loss)))
    topology = Topology([v.node_id for v in vehicles], [(ln.a, ln.b, ln.kind) for ln in links])
    env = scenario.environment
    sun = tuple(float(c) for c in env.sun.direction_enu)
    lighting = Lighting(sun_direction_enu=sun, sun=env.sun.intensity * (1 - env.ambient),
                        ambient=env.ambient)
    out = scenario.outputs
    return RunPlan(
        name=scenario.name,
        seed=scenario.seed,
        duration=scenario.duration,
        epoch_usec=scenario.epoch_usec,
        source=None if scenario.source is None else str(scenario.source),
        scenario=MappingProxyType(scenario.to_dict()),
        enu_frame=_enu_frame(scenario),
        field=field,
        ids=ids,
        mesh=mesh,
        profiled=MappingProxyType(profiled),
        known=known,
        vehicles=tuple(vehicles),
        links=tuple(links),
        topology=topology,
        network_period_s=scenario.network.period_s,
        fusion=FusionSettings(RC_AUTO_START if fz.rc == "auto" else fz.rc, fz.rc_scaling,
                              fz.observation, rc_auto=fz.rc == "auto", trend=fz.trend,
                              pass_bias=fz.pass_bias, direction_bias=fz.direction_bias),
        wind_enu=tuple(float(c) for c in env.wind.velocity_enu),  # type: ignore[arg-type]
        turbulence=env.turbulence,
        lighting=lighting,
        tick_hz=tick_hz,
        frames_every=out.frames_every,
        plots=out.plots,
        telemetry=out.telemetry,
        sensing=scenario.sensing,
        network_key=network_key,
    )


def _aircraft_problems(i: int, name: str) -> list[Problem]:
    """An aircraft name must be the project's or one jsbsim ships (with a "did you mean")."""
    known = [*project_aircraft(), *shipped_aircraft()]
    if name in known:
        return []
    hint = suggest(name, known)
    text = "the name of an aircraft: the project's " + ", ".join(project_aircraft()) + \
        f" or one of the {len(known) - len(project_aircraft())} jsbsim ships (e.g. c172p)"
    if hint:
        text += f"; did you mean '{hint}'?"
    return [Problem(f"vehicles[{i}].aircraft", name, f"expected {text}")]


def _enu_frame(scenario: Scenario) -> LocalFrame:
    o = scenario.origin
    return LocalFrame.from_degrees(o.lat, o.lon, o.alt)


def check_scenario(scenario: Scenario) -> RunPlan:
    """The scenario check: resolve the run exactly as the runner will (:func:`plan_run`).

    Returns the plan; raises :class:`ScenarioValidationError` listing every problem.
    """
    try:
        return plan_run(scenario)
    except ScenarioValidationError:
        raise
    except ScenarioError as exc:
        source = str(scenario.source) if scenario.source is not None else "<scenario>"
        raise ScenarioValidationError(source, [Problem("", Problem.MISSING, str(exc))]) from None
