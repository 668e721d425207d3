"""The tolerance of profile comparisons (light: the pytest plugin imports it at start-up)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.regression.errors import CompareError


@dataclass(frozen=True)
class Tolerance:
    """How far a profile may be from its reference.

    Parameters
    ----------
    sigma : float
        Largest allowed mean difference per node, in units of the combined sigma (>= 0).
    rtol : float
        Largest allowed relative change of the marginal information per node, and of the
        geometric-mean information per state from the log det (>= 0).
    """

    sigma: float = 0.1
    rtol: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("sigma", "rtol"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise CompareError(f"tolerance {name}: expected a finite number >= 0, got {v!r}")
