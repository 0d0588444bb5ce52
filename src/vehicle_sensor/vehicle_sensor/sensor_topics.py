"""
Topic names of the vehicle's accelerometers, shared by the nodes and the offline bags.

A vehicle with one accelerometer (name ``''``) keeps ``/bridge_sim/imu`` and
``/vehicle/imu``; each named accelerometer ``NAME`` of a multi-sensor vehicle has its own
``/bridge_sim/NAME/imu`` (ideal) and ``/vehicle/NAME/imu`` (through its sensor model, frame
``NAME``, seed ``seed + index``).
"""
from __future__ import annotations

from typing import Sequence, Tuple

from driveby_common.bag.topics import accelerometer_topic, is_sensor_name
from vehicle_sensor.errors import ConfigError

TRUTH_PREFIX = '/bridge_sim'
SENSOR_PREFIX = '/vehicle'


def imu_topic(prefix: str, name: str) -> str:
    """
    Return the Imu topic of accelerometer ``name`` under ``prefix``.

    Parameters
    ----------
    prefix : str
        ``/bridge_sim`` (ideal) or ``/vehicle`` (sensor output).
    name : str
        Accelerometer name; ``''`` for the single sensor.

    Returns
    -------
    str
        ``prefix + '/imu'`` or ``prefix + '/' + name + '/imu'``.

    """
    if prefix not in (TRUTH_PREFIX, SENSOR_PREFIX):
        msg = f'{prefix=} must be {TRUTH_PREFIX!r} or {SENSOR_PREFIX!r}'
        raise ConfigError(msg)
    return accelerometer_topic(name, truth=prefix == TRUTH_PREFIX)


def check_sensor_names(names: Sequence[str]) -> Tuple[str, ...]:
    """
    Validate accelerometer names: ``('',)`` or distinct ROS name tokens.

    Parameters
    ----------
    names : sequence of str
        The names, in stream order.

    Returns
    -------
    tuple of str

    Raises
    ------
    ConfigError
        Empty, a bad token (letters, digits, ``_``, starting with a letter), a repeated
        name, or ``''`` beside other names.

    """
    names = tuple(names)
    if names == ('',):
        return names
    bad = [n for n in names if not is_sensor_name(n)]
    if not names or bad or len(set(names)) != len(names):
        msg = (f'accelerometers={list(names)!r}: give [\'\'] (one sensor) or distinct names '
               'of letters, digits and _ starting with a letter')
        raise ConfigError(msg)
    return names
