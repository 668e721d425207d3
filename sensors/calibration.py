"""Calibration of the area observation model from rendered views with analytic truth.

:func:`render_views` renders one known object (a :class:`CalibrationTarget`: its render items
with the ground, the surveyed :class:`~sensors.observe.KnownObject` and the closed-form true
projected area) through the project's own chain -- :class:`~sensors.render.Scene`,
:func:`~sensors.isp.expose` (with optional motion blur), :func:`~sensors.isp.demosaic`,
:class:`~sensors.segment.Segmenter` and :func:`~sensors.observe.associate` -- over random views
(:class:`ViewSampling`: range, view direction, position in the image, sun, exposure, blur and
noise draws). Each fusable observation becomes one row of a :class:`CalibrationSet`: the model's
inputs and the true area at the observed direction.

:func:`fit_kind` fits one kind's :class:`~sensors.obsmodel.KindParams` by maximum likelihood:
the residual ``predicted area - truth`` (:func:`sensors.obsmodel.predict_arrays`) is Gaussian
with the model's variance, and ``-log L = 1/2 sum(res^2 / var + log var)`` plus a ridge on the
knot corrections (:data:`KNOT_PRIOR_SD`) is minimised (scipy L-BFGS-B, and Powell as well when
few terms are free; the variance terms as logarithms), and L-BFGS-B is restarted from its own
optimum until a restart gains less than :data:`RESTART_TOL` (it stops early on this
likelihood's flat stretches: one start left the held-out ``-log L`` of the 12 mm cylinder
~300 above the restarted fit's). With views under more than one light or sun direction, the
fit without the light's and the sun's terms (:data:`_LIGHT_TERMS` at 0, the set's light 1
and sun overhead) comes first and the full fit starts from it.
Terms the data cannot identify (blur terms without blurred views, the noise terms at a
single effective exposure (the ``1 / x^2`` term wants a range of more than ``e^0.5``), the
light's terms under a single light, the sun's without a spread of its azimuth from the
views', the hidden top without views from below a standing
object's top) are held at 0; ``near_fraction`` is held at 1, the
first-order side-on value (the lid that the orthographic truth counts but a camera below the
cylinder's top cannot see is the ``hidden_top_m2`` term's).
Observations beyond 6 sigma after a first fit (segmentation failures) are left out of the second
fit and counted.

:func:`zscore_table` gives the standardised residuals ``(area - truth) / sigma`` of a set under a
model, by decile of pixel area (the held-out check of the issue: sd within [0.85, 1.2], mean
within +-0.2 in each decile).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.errors import SensorValueError
from sensors.isp import demosaic, expose, motion_blur
from sensors.observe import KnownObject, associate
from sensors.obsmodel import (
    AreaInputs,
    AreaModel,
    KindParams,
    domain_mask,
    predict_arrays,
    relative_exposure,
)
from sensors.render import Lighting, RenderItem, Scene
from sensors.segment import Segmenter, rules_for_exposure

__all__ = [
    "INPUT_COLUMNS",
    "CalibrationSet",
    "CalibrationTarget",
    "ViewSampling",
    "bins_ok_reference",
    "fit_kind",
    "honest_p_ok",
    "model_columns",
    "render_views",
    "zscore_table",
]

COLUMNS = ("pixel_area", "perimeter_px", "range_m", "incidence_rad", "blur_px", "exposure",
           "light", "near_m", "top_sin", "sun_cos1", "sun_cos2", "true_area_m2", "elevation_rad",
           "seed")
#: The columns that are the model's inputs (the fields of :class:`~sensors.obsmodel.AreaInputs`).
INPUT_COLUMNS = COLUMNS[:11]


@dataclass(frozen=True)
class CalibrationTarget:
    """One object to calibrate on.

    Parameters
    ----------
    kind : str
        Its kind (a segmentation rule's kind).
    items : sequence of RenderItem
        The object and its ground (and nothing else), placed.
    known : KnownObject
        The object as the observer knows it.
    true_area : callable
        ``true_area(directions (n, 3) in the object frame) -> (n,)`` projected area, m^2.
    ground_id : int, optional
        Instance id of the ground among ``items`` (what :attr:`ViewSampling.site_tile_m`
        moves); None: no ground to move.
    """

    kind: str
    items: tuple[RenderItem, ...]
    known: KnownObject
    true_area: Callable[[np.ndarray], np.ndarray]
    ground_id: int | None = None


@dataclass(frozen=True)
class ViewSampling:
    """How calibration views are drawn (all ranges inclusive, angles in degrees at this edge).

    Parameters
    ----------
    elevation_deg : (lo, hi)
        Elevation of the camera above the object's horizontal plane, uniform.
    size_px : (lo, hi)
        Apparent bounding radius ``f_px * radius_m / range`` in pixels, log-uniform; sets the
        range.
    range_m : (lo, hi)
        Range limits applied after ``size_px``.
    off_axis : float
        Largest angle of the object's centre off the optical axis, as a fraction of the half
        height of the field of view.
    shutter_s : (lo, hi)
        Shutter, log-uniform (gain 0 dB).
    blur_fraction : float
        Fraction of views with motion blur.
    blur_px : (lo, hi)
        Blur length of those, uniform, in a uniform random direction.
    sun_elevation_deg : (lo, hi)
    ambient : (lo, hi)
    camera_height_m : (lo, hi) or None
        If given, the camera's height above the ground is drawn uniform in it and the elevation
        follows from it and the range (a ground vehicle's mast); ``elevation_deg`` is then not
        used.
    roll_deg : (lo, hi)
        Roll of the camera about its optical axis (the image's angle to the horizon): its
        magnitude uniform in (lo, hi), its sign random; (0, 0): level. It matters: a standing
        object's vertical outline that runs along a pixel column (a level camera) keeps one
        sub-pixel phase along its whole length, and the area's error is then about 1.3 times
        larger in sd than with the outline a few degrees off the columns (the cylinder at 12 mm,
        700-960 px: 0.40 % level, 0.31-0.35 % at 1-20 deg). A lateral UAV camera rolls with the
        aircraft's pitch and bank, a UGV's mast on level ground does not.
    roll_sign : {0, 1, -1}
        The roll's sign: 0 random per view, 1 or -1 that sign in every view (one camera over
        one pass: the aircraft's bank holds through an orbit).
    sun_azimuth_deg : (lo, hi)
        Azimuth of the sun (degrees clockwise from north, the ENU y axis), uniform; the default
        (0, 360) is any direction. A narrow band holds the sun where it stands in the world over
        one pass while the view's azimuth goes round.
    site_tile_m : float
        If > 0, each view moves the target's ground (:attr:`CalibrationTarget.ground_id`) east
        and north by offsets uniform in ``[0, site_tile_m)``: a random phase of the ground's
        texture under the object (the grass under the outline, which the soft area's
        background ring never sees, biases a flat object's area by ~1 % per place), so that
        the bias correction is that of a random place, not of one; 0: the ground as placed.
        Use the texture's tile (``sim.world.Ground.tile_m``).
    """

    elevation_deg: tuple[float, float] = (0.0, 75.0)
    size_px: tuple[float, float] = (7.0, 160.0)
    range_m: tuple[float, float] = (6.0, 400.0)
    off_axis: float = 0.7
    shutter_s: tuple[float, float] = (0.6e-3, 1.4e-3)
    blur_fraction: float = 0.25
    blur_px: tuple[float, float] = (0.5, 4.0)
    sun_elevation_deg: tuple[float, float] = (30.0, 70.0)
    ambient: tuple[float, float] = (0.2, 0.4)
    camera_height_m: tuple[float, float] | None = None
    roll_deg: tuple[float, float] = (0.0, 0.0)
    roll_sign: int = 0
    sun_azimuth_deg: tuple[float, float] = (0.0, 360.0)
    site_tile_m: float = 0.0

    def __post_init__(self) -> None:
        for key in ("elevation_deg", "size_px", "range_m", "shutter_s", "blur_px",
                    "sun_elevation_deg", "ambient", "camera_height_m", "roll_deg",
                    "sun_azimuth_deg"):
            if getattr(self, key) is None:
                continue
            lo, hi = getattr(self, key)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise SensorValueError(f"ViewSampling.{key}=({lo!r}, {hi!r}), expected lo <= hi")
        if not 0 <= self.blur_fraction <= 1 or not 0 <= self.off_axis < 1:
            raise SensorValueError(
                f"ViewSampling: blur_fraction={self.blur_fraction!r} (0..1), "
                f"off_axis={self.off_axis!r} (0..<1)"
            )
        if not 0 <= self.roll_deg[0] <= self.roll_deg[1] <= 90:
            raise SensorValueError(f"ViewSampling.roll_deg={self.roll_deg!r}, expected "
                                   "0 <= lo <= hi <= 90 (degrees of roll magnitude)")
        if not (math.isfinite(self.site_tile_m) and self.site_tile_m >= 0):
            raise SensorValueError(f"ViewSampling.site_tile_m={self.site_tile_m!r}, expected a "
                                   "finite length >= 0 (m)")
        if isinstance(self.roll_sign, bool) or self.roll_sign not in (-1, 0, 1):
            raise SensorValueError(f"ViewSampling.roll_sign={self.roll_sign!r}, expected 0 "
                                   "(random per view), 1 or -1")


@dataclass
class CalibrationSet:
    """Rows of calibration observations of one kind and camera (columns :data:`COLUMNS`)."""

    kind: str
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    rendered: int = 0
    """Views rendered (rows are the fusable observations among them)."""

    def __len__(self) -> int:
        return len(self.columns.get("pixel_area", ()))

    def inputs(self, i: int) -> AreaInputs:
        """The model inputs of row ``i``."""
        c = self.columns
        return AreaInputs(**{k: float(c[k][i]) for k in INPUT_COLUMNS})

    def subset(self, sel: np.ndarray) -> CalibrationSet:
        """Rows where ``sel`` (bool or index array)."""
        return CalibrationSet(self.kind, {k: v[sel] for k, v in self.columns.items()},
                              self.rendered)

    @classmethod
    def concat(cls, sets: Sequence[CalibrationSet]) -> CalibrationSet:
        """Rows of several sets of one kind."""
        if not sets:
            raise SensorValueError("CalibrationSet.concat: no sets")
        cols = {k: np.concatenate([s.columns[k] for s in sets]) for k in COLUMNS}
        return cls(sets[0].kind, cols, sum(s.rendered for s in sets))


def _uniform(rng: np.random.Generator, lo_hi: tuple[float, float], log: bool = False) -> float:
    lo, hi = lo_hi
    if log:
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


CROP_SIZES = (128, 256, 512)
CROP_GRID = 3


def crop_cameras(camera: CameraModel) -> dict[tuple[int, int, int], CameraModel]:
    """Square sub-windows of ``camera`` (same intrinsics and distortion, shifted principal point).

    Keys ``(size, column, row)``: sizes :data:`CROP_SIZES` (those that fit), placed on a
    :data:`CROP_GRID` x :data:`CROP_GRID` grid over the frame. A crop is an exact part of the
    full frame (the distortion and the pixel-area map are functions of the full frame's
    coordinates), so calibrating on crops is calibrating the camera, at a fraction of the cost.
    """
    out = {}
    for size in CROP_SIZES:
        if size > min(camera.width, camera.height):
            continue
        for ci in range(CROP_GRID):
            for ri in range(CROP_GRID):
                x0 = round(ci * (camera.width - size) / (CROP_GRID - 1))
                y0 = round(ri * (camera.height - size) / (CROP_GRID - 1))
                out[(size, ci, ri)] = camera.window(x0, y0, size, size)
    if not out:
        raise SensorValueError(
            f"camera {camera.width}x{camera.height} is smaller than the smallest calibration "
            f"crop {CROP_SIZES[0]} px"
        )
    return out


def rolled(pose: np.ndarray, roll_rad: float) -> np.ndarray:
    """(4, 4) ``pose`` turned by ``roll_rad`` about its optical axis (camera z), a copy."""
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    out = np.array(pose, dtype=np.float64)
    out[:3, :3] = out[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return out


def _rotation_z_to(q: np.ndarray) -> np.ndarray:
    """Rotation taking the unit z axis onto the unit vector ``q`` (Rodrigues)."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, q)
    c = float(q @ z)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _occluded(out, known: KnownObject, range_m: float) -> bool:
    """Whether anything but the object, the ground and the sky lies in front of the object
    within its silhouette's bounding box (grown by 3 px), by the id and depth buffers."""
    ys, xs = np.nonzero(out.ids == known.object_id)
    if xs.size == 0:
        return False
    h, w = out.ids.shape
    y0, y1 = max(0, ys.min() - 3), min(h, ys.max() + 4)
    x0, x1 = max(0, xs.min() - 3), min(w, xs.max() + 4)
    ids, depth = out.ids[y0:y1, x0:x1], out.depth[y0:y1, x0:x1]
    other = (ids != known.object_id) & (ids > 1)
    return bool(np.any(other & (depth < range_m)))


def _turned(pose: np.ndarray, centre: np.ndarray, arc_deg: float, elevation_rad: float,
            positive: bool) -> np.ndarray:
    """``pose`` turned about the vertical through ``centre`` by the azimuth that moves a view
    direction at ``elevation_rad`` by ``arc_deg`` degrees of arc (the camera's roll and the
    object's place in the frame kept)."""
    half = math.radians(arc_deg) / 2
    c = max(math.cos(elevation_rad), 1e-6)
    dphi = 2 * math.asin(min(math.sin(half) / c, 1.0)) * (1 if positive else -1)
    cz, sz = math.cos(dphi), math.sin(dphi)
    Rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    out = np.array(pose, dtype=np.float64)
    out[:3, :3] = Rz @ out[:3, :3]
    out[:3, 3] = centre + Rz @ (out[:3, 3] - centre)
    return out


def _rolled_about(pose: np.ndarray, centre: np.ndarray, angle_rad: float) -> np.ndarray:
    """``pose`` rotated by ``angle_rad`` about the ray from its eye to ``centre`` (which keeps
    its place in the image)."""
    eye = np.asarray(pose, dtype=np.float64)[:3, 3]
    k = np.asarray(centre, dtype=np.float64) - eye
    k /= np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    R = np.eye(3) + math.sin(angle_rad) * K + (1 - math.cos(angle_rad)) * (K @ K)
    out = np.array(pose, dtype=np.float64)
    out[:3, :3] = R @ out[:3, :3]
    return out


def render_views(
    target: CalibrationTarget,
    camera: CameraModel,
    n_views: int,
    rng: np.random.Generator,
    sampling: ViewSampling | None = None,
    seed: int = 0,
    ctx=None,
    draws: int = 1,
    jitter_px: float = 0.0,
    turn_deg: float = 0.0,
    reroll_deg: float = 0.0,
    sun_geometry: bool = False,
) -> CalibrationSet:
    """Render ``n_views`` random views of a target and keep its fusable observations.

    Each view is rendered into the smallest crop of the camera (:func:`crop_cameras`) that holds
    the object with a margin, the camera turned so that the object's centre falls on the crop's
    centre (so the incidence off the optical axis varies with the crop's place in the frame).
    A view with clutter in front of the object (nearer than its centre within its bounding box,
    by the id and depth buffers) is skipped: the model describes unoccluded observations;
    clutter behind or beside it stays, as in a field.

    Parameters
    ----------
    target : CalibrationTarget
    camera : CameraModel
        The full camera.
    n_views : int
    rng : numpy.random.Generator
        Draws the views and the image noise.
    sampling : ViewSampling, optional
    seed : int
        Recorded in the rows' ``seed`` column (to split fit and held-out sets).
    ctx : moderngl.Context, optional
        Shared GL context.
    draws : int
        Noise draws per rendered view: the same radiance (same geometry, light, shutter and
        blur) is exposed, segmented and measured ``draws`` times with fresh image noise. With
        ``draws > 1`` the rows gain a ``view`` column (the index of the rendered view), which
        splits each view's error into its white part (the spread across draws) and its
        systematic part (what repeats in every draw of one geometry). ``draws=1`` consumes
        the generator exactly as before.
    jitter_px : float
        With ``draws > 1``: every draw after the first also moves the camera sideways (in its
        own x and y) so that the object's image shifts by up to ``jitter_px`` pixels each way
        (uniform) and renders again; the view direction changes by ``jitter_px / f_px`` rad at
        most. What still repeats is the part of the error that survives a new sub-pixel phase
        of the outline, as from one frame of a pass to the next. 0: the same radiance.
    turn_deg : float
        With ``draws > 1``: every draw after the first also turns the whole camera (pose, roll
        and place in the frame kept) about the vertical through the object's centre, by the
        azimuth that moves the view direction by ``turn_deg`` degrees of arc at the view's
        elevation, either way at random (the sun and the ground stay): what two views that far
        apart on one pass share. 0: no turn.
    reroll_deg : float
        With ``draws > 1``: every draw after the first also rolls the camera about its ray to
        the object's centre by an angle uniform in ``+-reroll_deg`` degrees (the object stays
        at its place in the frame, the outline meets the pixel grid at another angle), as an
        aircraft's attitude wanders between two visits of one direction. 0: no roll.
    sun_geometry : bool
        Also record where the sun stood for each row: ``sun_elevation_rad`` and
        ``sun_rel_azimuth_rad``, the azimuth of the view direction (object to camera, in ENU)
        less the sun's, wrapped to [-pi, pi) (0: the sun behind the camera, the lit side seen).
        Nothing else changes (the generator is drawn as without it).

    Returns
    -------
    CalibrationSet
    """
    sp = sampling or ViewSampling()
    if n_views < 0:
        raise SensorValueError(f"n_views={n_views!r}, expected >= 0")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise SensorValueError(f"draws={draws!r}, expected an integer >= 1")
    if not (math.isfinite(jitter_px) and 0.0 <= jitter_px <= 50.0):
        raise SensorValueError(f"jitter_px={jitter_px!r}, expected 0 <= jitter_px <= 50 pixels")
    if not (math.isfinite(turn_deg) and 0.0 <= turn_deg <= 45.0):
        raise SensorValueError(f"turn_deg={turn_deg!r}, expected 0 <= turn_deg <= 45 degrees")
    if not (math.isfinite(reroll_deg) and 0.0 <= reroll_deg <= 45.0):
        raise SensorValueError(f"reroll_deg={reroll_deg!r}, expected 0 <= reroll_deg <= 45 "
                               "degrees")
    crops = crop_cameras(camera)
    sizes = sorted({k[0] for k in crops})
    model = AreaModel.identity(camera, (target.kind,))
    ko = target.known
    centre = np.asarray(ko.centre_enu)
    R_obj = np.asarray(ko.object_to_enu)[:3, :3]
    if sp.site_tile_m > 0 and target.ground_id is None:
        raise SensorValueError(f"render_views: sampling.site_tile_m={sp.site_tile_m!r} moves the "
                               f"ground, but the {target.kind!r} target has no ground_id")
    scene = Scene(list(target.items), ctx=ctx)
    ground_pose = next((np.asarray(it.object_to_enu, dtype=np.float64) for it in target.items
                        if it.instance_id == target.ground_id), None)
    rows: dict[str, list[float]] = {k: [] for k in COLUMNS}
    if draws > 1:
        rows["view"] = []
    if sun_geometry:
        rows["sun_elevation_rad"], rows["sun_rel_azimuth_rad"] = [], []
    try:
        for view in range(n_views):
            el = math.radians(_uniform(rng, sp.elevation_deg))
            az = rng.uniform(0, 2 * math.pi)
            size = _uniform(rng, sp.size_px, log=True)
            rng_m = min(max(camera.f_px * ko.radius_m / size, sp.range_m[0]), sp.range_m[1])
            if sp.camera_height_m is not None:
                dz = _uniform(rng, sp.camera_height_m) - float(centre[2])
                el = math.asin(min(max(dz / rng_m, -0.95), 0.95))
            size = camera.f_px * ko.radius_m / rng_m
            fit = [s for s in sizes if s >= 2.5 * size + 24] or sizes[-1:]
            key = (fit[0], int(rng.integers(CROP_GRID)), int(rng.integers(CROP_GRID)))
            cam = crops[key]
            d_obj = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                              math.sin(el)])
            eye = centre + rng_m * (R_obj @ d_obj)
            pose = look_at(eye, centre)
            if sp.roll_deg[1] > 0:
                roll = math.radians(_uniform(rng, sp.roll_deg))
                flip = rng.uniform() < 0.5  # drawn in every case: the same stream
                sign = sp.roll_sign or (1 if flip else -1)
                pose = rolled(pose, sign * roll)
            # turn the camera so that the centre lies on the ray through the crop's centre
            q = np.array([(0.5 * (cam.width - 1) - cam.cx) / cam.fx,
                          (0.5 * (cam.height - 1) - cam.cy) / cam.fy, 1.0])
            q /= np.linalg.norm(q)
            pose[:3, :3] = pose[:3, :3] @ _rotation_z_to(q).T
            s_el = math.radians(_uniform(rng, sp.sun_elevation_deg))
            s_az = rng.uniform(math.radians(sp.sun_azimuth_deg[0]),
                               math.radians(sp.sun_azimuth_deg[1]))
            amb = _uniform(rng, sp.ambient)
            scene.lighting = Lighting(
                sun_direction_enu=(math.cos(s_el) * math.sin(s_az),
                                   math.cos(s_el) * math.cos(s_az), math.sin(s_el)),
                sun=1.0 - amb, ambient=amb)
            settings = CameraSettings(shutter_s=_uniform(rng, sp.shutter_s, log=True))
            if sp.site_tile_m > 0:  # drawn only then: the stream is as before without it
                shifted = ground_pose.copy()
                shifted[:2, 3] += rng.uniform(0.0, sp.site_tile_m, 2)
                scene.set_pose(target.ground_id, shifted)
            blur = 0.0
            out = scene.render(pose, cam)
            if _occluded(out, ko, rng_m):
                continue  # clutter in front of the object: not what the model describes
            radiance = out.rgb
            streak = None
            if rng.uniform() < sp.blur_fraction:
                blur = _uniform(rng, sp.blur_px)
                ang = rng.uniform(0, 2 * math.pi)
                streak = (blur * math.cos(ang), blur * math.sin(ang))
                radiance = motion_blur(radiance, streak)
            seg = Segmenter(cam, rules_for_exposure(relative_exposure(settings)))
            for k_draw in range(draws):
                p_draw = pose
                if k_draw and turn_deg > 0:  # the camera turned round the object's vertical
                    p_draw = _turned(pose, centre, turn_deg, el, rng.uniform() < 0.5)
                if k_draw and reroll_deg > 0:  # rolled about the ray to the object
                    p_draw = _rolled_about(p_draw, centre,
                                           math.radians(rng.uniform(-reroll_deg, reroll_deg)))
                if k_draw and jitter_px > 0:  # the camera moved sideways by a few pixels
                    p_draw = np.array(p_draw, dtype=np.float64)
                    shift = rng.uniform(-jitter_px, jitter_px, 2) * rng_m / cam.fx
                    p_draw[:3, 3] += p_draw[:3, :3] @ np.array([shift[0], shift[1], 0.0])
                if k_draw and (jitter_px > 0 or turn_deg > 0 or reroll_deg > 0):
                    radiance = scene.render(p_draw, cam).rgb
                    if streak is not None:
                        radiance = motion_blur(radiance, streak)
                rgb = demosaic(expose(radiance, settings, rng))
                fo = associate(seg.segment(rgb), [ko], p_draw, cam, t_trigger=0.0,
                               area_model=model, blur_px=blur,
                               exposure=relative_exposure(settings),
                               light=scene.lighting.level_light,
                               sun_enu=scene.lighting.sun_direction_enu)
                for ob in fo.observations:
                    if not ob.fusable or ob.inputs is None:
                        continue
                    x = ob.inputs
                    for k in INPUT_COLUMNS:
                        rows[k].append(getattr(x, k))
                    rows["true_area_m2"].append(float(target.true_area(ob.direction[None])[0]))
                    rows["elevation_rad"].append(ob.azimuth_elevation[1])
                    rows["seed"].append(seed)
                    if draws > 1:
                        rows["view"].append(view)
                    if sun_geometry:
                        v = R_obj @ ob.direction  # object to camera, ENU
                        rel = math.atan2(v[0], v[1]) - s_az  # both clockwise from north
                        rows["sun_elevation_rad"].append(s_el)
                        rows["sun_rel_azimuth_rad"].append((rel + math.pi) % (2 * math.pi)
                                                           - math.pi)
    finally:
        scene.release()
    cols = {k: np.asarray(v, dtype=np.float64) for k, v in rows.items()}
    return CalibrationSet(target.kind, cols, n_views)


# ---------------------------------------------------------------------------- fit
_VAR_TERMS = ("var_edge_px2", "var_noise_px2", "var_read_px2", "var_blur_px2", "var_area_px2",
              "shift_px", "rel")
#: Restarts of the optimiser from its own optimum (:func:`fit_kind`), and the gain in
#: ``-log L`` below which it stops.
RESTARTS = 8
RESTART_TOL = 0.05
#: Terms that only the scene's light and sun identify (their value 0: the model without them).
_LIGHT_TERMS = ("edge_loss_per_dark_px", "edge_loss_per_sun1_px", "edge_loss_per_sun2_px",
                "light_power")
#: The sun's inputs and the spread (range) of each that frees its band term.
_SUN_TERMS = {"sun_cos1": "edge_loss_per_sun1_px", "sun_cos2": "edge_loss_per_sun2_px"}
_SUN_SPREAD = 0.2
#: The sun's band terms' size power (:attr:`sensors.obsmodel.KindParams.sun_size_power`) the fit
#: uses. 0.5: refitted on the calibration rows (``benchmarks/bench_sun_scaling.py``), held-out
#: ``-log L`` is lower at 0.5 than at 0 or 1, and the held-out mean by the view's azimuth from
#: the sun's is flat in every third of pixel area only at 0.5 (README, fidelity section).
SUN_SIZE_POWER = 0.5
#: Quantiles of the fit set's log pixel area where the area and variance corrections have knots.
#: Nine, denser at the large end: with five (0.02, 0.25, 0.5, 0.75, 0.98) the held-out means
#: of the UAV cameras' 8th-10th deciles alternated by +-0.3-0.6 (the bias bends between the 75
#: and 98 % knots: the nearest views), in the fit set too.
KNOT_QUANTILES = (0.02, 0.15, 0.3, 0.45, 0.6, 0.75, 0.85, 0.93, 0.98)
#: Ridge (prior standard deviations) on the knot corrections: relative area, log variance.
KNOT_PRIOR_SD = (0.03, 0.7)


def _params_of(theta: np.ndarray, free: Sequence[str], fixed: dict,
               knots: tuple[float, ...], validate: bool = True) -> KindParams:
    vals = dict(zip(free, theta, strict=True))
    out = {k: float(vals.get(k, 0.0))
           for k in ("edge_loss_px", "edge_loss_per_blur_px", "edge_loss_per_dark_px",
                     "edge_loss_per_sun1_px", "edge_loss_per_sun2_px", "perspective_m2",
                     "hidden_top_m2")}
    out["near_fraction"] = float(vals.get("near_fraction", 1.0))
    out["light_power"] = float(vals.get("light_power", 0.0))
    for k in _VAR_TERMS:
        out[k] = float(math.exp(vals[k])) if k in vals else 0.0
    out["rel"] = min(out["rel"], 1.0)
    if knots:
        out["knots_log_px"] = knots
        out["area_corr"] = tuple(float(vals[f"area_corr_{i}"]) for i in range(len(knots)))
        out["log_var_corr"] = tuple(float(vals[f"log_var_corr_{i}"]) for i in range(len(knots)))
    if not validate:  # inside the optimiser: the bounds keep every value valid
        return KindParams.model_construct(**out, **fixed)
    return KindParams(**out, **fixed)


def model_columns(cs: CalibrationSet) -> dict[str, np.ndarray]:
    """The model's input columns of a set (:func:`sensors.obsmodel.predict_arrays`):
    :data:`INPUT_COLUMNS`."""
    return {k: cs.columns[k] for k in INPUT_COLUMNS}


def in_domain(model: AreaModel, cs: CalibrationSet) -> np.ndarray:
    """(n,) bool: the rows inside the model's domain for the set's kind."""
    p = model.params(cs.kind)
    return domain_mask(cs.columns["pixel_area"], cs.columns["perimeter_px"], p.min_pixel_area,
                       p.min_width_px)


def fit_kind(model: AreaModel, cs: CalibrationSet, clip_sigma: float = 6.0,
             min_pixel_area: float = 0.0, min_width_px: float = 0.0,
             knots: bool = True, sun_size_power: float = SUN_SIZE_POWER
             ) -> tuple[KindParams, dict]:
    """Maximum-likelihood parameters of one kind (module notes).

    Parameters
    ----------
    model : AreaModel
        Supplies the geometry (camera focal length); its parameters are not used.
    cs : CalibrationSet
        Rows to fit (at least 20).
    clip_sigma : float
        Rows beyond this many sigma after the first fit are left out of the second.
    min_pixel_area, min_width_px : float
        The model's domain (rows outside it are not fitted; stored in the parameters).
    knots : bool
        Fit the piecewise-linear area and log-variance corrections in log pixel area (knots at
        :data:`KNOT_QUANTILES` of the fit set, with the ridge :data:`KNOT_PRIOR_SD`); False:
        the physical terms only.
    sun_size_power : float
        How the sun's band terms scale with the perimeter (held, not fitted; stored as 0 where
        neither sun term is fitted).

    Returns
    -------
    params : KindParams
    report : dict
        ``n``, ``n_clipped``, ``free`` (fitted terms), ``neg_log_likelihood``.
    """
    from scipy.optimize import minimize

    fixed = {"min_pixel_area": float(min_pixel_area), "min_width_px": float(min_width_px)}
    n_all = len(cs)
    c = cs.columns
    cs = cs.subset(domain_mask(c["pixel_area"], c["perimeter_px"], min_pixel_area, min_width_px))
    if len(cs) < 20:
        raise SensorValueError(
            f"calibration of {cs.kind!r}: {len(cs)} usable observations in the domain, need >= 20"
        )
    cols = model_columns(cs)
    truth = cs.columns["true_area_m2"]
    f_px = model.camera.focal_length_px
    A, P, b, e = cols["pixel_area"], cols["perimeter_px"], cols["blur_px"], cols["exposure"]
    light = cols["light"]
    free = ["edge_loss_px", "perspective_m2", "var_edge_px2", "var_area_px2", "shift_px", "rel"]
    if np.count_nonzero(b > 0) >= 10:
        free[1:1] = ["edge_loss_per_blur_px"]
        free.append("var_blur_px2")
    if np.ptp(1.0 / light) > 0.1:
        free.insert(free.index("perspective_m2"), "edge_loss_per_dark_px")
    for col, term in _SUN_TERMS.items():
        if np.ptp(cols[col]) > _SUN_SPREAD:
            free.insert(free.index("perspective_m2"), term)
    if set(_SUN_TERMS.values()) & set(free):
        fixed["sun_size_power"] = float(sun_size_power)
    spread = np.ptp(np.log(e * light))  # of the effective exposure (light_power 1)
    if spread > 0.2:
        free.append("var_noise_px2")
    if spread > 0.5:
        free.append("var_read_px2")
    if np.ptp(np.log(light)) > 0.1:
        free.append("light_power")
    if np.count_nonzero(cols["top_sin"] > 0.005) >= 10:
        free.append("hidden_top_m2")
    knot_x: tuple[float, ...] = ()
    if knots:
        q = np.quantile(np.log(A), KNOT_QUANTILES)
        if np.all(np.diff(q) > 1e-3):
            knot_x = tuple(float(v) for v in q)
            free += [f"area_corr_{i}" for i in range(len(knot_x))]
            free += [f"log_var_corr_{i}" for i in range(len(knot_x))]
    # start: the band width from the median residual, the variance from its spread
    p0 = KindParams(edge_loss_px=0.0, var_edge_px2=1.0)
    pred0, _ = predict_arrays(p0, f_px, cols)
    s_px = pred0 / np.maximum(A, 1e-9)
    t0 = (truth - 0.0) / s_px
    edge = (t0 - A) / np.maximum(P, 1.0)
    beta0 = float(np.median(edge))
    res0 = t0 - A - beta0 * P
    mad2 = float(np.median(res0**2 / np.maximum(P, 1.0)))
    start = {"edge_loss_px": beta0, "edge_loss_per_blur_px": 0.0, "edge_loss_per_dark_px": 0.0,
             "perspective_m2": 0.0,
             "hidden_top_m2": 1.0, "near_fraction": 1.0, "light_power": 0.0,
             "var_edge_px2": math.log(max(0.5 * mad2, 1e-4)),
             "var_noise_px2": math.log(max(0.2 * mad2, 1e-4)),
             "var_read_px2": math.log(max(0.05 * mad2, 1e-4)),
             "var_blur_px2": math.log(max(0.1 * mad2, 1e-4)),
             "var_area_px2": math.log(1e-4), "shift_px": math.log(0.01),
             "rel": math.log(0.005)}
    guess = dict(start)  # the first guesses, before any warm start
    light_terms = [k for k in free if k in _LIGHT_TERMS]
    if light_terms:
        # the model without the light is the light's terms at 0: fit it first and start there,
        # so that the fit with them is never a worse optimum than the one without
        blind = CalibrationSet(cs.kind, {**cs.columns, "light": np.ones(len(cs)),
                                         **{k: np.zeros(len(cs)) for k in _SUN_TERMS}},
                               cs.rendered)
        pw, _ = fit_kind(model, blind, clip_sigma, min_pixel_area, min_width_px, knots)
        start.update({k: getattr(pw, k) for k in start if k not in _VAR_TERMS})
        start.update({k: math.log(max(getattr(pw, k), 1e-13)) for k in _VAR_TERMS})
        start.update(dict.fromkeys(light_terms, 0.0))
        if knot_x:
            start.update({f"area_corr_{i}": v for i, v in enumerate(pw.area_corr)})
            start.update({f"log_var_corr_{i}": v for i, v in enumerate(pw.log_var_corr)})
    theta0 = np.array([start.get(k, 0.0) for k in free])
    special = {"perspective_m2": (-100.0, 100.0), "near_fraction": (0.0, 2.0),
               "light_power": (0.0, 4.0),
               "rel": (-30.0, 0.0), "hidden_top_m2": (0.0, 100.0)}

    def bound(k: str) -> tuple[float, float]:
        if k.startswith("edge"):
            return (-5.0, 5.0)
        if k.startswith("area_corr"):
            return (-0.5, 0.5)
        if k.startswith("log_var_corr"):
            return (-5.0, 5.0)
        return special.get(k, (-30.0, 3.0))

    bounds = [bound(k) for k in free]
    ridge = np.array([1.0 / KNOT_PRIOR_SD[0] ** 2 if k.startswith("area_corr") else
                      1.0 / KNOT_PRIOR_SD[1] ** 2 if k.startswith("log_var_corr") else 0.0
                      for k in free])

    def nll(theta: np.ndarray, sel: np.ndarray) -> float:
        p = _params_of(theta, free, fixed, knot_x, validate=False)
        pred, var = predict_arrays(p, f_px, {k: v[sel] for k, v in cols.items()})
        var = np.maximum(var, 1e-300)
        res = pred - truth[sel]
        return 0.5 * float(np.sum(res * res / var + np.log(var))) \
            + 0.5 * float(np.sum(ridge * theta * theta))

    starts = [theta0]
    if light_terms and "light_power" in free:
        # at the light-blind optimum the noise terms may be ~0, where light_power has no
        # gradient: start also from light_power 1 with the noise terms at their first guesses
        alt = dict(zip(free, theta0, strict=True))
        alt["light_power"] = 1.0
        for k in ("var_noise_px2", "var_read_px2"):
            if k in alt:
                alt[k] = max(alt[k], guess[k])
        starts.append(np.array([alt[k] for k in free]))

    def optimise(theta: np.ndarray, keep: np.ndarray):
        best = None
        for method in ("L-BFGS-B", "Powell") if len(free) <= 12 else ("L-BFGS-B",):
            r = minimize(nll, theta, args=(keep,), method=method, bounds=bounds)
            if best is None or r.fun < best.fun:
                best = r
        # L-BFGS-B stops on a flat stretch of this many-term likelihood: restart it from its
        # own optimum until a restart gains less than RESTART_TOL
        for _ in range(RESTARTS):
            r = minimize(nll, best.x, args=(keep,), method="L-BFGS-B", bounds=bounds)
            gain = best.fun - r.fun
            if gain > 0:
                best = r
            if gain < RESTART_TOL:
                break
        return best

    keep = np.ones(len(cs), bool)
    n_clip = 0
    for _ in range(3):
        best = min((optimise(t0, keep) for t0 in starts), key=lambda r: r.fun)
        starts = [best.x]  # the clipped refits start from the best optimum
        theta = best.x
        pred, var = predict_arrays(_params_of(theta, free, fixed, knot_x), f_px, cols)
        z = (pred - truth) / np.sqrt(var)
        new_keep = np.abs(z) <= clip_sigma
        n_clip = int(np.count_nonzero(~new_keep))
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    p = _params_of(theta, free, fixed, knot_x)
    return p, {"n": len(cs), "n_outside_domain": n_all - len(cs), "n_clipped": n_clip,
               "free": free,
               "neg_log_likelihood": float(nll(theta, keep))}


def zscores(model: AreaModel, cs: CalibrationSet) -> np.ndarray:
    """(n,) ``(predicted area - truth) / sigma`` of every row under ``model``."""
    pred, var = model.predict(cs.kind, model_columns(cs))
    return (pred - cs.columns["true_area_m2"]) / np.sqrt(var)


def zscore_bins(z: np.ndarray, pixel_area: np.ndarray, bins: int = 10,
                sd_range: tuple[float, float] = (0.85, 1.2), mean_tol: float = 0.2) -> list[dict]:
    """Standardised residuals per quantile bin of pixel area.

    Parameters
    ----------
    z, pixel_area : (n,) float
        Each observation's standardised residual and pixel area.
    bins : int
    sd_range, mean_tol
        The target a bin must meet (``ok``): sd within ``sd_range``, mean within ``+-mean_tol``.

    Returns
    -------
    list of dict
        Per bin: ``pixel_area`` [lo, hi], ``n``, ``mean``, ``sd`` (NaN with fewer than 2),
        ``ok`` and ``p_ok`` (:func:`honest_p_ok`: how often an honest bin of that ``n`` is
        ok).
    """
    z = np.asarray(z, dtype=np.float64)
    A = np.asarray(pixel_area, dtype=np.float64)
    edges = np.quantile(A, np.linspace(0, 1, bins + 1))
    which = np.clip(np.searchsorted(edges, A, side="right") - 1, 0, bins - 1)
    rows = []
    for k in range(bins):
        zk = z[which == k]
        m, s = (float(np.mean(zk)), float(np.std(zk, ddof=1))) if zk.size > 1 else (math.nan,) * 2
        rows.append({"pixel_area": [float(edges[k]), float(edges[k + 1])], "n": int(zk.size),
                     "mean": m, "sd": s,
                     "ok": bool(sd_range[0] <= s <= sd_range[1] and abs(m) <= mean_tol),
                     "p_ok": honest_p_ok(int(zk.size), sd_range, mean_tol)})
    return rows


def honest_p_ok(n: int, sd_range: tuple[float, float] = (0.85, 1.2),
                mean_tol: float = 0.2) -> float:
    """Probability that ``n`` independent standard normal residuals (an honest model's) have a
    sample sd within ``sd_range`` and a mean within ``+-mean_tol``.

    The sample mean (``N(0, 1/n)``) and variance (``chi2_{n-1} / (n - 1)``) of normal draws
    are independent, so the probability is the product of the two; NaN for ``n < 2``.
    """
    from scipy import stats

    if n < 2:
        return math.nan
    p_mean = 2.0 * stats.norm.cdf(mean_tol * math.sqrt(n)) - 1.0
    lo, hi = ((n - 1) * v * v for v in sd_range)
    p_sd = stats.chi2.cdf(hi, n - 1) - stats.chi2.cdf(lo, n - 1)
    return float(p_mean * p_sd)


def bins_ok_reference(p_ok: Sequence[float]) -> dict:
    """What an honest model's count of ok bins would be, from each bin's ``p_ok``.

    Returns
    -------
    dict
        ``expected`` (the sum of ``p_ok``) and ``range`` [lo, hi], the central 95 % interval
        of the count (Poisson-binomial: the bins' outcomes independent); bins with NaN
        ``p_ok`` (fewer than 2 residuals) are left out.
    """
    p = np.asarray([v for v in p_ok if math.isfinite(v)], dtype=np.float64)
    pmf = np.ones(1)
    for pk in p:  # the count's distribution, one bin at a time
        pmf = np.convolve(pmf, [1.0 - pk, pk])
    cdf = np.cumsum(pmf)
    lo = int(np.searchsorted(cdf, 0.025))
    hi = int(np.searchsorted(cdf, 0.975))
    return {"expected": float(p.sum()), "range": [lo, min(hi, p.size)]}


def zscore_table(model: AreaModel, cs: CalibrationSet, bins: int = 10,
                 sd_range: tuple[float, float] = (0.85, 1.2), mean_tol: float = 0.2) -> dict:
    """Standardised residuals of a set, overall and per quantile bin of pixel area.

    Returns
    -------
    dict
        ``n``, ``sd``, ``mean``, ``rel_rmse`` (of area), ``bins`` (list of dicts with
        ``pixel_area`` [lo, hi], ``n``, ``mean``, ``sd``, ``ok``, ``p_ok``), ``ok`` (every bin
        within ``sd_range`` and ``+-mean_tol``), ``bins_ok`` (how many are) and
        ``bins_ok_honest`` (:func:`bins_ok_reference`: how many an honest model would get);
        ``n_outside_domain`` rows are left out.
    """
    n_all = len(cs)
    cs = cs.subset(in_domain(model, cs))
    z = zscores(model, cs)
    rows = zscore_bins(z, cs.columns["pixel_area"], bins, sd_range, mean_tol)
    pred, _ = model.predict(cs.kind, model_columns(cs))
    t = cs.columns["true_area_m2"]
    return {"n": len(cs), "n_outside_domain": n_all - len(cs),
            "sd": float(np.std(z, ddof=1)), "mean": float(np.mean(z)),
            "rel_rmse": float(np.sqrt(np.mean(((pred - t) / t) ** 2))),
            "bins": rows, "ok": all(r["ok"] for r in rows),
            "bins_ok": sum(r["ok"] for r in rows),
            "bins_ok_honest": bins_ok_reference([r["p_ok"] for r in rows])}
