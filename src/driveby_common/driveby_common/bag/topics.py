"""
Names of a recorded drive: message types, topics, frame ids and storages.

A drive holds ``/vehicle/imu`` (``sensor_msgs/msg/Imu``), ``/vehicle/odom``
(``nav_msgs/msg/Odometry``), optionally the simulator's truth topics and a
``/bridge_sim/scenario`` (``std_msgs/msg/String``) message with the scenario YAML. A vehicle
with several accelerometers publishes one Imu stream per sensor, ``/vehicle/NAME/imu`` (frame
id ``NAME``); the simulator's truth for it is ``/bridge_sim/NAME/imu``.
"""
from __future__ import annotations

import re
from typing import NamedTuple

IMU_TYPE = 'sensor_msgs/msg/Imu'
ODOM_TYPE = 'nav_msgs/msg/Odometry'
STRING_TYPE = 'std_msgs/msg/String'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'

IMU_TOPIC = '/vehicle/imu'
ODOM_TOPIC = '/vehicle/odom'
TRUTH_IMU_TOPIC = '/bridge_sim/imu'
TRUTH_ODOM_TOPIC = '/bridge_sim/odom'
SCENARIO_TOPIC = '/bridge_sim/scenario'
CLOCK_TOPIC = '/clock'

#: Default frame of the accelerometer (sensor frame, z up), as in ``driveby_ros.convert``.
IMU_FRAME_ID = 'vehicle_imu'
#: Frame of the odometry: ``pose.position.x`` is chainage along the deck.
ODOM_FRAME_ID = 'bridge'
#: Child frame of the odometry (the vehicle).
ODOM_CHILD_FRAME_ID = 'vehicle'

STORAGES = ('mcap', 'sqlite3')

_NAME_PATTERN = r'[A-Za-z][A-Za-z0-9_]*'        # a ROS name token
_SENSOR_NAME = re.compile(_NAME_PATTERN)
_STREAM_TOPIC = re.compile(rf'/(vehicle|bridge_sim)/{_NAME_PATTERN}/imu')


class BagTopic(NamedTuple):
    """One topic of a bag: name, message type and message count."""

    name: str
    msgtype: str
    message_count: int


def imu_stream_topic(name: str, *, truth: bool = False) -> str:
    """
    Return the Imu topic of the accelerometer ``name``.

    Parameters
    ----------
    name : str
        Sensor name, a ROS name token (letters, digits, ``_``; starts with a letter).
    truth : bool
        The simulator's truth topic (``/bridge_sim/NAME/imu``) instead of the vehicle's
        (``/vehicle/NAME/imu``).

    Returns
    -------
    str
        The topic name.

    Raises
    ------
    DriveBagError
        When ``name`` is not a valid name token.

    """
    from driveby_common.errors import DriveBagError

    if not is_sensor_name(name):
        msg = (f'sensor {name=} is not a ROS name token (letters, digits and _, '
               'starting with a letter)')
        raise DriveBagError(msg)
    return f'/{"bridge_sim" if truth else "vehicle"}/{name}/imu'


def is_sensor_name(name) -> bool:
    """Return whether ``name`` is a valid accelerometer name (a ROS name token)."""
    return isinstance(name, str) and bool(_SENSOR_NAME.fullmatch(name))


def accelerometer_topic(name: str, *, truth: bool = False) -> str:
    """
    Return the Imu topic of accelerometer ``name``, ``''`` being the single sensor.

    Parameters
    ----------
    name : str
        ``''`` (the vehicle's one accelerometer: ``/vehicle/imu``, ``/bridge_sim/imu``) or a
        sensor name (:func:`imu_stream_topic`).
    truth : bool
        The simulator's truth topic instead of the vehicle's.

    Returns
    -------
    str
        The topic name.

    """
    if not name:
        return TRUTH_IMU_TOPIC if truth else IMU_TOPIC
    return imu_stream_topic(name, truth=truth)


def is_imu_stream_topic(topic: str) -> bool:
    """
    Return whether ``topic`` names one accelerometer of several.

    Parameters
    ----------
    topic : str
        A topic name.

    Returns
    -------
    bool
        True for ``/vehicle/NAME/imu`` and ``/bridge_sim/NAME/imu``.

    """
    return bool(_STREAM_TOPIC.fullmatch(topic))
