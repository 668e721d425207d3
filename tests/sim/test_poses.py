"""The pose interface: the runner's loop fed by a scripted pose source instead of dynamics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim.errors import SimError
from sim.plan import plan_run
from sim.poses import DynamicsPoses, PoseSource, ScriptedPoses, dynamics_poses
from sim.runner import NullObserver, Runner
from sim.scenario import load_scenario
from vehicles.frames import euler_to_quaternion_enu
from vehicles.state import VehicleState

QUICK = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"
G0 = 9.80665


def circling(center, radius: float, height: float, speed: float):
    """``t -> VehicleState`` of a clockwise, coordinated circle (bank for the turn)."""
    w = speed / radius  # bearing rate (rad/s), clockwise seen from above

    def pose_at(t: float) -> VehicleState:
        b = w * t  # bearing of the vehicle from the centre, from north clockwise
        p = (center[0] + radius * math.sin(b), center[1] + radius * math.cos(b), height)
        course = b + 0.5 * math.pi
        v = (speed * math.sin(course), speed * math.cos(course), 0.0)
        bank = math.atan(speed**2 / (G0 * radius)) if height > 0 else 0.0
        q = euler_to_quaternion_enu(bank, 0.0, course)
        # body rates of a steady banked turn (yaw rate w about the vertical)
        omega = (0.0, w * math.sin(bank), w * math.cos(bank))
        return VehicleState(t, 0.0, 0.0, height, np.array(p), np.array(v), np.array(q),
                            np.array([bank, 0.0, course]), np.array(omega), speed, bank, 1.0)

    return pose_at


class Collect(NullObserver):
    def __init__(self) -> None:
        self.states: dict[str, list[VehicleState]] = {}
        self.frames = []
        self.result = None

    def on_state(self, vehicle, state) -> None:
        self.states.setdefault(vehicle, []).append(state)

    def on_frame(self, frame) -> None:
        self.frames.append(frame)

    def on_finish(self, result) -> None:
        self.result = result


def test_a_scripted_pose_source_drives_the_same_loop():
    plan = plan_run(load_scenario(QUICK))
    scripts = {"uav1": circling((0.0, 0.0), 130.0, 131.0, 30.0),
               "ugv1": circling((0.0, 0.0), 15.0, 0.0, 3.0)}
    sources = {v.name: ScriptedPoses(scripts[v.name], v.control_hz) for v in plan.vehicles}
    assert all(isinstance(s, PoseSource) for s in sources.values())
    obs = Collect()
    runner = Runner(plan, [obs], poses=sources, pipeline=False)
    try:
        result = runner.run(duration=1.5)
    finally:
        runner.close()
    # the runner asked each source at its control rate, on the lock-step clock
    for v in plan.vehicles:
        times = [s.t for s in obs.states[v.name]]
        np.testing.assert_allclose(times, np.arange(1, len(times) + 1) / v.control_hz,
                                   atol=1e-12)
        assert len(times) == round(1.5 * v.control_hz)
    # every frame was rendered from the scripted pose at mid-exposure (the lever arm on the
    # body, extrapolated from the last step with the scripted velocity and body rates)
    assert obs.frames
    for fr in obs.frames:
        vp = plan.vehicle(fr.vehicle)
        truth = VehicleState(**{**scripts[fr.vehicle](fr.event.t_mid_exposure).__dict__})
        r, p = vp.mount.cam_to_enu(truth)
        np.testing.assert_allclose(fr.cam_to_enu[:3, 3], p, atol=0.02)
        np.testing.assert_allclose(fr.cam_to_enu[:3, :3], r, atol=2e-3)
    # and the poses reached the fusion: the cylinder is observed by both vehicles
    assert result is obs.result
    assert result.observations["cylinder_1"] > 0
    assert set(result.profiles) == {"uav1", "ugv1"}
    assert {fr.vehicle for fr in obs.frames
            if any(o.fusable for o in fr.observations.observations)} == {"uav1", "ugv1"}


def test_pose_sources_are_checked():
    plan = plan_run(load_scenario(QUICK))
    bad = {"uav1": ScriptedPoses(circling((0, 0), 130.0, 131.0, 30.0), 7)}
    with pytest.raises(SimError, match="uav1.*7 Hz.*control_hz = 40"):
        Runner(plan, poses=bad)
    with pytest.raises(SimError, match="unknown vehicles \\['nobody'\\]"):
        Runner(plan, poses={"nobody": bad["uav1"]})
    with pytest.raises(SimError, match="control_hz"):
        ScriptedPoses(circling((0, 0), 1.0, 0.0, 1.0), 0)


def test_dynamics_poses_step_to_the_requested_time():
    plan = plan_run(load_scenario(QUICK))
    ugv = plan.vehicle("ugv1")
    src = dynamics_poses(plan, ugv, np.random.default_rng(0))
    assert isinstance(src, DynamicsPoses) and src.control_hz == ugv.control_hz
    s = src.step(3 / ugv.control_hz)  # three control steps at once
    assert s.t == pytest.approx(3 / ugv.control_hz)
    with pytest.raises(SimError, match="not after the last step"):
        src.step(1 / ugv.control_hz)


def test_the_segmenter_rules_solidity_limit_reaches_the_observations():
    """``KindRule.min_solidity`` flags low-solidity blobs occluded (not a constant in
    ``associate``): a limit above 1 flags every cylinder blob of the run."""
    import dataclasses

    from sensors.segment import Segmenter, default_rules

    plan = plan_run(load_scenario(QUICK))
    scripts = {"uav1": circling((0.0, 0.0), 130.0, 131.0, 30.0),
               "ugv1": circling((0.0, 0.0), 15.0, 0.0, 3.0)}
    flags = {}
    for limit in (None, 1.01):
        sources = {v.name: ScriptedPoses(scripts[v.name], v.control_hz) for v in plan.vehicles}
        obs = Collect()
        runner = Runner(plan, [obs], poses=sources, pipeline=False)
        if limit is not None:
            rules = tuple(dataclasses.replace(r, min_solidity=limit) if r.kind == "cylinder"
                          else r for r in default_rules())
            for v in runner.vehicles:
                v.chain.segmenter = Segmenter(v.chain.camera, rules)
        try:
            runner.run(duration=1.0)
        finally:
            runner.close()
        flags[limit] = [o.occluded for fr in obs.frames for o in fr.observations.observations
                        if o.kind == "cylinder"]
    assert flags[None] and not all(flags[None])
    assert flags[1.01] and all(flags[1.01])
