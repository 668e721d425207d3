"""Analytic sensing: area observations without pixels, for large sweeps.

Instead of rendering, developing and segmenting a frame, :class:`AnalyticSensor` decides from
geometry which known objects the frame would observe and draws each observation's metric area
from the observation model around the object's true projected area:

* **visibility**: the object's centre in front of the camera and within the association gate of
  the image (as :func:`sensors.observe.associate` considers it); its silhouette points (hull
  vertices) inside the image, else the observation is ``cut_by_border``; its true pixel area
  at least the segmentation rule's ``min_area_px`` (else it is *missed*);
* **ambiguity**: another known object of the same kind projects within its gate;
* **occlusion**: rays from the camera to the object's silhouette points and centre are cast
  into a scene of every solid object's mesh (the embree ray tracer, ``embreex``, which is
  trimesh's fast ray engine, called directly: one query a frame); a ray whose first hit, nearer
  than its point, is another object flags the observation ``occluded``;
* **area**: ``area_m2 ~ N(a_true (1 + b), var - (s(A) a_true)^2)`` (at least 0), ``a_true``
  the object's orthographic projected area along the viewing direction (closed form, or an
  :class:`AreaTable` for meshes),
  ``var`` the camera's calibrated :class:`~sensors.obsmodel.AreaModel` covariance (the rendered
  chain's own, :mod:`sensors.obsmodel`) at the true pixel area
  ``A = a_true / (range / f_px)^2 / cos^3``, the perimeter of a disc of that area times
  :data:`PERIMETER_FACTOR`, the range, the incidence, the exposure and the scene's light;
  ``b = u s(A)`` the
  object's pass bias: ``u ~ N(0, 1)`` drawn once per sensor and object, ``s(A)`` the
  calibration's ``AreaModel.pass_bias_sd`` of its kind at the observation's true pixel area (the
  area model's residual at one operating point, which every frame of a pass shares: measured in
  calibration scenes, with its size law where the file has one; 0 for files without it). The
  calibrated ``var`` of one view was fitted over views each at its own operating point and
  place, so it holds the bias's share ``(s a_true)^2``: the white part drawn is the rest, and the
  spread of one view over passes is ``var``, what the observation reports;
* **direction bias** (with a ``direction_mesh``): the share ``f`` of ``var`` that one direction
  repeats (``AreaModel.direction_frac``) is drawn as ``sqrt(f var) sum_k w_k xi_jk / |w|``, the
  observation's barycentric weights ``w_k`` on the mesh's cell round its direction and ``xi_jk ~
  N(0, 1)`` one per (object, node) drawn once per sensor (what ``fusion.direction_bias =
  "calibrated"`` considers, :func:`sim.reference.direction_information`); the white part is
  then ``var - (s a_true)^2 - f var`` (at least 0).

The calibrated model corrects the segmentation's mean bias, so the analytic areas are drawn
around the truth up to the pass bias. What the analytic mode does not model: blobs adjacent in
the image without one hiding the other, unexpected blobs, a pass bias that changes between two
passes of one vehicle over one object.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sensors.camera import CameraModel, check_pose
from sensors.errors import DependencyNotInstalled, SensorValueError
from sensors.observe import AreaObservation, FrameObservations, KnownObject
from sensors.obsmodel import AreaInputs, AreaModel, check_sun_direction, sun_view_terms

__all__ = ["PERIMETER_FACTOR", "AnalyticObject", "AnalyticSensor", "AreaTable"]

#: Silhouette perimeter over that of a disc of the same area (the field's objects: 1.1 - 1.3).
PERIMETER_FACTOR = 1.2


class AreaTable:
    """A projected-area function tabulated on an azimuth x elevation grid, interpolated bilinearly.

    Parameters
    ----------
    true_area : callable
        ``true_area(directions (m, 3)) -> (m,)`` in the object frame, m^2.
    step_deg : float
        Grid step in azimuth and elevation (degrees).
    elevation_deg : (2,) float
        Elevation range tabulated; directions outside are clamped to it.
    """

    def __init__(self, true_area: Callable[[np.ndarray], np.ndarray], step_deg: float = 5.0,
                 elevation_deg: tuple[float, float] = (-90.0, 90.0)) -> None:
        if not (math.isfinite(step_deg) and 0 < step_deg <= 30):
            raise SensorValueError(f"AreaTable: step_deg={step_deg!r}, expected 0 < step <= 30")
        lo, hi = (math.radians(e) for e in elevation_deg)
        if not -math.pi / 2 <= lo < hi <= math.pi / 2:
            raise SensorValueError(f"AreaTable: elevation_deg={elevation_deg!r}, expected "
                                   "-90 <= low < high <= 90")
        step = math.radians(step_deg)
        self.az = np.arange(0.0, 2 * math.pi + 0.5 * step, step)  # wraps: last == first
        n_el = max(2, math.ceil((hi - lo) / step) + 1)
        self.el = np.linspace(lo, hi, n_el)
        A, E = np.meshgrid(self.az[:-1], self.el, indexing="ij")
        d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
        t = np.asarray(true_area(d), dtype=np.float64).reshape(len(self.az) - 1, len(self.el))
        if not np.all(np.isfinite(t)):
            raise SensorValueError("AreaTable: true_area returned non-finite values")
        self.table = np.concatenate([t, t[:1]], axis=0)

    def __call__(self, directions: np.ndarray) -> np.ndarray:
        """(m,) interpolated areas along unit ``directions`` (m, 3)."""
        d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        az = np.arctan2(d[:, 1], d[:, 0]) % (2 * math.pi)
        el = np.clip(np.arcsin(np.clip(d[:, 2], -1.0, 1.0)), self.el[0], self.el[-1])
        da, de = self.az[1] - self.az[0], self.el[1] - self.el[0]
        i = np.minimum((az / da).astype(int), len(self.az) - 2)
        j = np.minimum(((el - self.el[0]) / de).astype(int), len(self.el) - 2)
        fa = az / da - i
        fe = (el - self.el[0]) / de - j
        t = self.table
        return ((1 - fa) * (1 - fe) * t[i, j] + fa * (1 - fe) * t[i + 1, j]
                + (1 - fa) * fe * t[i, j + 1] + fa * fe * t[i + 1, j + 1])


def _area_key(fn: Callable) -> object:
    """Grouping key of a true-area function: ``(function, owner)`` for a bound method of a
    hashable owner (equal owners share it), else the function itself."""
    owner, func = getattr(fn, "__self__", None), getattr(fn, "__func__", None)
    if owner is None or func is None:
        return fn
    try:
        hash(owner)
    except TypeError:
        return fn
    return (func, owner)


@dataclass(frozen=True)
class AnalyticObject:
    """What the analytic sensor knows of one known object.

    Parameters
    ----------
    known : KnownObject
        Pose, centre, bounding radius, kind.
    true_area : callable
        ``true_area(directions (m, 3), object frame) -> (m,)`` m^2 (closed form or AreaTable).
    points_obj : (k, 3) float
        Silhouette points (e.g. convex-hull vertices) in the object frame, for the image-border
        and occlusion tests.
    min_area_px : float
        Smallest blob the segmentation keeps for this kind (pixels).
    """

    known: KnownObject
    true_area: Callable[[np.ndarray], np.ndarray]
    points_obj: np.ndarray
    min_area_px: float = 6.0


class AnalyticSensor:
    """Observations of a frame from geometry and the observation model (module notes).

    Parameters
    ----------
    camera : CameraModel
    objects : list of AnalyticObject
        The known objects to observe.
    occluders : list of (object_id, vertices (n, 3) ENU, faces (m, 3))
        Meshes of everything that can hide an object (the observed objects' own meshes
        included: a ray whose first hit is the object itself is not blocked). Empty: no
        occlusion.
    rng : numpy.random.Generator
        Source of the area noise.
    gate_min_px, gate_scale : float
        The association gate.
    max_points : int
        Silhouette points per object used for the ray test.
    area_model : AreaModel
        The camera's calibrated area model (the variance of each observation).
    exposure : float
        Relative exposure of the camera (:func:`sensors.obsmodel.relative_exposure`).
    light : float
        The scene's light on level ground (:attr:`sensors.render.Lighting.level_light`).
    sun_enu : (3,) float, optional
        Direction towards the scene's sun (the area model's sun terms, as
        :func:`sensors.observe.associate` takes it); None: an overhead sun.
    pass_bias : bool
        Draw each object's standardised pass bias ``u`` (module notes) from ``rng`` when the
        sensor is built, in the order of ``objects``; False: none.
    direction_mesh : fusion.Mesh, optional
        Draw each object's direction biases on this mesh's nodes (module notes) from ``rng``
        when the sensor is built, after the pass biases; None: none.

    Raises
    ------
    DependencyNotInstalled
        With occluders, if trimesh's embree engine (``embreex``) is missing.
    """

    def __init__(self, camera: CameraModel, objects: list[AnalyticObject], occluders,
                 rng: np.random.Generator, gate_min_px: float = 6.0, gate_scale: float = 1.0,
                 max_points: int = 24, area_model: AreaModel | None = None,
                 exposure: float = 1.0, pass_bias: bool = False,
                 direction_mesh=None, light: float = 1.0, sun_enu=None) -> None:
        if area_model is None:
            raise SensorValueError("AnalyticSensor: area_model is required (the camera's "
                                   "calibrated AreaModel, sensors.obsmodel)")
        area_model.check_camera(camera)
        self.area_model = area_model
        self.exposure = float(exposure)
        self.light = float(light)
        self.sun_enu = None if sun_enu is None else check_sun_direction("AnalyticSensor",
                                                                         sun_enu)
        self.camera = camera
        self.objects = list(objects)
        self.rng = rng
        #: (len(objects),) each object's standardised pass bias u (module notes), or None
        self.pass_bias_u = None
        if pass_bias and self.objects:
            self.pass_bias_u = rng.standard_normal(len(self.objects))
        #: the mesh of the direction biases, their (len(objects), N) unit values and each
        #: object's share f, or None
        self.direction_mesh = direction_mesh
        self.direction_xi = None
        self._dir_frac = [area_model.direction_frac(o.known.kind) for o in self.objects]
        if direction_mesh is not None and self.objects:
            self.direction_xi = rng.standard_normal((len(self.objects), direction_mesh.N))
        self.gate_min_px = float(gate_min_px)
        self.gate_scale = float(gate_scale)
        self._centres = np.array([o.known.centre_enu for o in self.objects]).reshape(-1, 3)
        self._points = []
        for o in self.objects:
            p = np.asarray(o.points_obj, dtype=np.float64).reshape(-1, 3)
            if not len(p):
                raise SensorValueError(f"AnalyticSensor: object {o.known.object_id} has no "
                                       "silhouette points (points_obj is empty), expected >= 1")
            if len(p) > max_points:
                p = p[np.linspace(0, len(p) - 1, max_points).round().astype(int)]
            T = np.asarray(o.known.object_to_enu)
            self._points.append(p @ T[:3, :3].T + T[:3, 3])
        # fixed per sensor, so built once rather than every frame
        #: the centres then every object's silhouette points, projected together each frame
        self._allp = np.concatenate([self._centres, *self._points]).reshape(-1, 3)
        self._bounds = np.cumsum([len(self.objects)] + [len(p) for p in self._points])
        self._radius = np.array([o.known.radius_m for o in self.objects], dtype=np.float64)
        self._enu_to_obj = [np.asarray(o.known.object_to_enu)[:3, :3].T for o in self.objects]
        #: per object, the other objects of its kind (the ambiguity test)
        self._same_kind = [[i for i, b in enumerate(self.objects)
                            if i != j and b.known.kind == a.known.kind]
                           for j, a in enumerate(self.objects)]
        #: per object, a key shared by the objects whose true-area functions are equal (bound
        #: methods of equal shapes, e.g. squares of one size), so that each is called once a frame
        self._area_key = [_area_key(o.true_area) for o in self.objects]
        #: the ray targets of each object: its silhouette points and its centre
        self._targets = [np.vstack([p, c[None]]) for p, c in zip(self._points, self._centres,
                                                                  strict=True)]
        self._target_owner = [np.full(len(t), o.known.object_id)
                              for t, o in zip(self._targets, self.objects, strict=True)]
        self._rays = None
        occluders = list(occluders)
        if occluders:
            try:
                from embreex import rtcore_scene
                from embreex.mesh_construction import TriangleMesh
            except ImportError as exc:  # pragma: no cover
                raise DependencyNotInstalled(
                    f"analytic sensing needs the embree ray tracer ({exc}); install it with: "
                    "pip install embreex"
                ) from exc
            tris = np.concatenate([np.asarray(v, np.float64)[np.asarray(f)]
                                   for _, v, f in occluders])
            #: object id of each triangle of the occluder scene
            self._tri_owner = np.concatenate([np.full(len(f), oid) for oid, _, f in occluders])
            self._rays = rtcore_scene.EmbreeScene()
            TriangleMesh(scene=self._rays, vertices=tris.astype(np.float32))

    def pass_bias(self, j: int, pixel_area: float) -> float:
        """The relative pass bias ``b = u_j s(A)`` of object ``j`` (index into ``objects``) in
        an observation of true pixel area ``pixel_area`` (module notes); 0.0 without pass bias."""
        return self._bias(j, pixel_area)[0]

    def _bias(self, j: int, pixel_area: float) -> tuple[float, float]:
        """``(b, s(A))`` of object ``j`` at ``pixel_area``; ``(0, 0)`` without pass bias."""
        if self.pass_bias_u is None:
            return 0.0, 0.0
        s = self.area_model.pass_bias_sd(self.objects[j].known.kind, pixel_area)
        return float(self.pass_bias_u[j]) * s, s

    def direction_error(self, j: int, direction: np.ndarray, variance: float) -> float:
        """Object ``j``'s direction bias (module notes) in an observation from ``direction``
        (object frame, unit) of variance ``variance``, m^2; 0.0 without a direction mesh."""
        if self.direction_xi is None:
            return 0.0
        cell, w = self.direction_mesh.locate(np.asarray(direction, dtype=np.float64)[None])
        w = w[0]
        xi = self.direction_xi[j][self.direction_mesh.cells[cell[0]]]
        return math.sqrt(self._dir_frac[j] * variance) * float(w @ xi) / float(np.linalg.norm(w))

    def _occluded(self, cam_pos: np.ndarray, idx: list[int]) -> dict[int, bool]:
        """Per object index: is the first surface a ray to one of its points meets (nearer than
        the point) another object's? One ray query (embree) for the frame."""
        if self._rays is None or not idx:
            return dict.fromkeys(idx, False)
        targets = [self._targets[j] for j in idx]
        p = np.concatenate(targets) if len(targets) > 1 else targets[0]
        d = p - cam_pos
        dist = np.linalg.norm(d, axis=1)
        d /= dist[:, None]
        origins = np.empty((len(p), 3), dtype=np.float32)
        origins[:] = cam_pos
        res = self._rays.run(origins, d.astype(np.float32), output=1)
        tri, hit = res["primID"], res["tfar"]
        owner = np.concatenate([self._target_owner[j] for j in idx])
        # float32 scene: 1 cm of slack on the distance to the point
        blocked = (tri >= 0) & (hit < dist - 0.01)
        blocked[blocked] = self._tri_owner[tri[blocked]] != owner[blocked]
        starts = np.cumsum([0] + [len(t) for t in targets[:-1]])
        return dict(zip(idx, np.logical_or.reduceat(blocked, starts).tolist(), strict=True))

    def observe(self, cam_to_enu: np.ndarray, t_trigger: float, frame_seq: int = 0
                ) -> FrameObservations:
        """The frame's observations (same structure as :func:`sensors.observe.associate`)."""
        cam = self.camera
        if not self.objects:
            check_pose("cam_to_enu", cam_to_enu)
            return FrameObservations(())
        uv_all, z_all = cam.world_to_pixels(self._allp, cam_to_enu)  # validates the pose
        cam_pos = np.asarray(cam_to_enu, dtype=np.float64)[:3, 3]
        f = cam.f_px
        n = len(self.objects)
        uv, z = uv_all[:n], z_all[:n]
        bounds = self._bounds
        w, h = cam.width, cam.height
        # frustum and association gate of every object at once (NaN pixels fail every test)
        with np.errstate(divide="ignore", invalid="ignore"):
            gate = self.gate_min_px + self.gate_scale * f * self._radius / z
        u, v = uv[:, 0], uv[:, 1]
        in_gate = (z > 0) & (-gate <= u) & (u <= w - 1 + gate) & (-gate <= v) & (v <= h - 1 + gate)
        cand = np.flatnonzero(in_gate).tolist()
        if not cand:
            return FrameObservations(observations=())
        in_image = (0 <= u) & (u <= w - 1) & (0 <= v) & (v <= h - 1)
        expected = [self.objects[j].known.object_id for j in cand if in_image[j]]
        gates = gate.tolist()
        # a silhouette point inside the image's border (NaN behind the camera: outside)
        inside = ((z_all > 0) & (uv_all[:, 0] >= 1) & (uv_all[:, 1] >= 1)
                  & (uv_all[:, 0] <= w - 2) & (uv_all[:, 1] <= h - 2))
        geo = []
        to_cam_of = {}  # object index -> camera minus centre, ENU (the sun's terms)
        for j in cand:
            k = self.objects[j].known
            to_cam = cam_pos - k.centre_enu
            rng_m = math.sqrt(to_cam.dot(to_cam))  # = np.linalg.norm, bit for bit
            d_obj = self._enu_to_obj[j] @ to_cam
            geo.append((j, rng_m, d_obj / math.sqrt(d_obj.dot(d_obj))))
            to_cam_of[j] = to_cam
        # true areas: one call per area function (objects of one kind and size share theirs)
        groups: dict = {}
        for g in geo:
            groups.setdefault(self._area_key[g[0]], []).append(g)
        a_true_of = {}
        for gs in groups.values():
            vals = self.objects[gs[0][0]].true_area(np.array([g[2] for g in gs]))
            a_true_of.update(zip([g[0] for g in gs], np.asarray(vals).tolist(), strict=True))
        cand_set = set(cand)
        # plain floats from here (the same IEEE operations as on numpy scalars, without them)
        zl, uvl = z.tolist(), uv.tolist()
        all_inside = np.logical_and.reduceat(inside[n:], bounds[:-1] - n).tolist()
        obs, observed, seen = [], set(), []
        for j, rng_m, d_obj in geo:
            o = self.objects[j]
            k = o.known
            zj = zl[j]
            cos_off = min(1.0, zj / rng_m)
            dx, dy, _ = d_obj.tolist()
            near = k.near_side_m * math.hypot(dx, dy)
            scale = (rng_m / f) ** 2 * cos_off**3 * max(1.0 - near / rng_m, 0.5)
            a_true = a_true_of[j]
            a_px = a_true / scale
            if a_px < o.min_area_px:
                continue  # too small to segment: missed
            cut = not all_inside[j]  # a silhouette point outside the border
            gj, (uj, vj) = gates[j], uvl[j]
            amb = any(math.hypot(uvl[i][0] - uj, uvl[i][1] - vj) <= gj
                      for i in self._same_kind[j] if i in cand_set)
            seen.append((j, a_true, a_px, rng_m, zj, d_obj, cut, amb))
        occl = self._occluded(cam_pos, [x[0] for x in seen])
        for j, a_true, a_px, rng_m, zj, d_obj, cut, amb in seen:
            k = self.objects[j].known
            perim = PERIMETER_FACTOR * 2.0 * math.sqrt(math.pi * a_px)
            sun1 = sun2 = 0.0
            if self.sun_enu is not None:  # the view direction back in ENU
                sun1, sun2 = sun_view_terms(self.sun_enu, to_cam_of[j])
            x = AreaInputs(pixel_area=a_px, perimeter_px=perim, range_m=rng_m,
                           incidence_rad=math.acos(min(1.0, zj / rng_m)),
                           exposure=self.exposure, light=self.light, sun_cos1=sun1,
                           sun_cos2=sun2)
            var_m4 = self.area_model.covariance(k.kind, x)
            b, s = self._bias(j, a_px)
            white = var_m4 - (s * a_true) ** 2  # the bias's share is inside var_m4
            e_dir = 0.0
            if self.direction_xi is not None:
                white -= self._dir_frac[j] * var_m4
                e_dir = self.direction_error(j, d_obj, var_m4)
            area = (a_true * (1.0 + b) + e_dir
                    + math.sqrt(max(white, 0.0)) * float(self.rng.standard_normal()))
            d_obj.setflags(write=False)
            obs.append(AreaObservation(
                object_id=k.object_id, t_trigger=float(t_trigger), direction=d_obj,
                area_m2=area, variance_m4=var_m4, range_m=rng_m, pixel_area=a_px, kind=k.kind,
                frame_seq=int(frame_seq), cut_by_border=cut, occluded=occl[j], ambiguous=amb,
                outside_model=not self.area_model.in_domain(k.kind, x), inputs=x))
            observed.add(k.object_id)
        return FrameObservations(observations=tuple(obs), expected_ids=tuple(expected),
                                 missed_ids=tuple(i for i in expected if i not in observed))
