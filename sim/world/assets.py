"""The repository's ``assets/``: textures and the triangle OBJ meshes of the object shapes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from sim.errors import WorldError

#: Repository ``assets/`` folder (meshes, textures, calibration files).
ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"


def read_texture(name: str) -> np.ndarray:
    """An RGB texture (h, w, 3) uint8 from ``assets/textures/``."""
    path = ASSETS_DIR / "textures" / name
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise WorldError(f"texture {str(path)!r} is missing or unreadable")
    return np.ascontiguousarray(img[:, :, ::-1])


def load_obj_groups(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read a triangle OBJ with ``g`` groups (trimesh): {group: (vertices (n, 3), faces (k, 3))}.

    Groups come in file order; each keeps only the vertices its faces use, in file order.

    Raises
    ------
    WorldError
        If the file is missing or unreadable as a triangle mesh.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise WorldError(f"mesh file {str(path)!r} does not exist")
    try:
        scene = trimesh.load(path, file_type="obj", force="scene", process=False,
                             maintain_order=True, split_groups=True, group_material=False)
    except Exception as exc:  # trimesh raises many kinds on a bad file
        raise WorldError(f"mesh file {str(path)!r} is not a readable OBJ: {exc}") from None
    out = {}
    for name, mesh in scene.geometry.items():
        f = np.asarray(getattr(mesh, "faces", np.zeros((0, 3), int)))
        if f.ndim != 2 or f.shape[1] != 3 or f.size == 0:
            raise WorldError(f"mesh file {str(path)!r}: group {name!r} has no triangle faces")
        used = np.unique(f)
        remap = np.full(len(mesh.vertices), -1)
        remap[used] = np.arange(used.size)
        out[name] = (np.asarray(mesh.vertices, dtype=np.float64)[used], remap[f])
    if not out:
        raise WorldError(f"mesh file {str(path)!r} holds no triangles")
    # in the order the file names them
    names = [ln.split()[1] for ln in path.read_text().splitlines()
             if ln.startswith("g ") and len(ln.split()) > 1]
    rank = {n: names.index(n) if n in names else len(names) for n in out}
    return dict(sorted(out.items(), key=lambda kv: rank[kv[0]]))
