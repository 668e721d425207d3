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

Node errors of one profile are strongly correlated, so one object's ``nees`` is noisy even for an
honest sigma. Given the claimed error covariance (``sources``: the profile's posterior with the
considered pass biases, :func:`fusion.considered_covariance`), ``nees_dof``, ``nees_interval``
and ``nees_p`` say how noisy (:mod:`sim.nees`): the effective degrees of freedom of the scored
nodes' errors, the central 95 % range of an honest estimator's NEES, and the two-sided
probability of one as far out as the one scored.

``coverage`` is the fraction of the upper-hemisphere nodes in the scored set (how much of the
profile the scores speak for). The same three scores are also given on the *directly observed*
upper-hemisphere nodes alone (``*_observed``: nodes whose own information diagonal received
observations, whatever their sigma), which the consistency prior does not fill in.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fusion import AngularProfile, Estimate, FusionError, consider_bias, considered_covariance
from sim.consistency import learn_rc
from sim.nees import nees_reference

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
    coverage: float = float("nan")
    nodes_observed: int = 0
    rmse_rel_observed: float = float("nan")
    within_2sigma_observed: float = float("nan")
    nees_observed: float = float("nan")
    nees_dof: float = float("nan")
    nees_interval: tuple[float, float] = (float("nan"), float("nan"))
    nees_p: float = float("nan")

    def to_dict(self) -> dict:
        """JSON-compatible fields (NaN becomes None)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, float) and not np.isfinite(v):
                out[k] = None
        out["elevation_band_deg"] = list(self.elevation_band_deg)
        out["nees_interval"] = [v if np.isfinite(v) else None for v in self.nees_interval]
        return out


def memo_true_area(true_area: Callable[[NDArray], NDArray]) -> Callable[[NDArray], NDArray]:
    """``true_area`` remembering its result per array of directions: the scores and the maps
    evaluate an object's truth at the same mesh nodes for each of its profiles, and a meshed
    kind's area is rasterised per direction."""
    cache: dict[tuple, np.ndarray] = {}

    def f(directions):
        d = np.ascontiguousarray(directions, dtype=np.float64)
        key = (d.shape, d.tobytes())
        if key not in cache:
            cache[key] = np.asarray(true_area(d), dtype=float)
        return cache[key].copy()

    return f


def score_profile(
    profile: AngularProfile,
    estimate: Estimate,
    truth: Callable[[NDArray], NDArray],
    sigma_rel_max: float = DEFAULT_SIGMA_REL_MAX,
    component: int = 0,
    sources: Sequence[tuple[NDArray, float]] | None = None,
) -> ProfileScore:
    """Score an estimate against ``truth(directions (N, 3)) -> (N,)`` at the mesh nodes.

    ``sources``: the considered biases ``estimate`` carries (:func:`fusion.consider_bias`; an
    empty list for none). Given, the scores include the honest NEES's reference
    (``nees_dof``, ``nees_interval``, ``nees_p``) from the scored nodes' error covariance;
    ``estimate``'s variances must be that covariance's diagonal (ValueError otherwise).
    """
    t = np.asarray(truth(profile.mesh.nodes), dtype=float)
    upper, scale, thr, sel = _scored_set(profile, estimate, t, sigma_rel_max, component)
    mu = estimate.mean[:, component]
    sg = estimate.sigma[:, component]
    seen = upper & observed_nodes(profile, component)
    nan = float("nan")
    obs_scores = _scores(mu, sg, t, seen, scale) if seen.any() and scale > 0 else (nan,) * 3
    extra = {"coverage": float(np.count_nonzero(sel) / max(np.count_nonzero(upper), 1)),
             "nodes_observed": int(seen.sum()), "rmse_rel_observed": obs_scores[0],
             "within_2sigma_observed": obs_scores[1], "nees_observed": obs_scores[2]}
    if not sel.any() or scale == 0:
        return ProfileScore(0, thr, nan, nan, nan, nan, (nan, nan), **extra)
    err = mu[sel] - t[sel]
    rmse = float(np.sqrt(np.mean(err**2)))
    el = np.degrees(profile.mesh.elevation[sel])
    rmse_rel, within, nees = _scores(mu, sg, t, sel, scale)
    if sources is not None:
        states = np.flatnonzero(sel) * profile.n + component
        cov = considered_covariance(profile, states, sources)
        if not np.allclose(np.diag(cov), sg[sel] ** 2, rtol=1e-6, atol=0.0):
            k = int(np.argmax(np.abs(np.diag(cov) / sg[sel] ** 2 - 1.0)))
            raise ValueError(f"score_profile: the estimate's variance at node "
                             f"{int(np.flatnonzero(sel)[k])} is {float(sg[sel][k] ** 2)!r}, "
                             f"its covariance with these sources {float(cov[k, k])!r}: the "
                             "estimate does not carry the sources given")
        ref = nees_reference(cov)
        extra.update(nees_dof=ref.dof, nees_interval=ref.interval, nees_p=ref.p_value(nees))
    return ProfileScore(
        nodes_scored=int(sel.sum()),
        sigma_threshold=thr,
        rmse=rmse,
        rmse_rel=rmse_rel,
        within_2sigma=within,
        nees=nees,
        elevation_band_deg=(float(el.min()), float(el.max())),
        **extra,
    )


def _scored_set(profile: AngularProfile, estimate: Estimate, t: NDArray, sigma_rel_max: float,
                component: int) -> tuple[NDArray, float, float, NDArray]:
    """The upper hemisphere (N,) bool, the mean true value over it, the sigma threshold and the
    scored set (N,) bool (module notes), of truth ``t`` (N,) at the nodes."""
    upper = profile.mesh.elevation >= 0
    scale = float(np.mean(np.abs(t[upper])))
    thr = sigma_rel_max * scale
    return upper, scale, thr, (estimate.sigma[:, component] <= thr) & upper


def honest_draws(
    profile: AngularProfile,
    estimate: Estimate,
    truth: Callable[[NDArray], NDArray],
    sources: Sequence[tuple[NDArray, float]],
    rngs: Sequence[np.random.Generator],
    draws: int = 4000,
    sigma_rel_max: float = DEFAULT_SIGMA_REL_MAX,
    component: int = 0,
) -> list[dict[str, NDArray]]:
    """What an honest estimator would score: ``within_2sigma`` and ``nees`` of node errors
    drawn from the covariance the estimate claims over the scored set.

    The errors are ``e ~ N(0, C)``, ``C`` the scored nodes' covariance with the considered
    ``sources`` (:func:`fusion.considered_covariance`, as :func:`score_profile` uses for
    ``nees_dof``), drawn through its eigendecomposition (``C`` may be near singular where
    one bias dominates). Unlike the Satterthwaite reference of :mod:`sim.nees` this needs no
    approximation, and it gives the distribution of ``within_2sigma`` too, which no moment
    match gives. The ``j``-th standard normal of each draw drives the ``j``-th largest
    eigenvalue's mode, so two profiles of one object (two seeds of the same passes) drawn
    from generators in the same state share their dominant modes: their draws then stand for
    one error repeated, not two independent ones.

    Parameters
    ----------
    profile, estimate, truth, sources
        As :func:`score_profile` (``estimate`` carries ``sources``).
    rngs : sequence of numpy.random.Generator
        One set of draws from each (the covariance is decomposed once for all).
    draws : int
        Number of draws ``k`` (>= 1) from each generator.

    Returns
    -------
    list of dict
        Per generator, ``within_2sigma`` and ``nees``, each (k,) float; both empty (0,) where
        no node is scored.
    """
    if draws < 1:
        raise ValueError(f"draws = {draws!r}, expected >= 1")
    t = np.asarray(truth(profile.mesh.nodes), dtype=float)
    _, scale, _, sel = _scored_set(profile, estimate, t, sigma_rel_max, component)
    if not sel.any() or scale == 0:
        return [{"within_2sigma": np.empty(0), "nees": np.empty(0)} for _ in rngs]
    cov = considered_covariance(profile, np.flatnonzero(sel) * profile.n + component, sources)
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    lam, vec = lam[::-1], vec[:, ::-1]  # the largest mode first (see the docstring)
    root = vec * np.sqrt(np.clip(lam, 0.0, None))
    sd = np.sqrt(np.diag(cov))
    out = []
    for rng in rngs:
        z = (rng.standard_normal((draws, len(sd))) @ root.T) / sd
        out.append({"within_2sigma": np.mean(np.abs(z) <= 2.0, axis=1),
                    "nees": np.mean(z * z, axis=1)})
    return out


def _scores(mu: NDArray, sg: NDArray, t: NDArray, sel: NDArray, scale: float
            ) -> tuple[float, float, float]:
    """(rmse_rel, within_2sigma, nees) over the nodes ``sel``."""
    err = mu[sel] - t[sel]
    rmse = float(np.sqrt(np.mean(err**2)))
    return (rmse / max(float(np.mean(np.abs(t[sel]))), 1e-12 * scale),
            float(np.mean(np.abs(err) <= 2 * sg[sel])), float(np.mean((err / sg[sel]) ** 2)))


def pass_bias_sd(plan: RunPlan, pixel_area: Mapping[tuple[str, int], float] | None = None
                 ) -> dict[int, dict[str, float]]:
    """Profiled object id -> vehicle name -> the relative sd of its pass bias.

    Parameters
    ----------
    plan : RunPlan
    pixel_area : Mapping of (vehicle name, object id) -> float, optional
        The median pixel area of each source's fused observations
        (:attr:`sim.reference.CentralFusion.pixel_area`): the sd is its camera's calibrated one
        at that size (``AreaModel.pass_bias_sd(kind, pixel_area)``, each vehicle's file read
        once); a source without one gets the file's figure over every size.

    Returns
    -------
    dict
        Every vehicle 0.0 when ``plan.fusion.pass_bias`` is ``none``.
    """
    if plan.fusion.pass_bias == "none":
        return {oid: {v.name: 0.0 for v in plan.vehicles} for oid in plan.profiled}
    from sim.calibrate import area_model_for

    px = {} if pixel_area is None else pixel_area
    models = {v.name: area_model_for(v.camera) for v in plan.vehicles}
    return {oid: {name: float(m.pass_bias_sd(plan.field.by_id(oid).shape.kind, px.get((name, oid))))
                  for name, m in models.items()} for oid in plan.profiled}


def direction_frac(plan: RunPlan) -> dict[int, dict[str, float]]:
    """Profiled object id -> vehicle name -> the share of its view variance one direction
    repeats (``AreaModel.direction_frac``; every vehicle 0.0 when
    ``plan.fusion.direction_bias`` is ``none``)."""
    if plan.fusion.direction_bias == "none":
        return {oid: {v.name: 0.0 for v in plan.vehicles} for oid in plan.profiled}
    from sim.calibrate import area_model_for

    models = {v.name: area_model_for(v.camera) for v in plan.vehicles}
    return {oid: {name: m.direction_frac(plan.field.by_id(oid).shape.kind)
                  for name, m in models.items()} for oid in plan.profiled}


def pass_bias_sources(info: Mapping[str, NDArray], label: str) -> list[tuple[NDArray, float]]:
    """The considered sources (:func:`fusion.consider_bias`) of the profile ``label``.

    Parameters
    ----------
    info : Mapping of str -> (N n,) ndarray
        Vehicle name -> its bias information of the object (the information vector of its
        observations with each value scaled by its pass-bias sd ``s(A_i)``:
        :attr:`sim.reference.CentralFusion.bias_info`); each source's bias is ``u s(A_i)``,
        ``u ~ N(0, 1)``, so its relative sd is 1 on that vector.
    label : str
        ``"fused"``: every vehicle's information is a source; a vehicle's name: its own.
    """
    names = list(info) if label == "fused" else [label]
    return [(info[v], 1.0) for v in names if v in info]


def direction_sources(info: Mapping[str, Any], label: str) -> list[tuple[NDArray, float]]:
    """The considered direction biases (:func:`fusion.consider_bias`) of the profile ``label``.

    Parameters
    ----------
    info : Mapping of str -> (N, N) scipy.sparse matrix
        Vehicle name -> its direction information of the object
        (:attr:`sim.reference.CentralFusion.direction_info`): column ``k`` the information
        vector of node ``k``'s unit bias.
    label : str
        ``"fused"``: every vehicle's; a vehicle's name: its own.

    Returns
    -------
    list of ((N,) ndarray, 1.0)
        One source per non-empty column, vehicles in ``info``'s order, nodes ascending.
    """
    names = list(info) if label == "fused" else [label]
    out = []
    for v in names:
        if v not in info:
            continue
        m = info[v].tocsc()
        for k in np.flatnonzero(np.diff(m.indptr)):
            out.append((m[:, int(k)].toarray().ravel(), 1.0))
    return out


def observed_nodes(profile: AngularProfile, component: int = 0) -> NDArray:
    """(N,) bool: nodes whose own information diagonal received observations."""
    diag = profile.obs_data[profile.pattern.diag_pos[:, component, component]]
    return diag > 1e-12 * max(1.0, float(diag.max(initial=0.0)))


def observed_elevation_band(profile: AngularProfile, component: int = 0) -> tuple[float, float]:
    """(min, max) elevation, degrees, of the nodes that received observation information."""
    seen = observed_nodes(profile, component)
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
        ``ddf_rel_diff``, ``pass_bias_sd`` (with ``fusion.pass_bias = "calibrated"``: per
        vehicle, the relative sd of its pass bias at its median pixel area; the sigma considers
        it at each observation's own, :func:`pass_bias_sources`), per-vehicle
        ``contributions`` (with their observed elevation bands and the median pixel area of
        their fused observations), ``direction_frac`` (with ``fusion.direction_bias =
        "calibrated"``: per vehicle, the share of its view variance the sigma considers as a
        direction bias, :func:`direction_sources`) and ``errors`` for profiles that could not
        be recovered.
    ddf_max_rel_diff : float
        Largest relative difference between a node's fused profile and the central reference.
    profiles : dict of (object, label) -> (AngularProfile, Estimate or None)
        The profiles scored, ``label`` = ``fused`` or a vehicle id, with their metadata set.
    estimates : dict of object -> dict of label -> (AngularProfile, Estimate)
        The recovered ones, for plots.
    rc_choices : dict of object -> fusion.RcChoice
        With ``fusion.rc = "auto"``: the rc learnt on each object's fused profile.
    """

    objects: dict
    ddf_max_rel_diff: float
    profiles: dict
    estimates: dict
    rc_choices: dict = field(default_factory=dict)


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

    With ``plan.fusion.rc_auto`` every profile first takes the rc learnt on the object's fused
    information (:func:`sim.consistency.learn_rc`); each object's entry gives the ``rc`` its
    profiles use and, then, ``rc_auto`` (what was learnt).
    """
    import math

    fused_of, node_profiles = result.fused, result.profiles
    central_of, own_of = reference.central, reference.own
    learnt = None
    if plan.fusion.rc_auto:
        learnt = learn_rc(plan, result, reference)
        fused_of, node_profiles = learnt.fused, learnt.profiles
        central_of, own_of = learnt.central, learnt.own

    objects: dict[str, Any] = {}
    profiles: dict[tuple[str, str], tuple[AngularProfile, Estimate | None]] = {}
    estimates: dict[str, dict[str, tuple[AngularProfile, Estimate]]] = {}
    ddf_diff = 0.0
    names = [v.name for v in plan.vehicles]
    px_of = reference.pixel_area
    bias_sd = pass_bias_sd(plan, px_of)
    dir_frac = direction_frac(plan)
    binfo = reference.bias_info
    dinfo = reference.direction_info
    for oid, name in plan.profiled.items():
        entry: dict[str, Any] = {"observations": result.observations.get(name, 0)}
        shape = plan.field.by_id(oid).shape
        truth = memo_true_area(shape.true_area)
        central = central_of.get(oid)
        fused = fused_of.get(name)
        choice = None if learnt is None else learnt.choices.get(name)
        entry["rc"] = plan.fusion.rc if choice is None else choice.rc
        entry["trend"] = plan.fusion.trend
        if learnt is not None and name in learnt.reports:
            entry["rc_auto"] = learnt.reports[name]
        per = estimates.setdefault(name, {})
        info = {v: binfo[(v, oid)] for v in names if (v, oid) in binfo}
        dir_info = {v: dinfo[(v, oid)] for v in names if (v, oid) in dinfo}
        if plan.fusion.pass_bias != "none":
            entry["pass_bias_sd"] = bias_sd[oid]
        if plan.fusion.direction_bias != "none":
            entry["direction_frac"] = dir_frac[oid]
        if fused is not None and central is not None:
            diffs = [relative_difference(node_profiles[v][name], central)
                     if name in node_profiles[v] else math.inf for v in names]
            entry["ddf_rel_diff"] = max(diffs)
            ddf_diff = max(ddf_diff, entry["ddf_rel_diff"])
        for label, prof in [("fused", fused)] + [(v, own_of.get((v, oid))) for v in names]:
            if prof is None:
                continue
            prof.metadata.update({"object": name, "kind": shape.kind, "source": label,
                                  "observable": "area_m2"})
            sources = pass_bias_sources(info, label) + direction_sources(dir_info, label)
            try:
                est = consider_bias(prof, prof.estimate(), sources)
            except FusionError as exc:  # not observable: file without estimate
                entry.setdefault("errors", {})[label] = str(exc)
                est = None
            profiles[(name, label)] = (prof, est)
            if label != "fused":  # the band needs no estimate: a lone UGV's own profile
                # observes one elevation band, where the trend is not identifiable
                entry.setdefault("contributions", {})[label] = {
                    "observed_elevation_band_deg": list(observed_elevation_band(prof)),
                }
                if (label, oid) in px_of:
                    entry["contributions"][label]["median_pixel_area"] = px_of[(label, oid)]
            if est is None:
                continue
            per[label] = (prof, est)
            score = score_profile(prof, est, truth, sources=sources)
            if label == "fused":
                entry.update(score.to_dict())
                if est.trend_coef is not None:  # [sin e, cos e] coefficients, m^2
                    entry["trend_coef"] = [float(v) for v in est.trend_coef]
            else:
                entry["contributions"][label].update(score.to_dict())
        objects[name] = entry
    return RunScores(objects, ddf_diff, profiles, estimates,
                     {} if learnt is None else dict(learnt.choices))
