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
    p.add_argument(
        "--airspeed",
        type=number(0, MAX_AIRSPEED, open_lo=True),
        default=35.0,
        help="true airspeed, m/s (35)",
    )
    p.add_argument(
        "--wind-speed", type=number(0, MAX_AIRSPEED), default=0.0, help="wind speed, m/s (0)"
    )
    p.add_argument(
        "--wind-from",
        type=number(-360, 360),
        default=270.0,
        help="direction the wind blows FROM, deg clockwise from north (270 = west)",
    )
    p.add_argument(
        "--depression",
        type=number(-90, 90, open_lo=True, open_hi=True),
        default=15.0,
        help="camera depression below the wing axis, deg (15)",
    )
    p.add_argument(
        "--side",
        choices=["right", "left"],
        default="right",
        help="wing the camera looks out of (right -> clockwise orbit)",
    )
    p.add_argument(
        "--hfov",
        type=number(0, 180, open_lo=True, open_hi=True),
        default=50.0,
        help="horizontal field of view, deg (50)",
    )
    p.add_argument(
        "--width",
        type=number(16, MAX_IMAGE_PX, integer=True),
        default=1024,
        help="image width, px (1024)",
    )
    p.add_argument(
        "--image-height",
        type=number(16, MAX_IMAGE_PX, integer=True),
        default=768,
        help="image height, px (768)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--radius", type=number(0, MAX_RADIUS_M, open_lo=True), help="ground radius, m")
    g.add_argument(
        "--height", type=number(0, MAX_ALTITUDE_M, open_lo=True), help="height above the target, m"
    )
    g.add_argument(
        "--bank", type=number(0, 90, open_lo=True, open_hi=True), help="calm-air bank, deg"
    )
    p.add_argument(
        "--max-bank",
        type=number(0, 90, open_lo=True, open_hi=True),
        default=45.0,
        help="max bank, deg (45)",
    )
    p.add_argument(
        "--stall-speed",
        type=number(0, MAX_AIRSPEED, open_lo=True),
        default=20.0,
        help="1-g stall speed, m/s (20)",
    )
    p.add_argument(
        "--stall-margin",
        type=number(1, 10),
        default=1.3,
        help="airspeed / stall speed at the load factor, >= (1.3)",
    )
    p.add_argument("--max-load", type=number(1, 20), default=2.0, help="max load factor, g (2)")
    p.add_argument(
        "--min-alt", type=number(0, MAX_ALTITUDE_M), default=40.0, help="min height, m (40)"
    )
    p.add_argument(
        "--max-alt",
        type=number(0, MAX_ALTITUDE_M, open_lo=True),
        default=600.0,
        help="max height, m (600)",
    )
    p.add_argument(
        "--pitch",
        type=number(-90, 90, open_lo=True, open_hi=True),
        default=0.0,
        help="pitch attitude in the turn, deg (0)",
    )
    p.add_argument(
        "--object-size", type=number(0, 2000, open_lo=True), default=1.0, help="object size, m (1)"
    )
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
