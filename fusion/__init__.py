"""Angular-profile estimation in information form (paper section 5).

>>> from fusion import AngularProfile, icosphere
>>> profile = AngularProfile(icosphere(3), n=1, rc=0.05)
"""

from fusion.consistency import ConsistencyModel
from fusion.errors import FusionError, FusionValueError, NotObservableError, ProfileFileError
from fusion.mesh import Mesh, icosphere, ring
from fusion.profile import AngularProfile, Estimate

__all__ = [
    "AngularProfile",
    "ConsistencyModel",
    "Estimate",
    "FusionError",
    "FusionValueError",
    "Mesh",
    "NotObservableError",
    "ProfileFileError",
    "icosphere",
    "ring",
]
