"""
Recorded drives as rosbag2 bags (MCAP or sqlite3), written and read with rosbags.

A drive holds ``/vehicle/imu`` (``sensor_msgs/msg/Imu``), ``/vehicle/odom``
(``nav_msgs/msg/Odometry``), optionally the simulator's truth topics and a
``/bridge_sim/scenario`` (``std_msgs/msg/String``) message with the scenario YAML.

Writing (:class:`DriveBagWriter`, :func:`record_passage`) is atomic: the bag is
built under a hidden temporary sibling directory and renamed into place only when
it is complete, so a crash never leaves a half-written bag under the final name.

Reading (:func:`read_drive`) is vectorised: Imu and Odometry messages with a
constant ``frame_id`` have a constant CDR length, so all messages of a topic are
decoded at once with one structured numpy view over their concatenated payloads.
Irregular messages (varying frame ids, big-endian CDR) fall back to a
per-message rosbags deserialisation. Indexed MCAP files (what rosbags and
``ros2 bag record`` write) are read straight from their chunks: the message
indexes give every message's offset, so a topic's payloads are gathered into one
(N, L) array without a Python loop over messages; any other bag (sqlite3,
unindexed or unusual MCAP) goes through rosbags' ``Reader``, with the same result.

Time stamps are integer nanoseconds (``t_ns``, int64). This module imports no
rclpy and no ``*_msgs`` package.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import tempfile
from typing import NamedTuple

import numpy as np
import yaml

from driveby_common.errors import (BagNotFoundError, CorruptBagError, DriveBagError,
                                   EmptyBagError, MessageTypeError, MissingTopicError,
                                   NoOdometryError)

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

#: Default frame of the accelerometer (sensor frame, z up), as in ``ros_convert``.
IMU_FRAME_ID = 'vehicle_imu'
#: Frame of the odometry: ``pose.position.x`` is chainage along the deck.
ODOM_FRAME_ID = 'bridge'
#: Child frame of the odometry (the vehicle).
ODOM_CHILD_FRAME_ID = 'vehicle'

STORAGES = ('mcap', 'sqlite3')

_NS_PER_S = 1_000_000_000
_CDR_LE = b'\x00\x01'
_CDR_BE = b'\x00\x00'
# Number of float64 values after the strings, and offsets (in doubles) of the fields used.
_IMU_DOUBLES = 37           # orientation 4, cov 9, angular velocity 3, cov 9, lin acc 3, cov 9
_IMU_ACC = 25               # linear_acceleration.x
_ODOM_DOUBLES = 85          # pose 3+4, cov 36, twist 3+3, cov 36
_ODOM_POS = 0               # pose.pose.position.x
_ODOM_VEL = 43              # twist.twist.linear.x
#: Columns of the float64 block returned by :func:`decode_messages` (public names).
IMU_ACCEL_COLUMNS = slice(_IMU_ACC, _IMU_ACC + 3)     # linear_acceleration x, y, z
ODOM_CHAINAGE_COLUMN = _ODOM_POS                     # pose.pose.position.x
ODOM_SPEED_COLUMN = _ODOM_VEL                        # twist.twist.linear.x


# --------------------------------------------------------------------------- records
class BagTopic(NamedTuple):
    """One topic of a bag: name, message type and message count."""

    name: str
    msgtype: str
    message_count: int


def _frozen(array):
    array = np.ascontiguousarray(array)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class DriveRecord:
    """
    A recorded drive as numpy arrays (read-only), as returned by :func:`read_drive`.

    Attributes
    ----------
    path : Path
        The bag directory (or storage file) that was read.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    imu_topic, odom_topic : str
        The topics read.
    imu_t_ns : ndarray of int64, shape (N,)
        Imu header stamps (the publisher's clock), ns.
    imu_f : ndarray of float64, shape (N, 3)
        ``linear_acceleration`` (specific force in the sensor frame), m/s^2.
    odom_t_ns : ndarray of int64, shape (M,)
        Odometry header stamps, ns.
    odom_x_m : ndarray of float64, shape (M,)
        ``pose.pose.position.x``: chainage from the entry support, m.
    odom_v_m_s : ndarray of float64, shape (M,)
        ``twist.twist.linear.x``: speed, m/s.
    scenario_yaml : str or None
        The last ``/bridge_sim/scenario`` message, if the bag has one.
    topics : tuple of BagTopic
        Every topic found in the bag.
    imu_log_t_ns, odom_log_t_ns : ndarray of int64
        Bag (receive) time of each message, ns.
    imu_frame_id, odom_frame_id : str
        Frame id of the first message of each topic.
    warnings : tuple of str
        Plain sentences about what was noticed while reading.

    """

    path: Path
    storage: str
    imu_topic: str
    odom_topic: str
    imu_t_ns: np.ndarray
    imu_f: np.ndarray
    odom_t_ns: np.ndarray
    odom_x_m: np.ndarray
    odom_v_m_s: np.ndarray
    scenario_yaml: str | None
    topics: tuple = ()
    imu_log_t_ns: np.ndarray = field(default_factory=lambda: _frozen(np.zeros(0, np.int64)))
    odom_log_t_ns: np.ndarray = field(default_factory=lambda: _frozen(np.zeros(0, np.int64)))
    imu_frame_id: str = ''
    odom_frame_id: str = ''
    warnings: tuple = ()

    @property
    def imu_z(self):
        """Vertical specific force ``linear_acceleration.z``, m/s^2, shape (N,)."""
        return self.imu_f[:, 2]

    @property
    def imu_t_s(self):
        """Imu stamps in seconds relative to the first Imu stamp, float64."""
        if self.imu_t_ns.size == 0:
            return np.zeros(0)
        return (self.imu_t_ns - self.imu_t_ns[0]) * 1e-9

    @property
    def imu_rate_hz(self):
        """Median Imu sample rate, Hz (nan with fewer than two samples)."""
        if self.imu_t_ns.size < 2:
            return float('nan')
        return 1e9 / float(np.median(np.diff(self.imu_t_ns)))

    @property
    def topic_names(self):
        """Names of every topic in the bag."""
        return tuple(t.name for t in self.topics)


# --------------------------------------------------------------------------- CDR layout
def _align(offset, size):
    return (offset + size - 1) // size * size


def _u32(buf, offset):
    return int.from_bytes(bytes(buf[offset:offset + 4]), 'little')


def _imu_layout(first):
    """Return (frame_len_offsets, doubles_offset, length) of a little-endian Imu message."""
    n = _u32(first, 12)
    rel = _align(12 + n, 8)
    return (12,), 4 + rel, 4 + rel + 8 * _IMU_DOUBLES


def _odom_layout(first):
    """Return (string_len_offsets, doubles_offset, length) of a little-endian Odometry."""
    n = _u32(first, 12)
    child = _align(12 + n, 4)
    m = _u32(first, 4 + child)
    rel = _align(child + 4 + m, 8)
    return (12, 4 + child), 4 + rel, 4 + rel + 8 * _ODOM_DOUBLES


_LAYOUTS = {IMU_TYPE: (_imu_layout, _IMU_DOUBLES), ODOM_TYPE: (_odom_layout, _ODOM_DOUBLES)}


def _frame_id(first):
    n = _u32(first, 12)
    return bytes(first[16:16 + max(n - 1, 0)]).decode('utf-8', 'replace')


def _struct_view(buf, count, length, doubles_offset, n_doubles):
    """Structured view (stamp and float64 block) over ``count`` rows of ``length`` bytes."""
    dtype = np.dtype({
        'names': ['sec', 'nanosec', 'doubles'],
        'formats': ['<i4', '<u4', ('<f8', (n_doubles,))],
        'offsets': [4, 8, doubles_offset],
        'itemsize': length,
    })
    return np.frombuffer(buf, dtype=dtype, count=count)


def _decode_rows(msgtype, rows):
    """Decode an (N, L) uint8 array of equal-length messages; None if their layout differs."""
    n_rows, length = rows.shape
    layout_of, n_doubles = _LAYOUTS[msgtype]
    if n_rows == 0:
        return np.zeros(0, np.int64), np.zeros((0, n_doubles))
    first = rows[0].tobytes()
    if length < 16 or first[:2] != _CDR_LE:
        return None
    len_offsets, doubles_offset, expected = layout_of(first)
    if expected != length:
        return None
    if np.any(rows[:, :2] != rows[0, :2]):
        return None
    for off in len_offsets:
        if np.any(rows[:, off:off + 4] != rows[0, off:off + 4]):
            return None
    rows = np.ascontiguousarray(rows)
    dtype = np.dtype({
        'names': ['sec', 'nanosec', 'doubles'],
        'formats': ['<i4', '<u4', ('<f8', (n_doubles,))],
        'offsets': [4, 8, doubles_offset],
        'itemsize': length,
    })
    view = rows.reshape(-1).view(dtype)
    t_ns = view['sec'].astype(np.int64) * _NS_PER_S + view['nanosec'].astype(np.int64)
    return t_ns, np.array(view['doubles'], dtype=np.float64)


def _decode_vectorised(msgtype, datas):
    """Decode equal-layout messages at once; return (t_ns, doubles) or None if irregular."""
    if not datas:
        return np.zeros(0, np.int64), np.zeros((0, _LAYOUTS[msgtype][1]))
    length = len(datas[0])
    if any(len(d) != length for d in datas):
        return None
    rows = np.frombuffer(b''.join(datas), dtype=np.uint8).reshape(len(datas), length)
    return _decode_rows(msgtype, rows)


def _typestore():
    from rosbags.typesys import get_typestore, Stores
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_TYPESTORE = None


def _decode_per_message(msgtype, datas):
    """Decode messages one by one with rosbags (any layout, either endianness)."""
    store = _typestore()
    n = len(datas)
    t_ns = np.empty(n, np.int64)
    n_doubles = _LAYOUTS[msgtype][1]
    doubles = np.zeros((n, n_doubles))
    for i, data in enumerate(datas):
        msg = store.deserialize_cdr(data, msgtype)
        stamp = msg.header.stamp
        t_ns[i] = stamp.sec * _NS_PER_S + stamp.nanosec
        if msgtype == IMU_TYPE:
            acc = msg.linear_acceleration
            doubles[i, _IMU_ACC:_IMU_ACC + 3] = (acc.x, acc.y, acc.z)
        else:
            doubles[i, _ODOM_POS] = msg.pose.pose.position.x
            doubles[i, _ODOM_VEL] = msg.twist.twist.linear.x
    return t_ns, doubles


def decode_messages(msgtype, datas):
    """
    Decode raw CDR messages of one type into stamps and their float64 block.

    Parameters
    ----------
    msgtype : str
        ``'sensor_msgs/msg/Imu'`` or ``'nav_msgs/msg/Odometry'``.
    datas : sequence of bytes, or ndarray of uint8 with shape (N, L)
        Serialised messages (with the 4-byte CDR encapsulation header); a 2-D array holds
        N messages of L bytes each.

    Returns
    -------
    t_ns : ndarray of int64, shape (N,)
        Header stamps, ns.
    doubles : ndarray of float64, shape (N, D)
        The message's float64 fields in declaration order (D = 37 for Imu, 85 for
        Odometry). Only the fields this module reads are guaranteed on the
        per-message fallback path (linear acceleration; position x and speed).

    """
    if msgtype not in _LAYOUTS:
        msg = f'{msgtype=} is not decodable; expected {IMU_TYPE} or {ODOM_TYPE}'
        raise MessageTypeError(msg)
    if isinstance(datas, np.ndarray):
        out = _decode_rows(msgtype, datas)
        if out is None:
            datas = [row.tobytes() for row in datas]
    else:
        out = _decode_vectorised(msgtype, datas)
    if out is None:
        out = _decode_per_message(msgtype, datas)
    return out


# --------------------------------------------------------------------------- encoding
def _split_stamps(t_ns):
    t_ns = np.asarray(t_ns)
    if t_ns.ndim != 1:
        msg = f't_ns must be one-dimensional, got shape {t_ns.shape}'
        raise DriveBagError(msg)
    if not np.issubdtype(t_ns.dtype, np.integer):
        msg = f't_ns must hold integer nanoseconds, got dtype {t_ns.dtype}'
        raise DriveBagError(msg)
    t_ns = t_ns.astype(np.int64)
    if t_ns.size and (t_ns.min() < -(2**31) * _NS_PER_S or t_ns.max() >= (2**31) * _NS_PER_S):
        msg = (f't_ns must lie in [-2**31 s, 2**31 s) (int32 seconds), got '
               f'[{int(t_ns.min())}, {int(t_ns.max())}] ns')
        raise DriveBagError(msg)
    return t_ns, t_ns // _NS_PER_S, t_ns % _NS_PER_S


def imu_template(*, frame_id=IMU_FRAME_ID, noise_var=0.0, orientation=(0.0, 0.0, 0.0, 1.0),
                 orientation_covariance=(-1.0,) + (0.0,) * 8,
                 angular_velocity=(0.0, 0.0, 0.0),
                 angular_velocity_covariance=(-1.0,) + (0.0,) * 8,
                 linear_acceleration_covariance=None):
    """
    Serialise one Imu message whose stamp and linear acceleration get filled per sample.

    The defaults follow ``driveby_ros.convert.imu_msg`` (REP 145): identity
    quaternion with ``orientation_covariance[0] = -1`` and
    ``angular_velocity_covariance[0] = -1`` (not provided), the z variance ``noise_var``
    ((m/s^2)^2, 0 = unknown) at index 8 of ``linear_acceleration_covariance`` unless that
    is given in full. Returns little-endian CDR bytes.
    """
    store = _typestore()
    types = store.types
    if linear_acceleration_covariance is None:
        linear_acceleration_covariance = np.zeros(9)
        linear_acceleration_covariance[8] = float(noise_var)
    msg = types[IMU_TYPE](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=frame_id),
        orientation=types['geometry_msgs/msg/Quaternion'](*map(float, orientation)),
        orientation_covariance=np.asarray(orientation_covariance, np.float64).reshape(9),
        angular_velocity=types['geometry_msgs/msg/Vector3'](*map(float, angular_velocity)),
        angular_velocity_covariance=np.asarray(
            angular_velocity_covariance, np.float64).reshape(9),
        linear_acceleration=types['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0),
        linear_acceleration_covariance=np.asarray(
            linear_acceleration_covariance, np.float64).reshape(9),
    )
    return bytes(store.serialize_cdr(msg, IMU_TYPE, little_endian=True))


def odometry_template(*, frame_id=ODOM_FRAME_ID, child_frame_id=ODOM_CHILD_FRAME_ID,
                      position_var=0.0, speed_var=0.0, pose_covariance=None,
                      twist_covariance=None):
    """
    Serialise one Odometry message whose stamp, position x and speed get filled per sample.

    The defaults follow ``driveby_ros.convert.odom_msg``: identity orientation,
    ``position_var`` (m^2) in ``pose.covariance[0]`` and ``speed_var`` ((m/s)^2) in
    ``twist.covariance[0]`` unless the 36-element covariances are given. Returns
    little-endian CDR bytes.
    """
    store = _typestore()
    t = store.types
    vec = t['geometry_msgs/msg/Vector3']
    if pose_covariance is None:
        pose_covariance = np.zeros(36)
        pose_covariance[0] = float(position_var)
    if twist_covariance is None:
        twist_covariance = np.zeros(36)
        twist_covariance[0] = float(speed_var)
    msg = t[ODOM_TYPE](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=frame_id),
        child_frame_id=child_frame_id,
        pose=t['geometry_msgs/msg/PoseWithCovariance'](
            pose=t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](0.0, 0.0, 0.0),
                orientation=t['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0)),
            covariance=np.asarray(pose_covariance, np.float64).reshape(36)),
        twist=t['geometry_msgs/msg/TwistWithCovariance'](
            twist=t['geometry_msgs/msg/Twist'](
                linear=vec(0.0, 0.0, 0.0), angular=vec(0.0, 0.0, 0.0)),
            covariance=np.asarray(twist_covariance, np.float64).reshape(36)),
    )
    return bytes(store.serialize_cdr(msg, ODOM_TYPE, little_endian=True))


def _fill(template, msgtype, t_ns, columns):
    """Copy ``template`` with stamps and float64 fields set; returns (bytes, length)."""
    _, sec, nanosec = _split_stamps(t_ns)
    layout_of, n_doubles = _LAYOUTS[msgtype]
    _, doubles_offset, length = layout_of(template)
    if length != len(template):
        msg = f'template of {msgtype} has length {len(template)}, layout says {length}'
        raise DriveBagError(msg)
    n = sec.size
    buf = bytearray(template * n)
    view = _struct_view(buf, n, length, doubles_offset, n_doubles)
    view['sec'] = sec
    view['nanosec'] = nanosec
    for index, values in columns.items():
        view['doubles'][:, index] = values
    return bytes(buf), length


def encode_imu(t_ns, specific_force_m_s2, *, template=None):
    """
    Serialise Imu messages for samples at once (vectorised).

    Parameters
    ----------
    t_ns : array_like of int, shape (N,)
        Header stamps, ns.
    specific_force_m_s2 : array_like, shape (N, 3) or (N,)
        ``linear_acceleration``; a 1-D array is the z component (x = y = 0).
    template : bytes, optional
        A serialised Imu (see :func:`imu_template`) giving every other field.

    Returns
    -------
    list of bytes
        One little-endian CDR message per sample.

    """
    t_ns = np.asarray(t_ns)
    f = np.asarray(specific_force_m_s2, dtype=np.float64)
    if f.ndim == 1:
        f = np.column_stack([np.zeros_like(f), np.zeros_like(f), f])
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] != t_ns.shape[0]:
        msg = (f'specific_force_m_s2 must have shape ({t_ns.shape[0]}, 3) or '
               f'({t_ns.shape[0]},), got {f.shape}')
        raise DriveBagError(msg)
    template = imu_template() if template is None else bytes(template)
    cols = {_IMU_ACC + k: f[:, k] for k in range(3)}
    data, length = _fill(template, IMU_TYPE, t_ns, cols)
    return [data[i:i + length] for i in range(0, len(data), length)]


def encode_odometry(t_ns, chainage_m, speed_m_s, *, template=None):
    """Serialise Odometry messages (chainage in ``pose.position.x``, speed in twist) at once."""
    t_ns = np.asarray(t_ns)
    x = np.asarray(chainage_m, dtype=np.float64)
    v = np.asarray(speed_m_s, dtype=np.float64)
    if x.shape != t_ns.shape or v.shape != t_ns.shape:
        msg = (f'chainage_m {x.shape} and speed_m_s {v.shape} must match t_ns '
               f'{t_ns.shape}')
        raise DriveBagError(msg)
    template = odometry_template() if template is None else bytes(template)
    data, length = _fill(template, ODOM_TYPE, t_ns, {_ODOM_POS: x, _ODOM_VEL: v})
    return [data[i:i + length] for i in range(0, len(data), length)]


def encode_string(text):
    """Serialise a ``std_msgs/msg/String``."""
    store = _typestore()
    msg = store.types[STRING_TYPE](data=str(text))
    return bytes(store.serialize_cdr(msg, STRING_TYPE, little_endian=True))


def decode_string(data):
    """Deserialise a ``std_msgs/msg/String`` to its text."""
    return _typestore().deserialize_cdr(data, STRING_TYPE).data


def encode_clock(t_ns):
    """Serialise ``rosgraph_msgs/msg/Clock`` messages for stamps ``t_ns`` at once."""
    _, sec, nanosec = _split_stamps(t_ns)
    n = sec.size
    rows = np.zeros((n, 12), np.uint8)
    rows[:, 1] = 1
    rows[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(n, 4)
    rows[:, 8:12] = nanosec.astype('<u4').view(np.uint8).reshape(n, 4)
    data = rows.tobytes()
    return [data[i:i + 12] for i in range(0, len(data), 12)]


# --------------------------------------------------------------------------- writer
def _check_storage(storage):
    if storage not in STORAGES:
        msg = f'{storage=} is not supported; expected one of {STORAGES}'
        raise DriveBagError(msg)
    return storage


class DriveBagWriter:
    """
    Write a drive as a rosbag2 bag (metadata version 9), atomically.

    Use as a context manager. Messages are collected in memory and written in
    time order when the context closes without an exception; the bag is built in
    a hidden temporary directory beside ``path`` and renamed to ``path`` at the end.

    Parameters
    ----------
    path : str or Path
        The bag directory to create (must not exist unless ``overwrite``).
    storage : {'mcap', 'sqlite3'}
        Storage plugin. MCAP chunks are zstd-compressed when ``compress``.
    compress : bool
        Compress MCAP chunks (storage-level zstd; readable by ``ros2 bag``).
    overwrite : bool
        Replace an existing bag at ``path``.
    custom_data : mapping of str to str, optional
        Stored in ``metadata.yaml`` (``custom_data``), e.g. the command that made the bag.

    Examples
    --------
    >>> with DriveBagWriter('drive') as bag:                   # doctest: +SKIP
    ...     bag.write_imu(t_ns, f_m_s2)
    ...     bag.write_odometry(t_ns, x_m, v_m_s)
    ...     bag.write_scenario(yaml_text)

    """

    def __init__(self, path, *, storage='mcap', compress=True, overwrite=False,
                 custom_data=None):
        self.path = Path(path)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.storage = _check_storage(storage)
        self.compress = bool(compress)
        self.overwrite = bool(overwrite)
        self._topics = {}           # topic -> msgtype, in order of first use
        self._chunks = []           # (topic, t_ns array, list of bytes)
        self._scenario = None
        self._open = False

    # -- context
    def __enter__(self):
        if self.path.exists() and not self.overwrite:
            msg = f'{self.path} exists already; choose another path or pass overwrite'
            raise DriveBagError(msg)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            msg = f'cannot create the directory of {self.path}: {exc.strerror or exc}'
            raise DriveBagError(msg) from None
        self._open = True
        return self

    def __exit__(self, exc_type, exc, tb):
        self._open = False
        if exc_type is None:
            self._commit()
        self._chunks.clear()
        return False

    # -- message sources
    def _add(self, topic, msgtype, t_ns, datas):
        if not self._open:
            msg = 'DriveBagWriter is not open; use it as a context manager'
            raise DriveBagError(msg)
        known = self._topics.setdefault(topic, msgtype)
        if known != msgtype:
            msg = f'topic {topic} already holds {known}, cannot add {msgtype}'
            raise DriveBagError(msg)
        t_ns = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        if t_ns.size != len(datas):
            msg = f'{t_ns.size} stamps for {len(datas)} messages on {topic}'
            raise DriveBagError(msg)
        self._chunks.append((topic, t_ns, list(datas)))

    def write_imu(self, t_ns, specific_force_m_s2, *, topic=IMU_TOPIC, template=None):
        """Add Imu samples (stamps ``t_ns``, specific force (N,3) or z (N,), m/s^2)."""
        datas = encode_imu(t_ns, specific_force_m_s2, template=template)
        self._add(topic, IMU_TYPE, t_ns, datas)

    def write_odometry(self, t_ns, chainage_m, speed_m_s, *, topic=ODOM_TOPIC, template=None):
        """Add Odometry samples: chainage from the entry support (m) and speed (m/s)."""
        datas = encode_odometry(t_ns, chainage_m, speed_m_s, template=template)
        self._add(topic, ODOM_TYPE, t_ns, datas)

    def write_clock(self, t_ns, *, topic=CLOCK_TOPIC):
        """Add ``/clock`` messages, one per stamp."""
        self._add(topic, CLOCK_TYPE, t_ns, encode_clock(t_ns))

    def write_scenario(self, yaml_text, *, topic=SCENARIO_TOPIC, t_ns=None):
        """Add the scenario YAML as one String message (at the first stamp by default)."""
        self._topics.setdefault(topic, STRING_TYPE)
        self._scenario = (topic, None if t_ns is None else int(t_ns), encode_string(yaml_text))

    def write_raw(self, topic, msgtype, t_ns, datas):
        """Add already serialised CDR messages (``datas``) with bag times ``t_ns``."""
        if isinstance(datas, (bytes, bytearray, memoryview)):
            datas = [datas]
            t_ns = [t_ns]
        datas = [bytes(d) for d in datas]
        for d in datas:
            if len(d) < 4 or d[:2] not in (_CDR_LE, _CDR_BE):
                msg = f'message on {topic} is not CDR (header {d[:4]!r})'
                raise DriveBagError(msg)
        self._add(topic, msgtype, t_ns, datas)

    # -- output
    def _commit(self):
        from rosbags.rosbag2 import Writer, StoragePlugin
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        stamps = [c[1] for c in self._chunks]
        all_t = np.concatenate(stamps) if stamps else np.zeros(0, np.int64)
        if self._scenario is not None:
            topic, t_ns, data = self._scenario
            if t_ns is None:
                t_ns = int(all_t.min()) if all_t.size else 0
            self._chunks.append((topic, np.array([t_ns], np.int64), [data]))
            all_t = np.concatenate([all_t, [t_ns]])
        if all_t.size == 0:
            msg = f'nothing to write to {self.path}: no messages were added'
            raise EmptyBagError(msg)
        which = np.concatenate([np.full(c[1].size, k) for k, c in enumerate(self._chunks)])
        index = np.concatenate([np.arange(c[1].size) for c in self._chunks])
        # scenario first among equal stamps, then stable by insertion
        is_scenario = np.array([c[0] == SCENARIO_TOPIC for c in self._chunks])[which]
        order = np.lexsort((~is_scenario, all_t))

        parent = self.path.parent
        tmp_parent = Path(tempfile.mkdtemp(prefix=f'.{self.path.name}.', suffix='.tmp',
                                           dir=parent))
        tmp_bag = tmp_parent / self.path.name
        try:
            plugin = StoragePlugin.MCAP if self.storage == 'mcap' else StoragePlugin.SQLITE3
            writer = Writer(tmp_bag, version=9, storage_plugin=plugin)
            if self.storage == 'mcap' and self.compress:
                writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            for key, value in self.custom_data.items():
                writer.set_custom_data(key, value)
            store = _typestore()
            with writer:
                conns = {topic: writer.add_connection(topic, msgtype, typestore=store)
                         for topic, msgtype in self._topics.items()}
                chunk_conns = [conns[c[0]] for c in self._chunks]
                chunk_datas = [c[2] for c in self._chunks]
                write = writer.write
                for k, i, t in zip(which[order].tolist(), index[order].tolist(),
                                   all_t[order].tolist()):
                    write(chunk_conns[k], t, chunk_datas[k][i])
            self._replace(tmp_bag)
        finally:
            shutil.rmtree(tmp_parent, ignore_errors=True)

    def _replace(self, tmp_bag):
        if self.path.exists():
            if not self.overwrite:
                msg = f'{self.path} appeared while writing; not overwriting'
                raise DriveBagError(msg)
            old = tmp_bag.parent / (self.path.name + '.old')
            os.replace(self.path, old)
            try:
                os.replace(tmp_bag, self.path)
            except OSError:
                os.replace(old, self.path)      # put the previous bag back
                raise
            return
        os.replace(tmp_bag, self.path)


def record_passage(path, imu_msgs_raw, odom_msgs_raw, *, imu_topic=IMU_TOPIC,
                   odom_topic=ODOM_TOPIC, scenario_yaml=None, extra=(), storage='mcap',
                   overwrite=False):
    """
    Write the raw messages of one passage, as the node received them, to a bag.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (atomically).
    imu_msgs_raw, odom_msgs_raw : iterable of (int, bytes)
        ``(receive stamp ns, serialised CDR message)`` pairs, e.g. from
        ``rclpy.serialization.serialize_message`` or a subscription with ``raw=True``.
    imu_topic, odom_topic : str
        Topic names to record them under.
    scenario_yaml : str, optional
        Scenario text for ``/bridge_sim/scenario``.
    extra : iterable of (topic, msgtype, iterable of (int, bytes))
        Further topics to record.
    storage : {'mcap', 'sqlite3'}
        Storage plugin.
    overwrite : bool
        Replace an existing bag.

    Returns
    -------
    Path
        The bag directory.

    """
    imu = list(imu_msgs_raw)
    odom = list(odom_msgs_raw)
    if not imu:
        msg = f'no Imu messages to record to {path}'
        raise EmptyBagError(msg)
    with DriveBagWriter(path, storage=storage, overwrite=overwrite) as bag:
        bag.write_raw(imu_topic, IMU_TYPE, [t for t, _ in imu], [d for _, d in imu])
        if odom:
            bag.write_raw(odom_topic, ODOM_TYPE, [t for t, _ in odom], [d for _, d in odom])
        for topic, msgtype, msgs in extra:
            msgs = list(msgs)
            if msgs:
                bag.write_raw(topic, msgtype, [t for t, _ in msgs], [d for _, d in msgs])
        if scenario_yaml is not None:
            bag.write_scenario(scenario_yaml)
    return Path(path)


# --------------------------------------------------------------------------- reader
class _TopicData(NamedTuple):
    """Raw messages of one topic: bag times and either equal-length rows or bytes."""

    log_t_ns: np.ndarray
    rows: object            # ndarray (N, L) uint8, or None
    datas: object           # list of bytes, or None

    def payloads(self):
        """Messages in the form :func:`decode_messages` takes."""
        return self.rows if self.rows is not None else self.datas

    def first(self):
        """First message as bytes (None if there is none)."""
        if self.rows is not None:
            return self.rows[0].tobytes() if len(self.rows) else None
        return bytes(self.datas[0]) if self.datas else None

    def __len__(self):
        return int(self.log_t_ns.size)


def _reason(exc):
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _locate(path):
    """Return the rosbags target (directory or storage file); typed errors if none."""
    if not path.exists():
        msg = f'{path}: no such bag'
        raise BagNotFoundError(msg)
    target = path
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        files = sorted([*path.glob('*.mcap'), *path.glob('*.db3')])
        if len(files) != 1:
            msg = f'{path}: not a rosbag2 bag (no metadata.yaml)'
            raise BagNotFoundError(msg)
        target = files[0]
    elif path.is_file() and path.suffix not in ('.mcap', '.db3'):
        msg = f'{path}: not a rosbag2 bag (expected a directory, .mcap or .db3)'
        raise BagNotFoundError(msg)
    if target.is_file() and target.stat().st_size == 0:
        msg = f'{target}: storage file is empty'
        raise EmptyBagError(msg)
    return target


def _open_reader(path):
    """Open a rosbags Reader on a bag directory or a storage file, with typed errors."""
    from rosbags.rosbag2 import Reader

    path = Path(path)
    target = _locate(path)
    try:
        reader = Reader(target)
        reader.open()
    except Exception as exc:  # rosbags, apsw, zstd, struct, yaml all raise their own
        msg = f'{path}: cannot read bag ({_reason(exc)})'
        raise CorruptBagError(msg) from exc
    return reader


def _storage_of(reader):
    storage = getattr(reader.storage, 'metadata', None)
    name = type(reader.storage).__name__.lower()
    if 'sqlite' in name:
        return 'sqlite3'
    if 'mcap' in name:
        return 'mcap'
    files = getattr(reader.storage, 'storages', [])
    if files:
        return 'sqlite3' if 'sqlite' in type(files[0]).__name__.lower() else 'mcap'
    return str(storage)


def _collect_rosbags(path, choose):
    """Read the topics ``choose(found)`` names with rosbags' Reader (any storage)."""
    reader = _open_reader(path)
    try:
        topics = {}
        for c in reader.connections:
            ty, count = topics.get(c.topic, (c.msgtype, 0))
            topics[c.topic] = (ty, count + c.msgcount)
        found = tuple(BagTopic(t, ty, n) for t, (ty, n) in topics.items())
        wanted = choose(found)
        conns = [c for c in reader.connections if c.topic in wanted]
        stamps = {t: [] for t in wanted}
        datas = {t: [] for t in wanted}
        topic_of = {c.id: c.topic for c in conns}
        if conns:
            for conn, t_ns, data in reader.messages(connections=conns):
                topic = topic_of[conn.id]
                stamps[topic].append(t_ns)
                datas[topic].append(data)
        out = {t: _TopicData(np.asarray(stamps[t], np.int64), None, datas[t]) for t in wanted}
        return _storage_of(reader), found, out
    except DriveBagError:
        raise
    except Exception as exc:  # a damaged chunk surfaces only while iterating
        msg = f'{path}: cannot read bag ({_reason(exc)})'
        raise CorruptBagError(msg) from exc
    finally:
        try:
            reader.close()
        except Exception:  # noqa: B902 - closing a damaged bag must not hide the reason
            pass


class _NoFastPath(Exception):
    """The MCAP fast path does not apply; rosbags' general reader is used instead."""


_MCAP_MAGIC = b'\x89MCAP0\r\n'
#: Larger MCAP files are read by rosbags chunk by chunk instead of at once.
_FAST_PATH_MAX_BYTES = 1 << 30


def _mcap_string(buf, pos):
    n = int.from_bytes(buf[pos:pos + 4], 'little')
    return bytes(buf[pos + 4:pos + 4 + n]).decode('utf-8'), pos + 4 + n


def _gather(arr, starts, width):
    """Bytes ``arr[s:s + width]`` for every start, as an (N, width) uint8 array."""
    if starts.size == 0:
        return np.zeros((0, width), np.uint8)
    windows = np.lib.stride_tricks.sliding_window_view(arr, width)
    return windows[starts]


def _mcap_summary(buf):
    """Parse an indexed MCAP file's summary: (channels, schemas, chunk indexes, counts)."""
    import struct
    size = len(buf)
    if size < 2 * len(_MCAP_MAGIC) + 29 or buf[:8] != _MCAP_MAGIC or buf[-8:] != _MCAP_MAGIC:
        raise _NoFastPath('no MCAP magic at both ends')
    footer = size - 8 - 29
    op, length, summary_start, summary_offset_start = struct.unpack_from('<BQQQ', buf, footer)
    if op != 0x02 or length != 20 or summary_start == 0:
        raise _NoFastPath('no MCAP summary')
    end = summary_offset_start or footer
    channels, schemas, chunks, counts = {}, {}, [], None
    pos = summary_start
    while pos < end:
        op, length = struct.unpack_from('<BQ', buf, pos)
        body = pos + 9
        if op == 0x03:      # schema
            (sid,) = struct.unpack_from('<H', buf, body)
            name, _ = _mcap_string(buf, body + 2)
            schemas[sid] = name
        elif op == 0x04:    # channel
            cid, sid = struct.unpack_from('<HH', buf, body)
            topic, q = _mcap_string(buf, body + 4)
            encoding, _ = _mcap_string(buf, q)
            channels[cid] = (topic, sid, encoding)
        elif op == 0x08:    # chunk index
            start_t, end_t, chunk_start, chunk_len, map_len = struct.unpack_from(
                '<QQQQI', buf, body)
            q = body + 36
            index_offsets = {}
            for k in range(map_len // 10):
                cid, off = struct.unpack_from('<HQ', buf, q + 10 * k)
                index_offsets[cid] = off
            q += map_len + 8
            compression, q = _mcap_string(buf, q)
            chunks.append((start_t, chunk_start, index_offsets, compression))
        elif op == 0x0B:    # statistics
            q = body + 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8
            (map_len,) = struct.unpack_from('<I', buf, q)
            counts = {}
            for k in range(map_len // 10):
                cid, n = struct.unpack_from('<HQ', buf, q + 4 + 10 * k)
                counts[cid] = n
        pos = body + length
    return channels, schemas, sorted(chunks, key=lambda c: c[0]), counts


def _mcap_chunk_messages(buf, chunk, cids):
    """Messages of channels ``cids`` in one chunk: {cid: (log_t_ns, payload starts, ends, buf)}."""
    import struct
    from rosbags.rosbag2.storage_mcap import decompress
    _, chunk_start, index_offsets, _ = chunk
    op, _length = struct.unpack_from('<BQ', buf, chunk_start)
    if op != 0x06:
        raise _NoFastPath('chunk index does not point at a chunk')
    body = chunk_start + 9
    _, _, uncompressed_size, crc = struct.unpack_from('<QQQI', buf, body)
    compression, q = _mcap_string(buf, body + 28)
    (records_len,) = struct.unpack_from('<Q', buf, q)
    records = bytes(buf[q + 8:q + 8 + records_len])
    if compression:
        records = decompress(records, compression, uncompressed_size, crc)
    arr = np.frombuffer(records, np.uint8)
    out = {}
    for cid in cids:
        if cid not in index_offsets:
            continue
        pos = index_offsets[cid]
        op, _length, index_cid, pairs_len = struct.unpack_from('<BQHI', buf, pos)
        if op != 0x07 or index_cid != cid:
            raise _NoFastPath('bad MCAP message index')
        pairs = np.frombuffer(buf, '<u8', count=pairs_len // 8, offset=pos + 15).reshape(-1, 2)
        offsets = pairs[:, 1].astype(np.int64)
        if offsets.size == 0:
            continue
        if offsets.max() + 31 > arr.size:
            raise _NoFastPath('message index points past its chunk')
        head = _gather(arr, offsets, 31)
        if np.any(head[:, 0] != 0x05):
            raise _NoFastPath('message index does not point at messages')
        rec_len = head[:, 1:9].copy().view('<u8').ravel().astype(np.int64)
        channel = head[:, 9:11].copy().view('<u2').ravel()
        log_t = head[:, 15:23].copy().view('<u8').ravel().astype(np.int64)
        if np.any(channel != cid) or np.any(rec_len < 22):
            raise _NoFastPath('message index does not match its messages')
        starts = offsets + 31
        ends = offsets + 9 + rec_len
        if ends.max() > arr.size:
            raise _NoFastPath('message runs past its chunk')
        out[cid] = (log_t, starts, ends, arr)
    return out


def _collect_mcap(path, target, choose):
    """Read the chosen topics straight from an indexed MCAP file (vectorised gathers)."""
    storage_file = target
    meta_topics = None
    if target.is_dir():
        try:
            loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
            meta = yaml.load((target / 'metadata.yaml').read_text(), Loader=loader)
            info = meta['rosbag2_bagfile_information']
            files = info['relative_file_paths']
            if (info.get('storage_identifier') != 'mcap' or len(files) != 1
                    or int(info.get('version', 0)) > 9
                    or (info.get('compression_mode') or '').lower() not in ('', 'none')):
                raise _NoFastPath('not a single uncompressed-container MCAP bag')
            meta_topics = [(t['topic_metadata']['name'], t['topic_metadata']['type'],
                            int(t['message_count'])) for t in info['topics_with_message_count']]
            if any(t['topic_metadata'].get('serialization_format', 'cdr') != 'cdr'
                   for t in info['topics_with_message_count']):
                raise _NoFastPath('non-CDR topics')
        except _NoFastPath:
            raise
        except Exception as exc:  # noqa: B902 - let rosbags report a damaged metadata file
            raise _NoFastPath(f'metadata: {exc}') from None
        storage_file = target / Path(files[0]).name
        if not storage_file.is_file():
            raise _NoFastPath('storage file missing')
    elif target.suffix != '.mcap':
        raise _NoFastPath('not an MCAP file')
    try:
        if storage_file.stat().st_size > _FAST_PATH_MAX_BYTES:
            raise _NoFastPath('large file: read chunk by chunk with rosbags')
        buf = storage_file.read_bytes()
    except OSError as exc:
        raise _NoFastPath(str(exc)) from None
    return _collect_mcap_buffer(buf, meta_topics, choose)


def _collect_mcap_buffer(buf, meta_topics, choose):
    import struct
    try:
        channels, schemas, chunks, counts = _mcap_summary(buf)
    except (struct.error, UnicodeDecodeError, IndexError) as exc:
        raise _NoFastPath(f'summary: {exc}') from None
    if any(enc != 'cdr' for _, _, enc in channels.values()):
        raise _NoFastPath('non-CDR channels')
    if meta_topics is None:
        if counts is None:
            raise _NoFastPath('no statistics')
        merged = {}
        for cid, (topic, sid, _) in channels.items():
            ty, n = merged.get(topic, (schemas.get(sid, ''), 0))
            merged[topic] = (ty, n + counts.get(cid, 0))
        meta_topics = [(t, ty, n) for t, (ty, n) in merged.items()]
    found = tuple(BagTopic(t, ty, n) for t, ty, n in meta_topics)
    wanted = choose(found)
    types = {t.name: t.msgtype for t in found}
    cids = {cid: topic for cid, (topic, sid, _) in channels.items()
            if topic in wanted and schemas.get(sid) == types.get(topic)}
    parts = {t: [] for t in wanted}
    try:
        for chunk in chunks:
            got = _mcap_chunk_messages(buf, chunk, [c for c in cids if c in chunk[2]])
            for cid, part in got.items():
                parts[cids[cid]].append(part)
    except (struct.error, ValueError, IndexError) as exc:
        raise _NoFastPath(f'chunks: {exc}') from None
    out = {}
    for topic in wanted:
        out[topic] = _assemble(parts[topic])
        expected = next((t.message_count for t in found if t.name == topic), None)
        if expected is not None and len(out[topic]) != expected:
            raise _NoFastPath(f'{topic}: {len(out[topic])} indexed messages, '
                              f'metadata says {expected}')
    return 'mcap', found, out


def _assemble(parts):
    """Join per-chunk (log_t, starts, ends, arr) parts into a time-ordered _TopicData."""
    if not parts:
        return _TopicData(np.zeros(0, np.int64), np.zeros((0, 0), np.uint8), None)
    log_t = np.concatenate([p[0] for p in parts])
    lengths = np.concatenate([p[2] - p[1] for p in parts])
    order = np.argsort(log_t, kind='stable')
    sorted_already = bool(np.all(order == np.arange(order.size)))
    if lengths.size and np.all(lengths == lengths[0]):
        width = int(lengths[0])
        rows = np.concatenate([_gather(p[3], p[1], width) for p in parts])
        if not sorted_already:
            rows = rows[order]
        return _TopicData(log_t[order], rows, None)
    datas = [p[3][s:e].tobytes() for p in parts for s, e in zip(p[1].tolist(), p[2].tolist())]
    if not sorted_already:
        datas = [datas[i] for i in order.tolist()]
    return _TopicData(log_t[order], None, datas)


def _collect(path, choose):
    """Topics of the bag and the raw messages of the topics ``choose(found)`` returns."""
    target = _locate(path)
    try:
        return _collect_mcap(path, target, choose)
    except DriveBagError:
        raise
    except Exception:  # noqa: B902 - _NoFastPath or anything odd: rosbags reads it (or says why)
        return _collect_rosbags(path, choose)


def read_drive(path, *, imu_topic=IMU_TOPIC, odom_topic=ODOM_TOPIC, require_odometry=True):
    """
    Read a recorded drive into numpy arrays.

    Indexed MCAP bags (what rosbags and ``ros2 bag record`` write) are read straight from
    their chunks with vectorised gathers; anything else (sqlite3, unindexed or otherwise
    unusual files) goes through rosbags' general reader. Both give the same record.

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag directory (MCAP or sqlite3) or a single ``.mcap`` / ``.db3`` file.
    imu_topic : str
        ``sensor_msgs/msg/Imu`` topic of the accelerometer.
    odom_topic : str
        ``nav_msgs/msg/Odometry`` topic of the position source.
    require_odometry : bool
        Raise :class:`NoOdometryError` when the odometry topic is absent or empty.

    Returns
    -------
    DriveRecord

    Raises
    ------
    BagNotFoundError, EmptyBagError, CorruptBagError, MissingTopicError,
    NoOdometryError, MessageTypeError
        All subclasses of :class:`DriveBagError` (a ``DrivebyError``), each with a
        one-line reason.

    """
    path = Path(path)

    def choose(found):
        return _choose_topics(path, found, imu_topic, odom_topic, require_odometry)

    storage, found, data = _collect(path, choose)
    try:
        return _record(path, storage, found, data, imu_topic, odom_topic)
    except DriveBagError:
        raise
    except Exception as exc:  # noqa: B902 - malformed message contents
        msg = f'{path}: cannot decode messages ({_reason(exc)})'
        raise CorruptBagError(msg) from exc


def _choose_topics(path, found, imu_topic, odom_topic, require_odometry):
    """Check the bag's topics (typed errors) and return the set of topics to read."""
    topics = {t.name: (t.msgtype, t.message_count) for t in found}
    if sum(t.message_count for t in found) == 0:
        msg = f'{path}: bag holds no messages'
        raise EmptyBagError(msg)
    names = ', '.join(sorted(topics)) or 'none'
    if imu_topic not in topics:
        msg = f'{path}: no topic {imu_topic} (topics: {names}); pass --imu-topic'
        raise MissingTopicError(msg)
    if topics[imu_topic][0] != IMU_TYPE:
        msg = f'{path}: {imu_topic} holds {topics[imu_topic][0]}, expected {IMU_TYPE}'
        raise MessageTypeError(msg)
    if topics[imu_topic][1] == 0:
        msg = f'{path}: {imu_topic} holds no messages'
        raise MissingTopicError(msg)
    if odom_topic in topics and topics[odom_topic][0] != ODOM_TYPE:
        msg = f'{path}: {odom_topic} holds {topics[odom_topic][0]}, expected {ODOM_TYPE}'
        raise MessageTypeError(msg)
    has_odom = odom_topic in topics and topics[odom_topic][1] > 0
    if require_odometry and not has_odom:
        msg = (f'{path}: no odometry on {odom_topic} (topics: {names}); chainage is needed '
               'to map samples to the deck')
        raise NoOdometryError(msg)
    wanted = {imu_topic}
    if has_odom:
        wanted.add(odom_topic)
    if topics.get(SCENARIO_TOPIC, ('', 0))[0] == STRING_TYPE:
        wanted.add(SCENARIO_TOPIC)
    return wanted


def _record(path, storage, found, data, imu_topic, odom_topic):
    imu = data[imu_topic]
    empty = _TopicData(np.zeros(0, np.int64), None, [])
    odom = data.get(odom_topic, empty)
    scen = data.get(SCENARIO_TOPIC, empty)
    if len(imu) == 0:
        msg = f'{path}: {imu_topic} holds no messages'
        raise MissingTopicError(msg)
    warnings = []
    imu_stamp, imu_dbl = decode_messages(IMU_TYPE, imu.payloads())
    odom_stamp, odom_dbl = decode_messages(ODOM_TYPE, odom.payloads() if len(odom) else [])
    if imu_stamp.size and not np.any(imu_stamp):
        warnings.append(f'{imu_topic} header stamps are all zero; using bag receive times.')
        imu_stamp = imu.log_t_ns.copy()
    if odom_stamp.size and not np.any(odom_stamp):
        warnings.append(f'{odom_topic} header stamps are all zero; using bag receive times.')
        odom_stamp = odom.log_t_ns.copy()
    scenario_yaml = None
    if len(scen):
        last = scen.rows[-1].tobytes() if scen.rows is not None else scen.datas[-1]
        scenario_yaml = decode_string(last)
    imu_first, odom_first = imu.first(), odom.first() if len(odom) else None
    return DriveRecord(
        path=path,
        storage=storage,
        imu_topic=imu_topic,
        odom_topic=odom_topic,
        imu_t_ns=_frozen(imu_stamp),
        imu_f=_frozen(imu_dbl[:, _IMU_ACC:_IMU_ACC + 3]),
        odom_t_ns=_frozen(odom_stamp),
        odom_x_m=_frozen(odom_dbl[:, _ODOM_POS]),
        odom_v_m_s=_frozen(odom_dbl[:, _ODOM_VEL]),
        scenario_yaml=scenario_yaml,
        topics=found,
        imu_log_t_ns=_frozen(imu.log_t_ns),
        odom_log_t_ns=_frozen(odom.log_t_ns),
        imu_frame_id=_frame_id(imu_first) if imu_first[:2] == _CDR_LE else '',
        odom_frame_id=(_frame_id(odom_first) if odom_first and odom_first[:2] == _CDR_LE
                       else ''),
        warnings=tuple(warnings),
    )


def iter_messages(path, *, topics=None):
    """
    Yield ``(topic, msgtype, log_t_ns, raw CDR bytes)`` of a bag in time order.

    Used by ``play``; ``topics`` restricts to a set of names.
    """
    path = Path(path)
    reader = _open_reader(path)
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        if not conns:
            return
        for conn, t_ns, data in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, t_ns, data
    finally:
        try:
            reader.close()
        except Exception:  # noqa: B902
            pass


class BagInfo(NamedTuple):
    """Summary of a bag: topics, time span (bag time, ns) and storage."""

    topics: tuple
    start_ns: int
    end_ns: int
    message_count: int
    storage: str

    @property
    def duration_ns(self):
        """Span between the first and the last message, ns."""
        return max(0, self.end_ns - self.start_ns)


def bag_info(path):
    """Return the :class:`BagInfo` of a bag (typed errors as :func:`read_drive`)."""
    path = Path(path)
    reader = _open_reader(path)
    try:
        out = {}
        for c in reader.connections:
            ty, n = out.get(c.topic, (c.msgtype, 0))
            out[c.topic] = (ty, n + c.msgcount)
        topics = tuple(BagTopic(t, ty, n) for t, (ty, n) in out.items())
        count = reader.message_count
        start = reader.start_time if count else 0
        end = reader.end_time - 1 if count else 0
        return BagInfo(topics, int(start), int(end), int(count), _storage_of(reader))
    finally:
        try:
            reader.close()
        except Exception:  # noqa: B902
            pass


def bag_topics(path):
    """Return the topics of a bag as a tuple of :class:`BagTopic`."""
    return bag_info(path).topics


__all__ = [
    'BagInfo', 'BagNotFoundError', 'BagTopic', 'CorruptBagError', 'DriveBagError',
    'DriveBagWriter', 'DriveRecord', 'EmptyBagError', 'IMU_ACCEL_COLUMNS', 'MessageTypeError',
    'MissingTopicError', 'ODOM_CHAINAGE_COLUMN', 'ODOM_SPEED_COLUMN',
    'NoOdometryError', 'bag_info', 'bag_topics', 'decode_messages', 'decode_string',
    'encode_clock', 'encode_imu', 'encode_odometry', 'encode_string', 'imu_template',
    'iter_messages', 'odometry_template', 'read_drive', 'record_passage',
]
