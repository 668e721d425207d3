"""``AngularProfile.obs_stats`` follows ``(Y, y)`` through a version counter.

Every path that writes ``(data, y)`` without adding the matching observation statistics must
invalidate them (``add_information``, ``subtract_information``, ``add_sparse``, assignments, DDF
channel messages, ``load_profile``, ``mark_modified``), and the paths that carry them
(``observe``, ``observe_nodes``, ``observe_cells``, ``fuse``, ``subtract``, ``copy``) must keep
them equal to the statistics computed from the observations themselves.
"""

from __future__ import annotations

import numpy as np
import pytest

from fusion import AngularProfile, ObservationStatistics, icosphere
from fusion.ddf import FusionNode
from fusion.io import load_profile, save_profile

MESH = icosphere(1)


def _dirs(rng: np.random.Generator, m: int) -> np.ndarray:
    d = rng.standard_normal((m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _reference(z: np.ndarray, r: np.ndarray) -> tuple[int, float, float]:
    """(count, z^T R^-1 z, sum log R) of scalar observations, independently."""
    return len(z), float(np.sum(z * z / r)), float(np.sum(np.log(r)))


def _check(stats: ObservationStatistics | None, z: np.ndarray, r: np.ndarray) -> None:
    assert stats is not None
    count, zrz, ld = _reference(z, r)
    assert (stats.count, stats.dims) == (count, count)
    assert stats.zrz == pytest.approx(zrz, rel=1e-12)
    assert stats.logdet_r == pytest.approx(ld, rel=1e-12)


def _observed(seed: int = 0, m: int = 12):
    rng = np.random.default_rng(seed)
    d, z, r = _dirs(rng, m), rng.standard_normal(m), rng.uniform(0.05, 0.5, m)
    p = AngularProfile(MESH, rc=0.2)
    p.observe(d, z, r)
    return p, d, z, r


def test_observe_paths_keep_the_statistics():
    p, _d, z, r = _observed()
    _check(p.obs_stats, z, r)
    rng = np.random.default_rng(1)
    z2, r2 = rng.standard_normal(5), rng.uniform(0.1, 1.0, 5)
    p.observe_nodes([0, 3, 7, 7, 11], z2, r2)
    cells, w = MESH.locate(_dirs(rng, 4))
    z3, r3 = rng.standard_normal(4), rng.uniform(0.1, 1.0, 4)
    p.observe_cells(cells, w, z3, r3)
    p.observe(_dirs(rng, 3), z[:3], r[:3], method="nearest")
    _check(p.obs_stats, np.concatenate([z, z2, z3, z[:3]]), np.concatenate([r, r2, r3, r[:3]]))


def test_fuse_subtract_and_copy_keep_the_statistics():
    p, _, z, r = _observed(0)
    q, _, z2, r2 = _observed(1, 7)
    c = p.copy()
    _check(c.obs_stats, z, r)
    c.fuse(q)
    _check(c.obs_stats, np.concatenate([z, z2]), np.concatenate([r, r2]))
    _check(p.obs_stats, z, r)  # the original is untouched
    c.subtract(q)
    _check(c.obs_stats, z, r)
    # a copy is independent: changing one does not invalidate the other
    c.mark_modified()
    assert c.obs_stats is None
    _check(p.obs_stats, z, r)
    d = p.copy()
    p.add_information(np.zeros(p.nnz), np.zeros(p.size))
    assert p.obs_stats is None
    _check(d.obs_stats, z, r)


@pytest.mark.parametrize("path", ["add_information", "subtract_information", "add_sparse",
                                  "assign_data", "iadd_y", "mark_modified"])
def test_other_writes_invalidate_the_statistics(path):
    p, *_ = _observed()
    v0 = p.version
    if path == "add_information":
        p.add_information(np.zeros(p.nnz), np.ones(p.size))
    elif path == "subtract_information":
        p.subtract_information(np.zeros(p.nnz), np.ones(p.size))
    elif path == "add_sparse":
        p.add_sparse([0], [0.5], [], [])
    elif path == "assign_data":
        p.data = p.data.copy()  # even unchanged values: an assignment is a change
    elif path == "iadd_y":
        p.y += 1.0
    else:
        p.data[0] += 1.0
        p.mark_modified()
    assert p.version > v0
    assert p.obs_stats is None
    p.observe([[0.0, 0.0, 1.0]], [1.0], [0.1])
    assert p.obs_stats is None  # later observations cannot repair unknown statistics
    p.obs_stats = ObservationStatistics(count=1, dims=1, zrz=2.0, logdet_r=0.0)  # declared
    assert p.obs_stats.zrz == 2.0


def test_refused_writes_keep_the_statistics():
    p, _, z, r = _observed()
    with pytest.raises(ValueError):
        p.add_information(np.full(p.nnz, np.nan), np.zeros(p.size))
    with pytest.raises(ValueError):
        p.add_sparse([p.nnz], [1.0], [], [])
    with pytest.raises(ValueError):
        p.observe([[0.0, 0.0, 1.0]], [np.inf], [0.1])
    _check(p.obs_stats, z, r)


def test_loaded_profile_has_no_statistics(tmp_path):
    p, *_ = _observed()
    save_profile(tmp_path / "p.npz", p)
    q, _ = load_profile(tmp_path / "p.npz")
    assert q.obs_stats is None
    np.testing.assert_array_equal(q.data, p.data)
    np.testing.assert_array_equal(q.y, p.y)


def test_ddf_channel_message_invalidates_the_receiver():
    rng = np.random.default_rng(4)
    a = FusionNode(1, MESH, neighbours=[2], rc=0.2)
    b = FusionNode(2, MESH, neighbours=[1], rc=0.2)
    z, r = rng.standard_normal(6), np.full(6, 0.1)
    a.observe(5, _dirs(rng, 6), z, r)
    zb = rng.standard_normal(3)
    b.observe(5, _dirs(rng, 3), zb, 0.1)
    _check(a.profile(5).obs_stats, z, r)
    _check(b.profile(5).obs_stats, zb, np.full(3, 0.1))
    held = b._objects[5].profile  # the node's own profile, written in place by the kernel
    for m in a.outbox():
        b.receive(m.to_bytes())
    assert held is b._objects[5].profile
    assert b.profile(5).obs_stats is None
    _check(a.profile(5).obs_stats, z, r)  # the sender's own information is unchanged
