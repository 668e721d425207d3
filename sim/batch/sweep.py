"""Sweep files: a base scenario and the values to vary, expanded into independent runs.

A sweep is a TOML file (documented in the README, section "Batch sweeps")::

    base = "../paper_field.toml"        # relative to the sweep file
    seed = 11                           # sweep seed: every run's seed is derived from it
    replicates = 3                      # runs (seeds) per combination of values
    [set]                               # the same values for every run
    duration = 60.0
    [grid]                              # every combination (cartesian product), file order
    "vehicles.uav1.mission.radius" = [110.0, 130.0, 150.0]
    [[zip]]                             # values that vary together (equal lengths)
    "vehicles.uav1.mission.altitude" = [112.0, 131.0]
    "vehicles.uav1.start.position" = [[-400.0, 5.0, 112.0], [-400.0, 5.0, 131.0]]

Key paths are resolved against the base scenario (:mod:`sim.batch.resolve`). Every combination is
applied to the base and validated by the scenario schema and the orbit planner when the sweep is
expanded, before anything runs. A run's seed is derived from the sweep seed and the combination's
values (not its position), so a combination gives the same run whatever the worker or the order,
and adding values to a grid leaves the other runs (and their resume keys) unchanged. Listing
``seed`` itself in ``grid`` or ``zip`` gives explicit seeds instead (``replicates`` must be 1).
"""

from __future__ import annotations

import hashlib
import itertools
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from sim.batch.errors import SweepError
from sim.batch.keys import canonical_json, package_version, run_key
from sim.batch.resolve import apply_overrides, check_flyable, did_you_mean, load_base, split_path
from sim.errors import ScenarioError


class Sweep(BaseModel):
    """The validated contents of a sweep file."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    name: str = Field(default="sweep", min_length=1)
    """Name of the sweep (default: the file's stem)."""
    description: str = ""
    """Free text."""
    base: str = Field(min_length=1)
    """The base scenario file, relative to the sweep file."""
    seed: int = Field(default=0, ge=0)
    """Sweep seed: the seeds of the runs are derived from it."""
    replicates: int = Field(default=1, ge=1, le=10_000)
    """Runs per combination, each with its own derived seed."""
    set: dict[str, Any] = Field(default_factory=dict)
    """Key path -> value applied to every run."""
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    """Key path -> values; every combination of the grid's values is run."""
    zip: list[dict[str, list[Any]]] = Field(default_factory=list)
    """Groups of key paths whose value lists vary together (one axis per group)."""
    save_frames: bool = False
    """Save the frame images the scenario asks for (off by default in a batch)."""

    @model_validator(mode="after")
    def _check(self) -> Sweep:
        seen: dict[str, str] = {}
        tables = [("set", self.set), ("grid", self.grid)]
        tables += [(f"zip[{i}]", g) for i, g in enumerate(self.zip)]
        for where, table in tables:
            for path in table:
                if path in seen:
                    raise ValueError(f"{where}: key path {path!r} is also in {seen[path]}")
                seen[path] = where
        for path, values in self.grid.items():
            if not values:
                raise ValueError(f"grid.{path!r}: expected at least one value, got []")
        for i, group in enumerate(self.zip):
            if not group:
                raise ValueError(f"zip[{i}]: expected at least one key path")
            lengths = {p: len(v) for p, v in group.items()}
            if len(set(lengths.values())) != 1 or 0 in lengths.values():
                raise ValueError(f"zip[{i}]: expected value lists of one length (> 0), got "
                                 f"{lengths}")
        if "seed" in seen and seen["seed"] != "set" and self.replicates != 1:
            raise ValueError(f"replicates = {self.replicates}: seeds are listed in "
                             f"{seen['seed']}, so replicates must be 1")
        return self

    @property
    def swept(self) -> tuple[str, ...]:
        """Key paths that vary (grid, then zip groups), in file order."""
        return (*self.grid, *(p for g in self.zip for p in g))


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its values, its seed, its validated scenario and its resume key.

    Attributes
    ----------
    index : int
        Position in the expansion (for display only; the key identifies the run).
    params : dict
        Swept key path -> value of this run.
    replicate : int
        Replicate number within its combination.
    seed : int
        The scenario seed of the run.
    scenario : Scenario
        The base with ``set``, ``params`` and ``seed`` applied, validated.
    key : str
        :func:`sim.batch.keys.run_key` of the scenario.
    """

    index: int
    params: dict[str, Any]
    replicate: int
    seed: int
    scenario: Any
    key: str


def derive_seed(sweep_seed: int, params: dict[str, Any], replicate: int) -> int:
    """The seed of a run: from the sweep seed, the combination's values and the replicate.

    Independent of the order of expansion and of the worker (a hash of the values feeds a
    :class:`numpy.random.SeedSequence`). Returns an integer in ``[0, 2**31)``.
    """
    digest = hashlib.sha256(canonical_json({"params": params, "replicate": replicate}).encode())
    words = [int.from_bytes(digest.digest()[i:i + 4], "little") for i in range(0, 16, 4)]
    state = np.random.SeedSequence([sweep_seed, *words]).generate_state(1, dtype=np.uint32)
    return int(state[0]) & 0x7FFFFFFF


def _problems(exc: ValidationError, fields: list[str]) -> str:
    lines = []
    for err in exc.errors(include_url=False):
        loc = ".".join(str(p) for p in err["loc"]) or "(file)"
        if err["type"] == "extra_forbidden":
            hint = did_you_mean(str(err["loc"][-1]), fields)
            lines.append(f"{loc}: unknown key{hint}; expected one of {fields}")
        elif err["type"] == "missing":
            lines.append(f"{loc}: missing required key")
        else:
            msg = str(err["msg"]).removeprefix("Value error, ")
            lines.append(f"{loc}: {msg} (got {err['input']!r})" if err["loc"] else msg)
    return "; ".join(lines)


@dataclass(frozen=True)
class SweepPlan:
    """A loaded sweep and its expanded runs."""

    path: Path
    sweep: Sweep
    base_path: Path
    runs: tuple[RunSpec, ...]
    version: str

    @property
    def name(self) -> str:
        """The sweep's name."""
        return self.sweep.name


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file (not yet expanded).

    Raises
    ------
    SweepError
        The file is missing, not TOML, or invalid; the message names the file and the key.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep file ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(f"{path}: not a valid TOML file: {exc}") from None
    data.setdefault("name", path.stem)
    try:
        return Sweep.model_validate(data)
    except ValidationError as exc:
        raise SweepError(f"{path}: {_problems(exc, list(Sweep.model_fields))}") from None


def _combinations(sweep: Sweep) -> list[dict[str, Any]]:
    axes: list[list[dict[str, Any]]] = [[{p: v} for v in values]
                                        for p, values in sweep.grid.items()]
    for group in sweep.zip:
        n = len(next(iter(group.values())))
        axes.append([{p: vs[i] for p, vs in group.items()} for i in range(n)])
    return [{k: v for part in combo for k, v in part.items()} for combo in itertools.product(*axes)]


def expand(path: str | Path, version: str | None = None) -> SweepPlan:
    """Load a sweep file and expand it into validated runs (nothing runs).

    Parameters
    ----------
    path : path-like
        The sweep file.
    version : str, optional
        Package version for the resume keys (default: the installed one).

    Raises
    ------
    SweepError
        The sweep file is invalid, the base scenario is, a key path does not exist (with a
        "did you mean"), a combination's values are refused by the scenario schema, or an orbit
        is not flyable. The message names the sweep file and the combination.
    """
    path = Path(path)
    sweep = load_sweep(path)
    base_path = (path.parent / sweep.base).resolve()
    if not base_path.is_file():
        raise SweepError(f"{path}: base: no scenario file {sweep.base!r} (looked for "
                         f"{base_path})")
    try:
        base = load_base(base_path)
    except ScenarioError as exc:
        raise SweepError(f"{path}: base scenario: {exc}") from None
    resolved = base.to_dict()
    for p in (*sweep.set, *sweep.swept):
        try:
            split_path(resolved, p)
        except SweepError as exc:
            raise SweepError(f"{path}: {exc}") from None
    fixed = apply_overrides(base, sweep.set, source=f"{path}: set")
    version = package_version() if version is None else version
    explicit_seed = "seed" in sweep.swept
    runs: list[RunSpec] = []
    for combo in _combinations(sweep):
        for r in range(sweep.replicates):
            seed = combo["seed"] if explicit_seed else derive_seed(sweep.seed, combo, r)
            where = f"{path}: run {len(runs)} ({canonical_json(combo)}, seed {seed})"
            scenario = apply_overrides(fixed, {**combo, "seed": seed}, source=where)
            check_flyable(scenario, source=where)
            runs.append(RunSpec(index=len(runs), params=combo, replicate=r, seed=seed,
                                scenario=scenario, key=run_key(scenario, version)))
    keys = [r.key for r in runs]
    if len(set(keys)) != len(keys):
        dup = next(r for r in runs if keys.count(r.key) > 1)
        raise SweepError(f"{path}: runs resolve to the same scenario (e.g. {dup.params}, seed "
                         f"{dup.seed}); a swept value has no effect or is repeated")
    return SweepPlan(path=path, sweep=sweep, base_path=base_path, runs=tuple(runs),
                     version=version)
