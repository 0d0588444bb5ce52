"""
A two-axle test vehicle in the live node: its streams, their windows, what was estimated.

The node's ``vehicle`` parameter names the vehicle (:func:`live_vehicle`, the same file
format as ``replay --vehicle``, or ``scenario:<name or YAML path>``). With a ``two_axle``
vehicle that has named accelerometers the node receives every ``/vehicle/NAME/imu`` of it
and keeps their raw messages for the span of the open passage, as it keeps those it
records; a complete passage's windows become the :class:`ImuStream` mapping that ``replay``
reads from a bag (:func:`imu_streams`) and go to
:func:`~.from_record.passage_estimate`, the function ``replay`` calls.

Passages are cut on one stream (:func:`main_topic`): ``/vehicle/imu`` when it is remapped,
else the vehicle's first body accelerometer (``vehicle_sensor_node`` with named
accelerometers publishes no ``/vehicle/imu``). No rclpy here.
"""
from __future__ import annotations

from typing import Mapping, Optional, Sequence, Tuple, Type

import numpy as np

from driveby_common.bag.cdr import decode_messages, frame_id_of, IMU_ACCEL_COLUMNS
from driveby_common.bag.records import ImuStream
from driveby_common.bag.topics import IMU_TYPE

from .from_record import FALLBACK, MODEL_NOTE, two_axle_sensors, TwoAxleSetup
from .vehicle_file import load_vehicle

__all__ = ['DEFAULT_IMU_TOPIC', 'imu_streams', 'live_vehicle', 'main_topic',
           'two_axle_values']

DEFAULT_IMU_TOPIC = '/vehicle/imu'
GRAVITY_M_S2 = 9.81
"""Gravity of a vehicle given without its scenario, m/s^2 (as ``replay`` without one)."""


def live_vehicle(spec: str, *, error_cls: Type[Exception]
                 ) -> Tuple[Optional[TwoAxleSetup], Optional[str]]:
    """
    Return the two-axle setup of the ``vehicle`` parameter, and a note when it is not one.

    Parameters
    ----------
    spec : str
        '' (no vehicle), a vehicle YAML file or ``scenario:<name or YAML path>``.
    error_cls : type
        The exception raised for a value that cannot be used.

    Returns
    -------
    (TwoAxleSetup or None, str or None)
        The setup (None for '' or another vehicle) and, for another vehicle, the note that
        the single-sensor estimate is made.

    Raises
    ------
    error_cls
        One line naming the value (:func:`~.vehicle_file.load_vehicle`).

    """
    if not spec:
        return None, None
    got = load_vehicle(spec, what=f'vehicle={spec!r}', error_cls=error_cls)
    g = GRAVITY_M_S2 if got.gravity_m_s2 is None else got.gravity_m_s2
    setup = two_axle_sensors(got.vehicle, gravity_m_s2=g)
    note = None if setup is not None else (
        f'vehicle={spec!r}: not a two-axle vehicle with named accelerometers; '
        f'single-sensor estimate')
    return setup, note


def main_topic(setup: TwoAxleSetup, resolved_imu_topic: str) -> str:
    """
    Return the topic the passages are cut on.

    Parameters
    ----------
    setup : TwoAxleSetup
        The vehicle and its accelerometers.
    resolved_imu_topic : str
        ``/vehicle/imu`` after the node's remapping rules.

    Returns
    -------
    str
        The remapped topic when ``/vehicle/imu`` is remapped, else the first body
        accelerometer's topic (the first accelerometer's without one on the body).

    """
    if resolved_imu_topic != DEFAULT_IMU_TOPIC:
        return resolved_imu_topic
    body = [s for s in setup.sensors if s.mount == 'body']
    return (body or list(setup.sensors))[0].topic


def imu_streams(windows: Mapping[str, Sequence[Tuple[int, bytes]]]) -> dict:
    """
    Return the streams of raw message windows as ``replay`` reads them from a bag.

    Parameters
    ----------
    windows : mapping of str to sequence of (int, bytes)
        Per topic, (receive stamp ns, serialised ``sensor_msgs/Imu``) in arrival order.

    Returns
    -------
    dict of str to ImuStream
        One stream per topic with at least one message (a topic without any is left out,
        as a topic missing from a bag).

    """
    out = {}
    for topic, items in windows.items():
        if not items:
            continue
        t_ns, doubles = decode_messages(IMU_TYPE, [d for _, d in items])
        out[topic] = ImuStream(topic=topic, t_ns=np.asarray(t_ns, dtype=np.int64),
                               f_m_s2=np.ascontiguousarray(doubles[:, IMU_ACCEL_COLUMNS]),
                               frame_id=frame_id_of(items[0][1]),
                               log_t_ns=np.array([r for r, _ in items], dtype=np.int64))
    return out


def two_axle_values(result, setup: TwoAxleSetup, streams: Mapping[str, object]) -> dict:
    """
    Return the diagnostics key/values of how a two-axle passage was estimated.

    Parameters
    ----------
    result : EstimationResult
        What :func:`~.from_record.passage_estimate` returned.
    setup : TwoAxleSetup
        The vehicle and its accelerometers.
    streams : mapping of str to ImuStream
        The streams it was given.

    Returns
    -------
    dict
        ``two_axle_estimate``: ``model (N accelerometers)``, ``single-sensor: <why>``
        (the fall-back's warning, naming the stream) or ``none`` (no mode found);
        ``two_axle_missing_streams``: the vehicle's topics without a message in the
        passage (comma-separated, or '').

    """
    warnings = [str(w) for w in result.warnings]
    fallback = [w for w in warnings if w.endswith(FALLBACK)]
    if any(w.startswith(MODEL_NOTE) for w in warnings):
        estimate = f'model ({len(setup.sensors)} accelerometers)'
    elif fallback:
        estimate = f'single-sensor: {fallback[-1][:-len(FALLBACK)].rstrip(": ")}'
    else:
        estimate = 'none (no mode to fit)'
    return {'two_axle_estimate': estimate,
            'two_axle_missing_streams': ', '.join(setup.missing(streams))}
