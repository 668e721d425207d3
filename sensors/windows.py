"""Image windows around the known objects: where a windowed camera chain looks.

A known object can only be observed through a blob whose centroid lies within its association
gate (:func:`sensors.observe.associate`: ``gate_min_px + gate_scale * f_px * radius_m / z`` about
its projected centre). Its window reaches the larger of that gate and the object's own projected
extent (so the object's whole blob, and the centroid of any other blob that gates with it, are
inside), plus a margin for the segmentation's neighbourhood operations (opening / closing, the
dark adjunct, the soft-area ring, demosaic borders), plus a widening for the uncertainty of the
camera pose that placed it. A foreign blob that gates with the object but reaches beyond the
window is cut there and flagged ``touches_border``; it makes the object's observation
non-fusable in both modes (several blobs in the gate flag it ``occluded``). Windows that
overlap are merged (a blob is never segmented twice). Origins and sizes are even, so the Bayer
phase of a window is the frame's.

Windows only ever look where a known object may appear: a blob outside every window (an
unexpected object) is not seen. That is what a chain's full-frame mode is for.
"""

from __future__ import annotations

import math

import numpy as np

from sensors.camera import CameraModel, check_pose
from sensors.errors import SensorValueError

__all__ = ["merge_windows", "object_windows"]

#: Margin beyond gate + object extent, pixels: covers the segmentation's reach (the 7 px blob
#: pad, the 6 px soft-area ring, the vehicle's parts' 24 px beyond its paint) with room to
#: spare. A near vehicle's parts reach further (0.35 of its paint's side), but inside its own
#: extent; a foreign part that the window cuts flags the blob ``touches_border`` instead.
MARGIN_PX = 24
#: Slack on the object's projected extent (lens distortion, near-side perspective).
EXTENT_SLACK = 1.25

Window = tuple[int, int, int, int]


def _even_down(x: float) -> int:
    return 2 * math.floor(x / 2.0)


def _even_up(x: float) -> int:
    return 2 * math.ceil(x / 2.0)


def merge_windows(windows: list[Window]) -> list[Window]:
    """Merge overlapping windows into their bounding boxes until none overlap.

    Parameters
    ----------
    windows : list of (x0, y0, x1, y1) int
        Half-open pixel rectangles.

    Returns
    -------
    list of (x0, y0, x1, y1) int
        Pairwise disjoint rectangles covering every input, sorted by (y0, x0).
    """
    out = [tuple(int(v) for v in w) for w in windows]
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = out[i], out[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    out[i] = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]),
                              max(a[3], b[3]))
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return sorted(out, key=lambda w: (w[1], w[0]))


def object_windows(
    objects,
    cam_to_enu: np.ndarray,
    camera: CameraModel,
    gate_min_px: float = 6.0,
    gate_scale: float = 1.0,
    pose_uncertainty_rad: float = 0.0,
    margin_px: int = MARGIN_PX,
    observable_kinds: tuple[str, ...] = ("square", "cylinder", "vehicle"),
) -> list[Window]:
    """Windows of the image in which the known objects' blobs can be found.

    Parameters
    ----------
    objects : sequence of KnownObject
        The known objects (``centre_enu``, ``radius_m``, ``kind``).
    cam_to_enu : (4, 4) float
        Camera pose of the frame.
    camera : CameraModel
    gate_min_px, gate_scale : float
        The association gate (as passed to :func:`sensors.observe.associate`).
    pose_uncertainty_rad : float
        Angular uncertainty of the pose used to place the windows (3 sigma, rad); each window
        grows by ``f_px * pose_uncertainty_rad``. 0 when the windows and the association use
        the same pose (the simulation).
    margin_px : int
        Margin for the segmentation's neighbourhood operations, pixels.
    observable_kinds : tuple of str
        Kinds the association observes (others get no window).

    Returns
    -------
    list of (x0, y0, x1, y1) int
        Disjoint, non-empty half-open windows inside the image, even origins and sizes (except
        where clipped at an odd image edge), sorted by (y0, x0).
    """
    T = check_pose("cam_to_enu", cam_to_enu)
    for key, val in (("gate_min_px", gate_min_px), ("gate_scale", gate_scale),
                     ("pose_uncertainty_rad", pose_uncertainty_rad), ("margin_px", margin_px)):
        if not (math.isfinite(val) and val >= 0):
            raise SensorValueError(f"object_windows: {key}={val!r}, expected a finite value >= 0")
    objs = [o for o in objects if o.kind in observable_kinds]
    if not objs:
        return []
    centres = np.array([o.centre_enu for o in objs], dtype=np.float64)
    uv, z = camera.world_to_pixels(centres, T)
    w, h = camera.width, camera.height
    f = camera.f_px
    wins = []
    for j, o in enumerate(objs):
        if not z[j] > 0:
            continue
        gate = gate_min_px + gate_scale * f * o.radius_m / z[j]
        u, v = (float(x) for x in uv[j])
        if not (-gate <= u <= w - 1 + gate and -gate <= v <= h - 1 + gate):
            continue  # the association would not consider it
        extent = EXTENT_SLACK * f * o.radius_m / max(z[j] - o.radius_m, 0.5 * z[j])
        half = max(gate, extent) + margin_px + f * pose_uncertainty_rad
        x0, y0 = max(0, _even_down(u - half)), max(0, _even_down(v - half))
        x1, y1 = min(w, _even_up(u + half + 1)), min(h, _even_up(v + half + 1))
        if x1 > x0 and y1 > y0:
            wins.append((x0, y0, x1, y1))
    return merge_windows(wins)
