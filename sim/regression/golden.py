"""Golden references: the profiles of a scenario's run, stored to check later runs against.

``DIR/NAME/STEM.npz`` holds, for scenario ``NAME``, each profile file of its run directory
(``cylinder_1_fused``, ``cylinder_1_uav1`` ...) as a profile file (:func:`fusion.io.save_profile`)
whose metadata carries ``golden``: the scenario's name, the hash of its resolved values
(:func:`sim.batch.keys.scenario_hash`), the package version that wrote it and when.

:func:`check` reruns the scenario and compares the new run object by object with
:func:`sim.regression.compare.compare_runs`; a golden made from different scenario values (the
hash differs) is refused, since the comparison would say nothing about the code. :func:`update`
reruns and rewrites the references.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from fusion import AngularProfile
from fusion.io import load_profile, save_profile
from fusion.profile import Estimate
from sim.batch.keys import package_version, scenario_hash
from sim.batch.resolve import load_base
from sim.regression.compare import RunComparison, Tolerance, compare_runs, profile_files
from sim.regression.errors import GoldenError

#: Suffix of stored golden profiles (compressed NumPy: small files to commit).
GOLDEN_SUFFIX = ".npz"
#: Metadata key of the golden information in each stored profile.
META_KEY = "golden"


@dataclass(frozen=True)
class GoldenInfo:
    """Where a golden profile comes from."""

    scenario: str
    scenario_hash: str
    package_version: str
    created: str

    def to_dict(self) -> dict[str, str]:
        """JSON-compatible values."""
        return dict(self.__dict__)


def golden_info(scenario: Any) -> GoldenInfo:
    """The :class:`GoldenInfo` of a scenario now."""
    return GoldenInfo(scenario=scenario.name, scenario_hash=scenario_hash(scenario),
                      package_version=package_version(),
                      created=datetime.now(UTC).isoformat(timespec="seconds"))


def store_profile(path: str | os.PathLike, profile: AngularProfile, estimate: Estimate | None,
                  info: GoldenInfo) -> Path:
    """Write one golden profile: a profile file whose metadata carries ``info``."""
    p = profile.copy()
    p.metadata = {**profile.metadata, META_KEY: info.to_dict()}
    return save_profile(path, p, estimate if estimate is not None else profile.estimate())


def read_info(path: str | os.PathLike) -> GoldenInfo:
    """The :class:`GoldenInfo` of a stored golden profile."""
    profile, _ = load_profile(path)
    meta = profile.metadata.get(META_KEY)
    try:
        return GoldenInfo(**meta)
    except TypeError:
        raise GoldenError(f"{path}: not a golden profile (metadata has no valid "
                          f"'{META_KEY}' entry: {meta!r})") from None


def _rerun(path: Path, scratch: Path) -> Path:
    from sim.batch.runone import run_scenario_file

    out = scratch / "run"
    summary = run_scenario_file(path, out)
    if not summary.get("complete"):
        raise GoldenError(f"{path}: the run did not complete: {summary.get('reason')}")
    return out


def update(scenario_path: str | os.PathLike, root: str | os.PathLike) -> list[Path]:
    """Rerun a scenario and (re)write its golden profiles in ``root/NAME/``.

    Returns
    -------
    list of Path
        The files written; references of profiles the run no longer has are removed.
    """
    path = Path(scenario_path)
    scenario = load_base(path)
    info = golden_info(scenario)
    target = Path(root) / scenario.name
    with tempfile.TemporaryDirectory(prefix="angprof-golden-") as scratch:
        run = _rerun(path, Path(scratch))
        staged = Path(scratch) / "golden"
        written = [store_profile(staged / f"{stem}{GOLDEN_SUFFIX}", *load_profile(f), info)
                   for stem, f in profile_files(run).items()]
        target.mkdir(parents=True, exist_ok=True)
        keep = {p.name for p in written}
        for old in target.glob(f"*{GOLDEN_SUFFIX}"):
            if old.name not in keep:
                old.unlink()
        out = []
        for p in written:
            shutil.copyfile(p, target / p.name)
            out.append(target / p.name)
    return out


def check(scenario_path: str | os.PathLike, root: str | os.PathLike,
          tolerance: Tolerance | None = None) -> RunComparison:
    """Rerun a scenario and compare its profiles with the golden ones in ``root/NAME/``.

    Raises
    ------
    GoldenError
        No golden references for the scenario, or they were made from other scenario values.
    """
    path = Path(scenario_path)
    scenario = load_base(path)
    target = Path(root) / scenario.name
    if not target.is_dir() or not any(target.glob(f"*{GOLDEN_SUFFIX}")):
        raise GoldenError(f"{path}: no golden profiles in {target}; write them with "
                          f"'angprof golden update {path} --dir {root}'")
    want = scenario_hash(scenario)
    for f in sorted(target.glob(f"*{GOLDEN_SUFFIX}")):
        info = read_info(f)
        if info.scenario_hash != want:
            raise GoldenError(
                f"{f}: made from other values of scenario {info.scenario!r} (hash "
                f"{info.scenario_hash[:12]}, the file now resolves to {want[:12]}); check the "
                f"change and run 'angprof golden update {path} --dir {root}'")
    with tempfile.TemporaryDirectory(prefix="angprof-golden-") as scratch:
        run = _rerun(path, Path(scratch))
        result = compare_runs(run, target, tolerance)
    return RunComparison(new=f"{scenario.name} (rerun)", ref=str(target),
                         profiles=result.profiles, only_new=result.only_new,
                         only_ref=result.only_ref)
