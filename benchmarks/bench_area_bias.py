"""Where an object's area bias in a kept run comes from: its views rendered again, with truth.

The views of one (vehicle, object) of a kept run directory (its fused observations in
``observations.csv``, their camera poses and exposures in ``frames.csv``, the scenario in
``scenario.resolved.json``) are rendered again through the project's chain (``Scene`` on a
window of the camera round the object, ``expose``, ``demosaic``, ``Segmenter``, ``associate``
with the camera's area model), and each is compared with

* the object's true covered pixel area: the id pass of a 4x finer camera over the same window
  (16 samples per pixel): ``px`` errors, the segmentation's alone;
* the true metric area at the observed direction (the run's ``true_area_m2``): ``area``
  errors and ``z = (area - truth) / sigma``, what the run recorded.

Two things can be changed, the rest of the views staying as they were:

``--sun AZ EL``
    the sun (degrees), for a lighting dependence;
``--sites K``
    the object and the camera moved together by K random offsets within one 4 m tile of the
    ground's texture (``--site-seed``; site 0 is the run's own place), every site with the
    same image noise: what depends on the ground under the object changes, nothing else.
    ``site_sd`` is the sd of the per-site mean relative error, ``view_sd`` the mean
    within-site sd.

Usage::

    python benchmarks/bench_area_bias.py RUN_DIR --vehicle uav1 --object vehicle_1
        [--views 24] [--sun AZ EL] [--sites 1] [--site-seed 0] [--window 96]
        [--calibration DIR] [--json]

With ``--json`` the last line printed is one JSON object of the figures. Runs single-threaded;
a few seconds per 100 views.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sensors.isp import demosaic, expose  # noqa: E402
from sensors.observe import associate  # noqa: E402
from sensors.obsmodel import relative_exposure  # noqa: E402
from sensors.render import Lighting, Scene  # noqa: E402
from sensors.segment import Segmenter, rules_for_exposure  # noqa: E402
from sim.calibrate import area_model_for  # noqa: E402
from sim.plan import check_scenario  # noqa: E402
from sim.scenario import validate_scenario  # noqa: E402
from sim.world import Ground  # noqa: E402
from vehicles.frames import quaternion_to_matrix  # noqa: E402

#: Id-pass samples per pixel side of the true coverage.
TRUTH_SCALE = 4


def sun_lighting(base: Lighting, azimuth_deg: float, elevation_deg: float) -> Lighting:
    """``base`` with the sun at ``azimuth_deg`` (clockwise from north) and ``elevation_deg``."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return replace(base, sun_direction_enu=(math.cos(el) * math.sin(az),
                                            math.cos(el) * math.cos(az), math.sin(el)))


def _read_run(run: Path, vehicle: str, obj: str):
    try:
        data = json.loads((run / "scenario.resolved.json").read_text())
        with (run / "observations.csv").open(newline="") as fh:
            rows = [r for r in csv.DictReader(fh)
                    if r["vehicle"] == vehicle and r["object"] == obj and r["fused"] == "1"]
        with (run / "frames.csv").open(newline="") as fh:
            frames = {int(r["seq"]): r for r in csv.DictReader(fh)
                      if r["vehicle"] == vehicle and r["dropped"] == "0"}
    except (OSError, ValueError, KeyError) as exc:
        raise SystemExit(f"bench_area_bias: {run}: cannot read the run ({exc!r}); expected a "
                         "kept run directory with scenario.resolved.json, observations.csv "
                         "and frames.csv") from None
    if not rows:
        raise SystemExit(f"bench_area_bias: {run}: no fused observations of {obj!r} by "
                         f"{vehicle!r}")
    return check_scenario(validate_scenario(data, source=str(run))), rows, frames


def measure(run: Path, vehicle: str, obj: str, views: int = 24, sun=None, sites: int = 1,
            site_seed: int = 0, window: int = 96, calibration: Path | None = None,
            noise_seed: int = 5, shifts_m=None) -> dict:
    """Per-view errors of the re-rendered views (module notes).

    Every site draws the same image noise (generator ``noise_seed``), so sites differ by what
    lies under the object only. ``shifts_m`` (k, 2) m, if given, are the sites' offsets
    instead of ``sites`` random ones.

    Returns
    -------
    dict
        ``px``, ``area``, ``z``: (sites, views) lists (NaN where the view gave no fusable
        observation), ``shifts`` (sites, 2) m, and the summary figures.
    """
    plan, rows, frames = _read_run(run, vehicle, obj)
    vp = plan.vehicle(vehicle)
    cam, settings = vp.camera, vp.settings
    model = area_model_for(cam, calibration)
    oid = {v: k for k, v in plan.profiled.items()}[obj]
    light = plan.lighting if sun is None else sun_lighting(plan.lighting, *sun)
    items = plan.field.render_items()
    T_obj = np.asarray(next(it for it in items if it.instance_id == oid).object_to_enu, float)
    scene = Scene(items, light)
    tile = Ground().tile_m
    if shifts_m is None:
        shifts = np.random.default_rng(site_seed).uniform(0.0, tile, (sites, 2))
        shifts[0] = 0.0
    else:
        shifts = np.asarray(shifts_m, dtype=np.float64).reshape(-1, 2)
        sites = len(shifts)
    pick = np.unique(np.linspace(0, len(rows) - 1, min(views, len(rows))).round().astype(int))
    shape = (sites, len(pick))
    px, area, z = (np.full(shape, np.nan) for _ in range(3))
    try:
        for si, (dx, dy) in enumerate(shifts):
            rng = np.random.default_rng(noise_seed)
            sh = np.array([dx, dy, 0.0])
            T_site = T_obj.copy()
            T_site[:3, 3] += sh
            scene.set_pose(oid, T_site)
            known = [replace(k, object_to_enu=T_site, centre_enu=np.asarray(k.centre_enu) + sh)
                     if k.object_id == oid else k for k in plan.known]
            ko = next(k for k in known if k.object_id == oid)
            for j, i in enumerate(pick):
                f = frames[int(rows[i]["frame_seq"])]
                T = np.eye(4)
                T[:3, :3] = quaternion_to_matrix([float(f[k]) for k in ("qw", "qx", "qy", "qz")])
                T[:3, 3] = [float(f[k]) for k in ("cam_x", "cam_y", "cam_z")]
                T[:3, 3] += sh
                uv, _ = cam.world_to_pixels(np.asarray(ko.centre_enu)[None], T)
                x0, y0 = (min(max(round(float(c) - window / 2), 0), lim - window) & ~1
                          for c, lim in zip(uv[0], (cam.width, cam.height), strict=True))
                win = cam.window(x0, y0, window, window)
                rad = scene.render(T, win, ids=False).rgb
                hi = scene.render(T, cam.window(x0, y0, window, window, TRUTH_SCALE)).ids
                s = TRUTH_SCALE
                true_px = float((hi == oid).reshape(window, s, window, s).mean(axis=(1, 3)).sum())
                exp_s = float(f["exposure_s"])
                e = relative_exposure(settings, exp_s)
                seg = Segmenter(win, rules_for_exposure(e))
                blobs = seg.segment(demosaic(expose(rad, settings, rng, exposure_s=exp_s)))
                fo = associate(blobs, known, T, win, 0.0, area_model=model, exposure=e,
                               light=scene.lighting.level_light,
                               sun_enu=scene.lighting.sun_direction_enu,
                               min_solidity={r.kind: r.min_solidity for r in seg.rules},
                               observable_kinds=tuple(r.kind for r in seg.rules))
                ob = [o for o in fo.observations if o.object_id == oid and o.fusable]
                if ob and true_px > 0:
                    truth = float(rows[i]["true_area_m2"])
                    px[si, j] = ob[0].pixel_area / true_px - 1
                    area[si, j] = ob[0].area_m2 / truth - 1
                    z[si, j] = (ob[0].area_m2 - truth) / math.sqrt(ob[0].variance_m4)
    finally:
        scene.release()

    def split(a):
        per_site = np.nanmean(a, axis=1)
        return {"mean": float(np.nanmean(a)), "site_sd": float(np.nanstd(per_site)),
                "view_sd": float(np.nanmean(np.nanstd(a, axis=1)))}

    return {"run": str(run), "vehicle": vehicle, "object": obj, "sun": sun, "sites": sites,
            "n": int(np.isfinite(z).sum()), "px": split(px), "area": split(area),
            "z_mean": float(np.nanmean(z)), "z_sd": float(np.nanstd(z)),
            "z_within_sd": float(np.nanmean(np.nanstd(z, axis=1))),
            "per_site_area_mean": np.nanmean(area, axis=1).tolist(),
            "shifts_m": shifts.tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--vehicle", required=True)
    ap.add_argument("--object", required=True)
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--sun", type=float, nargs=2, metavar=("AZ", "EL"), default=None)
    ap.add_argument("--sites", type=int, default=1)
    ap.add_argument("--site-seed", type=int, default=0)
    ap.add_argument("--window", type=int, default=96)
    ap.add_argument("--calibration", type=Path, default=None,
                    help="directory of area_*.json files (default: the shipped ones)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.views < 1 or a.sites < 1 or a.window < 16:
        ap.error(f"--views {a.views} / --sites {a.sites} / --window {a.window}: expected "
                 ">= 1 / >= 1 / >= 16")
    r = measure(a.run, a.vehicle, a.object, a.views, a.sun, a.sites, a.site_seed, a.window,
                a.calibration)
    print(f"{a.vehicle} {a.object} ({r['n']} views): "
          f"px {r['px']['mean']:+.4f} (site sd {r['px']['site_sd']:.4f}, view sd "
          f"{r['px']['view_sd']:.4f}); area {r['area']['mean']:+.4f} (site sd "
          f"{r['area']['site_sd']:.4f}); z {r['z_mean']:+.2f} sd {r['z_sd']:.2f} "
          f"(within a site {r['z_within_sd']:.2f})")
    if a.json:
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
