"""How the sun's band terms should scale with the blob's size: refits on calibration rows.

The area model's sun terms (``(edge_loss_per_sun1_px h cos d + edge_loss_per_sun2_px h cos 2d)
(P_ref / P)^w``, :func:`sensors.obsmodel.sun_view_terms`, ``w`` the kind's ``sun_size_power``)
widen the band lost round the outline. With ``w = 0`` they are a fixed number of pixels, so
their share of the area falls as ``P / A``; if the sun's error instead scales as the boundary
noise's sd, ``sqrt(P)``, ``w`` is 0.5. For each ``w`` (``--q``) this runs the shipped fit
(:func:`sensors.calibration.fit_kind` with ``sun_size_power=w``, the kind's calibrated domain)
on the rows' fit set and scores the held-out set: its ``-log L``, its z sd, and its z mean by
the view's azimuth from the sun's (``|d|`` in 45 deg bins, 0: the sun behind the camera) in
thirds of pixel area. :data:`sensors.calibration.SUN_SIZE_POWER` is the value the shipped fit
uses, chosen by this.

Usage::

    python benchmarks/bench_sun_scaling.py --rows DIR/area_xcd_x710cr_12mm_rows.csv
        [--kind cylinder] [--q 0 0.5 1] [--json]

The rows CSV is what ``angprof calibrate`` writes to its report directory (with the sun's
columns: files from before the sun's terms lack them). With ``--json`` the last line printed is
one JSON object of the figures. About 3 minutes a value of ``q`` for 2000 rows on 2 cores.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: Edges of the ``|d|`` bins (deg) and of the pixel-area thirds (px).
D_EDGES = (0.0, 45.0, 90.0, 135.0, 180.0)
SIZE_EDGES = (0.0, 1500.0, 8000.0, np.inf)


def score(rows: dict, kind: str, camera, q: float) -> dict:
    """Fit ``rows[kind]["fit"]`` with the sun's terms' size power ``q`` and score
    ``rows[kind]["held_out"]`` (module notes)."""
    from sensors.calibration import fit_kind, in_domain, model_columns
    from sensors.obsmodel import AreaModel, sun_relative_azimuth_deg
    from sim.calibrate import DOMAIN

    ident = AreaModel.identity(camera, (kind,))
    p, rep = fit_kind(ident, rows[kind]["fit"], min_pixel_area=DOMAIN[kind][0],
                      min_width_px=DOMAIN[kind][1], sun_size_power=q)
    m = AreaModel(ident.camera, {kind: p})
    held = rows[kind]["held_out"]
    held = held.subset(in_domain(m, held))
    pred, var = m.predict(kind, model_columns(held))
    z = (pred - held.columns["true_area_m2"]) / np.sqrt(var)
    d = sun_relative_azimuth_deg(held.columns["sun_cos1"], held.columns["sun_cos2"])
    A = held.columns["pixel_area"]
    cells = []
    for lo, hi in itertools.pairwise(SIZE_EDGES):
        sa = (A >= lo) & (A < hi)
        row = []
        for a, b in itertools.pairwise(D_EDGES):
            sel = sa & (d >= a) & ((d < b) if b < 180 else (d <= b))
            row.append({"d_deg": [a, b], "n": int(sel.sum()),
                        "mean": float(z[sel].mean()) if sel.any() else float("nan")})
        cells.append({"pixel_area": [lo, hi if np.isfinite(hi) else None], "bins": row})
    return {"q": q, "held_out_neg_log_likelihood": float(0.5 * np.sum(z * z + np.log(var))),
            "held_out_n": len(held), "z_sd": float(z.std()),
            "fit_neg_log_likelihood": rep["neg_log_likelihood"],
            "edge_loss_per_sun1_px": p.edge_loss_per_sun1_px,
            "edge_loss_per_sun2_px": p.edge_loss_per_sun2_px, "var_edge_px2": p.var_edge_px2,
            "by_size": cells}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=Path, required=True,
                    help="an `angprof calibrate` rows CSV, area_<camera>_<f>mm_rows.csv")
    ap.add_argument("--kind", default="cylinder", choices=("square", "cylinder", "vehicle"))
    ap.add_argument("--q", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from sim.calibrate import read_rows, rows_camera
    from sim.errors import SimError

    if not all(0.0 <= q <= 2.0 for q in args.q):
        ap.error(f"--q {args.q}: each must be within [0, 2]")
    try:  # read_rows' errors, unreadable or malformed, are SimErrors naming the file
        camera = rows_camera(args.rows)
        rows = read_rows(args.rows)
    except SimError as exc:
        ap.error(f"--rows {args.rows}: {exc}")
    if args.kind not in rows or not {"fit", "held_out"} <= set(rows[args.kind]):
        ap.error(f"--rows {args.rows}: no fit and held-out sets of {args.kind!r}")
    t0 = time.perf_counter()
    out = {"rows": str(args.rows), "kind": args.kind, "results": []}
    for q in args.q:
        r = score(rows, args.kind, camera, q)
        out["results"].append(r)
        cells = "  ".join(
            "/".join(f"{b['mean']:+.2f}" for b in c["bins"]) for c in r["by_size"])
        print(f"q {q}: held-out -log L {r['held_out_neg_log_likelihood']:.1f} (n "
              f"{r['held_out_n']}, z sd {r['z_sd']:.3f}), sun1 {r['edge_loss_per_sun1_px']:+.3f} "
              f"sun2 {r['edge_loss_per_sun2_px']:+.3f} px; z mean by |d| bin per size third: "
              f"{cells}", flush=True)
    out["wall_s"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
