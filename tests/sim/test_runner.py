"""The end-to-end runner: every scenario runs, outputs are complete, deterministic and honest."""

import json
from pathlib import Path

import numpy as np
import pytest

from fusion.io import load_profile
from sim.cli import main
from sim.plan import plan_run
from sim.run import run_scenario
from sim.runner import Runner, camera_pose
from sim.scenario import load_scenario

SCENARIOS = sorted(Path(__file__).resolve().parents[2].joinpath("scenarios").glob("*.toml"))
QUICK = next(p for p in SCENARIOS if p.stem == "quick")


def _tree_bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_scenario_runs_briefly_with_finite_outputs(path, tmp_path):
    summary, out = run_scenario(path, out=tmp_path / "run", duration=1.5, save_frames=False)
    _, again = run_scenario(path, out=tmp_path / "again", duration=1.5, save_frames=False)
    for name in ("frames.csv", "observations.csv"):
        assert (out / name).read_bytes() == (again / name).read_bytes()
    assert summary["complete"] is True
    assert summary["sim_s"] == pytest.approx(1.5)
    assert summary["frames"] > 0
    for name in ("frames.csv", "observations.csv", "scenario.resolved.json"):
        assert (out / name).exists()
    for prof_file in (out / "profiles").glob("*.h5"):
        prof, est = load_profile(prof_file)
        assert np.isfinite(prof.data).all() and np.isfinite(prof.y).all()
        if est is not None:
            assert np.isfinite(est.mean).all() and (est.var > 0).all()


def test_same_seed_same_bytes_and_ddf_equals_central(tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b"
    sa, _ = run_scenario(QUICK, out=a, duration=4.0, frames_every=10)
    sb, _ = run_scenario(QUICK, out=b, duration=4.0, frames_every=10)
    ta, tb = _tree_bytes(a), _tree_bytes(b)
    assert set(ta) == set(tb)
    for name in ta:
        if name == "summary.json":
            continue
        assert ta[name] == tb[name], f"{name} differs between two runs of the same seed"
    for s in (sa, sb):
        s.pop("wall_s")
        s.pop("timing")
    assert sa == sb
    assert sa["ddf_max_rel_diff"] <= 1e-9
    assert any(k.endswith("_raw.png") for k in ta) and any(k.endswith("_rgb.png") for k in ta)
    # a different seed gives different noise, hence different observations
    run_scenario(QUICK, out=tmp_path / "c", duration=4.0, seed=7, save_frames=False)
    assert (tmp_path / "c" / "observations.csv").read_bytes() != ta["observations.csv"]


def test_observation_geometry_matches_the_camera_pose(tmp_path):
    """Viewing directions in observations.csv point from the object to the recorded camera."""
    run_scenario(QUICK, out=tmp_path / "r", duration=2.0, save_frames=False)
    import csv

    frames = {(r["vehicle"], r["seq"]): r for r in csv.DictReader(open(tmp_path / "r" /
                                                                        "frames.csv"))}
    obs = list(csv.DictReader(open(tmp_path / "r" / "observations.csv")))
    assert obs
    sc = load_scenario(QUICK)
    pos = sc.object_positions()
    for o in obs:
        f = frames[(o["vehicle"], o["frame_seq"])]
        cam = np.array([float(f["cam_x"]), float(f["cam_y"]), float(f["cam_z"])])
        d = np.array([float(o["dir_x"]), float(o["dir_y"]), float(o["dir_z"])])
        centre = np.array(pos[o["object"]])
        kind_h = {"cylinder": 1.25, "square": 0.0}[o["kind"]]
        v = cam - (centre + np.array([0.0, 0.0, kind_h]))
        v /= np.linalg.norm(v)
        assert np.allclose(d, v, atol=1e-4)  # object yaw is zero in the quick field
        rng_ = np.linalg.norm(cam - (centre + np.array([0.0, 0.0, kind_h])))
        assert float(o["range_m"]) == pytest.approx(rng_, rel=1e-4)


def test_camera_pose_extrapolation_is_rigid_and_consistent():
    sc = load_scenario(QUICK)
    r = Runner(plan_run(sc))
    try:
        v = r.vehicles[0]
        for _ in range(40):
            v.poses.vehicle.step()
        s = v.poses.vehicle.state
        p0 = camera_pose(s, v.mount, s.t)
        p1 = camera_pose(s, v.mount, s.t + 0.01)
        for p in (p0, p1):
            np.testing.assert_allclose(p[:3, :3] @ p[:3, :3].T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(p1[:3, 3] - p0[:3, 3], 0.01 * np.asarray(s.v_enu), atol=0.02)
        # one more physics step agrees with the extrapolation to a few centimetres
        v.poses.vehicle.step()
        p2 = camera_pose(v.poses.vehicle.state, v.mount, v.poses.vehicle.state.t)
        p_ex = camera_pose(s, v.mount, v.poses.vehicle.state.t)
        assert np.linalg.norm(p2[:3, 3] - p_ex[:3, 3]) < 0.05
    finally:
        r.close()


def test_interrupted_run_is_marked_incomplete(tmp_path, monkeypatch):
    import sim.chain

    calls = {"n": 0}
    orig = sim.chain.CameraChain.render

    def boom(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt
        return orig(self, *a, **k)

    monkeypatch.setattr(sim.chain.CameraChain, "render", boom)
    with pytest.raises(KeyboardInterrupt):
        run_scenario(QUICK, out=tmp_path / "r", duration=5.0, save_frames=False)
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["complete"] is False
    assert "KeyboardInterrupt" in summary["reason"]


def test_cli_run_bad_arguments_are_one_line_errors(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('duration = "long"\n[[vehicles]]\ntype = "uav"\nid = "u"\n')
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "duration" in err and "Traceback" not in err
    assert main(["run", str(QUICK), "--duration", "-3", "--out", str(tmp_path / "o")]) == 2
    assert "--duration" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err


def test_cli_run_prints_the_object_table(tmp_path, capsys):
    assert main(["run", str(QUICK), "--duration", "2", "--out", str(tmp_path / "o"),
                 "--no-frames", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "cylinder_1" in out and "NEES" in out and "rt_factor" in out


def test_trigger_over_the_rate_limit_drops_frames_and_says_so(tmp_path):
    import csv

    from sim.recording import RunDirectory
    from sim.reference import CentralFusion
    from sim.scenario import validate_scenario

    data = load_scenario(QUICK).to_dict()
    data["vehicles"][0]["camera"]["trigger"]["rate_hz"] = 45.0  # camera: 30 fps at full size
    sc = validate_scenario(data)
    central = CentralFusion()
    rec = RunDirectory(tmp_path / "r", central, plots=False)
    r = Runner(plan_run(sc), [central, rec])
    try:
        res = r.run(duration=2.0)
    finally:
        r.close()
    assert res.dropped > 0
    rows = list(csv.DictReader(open(tmp_path / "r" / "frames.csv")))
    drops = [row for row in rows if row["dropped"] == "1"]
    assert len(drops) == res.dropped
    assert all(row["vehicle"] == "uav1" for row in drops)
    delivered = [row for row in rows if row["vehicle"] == "uav1" and row["dropped"] == "0"]
    # a 45 Hz trigger on a 30 fps camera delivers at most 30 frames per second
    assert len(delivered) <= 2.0 * 30 + 1
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["dropped_frames"] == res.dropped


def test_pipelined_and_serial_runs_are_identical():
    sc = load_scenario(QUICK)
    out = []
    for pipeline in (False, True):
        r = Runner(plan_run(sc), pipeline=pipeline)
        try:
            res = r.run(duration=3.0)
        finally:
            r.close()
        out.append(res)
    a, b = out
    assert a.frames == b.frames and a.observations == b.observations
    for name in a.fused:
        np.testing.assert_array_equal(a.fused[name].data, b.fused[name].data)
        np.testing.assert_array_equal(a.fused[name].y, b.fused[name].y)
