"""Near-field perspective correction of the metric area (a standing cylinder seen from the side)."""

import numpy as np
import pytest

from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.isp import demosaic, expose
from sensors.observe import KnownObject, associate
from sensors.render import Lighting, Scene
from sensors.segment import Segmenter
from sim.world import Field, PatternedCylinder, PlacedObject


@pytest.fixture(scope="module")
def setup():
    cyl = PlacedObject(20, PatternedCylinder(), (0.0, 0.0, 0.0), 0.0, "cyl")
    scene = Scene(Field((cyl,)).render_items(), Lighting())
    cam = CameraModel.from_physical(6e-3)
    yield cyl, scene, cam
    scene.release()


def _area(setup, distance, near_side):
    cyl, scene, cam = setup
    eye = np.array([distance, 0.0, cyl.centre_enu[2]])  # at the centre's height: no lid seen
    pose = look_at(eye, cyl.centre_enu)
    out = scene.render(pose, cam)
    rgb = demosaic(expose(out.rgb, CameraSettings(), np.random.default_rng(3)))
    ko = cyl.known_object()
    ko = KnownObject(ko.object_id, ko.kind, ko.object_to_enu, ko.centre_enu, ko.radius_m,
                     near_side)
    fo = associate(Segmenter(cam).segment(rgb), [ko], pose, cam, t_trigger=0.0)
    (obs,) = fo.observations
    assert obs.fusable
    return obs.area_m2 / float(cyl.shape.true_area(obs.direction[None])[0])


@pytest.mark.parametrize("distance", [12.0, 25.0])
def test_near_side_correction_removes_the_perspective_bias(setup, distance):
    raw = _area(setup, distance, 0.0)
    corrected = _area(setup, distance, 0.75)
    # uncorrected: the near rims magnify the height by about D / (D - r)
    assert raw - 1 == pytest.approx(0.75 / (distance - 0.75), rel=0.35)
    assert abs(corrected - 1) < 0.015
    assert abs(corrected - 1) < abs(raw - 1) / 3


def test_near_side_must_lie_within_the_bounding_radius():
    from sensors.errors import SensorValueError

    with pytest.raises(SensorValueError, match="near_side_m"):
        KnownObject(1, "cylinder", np.eye(4), np.zeros(3), 1.0, 2.0)
