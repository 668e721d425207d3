"""The lock-step simulation of a scenario: vehicles, cameras, fusion nodes and the network.

Clock
-----
One base tick ``dt = 1 / L`` with ``L`` the least common multiple of the vehicles' control rates
(Hz). Vehicle ``v`` steps its control (``control_dt``, itself a whole multiple of its physics
step, checked by the vehicle) every ``L / control_hz`` ticks. After each tick every camera's
hardware trigger is advanced to the tick's end; each delivered frame is rendered at the camera
pose of its mid-exposure (the vehicle state at the tick's end, extrapolated with its velocity
and body rates) and stamped with the trigger timestamp. The frame is developed (exposure,
demosaic, segmentation, observations; on a worker thread when ``pipeline`` is on) and its
observations go to the vehicle's own :class:`~fusion.ddf.FusionNode` at the first tick at or
after ``t_stamp + processing_latency_s`` (0.1 s by default), in trigger order, so the result
does not depend on thread timing. The DDF messages travel over the in-process network model,
which is run to the tick's end. At the end the pending frames are fused and the network is run
until it is quiet.

Separation
----------
Dynamics (``vehicles``), sensing (:class:`sim.chain.CameraChain`), fusion (``fusion.ddf``) and
recording are separate: the runner only moves data between them and tells its *observers*
(:class:`RunObserver`) what happened. Recording and the central reference fusion are observers.

Determinism: every random source is a Generator spawned from the scenario seed
(:class:`numpy.random.SeedSequence`), in a fixed order.
"""

from __future__ import annotations

import math
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from fusion import AngularProfile, icosphere, ring
from fusion.ddf import FusionNode, LinkModel, Network, Topology
from fusion.errors import FusionValueError
from sensors.camera import CameraSettings
from sensors.render import Lighting, Scene
from sensors.trigger import HardwareTrigger, TriggerConfig
from sim.build import (
    build_camera,
    build_field,
    build_mount,
    local_frame,
    mission_path,
    pinhole_of,
)
from sim.chain import (
    STAGES,
    AnalyticChain,
    CameraChain,
    Frame,
    fusable_batches,
    init_develop_worker,
    make_chain,
)
from sim.errors import ScenarioError, SimError
from sim.scenario import Scenario
from sim.scenario_vehicles import PlannedMission, Uav
from vehicles.errors import VehicleError
from vehicles.frames import quaternion_to_matrix
from vehicles.guidance import PathGuidance
from vehicles.mounts import CameraMount
from vehicles.orbit import plan_orbit
from vehicles.paths import circle
from vehicles.state import VehicleState
from vehicles.uav import UAV, Turbulence
from vehicles.ugv import UGV

#: Largest lock-step rate the runner accepts (Hz).
MAX_TICK_HZ = 2000
#: The network is run at most this long after the end to become quiet (s).
FLUSH_S = 120.0
#: Onboard image-processing latency: a frame's observations reach the vehicle's fusion node at
#: the first tick at or after its trigger timestamp plus this (s).
PROCESSING_LATENCY_S = 0.1


class _Done:
    """An already computed result with the ``Future.result()`` interface."""

    def __init__(self, value) -> None:
        self._value = value

    def result(self):
        return self._value


class RunObserver(Protocol):
    """What a recorder / evaluator of a run implements (every method may be a no-op)."""

    def on_start(self, run: Runner) -> None: ...
    def on_state(self, vehicle: str, state: VehicleState) -> None: ...
    def on_frame(self, frame: Frame) -> None: ...
    def on_dropped(self, vehicle: str, pulse_index: int, t_trigger: float) -> None: ...
    def on_finish(self, run: Runner, result: RunResult) -> None: ...
    def on_abort(self, run: Runner, reason: str) -> None: ...


@dataclass
class VehicleRun:
    """One vehicle in the run: its dynamics, camera and fusion node."""

    name: str
    node_id: int
    kind: str
    sim: UAV | UGV
    mount: CameraMount
    chain: CameraChain | AnalyticChain
    node: FusionNode
    every: int
    plan: dict | None = None


@dataclass
class RunResult:
    """What a finished run produced (the observers turn it into files)."""

    sim_s: float
    wall_s: float
    frames: int
    dropped: int
    observations: dict[str, int]
    fused: dict[str, AngularProfile]
    quiet_at_s: float | None
    stage_s: dict[str, float] = field(default_factory=dict)
    network: dict[str, Any] = field(default_factory=dict)


def _lcm(values: list[int]) -> int:
    out = 1
    for v in values:
        out = out * v // math.gcd(out, v)
    return out


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rot_exp(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3) + _skew(w)
    k = _skew(w / th)
    return np.eye(3) + math.sin(th) * k + (1 - math.cos(th)) * (k @ k)


def camera_pose(state: VehicleState, mount: CameraMount, t: float) -> np.ndarray:
    """(4, 4) camera-to-ENU pose at time ``t``, extrapolated from ``state``.

    Position moves with the ground velocity, attitude with the body rates (constant over the
    sub-tick interval).
    """
    dt = t - state.t
    r_b2e = quaternion_to_matrix(state.q_body_to_enu) @ _rot_exp(np.asarray(state.omega_body) * dt)
    p = np.asarray(state.p_enu) + np.asarray(state.v_enu) * dt
    out = np.eye(4)
    out[:3, :3] = r_b2e @ mount.cam_to_body
    out[:3, 3] = p + r_b2e @ mount.lever_arm_body
    return out


def _turbulence(kind: str, rng: np.random.Generator) -> Turbulence | None:
    if kind == "none":
        return None
    if kind == "light":
        return Turbulence.light(rng)
    wind20, sev = {"moderate": (15.4, 3), "severe": (23.0, 5)}[kind]
    return Turbulence("milspec", wind20, sev, int(rng.integers(1, 2**31 - 1)))


class Runner:
    """Runs one scenario.

    Parameters
    ----------
    scenario : Scenario
    observers : list of RunObserver
    keep_images : bool
        Keep the raw and RGB images of each frame for the observers (frame saving).
    progress : bool
        Show a tqdm progress bar.
    pipeline : bool
        Develop frames (exposure, demosaic, segmentation, observations) on a worker thread
        while the main thread steps the vehicles and renders the next frame. The results are
        identical either way: a frame is fused at the first tick after its timestamp plus
        ``processing_latency_s``, in trigger order, waiting for the worker if need be. Not used
        in ``"analytic"`` sensing (nothing to overlap; the hand-over would cost more).
    processing_latency_s : float
        Onboard processing latency (s) of the camera chain.
    sensing : {"windows", "full_frame", "analytic"}
        What the camera chains process of each frame (:mod:`sim.chain`; ``"analytic"``: no
        pixels and no GL context).
    frames_every : int
        With ``keep_images``: the frames whose images are saved (every ``frames_every``-th of
        each camera) are rendered whole in ``"windows"`` mode.
    batch_fusion : bool, optional
        Fuse each vehicle's due observations in one batch per object at the network's polling
        rate (``network.period_s``, just before each poll) instead of frame by frame; the nodes
        then hold the same information at every poll, so the result is the same within
        rounding. Default: on in ``"analytic"`` mode (where per-frame fusion would dominate),
        off otherwise.
    """

    def __init__(
        self,
        scenario: Scenario,
        observers: list | None = None,
        keep_images: bool = False,
        progress: bool = False,
        pipeline: bool = True,
        processing_latency_s: float = PROCESSING_LATENCY_S,
        sensing: str = "windows",
        frames_every: int = 0,
        batch_fusion: bool | None = None,
    ) -> None:
        self.scenario = scenario
        self.sensing = sensing
        self.frames_every = frames_every
        self.batch_fusion = sensing == "analytic" if batch_fusion is None else bool(batch_fusion)
        self._batches: dict[str, dict[int, list]] = {}
        self.pipeline = pipeline
        if not (math.isfinite(processing_latency_s) and processing_latency_s >= 0):
            raise SimError(f"processing_latency_s={processing_latency_s!r}: expected a finite "
                           "number of seconds >= 0")
        self.processing_latency_s = float(processing_latency_s)
        self.observers = list(observers or [])
        self.keep_images = keep_images
        self.progress = progress
        seeds = np.random.SeedSequence(scenario.seed).spawn(4)
        self._rng_vehicles = np.random.default_rng(seeds[0])
        self._rng_cameras = np.random.default_rng(seeds[1])
        self._rng_network = np.random.default_rng(seeds[2])
        self.frame = local_frame(scenario)
        self.field, self.ids = build_field(scenario)
        fz = scenario.fusion
        self.mesh = icosphere(fz.level) if fz.mesh == "icosphere" else ring(fz.ring_nodes)
        self.profiled = list(scenario.profiled_object_ids())
        self.profiled_ids = {self.ids.objects[n]: n for n in self.profiled}
        self.known = [self.field.by_id(self.ids.objects[n]).known_object() for n in self.profiled]
        rates = [v.control_hz for v in scenario.vehicles]
        self.tick_hz = _lcm(rates)
        if self.tick_hz > MAX_TICK_HZ:
            raise ScenarioError(
                f"{scenario.source or '<scenario>'}: vehicles' control rates {rates} Hz need a "
                f"lock-step clock of {self.tick_hz} Hz (> {MAX_TICK_HZ}); choose rates with a "
                "smaller common multiple"
            )
        self.tick = 1.0 / self.tick_hz
        self.topology = Topology(
            [i + 1 for i in range(len(scenario.vehicles))],
            [(self.ids.vehicles[ln.a], self.ids.vehicles[ln.b], ln.kind)
             for ln in scenario.network_links()],
        )
        env = scenario.environment
        sun = np.asarray(env.sun.direction_enu, dtype=float)
        light = Lighting(sun_direction_enu=tuple(sun), sun=env.sun.intensity * (1 - env.ambient),
                         ambient=env.ambient)
        self.scene = (Scene(self.field.render_items(), light) if sensing != "analytic"
                      else None)
        self.vehicles: list[VehicleRun] = [self._vehicle(spec) for spec in scenario.vehicles]
        link_models = {}
        for ln in scenario.network_links():
            a, b = self.ids.vehicles[ln.a], self.ids.vehicles[ln.b]
            lm = LinkModel(latency_s=ln.latency_s, jitter_s=ln.jitter_s, loss=ln.loss)
            link_models[(a, b)] = link_models[(b, a)] = lm
        self.network = Network({v.node_id: v.node for v in self.vehicles}, self.topology,
                               self._rng_network, link_models=link_models,
                               tick_s=scenario.network.period_s)
        self.t = 0.0
        # load the fusion kernels (numba's cache) now, not inside the timed loop
        AngularProfile(self.mesh, 1).observe(np.array([[1.0, 0.0, 0.0]]), np.ones(1), np.ones(1),
                                             method=fz.observation)

    # ------------------------------------------------------------------ construction
    def _vehicle(self, spec) -> VehicleRun:
        sc = self.scenario
        env = sc.environment
        node_id = self.ids.vehicles[spec.id]
        camera = build_camera(spec.camera, sc)
        is_uav = isinstance(spec, Uav)
        mount = build_mount(spec.mount, ground=not is_uav,
                            camera_height=0.0 if is_uav else spec.camera_height)
        plan = None
        try:
            if is_uav:
                mission = spec.mission
                if isinstance(mission, PlannedMission):
                    p = plan_orbit(mission.speed, mount, pinhole_of(camera),
                                   wind=env.wind.velocity_enu)
                    plan = p.to_dict()
                    c = sc.center_of(mission)
                    target_z = 0.0
                    if mission.target is not None:
                        target_z = float(self.field.by_id(self.ids.objects[mission.target])
                                         .centre_enu[2])
                    path, alt, speed = (circle(c, p.radius, mission.direction),
                                        p.height + target_z, mission.speed)
                else:
                    path, alt, speed = mission_path(sc, mission)
                guidance = PathGuidance(path, alt, speed)
                sim: UAV | UGV = UAV(
                    self.frame,
                    start=tuple(spec.start.position),
                    heading=math.radians(spec.start.heading_deg),
                    guidance=guidance,
                    aircraft=spec.aircraft,
                    airspeed=spec.start.airspeed,
                    physics_hz=spec.physics_hz,
                    control_hz=spec.control_hz,
                    wind_enu=env.wind.velocity_enu,
                    turbulence=_turbulence(env.turbulence, self._rng_vehicles),
                )
            else:
                path, _, speed = mission_path(sc, spec.mission)
                sim = UGV(
                    self.frame,
                    path,
                    start=tuple(spec.start.position[:2]),
                    heading=math.radians(spec.start.heading_deg),
                    speed=speed,
                    max_speed=spec.max_speed,
                    physics_hz=spec.physics_hz,
                    control_hz=spec.control_hz,
                )
        except VehicleError as exc:
            raise ScenarioError(f"{sc.source or '<scenario>'}: vehicle {spec.id!r}: {exc}") from exc
        cam = spec.camera
        settings = CameraSettings(shutter_s=cam.shutter_s, gain_db=cam.gain_db)
        trig = cam.trigger
        config = TriggerConfig(
            rate_hz=trig.rate_hz, mode=trig.mode,
            pulse_width_s=trig.pulse_width_s if trig.pulse_width_s is not None else cam.shutter_s,
            latency_s=trig.latency_s, jitter_std_s=trig.jitter_s, start_s=trig.phase_s,
        )
        rng = np.random.default_rng(self._rng_cameras.integers(0, 2**63))
        trigger = HardwareTrigger(config, settings, np.random.default_rng(rng.integers(0, 2**63)))
        chain = make_chain(spec.id, camera, settings, trigger, self.scene, self.known, rng,
                           sensing=self.sensing, field=self.field,
                           keep_images=self.keep_images, frames_every=self.frames_every)
        fz = sc.fusion
        node = FusionNode.from_topology(self.topology, node_id, self.mesh, 1, rc=fz.rc,
                                        rc_scaling=fz.rc_scaling,
                                        objects=list(self.profiled_ids))
        every = self.tick_hz // spec.control_hz
        return VehicleRun(spec.id, node_id, "uav" if is_uav else "ugv", sim, mount, chain, node,
                          every, plan)

    # ------------------------------------------------------------------ the loop
    def _emit(self, method: str, *args) -> None:
        for o in self.observers:
            getattr(o, method)(*args)

    def run(self, duration: float | None = None) -> RunResult:
        """Run to ``duration`` (default the scenario's) and flush the network."""
        duration = self.scenario.duration if duration is None else float(duration)
        n_ticks = round(duration * self.tick_hz)
        wall0 = time.perf_counter()
        frames = dropped = 0
        nobs = dict.fromkeys(self.profiled, 0)
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=n_ticks, unit="tick", desc=self.scenario.name, leave=False)
        loop_s = dict.fromkeys(("dynamics", "fusion", "network", "recording"), 0.0)
        pending: deque = deque()
        pool = (ThreadPoolExecutor(max_workers=1, initializer=init_develop_worker)
                if self.pipeline and self.sensing != "analytic" else None)
        self._emit("on_start", self)
        method = self.scenario.fusion.observation
        next_poll = 0.0  # the network's poll times, accumulated as it does (batch_fusion)
        try:
            for k in range(1, n_ticks + 1):
                t = k * self.tick
                c0 = time.perf_counter()
                for v in self.vehicles:
                    if k % v.every == 0:
                        v.sim.step(v.sim.control_dt)
                        self._emit("on_state", v.name, v.sim.state)
                c1 = time.perf_counter()
                loop_s["dynamics"] += c1 - c0
                for v in self.vehicles:
                    before = v.chain.trigger.stats.n_dropped
                    events = v.chain.trigger.advance(t)
                    lost = v.chain.trigger.stats.n_dropped - before
                    dropped += lost
                    if lost:
                        cfg = v.chain.trigger.config
                        for k_pulse in v.chain.trigger.stats.dropped_pulses[-lost:]:
                            self._emit("on_dropped", v.name, k_pulse,
                                       cfg.start_s + k_pulse * cfg.period_s)
                    state = v.sim.state if events else None  # built only when needed
                    for ev in events:
                        pose = camera_pose(state, v.mount, ev.t_mid_exposure)
                        radiance = v.chain.render(pose, ev)
                        args = (ev, pose, radiance, self.keep_images)
                        job = (pool.submit(v.chain.develop, *args) if pool is not None
                               else _Done(v.chain.develop(*args)))
                        pending.append((ev.t_stamp + self.processing_latency_s, v, job))
                        frames += 1
                # frames whose processing latency has passed are fused, in trigger order
                while pending and pending[0][0] <= t:
                    _, v, job = pending.popleft()
                    self._fuse(v, job.result(), method, nobs, loop_s)
                if self.batch_fusion and next_poll <= t:  # the network polls in this tick
                    self._flush(method, loop_s)
                    while next_poll <= t:
                        next_poll += self.network.tick_s
                c4 = time.perf_counter()
                self.network.run(t)
                loop_s["network"] += time.perf_counter() - c4
                self.t = t
                if bar is not None and k % self.tick_hz == 0:
                    wall = time.perf_counter() - wall0
                    bar.set_postfix(sim_s=f"{t:.0f}", fps=f"{frames / max(wall, 1e-9):.1f}",
                                    refresh=False)
                    bar.update(self.tick_hz)
            while pending:
                _, v, job = pending.popleft()
                self._fuse(v, job.result(), method, nobs, loop_s)
            self._flush(method, loop_s)
            quiet_at = None
            not_quiet = None
            try:
                quiet_at = self.network.run_until_quiet(self.t + FLUSH_S)
            except FusionValueError as exc:  # a network that will not settle is reported
                not_quiet = str(exc)
        except KeyboardInterrupt:
            self._emit("on_abort", self, f"interrupted at t = {self.t:.2f} s (KeyboardInterrupt)")
            raise
        except BaseException as exc:
            self._emit("on_abort", self, f"error at t = {self.t:.2f} s: "
                       f"{type(exc).__name__}: {exc}")
            raise
        finally:
            if bar is not None:
                bar.close()
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        fused = {}
        for oid, name in self.profiled_ids.items():
            node = self.vehicles[0].node
            if oid in node.object_ids:
                fused[name] = node.fused_profile(oid)[0]
        stage = dict(loop_s)
        stage.update(dict.fromkeys(STAGES, 0.0))
        for v in self.vehicles:
            for s, x in v.chain.stage_s.items():
                stage[s] += x
        st = self.network.stats
        result = RunResult(
            sim_s=self.t,
            wall_s=time.perf_counter() - wall0,
            frames=frames,
            dropped=dropped,
            observations=nobs,
            fused=fused,
            quiet_at_s=quiet_at,
            stage_s=stage,
            network={"sent": st.sent, "delivered": st.delivered, "lost": st.lost,
                     "bytes_sent": st.bytes_sent, "not_quiet": not_quiet},
        )
        try:
            self._emit("on_finish", self, result)
        except BaseException as exc:
            self._emit("on_abort", self, f"error while writing the results: "
                       f"{type(exc).__name__}: {exc}")
            raise
        return result

    def _fuse(self, v: VehicleRun, fr: Frame, method: str, nobs: dict, loop_s: dict) -> None:
        """Fuse a developed frame's fusable observations into the vehicle's node; tell the
        observers."""
        c2 = time.perf_counter()
        for oid, (d, z, r) in fusable_batches(fr.observations, self.profiled_ids).items():
            if self.batch_fusion:
                self._batches.setdefault(v.name, {}).setdefault(oid, []).append((d, z, r))
            else:
                v.node.observe(oid, d, z, r, method=method)
            nobs[self.profiled_ids[oid]] += len(z)
        c3 = time.perf_counter()
        loop_s["fusion"] += c3 - c2
        self._emit("on_frame", fr)
        loop_s["recording"] += time.perf_counter() - c3

    def _flush(self, method: str, loop_s: dict) -> None:
        """Fuse the batched observations, per vehicle and object, in order (``batch_fusion``)."""
        c0 = time.perf_counter()
        for v in self.vehicles:
            for oid, parts in sorted(self._batches.pop(v.name, {}).items()):
                v.node.observe(oid, np.concatenate([p[0] for p in parts]),
                               np.concatenate([p[1] for p in parts]),
                               np.concatenate([p[2] for p in parts]), method=method)
        loop_s["fusion"] += time.perf_counter() - c0

    def close(self) -> None:
        """Release the GL scene."""
        if self.scene is not None:
            self.scene.release()
