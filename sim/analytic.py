"""Wiring of the ``"analytic"`` sensing mode: the field's objects as :mod:`sensors.analytic` data.

Per known object: its true projected area (the kind's closed form, or for meshed kinds such as the
utility vehicle an :class:`~sensors.analytic.AreaTable` on a 5-degree azimuth x elevation grid,
built once per kind and process), its convex-hull vertices (image-border and occlusion tests)
and its segmentation rule's minimum blob size. Occluders: every solid object of the field (the
ground and the flat decals on it never hide anything), the observed ones included.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from sensors.analytic import AnalyticObject, AnalyticSensor, AreaTable
from sensors.camera import CameraModel
from sensors.observe import KnownObject
from sensors.segment import default_rules
from sim.world import Field, ObjectShape

#: Grid step of the meshed kinds' area tables (degrees).
TABLE_STEP_DEG = 5.0


@lru_cache(maxsize=16)
def area_table(kind: ObjectShape) -> AreaTable:
    """The kind's projected area tabulated on the upper hemisphere and a little below (cached)."""
    return AreaTable(kind.true_area, step_deg=TABLE_STEP_DEG, elevation_deg=(-20.0, 90.0))


def true_area_of(kind: ObjectShape):
    """The kind's closed-form ``true_area``, or its cached :func:`area_table` for a mesh."""
    if type(kind).true_area is ObjectShape.true_area:  # the generic mesh rasteriser
        return area_table(kind)
    return kind.true_area


def analytic_sensor(field: Field, known: list[KnownObject], camera: CameraModel,
                    rng: np.random.Generator, gate_min_px: float,
                    gate_scale: float, exposure: float = 1.0,
                    pass_bias: bool = False, direction_mesh=None,
                    light: float = 1.0, sun_enu=None) -> AnalyticSensor:
    """The analytic sensor of one camera observing ``known`` in ``field`` (the camera's
    calibrated area model from ``assets/calibration/``; ``exposure`` relative, see
    :func:`sensors.obsmodel.relative_exposure`; ``light`` the scene's on level ground,
    :attr:`sensors.render.Lighting.level_light`; ``sun_enu`` the direction towards its sun,
    :attr:`sensors.render.Lighting.sun_direction_enu`; ``pass_bias``: draw each object's calibrated
    pass bias, as the run's ``fusion.pass_bias = "calibrated"`` assumes the observations carry;
    ``direction_mesh``: draw each object's direction biases on its nodes, as ``fusion.direction_bias
    = "calibrated"`` assumes)."""
    from sim.calibrate import area_model_for

    min_px = {r.kind: float(r.min_area_px) for r in default_rules()}
    objs = []
    for k in known:
        kind = field.by_id(k.object_id).shape
        v, _ = kind.solid_mesh()
        v = np.unique(v, axis=0)
        try:
            hull = v[ConvexHull(v).vertices]
        except QhullError:  # flat (a square): all its corners
            hull = v
        objs.append(AnalyticObject(k, true_area_of(kind), hull, min_px.get(k.kind, 6.0)))
    occluders = []
    for o in field.objects:
        if o.shape.layer != "solid":
            continue
        v, f = o.shape.solid_mesh()
        T = o.object_to_enu
        occluders.append((o.object_id, v @ T[:3, :3].T + T[:3, 3], f))
    return AnalyticSensor(camera, objs, occluders, rng, gate_min_px=gate_min_px,
                          gate_scale=gate_scale, area_model=area_model_for(camera),
                          exposure=exposure, pass_bias=pass_bias,
                          direction_mesh=direction_mesh, light=light, sun_enu=sun_enu)
