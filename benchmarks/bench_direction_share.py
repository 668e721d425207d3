"""What one direction's share of the view variance is made of: the shipped measurement and variants.

``angprof calibrate --direction`` measures, per camera and kind, the share ``frac`` of the
calibrated view variance that two renders of one direction share (the second with the image
shifted by up to 2 px: :func:`sim.calibrate.measure_direction_share`, written as
``kinds.<kind>.direction``). ``fusion.direction_bias = "calibrated"`` considers it as a field of
node biases. This runs the same measurement for one camera and kind, and variants that say what
the shared part is and how far it reaches:

* ``shipped``: the file's procedure (its seed; with the file's pass count the file's figure);
* ``turn_<a>``: the second render's view direction turned by ``a`` degrees of arc about the
  object's vertical: what two views that far apart on one pass share (how far the shared part
  reaches, against the profile mesh's edge);
* ``reroll_<r>``: the second render rolled about its ray to the object by up to ``r`` degrees:
  whether the shared part follows the outline's angle to the pixel grid (an aircraft's attitude
  wanders between two visits of one direction);
* ``sun_<s>`` (``--sun-deg``): every pass under a sun at ``s`` degrees elevation (the
  calibration draws 30-70 deg): how the share depends on the light, which the area model does
  not take as an input.

Each variant also gives ``z_ms``, the mean of every render's squared residual over its
calibrated variance: the whole error of a view (pass, direction and frame parts) against what
the file claims, 1 over the calibration's conditions (``shipped``), below 1 where the
conditions are kinder than the calibration's average (a higher sun).

Usage::

    python benchmarks/bench_direction_share.py [--focal-mm 12] [--kind cylinder] [--passes 32]
        [--turn-deg 4 8] [--reroll-deg 3] [--sun-deg 55] [--json]

With ``--json`` the last line printed is one JSON object of the figures. About 3 minutes for
the 12 mm cylinder's defaults on 2 cores.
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


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--focal-mm", type=float, default=12.0)
    ap.add_argument("--kind", default="cylinder", choices=("square", "cylinder", "vehicle"))
    ap.add_argument("--passes", type=int, default=32)
    ap.add_argument("--turn-deg", type=float, nargs="*", default=[4.0, 8.0])
    ap.add_argument("--reroll-deg", type=float, nargs="*", default=[3.0])
    ap.add_argument("--sun-deg", type=float, nargs="*", default=[55.0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.passes < 2:
        ap.error(f"--passes: expected an integer >= 2, got {args.passes}")
    for flag, vals, hi in (("--turn-deg", args.turn_deg, 45.0),
                           ("--reroll-deg", args.reroll_deg, 45.0),
                           ("--sun-deg", args.sun_deg, 90.0)):
        bad = [v for v in vals if not (math.isfinite(v) and 0.0 < v <= hi)]
        if bad:
            ap.error(f"{flag}: expected degrees in (0, {hi:g}], got {bad[0]}")

    from sensors.camera import CameraModel
    from sensors.render import create_context
    from sim.calibrate import (
        area_model_for,
        file_name,
        measure_direction_share,
        sampling_of,
    )

    cam = CameraModel.from_physical(args.focal_mm * 1e-3)
    model = area_model_for(cam)
    sampling = sampling_of(model, Path(file_name(cam)))
    shipped = model.params(args.kind).direction
    variants: dict[str, dict] = {"shipped": {}}
    for a in args.turn_deg:
        variants[f"turn_{a:g}"] = {"turn_deg": a}
    for r in args.reroll_deg:
        variants[f"reroll_{r:g}"] = {"reroll_deg": r}
    for s in args.sun_deg:
        variants[f"sun_{s:g}"] = {"sampling": replace(sampling, sun_elevation_deg=(s, s))}
    ctx = create_context()
    out: dict = {"camera_mm": args.focal_mm, "kind": args.kind, "passes": args.passes,
                 "file": None if shipped is None else shipped.model_dump(), "variants": {}}
    t0 = time.perf_counter()
    try:
        for name, kw in variants.items():
            sp = kw.pop("sampling", sampling)
            res, rows = measure_direction_share(cam, model, sp, args.passes,
                                                kinds=(args.kind,), ctx=ctx, **kw)
            d = res[args.kind]
            # every render's z^2: the view's whole error (pass, direction and frame parts)
            # over its calibrated variance, 1 where the calibration's conditions are the runs'
            z_ms = float(np.mean(np.concatenate([np.square(r["z"]).ravel()
                                                 for r in rows[args.kind]])))
            out["variants"][name] = {"frac": d.frac, "frac_se": d.frac_se,
                                     "frame_frac": d.frame_frac, "z_ms": z_ms,
                                     "turn_deg": d.turn_deg, "reroll_deg": d.reroll_deg}
            print(f"{name:10s} frac {d.frac:.3f} +- {d.frac_se:.3f}, frame share "
                  f"{d.frame_frac:.3f}, mean z^2 {z_ms:.3f}", flush=True)
    finally:
        ctx.release()
    out["wall_s"] = time.perf_counter() - t0
    if shipped is not None:
        print(f"file: frac {shipped.frac:.3f} +- {shipped.frac_se:.3f} over {shipped.passes} "
              "passes")
    if args.json:
        print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
