"""Object shapes: meshes, materials and the ground-truth projected area of each kind.

Every shape has its own frame: origin on the ground at the footprint centre, z up, x along the
object's "forward" (the vehicle's nose). Ground-truth projected area
``true_area(directions (m, 3)) -> (m,)`` (m^2, orthographic projection along the direction):

* :class:`WhiteSquare`: ``A = s^2 sin(e)`` (0 below the horizon).
* :class:`PatternedCylinder`, :class:`WaterTank`: ``A = 2 r h cos(e) + pi r^2 sin(e)`` (lid only,
  the base is on the ground; for ``e < 0`` the lid term is dropped).
* convex closed meshes (:class:`Shed`): ``A = 1/2 sum_f |n_f . d| A_f``.
* anything else (:class:`UtilityVehicle`, :class:`Tree`): the area of the union of the projected
  triangles, rasterised on a fine grid (:func:`~sim.world.geometry.mesh_projected_area`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from sensors.render import Material, MeshPart
from sim.errors import WorldError
from sim.world.assets import ASSETS_DIR, load_obj_groups, read_texture
from sim.world.geometry import _check_dirs, convex_mesh_projected_area, mesh_projected_area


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


@dataclass(frozen=True)
class ObjectShape:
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
        return _merge((p.vertices, p.faces) for p in self.parts())


def _merge(meshes) -> tuple[np.ndarray, np.ndarray]:
    """Meshes ``(vertices (n_i, 3), faces (m_i, 3))`` as one: vertices stacked, faces
    re-indexed."""
    vs, fs, base = [], [], 0
    for v, f in meshes:
        vs.append(np.asarray(v, float))
        fs.append(np.asarray(f) + base)
        base += len(v)
    return np.concatenate(vs), np.concatenate(fs)


class _Flat:
    """A flat horizontal shape of area ``flat_area`` (m^2): seen along ``d`` its projected
    area is ``flat_area * max(d_z, 0)`` (from below, nothing)."""

    def true_area(self, directions: np.ndarray) -> np.ndarray:
        d = _check_dirs(directions)
        return self.flat_area * np.clip(d[:, 2], 0.0, None)


@dataclass(frozen=True)
class WhiteSquare(_Flat, ObjectShape):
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
        return (MeshPart(v, f, Material((1.0, 1.0, 1.0), read_texture("white_plastic.png"),
                                        name="white plastic"), uv=uv),)

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.003])

    @property
    def radius_m(self) -> float:
        return self.size / math.sqrt(2)

    @property
    def flat_area(self) -> float:
        """``size^2``: seen from elevation ``e`` the area is ``size^2 * sin(e)``, zero for
        ``e <= 0``."""
        return self.size**2


@dataclass(frozen=True)
class PatternedCylinder(ObjectShape):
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
        side = Material((1.0, 1.0, 1.0), read_texture("cylinder_pattern.png"), name="pattern")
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
class UtilityVehicle(ObjectShape):
    """4WD utility (5.0 x 1.9 x 1.8 m) from ``assets/meshes/utility_vehicle.obj``; x = nose."""

    mesh_file: str = "utility_vehicle.obj"
    kind: str = field(init=False, default="vehicle")

    @cached_property
    def _groups(self):
        return load_obj_groups(ASSETS_DIR / "meshes" / self.mesh_file)

    def parts(self) -> tuple[MeshPart, ...]:
        mats = {
            "paint": Material((1.0, 1.0, 1.0), read_texture("vehicle_paint.png"), name="paint"),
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
class Shed(ObjectShape):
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
class Tree(ObjectShape):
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
class FenceLine(ObjectShape):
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
        v, f = _merge(boxes)
        return (MeshPart(v, f, Material((0.45, 0.42, 0.38), name="fence")),)

    @property
    def centre(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.post_height / 2])


@dataclass(frozen=True)
class Road(_Flat, ObjectShape):
    """Straight gravel road along the object's x axis, flat on the ground (ground layer)."""

    length: float = 400.0
    width: float = 6.0
    kind: str = field(init=False, default="road")
    layer: str = field(init=False, default="ground")

    def parts(self) -> tuple[MeshPart, ...]:
        v, f, uv = _quad(-self.length / 2, self.length / 2, -self.width / 2, self.width / 2, 0.0)
        return (MeshPart(v, f, Material((0.52, 0.48, 0.42), name="gravel"), uv=uv),)

    @property
    def flat_area(self) -> float:
        return self.length * self.width


@dataclass(frozen=True)
class Dam(_Flat, ObjectShape):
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

    @property
    def flat_area(self) -> float:
        return np.pi * self.radius**2


@dataclass(frozen=True)
class Ground(_Flat, ObjectShape):
    """The field's ground plane, ``extent`` x ``extent`` metres, tiled grass texture."""

    extent: float = 4000.0
    tile_m: float = 4.0
    kind: str = field(init=False, default="ground")
    layer: str = field(init=False, default="ground")

    def parts(self) -> tuple[MeshPart, ...]:
        e = self.extent / 2
        v, f, uv = _quad(-e, e, -e, e, 0.0, uv_scale=self.tile_m)
        return (MeshPart(v, f, Material((1.0, 1.0, 1.0), read_texture("ground_grass.png"),
                                        name="grass"), uv=uv),)

    @property
    def flat_area(self) -> float:
        return self.extent**2
