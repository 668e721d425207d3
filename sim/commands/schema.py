"""``angprof schema``: print or write the JSON Schema of scenario files; optionally check files."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sim.errors import ScenarioError, error_lines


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
        help="validate these scenario files and resolve their missions, as a run would "
        "(exit 2 if any is invalid)",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="with --check: print one JSON object, per file its status, problems and "
        "resolved missions (the numbers a run's summary.json 'plans' holds)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``angprof schema``."""
    from fusion.io import write_atomic
    from sim.plan import check_scenario
    from sim.scenario import ScenarioValidationError, load_scenario, scenario_json_schema

    if args.json and not args.check:
        raise ScenarioError("--json: only with --check FILE...")
    if args.check:
        failed = 0
        report: dict[str, dict] = {}
        for path in args.check:
            try:
                plan = check_scenario(load_scenario(path))
            except ScenarioError as exc:
                failed += 1
                problems = ([str(p) for p in exc.problems]
                            if isinstance(exc, ScenarioValidationError) else [str(exc)])
                report[str(path)] = {"ok": False, "problems": problems}
                if not args.json:
                    for line in error_lines(exc):
                        print(f"angprof schema: error: {line}", file=sys.stderr)
            else:
                report[str(path)] = {"ok": True, "name": plan.name, "missions": plan.missions()}
                if not args.json:
                    print(f"ok: {path} ({plan.name}, {len(plan.vehicles)} vehicles)")
        if args.json:
            print(json.dumps(report, indent=2, sort_keys=True))
        return 2 if failed else 0
    text = json.dumps(scenario_json_schema(), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
        return 0
    write_atomic(args.out, text)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
