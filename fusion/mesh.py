"""Meshes over viewing directions: the discretisation of an angular profile.

A :class:`Mesh` holds unit vectors (viewing directions in the object's frame), the oriented graph
edges that the consistency model links, and, for 2D profiles, the triangles used for barycentric
observations. Constructors:

* :func:`ring` -- the paper's 1D profile, ``N`` angles ``0 <= theta_i < 2 pi`` on the horizontal
  circle, periodic.
* :func:`icosphere` -- a regular 2D profile over the whole sphere of viewing directions, built by
  subdividing the icosahedron (near-equal edges, valence 5 or 6).
* :meth:`Mesh.from_arrays` / :meth:`Mesh.from_trimesh` -- any user mesh, validated (unit norm,
  index range, no duplicate edges, connected graph).

Locating directions (:meth:`Mesh.nearest`, :meth:`Mesh.locate`) is vectorised over batches.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fusion.errors import FusionValueError

MeshKind = Literal["ring", "icosphere", "custom"]

#: Tolerance on ``| |v| - 1 |`` for mesh nodes (they define the mesh and its fingerprint, so
#: they are taken bit for bit, never normalised).
UNIT_TOL = 1e-6
#: Observed and candidate viewing directions within this of unit length are normalised; the
#: rest are refused (a 4-decimal ``[0, -0.7071, 0.7071]`` is accepted, a vector of norm 1.01 is
#: a bug upstream, not a direction).
DIRECTION_TOL = 1e-3
#: Barycentric coordinates down to ``-BARY_TOL`` still count as inside a triangle.
BARY_TOL = 1e-9


def _readonly(a: NDArray) -> NDArray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def check_directions(
    directions: ArrayLike, name: str = "directions", *, normalize: bool = True
) -> NDArray[np.float64]:
    """Validate a batch of viewing directions; the one rule for every entry point of fusion.

    Parameters
    ----------
    directions : (m, 3) or (3,) array_like
        Viewing directions (unit vectors). One direction may be given as ``(3,)``.
    name : str
        Name used in error messages.
    normalize : bool
        True (observed / candidate directions): a vector whose norm is within
        :data:`DIRECTION_TOL` of 1 is divided by its norm, others are refused. False (mesh
        nodes): the norm must be 1 within :data:`UNIT_TOL` and the values are kept as given.

    Returns
    -------
    (m, 3) float64 ndarray
        A copy, never the caller's array.

    Raises
    ------
    FusionValueError
        Wrong shape, a non-finite entry, or a vector too far from unit length (the message names
        the first offending index, its value and its norm).
    """
    d = np.array(directions, dtype=np.float64, copy=True)
    if d.ndim == 1:
        d = d[None, :]
    if d.ndim != 2 or d.shape[1] != 3:
        raise FusionValueError(
            f"{name} must have shape (m, 3) or (3,); got shape {np.shape(directions)}"
        )
    bad = ~np.isfinite(d).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FusionValueError(f"{name}[{i}] is not finite: {d[i].tolist()}")
    norms = np.linalg.norm(d, axis=1)
    tol = DIRECTION_TOL if normalize else UNIT_TOL
    bad = np.abs(norms - 1.0) > tol
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FusionValueError(
            f"{name}[{i}] is not a unit vector: {d[i].tolist()} has norm {norms[i]:.9g} "
            f"(expected 1 within {tol:g})"
        )
    if normalize:
        d /= norms[:, None]
    return d


@dataclass(frozen=True, eq=False)
class Mesh:
    """A mesh of viewing directions.

    Parameters
    ----------
    nodes : (N, 3) float64
        Unit vectors.
    edges : (E, 2) int64
        Oriented consistency edges, unique in either direction. Edge ``k = (i, j)`` is the
        differential observation ``x_i - F x_j`` of the consistency model (paper eq. 4) and
        takes the ``k``-th per-edge ``rc``. Orientation and order: around the ring for
        :func:`ring` (``(i, i+1)``, closed by ``(N-1, 0)``); ``i < j`` in lexicographic order
        for :func:`icosphere` and any mesh built from faces alone; as given for user edges.
    faces : (F, 3) int64 or None
        Triangles (counter-clockwise seen from outside) of a 2D mesh; ``None`` for a ring or a
        bare graph.
    kind : {"ring", "icosphere", "custom"}
        How the mesh was made. Rings locate by azimuth.
    level : int or None
        Subdivision level of an icosphere.

    Notes
    -----
    Use the constructors (:func:`ring`, :func:`icosphere`, :meth:`from_arrays`); they validate.
    Arrays are read-only. Two meshes are interchangeable iff their :attr:`fingerprint` agrees.
    """

    nodes: NDArray[np.float64]
    edges: NDArray[np.int64]
    faces: NDArray[np.int64] | None = None
    kind: MeshKind = "custom"
    level: int | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        nodes: ArrayLike,
        faces: ArrayLike | None = None,
        edges: ArrayLike | None = None,
        *,
        kind: MeshKind = "custom",
        level: int | None = None,
    ) -> Mesh:
        """Validate user arrays and build a mesh.

        Parameters
        ----------
        nodes : (N, 3) array_like
            Unit vectors within :data:`UNIT_TOL` (kept bit for bit, not normalised: a non-unit
            node is an error; see :meth:`from_trimesh` ``normalize``).
        faces : (F, 3) array_like of int, optional
            Triangles; edges are derived from them when ``edges`` is not given.
        edges : (E, 2) array_like of int, optional
            Oriented graph edges, kept in the order and orientation given: edge ``k = (i, j)``
            links ``x_i - F x_j`` in the consistency model and takes the ``k``-th per-edge
            ``rc``. Required when ``faces`` is None. Duplicates (in either direction) and
            self-loops are refused. Without it, the edges are the faces' sides as ``i < j``
            pairs in lexicographic order.
        kind, level
            See :class:`Mesh`.

        Raises
        ------
        FusionValueError
            Bad shapes, non-unit or non-finite nodes, out-of-range indices, duplicate edges,
            degenerate faces, or a disconnected graph.
        """
        p = check_directions(nodes, "mesh nodes", normalize=False)
        n_nodes = p.shape[0]
        if n_nodes < 3:
            raise FusionValueError(f"a mesh needs at least 3 nodes; got {n_nodes}")
        f = None
        if faces is not None:
            f = _index_array(faces, 3, "mesh faces", n_nodes)
            degenerate = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
            if degenerate.any():
                i = int(np.flatnonzero(degenerate)[0])
                raise FusionValueError(f"mesh faces[{i}] repeats a node: {f[i].tolist()}")
        if edges is None:
            if f is None:
                raise FusionValueError("a mesh needs faces or edges; got neither")
            e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
            e = np.unique(np.sort(e, axis=1), axis=0)
        else:
            e = _index_array(edges, 2, "mesh edges", n_nodes)
            loops = e[:, 0] == e[:, 1]
            if loops.any():
                i = int(np.flatnonzero(loops)[0])
                raise FusionValueError(f"mesh edges[{i}] is a self-loop: {e[i].tolist()}")
            es = np.sort(e, axis=1)
            order = np.lexsort((es[:, 1], es[:, 0]))
            dup = np.flatnonzero((np.diff(es[order], axis=0) == 0).all(axis=1))
            if dup.size:
                a, b = int(order[dup[0]]), int(order[dup[0] + 1])
                raise FusionValueError(
                    f"mesh edges[{b}] {e[b].tolist()} duplicates edges[{a}] {e[a].tolist()}"
                )
            if f is not None:
                fe = np.unique(
                    np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1),
                    axis=0,
                )
                known = {tuple(r) for r in es.tolist()}
                missing = [tuple(r) for r in fe.tolist() if tuple(r) not in known]
                if missing:
                    raise FusionValueError(
                        f"mesh face side {list(missing[0])} is not among the given edges"
                    )
        n_comp, labels = connected_components(
            coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_nodes, n_nodes)),
            directed=False,
        )
        if n_comp > 1:
            lonely = int(np.flatnonzero(labels != labels[0])[0])
            raise FusionValueError(
                f"mesh graph is not connected: {n_comp} components (node 0 and node {lonely} are "
                "not linked); the consistency model could not propagate between them"
            )
        return cls(_readonly(p), _readonly(e), None if f is None else _readonly(f), kind, level)

    @classmethod
    def from_trimesh(cls, tm, *, normalize: bool = False) -> Mesh:
        """Build a mesh from a :class:`trimesh.Trimesh` whose vertices lie on the unit sphere.

        Parameters
        ----------
        tm : trimesh.Trimesh
            Source mesh.
        normalize : bool
            Project the vertices onto the unit sphere first (otherwise non-unit vertices are an
            error).
        """
        v = np.asarray(tm.vertices, dtype=np.float64)
        if normalize:
            v = v / np.linalg.norm(v, axis=1, keepdims=True)
        return cls.from_arrays(v, faces=np.asarray(tm.faces))

    # ------------------------------------------------------------------ basic properties
    @property
    def N(self) -> int:
        """Number of nodes."""
        return int(self.nodes.shape[0])

    @property
    def E(self) -> int:
        """Number of edges."""
        return int(self.edges.shape[0])

    @cached_property
    def azimuth(self) -> NDArray[np.float64]:
        """(N,) azimuth of each node, radians in ``[0, 2 pi)``, counter-clockwise from +x."""
        return _readonly(np.mod(np.arctan2(self.nodes[:, 1], self.nodes[:, 0]), 2 * np.pi))

    @cached_property
    def elevation(self) -> NDArray[np.float64]:
        """(N,) elevation of each node above the horizontal plane, radians in ``[-pi/2, pi/2]``."""
        return _readonly(np.arcsin(np.clip(self.nodes[:, 2], -1.0, 1.0)))

    @cached_property
    def edge_lengths(self) -> NDArray[np.float64]:
        """(E,) great-circle length of each edge, radians."""
        a, b = self.nodes[self.edges[:, 0]], self.nodes[self.edges[:, 1]]
        return _readonly(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), (a * b).sum(axis=1)))

    @cached_property
    def fingerprint(self) -> str:
        """Hex SHA-256 digest of kind, nodes, edges and faces (equal meshes, equal digests)."""
        h = hashlib.sha256()
        h.update(self.kind.encode())
        for arr in (self.nodes, self.edges, self.faces):
            if arr is not None:
                h.update(str(arr.shape).encode())
                h.update(np.ascontiguousarray(arr).tobytes())
        return h.hexdigest()

    @cached_property
    def cells(self) -> NDArray[np.int64]:
        """(C, k) node indices of the interpolation cells.

        Triangles (``k = 3``) for a 2D mesh; for a ring the ``N`` segments ``(i, i+1 mod N)``
        (``k = 2``) in angular order.
        """
        if self.faces is not None:
            return self.faces
        if self.kind == "ring":
            order = np.argsort(self.azimuth, kind="stable")
            return _readonly(np.stack([order, np.roll(order, -1)], axis=1))
        raise FusionValueError(
            f"mesh of kind {self.kind!r} without faces has no interpolation cells; "
            "use nearest-node observations"
        )

    # ------------------------------------------------------------------ locating directions
    @cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.nodes)

    def nearest(self, directions: ArrayLike) -> NDArray[np.int64]:
        """Nearest node of each direction.

        Parameters
        ----------
        directions : (m, 3) array_like
            Viewing directions in the object frame; norms within :data:`DIRECTION_TOL` of 1
            are normalised, others refused (:func:`check_directions`).

        Returns
        -------
        (m,) int64
            Index of the nearest node (great-circle distance; for a ring, by azimuth).
        """
        d = check_directions(directions)
        if self.kind == "ring":
            cell, w = self._locate_ring(d)
            pick = np.where(w[:, 0] >= w[:, 1], 0, 1)
            return self.cells[cell, pick]
        return self._tree.query(d, workers=_workers(len(d)))[1].astype(np.int64)

    def locate(self, directions: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Containing cell and barycentric weights of each direction.

        Parameters
        ----------
        directions : (m, 3) array_like
            Viewing directions in the object frame; norms within :data:`DIRECTION_TOL` of 1
            are normalised, others refused (:func:`check_directions`).

        Returns
        -------
        cell : (m,) int64
            Row of :attr:`cells` (a triangle, or a ring segment).
        weights : (m, k) float64
            Barycentric weights of the cell's nodes, non-negative, summing to 1. On a sphere they
            are the gnomonic (central-projection) barycentric coordinates in the triangle's
            plane, exact at the nodes and linear along edges.
        """
        d = check_directions(directions)
        if self.kind == "ring":
            return self._locate_ring(d)
        if self.faces is None:
            self.cells  # raises the explanatory error  # noqa: B018
        return self._locate_sphere(d)

    def locate_path(self, directions: ArrayLike
                    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """:meth:`locate` for directions that follow one another closely (a sampled path).

        Each direction's triangle is found by walking across edges from the previous one's
        (numba), which costs a few steps for a densely sampled path instead of a tree query;
        a walk that does not settle within a bound falls back to :meth:`locate`.  The result
        is :meth:`locate`'s: the containing triangle (on a shared edge either one, with the
        same non-zero weights) and its clipped, normalised barycentric weights.

        Parameters
        ----------
        directions : (m, 3) array_like
            As in :meth:`locate`.

        Returns
        -------
        cell : (m,) int64
        weights : (m, k) float64
        """
        d = check_directions(directions)
        if self.kind == "ring" or self.faces is None or len(d) == 0:
            return self.locate(d)
        cell = np.empty(len(d), dtype=np.int64)
        lam = np.empty((len(d), 3))
        start = int(self._tree.query(d[0])[1])
        start = int(self._node_faces[start, 0])
        max_steps = 8 + 4 * int(np.sqrt(len(self.faces)))
        ok = _walk(d, start, self._face_neighbours, self._face_inverse, BARY_TOL, max_steps,
                   cell, lam)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            cell[bad], lam[bad] = self._locate_sphere(d[bad])
        return cell, lam

    @cached_property
    def _face_neighbours(self) -> NDArray[np.int64]:
        """(F, 3) the face across the edge opposite each corner (-1: none)."""
        f = self.faces
        F = len(f)
        # edge opposite corner i joins corners (i+1) % 3 and (i+2) % 3
        a = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
        b = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
        key = np.minimum(a, b) * self.N + np.maximum(a, b)
        owner = np.tile(np.arange(F), 3)
        corner = np.repeat(np.arange(3), F)
        order = np.argsort(key, kind="stable")
        k, o, c = key[order], owner[order], corner[order]
        out = np.full((F, 3), -1, dtype=np.int64)
        pair = np.flatnonzero(k[1:] == k[:-1])
        out[o[pair], c[pair]] = o[pair + 1]
        out[o[pair + 1], c[pair + 1]] = o[pair]
        return _readonly(out)

    def barycentric(
        self, directions: ArrayLike
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Node indices and weights of the containing cell.

        Returns
        -------
        idx : (m, k) int64
            Nodes of the containing triangle (``k = 3``) or ring segment (``k = 2``).
        weights : (m, k) float64
            Barycentric weights, summing to 1.
        """
        cell, w = self.locate(directions)
        return self.cells[cell], w

    # ring: azimuth only (the ring is the horizontal circle of viewing directions)
    @cached_property
    def _ring_sorted_az(self) -> NDArray[np.float64]:
        return self.azimuth[self.cells[:, 0]]

    def _locate_ring(self, d: NDArray) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        az = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
        start = self._ring_sorted_az
        cell = np.searchsorted(start, az, side="right") - 1
        cell = np.mod(cell, self.N)
        a0 = start[cell]
        a1 = start[(cell + 1) % self.N]
        span = np.mod(a1 - a0, 2 * np.pi)
        span = np.where(span == 0, 2 * np.pi, span)
        t = np.clip(np.mod(az - a0, 2 * np.pi) / span, 0.0, 1.0)
        return cell.astype(np.int64), np.stack([1.0 - t, t], axis=1)

    # sphere: nearest node, then the triangles around it (with fall-backs)
    @cached_property
    def _face_inverse(self) -> NDArray[np.float64]:
        m = np.transpose(self.nodes[self.faces], (0, 2, 1))  # columns are the corner vectors
        return _readonly(np.linalg.inv(m))

    @cached_property
    def _node_faces(self) -> NDArray[np.int64]:
        """(N, vmax) faces around each node, padded with -1."""
        f = self.faces
        owner = f.ravel()
        face_id = np.repeat(np.arange(len(f)), 3)
        order = np.argsort(owner, kind="stable")
        owner, face_id = owner[order], face_id[order]
        counts = np.bincount(owner, minlength=self.N)
        vmax = int(counts.max())
        table = np.full((self.N, vmax), -1, dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        slot = np.arange(len(owner)) - starts[owner]
        table[owner, slot] = face_id
        return _readonly(table)

    def _bary_in(self, d: NDArray, faces: NDArray) -> NDArray[np.float64]:
        """Unnormalised coordinates of ``d`` (m, 3) in ``faces`` (m, c); -inf for padding."""
        inv = self._face_inverse[np.maximum(faces, 0)]  # (m, c, 3, 3)
        lam = np.einsum("mcij,mj->mci", inv, d)
        lam[faces < 0] = -np.inf
        return lam

    def _pick(self, d, cand):
        lam = self._bary_in(d, cand)
        score = lam.min(axis=2)
        best = score.argmax(axis=1)
        rows = np.arange(len(d))
        return cand[rows, best], lam[rows, best], score[rows, best]

    def _locate_sphere(self, d: NDArray) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        m = len(d)
        cell = np.empty(m, dtype=np.int64)
        lam = np.empty((m, 3))
        if m == 0:
            return cell, lam
        node = self._tree.query(d, workers=_workers(m))[1]
        score = _pick_around_node(d, node, self._node_faces, self._face_inverse, cell, lam)
        bad = np.flatnonzero(score < -BARY_TOL)
        if bad.size:  # nearest node is not a corner of the containing triangle: widen the search
            k = min(8, self.N)
            nbrs = self._tree.query(d[bad], k=k, workers=_workers(bad.size))[1]
            cand = self._node_faces[nbrs].reshape(len(bad), -1)
            c, lm, score = self._pick(d[bad], cand)
            cell[bad], lam[bad] = c, lm
            still = bad[score < -BARY_TOL]
            if still.size:  # exhaustive (rare; irregular user meshes only)
                allf = np.broadcast_to(np.arange(len(self.faces)), (still.size, len(self.faces)))
                c, lm, score = self._pick(d[still], np.ascontiguousarray(allf))
                if (score < -1e-6).any():
                    i = int(still[np.flatnonzero(score < -1e-6)[0]])
                    raise FusionValueError(
                        f"directions[{i}] {d[i].tolist()} lies in no mesh triangle; "
                        "the mesh does not cover the sphere there"
                    )
                cell[still], lam[still] = c, lm
        lam = np.clip(lam, 0.0, None)
        lam /= lam.sum(axis=1, keepdims=True)
        return cell, lam


#: Fewest queries for which the k-d tree searches on every core: a parallel query starts one
#: thread per core each call (~0.25 ms of CPU on two cores), far more than a small batch costs.
PARALLEL_QUERY_MIN = 4096


def _workers(m: int) -> int:
    """``workers`` of a k-d tree query of ``m`` directions (same result either way)."""
    return -1 if m >= PARALLEL_QUERY_MIN else 1


@numba.njit(cache=True, nogil=True)
def _pick_around_node(d, node, node_faces, face_inv, cell_out, lam_out):  # pragma: no cover
    """For each direction, the face around its nearest node with the largest min barycentric."""
    m = d.shape[0]
    score = np.empty(m)
    for q in range(m):
        best = -np.inf
        for s in range(node_faces.shape[1]):
            f = node_faces[node[q], s]
            if f < 0:
                break
            x, y, z = d[q, 0], d[q, 1], d[q, 2]
            a = face_inv[f]
            l0 = a[0, 0] * x + a[0, 1] * y + a[0, 2] * z
            l1 = a[1, 0] * x + a[1, 1] * y + a[1, 2] * z
            l2 = a[2, 0] * x + a[2, 1] * y + a[2, 2] * z
            lo = min(l0, min(l1, l2))
            if lo > best:
                best = lo
                cell_out[q] = f
                lam_out[q, 0] = l0
                lam_out[q, 1] = l1
                lam_out[q, 2] = l2
        score[q] = best
    return score


@numba.njit(cache=True, nogil=True)
def _walk(d, start, nbr, face_inv, tol, max_steps, cell_out, lam_out):  # pragma: no cover
    """Walk from face to face towards each direction in turn (see :meth:`Mesh.locate_path`).

    Returns a (m,) bool array: True where the walk settled (all coordinates >= -tol); the
    weights written there are clipped at 0 and normalised, as in ``_locate_sphere``.
    """
    m = d.shape[0]
    ok = np.zeros(m, dtype=np.bool_)
    f = start
    for q in range(m):
        x, y, z = d[q, 0], d[q, 1], d[q, 2]
        for _ in range(max_steps):
            a = face_inv[f]
            l0 = a[0, 0] * x + a[0, 1] * y + a[0, 2] * z
            l1 = a[1, 0] * x + a[1, 1] * y + a[1, 2] * z
            l2 = a[2, 0] * x + a[2, 1] * y + a[2, 2] * z
            i = 0
            lo = l0
            if l1 < lo:
                i, lo = 1, l1
            if l2 < lo:
                i, lo = 2, l2
            if lo >= -tol and l0 + l1 + l2 > 0.0:
                l0, l1, l2 = max(l0, 0.0), max(l1, 0.0), max(l2, 0.0)
                tot = l0 + l1 + l2
                cell_out[q] = f
                lam_out[q, 0] = l0 / tot
                lam_out[q, 1] = l1 / tot
                lam_out[q, 2] = l2 / tot
                ok[q] = True
                break
            g = nbr[f, i]
            if g < 0:
                break
            f = g
        if not ok[q]:
            f = start if q == 0 else cell_out[q - 1] if ok[q - 1] else start
    return ok


def _index_array(a: ArrayLike, cols: int, name: str, n: int) -> NDArray[np.int64]:
    """A validated (m, cols) int64 copy of node indices in [0, n)."""
    out = np.array(a, copy=True)
    if out.ndim != 2 or out.shape[1] != cols or not (
        out.size == 0 or np.issubdtype(out.dtype, np.integer)
    ):
        raise FusionValueError(
            f"{name} must be an (m, {cols}) integer array; got shape {out.shape}, "
            f"dtype {out.dtype}"
        )
    out = out.astype(np.int64)
    bad = (out < 0) | (out >= n)
    if bad.any():
        i = int(np.flatnonzero(bad.any(axis=1))[0])
        raise FusionValueError(
            f"{name}[{i}] = {out[i].tolist()} holds a node index outside [0, {n - 1}]"
        )
    return out


def ring(n: int) -> Mesh:
    """The paper's 1D angular profile: ``n`` equally spaced azimuths on the horizontal circle.

    Parameters
    ----------
    n : int
        Number of angles, ``>= 3``. Node ``i`` is at ``theta_i = 2 pi i / n``.

    Returns
    -------
    Mesh
        ``kind="ring"``, nodes ``(cos theta, sin theta, 0)``; edge ``k`` is ``(k, k+1)`` for
        ``k < n-1`` and the periodic edge ``n-1`` is ``(n-1, 0)``: every edge points the same way
        around the ring (counter-clockwise), so a consistency ``F`` acts in one sense
        everywhere and the prior is invariant under rotation of the ring.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 3:
        raise FusionValueError(f"ring(n) needs an integer n >= 3; got {n!r}")
    n = int(n)
    t = 2 * np.pi * np.arange(n) / n
    nodes = np.stack([np.cos(t), np.sin(t), np.zeros(n)], axis=1)
    edges = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    return Mesh.from_arrays(nodes, edges=edges, kind="ring")


def icosphere(level: int) -> Mesh:
    """A regular 2D profile over the whole sphere: the subdivided icosahedron.

    Parameters
    ----------
    level : int
        Subdivisions, ``0 <= level <= 8``. ``N = 10 * 4**level + 2`` nodes,
        ``E = 30 * 4**level`` edges, ``F = 20 * 4**level`` faces. Edges are oriented
        ``i < j`` (node order of trimesh's icosphere) and sorted lexicographically; a
        consistency ``F`` acts as ``x_i - F x_j`` on each (the sphere has no single "around"
        direction, so a non-identity ``F`` suits a ring or a user mesh with chosen edges).

    Returns
    -------
    Mesh
        ``kind="icosphere"``; every node has 5 or 6 neighbours and edges are near-equal.
    """
    import trimesh

    if isinstance(level, bool) or not isinstance(level, int | np.integer) or not 0 <= level <= 8:
        raise FusionValueError(f"icosphere(level) needs an integer level in [0, 8]; got {level!r}")
    tm = trimesh.creation.icosphere(subdivisions=int(level), radius=1.0)
    v = np.asarray(tm.vertices, dtype=np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return Mesh.from_arrays(v, faces=np.asarray(tm.faces), kind="icosphere", level=int(level))
