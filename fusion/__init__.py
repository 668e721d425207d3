"""Angular-profile estimation in information form (paper section 5).

>>> from fusion import AngularProfile, icosphere
>>> profile = AngularProfile(icosphere(3), n=1, rc=0.05)
"""

from fusion.consistency import ConsistencyModel
from fusion.errors import FusionError, FusionValueError, NotObservableError, ProfileFileError
from fusion.information import (
    entropic_information,
    information_gain,
    joint_information_gain,
    log_determinant,
    mutual_information,
    next_best_direction,
    next_best_view,
    observation_gains,
)
from fusion.mesh import Mesh, icosphere, ring
from fusion.profile import AngularProfile, Estimate
from fusion.recovery import Factor, SparseRecovery

__all__ = [
    "AngularProfile",
    "ConsistencyModel",
    "Estimate",
    "Factor",
    "FusionError",
    "FusionValueError",
    "Mesh",
    "NotObservableError",
    "ProfileFileError",
    "SparseRecovery",
    "entropic_information",
    "icosphere",
    "information_gain",
    "joint_information_gain",
    "log_determinant",
    "mutual_information",
    "next_best_direction",
    "next_best_view",
    "observation_gains",
    "ring",
]
