"""``angprof plan-orbit``: the matched (R, h, phi) orbit for a lateral camera, with predictions."""

from __future__ import annotations

import argparse
import json
import math

from sim.scenario.base import MAX_AIRSPEED, MAX_ALTITUDE_M, MAX_RADIUS_M
from sim.scenario.settings import wind_velocity_enu
from sim.scenario.vehicles import MAX_IMAGE_PX
from vehicles.aircraft import AircraftLimits
from vehicles.mounts import CameraMount, Pinhole
from vehicles.orbit import plan_orbit


def number(
    lo: float, hi: float, *, integer: bool = False, open_lo: bool = False, open_hi: bool = False
):
    """An argparse ``type`` for a number within physical bounds (nan and inf refused): the
    parser then reports a value out of range as its one-line error, naming the option."""
    lb, hb = ("(" if open_lo else "["), (")" if open_hi else "]")

    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            what = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"expected {what}, got {text[:40]!r}") from None
        ok = (
            math.isfinite(value)
            and (lo < value if open_lo else lo <= value)
            and (value < hi if open_hi else value <= hi)
        )
        if not ok:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if integer else 'a number'} in {lb}{lo:g}, {hi:g}{hb}, "
                f"got {text[:40]!r}"
            )
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plan-orbit`` subcommand."""
    p = subparsers.add_parser(
        "plan-orbit",
        help="plan the banked orbit that keeps a ground target centred in a lateral camera",
        description="Solve the coordinated turn tan(phi) = V^2/(gR) together with the line of "
        "sight of a lateral camera (depression below the wing) to the orbit centre; check the "
        "aircraft limits over a lap in the wind; predict the viewing-elevation band, the "
        "object's size in pixels and the fraction of each lap in view. Give at most one of "
        "--radius, --height, --bank; with none the smallest feasible radius is chosen.",
    )
    ranged = {  # option: (lo, hi, open_lo, open_hi), default, help
        "--airspeed": ((0, MAX_AIRSPEED, True, False), 35.0, "true airspeed, m/s (35)"),
        "--wind-speed": ((0, MAX_AIRSPEED, False, False), 0.0, "wind speed, m/s (0)"),
        "--wind-from": ((-360, 360, False, False), 270.0,
                        "direction the wind blows FROM, deg clockwise from north (270 = west)"),
        "--depression": ((-90, 90, True, True), 15.0,
                         "camera depression below the wing axis, deg (15)"),
        "--side": (None, "right", "wing the camera looks out of (right -> clockwise orbit)"),
        "--hfov": ((0, 180, True, True), 50.0, "horizontal field of view, deg (50)"),
        "--width": ((16, MAX_IMAGE_PX, False, False, True), 1024, "image width, px (1024)"),
        "--image-height": ((16, MAX_IMAGE_PX, False, False, True), 768,
                           "image height, px (768)"),
        "--radius": ((0, MAX_RADIUS_M, True, False), None, "ground radius, m"),
        "--height": ((0, MAX_ALTITUDE_M, True, False), None, "height above the target, m"),
        "--bank": ((0, 90, True, True), None, "calm-air bank, deg"),
        "--max-bank": ((0, 90, True, True), 45.0, "max bank, deg (45)"),
        "--stall-speed": ((0, MAX_AIRSPEED, True, False), 20.0, "1-g stall speed, m/s (20)"),
        "--stall-margin": ((1, 10, False, False), 1.3,
                           "airspeed / stall speed at the load factor, >= (1.3)"),
        "--max-load": ((1, 20, False, False), 2.0, "max load factor, g (2)"),
        "--min-alt": ((0, MAX_ALTITUDE_M, False, False), 40.0, "min height, m (40)"),
        "--max-alt": ((0, MAX_ALTITUDE_M, True, False), 600.0, "max height, m (600)"),
        "--pitch": ((-90, 90, True, True), 0.0, "pitch attitude in the turn, deg (0)"),
        "--object-size": ((0, 2000, True, False), 1.0, "object size, m (1)"),
    }
    pins = p.add_mutually_exclusive_group()  # at most one of --radius, --height, --bank
    for flag, (bounds, default, text) in ranged.items():
        where = pins if flag in ("--radius", "--height", "--bank") else p
        if bounds is None:
            where.add_argument(flag, choices=["right", "left"], default=default, help=text)
            continue
        lo, hi, open_lo, open_hi, *integer = bounds
        kind = number(lo, hi, integer=bool(integer), open_lo=open_lo, open_hi=open_hi)
        kwargs = {} if default is None else {"default": default}
        where.add_argument(flag, type=kind, help=text, **kwargs)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    limits = AircraftLimits(
        max_bank=math.radians(args.max_bank),
        stall_speed=args.stall_speed,
        stall_margin=args.stall_margin,
        max_load_factor=args.max_load,
        min_alt=args.min_alt,
        max_alt=args.max_alt,
    )
    mount = CameraMount.lateral(args.side, math.radians(args.depression))
    camera = Pinhole.from_fov(math.radians(args.hfov), args.width, args.image_height)
    wind = wind_velocity_enu(args.wind_speed, args.wind_from)[:2]
    plan = plan_orbit(
        args.airspeed,
        mount,
        camera,
        limits,
        wind=wind,
        radius=args.radius,
        height=args.height,
        bank=None if args.bank is None else math.radians(args.bank),
        pitch=math.radians(args.pitch),
        object_size=args.object_size,
    )
    d = plan.to_dict()
    if args.json:
        print(json.dumps(d))
        return 0
    print(
        f"orbit {d['direction']}: radius {plan.radius:.1f} m, height {plan.height:.1f} m, "
        f"bank {d['bank_deg']:.1f} deg at {plan.airspeed:.1f} m/s"
    )
    lo, hi = d["bank_band_deg"]
    g0, g1 = d["ground_speed_band"]
    print(
        f"  over a lap: bank {lo:.1f}..{hi:.1f} deg, ground speed {g0:.1f}..{g1:.1f} m/s, "
        f"load factor <= {plan.load_factor:.2f} g, min safe airspeed {plan.min_airspeed:.1f} m/s"
    )
    e0, e1 = d["elevation_band_deg"]
    print(
        f"  viewing elevation {d['elevation_deg']:.1f} deg (band {e0:.1f}..{e1:.1f} deg), "
        f"slant range {plan.slant_range:.1f} m"
    )
    print(
        f"  a {plan.object_size:g} m object is {plan.object_px:.1f} px "
        f"({plan.gsd:.3f} m/px); target in view {100 * plan.fraction_in_view:.1f} % of a lap"
    )
    return 0
