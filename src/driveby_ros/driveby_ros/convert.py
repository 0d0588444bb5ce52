"""
Conversions between numpy samples and the standard messages of the drive topics.

Conventions (shared/DESIGN.md): SI units; stamps are integer nanoseconds at interfaces.

``sensor_msgs/Imu``
    ``linear_acceleration`` is the specific force in the sensor frame (z up, +9.81 m/s^2 at
    rest); the sensor is single-axis, so x = y = 0. The model gives no orientation and no
    angular velocity: ``orientation_covariance[0] = -1`` and
    ``angular_velocity_covariance[0] = -1`` (REP 145: "not provided"; the orientation field
    holds the identity quaternion). ``linear_acceleration_covariance`` has the z variance at
    index 8 (row-major 3x3) and zeros elsewhere (x, y not measured: unknown).
``nav_msgs/Odometry``
    In frame ``bridge``: ``pose.pose.position.x`` is the chainage along the deck from the
    entry support (m), ``twist.twist.linear.x`` the speed (m/s), identity orientation;
    ``pose.covariance[0]`` / ``twist.covariance[0]`` hold the chainage / speed variances
    when given (0 = unknown).
"""
from typing import Iterable, List, Sequence, Tuple

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from driveby_common.errors import StreamError

_NS = 1_000_000_000
_INT32_MIN = -2 ** 31
_INT32_MAX = 2 ** 31 - 1


def ns_to_stamp(t_ns: int) -> Time:
    """Return a ``builtin_interfaces/Time`` for integer nanoseconds (negative allowed)."""
    t_ns = int(t_ns)
    sec, nanosec = divmod(t_ns, _NS)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        msg = f't_ns={t_ns} does not fit a builtin_interfaces/Time (int32 seconds)'
        raise StreamError(msg)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: Time) -> int:
    """Return integer nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def imu_msg(t_ns: int, f_z_m_s2: float, frame_id: str = 'vehicle_imu',
            noise_var: float = 0.0) -> Imu:
    """
    Build a ``sensor_msgs/Imu`` holding one vertical specific-force sample.

    Parameters
    ----------
    t_ns
        Sample instant, integer ns.
    f_z_m_s2
        Specific force along z, m/s^2 (+9.81 at rest).
    frame_id
        Sensor frame.
    noise_var
        Variance of the z measurement, (m/s^2)^2, e.g.
        ``AccelerometerConfig.measurement_variance_m2_s4``; 0 = unknown.

    """
    msg = Imu()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.orientation.w = 1.0
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity_covariance[0] = -1.0
    msg.linear_acceleration.z = float(f_z_m_s2)
    msg.linear_acceleration_covariance[8] = float(noise_var)
    return msg


def odom_msg(t_ns: int, chainage_m: float, speed_m_s: float, frame_id: str = 'bridge',
             child_frame_id: str = 'vehicle', position_var: float = 0.0,
             speed_var: float = 0.0) -> Odometry:
    """
    Build a ``nav_msgs/Odometry`` holding one chainage / speed sample.

    ``position_var`` (m^2) and ``speed_var`` ((m/s)^2) go to ``pose.covariance[0]`` and
    ``twist.covariance[0]``; 0 = unknown.
    """
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(chainage_m)
    msg.pose.pose.orientation.w = 1.0
    msg.pose.covariance[0] = float(position_var)
    msg.twist.twist.linear.x = float(speed_m_s)
    msg.twist.covariance[0] = float(speed_var)
    return msg


def clock_msg(t_ns: int) -> Clock:
    """Build a ``rosgraph_msgs/Clock`` for the sim-time instant ``t_ns``."""
    return Clock(clock=ns_to_stamp(t_ns))


def imu_sample(msg: Imu) -> Tuple[int, float]:
    """Return ``(t_ns, f_z_m_s2)`` of one Imu message."""
    return stamp_to_ns(msg.header.stamp), float(msg.linear_acceleration.z)


def odom_sample(msg: Odometry) -> Tuple[int, float, float]:
    """Return ``(t_ns, chainage_m, speed_m_s)`` of one Odometry message."""
    return (stamp_to_ns(msg.header.stamp), float(msg.pose.pose.position.x),
            float(msg.twist.twist.linear.x))


def imu_arrays(msgs: Iterable[Imu]) -> Tuple[np.ndarray, np.ndarray]:
    """Return ``(t_ns int64, f_z_m_s2 float64)`` arrays of a sequence of Imu messages."""
    samples = [imu_sample(m) for m in msgs]
    t = np.array([s[0] for s in samples], dtype=np.int64)
    f = np.array([s[1] for s in samples], dtype=np.float64)
    return t, f


def odom_arrays(msgs: Iterable[Odometry]) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(t_ns, chainage_m, speed_m_s)`` arrays of a sequence of Odometry messages."""
    samples = [odom_sample(m) for m in msgs]
    t = np.array([s[0] for s in samples], dtype=np.int64)
    x = np.array([s[1] for s in samples], dtype=np.float64)
    v = np.array([s[2] for s in samples], dtype=np.float64)
    return t, x, v


def imu_msgs(t_ns: Sequence[int], f_z_m_s2: Sequence[float], frame_id: str = 'vehicle_imu',
             noise_var: float = 0.0) -> List[Imu]:
    """Build one Imu message per sample of two equal-length arrays."""
    t = np.asarray(t_ns)
    f = np.asarray(f_z_m_s2, dtype=np.float64)
    if t.shape != f.shape or t.ndim != 1:
        msg = f'imu_msgs: t_ns shape {t.shape} and f_z_m_s2 shape {f.shape} must be equal, 1-D'
        raise StreamError(msg)
    return [imu_msg(int(ti), float(fi), frame_id, noise_var) for ti, fi in zip(t, f)]


def odom_msgs(t_ns: Sequence[int], chainage_m: Sequence[float], speed_m_s: Sequence[float],
              frame_id: str = 'bridge', child_frame_id: str = 'vehicle',
              position_var: float = 0.0, speed_var: float = 0.0) -> List[Odometry]:
    """Build one Odometry message per sample of three equal-length arrays."""
    t = np.asarray(t_ns)
    x = np.asarray(chainage_m, dtype=np.float64)
    v = np.asarray(speed_m_s, dtype=np.float64)
    if not (t.shape == x.shape == v.shape) or t.ndim != 1:
        msg = (f'odom_msgs: shapes {t.shape}, {x.shape}, {v.shape} of t_ns, chainage_m, '
               'speed_m_s must be equal, 1-D')
        raise StreamError(msg)
    return [odom_msg(int(ti), float(xi), float(vi), frame_id, child_frame_id, position_var,
                     speed_var) for ti, xi, vi in zip(t, x, v)]
