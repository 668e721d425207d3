"""The field's objects: kinds with meshes, materials and ground-truth projected area.

Every object kind has its own frame: origin on the ground at the object's footprint centre, z up,
x along the object's "forward" (the vehicle's nose). A :class:`WorldObject` places a kind in the
ENU field with a position and a yaw (counter-clockwise about z from east).

Viewing direction (DESIGN.md): unit vector from the object's centre to the camera, in the
object's frame. Azimuth is counter-clockwise from the object's x axis, elevation is above its
horizontal plane; :func:`direction_from_angles` / :func:`angles_from_direction` convert.

Ground-truth projected area ``true_area(directions (m, 3)) -> (m,)`` (m^2, orthographic
projection along the direction):

* :class:`WhiteSquare`: ``A = s^2 sin(e)`` (0 below the horizon).
* :class:`PatternedCylinder`, :class:`WaterTank`: ``A = 2 r h cos(e) + pi r^2 sin(e)`` (lid only,
  the base is on the ground; for ``e < 0`` the lid term is dropped).
* convex closed meshes (:class:`Shed`): ``A = 1/2 sum_f |n_f . d| A_f``.
* anything else (:class:`UtilityVehicle`, :class:`Tree`): the area of the union of the projected
  triangles, rasterised on a fine grid (:func:`mesh_projected_area`).

The renderer receives plain data: :meth:`Field.render_items` gives ``sensors.render.RenderItem``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from sensors.observe import KnownObject
from sensors.render import Material, MeshPart, RenderItem
from sim.errors import SimError

__all__ = [
    "ASSETS_DIR",
    "Dam",
    "FenceLine",
    "Field",
    "Ground",
    "ObjectKind",
    "PatternedCylinder",
    "Road",
    "Shed",
    "Tree",
    "UtilityVehicle",
    "WaterTank",
    "WhiteSquare",
    "WorldError",
    "WorldObject",
    "angles_from_direction",
    "convex_mesh_projected_area",
    "direction_from_angles",
    "load_obj_groups",
    "mesh_projected_area",
    "paper_field",
]

#: Repository ``assets/`` folder (meshes, textures, calibration files).
ASSETS_DIR = Path(__file__).resolve().parents[1] / "assets"


class WorldError(SimError, ValueError):
    """Bad object or field definition; the message names the parameter and value."""


# ----------------------------------------------------------------------------- helpers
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


def _read_texture(name: str) -> np.ndarray:
    path = ASSETS_DIR / "textures" / name
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise WorldError(f"texture {str(path)!r} is missing or unreadable")
    return np.ascontiguousarray(img[:, :, ::-1])


def load_obj_groups(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read a triangle OBJ with ``g`` groups: {group: (vertices (n, 3), faces (k, 3))}.

    Only ``v``, ``f`` (triangles, ``a/b/c`` index forms allowed) and ``g`` lines are used.

    Raises
    ------
    WorldError
        If the file is missing or a face is not a triangle / references a missing vertex.
    """
    path = Path(path)
    if not path.is_file():
        raise WorldError(f"mesh file {str(path)!r} does not exist")
    verts: list[list[float]] = []
    groups: dict[str, list[list[int]]] = {}
    cur = "default"
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            continue
        if tok[0] == "v":
            verts.append([float(x) for x in tok[1:4]])
        elif tok[0] == "g":
            cur = tok[1] if len(tok) > 1 else "default"
        elif tok[0] == "f":
            idx = [int(t.split("/")[0]) for t in tok[1:]]
            if len(idx) != 3 or min(idx) < 1 or max(idx) > len(verts):
                raise WorldError(f"{path}:{lineno}: face {tok[1:]} is not a valid triangle")
            groups.setdefault(cur, []).append([i - 1 for i in idx])
    v = np.array(verts, dtype=np.float64)
    out = {}
    for g, fl in groups.items():
        f = np.array(fl)
        used = np.unique(f)
        remap = np.full(len(v), -1)
        remap[used] = np.arange(used.size)
        out[g] = (v[used], remap[f])
    return out


def _cylinder(r: float, h: float, sections: int, z0: float = 0.0, cap: bool = True,
              uv_repeat: float = 1.0):
    """Side (with uv: u = angle / 2 pi, v = height / h) and optional top cap of a cylinder."""
    a = np.linspace(0.0, 2 * np.pi, sections + 1)
    ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    vb = np.c_[ring, np.full(sections + 1, z0)]
    vt = np.c_[ring, np.full(sections + 1, z0 + h)]
    v = np.concatenate([vb, vt])
    n = np.concatenate([np.c_[np.cos(a), np.sin(a), np.zeros_like(a)]] * 2)
    u = a / (2 * np.pi) * uv_repeat
    uv = np.concatenate([np.c_[u, np.zeros_like(u)], np.c_[u, np.ones_like(u)]])
    m = sections + 1
    f = []
    for i in range(sections):
        f += [[i, i + 1, m + i + 1], [i, m + i + 1, m + i]]
    side = (v, np.array(f), n, uv)
    if not cap:
        return side, None
    cv = np.concatenate([[[0.0, 0.0, z0 + h]], vt[:-1]])
    cf = np.array([[0, 1 + i, 1 + (i + 1) % sections] for i in range(sections)])
    return side, (cv, cf)


def _quad(x0, x1, y0, y1, z, uv_scale: float = 1.0):
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    uv = v[:, :2] / uv_scale
    return v, np.array([[0, 1, 2], [0, 2, 3]]), uv


def _box(x0, x1, y0, y1, z0, z1):
    """Closed box (8 vertices, 12 outward counter-clockwise triangles)."""
    v = np.array([[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)], float)
    f = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                  [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    return v, f


# ----------------------------------------------------------------------------- kinds
@dataclass(frozen=True)
class ObjectKind:
    """Base of all object kinds (abstract)."""

    #: name used by segmentation rules and observations ("square", "cylinder", ...)
    kind: str = field(init=False, default="object")
    #: draw layer for the renderer
    layer: str = field(init=False, default="solid")

    def parts(self) -> tuple[MeshPart, ...]:
        """Meshes and materials in the object's frame."""
        raise NotImplementedError

    @property
    def centre(self) -> np.ndarray:
        """(3,) object centre in its own frame (used for range and viewing direction)."""
        return np.zeros(3)

    @property
    def near_side_m(self) -> float:
        """How much nearer than the centre the silhouette's top and bottom edges lie when seen
        from the side (see ``sensors.observe.KnownObject``); 0 for flat objects."""
        return 0.0

    @property
    def top_m(self) -> float:
        """Height of the object's highest point above :attr:`centre`, metres."""
        v = np.concatenate([np.asarray(p.vertices) for p in self.parts()])
        return max(float(v[:, 2].max() - self.centre[2]), 0.0)

    @property
    def radius_m(self) -> float:
        """Bounding-sphere radius about :attr:`centre`, metres."""
        v = np.concatenate([np.asarray(p.vertices) for p in self.parts()])
        return float(np.linalg.norm(v - self.centre, axis=1).max())

    def true_area(self, directions: np.ndarray) -> np.ndarray:
        """Projected area (m^2) seen along unit directions (m, 3) in the object frame."""
        v, f = self.solid_mesh()
        return mesh_projected_area(v, f, directions)

    def solid_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """All parts as one (vertices, faces) mesh."""
        vs, fs, base = [], [], 0
        for p in self.parts():
            vs.append(np.asarray(p.vertices, float))
            fs.append(np.asarray(p.faces) + base)
            base += len(p.vertices)
        return np.concatenate(vs), np.concatenate(fs)


@dataclass(frozen=True)
class WhiteSquare(ObjectKind):
    """Flat white plastic square lying on the ground, ``size`` x ``size`` metres."""

    size: float = 1.0
    kind: str = field(init=False, default="square")

    def __post_init__(self) -> None:
        if not self.size > 0:
            raise WorldError(f"WhiteSquare.size={self.size!r}, expected > 0 (metres)")

    def parts(self) -> tuple[MeshPart, ...]:
        s = self.size / 2
        v, f, _ = _quad(-s, s, -s, s, 0.003)
        uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
        return (MeshPart(v, f, Material((1.0, 1.0, 1.0), _read_texture("white_plastic.png"),
                                        name="white plastic"), uv=uv),)

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.003])

    @property
    def radius_m(self) -> float:
        return self.size / math.sqrt(2)

    def true_area(self, directions: np.ndarray) -> np.ndarray:
        """``size^2 * sin(e)``, zero for ``e <= 0``."""
        d = _check_dirs(directions)
        return self.size**2 * np.clip(d[:, 2], 0.0, None)


@dataclass(frozen=True)
class PatternedCylinder(ObjectKind):
    """Upright cylinder (default 2.5 m tall, 1.5 m diameter) with a printed pattern."""

    radius: float = 0.75
    height: float = 2.5
    sections: int = 96
    kind: str = field(init=False, default="cylinder")

    def __post_init__(self) -> None:
        for key in ("radius", "height"):
            if not getattr(self, key) > 0:
                raise WorldError(f"{type(self).__name__}.{key}={getattr(self, key)!r}, "
                                 "expected > 0 (metres)")
        if self.sections < 8:
            raise WorldError(f"{type(self).__name__}.sections={self.sections!r}, expected >= 8")

    def _materials(self) -> tuple[Material, Material]:
        side = Material((1.0, 1.0, 1.0), _read_texture("cylinder_pattern.png"), name="pattern")
        lid = Material((25 / 255, 55 / 255, 225 / 255), name="blue lid")
        return side, lid

    def parts(self) -> tuple[MeshPart, ...]:
        (v, f, n, uv), (cv, cf) = _cylinder(self.radius, self.height, self.sections)
        side_m, lid_m = self._materials()
        return (MeshPart(v, f, side_m, normals=n, uv=uv), MeshPart(cv, cf, lid_m))

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.height / 2])

    @property
    def radius_m(self) -> float:
        return math.hypot(self.radius, self.height / 2)

    @property
    def near_side_m(self) -> float:
        """The radius: the top and bottom rims' near points form the silhouette's edges."""
        return self.radius

    def true_area(self, directions: np.ndarray) -> np.ndarray:
        """``2 r h cos(e) + pi r^2 sin(e)`` (lid term dropped below the horizon).

        The ideal cylinder; the rendered one is a ``sections``-gon prism whose silhouette width is
        between ``2 r cos(pi / sections)`` and ``2 r`` (0.02% low on average for 96 sections; its
        lid 0.07% low).
        """
        d = _check_dirs(directions)
        cos_e = np.hypot(d[:, 0], d[:, 1])
        sin_e = np.clip(d[:, 2], 0.0, None)
        r, h = self.radius, self.height
        return 2 * r * h * cos_e + np.pi * r * r * sin_e


@dataclass(frozen=True)
class WaterTank(PatternedCylinder):
    """Corrugated-iron rain-water tank (clutter), a cylinder with a grey finish."""

    radius: float = 1.6
    height: float = 2.2
    sections: int = 48
    kind: str = field(init=False, default="tank")

    def _materials(self) -> tuple[Material, Material]:
        stripes = np.tile(np.array([[150, 158, 150], [120, 128, 122]], np.uint8)[None], (4, 32, 1))
        stripes = np.repeat(stripes.reshape(4, 64, 3)[:1], 8, axis=0)
        side = Material((1.0, 1.0, 1.0), np.ascontiguousarray(stripes.transpose(1, 0, 2)),
                        name="corrugated iron")
        return side, Material((0.55, 0.58, 0.56), name="tank roof")


@dataclass(frozen=True)
class UtilityVehicle(ObjectKind):
    """4WD utility (5.0 x 1.9 x 1.8 m) from ``assets/meshes/utility_vehicle.obj``; x = nose."""

    mesh_file: str = "utility_vehicle.obj"
    kind: str = field(init=False, default="vehicle")

    @cached_property
    def _groups(self):
        return load_obj_groups(ASSETS_DIR / "meshes" / self.mesh_file)

    def parts(self) -> tuple[MeshPart, ...]:
        mats = {
            "paint": Material((1.0, 1.0, 1.0), _read_texture("vehicle_paint.png"), name="paint"),
            "glass": Material((0.05, 0.07, 0.08), name="glass"),
            "tyre": Material((0.04, 0.04, 0.04), name="tyre"),
            "trim": Material((0.35, 0.35, 0.36), name="trim"),
        }
        return tuple(MeshPart(v, f, mats.get(g, Material(name=g)))
                     for g, (v, f) in self._groups.items())

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.9])

    @property
    def near_side_m(self) -> float:
        """Half the body width (the side-on view)."""
        return 0.95


@dataclass(frozen=True)
class Shed(ObjectKind):
    """Galvanised shed: a box with a low gable roof (convex)."""

    length: float = 8.0
    width: float = 6.0
    wall_height: float = 3.0
    ridge_height: float = 4.0
    kind: str = field(init=False, default="shed")

    def _hull(self):
        L, W, h, H = self.length / 2, self.width / 2, self.wall_height, self.ridge_height
        v = np.array([[-L, -W, 0], [L, -W, 0], [L, W, 0], [-L, W, 0],
                      [-L, -W, h], [L, -W, h], [L, W, h], [-L, W, h],
                      [-L, 0, H], [L, 0, H]], float)
        f = np.array([[0, 2, 1], [0, 3, 2], [0, 1, 5], [0, 5, 4], [2, 3, 7], [2, 7, 6],
                      [1, 2, 6], [1, 6, 5], [3, 0, 4], [3, 4, 7],
                      [4, 5, 9], [4, 9, 8], [6, 7, 8], [6, 8, 9], [5, 6, 9], [7, 4, 8]])
        return v, f

    def parts(self) -> tuple[MeshPart, ...]:
        v, f = self._hull()
        return (MeshPart(v, f, Material((0.62, 0.63, 0.65), name="galvanised")),)

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.ridge_height / 2])

    def true_area(self, directions: np.ndarray) -> np.ndarray:
        """Convex closed form ``1/2 sum |n . d| A`` over the closed hull (floor included)."""
        v, f = self._hull()
        return convex_mesh_projected_area(v, f, directions)


@dataclass(frozen=True)
class Tree(ObjectKind):
    """Eucalypt-like tree: a trunk and a lumpy canopy (non-convex; area from the mesh)."""

    height: float = 9.0
    canopy_radius: float = 3.0
    seed: int = 0
    kind: str = field(init=False, default="tree")

    def parts(self) -> tuple[MeshPart, ...]:
        import trimesh

        (tv, tf, tn, _uv), _ = _cylinder(0.25, self.height * 0.6, 12, cap=False)
        sph = trimesh.creation.icosphere(subdivisions=2, radius=self.canopy_radius)
        rng = np.random.default_rng(self.seed)
        bump = 1.0 + 0.15 * rng.standard_normal(len(sph.vertices))
        cv = sph.vertices * bump[:, None] * [1.0, 1.0, 0.75]
        cv = cv + np.array([0.0, 0.0, self.height - self.canopy_radius * 0.75])
        leaves = Material((0.16, 0.26, 0.12), name="leaves")
        return (MeshPart(tv, tf, Material((0.35, 0.27, 0.2), name="bark"), normals=tn),
                MeshPart(cv, np.asarray(sph.faces), leaves))

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.height / 2])


@dataclass(frozen=True)
class FenceLine(ObjectKind):
    """Straight fence along the object's x axis: posts every ``spacing`` m and three wires."""

    length: float = 100.0
    spacing: float = 4.0
    post_height: float = 1.2
    kind: str = field(init=False, default="fence")

    def parts(self) -> tuple[MeshPart, ...]:
        n_posts = int(self.length // self.spacing) + 1
        xs = np.linspace(-self.length / 2, self.length / 2, n_posts)
        boxes = [_box(x - 0.05, x + 0.05, -0.05, 0.05, 0.0, self.post_height) for x in xs]
        for z in (0.4, 0.75, 1.1):
            boxes.append(_box(-self.length / 2, self.length / 2, -0.01, 0.01, z - 0.01, z + 0.01))
        vs, fs, base = [], [], 0
        for v, f in boxes:
            vs.append(v)
            fs.append(f + base)
            base += len(v)
        return (MeshPart(np.concatenate(vs), np.concatenate(fs),
                         Material((0.45, 0.42, 0.38), name="fence")),)

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.post_height / 2])


@dataclass(frozen=True)
class Road(ObjectKind):
    """Straight gravel road along the object's x axis, flat on the ground (ground layer)."""

    length: float = 400.0
    width: float = 6.0
    kind: str = field(init=False, default="road")
    layer: str = field(init=False, default="ground")

    def parts(self) -> tuple[MeshPart, ...]:
        v, f, uv = _quad(-self.length / 2, self.length / 2, -self.width / 2, self.width / 2, 0.0)
        return (MeshPart(v, f, Material((0.52, 0.48, 0.42), name="gravel"), uv=uv),)

    def true_area(self, directions: np.ndarray) -> np.ndarray:
        d = _check_dirs(directions)
        return self.length * self.width * np.clip(d[:, 2], 0.0, None)


@dataclass(frozen=True)
class Dam(ObjectKind):
    """Farm dam: a disc of muddy water on the ground (ground layer)."""

    radius: float = 15.0
    kind: str = field(init=False, default="dam")
    layer: str = field(init=False, default="ground")

    def parts(self) -> tuple[MeshPart, ...]:
        n = 64
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        v = np.concatenate([[[0.0, 0.0, 0.0]], np.c_[self.radius * np.cos(a),
                                                      self.radius * np.sin(a), np.zeros(n)]])
        f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
        return (MeshPart(v, f, Material((0.36, 0.32, 0.24), name="muddy water")),)

    def true_area(self, directions: np.ndarray) -> np.ndarray:
        d = _check_dirs(directions)
        return np.pi * self.radius**2 * np.clip(d[:, 2], 0.0, None)


@dataclass(frozen=True)
class Ground(ObjectKind):
    """The field's ground plane, ``extent`` x ``extent`` metres, tiled grass texture."""

    extent: float = 4000.0
    tile_m: float = 4.0
    kind: str = field(init=False, default="ground")
    layer: str = field(init=False, default="ground")

    def parts(self) -> tuple[MeshPart, ...]:
        e = self.extent / 2
        v, f, uv = _quad(-e, e, -e, e, 0.0, uv_scale=self.tile_m)
        return (MeshPart(v, f, Material((1.0, 1.0, 1.0), _read_texture("ground_grass.png"),
                                        name="grass"), uv=uv),)

    def true_area(self, directions: np.ndarray) -> np.ndarray:
        d = _check_dirs(directions)
        return self.extent**2 * np.clip(d[:, 2], 0.0, None)


# ----------------------------------------------------------------------------- placement
@dataclass(frozen=True)
class WorldObject:
    """An object kind placed in the field.

    Parameters
    ----------
    object_id : int
        Unique id (>= 1), also the renderer's instance id.
    kind : ObjectKind
        What it is.
    position_enu : (3,) float
        Position of the object frame's origin (footprint centre on the ground), ENU metres.
    yaw : float
        Rotation about up, radians, counter-clockwise from east.
    name : str
        Label.
    """

    object_id: int
    kind: ObjectKind
    position_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.object_id, int | np.integer) or self.object_id < 1:
            raise WorldError(f"WorldObject.object_id={self.object_id!r}, expected an int >= 1")
        p = np.asarray(self.position_enu, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise WorldError(
                f"WorldObject {self.object_id}: position_enu={self.position_enu!r}, expected "
                "3 finite numbers"
            )
        if not math.isfinite(self.yaw):
            raise WorldError(f"WorldObject {self.object_id}: yaw={self.yaw!r}, expected finite")

    @property
    def object_to_enu(self) -> np.ndarray:
        """(4, 4) rigid transform of the object frame into ENU."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = self.position_enu
        return T

    @property
    def centre_enu(self) -> np.ndarray:
        """(3,) the object's centre in ENU."""
        T = self.object_to_enu
        return T[:3, :3] @ self.kind.centre + T[:3, 3]

    def view_direction(self, camera_enu: np.ndarray) -> np.ndarray:
        """Unit vector(s) (m, 3) from the object's centre to camera position(s), object frame."""
        cam = np.atleast_2d(np.asarray(camera_enu, dtype=np.float64))
        d = cam - self.centre_enu
        d_obj = d @ self.object_to_enu[:3, :3]
        return d_obj / np.linalg.norm(d_obj, axis=1, keepdims=True)

    def known_object(self) -> KnownObject:
        """The observer's knowledge of this object (pose, centre, size) for association."""
        return KnownObject(int(self.object_id), self.kind.kind, self.object_to_enu,
                           self.centre_enu, self.kind.radius_m,
                           min(self.kind.near_side_m, self.kind.radius_m), self.kind.top_m)

    def render_item(self) -> RenderItem:
        """Plain renderer input."""
        return RenderItem(int(self.object_id), self.kind.parts(), self.object_to_enu,
                          layer=self.kind.layer, name=self.name or self.kind.kind)


@dataclass(frozen=True)
class Field:
    """The whole field: ground plus objects.

    Parameters
    ----------
    objects : tuple of WorldObject
        Objects with unique ids.
    ground : Ground
        The ground plane (id :attr:`ground_id`).
    ground_id : int
        Renderer id of the ground.
    """

    objects: tuple[WorldObject, ...]
    ground: Ground = field(default_factory=Ground)
    ground_id: int = 1

    def __post_init__(self) -> None:
        ids = [o.object_id for o in self.objects] + [self.ground_id]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise WorldError(f"Field: duplicate object ids {dup} (ground_id={self.ground_id})")

    def by_id(self, object_id: int) -> WorldObject:
        """The object with this id."""
        for o in self.objects:
            if o.object_id == object_id:
                return o
        raise WorldError(f"Field: no object with id {object_id!r}; "
                         f"ids are {[o.object_id for o in self.objects]}")

    def of_kind(self, kind: str) -> tuple[WorldObject, ...]:
        """Objects whose ``kind.kind`` is ``kind``."""
        return tuple(o for o in self.objects if o.kind.kind == kind)

    def known_objects(self) -> list[KnownObject]:
        """Every object as a ``sensors.observe.KnownObject`` (clutter included; association
        ignores kinds the segmentation does not detect)."""
        return [o.known_object() for o in self.objects]

    def render_items(self) -> list[RenderItem]:
        """Ground, then ground-layer objects, then solids, as ``sensors.render.RenderItem``."""
        ground = RenderItem(self.ground_id, self.ground.parts(), np.eye(4), layer="ground",
                            name="ground")
        return [ground] + [o.render_item() for o in self.objects]


def paper_field() -> Field:
    """A field like the paper's trial site (section 3), centred on the ENU origin.

    Artificial features: 4 white squares, 2 patterned cylinders, the utility vehicle.
    Clutter: 4 trees, a shed, a water tank, a fence line, a road and a dam.
    Ids: squares 10-13, cylinders 20-21, vehicle 30, clutter >= 100, ground 1.
    """
    objs = [
        WorldObject(10, WhiteSquare(), (-12.0, 8.0, 0.0), 0.3, "square 1"),
        WorldObject(11, WhiteSquare(), (14.0, 10.0, 0.0), 1.1, "square 2"),
        WorldObject(12, WhiteSquare(), (10.0, -14.0, 0.0), 0.0, "square 3"),
        WorldObject(13, WhiteSquare(), (-16.0, -12.0, 0.0), 0.7, "square 4"),
        WorldObject(20, PatternedCylinder(), (0.0, 0.0, 0.0), 0.0, "cylinder 1"),
        WorldObject(21, PatternedCylinder(), (25.0, 2.0, 0.0), 1.0, "cylinder 2"),
        WorldObject(30, UtilityVehicle(), (-4.0, -22.0, 0.0), math.radians(30), "ute"),
        WorldObject(100, Tree(seed=1), (-45.0, 30.0, 0.0), 0.0, "tree 1"),
        WorldObject(101, Tree(height=11.0, canopy_radius=3.5, seed=2), (52.0, 38.0, 0.0), 0.0,
                    "tree 2"),
        WorldObject(102, Tree(height=7.0, canopy_radius=2.5, seed=3), (40.0, -48.0, 0.0), 0.0,
                    "tree 3"),
        WorldObject(103, Tree(seed=4), (-60.0, -35.0, 0.0), 0.0, "tree 4"),
        WorldObject(110, Shed(), (-70.0, 60.0, 0.0), 0.2, "shed"),
        WorldObject(111, WaterTank(), (-58.0, 62.0, 0.0), 0.0, "water tank"),
        WorldObject(112, FenceLine(), (0.0, 75.0, 0.0), 0.0, "fence"),
        WorldObject(113, Road(), (0.0, -80.0, 0.0), 0.05, "road"),
        WorldObject(114, Dam(), (85.0, -5.0, 0.0), 0.0, "dam"),
    ]
    return Field(tuple(objs))
