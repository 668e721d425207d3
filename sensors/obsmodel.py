"""The metric-area observation model of one camera, with parameters from a calibration file.

Like a navlie measurement model, :class:`AreaModel` maps the measured inputs of one observation
(:class:`AreaInputs`: the blob's pixel area ``A`` and outer perimeter ``P``, the range ``r`` to
the object's centre, the incidence ``theta`` of the ray off the optical axis, the motion blur
``b``, the relative exposure ``e`` and the scene's light ``L`` on level ground; and the view's
geometry: its near side, hidden top and where the sun stands from it) to the predicted
metric area and its derivatives
(:meth:`AreaModel.evaluate`), and to the variance of one observation
(:meth:`AreaModel.covariance`). Per object kind ``k`` (parameters :class:`KindParams`):

* geometry: ``s = (r / f)^2 cos(theta)^3 max(1 - near_fraction n / r, 0.5)``, the metric area
  of one ideal pinhole pixel at the object (``f`` the focal length in pixels, ``n`` the near-side
  distance of :class:`sensors.observe.KnownObject` along the view, see :mod:`sensors.observe`;
  ``near_fraction`` the calibrated share of the first-order near-field magnification);
* bias: segmentation loses a band of the outline, ``beta = edge_loss_px + edge_loss_per_blur_px *
  b + edge_loss_per_dark_px * (1 / L - 1) + (edge_loss_per_sun1_px * s1 + edge_loss_per_sun2_px *
  s2) (P_ref / P)^w`` pixels wide (the segmentation's value thresholds follow the camera's
  exposure, not the scene's light, so under a lower sun every surface sits nearer them; ``s1 = h
  cos d`` and ``s2 = h cos 2d`` (:func:`sun_view_terms`), ``h`` the cosine of the sun's elevation
  and ``d`` the azimuth of the view direction less the sun's, 0 with the sun behind the camera: a
  low sun lights one side of a standing object and leaves the other in shade (the renderer casts
  no shadows), and how much of each side the view sees against the grass depends on where the
  camera stands from the sun; ``w = sun_size_power``, ``P_ref`` :data:`SUN_REF_PERIMETER_PX`: with
  ``w = 0.5`` the sun's share of the area error falls as the boundary noise's sd ``sqrt(P)`` does,
  which is what the calibration renders show), and the pinhole rule misses the second-order
  perspective of an object of finite size (``perspective_m2 / r^2``), so ``area = s (A + beta P)
  (1 + perspective_m2 / r^2)``: the band is a fixed width in *pixels*, hence a larger fraction of
  the area the fewer pixels the object covers;
* variance: ``var = s^2 [P (var_edge + var_noise / x + var_read / x^2 + var_blur b) + var_area a
  + (shift P)^2 + (rel a)^2] exp(v(ln A))`` with ``a = (A + beta P) (1 + c(ln A))`` and the
  effective exposure ``x = e L^q`` (``q = light_power``): independent coverage errors along
  the boundary (quantisation, demosaic; image noise over the outline's contrast, which grows
  with ``x``: shot noise, whose variance grows as the signal, gives ``1 / x``, the read noise
  and the 8-bit steps ``1 / x^2``; blur), coverage errors inside it; ``q`` would be 1 were the
  soft area's noise set by the contrast on level ground, and is fitted per kind (0 in files
  before the light; weakly identified, the soft area's noise being small beside the boundary's
  fixed terms: the shipped calibrations find 0-0.01 for most kinds, near 1 for a few), a
  common shift of the whole outline, and a relative
  model error (3-D perspective, self-shadowing, parts missed by the colour rules), with the
  bracket times ``(1 + perspective_m2 / r^2)^2``;
* hidden top: seen from below its top (``near_m > 0``) at elevation ``e > 0`` a standing object
  hides its top face, which the orthographic truth counts as ``top_area sin(e)``; the model adds
  ``hidden_top_m2 * top_sin`` (``top_sin = sin(e)`` for such views, else 0), a calibrated area
  (about ``pi r^2`` for the cylinder's lid);
* flexible shape in pixel area: the corrected pixel area is multiplied by ``1 + c(ln A)`` and the
  variance by ``exp(v(ln A))``, ``c`` and ``v`` piecewise linear between ``knots_log_px`` (flat
  outside; empty: no correction), and the variance has an area term ``var_area_px2 A`` (coverage
  errors inside the blob: holes, parts of the vehicle);
* domain: the calibration holds for blobs of at least ``min_pixel_area`` pixels and a mean width
  ``2 A / P`` of at least ``min_width_px`` (:meth:`AreaModel.in_domain`); smaller or thinner blobs
  (an object a few pixels across, a flat square seen edge-on) lose parts to the morphological
  opening in ways no smooth model follows, and are not fused;
* pass bias (optional, :class:`PassBias`, :meth:`AreaModel.pass_bias_sd`): the sd of a relative
  bias common to one (object, vehicle) pair's observations over a pass, measured in calibration
  scenes; it is not part of one observation's variance above. Where the file has its size law
  (:class:`PassBiasSize`) the sd depends on the pass's pixel area ``A``:
  ``s(A)^2 = floor^2 + s_ref^2 (A_ref / A)^p`` (``A`` clipped to the measured passes' range): a
  bias from a band of fixed pixel width round the outline (the grass under a square's outline)
  is a larger share of a small blob;
* direction share (optional, :class:`DirectionShare`, :meth:`AreaModel.direction_frac`): the
  share ``frac`` of one view's variance that every view from the same direction repeats (the
  pattern or the parts at the outline), measured in calibration passes; part of one
  observation's variance above, but not independent between views from one direction.

The parameters of each camera come from ``assets/calibration/`` (written by ``angprof
calibrate``, fitted on renders against the analytic areas); the file format is documented in the
README and validated on load (:meth:`AreaModel.load`).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from sensors.camera import CameraModel, CameraSettings
from sensors.errors import SensorValueError

__all__ = [
    "FORMAT",
    "GEOMETRY",
    "INPUTS",
    "REFERENCE_EXPOSURE_S",
    "SUN_REF_PERIMETER_PX",
    "AreaInputs",
    "AreaModel",
    "DirectionShare",
    "KindParams",
    "PassBias",
    "PassBiasSize",
    "check_sun_direction",
    "predict_arrays",
    "relative_exposure",
    "sun_relative_azimuth_deg",
    "sun_view_terms",
]

FORMAT = "angprof-area-model"
VERSION = 1
#: Names of the inputs, in the order of :meth:`AreaModel.evaluate`'s derivatives.
INPUTS = ("pixel_area", "perimeter_px", "range_m", "incidence_rad", "blur_px", "exposure",
          "light")
#: Fields of :class:`AreaInputs` that describe the view's geometry, known without error and not
#: differentiated (:meth:`AreaModel.evaluate`).
GEOMETRY = ("near_m", "top_sin", "sun_cos1", "sun_cos2")
#: Exposure (shutter times linear gain) of relative exposure 1.
REFERENCE_EXPOSURE_S = 1.0e-3
#: Perimeter (px) at which the sun's band terms have their stated width
#: (:attr:`KindParams.sun_size_power`).
SUN_REF_PERIMETER_PX = 100.0


def relative_exposure(settings: CameraSettings, exposure_s: float | None = None) -> float:
    """Shutter (or the actual exposure) times the linear gain, over :data:`REFERENCE_EXPOSURE_S`."""
    t = settings.shutter_s if exposure_s is None else float(exposure_s)
    return t * settings.gain_linear / REFERENCE_EXPOSURE_S


@dataclass(frozen=True)
class AreaInputs:
    """Measured inputs of one area observation.

    Parameters
    ----------
    pixel_area : float
        Soft area of the blob, ideal pinhole pixels (>= 0).
    perimeter_px : float
        Outer boundary length, pixels (>= 0).
    range_m : float
        Camera centre to object centre, m (> 0).
    incidence_rad : float
        Angle between the optical axis and the ray to the object's centre, rad, in [0, pi/2).
    blur_px : float
        Length of the motion blur in the exposure, pixels (>= 0).
    exposure : float
        Relative exposure (:func:`relative_exposure`, > 0).
    near_m : float
        Near-side distance of the silhouette's edges along the view (geometry, not
        differentiated), m, in [0, range_m).
    top_sin : float
        ``sin(elevation)`` of a view from below the object's top at elevation above 0 (its top
        face hidden), else 0 (geometry, not differentiated), in [0, 1].
    light : float
        The scene's light on level ground (:attr:`sensors.render.Lighting.level_light`, > 0;
        1: an overhead sun with ``ambient + sun = 1``).
    sun_cos1, sun_cos2 : float
        Where the sun stands from the view (:func:`sun_view_terms`; geometry, not
        differentiated), each in [-1, 1]; 0: an overhead sun.
    """

    pixel_area: float
    perimeter_px: float
    range_m: float
    incidence_rad: float = 0.0
    blur_px: float = 0.0
    exposure: float = 1.0
    near_m: float = 0.0
    top_sin: float = 0.0
    light: float = 1.0
    sun_cos1: float = 0.0
    sun_cos2: float = 0.0

    def __post_init__(self) -> None:
        checks = (
            ("pixel_area", self.pixel_area >= 0), ("perimeter_px", self.perimeter_px >= 0),
            ("range_m", self.range_m > 0),
            ("incidence_rad", 0 <= self.incidence_rad < math.pi / 2),
            ("blur_px", self.blur_px >= 0), ("exposure", self.exposure > 0),
            ("light", self.light > 0),
            ("near_m", 0 <= self.near_m < self.range_m),
            ("top_sin", 0 <= self.top_sin <= 1),
            ("sun_cos1", -1 <= self.sun_cos1 <= 1), ("sun_cos2", -1 <= self.sun_cos2 <= 1),
        )
        for key, ok in checks:
            v = getattr(self, key)
            if not (math.isfinite(v) and ok):
                raise SensorValueError(f"AreaInputs.{key}={v!r} is out of its domain (see docs)")

    def vector(self) -> np.ndarray:
        """(7,) the inputs in :data:`INPUTS` order."""
        return np.array([getattr(self, k) for k in INPUTS], dtype=np.float64)

    def replace(self, **values: float) -> AreaInputs:
        """A copy with some inputs changed."""
        d = {k: getattr(self, k) for k in (*INPUTS, *GEOMETRY)}  # every field
        d.update(values)
        return AreaInputs(**d)


def check_sun_direction(context: str, sun_enu) -> tuple[float, float, float]:
    """``sun_enu`` as a tuple, or :class:`SensorValueError` naming ``context`` and the value
    unless it is a finite non-zero 3-vector (the direction towards the sun, ENU)."""
    v = np.asarray(sun_enu, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.any(v):
        raise SensorValueError(f"{context}: sun_enu={sun_enu!r}, expected a finite non-zero "
                               "3-vector (the direction towards the sun, ENU)")
    return float(v[0]), float(v[1]), float(v[2])


def sun_view_terms(sun_enu, view_enu) -> tuple[float, float]:
    """Where the sun stands from a view: ``(h cos d, h cos 2d)``.

    Parameters
    ----------
    sun_enu : (3,) float
        Direction towards the sun, ENU (any length;
        :attr:`sensors.render.Lighting.sun_direction_enu`).
    view_enu : (3,) float
        Direction from the object to the camera, ENU (any length).

    Returns
    -------
    sun_cos1, sun_cos2 : float
        ``h`` is the horizontal part of the unit sun direction (the cosine of its elevation) and
        ``d`` the azimuth of the view less the sun's (0: the sun behind the camera, pi: the
        camera facing the sun). Both 0 for an overhead sun or a view from straight above, where
        ``d`` is undefined.
    """
    s = np.asarray(sun_enu, dtype=np.float64)
    v = np.asarray(view_enu, dtype=np.float64)
    ns = math.sqrt(float(s @ s))
    sx, sy = float(s[0]) / ns, float(s[1]) / ns
    vx, vy = float(v[0]), float(v[1])
    h, hv = math.hypot(sx, sy), math.hypot(vx, vy)
    if h < 1e-12 or hv < 1e-9 * math.sqrt(float(v @ v)):
        return 0.0, 0.0
    cos_d = min(max((sx * vx + sy * vy) / (h * hv), -1.0), 1.0)
    return h * cos_d, h * (2.0 * cos_d * cos_d - 1.0)


def sun_relative_azimuth_deg(sun_cos1, sun_cos2) -> np.ndarray:
    """``|d|`` (deg, 0..180), the view's azimuth less the sun's, back from the two sun terms
    ``h cos d`` and ``h cos 2d`` (:func:`sun_view_terms`).

    ``h`` solves ``h^2 + s2 h - 2 s1^2 = 0`` (from ``cos 2d = 2 cos^2 d - 1``); where ``h`` is 0
    (an overhead sun, a view from straight above) ``|d|`` is 0.

    Parameters
    ----------
    sun_cos1, sun_cos2 : (n,) float

    Returns
    -------
    (n,) float
    """
    s1, s2 = np.asarray(sun_cos1, dtype=np.float64), np.asarray(sun_cos2, dtype=np.float64)
    h = 0.5 * (-s2 + np.sqrt(s2 * s2 + 8.0 * s1 * s1))
    cos_d = np.where(h > 1e-12, s1 / np.maximum(h, 1e-12), 1.0)
    return np.degrees(np.arccos(np.clip(cos_d, -1.0, 1.0)))


def domain_mask(pixel_area, perimeter_px, min_pixel_area: float, min_width_px: float):
    """The calibration's domain (module notes): blobs of at least ``min_pixel_area`` pixels and a
    mean width ``2 A / P`` of at least ``min_width_px``; scalars (bool) or arrays (bool array)."""
    return (pixel_area >= min_pixel_area) & (2.0 * pixel_area >= min_width_px * perimeter_px)


class PassBiasSize(BaseModel):
    """How a kind's pass-bias sd depends on the pass's pixel area ``A`` (module notes).

    ``s(A)^2 = sd_floor_rel^2 + sd_ref_rel^2 (ref_px / A)^power`` with ``A`` clipped to
    ``range_px``, fitted by maximum likelihood to the simulated passes' mean residuals, each pass
    at its median pixel area (:func:`sim.calibrate.fit_pass_bias_size`).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    ref_px: float = Field(gt=0.0)
    """Reference pixel area of ``sd_ref_rel``."""
    sd_ref_rel: float = Field(ge=0.0, le=1.0)
    """The size-dependent part's sd at ``ref_px`` (a fraction of the area)."""
    sd_floor_rel: float = Field(ge=0.0, le=1.0)
    """The part that does not depend on the size."""
    power: float = Field(ge=0.0, le=4.0)
    """How fast the variance of the size-dependent part falls with the pixel area."""
    range_px: tuple[float, float]
    """Smallest and largest median pixel area of the passes fitted (the law is flat outside)."""

    @model_validator(mode="after")
    def _range(self) -> PassBiasSize:
        lo, hi = self.range_px
        if not (0.0 < lo <= hi):
            raise ValueError(f"range_px {list(self.range_px)}: expected 0 < low <= high")
        return self

    def sd(self, pixel_area):
        """``s(A)`` (float, or an array of the shape of ``pixel_area``)."""
        a = np.clip(np.asarray(pixel_area, dtype=np.float64), *self.range_px)
        s = np.sqrt(self.sd_floor_rel**2 + self.sd_ref_rel**2 * (self.ref_px / a) ** self.power)
        return float(s) if s.ndim == 0 else s


class PassBias(BaseModel):
    """The pass-level relative bias of one kind, measured in calibration scenes.

    Over one pass a vehicle sees an object from one operating point (range, elevation, roll,
    sun) while the azimuth goes round; the model's residual there does not average out over
    the pass's frames. ``sd_rel`` is the RMS, about zero, of the mean relative residual of
    many such simulated passes less its white part (``angprof calibrate --pass-bias``,
    :func:`sim.calibrate.measure_pass_bias`): the standard deviation of a ``consider`` bias
    ``b ~ N(0, sd_rel^2)`` of the area, one per (object, vehicle).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    sd_rel: float = Field(ge=0.0, le=1.0)
    """Standard deviation of the pass's relative bias (a fraction of the area)."""
    sd_rel_se: float = Field(ge=0.0)
    """Its standard error (bootstrap over the instances)."""
    mean_rel: float = Field(ge=-1.0, le=1.0)
    """Mean of the passes' mean relative residuals."""
    instances: int = Field(ge=2)
    """Simulated passes (each with at least 4 views inside the domain)."""
    views_per_instance: int = Field(ge=4)
    """Views rendered per pass."""
    seed: int = Field(ge=0)
    """Seed of the measurement."""
    attempts: int = Field(ge=2)
    """Passes drawn (those with fewer than 4 views inside the domain are not counted)."""
    site_tile_m: float = Field(default=0.0, ge=0.0)
    """Side of the square (m, east and north) in which each pass's site was drawn at random: the
    ground texture's tile, so that the passes sample the grass under the outline; 0 (files
    before it): every pass at the calibration site."""
    size: PassBiasSize | None = None
    """The sd's dependence on the pixel area (:class:`PassBiasSize`); None (files before it, or
    too few passes to fit it): ``sd_rel`` at every size."""


class DirectionShare(BaseModel):
    """The share of one kind's view variance that repeats whenever the object is seen again from
    the same direction, measured in calibration passes.

    Within one simulated pass (one operating point, the azimuth free, as
    :class:`PassBias`) each view is rendered twice, the second time with the camera moved
    sideways so that the image shifts by up to ``jitter_px`` pixels (a new sub-pixel phase of
    the outline and fresh image noise, the direction unchanged to ``jitter_px / f`` rad). With
    ``z`` each render's residual over its calibrated sd, the views' two-render means scatter
    about their pass's mean by ``frac + frame_frac / 2`` and the two renders of a view differ by
    ``2 frame_frac`` in variance (:func:`sim.calibrate.direction_share_statistic`): ``frac`` is
    what one direction keeps in every frame that sees it (the printed pattern or the vehicle's
    parts at the outline), ``frame_frac`` what changes from frame to frame, the pass's own
    bias (:class:`PassBias`) apart. A fusion that considers it (``fusion.direction_bias``)
    takes each view's error as ``sqrt(frac R_i)`` times a unit field over the profile's nodes.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    frac: float = Field(ge=0.0, le=1.0)
    """Share of the calibrated view variance a direction keeps (clipped to 0 .. 1)."""
    frac_se: float = Field(ge=0.0)
    """Its standard error (bootstrap over the passes)."""
    frame_frac: float = Field(ge=0.0)
    """Share of the calibrated view variance that changes from frame to frame."""
    passes: int = Field(ge=2)
    """Simulated passes counted (each with at least 4 views rendered twice inside the domain)."""
    views_per_pass: int = Field(ge=4)
    """Views rendered per pass (twice each)."""
    jitter_px: float = Field(gt=0.0, le=50.0)
    """Largest image shift of the second render, pixels each way."""
    turn_deg: float = Field(default=0.0, ge=0.0, le=45.0)
    """Arc by which the second render's view direction was turned (0: the same direction;
    > 0: ``frac`` is what two views that far apart share)."""
    reroll_deg: float = Field(default=0.0, ge=0.0, le=45.0)
    """Largest roll of the second render about the ray to the object (0: none)."""
    seed: int = Field(ge=0)
    """Seed of the measurement."""


class KindParams(BaseModel):
    """Fitted parameters of one object kind (see the module notes for the model)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    edge_loss_px: float = Field(ge=-5.0, le=5.0)
    """Width of the outline band lost (> 0) or gained (< 0) by segmentation, pixels."""
    edge_loss_per_blur_px: float = Field(default=0.0, ge=-5.0, le=5.0)
    """Extra band width per pixel of motion blur."""
    edge_loss_per_dark_px: float = Field(default=0.0, ge=-5.0, le=5.0)
    """Extra band width per unit of ``1 / light - 1`` (a dimmer scene under the same
    exposure)."""
    edge_loss_per_sun1_px: float = Field(default=0.0, ge=-5.0, le=5.0)
    """Extra band width per unit of ``sun_cos1 = h cos d`` (:func:`sun_view_terms`)."""
    edge_loss_per_sun2_px: float = Field(default=0.0, ge=-5.0, le=5.0)
    """Extra band width per unit of ``sun_cos2 = h cos 2d``."""
    sun_size_power: float = Field(default=0.0, ge=0.0, le=2.0)
    """The sun's two band terms are multiplied by ``(SUN_REF_PERIMETER_PX / P)^sun_size_power``
    (``P`` the perimeter, at least 1 px): 0, a fixed width in pixels (files before it)."""
    var_edge_px2: float = Field(ge=0.0)
    """Variance per boundary pixel at any exposure, px^2 per px."""
    var_noise_px2: float = Field(default=0.0, ge=0.0)
    """Variance per boundary pixel at effective exposure 1 that scales as ``1 / x``."""
    var_read_px2: float = Field(default=0.0, ge=0.0)
    """Variance per boundary pixel at effective exposure 1 that scales as ``1 / x^2``."""
    light_power: float = Field(default=0.0, ge=0.0, le=4.0)
    """How the outline's contrast follows the scene's light: the effective exposure is
    ``x = e L^light_power`` (1: as level ground's; 0, files before the light: not at all)."""
    var_blur_px2: float = Field(default=0.0, ge=0.0)
    """Variance per boundary pixel per pixel of blur."""
    shift_px: float = Field(default=0.0, ge=0.0)
    """Standard deviation of a common shift of the whole outline, pixels."""
    rel: float = Field(default=0.0, ge=0.0, le=1.0)
    """Relative model error (standard deviation as a fraction of the corrected pixel area)."""
    near_fraction: float = Field(default=1.0, ge=0.0, le=2.0)
    """Share of the first-order near-field correction ``1 - near / range`` applied."""
    perspective_m2: float = Field(default=0.0, ge=-100.0, le=100.0)
    """Second-order perspective: the area is multiplied by ``1 + perspective_m2 / range^2``."""
    hidden_top_m2: float = Field(default=0.0, ge=0.0, le=100.0)
    """Top-face area hidden from a camera below the object's top (added as ``* top_sin``)."""
    var_area_px2: float = Field(default=0.0, ge=0.0)
    """Variance per pixel of (corrected) area, px^2 per px^2."""
    knots_log_px: tuple[float, ...] = ()
    """Knots of the pixel-area corrections, ``ln`` of the pixel area, strictly ascending."""
    area_corr: tuple[float, ...] = ()
    """Relative area correction ``c`` at the knots (each in -0.5 .. 0.5)."""
    log_var_corr: tuple[float, ...] = ()
    """Log-variance correction ``v`` at the knots (each in -5 .. 5)."""
    min_pixel_area: float = Field(default=0.0, ge=0.0)
    """Smallest blob (pixels) the calibration holds for."""
    min_width_px: float = Field(default=0.0, ge=0.0)
    """Smallest mean width ``2 A / P`` (pixels) the calibration holds for."""
    pass_bias: PassBias | None = None
    """The pass-level relative bias (:class:`PassBias`); None: not measured."""
    direction: DirectionShare | None = None
    """The share of the view variance one direction keeps (:class:`DirectionShare`); None: not
    measured."""

    @field_validator("*")
    @classmethod
    def _finite(cls, v):
        if v is None or isinstance(v, BaseModel):  # pass_bias, direction validate themselves
            return v
        vals = v if isinstance(v, tuple) else (v,)
        for x in vals:
            if not math.isfinite(x):
                raise ValueError(f"value {x!r} is not finite")
        return v

    @model_validator(mode="after")
    def _knots(self) -> KindParams:
        k = self.knots_log_px
        if any(b <= a for a, b in itertools.pairwise(k)):
            raise ValueError(f"knots_log_px {list(k)} are not strictly ascending")
        for name, lim in (("area_corr", 0.5), ("log_var_corr", 5.0)):
            v = getattr(self, name)
            if v and len(v) != len(k):
                raise ValueError(f"{name} has {len(v)} values for {len(k)} knots_log_px")
            if any(abs(x) > lim for x in v):
                raise ValueError(f"{name} {list(v)}: each value expected within +-{lim}")
        return self

    def corrections(self, log_a: np.ndarray, derivative: bool = True
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``c(ln A)``, ``dc / d ln A`` (zeros unless ``derivative``) and ``v(ln A)``
        (piecewise linear, flat outside)."""
        x = np.asarray(log_a, dtype=np.float64)
        k = np.asarray(self.knots_log_px, dtype=np.float64)
        zero = np.zeros_like(x)
        if k.size == 0:
            return zero, zero, zero
        c = np.interp(x, k, self.area_corr) if self.area_corr else zero
        v = np.interp(x, k, self.log_var_corr) if self.log_var_corr else zero
        dc = zero
        if derivative and self.area_corr and k.size > 1:
            slopes = np.diff(self.area_corr) / np.diff(k)
            i = np.clip(np.searchsorted(k, x, side="right") - 1, 0, k.size - 2)
            dc = np.where((x > k[0]) & (x < k[-1]), slopes[i], 0.0)
        return c, dc, v


class CameraRecord(BaseModel):
    """The camera a calibration file belongs to."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    focal_length_mm: float = Field(gt=0)
    focal_length_px: float = Field(gt=0)
    width: int = Field(gt=0)
    height: int = Field(gt=0)

    @classmethod
    def of(cls, camera: CameraModel) -> CameraRecord:
        """The record of ``camera``."""
        return cls(name=camera.name, focal_length_mm=round(camera.focal_length_m * 1e3, 6),
                   focal_length_px=camera.f_px, width=camera.width, height=camera.height)


class CalibrationFile(BaseModel):
    """Schema of an area-model calibration file (JSON)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format: str
    version: int
    camera: CameraRecord
    kinds: dict[str, KindParams] = Field(min_length=1)
    diagnostics: dict = Field(default_factory=dict)

    @field_validator("format")
    @classmethod
    def _format(cls, v: str) -> str:
        if v != FORMAT:
            raise ValueError(f"format {v!r}, expected {FORMAT!r}")
        return v

    @field_validator("version")
    @classmethod
    def _version(cls, v: int) -> int:
        if v != VERSION:
            raise ValueError(f"version {v!r}, expected {VERSION}")
        return v


class AreaModel:
    """Metric-area observation model of one camera (see the module notes).

    Parameters
    ----------
    camera : CameraRecord
        Which camera the parameters belong to (focal length in pixels used by the geometry).
    kinds : dict of str -> KindParams
    diagnostics : dict, optional
        The calibration's fit report (kept with the file).
    """

    def __init__(self, camera: CameraRecord, kinds: dict[str, KindParams],
                 diagnostics: dict | None = None) -> None:
        self.camera = camera
        self.kinds = dict(kinds)
        self.diagnostics = dict(diagnostics or {})

    @classmethod
    def identity(cls, camera: CameraModel, kinds: tuple[str, ...]) -> AreaModel:
        """The *uncalibrated* model: no bias correction, a unit variance per boundary pixel.

        Only for producing a calibration set (:mod:`sensors.calibration`), whose rows keep the
        raw inputs; never for fusion.
        """
        p = KindParams(edge_loss_px=0.0, var_edge_px2=1.0)
        return cls(CameraRecord.of(camera), dict.fromkeys(kinds, p), {"uncalibrated": True})

    # ------------------------------------------------------------------ files
    @classmethod
    def load(cls, path: str | Path) -> AreaModel:
        """Read and validate a calibration file; errors name the file and the key."""
        p = Path(path)
        try:
            raw = json.loads(p.read_text())
        except OSError as exc:
            raise SensorValueError(f"{p}: cannot read the area calibration: {exc}") from exc
        except json.JSONDecodeError as exc:
            raise SensorValueError(f"{p}: not valid JSON: {exc}") from exc
        try:
            f = CalibrationFile.model_validate(raw)
        except ValidationError as exc:
            e = exc.errors()[0]
            where = ".".join(str(x) for x in e["loc"]) or "<top level>"
            got = e.get("input")
            got_s = repr(got) if not isinstance(got, dict) else "an object"
            raise SensorValueError(
                f"{p}: {where}: {e['msg']} (got {got_s}); {len(exc.errors())} problem(s) in all"
            ) from exc
        return cls(f.camera, f.kinds, f.diagnostics)

    def to_dict(self) -> dict:
        """The calibration file's JSON object."""
        return {"format": FORMAT, "version": VERSION, "camera": self.camera.model_dump(),
                "kinds": {k: p.model_dump(exclude_none=True)
                          for k, p in sorted(self.kinds.items())},
                "diagnostics": self.diagnostics}

    def save(self, path: str | Path) -> None:
        """Write the calibration file (JSON, indented)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1, sort_keys=False) + "\n")

    def check_camera(self, camera: CameraModel) -> None:
        """Raise unless ``camera`` is the one this model was calibrated for (name and focal
        length in pixels; a sub-window of it is the same camera)."""
        c = self.camera
        if camera.name != c.name or not math.isclose(camera.f_px, c.focal_length_px,
                                                     rel_tol=1e-3):
            raise SensorValueError(
                f"area model of camera {c.name} {c.focal_length_mm:g} mm ({c.width}x{c.height},"
                f" f = {c.focal_length_px:.1f} px) used with camera {camera.name} "
                f"{camera.width}x{camera.height}, f = {camera.f_px:.1f} px; calibrate that camera"
            )

    def params(self, kind: str) -> KindParams:
        """Parameters of ``kind``; an error names the kinds the file holds."""
        try:
            return self.kinds[kind]
        except KeyError:
            raise SensorValueError(
                f"area model of {self.camera.name} {self.camera.focal_length_mm:g} mm has no "
                f"kind {kind!r}, only {sorted(self.kinds)}"
            ) from None

    def direction_frac(self, kind: str) -> float:
        """The share of ``kind``'s view variance that repeats from one direction
        (``kinds.<kind>.direction.frac``, :class:`DirectionShare`); 0.0 where the file has not
        measured it. Unknown kinds raise as :meth:`params`."""
        d = self.params(kind).direction
        return 0.0 if d is None else float(d.frac)

    def pass_bias_sd(self, kind: str, pixel_area=None):
        """Standard deviation of the pass-level relative bias of ``kind``.

        Parameters
        ----------
        kind : str
            An object kind the file holds (else the error of :meth:`params`).
        pixel_area : float or (m,) array_like of float, optional
            Pixel areas (each finite and > 0): the sd at each size where the file has the size
            law (:class:`PassBiasSize`). None: the figure over every size, ``sd_rel``.

        Returns
        -------
        float or (m,) ndarray
            The sd of a bias common to one (object, vehicle) pair's observations, as a fraction
            of the area (``kinds.<kind>.pass_bias``: its size law, else ``sd_rel`` at every
            size), of the shape of ``pixel_area`` (a float for None or a scalar); 0.0 where the
            file has no pass bias for the kind (not measured).

        Raises
        ------
        SensorValueError
            A ``pixel_area`` not a finite number > 0 (the first bad index and value named).
        """
        pb = self.params(kind).pass_bias
        if pixel_area is None:
            return 0.0 if pb is None else float(pb.sd_rel)
        if isinstance(pixel_area, (bool, str)):
            raise SensorValueError(f"pass_bias_sd({kind!r}): pixel_area={pixel_area!r}, expected "
                                   "finite numbers > 0 or None")
        try:
            a = np.asarray(pixel_area, dtype=np.float64)
        except (TypeError, ValueError):
            raise SensorValueError(f"pass_bias_sd({kind!r}): pixel_area={pixel_area!r}, expected "
                                   "finite numbers > 0 or None") from None
        bad = ~(np.isfinite(a) & (a > 0))
        if bad.any():
            at = "" if a.ndim == 0 else f"[{int(np.flatnonzero(bad.ravel())[0])}]"
            val = a.ravel()[np.flatnonzero(bad.ravel())[0]]
            raise SensorValueError(f"pass_bias_sd({kind!r}): pixel_area{at}={float(val)!r}, "
                                   "expected finite numbers > 0 or None")
        if pb is None:
            s = np.zeros_like(a)
        elif pb.size is None:
            s = np.full_like(a, pb.sd_rel)
        else:
            s = np.asarray(pb.size.sd(a))
        return float(s) if a.ndim == 0 else s

    # ------------------------------------------------------------------ model
    def scale(self, x: AreaInputs, near_fraction: float = 1.0) -> tuple[float, float, float]:
        """Metric area of one pixel at the object, and its derivatives by range and incidence."""
        f = self.camera.focal_length_px
        c = math.cos(x.incidence_rad)
        base = (x.range_m / f) ** 2 * c**3
        n = near_fraction * x.near_m
        nf = 1.0 - n / x.range_m
        if nf > 0.5:
            s = base * nf
            ds_dr = base * (2.0 / x.range_m * nf + n / x.range_m**2)
        else:
            s = base * 0.5
            ds_dr = s * 2.0 / x.range_m
        ds_dth = -3.0 * math.tan(x.incidence_rad) * s
        return s, ds_dr, ds_dth

    def in_domain(self, kind: str, x: AreaInputs) -> bool:
        """True if the blob is large and wide enough for the calibration (module notes)."""
        p = self.params(kind)
        return bool(domain_mask(x.pixel_area, x.perimeter_px, p.min_pixel_area, p.min_width_px))

    def evaluate(self, kind: str, x: AreaInputs) -> tuple[float, np.ndarray]:
        """Predicted (bias-corrected) metric area and its derivatives.

        Returns
        -------
        area_m2 : float
        jacobian : (7,) float
            d area / d input, in :data:`INPUTS` order (exposure: 0, the bias does not depend
            on it; light: through the band's ``edge_loss_per_dark_px``).
        """
        p = self.params(kind)
        s, ds_dr, ds_dth = self.scale(x, p.near_fraction)
        r = x.range_m
        g = 1.0 + p.perspective_m2 / r**2
        dg_dr = -2.0 * p.perspective_m2 / r**3
        sun = float(_sun_band(p, x.sun_cos1, x.sun_cos2, x.perimeter_px))
        beta = float(_band(p, x.blur_px, x.light, sun))
        # d (beta P) / dP: the sun's share falls as P^-sun_size_power above 1 px
        dbp_dP = beta - (p.sun_size_power * sun if x.perimeter_px > 1.0 else 0.0)
        raw = x.pixel_area + beta * x.perimeter_px
        la = math.log(max(x.pixel_area, 1e-9))
        c, dc, _ = (float(v[0]) for v in p.corrections(np.array([la])))
        hidden = p.hidden_top_m2 * x.top_sin
        if raw > 0:
            a_px = raw * (1.0 + c)
            da_dA = (1.0 + c) + raw * dc / max(x.pixel_area, 1e-9)
            sg = s * g * (1.0 + c)
            jac = np.array([s * g * da_dA, sg * dbp_dP, (ds_dr * g + s * dg_dr) * a_px,
                            ds_dth * g * a_px, sg * p.edge_loss_per_blur_px * x.perimeter_px,
                            0.0, -sg * p.edge_loss_per_dark_px * x.perimeter_px / x.light**2])
        else:
            a_px = 0.0
            jac = np.zeros(len(INPUTS))
        return float(s * g * a_px + hidden), jac

    def covariance(self, kind: str, x: AreaInputs) -> float:
        """Variance of one observation's metric area, m^4."""
        p = self.params(kind)
        s, _, _ = self.scale(x, p.near_fraction)
        g = 1.0 + p.perspective_m2 / x.range_m**2
        return (s * g) ** 2 * self.variance_px(p, x)

    def predict(self, kind: str, columns: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Areas and variances of many observations at once (no derivatives).

        Parameters
        ----------
        kind : str
        columns : dict of str -> (m,) float
            The :class:`AreaInputs` fields by name (``top_sin`` may be missing: 0).

        Returns
        -------
        area_m2, variance_m4 : (m,) float
            As :meth:`evaluate` and :meth:`covariance` give them one by one.
        """
        return predict_arrays(self.params(kind), self.camera.focal_length_px, columns)

    def predicted_variance(self, kind: str, area_m2: np.ndarray, range_m: np.ndarray,
                           perimeter_shape: float = 4.0, exposure: float = 1.0,
                           light: float = 1.0) -> np.ndarray:
        """Variance (m^4) of observations of true areas ``area_m2`` seen at ``range_m`` on the
        optical axis (planning: no blob exists yet).

        The blob's pixel area is the true area over the pixel footprint ``(range / f)^2``, its
        boundary ``perimeter_shape * sqrt(pixel area)`` (4: a square; a disc gives 3.5), no blur
        and no perspective, and an overhead sun's band (the sun's terms change the variance
        only through the band's share of the area); otherwise exactly :meth:`covariance`.

        Parameters
        ----------
        kind : str
        area_m2, range_m : (m,) float
        perimeter_shape : float
        exposure : float
            Relative exposure (:func:`relative_exposure`).
        light : float
            The scene's light on level ground (:attr:`sensors.render.Lighting.level_light`).

        Returns
        -------
        (m,) float
        """
        p, s, a_px, P = self._predicted_blob(kind, area_m2, range_m, perimeter_shape)
        b, lt = np.zeros_like(a_px), np.full_like(a_px, light)
        return s**2 * _variance_px(p, a_px, P, b, np.full_like(a_px, exposure), lt,
                                   _band(p, b, lt, 0.0))

    def predicted_in_domain(self, kind: str, area_m2: np.ndarray, range_m: np.ndarray,
                            perimeter_shape: float = 4.0) -> np.ndarray:
        """Whether observations of true areas ``area_m2`` seen at ``range_m`` would be inside
        the calibration's domain (:meth:`in_domain`, hence fused), with the blob of
        :meth:`predicted_variance` (pixel area ``area / (range / f)^2``, boundary
        ``perimeter_shape * sqrt(pixel area)``).

        Returns
        -------
        (m,) bool
        """
        p, _, a_px, P = self._predicted_blob(kind, area_m2, range_m, perimeter_shape)
        return domain_mask(a_px, P, p.min_pixel_area, p.min_width_px)

    def _predicted_blob(self, kind: str, area_m2: np.ndarray, range_m: np.ndarray,
                        perimeter_shape: float
                        ) -> tuple[KindParams, np.ndarray, np.ndarray, np.ndarray]:
        """The kind's parameters, and of predicted blobs the pixel footprint ``s`` (m^2 per
        pixel), the pixel area (>= 1) and the boundary ``perimeter_shape * sqrt(pixel area)``."""
        p = self.params(kind)
        r = np.asarray(range_m, dtype=np.float64)
        s = (r / self.camera.focal_length_px) ** 2 * (1.0 + p.perspective_m2 / r**2)
        a_px = np.maximum(np.asarray(area_m2, dtype=np.float64) / s, 1.0)
        return p, s, a_px, perimeter_shape * np.sqrt(a_px)

    @staticmethod
    def variance_px(p: KindParams, x: AreaInputs) -> float:
        """Variance in ideal pixels squared (the bracket of the module notes)."""
        one = np.ones(1)
        sun = _sun_band(p, x.sun_cos1, x.sun_cos2, x.perimeter_px)
        beta = _band(p, x.blur_px, x.light, sun) * one
        return float(_variance_px(p, x.pixel_area * one, x.perimeter_px * one,
                                  x.blur_px * one, x.exposure * one, x.light * one, beta)[0])


def _band(p: KindParams, b, light, sun):
    """Width of the outline band lost, pixels (module notes), at blur ``b``, light ``L`` and the
    sun's share ``sun`` (:func:`_sun_band`)."""
    dark = 1.0 / light - 1.0
    return p.edge_loss_px + p.edge_loss_per_blur_px * b + p.edge_loss_per_dark_px * dark + sun


def _sun_band(p: KindParams, sun1, sun2, P):
    """The sun's share of :func:`_band`, pixels, at the sun's terms ``s1, s2``
    (:func:`sun_view_terms`) and perimeter ``P``."""
    k = p.edge_loss_per_sun1_px * sun1 + p.edge_loss_per_sun2_px * sun2
    if p.sun_size_power == 0.0:
        return k
    return k * (SUN_REF_PERIMETER_PX / np.maximum(P, 1.0)) ** p.sun_size_power


def _variance_px(p: KindParams, A: np.ndarray, P: np.ndarray, b: np.ndarray,
                 e: np.ndarray, light: np.ndarray, beta: np.ndarray,
                 cv: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(m,) variance in ideal pixels squared of blobs of pixel area ``A``, perimeter ``P``
    at blur ``b``, exposure ``e``, light ``light`` and band width ``beta`` (:func:`_band`;
    ``cv``: the corrections ``c, v`` at ``ln A`` if already computed)."""
    if cv is None:
        c, _, v = p.corrections(np.log(np.maximum(A, 1e-9)), derivative=False)
    else:
        c, v = cv
    a = np.maximum(A + beta * P, 0.0) * (1.0 + c)
    x = e * light**p.light_power
    per_edge = p.var_edge_px2 + p.var_noise_px2 / x + p.var_read_px2 / x**2 + p.var_blur_px2 * b
    return (P * per_edge + p.var_area_px2 * a + (p.shift_px * P) ** 2 + (p.rel * a) ** 2) \
        * np.exp(v)


def predict_arrays(p: KindParams, focal_length_px: float, columns: dict[str, np.ndarray]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :meth:`AreaModel.evaluate` (area only) and :meth:`AreaModel.covariance`.

    Parameters
    ----------
    p : KindParams
    focal_length_px : float
    columns : dict of str -> (m,) float
        ``pixel_area``, ``perimeter_px``, ``range_m``, ``incidence_rad``, ``blur_px``,
        ``exposure``, ``light``, ``near_m``, ``sun_cos1``, ``sun_cos2`` and optionally ``top_sin``
        (absent: 0).

    Returns
    -------
    area_m2, variance_m4 : (m,) float
    """
    A = np.asarray(columns["pixel_area"], dtype=np.float64)
    P = np.asarray(columns["perimeter_px"], dtype=np.float64)
    r = np.asarray(columns["range_m"], dtype=np.float64)
    b = np.asarray(columns["blur_px"], dtype=np.float64)
    e = np.asarray(columns["exposure"], dtype=np.float64)
    near = np.asarray(columns["near_m"], dtype=np.float64)
    top = np.asarray(columns.get("top_sin", np.zeros_like(A)), dtype=np.float64)
    light = np.asarray(columns["light"], dtype=np.float64)
    sun1 = np.asarray(columns["sun_cos1"], dtype=np.float64)
    sun2 = np.asarray(columns["sun_cos2"], dtype=np.float64)
    base = (r / focal_length_px) ** 2 * np.cos(np.asarray(columns["incidence_rad"])) ** 3
    s = base * np.maximum(1.0 - p.near_fraction * near / r, 0.5)
    sg = s * (1.0 + p.perspective_m2 / r**2)
    beta = _band(p, b, light, _sun_band(p, sun1, sun2, P))
    c, _, v = p.corrections(np.log(np.maximum(A, 1e-9)), derivative=False)
    a_px = np.maximum(A + beta * P, 0.0) * (1.0 + c)
    return (sg * a_px + p.hidden_top_m2 * top,
            sg**2 * _variance_px(p, A, P, b, e, light, beta, (c, v)))


def find_model(directory: str | Path, camera: CameraModel) -> AreaModel:
    """The area model in ``directory`` (files ``area_*.json``) calibrated for ``camera``.

    Raises
    ------
    SensorValueError
        If none matches (the message lists the cameras the directory holds).
    """
    d = Path(directory)
    seen = []
    for p in sorted(d.glob("area_*.json")):
        m = AreaModel.load(p)
        c = m.camera
        seen.append(f"{p.name} ({c.name} {c.width}x{c.height} f = {c.focal_length_px:.1f} px)")
        if c.name == camera.name and math.isclose(camera.f_px, c.focal_length_px, rel_tol=1e-3):
            return m
    raise SensorValueError(
        f"no area calibration for camera {camera.name} {camera.width}x{camera.height} "
        f"f = {camera.f_px:.1f} px ({camera.focal_length_m * 1e3:.3g} mm) in {d}; found "
        f"{seen or 'none'}; run `angprof calibrate` for it"
    )
