"""How a kind's pass bias depends on the blob's size: the shipped measurement, binned by pixel area.

The pass bias of a calibration file (``kinds.<kind>.pass_bias``) is measured over the simulated
passes of ``angprof calibrate --pass-bias`` (:func:`sim.calibrate.measure_pass_bias`). The passes
span the calibration's sizes (a log-uniform apparent size), and a bias that comes from a band of
fixed pixel width round the outline (the grass under a square's outline) is a larger share of a
small blob; the file carries the size law ``s(A)^2 = F + R (A_ref / A)^p`` fitted to every pass
(:func:`sim.calibrate.fit_pass_bias_size`). This runs the same measurement (same seeds, same
sampling, the shipped calibration file) for one camera and kind, and checks the law bin by bin
of each pass's median pixel area:

* ``sd_rel = sqrt(max(mean(m_i^2) - mean(w_i), 0))`` over the passes of the bin (the figure of
  :func:`sim.calibrate.pass_bias_statistic`), against ``sd_law``, ``sqrt(mean(s(A_i)^2))`` over
  them;
* ``z_rms``, the RMS of ``m_i / sqrt(s(A_i)^2 + w_i)``: 1 where the law is right, within
  ``z_rms_range`` (the central 95 % of ``sqrt(chi2_n / n)``) for a bin of ``n`` passes.

The law used is the one fitted here (``law``), which is the file's when the file was measured
with the same passes (``law_file``).

Usage::

    python benchmarks/bench_pass_bias_size.py [--focal-mm 12] [--kind square] [--instances 192]
        [--views 16] [--bins 150 400 1500 5000] [--json]

With ``--json`` the last line printed is one JSON object of the figures. About 3 minutes for
192 passes of 16 views of the 12 mm squares on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--focal-mm", type=float, default=12.0)
    ap.add_argument("--kind", default="square", choices=("square", "cylinder", "vehicle"))
    ap.add_argument("--instances", type=int, default=192)
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--bins", type=float, nargs="+", default=None,
                    help="inner bin edges, px (default sim.calibrate.PASS_BIAS_BIN_EDGES)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.bins is None:
        from sim.calibrate import PASS_BIAS_BIN_EDGES

        args.bins = list(PASS_BIAS_BIN_EDGES)
    if sorted(args.bins) != args.bins or any(not (math.isfinite(v) and v > 0) for v in args.bins):
        ap.error(f"--bins: expected ascending positive pixel areas, got {args.bins}")

    from sensors.camera import CameraModel
    from sensors.errors import SensorValueError
    from sim.calibrate import (
        CALIBRATION_DIR,
        area_model_for,
        file_name,
        measure_pass_bias,
        pass_bias_bins,
        sampling_of,
    )
    from sim.errors import SimError

    cam = CameraModel.from_physical(args.focal_mm * 1e-3)
    t0 = time.perf_counter()
    try:  # the shipped file and the sampling it was made with, as `--pass-bias` reads them
        model = area_model_for(cam)
        sampling = sampling_of(model, CALIBRATION_DIR / file_name(cam))
        res, rows = measure_pass_bias(cam, model, sampling, instances=args.instances,
                                      views=args.views, kinds=(args.kind,))
    except (SimError, SensorValueError) as exc:
        print(f"bench_pass_bias_size: {exc}", file=sys.stderr)
        return 2
    file_law = model.params(args.kind).pass_bias
    out = {"camera_mm": args.focal_mm, "kind": args.kind,
           **pass_bias_bins(rows[args.kind], args.bins),
           "sd_rel_file_procedure": res[args.kind].sd_rel,
           "law_file": None if file_law is None or file_law.size is None
           else file_law.size.model_dump(mode="json"),
           "wall_s": time.perf_counter() - t0}
    for b in out["bins"]:
        lo, hi = b["pixel_area"]
        top = "" if hi is None else f"{hi:.0f}"
        within = ("" if "within_z_sd" not in b
                  else f", views about their pass {b['within_z_sd']:.2f}")
        law = "" if "sd_law" not in b else (
            f"; law {100 * b['sd_law']:.2f} %, z RMS {b['z_rms']:.2f} "
            f"(honest {b['z_rms_range'][0]:.2f}-{b['z_rms_range'][1]:.2f})")
        print(f"{lo:7.0f}-{top:<7} px: {b['passes']:4d} passes, pass-bias sd "
              f"{100 * b['sd_rel']:.2f} % (RMS of the means {100 * b['rms_mean']:.2f} %, "
              f"white part {100 * b['white_sd']:.2f} %{within}){law}")
    lw = out["law"]
    print(f"all passes: {100 * out['sd_rel_all']:.2f} %; " + (
        "no size law (too few passes or sizes)" if lw is None else
        f"law s^2 = {100 * lw['sd_floor_rel']:.3f}^2 + {100 * lw['sd_ref_rel']:.3f}^2 "
        f"(1000 / A)^{lw['power']:.2f} (%), A in {lw['range_px'][0]:.0f}-"
        f"{lw['range_px'][1]:.0f} px"))
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
