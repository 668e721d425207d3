"""What angprof refuses: hostile scenario files and arguments, a full disk, signals, leftovers.

Every refusal is one line per problem starting ``angprof CMD: error:`` and exit status 2; a
signal ends a run with one line and 128 + its number, the summary saying why.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from fusion.ddf import Authenticator
from fusion.io import write_atomic
from sim.cli import main
from sim.errors import RunWriteError
from sim.plan import plan_run
from sim.recording import RunDirectory
from sim.reference import CentralFusion
from sim.run import run_directory, run_scenario
from sim.runner import Runner
from sim.scenario import ScenarioValidationError, load_scenario

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "scenarios" / "quick.toml"
QUICK_TEXT = QUICK.read_text()


def _cli(argv, capsys) -> tuple[int, list[str], str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, err.splitlines(), out


def _scenario(tmp_path: Path, extra: str, name: str = "s.toml", base: str = QUICK_TEXT) -> Path:
    p = tmp_path / name
    p.write_text(base + "\n" + extra)
    return p


def _one_line_errors(lines: list[str], cmd: str = "run") -> None:
    assert lines, "no error printed"
    assert all(ln.startswith(f"angprof {cmd}: error: ") for ln in lines), lines
    assert not any("Traceback" in ln for ln in lines)


# ------------------------------------------------------------------ scenario files


def test_a_fifo_as_scenario_file_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    result = {}
    t = threading.Thread(target=lambda: result.update(code=main(["schema", "--check",
                                                                  str(fifo)])), daemon=True)
    t.start()
    t.join(20.0)
    assert not t.is_alive(), "reading a FIFO blocked"
    assert result["code"] == 2
    _, err = capsys.readouterr()
    assert "not a regular file" in err


@pytest.mark.parametrize("what", ["directory", "big", "deep_arrays", "deep_tables", "dev_zero"])
def test_unreadable_scenario_files_are_one_line_errors(tmp_path, capsys, what):
    if what == "directory":
        path, expect = tmp_path, "a directory"
    elif what == "big":
        path = _scenario(tmp_path, "# " + "x" * (1 << 20))
        expect = "expected at most 1048576"
    elif what == "deep_arrays":
        path = _scenario(tmp_path, "deep = " + "[" * 1000 + "]" * 1000)
        expect = "nested deeper"
    elif what == "deep_tables":
        path = _scenario(tmp_path, "[" + ".".join(["a"] * 1000) + "]")
        expect = "nested deeper"
    else:
        path, expect = Path("/dev/zero"), "not a regular file"
    code, lines, _ = _cli(["run", path, "--no-progress"], capsys)
    assert code == 2
    _one_line_errors(lines)
    assert len(lines) == 1 and expect in lines[0] and str(path) in lines[0]


@pytest.mark.parametrize(("extra", "key"), [
    ('name = "../../../../x"', "name"),
    (f'name = "{"n" * 100_000}"', "name"),
    ("duration = 1e308", "duration"),
    ("seed = 9223372036854775807", "seed"),
    ("[network]\nperiod_s = 1e-9", "network.period_s"),
    ("[environment.wind]\nspeed = 1e308", "environment.wind.speed"),
])
def test_hostile_values_are_refused_naming_the_key(tmp_path, capsys, extra, key):
    base = QUICK_TEXT.replace('name = "quick"\n', "").replace("duration = 10.0\n", "")
    base = base.replace("seed = 1\n", "")
    if not extra.startswith("["):
        base, extra = extra + "\n", base  # top-level keys before the first table
    path = _scenario(tmp_path, extra, base=base)
    code, lines, _ = _cli(["run", path, "--no-progress"], capsys)
    assert code == 2
    _one_line_errors(lines)
    assert any(f": {key} = " in ln for ln in lines), lines
    assert all(len(ln) < 600 for ln in lines)


@pytest.mark.parametrize(("camera", "key", "expect"), [
    ('calibration = "/etc/passwd"', "calibration", "not a readable YAML"),
    ('calibration = "/dev/zero"', "calibration", "not a regular file"),
    ("width = 100000, height = 100000", "width", "<= 4096"),
    ("focal_length_mm = 1e-9", "focal_length_mm", ">= 1.0"),
    ("trigger = { rate_hz = 1e6 }", "trigger.rate_hz", "<= 100"),
    ("trigger = { jitter_s = 10.0 }", "trigger.jitter_s", "<= 0.01"),
    ("trigger = { rate_hz = 100.0, jitter_s = 0.005 }", "trigger.jitter_s", "a sixth"),
])
def test_camera_values_are_refused_in_the_check_at_the_scenario_key(tmp_path, capsys, camera,
                                                                     key, expect):
    text = QUICK_TEXT.replace('mission = { target = "cylinder_1", radius = 130.0',
                              f"camera = {{ {camera} }}\n"
                              'mission = { target = "cylinder_1", radius = 130.0')
    path = _scenario(tmp_path, "", base=text)
    code, lines, _ = _cli(["schema", "--check", path], capsys)
    assert code == 2
    _one_line_errors(lines, "schema")
    hit = [ln for ln in lines if f"vehicles[0].camera.{key} = " in ln]
    assert hit and expect in hit[0], lines
    assert not any("Config" in ln for ln in lines)


def test_uav_below_ground_and_unknown_aircraft_are_refused(tmp_path, capsys):
    text = QUICK_TEXT.replace("position = [0.0, -130.0, 131.0]", "position = [0.0, -130.0, -50.0]")
    code, lines, _ = _cli(["schema", "--check", _scenario(tmp_path, "", base=text)], capsys)
    assert code == 2
    _one_line_errors(lines, "schema")
    assert any("vehicles[0].start.position = " in ln and "above the ground" in ln
               for ln in lines), lines
    text = QUICK_TEXT.replace('id = "uav1"\n', 'id = "uav1"\naircraft = "c172q"\n')
    code, lines, _ = _cli(["schema", "--check", _scenario(tmp_path, "", base=text)], capsys)
    assert code == 2
    _one_line_errors(lines, "schema")
    assert len(lines) == 1  # no second problem: the mission is not resolved without limits
    assert any("vehicles[0].aircraft = 'c172q'" in ln and "did you mean 'c172" in ln
               for ln in lines), lines


def test_schema_check_prints_one_line_per_problem_whole_file_problems_first(tmp_path, capsys):
    good = _scenario(tmp_path, "", name="good.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text(QUICK_TEXT.replace("duration = 10.0", "duration = -1.0")
                   .replace("seed = 1", "seed = -3"))
    code, lines, out = _cli(["schema", "--check", good, bad], capsys)
    assert code == 2
    assert out.startswith(f"ok: {good}")
    _one_line_errors(lines, "schema")
    assert len(lines) == 2 and all(str(bad) in ln for ln in lines)


def test_a_file_stem_that_is_no_slug_becomes_one():
    scenario = load_scenario(QUICK)
    assert scenario.name == "quick"
    from sim.scenario.base import slugify

    assert slugify("../../my run (2)") == "my-run-2-"
    assert slugify("...") == "scenario"


# ------------------------------------------------------------------ run directories


@pytest.mark.parametrize("kind", ["fifo", "symlink", "directory"])
def test_an_output_that_is_not_a_regular_file_is_never_replaced(tmp_path, capsys, kind):
    target = tmp_path / "out.json"
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "symlink":
        (tmp_path / "elsewhere").write_text("keep")
        target.symlink_to(tmp_path / "elsewhere")
    else:
        target.mkdir()
    code, lines, _ = _cli(["schema", "--out", target], capsys)
    assert code == 2
    _one_line_errors(lines, "schema")
    assert "exists and is not a regular file" in lines[0]
    assert {"fifo": stat.S_ISFIFO, "symlink": stat.S_ISLNK,
            "directory": stat.S_ISDIR}[kind](target.lstat().st_mode)
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_overrides_are_refused_naming_the_option(capsys):
    code, lines, _ = _cli(["run", QUICK, "--duration", "1e5", "--seed", str(2**70),
                           "--no-progress"], capsys)
    assert code == 2
    _one_line_errors(lines)
    assert [ln.split(": ")[3] for ln in lines] == ["--duration = 100000.0", f"--seed = {2**70}"]


def test_out_naming_an_existing_file_is_one_line(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    code, lines, _ = _cli(["run", QUICK, "--out", f, "--no-progress"], capsys)
    assert code == 2
    _one_line_errors(lines)
    assert str(f) in lines[0] and "not a directory" in lines[0]


def test_the_default_run_directory_stays_in_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plan = plan_run(load_scenario(QUICK))
    assert run_directory(plan) == Path("runs") / "quick-seed1"
    assert (tmp_path / "runs" / "quick-seed1").is_dir()

    class Escaping:
        name, seed = "../../../x", 1

    with pytest.raises(RunWriteError, match="outside runs/"):
        run_directory(Escaping())  # type: ignore[arg-type]
    assert not (tmp_path.parent / "x-seed1").exists()


def test_stale_temporaries_are_removed_by_the_next_run_and_nothing_else(tmp_path):
    out = tmp_path / "run"
    (out / "profiles").mkdir(parents=True)
    stale = [out / "summary.json.0123456789ab.tmp", out / "profiles" / "a.h5.abcdef012345.tmp"]
    kept = [out / "notes.tmp", out / "profiles" / "a.h5", out / "x.0123.tmp"]
    for p in stale + kept:
        p.write_bytes(b"x")
    RunDirectory(out, CentralFusion()).on_start(plan_run(load_scenario(QUICK)))
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in kept)
    assert json.loads((out / "summary.json").read_text())["status"] == "running"


def test_profile_show_refuses_a_temporary(tmp_path, capsys):
    tmp = tmp_path / "cyl_fused.h5.0123456789ab.tmp"
    tmp.write_bytes(b"\x89HDF\r\n\x1a\n")
    code, lines, _ = _cli(["profile", "show", tmp], capsys)
    assert code == 2
    _one_line_errors(lines, "profile")
    assert "unknown profile file suffix '.tmp'" in lines[0]


def test_an_abort_lists_what_it_could_not_write(tmp_path, monkeypatch):
    import sim.recording
    from fusion.errors import ProfileFileError

    out = tmp_path / "run"
    rec = RunDirectory(out, CentralFusion())
    rec.on_start(plan_run(load_scenario(QUICK)))

    def no_csv(path, data, what="file"):
        if str(path).endswith(".csv"):
            raise ProfileFileError(f"{path}: cannot write {what}: No space left on device")
        return write_atomic(path, data, what)

    monkeypatch.setattr(sim.recording, "write_atomic", no_csv)
    rec.on_abort("error at t = 1.00 s: disk full", 1.0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "incomplete" and summary["reason"].endswith("disk full")
    assert [u.split(":")[0] for u in summary["unwritten"]] == ["frames.csv", "observations.csv"]
    assert rec.summary_error is None


def test_a_run_that_cannot_mark_its_summary_says_so_with_status_3(tmp_path, capsys,
                                                                   monkeypatch):
    """When even summary.json cannot be written the message and the exit status say so."""
    import sim.recording

    calls = {"n": 0}

    def full_disk(path, data, what="file"):
        calls["n"] += 1
        if calls["n"] > 2:  # summary.json and scenario.resolved.json go through at the start
            from fusion.errors import ProfileFileError

            raise ProfileFileError(f"{path}: cannot write {what}: No space left on device")
        return write_atomic(path, data, what)

    monkeypatch.setattr(sim.recording, "write_atomic", full_disk)
    monkeypatch.setattr(sim.recording, "save_profile",
                        lambda path, *a: full_disk(path, b"", "profile file"))
    out = tmp_path / "run"
    code, lines, _ = _cli(["run", QUICK, "--out", out, "--duration", "0.5", "--no-frames",
                           "--no-progress"], capsys)
    assert code == 3
    _one_line_errors(lines)
    assert len(lines) == 1
    assert "No space left on device" in lines[0] and "summary.json" in lines[0]
    assert "may still say \"running\"" in lines[0]


# ------------------------------------------------------------------ network.key_file


def _keyed(tmp_path: Path, key_file: str = "ddf.key") -> Path:
    (tmp_path / "ddf.key").write_text("ab" * 32 + "\n")
    return _scenario(tmp_path, f'\n[network]\nkey_file = "{key_file}"\n')


def test_key_file_is_resolved_against_the_scenario_file(tmp_path, monkeypatch):
    path = _keyed(tmp_path)
    monkeypatch.chdir(ROOT)  # elsewhere than the scenario's folder
    assert plan_run(load_scenario(path)).network_key == bytes.fromhex("ab" * 32)
    assert plan_run(load_scenario(QUICK)).network_key is None
    bad = _keyed(tmp_path, "missing.key")
    with pytest.raises(ScenarioValidationError, match=r"network\.key_file = 'missing.key'"):
        plan_run(load_scenario(bad))


@pytest.mark.parametrize("keyed", [False, True])
def test_a_keyed_network_refuses_datagrams_without_the_key(tmp_path, keyed):
    plan = plan_run(load_scenario(_keyed(tmp_path) if keyed else QUICK))
    runner = Runner(plan, [])
    try:
        link = plan.links[0]
        forged = Authenticator(b"\x01" * 32).seal(b"\x00" * 64)  # another key's valid tag
        runner.network.inject(0.0, link.a, link.b, forged)
        runner.network.run(0.5)
        st = runner.network.stats
        # with the key the tag check refuses it before decoding; without, the decoder does
        assert (st.auth_refused, st.refused) == ((1, 0) if keyed else (0, 1))
    finally:
        runner.close()


@pytest.mark.slow
def test_a_keyed_run_authenticates_every_message(tmp_path):
    plain, _ = run_scenario(QUICK, out=tmp_path / "plain", duration=2.0, save_frames=False)
    keyed, _ = run_scenario(_keyed(tmp_path), out=tmp_path / "keyed", duration=2.0,
                            save_frames=False)
    p, k = plain["network"], keyed["network"]
    assert (p["authenticated"], k["authenticated"]) == (False, True)
    assert k["sent"] == p["sent"] > 0 and k["auth_refused"] == 0
    assert k["bytes_sent"] == p["bytes_sent"] + 32 * k["sent"]  # one HMAC-SHA256 tag each
    assert keyed["objects"] == plain["objects"]


# ------------------------------------------------------------------ full disk, signals, modes


def _angprof(args, cwd: Path, limit_blocks: int | None = None, umask: int = 0o022):
    """Start ``angprof`` in a subprocess (a real process: file size limits, signals)."""
    import resource

    def prepare():
        os.umask(umask)
        if limit_blocks is not None:  # RLIMIT_FSIZE in bytes; ulimit -f counts 512-byte blocks
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_blocks * 512, limit_blocks * 512))

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "sim.cli", *map(str, args)], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=prepare)


def _leftovers(out: Path) -> list[Path]:
    return [p for p in out.rglob("*") if p.name.endswith(".tmp")]


@pytest.mark.slow
def test_a_full_disk_stops_the_run_with_one_line_naming_the_file(tmp_path):
    """``ulimit -f 150``: the profiles cannot be written (EFBIG): no crash, no temporary."""
    out = tmp_path / "df"
    proc = _angprof(["run", QUICK, "--out", out, "--no-frames", "--no-progress", "--duration",
                     "2"], tmp_path, limit_blocks=150)
    _, err = proc.communicate(timeout=300)
    lines = err.splitlines()
    assert proc.returncode == 2, err
    _one_line_errors(lines)
    assert len(lines) == 1 and "File too large" in lines[0] and ".h5" in lines[0], err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["status"] == "incomplete"
    assert "File too large" in summary["reason"]
    assert _leftovers(out) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_the_run_with_one_line_and_an_incomplete_summary(tmp_path, sig):
    out = tmp_path / "sig"
    proc = _angprof(["run", QUICK, "--out", out, "--no-frames", "--no-progress", "--duration",
                     "600"], tmp_path, umask=0o027)
    summary = out / "summary.json"
    deadline = time.monotonic() + 240
    while not summary.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert summary.exists(), proc.stderr.read() if proc.poll() is not None else "no summary"
    time.sleep(1.0)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    name = signal.Signals(sig).name
    assert proc.returncode == 128 + sig
    assert err.strip() == f"angprof run: interrupted by {name}", err
    s = json.loads(summary.read_text())
    assert s["complete"] is False and s["status"] == "incomplete" and name in s["reason"]
    assert _leftovers(out) == []
    for p in (summary, out / "frames.csv", out / "scenario.resolved.json"):
        assert stat.S_IMODE(p.stat().st_mode) == 0o640, p  # the umask (027), not 0600
