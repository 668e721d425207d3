"""The scene's light and sun are inputs of the area model (issue 12): what they are, and that
every producer of observations (the rendered chain, the analytic sensor, the planner's
predictions) passes the scene's own light and sun to the model."""

import math
from dataclasses import replace

import numpy as np
import pytest

from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.obsmodel import AreaModel, sun_view_terms
from sensors.render import Lighting
from sensors.trigger import HardwareTrigger, TriggerConfig
from sim.chain import CameraChain, make_chain
from sim.plan import plan_run
from sim.planner import PlanningModel
from sim.scenario import load_scenario

from .test_runner import SCENARIOS

PAPER = next(p for p in SCENARIOS if p.stem == "paper_field")


def _sun(elevation_deg: float, sun: float = 0.7, ambient: float = 0.3) -> Lighting:
    e = math.radians(elevation_deg)
    return Lighting(sun_direction_enu=(0.0, math.cos(e), math.sin(e)), sun=sun, ambient=ambient)


def test_level_light_is_the_irradiance_of_level_ground():
    assert _sun(90.0).level_light == pytest.approx(1.0)
    assert _sun(30.0).level_light == pytest.approx(0.3 + 0.7 * 0.5)
    # the direction need not be normalised; a sun below the horizon leaves the ambient
    d = Lighting(sun_direction_enu=(3.0, 0.0, 4.0), sun=0.5, ambient=0.2)
    assert d.level_light == pytest.approx(0.2 + 0.5 * 0.8)
    assert Lighting(sun_direction_enu=(1.0, 0.0, -0.2), sun=0.5, ambient=0.2).level_light == \
        pytest.approx(0.2)


def _trigger(settings):
    return HardwareTrigger(TriggerConfig(rate_hz=10.0), settings, np.random.default_rng(1))


def _pose(centre):
    return look_at(np.asarray(centre) + np.array([-60.0, -20.0, 50.0]), centre)


def _assert_sun_terms(ob, lighting, pose, known):
    """The observation's sun terms are those of the scene's sun seen from the camera (and not
    an overhead sun's: the test view is chosen where they are far from 0)."""
    want = sun_view_terms(lighting.sun_direction_enu, pose[:3, 3] - np.asarray(known.centre_enu))
    assert (ob.inputs.sun_cos1, ob.inputs.sun_cos2) == pytest.approx(want, abs=1e-9)
    assert min(abs(v) for v in want) > 0.1


def test_the_rendered_chain_passes_its_scenes_light(paper):
    field, scene = paper
    cam, settings = CameraModel.xcd_x710cr(), CameraSettings()
    cyl = next(o for o in field.objects if o.shape.kind == "cylinder")
    known = [cyl.known_object()]
    pose = _pose(np.asarray(known[0].centre_enu))
    old = scene.lighting
    seen = {}
    try:
        for el in (30.0, 70.0):
            scene.lighting = _sun(el)
            chain = CameraChain("uav1", cam, settings, _trigger(settings), scene, known,
                                np.random.default_rng(2))
            (ev,) = chain.trigger.advance(0.05)
            (ob,) = chain.process(ev, pose, keep_images=False).observations.observations
            assert ob.inputs.light == pytest.approx(scene.lighting.level_light)
            _assert_sun_terms(ob, scene.lighting, pose, known[0])
            seen[el] = ob
    finally:
        scene.lighting = old
    # and the model took it: the area and variance are the model's at those inputs
    model = chain.area_model
    for ob in seen.values():
        area, _ = model.evaluate(ob.kind, ob.inputs)
        assert ob.area_m2 == pytest.approx(area, rel=1e-12)
        assert ob.variance_m4 == pytest.approx(model.covariance(ob.kind, ob.inputs), rel=1e-12)


def test_the_analytic_sensor_takes_the_scenarios_light():
    plan = plan_run(load_scenario(PAPER))
    cam, settings = CameraModel.xcd_x710cr(), CameraSettings()
    known = [k for k in plan.known if k.kind == "cylinder"]
    pose = _pose(np.asarray(known[0].centre_enu))
    for el in (30.0, 70.0):
        chain = make_chain("uav1", cam, settings, _trigger(settings), None, known,
                           np.random.default_rng(4), sensing="analytic", field=plan.field,
                           lighting=_sun(el))
        (ob,) = chain.sensor.observe(pose, 0.0).observations
        assert ob.inputs.light == pytest.approx(_sun(el).level_light)
        _assert_sun_terms(ob, _sun(el), pose, known[0])
        # the variance drawn and reported is the model's at that light
        assert ob.variance_m4 == pytest.approx(
            chain.sensor.area_model.covariance(ob.kind, ob.inputs), rel=1e-12)
    # without a lighting, the default scene's
    chain = make_chain("uav1", cam, settings, _trigger(settings), None, known,
                       np.random.default_rng(4), sensing="analytic", field=plan.field)
    (ob,) = chain.sensor.observe(pose, 0.0).observations
    assert ob.inputs.light == pytest.approx(Lighting().level_light)
    _assert_sun_terms(ob, Lighting(), pose, known[0])


def test_the_planner_predicts_at_the_scenarios_light_and_exposure():
    plan = plan_run(load_scenario(PAPER))
    vp = plan.vehicles[0]
    cands = PlanningModel(plan)
    pv = cands.vehicles[vp.name]
    assert pv.light == pytest.approx(plan.lighting.level_light)
    assert pv.exposure == pytest.approx(vp.settings.shutter_s * vp.settings.gain_linear / 1e-3)
    # the prediction takes them: with a model whose noise follows the light, a dim scene
    # predicts the larger variance
    m = pv.area_model
    p = m.params("cylinder").model_copy(update={"light_power": 1.0, "var_noise_px2": 0.5})
    lit = AreaModel(m.camera, {"cylinder": p})
    area, rng_m = np.array([3.5]), np.array([150.0])
    assert lit.predicted_variance("cylinder", area, rng_m, light=0.6)[0] > \
        lit.predicted_variance("cylinder", area, rng_m, light=pv.light)[0]
    cands.vehicles[vp.name] = replace(pv, area_model=lit)
    cams = np.array([[-80.0, -30.0, 60.0]]) + np.asarray(cands.objects["cylinder_1"].centre_enu)
    _, var, _ = cands._object_views(cands.vehicles[vp.name], "cylinder_1", cams)
    _, var_dim, _ = cands._object_views(replace(cands.vehicles[vp.name], light=0.5),
                                        "cylinder_1", cams)
    assert var_dim[0] > var[0]


def test_the_planner_takes_the_frames_exposure_as_the_chain_does():
    """In trigger mode 1 the frames are exposed for the pulse width, not the shutter: the
    planner's exposure is the chain's (``relative_exposure(settings, trigger.exposure_s)``)."""
    from sensors.obsmodel import relative_exposure

    plan = plan_run(load_scenario(PAPER))
    vp = plan.vehicles[0]
    pulsed = replace(vp, trigger=replace(vp.trigger, mode=1, pulse_width_s=0.4e-3))
    plan1 = replace(plan, vehicles=(pulsed, *plan.vehicles[1:]))
    pv = PlanningModel(plan1).vehicles[vp.name]
    chain_e = relative_exposure(pulsed.settings, _trigger_of(pulsed).exposure_s)
    assert pv.exposure == pytest.approx(chain_e)
    assert chain_e == pytest.approx(0.4 * pulsed.settings.gain_linear)
    assert pv.exposure != pytest.approx(relative_exposure(pulsed.settings))


def _trigger_of(vp):
    return HardwareTrigger(vp.trigger, vp.settings, np.random.default_rng(0))
