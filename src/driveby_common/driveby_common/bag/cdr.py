"""
CDR encoding and decoding of the drive's messages (Imu, Odometry, String, Clock).

One codec for every package: the sensor node, the simulator's bag writer and the bag
reader all fill and read messages here. Imu and Odometry messages with a constant
``frame_id`` have a constant CDR length, so a whole topic is decoded at once through one
structured numpy view over the concatenated payloads, and encoded by filling a serialised
template (built by rosbags) with every sample's stamp and values. Irregular messages
(varying frame ids, big-endian CDR) fall back to a per-message rosbags deserialisation.
``test_cdr.py`` holds the fast path byte for byte equal to rosbags (and to rclpy's
``serialize_message`` where rclpy imports).

Time stamps are integer nanoseconds (``t_ns``, int64).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from driveby_common.bag.topics import (IMU_FRAME_ID, IMU_TYPE, ODOM_CHILD_FRAME_ID, ODOM_FRAME_ID,
                                       ODOM_TYPE, STRING_TYPE)
from driveby_common.errors import DriveBagError, MessageTypeError

_NS_PER_S = 1_000_000_000
_CDR_LE = b'\x00\x01'
_CDR_BE = b'\x00\x00'
# Number of float64 values after the strings, and offsets (in doubles) of the fields used.
_IMU_DOUBLES = 37           # orientation 4, cov 9, angular velocity 3, cov 9, lin acc 3, cov 9
_IMU_ACC = 25               # linear_acceleration.x
_ODOM_DOUBLES = 85          # pose 3+4, cov 36, twist 3+3, cov 36
_ODOM_POS = 0               # pose.pose.position.x
_ODOM_VEL = 43              # twist.twist.linear.x
#: Columns of the float64 block returned by :func:`decode_messages`.
IMU_ACCEL_X_COLUMN = _IMU_ACC                        # linear_acceleration.x
IMU_ACCEL_Z_COLUMN = _IMU_ACC + 2                    # linear_acceleration.z
IMU_ACCEL_COLUMNS = slice(_IMU_ACC, _IMU_ACC + 3)     # linear_acceleration x, y, z
ODOM_CHAINAGE_COLUMN = _ODOM_POS                     # pose.pose.position.x
ODOM_SPEED_COLUMN = _ODOM_VEL                        # twist.twist.linear.x
#: Number of float64 values of each decodable message type (the width of its block).
DOUBLES_PER_MESSAGE = {IMU_TYPE: _IMU_DOUBLES, ODOM_TYPE: _ODOM_DOUBLES}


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


def frame_id_of(first: bytes) -> str:
    """
    Return the ``header.frame_id`` of a little-endian CDR message with a std_msgs Header.

    Parameters
    ----------
    first : bytes
        One serialised message (with its 4-byte encapsulation header).

    Returns
    -------
    str
        The frame id; ``''`` for a big-endian or too short message.

    """
    if len(first) < 16 or first[:2] != _CDR_LE:
        return ''
    n = _u32(first, 12)
    return bytes(first[16:16 + max(n - 1, 0)]).decode('utf-8', 'replace')


def _row_dtype(length, doubles_offset, n_doubles):
    """Structured dtype of one message row: stamp and the float64 block."""
    return np.dtype({
        'names': ['sec', 'nanosec', 'doubles'],
        'formats': ['<i4', '<u4', ('<f8', (n_doubles,))],
        'offsets': [4, 8, doubles_offset],
        'itemsize': length,
    })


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
    view = rows.reshape(-1).view(_row_dtype(length, doubles_offset, n_doubles))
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


def typestore():
    """Return rosbags' ROS 2 Jazzy store of message types (built once, on first use)."""
    from rosbags.typesys import get_typestore, Stores
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_TYPESTORE = None


def _decode_per_message(msgtype, datas):
    """Decode messages one by one with rosbags (any layout, either endianness)."""
    store = typestore()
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


def decode_messages(msgtype: str, datas) -> tuple[np.ndarray, np.ndarray]:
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

    Raises
    ------
    MessageTypeError
        When ``msgtype`` is neither Imu nor Odometry.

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


def split_stamps(t_ns) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check integer ns stamps; return (t_ns int64, sec, nanosec), typed errors."""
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


def _diagonal_variance(size, index, variance):
    """Row-major covariance of ``size`` elements, zero but ``variance`` at ``index``."""
    out = np.zeros(size)
    out[index] = float(variance)
    return out


def imu_template(*, frame_id: str = IMU_FRAME_ID, noise_var: float = 0.0,
                 orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
                 orientation_covariance: Sequence[float] = (-1.0,) + (0.0,) * 8,
                 angular_velocity: Sequence[float] = (0.0, 0.0, 0.0),
                 angular_velocity_covariance: Sequence[float] = (-1.0,) + (0.0,) * 8,
                 linear_acceleration_covariance: Sequence[float] | None = None) -> bytes:
    """
    Serialise one Imu message whose stamp and linear acceleration get filled per sample.

    The defaults follow ``driveby_ros.convert.imu_msg`` (REP 145): identity
    quaternion with ``orientation_covariance[0] = -1`` and
    ``angular_velocity_covariance[0] = -1`` (not provided), the z variance ``noise_var``
    ((m/s^2)^2, 0 = unknown) at index 8 of ``linear_acceleration_covariance`` unless that
    is given in full.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id``.
    noise_var : float
        Variance of the z specific force, (m/s^2)^2.
    orientation : sequence of 4 float
        Quaternion x, y, z, w.
    orientation_covariance, angular_velocity_covariance : sequence of 9 float
        Row-major 3x3 covariances (``[0] = -1``: not provided).
    angular_velocity : sequence of 3 float
        rad/s.
    linear_acceleration_covariance : sequence of 9 float, optional
        Replaces the covariance built from ``noise_var``, (m/s^2)^2.

    Returns
    -------
    bytes
        Little-endian CDR message with zero stamp and zero linear acceleration.

    """
    store = typestore()
    types = store.types
    if linear_acceleration_covariance is None:
        linear_acceleration_covariance = _diagonal_variance(9, 8, noise_var)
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


def odometry_template(*, frame_id: str = ODOM_FRAME_ID,
                      child_frame_id: str = ODOM_CHILD_FRAME_ID, position_var: float = 0.0,
                      speed_var: float = 0.0, pose_covariance: Sequence[float] | None = None,
                      twist_covariance: Sequence[float] | None = None) -> bytes:
    """
    Serialise one Odometry message whose stamp, position x and speed get filled per sample.

    The defaults follow ``driveby_ros.convert.odom_msg``: identity orientation,
    ``position_var`` (m^2) in ``pose.covariance[0]`` and ``speed_var`` ((m/s)^2) in
    ``twist.covariance[0]`` unless the 36-element covariances are given.

    Parameters
    ----------
    frame_id, child_frame_id : str
        ``header.frame_id`` and ``child_frame_id``.
    position_var : float
        Variance of the chainage, m^2.
    speed_var : float
        Variance of the speed, (m/s)^2.
    pose_covariance, twist_covariance : sequence of 36 float, optional
        Row-major 6x6 covariances replacing the ones built from the variances.

    Returns
    -------
    bytes
        Little-endian CDR message with zero stamp, position and speed.

    """
    store = typestore()
    t = store.types
    vec = t['geometry_msgs/msg/Vector3']
    if pose_covariance is None:
        pose_covariance = _diagonal_variance(36, 0, position_var)
    if twist_covariance is None:
        twist_covariance = _diagonal_variance(36, 0, speed_var)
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


def _fill(template: bytes, msgtype: str, t_ns, columns: Mapping[int, np.ndarray]):
    """Copy ``template`` with stamps and float64 fields set; returns (bytes, length)."""
    _, sec, nanosec = split_stamps(t_ns)
    layout_of, n_doubles = _LAYOUTS[msgtype]
    _, doubles_offset, length = layout_of(template)
    if length != len(template):
        msg = f'template of {msgtype} has length {len(template)}, layout says {length}'
        raise DriveBagError(msg)
    n = sec.size
    buf = bytearray(template * n)
    view = np.frombuffer(buf, dtype=_row_dtype(length, doubles_offset, n_doubles), count=n)
    view['sec'] = sec
    view['nanosec'] = nanosec
    for index, values in columns.items():
        view['doubles'][:, index] = values
    return bytes(buf), length


def encode_imu(t_ns, specific_force_m_s2, *, template: bytes | None = None) -> list[bytes]:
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

    Raises
    ------
    DriveBagError
        When the shapes differ, the stamps are not integers in the int32-seconds range or
        the template is not a fixed-layout little-endian Imu.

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


def encode_odometry(t_ns, chainage_m, speed_m_s, *,
                    template: bytes | None = None) -> list[bytes]:
    """
    Serialise Odometry messages for samples at once (vectorised).

    Parameters
    ----------
    t_ns : array_like of int, shape (N,)
        Header stamps, ns.
    chainage_m : array_like, shape (N,)
        ``pose.pose.position.x``: chainage from the entry support, m.
    speed_m_s : array_like, shape (N,)
        ``twist.twist.linear.x``, m/s.
    template : bytes, optional
        A serialised Odometry (see :func:`odometry_template`) giving every other field.

    Returns
    -------
    list of bytes
        The N messages, little-endian CDR.

    Raises
    ------
    DriveBagError
        As :func:`encode_imu`.

    """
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


def encode_string(text: str) -> bytes:
    """Serialise a ``std_msgs/msg/String`` (little-endian CDR bytes)."""
    store = typestore()
    msg = store.types[STRING_TYPE](data=str(text))
    return bytes(store.serialize_cdr(msg, STRING_TYPE, little_endian=True))


def decode_string(data: bytes) -> str:
    """Deserialise a ``std_msgs/msg/String`` (CDR bytes, either endianness) to its text."""
    return typestore().deserialize_cdr(data, STRING_TYPE).data


def encode_clock(t_ns) -> list[bytes]:
    """
    Serialise ``rosgraph_msgs/msg/Clock`` messages for stamps ``t_ns`` at once.

    Parameters
    ----------
    t_ns : array_like of int, shape (N,)
        Clock values, ns.

    Returns
    -------
    list of bytes
        One 12-byte little-endian CDR message per stamp.

    Raises
    ------
    DriveBagError
        When the stamps are not integers in the int32-seconds range.

    """
    _, sec, nanosec = split_stamps(t_ns)
    n = sec.size
    rows = np.zeros((n, 12), np.uint8)
    rows[:, 1] = 1
    rows[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(n, 4)
    rows[:, 8:12] = nanosec.astype('<u4').view(np.uint8).reshape(n, 4)
    data = rows.tobytes()
    return [data[i:i + 12] for i in range(0, len(data), 12)]


def is_cdr(data: bytes) -> bool:
    """Return whether ``data`` starts with a plain CDR encapsulation header (either endianness)."""
    return len(data) >= 4 and bytes(data[:2]) in (_CDR_LE, _CDR_BE)
