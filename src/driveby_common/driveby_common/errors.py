"""
Errors shared by every drive-by package.

:class:`DrivebyError` is the root of every error the project raises on purpose: the
packages' own bases (``BridgeSimError``, ``SensorError``, ``EstimatorError``) derive from
it, so a command-line front end catches one class to print a clean message.
"""


class DrivebyError(Exception):
    """Base class of every error raised by the drive-by packages."""


class ParameterError(DrivebyError, ValueError):
    """A ROS parameter (or a configuration field declared as one) has a bad type or value."""


class StreamError(DrivebyError, ValueError):
    """A sample stream is malformed: shapes differ, stamps go backwards, values not finite."""


class DriveBagError(DrivebyError):
    """A drive recording (rosbag2) cannot be written or read."""


class BagNotFoundError(DriveBagError):
    """The path holds no rosbag2 bag."""


class EmptyBagError(DriveBagError):
    """The bag holds no messages."""


class CorruptBagError(DriveBagError):
    """The bag cannot be read (truncated, damaged, unsupported)."""


class MissingTopicError(DriveBagError):
    """A topic the drive needs is absent or has no messages."""


class NoOdometryError(MissingTopicError):
    """The drive holds no odometry, so samples cannot be mapped to chainage."""


class MessageTypeError(DriveBagError):
    """A topic carries a message type other than the one expected."""
