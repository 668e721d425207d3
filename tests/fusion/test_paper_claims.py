"""The paper's stated properties of recovery (section 5; estimator claims c, e, g)."""

import numpy as np
import pytest

from fusion import AngularProfile, NotObservableError, icosphere, ring


def _unit(rng, m):
    d = rng.normal(size=(m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


# ---------------------------------------------------------------- claim c
@pytest.mark.parametrize("mesh", [ring(30), icosphere(2)], ids=["ring", "icosphere"])
def test_prior_only_is_not_observable_and_one_observation_fixes_it(mesh):
    p = AngularProfile(mesh, rc=0.5)
    with pytest.raises(NotObservableError, match="not"):
        p.estimate()
    p.observe_nodes([3], [1.7], [0.2])
    assert np.linalg.matrix_rank(p.Y.toarray()) == mesh.N
    est = p.estimate()
    # one observation of a constant-model prior: the whole profile takes the observed value
    np.testing.assert_allclose(est.mean[:, 0], 1.7, rtol=1e-10)
    assert np.isfinite(est.logdet)
    assert est.var[3, 0] == pytest.approx(0.2, rel=1e-9)


# ---------------------------------------------------------------- claim e (Fig. 4a, 4f)
def test_two_observations_on_a_ring_variance_grows_symmetrically():
    n = 72
    p = AngularProfile(ring(n), rc=0.01)
    a, b = 0, 30
    p.observe_nodes([a, b], [1.0, 2.0], [0.01, 0.01])
    var = p.estimate().var[:, 0]
    # symmetric about each observed angle's mid-gap, growing with distance from the observations
    short_gap = var[a: b + 1]
    np.testing.assert_allclose(short_gap, short_gap[::-1], rtol=1e-10)
    assert (np.diff(short_gap[: (b - a) // 2 + 1]) > 0).all()
    long_gap = np.concatenate([var[b:], var[:1]])
    np.testing.assert_allclose(long_gap, long_gap[::-1], rtol=1e-10)
    assert (np.diff(long_gap[: len(long_gap) // 2 + 1]) > 0).all()
    assert var.argmax() == (b + (n - b) // 2) % n  # furthest from any observation
    # the covariance is dense, the information matrix stays banded (plus periodic corners)
    cov = np.linalg.inv(p.Y.toarray())
    assert (np.abs(cov) > 1e-12).mean() == 1.0
    assert p.Y.nnz == 3 * n


# ---------------------------------------------------------------- claim g
@pytest.mark.parametrize("level,n", [(2, 1), (3, 1), (4, 1), (2, 3)])
def test_recovery_equals_dense_reference(level, n):
    rng = np.random.default_rng(level * 10 + n)
    m = icosphere(level)
    p = AngularProfile(m, n=n, rc=0.3)
    k = 400
    d = _unit(rng, k)
    z = rng.normal(size=(k, n))
    p.observe(d, z if n > 1 else z[:, 0], rng.uniform(0.05, 1.0, size=k))
    est = p.estimate()
    dense = p.Y.toarray()
    cov = np.linalg.inv(dense)
    mean = cov @ p.y
    np.testing.assert_allclose(est.mean.ravel(), mean, rtol=1e-9, atol=1e-12 * np.abs(mean).max())
    np.testing.assert_allclose(est.var.ravel(), np.diag(cov), rtol=1e-9)
    sign, logdet = np.linalg.slogdet(dense)
    assert sign > 0 and est.logdet == pytest.approx(logdet, rel=1e-9)


def test_sequential_covariance_kalman_gives_the_same_posterior():
    """Information-form batch == covariance-form sequential Kalman updates of the same data."""
    rng = np.random.default_rng(42)
    m = ring(40)
    p = AngularProfile(m, rc=0.2)
    first = 5
    p.observe_nodes([first], [0.3], [0.5])  # makes the prior proper for the covariance form
    P = np.linalg.inv(p.Y.toarray())
    x = P @ p.y
    d = _unit(rng, 60)
    z = rng.normal(size=60)
    r = rng.uniform(0.1, 1.0, size=60)
    p.observe(d, z, r, method="barycentric")
    idx, w = m.barycentric(d)
    for k in range(60):
        h = np.zeros(m.N)
        h[idx[k]] += w[k]
        s = h @ P @ h + r[k]
        gain = P @ h / s
        x = x + gain * (z[k] - h @ x)
        P = P - np.outer(gain, h @ P)
    est = p.estimate()
    np.testing.assert_allclose(est.mean[:, 0], x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(est.var[:, 0], np.diag(P), rtol=1e-9)
