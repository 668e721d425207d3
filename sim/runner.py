"""The lock-step simulation of a run plan: poses, cameras, fusion nodes and the network.

Input
-----
A :class:`sim.plan.RunPlan` (the scenario resolved once into plain data) and optionally one
:class:`sim.poses.PoseSource` per vehicle (default: the simulated vehicles of the plan,
:func:`sim.poses.dynamics_poses`; a replay passes poses read from a log). The runner never
reads the scenario.

Clock
-----
One base tick ``dt = 1 / L`` with ``L = plan.tick_hz``, the least common multiple of the
vehicles' control rates (Hz). Each tick runs the named steps of :meth:`Runner.run`:

1. :meth:`Runner._step_vehicles` -- vehicle ``v``'s pose source steps every
   ``L / control_hz`` ticks; observers get ``on_state``.
2. :meth:`Runner._trigger_and_render` -- every camera's hardware trigger is advanced to the
   tick's end; each delivered frame is rendered at the camera pose of its mid-exposure (the
   vehicle state at the tick's end, extrapolated with its velocity and body rates), stamped
   with the trigger timestamp and developed (exposure, demosaic, segmentation, observations;
   on a worker thread when ``pipeline`` is on).
3. :meth:`Runner._fuse_due` -- frames whose ``t_stamp + processing_latency_s`` has passed go
   to the vehicle's own :class:`~fusion.ddf.FusionNode`, in trigger order (so the result does
   not depend on thread timing); observers get ``on_frame``.
4. :meth:`Runner._run_network` -- the DDF messages travel over the in-process network model,
   run to the tick's end.

At the end :meth:`Runner._flush` fuses the pending frames and runs the network until quiet.

Observers
---------
An observer (:class:`RunObserver`; :class:`NullObserver` has every method as a no-op) receives
plain data only: the frozen :class:`~sim.plan.RunPlan` at start, states, frames and dropped
pulses as they happen, and a :class:`RunResult` holding every node's fused profiles at the
end (or the reason of an abort). No observer sees the runner.

Determinism: every random source is a Generator spawned from the plan's seed
(:class:`numpy.random.SeedSequence`), in a fixed order.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from fusion import AngularProfile
from fusion.ddf import FusionNode, Network
from fusion.errors import FusionValueError
from sensors.render import Scene
from sensors.trigger import HardwareTrigger
from sim.adaptive import controllers_for
from sim.chain import (
    ALL_SENSING_MODES,
    STAGES,
    AnalyticChain,
    CameraChain,
    CameraFrame,
    fusable_batches,
    init_develop_worker,
    make_chain,
)
from sim.errors import Interrupted, ScenarioError, SimError
from sim.plan import RunPlan, VehiclePlan
from sim.poses import DynamicsPoses, PoseSource, dynamics_poses
from vehicles.errors import VehicleError
from vehicles.frames import quaternion_to_matrix
from vehicles.mounts import CameraMount
from vehicles.state import VehicleState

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


@dataclass(frozen=True)
class RunResult:
    """What a finished run produced (the observers turn it into files).

    Attributes
    ----------
    sim_s, wall_s : float
        Simulated and wall-clock seconds.
    frames, dropped : int
        Delivered frames and dropped trigger pulses.
    observations : Mapping of str -> int
        Fused observations per profiled object (scenario id).
    profiles : Mapping of str -> Mapping of str -> AngularProfile
        Every node's fused profile: vehicle id -> object id -> profile (objects the node holds).
    fused : Mapping of str -> AngularProfile
        The first vehicle's fused profiles (``profiles[first vehicle]``).
    quiet_at_s : float or None
        When the network became quiet after the end (None if it did not).
    stage_s : Mapping of str -> float
        Wall seconds per stage.
    network : Mapping
        Message statistics and ``not_quiet`` (the reason, or None).
    decisions : tuple of Mapping
        The decision log of the re-planning missions (:mod:`sim.adaptive`), in time order.
    entropy : Mapping of str -> tuple of (t, Mapping of object -> nats)
        Per re-planning vehicle, the entropy of its node's profiles against time.
    """

    sim_s: float
    wall_s: float
    frames: int
    dropped: int
    observations: Mapping[str, int]
    profiles: Mapping[str, Mapping[str, AngularProfile]]
    fused: Mapping[str, AngularProfile]
    quiet_at_s: float | None
    stage_s: Mapping[str, float] = field(default_factory=dict)
    network: Mapping[str, Any] = field(default_factory=dict)
    decisions: tuple[Mapping[str, Any], ...] = ()
    entropy: Mapping[str, tuple[tuple[float, Mapping[str, float]], ...]] = field(
        default_factory=dict)


class RunObserver(Protocol):
    """What a recorder / evaluator of a run implements (stable contract).

    ``on_start`` comes first, then each vehicle's initial ``on_state``, then any number of
    ``on_state`` / ``on_frame`` / ``on_dropped``
    in simulation order, then exactly one of ``on_finish`` or ``on_abort`` (``on_abort`` also
    follows an ``on_finish`` that raised).
    """

    def on_start(self, plan: RunPlan) -> None:
        """The run begins: the frozen description of the run."""

    def on_state(self, vehicle: str, state: VehicleState) -> None:
        """A vehicle's state: its initial state right after ``on_start``, then its state after
        each control step."""

    def on_frame(self, frame: CameraFrame) -> None:
        """A delivered, developed frame (after its observations were fused)."""

    def on_dropped(self, vehicle: str, pulse_index: int, t_trigger: float) -> None:
        """A trigger pulse the camera could not take."""

    def on_finish(self, result: RunResult) -> None:
        """The run ended and the network is flushed."""

    def on_abort(self, reason: str, sim_s: float) -> None:
        """The run stopped early (``reason``) at simulated time ``sim_s``."""


class NullObserver:
    """A :class:`RunObserver` doing nothing: subclass it and override what you need."""

    def on_start(self, plan: RunPlan) -> None:
        pass

    def on_state(self, vehicle: str, state: VehicleState) -> None:
        pass

    def on_frame(self, frame: CameraFrame) -> None:
        pass

    def on_dropped(self, vehicle: str, pulse_index: int, t_trigger: float) -> None:
        pass

    def on_finish(self, result: RunResult) -> None:
        pass

    def on_abort(self, reason: str, sim_s: float) -> None:
        pass


@dataclass
class VehicleRun:
    """One vehicle in the run: its plan, pose source, camera chain and fusion node."""

    plan: VehiclePlan
    poses: PoseSource
    chain: CameraChain | AnalyticChain
    node: FusionNode
    every: int

    @property
    def name(self) -> str:
        return self.plan.name

    @property
    def mount(self) -> CameraMount:
        return self.plan.mount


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
    sub-tick interval); the mount's :meth:`~vehicles.mounts.CameraMount.pose_enu` places the
    camera on the extrapolated body.
    """
    dt = t - state.t
    r_b2e = quaternion_to_matrix(state.q_body_to_enu) @ _rot_exp(np.asarray(state.omega_body) * dt)
    p = np.asarray(state.p_enu) + np.asarray(state.v_enu) * dt
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = mount.pose_enu(r_b2e, p)
    return out


@dataclass
class _Loop:
    """The mutable state of one :meth:`Runner.run`."""

    pending: deque = field(default_factory=deque)
    frames: int = 0
    dropped: int = 0
    nobs: dict[str, int] = field(default_factory=dict)
    loop_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(
        ("dynamics", "fusion", "network", "recording"), 0.0))
    pool: ThreadPoolExecutor | None = None
    next_poll: float = 0.0


class Runner:
    """Runs one :class:`~sim.plan.RunPlan`.

    Parameters
    ----------
    plan : RunPlan
    observers : list of RunObserver
    keep_images : bool
        Keep the raw and RGB images of each frame for the observers (frame saving).
    progress : bool
        Show a tqdm progress bar.
    pipeline : bool
        Develop frames (exposure, demosaic, segmentation, observations) on a worker thread
        while the main thread steps the vehicles and renders the next frame. The results are
        identical either way: a frame is fused at the first tick after its timestamp plus
        ``processing_latency_s``, in trigger order, waiting for the worker if need be.
    processing_latency_s : float
        Onboard processing latency (s) of the camera chain.
    poses : mapping of vehicle id -> PoseSource, optional
        Where each vehicle's poses come from (default: its simulated dynamics). A source's
        ``control_hz`` must equal the plan's.
    triggers : mapping of vehicle id -> trigger, optional
        A camera's trigger pulses (default: the plan's :class:`~sensors.trigger.HardwareTrigger`;
        a replay passes the pulses of a log, :class:`sim.replay.LoggedTrigger`). The random
        streams are drawn the same either way.
    sensing : {"windows", "full_frame", "analytic"}
        What the camera chains process of each frame (:mod:`sim.chain`; ``"analytic"``: no
        pixels and no GL context). Default: the plan's.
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
        plan: RunPlan,
        observers: list | None = None,
        keep_images: bool = False,
        progress: bool = False,
        pipeline: bool = True,
        processing_latency_s: float = PROCESSING_LATENCY_S,
        poses: Mapping[str, PoseSource] | None = None,
        triggers: Mapping[str, Any] | None = None,
        sensing: str | None = None,
        frames_every: int = 0,
        batch_fusion: bool | None = None,
    ) -> None:
        if not isinstance(plan, RunPlan):
            raise SimError(f"Runner: expected a sim.plan.RunPlan (sim.plan.plan_run(scenario)), "
                           f"got {type(plan).__name__}")
        if not (math.isfinite(processing_latency_s) and processing_latency_s >= 0):
            raise SimError(f"processing_latency_s={processing_latency_s!r}: expected a finite "
                           "number of seconds >= 0")
        self.plan = plan
        self.sensing = plan.sensing if sensing is None else sensing
        if self.sensing not in ALL_SENSING_MODES:
            raise SimError(f"Runner: sensing={self.sensing!r}: expected one of "
                           f"{list(ALL_SENSING_MODES)}")
        self.frames_every = int(frames_every)
        self.batch_fusion = (self.sensing == "analytic" if batch_fusion is None
                             else bool(batch_fusion))
        self._batches: dict[str, dict[int, list]] = {}
        self.pipeline = pipeline and self.sensing != "analytic"
        self.processing_latency_s = float(processing_latency_s)
        self.observers = list(observers or [])
        self.keep_images = keep_images
        self.progress = progress
        poses = dict(poses or {})
        unknown = sorted(set(poses) - {v.name for v in plan.vehicles})
        if unknown:
            raise SimError(f"Runner: poses for unknown vehicles {unknown}; the plan has "
                           f"{[v.name for v in plan.vehicles]}")
        seeds = np.random.SeedSequence(plan.seed).spawn(4)
        rng_vehicles = np.random.default_rng(seeds[0])
        rng_cameras = np.random.default_rng(seeds[1])
        rng_network = np.random.default_rng(seeds[2])
        self.tick = 1.0 / plan.tick_hz
        self.scene = (Scene(plan.field.render_items(), plan.lighting)
                      if self.sensing != "analytic" else None)
        triggers = dict(triggers or {})
        self.vehicles = [self._vehicle(v, poses.get(v.name), rng_vehicles, rng_cameras,
                                       triggers.get(v.name))
                         for v in plan.vehicles]
        link_models = {}
        for ln in plan.links:
            link_models[(ln.a, ln.b)] = link_models[(ln.b, ln.a)] = ln.model
        self.network = Network({v.plan.node_id: v.node for v in self.vehicles}, plan.topology,
                               rng_network, link_models=link_models,
                               tick_s=plan.network_period_s, key=plan.network_key)
        sims = {v.name: v.poses.vehicle for v in self.vehicles
                if isinstance(v.poses, DynamicsPoses)}
        self.controllers, self.bus = controllers_for(
            plan, sims, {v.name: v.node for v in self.vehicles}, np.random.default_rng(seeds[3]))
        self.t = 0.0
        # load the fusion kernels (numba's cache) now, not inside the timed loop
        AngularProfile(plan.mesh, 1).observe(np.array([[1.0, 0.0, 0.0]]), np.ones(1),
                                             np.ones(1), method=plan.fusion.observation)

    # ------------------------------------------------------------------ construction
    def _vehicle(self, vp: VehiclePlan, poses: PoseSource | None, rng_vehicles,
                 rng_cameras, trigger=None) -> VehicleRun:
        plan = self.plan
        if poses is None:
            try:
                poses = dynamics_poses(plan, vp, rng_vehicles)
            except VehicleError as exc:
                raise ScenarioError(f"{plan.source or '<scenario>'}: vehicle {vp.name!r}: "
                                    f"{exc}") from exc
        elif poses.control_hz != vp.control_hz:
            raise SimError(f"Runner: pose source of {vp.name!r} runs at {poses.control_hz} Hz, "
                           f"the plan at control_hz = {vp.control_hz}")
        rng = np.random.default_rng(rng_cameras.integers(0, 2**63))
        trigger_rng = np.random.default_rng(rng.integers(0, 2**63))
        if trigger is None:
            trigger = HardwareTrigger(vp.trigger, vp.settings, trigger_rng)
        chain = make_chain(vp.name, vp.camera, vp.settings, trigger, self.scene,
                           list(plan.known), rng, sensing=self.sensing, field=plan.field,
                           keep_images=self.keep_images, frames_every=self.frames_every,
                           pass_bias=plan.fusion.pass_bias != "none",
                           direction_mesh=(plan.mesh if plan.fusion.direction_bias != "none"
                                           else None),
                           lighting=plan.lighting)
        fz = plan.fusion
        node = FusionNode.from_topology(plan.topology, vp.node_id, plan.mesh, 1, rc=fz.rc,
                                        rc_scaling=fz.rc_scaling, trend=fz.trend,
                                        objects=list(plan.profiled))
        return VehicleRun(vp, poses, chain, node, plan.tick_hz // vp.control_hz)

    # ------------------------------------------------------------------ the loop
    def _emit(self, method: str, *args) -> None:
        for o in self.observers:
            getattr(o, method)(*args)

    def run(self, duration: float | None = None) -> RunResult:
        """Run to ``duration`` (default the plan's) and flush the network."""
        duration = self.plan.duration if duration is None else float(duration)
        hz = self.plan.tick_hz
        n_ticks = round(duration * hz)
        wall0 = time.perf_counter()
        loop = _Loop(nobs=dict.fromkeys(self.plan.profiled.values(), 0))
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=n_ticks, unit="tick", desc=self.plan.name, leave=False)
        loop.pool = (ThreadPoolExecutor(max_workers=1, initializer=init_develop_worker)
                     if self.pipeline else None)
        self._emit("on_start", self.plan)
        for v in self.vehicles:  # the initial states (what the first frames may be posed on)
            self._emit("on_state", v.name, v.poses.state)
        try:
            self._replan(0.0, loop)
            for k in range(1, n_ticks + 1):
                t = k * self.tick
                self._step_vehicles(k, t, loop)
                self._replan(t, loop)
                self._trigger_and_render(t, loop)
                self._fuse_due(t, loop)
                self._run_network(t, loop)
                self.t = t
                if bar is not None and k % hz == 0:
                    wall = time.perf_counter() - wall0
                    bar.set_postfix(sim_s=f"{t:.0f}", fps=f"{loop.frames / max(wall, 1e-9):.1f}",
                                    refresh=False)
                    bar.update(hz)
            quiet_at, not_quiet = self._flush(loop)
        except KeyboardInterrupt as exc:
            why = exc.signame if isinstance(exc, Interrupted) else "KeyboardInterrupt"
            self._emit("on_abort", f"interrupted at t = {self.t:.2f} s ({why})", self.t)
            raise
        except BaseException as exc:
            self._emit("on_abort", f"error at t = {self.t:.2f} s: {type(exc).__name__}: {exc}",
                       self.t)
            raise
        finally:
            if bar is not None:
                bar.close()
            if loop.pool is not None:
                loop.pool.shutdown(wait=True, cancel_futures=True)
        result = self._result(loop, quiet_at, not_quiet, time.perf_counter() - wall0)
        try:
            self._emit("on_finish", result)
        except KeyboardInterrupt as exc:
            why = exc.signame if isinstance(exc, Interrupted) else "KeyboardInterrupt"
            self._emit("on_abort", f"interrupted while writing the results ({why})", self.t)
            raise
        except BaseException as exc:
            self._emit("on_abort", f"error while writing the results: {type(exc).__name__}: "
                       f"{exc}", self.t)
            raise
        return result

    def _step_vehicles(self, k: int, t: float, loop: _Loop) -> None:
        """Step 1: every vehicle due at tick ``k`` advances its pose source to ``t``."""
        c0 = time.perf_counter()
        for v in self.vehicles:
            if k % v.every == 0:
                self._emit("on_state", v.name, v.poses.step(t))
        loop.loop_s["dynamics"] += time.perf_counter() - c0

    def _replan(self, t: float, loop: _Loop) -> None:
        """Step 1b: the re-planning missions decide when due; intentions travel."""
        if not self.controllers:
            return
        c0 = time.perf_counter()
        self.bus.run(t)
        for c in self.controllers:
            c.update(t)
        loop.loop_s["planning"] = loop.loop_s.get("planning", 0.0) + time.perf_counter() - c0

    def _trigger_and_render(self, t: float, loop: _Loop) -> None:
        """Step 2: advance every trigger to ``t``; render and develop each delivered frame."""
        for v in self.vehicles:
            trig = v.chain.trigger
            before = trig.stats.n_dropped
            events = trig.advance(t)
            lost = trig.stats.n_dropped - before
            loop.dropped += lost
            if lost:
                cfg = trig.config
                for k_pulse in trig.stats.dropped_pulses[-lost:]:
                    self._emit("on_dropped", v.name, k_pulse, cfg.start_s + k_pulse * cfg.period_s)
            state = v.poses.state if events else None
            for ev in events:
                pose = camera_pose(state, v.mount, ev.t_mid_exposure)
                radiance = v.chain.render(pose, ev)
                args = (ev, pose, radiance, self.keep_images)
                job = (loop.pool.submit(v.chain.develop, *args) if loop.pool is not None
                       else _Done(v.chain.develop(*args)))
                loop.pending.append((ev.t_stamp + self.processing_latency_s, v, job))
                loop.frames += 1

    def _fuse_due(self, t: float, loop: _Loop) -> None:
        """Step 3: fuse, in trigger order, the frames whose processing latency has passed."""
        while loop.pending and loop.pending[0][0] <= t:
            _, v, job = loop.pending.popleft()
            self._fuse(v, job.result(), loop)

    def _run_network(self, t: float, loop: _Loop) -> None:
        """Step 4: deliver the DDF messages due by ``t`` (with ``batch_fusion``, the batched
        observations are fused first when the network polls in this tick)."""
        if self.batch_fusion and loop.next_poll <= t:
            self._fuse_batches(loop)
            while loop.next_poll <= t:  # the network's poll times, accumulated as it does
                loop.next_poll += self.network.tick_s
        c0 = time.perf_counter()
        self.network.run(t)
        loop.loop_s["network"] += time.perf_counter() - c0

    def _flush(self, loop: _Loop) -> tuple[float | None, str | None]:
        """After the last tick: fuse every pending frame, run the network until quiet.

        Returns ``(quiet_at_s, None)`` or ``(None, reason)`` for a network that does not settle.
        """
        while loop.pending:
            _, v, job = loop.pending.popleft()
            self._fuse(v, job.result(), loop)
        self._fuse_batches(loop)
        try:
            return self.network.run_until_quiet(self.t + FLUSH_S), None
        except FusionValueError as exc:  # a network that will not settle is reported
            return None, str(exc)

    def _fuse(self, v: VehicleRun, fr: CameraFrame, loop: _Loop) -> None:
        """Fuse a developed frame's fusable observations into the vehicle's node; tell the
        observers."""
        c2 = time.perf_counter()
        profiled = self.plan.profiled
        for oid, (d, z, r, _px) in fusable_batches(fr.observations, profiled).items():
            if self.batch_fusion:
                self._batches.setdefault(v.name, {}).setdefault(oid, []).append((d, z, r))
            else:
                v.node.observe(oid, d, z, r, method=self.plan.fusion.observation)
            loop.nobs[profiled[oid]] += len(z)
        c3 = time.perf_counter()
        loop.loop_s["fusion"] += c3 - c2
        self._emit("on_frame", fr)
        loop.loop_s["recording"] += time.perf_counter() - c3

    def _fuse_batches(self, loop: _Loop) -> None:
        """Fuse the batched observations, per vehicle and object, in order (``batch_fusion``)."""
        c0 = time.perf_counter()
        for v in self.vehicles:
            for oid, parts in sorted(self._batches.pop(v.name, {}).items()):
                v.node.observe(oid, np.concatenate([p[0] for p in parts]),
                               np.concatenate([p[1] for p in parts]),
                               np.concatenate([p[2] for p in parts]),
                               method=self.plan.fusion.observation)
        loop.loop_s["fusion"] += time.perf_counter() - c0

    def _result(self, loop: _Loop, quiet_at: float | None, not_quiet: str | None,
                wall_s: float) -> RunResult:
        profiles = {}
        for v in self.vehicles:
            profiles[v.name] = {name: v.node.fused_profile(oid)[0]
                                for oid, name in self.plan.profiled.items()
                                if oid in v.node.object_ids}
        stage = dict(loop.loop_s)
        stage.update(dict.fromkeys(STAGES, 0.0))
        for v in self.vehicles:
            for s, x in v.chain.stage_s.items():
                stage[s] += x
        st = self.network.stats
        for c in self.controllers:
            c.finish(self.t)
        decisions = tuple(sorted((d for c in self.controllers for d in c.log.decisions),
                                 key=lambda d: (d["t"], d["vehicle"])))
        entropy = {c.vp.name: tuple(c.log.entropy) for c in self.controllers}
        net = {"sent": st.sent, "delivered": st.delivered, "lost": st.lost,
               "bytes_sent": st.bytes_sent, "not_quiet": not_quiet,
               "authenticated": self.plan.network_key is not None,
               "auth_refused": st.auth_refused, "refused": st.refused}
        if self.bus is not None:
            net["intentions"] = {"sent": self.bus.sent, "delivered": self.bus.delivered,
                                 "lost": self.bus.lost}
        return RunResult(
            sim_s=self.t,
            wall_s=wall_s,
            frames=loop.frames,
            dropped=loop.dropped,
            observations=loop.nobs,
            profiles=profiles,
            fused=profiles[self.vehicles[0].name],
            quiet_at_s=quiet_at,
            stage_s=stage,
            network=net,
            decisions=decisions,
            entropy=entropy,
        )

    def close(self) -> None:
        """Release the GL scene."""
        if self.scene is not None:
            self.scene.release()
