"""``angprof profile show FILE``: pictures of a stored angular profile."""

from __future__ import annotations

import argparse
from pathlib import Path

from fusion.io import load_profile
from fusion.plots import plot_profile


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``profile`` and its ``show`` subcommand."""
    p = subparsers.add_parser("profile", help="inspect angular-profile files")
    sub = p.add_subparsers(dest="profile_command", metavar="ACTION", required=True)
    show = sub.add_parser(
        "show",
        help="write PNGs of a profile file (ring: mean ±2σ and covariance; sphere: maps)",
        description="Write PNG pictures of a profile file: a 1D profile gets its mean with a "
        "±2σ band and the covariance image; a 2D profile gets azimuth x elevation maps of the "
        "mean, sigma and information.",
    )
    show.add_argument("file", type=Path, help="profile file (.h5 or .npz)")
    show.add_argument("--out", type=Path, default=None,
                      help="directory for the PNGs (default: beside the file)")
    show.set_defaults(func=_show)


def _show(args: argparse.Namespace) -> int:
    profile, estimate = load_profile(args.file)
    if estimate is None:
        estimate = profile.estimate()
    out = args.out or args.file.parent
    for path in plot_profile(profile, estimate, out, stem=args.file.stem):
        print(path)
    return 0
