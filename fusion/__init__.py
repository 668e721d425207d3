"""Angular-profile estimation in information form (paper section 5)."""

from fusion.errors import FusionError, FusionValueError, NotObservableError, ProfileFileError

__all__ = ["FusionError", "FusionValueError", "NotObservableError", "ProfileFileError"]
