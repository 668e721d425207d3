"""Off-screen OpenGL renderer (moderngl, headless EGL): RGB, instance ids and depth.

The renderer takes plain data only: :class:`MeshPart` (vertices, faces, normals, uv),
:class:`Material` (base reflectance and optional texture), :class:`RenderItem` (one object instance:
its parts, an integer id and an ``object_to_enu`` pose) and :class:`Lighting`. It does not import
``sim``.

Usage::

    scene = Scene(items, Lighting())          # uploads meshes once (creates an EGL context)
    scene.set_pose(item_id, object_to_enu)    # for moving objects
    out = scene.render(cam_to_enu, camera)    # RenderOutput(rgb, ids, depth)

Each frame is drawn twice: a colour pass into a 4x multisampled target that is resolved by a
box-filter shader (the anti-aliased RGB), and an exact single-sample pass that writes the
instance id (``int32``) and the inverse camera depth (``float32``) of the surface at each pixel
centre. Lens distortion is applied by rendering a slightly wider pinhole image (same ``fx, fy``)
and remapping it with ``cv2.remap``: bilinear for RGB, nearest-pixel for ids and depth (so ids
stay exact labels; the label of a distorted pixel is sampled up to ``0.5 / id_supersample`` px
from its centre, see :class:`Scene`).

Shading is linear: ``rgb = reflectance * (ambient + sun * max(n . s, 0))`` with ``ambient + sun``
= 1 by default, stored as 8-bit (255 = a white surface facing the sun). Layers: items with
``layer="ground"`` are drawn first, in the given order, without depth testing (the ground and flat
decals lying on it: road, dam); ``"solid"`` items are drawn after with depth testing, so nothing
on the ground z-fights with it.

Passes are optional: ``render(..., ids=False)`` skips the id / depth pass (the camera chain
needs only the colour), and :meth:`Scene.render_windows` rasterises only given image windows of
the frame (scissored colour pass and resolve, same 4x MSAA, same sample positions, same remap),
so each window's pixels equal those of the whole-frame render.

Threads: llvmpipe rasterises on its own threads (``LP_NUM_THREADS``, read when the context is
created, see :func:`create_context`); moderngl's calls do not release the GIL, so the renderer
waits for the rasteriser in ``glFinish`` called through ctypes (which releases it) before the
resolve and before the read-back, letting a worker thread's Python run meanwhile.

The GL backend is imported lazily (at :class:`Scene` construction); a missing ``libEGL`` /
``libGL`` raises :class:`sensors.errors.DependencyNotInstalled` naming the library and the fix.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from sensors.camera import CameraModel, check_pose
from sensors.errors import DependencyNotInstalled, SensorValueError

__all__ = [
    "Lighting",
    "Material",
    "MeshPart",
    "RenderItem",
    "RenderOutput",
    "Scene",
    "create_context",
]

_NEAR = 0.5
_FAR = 20000.0

_COLOUR_VS = """
#version 330
uniform mat4 mvp;
uniform mat3 normal_mat;
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
out vec3 v_n;
out vec2 v_uv;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    v_n = normal_mat * in_normal;
    v_uv = in_uv;
}
"""

_COLOUR_FS = """
#version 330
uniform sampler2D tex;
uniform vec3 base;
uniform vec3 sun_dir;
uniform float sun;
uniform float ambient;
in vec3 v_n;
in vec2 v_uv;
out vec4 f_colour;
void main() {
    float ndl = max(dot(normalize(v_n), sun_dir), 0.0);
    vec3 c = texture(tex, v_uv).rgb * base * (ambient + sun * ndl);
    f_colour = vec4(c, 1.0);
}
"""

_ID_VS = """
#version 330
uniform mat4 mvp;
uniform mat4 mv;
in vec3 in_pos;
out float v_z;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    v_z = (mv * vec4(in_pos, 1.0)).z;
}
"""

_ID_FS = """
#version 330
uniform int obj_id;
in float v_z;
layout(location = 0) out int f_id;
layout(location = 1) out float f_invz;
void main() {
    f_id = obj_id;
    f_invz = 1.0 / v_z;
}
"""


_RESOLVE_VS = """
#version 330
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""

# Box-filter MSAA resolve in a shader: on llvmpipe ~3x faster than glBlitFramebuffer.
_RESOLVE_FS = """
#version 330
uniform sampler2DMS tex;
uniform int samples;
out vec4 f_colour;
void main() {
    ivec2 q = ivec2(gl_FragCoord.xy);
    vec4 acc = vec4(0.0);
    for (int i = 0; i < samples; ++i) acc += texelFetch(tex, q, i);
    f_colour = acc / float(samples);
}
"""


def resolve_shader(samples: int) -> str:
    """:data:`_RESOLVE_FS` with its loop over ``samples`` (>= 1) samples unrolled.

    The same sums in the same order and the same division, so the same resolved bytes
    (``tests/sensors/test_render_fast.py``); llvmpipe runs it ~30 % faster than the loop over a
    uniform count.
    """
    if not (isinstance(samples, int) and samples >= 1):
        raise SensorValueError(f"resolve_shader: samples={samples!r}, expected an integer >= 1")
    body = "\n".join(["    vec4 acc = vec4(0.0);"]
                      + [f"    acc += texelFetch(tex, q, {i});" for i in range(samples)])
    return _RESOLVE_FS.replace(
        "    vec4 acc = vec4(0.0);\n"
        "    for (int i = 0; i < samples; ++i) acc += texelFetch(tex, q, i);", body)


@lru_cache(maxsize=1)
def _gl_finish_fn():
    """``glFinish`` of libGL through ctypes (a foreign call releases the GIL), or None."""
    name = ctypes.util.find_library("GL") or "libGL.so.1"
    try:
        fn = ctypes.CDLL(name).glFinish
    except (OSError, AttributeError):
        return None
    fn.restype = None
    fn.argtypes = []
    return fn


def create_context(backend: str = "egl", raster_threads: int | None = None) -> Any:
    """Create a headless moderngl context (EGL by default).

    Parameters
    ----------
    backend : str
        glcontext backend.
    raster_threads : int, optional
        llvmpipe rasteriser threads: sets ``LP_NUM_THREADS`` (process environment, read by Mesa
        when it creates its first context) unless the user has set it already; None leaves
        Mesa's default (one thread per CPU). Ignored by hardware drivers.

    Raises
    ------
    DependencyNotInstalled
        If moderngl is not installed, or the EGL / OpenGL system libraries are missing or cannot
        create a context; the message names the library and how to install it.
    """
    try:
        import moderngl
    except ImportError as exc:
        raise DependencyNotInstalled(
            f"sensors.render needs the Python package 'moderngl' ({exc}); "
            "install it with: pip install moderngl glcontext"
        ) from exc
    if raster_threads is not None:
        if not isinstance(raster_threads, int) or raster_threads < 0:
            raise SensorValueError(
                f"create_context: raster_threads={raster_threads!r}, expected an integer >= 0"
            )
        os.environ.setdefault("LP_NUM_THREADS", str(raster_threads))
    try:
        return moderngl.create_standalone_context(require=330, backend=backend)
    except Exception as exc:  # glcontext raises plain Exception subclasses
        raise DependencyNotInstalled(
            f"could not create a headless OpenGL context with backend={backend!r} ({exc}). "
            "The renderer needs the system libraries libEGL.so.1 and libGL.so.1 (OpenGL >= 3.3; "
            "Mesa llvmpipe works without a GPU). Fix: apt-get install libegl1 libgl1 "
            "libgl1-mesa-dri (Debian/Ubuntu) or dnf install mesa-libEGL mesa-libGL (Fedora)."
        ) from exc


@dataclass(frozen=True)
class Material:
    """Surface reflectance.

    Parameters
    ----------
    base_colour : (3,) float
        Linear RGB reflectance in [0, 1]; multiplies the texture.
    texture : (h, w, 3) uint8, optional
        Linear RGB texture (row 0 = top, i.e. ``v = 1``); white if None.
    repeat : bool
        Wrap the texture (True) or clamp at its edges.
    name : str
        For error messages and debugging.
    """

    base_colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    texture: np.ndarray | None = None
    repeat: bool = True
    name: str = "material"

    def __post_init__(self) -> None:
        c = np.asarray(self.base_colour, dtype=np.float64)
        if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0) or np.any(c > 1):
            raise SensorValueError(
                f"Material {self.name!r}: base_colour={self.base_colour!r}, expected 3 values "
                "in [0, 1]"
            )
        if self.texture is not None:
            t = np.asarray(self.texture)
            if t.ndim != 3 or t.shape[2] != 3 or t.dtype != np.uint8 or min(t.shape[:2]) < 1:
                raise SensorValueError(
                    f"Material {self.name!r}: texture has shape {t.shape} dtype {t.dtype}, "
                    "expected (h, w, 3) uint8"
                )


@dataclass(frozen=True)
class MeshPart:
    """Triangle mesh in its object's frame, with one material.

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions, metres, object frame.
    faces : (m, 3) int
        Vertex indices, counter-clockwise seen from outside.
    material : Material
        Its material.
    normals : (n, 3) float, optional
        Unit vertex normals; if None, faces are flat-shaded (vertices are unshared on upload).
    uv : (n, 2) float, optional
        Texture coordinates; zeros if None.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material: Material = field(default_factory=Material)
    normals: np.ndarray | None = None
    uv: np.ndarray | None = None

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise SensorValueError(f"MeshPart.vertices has shape {v.shape}, expected finite (n, 3)")
        if f.ndim != 2 or f.shape[1] != 3 or f.size == 0:
            raise SensorValueError(f"MeshPart.faces has shape {f.shape}, expected (m, 3), m >= 1")
        if f.min() < 0 or f.max() >= v.shape[0]:
            raise SensorValueError(
                f"MeshPart.faces index range [{f.min()}, {f.max()}] outside 0 .. {v.shape[0] - 1}"
            )
        for key, cols in (("normals", 3), ("uv", 2)):
            a = getattr(self, key)
            if a is not None and np.shape(a) != (v.shape[0], cols):
                raise SensorValueError(
                    f"MeshPart.{key} has shape {np.shape(a)}, expected ({v.shape[0]}, {cols})"
                )

    def interleaved(self) -> np.ndarray:
        """(k, 8) float32 rows ``x y z nx ny nz u v``, one per triangle corner (k = 3 m)."""
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces, dtype=np.int64)
        tri = v[f]  # (m, 3, 3)
        if self.normals is None:
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            ln = np.linalg.norm(n, axis=1, keepdims=True)
            n = np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)
            nrm = np.repeat(n[:, None, :], 3, axis=1)
        else:
            nrm = np.asarray(self.normals, dtype=np.float64)[f]
        uv = np.zeros((f.shape[0], 3, 2)) if self.uv is None else np.asarray(self.uv)[f]
        out = np.concatenate([tri, nrm, uv], axis=2).reshape(-1, 8)
        return np.ascontiguousarray(out, dtype=np.float32)


@dataclass(frozen=True)
class RenderItem:
    """One object instance to draw.

    Parameters
    ----------
    instance_id : int
        Written to the id buffer, >= 1 (0 is the sky / nothing), < 2**31.
    parts : tuple of MeshPart
        Its meshes and materials.
    object_to_enu : (4, 4) float
        Initial pose (rigid transform object frame -> ENU).
    layer : {"ground", "solid"}
        Draw layer (see module docstring).
    name : str
        For debugging.
    """

    instance_id: int
    parts: tuple[MeshPart, ...]
    object_to_enu: np.ndarray = field(default_factory=lambda: np.eye(4))
    layer: str = "solid"
    name: str = "item"

    def __post_init__(self) -> None:
        if not isinstance(self.instance_id, int | np.integer) or not 1 <= self.instance_id < 2**31:
            raise SensorValueError(
                f"RenderItem {self.name!r}: instance_id={self.instance_id!r}, expected an "
                "integer in 1 .. 2**31 - 1 (0 is reserved for the sky)"
            )
        if self.layer not in ("ground", "solid"):
            raise SensorValueError(
                f"RenderItem {self.name!r}: layer={self.layer!r}, expected 'ground' or 'solid'"
            )
        if len(self.parts) == 0:
            raise SensorValueError(f"RenderItem {self.name!r}: parts is empty")
        check_pose(f"RenderItem {self.name!r}.object_to_enu", self.object_to_enu)


@dataclass(frozen=True)
class Lighting:
    """Directional sun plus ambient light.

    Parameters
    ----------
    sun_direction_enu : (3,) float
        Direction *towards* the sun in ENU (normalised on use); must have a positive up component.
    sun : float
        Sun irradiance factor (>= 0).
    ambient : float
        Ambient (sky) irradiance factor (>= 0).
    sky_colour : (3,) float
        Linear RGB of the background where no surface is hit.
    """

    sun_direction_enu: tuple[float, float, float] = (0.35, -0.45, 0.82)
    sun: float = 0.75
    ambient: float = 0.25
    sky_colour: tuple[float, float, float] = (0.55, 0.7, 0.95)

    def __post_init__(self) -> None:
        d = np.asarray(self.sun_direction_enu, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
            raise SensorValueError(
                f"Lighting.sun_direction_enu={self.sun_direction_enu!r}, "
                "expected a non-zero 3-vector"
            )
        for key in ("sun", "ambient"):
            v = getattr(self, key)
            if not np.isfinite(v) or v < 0:
                raise SensorValueError(f"Lighting.{key}={v!r}, expected a finite value >= 0")

    @property
    def level_light(self) -> float:
        """The light on level ground: ``ambient + sun * max(sin(sun elevation), 0)`` (1: a
        white ground reads 255 under an overhead sun with ``ambient + sun = 1``).

        What sets the contrast of an object's outline against the ground in every image of
        the scene (the area model's ``light`` input, :class:`sensors.obsmodel.AreaInputs`).
        """
        d = np.asarray(self.sun_direction_enu, dtype=np.float64)
        return float(self.ambient + self.sun * max(d[2] / np.linalg.norm(d), 0.0))


@dataclass(frozen=True)
class RenderOutput:
    """One rendered frame (distorted, in the camera's own pixel grid).

    Attributes
    ----------
    rgb : (h, w, 3) uint8
        Linear scene radiance, anti-aliased (255 = white surface facing the sun).
    ids : (h, w) int32 or None
        Instance id of the surface at each pixel centre, 0 where only sky is seen (None when
        the id pass was skipped).
    depth : (h, w) float32 or None
        Camera z-depth (along the optical axis) of that surface, metres; ``inf`` for sky (None
        when the id pass was skipped).
    """

    rgb: np.ndarray
    ids: np.ndarray | None
    depth: np.ndarray | None


def _projection(fx: float, fy: float, cx: float, cy: float, w: int, h: int) -> np.ndarray:
    """OpenCV camera frame -> clip space such that window pixel (u + 0.5, v + 0.5) is (u, v).

    GL row 0 (bottom of the window) is image row v = 0, so a plain read-back is top-down.
    """
    n, f = _NEAR, _FAR
    return np.array(
        [
            [2 * fx / w, 0.0, 2 * (cx + 0.5) / w - 1.0, 0.0],
            [0.0, 2 * fy / h, 2 * (cy + 0.5) / h - 1.0, 0.0],
            [0.0, 0.0, (f + n) / (f - n), -2 * f * n / (f - n)],
            [0.0, 0.0, 1.0, 0.0],
        ]
    )


@dataclass
class _Target:
    """GL framebuffers and remap tables for one camera."""

    camera: CameraModel
    render_size: tuple[int, int]
    fx: float
    fy: float
    cx: float
    cy: float
    msaa_fbo: Any
    resolve_fbo: Any
    id_fbo: Any
    map1: np.ndarray | None = None
    map2: np.ndarray | None = None
    nearest_index: np.ndarray | None = None
    id_scale: int = 1

    def source_rect(self, window: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        """Render-grid rectangle ``(x0, y0, x1, y1)`` (half-open) that the bilinear remap of the
        image window ``(x0, y0, x1, y1)`` reads (the window itself without distortion)."""
        x0, y0, x1, y1 = window
        if self.map1 is None:
            return window
        src = self.map1[y0:y1, x0:x1].reshape(-1, 2)  # integer (floor) source coordinates
        rw, rh = self.render_size
        lo = src.min(axis=0)
        hi = src.max(axis=0)
        return (max(0, int(lo[0])), max(0, int(lo[1])), min(rw, int(hi[0]) + 2),
                min(rh, int(hi[1]) + 2))


class Scene:
    """GPU-resident scene: meshes uploaded once, rendered from any camera pose.

    Parameters
    ----------
    items : sequence of RenderItem
        Objects to draw; ids must be unique.
    lighting : Lighting
        Sun and ambient.
    msaa : int
        Samples of the colour pass (1 disables multisampling; clamped to the GL maximum).
    ctx : moderngl.Context, optional
        Existing context; created with :func:`create_context` if None.
    id_supersample : int
        With lens distortion the id / depth pass is rendered at this multiple of the pinhole
        resolution before the nearest-pixel remap, so the label at each distorted pixel is
        sampled within ``0.5 / id_supersample`` px of its centre (1: up to 0.5 px, fastest).
        Without distortion ids are sampled exactly at pixel centres whatever this is.
    anisotropy : float
        Anisotropic texture filtering (1: off; 4 sharpens the grass at grazing angles but costs
        ~2x colour-pass time on llvmpipe).
    texture_filter : {"bilinear_mipmap", "trilinear"}
        Minification filter: bilinear within the nearest mip level (default, ~15% cheaper on
        llvmpipe) or trilinear.
    raster_threads : int, optional
        llvmpipe rasteriser threads when the context is created here (:func:`create_context`).

    Raises
    ------
    SensorValueError
        Duplicate ids or bad items.
    DependencyNotInstalled
        No OpenGL / EGL.
    """

    def __init__(self, items, lighting: Lighting | None = None, msaa: int = 4, ctx=None,
                 id_supersample: int = 1, anisotropy: float = 1.0,
                 texture_filter: str = "bilinear_mipmap", raster_threads: int | None = None):
        items = list(items)
        ids = [it.instance_id for it in items]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise SensorValueError(f"Scene: duplicate instance_id(s) {dup}, expected unique ids")
        if not isinstance(msaa, int) or msaa < 1:
            raise SensorValueError(f"Scene: msaa={msaa!r}, expected an integer >= 1")
        if not isinstance(id_supersample, int) or not 1 <= id_supersample <= 4:
            raise SensorValueError(
                f"Scene: id_supersample={id_supersample!r}, expected an integer 1 .. 4"
            )
        self.id_supersample = id_supersample
        self.anisotropy = float(anisotropy)
        filters = {"bilinear_mipmap": "LINEAR_MIPMAP_NEAREST", "trilinear": "LINEAR_MIPMAP_LINEAR"}
        if texture_filter not in filters:
            raise SensorValueError(
                f"Scene: texture_filter={texture_filter!r}, expected one of {sorted(filters)}"
            )
        self._min_filter = filters[texture_filter]
        self.lighting = lighting or Lighting()
        self.ctx = ctx if ctx is not None else create_context(raster_threads=raster_threads)
        import moderngl

        self._mgl = moderngl
        self.msaa = min(msaa, int(self.ctx.max_samples)) if msaa > 1 else 0
        self._prog_c = self.ctx.program(vertex_shader=_COLOUR_VS, fragment_shader=_COLOUR_FS)
        self._prog_i = self.ctx.program(vertex_shader=_ID_VS, fragment_shader=_ID_FS)
        self._prog_r = self.ctx.program(vertex_shader=_RESOLVE_VS,
                                        fragment_shader=resolve_shader(max(self.msaa, 1)))
        self._tri_buf = self.ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], "f4").tobytes())
        self._tri_vao = self.ctx.vertex_array(self._prog_r, [(self._tri_buf, "2f", "in_pos")])
        self._textures: dict[int, Any] = {}
        white = np.full((1, 1, 3), 255, np.uint8)
        self._white = self._make_texture(white, True)
        self._items: dict[int, dict] = {}
        order = [it for it in items if it.layer == "ground"] + [
            it for it in items if it.layer == "solid"
        ]
        for it in order:
            parts = []
            for part in it.parts:
                buf = self.ctx.buffer(part.interleaved().tobytes())
                vao_c = self.ctx.vertex_array(
                    self._prog_c, [(buf, "3f 3f 2f", "in_pos", "in_normal", "in_uv")]
                )
                vao_i = self.ctx.vertex_array(self._prog_i, [(buf, "3f 20x", "in_pos")])
                mat = part.material
                tex = (
                    self._white if mat.texture is None
                    else self._texture_for(mat.texture, mat.repeat)
                )
                parts.append((vao_c, vao_i, tex, tuple(float(c) for c in mat.base_colour), buf))
            verts = np.concatenate([np.asarray(p.vertices, np.float64) for p in it.parts])
            lo, hi = verts.min(axis=0), verts.max(axis=0)
            centre = 0.5 * (lo + hi)
            self._items[it.instance_id] = {
                "pose": np.asarray(it.object_to_enu, dtype=np.float64).copy(),
                "layer": it.layer,
                "parts": parts,
                "name": it.name,
                # bounding sphere in the object frame (culling)
                "bound": (centre, float(np.linalg.norm(verts - centre, axis=1).max())),
            }
        # uniform handles, looked up once (a lookup per draw call costs as much as the call)
        self._uniforms = {
            True: {k: self._prog_c[k]
                   for k in ("mvp", "normal_mat", "base", "sun_dir", "sun", "ambient")},
            False: {k: self._prog_i[k] for k in ("mvp", "mv", "obj_id")},
        }
        self._targets: dict[CameraModel, _Target] = {}
        #: Items' bounding spheres in ENU, draw order: ((n, 3) centres, (n,) radii); None
        #: until first needed and after :meth:`set_pose`.
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------ resources
    def _make_texture(self, img: np.ndarray, repeat: bool):
        img = np.ascontiguousarray(np.asarray(img, np.uint8)[::-1])  # row 0 = bottom in GL
        h, w = img.shape[:2]
        tex = self.ctx.texture((w, h), 3, img.tobytes(), alignment=1)
        tex.repeat_x = tex.repeat_y = bool(repeat)
        if w > 1 or h > 1:
            tex.build_mipmaps()
            tex.filter = (getattr(self._mgl, self._min_filter), self._mgl.LINEAR)
            tex.anisotropy = self.anisotropy
        return tex

    def _texture_for(self, img: np.ndarray, repeat: bool):
        key = (id(img), repeat)
        if key not in self._textures:
            self._textures[key] = (self._make_texture(img, repeat), img)
        return self._textures[key][0]

    @property
    def renderer_string(self) -> str:
        """GL vendor / renderer / version of the context, e.g. ``"llvmpipe (LLVM 15...)"``."""
        info = self.ctx.info
        return f"{info['GL_RENDERER']} | {info['GL_VERSION']}"

    @property
    def item_ids(self) -> list[int]:
        """Instance ids in draw order."""
        return list(self._items)

    def set_pose(self, instance_id: int, object_to_enu: np.ndarray) -> None:
        """Move one item.

        Raises
        ------
        SensorValueError
            Unknown id or invalid transform.
        """
        if instance_id not in self._items:
            raise SensorValueError(
                f"set_pose: instance_id={instance_id!r} is not in the scene "
                f"(ids: {sorted(self._items)[:20]}...)"
            )
        T = check_pose("object_to_enu", object_to_enu)
        self._items[instance_id]["pose"] = T.copy()
        self._bounds = None

    def release(self) -> None:
        """Free GL resources (the scene cannot be used afterwards)."""
        for tgt in self._targets.values():
            fbos = [tgt.msaa_fbo, tgt.id_fbo]
            if tgt.resolve_fbo is not tgt.msaa_fbo:
                fbos.append(tgt.resolve_fbo)
            for fbo in fbos:
                for att in (*(fbo.color_attachments or ()), fbo.depth_attachment):
                    if att is not None:
                        att.release()
                fbo.release()
        self._targets.clear()
        for item in self._items.values():
            for vao_c, vao_i, _tex, _c, buf in item["parts"]:
                vao_c.release()
                vao_i.release()
                buf.release()
        self._items.clear()
        self._tri_vao.release()
        self._tri_buf.release()
        for tex, _img in self._textures.values():
            tex.release()
        self._textures.clear()

    # ------------------------------------------------------------------ targets
    def _target(self, camera: CameraModel) -> _Target:
        tgt = self._targets.get(camera)
        if tgt is not None:
            return tgt
        import cv2

        w, h = camera.width, camera.height
        fx, fy = camera.fx, camera.fy
        if camera.has_distortion:
            # Pinhole coordinates of the distorted image's border (and a margin of 2 px).
            u = np.arange(-1.0, w + 1.0)
            v = np.arange(-1.0, h + 1.0)
            border = np.concatenate([
                np.stack([u, np.full_like(u, -1.0)], 1), np.stack([u, np.full_like(u, h)], 1),
                np.stack([np.full_like(v, -1.0), v], 1), np.stack([np.full_like(v, w), v], 1),
            ])
            xy = camera.undistort_pixels(border)
            px = xy[:, 0] * fx + camera.cx
            py = xy[:, 1] * fy + camera.cy
            left = max(0, int(np.ceil(-px.min())) + 2)
            top = max(0, int(np.ceil(-py.min())) + 2)
            rw = max(w + left, int(np.ceil(px.max())) + left + 3)
            rh = max(h + top, int(np.ceil(py.max())) + top + 3)
            cx, cy = camera.cx + left, camera.cy + top
            uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            xy = camera.undistort_pixels(np.stack([uu.ravel(), vv.ravel()], 1))
            mx = (xy[:, 0] * fx + cx).reshape(h, w).astype(np.float32)
            my = (xy[:, 1] * fy + cy).reshape(h, w).astype(np.float32)
            map1, map2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
            k = self.id_supersample
            # pixel centre p of the 1x grid is at k * p + (k - 1) / 2 on the k-times finer grid
            iu = np.clip(np.rint(k * mx + (k - 1) / 2), 0, k * rw - 1).astype(np.int64)
            iv = np.clip(np.rint(k * my + (k - 1) / 2), 0, k * rh - 1).astype(np.int64)
            nearest = (iv * (k * rw) + iu).ravel().astype(np.intp)
        else:
            rw, rh, cx, cy = w, h, camera.cx, camera.cy
            map1 = map2 = nearest = None
            k = 1
        size = (rw, rh)
        ctx = self.ctx
        if self.msaa:
            msaa_fbo = ctx.framebuffer(
                [ctx.texture(size, 4, samples=self.msaa)],
                ctx.depth_renderbuffer(size, samples=self.msaa),
            )
            resolve_fbo = ctx.framebuffer([ctx.renderbuffer(size, 4)])
        else:
            msaa_fbo = ctx.framebuffer([ctx.renderbuffer(size, 4)], ctx.depth_renderbuffer(size))
            resolve_fbo = msaa_fbo
        id_size = (k * rw, k * rh)
        id_fbo = ctx.framebuffer(
            [ctx.renderbuffer(id_size, 1, dtype="i4"), ctx.renderbuffer(id_size, 1, dtype="f4")],
            ctx.depth_renderbuffer(id_size),
        )
        tgt = _Target(camera, size, fx, fy, cx, cy, msaa_fbo, resolve_fbo, id_fbo, map1, map2,
                      nearest, k)
        self._targets[camera] = tgt
        return tgt

    # ------------------------------------------------------------------ drawing
    def _in_view(self, tgt: _Target, world_to_cam: np.ndarray,
                 rect: tuple[int, int, int, int] | None) -> list[bool]:
        """Per item (draw order): may its bounding sphere reach the render-grid ``rect``
        (``(x0, y0, x1, y1)``, None: the whole render) in front of the near plane? Items that
        cannot are skipped: they would write no pixel there, so the image is unchanged."""
        rw, rh = tgt.render_size
        x0, y0, x1, y1 = (0, 0, rw, rh) if rect is None else rect
        # pixel i spans image coordinates i - 0.5 .. i + 0.5; one more pixel of slack
        tx0, tx1 = (x0 - 1.5 - tgt.cx) / tgt.fx, (x1 + 0.5 - tgt.cx) / tgt.fx
        ty0, ty1 = (y0 - 1.5 - tgt.cy) / tgt.fy, (y1 + 0.5 - tgt.cy) / tgt.fy
        planes = np.array([[1.0, 0.0, -tx0], [-1.0, 0.0, tx1], [0.0, 1.0, -ty0],
                           [0.0, -1.0, ty1]])
        planes /= np.linalg.norm(planes, axis=1, keepdims=True)
        if self._bounds is None:
            items = list(self._items.values())
            self._bounds = (
                np.array([it["pose"][:3, :3] @ it["bound"][0] + it["pose"][:3, 3]
                          for it in items]).reshape(-1, 3),
                np.array([it["bound"][1] for it in items], dtype=np.float64))
        centres, r = self._bounds
        c = centres @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]  # (n, 3) camera frame
        ok = (c[:, 2] + r > _NEAR) & np.all(c @ planes.T >= -r[:, None], axis=1)
        return ok.tolist()

    def _draw(self, tgt: _Target, world_to_cam: np.ndarray, colour: bool,
              keep: list[bool] | None = None) -> None:
        mgl = self._mgl
        k = 1 if colour else tgt.id_scale
        rw, rh = tgt.render_size
        P = _projection(k * tgt.fx, k * tgt.fy, k * tgt.cx + (k - 1) / 2,
                        k * tgt.cy + (k - 1) / 2, k * rw, k * rh)
        u = self._uniforms[colour]
        if colour:
            L = self.lighting
            s = np.asarray(L.sun_direction_enu, dtype=np.float64)
            u["sun_dir"].value = tuple(s / np.linalg.norm(s))
            u["sun"].value = float(L.sun)
            u["ambient"].value = float(L.ambient)
        depth_on = None
        for n, (iid, item) in enumerate(self._items.items()):
            if keep is not None and not keep[n]:
                continue
            want = item["layer"] == "solid"
            if want != depth_on:
                (self.ctx.enable if want else self.ctx.disable)(mgl.DEPTH_TEST)
                depth_on = want
            mv = world_to_cam @ item["pose"]
            mvp = (P @ mv).astype("f4")
            u["mvp"].write(mvp.T.tobytes())
            if colour:
                u["normal_mat"].write(item["pose"][:3, :3].astype("f4").T.tobytes())
            else:
                u["mv"].write(mv.astype("f4").T.tobytes())
                u["obj_id"].value = int(iid)
            for vao_c, vao_i, tex, base, _buf in item["parts"]:
                if colour:
                    tex.use(0)
                    u["base"].value = base
                    vao_c.render(mgl.TRIANGLES)
                else:
                    vao_i.render(mgl.TRIANGLES)
        self.ctx.disable(mgl.DEPTH_TEST)

    def finish(self) -> None:
        """Wait for the GL queue to drain, releasing the GIL meanwhile (ctypes ``glFinish``)."""
        fn = _gl_finish_fn()
        if fn is None:
            self.ctx.finish()
        else:
            fn()

    def _begin(self, cam_to_enu: np.ndarray, camera: CameraModel):
        T = check_pose("cam_to_enu", cam_to_enu)
        tgt = self._target(camera)
        R, t = T[:3, :3], T[:3, 3]
        world_to_cam = np.eye(4)
        world_to_cam[:3, :3] = R.T
        world_to_cam[:3, 3] = -R.T @ t
        return tgt, world_to_cam

    def _colour_pass(self, tgt: _Target, world_to_cam: np.ndarray,
                     rects: list[tuple[int, int, int, int]] | None) -> None:
        """Colour pass into the MSAA target and its resolve, whole frame or scissored to
        ``rects`` (render-grid ``(x0, y0, x1, y1)``); waits for the rasteriser without the GIL
        before the resolve (which would otherwise wait for it inside moderngl)."""
        sky = tuple(float(c) for c in self.lighting.sky_colour)
        boxes = [None] if rects is None else [(x0, y0, x1 - x0, y1 - y0)
                                             for x0, y0, x1, y1 in rects]
        for rect, box in zip([None] if rects is None else rects, boxes, strict=True):
            tgt.msaa_fbo.scissor = box
            tgt.msaa_fbo.use()
            tgt.msaa_fbo.clear(*sky, 1.0, depth=1.0, viewport=box)
            self._draw(tgt, world_to_cam, colour=True, keep=self._in_view(tgt, world_to_cam, rect))
        tgt.msaa_fbo.scissor = None
        self.finish()
        if tgt.resolve_fbo is not tgt.msaa_fbo:
            tgt.msaa_fbo.color_attachments[0].use(0)
            self._prog_r["samples"].value = self.msaa
            for box in boxes:
                tgt.resolve_fbo.scissor = box
                tgt.resolve_fbo.use()
                self._tri_vao.render(self._mgl.TRIANGLES)
            tgt.resolve_fbo.scissor = None
            self.finish()

    def render(
        self, cam_to_enu: np.ndarray, camera: CameraModel, timings: dict | None = None,
        ids: bool = True,
    ) -> RenderOutput:
        """Render one frame.

        Parameters
        ----------
        cam_to_enu : (4, 4) float
            Camera-to-ENU rigid transform; the camera frame is OpenCV (x right, y down, z fwd).
        camera : CameraModel
            Intrinsics and distortion; FBOs and remap tables are cached per camera.
        timings : dict, optional
            If given, set to the seconds taken by ``"render"`` (both GL passes and read-back),
            ``"remap"`` (distortion remap and depth conversion) and, within ``"render"``,
            ``"gl_colour"`` (MSAA colour pass + resolve), ``"gl_ids"`` (id / depth pass) and
            ``"readback"``.
        ids : bool
            Render the id / depth pass (False: ``ids`` and ``depth`` are None; the colour is
            the same).

        Returns
        -------
        RenderOutput
        """
        t0 = time.perf_counter()
        tgt, world_to_cam = self._begin(cam_to_enu, camera)
        rw, rh = tgt.render_size
        self._colour_pass(tgt, world_to_cam, None)
        ta = time.perf_counter()
        if ids:  # exact id + inverse depth pass (single sample, pixel centres)
            tgt.id_fbo.use()
            tgt.id_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            self._draw(tgt, world_to_cam, colour=False,
                       keep=self._in_view(tgt, world_to_cam, None))
            self.finish()
        tb = time.perf_counter()
        rgba = np.frombuffer(tgt.resolve_fbo.read(components=4), np.uint8).reshape(rh, rw, 4)
        if ids:
            idb = np.frombuffer(tgt.id_fbo.read(components=1, attachment=0, dtype="i4"),
                                np.int32)
            invz = np.frombuffer(tgt.id_fbo.read(components=1, attachment=1, dtype="f4"),
                                 np.float32)
        t1 = time.perf_counter()
        rgb = self._remap_rgb(tgt, rgba, None)
        id_img = depth = None
        if ids:
            if tgt.map1 is not None:
                idb = idb[tgt.nearest_index].reshape(camera.height, camera.width)
                invz = invz[tgt.nearest_index].reshape(camera.height, camera.width)
            else:  # id_scale is 1 without distortion
                idb = idb.reshape(rh, rw)
                invz = invz.reshape(rh, rw)
            with np.errstate(divide="ignore"):
                depth = np.divide(np.float32(1.0), invz)  # sky: 1 / 0 = inf
            id_img = np.ascontiguousarray(idb)
        t2 = time.perf_counter()
        if timings is not None:
            timings["render"] = t1 - t0
            timings["remap"] = t2 - t1
            timings["gl_colour"] = ta - t0
            timings["gl_ids"] = tb - ta
            timings["readback"] = t1 - tb
        return RenderOutput(rgb=rgb, ids=id_img, depth=depth)

    @staticmethod
    def _remap_rgb(tgt: _Target, rgba: np.ndarray,
                   window: tuple[int, int, int, int] | None,
                   origin: tuple[int, int] = (0, 0)) -> np.ndarray:
        """Distortion remap of a read-back RGBA block (whole render, or the source rectangle of
        an image ``window`` whose top-left render pixel is ``origin``) to RGB."""
        import cv2

        if tgt.map1 is None:
            return cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)
        if window is None:
            m1, m2 = tgt.map1, tgt.map2
        else:
            x0, y0, x1, y1 = window
            m1 = tgt.map1[y0:y1, x0:x1] - np.array(origin, np.int16)
            m2 = tgt.map2[y0:y1, x0:x1]
        return cv2.cvtColor(cv2.remap(rgba, m1, m2, cv2.INTER_LINEAR,
                                      borderMode=cv2.BORDER_REPLICATE), cv2.COLOR_RGBA2RGB)

    def render_windows(
        self, cam_to_enu: np.ndarray, camera: CameraModel, windows, timings: dict | None = None,
    ) -> list[np.ndarray]:
        """Render only some windows of the frame (colour only).

        The colour pass and the resolve are scissored to the render-grid rectangles that the
        windows' distortion remap reads; rasterisation (4x MSAA sample positions, shading,
        resolve) and the remap are those of :meth:`render`, so every returned pixel equals the
        same pixel of ``render(cam_to_enu, camera).rgb``.

        Parameters
        ----------
        cam_to_enu : (4, 4) float
        camera : CameraModel
        windows : sequence of (x0, y0, x1, y1) int
            Half-open pixel windows of the (distorted) image, inside ``0 .. width`` /
            ``0 .. height`` and non-empty.
        timings : dict, optional
            As :meth:`render` (``"gl_ids"`` is 0).

        Returns
        -------
        list of (y1 - y0, x1 - x0, 3) uint8
            The windows' linear radiance, in the order given.
        """
        wins = [tuple(int(v) for v in win) for win in windows]
        for i, (x0, y0, x1, y1) in enumerate(wins):
            if not (0 <= x0 < x1 <= camera.width and 0 <= y0 < y1 <= camera.height):
                raise SensorValueError(
                    f"render_windows: window {i} = {(x0, y0, x1, y1)} is empty or outside the "
                    f"{camera.width} x {camera.height} image"
                )
        t0 = time.perf_counter()
        tgt, world_to_cam = self._begin(cam_to_enu, camera)
        rects = [tgt.source_rect(win) for win in wins]
        if rects:
            self._colour_pass(tgt, world_to_cam, rects)
        ta = time.perf_counter()
        blocks = []
        for x0, y0, x1, y1 in rects:
            buf = tgt.resolve_fbo.read(viewport=(x0, y0, x1 - x0, y1 - y0), components=4)
            blocks.append(np.frombuffer(buf, np.uint8).reshape(y1 - y0, x1 - x0, 4))
        t1 = time.perf_counter()
        out = [self._remap_rgb(tgt, blk, win, rect[:2])
               for blk, win, rect in zip(blocks, wins, rects, strict=True)]
        t2 = time.perf_counter()
        if timings is not None:
            timings["render"] = t1 - t0
            timings["remap"] = t2 - t1
            timings["gl_colour"] = ta - t0
            timings["gl_ids"] = 0.0
            timings["readback"] = t1 - ta
        return out
