"""Scenario key paths (``vehicles.uav1.mission.radius``), overrides, and scenarios as TOML text.

A key path names one value of a scenario's resolved tree (:meth:`Scenario.to_dict`, every
default filled in): table keys separated by dots; an element of an array of tables
(``vehicles``, ``world.objects``, ``network.links``) by its ``id`` or its index
(``vehicles.uav1.mission.radius``, ``vehicles.0.mission.radius``). So a path is checked against
the scenario's schema as it resolves the base scenario: a key that does not exist at its level is
refused with a "did you mean".

This is the only module of :mod:`sim.batch` that touches the scenario layer (loading,
validation, orbit checks); the run itself goes through :mod:`sim.batch.runone`.
"""

from __future__ import annotations

import copy
import difflib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomli_w

from sim.batch.errors import SweepError
from sim.errors import ScenarioError

#: Keys of the resolved tree that hold a file path relative to the scenario file.
PATH_KEYS = ("calibration",)


def load_base(path: str | Path):
    """Load and validate a base scenario (:func:`sim.scenario.load_scenario`)."""
    from sim.scenario import load_scenario

    return load_scenario(path)


def did_you_mean(word: str, choices: list[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``choices``, or ``""`` when none is close."""
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def split_path(data: Mapping[str, Any], path: str) -> tuple[str | int, ...]:
    """Resolve a key path against a resolved scenario tree.

    Parameters
    ----------
    data : mapping
        ``Scenario.to_dict()``.
    path : str
        Dotted key path; array elements by ``id`` or index.

    Returns
    -------
    tuple of str or int
        The keys and list indices leading to the value.

    Raises
    ------
    SweepError
        A key that does not exist at its level (with a "did you mean"), or an element id or index
        that no element has.
    """
    if not isinstance(path, str) or not path or any(not p for p in path.split(".")):
        raise SweepError(f"key path {path!r}: expected dotted keys such as "
                         "'vehicles.uav1.mission.radius'")
    node: Any = data
    out: list[str | int] = []
    for part in path.split("."):
        where = ".".join(map(str, out)) or "the scenario"
        if isinstance(node, Mapping):
            if part not in node:
                raise SweepError(f"key path {path!r}: {where} has no key '{part}'"
                                 f"{did_you_mean(part, list(node))}; keys there: {sorted(node)}")
            out.append(part)
            node = node[part]
        elif isinstance(node, list):
            ids = [e.get("id") for e in node if isinstance(e, Mapping)]
            if part in ids:
                i = ids.index(part)
            elif part.isdigit() and int(part) < len(node):
                i = int(part)
            else:
                have = [i for i in ids if i] or list(range(len(node)))
                raise SweepError(f"key path {path!r}: {where} has no element '{part}'"
                                 f"{did_you_mean(part, [str(i) for i in have])}; ids there: {have}")
            out.append(i)
            node = node[i]
        else:
            raise SweepError(f"key path {path!r}: {where} is a value ({node!r}), not a table; "
                             f"'{part}' cannot be below it")
    return tuple(out)


def apply_overrides(scenario, overrides: Mapping[str, Any], *, source: str = "<sweep>"):
    """A copy of ``scenario`` with values set at key paths, validated by the scenario schema.

    Parameters
    ----------
    scenario : Scenario
    overrides : mapping of str to value
        Key path -> value (as a TOML file would write it).
    source : str
        Names the override set in error messages (sweep file and combination).

    Raises
    ------
    SweepError
        A bad key path, or a value the scenario schema refuses (its message says which).
    """
    data = scenario.to_dict()
    touched: set[str] = set()
    for path, value in overrides.items():
        keys = split_path(data, path)
        node = data
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = copy.deepcopy(value)
        touched.add(str(keys[0]))
    if not touched:
        return scenario
    try:
        return scenario.replaced(**{k: data[k] for k in touched})
    except ScenarioError as exc:
        raise SweepError(f"{source}: the scenario refuses the values: {exc}") from None


def check_flyable(scenario, *, source: str) -> None:
    """Refuse a scenario the run could not be resolved from (:func:`sim.plan.check_scenario`:
    missions the orbit planner cannot fly, a lock-step clock too fast ...), before anything runs.
    """
    from sim.plan import check_scenario

    try:
        check_scenario(scenario)
    except ScenarioError as exc:
        raise SweepError(f"{source}: {exc}") from None


def _strip_none(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {k: _strip_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, list | tuple):
        return [_strip_none(x) for x in v]
    return v


def _absolute_paths(v: Any, scenario) -> Any:
    if isinstance(v, Mapping):
        return {k: (str(scenario.resolve_path(x).resolve())
                    if k in PATH_KEYS and isinstance(x, str) else _absolute_paths(x, scenario))
                for k, x in v.items()}
    if isinstance(v, list):
        return [_absolute_paths(x, scenario) for x in v]
    return v


def scenario_toml(scenario) -> str:
    """The resolved scenario as TOML text that loads back to an equal scenario.

    Relative file paths (``PATH_KEYS``) are made absolute against the scenario's own folder, so
    the text can be run from anywhere on this machine.
    """
    data = _absolute_paths(_strip_none(scenario.to_dict()), scenario)
    return ("# resolved by angprof batch: every value, defaults included\n"
            + tomli_w.dumps(data))
