"""Analytic sensing: the area table, visibility, occlusion, batched fusion, and fidelity against
the rendered chain on the quick scenario."""

import math

import numpy as np
import pytest

from sensors.analytic import AnalyticObject, AnalyticSensor, AreaTable
from sensors.camera import CameraModel, look_at
from sensors.errors import SensorValueError
from sim.analytic import area_table
from sim.calibrate import area_model_for
from sim.evaluate import score_profile
from sim.plan import plan_run
from sim.runner import Runner
from sim.scenario import load_scenario
from sim.world import UtilityVehicle, build_field, direction_from_angles

from .test_runner import QUICK, SCENARIOS

PAPER = next(p for p in SCENARIOS if p.stem == "paper_field")
_IDS = build_field(load_scenario(PAPER))[1].objects
CYL, VEH = _IDS["cylinder_1"], _IDS["vehicle_1"]


def test_area_table_interpolates_the_vehicle_mesh_area():
    kind = UtilityVehicle()
    table = area_table(kind)
    rng = np.random.default_rng(4)
    az = rng.uniform(0, 2 * math.pi, 40)
    el = rng.uniform(math.radians(-15), math.radians(88), 40)
    d = direction_from_angles(az, el)
    exact = kind.true_area(d)
    rel = np.abs(table(d) - exact) / exact
    assert np.median(rel) < 0.005 and rel.max() < 0.03
    # at the grid nodes the table is the function itself
    node = direction_from_angles(np.radians([35.0]), np.radians([40.0]))
    assert table(node)[0] == pytest.approx(kind.true_area(node)[0], rel=1e-9)
    with pytest.raises(SensorValueError, match="step_deg"):
        AreaTable(kind.true_area, step_deg=0.0)


def _sensor(objs, occluders, seed=0, pass_bias=False):
    cam = CameraModel.xcd_x710cr()
    return AnalyticSensor(cam, objs, occluders, np.random.default_rng(seed),
                          area_model=area_model_for(cam), pass_bias=pass_bias)


def _field_objects():
    field, _ = build_field(load_scenario(PAPER))
    objs = {}
    for o in field.objects:
        if o.shape.kind in ("cylinder", "square"):
            v, _ = o.shape.solid_mesh()
            objs[o.object_id] = AnalyticObject(o.known_object(), o.shape.true_area,
                                               np.unique(v, axis=0), 6.0)
    occ = [(o.object_id, *_enu_mesh(o)) for o in field.objects if o.shape.layer == "solid"]
    return field, objs, occ


def _enu_mesh(o):
    v, f = o.shape.solid_mesh()
    T = o.object_to_enu
    return v @ T[:3, :3].T + T[:3, 3], f


def test_analytic_observation_is_the_true_area_with_the_model_noise():
    field, objs, _ = _field_objects()
    cyl = objs[CYL]
    c = cyl.known.centre_enu
    pose = look_at(c + np.array([-60.0, -20.0, 50.0]), c)
    areas = []
    for seed in range(300):
        fo = _sensor([cyl], [], seed).observe(pose, 1.0)
        (ob,) = fo.observations
        areas.append(ob.area_m2)
    d = ob.direction
    truth = float(field.by_id(CYL).shape.true_area(d[None])[0])
    z = (np.array(areas) - truth) / math.sqrt(ob.variance_m4)
    assert abs(z.mean()) < 4 / math.sqrt(300) and 0.85 < z.std() < 1.15
    assert ob.fusable and fo.expected_ids == (CYL,)
    assert ob.range_m == pytest.approx(np.linalg.norm(pose[:3, 3] - c))


def test_each_sensor_draws_one_pass_bias_per_object_of_the_calibrated_sd():
    """A square at 150 px, where the pass bias is most of one view's calibrated variance: across
    sensors a view spreads by that variance (it holds the bias's share ``(s(A) a)^2``, ``s(A)``
    the calibration's pass-bias sd of the kind at the view's pixel area); within one sensor every
    frame shares the bias, and the frames spread by the rest only."""
    field, objs, _ = _field_objects()
    sq = next(o for o in objs.values() if o.known.kind == "square")
    c = sq.known.centre_enu
    pose = look_at(c + np.array([-120.0, -40.0, 120.0]), c)
    model = area_model_for(CameraModel.xcd_x710cr())
    first, biases = [], []
    for seed in range(400):
        sensor = _sensor([sq], [], seed, pass_bias=True)
        ob = sensor.observe(pose, 1.0).observations[0]
        first.append(ob)
        biases.append(sensor.pass_bias(0, ob.pixel_area))
    s = model.pass_bias_sd("square", first[0].pixel_area)
    assert s != model.pass_bias_sd("square")  # the size law, not the one figure
    truth = float(field.by_id(sq.known.object_id).shape.true_area(first[0].direction[None])[0])
    var = first[0].variance_m4
    share = (s * truth) ** 2 / var
    assert 0.5 < share < 1.0  # the bias is most of the view's variance here
    z = (np.array([o.area_m2 for o in first]) - truth) / math.sqrt(var)
    assert abs(z.mean()) < 4 / math.sqrt(400) and 0.88 < z.std() < 1.12
    assert 0.85 * s < np.std(biases) < 1.15 * s
    off = _sensor([sq], [], 0)
    assert off.pass_bias_u is None and off.pass_bias(0, 500.0) == 0.0  # off unless asked for
    zo = [(off.observe(pose, 1.0 + k).observations[0].area_m2 - truth) / math.sqrt(var)
          for k in range(200)]
    assert 0.85 < np.std(zo) < 1.15  # without a pass bias every view draws the whole variance
    sensor = _sensor([sq], [], 7, pass_bias=True)
    rel = np.array([(sensor.observe(pose, 1.0 + k).observations[0].area_m2 - truth) / truth
                    for k in range(200)])
    white = math.sqrt(var * (1.0 - share)) / truth
    assert abs(rel.mean() - sensor.pass_bias(0, first[0].pixel_area)) < 4 * white / math.sqrt(200)
    assert 0.85 * white < rel.std() < 1.15 * white
    # the bias scales with the size law: u times s(A) at each size
    u = sensor.pass_bias_u[0]
    for a in (80.0, 400.0, 5000.0):
        assert sensor.pass_bias(0, a) == pytest.approx(u * model.pass_bias_sd("square", a))


def test_each_sensor_draws_the_direction_bias_one_direction_keeps():
    """With a direction mesh the share ``f`` of a view's variance that the calibration found one
    direction repeats is drawn once per (object, node): across sensors a view still spreads by
    its whole variance; within one sensor the frames from one direction share that part and
    spread by the rest, and a view from another cell does not share it."""
    from fusion import icosphere

    field, objs, _ = _field_objects()
    cyl = objs[CYL]
    c = cyl.known.centre_enu
    pose = look_at(c + np.array([-60.0, -20.0, 50.0]), c)
    model = area_model_for(CameraModel.xcd_x710cr())
    f = model.direction_frac("cylinder")
    assert 0.1 < f < 0.9  # the shipped file measured it
    mesh = icosphere(3)
    cam = CameraModel.xcd_x710cr()

    def sensor(seed):
        return AnalyticSensor(cam, [cyl], [], np.random.default_rng(seed), area_model=model,
                              direction_mesh=mesh)

    truth = None
    z, dirs = [], []
    for seed in range(400):
        sn = sensor(seed)
        ob = sn.observe(pose, 1.0).observations[0]
        truth = float(field.by_id(CYL).shape.true_area(ob.direction[None])[0])
        z.append((ob.area_m2 - truth) / math.sqrt(ob.variance_m4))
        dirs.append(sn.direction_error(0, ob.direction, ob.variance_m4))
    var = ob.variance_m4
    assert abs(np.mean(z)) < 4 / math.sqrt(400) and 0.88 < np.std(z) < 1.12
    assert 0.85 * math.sqrt(f * var) < np.std(dirs) < 1.15 * math.sqrt(f * var)
    sn = sensor(3)
    e = np.array([sn.observe(pose, 1.0 + k).observations[0].area_m2 - truth for k in range(300)])
    shared = sn.direction_error(0, ob.direction, var)
    assert abs(e.mean() - shared) < 4 * math.sqrt((1 - f) * var / 300)
    assert 0.85 < e.std() / math.sqrt((1 - f) * var) < 1.15
    # another direction, far from the first's cell: its own nodes, another draw
    other = look_at(c + np.array([60.0, 20.0, 50.0]), c)
    ob2 = sn.observe(other, 1.0).observations[0]
    cells = mesh.cells[mesh.locate(np.array([ob.direction, ob2.direction]))[0]]
    assert not set(cells[0]) & set(cells[1])
    xs = [sensor(s) for s in range(300)]
    a = [x.direction_error(0, ob.direction, var) for x in xs]
    b = [x.direction_error(0, ob2.direction, var) for x in xs]
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.2
    assert _sensor([cyl], []).direction_xi is None  # off unless asked for


def test_visibility_border_size_and_occlusion():
    field, objs, occ = _field_objects()
    cyl = objs[CYL]
    c = cyl.known.centre_enu
    cam = CameraModel.xcd_x710cr()
    # behind the camera: not expected, not observed
    pose = look_at(c + np.array([-60.0, 0, 30.0]), c + np.array([-120.0, 0, 30.0]))
    assert _sensor([cyl], []).observe(pose, 0.0).observations == ()
    # centre near the image edge: cut by the border (observed, not fusable)
    pose = look_at(c + np.array([-40.0, 0, 20.0]), c)
    R = pose[:3, :3]
    dist = float(np.linalg.norm(pose[:3, 3] - c))
    edge = c + R @ np.array([1.0, 0, 0]) * dist * (cam.width / 2 - 20) / cam.fx  # u ~ 20 px
    (ob,) = _sensor([cyl], []).observe(look_at(pose[:3, 3], edge), 0.0).observations
    assert ob.cut_by_border and not ob.fusable
    # far away: too few pixels, missed
    far = _sensor([cyl], []).observe(look_at(c + np.array([-4000.0, 0, 500.0]), c), 0.0)
    assert far.observations == () and far.missed_ids == (CYL,)
    # a low view past the vehicle (30, 10) onto the cylinder (0, 0): the vehicle hides it
    veh = field.by_id(VEH).centre_enu
    eye = c + 4.0 * (veh - c)
    eye[2] = 1.2
    seen = _sensor([cyl], occ).observe(look_at(eye, c), 0.0).observations
    clear = _sensor([cyl], []).observe(look_at(eye, c), 0.0).observations
    assert seen[0].occluded and not clear[0].occluded
    # from above nothing hides it, though its own mesh is in the ray scene
    (top,) = _sensor([cyl], occ).observe(look_at(c + np.array([-50.0, 0, 90.0]), c),
                                         0.0).observations
    assert not top.occluded


def _run(sensing, duration, **kw):
    sc = load_scenario(QUICK)
    r = Runner(plan_run(sc), sensing=sensing, **kw)
    try:
        return r, r.run(duration=duration)
    finally:
        r.close()


def test_batched_fusion_equals_frame_by_frame_fusion_within_rounding():
    _, a = _run("analytic", 6.0, batch_fusion=False)
    _, b = _run("analytic", 6.0, batch_fusion=True)
    assert a.observations == b.observations and sum(a.observations.values()) > 20
    for name in a.fused:
        pa, pb = a.fused[name], b.fused[name]
        scale = np.abs(pa.data).max()
        np.testing.assert_allclose(pb.data, pa.data, atol=1e-12 * scale)
        np.testing.assert_allclose(pb.y, pa.y, atol=1e-12 * np.abs(pa.y).max())


@pytest.mark.slow
def test_analytic_profiles_match_the_rendered_ones_on_the_quick_scenario():
    scores = {}
    for sensing in ("windows", "analytic"):
        runner, res = _run(sensing, None)
        for name, prof in res.fused.items():
            kind = runner.plan.field.by_id(runner.plan.ids.objects[name]).shape
            scores[(sensing, name)] = score_profile(prof, prof.estimate(), kind.true_area)
    names = {n for _, n in scores}
    assert names
    for name in names:
        r, a = scores[("windows", name)], scores[("analytic", name)]
        print(f"{name}: RMSE rendered {100 * r.rmse_rel:.2f} % analytic {100 * a.rmse_rel:.2f} %,"
              f" NEES {r.nees:.2f} / {a.nees:.2f}, nodes {r.nodes_scored} / {a.nodes_scored}")
        assert r.nodes_scored > 0 and a.nodes_scored > 0
        assert abs(100 * (a.rmse_rel - r.rmse_rel)) <= 2.0
        assert 1 / 1.5 <= a.nees / r.nees <= 1.5


def test_cli_selects_the_sensing_mode(tmp_path, capsys):
    import csv

    from sim.cli import main

    rows = {}
    for mode in ("analytic", "windows"):
        out = tmp_path / mode
        assert main(["run", str(QUICK), "--duration", "3", "--out", str(out), "--no-frames",
                     "--no-progress", "--sensing", mode]) == 0
        with open(out / "observations.csv") as fh:
            rows[mode] = list(csv.DictReader(fh))
    assert rows["analytic"] and rows["windows"]
    # same frames and objects, different area values: the mode is not ignored
    key = [(r["vehicle"], r["frame_seq"], r["object"]) for r in rows["analytic"]]
    areas = {(r["vehicle"], r["frame_seq"], r["object"]): r["area_m2"] for r in rows["windows"]}
    shared = [k for k in key if k in areas]
    assert len(shared) >= 0.8 * len(key)
    a = {(r["vehicle"], r["frame_seq"], r["object"]): r["area_m2"] for r in rows["analytic"]}
    assert all(a[k] != areas[k] for k in shared)
    capsys.readouterr()
    # a bad choice: one error line naming the option and the value, status 2
    assert main(["run", str(QUICK), "--sensing", "pixels", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--sensing" in err and "pixels" in err and err.startswith("angprof run: error:")


def test_a_sweep_chooses_the_sensing_mode(tmp_path):
    """A batch sweep sets ``sensing`` like any scenario key; each run's worker honours it."""
    import csv
    import io
    import json

    from sim.batch.resolve import scenario_toml
    from sim.batch.runone import RunTask, execute
    from sim.batch.sweep import expand

    sweep = tmp_path / "modes.toml"
    sweep.write_text(f'base = "{QUICK.as_posix()}"\nseed = 4\n[set]\nduration = 1.5\n'
                     '"fusion.level" = 1\n"outputs.plots" = false\n"outputs.telemetry" = false\n'
                     '[grid]\nsensing = ["windows", "analytic"]\n')
    plan = expand(sweep)
    assert [r.scenario.sensing for r in plan.runs] == ["windows", "analytic"]
    out = {}
    for r in plan.runs:
        res = execute(RunTask(key=r.key, name="quick", toml=scenario_toml(r.scenario)))
        assert res.status == "complete", res.error
        summary = json.loads(res.files["summary.json"])
        rows = list(csv.DictReader(io.StringIO(res.files["observations.csv"].decode())))
        out[r.scenario.sensing] = (summary["timing"]["stage_s"], rows)
    (win, win_rows), (ana, ana_rows) = out["windows"], out["analytic"]
    assert win["render"] > 0 and win["segment"] > 0  # pixels were rendered and segmented
    assert ana["render"] == ana["segment"] == 0 and ana["observe"] > 0  # none: analytic
    assert win_rows and ana_rows
    areas = {(r["vehicle"], r["frame_seq"], r["object"]): r["area_m2"] for r in win_rows}
    shared = [r for r in ana_rows if (r["vehicle"], r["frame_seq"], r["object"]) in areas]
    assert shared and all(r["area_m2"] != areas[(r["vehicle"], r["frame_seq"], r["object"])]
                          for r in shared)


def test_an_object_without_silhouette_points_is_refused():
    _, objs, _ = _field_objects()
    bad = AnalyticObject(objs[CYL].known, objs[CYL].true_area, np.empty((0, 3)), 6.0)
    with pytest.raises(SensorValueError, match=f"object {CYL} has no silhouette points"):
        _sensor([bad], [])


@pytest.mark.parametrize("bad", [(0.0, 0.0, 0.0), (0.2, float("inf"), 1.0), (1.0, 1.0)])
def test_a_bad_sun_direction_is_refused(bad):
    _, objs, _ = _field_objects()
    cam = CameraModel.xcd_x710cr()
    with pytest.raises(SensorValueError, match=r"AnalyticSensor: sun_enu=.*non-zero 3-vector"):
        AnalyticSensor(cam, [objs[CYL]], [], np.random.default_rng(0),
                       area_model=area_model_for(cam), sun_enu=bad)
