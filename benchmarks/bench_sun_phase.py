"""Where the sun stands relative to the view: the area model's residuals by the view's azimuth
from the sun's.

A standing object's visible side is lit when the sun is behind the camera and half in shade when
it is to the side, and its outline's contrast against the ground changes with it. The area model
has the sun's place from the view as an input (``AreaInputs.sun_cos1``, ``sun_cos2``); files
fitted before it do not, and this measures what either leaves in the residuals. This renders
calibration views of one kind (the file's sampling, the camera's elevation held in a band, the
sun at a fixed azimuth and elevation, no blur) for each sun elevation, scores them under the
shipped file (``z = (area - truth) / sigma``), and bins ``z`` by the view's azimuth less the
sun's (``render_views(sun_geometry=True)``; 0: the sun behind the camera). It also fits ``z =
c0 + c1 cos(d) + c2 cos(2 d)`` by least squares and gives the share of the mean squared ``z``
that the fit explains: what is left of the pattern that the model's terms should take out.

Usage::

    python benchmarks/bench_sun_phase.py [--focal-mm 12] [--kind cylinder] [--views 500]
        [--sun-deg 30 60] [--elevation-deg 25 45] [--bins 8] [--json]

With ``--json`` the last line printed is one JSON object of the figures. About 1 minute per
sun elevation for 500 views on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: Seed of the views (the sun's elevation in degrees is added).
SEED = 41000


def phase_fit(z: np.ndarray, rel: np.ndarray) -> dict:
    """Least-squares ``z = c0 + c1 cos(rel) + c2 cos(2 rel)`` and the share of ``mean(z^2)``
    it explains.

    Parameters
    ----------
    z, rel : (n,) float
        Residuals over sigma and the view's azimuth less the sun's (rad).

    Returns
    -------
    dict
        ``coef`` [c0, c1, c2], ``z_ms`` (``mean(z^2)``), ``z_ms_after`` (of the fit's residual)
        and ``explained`` (``1 - z_ms_after / z_ms``).
    """
    X = np.column_stack([np.ones_like(rel), np.cos(rel), np.cos(2 * rel)])
    coef, *_ = np.linalg.lstsq(X, z, rcond=None)
    after = z - X @ coef
    ms, ms_after = float(np.mean(z * z)), float(np.mean(after * after))
    return {"coef": [float(c) for c in coef], "z_ms": ms, "z_ms_after": ms_after,
            "explained": 1.0 - ms_after / ms if ms > 0 else 0.0}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--focal-mm", type=float, default=12.0)
    ap.add_argument("--kind", default="cylinder", choices=("square", "cylinder", "vehicle"))
    ap.add_argument("--views", type=int, default=500)
    ap.add_argument("--sun-deg", type=float, nargs="+", default=[30.0, 60.0])
    ap.add_argument("--elevation-deg", type=float, nargs=2, default=[25.0, 45.0])
    ap.add_argument("--bins", type=int, default=8)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.views < 20:
        ap.error(f"--views: expected an integer >= 20, got {args.views}")
    if args.bins < 2:
        ap.error(f"--bins: expected an integer >= 2, got {args.bins}")
    bad = [v for v in args.sun_deg if not (math.isfinite(v) and 0.0 < v <= 90.0)]
    if bad:
        ap.error(f"--sun-deg: expected degrees in (0, 90], got {bad[0]}")
    lo, hi = args.elevation_deg
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi < 90.0):
        ap.error(f"--elevation-deg: expected 0 <= low <= high < 90, got {lo} {hi}")

    from sensors.calibration import in_domain, render_views, zscores
    from sensors.camera import CameraModel
    from sensors.render import create_context
    from sim.calibrate import area_model_for, file_name, sampling_of, targets

    cam = CameraModel.from_physical(args.focal_mm * 1e-3)
    model = area_model_for(cam)
    base = sampling_of(model, Path(file_name(cam)))
    target = next(t for t in targets(np.random.default_rng(SEED)) if t.kind == args.kind)
    edges = np.linspace(-math.pi, math.pi, args.bins + 1)
    out: dict = {"camera_mm": args.focal_mm, "kind": args.kind, "views": args.views,
                 "elevation_deg": [lo, hi], "suns": {}}
    ctx = create_context()
    t0 = time.perf_counter()
    try:
        for sun in args.sun_deg:
            sp = replace(base, sun_elevation_deg=(sun, sun), sun_azimuth_deg=(0.0, 0.0),
                         elevation_deg=(lo, hi), camera_height_m=None, blur_fraction=0.0)
            cs = render_views(target, cam, args.views, np.random.default_rng(SEED + int(sun)),
                              sp, ctx=ctx, sun_geometry=True)
            cs = cs.subset(in_domain(model, cs))
            z = zscores(model, cs)
            rel = cs.columns["sun_rel_azimuth_rad"]
            which = np.clip(np.searchsorted(edges, rel, side="right") - 1, 0, args.bins - 1)
            bins = []
            for k in range(args.bins):
                zk = z[which == k]
                bins.append({"rel_azimuth_deg": [math.degrees(edges[k]),
                                                 math.degrees(edges[k + 1])],
                             "n": int(zk.size),
                             "mean": float(zk.mean()) if zk.size else math.nan,
                             "rms": float(np.sqrt(np.mean(zk * zk))) if zk.size else math.nan})
            fit = phase_fit(z, rel)
            out["suns"][f"{sun:g}"] = {"n": int(z.size), "mean": float(z.mean()),
                                       "bins": bins, "fit": fit}
            print(f"sun {sun:g} deg: n {z.size}, z mean {z.mean():+.2f}, mean z^2 "
                  f"{fit['z_ms']:.2f} -> {fit['z_ms_after']:.2f} after c0 + c1 cos d + c2 "
                  f"cos 2d (c = {', '.join(f'{c:+.2f}' for c in fit['coef'])})", flush=True)
            for b in bins:
                a0, a1 = b["rel_azimuth_deg"]
                print(f"  {a0:+6.0f} .. {a1:+6.0f} deg: n {b['n']:4d}, z mean {b['mean']:+.2f}, "
                      f"rms {b['rms']:.2f}")
    finally:
        ctx.release()
    out["wall_s"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
