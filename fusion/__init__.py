"""Angular-profile estimation in information form (paper section 5).

>>> from fusion import AngularProfile, icosphere
>>> profile = AngularProfile(icosphere(3), n=1, rc=0.05)
"""

from fusion.consider import consider_bias, considered_covariance
from fusion.consistency import ConsistencyModel
from fusion.errors import FusionError, FusionValueError, NotObservableError, ProfileFileError
from fusion.evidence import (
    Evidence,
    RcChoice,
    choose_rc,
    log_evidence,
    log_evidence_gradient,
    log_pdet_prior,
    replace_prior,
)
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
from fusion.observation_statistics import ObservationStatistics
from fusion.profile import AngularProfile, Estimate
from fusion.recovery import Factor, SparseRecovery
from fusion.trend import TREND_KINDS, Trend, TrendPosterior

__all__ = [
    "TREND_KINDS",
    "AngularProfile",
    "ConsistencyModel",
    "Estimate",
    "Evidence",
    "Factor",
    "FusionError",
    "FusionValueError",
    "Mesh",
    "NotObservableError",
    "ObservationStatistics",
    "ProfileFileError",
    "RcChoice",
    "SparseRecovery",
    "Trend",
    "TrendPosterior",
    "choose_rc",
    "consider_bias",
    "considered_covariance",
    "entropic_information",
    "icosphere",
    "information_gain",
    "joint_information_gain",
    "log_determinant",
    "log_evidence",
    "log_evidence_gradient",
    "log_pdet_prior",
    "mutual_information",
    "next_best_direction",
    "next_best_view",
    "observation_gains",
    "replace_prior",
    "ring",
]
