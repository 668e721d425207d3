"""From blobs to metric-area observations of known objects.

Association: each known object's centre is projected into the frame; a blob of the same kind is
a candidate when its centroid lies within the gate
``gate_min_px + gate_scale * f_px * radius_m / z`` of the projection (``z`` the object's depth).
A blob with no candidate object is *unassociated*; a blob that gates with two or more objects is
*ambiguous* (no observation is made from it); an object gating with several blobs is
observed from the largest and flagged *occluded* (it is fragmented).

Observations (:class:`AreaObservation`)
---------------------------------------
* ``area_m2`` and ``variance_m4`` come from the camera's calibrated area model
  (:class:`sensors.obsmodel.AreaModel`): ``area = s (A + beta P)`` with ``s = (range / f_px)^2
  cos(theta)^3 (1 - near / range)`` the metric area of one ideal pinhole pixel at the object and
  ``beta P`` the outline band that segmentation loses; the variance adds boundary, noise, blur,
  outline-shift and relative terms (module notes there). ``A`` is the blob's soft area in ideal
  pinhole pixels, ``P`` its outer boundary length, ``range`` the distance from the camera centre
  to the object's centre, ``theta`` the angle between the optical axis and the ray to the centre
  (``cos(theta) = z / range``; the ``cos^3`` factor is the exact pinhole image-area-per-solid-angle
  term: without it an object at the corner of the 12 mm lens's field would be over-estimated by
  9%). Near-field: an object seen from the side at elevation ``e`` has the top and bottom edges of
  its silhouette on its near side, ``near = near_side_m * cos(e)`` closer than its centre (for the
  2.5 m x 1.5 m cylinder seen from 1.5 m height this removes a bias of +5.6 % at 10 m, +2.5 % at
  20 m and +1.2 % at 30 m; ``near_side_m = 0`` for flat objects). Seen from above its top
  (``KnownObject.top_m``) the top edge is the far rim, whose reduction cancels the near bottom
  rim's magnification to first order, and ``near = 0`` (the calibration measured a bias of
  ``-near / range`` at 40 deg elevation with the side-on correction applied there). Seen from
  below its top at elevation ``e > 0`` a standing object's top face is hidden while the
  orthographic truth counts it: ``top_sin = sin(e)`` tells the model (its ``hidden_top_m2``).
* ``direction``: unit vector from the object's centre to the camera in the object's frame.
* flags: ``cut_by_border`` (blob touches the image edge), ``occluded`` (blob adjacent to another
  kind's blob, solidity below the kind's convex limit, or fragmented into several blobs),
  ``ambiguous``, ``outside_model`` (too small or thin for the calibration). Only observations
  with no flag set are :attr:`AreaObservation.fusable`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sensors.camera import CameraModel, check_pose
from sensors.errors import SensorValueError
from sensors.obsmodel import AreaInputs, AreaModel, check_sun_direction, sun_view_terms
from sensors.segment import Blob, default_rules

__all__ = ["AreaObservation", "FrameObservations", "KnownObject", "associate"]


@dataclass(frozen=True)
class KnownObject:
    """An object whose pose is known (surveyed) to the observer.

    Parameters
    ----------
    object_id : int
    kind : str
        Must match a segmentation rule's kind to be observable.
    object_to_enu : (4, 4) float
        Pose of the object frame.
    centre_enu : (3,) float
        Object centre (range and viewing-direction origin), ENU.
    radius_m : float
        Bounding radius about the centre (sets the gate).
    near_side_m : float
        How much nearer than the centre the silhouette's top and bottom edges lie when the
        object is seen from the side (a standing cylinder: its radius; a flat square: 0). Used
        by the near-field perspective correction of the metric area (module notes).
    top_m : float
        Height of the object's top above its centre. While the camera is higher than that, the
        silhouette's top edge is the far rim (nearer top and bottom magnifications cancel to
        first order) and no near-field correction is made; ``inf``: always corrected.
    """

    object_id: int
    kind: str
    object_to_enu: np.ndarray
    centre_enu: np.ndarray
    radius_m: float
    near_side_m: float = 0.0
    top_m: float = math.inf

    def __post_init__(self) -> None:
        check_pose(f"KnownObject {self.object_id}.object_to_enu", self.object_to_enu)
        c = np.asarray(self.centre_enu, dtype=np.float64)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise SensorValueError(
                f"KnownObject {self.object_id}: centre_enu={self.centre_enu!r}, expected (3,)"
            )
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise SensorValueError(
                f"KnownObject {self.object_id}: radius_m={self.radius_m!r}, expected > 0"
            )
        if not (math.isfinite(self.near_side_m) and 0.0 <= self.near_side_m <= self.radius_m):
            raise SensorValueError(
                f"KnownObject {self.object_id}: near_side_m={self.near_side_m!r}, expected "
                f"0 <= near_side_m <= radius_m = {self.radius_m}"
            )
        if math.isnan(self.top_m) or self.top_m < 0:
            raise SensorValueError(
                f"KnownObject {self.object_id}: top_m={self.top_m!r}, expected >= 0 (or inf)"
            )
        for key, val in (("object_to_enu", self.object_to_enu), ("centre_enu", c)):
            a = np.array(val, dtype=np.float64)  # private read-only copies
            a.setflags(write=False)
            object.__setattr__(self, key, a)


@dataclass(frozen=True, eq=False)
class AreaObservation:
    """Metric area of one object seen in one frame.

    Attributes
    ----------
    object_id : int
    t_trigger : float
        Trigger timestamp of the frame (``TriggerEvent.t_stamp``), seconds.
    direction : (3,) float
        Unit vector from the object's centre to the camera, object frame (read-only).
    area_m2 : float
        Calibrated metric area (:meth:`AreaModel.evaluate`, module notes).
    variance_m4 : float
        Its variance (:meth:`AreaModel.covariance`).
    range_m : float
    pixel_area : float
        Soft area, ideal pinhole pixels.
    kind : str
    frame_seq : int
    cut_by_border, occluded, ambiguous : bool
    outside_model : bool
        The blob is too small or thin for the calibrated area model
        (:meth:`AreaModel.in_domain`).
    inputs : AreaInputs or None
        The area model's inputs (pixel area, perimeter, range, incidence, blur, exposure).
    """

    object_id: int
    t_trigger: float
    direction: np.ndarray
    area_m2: float
    variance_m4: float
    range_m: float
    pixel_area: float
    kind: str
    frame_seq: int = 0
    cut_by_border: bool = False
    occluded: bool = False
    ambiguous: bool = False
    outside_model: bool = False
    inputs: AreaInputs | None = None

    @property
    def fusable(self) -> bool:
        """True if no flag is set (the observation may be fused)."""
        return not (self.cut_by_border or self.occluded or self.ambiguous
                    or self.outside_model)

    @property
    def azimuth_elevation(self) -> tuple[float, float]:
        """Azimuth (CCW from object x, [0, 2 pi)) and elevation of :attr:`direction`, rad."""
        d = self.direction
        return (math.atan2(d[1], d[0]) % (2 * math.pi), math.asin(max(-1.0, min(1.0, d[2]))))


@dataclass(frozen=True)
class FrameObservations:
    """Everything :func:`associate` found in a frame.

    Attributes
    ----------
    observations : tuple of AreaObservation
        One per associated object (check ``fusable``).
    unassociated : tuple of Blob
        Blobs that gate with no known object.
    ambiguous : tuple of Blob
        Blobs that gate with several objects.
    expected_ids : tuple of int
        Objects whose centre projects inside the image.
    missed_ids : tuple of int
        Expected objects with no blob.
    """

    observations: tuple[AreaObservation, ...]
    unassociated: tuple[Blob, ...] = field(default=())
    ambiguous: tuple[Blob, ...] = field(default=())
    expected_ids: tuple[int, ...] = field(default=())
    missed_ids: tuple[int, ...] = field(default=())


def associate(
    blobs: list[Blob],
    objects: list[KnownObject],
    cam_to_enu: np.ndarray,
    camera: CameraModel,
    t_trigger: float,
    frame_seq: int = 0,
    gate_min_px: float = 6.0,
    gate_scale: float = 1.0,
    min_solidity: dict[str, float] | None = None,
    observable_kinds: tuple[str, ...] | None = None,
    area_model: AreaModel | None = None,
    blur_px: float = 0.0,
    exposure: float = 1.0,
    light: float = 1.0,
    sun_enu=None,
) -> FrameObservations:
    """Associate blobs with known objects and form observations.

    Parameters
    ----------
    blobs : list of Blob
        From :meth:`Segmenter.segment` on this frame.
    objects : list of KnownObject
        Known objects (any kind; kinds without blobs are simply not observed).
    cam_to_enu : (4, 4) float
        Camera pose at the exposure (OpenCV camera frame).
    camera : CameraModel
    t_trigger : float
        Trigger timestamp of the frame.
    frame_seq : int
        Frame sequence number.
    gate_min_px, gate_scale : float
        Gate radius ``gate_min_px + gate_scale * f_px * radius_m / z``.
    min_solidity : dict, optional
        Per-kind solidity below which a blob is flagged occluded; default: each
        :func:`~sensors.segment.default_rules` rule's ``min_solidity`` (pass the segmenter's
        rules' values when it has its own).
    observable_kinds : tuple of str, optional
        Kinds the segmentation rules detect (default: those of ``default_rules()``); other
        known objects (clutter) are ignored, so they appear neither in ``expected_ids`` nor in
        ``missed_ids``.
    area_model : AreaModel
        The camera's calibrated area model (required; :meth:`AreaModel.load`).
    blur_px : float
        Motion blur of the frame, pixels.
    exposure : float
        Relative exposure of the frame (:func:`sensors.obsmodel.relative_exposure`).
    light : float
        The scene's light on level ground (:attr:`sensors.render.Lighting.level_light`).
    sun_enu : (3,) float, optional
        Direction towards the scene's sun (:attr:`sensors.render.Lighting.sun_direction_enu`),
        which sets the area model's sun terms (:func:`sensors.obsmodel.sun_view_terms`); None:
        an overhead sun, as ``light`` 1 is.

    Returns
    -------
    FrameObservations
    """
    T = check_pose("cam_to_enu", cam_to_enu)
    if area_model is None:
        raise SensorValueError(
            "associate: area_model is required (the camera's calibrated AreaModel, "
            "AreaModel.load(file) of its assets/calibration/area_*.json)"
        )
    area_model.check_camera(camera)
    if not math.isfinite(t_trigger):
        raise SensorValueError(f"t_trigger={t_trigger!r}, expected a finite time")
    if sun_enu is not None:
        sun_enu = check_sun_direction("associate", sun_enu)
    if min_solidity is None or observable_kinds is None:
        rules = default_rules()
        if min_solidity is None:
            min_solidity = {r.kind: r.min_solidity for r in rules}
        if observable_kinds is None:
            observable_kinds = tuple(r.kind for r in rules)
    sol = dict(min_solidity)
    cam_pos = T[:3, 3]
    kinds_seen = {b.kind for b in blobs}
    cand: dict[int, list[int]] = {}  # object index -> blob indices
    by_blob: dict[int, list[int]] = {i: [] for i in range(len(blobs))}
    expected = []
    if objects:
        centres = np.array([o.centre_enu for o in objects], dtype=np.float64)
        uv, z = camera.world_to_pixels(centres, T)
        for j, o in enumerate(objects):
            if o.kind not in observable_kinds or not z[j] > 0:
                continue
            gate = gate_min_px + gate_scale * camera.f_px * o.radius_m / z[j]
            u, v = uv[j]
            if -gate <= u <= camera.width - 1 + gate and -gate <= v <= camera.height - 1 + gate:
                if 0 <= u <= camera.width - 1 and 0 <= v <= camera.height - 1:
                    expected.append(o.object_id)
            else:
                continue
            if o.kind not in kinds_seen:
                continue
            hits = [i for i, b in enumerate(blobs)
                    if b.kind == o.kind and math.hypot(*(b.centroid - uv[j])) <= gate]
            if hits:
                cand[j] = hits
                for i in hits:
                    by_blob[i].append(j)
    ambiguous_blobs = {i for i, js in by_blob.items() if len(js) > 1}
    obs = []
    observed = set()
    for j, hits in cand.items():
        o = objects[j]
        usable = [i for i in hits if i not in ambiguous_blobs]
        amb = len(usable) < len(hits)
        pool = usable or hits
        i = max(pool, key=lambda k: blobs[k].soft_area_px)
        b = blobs[i]
        rng_m = float(np.linalg.norm(np.asarray(o.centre_enu) - cam_pos))
        cos_off = min(1.0, float(z[j]) / rng_m)
        d_enu = cam_pos - np.asarray(o.centre_enu)
        d_obj = np.asarray(o.object_to_enu)[:3, :3].T @ d_enu
        d_obj = d_obj / np.linalg.norm(d_obj)
        # near-field: seen from below its top, the silhouette's horizontal edges lie
        # near_side * cos(e) nearer than the centre, so one image dimension is magnified by
        # range / (range - that); from above its top, the top edge is the far rim (cancels)
        near = top_sin = 0.0
        if float(d_obj[2]) * rng_m <= o.top_m:
            near = min(o.near_side_m * math.hypot(float(d_obj[0]), float(d_obj[1])),
                       0.99 * rng_m)
            if o.near_side_m > 0:  # a standing object's top face, hidden from below its top
                top_sin = min(max(float(d_obj[2]), 0.0), 1.0)
        d_obj.setflags(write=False)
        sun1, sun2 = (0.0, 0.0) if sun_enu is None else sun_view_terms(sun_enu, d_enu)
        occluded = (b.touches_other or len(hits) > 1
                    or (b.solidity < sol.get(b.kind, 0.0)))
        x = AreaInputs(pixel_area=max(b.soft_area_px, 0.0), perimeter_px=max(b.perimeter_px, 0.0),
                       range_m=rng_m, incidence_rad=math.acos(cos_off), blur_px=float(blur_px),
                       exposure=float(exposure), light=float(light), near_m=near,
                       top_sin=top_sin, sun_cos1=sun1, sun_cos2=sun2)
        area, _ = area_model.evaluate(b.kind, x)
        obs.append(AreaObservation(
            object_id=o.object_id, t_trigger=float(t_trigger), direction=d_obj,
            area_m2=area, variance_m4=area_model.covariance(b.kind, x),
            range_m=rng_m, pixel_area=x.pixel_area, kind=b.kind, frame_seq=int(frame_seq),
            cut_by_border=b.touches_border, occluded=bool(occluded), ambiguous=amb,
            outside_model=not area_model.in_domain(b.kind, x), inputs=x,
        ))
        observed.add(o.object_id)
    unassoc = tuple(b for i, b in enumerate(blobs) if not by_blob[i])
    return FrameObservations(
        observations=tuple(obs),
        unassociated=unassoc,
        ambiguous=tuple(blobs[i] for i in sorted(ambiguous_blobs)),
        expected_ids=tuple(expected),
        missed_ids=tuple(i for i in expected if i not in observed),
    )
