"""Message conversions: field conventions and round trips msg -> arrays -> msg."""
from builtin_interfaces.msg import Time
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from driveby_common.errors import StreamError
from driveby_ros.convert import (clock_msg, imu_arrays, imu_msg, imu_msgs, imu_sample,
                                 ns_to_stamp, odom_arrays, odom_msg, odom_msgs, odom_sample,
                                 stamp_to_ns)

T_MIN = -2 ** 31 * 10**9
T_MAX = (2 ** 31) * 10**9 - 1


@settings(max_examples=300, derandomize=True, deadline=None)
@given(st.integers(min_value=T_MIN, max_value=T_MAX))
def test_stamp_round_trip(t_ns):
    stamp = ns_to_stamp(t_ns)
    assert 0 <= stamp.nanosec < 10**9
    assert stamp_to_ns(stamp) == t_ns


def test_stamp_values_and_limits():
    assert ns_to_stamp(1_500_000_001) == Time(sec=1, nanosec=500_000_001)
    assert ns_to_stamp(-1) == Time(sec=-1, nanosec=999_999_999)
    assert ns_to_stamp(np.int64(7)) == Time(sec=0, nanosec=7)
    with pytest.raises(StreamError, match='int32'):
        ns_to_stamp(T_MAX + 1)


def test_imu_message_conventions():
    msg = imu_msg(2_000_000_123, 9.81, noise_var=4e-6)
    assert msg.header.frame_id == 'vehicle_imu'
    assert stamp_to_ns(msg.header.stamp) == 2_000_000_123
    acc = msg.linear_acceleration
    assert (acc.x, acc.y, acc.z) == (0.0, 0.0, 9.81)
    assert msg.orientation_covariance[0] == -1.0
    assert msg.angular_velocity_covariance[0] == -1.0
    cov = np.asarray(msg.linear_acceleration_covariance).reshape(3, 3)
    assert cov[2, 2] == 4e-6 and np.count_nonzero(cov) == 1
    assert (msg.orientation.x, msg.orientation.y, msg.orientation.z,
            msg.orientation.w) == (0.0, 0.0, 0.0, 1.0)


def test_odom_message_conventions():
    msg = odom_msg(10, 12.5, 2.0, position_var=1e-4, speed_var=4e-4)
    assert (msg.header.frame_id, msg.child_frame_id) == ('bridge', 'vehicle')
    assert msg.pose.pose.position.x == 12.5 and msg.twist.twist.linear.x == 2.0
    assert msg.pose.pose.orientation.w == 1.0
    assert msg.pose.covariance[0] == 1e-4 and msg.twist.covariance[0] == 4e-4
    assert odom_sample(msg) == (10, 12.5, 2.0)


def test_clock_message():
    assert stamp_to_ns(clock_msg(3_000_000_007).clock) == 3_000_000_007


def test_imu_round_trip_msgs_arrays_msgs():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.integers(1, 10**7, 200)).astype(np.int64)
    f = 9.81 + rng.standard_normal(200)
    msgs = imu_msgs(t, f, frame_id='imu', noise_var=1e-6)
    t2, f2 = imu_arrays(msgs)
    assert t2.dtype == np.int64 and np.array_equal(t2, t) and np.array_equal(f2, f)
    assert imu_msgs(t2, f2, frame_id='imu', noise_var=1e-6) == msgs
    assert imu_sample(msgs[3]) == (int(t[3]), float(f[3]))


def test_odom_round_trip_msgs_arrays_msgs():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.integers(1, 10**8, 50)).astype(np.int64)
    x = np.cumsum(rng.uniform(0, 0.1, 50))
    v = rng.uniform(1, 3, 50)
    msgs = odom_msgs(t, x, v, position_var=1e-4)
    t2, x2, v2 = odom_arrays(msgs)
    assert np.array_equal(t2, t) and np.array_equal(x2, x) and np.array_equal(v2, v)
    assert odom_msgs(t2, x2, v2, position_var=1e-4) == msgs
    with pytest.raises(StreamError, match='shapes'):
        odom_msgs(t, x, v[:-1])
