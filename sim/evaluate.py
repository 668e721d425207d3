"""Scores of estimated profiles against the ground truth, and DDF-versus-central agreement.

:func:`score_run` scores every profiled object of a finished run (``summary.json`` ``objects``).

Scored nodes
------------
A profile is judged only where it claims to know something and where the truth is defined: the
nodes at or above the object's horizontal plane (elevation >= 0; an object standing on the
ground is never seen from below) whose posterior sigma is at most ``sigma_rel_max`` times the
mean true value over that hemisphere (default 0.1, i.e. sigma below 10 % of the object's typical
area). Over those nodes:

* ``rmse_rel`` = RMS(estimate - truth) / mean(truth);
* ``within_2sigma`` = fraction of nodes with ``|estimate - truth| <= 2 sigma`` (0.95 for an
  honest Gaussian sigma);
* ``nees`` = mean((estimate - truth)^2 / sigma^2) (1 for an honest sigma).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fusion import AngularProfile, Estimate

if TYPE_CHECKING:
    from sim.plan import RunPlan
    from sim.reference import CentralFusion
    from sim.runner import RunResult

DEFAULT_SIGMA_REL_MAX = 0.1


@dataclass(frozen=True)
class ProfileScore:
    """How well one estimated profile matches the truth (see the module notes)."""

    nodes_scored: int
    sigma_threshold: float
    rmse: float
    rmse_rel: float
    within_2sigma: float
    nees: float
    elevation_band_deg: tuple[float, float]

    def to_dict(self) -> dict:
        """JSON-compatible fields (NaN becomes None)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, float) and not np.isfinite(v):
                out[k] = None
        out["elevation_band_deg"] = list(self.elevation_band_deg)
        return out


def score_profile(
    profile: AngularProfile,
    estimate: Estimate,
    truth: Callable[[NDArray], NDArray],
    sigma_rel_max: float = DEFAULT_SIGMA_REL_MAX,
    component: int = 0,
) -> ProfileScore:
    """Score an estimate against ``truth(directions (N, 3)) -> (N,)`` at the mesh nodes."""
    t = np.asarray(truth(profile.mesh.nodes), dtype=float)
    upper = profile.mesh.elevation >= 0
    scale = float(np.mean(np.abs(t[upper])))
    thr = sigma_rel_max * scale
    mu = estimate.mean[:, component]
    sg = estimate.sigma[:, component]
    sel = (sg <= thr) & upper
    if not sel.any() or scale == 0:
        nan = float("nan")
        return ProfileScore(0, thr, nan, nan, nan, nan, (nan, nan))
    err = mu[sel] - t[sel]
    rmse = float(np.sqrt(np.mean(err**2)))
    el = np.degrees(profile.mesh.elevation[sel])
    return ProfileScore(
        nodes_scored=int(sel.sum()),
        sigma_threshold=thr,
        rmse=rmse,
        rmse_rel=rmse / max(float(np.mean(np.abs(t[sel]))), 1e-12 * scale),
        within_2sigma=float(np.mean(np.abs(err) <= 2 * sg[sel])),
        nees=float(np.mean((err / sg[sel]) ** 2)),
        elevation_band_deg=(float(el.min()), float(el.max())),
    )


def observed_elevation_band(profile: AngularProfile, component: int = 0) -> tuple[float, float]:
    """(min, max) elevation, degrees, of the nodes that received observation information."""
    diag = profile.obs_data[profile.pattern.diag_pos[:, component, component]]
    seen = diag > 1e-12 * max(1.0, float(diag.max(initial=0.0)))
    if not seen.any():
        return (float("nan"), float("nan"))
    el = np.degrees(profile.mesh.elevation[seen])
    return (float(el.min()), float(el.max()))


def relative_difference(a: AngularProfile, b: AngularProfile) -> float:
    """max(|Ya - Yb|) / max|Yb| and the same for y, whichever is larger."""
    dy = np.abs(a.data - b.data).max() / max(np.abs(b.data).max(), 1e-300)
    dv = np.abs(a.y - b.y).max() / max(np.abs(b.y).max(), 1e-300)
    return float(max(dy, dv))


@dataclass(frozen=True)
class RunScores:
    """The scores of a finished run (``summary.json``'s ``objects``) and what they came from.

    Attributes
    ----------
    objects : dict
        Per object id: ``observations``, the fused profile's :class:`ProfileScore` fields,
        ``ddf_rel_diff``, per-vehicle ``contributions`` (with their observed elevation bands)
        and ``errors`` for profiles that could not be recovered.
    ddf_max_rel_diff : float
        Largest relative difference between a node's fused profile and the central reference.
    profiles : dict of (object, label) -> (AngularProfile, Estimate or None)
        The profiles scored, ``label`` = ``fused`` or a vehicle id, with their metadata set.
    estimates : dict of object -> dict of label -> (AngularProfile, Estimate)
        The recovered ones, for plots.
    """

    objects: dict
    ddf_max_rel_diff: float
    profiles: dict
    estimates: dict


def score_run(plan: RunPlan, result: RunResult, reference: CentralFusion) -> RunScores:
    """Score every profiled object of a finished run.

    Parameters
    ----------
    plan : RunPlan
        The run's plan (objects, their true areas, vehicles).
    result : RunResult
        Every node's fused profiles and the observation counts.
    reference : CentralFusion
        The central reference and each vehicle's own contribution.
    """
    import math

    objects: dict[str, Any] = {}
    profiles: dict[tuple[str, str], tuple[AngularProfile, Estimate | None]] = {}
    estimates: dict[str, dict[str, tuple[AngularProfile, Estimate]]] = {}
    ddf_diff = 0.0
    names = [v.name for v in plan.vehicles]
    for oid, name in plan.profiled.items():
        entry: dict[str, Any] = {"observations": result.observations.get(name, 0)}
        shape = plan.field.by_id(oid).shape
        central = reference.central.get(oid)
        fused = result.fused.get(name)
        per = estimates.setdefault(name, {})
        if fused is not None and central is not None:
            diffs = [relative_difference(result.profiles[v][name], central)
                     if name in result.profiles[v] else math.inf for v in names]
            entry["ddf_rel_diff"] = max(diffs)
            ddf_diff = max(ddf_diff, entry["ddf_rel_diff"])
        for label, prof in [("fused", fused)] + [(v, reference.own.get((v, oid))) for v in names]:
            if prof is None:
                continue
            prof.metadata.update({"object": name, "kind": shape.kind, "source": label,
                                  "observable": "area_m2"})
            try:
                est = prof.estimate()
            except Exception as exc:  # not observable: file without estimate
                entry.setdefault("errors", {})[label] = str(exc)
                est = None
            profiles[(name, label)] = (prof, est)
            if est is None:
                continue
            per[label] = (prof, est)
            score = score_profile(prof, est, shape.true_area)
            if label == "fused":
                entry.update(score.to_dict())
            else:
                entry.setdefault("contributions", {})[label] = {
                    **score.to_dict(),
                    "observed_elevation_band_deg": list(observed_elevation_band(prof)),
                }
        objects[name] = entry
    return RunScores(objects, ddf_diff, profiles, estimates)
