"""The CLI dispatcher itself."""

import subprocess
import sys

from sim.cli import build_parser, main


def test_help_lists_no_unknown_command(capsys):
    assert main([]) == 2
    out = capsys.readouterr().out
    assert "usage: angprof" in out


def test_console_module_runs():
    res = subprocess.run(
        [sys.executable, "-m", "sim.cli", "--help"], capture_output=True, text=True, check=False
    )
    assert res.returncode == 0
    assert "angprof" in res.stdout


def test_every_subcommand_has_help():
    parser = build_parser()
    for action in parser._subparsers._group_actions:
        for name, sub in action.choices.items():
            assert sub.format_help().startswith("usage: angprof " + name.split()[0])
