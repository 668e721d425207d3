"""Seeded fuzz of the scenario check and the command line: no traceback, no hang, no escape.

Each test draws its cases from a fixed seed, runs them all, counts the failures of each kind
and asserts every count is zero (the report names the first few cases of each):

- scenario mutations: a value of a real scenario replaced by a hostile one (1e308, 2^63-1,
  nan, paths such as ``../../x`` or ``/dev/zero``, 100,000 characters, deep nesting, wrong
  types), a key deleted, an unknown key added; checked by validation and, when that passes,
  by the scenario check (:func:`sim.plan.check_scenario`), never run;
- scenario text: bytes of a real scenario file flipped, cut or repeated, read by
  :func:`sim.scenario.load_scenario`;
- command lines: random arguments of every subcommand, through :func:`sim.cli.main` in-process
  (output captured), with the simulation itself replaced by a stub that refuses to run: every
  case must end in exit status 0 or one-line errors with status 2.

A *traceback* is any exception other than the package's one-line errors; a *hang* a case
slower than ``HANG_S``; an *escape* a file written outside the case's working directory, or a
default run directory outside ``runs/``.
"""

from __future__ import annotations

import copy
import io
import math
import os
import re
import time
import tomllib
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

import sim.run
from sim.cli import main
from sim.errors import USER_ERRORS, SimError
from sim.plan import check_scenario
from sim.run import run_directory
from sim.scenario import load_scenario, validate_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
#: A case slower than this counts as a hang (s; generous: the test machine is shared).
HANG_S = 10.0


def _deep(n: int):
    v: object = 1.0
    for _ in range(n):
        v = {"a": v}
    return v


HOSTILE = [1e308, -1e308, 2**63 - 1, -(2**63), 2**64, 0, -1, 1e-9, -0.0, math.nan, math.inf,
           -math.inf, True, False, "", "x" * 100_000, "../../../../x", "/etc/passwd",
           "/dev/zero", "a/b", "\x00", "é", "1e308", [], {}, [1e308] * 3, [0.0, 0.0, -1e308],
           [[1.0]], {"kind": "nope"}, _deep(40), [_deep(30)], 1.5, 7, 3600.0, 1e6, 100000]


def _paths(data, prefix=()):
    """Every key path of nested dicts and lists."""
    out = []
    if isinstance(data, dict):
        for k, v in data.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out.append((*prefix, i))
            out += _paths(v, (*prefix, i))
    return out


def _mutate(base: dict, rng: np.random.Generator) -> dict:
    data = copy.deepcopy(base)
    for _ in range(int(rng.integers(1, 4))):
        paths = _paths(data)
        if not paths:
            break
        path = paths[int(rng.integers(len(paths)))]
        parent = data
        for p in path[:-1]:
            parent = parent[p]
        op = rng.random()
        value = copy.deepcopy(HOSTILE[int(rng.integers(len(HOSTILE)))])
        if op < 0.7:
            parent[path[-1]] = value
        elif op < 0.85 and isinstance(parent, dict):
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[f"unknown_{int(rng.integers(100))}"] = value
        else:
            parent.append(copy.deepcopy(parent[path[-1]]))
    return data


class Tally:
    """Counts of each failure kind, with the first few cases of each."""

    def __init__(self) -> None:
        self.cases = 0
        self.failures: dict[str, list[str]] = {"traceback": [], "hang": [], "escape": []}

    def add(self, kind: str, what: str) -> None:
        self.failures[kind].append(what[:300])

    def check(self, minimum: int) -> None:
        assert self.cases >= minimum
        report = {k: (len(v), sorted(set(v))[:6]) for k, v in self.failures.items() if v}
        assert not report, f"{self.cases} cases: {report}"


def test_scenario_mutations_end_in_the_one_line_error_or_a_plan(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    bases = [tomllib.loads(p.read_text()) for p in SCENARIOS]
    rng = np.random.default_rng(20261215)
    tally = Tally()
    checked = 0
    for case in range(1200):
        data = _mutate(bases[case % len(bases)], rng)
        t0 = time.perf_counter()
        try:
            scenario = validate_scenario(data, source=f"<case {case}>")
            if checked < 100:  # the check resolves every mission: a sample of the valid ones
                checked += 1
                plan = check_scenario(scenario)
                out = run_directory(plan).resolve()
                if (tmp_path / "runs").resolve() not in out.parents:
                    tally.add("escape", f"case {case}: run directory {out}")
            str(scenario.name)
        except USER_ERRORS as exc:
            lines = str(exc).splitlines()
            # validation names the source given; the check of a scenario not read from a file
            # says "<scenario>"
            if not lines or not lines[0].startswith((f"<case {case}>", "<scenario>")):
                tally.add("traceback", f"case {case}: message without its source: {exc}")
        except Exception as exc:
            tally.add("traceback", f"case {case}: {type(exc).__name__}: {exc}")
        if time.perf_counter() - t0 > HANG_S:
            tally.add("hang", f"case {case}: {time.perf_counter() - t0:.1f} s")
        tally.cases += 1
    assert checked >= 50, "too few valid mutations reached the check"
    tally.check(1000)


def test_scenario_text_mutations_end_in_the_one_line_error(tmp_path):
    texts = [p.read_bytes() for p in SCENARIOS]
    rng = np.random.default_rng(151215)
    tally = Tally()
    path = tmp_path / "case.toml"
    snippets = [b"[", b"]", b"=", b'"', b"1e308", b"nan", b"[[vehicles]]\n", b"\xff\xfe",
                b"\x00", b"{", b"}", b"\n[world]\n", b"name = '../x'\n", b"= [[[[[[[[[[[["]
    for case in range(1000):
        raw = bytearray(texts[case % len(texts)])
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(len(raw)))
            op = rng.random()
            if op < 0.4:
                raw[i] ^= 1 << int(rng.integers(8))
            elif op < 0.7:
                raw[i:i] = snippets[int(rng.integers(len(snippets)))]
            elif op < 0.85:
                del raw[i:i + int(rng.integers(1, 40))]
            else:
                raw = raw[:i]
                if not raw:
                    break
        path.write_bytes(bytes(raw))
        t0 = time.perf_counter()
        try:
            load_scenario(path)
        except USER_ERRORS as exc:
            if not str(exc).startswith(str(path)):
                tally.add("traceback", f"case {case}: message without the file: {exc}")
        except Exception as exc:
            tally.add("traceback", f"case {case}: {type(exc).__name__}: {exc}")
        if time.perf_counter() - t0 > HANG_S:
            tally.add("hang", f"case {case}")
        tally.cases += 1
    tally.check(1000)


class _NoRun:
    """Stands in for the simulation in the command-line fuzz: constructing it is fine (the
    checks before a run have passed), running it is refused as a one-line error."""

    def __init__(self, *args, **kwargs) -> None:
        pass

    def run(self) -> None:
        raise SimError("fuzz: the simulation itself is not run")

    def close(self) -> None:
        pass


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def test_command_lines_end_in_exit_0_or_one_line_errors(tmp_path, monkeypatch):
    # the case's working directory sits 4 levels down so that "../../../../x" stays visible
    work = tmp_path / "a" / "b" / "c" / "d" / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    monkeypatch.setattr(sim.run, "Runner", _NoRun)
    files = {
        "quick.toml": (ROOT / "scenarios" / "quick.toml").read_text(),
        "escape.toml": (ROOT / "scenarios" / "quick.toml").read_text()
        .replace('name = "quick"', 'name = "../../../../x"'),
        "empty.toml": "",
        "garbage.h5": "\x89HDF\r\n\x1a\n" + "x" * 200,
        "garbage.npz": "PK\x03\x04" + "y" * 100,
        "notes.txt": "hello",
    }
    for name, text in files.items():
        (work / name).write_text(text)
    os.mkfifo(work / "fifo.toml")
    outside = _tree(tmp_path) - {str(Path("a/b/c/d/work") / p) for p in _tree(work)}
    words = {
        "cmd": ["run", "schema", "plan-orbit", "profile", "show", "help", "", "-h"],
        "opt": ["--out", "--seed", "--duration", "--no-frames", "--no-progress", "--check",
                "--json", "--airspeed", "--wind-speed", "--wind-from", "--depression", "--side",
                "--hfov", "--width", "--image-height", "--radius", "--height", "--bank",
                "--max-bank", "--stall-speed", "--stall-margin", "--max-load", "--min-alt",
                "--max-alt", "--pitch", "--object-size", "--bogus"],
        "val": ["1e308", "-1e308", "nan", "inf", "-inf", "0", "-1", "1", "35", "2", "45",
                "9223372036854775807", "1e-9", "", "x" * 5000, "right", "left", "up",
                "../../../../x", "out", "runs/r", *files, "fifo.toml", "missing.toml",
                "/dev/zero", "/etc/passwd", "profile", "run"],
        "plausible": ["35", "2", "45", "1", "0.5", "130", "300", "20", "1.3", "10", "right"],
    }
    rng = np.random.default_rng(1215)
    tally = Tally()
    reached: dict = {}
    for _case in range(1000):
        argv = [str(rng.choice(words["cmd"][:5]))]
        if argv[0] == "profile":
            argv.append("show")
        if argv[0] in ("run", "profile") or rng.random() < 0.2:  # the positional argument
            pool = words["val"] if rng.random() < 0.5 else ["quick.toml", "escape.toml"]
            argv.append(str(rng.choice(pool)))
        for _ in range(int(rng.integers(0, 4))):  # options, mostly with a value
            argv.append(str(rng.choice(words["opt"])))
            if rng.random() < 0.85:
                pool = words["val"] if rng.random() < 0.5 else words["plausible"]
                if argv[-1] == "--out":  # never a system file as a target: the suite may run
                    pool = [w for w in pool if not w.startswith("/")]  # as root
                argv.append(str(rng.choice(pool)))
        if argv[0] == "run" and "--out" not in argv and rng.random() < 0.8:
            argv += ["--out", "runs/case"]  # mostly explicit; sometimes the default runs/NAME
        out, err = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        try:
            with redirect_stdout(out), redirect_stderr(err):
                code = main(argv)
        except BaseException as exc:
            tally.add("traceback", f"{argv[:8]}: {type(exc).__name__}: {exc}")
        else:
            lines = err.getvalue().splitlines()
            reached[code] = reached.get(code, 0) + 1
            if any("the simulation itself is not run" in ln for ln in lines):
                reached["run"] = reached.get("run", 0) + 1
            if any("plan-orbit: error:" in ln and "unrecognized" not in ln
                   and "argument" not in ln for ln in lines):
                reached["plan-orbit refused"] = reached.get("plan-orbit refused", 0) + 1
            known = argv[0] in ("run", "schema", "plan-orbit", "profile")
            prog = f"angprof {argv[0]}" if known else "angprof"
            if code not in (0, 2):
                tally.add("traceback", f"{argv[:8]}: exit status {code}: {lines[:2]}")
            elif code == 2 and not all(re.match(rf"^{prog}( [a-z-]+)*: error: ", ln)
                                       for ln in lines):
                tally.add("traceback", f"{argv[:8]}: not one-line errors: {lines[:3]}")
            elif code == 2 and not lines:
                tally.add("traceback", f"{argv[:8]}: exit 2 without a message")
        if time.perf_counter() - t0 > HANG_S:
            tally.add("hang", f"{argv[:8]}: {time.perf_counter() - t0:.1f} s")
        now = _tree(tmp_path) - {str(Path("a/b/c/d/work") / p) for p in _tree(work)}
        if now != outside:
            tally.add("escape", f"{argv[:8]}: wrote {sorted(now - outside)[:3]}")
            outside = now
        tally.cases += 1
    tally.check(1000)
    # the cases get past the argument parser: some succeed, some reach the (stubbed) run, some
    # are refused by a command's own checks
    assert min(reached.get(0, 0), reached.get("run", 0),
               reached.get("plan-orbit refused", 0)) >= 5, reached


@pytest.mark.parametrize("argv", [["run", "escape.toml"], ["schema", "--check", "escape.toml"]])
def test_a_scenario_name_cannot_lead_outside(tmp_path, monkeypatch, argv, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "escape.toml").write_text((ROOT / "scenarios" / "quick.toml").read_text()
                                          .replace('name = "quick"', 'name = "../../x"'))
    assert main(argv) == 2
    assert "name = '../../x': expected a name that can name a folder" in capsys.readouterr().err
    assert not (tmp_path.parent.parent / "x-seed1").exists()
