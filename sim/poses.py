"""Where poses come from: the one interface between the runner and a vehicle's motion.

The runner asks each vehicle's :class:`PoseSource` to advance to the lock-step clock's time
``t`` every ``1 / control_hz`` seconds and reads its :attr:`~PoseSource.state` (a frozen
:class:`vehicles.state.VehicleState`); it renders each frame at the camera pose of mid-exposure,
extrapolated from that state with its velocity and body rates. Everything after the pose
(trigger, rendering, segmentation, fusion, recording) is the same code whatever the source.

Sources
-------
:class:`DynamicsPoses`
    A simulated vehicle (:class:`vehicles.uav.UAV` with JSBSim, :class:`vehicles.ugv.UGV`),
    built from a :class:`sim.plan.VehiclePlan` by :func:`dynamics_poses`.
:class:`ScriptedPoses`
    Any function ``t -> VehicleState`` (tests; a replay reads its poses from a log the same way).

Contract
--------
- ``control_hz`` (int): how often ``step`` is called; the runner's clock is the least common
  multiple of every source's rate.
- ``step(t)`` advances to time ``t`` (s, strictly increasing, a multiple of ``1 / control_hz``)
  and returns the state at ``t``.
- ``state`` is the state after the last ``step`` (the initial state before any).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from sim.errors import SimError
from sim.plan import RunPlan, VehiclePlan
from vehicles.guidance import PathGuidance
from vehicles.state import VehicleState
from vehicles.uav import UAV, Turbulence
from vehicles.ugv import UGV


@runtime_checkable
class PoseSource(Protocol):
    """What the runner needs of a vehicle: a rate, ``step(t)`` and the current ``state``."""

    @property
    def control_hz(self) -> int:
        """Rate (Hz) at which the runner calls :meth:`step`."""
        ...

    @property
    def state(self) -> VehicleState:
        """The state after the last :meth:`step`."""
        ...

    def step(self, t: float) -> VehicleState:
        """Advance to time ``t`` (s) and return the state there."""
        ...


class DynamicsPoses:
    """Poses of a simulated vehicle: each ``step(t)`` runs its control loop up to ``t``.

    Parameters
    ----------
    vehicle : UAV or UGV
        The simulated vehicle (``control_dt``, ``step(dt)``, ``state``).
    control_hz : int
        Its control rate (``1 / control_dt``).
    """

    def __init__(self, vehicle: UAV | UGV, control_hz: int) -> None:
        self.vehicle = vehicle
        self._hz = int(control_hz)
        self._steps = 0
        self._state: VehicleState | None = None
        self._state_t = 0.0

    @property
    def control_hz(self) -> int:
        return self._hz

    @property
    def state(self) -> VehicleState:
        """The vehicle's current state, built once per vehicle time (a VehicleState is
        immutable, and the runner asks for it at every step and every frame)."""
        t = self.vehicle.t
        if self._state is None or self._state_t != t:
            self._state, self._state_t = self.vehicle.state, t
        return self._state

    def step(self, t: float) -> VehicleState:
        target = round(t * self._hz)
        if not target > self._steps:
            raise SimError(f"DynamicsPoses.step: t = {t!r} s is not after the last step "
                           f"({self._steps / self._hz!r} s)")
        dt = self.vehicle.control_dt
        while self._steps < target:
            self.vehicle.step(dt)
            self._steps += 1
        return self.state


class ScriptedPoses:
    """Poses from a function of time (tests; replay of logged poses).

    Parameters
    ----------
    pose_at : callable
        ``pose_at(t) -> VehicleState``, the state at time ``t`` (s).
    control_hz : int
        Rate of the runner's ``step`` calls.
    """

    def __init__(self, pose_at: Callable[[float], VehicleState], control_hz: int) -> None:
        if not (isinstance(control_hz, int) and control_hz > 0):
            raise SimError(f"ScriptedPoses: control_hz = {control_hz!r}, expected an int > 0")
        self._pose_at = pose_at
        self._hz = control_hz
        self._state = pose_at(0.0)

    @property
    def control_hz(self) -> int:
        return self._hz

    @property
    def state(self) -> VehicleState:
        return self._state

    def step(self, t: float) -> VehicleState:
        self._state = self._pose_at(float(t))
        return self._state


def turbulence(kind: str, rng: np.random.Generator) -> Turbulence | None:
    """JSBSim turbulence of a scenario severity (``none`` gives None), seeded from ``rng``."""
    if kind == "none":
        return None
    if kind == "light":
        return Turbulence.light(rng)
    wind20, sev = {"moderate": (15.4, 3), "severe": (23.0, 5)}[kind]
    return Turbulence("milspec", wind20, sev, int(rng.integers(1, 2**31 - 1)))


def dynamics_poses(plan: RunPlan, vehicle: VehiclePlan,
                   rng: np.random.Generator) -> DynamicsPoses:
    """The simulated vehicle of a vehicle plan, flying / driving its resolved mission.

    ``rng`` seeds the turbulence of a UAV (one draw; nothing for a UGV or calm air).
    """
    m = vehicle.mission
    if vehicle.kind == "uav":
        sim: UAV | UGV = UAV(
            plan.enu_frame,
            start=vehicle.start_enu,
            heading=vehicle.heading,
            guidance=PathGuidance(m.path(), m.altitude, m.speed),
            aircraft=vehicle.aircraft,
            airspeed=vehicle.start_speed,
            physics_hz=vehicle.physics_hz,
            control_hz=vehicle.control_hz,
            wind_enu=plan.wind_enu,
            turbulence=turbulence(plan.turbulence, rng),
        )
    else:
        sim = UGV(
            plan.enu_frame,
            m.path(),
            start=vehicle.start_enu[:2],
            heading=vehicle.heading,
            speed=m.speed,
            max_speed=vehicle.max_speed,
            physics_hz=vehicle.physics_hz,
            control_hz=vehicle.control_hz,
            start_speed=vehicle.start_speed,
        )
    if not math.isclose(sim.control_dt * vehicle.control_hz, 1.0, rel_tol=1e-9):
        raise SimError(f"vehicle {vehicle.name!r}: control step {sim.control_dt!r} s is not "
                       f"1 / control_hz = 1 / {vehicle.control_hz}")
    return DynamicsPoses(sim, vehicle.control_hz)
