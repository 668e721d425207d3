"""``angprof golden check|update SCENARIO...``: rerun scenarios against their golden profiles."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sim.commands.compare import tolerance_args, tolerance_of

#: Default folder of golden references.
DEFAULT_DIR = Path("golden")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``golden`` with its ``check`` and ``update`` actions."""
    p = subparsers.add_parser(
        "golden",
        help="rerun scenarios and check (or update) their golden reference profiles",
        description="Golden references are the profile files of a scenario's run, stored in "
        "DIR/NAME/ with the scenario's hash and the package version. 'check' reruns each "
        "scenario and compares every profile with its reference as 'angprof compare' does "
        "(exit 1 beyond tolerance, 2 when the references are missing or were made from other "
        "scenario values); 'update' reruns and rewrites them.",
    )
    sub = p.add_subparsers(dest="golden_command", metavar="ACTION", required=True)
    for name, text in (("check", "compare fresh runs with the golden profiles"),
                       ("update", "rerun and rewrite the golden profiles")):
        a = sub.add_parser(name, help=text, description=text)
        a.add_argument("scenarios", nargs="+", type=Path, metavar="SCENARIO",
                       help="scenario TOML files")
        a.add_argument("--dir", type=Path, default=DEFAULT_DIR,
                       help=f"folder of golden references (default: {DEFAULT_DIR}/)")
        if name == "check":
            tolerance_args(a)
            a.add_argument("--worst", type=int, default=5, metavar="K",
                           help="nodes listed per differing profile (5)")
            a.add_argument("--json", action="store_true", help="print one JSON object")
        a.set_defaults(func=_check if name == "check" else _update)


def _update(args: argparse.Namespace) -> int:
    from sim.regression.golden import update

    for path in args.scenarios:
        for f in update(path, args.dir):
            print(f"wrote {f}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from sim.regression.golden import check

    tol = tolerance_of(args)
    results = {str(path): check(path, args.dir, tol) for path in args.scenarios}
    if args.json:
        print(json.dumps({p: r.to_dict(args.worst) for p, r in results.items()}))
    else:
        for path, r in results.items():
            if r.passed:
                print(f"ok: {path} ({len(r.profiles)} profiles)")
            else:
                print(r.report(args.worst))
                print(f"FAILED: {path}")
    return 0 if all(r.passed for r in results.values()) else 1
