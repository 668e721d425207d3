"""``angprof schema``: print or write the JSON Schema of scenario files; optionally check files."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from sim.errors import ScenarioError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``schema`` subcommand."""
    parser = subparsers.add_parser(
        "schema",
        help="print the JSON Schema of scenario files (or check scenario files)",
        description=(
            "Print the JSON Schema (draft 2020-12) of angprof scenario TOML files, or write it "
            "with --out. With --check, validate scenario files instead and report each one."
        ),
    )
    parser.add_argument("--out", type=Path, default=None, help="write the schema to this file")
    parser.add_argument(
        "--check",
        nargs="+",
        type=Path,
        default=None,
        metavar="SCENARIO",
        help="validate these scenario files (exit 2 if any is invalid)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``angprof schema``."""
    from sim.scenario import load_scenario, scenario_json_schema

    if args.check:
        failed = 0
        for path in args.check:
            try:
                scenario = load_scenario(path)
            except ScenarioError as exc:
                failed += 1
                print(f"invalid: {exc}", file=sys.stderr)
            else:
                print(f"ok: {path} ({scenario.name}, {len(scenario.vehicles)} vehicles)")
        return 2 if failed else 0
    text = json.dumps(scenario_json_schema(), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
        return 0
    _write_atomic(args.out, text)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
