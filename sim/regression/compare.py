"""Compare estimated angular profiles: two profile files, or two run directories object by object.

For a pair of profiles on the same mesh and state dimension, per node ``i`` and component ``c``:

* ``z[i, c] = |m_new - m_ref| / sqrt(var_new + var_ref)``: the mean difference in units of the
  combined sigma;
* ``info_ratio[i, c] = var_ref / var_new``: the marginal information of the new profile relative
  to the reference (> 1: the new one is more certain);
* ``logdet_diff = log|Y_new| - log|Y_ref|``: the difference in log det of the information
  matrices; ``exp(logdet_diff / (N n)) - 1`` is the relative change of the geometric mean
  information per state.

A comparison passes when ``max z <= sigma``, ``max |info_ratio - 1| <= rtol`` and
``|exp(logdet_diff / (N n)) - 1| <= rtol`` (:class:`Tolerance`). The defaults suit regression
checks of deterministic runs (the same seed must reproduce the same profile up to rounding);
comparing runs of different seeds needs ``sigma`` of a few units.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fusion import AngularProfile
from fusion.errors import FusionError
from fusion.io import load_profile
from fusion.profile import Estimate
from sim.regression.errors import CompareError
from sim.regression.tolerance import Tolerance

#: File suffixes of profile files.
PROFILE_SUFFIXES = (".h5", ".hdf5", ".npz")


@dataclass(frozen=True)
class NodeDiff:
    """One node and component of a comparison (a row of the worst-nodes report)."""

    node: int
    component: int
    azimuth_deg: float
    elevation_deg: float
    new: float
    ref: float
    sigma_new: float
    sigma_ref: float
    z: float
    info_ratio: float

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-compatible values."""
        return dict(self.__dict__)


@dataclass(frozen=True)
class ProfileComparison:
    """The comparison of a new profile with a reference on the same mesh.

    Attributes
    ----------
    new, ref : str
        Names (file paths) of the two profiles.
    azimuth, elevation : (N,) float
        Node directions (radians).
    mean_new, mean_ref, var_new, var_ref : (N, n) float
        The two estimates.
    logdet_new, logdet_ref : float
        ``log |Y|`` of each.
    tolerance : Tolerance
    """

    new: str
    ref: str
    azimuth: NDArray[np.float64]
    elevation: NDArray[np.float64]
    mean_new: NDArray[np.float64]
    mean_ref: NDArray[np.float64]
    var_new: NDArray[np.float64]
    var_ref: NDArray[np.float64]
    logdet_new: float
    logdet_ref: float
    tolerance: Tolerance = field(default_factory=Tolerance)

    @property
    def z(self) -> NDArray[np.float64]:
        """(N, n) mean difference in units of the combined sigma."""
        return np.abs(self.mean_new - self.mean_ref) / np.sqrt(self.var_new + self.var_ref)

    @property
    def info_ratio(self) -> NDArray[np.float64]:
        """(N, n) marginal information of the new profile over the reference's."""
        return self.var_ref / self.var_new

    @property
    def logdet_diff(self) -> float:
        """``log|Y_new| - log|Y_ref|``."""
        return self.logdet_new - self.logdet_ref

    @property
    def info_change(self) -> float:
        """Relative change of the geometric-mean information per state, from the log dets."""
        return math.expm1(self.logdet_diff / self.mean_new.size)

    @property
    def max_z(self) -> float:
        """Largest mean difference in combined sigmas."""
        return float(self.z.max())

    @property
    def max_info_dev(self) -> float:
        """Largest ``|info_ratio - 1|`` over nodes and components."""
        return float(np.abs(self.info_ratio - 1.0).max())

    @property
    def failures(self) -> list[str]:
        """Each tolerance exceeded, in words (empty when the comparison passes)."""
        tol = self.tolerance
        out = []
        if self.max_z > tol.sigma:
            out.append(f"mean differs by {self.max_z:.3g} sigma > {tol.sigma:g}")
        if self.max_info_dev > tol.rtol:
            out.append(f"marginal information ratio off 1 by {self.max_info_dev:.3g} "
                       f"> {tol.rtol:g}")
        if abs(self.info_change) > tol.rtol:
            out.append(f"log det differs by {self.logdet_diff:.4g} (geometric-mean information "
                       f"{100 * self.info_change:+.3g} %, beyond {tol.rtol:g})")
        return out

    @property
    def passed(self) -> bool:
        """Whether every tolerance holds."""
        return not self.failures

    def worst(self, k: int = 10) -> list[NodeDiff]:
        """The ``k`` node components with the largest ``z`` (then largest information change)."""
        z = self.z.ravel()
        dev = np.abs(np.log(self.info_ratio.ravel()))
        order = np.lexsort((-dev, -z))[:k]
        n = self.mean_new.shape[1]
        out = []
        for flat in order:
            i, c = divmod(int(flat), n)
            out.append(NodeDiff(
                node=i, component=c,
                azimuth_deg=math.degrees(float(self.azimuth[i])),
                elevation_deg=math.degrees(float(self.elevation[i])),
                new=float(self.mean_new[i, c]), ref=float(self.mean_ref[i, c]),
                sigma_new=math.sqrt(float(self.var_new[i, c])),
                sigma_ref=math.sqrt(float(self.var_ref[i, c])),
                z=float(z[flat]), info_ratio=float(self.info_ratio[i, c])))
        return out

    def to_dict(self, k: int = 10) -> dict[str, Any]:
        """Summary figures, the failures and the ``k`` worst nodes, JSON-compatible."""
        return {
            "new": self.new, "ref": self.ref, "passed": self.passed, "failures": self.failures,
            "nodes": int(self.mean_new.shape[0]), "n": int(self.mean_new.shape[1]),
            "max_z": self.max_z, "mean_z": float(self.z.mean()),
            "max_info_dev": self.max_info_dev,
            "info_ratio_min": float(self.info_ratio.min()),
            "info_ratio_max": float(self.info_ratio.max()),
            "logdet_new": self.logdet_new, "logdet_ref": self.logdet_ref,
            "logdet_diff": self.logdet_diff, "info_change": self.info_change,
            "tolerance": {"sigma": self.tolerance.sigma, "rtol": self.tolerance.rtol},
            "worst": [d.to_dict() for d in self.worst(k)],
        }

    def report(self, k: int = 10) -> str:
        """A readable report: verdict, summary figures and the ``k`` worst nodes."""
        verdict = "ok" if self.passed else "DIFFERENT: " + "; ".join(self.failures)
        lines = [
            f"{self.new} vs {self.ref}: {verdict}",
            f"  {self.mean_new.shape[0]} nodes x {self.mean_new.shape[1]}: max |dmean| "
            f"{self.max_z:.3g} sigma (mean {float(self.z.mean()):.3g}); information ratio "
            f"{float(self.info_ratio.min()):.4g}..{float(self.info_ratio.max()):.4g}; "
            f"log det {self.logdet_new:.6g} vs {self.logdet_ref:.6g} "
            f"(diff {self.logdet_diff:+.4g})",
            f"  {'node':>5} {'c':>2} {'az deg':>7} {'el deg':>7} {'new':>11} {'σ new':>9} "
            f"{'ref':>11} {'σ ref':>9} {'|d|/σ':>7} {'info':>7}",
        ]
        for d in self.worst(k):
            lines.append(
                f"  {d.node:>5} {d.component:>2} {d.azimuth_deg:>7.1f} {d.elevation_deg:>7.1f} "
                f"{d.new:>11.5g} {d.sigma_new:>9.3g} {d.ref:>11.5g} {d.sigma_ref:>9.3g} "
                f"{d.z:>7.3g} {d.info_ratio:>7.4g}")
        return "\n".join(lines)


def _estimate(profile: AngularProfile, estimate: Estimate | None, name: str) -> Estimate:
    if estimate is not None and math.isfinite(estimate.logdet):
        return estimate
    try:
        return profile.estimate()
    except FusionError as exc:  # a singular information matrix: nothing to compare
        raise CompareError(f"{name}: cannot recover the profile's estimate: {exc}") from exc


def _load(source: Any, name: str) -> tuple[AngularProfile, Estimate]:
    if isinstance(source, tuple):
        profile, estimate = source
    else:
        profile, estimate = load_profile(source)
    return profile, _estimate(profile, estimate, name)


def compare_profiles(
    new: str | os.PathLike | tuple[AngularProfile, Estimate | None],
    ref: str | os.PathLike | tuple[AngularProfile, Estimate | None],
    tolerance: Tolerance | None = None,
    *,
    names: tuple[str, str] | None = None,
) -> ProfileComparison:
    """Compare a new profile with a reference.

    Parameters
    ----------
    new, ref : path-like or (AngularProfile, Estimate or None)
        Profile files (``fusion.io.load_profile``) or profiles in memory; a missing estimate is
        recovered from the information matrix.
    tolerance : Tolerance, optional
    names : (str, str), optional
        Names for the report (default: the paths).

    Raises
    ------
    CompareError
        The two are on different meshes or state dimensions, or an estimate cannot be recovered.
    """
    name_new, name_ref = names or (
        str(new) if not isinstance(new, tuple) else "new",
        str(ref) if not isinstance(ref, tuple) else "ref",
    )
    p_new, e_new = _load(new, name_new)
    p_ref, e_ref = _load(ref, name_ref)
    if p_new.mesh.N != p_ref.mesh.N or p_new.mesh.fingerprint != p_ref.mesh.fingerprint:
        raise CompareError(
            f"{name_new} and {name_ref} are on different meshes: {p_new.mesh.kind} with "
            f"{p_new.mesh.N} nodes ({p_new.mesh.fingerprint[:12]}) vs {p_ref.mesh.kind} with "
            f"{p_ref.mesh.N} nodes ({p_ref.mesh.fingerprint[:12]})")
    if p_new.n != p_ref.n:
        raise CompareError(f"{name_new} and {name_ref} have different state dimensions: "
                           f"n = {p_new.n} vs n = {p_ref.n}")
    return ProfileComparison(
        new=name_new, ref=name_ref,
        azimuth=np.asarray(p_new.mesh.azimuth), elevation=np.asarray(p_new.mesh.elevation),
        mean_new=np.asarray(e_new.mean, float), mean_ref=np.asarray(e_ref.mean, float),
        var_new=np.asarray(e_new.var, float), var_ref=np.asarray(e_ref.var, float),
        logdet_new=float(e_new.logdet), logdet_ref=float(e_ref.logdet),
        tolerance=tolerance or Tolerance())


@dataclass(frozen=True)
class RunComparison:
    """Two run directories compared object by object (every profile file in ``profiles/``).

    Attributes
    ----------
    profiles : dict of str to ProfileComparison
        By file stem (``cylinder_1_fused``, ``cylinder_1_uav1`` ...).
    only_new, only_ref : tuple of str
        Profile stems present in one directory only (a failure).
    """

    new: str
    ref: str
    profiles: dict[str, ProfileComparison]
    only_new: tuple[str, ...] = ()
    only_ref: tuple[str, ...] = ()

    @property
    def failures(self) -> list[str]:
        """Each failing profile and each missing one, in words."""
        out = [f"{stem}: {'; '.join(c.failures)}" for stem, c in self.profiles.items()
               if not c.passed]
        out += [f"{stem}: only in {self.new}" for stem in self.only_new]
        out += [f"{stem}: only in {self.ref}" for stem in self.only_ref]
        return out

    @property
    def passed(self) -> bool:
        """Every profile within tolerance and the same profiles on both sides."""
        return not self.failures

    def to_dict(self, k: int = 10) -> dict[str, Any]:
        """JSON-compatible summary."""
        return {"new": self.new, "ref": self.ref, "passed": self.passed,
                "failures": self.failures, "only_new": list(self.only_new),
                "only_ref": list(self.only_ref),
                "profiles": {s: c.to_dict(k) for s, c in self.profiles.items()}}

    def report(self, k: int = 10) -> str:
        """Each profile's report, then the missing ones."""
        parts = [c.report(k) for c in self.profiles.values()]
        parts += [f"{stem}: only in {self.new}" for stem in self.only_new]
        parts += [f"{stem}: only in {self.ref}" for stem in self.only_ref]
        verdict = "ok" if self.passed else f"DIFFERENT ({len(self.failures)} problem(s))"
        return "\n".join([*parts, f"{self.new} vs {self.ref}: {verdict}"])


def profile_files(directory: str | os.PathLike) -> dict[str, Path]:
    """Profile files of a directory (a run directory's ``profiles/`` or a golden folder) by stem.

    Raises
    ------
    CompareError
        The directory does not exist or holds no profile file.
    """
    root = Path(directory)
    folder = root / "profiles" if (root / "profiles").is_dir() else root
    if not folder.is_dir():
        raise CompareError(f"{root}: not a directory")
    files = {p.stem: p for p in sorted(folder.iterdir())
             if p.suffix.lower() in PROFILE_SUFFIXES and ".obtained" not in p.name}
    if not files:
        raise CompareError(f"{folder}: no profile files (.h5 or .npz)")
    return files


def compare_runs(
    new: str | os.PathLike, ref: str | os.PathLike, tolerance: Tolerance | None = None
) -> RunComparison:
    """Compare two run directories (or folders of profile files) object by object."""
    a, b = profile_files(new), profile_files(ref)
    common = [s for s in a if s in b]
    return RunComparison(
        new=str(new), ref=str(ref),
        profiles={s: compare_profiles(a[s], b[s], tolerance) for s in common},
        only_new=tuple(s for s in a if s not in b), only_ref=tuple(s for s in b if s not in a))


def compare_paths(
    new: str | os.PathLike, ref: str | os.PathLike, tolerance: Tolerance | None = None
) -> ProfileComparison | RunComparison:
    """Compare two profile files, or two directories: whichever the paths are.

    Raises
    ------
    CompareError
        One path is a file and the other a directory, or either does not exist.
    """
    pn, pr = Path(new), Path(ref)
    for p in (pn, pr):
        if not p.exists():
            raise CompareError(f"{p}: no such file or directory")
    if pn.is_dir() != pr.is_dir():
        raise CompareError(f"cannot compare {'directory' if pn.is_dir() else 'file'} {pn} with "
                           f"{'directory' if pr.is_dir() else 'file'} {pr}: give two profile "
                           "files or two run directories")
    if pn.is_dir():
        return compare_runs(pn, pr, tolerance)
    return compare_profiles(pn, pr, tolerance)
