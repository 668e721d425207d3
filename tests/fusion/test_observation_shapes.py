"""One set of observation shapes and one default method for every fusion entry point."""

import numpy as np
import pytest

from fusion import (
    AngularProfile,
    FusionValueError,
    icosphere,
    joint_information_gain,
    next_best_direction,
    next_best_view,
    observation_gains,
    ring,
)
from fusion.ddf import FusionNode
from fusion.information import information_gain
from fusion.observation import as_noise, as_values, default_method


def _dirs(rng, m):
    d = rng.normal(size=(m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _noise_forms(m, n, rng):
    """Equivalent spellings of the same noise, with the full (m, n, n) they mean."""
    v = rng.uniform(0.5, 2.0)
    per_obs = rng.uniform(0.5, 2.0, size=m)
    per_comp = rng.uniform(0.5, 2.0, size=(m, n))
    forms = [
        (v, np.broadcast_to(v * np.eye(n), (m, n, n))),
        (per_obs, per_obs[:, None, None] * np.eye(n)),
        (per_comp, per_comp[:, :, None] * np.eye(n)),
        (per_comp[:, :, None] * np.eye(n), per_comp[:, :, None] * np.eye(n)),
    ]
    if m == 1 and n > 1:
        a = rng.normal(size=(n, n))
        full = a @ a.T + n * np.eye(n)
        forms += [(per_comp[0], per_comp[:, :, None] * np.eye(n)), (full, full[None])]
    return forms


CASES = [(m, n) for m in (1, 4) for n in (1, 3)]


@pytest.mark.parametrize(("m", "n"), CASES)
def test_as_noise_and_as_values_accept_every_documented_shape(m, n):
    rng = np.random.default_rng(10 * m + n)
    for given, full in _noise_forms(m, n, rng):
        np.testing.assert_array_equal(as_noise(given, m, n), full)
    z = rng.normal(size=(m, n))
    np.testing.assert_array_equal(as_values(z, m, n), z)
    if n == 1:
        np.testing.assert_array_equal(as_values(z[:, 0], m, n), z)
    if m == 1:
        np.testing.assert_array_equal(as_values(z[0], m, n), z)
    if m == n == 1:
        np.testing.assert_array_equal(as_values(float(z[0, 0]), m, n), z)
    with pytest.raises(FusionValueError, match="R must be a scalar or have shape"):
        as_noise(np.ones((m + 1, n)), m, n)
    with pytest.raises(FusionValueError, match="z must have shape"):
        as_values(np.ones((m + 1, n)), m, n)


@pytest.mark.parametrize(("m", "n"), CASES)
def test_profile_and_node_observe_give_the_same_result_for_every_shape(m, n):
    rng = np.random.default_rng(100 + 10 * m + n)
    mesh = icosphere(1)
    d = _dirs(rng, m)
    z = rng.normal(size=(m, n))
    ref = None
    for given, full in _noise_forms(m, n, rng):
        ref = AngularProfile(mesh, n=n)
        ref.observe(d, z, full)
        for dd in ([d] + ([d[0]] if m == 1 else [])):
            for zz in ([z] + ([z[0]] if m == 1 else []) + ([z[:, 0]] if n == 1 else [])):
                p = AngularProfile(mesh, n=n)
                p.observe(dd, zz, given)
                np.testing.assert_array_equal(p.data, ref.data)
                np.testing.assert_array_equal(p.y, ref.y)
                node = FusionNode(0, mesh, n)
                node.observe(7, dd, zz, given)
                np.testing.assert_array_equal(node.profile(7).data, ref.data)
                q = AngularProfile(mesh, n=n)
                q.observe_nodes(mesh.nearest(d), zz, given)
                r = AngularProfile(mesh, n=n)
                r.observe(d, z, full, method="nearest")
                np.testing.assert_array_equal(q.data, r.data)
                c, w = mesh.locate(d)
                q = AngularProfile(mesh, n=n)
                q.observe_cells(c, w, zz, given)
                np.testing.assert_array_equal(q.data, ref.data)


@pytest.mark.parametrize(("m", "n"), CASES)
def test_gain_functions_accept_the_same_shapes(m, n):
    rng = np.random.default_rng(200 + 10 * m + n)
    mesh = icosphere(1)
    p = AngularProfile(mesh, n=n, rc=0.3)
    p.observe(_dirs(rng, 5), rng.normal(size=(5, n)), 0.2)
    f = p.factor()
    d = _dirs(rng, m)
    idx, w = mesh.barycentric(d)
    for given, full in _noise_forms(m, n, rng):
        g_ref = observation_gains(f, idx, w, full)
        np.testing.assert_array_equal(observation_gains(f, idx, w, given), g_ref)
        assert next_best_view(f, idx, w, given)[0] == int(np.argmax(g_ref))
        _, g = next_best_direction(f, mesh, d, given)  # default: barycentric on a sphere
        np.testing.assert_array_equal(g, g_ref)
        if m == 1:
            np.testing.assert_array_equal(next_best_direction(f, mesh, d[0], given)[1], g_ref)
        np.testing.assert_allclose(joint_information_gain(f, idx, w, given),
                                   joint_information_gain(f, idx, w, full), rtol=1e-12)
        if n == 1:
            h = w[:, None, :]
            np.testing.assert_array_equal(information_gain(f, idx, h, given), g_ref)
    # the gain is the determinant ratio it claims (independent dense check)
    y = p.Y.toarray()
    full = _noise_forms(m, n, rng)[2][1]
    g = observation_gains(f, idx, w, full)
    for k in range(m):
        h = np.zeros((n, mesh.N * n))
        for node, wk in zip(idx[k], w[k], strict=True):
            h[:, node * n:(node + 1) * n] += wk * np.eye(n)
        ref = 0.5 * (np.linalg.slogdet(y + h.T @ np.linalg.inv(full[k]) @ h)[1]
                     - np.linalg.slogdet(y)[1])
        np.testing.assert_allclose(g[k], ref, rtol=1e-9)


def test_one_default_method_nearest_on_a_ring_barycentric_with_faces():
    assert default_method(ring(8)) == "nearest"
    assert default_method(icosphere(1)) == "barycentric"
    th = 2 * np.pi / 8 * 0.3  # between nodes 0 and 1, nearer 0
    d = np.array([[np.cos(th), np.sin(th), 0.0]])
    for mesh, d_obs in ((ring(8), d), (icosphere(1), _dirs(np.random.default_rng(0), 1))):
        want = default_method(mesh)
        other = "barycentric" if want == "nearest" else "nearest"
        a, b, c = AngularProfile(mesh), AngularProfile(mesh), AngularProfile(mesh)
        a.observe(d_obs, [1.0], 0.5)
        b.observe(d_obs, [1.0], 0.5, method=want)
        c.observe(d_obs, [1.0], 0.5, method=other)
        np.testing.assert_array_equal(a.data, b.data)
        assert not np.array_equal(a.data, c.data)  # the default is a real choice
        node = FusionNode(0, mesh)
        node.observe(1, d_obs, [1.0], 0.5)  # FusionNode uses the same default
        np.testing.assert_array_equal(node.profile(1).data, a.data)
        p = a.copy()
        p.observe_nodes([1], [0.5], 1.0)
        f = p.factor()
        cand = np.concatenate([d_obs, -d_obs])
        np.testing.assert_array_equal(
            next_best_direction(f, mesh, cand, 1.0)[1],
            next_best_direction(f, mesh, cand, 1.0, want)[1],
        )
    # on a ring, the default observes at the nearest node only
    p = AngularProfile(ring(8))
    p.observe(d, [1.0], 0.5)
    np.testing.assert_array_equal(np.flatnonzero(p.y), [0])
