"""Errors raised by vehicle_sensor: one base class, one subclass per kind of fault."""
from driveby_common import errors as common


class SensorError(common.DrivebyError):
    """Base class of every error raised by the vehicle_sensor package."""


class ConfigError(SensorError, ValueError):
    """A sensor configuration holds a value outside its allowed range or an unknown key."""


class StreamError(SensorError, common.StreamError):
    """A sample stream is malformed: shapes differ, stamps go backwards, values not finite."""


class RateError(StreamError):
    """The measured input sample rate disagrees with the configured or required rate."""
