"""From blobs to metric-area observations of known objects.

Association: each known object's centre is projected into the frame; a blob of the same kind is
a candidate when its centroid lies within the gate
``gate_min_px + gate_scale * f_px * radius_m / z`` of the projection (``z`` the object's depth).
A blob with no candidate object is *unassociated*; a blob that gates with two or more objects is
*ambiguous* (no observation is made from it); an object gating with several blobs is
observed from the largest and flagged *occluded* (it is fragmented).

Observation model (:class:`AreaObservation`)
-------------------------------------------
* ``area_m2 = pixel_area * (range / f_px)^2 * cos(theta)^3``: ``pixel_area`` is the blob's soft
  area in ideal pinhole pixels, ``range`` the distance from the camera centre to the object's
  centre, ``f_px`` the mean focal length, ``theta`` the angle between the optical axis and the
  ray to the centre (``cos(theta) = z / range``). The ``cos^3`` factor is the exact pinhole
  image-area-per-solid-angle term; without it an object at the corner of the 12 mm lens's field
  would be over-estimated by 9%. On the optical axis it is the plain ``(range / f_px)^2`` rule.
  Near-field correction: an object seen from the side at elevation ``e`` has the top and bottom
  edges of its silhouette on its near side, ``near_side_m * cos(e)`` closer than its centre, so
  the area is further multiplied by ``1 - near_side_m cos(e) / range`` (for the 2.5 m x 1.5 m
  cylinder seen from 1.5 m height this removes a bias of +5.6 % at 10 m, +2.5 % at 20 m and
  +1.2 % at 30 m; ``near_side_m = 0`` for flat objects).
* ``variance_m4 = var_px * (range / f_px)^4`` with
  ``var_px = P * sigma_edge^2 + (epsilon * P)^2 + (0.02 * pixel_area)^2``: ``P`` is the blob's
  outer boundary length in pixels, ``sigma_edge = 0.35 px`` the independent per-boundary-pixel
  coverage error (noise, anti-aliasing, demosaic), ``epsilon = 0.05 px`` a common shift of the
  whole outline, and 2% for the perspective / centre-range approximation.
* ``direction``: unit vector from the object's centre to the camera in the object's frame.
* flags: ``cut_by_border`` (blob touches the image edge), ``occluded`` (blob adjacent to another
  kind's blob, solidity below the kind's convex limit, or fragmented into several blobs),
  ``ambiguous``. Only observations with no flag set are :attr:`AreaObservation.fusable`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sensors.camera import CameraModel, check_pose
from sensors.errors import SensorValueError
from sensors.segment import Blob, default_rules

__all__ = ["AreaObservation", "FrameObservations", "KnownObject", "associate"]

SIGMA_EDGE_PX = 0.35
EPSILON_EDGE_PX = 0.05
REL_MODEL = 0.02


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
    """

    object_id: int
    kind: str
    object_to_enu: np.ndarray
    centre_enu: np.ndarray
    radius_m: float
    near_side_m: float = 0.0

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
        ``pixel_area * (range / f_px)^2 * cos(theta)^3`` (see module docstring).
    variance_m4 : float
        Variance of ``area_m2`` (see module docstring).
    range_m : float
    pixel_area : float
        Soft area, ideal pinhole pixels.
    kind : str
    frame_seq : int
    cut_by_border, occluded, ambiguous : bool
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

    @property
    def fusable(self) -> bool:
        """True if no flag is set (the observation may be fused)."""
        return not (self.cut_by_border or self.occluded or self.ambiguous)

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


def area_variance_px(pixel_area: float, perimeter_px: float) -> float:
    """Pixel-area variance of a blob (see module docstring)."""
    return (perimeter_px * SIGMA_EDGE_PX**2 + (EPSILON_EDGE_PX * perimeter_px) ** 2
            + (REL_MODEL * pixel_area) ** 2)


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

    Returns
    -------
    FrameObservations
    """
    T = check_pose("cam_to_enu", cam_to_enu)
    if not math.isfinite(t_trigger):
        raise SensorValueError(f"t_trigger={t_trigger!r}, expected a finite time")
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
    f = camera.f_px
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
        # near-field: the silhouette's horizontal edges lie near_side * cos(e) nearer than the
        # centre, so one image dimension is magnified by range / (range - that)
        near = o.near_side_m * math.hypot(float(d_obj[0]), float(d_obj[1]))
        scale = (rng_m / f) ** 2 * cos_off**3 * max(1.0 - near / rng_m, 0.5)
        d_obj.setflags(write=False)
        occluded = (b.touches_other or len(hits) > 1
                    or (b.solidity < sol.get(b.kind, 0.0)))
        area_px = max(b.soft_area_px, 0.0)
        obs.append(AreaObservation(
            object_id=o.object_id, t_trigger=float(t_trigger), direction=d_obj,
            area_m2=area_px * scale,
            variance_m4=area_variance_px(area_px, b.perimeter_px) * scale * scale,
            range_m=rng_m, pixel_area=area_px, kind=b.kind, frame_seq=int(frame_seq),
            cut_by_border=b.touches_border, occluded=bool(occluded), ambiguous=amb,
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
