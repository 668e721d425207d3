"""Segmentation of demosaiced frames into object blobs (OpenCV only; never the id buffer).

Per object kind a :class:`KindRule` gives

* a hard detection rule: thresholds in OpenCV HSV (H 0..179, S and V 0..255), a morphological
  closing, connected components (8-connected) and a minimum size;
* a linear colour feature ``F = w . (R, G, B)`` with high contrast between the object and the
  ground, used for a sub-pixel *soft area*.

Soft area (linear mixing model)
-------------------------------
Around each blob (a band of 2 px beyond the hard mask) the fraction of each pixel covered by the
object is estimated as ``alpha = (F - b) / (o - b)``, clipped to [-0.5, 1.5]. ``b`` is the
*local* background: the mean of ``F`` over the ring 3..6 px outside the blob (excluding other
detected objects) weighted by a Gaussian of :data:`BACKGROUND_SIGMA_PX` about the pixel
(normalised convolution; the whole ring's mean where no ring pixel is near). ``o`` is the local
mean of ``F`` over the blob's interior (the mask eroded by 1 px, 2 px for a kind whose mask grows
by hysteresis; 7 x 7 window; the blob's median where no interior is near). Interior pixels
count 1. Because the renderer, the demosaic and ``F`` are
linear, the sum of ``alpha`` is an unbiased estimate of the covered area even at a few pixels
per side, as far as ``b`` is the background under the band. Each pixel's contribution is
weighted by the distortion's pixel-area map (:meth:`CameraModel.pixel_area_weights`), giving the
area in ideal pinhole pixels. The blob's *hard mask* for comparisons is ``alpha >= 0.5``.

Why local, and why the vehicle too: a ring round a vehicle seen from a UGV's mast holds sky
above the roof and grass below, and is pushed out of the gaps between the wheels that the band
fills, so its one mean is not the background of the band: +1.3 % over 12 azimuths
(``tests/sensors/test_segment_soft.py``), +2.4 % in strong_wind's UGV views at a 30 deg sun,
against -0.5 % and +0.2 % with the local background. The vehicle's feature is the green channel
(its paint, glass, tyres and trim are all darker in green than the pasture). The hard pixel
count it had before gave an edge pixel to the object while its *colour* still passed the rule,
i.e. above a covered fraction set by the brightness of the paint against the grass, which the
sun's elevation sets (vertical panels against the lit ground): -2.2 % of the true pixel area at
a 30 deg sun and -7.1 % at 70 deg (8 mm, 250 m, 0.5 ms, strong_wind's views), so the area
model, calibrated over suns of 30-70 deg, was +2.7 % off in strong_wind's runs (40 deg sun). The
soft area there is -0.6 % and +0.7 %, with 2.5 times less scatter from view to view (0.9 %
against 2.2 %).

Why the square grows: its rule's value threshold (135 DN at the default exposure) is what a
white square reaches under a low sun, so noise lifted a ragged subset of its pixels over it and
the soft area, which looks only 2 px beyond the mask, lost up to 10 % (calibration views at z
down to -40, 1 % of them). Pixels that pass the rule down to 115 DN now join where they connect to
those above 135 (hysteresis), and the mask holds the whole square from a few seeds.

Why a vehicle's part may be foreign: a grey shed or a water tank behind the vehicle is neutral
and dark parts of trees are dark, and where they touch the vehicle in the image the reach used
to cut them and join the piece within it (+9 to +21 sigma, 2 % of the 6 mm UGV calibration
views). A part that goes on beyond the reach is now another object's: the blob touches another
and is not fused. The reach grows with the vehicle's image (``dark_adjunct_rel``), so that a near
vehicle's own trim stays within it.

What the local background cannot remove is the texture under the band itself (within 2 px of
the outline, which the ring never sees): on the field's grass it gives a flat 1 m square seen
from ~190 m at 12 mm a bias of sd ~1.5 % per place (the same in every view of a pass, and
the same again 4 m away, the texture's tile).

The default rules (:func:`default_rules`) match the field's materials at the default exposure
(``CameraSettings()``: a sunlit white square at ~186 DN); for other exposures pass
``white_level_dn`` (e.g. from :func:`sensors.isp.expected_dn`) and the value thresholds scale.
:func:`rules_for_exposure` gives the rules of a relative exposure (shutter x linear gain / 1 ms,
:func:`sensors.obsmodel.relative_exposure`): the DN of every surface, hence every value
threshold, is proportional to it (the camera chain and the calibration segment with these).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numba
import numpy as np

from sensors.camera import CameraModel
from sensors.errors import SensorValueError

__all__ = ["BACKGROUND_SIGMA_PX", "WHITE_LEVEL_DN", "Blob", "KindRule", "Segmenter",
           "default_rules", "rules_for_exposure"]

#: DN of a sunlit white square at relative exposure 1 (1 ms at 0 dB, ``CameraSettings()``).
WHITE_LEVEL_DN = 186.0
#: Width (Gaussian sigma, px) of the local background estimate of the soft area (module notes).
BACKGROUND_SIGMA_PX = 2.0


@dataclass(frozen=True)
class KindRule:
    """Detection rule and area feature for one object kind.

    Parameters
    ----------
    kind : str
        Object kind name ("square", "cylinder", "vehicle", ...).
    hue_ranges : tuple of (int, int)
        Inclusive OpenCV hue intervals (0..179); empty means any hue.
    s_min, s_max, v_min, v_max : int
        Inclusive saturation / value bounds (0..255).
    close_px : int
        Side of the square closing kernel (0: none).
    open_px : int
        Side of the square opening kernel applied first (removes thin demosaic colour fringes).
    min_area_px : int
        Smallest blob kept (hard pixels).
    feature : (3,) float or None
        Weights of the linear feature ``F = w . (R, G, B)``; None: the soft area is the hard
        pixel count (weighted for distortion; no default rule has it).
    dark_adjunct_v : int
        If > 0, *part* pixels connected to the colour mask within ``dark_adjunct_px`` of it are
        added to it (the vehicle's glass, tyres and grey trim next to its paint): dark pixels
        (``V <= dark_adjunct_v``) and, if ``neutral_chroma_rel > 0``, neutral ones (module
        notes); 0 disables.
    dark_adjunct_px : int
        Reach of the adjunct, pixels (at least).
    dark_adjunct_rel : float
        The reach is also at least this fraction of the larger side of the colour mask's
        bounding box (a near vehicle's trim is wider than any fixed reach).
    neutral_chroma_rel : float
        A pixel is neutral when ``max(R, G, B) - min(R, G, B) <= neutral_chroma_rel *
        max(R, G, B) + 4`` DN; 0 disables the neutral parts.
    green_excess_rel : float
        If > 0, a dark pixel is vegetation, and not a part, when in the 5 x 5 mean colour about
        it ``G - max(R, B) > green_excess_rel * G``: a tree's crown behind the vehicle is dark
        (V <= 30 DN) but green (G - max(R, B) ~ 0.3 G), the vehicle's glass and tyres are
        neutral or red (G - max(R, B) <= 0.05 G); 0 disables.
    min_solidity : float
        Below this ``area / convex-hull area`` a blob is flagged as occluded (the kind's
        projections are convex); 0 disables.
    grow_v_min : int
        Hysteresis on the value threshold: if > 0, pixels that pass every other test of the
        rule with ``grow_v_min <= V < v_min`` join the colour mask where their 8-connected
        component meets it (the *weak* pixels, seeded by the strong). An object whose
        brightness lies near ``v_min`` (a white square under a low sun) then keeps its whole
        outline instead of the ragged part that noise lifts over the threshold; 0 disables.
    """

    kind: str
    hue_ranges: tuple[tuple[int, int], ...]
    s_min: int = 0
    s_max: int = 255
    v_min: int = 0
    v_max: int = 255
    close_px: int = 3
    open_px: int = 0
    min_area_px: int = 6
    feature: tuple[float, float, float] | None = (1.0, 1.0, 1.0)
    min_solidity: float = 0.85
    dark_adjunct_v: int = 0
    dark_adjunct_px: int = 6
    neutral_chroma_rel: float = 0.0
    green_excess_rel: float = 0.0
    dark_adjunct_rel: float = 0.0
    grow_v_min: int = 0

    def __post_init__(self) -> None:
        for lo, hi in self.hue_ranges:
            if not (0 <= lo <= hi <= 179):
                raise SensorValueError(
                    f"KindRule {self.kind!r}: hue range ({lo}, {hi}) invalid, expected "
                    "0 <= lo <= hi <= 179"
                )
        for key in ("s_min", "s_max", "v_min", "v_max"):
            v = getattr(self, key)
            if not 0 <= v <= 255:
                raise SensorValueError(f"KindRule {self.kind!r}: {key}={v!r}, expected 0..255")
        for key in ("neutral_chroma_rel", "green_excess_rel", "dark_adjunct_rel"):
            if not 0.0 <= getattr(self, key) < 1.0:
                raise SensorValueError(
                    f"KindRule {self.kind!r}: {key}={getattr(self, key)!r}, "
                    "expected 0 <= value < 1"
                )
        if self.grow_v_min and not 0 < self.grow_v_min < self.v_min:
            raise SensorValueError(
                f"KindRule {self.kind!r}: grow_v_min={self.grow_v_min!r}, expected 0 (off) or "
                f"1 .. v_min - 1 = {self.v_min - 1}")
        if self.close_px < 0 or self.min_area_px < 1:
            raise SensorValueError(
                f"KindRule {self.kind!r}: close_px={self.close_px!r} (>= 0) / "
                f"min_area_px={self.min_area_px!r} (>= 1) invalid"
            )


def default_rules(white_level_dn: float = WHITE_LEVEL_DN) -> tuple[KindRule, ...]:
    """Rules for the field's white squares, patterned cylinders and red utility vehicle.

    Parameters
    ----------
    white_level_dn : float
        Expected DN of a sunlit white square (value thresholds scale with it).
    """
    k = float(white_level_dn) / WHITE_LEVEL_DN
    if not k > 0:
        raise SensorValueError(f"white_level_dn={white_level_dn!r}, expected > 0")

    def v(x: float) -> int:
        return int(min(255, max(0, round(x * k))))

    return (
        # white: unsaturated and bright (grown down to V >= 115 from the pixels above 135: a
        # square under a low sun lies near 135 and noise alone would split it); F = R + G + B
        KindRule("square", (), s_max=50, v_min=v(135), close_px=3, min_area_px=4,
                 feature=(1.0, 1.0, 1.0), grow_v_min=v(115)),
        # magenta / blue print and blue lid; F = B - 2.14 G equalises the two print colours
        KindRule("cylinder", ((100, 170),), s_min=130, v_min=v(18), close_px=3, open_px=3,
                 min_area_px=6,
                 feature=(0.0, -2.14, 1.0)),
        # red paint plus the dark glass / tyres and the grey trim connected to it; F = G (all
        # of them are darker in green than the pasture)
        KindRule("vehicle", ((0, 8), (172, 179)), s_min=130, v_min=v(22), close_px=5,
                 open_px=3, min_area_px=20, feature=(0.0, 1.0, 0.0), min_solidity=0.0,
                 dark_adjunct_v=v(30), dark_adjunct_px=24, dark_adjunct_rel=0.35,
                 neutral_chroma_rel=0.15, green_excess_rel=0.15),
    )



def rules_for_exposure(exposure: float) -> tuple[KindRule, ...]:
    """:func:`default_rules` at relative exposure ``exposure`` (> 0; 1 = 1 ms at 0 dB).

    The value thresholds follow the exposure (``white_level_dn = WHITE_LEVEL_DN * exposure``),
    so that a 0.5 ms shutter still detects a white square at ~93 DN and the vehicle's dark parts
    are told from shaded grass at half the DN.
    """
    e = float(exposure)
    if not (np.isfinite(e) and e > 0):
        raise SensorValueError(f"rules_for_exposure: exposure={exposure!r}, expected a finite "
                               "relative exposure > 0")
    return default_rules(white_level_dn=WHITE_LEVEL_DN * e)


@dataclass(frozen=True, eq=False)
class Blob:
    """One connected component of one kind.

    Attributes
    ----------
    kind : str
    bbox : (x, y, w, h) int
        Bounding box of the hard mask in the image.
    area_px : int
        Hard-mask pixel count (threshold rule).
    soft_area_px : float
        Sub-pixel coverage estimate in ideal pinhole pixels (see module docstring).
    centroid : (2,) float
        ``(u, v)`` centroid of the hard mask, pixels.
    perimeter_px : float
        Outer contour length, pixels.
    solidity : float
        Hard area / convex hull area of the outer contour (1 for small blobs).
    touches_border : bool
        Within 1 px of the image edge, or of the edge of the window segmented
        (:meth:`Segmenter.segment_windows`): the object may be cut.
    touches_other : bool
        Adjacent (<= 2 px) to a blob of another kind (occlusion cue).
    mask : (h, w) bool
        ``alpha >= 0.5`` over the window ``window`` (see below).
    window : (x0, y0, x1, y1) int
        Image region covered by ``mask``.
    """

    kind: str
    bbox: tuple[int, int, int, int]
    area_px: int
    soft_area_px: float
    centroid: np.ndarray
    perimeter_px: float
    solidity: float
    touches_border: bool
    touches_other: bool
    mask: np.ndarray = field(repr=False)
    window: tuple[int, int, int, int] = (0, 0, 0, 0)

    def full_mask(self, shape: tuple[int, int]) -> np.ndarray:
        """(h, w) bool image-sized copy of :attr:`mask`."""
        out = np.zeros(shape, bool)
        x0, y0, x1, y1 = self.window
        out[y0:y1, x0:x1] = self.mask
        return out


class Segmenter:
    """Segments frames of one camera.

    Parameters
    ----------
    camera : CameraModel
        The camera (image size, distortion pixel-area map).
    rules : sequence of KindRule, optional
        Defaults to :func:`default_rules`.
    """

    def __init__(self, camera: CameraModel, rules=None) -> None:
        self.camera = camera
        self.rules = tuple(rules) if rules is not None else default_rules()
        kinds = [r.kind for r in self.rules]
        if len(set(kinds)) != len(kinds):
            raise SensorValueError(f"Segmenter: duplicate kinds in rules {kinds}")
        self._weights = camera.pixel_area_weights()
        self._bit_rules = _bit_rules(self.rules)
        self._luts = _threshold_luts(self._bit_rules)

    @staticmethod
    def _refine(mask: np.ndarray, hsv: np.ndarray, rule: KindRule, rgb: np.ndarray | None,
                weak: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Opening, the hysteresis growth (:func:`_grown`; ``weak``: the weak pixels' mask,
        None: thresholded here), the connected parts (:func:`_with_parts`) and closing of a
        colour mask; also the foreign part pixels (:func:`_with_parts`; None: none), which
        count as another object's."""
        import cv2

        if rule.open_px > 1:
            k = cv2.getStructuringElement(cv2.MORPH_RECT, (rule.open_px, rule.open_px))
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
        if rule.grow_v_min > 0:
            if weak is None:
                weak = _in_range(hsv, _weak_rule(rule))
            mask = _grown(mask, weak)
        foreign = None
        if rule.dark_adjunct_v > 0:
            mask, foreign = _with_parts(mask, hsv, rule, rgb)
        if rule.close_px > 1:
            k = cv2.getStructuringElement(cv2.MORPH_RECT, (rule.close_px, rule.close_px))
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, k)
            if foreign is not None:  # the closing may have bridged into it
                foreign = cv2.bitwise_and(foreign, cv2.bitwise_not(mask))
        return mask, foreign

    def segment(self, rgb: np.ndarray, windows=None) -> list[Blob]:
        """Find blobs of every kind.

        Parameters
        ----------
        rgb : (h, w, 3) uint8
            Demosaiced frame of this camera's size.
        windows : sequence of (x0, y0, x1, y1) int, optional
            Segment only these disjoint windows of the frame (:meth:`segment_windows` on the
            crops); None: the whole frame.

        Returns
        -------
        list of Blob
            Coordinates (``bbox``, ``centroid``, ``window``) in the frame.
        """
        a = np.asarray(rgb)
        h, w = self.camera.height, self.camera.width
        if a.shape != (h, w, 3) or a.dtype != np.uint8:
            raise SensorValueError(
                f"rgb has shape {a.shape} dtype {a.dtype}, expected ({h}, {w}, 3) uint8"
            )
        if windows is None:
            return self._segment_region(a, (0, 0))
        wins = [tuple(int(v) for v in win) for win in windows]
        return self.segment_windows([a[y0:y1, x0:x1] for x0, y0, x1, y1 in wins], wins)

    def segment_windows(self, patches, windows) -> list[Blob]:
        """Find blobs in windows of a frame only.

        Each window is segmented on its own, exactly as a whole frame is; a blob within 1 px of
        a window's edge is flagged ``touches_border`` (it may be cut, by the window or by the
        image). With windows wide enough around a blob (:func:`sensors.windows.object_windows`)
        the blob is the one whole-frame segmentation finds.

        Parameters
        ----------
        patches : sequence of (y1 - y0, x1 - x0, 3) uint8
            Demosaiced windows.
        windows : sequence of (x0, y0, x1, y1) int
            Their half-open positions in the frame (disjoint).

        Returns
        -------
        list of Blob
            Frame coordinates, windows in the given order.
        """
        h, w = self.camera.height, self.camera.width
        if len(patches) != len(windows):
            raise SensorValueError(
                f"segment_windows: {len(patches)} patches for {len(windows)} windows"
            )
        blobs: list[Blob] = []
        for i, (p, win) in enumerate(zip(patches, windows, strict=True)):
            x0, y0, x1, y1 = (int(v) for v in win)
            a = np.asarray(p)
            if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
                raise SensorValueError(
                    f"segment_windows: window {i} = {tuple(win)} is empty or outside the "
                    f"{w} x {h} frame"
                )
            if a.shape != (y1 - y0, x1 - x0, 3) or a.dtype != np.uint8:
                raise SensorValueError(
                    f"segment_windows: patch {i} has shape {a.shape} dtype {a.dtype}, expected "
                    f"({y1 - y0}, {x1 - x0}, 3) uint8 for window {tuple(win)}"
                )
            blobs.extend(self._segment_region(a, (x0, y0)))
        return blobs

    def _segment_region(self, a: np.ndarray, origin: tuple[int, int]) -> list[Blob]:
        """Segment one region ``a`` (h, w, 3) of the frame whose top-left pixel is ``origin``.

        Per kind, everything after the colour thresholds (opening, parts, closing, labelling,
        the small components' removal) runs on the crop :func:`_kind_crop` around the colour
        mask only: every result outside it is zero, so the outputs are those of the same steps
        on the whole region (``tests/sensors/test_segment_fast.py``).
        """
        import cv2

        ox, oy = origin
        h, w = a.shape[:2]
        weights = self._weights[oy:oy + h, ox:ox + w]
        hsv = cv2.cvtColor(a, cv2.COLOR_RGB2HSV)
        # pass 1: components per kind, keep those large enough
        comps = {}
        kept_fg = {}
        any_fg = np.zeros((h, w), np.uint8)
        bits = np.empty((h, w), np.uint8)
        boxes = np.empty((len(self._bit_rules), 4), np.int64)
        _classify(np.ascontiguousarray(hsv), *self._luts, bits, boxes)  # all kinds, one pass
        weak_bit = {r.kind: j for j, r in enumerate(self._bit_rules) if j >= len(self.rules)}
        for i, rule in enumerate(self.rules):
            j = weak_bit.get(rule.kind)
            if boxes[i, 2] < boxes[i, 0]:
                continue  # no colour pixel: nothing to grow from
            # a grown kind's crop holds all its weak pixels (which hold the strong ones)
            crop = _kind_crop(boxes[i if j is None else j], (h, w), rule)
            cx0, cy0, cx1, cy1 = crop
            win_bits = bits[cy0:cy1, cx0:cx1]
            colour = cv2.compare(cv2.bitwise_and(win_bits, int(1 << i)), 0, cv2.CMP_GT)
            weak = (None if j is None else
                    cv2.compare(cv2.bitwise_and(win_bits, int(1 << j)), 0, cv2.CMP_GT))
            mask, foreign = self._refine(colour, hsv[cy0:cy1, cx0:cx1], rule,
                                         a[cy0:cy1, cx0:cx1], weak)
            _n, labels, stats, cents = _components(mask, (cx0, cy0))
            # too small, or one pixel thin (anti-aliased rims and the horizon line, never an
            # object of interest, must not count as occluders)
            small = (stats[:, 4] < rule.min_area_px) | (np.minimum(stats[:, 2], stats[:, 3]) < 2)
            keep = np.flatnonzero(~small)
            keep = keep[keep > 0]
            for lab in np.flatnonzero(small):  # erase small components, window by window
                if lab == 0:
                    continue
                x, y, bw, bh = (int(v) for v in stats[lab, :4])
                sub = mask[y:y + bh, x:x + bw]
                sub[labels[y:y + bh, x:x + bw] == lab] = 0
            kept_fg[rule.kind] = (crop, mask)
            region = any_fg[cy0:cy1, cx0:cx1]
            cv2.bitwise_or(region, mask, dst=region)
            if foreign is not None:
                cv2.bitwise_or(region, foreign, dst=region)
            comps[rule.kind] = (crop, labels, stats, cents, keep)
        # pass 2: per-blob measurements
        blobs: list[Blob] = []
        k3 = np.ones((3, 3), np.uint8)
        for rule in self.rules:
            if rule.kind not in comps:
                continue
            (cx0, cy0, cx1, cy1), labels, stats, cents, keep = comps[rule.kind]
            mine = kept_fg[rule.kind][1]
            for lab in keep:
                x, y, bw, bh, area = (int(s) for s in stats[lab])
                x, y = x + cx0, y + cy0  # region coordinates
                pad = 7
                x0, y0 = max(0, x - pad), max(0, y - pad)
                x1, y1 = min(w, x + bw + pad), min(h, y + bh + pad)
                if not (cx0 <= x0 and cy0 <= y0 and x1 <= cx1 and y1 <= cy1):
                    raise AssertionError(f"blob window {(x0, y0, x1, y1)} outside its kind's "
                                         f"crop {(cx0, cy0, cx1, cy1)}")
                lw = (slice(y0 - cy0, y1 - cy0), slice(x0 - cx0, x1 - cx0))
                m = (labels[lw] == lab).astype(np.uint8)
                fg = any_fg[y0:y1, x0:x1]
                oth = (fg > 0) & (mine[lw] == 0)  # other kinds' kept pixels
                touches_other = bool(np.any((cv2.dilate(m, k3, iterations=2) > 0) & oth))
                fg_else = ((fg > 0) & (m == 0)).astype(np.uint8)
                soft, alpha = self._soft_area(a[y0:y1, x0:x1], m, fg_else, rule,
                                              weights[y0:y1, x0:x1])
                perim, solidity = _shape(m, alpha, area)
                border = x <= 0 or y <= 0 or x + bw >= w or y + bh >= h
                blobs.append(Blob(
                    kind=rule.kind, bbox=(x + ox, y + oy, bw, bh), area_px=area,
                    soft_area_px=soft,
                    centroid=np.array(cents[lab], dtype=np.float64) + np.array([ox, oy]),
                    perimeter_px=perim, solidity=solidity, touches_border=bool(border),
                    touches_other=touches_other, mask=alpha >= 0.5,
                    window=(x0 + ox, y0 + oy, x1 + ox, y1 + oy),
                ))
        return blobs

    @staticmethod
    def _soft_area(win: np.ndarray, m: np.ndarray, other: np.ndarray, rule: KindRule,
                   weights: np.ndarray) -> tuple[float, np.ndarray]:
        import cv2

        if rule.feature is None:
            return float(np.sum(weights[m > 0])), m.astype(np.float32)
        wr, wg, wb = rule.feature
        F = win.astype(np.float32) @ np.array([wr, wg, wb], np.float32)
        k3 = np.ones((3, 3), np.uint8)
        band = cv2.dilate(m, k3, iterations=2)
        inner_ring = cv2.dilate(m, k3, iterations=3)
        outer = cv2.dilate(m, k3, iterations=6)
        ring = (outer > 0) & (inner_ring == 0) & (cv2.dilate(other, k3, iterations=2) == 0)
        # a grown mask reaches into the outline's pixels down to ~25 % covered, and the
        # demosaic spreads the outline over ~2 px: its interior (counted 1) lies 2 px in
        interior = cv2.erode(m, k3, iterations=2 if rule.grow_v_min > 0 else 1)
        if not np.any(ring):
            return float(np.sum(weights[m > 0])), m.astype(np.float32)
        b = float(F[ring].mean())
        bmap = _local_background(F, ring, b)
        fin = F[m > 0]
        o_blob = float(np.median(F[interior > 0])) if np.any(interior) else float(fin.max())
        num = cv2.boxFilter(F * interior, -1, (7, 7), normalize=False)
        den = cv2.boxFilter(interior.astype(np.float32), -1, (7, 7), normalize=False)
        o = np.where(den > 0.5, num / np.maximum(den, 1e-6), o_blob)
        contrast = o - bmap
        if abs(o_blob - b) < 10.0:  # no usable contrast: fall back to the hard count
            return float(np.sum(weights[m > 0])), m.astype(np.float32)
        contrast = np.where(np.abs(contrast) < 0.25 * abs(o_blob - b), o_blob - b, contrast)
        alpha = np.clip((F - bmap) / contrast, -0.5, 1.5)
        alpha[interior > 0] = 1.0
        alpha[(band == 0) | (other > 0)] = 0.0
        return float(np.sum(alpha * weights)), alpha


def _local_background(F: np.ndarray, ring: np.ndarray, b_ring: float) -> np.ndarray:
    """(h, w) float32 local background of the soft area: the Gaussian-weighted mean of ``F``
    (h, w) over the ``ring`` (h, w) bool pixels about each pixel (sigma
    :data:`BACKGROUND_SIGMA_PX`, normalised convolution), ``b_ring`` (the ring's mean) where the
    ring's weight there is below 1e-3 (no ring pixel within ~3 sigma)."""
    import cv2

    r = ring.astype(np.float32)
    s = BACKGROUND_SIGMA_PX
    num = cv2.GaussianBlur(F * r, (0, 0), s, borderType=cv2.BORDER_CONSTANT)
    den = cv2.GaussianBlur(r, (0, 0), s, borderType=cv2.BORDER_CONSTANT)
    return np.where(den > 1e-3, num / np.maximum(den, 1e-6), np.float32(b_ring))


def _kind_crop(box: np.ndarray, shape: tuple[int, int], rule: KindRule
               ) -> tuple[int, int, int, int] | None:
    """Half-open crop ``(x0, y0, x1, y1)`` of a region of ``shape`` (h, w) holding every
    pixel that a kind's refinement, labelling and per-blob windows can touch, from the
    bounding box ``box`` (x0, y0, x1, y1 inclusive; x1 < x0: empty) of its colour mask (None:
    empty).

    The opening removes pixels and the closing of a rectangle never leaves the bounding box
    of its input; the parts reach ``dark_adjunct_px`` beyond the colour; a blob's window is 7 px
    wider than its box. The crop is the colour's bounding box widened by all of these (and a
    margin covering the morphology kernels' reach at its edge), clipped to the region, its
    top-left corner on even coordinates (the labelling's 2 x 2 blocks fall as in the region).
    """
    x, y, xe, ye = (int(v) for v in box)
    if xe < x:
        return None
    h, w = shape
    reach = (_parts_reach(rule, xe - x + 1, ye - y + 1) + 3 if rule.dark_adjunct_v > 0
             else 0)
    pad = 8 + rule.open_px + rule.close_px + reach
    x0, y0 = max(0, x - pad) & ~1, max(0, y - pad) & ~1
    return x0, y0, min(w, xe + 1 + pad), min(h, ye + 1 + pad)


def _threshold_luts(rules) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-channel tables of the rules' HSV thresholds: bit ``i`` of ``lut_h[H] & lut_s[S] &
    lut_v[V]`` is set where rule ``i``'s ``cv2.inRange`` tests (inclusive; any of its hue
    intervals) hold. Tables of 256 entries (a hue above 179 is in no interval)."""
    if len(rules) > 8:
        raise SensorValueError(f"Segmenter: {len(rules)} threshold sets (the kinds and the weak "
                               "thresholds of those that grow), at most 8 supported")
    lut_h, lut_s, lut_v = (np.zeros(256, np.uint8) for _ in range(3))
    idx = np.arange(256)
    for i, r in enumerate(rules):
        bit = np.uint8(1 << i)
        for lo, hi in r.hue_ranges or ((0, 179),):
            lut_h[(idx >= lo) & (idx <= hi)] |= bit
        lut_s[(idx >= r.s_min) & (idx <= r.s_max)] |= bit
        lut_v[(idx >= r.v_min) & (idx <= r.v_max)] |= bit
    return lut_h, lut_s, lut_v


@numba.njit(cache=True, nogil=True)
def _classify(hsv, lut_h, lut_s, lut_v, bits, boxes):  # pragma: no cover (compiled)
    """One pass over an (h, w, 3) HSV image: ``bits`` (h, w) the rules' bits
    (:func:`_threshold_luts`), ``boxes`` (k, 4) each bit's bounding box (x0, y0, x1, y1
    inclusive; x1 < x0 where no pixel has it)."""
    h, w = bits.shape
    k = boxes.shape[0]
    for i in range(k):
        boxes[i, 0] = w
        boxes[i, 1] = h
        boxes[i, 2] = -1
        boxes[i, 3] = -1
    flat = hsv.reshape(h, w * 3)
    for y in range(h):
        row = flat[y]
        brow = bits[y]
        row_any = np.uint8(0)
        for x in range(w):  # branch-free: the tables only
            b = lut_h[row[3 * x]] & lut_s[row[3 * x + 1]] & lut_v[row[3 * x + 2]]
            brow[x] = b
            row_any |= b
        if row_any:  # the few rows with hits: the boxes
            for x in range(w):
                b = brow[x]
                if b:
                    for i in range(k):
                        if b & (1 << i):
                            if x < boxes[i, 0]:
                                boxes[i, 0] = x
                            if x > boxes[i, 2]:
                                boxes[i, 2] = x
            for i in range(k):
                if row_any & (1 << i):
                    if y < boxes[i, 1]:
                        boxes[i, 1] = y
                    boxes[i, 3] = y


def _weak_rule(rule: KindRule) -> KindRule:
    """The thresholds of a rule's weak pixels: its value bound lowered to ``grow_v_min``."""
    return dataclasses.replace(rule, v_min=rule.grow_v_min, grow_v_min=0)


def _bit_rules(rules) -> tuple[KindRule, ...]:
    """The rules whose tests get a bit of :func:`_classify`: every rule, then the weak
    thresholds (:func:`_weak_rule`) of those that grow, in the same order."""
    return (*rules, *(_weak_rule(r) for r in rules if r.grow_v_min > 0))


def _in_range(hsv: np.ndarray, rule: KindRule) -> np.ndarray:
    """(h, w) uint8 mask (0 / 255) of the ``hsv`` (h, w, 3) pixels passing the rule's
    thresholds (``cv2.inRange`` over each hue interval)."""
    import cv2

    mask = np.zeros(hsv.shape[:2], np.uint8)
    for lo, hi in rule.hue_ranges or ((0, 179),):
        cv2.bitwise_or(mask, cv2.inRange(hsv, (lo, rule.s_min, rule.v_min),
                                         (hi, rule.s_max, rule.v_max)), dst=mask)
    return mask


def _grown(mask: np.ndarray, weak: np.ndarray) -> np.ndarray:
    """The colour mask (h, w) uint8 grown into the 8-connected components of ``weak`` (h, w)
    uint8, opened by 3 x 3, that it meets (hysteresis thresholding: the weak pixels seeded by
    the strong)."""
    import cv2

    if not cv2.countNonZero(mask):
        return mask
    # weak regions at least 3 px wide: not the horizon's line of grey sky-and-ground pixels,
    # nor a thin grey rim, which a seed or two would otherwise grow along
    weak = cv2.morphologyEx(weak, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels = cv2.connectedComponents(cv2.bitwise_or(weak, mask), connectivity=8,
                                        ltype=cv2.CV_32S)
    keep = np.zeros(n, bool)
    keep[labels[mask > 0]] = True
    keep[0] = False
    return keep[labels].view(np.uint8) * np.uint8(255)


def _parts_reach(rule: KindRule, width: int, height: int) -> int:
    """Reach (px) of a rule's parts about a colour mask whose bounding box is ``width`` x
    ``height`` px: ``dark_adjunct_px``, or ``dark_adjunct_rel`` of the box's larger side."""
    return max(rule.dark_adjunct_px, math.ceil(rule.dark_adjunct_rel * max(width, height)))


def _with_parts(mask: np.ndarray, hsv: np.ndarray, rule: KindRule,
                rgb: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """The colour mask plus the dark / neutral part pixels connected to it within the reach,
    and the *foreign* part pixels.

    Part pixels (dark: ``V <= dark_adjunct_v``, not green where ``green_excess_rel`` says so;
    neutral: chroma at most ``neutral_chroma_rel``
    of the brightest channel plus 4 DN) within the reach (:func:`_parts_reach`) of the colour
    mask are kept where their 8-connected component comes within 2 px of colour pixels, so a
    vehicle's glass, tyres and grey trim join its paint while the saturated grass, its shadow
    and the sky never do.

    A component that goes on beyond the reach is no part of the object: a grey shed or a
    tank behind the vehicle, or a dark trunk, that the reach would cut. It does not join;
    where it would have joined, its pixels are returned as foreign (h, w) uint8 (None: none),
    and the segmentation treats them as another object's: the blob touches another and its
    soft area does not take them in.
    """
    import cv2

    pts = cv2.findNonZero(mask)
    if pts is None:
        return mask, None
    h, w = mask.shape
    x, y, bw, bh = cv2.boundingRect(pts)
    r = _parts_reach(rule, bw, bh)
    e = r + 3  # three pixels beyond the reach: where a component goes on
    x0, y0, x1, y1 = max(0, x - e), max(0, y - e), min(w, x + bw + e), min(h, y + bh + e)
    m = mask[y0:y1, x0:x1]
    part = cv2.inRange(hsv[y0:y1, x0:x1], (0, 0, 0), (179, 255, rule.dark_adjunct_v))
    if rule.green_excess_rel > 0 and rgb is not None:
        # dark vegetation (a tree's crown behind the vehicle) is not a part
        mean = cv2.blur(rgb[y0:y1, x0:x1].astype(np.float32), (5, 5))
        g = mean[..., 1]
        part[g - np.maximum(mean[..., 0], mean[..., 2]) > rule.green_excess_rel * g] = 0
    if rule.neutral_chroma_rel > 0 and rgb is not None:
        win = rgb[y0:y1, x0:x1]
        r_, g_, b_ = win[..., 0], win[..., 1], win[..., 2]
        hi = np.maximum(np.maximum(r_, g_), b_)  # = win.max(axis=2), several times faster
        chroma = hi - np.minimum(np.minimum(r_, g_), b_)
        neutral = chroma <= rule.neutral_chroma_rel * hi + 4.0
        part = cv2.bitwise_or(part, neutral.view(np.uint8) * np.uint8(255))
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))
    reach = cv2.dilate(m, k)
    cand = cv2.bitwise_and(part, reach)
    n, labels = cv2.connectedComponents(cand, connectivity=8, ltype=cv2.CV_32S)
    out = mask.copy()
    foreign = None
    if n > 1:
        # a part joins if it comes within 2 px of the colour (a thin band of shaded,
        # desaturated paint may lie between them)
        touch = cv2.dilate(m, np.ones((5, 5), np.uint8)) > 0
        keep = np.zeros(n, bool)
        keep[np.unique(labels[touch & (cand > 0)])] = True
        keep[0] = False
        # ... unless it goes on beyond the reach: part pixels just outside it (8-adjacent),
        # in a region at least 3 px wide (the opening keeps a shed's wall and drops the
        # horizon's one-pixel line of dark, neutral pixels that the reach cuts)
        beyond = cv2.morphologyEx(cv2.bitwise_and(part, cv2.bitwise_not(reach)), cv2.MORPH_OPEN,
                                  np.ones((3, 3), np.uint8))
        near = cv2.dilate(beyond, np.ones((3, 3), np.uint8)) > 0
        cut = np.zeros(n, bool)
        cut[np.unique(labels[near & (cand > 0)])] = True
        cut[0] = False
        joined = (keep & ~cut)[labels] | (m > 0)
        out[y0:y1, x0:x1] = joined.view(np.uint8) * np.uint8(255)
        if np.any(keep & cut):
            foreign = np.zeros_like(mask)
            foreign[y0:y1, x0:x1] = ((keep & cut)[labels] & (m == 0)).view(np.uint8) * 255
    return out, foreign


def _components(mask: np.ndarray, origin: tuple[int, int] = (0, 0)):
    """8-connected components with OpenCV's labelling and numpy statistics.

    ``origin`` is the mask's top-left pixel in the region: the centroids are in region
    coordinates (summed there, so that they are those of labelling the whole region), the
    boxes in the mask's.

    Same outputs as ``cv2.connectedComponentsWithStats`` (stats columns x, y, w, h, area;
    centroids) for labels >= 1 (row 0, the background, is zeros), which in this OpenCV build
    is slower than the labelling alone. An empty mask (most masks of a window: one per kind)
    returns at once.
    """
    import cv2

    if cv2.countNonZero(mask) == 0:
        return 1, np.zeros(mask.shape, np.int32), np.zeros((1, 5), np.int64), np.zeros((1, 2))
    n, labels = cv2.connectedComponents(mask, connectivity=8, ltype=cv2.CV_32S)
    stats = np.zeros((n, 5), np.int64)
    cents = np.zeros((n, 2), np.float64)
    if n <= 1:
        return n, labels, stats, cents
    pts = cv2.findNonZero(mask).reshape(-1, 2)  # much faster than np.nonzero here
    xs, ys = pts[:, 0].astype(np.int64), pts[:, 1].astype(np.int64)
    lab = labels[ys, xs]
    order = np.argsort(lab, kind="stable")
    lab, xs, ys = lab[order], xs[order], ys[order]
    starts = np.r_[0, np.flatnonzero(np.diff(lab)) + 1]
    ids = lab[starts]
    x0 = np.minimum.reduceat(xs, starts)
    y0 = np.minimum.reduceat(ys, starts)
    x1 = np.maximum.reduceat(xs, starts)
    y1 = np.maximum.reduceat(ys, starts)
    cnt = np.diff(np.r_[starts, lab.size])
    stats[ids] = np.stack([x0, y0, x1 - x0 + 1, y1 - y0 + 1, cnt], axis=1)
    cents[ids, 0] = np.add.reduceat((xs + origin[0]).astype(np.float64), starts) / cnt
    cents[ids, 1] = np.add.reduceat((ys + origin[1]).astype(np.float64), starts) / cnt
    return n, labels, stats, cents


def _shape(m: np.ndarray, alpha: np.ndarray, area: int) -> tuple[float, float]:
    """Outer perimeter (px) of the hard mask and solidity of the alpha = 0.5 outline.

    The solidity is measured on the outline of ``alpha`` upsampled 4x (bilinear), so pixel
    jaggies do not lower it: ``contour area / convex hull area``; 1 for blobs under 40 px.
    """
    import cv2

    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return 0.0, 1.0
    c = max(contours, key=cv2.contourArea)
    perim = float(cv2.arcLength(c, True)) if len(c) > 1 else 4.0
    if area < 40:
        return perim, 1.0
    up = cv2.resize(np.clip(alpha, 0, 1).astype(np.float32), None, fx=4, fy=4,
                    interpolation=cv2.INTER_LINEAR)
    cs, _ = cv2.findContours((up >= 0.5).astype(np.uint8), cv2.RETR_EXTERNAL,
                             cv2.CHAIN_APPROX_SIMPLE)
    if not cs:
        return perim, 1.0
    c4 = max(cs, key=cv2.contourArea)
    ha = float(cv2.contourArea(cv2.convexHull(c4)))
    return perim, float(min(1.0, cv2.contourArea(c4) / ha)) if ha > 0 else 1.0
