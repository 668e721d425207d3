"""Structure of the area observations' errors: white against systematic, and what it does.

Three measurements (issue 12, the correlated part of the observation error):

``calib``
    In calibration: each rendered view (``sensors.calibration.render_views`` with ``draws``
    noise draws of the same radiance) gives the white part of its error (the variance across
    draws) and its systematic part (the rest of the calibrated variance: what repeats in every
    frame of one geometry). Per kind and camera: ``white_frac`` = mean white variance / mean
    calibrated variance, ``sys_frac`` = (mean squared error of the view means - white/draws)
    / mean calibrated variance. With ``--jitter-px P`` every draw after the first is rendered
    again with the image shifted by up to P pixels: what still repeats (``sys_frac``, and its
    sd relative to the area, ``slow_sd_rel``) is the part a pass's next frame shares.
``runs``
    In kept run directories (``observations.csv`` with ``true_area_m2``): per object and camera,
    the per-object mean bias (relative and in z) and the autocorrelation of the relative error
    against time lag.
``replay``
    Each kept run's fused observations are fused again into fresh profiles exactly as the
    central reference does (``sim.reference.CentralFusion``: the plan's mesh, rc, rc scaling,
    trend and observation method; one batch per vehicle and object in order of first
    observation), first with the recorded variances (which must give the run's fused scores
    back), then with the windowed variance model of :func:`windowed_variance` (one systematic
    fraction for all, ``--sys-frac``, or per kind and camera from a jitter calibration,
    ``--calib``: variant ``syscal``), and scored by ``sim.evaluate.score_profile`` with the
    scenario's rc and with ``rc = "auto"``. With ``--calib`` every variant is also scored with
    the persistent relative bias ``slow_sd_rel`` added to the node variances (``*_floor``,
    :func:`object_floor`).

Usage::

    python benchmarks/bench_error_structure.py calib [--views N] [--draws K] [--jitter-px P]
                                                     [--seed S] [--json]
    python benchmarks/bench_error_structure.py runs DIR [--json]
    python benchmarks/bench_error_structure.py replay DIR [--sys-frac [F ...]]
                                                     [--calib CALIB.json] [--json]

``DIR`` holds ``SCENARIO-seedN`` run directories (``bench_fidelity.py --out DIR``). With
``--json`` the last line printed is one JSON object of the figures.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))  # bench_fidelity, also when loaded by path

from bench_fidelity import camera_labels, pool  # noqa: E402  (this folder)

from fusion import FusionError, choose_rc, replace_prior  # noqa: E402
from fusion.shared_error import window_inflated_variance  # noqa: E402
from sim.evaluate import score_profile  # noqa: E402
from sim.plan import check_scenario  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.scenario.settings import RC_AUTO_START  # noqa: E402

SCORES = ("rmse_rel", "within_2sigma", "nees", "coverage", "nodes_scored")
LAGS_S = (0.2, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0)


# ------------------------------------------------------------------------------ calibration
def calib(views: int, draws: int, seed: int, jitter_px: float = 0.0) -> dict:
    """White and systematic parts of the calibrated variance, per kind and camera."""
    from sensors.calibration import render_views
    from sensors.camera import CameraModel
    from sim.calibrate import AIR, GROUND, area_model_for, targets

    out = {}
    for f_mm, sampling in ((12.0, AIR), (8.0, AIR), (6.0, GROUND)):
        cam = CameraModel.from_physical(f_mm * 1e-3)
        model = area_model_for(cam)
        for t in targets(np.random.default_rng(seed)):
            cs = render_views(t, cam, views, np.random.default_rng([seed, 31337]), sampling,
                              seed=seed, draws=draws, jitter_px=jitter_px)
            if len(cs) == 0:
                continue
            c = cs.columns
            area = np.empty(len(cs))
            var = np.empty(len(cs))
            for i in range(len(cs)):
                x = cs.inputs(i)
                area[i] = model.evaluate(t.kind, x)[0]
                var[i] = model.covariance(t.kind, x)
            err = area - c["true_area_m2"]
            rel = err / c["true_area_m2"]
            w_var, s_sq, s_rel, r_mean, n_views = [], [], [], [], 0
            for v in np.unique(c["view"]):
                sel = c["view"] == v
                if sel.sum() < 2:
                    continue
                n_views += 1
                w_var.append(float(np.var(err[sel], ddof=1)))
                s_sq.append(float(np.mean(err[sel]) ** 2 - np.var(err[sel], ddof=1) / sel.sum()))
                s_rel.append(float(np.mean(rel[sel]) ** 2
                                   - np.var(rel[sel], ddof=1) / sel.sum()))
                r_mean.append(float(np.mean(var[sel])))
            if n_views < 3:
                continue
            r = float(np.mean(r_mean))
            out[f"{t.kind}/xcd_x710cr_{f_mm:g}mm"] = {
                "views": n_views, "draws": draws, "rows": len(cs),
                "white_frac": float(np.mean(w_var)) / r,
                "sys_frac": float(np.mean(s_sq)) / r,
                "white_sd_rel": float(np.sqrt(np.mean(w_var)) / np.mean(c["true_area_m2"])),
                "total_sd_rel": float(np.std(rel)),
                "z_sd": float(np.std(err / np.sqrt(var))),
                # sd of the views' repeating relative error (unbiased: less the draws' spread)
                "slow_sd_rel": float(math.sqrt(max(np.mean(s_rel), 0.0))),
            }
            print(f"{t.kind:9s} {f_mm:4g} mm: {n_views} views x {draws}: white "
                  f"{out[f'{t.kind}/xcd_x710cr_{f_mm:g}mm']['white_frac']:.3f}, systematic "
                  f"{out[f'{t.kind}/xcd_x710cr_{f_mm:g}mm']['sys_frac']:.3f} of the calibrated "
                  "variance", flush=True)
    return out


# ------------------------------------------------------------------------------ run errors
def read_fused(obs_csv: Path) -> list[dict]:
    """The fused rows of ``observations.csv`` (numbers as floats), file order."""
    rows = []
    with obs_csv.open() as fh:
        for r in csv.DictReader(fh):
            if r["fused"] != "1":
                continue
            rows.append({"vehicle": r["vehicle"], "object": r["object"], "kind": r["kind"],
                         "t": float(r["t_trigger"]), "frame": int(r["frame_seq"]),
                         "area": float(r["area_m2"]), "var": float(r["variance_m4"]),
                         "truth": float(r["true_area_m2"]),
                         "d": (float(r["dir_x"]), float(r["dir_y"]), float(r["dir_z"]))})
    return rows


def autocorr(t: np.ndarray, e: np.ndarray, lags: tuple[float, ...] = LAGS_S,
             tol: float = 0.5) -> dict[float, float | None]:
    """Autocorrelation of ``e`` (mean removed) at time lags (pairs within ``tol`` of each lag,
    relative; None with fewer than 20 pairs)."""
    e = e - e.mean()
    v = float(np.mean(e * e))
    out: dict[float, float | None] = {}
    for lag in lags:
        lo, hi = lag * (1 - tol / 2), lag * (1 + tol / 2)
        i0 = np.searchsorted(t, t + lo)
        i1 = np.searchsorted(t, t + hi)
        num, n = 0.0, 0
        for i in range(len(t)):
            if i1[i] > i0[i]:
                num += float(np.sum(e[i] * e[i0[i]:i1[i]]))
                n += int(i1[i] - i0[i])
        out[lag] = num / n / v if n >= 20 and v > 0 else None
    return out


def run_errors(run_dir: Path) -> dict:
    """Per object and camera: n, relative bias, z mean and sd, autocorrelation by lag."""
    sc = load_scenario(ROOT / "scenarios" / f"{run_dir.name.rsplit('-seed', 1)[0]}.toml")
    cams = camera_labels(sc)
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in read_fused(run_dir / "observations.csv"):
        groups[(r["object"], cams.get(r["vehicle"], r["vehicle"]))].append(r)
    out = {}
    for (obj, cam), rows in sorted(groups.items()):
        if len(rows) < 30:
            continue
        rows.sort(key=lambda r: r["t"])
        t = np.array([r["t"] for r in rows])
        rel = np.array([(r["area"] - r["truth"]) / r["truth"] for r in rows])
        z = np.array([(r["area"] - r["truth"]) / math.sqrt(r["var"]) for r in rows])
        out[f"{obj}/{cam}"] = {"n": len(rows), "bias_rel": float(rel.mean()),
                               "sd_rel": float(rel.std()), "z_mean": float(z.mean()),
                               "z_sd": float(z.std()),
                               "acf": {f"{k:g}": v for k, v in autocorr(t, rel).items()}}
    return out


# ------------------------------------------------------------------------------ replay
def windowed_variance(rows: list[dict], sys_frac, cell_of) -> np.ndarray:
    """The rows' variances inflated (:func:`fusion.shared_error.window_inflated_variance`) for
    a systematic fraction ``sys_frac`` shared by each window: the same vehicle (camera), object
    and mesh cell (``cell_of(direction)``: the geometry a systematic error belongs to).

    Returns
    -------
    (n,) float
    """
    keys = [(r["vehicle"], r["object"], cell_of(r["d"])) for r in rows]
    return window_inflated_variance([r["var"] for r in rows], sys_frac, keys)


def _score(prof, truth, rc, floor_rel: float = 0.0) -> tuple[dict, dict]:
    """Scores of ``prof`` (rc ``"scenario"``: as it is; ``"auto"``: learnt as a run does),
    and the same with a relative error floor: node variance + ``(floor_rel * mean)^2``."""
    if rc == "auto":
        prof = replace_prior(prof, float(RC_AUTO_START))
        prof = replace_prior(prof, float(choose_rc(prof).rc))
    est = prof.estimate()
    res = []
    for e in (est, dataclasses.replace(est, var=est.var + (floor_rel * est.mean) ** 2)):
        s = score_profile(prof, e, truth).to_dict()
        out = {k: s[k] for k in SCORES}
        out["rc"] = float(np.mean(prof.model.rc))
        res.append(out)
    return res[0], res[1]


def object_floor(rows: list[dict], R: np.ndarray, cams: dict[str, str], floors: dict[str, float],
                 obj: str) -> float:
    """Relative bias sd of an object's fused profile: cameras' persistent relative biases
    ``b_c`` (``floors["kind/camera"]``), independent, weighted by their information shares
    ``p_c``: ``sqrt(sum p_c^2 b_c^2)``."""
    info: dict[str, float] = defaultdict(float)
    kind = ""
    for r, v in zip(rows, R, strict=True):
        if r["object"] == obj:
            kind = r["kind"]
            info[cams.get(r["vehicle"], r["vehicle"])] += 1.0 / v
    tot = sum(info.values())
    return math.sqrt(sum((i / tot) ** 2 * floors.get(f"{kind}/{c}", 0.0) ** 2
                         for c, i in info.items()))


def replay_run(run_dir: Path, sys_fracs: tuple[float, ...],
               floors: dict[str, float] | None = None,
               sys_table: dict[str, float] | None = None) -> dict:
    """Replay a kept run's fused observations into fresh central profiles and score them.

    Returns object -> {"run": the run's summary scores, "white": replay with the recorded
    variances (scenario rc), "white_auto", and per sys_frac ``f"sys{f:g}"`` / ``..._auto``}.
    """
    from fusion.profile import AngularProfile

    name, seed = run_dir.name.rsplit("-seed", 1)
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml").replaced(seed=int(seed))
    plan = check_scenario(sc)
    cams = camera_labels(sc)
    fz = plan.fusion
    template = AngularProfile(plan.mesh, 1, rc=fz.rc, rc_scaling=fz.rc_scaling, trend=fz.trend)
    summary = json.loads((run_dir / "summary.json").read_text())
    rows = read_fused(run_dir / "observations.csv")
    mesh = plan.mesh

    cells = mesh.locate(np.array([r["d"] for r in rows]))[0]
    cell_at = {r["d"]: int(c) for r, c in zip(rows, cells, strict=True)}

    def cell_of(d):
        return cell_at[d]

    variants: dict[str, np.ndarray] = {"white": np.array([r["var"] for r in rows])}
    for f in sys_fracs:
        variants[f"sys{f:g}"] = windowed_variance(rows, f, cell_of)
    if sys_table:  # per kind and camera, from the jitter calibration
        f = np.array([sys_table.get(f"{r['kind']}/{cams.get(r['vehicle'])}", 0.0) for r in rows])
        variants["syscal"] = windowed_variance(rows, f, cell_of)
    by_name = {v: k for k, v in plan.profiled.items()}
    order: list[tuple[str, str]] = []
    for r in rows:
        k = (r["vehicle"], r["object"])
        if k not in order:
            order.append(k)
    out: dict = {}
    for obj in sorted({r["object"] for r in rows}):
        if obj not in by_name:
            continue
        truth = plan.field.by_id(by_name[obj]).shape.true_area
        rec = {"run": {k: summary["objects"][obj].get(k) for k in SCORES}}
        for label, R in variants.items():
            prof = template.copy()
            for veh, o in order:
                if o != obj:
                    continue
                idx = [i for i, r in enumerate(rows) if r["vehicle"] == veh and r["object"] == o]
                d = np.array([rows[i]["d"] for i in idx])
                z = np.array([rows[i]["area"] for i in idx])
                prof.observe(d, z, R[idx], method=fz.observation)
            fl = object_floor(rows, R, cams, floors or {}, obj)
            for rc in ("scenario", "auto"):
                key = label if rc == "scenario" else f"{label}_auto"
                try:
                    rec[key], with_floor = _score(prof, truth, rc, fl)
                    if floors:
                        rec[f"{key}_floor"] = with_floor
                        rec[f"{key}_floor"]["floor_rel"] = fl
                except FusionError as exc:
                    rec[key] = {"error": str(exc)}
        out[obj] = rec
    return out


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and 0.0 <= v < 1.0):
        raise argparse.ArgumentTypeError(f"expected a number 0 <= F < 1; got {text!r}")
    return v


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("calib")
    c.add_argument("--views", type=int, default=40)
    c.add_argument("--draws", type=int, default=4)
    c.add_argument("--seed", type=int, default=424242)
    c.add_argument("--jitter-px", type=float, default=0.0,
                   help="shift the image by up to this many pixels between draws")
    for name in ("runs", "replay"):
        s = sub.add_parser(name)
        s.add_argument("dir", type=Path)
        if name == "replay":
            s.add_argument("--sys-frac", type=_fraction, nargs="*", default=[0.9])
            s.add_argument("--calib", type=Path, default=None,
                           help="output of 'calib --jitter-px P --json' (its last line): per "
                                "kind/camera the fraction of the error that survives a new "
                                "frame (variant 'syscal': windows of a mesh cell) and its sd "
                                "'slow_sd_rel' (variants '*_floor': a persistent bias)")
    for s in sub.choices.values():
        s.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.cmd == "calib":
        res = calib(a.views, a.draws, a.seed, a.jitter_px)
    else:
        dirs = sorted(p for p in a.dir.iterdir() if (p / "observations.csv").exists())
        if not dirs:
            ap.error(f"no run directories with observations.csv under {a.dir}")
        if a.cmd == "runs":
            res = {p.name: run_errors(p) for p in dirs}
            for run, objs in res.items():
                for k, v in objs.items():
                    acf = " ".join("-" if x is None else f"{x:+.2f}" for x in v["acf"].values())
                    print(f"{run:22s} {k:32s} n {v['n']:5d} bias {100 * v['bias_rel']:+.2f} % "
                          f"z {v['z_mean']:+.2f} / {v['z_sd']:.2f}  acf {acf}")
        else:
            res = {"runs": {}, "pooled": {}}
            floors = sys_table = None
            if a.calib is not None:  # the jitter calibration: what survives a new frame
                try:
                    cal = json.loads(a.calib.read_text().strip().splitlines()[-1])
                    floors = {k: float(v["slow_sd_rel"]) for k, v in cal.items()}
                    sys_table = {k: min(max(float(v["sys_frac"]) / (float(v["sys_frac"])
                                                                    + float(v["white_frac"])),
                                            0.0), 0.95) for k, v in cal.items()}
                except (OSError, ValueError, IndexError, KeyError, TypeError, AttributeError,
                        ZeroDivisionError) as exc:
                    ap.error(f"--calib {a.calib}: expected the last line of 'calib --json' "
                             f"(per kind/camera sys_frac, white_frac, slow_sd_rel): {exc!r}")
            for p in dirs:
                r = replay_run(p, tuple(a.sys_frac), floors, sys_table)
                res["runs"][p.name] = r
                for obj, rec in r.items():
                    print(p.name, obj, " ".join(
                        f"{k}: {v.get('within_2sigma', float('nan')):.3f}/"
                        f"{v.get('nees', float('nan')):.2f}"
                        for k, v in rec.items() if v.get("nees") is not None), flush=True)
            scen: dict = defaultdict(lambda: defaultdict(list))
            for run, objs in res["runs"].items():
                for rec in objs.values():
                    for k, v in rec.items():
                        scen[run.rsplit("-seed", 1)[0]][k].append(v)
            res["pooled"] = {s: {k: pool(v) for k, v in d.items()} for s, d in scen.items()}
            for s, d in res["pooled"].items():
                print(s, " ".join(f"{k}: {v['within_2sigma']:.3f}/{v['nees']:.2f}"
                                  for k, v in d.items() if v["nees"] is not None))
    if a.json:
        print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
