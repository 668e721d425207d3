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
* **area**: ``area_m2 ~ N(a_true, var)``, ``a_true`` the object's orthographic projected area
  along the viewing direction (closed form, or an :class:`AreaTable` for meshes), and ``var``
  the camera's calibrated :class:`~sensors.obsmodel.AreaModel` covariance (the rendered chain's
  own, :mod:`sensors.obsmodel`) at the true pixel area ``A = a_true / (range / f_px)^2 / cos^3``,
  the perimeter of a disc of that area times :data:`PERIMETER_FACTOR`, the range, the incidence
  and the exposure.

The calibrated model corrects the segmentation's bias, so the analytic areas are drawn around
the truth. What the analytic mode does not model: residual segmentation biases, blobs adjacent in
the image without one hiding the other, unexpected blobs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sensors.camera import CameraModel, check_pose
from sensors.errors import DependencyNotInstalled, SensorValueError
from sensors.observe import AreaObservation, FrameObservations, KnownObject
from sensors.obsmodel import AreaInputs, AreaModel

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

    Raises
    ------
    DependencyNotInstalled
        With occluders, if trimesh's embree engine (``embreex``) is missing.
    """

    def __init__(self, camera: CameraModel, objects: list[AnalyticObject], occluders,
                 rng: np.random.Generator, gate_min_px: float = 6.0, gate_scale: float = 1.0,
                 max_points: int = 24, area_model: AreaModel | None = None,
                 exposure: float = 1.0) -> None:
        if area_model is None:
            raise SensorValueError("AnalyticSensor: area_model is required (the camera's "
                                   "calibrated AreaModel, sensors.obsmodel)")
        area_model.check_camera(camera)
        self.area_model = area_model
        self.exposure = float(exposure)
        self.camera = camera
        self.objects = list(objects)
        self.rng = rng
        self.gate_min_px = float(gate_min_px)
        self.gate_scale = float(gate_scale)
        self._centres = np.array([o.known.centre_enu for o in self.objects]).reshape(-1, 3)
        self._points = []
        for o in self.objects:
            p = np.asarray(o.points_obj, dtype=np.float64).reshape(-1, 3)
            if len(p) > max_points:
                p = p[np.linspace(0, len(p) - 1, max_points).round().astype(int)]
            T = np.asarray(o.known.object_to_enu)
            self._points.append(p @ T[:3, :3].T + T[:3, 3])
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

    def _occluded(self, cam_pos: np.ndarray, idx: list[int]) -> dict[int, bool]:
        """Per object index: is the first surface a ray to one of its points meets (nearer than
        the point) another object's? One ray query (embree) for the frame."""
        if self._rays is None or not idx:
            return dict.fromkeys(idx, False)
        targets = [np.vstack([self._points[j], self._centres[j][None]]) for j in idx]
        p = np.concatenate(targets)
        d = p - cam_pos
        dist = np.linalg.norm(d, axis=1)
        d /= dist[:, None]
        res = self._rays.run(np.repeat(cam_pos[None], len(p), axis=0).astype(np.float32),
                             d.astype(np.float32), output=1)
        tri, hit = res["primID"], res["tfar"]
        owner = np.repeat([self.objects[j].known.object_id for j in idx],
                          [len(t) for t in targets])
        # float32 scene: 1 cm of slack on the distance to the point
        blocked = (tri >= 0) & (hit < dist - 0.01)
        blocked[blocked] = self._tri_owner[tri[blocked]] != owner[blocked]
        out, k = {}, 0
        for j, t in zip(idx, targets, strict=True):
            out[j] = bool(blocked[k:k + len(t)].any())
            k += len(t)
        return out

    def observe(self, cam_to_enu: np.ndarray, t_trigger: float, frame_seq: int = 0
                ) -> FrameObservations:
        """The frame's observations (same structure as :func:`sensors.observe.associate`)."""
        cam = self.camera
        if not self.objects:
            check_pose("cam_to_enu", cam_to_enu)
            return FrameObservations(())
        allp = np.concatenate([self._centres, *self._points])
        uv_all, z_all = cam.world_to_pixels(allp, cam_to_enu)  # validates the pose
        T = np.asarray(cam_to_enu, dtype=np.float64)
        f = cam.f_px
        cam_pos = T[:3, 3]
        n = len(self.objects)
        uv, z = uv_all[:n], z_all[:n]
        bounds = np.cumsum([n] + [len(p) for p in self._points])
        w, h = cam.width, cam.height
        cand, expected, gates = [], [], {}
        for j, o in enumerate(self.objects):
            if not z[j] > 0:
                continue
            gate = self.gate_min_px + self.gate_scale * f * o.known.radius_m / z[j]
            u, v = uv[j]
            if not (-gate <= u <= w - 1 + gate and -gate <= v <= h - 1 + gate):
                continue
            if 0 <= u <= w - 1 and 0 <= v <= h - 1:
                expected.append(o.known.object_id)
            gates[j] = gate
            cand.append(j)
        obs, observed, seen = [], set(), []
        for j in cand:
            o = self.objects[j]
            k = o.known
            rng_m = float(np.linalg.norm(k.centre_enu - cam_pos))
            cos_off = min(1.0, float(z[j]) / rng_m)
            d_obj = np.asarray(k.object_to_enu)[:3, :3].T @ (cam_pos - k.centre_enu)
            d_obj = d_obj / np.linalg.norm(d_obj)
            near = k.near_side_m * math.hypot(float(d_obj[0]), float(d_obj[1]))
            scale = (rng_m / f) ** 2 * cos_off**3 * max(1.0 - near / rng_m, 0.5)
            a_true = float(o.true_area(d_obj[None])[0])
            a_px = a_true / scale
            if a_px < o.min_area_px:
                continue  # too small to segment: missed
            puv, pz = uv_all[bounds[j]:bounds[j + 1]], z_all[bounds[j]:bounds[j + 1]]
            cut = not (pz.min() > 0 and puv.min() >= 1 and puv[:, 0].max() <= w - 2
                       and puv[:, 1].max() <= h - 2)
            amb = any(self.objects[i].known.kind == k.kind
                      and math.hypot(*(uv[i] - uv[j])) <= gates[j] for i in cand if i != j)
            seen.append((j, a_true, a_px, scale, rng_m, d_obj, cut, amb))
        occl = self._occluded(cam_pos, [x[0] for x in seen])
        for j, a_true, a_px, _scale, rng_m, d_obj, cut, amb in seen:
            k = self.objects[j].known
            perim = PERIMETER_FACTOR * 2.0 * math.sqrt(math.pi * a_px)
            x = AreaInputs(pixel_area=a_px, perimeter_px=perim, range_m=rng_m,
                           incidence_rad=math.acos(min(1.0, float(z[j]) / rng_m)),
                           exposure=self.exposure)
            var_m4 = self.area_model.covariance(k.kind, x)
            area = a_true + math.sqrt(var_m4) * float(self.rng.standard_normal())
            d_obj.setflags(write=False)
            obs.append(AreaObservation(
                object_id=k.object_id, t_trigger=float(t_trigger), direction=d_obj,
                area_m2=area, variance_m4=var_m4, range_m=rng_m, pixel_area=a_px, kind=k.kind,
                frame_seq=int(frame_seq), cut_by_border=cut, occluded=occl[j], ambiguous=amb,
                outside_model=not self.area_model.in_domain(k.kind, x), inputs=x))
            observed.add(k.object_id)
        return FrameObservations(observations=tuple(obs), expected_ids=tuple(expected),
                                 missed_ids=tuple(i for i in expected if i not in observed))
