"""Area-model calibration of the project's cameras, and the lookup of their calibration files.

:func:`calibrate_camera` builds one calibration target per profiled kind (square, cylinder,
vehicle of :mod:`sim.world`, at a place and yaw no scenario uses, on the field's ground), renders
two disjoint sets of views through :func:`sensors.calibration.render_views` (the *fit* set with
seeds ``seed`` and the *held-out* set with seed ``seed + 1``, other views, lights, exposures and
noise), fits each kind's parameters on the fit set and checks the standardised residuals of the
held-out set by decile of pixel area (:func:`sensors.calibration.zscore_table`).

:func:`measure_pass_bias` measures each kind's pass-level relative bias (simulated passes: one
operating point each, the azimuth free, :func:`pass_sampling`; the statistic
:func:`pass_bias_statistic`) and :func:`write_pass_bias` adds it to a calibration file as
``kinds.<kind>.pass_bias`` (``angprof calibrate --pass-bias``).

:func:`measure_direction_share` measures, over the same kind of simulated passes
(:func:`simulated_passes`) with every view rendered twice, the share of each kind's view
variance that one direction keeps (:func:`direction_share_statistic`), written as
``kinds.<kind>.direction`` (``angprof calibrate --direction``).

:func:`area_model_for` finds the calibration file of a camera in ``assets/calibration/``.
"""

from __future__ import annotations

import csv
import itertools
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from sensors.calibration import (
    COLUMNS,
    CalibrationSet,
    CalibrationTarget,
    ViewSampling,
    fit_kind,
    in_domain,
    model_columns,
    render_views,
    zscore_table,
    zscores,
)
from sensors.camera import CameraModel
from sensors.errors import SensorValueError
from sensors.obsmodel import (
    AreaModel,
    CameraRecord,
    DirectionShare,
    PassBias,
    PassBiasSize,
    find_model,
    sun_relative_azimuth_deg,
)
from sim.errors import SimError
from sim.world import (
    ASSETS_DIR,
    FenceLine,
    Field,
    Ground,
    PatternedCylinder,
    PlacedObject,
    Shed,
    Tree,
    UtilityVehicle,
    WaterTank,
    WhiteSquare,
)

CALIBRATION_DIR = ASSETS_DIR / "calibration"
KINDS = ("square", "cylinder", "vehicle")
#: Where the calibration objects stand (no scenario places a profiled object there).
CALIBRATION_SITE = (731.0, -587.0)
#: The model's domain per kind: smallest pixel area and mean width 2 A / P (pixels). Below
#: them the morphological opening takes whole parts (a vehicle under ~350 px, i.e. ~30 px long,
#: loses its tyres and pillars: up to 30 % of its area) and a flat square seen edge-on is a
#: sliver without interior; such blobs are not fused.
DOMAIN = {"square": (60.0, 4.0), "cylinder": (100.0, 4.0), "vehicle": (350.0, 4.0)}
#: Shutter range of every camera's calibration: the shipped scenarios use 0.5 and 1 ms.
SHUTTER_S = (0.45e-3, 1.3e-3)
#: Views of a UAV camera: from above (10..75 deg elevation), rolled 1..16 deg about the optical
#: axis as the scenarios' lateral UAV cameras are (their frames: |roll| 1-16 deg, 5-95 % 4-12
#: deg, with the aircraft's pitch and bank; a level camera's pixel-aligned vertical outlines
#: would make the calibration's errors larger than the runs').
#: Every view at its own phase of the grass texture (``site_tile_m``): the bias correction is
#: then a random place's, as each object of a run stands at its own.
AIR = ViewSampling(elevation_deg=(10.0, 75.0), shutter_s=SHUTTER_S, roll_deg=(1.0, 16.0),
                   site_tile_m=Ground().tile_m)
#: Views of a UGV camera: from a mast 1.0..2.0 m above the ground (the scenarios' UGV cameras
#: stand 1.25 and 1.5 m high), so below the cylinder's lid and mostly above the vehicle's
#: centre, as in a run; closer; level (a UGV's camera on level ground does not roll: 0 in every
#: scenario's frames).
GROUND = ViewSampling(size_px=(10.0, 200.0), range_m=(6.0, 250.0), shutter_s=SHUTTER_S,
                      camera_height_m=(1.0, 2.0), site_tile_m=Ground().tile_m)


def area_model_for(camera: CameraModel, directory: Path | None = None) -> AreaModel:
    """The calibrated area model of ``camera`` (``assets/calibration/area_*.json``)."""
    return find_model(directory or CALIBRATION_DIR, camera)


def file_name(camera: CameraModel) -> str:
    """``area_<name>_<focal length>mm.json``."""
    return f"area_{camera.name}_{camera.focal_length_m * 1e3:g}mm.json"


#: Clutter round the calibration object, as the scenarios' fields have it: kept this far from the
#: object (the scenarios' ``keep_clear``, 60 m) and within the outer radius (m; the UAV views'
#: longest range).
CLUTTER_RING_M = (60.0, 400.0)
#: Clutter per calibration target at paper_field's density (30 trees, 2 sheds, 2 tanks and 4
#: fence lines per km^2) over the ring's 0.49 km^2. A denser ring (24 trees, 3 fences, a shed
#: and a tank within 60-140 m) made the UGV camera's vehicle variance swallow the views with a
#: shed, a tank or a shaded crown right behind the vehicle, which the dark/neutral part rule
#: takes in: held-out area RMSE 22 %, in-run z sd 0.25-0.44.
CLUTTER_COUNTS = {"tree": 15, "fence": 2, "shed": 1, "tank": 1}


def calibration_clutter(rng: np.random.Generator, first_id: int = 1000,
                        site: tuple[float, float] = CALIBRATION_SITE) -> list[PlacedObject]:
    """Trees, fences, a shed and a tank at random places in :data:`CLUTTER_RING_M` round
    ``site`` (east, north, m; default :data:`CALIBRATION_SITE`).

    A UGV's camera sees them behind the object (a tree's dark crown next to the vehicle's glass
    is what its dark-part rule must not take in), a UAV's camera mostly sees the ground.
    """
    out = []
    for kind, count in CLUTTER_COUNTS.items():
        for _ in range(count):
            r = math.sqrt(rng.uniform(CLUTTER_RING_M[0] ** 2, CLUTTER_RING_M[1] ** 2))
            a = rng.uniform(0, 2 * math.pi)
            xy = (site[0] + r * math.cos(a), site[1] + r * math.sin(a))
            if kind == "tree":
                shape = Tree(height=float(rng.uniform(6.0, 12.0)),
                             canopy_radius=float(rng.uniform(2.0, 4.0)),
                             seed=int(rng.integers(1 << 30)))
            elif kind == "fence":
                shape = FenceLine(length=float(rng.uniform(40.0, 100.0)))
            else:
                shape = Shed() if kind == "shed" else WaterTank()
            oid = first_id + len(out)
            out.append(PlacedObject(oid, shape, (*xy, 0.0), float(rng.uniform(0, 2 * math.pi)),
                                    f"calibration_{kind}_{oid}"))
    return out


def clutter_record() -> dict:
    """The calibration scenes' clutter, as recorded in a calibration file's diagnostics."""
    return {"ring_m": list(CLUTTER_RING_M), "counts": dict(CLUTTER_COUNTS),
            "views_with_clutter_in_front": "skipped"}


def targets(rng: np.random.Generator, clutter: bool = True,
            site: tuple[float, float] = CALIBRATION_SITE) -> list[CalibrationTarget]:
    """One target per profiled kind at ``site`` (default :data:`CALIBRATION_SITE`), random yaw,
    with clutter round it (:func:`calibration_clutter`; ``clutter=False``: the object and the
    ground only)."""
    out = []
    for i, kind in enumerate((WhiteSquare(), PatternedCylinder(), UtilityVehicle())):
        yaw = float(rng.uniform(0, 2 * math.pi))
        obj = PlacedObject(20 + i, kind, (*site, 0.0), yaw, f"calibration_{kind.kind}")
        others = tuple(calibration_clutter(rng, site=site)) if clutter else ()
        field = Field((obj, *others), ground=Ground(), ground_id=1)
        out.append(CalibrationTarget(kind.kind, tuple(field.render_items()), obj.known_object(),
                                     kind.true_area, ground_id=field.ground_id))
    return out


def calibrate_camera(camera: CameraModel, views: int, seed: int, out_dir: Path,
                     sampling: ViewSampling | None = None, ctx=None,
                     progress=None) -> tuple[AreaModel, dict[str, dict[str, CalibrationSet]]]:
    """Calibrate one camera; write ``<file_name>``, its rows (CSV) and a residual PNG.

    Parameters
    ----------
    camera : CameraModel
    views : int
        Views rendered per kind for each of the fit and held-out sets.
    seed : int
        Fit set seed (held out: ``seed + 1``).
    out_dir : Path
        Where the calibration file, ``<stem>_rows.csv`` and ``<stem>_zscores.png`` go.
    sampling : ViewSampling, optional
    ctx : moderngl.Context, optional
    progress : callable, optional
        Called with a line of text after each kind.

    Returns
    -------
    model : AreaModel
    sets : dict
        ``sets[kind]["fit" | "held_out"]``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    sets: dict[str, dict[str, CalibrationSet]] = {}
    tg = targets(np.random.default_rng(seed))
    for role, s in (("fit", seed), ("held_out", seed + 1)):
        rng = np.random.default_rng([s, 7919])
        for t in tg:
            cs = render_views(t, camera, views, rng, sampling, seed=s, ctx=ctx)
            sets.setdefault(t.kind, {})[role] = cs
            if progress:
                progress(f"{camera.name} {camera.focal_length_m * 1e3:g} mm {t.kind} {role}: "
                         f"{len(cs)} observations of {cs.rendered} views")
    model = fit_sets(camera, sets, {"views_per_kind": views, "seeds": [seed, seed + 1],
                                    "sampling": _sampling_dict(sampling),
                                    "clutter": clutter_record()})
    stem = Path(file_name(camera)).stem
    model.save(out_dir / file_name(camera))
    _write_rows(out_dir / f"{stem}_rows.csv", sets)
    plot_residuals(model, sets, out_dir / f"{stem}_zscores.png")
    return model, sets


def fit_sets(camera: CameraModel, sets: dict[str, dict[str, CalibrationSet]],
             info: dict | None = None) -> AreaModel:
    """Fit every kind on its ``"fit"`` set and check it on its ``"held_out"`` set.

    Returns the model with its diagnostics (``info`` added to them).
    """
    ident = AreaModel.identity(camera, KINDS)
    params, report = {}, {}
    for kind in KINDS:
        p, rep = fit_kind(ident, sets[kind]["fit"], min_pixel_area=DOMAIN[kind][0],
                          min_width_px=DOMAIN[kind][1])
        params[kind] = p
        report[kind] = {"fit": rep}
    model = AreaModel(CameraRecord.of(camera), params)
    for kind in KINDS:
        report[kind]["held_out"] = zscore_table(model, sets[kind]["held_out"])
        report[kind]["fit_zscores"] = zscore_table(model, sets[kind]["fit"])
        report[kind]["uncorrected_rel_bias"] = _raw_bias(sets[kind]["held_out"], ident, kind)
    model.diagnostics.update({
        "generated_by": "angprof calibrate", **(info or {}),
        "site_enu": list(CALIBRATION_SITE),
        "domain": {k: {"min_pixel_area": v[0], "min_width_px": v[1]} for k, v in DOMAIN.items()},
        "kinds": report, "held_out_ok": all(report[k]["held_out"]["ok"] for k in KINDS),
    })
    return model


def rows_camera(path: Path) -> CameraModel:
    """The camera whose calibration wrote the rows file ``path``, from its name
    ``area_xcd_x710cr_<f>mm_rows.csv`` (:func:`calibrate_camera`).

    Raises
    ------
    SimError
        The name is not of that form.
    """
    m = re.fullmatch(r"area_xcd_x710cr_(\d+(?:\.\d+)?)mm_rows\.csv", Path(path).name)
    if m is None:
        raise SimError(f"{Path(path).name}: expected a file named area_xcd_x710cr_<f>mm_rows.csv")
    return CameraModel.from_physical(float(m.group(1)) * 1e-3)


def read_rows(path: Path) -> dict[str, dict[str, CalibrationSet]]:
    """The sets of a ``<stem>_rows.csv`` written by :func:`calibrate_camera`."""
    cols: dict[tuple[str, str], dict[str, list[float]]] = {}
    try:
        with path.open(newline="") as fh:
            for i, row in enumerate(csv.DictReader(fh)):
                try:
                    c = cols.setdefault((row["kind"], row["set"]), {k: [] for k in COLUMNS})
                    for k in COLUMNS:
                        c[k].append(float(row[k]))
                except (KeyError, TypeError, ValueError) as exc:
                    raise SimError(f"{path}: row {i + 1}: {exc!r}; expected the columns kind, "
                                   f"set, {', '.join(COLUMNS)}") from exc
    except OSError as exc:
        raise SimError(f"{path}: cannot read calibration rows: {exc}") from exc
    sets: dict[str, dict[str, CalibrationSet]] = {}
    for (kind, role), c in cols.items():
        sets.setdefault(kind, {})[role] = CalibrationSet(
            kind, {k: np.asarray(v) for k, v in c.items()}, len(c["seed"]))
    missing = [f"{k}/{r}" for k in KINDS for r in ("fit", "held_out")
               if r not in sets.get(k, {})]
    if missing:
        raise SimError(f"{path}: no rows for {', '.join(missing)}")
    return sets


def _raw_bias(cs: CalibrationSet, ident: AreaModel, kind: str) -> float:
    """Mean relative error of the uncorrected geometric area (what the bias term removes)."""
    pred = np.array([ident.evaluate(kind, cs.inputs(i))[0] for i in range(len(cs))])
    t = cs.columns["true_area_m2"]
    return float(np.mean(pred / t - 1.0))


def _sampling_dict(sampling: ViewSampling | None) -> dict:
    from dataclasses import asdict

    return {k: list(v) if isinstance(v, tuple) else v
            for k, v in asdict(sampling or ViewSampling()).items()}


def _write_rows(path: Path, sets: dict[str, dict[str, CalibrationSet]]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(("kind", "set", *COLUMNS))
        for kind, by_role in sets.items():
            for role, cs in by_role.items():
                for i in range(len(cs)):
                    w.writerow((kind, role, *(repr(float(cs.columns[k][i])) for k in COLUMNS)))


def plot_residuals(model: AreaModel, sets: dict[str, dict[str, CalibrationSet]],
                   path: Path) -> Path:
    """PNG: held-out standardised residuals against pixel area, range and the view's azimuth
    from the sun's (``|d|``, :func:`sensors.obsmodel.sun_relative_azimuth_deg`; 30 deg bins'
    mean +- sd), one row per kind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    kinds = list(sets)
    fig, axes = plt.subplots(len(kinds), 3, figsize=(15, 3.2 * len(kinds)), squeeze=False)
    c = model.camera
    for row, kind in zip(axes, kinds, strict=True):
        cs = sets[kind]["held_out"]
        cs = cs.subset(in_domain(model, cs))
        z = zscores(model, cs)
        tab = zscore_table(model, cs)
        d = sun_relative_azimuth_deg(cs.columns["sun_cos1"], cs.columns["sun_cos2"])
        for ax, x, label in ((row[0], cs.columns["pixel_area"], "pixel area (px)"),
                             (row[1], cs.columns["range_m"], "range (m)"),
                             (row[2], d, "|view azimuth - sun azimuth| (deg)")):
            ax.scatter(x, z, s=5, alpha=0.45, color="tab:blue", lw=0)
            for y, ls in ((0, "-"), (1, "--"), (-1, "--"), (2, ":"), (-2, ":")):
                ax.axhline(y, color="k", lw=0.7, ls=ls)
            ax.set_xscale("linear" if ax is row[2] else "log")
            ax.xaxis.set_minor_formatter(NullFormatter())  # no crowded minor labels
            ax.set_xlabel(label)
            ax.set_ylabel(f"{kind}: z")
            ax.set_ylim(-5, 5)
        for lo in range(0, 180, 30):
            sel = (d >= lo) & ((d < lo + 30) if lo < 150 else (d <= 180))
            if np.count_nonzero(sel) > 1:
                row[2].errorbar(lo + 15, float(z[sel].mean()), yerr=float(z[sel].std(ddof=1)),
                                fmt="s", color="tab:orange", ms=5, capsize=3)
        row[2].set_xlim(0, 180)
        row[2].set_title("by the view's azimuth from the sun's (0: sun behind the camera)",
                         fontsize=9)
        for b in tab["bins"]:
            lo, hi = b["pixel_area"]
            xm = math.sqrt(max(lo, 1e-9) * hi)
            colr = "tab:green" if b["ok"] else "tab:red"
            row[0].errorbar(xm, b["mean"], yerr=b["sd"], fmt="s", color=colr, ms=5, capsize=3)
        row[0].set_title(f"{kind}, held out (n = {tab['n']}): sd {tab['sd']:.2f}, mean "
                         f"{tab['mean']:+.2f}; deciles (green: in target)", fontsize=9)
        row[1].set_title(f"area RMSE {100 * tab['rel_rmse']:.1f} %", fontsize=9)
    fig.suptitle(f"{c.name} {c.focal_length_mm:g} mm: standardised residuals (area - truth) / "
                 "sigma", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def summary_line(model: AreaModel) -> str:
    """One line per kind of the held-out check."""
    out = []
    for kind, rep in model.diagnostics.get("kinds", {}).items():
        h = rep["held_out"]
        bad = sum(not b["ok"] for b in h["bins"])
        line = (f"{kind}: n {h['n']}, z sd {h['sd']:.2f}, mean {h['mean']:+.2f}, "
                f"deciles off target {bad}/{len(h['bins'])}")
        ref = h.get("bins_ok_honest")  # files before it lack it
        if ref:
            nb = len(h["bins"])
            line += (f" (an honest model: {nb - ref['expected']:.1f}, 95 % "
                     f"{nb - ref['range'][1]}-{nb - ref['range'][0]})")
        out.append(line)
    return "; ".join(out)


# ---------------------------------------------------------------------------- pass bias
#: Passes per kind and camera, and views per pass, of :func:`measure_pass_bias`.
PASS_INSTANCES = 24
PASS_VIEWS = 16
#: Fewest views inside the domain for a pass to count.
PASS_MIN_VIEWS = 4
#: Base of the pass-bias seeds (``+ 10 * focal length in mm``: 30120, 30080, 30060), apart from
#: the scored scenarios' seeds and the calibration's 20240 / 20241.
PASS_SEED = 30000
#: Third word of the generator of a pass's site (:func:`pass_site`), apart from the kinds'
#: operating-point streams ``[seed, a, kind index]``.
PASS_SITE_STREAM = 101
#: How narrow one pass's operating point is: elevation (deg), apparent size and range
#: (relative), mast height (relative), shutter (relative), sun elevation and azimuth (deg),
#: ambient (absolute).
PASS_HALF_WIDTHS = {"elevation_deg": 1.0, "size_rel": 0.03, "height_rel": 0.01,
                    "shutter_rel": 0.03, "sun_deg": 1.0, "ambient": 0.01}


def pass_seed(camera: CameraModel, base: int = PASS_SEED) -> int:
    """The pass-bias seed of ``camera``: ``base + 10 * focal length in mm``."""
    return base + round(10 * camera.focal_length_m * 1e3)


def pass_sampling(sampling: ViewSampling, camera: CameraModel, target: CalibrationTarget,
                  rng: np.random.Generator) -> ViewSampling:
    """One pass's operating point, drawn from the camera's full ``sampling``, as a narrow
    :class:`ViewSampling` round it (:data:`PASS_HALF_WIDTHS`).

    Range (from a log-uniform apparent size, clipped to the sampling's ranges), elevation (or
    the mast's height), roll magnitude and sign, shutter, sun elevation and azimuth, and ambient
    are drawn once; the views then keep them within the half-widths, their azimuth uniform round
    the object (as :func:`sensors.calibration.render_views` draws it), their blur and place in
    the frame as the full sampling has them.
    """
    hw = PASS_HALF_WIDTHS
    sp = sampling
    radius = target.known.radius_m
    size = float(np.exp(rng.uniform(math.log(sp.size_px[0]), math.log(sp.size_px[1]))))
    r = min(max(camera.f_px * radius / size, sp.range_m[0]), sp.range_m[1])
    r_lo, r_hi = r / (1 + hw["size_rel"]), r * (1 + hw["size_rel"])
    el = float(rng.uniform(*sp.elevation_deg))
    height = None
    if sp.camera_height_m is not None:
        h = float(rng.uniform(*sp.camera_height_m))
        height = (h * (1 - hw["height_rel"]), h * (1 + hw["height_rel"]))
    roll = float(rng.uniform(*sp.roll_deg))
    sign = 1 if rng.uniform() < 0.5 else -1
    shutter = float(np.exp(rng.uniform(math.log(sp.shutter_s[0]), math.log(sp.shutter_s[1]))))
    sun_el = float(rng.uniform(*sp.sun_elevation_deg))
    sun_az = float(rng.uniform(*sp.sun_azimuth_deg))
    amb = float(rng.uniform(*sp.ambient))
    return replace(
        sp,
        elevation_deg=(max(el - hw["elevation_deg"], sp.elevation_deg[0]),
                       min(el + hw["elevation_deg"], sp.elevation_deg[1])),
        size_px=(camera.f_px * radius / r_hi, camera.f_px * radius / r_lo),
        range_m=(r_lo, r_hi), camera_height_m=height, roll_deg=(roll, roll),
        roll_sign=sign if roll > 0 else 0,
        shutter_s=(shutter / (1 + hw["shutter_rel"]), shutter * (1 + hw["shutter_rel"])),
        sun_elevation_deg=(sun_el - hw["sun_deg"], sun_el + hw["sun_deg"]),
        sun_azimuth_deg=(sun_az - hw["sun_deg"], sun_az + hw["sun_deg"]),
        ambient=(max(amb - hw["ambient"], 0.0), amb + hw["ambient"]),
        site_tile_m=0.0)  # one pass, one place (:func:`pass_site` draws it)


def pass_residuals(model: AreaModel, cs: CalibrationSet) -> tuple[np.ndarray, np.ndarray]:
    """Relative residuals and relative variances of a set's rows inside the model's domain.

    Returns
    -------
    r : (m,) float
        ``(area - truth) / truth`` of the model's area (:meth:`AreaModel.predict`, the
        vectorised :meth:`AreaModel.evaluate`).
    v : (m,) float
        ``variance / truth^2`` (:meth:`AreaModel.covariance`).
    """
    cs = cs.subset(in_domain(model, cs))
    area, var = model.predict(cs.kind, model_columns(cs))
    t = cs.columns["true_area_m2"]
    return (area - t) / t, var / t**2


def pass_bias_statistic(means: np.ndarray, white: np.ndarray, rng: np.random.Generator,
                        n_boot: int = 2000) -> dict:
    """The pass bias from the instances' mean residuals and the white part of each mean.

    ``sd_rel = sqrt(max(mean(m_i^2) - mean(w_i), 0))``: the RMS of the instance means about
    zero (a common mean bias counts too), less the part the views' own errors leave in a
    mean of ``V_i`` of them (``w_i = mean(v) / V_i``). If the calibrated variance ``v`` is the
    views' *total* variance (the bias's share included, as a calibration over independent
    operating points fits it), the expectation is ``sd^2 (1 - 1 / V)``: a few per cent low in
    ``sd_rel`` at 16 views, well inside its standard error.

    Parameters
    ----------
    means : (K,) float
        ``m_i``, the mean relative residual of instance ``i``.
    white : (K,) float
        ``w_i``, the white part of that mean (mean relative variance over its views / ``V_i``).
    rng : numpy.random.Generator
        Draws the bootstrap resamples of the instances.
    n_boot : int

    Returns
    -------
    dict
        ``sd_rel``, ``sd_rel_se`` (the bootstrap's sd over resampled instances) and
        ``mean_rel`` (``mean(m_i)``).
    """
    m = np.asarray(means, dtype=np.float64)
    w = np.asarray(white, dtype=np.float64)
    if m.ndim != 1 or m.shape != w.shape or m.size < 2:
        raise SimError(f"pass bias: expected two (K,) arrays with K >= 2, got shapes {m.shape} "
                       f"and {w.shape}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(w)) and np.all(w >= 0)):
        raise SimError("pass bias: the instance means and white parts must be finite "
                       "(white parts >= 0)")

    def sd(idx: np.ndarray | slice) -> np.ndarray:
        return np.sqrt(np.maximum(np.mean(m[idx] ** 2, axis=-1) - np.mean(w[idx], axis=-1),
                                  0.0))

    boot = sd(rng.integers(m.size, size=(n_boot, m.size)))
    return {"sd_rel": float(sd(slice(None))), "sd_rel_se": float(np.std(boot, ddof=1)),
            "mean_rel": float(np.mean(m))}


#: The size law's reference pixel area (:class:`sensors.obsmodel.PassBiasSize`).
SIZE_REF_PX = 1000.0
#: Fewest passes, and the smallest ratio of their largest to smallest pixel area, for which
#: :func:`fit_pass_bias_size` fits a size law.
SIZE_MIN_PASSES = 24
SIZE_MIN_SPAN = 4.0


def fit_pass_bias_size(means: np.ndarray, white: np.ndarray, pixel_area: np.ndarray,
                       ref_px: float = SIZE_REF_PX) -> PassBiasSize | None:
    """Fit the pass bias's size law ``s(A)^2 = F + R (ref_px / A)^p`` by maximum likelihood.

    Each pass's mean relative residual is taken as ``m_i ~ N(0, s(A_i)^2 + w_i)``: its bias at
    its median pixel area ``A_i`` plus the white part of the mean (as
    :func:`pass_bias_statistic`, about zero: a common mean bias counts too). ``ln F``, ``ln R``
    (each from ``1e-10`` to ``0.25``) and ``p`` (0 to 4) are found by L-BFGS-B with the
    analytic gradient from a few starts.

    Parameters
    ----------
    means, white, pixel_area : (K,) float
        ``m_i``, ``w_i`` and ``A_i`` (> 0) of the passes.
    ref_px : float
        The reference pixel area of ``sd_ref_rel``.

    Returns
    -------
    PassBiasSize or None
        None with fewer than :data:`SIZE_MIN_PASSES` passes or a span of pixel areas below
        :data:`SIZE_MIN_SPAN` (the law is not identifiable there; ``sd_rel`` stands alone).

    Raises
    ------
    SimError
        Arrays of other shapes, or values not finite (pixel areas not > 0, white parts < 0).
    """
    from scipy.optimize import minimize

    m, w, a = (np.asarray(x, dtype=np.float64) for x in (means, white, pixel_area))
    if m.ndim != 1 or m.shape != w.shape or m.shape != a.shape:
        raise SimError(f"pass bias size law: expected three (K,) arrays, got shapes {m.shape}, "
                       f"{w.shape} and {a.shape}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(w)) and np.all(w >= 0)
            and np.all(np.isfinite(a)) and np.all(a > 0)):
        raise SimError("pass bias size law: means, white parts (>= 0) and pixel areas (> 0) "
                       "must be finite")
    if m.size < SIZE_MIN_PASSES or a.max() < SIZE_MIN_SPAN * a.min():
        return None
    m2, lg = m**2, np.log(ref_px / a)

    def nll(x: np.ndarray) -> tuple[float, np.ndarray]:
        f, r, p = math.exp(x[0]), math.exp(x[1]), x[2]
        g = np.exp(p * lg)
        v = f + r * g + w
        dv = 0.5 * (1.0 / v - m2 / v**2)
        return (0.5 * float(np.sum(np.log(v) + m2 / v)),
                np.array([f * dv.sum(), r * float(dv @ g), r * float(dv @ (g * lg))]))

    lo, hi = math.log(1e-10), math.log(0.25)
    total = max(float(np.mean(m2 - w)), 1e-8)
    best = None
    for p0 in (0.5, 1.0, 2.0):
        for share in (0.1, 0.9):
            x0 = np.array([math.log(total * (1 - share)), math.log(total * share), p0])
            res = minimize(nll, np.clip(x0, lo, hi), jac=True, method="L-BFGS-B",
                           bounds=[(lo, hi), (lo, hi), (0.0, 4.0)])
            if best is None or res.fun < best.fun:
                best = res
    f, r, p = math.exp(best.x[0]), math.exp(best.x[1]), float(best.x[2])
    return PassBiasSize(ref_px=float(ref_px), sd_ref_rel=math.sqrt(r), sd_floor_rel=math.sqrt(f),
                        power=p, range_px=(float(a.min()), float(a.max())))


#: Inner edges (px) of the bins of :func:`pass_bias_bins`.
PASS_BIAS_BIN_EDGES = (150.0, 400.0, 1500.0, 5000.0)


def pass_bias_bins(rows: list[dict], edges=PASS_BIAS_BIN_EDGES) -> dict:
    """The pass bias per bin of the passes' median pixel area, against the size law.

    Parameters
    ----------
    rows : list of dict
        :func:`sim.calibrate.measure_pass_bias`'s rows of one kind (``mean``, ``white``,
        ``pixel_area``).
    edges : sequence of float
        Inner bin edges (px), ascending (default :data:`PASS_BIAS_BIN_EDGES`).

    Returns
    -------
    dict
        ``bins`` (``pixel_area`` [lo, hi], hi None for the last; ``passes``, ``sd_rel``,
        ``rms_mean``, ``white_sd``, ``within_z_sd`` where the rows have ``within_z2`` (the
        views' scatter about their pass's mean over their calibrated sd, RMS over the passes)
        and, with a law, ``sd_law``, ``z_rms``, ``z_rms_range``),
        ``law`` (:func:`sim.calibrate.fit_pass_bias_size`'s fields, None when it is not fitted)
        and ``sd_rel_all`` (the one figure over every pass).
    """
    from scipy import stats

    m = np.array([r["mean"] for r in rows])
    w = np.array([r["white"] for r in rows])
    a = np.array([r["pixel_area"] for r in rows])
    wz2 = (np.array([r["within_z2"] for r in rows]) if all("within_z2" in r for r in rows)
           else None)
    law = fit_pass_bias_size(m, w, a)
    s2 = None if law is None else law.sd(a) ** 2
    bounds = [0.0, *edges, math.inf]
    bins = []
    for lo, hi in itertools.pairwise(bounds):
        s = (a >= lo) & (a < hi)
        if not s.any():
            continue
        n = int(s.sum())
        b = {"pixel_area": [lo, hi if math.isfinite(hi) else None], "passes": n,
             "sd_rel": float(math.sqrt(max(np.mean(m[s] ** 2) - np.mean(w[s]), 0.0))),
             "rms_mean": float(math.sqrt(np.mean(m[s] ** 2))),
             "white_sd": float(math.sqrt(np.mean(w[s])))}
        if wz2 is not None:
            b["within_z_sd"] = float(math.sqrt(np.mean(wz2[s])))
        if s2 is not None:
            b.update(sd_law=float(math.sqrt(np.mean(s2[s]))),
                     z_rms=float(math.sqrt(np.mean(m[s] ** 2 / (s2[s] + w[s])))),
                     z_rms_range=[float(math.sqrt(stats.chi2.ppf(q, n) / n))
                                  for q in (0.025, 0.975)])
        bins.append(b)
    return {"bins": bins, "law": None if law is None else law.model_dump(mode="json"),
            "sd_rel_all": float(math.sqrt(max(np.mean(m**2) - np.mean(w), 0.0)))}


def plot_pass_bias(model: AreaModel, rows: dict[str, list[dict]], path: Path) -> Path:
    """PNG: each kind's simulated passes (``|m_i|`` against the median pixel area, drawn at
    0.01 % where smaller; the white part's sd beside), the pass bias per bin
    (:func:`pass_bias_bins`), the file's size law ``s(A)`` and its one figure ``sd_rel``, one
    panel per kind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = [k for k in rows if rows[k]]
    fig, axes = plt.subplots(1, len(kinds), figsize=(5.2 * len(kinds), 4.2), squeeze=False)
    c = model.camera
    for ax, kind in zip(axes[0], kinds, strict=True):
        r = rows[kind]
        a = np.array([x["pixel_area"] for x in r])
        m = np.abs(np.array([x["mean"] for x in r]))
        w = np.sqrt(np.array([x["white"] for x in r]))
        ax.scatter(a, 100 * np.maximum(m, 1e-4), s=9, alpha=0.5, lw=0, color="tab:blue",
                   label="|mean residual| of a pass")
        ax.scatter(a, 100 * w, s=5, alpha=0.35, lw=0, color="tab:gray",
                   label="its white part's sd")
        tab = pass_bias_bins(r)
        for b in tab["bins"]:
            lo, hi = b["pixel_area"]
            sel = (a >= lo) & (a < (math.inf if hi is None else hi))
            ax.plot(float(np.exp(np.mean(np.log(a[sel])))), 100 * max(b["sd_rel"], 1e-4), "s",
                    color="tab:red", ms=7, label="pass-bias sd per bin" if lo == 0 else None)
        pb = model.params(kind).pass_bias
        if pb is not None and pb.size is not None:
            x = np.exp(np.linspace(math.log(a.min()), math.log(a.max()), 200))
            ax.plot(x, 100 * pb.size.sd(x), color="k", lw=1.6,
                    label=f"law: p {pb.size.power:.2f}, floor {100 * pb.size.sd_floor_rel:.3f} %")
        if pb is not None:
            ax.axhline(100 * pb.sd_rel, color="tab:orange", ls="--", lw=1,
                       label=f"one figure, all sizes: {100 * pb.sd_rel:.2f} %")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median pixel area of the pass (px)")
        ax.set_ylabel("relative error (%)")
        ax.set_title(f"{kind}: {len(r)} passes", fontsize=10)
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{c.name} {c.focal_length_mm:g} mm: pass bias against the blob's size",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def pass_site(rng: np.random.Generator) -> tuple[float, float]:
    """The site of one simulated pass: :data:`CALIBRATION_SITE` moved by a uniform offset within
    one tile of the ground's grass texture (``Ground.tile_m`` east and north).

    The grass under a flat object's outline, which its soft area's background ring never sees,
    biases the area by the same amount in every view of a pass (about 1.5 % sd for a square at
    12 mm and ~190 m); a pass at a random phase of the texture samples that term, a pass at
    one fixed place would carry one draw of it into every instance.
    """
    tile = Ground().tile_m
    dx, dy = rng.uniform(0.0, tile, 2)
    return (CALIBRATION_SITE[0] + float(dx), CALIBRATION_SITE[1] + float(dy))


def _check_passes(what: str, views_name: str, camera: CameraModel, model: AreaModel,
                  kinds: tuple[str, ...], instances, views) -> None:
    """Refuse bad pass counts (naming ``what`` and the value) and a model of another camera or
    without one of ``kinds``, before anything renders."""
    if isinstance(instances, bool) or not isinstance(instances, int) or instances < 2:
        raise SimError(f"{what}: instances={instances!r}, expected an integer >= 2")
    if isinstance(views, bool) or not isinstance(views, int) or views < PASS_MIN_VIEWS:
        raise SimError(f"{what}: {views_name}={views!r}, expected an integer >= "
                       f"{PASS_MIN_VIEWS}")
    model.check_camera(camera)
    for k in kinds:
        model.params(k)


def simulated_passes(camera: CameraModel, sampling: ViewSampling, instances: int, views: int,
                     seed: int, kinds: tuple[str, ...], row, what: str, counts: str, ctx=None,
                     max_attempts: int | None = None, **render) -> tuple[dict, dict]:
    """Render simulated passes until each kind has ``instances`` of them that count.

    Attempt ``a`` makes fresh targets (:func:`targets` with ``default_rng([seed, a])``) at its
    own site (:func:`pass_site` with ``default_rng([seed, a, PASS_SITE_STREAM])``); for each
    kind still short it draws one operating point (:func:`pass_sampling`, generator
    ``default_rng([seed, a, kind index])``) and renders ``views`` views there
    (:func:`sensors.calibration.render_views` with ``render``'s keywords, e.g. ``draws``).
    ``row(a, site, set)`` turns the rendered set into the pass's row, or None where it does
    not count (fewer than :data:`PASS_MIN_VIEWS` views that ``counts`` says, e.g. "views
    inside the domain").

    Returns
    -------
    found : dict of str -> list of dict
        Per kind, the rows of the passes that count, in attempt order.
    tried : dict of str -> int
        Per kind, the passes drawn.

    Raises
    ------
    SimError
        A kind with fewer than 2 passes that count (``what``, the camera and the kind named).
    """
    max_attempts = 4 * instances if max_attempts is None else int(max_attempts)
    found: dict[str, list[dict]] = {k: [] for k in kinds}
    tried = dict.fromkeys(kinds, 0)
    own_ctx = None
    if ctx is None:
        from sensors.render import create_context

        ctx = own_ctx = create_context()
    try:
        for a in range(max_attempts):
            todo = [k for k in kinds if len(found[k]) < instances]
            if not todo:
                break
            site = pass_site(np.random.default_rng([seed, a, PASS_SITE_STREAM]))
            for ki, t in enumerate(targets(np.random.default_rng([seed, a]), site=site)):
                if t.kind not in todo:
                    continue
                rng = np.random.default_rng([seed, a, ki])
                sp = pass_sampling(sampling, camera, t, rng)
                cs = render_views(t, camera, views, rng, sp, seed=seed, ctx=ctx, **render)
                tried[t.kind] += 1
                got = row(a, site, cs)
                if got is not None:
                    found[t.kind].append(got)
    finally:
        if own_ctx is not None:
            own_ctx.release()
    for k in kinds:
        if len(found[k]) < 2:
            raise SimError(f"{what} of {camera.name} {camera.focal_length_m * 1e3:g} mm {k}: "
                           f"{len(found[k])} of {tried[k]} passes had >= {PASS_MIN_VIEWS} "
                           f"{counts}, need >= 2")
    return found, tried


def measure_pass_bias(camera: CameraModel, model: AreaModel, sampling: ViewSampling,
                      instances: int = PASS_INSTANCES, views: int = PASS_VIEWS,
                      seed: int | None = None, kinds: tuple[str, ...] = KINDS, ctx=None,
                      progress=None, max_attempts: int | None = None
                      ) -> tuple[dict[str, PassBias], dict[str, list[dict]]]:
    """Measure the pass-level relative bias of each kind in calibration scenes.

    Each attempt ``a`` makes fresh targets (:func:`targets` with ``default_rng([seed, a])``:
    a random yaw and a clutter ring per kind) at its own site (:func:`pass_site` with
    ``default_rng([seed, a, PASS_SITE_STREAM])``: a random phase of the ground's texture); for
    each kind it draws one operating point
    (:func:`pass_sampling`, generator ``default_rng([seed, a, kind index])``) and renders
    ``views`` views there with the azimuth free (:func:`sensors.calibration.render_views`).
    Its rows inside the model's domain give the relative residuals and variances
    (:func:`pass_residuals`); an attempt with at least :data:`PASS_MIN_VIEWS` of them is an
    instance, with mean ``m_i`` and white part ``w_i = mean(v) / V_i``. Attempts go on until
    every kind has ``instances`` instances or ``max_attempts`` are made
    (:func:`pass_bias_statistic` then gives the figures, :func:`fit_pass_bias_size` the size
    law).

    Parameters
    ----------
    camera : CameraModel
    model : AreaModel
        The camera's calibrated model.
    sampling : ViewSampling
        The camera's full sampling (:data:`AIR`, :data:`GROUND`, or its calibration file's).
    instances : int
        Instances per kind (>= 2).
    views : int
        Views per instance (>= :data:`PASS_MIN_VIEWS`).
    seed : int, optional
        Default :func:`pass_seed`.
    kinds : tuple of str
    ctx : moderngl.Context, optional
    progress : callable, optional
        Called with a line of text per kind.
    max_attempts : int, optional
        Default ``4 * instances``.

    Returns
    -------
    results : dict of str -> PassBias
    rows : dict of str -> list of dict
        Per kind, per instance: ``attempt``, ``site`` (east, north), ``views`` (inside the
        domain), ``mean``, ``white``, ``pixel_area`` (the median over those views) and
        ``within_z2`` (``sum((r_j - mean)^2 / v_j) / (V - 1)``: the views' scatter about their
        pass's mean in units of their calibrated variance; the model expects ``1 - s^2 / v``).

    Raises
    ------
    SimError
        Bad counts, or a kind with fewer than 2 instances after ``max_attempts``.
    """
    _check_passes("pass bias", "views per instance", camera, model, kinds, instances, views)
    seed = pass_seed(camera) if seed is None else int(seed)

    def row(a: int, site: tuple[float, float], cs: CalibrationSet) -> dict | None:
        r, v = pass_residuals(model, cs)
        if r.size < PASS_MIN_VIEWS:
            return None
        area = cs.columns["pixel_area"][in_domain(model, cs)]
        return {"attempt": a, "site": list(site), "views": int(r.size),
                "mean": float(np.mean(r)), "white": float(np.mean(v) / r.size),
                "pixel_area": float(np.median(area)),
                "within_z2": float(np.sum((r - np.mean(r)) ** 2 / v) / (r.size - 1))}

    found, tried = simulated_passes(camera, sampling, instances, views, seed, kinds, row,
                                    "pass bias", "views inside the domain", ctx=ctx,
                                    max_attempts=max_attempts)
    results = {}
    for k in kinds:
        rows = found[k]
        means, white = (np.array([x[c] for x in rows]) for c in ("mean", "white"))
        st = pass_bias_statistic(means, white, np.random.default_rng([seed, 4242]))
        size = fit_pass_bias_size(means, white, np.array([x["pixel_area"] for x in rows]))
        results[k] = PassBias(**st, instances=len(rows), views_per_instance=views, seed=seed,
                              attempts=tried[k], site_tile_m=Ground().tile_m, size=size)
        if progress:
            progress(f"{camera.name} {camera.focal_length_m * 1e3:g} mm {k}: pass bias sd "
                     f"{100 * st['sd_rel']:.2f} +- {100 * st['sd_rel_se']:.2f} %, mean "
                     f"{100 * st['mean_rel']:+.2f} % ({len(rows)} passes of {tried[k]} drawn, "
                     f"{views} views each)")
    return results, found


#: Views per pass, jitter (px) and seed offset (from :func:`pass_seed`) of
#: :func:`measure_direction_share`: its passes are not the pass bias's.
DIRECTION_VIEWS = 16
DIRECTION_JITTER_PX = 2.0
DIRECTION_SEED_OFFSET = 500


def direction_share_statistic(passes: list[np.ndarray], rng: np.random.Generator,
                              n_boot: int = 2000) -> dict:
    """The share of the view variance one direction keeps, from passes of twice-rendered views.

    Each pass ``p`` holds ``z[v, d]``, view ``v``'s residual over its calibrated sd in render
    ``d`` (two renders of one direction, :class:`sensors.obsmodel.DirectionShare`). With ``e =
    u_p + g_v + f_vd`` (the pass's bias, the direction's part of variance ``frac``, the frame's
    of ``frame_frac``): ``F_p = mean_v (z_v1 - z_v2)^2 / 2`` estimates ``frame_frac`` and the
    sample variance ``S_p`` of the views' means ``(z_v1 + z_v2) / 2`` estimates ``frac +
    frame_frac / 2``, both without bias, so ``frac = mean_p(S_p - F_p / 2)``.

    Parameters
    ----------
    passes : list of (V_p, 2) float arrays
        Each pass's views (``V_p >= 2``), finite.
    rng : numpy.random.Generator
        Draws the bootstrap resamples of the passes.
    n_boot : int

    Returns
    -------
    dict
        ``frac`` (clipped to 0 .. 1), ``frac_se`` (the bootstrap's sd over resampled passes)
        and ``frame_frac``.

    Raises
    ------
    SimError
        Fewer than 2 passes, a pass of another shape or with fewer than 2 views, or a value
        not finite (the pass's index named).
    """
    if len(passes) < 2:
        raise SimError(f"direction share: {len(passes)} passes, need >= 2")
    d, f = np.empty(len(passes)), np.empty(len(passes))
    for i, z in enumerate(passes):
        z = np.asarray(z, dtype=np.float64)
        if z.ndim != 2 or z.shape[1] != 2 or z.shape[0] < 2:
            raise SimError(f"direction share: pass {i} has shape {z.shape}, expected (V, 2), "
                           "V >= 2")
        if not np.all(np.isfinite(z)):
            raise SimError(f"direction share: pass {i} holds a value that is not finite")
        f[i] = float(np.mean((z[:, 0] - z[:, 1]) ** 2) / 2)
        d[i] = float(np.var(z.mean(axis=1), ddof=1)) - f[i] / 2
    boot = d[rng.integers(d.size, size=(n_boot, d.size))].mean(axis=1)
    return {"frac": float(np.clip(np.mean(d), 0.0, 1.0)),
            "frac_se": float(np.std(boot, ddof=1)), "frame_frac": float(np.mean(f))}


def measure_direction_share(camera: CameraModel, model: AreaModel, sampling: ViewSampling,
                            instances: int = PASS_INSTANCES, views: int = DIRECTION_VIEWS,
                            seed: int | None = None, kinds: tuple[str, ...] = KINDS,
                            jitter_px: float = DIRECTION_JITTER_PX, turn_deg: float = 0.0,
                            reroll_deg: float = 0.0, ctx=None, progress=None
                            ) -> tuple[dict[str, DirectionShare], dict[str, list[dict]]]:
    """Measure the share of each kind's view variance that one direction keeps.

    The passes of :func:`simulated_passes` (seed ``pass_seed(camera) +``
    :data:`DIRECTION_SEED_OFFSET` by default), each view rendered twice
    (``render_views(..., draws=2, jitter_px=jitter_px, turn_deg=turn_deg,
    reroll_deg=reroll_deg)``: the shipped files' share has no turn and no roll, the same
    direction twice; with a turn it is what two views that far apart share); the views with
    both renders inside
    the model's domain give their ``z`` pairs, a pass with at least :data:`PASS_MIN_VIEWS` of
    them counts, and :func:`direction_share_statistic` gives the figures.

    Returns
    -------
    results : dict of str -> DirectionShare
    rows : dict of str -> list of dict
        Per kind, per pass: ``attempt``, ``views``, ``pixel_area`` (median) and ``z`` (the
        (V, 2) pairs as lists).

    Raises
    ------
    SimError
        Bad counts, or a kind with fewer than 2 passes that count.
    """
    _check_passes("direction share", "views per pass", camera, model, kinds, instances, views)
    seed = pass_seed(camera) + DIRECTION_SEED_OFFSET if seed is None else int(seed)

    def row(a: int, site: tuple[float, float], cs: CalibrationSet) -> dict | None:
        r, v = pass_residuals(model, cs)
        z = r / np.sqrt(v)  # (area - truth) / sd
        keep = in_domain(model, cs)
        view = cs.columns["view"][keep]
        pairs = [z[view == u] for u in np.unique(view)]
        pairs = [p for p in pairs if p.size == 2]
        if len(pairs) < PASS_MIN_VIEWS:
            return None
        return {"attempt": a, "views": len(pairs),
                "pixel_area": float(np.median(cs.columns["pixel_area"][keep])),
                "z": np.array(pairs).tolist()}

    found, tried = simulated_passes(camera, sampling, instances, views, seed, kinds, row,
                                    "direction share", "views rendered twice inside the domain",
                                    ctx=ctx, draws=2, jitter_px=jitter_px, turn_deg=turn_deg,
                                    reroll_deg=reroll_deg)
    results = {}
    for k in kinds:
        rows = found[k]
        st = direction_share_statistic([np.array(r["z"]) for r in rows],
                                       np.random.default_rng([seed, 4243]))
        results[k] = DirectionShare(**st, passes=len(rows), views_per_pass=views,
                                    jitter_px=jitter_px, turn_deg=turn_deg,
                                    reroll_deg=reroll_deg, seed=seed)
        if progress:
            progress(f"{camera.name} {camera.focal_length_m * 1e3:g} mm {k}: direction share "
                     f"{st['frac']:.3f} +- {st['frac_se']:.3f}, frame share "
                     f"{st['frame_frac']:.3f} ({len(rows)} passes of {tried[k]} drawn)")
    return results, found


def sampling_of(model: AreaModel, path: Path) -> ViewSampling:
    """The full sampling a calibration file was made with (``diagnostics.sampling``)."""
    d = model.diagnostics.get("sampling")
    if not isinstance(d, dict):
        raise SimError(f"{path}: diagnostics.sampling: missing (got {d!r}); expected the "
                       "calibration's view sampling, as `angprof calibrate` writes it")
    try:
        return ViewSampling(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
    except (TypeError, SensorValueError) as exc:
        raise SimError(f"{path}: diagnostics.sampling: {exc}") from exc


def write_pass_bias(path: Path, results: dict[str, PassBias | DirectionShare],
                    key: str = "pass_bias") -> AreaModel:
    """Add ``kinds.<kind>.<key>`` (``pass_bias``, or ``direction`` for
    :func:`measure_direction_share`'s results) to a calibration file; nothing else in it changes
    (the file is read, the keys set and written back in :meth:`AreaModel.save`'s format,
    through a temporary file next to it)."""
    if key not in ("pass_bias", "direction"):
        raise SimError(f"write_pass_bias: key={key!r}, expected 'pass_bias' or 'direction'")
    model = AreaModel.load(path)
    for kind, pb in results.items():
        model.kinds[kind] = model.params(kind).model_copy(update={key: pb})
    tmp = path.with_name(path.name + ".tmp")
    model.save(tmp)
    tmp.replace(path)
    return model
