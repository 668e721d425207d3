"""``angprof calibrate``: fit the area observation model of the project's cameras on renders."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from sim.errors import SimError

DEFAULT_AIR_MM = (12.0, 8.0)
DEFAULT_GROUND_MM = (6.0,)


class CalibrateArgumentError(SimError, ValueError):
    """A bad ``angprof calibrate`` argument."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``calibrate``."""
    from sim.calibrate import CALIBRATION_DIR

    p = subparsers.add_parser(
        "calibrate",
        help="fit the cameras' area observation models on rendered views",
        description="Render each profiled kind (square, cylinder, vehicle) over random ranges, "
        "view directions, positions in the frame, sun, exposure, motion blur and noise; fit the "
        "area model's bias and variance per kind on one set and check the standardised "
        "residuals on a disjoint held-out set. Writes area_<camera>_<f>mm.json per camera, "
        "with the rows (CSV) and a PNG of the residuals in the report directory.",
    )
    p.add_argument("--air-mm", type=float, nargs="*", default=list(DEFAULT_AIR_MM),
                   help="focal lengths (mm) of the XCD-X710CR UAV cameras, calibrated on views "
                   "from above (default: 12 8)")
    p.add_argument("--ground-mm", type=float, nargs="*", default=list(DEFAULT_GROUND_MM),
                   help="focal lengths (mm) of the UGV cameras, calibrated on views near the "
                   "horizontal (default: 6)")
    p.add_argument("--views", type=int, default=1500,
                   help="views per kind in each of the fit and held-out sets (default 1500)")
    p.add_argument("--seed", type=int, default=20240,
                   help="seed of the fit set; the held-out set uses seed + 1 (default 20240)")
    p.add_argument("--out", type=Path, default=CALIBRATION_DIR,
                   help="directory for the calibration files (default: assets/calibration)")
    p.add_argument("--report", type=Path, default=Path("runs") / "calibration",
                   help="directory for the rows CSV and residual PNGs (default: "
                   "runs/calibration)")
    p.add_argument("--from-rows", type=Path, nargs="+", default=None, metavar="CSV",
                   help="re-fit from the rows CSVs of an earlier calibration (no rendering); "
                   "the camera is read from the file name area_<camera>_<f>mm_rows.csv")
    p.add_argument("--pass-bias", action="store_true",
                   help="measure only the pass-level relative bias of every calibration file "
                   "area_*.json in --out (simulated passes: one operating point, the azimuth "
                   "free) and add it to the files as kinds.<kind>.pass_bias; nothing is refitted")
    p.add_argument("--direction", action="store_true",
                   help="measure only the share of each kind's view variance that one "
                   "direction keeps (simulated passes, each view rendered twice with the image "
                   "shifted by up to 2 px) and add it to every calibration file area_*.json in "
                   "--out as kinds.<kind>.direction; nothing is refitted")
    p.add_argument("--instances", type=int, default=None, metavar="K",
                   help="with --pass-bias or --direction: passes per kind and camera (default "
                   "24, >= 2)")
    p.add_argument("--views-per-instance", type=int, default=None, metavar="V",
                   help="with --pass-bias or --direction: views per pass (default 16, >= 4)")
    p.add_argument("--pass-seed", type=int, default=None, metavar="S",
                   help="with --pass-bias or --direction: base seed; each camera uses S + 10 x "
                   "its focal length in mm (default 30000; --direction adds 500)")
    p.set_defaults(func=_calibrate)


def _calibrate(args: argparse.Namespace) -> int:
    from sensors.camera import CameraModel
    from sim.calibrate import AIR, GROUND, calibrate_camera, file_name, summary_line

    pass_only = ("instances", "views_per_instance", "pass_seed")
    if args.pass_bias and args.direction:
        raise CalibrateArgumentError("--pass-bias and --direction: one at a time")
    if args.pass_bias or args.direction:
        return _pass_bias(args)
    given = [k for k in pass_only if getattr(args, k) is not None]
    if given:
        raise CalibrateArgumentError(
            f"--{given[0].replace('_', '-')}: only with --pass-bias or --direction")
    if args.views < 20:
        raise CalibrateArgumentError(f"--views: expected an integer >= 20, got {args.views}")
    if args.seed < 0:
        raise CalibrateArgumentError(f"--seed: expected an integer >= 0, got {args.seed}")
    jobs = [(f, AIR) for f in args.air_mm] + [(f, GROUND) for f in args.ground_mm]
    for f, _ in jobs:
        if not (math.isfinite(f) and 1.0 <= f <= 100.0):
            raise CalibrateArgumentError(f"--air-mm / --ground-mm: expected 1 .. 100 mm, got {f}")
    if not jobs:
        raise CalibrateArgumentError("no camera to calibrate: give --air-mm or --ground-mm")
    status = 0
    if args.from_rows:
        return _refit(args)
    for f, sampling in jobs:
        cam = CameraModel.from_physical(f * 1e-3)
        model, _ = calibrate_camera(cam, args.views, args.seed, args.report, sampling,
                                    progress=lambda line: print(line, flush=True))
        args.out.mkdir(parents=True, exist_ok=True)
        path = args.out / file_name(cam)
        model.save(path)
        print(f"{path}: {summary_line(model)}")
        if not model.diagnostics["held_out_ok"]:
            status = 1
    return status


def _refit(args: argparse.Namespace) -> int:
    from sensors.obsmodel import AreaModel
    from sim.calibrate import (
        file_name,
        fit_sets,
        plot_residuals,
        read_rows,
        rows_camera,
        summary_line,
    )

    status = 0
    for path in args.from_rows:
        try:
            cam = rows_camera(path)
        except SimError as exc:
            raise CalibrateArgumentError(f"--from-rows: {exc}") from exc
        sets = read_rows(path)
        info = {"refit_from": path.name}
        before = path.with_name(file_name(cam))  # the calibration that wrote the rows
        if before.exists():
            old = AreaModel.load(before).diagnostics
            info.update({k: old[k] for k in ("views_per_kind", "seeds", "sampling", "clutter")
                         if k in old})
        model = fit_sets(cam, sets, info)
        args.out.mkdir(parents=True, exist_ok=True)
        out = args.out / file_name(cam)
        model.save(out)
        args.report.mkdir(parents=True, exist_ok=True)
        plot_residuals(model, sets, args.report / f"{out.stem}_zscores.png")
        print(f"{out}: {summary_line(model)}")
        if not model.diagnostics["held_out_ok"]:
            status = 1
    return status


def _pass_bias(args: argparse.Namespace) -> int:
    """``--pass-bias`` / ``--direction``: measure and add the pass bias (or the direction
    share) to every calibration file in ``--out``."""
    from sensors.camera import CameraModel
    from sensors.obsmodel import AreaModel
    from sim.calibrate import (
        DIRECTION_SEED_OFFSET,
        PASS_INSTANCES,
        PASS_SEED,
        PASS_VIEWS,
        measure_direction_share,
        measure_pass_bias,
        pass_seed,
        plot_pass_bias,
        sampling_of,
        write_pass_bias,
    )

    k = PASS_INSTANCES if args.instances is None else args.instances
    v = PASS_VIEWS if args.views_per_instance is None else args.views_per_instance
    base = PASS_SEED if args.pass_seed is None else args.pass_seed
    if k < 2:
        raise CalibrateArgumentError(f"--instances: expected an integer >= 2, got {k}")
    if v < 4:
        raise CalibrateArgumentError(f"--views-per-instance: expected an integer >= 4, got {v}")
    if base < 0:
        raise CalibrateArgumentError(f"--pass-seed: expected an integer >= 0, got {base}")
    flag = "--direction" if args.direction else "--pass-bias"
    if args.from_rows:
        raise CalibrateArgumentError(f"{flag}: not with --from-rows (it renders)")
    if not args.out.is_dir():
        raise CalibrateArgumentError(f"--out {args.out}: no such directory")
    paths = sorted(args.out.glob("area_*.json"))
    if not paths:
        raise CalibrateArgumentError(f"--out {args.out}: no calibration file area_*.json")
    jobs = []
    for path in paths:  # every file is read and checked before any renders
        model = AreaModel.load(path)
        c = model.camera
        cam = CameraModel.from_physical(c.focal_length_mm * 1e-3, width=c.width,
                                        height=c.height, name=c.name)
        model.check_camera(cam)
        jobs.append((path, model, cam, sampling_of(model, path)))
    for path, model, cam, sampling in jobs:
        if args.direction:
            found, _ = measure_direction_share(
                cam, model, sampling, k, v, pass_seed(cam, base) + DIRECTION_SEED_OFFSET,
                kinds=tuple(sorted(model.kinds)), progress=lambda line: print(line, flush=True))
            write_pass_bias(path, found, key="direction")
            print(f"{path}: direction of {', '.join(found)} written", flush=True)
            continue
        results, rows = measure_pass_bias(cam, model, sampling, k, v, pass_seed(cam, base),
                                          kinds=tuple(sorted(model.kinds)),
                                          progress=lambda line: print(line, flush=True))
        written = write_pass_bias(path, results)
        args.report.mkdir(parents=True, exist_ok=True)
        png = plot_pass_bias(written, rows, args.report / f"{path.stem}_pass_bias.png")
        print(f"{path}: pass_bias of {', '.join(results)} written ({png})", flush=True)
    return 0
