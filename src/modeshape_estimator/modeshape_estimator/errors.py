"""
Errors raised by the mode-shape estimator core.

Every error derives from :class:`EstimatorError`, so a caller (the ROS node, the ``replay``
command) can catch the one base class and report the message. Messages name the bad value
and the allowed range.

Hierarchy::

    EstimatorError
    +-- ConfigError            invalid EstimatorConfig / PassageConfig value
    +-- PassageError           a passage cannot be cut or must not be estimated
    |   +-- TimeOrderError     sample stamps go backwards (non-monotonic time)
    |   +-- PartialPassageError entry or exit of the sensor was not observed
    |   +-- VehicleMotionError vehicle stopped or reversed on the bridge
    |   +-- InsufficientDataError too few samples / no IMU data over the crossing
    +-- IdentificationError    no bridge frequency could be identified
    +-- ResultFormatError      JSON that does not follow modeshape_estimator/result/v1
"""
from driveby_common.errors import DrivebyError


class EstimatorError(DrivebyError):
    """Base class of every error raised by ``modeshape_estimator``."""


class ConfigError(EstimatorError, ValueError):
    """A configuration value is out of its allowed range or of the wrong type."""


class PassageError(EstimatorError):
    """A passage cannot be cut from the data or must not be estimated."""


class TimeOrderError(PassageError, ValueError):
    """Sample stamps are not monotonic (a stamp is older than its predecessor)."""


class PartialPassageError(PassageError):
    """The sensor's entry to or exit from the bridge was not observed."""


class VehicleMotionError(PassageError):
    """The vehicle stopped or reversed while on the bridge."""


class InsufficientDataError(PassageError):
    """The passage holds too few samples (or none) to be estimated."""


class IdentificationError(EstimatorError):
    """No bridge frequency could be identified in the passage's spectrum."""


class ResultFormatError(EstimatorError, ValueError):
    """A result document does not follow the ``modeshape_estimator/result/v1`` schema."""
