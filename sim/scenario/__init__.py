"""Scenario files: the validated description of one simulation run.

A scenario is a TOML file (format documented in the README, JSON Schema from ``angprof schema``)
loaded by :func:`load_scenario` into a frozen :class:`Scenario`. The models store what the file
says (degrees where a key ends in ``_deg``); properties give SI values in radians.

Modules
-------
base
    The model base (frozen, strict, finite, ``extra="forbid"``) and scalar types.
world, vehicles, settings
    The models of the field, the vehicles (missions, mounts, cameras) and the environment,
    fusion, network and outputs.
model
    :class:`Scenario` with its lookups.
checks
    Cross-field checks, run after validation, returning a list of problems.
problems
    :class:`Problem`, :class:`ScenarioValidationError` and the translation of pydantic's errors.
loading
    :func:`load_scenario`, :func:`validate_scenario`, :func:`scenario_json_schema`.

Orbit feasibility needs the orbit planner: :func:`sim.plan.check_scenario` resolves the whole
run (every mission by :func:`sim.mission.resolve_mission`, the same resolution the runner
flies) and reports what cannot be resolved, each at its key path.
"""

from sim.scenario.loading import (
    load_scenario,
    scenario_json_schema,
    validate_scenario,
)
from sim.scenario.model import DEFAULT_SCENARIO, FORMAT_VERSION, Origin, Scenario
from sim.scenario.problems import Problem, ScenarioValidationError

__all__ = [
    "DEFAULT_SCENARIO",
    "FORMAT_VERSION",
    "Origin",
    "Problem",
    "Scenario",
    "ScenarioValidationError",
    "load_scenario",
    "scenario_json_schema",
    "validate_scenario",
]
