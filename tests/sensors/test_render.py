"""Off-screen renderer: geometry against OpenCV and closed forms, ids, depth, errors."""

import numpy as np
import pytest

from sensors.camera import CameraModel, look_at
from sensors.errors import DependencyNotInstalled, SensorValueError
from sensors.render import Lighting, Material, MeshPart, RenderItem, Scene, create_context


def _quad(size):
    s = size / 2
    v = np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _translate(p):
    T = np.eye(4)
    T[:3, 3] = p
    return T


def test_point_targets_land_where_cv2_projects_them(ctx):
    import cv2

    cam = CameraModel.xcd_x710cr(dist=(-0.25, 0.08, 0.001, -0.0008, 0.0))
    rng = np.random.default_rng(11)
    z = 60.0
    radius_px = 12.0
    # a jittered 6 x 5 grid reaching the corners (targets >= 100 px apart); discs of 12 px
    # radius, whose centroid averages out the 4-sample MSAA coverage steps
    gu, gv = np.meshgrid(np.linspace(30, 993, 6), np.linspace(30, 737, 5))
    uv_targets = np.c_[gu.ravel(), gv.ravel()] + rng.uniform(-0.5, 0.5, (gu.size, 2))
    xy = cam.undistort_pixels(uv_targets)
    centres = np.c_[xy * z, np.full(len(xy), z)]
    # discs (48-gons) facing the camera: edges at all sub-pixel phases
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    r = radius_px * z / cam.fx
    v = np.r_[[[0.0, 0.0, 0.0]], np.c_[r * np.cos(a), r * np.sin(a), np.zeros(48)]]
    f = np.array([[0, 1 + i, 1 + (i + 1) % 48] for i in range(48)])
    white = Material((1.0, 1.0, 1.0))
    items = [RenderItem(i + 1, (MeshPart(v, f, white),), _translate(c))
             for i, c in enumerate(centres)]
    scene = Scene(items, Lighting(sun=0.0, ambient=1.0, sky_colour=(0, 0, 0)), ctx=ctx)
    out = scene.render(np.eye(4), cam)  # camera frame == world frame
    ref, _ = cv2.projectPoints(centres, np.zeros(3), np.zeros(3), cam.K, cam.dist_coeffs)
    ref = ref.reshape(-1, 2)
    img = out.rgb[..., 1].astype(float)
    errs = []
    for u, vv in ref:
        u0, v0 = round(u), round(vv)
        win = img[v0 - 18:v0 + 19, u0 - 18:u0 + 19]
        yy, xx = np.mgrid[v0 - 18:v0 + 19, u0 - 18:u0 + 19]
        errs.append(np.hypot((win * xx).sum() / win.sum() - u, (win * yy).sum() / win.sum() - vv))
    errs = np.array(errs)
    assert errs.max() < 0.05, errs
    # every target's id is present where it was projected
    for i, (u, vv) in enumerate(ref):
        assert out.ids[round(vv), round(u)] == i + 1
    scene.release()


@pytest.fixture(scope="module")
def object_scene(ctx):
    from sim.world import PatternedCylinder, PlacedObject, UtilityVehicle, WhiteSquare

    objs = {
        "square": PlacedObject(2, WhiteSquare(), (0.0, 0.0, 0.0), 0.4),
        "cylinder": PlacedObject(3, PatternedCylinder(), (300.0, 0.0, 0.0), 0.0),
        "vehicle": PlacedObject(4, UtilityVehicle(), (-300.0, 0.0, 0.0), 0.7),
    }
    scene = Scene([o.render_item() for o in objs.values()], ctx=ctx)
    yield scene, objs
    scene.release()


@pytest.mark.parametrize(
    ("kind", "rng_m", "az", "el"),
    [("square", 40.0, 10.0, 30.0), ("square", 60.0, 200.0, 70.0), ("square", 25.0, 77.0, 85.0),
     ("cylinder", 60.0, 30.0, 10.0), ("cylinder", 120.0, 150.0, 45.0),
     ("cylinder", 80.0, 260.0, 80.0), ("vehicle", 90.0, 15.0, 20.0),
     ("vehicle", 150.0, 120.0, 60.0)],
)
def test_id_buffer_area_matches_analytic_projection(object_scene, kind, rng_m, az, el):
    from sim.world import direction_from_angles

    scene, objs = object_scene
    o = objs[kind]
    cam = CameraModel.xcd_x710cr(dist=(0, 0, 0, 0, 0)).with_size(400, 400)
    d_obj = direction_from_angles(np.radians(az), np.radians(el))
    d_enu = o.object_to_enu[:3, :3] @ d_obj
    eye = o.centre_enu + rng_m * d_enu
    out = scene.render(look_at(eye, o.centre_enu), cam)
    n = int(np.count_nonzero(out.ids == o.object_id))
    expected = o.shape.true_area(d_obj)[0] * (cam.f_px / rng_m) ** 2
    assert n >= 500
    assert n == pytest.approx(expected, rel=0.01)
    # depth of the pixel at the object's centre is within the object's extent of the range
    dc = out.depth[200, 200]
    assert rng_m - o.shape.radius_m - 0.1 <= dc <= rng_m + o.shape.radius_m


def test_depth_of_ground_plane_is_exact(ctx):
    cam = CameraModel.xcd_x710cr(dist=(0, 0, 0, 0, 0)).with_size(160, 120)
    g = MeshPart(np.array([[-1e3, -1e3, 0], [1e3, -1e3, 0], [1e3, 1e3, 0], [-1e3, 1e3, 0]]),
                 np.array([[0, 1, 2], [0, 2, 3]]))
    scene = Scene([RenderItem(7, (g,), layer="ground")], ctx=ctx)
    T = look_at([3.0, -80.0, 40.0], [0.0, 0.0, 0.0])
    out = scene.render(T, cam)
    vv, uu = np.mgrid[0:120:7, 0:160:9]
    rays = np.c_[(uu.ravel() - cam.cx) / cam.fx, (vv.ravel() - cam.cy) / cam.fy,
                 np.ones(uu.size)]
    r_enu = rays @ T[:3, :3].T
    s = -T[2, 3] / r_enu[:, 2]  # z-depth: rays have unit camera z
    np.testing.assert_allclose(out.depth[vv.ravel(), uu.ravel()], s, rtol=2e-5)
    assert set(np.unique(out.ids)) == {7}
    # looking up at the sky: id 0 and infinite depth
    out = scene.render(look_at([0, 0, 10.0], [0, 50.0, 60.0]), cam)
    assert out.ids[0, 80] == 0 and np.isinf(out.depth[0, 80])
    scene.release()


def test_distorted_render_ids_are_exact_labels(object_scene):
    scene, objs = object_scene
    cam = CameraModel.xcd_x710cr().with_size(300, 200)
    o = objs["cylinder"]
    out = scene.render(look_at(o.centre_enu + np.array([-40.0, -10.0, 20.0]), o.centre_enu), cam)
    assert out.rgb.shape == (200, 300, 3) and out.rgb.dtype == np.uint8
    assert out.ids.dtype == np.int32 and out.depth.dtype == np.float32
    assert set(np.unique(out.ids)) <= {0, 2, 3, 4}
    assert np.count_nonzero(out.ids == 3) > 1000


def test_moving_an_item_and_bad_inputs(object_scene):
    scene, objs = object_scene
    cam = CameraModel.xcd_x710cr(dist=(0, 0, 0, 0, 0)).with_size(64, 64)
    T = look_at([0.0, -30.0, 30.0], [0.0, 0.0, 0.0])
    assert np.any(scene.render(T, cam).ids == 2)
    moved = objs["square"].object_to_enu.copy()
    moved[0, 3] = 500.0
    scene.set_pose(2, moved)
    assert not np.any(scene.render(T, cam).ids == 2)
    scene.set_pose(2, objs["square"].object_to_enu)
    with pytest.raises(SensorValueError, match="instance_id=99"):
        scene.set_pose(99, moved)
    with pytest.raises(SensorValueError, match="cam_to_enu"):
        scene.render(np.eye(3), cam)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(SensorValueError, match="rotation"):
        scene.render(bad, cam)
    v, f = _quad(1.0)
    with pytest.raises(SensorValueError, match="instance_id"):
        RenderItem(0, (MeshPart(v, f),))
    with pytest.raises(SensorValueError, match="faces index"):
        MeshPart(v, np.array([[0, 1, 7]]))
    with pytest.raises(SensorValueError, match="duplicate"):
        Scene([RenderItem(1, (MeshPart(v, f),)), RenderItem(1, (MeshPart(v, f),))],
              ctx=scene.ctx)
    with pytest.raises(SensorValueError, match="base_colour"):
        Material((1.2, 0, 0))


def test_missing_egl_names_the_library_and_fix(monkeypatch):
    import moderngl

    def boom(*a, **k):
        raise Exception("libEGL.so.1: cannot open shared object file")

    monkeypatch.setattr(moderngl, "create_standalone_context", boom)
    with pytest.raises(DependencyNotInstalled, match=r"libEGL\.so\.1.*libGL.*apt-get install"):
        create_context()
