"""Errors raised by vehicle_sensor: one base class, one subclass per kind of fault."""


class SensorError(Exception):
    """Base class of every error raised by the vehicle_sensor package."""


class ConfigError(SensorError, ValueError):
    """A sensor configuration holds a value outside its allowed range or an unknown key."""


class ParameterError(ConfigError):
    """A ROS parameter (or a configuration field declared as one) has a bad type or value."""


class StreamError(SensorError, ValueError):
    """A sample stream is malformed: shapes differ, stamps go backwards, values not finite."""


class RateError(StreamError):
    """The measured input sample rate disagrees with the configured or required rate."""


class DriveBagError(SensorError):
    """A drive recording (rosbag2) cannot be written or read."""
