"""The field's object kinds: geometry, closed-form areas against the meshes, conventions."""

import math
from pathlib import Path

import numpy as np
import pytest

from sim.scenario import load_scenario
from sim.world import (
    ASSETS_DIR,
    Dam,
    FenceLine,
    Field,
    Ground,
    PatternedCylinder,
    PlacedObject,
    Road,
    Shed,
    Tree,
    UtilityVehicle,
    WaterTank,
    WhiteSquare,
    WorldError,
    angles_from_direction,
    build_field,
    convex_mesh_projected_area,
    direction_from_angles,
    load_obj_groups,
    mesh_projected_area,
)

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper_field.toml"

rng = np.random.default_rng(0)
DIRS = direction_from_angles(rng.uniform(0, 2 * np.pi, 12), rng.uniform(0.05, 1.5, 12))


def test_angles_roundtrip():
    az, el = rng.uniform(0, 2 * np.pi, 50), rng.uniform(-1.5, 1.5, 50)
    d = direction_from_angles(az, el)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    a2, e2 = angles_from_direction(d)
    np.testing.assert_allclose(a2, az, atol=1e-12)
    np.testing.assert_allclose(e2, el, atol=1e-12)


def test_cylinder_closed_form_matches_its_mesh():
    cyl = PatternedCylinder(sections=256)
    v, f = cyl.solid_mesh()
    mesh = mesh_projected_area(v, f, DIRS, resolution=1500)
    closed = cyl.true_area(DIRS)
    # the 256-gon's mean width is 1 - pi^2 / (6 * 256^2) of the circle's: negligible here
    np.testing.assert_allclose(mesh, closed, rtol=4e-3)
    e = np.arcsin(DIRS[:, 2])
    np.testing.assert_allclose(closed, 2 * 0.75 * 2.5 * np.cos(e) + np.pi * 0.75**2 * np.sin(e))


def test_square_closed_form_matches_its_mesh():
    sq = WhiteSquare()
    v, f = sq.solid_mesh()
    np.testing.assert_allclose(mesh_projected_area(v, f, DIRS), sq.true_area(DIRS), rtol=4e-3)
    np.testing.assert_allclose(sq.true_area(DIRS), DIRS[:, 2])
    assert sq.true_area(np.array([[1.0, 0, -0.2]]))[0] == 0.0
    assert WhiteSquare(2.0).true_area(np.array([[0, 0, 1.0]]))[0] == pytest.approx(4.0)


def test_convex_formula_matches_rasteriser_on_convex_meshes():
    import trimesh

    v, f = Shed()._hull()
    np.testing.assert_allclose(convex_mesh_projected_area(v, f, DIRS),
                               mesh_projected_area(v, f, DIRS), rtol=3e-3)
    hull = trimesh.convex.convex_hull(UtilityVehicle().solid_mesh()[0])
    np.testing.assert_allclose(convex_mesh_projected_area(hull.vertices, hull.faces, DIRS),
                               mesh_projected_area(hull.vertices, hull.faces, DIRS), rtol=3e-3)
    # a box seen along an axis shows one face
    box = trimesh.creation.box((2.0, 3.0, 4.0))
    assert convex_mesh_projected_area(box.vertices, box.faces, [[0, 0, 1.0]])[0] == \
        pytest.approx(6.0)


def test_vehicle_mesh_size_and_area_bounds():
    ute = UtilityVehicle()
    v, _f = ute.solid_mesh()
    ext = v.max(axis=0) - v.min(axis=0)
    assert ext[0] == pytest.approx(5.0, abs=0.15) and ext[1] == pytest.approx(1.9, abs=0.05)
    assert ext[2] == pytest.approx(1.8, abs=0.05) and v[:, 2].min() == pytest.approx(0.0)
    groups = load_obj_groups(ASSETS_DIR / "meshes" / "utility_vehicle.obj")
    assert list(groups) == ["paint", "glass", "tyre", "trim"]  # file order
    for v_g, f_g in groups.values():  # each group keeps only the vertices it uses
        assert f_g.min() == 0 and f_g.max() == len(v_g) - 1 and len(np.unique(f_g)) == len(v_g)
    a = ute.true_area(DIRS)
    import trimesh

    hull = trimesh.convex.convex_hull(v)
    # a non-convex mesh covers less than its hull, more than its largest part
    assert np.all(a <= convex_mesh_projected_area(hull.vertices, hull.faces, DIRS) * 1.003)
    body = UtilityVehicle().parts()
    assert np.all(a > 0.5 * convex_mesh_projected_area(hull.vertices, hull.faces, DIRS))
    assert len(body) == 4
    top = ute.true_area(np.array([[0, 0, 1.0]]))[0]
    assert 8.0 < top < 5.12 * 1.9  # top view: nearly the footprint


def test_view_direction_is_in_object_frame_with_yaw():
    o = PlacedObject(3, PatternedCylinder(), (10.0, 5.0, 0.0), yaw=math.radians(90))
    cam = o.centre_enu + np.array([0.0, 20.0, 20.0])  # north of it, 45 deg up
    d = o.view_direction(cam)[0]
    az, el = angles_from_direction(d)
    # north is the object's +x after a 90 deg yaw: azimuth 0
    assert az[0] == pytest.approx(0.0, abs=1e-12) or az[0] == pytest.approx(2 * np.pi)
    assert el[0] == pytest.approx(math.radians(45))
    T = o.object_to_enu
    np.testing.assert_allclose(T[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(o.centre_enu, [10, 5, 1.25])


def test_field_render_items_and_errors():
    field, idmap = build_field(load_scenario(PAPER))
    items = field.render_items()
    assert items[0].instance_id == 1 and items[0].layer == "ground"
    ids = [it.instance_id for it in items]
    assert len(ids) == len(set(ids))
    kinds = {o.shape.kind for o in field.objects}
    assert {"square", "cylinder", "vehicle", "tree", "shed", "tank", "fence", "road",
            "dam"} <= kinds
    ute, cyl = idmap.objects["vehicle_1"], idmap.objects["cylinder_1"]
    assert len(field.of_kind("square")) == 4 and field.by_id(ute).shape.kind == "vehicle"
    known = {k.object_id: k for k in field.known_objects()}
    assert known[cyl].kind == "cylinder"
    assert known[cyl].radius_m == pytest.approx(1.4577, abs=1e-4)
    np.testing.assert_allclose(known[cyl].centre_enu, field.by_id(cyl).centre_enu)
    with pytest.raises(WorldError, match="no object with id 999"):
        field.by_id(999)
    with pytest.raises(WorldError, match="duplicate"):
        Field((PlacedObject(1, WhiteSquare()),))
    with pytest.raises(WorldError, match="object_id"):
        PlacedObject(0, WhiteSquare())
    with pytest.raises(WorldError, match="position_enu"):
        PlacedObject(2, WhiteSquare(), (0.0, float("nan"), 0.0))
    with pytest.raises(WorldError, match="size"):
        WhiteSquare(-1.0)
    with pytest.raises(WorldError, match="radius"):
        PatternedCylinder(radius=0.0)
    with pytest.raises(WorldError, match="directions"):
        WhiteSquare().true_area(np.zeros((3, 2)))


@pytest.mark.parametrize("kind", [Tree(), Shed(), WaterTank(), FenceLine(), Road(), Dam(),
                                  Ground()])
def test_clutter_kinds_build_and_have_areas(kind):
    parts = kind.parts()
    assert parts and all(len(p.faces) > 0 for p in parts)
    a = kind.true_area(DIRS[:3])
    assert a.shape == (3,) and np.all(a > 0) and np.all(np.isfinite(a))
    assert kind.radius_m > 0


def test_obj_reader_refuses_missing_and_bad_files(tmp_path):
    with pytest.raises(WorldError, match="does not exist"):
        load_obj_groups(tmp_path / "none.obj")
    bad = tmp_path / "bad.obj"
    bad.write_text("g a\nv 0 0 0\nv 1 0 0\n")
    with pytest.raises(WorldError, match="bad.obj"):
        load_obj_groups(bad)
    ok = tmp_path / "two.obj"
    ok.write_text("g a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\ng b\nv 0 0 1\nf 1 2 4\n")
    groups = load_obj_groups(ok)
    assert list(groups) == ["a", "b"]
    np.testing.assert_array_equal(groups["b"][0], [[0, 0, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_array_equal(groups["b"][1], [[0, 1, 2]])
