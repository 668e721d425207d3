"""Inflated observation variances for a systematic error shared by a window of observations.

Independent references: the closed-form variance of a window's mean under ``e = s + w``, and
Monte-Carlo: observations with a shared systematic error fused by the project's information
filter (:class:`fusion.AngularProfile`), whose NEES is ~1 with the inflated variances and far
above 1 with the white ones.
"""

from __future__ import annotations

import numpy as np
import pytest

from fusion import AngularProfile, FusionValueError, icosphere
from fusion.shared_error import window_inflated_variance


def test_window_information_is_that_of_its_mean():
    # L equal observations: L / R' equals 1 / Var(mean) = 1 / (R_s + R_w / L)
    R, f = 2.0, 0.3
    keys = ["a"] * 5 + ["b"] * 2 + ["c"]
    out = window_inflated_variance(np.full(8, R), f, keys)
    for key, L in (("a", 5), ("b", 2), ("c", 1)):
        r = out[[k == key for k in keys]]
        assert np.allclose(r, (1 - f) * R + L * f * R)
        assert np.isclose(L / r[0], 1.0 / (f * R + (1 - f) * R / L))


def test_zero_fraction_gives_the_variances_back():
    R = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(window_inflated_variance(R, 0.0, [1, 1, 1]), R)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"sys_frac": 1.0}, "sys_frac=1.0"),
    ({"sys_frac": -0.1}, "sys_frac=-0.1"),
    ({"sys_frac": float("nan")}, "sys_frac=nan"),
    ({"variance": [1.0, -2.0, 1.0]}, r"variance\[1\]=-2.0"),
    ({"variance": [1.0, np.inf, 1.0]}, r"variance\[1\]=inf"),
    ({"windows": [1, 2]}, "2 keys for 3 variances"),
])
def test_bad_values_are_refused(kwargs, match):
    args = {"variance": [1.0, 1.0, 1.0], "sys_frac": 0.5, "windows": [0, 0, 1]} | kwargs
    with pytest.raises(FusionValueError, match=match):
        window_inflated_variance(**args)


def _nees(inflate: bool, trials: int, rng: np.random.Generator) -> float:
    """Windows of correlated observations at a few directions of a coarse sphere, fused into
    a profile (stiff prior: one unknown, the area) with white or inflated variances."""
    mesh = icosphere(1)
    R, f, L, n_win = 0.04, 0.8, 40, 6
    dirs = mesh.nodes[rng.choice(len(mesh.nodes), n_win, replace=False)]
    d = np.repeat(dirs, L, axis=0)
    keys = np.repeat(np.arange(n_win), L)
    var = np.full(d.shape[0], R)
    if inflate:
        var = window_inflated_variance(var, f, list(keys))
    nees = []
    for _ in range(trials):
        s = rng.normal(0.0, np.sqrt(f * R), n_win)[keys]
        w = rng.normal(0.0, np.sqrt((1 - f) * R), d.shape[0])
        prof = AngularProfile(mesh, 1, rc=1e-10)
        prof.observe(d, 5.0 + s + w, var, method="nearest")
        est = prof.estimate()
        nees.append(float((est.mean[0, 0] - 5.0) ** 2 / est.var[0, 0]))
    return float(np.mean(nees))


def test_inflated_filter_is_honest_and_the_white_one_is_not():
    rng = np.random.default_rng(12)
    inflated = _nees(True, 400, rng)
    white = _nees(False, 400, rng)
    # NEES of one scalar over 400 trials: mean 1 with sd sqrt(2 / 400) = 0.07
    assert 0.8 < inflated < 1.2
    # white: claims (R / 240) against the actual (f R / 6 + (1 - f) R / 240): ratio ~33
    assert white > 20
