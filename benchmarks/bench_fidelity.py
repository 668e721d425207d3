"""Honesty of the profiles (issue 12): scores per scenario, seed and object, pooled, and z-scores.

Runs each scenario with each seed through ``sim.run.run_scenario`` (frames not saved) and reads
back ``summary.json`` and ``observations.csv``:

* per scenario, seed and profiled object: ``rmse_rel``, ``within_2sigma``, ``nees`` (on the
  scored set: upper-hemisphere nodes with sigma <= 10 % of the mean truth), ``coverage``,
  ``nodes_scored``, the same scores on the directly observed nodes (``*_observed``) and the
  consistency noise ``rc`` used (the run's re-estimate where the summary carries one, else the
  scenario's ``fusion.rc``), and the NEES an honest sigma would give (:mod:`sim.nees`): the
  scored nodes' effective degrees of freedom ``nees_dof``, the central 95 % range
  ``nees_interval`` and the two-sided probability ``nees_p`` of the NEES scored;
* pooled per scenario over its objects and seeds, weighted by scored nodes: ``within_2sigma``,
  ``nees`` and the node-weighted RMS of ``rmse_rel``, with the pooled ``nees_dof``,
  ``nees_interval`` and ``nees_p`` (the objects and seeds independent under the model), and
  ``nees_target_p``: the probability that an honest estimator's pooled NEES meets the issue's
  0.7-1.4 (``_shared``: each object one draw over its seeds);
* ``honest_targets``: how many objects and pools meet the NEES targets, beside how many an
  honest estimator would (:func:`honest_targets`);
* ``zscore_sd`` (and mean, count) of the fused observations' standardised residuals
  ``(area_m2 - true_area_m2) / sqrt(variance_m4)`` per object kind and camera (focal length),
  pooled over all runs, and per scenario; with ``deciles`` (the same per decile of the true
  pixel area, ``pixel_area * true_area_m2 / area_m2``, each with ``ok``: sd 0.85-1.2 and mean
  within +-0.2, the calibration's held-out target), ``deciles_ok`` and ``deciles_ok_honest``
  (how many bins independent honest residuals of those counts would meet:
  :func:`sensors.calibration.bins_ok_reference`; a run's residuals are correlated within a
  pass, so an honest run meets fewer);
* ``sources`` per kind and camera, the same residuals split in two (one source: one vehicle's
  fused observations of one object in one run): ``z_within_sd``, the z-scores about each
  source's own mean (1 if the white part of the variance is right), and ``source_z_rms``, each
  source's mean relative error over the sd the model claims for it (the considered pass bias
  and the white part's share; 1 if the pass bias is right), with its 95 % range for that many
  sources.

Usage::

    python benchmarks/bench_fidelity.py [--json] [--quick] [--seeds 1 2 3] [--duration S]
                                        [--scenarios NAME ...] [--out DIR]
                                        [--from DIR] [--rc auto|scenario|NUMBER]
                                        [--trend scenario|none|elevation|projected]
                                        [--pass-bias scenario|none|calibrated]
                                        [--direction-bias scenario|none|calibrated]
                                        [--sensing windows|full_frame|analytic]
                                        [--against DIR]

``--from DIR``: run nothing; score the run directories ``DIR/NAME-seedN`` an earlier
``--out DIR`` kept (those that are complete; missing ones are listed in ``config.missing``).
``--rc``: the consistency noise the fused profiles are scored with: ``scenario`` (default: the
scenario's ``fusion.rc``, as a run would), ``auto`` (learnt on each fused profile by
:func:`fusion.choose_rc` from the run's starting rc, exactly as ``sim.consistency.learn_rc``
does) or a number. The observation information of a run does not depend on rc (the nodes add
the prior once and exchange observation information only; see ``fusion.evidence``), so one set
of runs scores every rc exactly: each fused profile's prior is swapped
(:func:`fusion.replace_prior`) and it is scored again (:func:`sim.evaluate.score_profile`).
``--trend``: the prior's trend (:mod:`fusion.trend`): ``scenario`` (default: the scenario's
``fusion.trend``), ``none``, ``elevation`` or ``projected``; it is part of the prior, so
swapping it (and re-choosing rc with it) is exact as well. ``--pass-bias``: whether the sigma
considers each vehicle's calibrated pass bias (``scenario``, the default: the scenario's
``fusion.pass_bias``; ``none``; ``calibrated``), from each source's bias information rebuilt
from the fused rows of ``observations.csv`` (every value times its ``s(A_i)``:
:func:`fusion.consider_bias`, as ``sim.evaluate`` does at the end of a run).
``--direction-bias``: the same for the part of each view's variance one direction repeats
(``fusion.direction_bias``; :func:`sim.reference.direction_information` of the same rows).
``--sensing``:
the camera chains' mode of the runs started (default: the scenarios'); ``analytic`` draws the
observations from the calibrated model (with ``pass_bias = "calibrated"`` each object's pass bias
too), the table of what the model itself claims.

``--against DIR``: score the run directories kept in ``DIR`` the same way and compare them per
object with these (``agreement``: RMSE difference in points, NEES ratio, and how often two
independent honest runs would agree within 1.5x, from both runs' ``nees_dof``; for example
``--from RENDERED --against ANALYTIC``).

``--quick``: 40 s of simulated time and seed 1 only (a smoke version; the targets of the issue are
for the full runs). With ``--json`` the last line printed is one JSON object
``{"runs": {scenario: {seed: {object: {...}}}}, "pooled": {scenario: {...}}, "zscore_sd":
{"kind/camera": sd}, "zscores": {"kind/camera": {n, sd, mean}},
"zscores_by_scenario": {...}, "config": {...}}``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from fusion import TREND_KINDS, FusionError, choose_rc, consider_bias, replace_prior
from fusion.io import load_profile
from sensors.calibration import bins_ok_reference, zscore_bins
from sim.evaluate import (
    direction_frac,
    direction_sources,
    honest_draws,
    pass_bias_sd,
    pass_bias_sources,
    score_profile,
)
from sim.nees import dof_reference, pooled_reference, ratio_within
from sim.plan import check_scenario
from sim.reference import bias_information, direction_information, reference_template
from sim.run import run_scenario
from sim.scenario import load_scenario
from sim.scenario.settings import RC_AUTO_START

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("paper_field", "two_uavs_ugv", "strong_wind", "banked_passes")
#: The issue's NEES targets: per object and seed, and pooled per scenario.
OBJECT_NEES_TARGET = (0.25, 3.0)
POOLED_NEES_TARGET = (0.7, 1.4)
POOLED_WITHIN_TARGET = (0.88, 0.99)
SCORE_KEYS = ("rmse_rel", "within_2sigma", "nees", "coverage", "nodes_scored",
              "rmse_rel_observed", "within_2sigma_observed", "nees_observed", "nodes_observed",
              "nees_dof", "nees_interval", "nees_p")


def camera_labels(sc) -> dict[str, str]:
    """Vehicle id -> camera label ``xcd_x710cr_<f>mm`` of a loaded scenario."""
    return {v.id: f"xcd_x710cr_{v.camera.focal_length_mm:g}mm" for v in sc.vehicles}


def _true_px(src: dict[str, np.ndarray], analytic: bool) -> np.ndarray:
    """The true pixel area of a source's rows (:func:`_source_rows`): ``px * truth / area``
    (the metric area of a pixel at the object is ``area / px``), or, for an ``analytic`` run,
    whose CSV gives the true pixel area, ``px`` itself (scaled by ``truth / area`` it would sort
    the views by their own error)."""
    return src["px"] if analytic else src["px"] * src["t"] / src["z"]


def _residuals(sources: dict[tuple[str, str], dict[str, np.ndarray]], analytic: bool = False
               ) -> list[tuple[str, str, str, float, float, float, float]]:
    """The fused rows (:func:`_source_rows`) as ``(kind, vehicle, object, z, rel, var_rel,
    true_px)``, with ``z = (area - truth) / sqrt(variance)``, ``rel = (area - truth) / truth``,
    ``var_rel = variance / truth^2`` and the true pixel area (:func:`_true_px`)."""
    out = []
    for (veh, obj), src in sources.items():
        a, t, v = src["z"], src["t"], src["r"]
        cols = ((a - t) / np.sqrt(v), (a - t) / t, v / t**2, _true_px(src, analytic))
        out.extend((src["kind"], veh, obj, *map(float, row)) for row in zip(*cols, strict=True))
    return out


def _zscores(rows: list[tuple], cameras: dict[str, str]
             ) -> dict[tuple[str, str], list[tuple[float, float]]]:
    """(kind, camera) -> the rows' (z, true pixel area) (:func:`_residuals`): binning by the
    *measured* pixel area would sort an object of nearly constant size (a UGV circling a
    cylinder at one range) by its own error."""
    out: dict[tuple[str, str], list[tuple[float, float]]] = defaultdict(list)
    for kind, veh, _obj, z, _rel, _vr, px in rows:
        out[(kind, cameras.get(veh, veh))].append((z, px))
    return out


def _sources(rows: list[tuple], cameras: dict[str, str], sd_of: dict[tuple[str, str], float]
             ) -> dict[tuple[str, str], list[dict]]:
    """(kind, camera) -> per source (one vehicle's fused observations of one object): ``n``,
    ``dev2`` (the sum of its z-scores' squared deviations from their own mean), and ``z``, its
    mean relative error over the sd the model claims for that mean,
    ``sqrt(s^2 + mean(var / truth^2) / n)`` (``s`` the sd of the considered pass bias of that
    mean, ``sd_of[(vehicle, object)]``: :func:`considered`; 0 where none is considered)."""
    by: dict[tuple[str, str, str], list[tuple[float, float, float]]] = defaultdict(list)
    for kind, veh, obj, z, rel, vr, *_ in rows:
        by[(kind, veh, obj)].append((z, rel, vr))
    out: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for (kind, veh, obj), r in sorted(by.items()):
        z, rel, vr = (np.array(c) for c in zip(*r, strict=True))
        s = sd_of.get((veh, obj), 0.0)
        out[(kind, cameras.get(veh, veh))].append({
            "n": int(z.size), "dev2": float(np.sum((z - z.mean()) ** 2)),
            "z": float(rel.mean() / math.sqrt(s**2 + vr.mean() / z.size))})
    return out


def _source_summary(srcs: list[dict]) -> dict:
    """Pooled over sources: ``sources``, ``z_within_sd`` (the z-scores about each source's own
    mean: 1 if the white part of the variance is right), ``source_z_rms`` (1 if each source's
    mean error is as large as the model claims, the pass bias included) and its central 95 %
    range for that many sources (``sqrt(chi2_S / S)``)."""
    from scipy import stats

    S = len(srcs)
    dof = sum(x["n"] - 1 for x in srcs)
    out: dict = {"sources": S, "z_within_sd": (math.sqrt(sum(x["dev2"] for x in srcs) / dof)
                                              if dof > 0 else None)}
    if S:
        out["source_z_rms"] = math.sqrt(sum(x["z"] ** 2 for x in srcs) / S)
        out["source_z_rms_range"] = [float(math.sqrt(stats.chi2.ppf(q, S) / S))
                                     for q in (0.025, 0.975)]
    return out


def _stats(pairs: list[tuple[float, float]]) -> dict:
    """``n``, ``sd``, ``mean`` of the z-scores and, with at least 20, ``deciles``: the same per
    decile of the true pixel area with the issue's target
    (:func:`sensors.calibration.zscore_bins`), ``deciles_ok``, how many meet it, and
    ``deciles_ok_honest``, how many independent honest residuals would."""
    z = [p[0] for p in pairs]
    n = len(z)
    if n < 2:
        return {"n": n, "sd": None, "mean": None}
    m = sum(z) / n
    sd = math.sqrt(sum((x - m) ** 2 for x in z) / (n - 1))
    out = {"n": n, "sd": sd, "mean": m}
    if n >= 20:
        rows = zscore_bins(np.array(z), np.array([p[1] for p in pairs]))
        out.update(deciles=rows, deciles_ok=sum(r["ok"] for r in rows),
                   deciles_ok_honest=bins_ok_reference([r["p_ok"] for r in rows]))
    return out


def pool(objs: list[dict], groups: list[str] | None = None,
         draws: list[dict | None] | None = None) -> dict:
    """Scores pooled over objects, weighted by their scored nodes (RMSE in quadrature).

    With ``draws`` (per object its :func:`sim.evaluate.honest_draws`, or None), what an honest
    estimator would score pooled the same way, the objects independent (their draws added
    draw by draw): ``within_2sigma_honest_interval`` and ``nees_honest_interval`` (central
    95 %), and the probabilities ``within_2sigma_target_p``, ``nees_target_p_draws`` and
    ``targets_p`` (both) that it meets the issue's pooled targets; the same with ``_shared``
    from the draws whose dominant modes each object repeats in all its seeds (a rendered
    object's place and passes are the same in every seed, so the honest spread lies between
    the two).

    ``nees_interval`` takes the objects as independent (:func:`sim.nees.pooled_reference`).
    With ``groups`` (a label per object: the same object in several seeds), also
    ``nees_interval_shared`` and ``nees_p_shared``: the range if each group's NEES were one draw
    in all its seeds (a rendered object's place bias and pass are the same in every seed, its
    white noise is not; so the honest range lies between the two). A group of nodes ``m_o`` and
    dofs ``d_o`` then counts as one object of ``sum m_o`` nodes and
    ``(sum m_o)^2 / (sum m_o / sqrt(d_o))^2`` degrees of freedom.
    """
    keep = [k for k, o in enumerate(objs) if o.get("nodes_scored") and o.get("nees") is not None]
    good = [objs[k] for k in keep]
    n = sum(o["nodes_scored"] for o in good)
    if n == 0:
        return {"nodes": 0, "within_2sigma": None, "nees": None, "rmse_rel": None,
                "nees_dof": None, "nees_interval": None, "nees_p": None}
    nees = sum(o["nees"] * o["nodes_scored"] for o in good) / n
    ref = pooled_reference([o["nodes_scored"] for o in good], [o["nees_dof"] for o in good])
    out = {"nodes": n,
           "within_2sigma": sum(o["within_2sigma"] * o["nodes_scored"] for o in good) / n,
           "nees": nees,
           "rmse_rel": math.sqrt(sum(o["rmse_rel"] ** 2 * o["nodes_scored"] for o in good) / n),
           "nees_dof": ref.dof, "nees_interval": list(ref.interval),
           "nees_p": ref.p_value(nees), "nees_target_p": ref.p_within(*POOLED_NEES_TARGET)}
    if groups is not None:
        by: dict[str, list[dict]] = defaultdict(list)
        for k in keep:
            by[groups[k]].append(objs[k])
        m = [sum(o["nodes_scored"] for o in g) for g in by.values()]
        d = [mg**2 / sum(o["nodes_scored"] / math.sqrt(o["nees_dof"]) for o in g) ** 2
             for mg, g in zip(m, by.values(), strict=True)]
        shared = pooled_reference(m, d)
        out.update(nees_interval_shared=list(shared.interval), nees_p_shared=shared.p_value(nees),
                   nees_target_p_shared=shared.p_within(*POOLED_NEES_TARGET))
    if draws is not None and all(draws[k] is not None for k in keep):
        for kind, suffix in (("independent", ""), ("shared", "_shared")):
            if not all(len(draws[k][kind]["nees"]) for k in keep):
                continue
            w = {key: sum(objs[k]["nodes_scored"] * draws[k][kind][key] for k in keep) / n
                 for key in ("within_2sigma", "nees")}
            lo, hi = POOLED_WITHIN_TARGET
            nlo, nhi = POOLED_NEES_TARGET
            w_ok = (w["within_2sigma"] >= lo) & (w["within_2sigma"] <= hi)
            n_ok = (w["nees"] >= nlo) & (w["nees"] <= nhi)
            out.update({
                f"within_2sigma_honest_interval{suffix}": [
                    float(v) for v in np.quantile(w["within_2sigma"], [0.025, 0.975])],
                f"nees_honest_interval{suffix}": [
                    float(v) for v in np.quantile(w["nees"], [0.025, 0.975])],
                f"within_2sigma_target_p{suffix}": float(np.mean(w_ok)),
                f"nees_target_p_draws{suffix}": float(np.mean(n_ok)),
                f"targets_p{suffix}": float(np.mean(w_ok & n_ok))})
    return out


def honest_targets(runs: dict, pooled: dict) -> dict:
    """How many of the issue's NEES targets the runs meet, beside how many an honest estimator
    with the same effective degrees of freedom would meet on average (:meth:`sim.nees.
    NeesReference.p_within`; objects and seeds independent).

    Returns
    -------
    dict
        ``objects`` (scored), ``objects_within`` (NEES within :data:`OBJECT_NEES_TARGET`) and
        ``objects_within_honest`` (and ``objects_all_honest_p``, the probability that an
        honest estimator meets it in every object); ``pooled`` (scenarios), ``pooled_within``
        (within :data:`POOLED_NEES_TARGET`), ``pooled_within_honest`` and
        ``pooled_all_honest_p`` (and ``pooled_within_honest_shared``: each object one draw
        over its seeds); ``pooled_both_met`` (NEES and ``within_2sigma``, within
        :data:`POOLED_WITHIN_TARGET`), ``pooled_both_honest`` and ``pooled_all_both_honest_p``
        from the pools' honest draws (:func:`pool`; NaN without them), and the same with
        ``_shared`` from the draws that repeat each object's dominant modes over its seeds.
    """
    objs = [o for seeds in runs.values() for per in seeds.values() for o in per.values()
            if o.get("nees") is not None and o.get("nees_dof")]
    pools = [p for p in pooled.values() if p.get("nees") is not None]
    lo, hi = OBJECT_NEES_TARGET
    plo, phi = POOLED_NEES_TARGET
    wlo, whi = POOLED_WITHIN_TARGET
    p_obj = [dof_reference(o["nees_dof"]).p_within(lo, hi) for o in objs]
    p_pool = [p["nees_target_p"] for p in pools]
    return {
        "object_target": list(OBJECT_NEES_TARGET), "pooled_target": list(POOLED_NEES_TARGET),
        "objects": len(objs),
        "objects_within": sum(lo <= o["nees"] <= hi for o in objs),
        "objects_within_honest": sum(p_obj), "objects_all_honest_p": math.prod(p_obj),
        "pooled": len(pools),
        "pooled_within": sum(plo <= p["nees"] <= phi for p in pools),
        "pooled_within_honest": sum(p_pool), "pooled_all_honest_p": math.prod(p_pool),
        "pooled_within_honest_shared": sum(p.get("nees_target_p_shared", math.nan)
                                           for p in pools),
        "pooled_both_met": sum(plo <= p["nees"] <= phi and wlo <= p["within_2sigma"] <= whi
                               for p in pools),
        "pooled_both_honest": sum(p.get("targets_p", math.nan) for p in pools),
        "pooled_all_both_honest_p": math.prod(p.get("targets_p", math.nan) for p in pools),
        "pooled_both_honest_shared": sum(p.get("targets_p_shared", math.nan) for p in pools),
        "pooled_all_both_honest_p_shared": math.prod(p.get("targets_p_shared", math.nan)
                                                     for p in pools),
    }


def prepare(path: Path, seed: int, pass_bias: str = "scenario",
            direction_bias: str = "scenario"):
    """The scenario file ``path`` at ``seed`` (with ``fusion.pass_bias`` and
    ``fusion.direction_bias`` replaced unless ``"scenario"``) and its checked plan: what a run of
    it is scored against."""
    sc = load_scenario(path).replaced(seed=seed)
    for key, value in (("pass_bias", pass_bias), ("direction_bias", direction_bias)):
        if value != "scenario":
            sc = sc.replaced(fusion={key: value})
    return sc, check_scenario(sc)


def _source_rows(obs_csv: Path) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """(vehicle, object) -> its fused rows of ``observations.csv`` as arrays: ``kind``,
    ``directions`` (m, 3), ``z``, ``r`` (the area and variance fused), ``px`` (the measured
    pixel area) and ``t`` (the true area)."""
    by: dict[tuple[str, str], list[dict]] = defaultdict(list)
    with obs_csv.open() as fh:
        for row in csv.DictReader(fh):
            if row.get("fused") == "1":
                by[(row["vehicle"], row["object"])].append(row)
    out = {}
    for key, rs in by.items():
        out[key] = {"kind": rs[0]["kind"],
                    "directions": np.array([[float(r[f"dir_{c}"]) for c in "xyz"] for r in rs]),
                    **{k: np.array([float(r[c]) for r in rs]) for k, c in
                       (("z", "area_m2"), ("r", "variance_m4"), ("px", "pixel_area"),
                        ("t", "true_area_m2"))}}
    return out


def _bias_models(plan) -> dict:
    """Vehicle -> its camera's area model; empty with ``fusion.pass_bias`` and
    ``fusion.direction_bias`` both ``"none"``."""
    if plan.fusion.pass_bias == "none" and plan.fusion.direction_bias == "none":
        return {}
    from sim.calibrate import area_model_for

    return {v.name: area_model_for(v.camera) for v in plan.vehicles}


def considered(plan, sources: dict[tuple[str, str], dict[str, np.ndarray]]) -> dict:
    """What the scores consider of each source (one vehicle's fused rows of one object,
    :func:`_source_rows`), as the run's end does (:mod:`sim.reference`, :mod:`sim.evaluate`).

    Returns
    -------
    dict
        ``s``: (vehicle, object) -> the pass-bias sd ``s(A_i)`` of each of its rows; ``sd``:
        their mean (the sd of its mean relative error's bias); ``info``: (vehicle, object
        id) -> its bias information (:func:`sim.reference.bias_information`); ``sd_median``:
        object id ->
        vehicle -> the sd at its median pixel area (:func:`sim.evaluate.pass_bias_sd`, what
        ``summary.json`` reports). All empty with ``fusion.pass_bias = "none"``. ``dinfo``:
        (vehicle, object id) -> its direction information
        (:func:`sim.reference.direction_information`), empty with ``fusion.direction_bias =
        "none"``.
    """
    models = _bias_models(plan)
    out: dict = {"s": {}, "sd": {}, "info": {}, "sd_median": {}, "dinfo": {}}
    if not models:
        return out
    ids = {name: oid for oid, name in plan.profiled.items()}
    template = reference_template(plan)
    per, sd, info, med = {}, {}, {}, {}
    for (veh, obj), src in sources.items():
        if obj not in ids or veh not in models:
            continue
        if plan.fusion.direction_bias != "none":
            out["dinfo"][(veh, ids[obj])] = direction_information(
                template, src["directions"], src["r"], models[veh].direction_frac(src["kind"]),
                plan.fusion.observation)
        if plan.fusion.pass_bias == "none":
            continue
        s = models[veh].pass_bias_sd(src["kind"], src["px"])
        per[(veh, obj)] = s
        sd[(veh, obj)] = float(np.mean(s))
        info[(veh, ids[obj])] = bias_information(template, src["directions"], src["z"],
                                                 src["r"], s, plan.fusion.observation)
        med[(veh, ids[obj])] = float(np.median(src["px"]))
    if plan.fusion.pass_bias != "none":
        out.update(s=per, sd=sd, info=info, sd_median=pass_bias_sd(plan, med))
    return out


def honest_zscores(sources: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]],
                   rng: np.random.Generator, draws: int = 200) -> dict:
    """What the per-observation z-scores of these observations would read if the model that
    scored them were true, its pass bias included (Monte Carlo).

    The calibrated variance ``v_i`` of one view (relative, ``variance / truth^2``) was fitted
    over views each at its own operating point and place, so it holds the pass bias's share
    ``s_i^2``: under the model a view's relative error is ``u s_i + e_i``, ``u ~ N(0, 1)`` one
    per source and ``e_i ~ N(0, v_i - s_i^2)`` (0 where ``s_i^2 > v_i``), and its z-score
    ``(u s_i + e_i) / sqrt(v_i)``. Pooled over many sources the z sd is then 1, but over a few
    it is as noisy as the sources' ``u`` (the binned target of section 2 is for independent
    views). Each draw gives the pooled ``sd`` and ``mean`` and the deciles of the true pixel
    area that meet the target (:func:`sensors.calibration.zscore_bins`).

    Parameters
    ----------
    sources : list of list of (v, s, px)
        Per source (one vehicle's observations of one object in one scenario; rendered, its runs
        over the seeds share one ``u``, the place and the pass being the same; analytic, each
        run draws its own), per run, ``(m,)`` arrays of ``v_i``, ``s_i`` and the true pixel
        area.
    rng : numpy.random.Generator
    draws : int

    Returns
    -------
    dict
        ``sd_range``, ``mean_range`` (central 95 %), ``deciles_ok`` (``expected``, ``range``),
        ``z_within_sd`` (the sd of the z-scores about their run's mean the model expects,
        ``sqrt(mean(1 - s_i^2 / v_i))``) and ``draws``.
    """
    parts = [(i, v, s, px) for i, runs in enumerate(sources) for v, s, px in runs]
    if not parts:
        return {"draws": 0}
    idx = np.concatenate([np.full(v.size, i) for i, v, _, _ in parts])
    v, s, px = (np.concatenate([p[k] for p in parts]) for k in (1, 2, 3))
    sd_v, sd_e = np.sqrt(v), np.sqrt(np.clip(v - s**2, 0.0, None))
    sds, means, oks = [], [], []
    for _ in range(draws):
        z = (rng.standard_normal(len(sources))[idx] * s + sd_e * rng.standard_normal(v.size)) / sd_v
        sds.append(float(np.std(z, ddof=1)))
        means.append(float(np.mean(z)))
        oks.append(sum(r["ok"] for r in zscore_bins(z, px)) if z.size >= 20 else 0)
    q = (2.5, 97.5)
    return {"sd_range": [float(x) for x in np.percentile(sds, q)],
            "mean_range": [float(x) for x in np.percentile(means, q)],
            "deciles_ok": {"expected": float(np.mean(oks)),
                           "range": [float(x) for x in np.percentile(oks, q)]},
            "z_within_sd": float(np.sqrt(np.mean(1.0 - np.clip(s**2 / v, 0.0, 1.0)))),
            "draws": draws}


def agreement(runs: dict, other: dict, rmse_points: float = 2.0, factor: float = 1.5) -> dict:
    """Per object, how two sets of scored runs of the same scenarios and seeds agree.

    For each (scenario, seed, object) scored in both: ``rmse_diff_points`` (other minus these,
    percentage points), ``nees_ratio`` (other / these) and ``p_within`` (the probability that
    two independent honest runs' NEES agree within ``factor``: :func:`sim.nees.ratio_within` of
    their ``nees_dof``). Totals: ``n``, ``rmse_within`` (``|diff| <= rmse_points``),
    ``nees_within`` (ratio within ``factor``) and ``nees_within_expected`` (the sum of
    ``p_within``: what two honest estimators would give).
    """
    objs: dict = {}
    tot = {"n": 0, "rmse_within": 0, "nees_within": 0, "nees_within_expected": 0.0}
    for name, seeds in runs.items():
        for seed, per in seeds.items():
            for obj, a in per.items():
                b = other.get(name, {}).get(seed, {}).get(obj)
                if not b or any(r.get(k) is None for r in (a, b)
                                for k in ("nees", "rmse_rel", "nees_dof")):
                    continue
                diff = 100.0 * (b["rmse_rel"] - a["rmse_rel"])
                ratio = b["nees"] / a["nees"]
                p = ratio_within(b["nees_dof"], a["nees_dof"], factor)
                objs.setdefault(name, {}).setdefault(seed, {})[obj] = {
                    "rmse_diff_points": diff, "nees_ratio": ratio, "p_within": p}
                tot["n"] += 1
                tot["rmse_within"] += abs(diff) <= rmse_points
                tot["nees_within"] += 1.0 / factor <= ratio <= factor
                tot["nees_within_expected"] += p
    return {"objects": objs, **tot, "rmse_points": rmse_points, "factor": factor}


def _rescore_kept(base: Path, names: list[str], seeds: list[int], args) -> dict:
    """:func:`rescore` of the complete kept runs ``base/NAME-seedN`` (those with a
    ``summary.json``) with the command's ``--rc``, ``--trend`` and ``--pass-bias``:
    ``{name: {seed: per-object scores}}``."""
    out: dict = {}
    for name in names:
        for seed in seeds:
            run_dir = base / f"{name}-seed{seed}"
            if (run_dir / "summary.json").is_file():
                sc, plan = prepare(ROOT / "scenarios" / f"{name}.toml", seed, args.pass_bias,
                                   args.direction_bias)
                out.setdefault(name, {})[str(seed)] = rescore(sc, plan, run_dir, args.rc,
                                                              args.trend)
    return out


def _rc_arg(text: str) -> str | float:
    if text in ("auto", "scenario"):
        return text
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected 'auto', 'scenario' or a number > 0; got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0; got {text!r}")
    return v


def rescore(sc, plan, run_dir: Path, rc, trend: str = "scenario", con: dict | None = None,
            draws: dict | None = None, rng: np.random.Generator | None = None,
            shared_seed: tuple[int, ...] = (2024,)) -> dict:
    """Score a kept run directory's fused profiles with the consistency noise ``rc``.

    Parameters
    ----------
    sc, plan : Scenario, RunPlan
        :func:`prepare` of the scenario file at the run's seed (the truth, the scenario's rc and
        trend, and its ``fusion.pass_bias``: whether the sigma considers each vehicle's pass
        bias, ``sim.evaluate``, from each source's bias information rebuilt from
        ``observations.csv``, :func:`considered`; the prior does not enter it).
    run_dir : Path
        ``profiles/OBJECT_fused.h5`` and ``summary.json`` of the run.
    rc : "auto", "scenario" or float
    trend : "scenario" or one of fusion.TREND_KINDS
    con : dict, optional
        :func:`considered` of the run's ``observations.csv`` (:func:`_source_rows`), where the
        caller has it; None: read here.
    draws : dict, optional
        Filled with object id -> :func:`sim.evaluate.honest_draws` of its scored profile (what
        an honest estimator would score): ``"independent"``, drawn from ``rng`` (required with
        it), and ``"shared"``, from a generator seeded by ``shared_seed`` and the object's id
        alone, the same in every seed of the scenario (its dominant modes repeated).

    Returns
    -------
    dict
        Object id -> the :data:`SCORE_KEYS` scores, ``observations``, the ``rc`` and ``trend``
        used (with ``trend_coef``, the trend's coefficients, where there is one).
    """
    if draws is not None and rng is None:
        raise ValueError("rescore: draws needs rng")
    setting = sc.fusion.rc if rc == "scenario" else rc
    trend = sc.fusion.trend if trend == "scenario" else trend
    summary = json.loads((run_dir / "summary.json").read_text())
    if con is None:
        con = considered(plan, _source_rows(run_dir / "observations.csv"))
    per = {}
    dfrac = direction_frac(plan) if plan.fusion.direction_bias != "none" else None
    for oid, name in plan.profiled.items():
        f = run_dir / "profiles" / f"{name}_fused.h5"
        if not f.exists():
            continue
        prof, _ = load_profile(f)
        rec: dict = {"observations": summary["objects"].get(name, {}).get("observations"),
                     "trend": trend}
        info = {v.name: con["info"][(v.name, oid)] for v in plan.vehicles
                if (v.name, oid) in con["info"]}
        use = float(RC_AUTO_START) if setting == "auto" else float(setting)
        prof = replace_prior(prof, use, trend=trend)
        try:
            if setting == "auto":  # as sim.consistency.learn_rc: keeps the start rc on failure
                use = float(choose_rc(prof).rc)
                prof = replace_prior(prof, use)
            dinfo = {v.name: con["dinfo"][(v.name, oid)] for v in plan.vehicles
                     if (v.name, oid) in con["dinfo"]}
            sources = pass_bias_sources(info, "fused") + direction_sources(dinfo, "fused")
            est = consider_bias(prof, prof.estimate(), sources)
        except FusionError as exc:
            rec.update(rc=use, error=str(exc))
            per[name] = rec
            continue
        truth = plan.field.by_id(oid).shape.true_area
        score = score_profile(prof, est, truth, sources=sources)
        if draws is not None:
            ind, shared = honest_draws(prof, est, truth, sources,
                                       [rng, np.random.default_rng([*shared_seed, int(oid)])])
            draws[name] = {"independent": ind, "shared": shared}
        rec.update({k: v for k, v in score.to_dict().items() if k in SCORE_KEYS})
        rec["rc"] = use
        if plan.fusion.pass_bias != "none":
            rec["pass_bias_sd"] = con["sd_median"][oid]
        if dfrac is not None:
            rec["direction_frac"] = dfrac[oid]
        if est.trend_coef is not None:
            rec["trend_coef"] = [float(v) for v in est.trend_coef]
        per[name] = rec
    return per


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="40 s runs, seed 1")
    ap.add_argument("--seeds", type=int, nargs="+", default=None)
    ap.add_argument("--duration", type=float, default=None, help="override the durations (s)")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--out", type=Path, default=None, help="keep the run directories here")
    ap.add_argument("--from", dest="source", type=Path, default=None,
                    help="score the run directories kept in DIR instead of running")
    ap.add_argument("--rc", type=_rc_arg, default="scenario",
                    help="auto, scenario (default) or a number: the rc to score with")
    ap.add_argument("--trend", choices=("scenario", *TREND_KINDS), default="scenario",
                    help="the prior's trend to score with: scenario (default), "
                    + ", ".join(TREND_KINDS))
    ap.add_argument("--pass-bias", choices=("scenario", "none", "calibrated"),
                    default="scenario", help="consider each vehicle's pass bias in the sigma: "
                    "scenario (default), none, calibrated")
    ap.add_argument("--direction-bias", choices=("scenario", "none", "calibrated"),
                    default="scenario", help="consider the part of each view's variance one "
                    "direction repeats in the sigma: scenario (default), none, calibrated")
    ap.add_argument("--sensing", choices=("windows", "full_frame", "analytic"), default=None,
                    help="sensing mode of the runs started (default: the scenarios')")
    ap.add_argument("--against", type=Path, default=None,
                    help="also score the kept run directories in DIR the same way and compare "
                    "them per object with these (e.g. analytic against rendered runs)")
    args = ap.parse_args(argv)
    for flag, d in (("--from", args.source), ("--against", args.against)):
        if d is not None and not d.is_dir():
            ap.error(f"{flag} {d}: not a directory of kept runs")
    seeds = args.seeds or ([1] if args.quick else [1, 2, 3])
    duration = args.duration if args.duration is not None else (40.0 if args.quick else None)
    base = args.source or args.out or Path(tempfile.mkdtemp(prefix="bench_fidelity-"))
    missing = []
    runs: dict = {}
    pooled: dict = {}
    z_all: dict[tuple[str, str], list[tuple[float, float]]] = defaultdict(list)
    src_all: dict[tuple[str, str], list[dict]] = defaultdict(list)
    #: (kind, camera) -> (scenario, vehicle, object) -> per run, its (v, s, true px) arrays
    model_src: dict[tuple[str, str], dict] = defaultdict(dict)
    z_by: dict = {}
    t0 = time.perf_counter()
    for name in args.scenarios:
        path = ROOT / "scenarios" / f"{name}.toml"
        cams = camera_labels(load_scenario(path))
        objs_all: list[dict] = []
        names_all: list[str] = []
        draws_all: list[dict | None] = []
        z_sc: dict[tuple[str, str], list[tuple[float, float]]] = defaultdict(list)
        for seed in seeds:
            out = base / f"{name}-seed{seed}"
            if args.source is not None:
                done = out / "summary.json"
                if not (done.is_file() and json.loads(done.read_text()).get("complete")):
                    missing.append(out.name)
                    continue
            else:
                run_scenario(path, out=out, seed=seed, duration=duration, save_frames=False,
                             sensing=args.sensing)
            sc, plan = prepare(path, seed, args.pass_bias, args.direction_bias)
            srows = _source_rows(out / "observations.csv")  # the run's CSV, read once
            con = considered(plan, srows)
            run_draws: dict = {}
            k_sc = SCENARIOS.index(name) if name in SCENARIOS else len(SCENARIOS)
            per = rescore(sc, plan, out, args.rc, args.trend, con, run_draws,
                          np.random.default_rng([2024, k_sc, seed]), (2025, k_sc))
            objs_all.extend(per.values())
            names_all.extend(per)
            draws_all.extend(run_draws.get(k) for k in per)
            # analytic: the CSV's pixel area is the true one, and each run draws its own pass
            # biases; rendered: the measured one, and a source's bias is its place's and pass's,
            # the same in every seed
            analytic = json.loads((out / "scenario.resolved.json").read_text()).get(
                "sensing") == "analytic"
            rows = _residuals(srows, analytic)
            for (veh, obj), r in srows.items():
                s = con["s"].get((veh, obj), np.zeros_like(r["t"]))
                src_key = (name, seed, veh, obj) if analytic else (name, veh, obj)
                model_src[(r["kind"], cams.get(veh, veh))].setdefault(src_key, []).append(
                    (r["r"] / r["t"] ** 2, s, _true_px(r, analytic)))
            for key, src in _sources(rows, cams, con["sd"]).items():
                src_all[key].extend(src)
            runs.setdefault(name, {})[str(seed)] = per
            for key, z in _zscores(rows, cams).items():
                z_sc[key].extend(z)
                z_all[key].extend(z)
            if not args.json:
                for obj, r in per.items():
                    if "error" in r:
                        print(f"{name:<14} seed {seed} {obj:<12} error {r['error']}", flush=True)
                        continue
                    print(f"{name:<14} seed {seed} {obj:<12} " + " ".join(
                        f"{k} {r[k]:.3f}" if isinstance(r[k], float) else f"{k} {r[k]}"
                        for k in ("rmse_rel", "within_2sigma", "nees", "nees_p", "coverage", "rc")),
                        flush=True)
        pooled[name] = pool(objs_all, names_all, draws_all)
        z_by[name] = {f"{k}/{c}": _stats(z) for (k, c), z in sorted(z_sc.items())}
    zscores = {f"{k}/{c}": _stats(z) for (k, c), z in sorted(z_all.items())}
    for (k, c), per in sorted(model_src.items()):  # seeded: the same runs give the same ranges
        if f"{k}/{c}" in zscores:
            zscores[f"{k}/{c}"]["honest"] = honest_zscores(list(per.values()),
                                                           np.random.default_rng(2024))
    result = {
        "runs": runs, "pooled": pooled, "honest_targets": honest_targets(runs, pooled),
        **({} if args.against is None else {"agreement": agreement(
            runs, _rescore_kept(args.against, list(runs), seeds, args))}),
        "zscore_sd": {key: st["sd"] for key, st in zscores.items()},
        "zscores": zscores,
        "zscores_by_scenario": z_by,
        "sources": {f"{k}/{c}": _source_summary(v) for (k, c), v in sorted(src_all.items())},
        "config": {"seeds": seeds, "duration_s": duration, "quick": args.quick,
                   "rc": args.rc, "trend": args.trend, "pass_bias": args.pass_bias,
                   "direction_bias": args.direction_bias,
                   "sensing": args.sensing,
                   "wall_s": time.perf_counter() - t0,
                   "run_dirs": str(base),
                   "from": args.source is not None, "missing": missing},
    }
    if not args.json:
        for name, p in pooled.items():
            print(f"pooled {name}: {p}")
        for key, st in result["zscores"].items():
            print(f"z {key}: {st}")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
