"""Viewing directions and projected areas.

Viewing direction (DESIGN.md): unit vector from the object's centre to the camera, in the
object's frame. Azimuth is counter-clockwise from the object's x axis, elevation is above its
horizontal plane; :func:`direction_from_angles` / :func:`angles_from_direction` convert.

Projected area ``A(d)`` of a mesh along unit directions ``d (m, 3)`` (m^2, orthographic):

* :func:`convex_mesh_projected_area` for closed convex meshes: ``1/2 sum_f |n_f . d| A_f``;
* :func:`mesh_projected_area` for anything else: the area of the union of the projected
  triangles, rasterised on a fine grid.
"""

from __future__ import annotations

import cv2
import numpy as np

from sim.errors import WorldError


def _check_dirs(directions: np.ndarray) -> np.ndarray:
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim == 1 and d.shape[0] == 3:
        d = d[None]
    if d.ndim != 2 or d.shape[1] != 3:
        raise WorldError(f"directions has shape {np.shape(directions)}, expected (m, 3)")
    n = np.linalg.norm(d, axis=1, keepdims=True)
    if not np.all(np.isfinite(d)) or np.any(n == 0):
        raise WorldError("directions must be finite and non-zero")
    return d / n


def direction_from_angles(azimuth: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """Unit directions (m, 3) from azimuth (CCW from +x) and elevation (above x-y), radians."""
    az = np.asarray(azimuth, dtype=np.float64)
    el = np.asarray(elevation, dtype=np.float64)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def angles_from_direction(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth in [0, 2 pi) and elevation in [-pi/2, pi/2] of (m, 3) directions, radians."""
    d = _check_dirs(direction)
    az = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    el = np.arcsin(np.clip(d[:, 2], -1.0, 1.0))
    return az, el


def convex_mesh_projected_area(vertices, faces, directions) -> np.ndarray:
    """Projected area of a closed convex mesh: ``1/2 sum_f |n_f . d| A_f``.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (k, 3) int
    directions : (m, 3) float

    Returns
    -------
    (m,) float, m^2
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    d = _check_dirs(directions)
    tri = v[f]
    an = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area * normal
    return 0.5 * np.abs(d @ an.T).sum(axis=1)


def mesh_projected_area(vertices, faces, directions, resolution: int = 1200) -> np.ndarray:
    """Area of the union of a mesh's triangles projected along each direction.

    Each direction's projection is rasterised with ``cv2.fillConvexPoly`` (8 bits of sub-pixel
    precision) onto a ``resolution``-wide grid spanning the mesh's projected extent, and the
    covered cells are counted. Relative error ~ perimeter / (2 * extent * resolution) (~0.1%).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (k, 3) int
    directions : (m, 3) float
    resolution : int
        Grid cells across the larger projected extent.

    Returns
    -------
    (m,) float, m^2
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    d = _check_dirs(directions)
    out = np.empty(d.shape[0])
    shift = 8
    for i, di in enumerate(d):
        a = np.cross(di, [0.0, 0.0, 1.0] if abs(di[2]) < 0.9 else [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(di, a)
        p = np.stack([v @ a, v @ b], axis=1)
        lo = p.min(axis=0)
        ext = float((p.max(axis=0) - lo).max())
        cell = ext / resolution
        q = np.rint((p - lo) / cell * (1 << shift) + (2 << shift)).astype(np.int32)
        img = np.zeros((resolution + 5, resolution + 5), np.uint8)
        for tri in q[f]:
            cv2.fillConvexPoly(img, tri, 1, lineType=cv2.LINE_8, shift=shift)
        # fillConvexPoly includes boundary cells; remove the half-cell bias along the outline.
        n = float(np.count_nonzero(img))
        contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        perim = sum(cv2.arcLength(c, True) for c in contours)
        out[i] = (n - 0.5 * perim) * cell * cell
    return out
