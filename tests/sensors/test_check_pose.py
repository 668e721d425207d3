"""``sensors.camera.check_pose``: proper rotations pass, reflections and non-rotations are named."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sensors.camera import check_pose
from sensors.errors import SensorValueError


def _pose(R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [1.0, -2.0, 3.0]
    return T


def test_proper_rotations_pass():
    for R in Rotation.random(50, random_state=np.random.default_rng(0)).as_matrix():
        out = check_pose("T", _pose(R))
        assert out.dtype == np.float64 and np.array_equal(out, _pose(R))


@pytest.mark.parametrize("flip", [0, 1, 2])
def test_reflections_are_refused(flip):
    R = Rotation.random(random_state=np.random.default_rng(flip)).as_matrix()
    R[:, flip] *= -1.0  # orthonormal, determinant -1
    assert np.linalg.det(R) == pytest.approx(-1.0)
    with pytest.raises(SensorValueError, match="not a proper rotation.*det = -1"):
        check_pose("cam_to_enu", _pose(R))


def test_non_orthonormal_and_bad_rows_are_refused():
    with pytest.raises(SensorValueError, match="not a proper rotation"):
        check_pose("T", _pose(np.diag([1.0, 1.0, 1.0 + 1e-4])))
    T = _pose(np.eye(3))
    T[3, 0] = 0.5
    with pytest.raises(SensorValueError, match="last row"):
        check_pose("T", T)
    T = _pose(np.eye(3))
    T[0, 3] = np.nan
    with pytest.raises(SensorValueError, match="non-finite"):
        check_pose("T", T)
