"""``angprof compare NEW REF``: two profile files or two run directories, node by node."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sim.errors import SimError


def tolerance_args(p: argparse.ArgumentParser) -> None:
    """Add ``--sigma`` and ``--rtol`` (shared by ``compare`` and ``golden``)."""
    from sim.regression.compare import Tolerance

    d = Tolerance()
    p.add_argument("--sigma", type=float, default=d.sigma, metavar="K",
                   help=f"largest mean difference per node in combined sigmas ({d.sigma:g})")
    p.add_argument("--rtol", type=float, default=d.rtol, metavar="R",
                   help="largest relative change of the marginal information per node and of "
                   f"the geometric-mean information from log det ({d.rtol:g})")


def tolerance_of(args: argparse.Namespace):
    """The :class:`~sim.regression.compare.Tolerance` of parsed ``--sigma`` / ``--rtol``."""
    from sim.regression.compare import Tolerance

    for name in ("sigma", "rtol"):
        v = getattr(args, name)
        if not (v >= 0 and v < float("inf")):
            raise SimError(f"--{name}: expected a finite number >= 0, got {v}")
    return Tolerance(sigma=args.sigma, rtol=args.rtol)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``compare``."""
    p = subparsers.add_parser(
        "compare",
        help="compare two profile files or two run directories (exit 1 beyond tolerance)",
        description="Compare a new angular profile with a reference on the same mesh: the mean "
        "difference per node in units of the combined sigma, the ratio of marginal information "
        "and the difference in log det. Two run directories are compared object by object "
        "(every file in profiles/). Prints the worst nodes; exit status 0 within tolerance, 1 "
        "beyond it, 2 when the two cannot be compared (different meshes, missing files).",
    )
    p.add_argument("new", type=Path, help="new profile file or run directory")
    p.add_argument("ref", type=Path, help="reference profile file or run directory")
    tolerance_args(p)
    p.add_argument("--worst", type=int, default=10, metavar="K",
                   help="nodes listed per profile (10)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sim.regression.compare import compare_paths

    if args.worst < 0:
        raise SimError(f"--worst: expected an integer >= 0, got {args.worst}")
    result = compare_paths(args.new, args.ref, tolerance_of(args))
    if args.json:
        print(json.dumps(result.to_dict(args.worst)))
    else:
        print(result.report(args.worst))
    return 0 if result.passed else 1
