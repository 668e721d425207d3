"""The scalar sufficient statistics of a profile's observations, beyond ``(Y, y)``.

An :class:`~fusion.profile.AngularProfile` keeps the observation information ``H^T R^-1 H`` and
``H^T R^-1 z``. The marginal likelihood of the observations (:mod:`fusion.evidence`) also needs
three numbers that the information form drops: ``z^T R^-1 z``, ``log |R|`` and the number of
scalar observations. :class:`ObservationStatistics` holds them; it adds and subtracts like the
information it goes with (fusing two independent profiles adds their statistics).

The choice of the consistency scale (:func:`fusion.evidence.choose_rc`) does not need them: they
do not depend on ``rc``. They are needed only for the absolute value of the evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class ObservationStatistics:
    """Sums over observations ``k`` of ``z_k^T R_k^-1 z_k`` and ``log |R_k|``, and the counts.

    Attributes
    ----------
    count : int
        Number of observations (each of dimension ``n``).
    dims : int
        Number of scalar observations, ``sum_k dim(z_k)``.
    zrz : float
        ``sum_k z_k^T R_k^-1 z_k``.
    logdet_r : float
        ``sum_k log |R_k|``.
    """

    count: int = 0
    dims: int = 0
    zrz: float = 0.0
    logdet_r: float = 0.0

    @classmethod
    def of(cls, z: NDArray[np.float64], rinv: NDArray[np.float64]) -> ObservationStatistics:
        """Statistics of a validated batch.

        Parameters
        ----------
        z : (m, n) float64
            Observed values.
        rinv : (m, n, n) float64
            Inverse noise covariances (symmetric positive definite, already checked).
        """
        m, n = z.shape
        if n == 1:
            r, zc = rinv[:, 0, 0], z[:, 0]
            if m and (r == r[0]).all():  # one noise level for the batch: one logarithm
                zrz = float(r[0] * np.dot(zc, zc))
                logdet = -m * math.log(r[0])
            else:
                zrz = float(np.dot(zc * zc, r))
                logdet = -float(np.sum(np.log(r)))
        else:
            zrz = float(np.einsum("ki,kij,kj->", z, rinv, z))
            logdet = -float(np.sum(np.linalg.slogdet(rinv)[1])) if m else 0.0
        return cls(count=m, dims=m * n, zrz=zrz, logdet_r=logdet)

    def __add__(self, other: ObservationStatistics) -> ObservationStatistics:
        return ObservationStatistics(
            self.count + other.count, self.dims + other.dims,
            self.zrz + other.zrz, self.logdet_r + other.logdet_r,
        )

    def __sub__(self, other: ObservationStatistics) -> ObservationStatistics:
        return ObservationStatistics(
            self.count - other.count, self.dims - other.dims,
            self.zrz - other.zrz, self.logdet_r - other.logdet_r,
        )
