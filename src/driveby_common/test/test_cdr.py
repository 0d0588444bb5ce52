"""
The one CDR codec against the generic ones: rosbags' serialiser and rclpy's.

The vectorised encoders fill a template; the vectorised decoder reads one structured view.
Both must give exactly what rosbags gives (byte for byte) and what rclpy's
``serialize_message`` gives (byte for byte outside the alignment padding, whose content CDR
leaves unspecified and Fast CDR does not clear), for Imu, Odometry, String and Clock.
"""
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from driveby_common import bag

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
STAMPS = st.integers(-(2**31) * 10**9, 2**31 * 10**9 - 1)
FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
FRAMES = st.text(alphabet='abcdefghijklmnopqrstuvwxyz_/', max_size=20)
PROFILE = settings(max_examples=30, deadline=None, derandomize=True,
                   suppress_health_check=[HealthCheck.function_scoped_fixture])


def _time(t_ns):
    return T['builtin_interfaces/msg/Time'](sec=int(t_ns) // 10**9, nanosec=int(t_ns) % 10**9)


def _imu(t_ns, acc, frame_id, noise_var):
    cov = np.zeros(9)
    cov[8] = noise_var
    return T[bag.IMU_TYPE](
        header=T['std_msgs/msg/Header'](stamp=_time(t_ns), frame_id=frame_id),
        orientation=T['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0),
        orientation_covariance=np.r_[-1.0, np.zeros(8)],
        angular_velocity=T['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0),
        angular_velocity_covariance=np.r_[-1.0, np.zeros(8)],
        linear_acceleration=T['geometry_msgs/msg/Vector3'](*map(float, acc)),
        linear_acceleration_covariance=cov)


def _odom(t_ns, x, v, frame_id, child):
    vec = T['geometry_msgs/msg/Vector3']
    return T[bag.ODOM_TYPE](
        header=T['std_msgs/msg/Header'](stamp=_time(t_ns), frame_id=frame_id),
        child_frame_id=child,
        pose=T['geometry_msgs/msg/PoseWithCovariance'](
            pose=T['geometry_msgs/msg/Pose'](
                position=T['geometry_msgs/msg/Point'](float(x), 0.0, 0.0),
                orientation=T['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0)),
            covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T['geometry_msgs/msg/Twist'](linear=vec(float(v), 0.0, 0.0),
                                               angular=vec(0.0, 0.0, 0.0)),
            covariance=np.zeros(36)))


def _rosbags(msg, msgtype):
    return bytes(TS.serialize_cdr(msg, msgtype, little_endian=True))


@PROFILE
@given(rows=st.lists(st.tuples(STAMPS, FINITE, FINITE, FINITE), min_size=1, max_size=30),
       frame_id=FRAMES, noise_var=st.floats(0.0, 1.0))
def test_imu_encode_and_decode_equal_rosbags(rows, frame_id, noise_var):
    t_ns = np.array([r[0] for r in rows], np.int64)
    acc = np.array([r[1:] for r in rows])
    ours = bag.encode_imu(t_ns, acc, template=bag.imu_template(frame_id=frame_id,
                                                               noise_var=noise_var))
    assert ours == [_rosbags(_imu(t, a, frame_id, noise_var), bag.IMU_TYPE)
                    for t, a in zip(t_ns, acc)]
    got_t, doubles = bag.decode_messages(bag.IMU_TYPE, ours)
    np.testing.assert_array_equal(got_t, t_ns)
    np.testing.assert_array_equal(doubles[:, bag.IMU_ACCEL_COLUMNS], acc)
    assert bag.frame_id_of(ours[0]) == frame_id
    for raw, t, a in zip(ours, t_ns, acc):
        msg = TS.deserialize_cdr(raw, bag.IMU_TYPE)
        assert (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) == t
        assert (msg.linear_acceleration.x, msg.linear_acceleration.y,
                msg.linear_acceleration.z) == tuple(a)


@PROFILE
@given(rows=st.lists(st.tuples(STAMPS, FINITE, FINITE), min_size=1, max_size=30),
       frame_id=FRAMES, child=FRAMES)
def test_odometry_encode_and_decode_equal_rosbags(rows, frame_id, child):
    t_ns = np.array([r[0] for r in rows], np.int64)
    x = np.array([r[1] for r in rows])
    v = np.array([r[2] for r in rows])
    ours = bag.encode_odometry(t_ns, x, v, template=bag.odometry_template(
        frame_id=frame_id, child_frame_id=child))
    assert ours == [_rosbags(_odom(*r, frame_id, child), bag.ODOM_TYPE) for r in rows]
    got_t, doubles = bag.decode_messages(bag.ODOM_TYPE, np.array(
        [np.frombuffer(m, np.uint8) for m in ours]))
    np.testing.assert_array_equal(got_t, t_ns)
    np.testing.assert_array_equal(doubles[:, bag.ODOM_CHAINAGE_COLUMN], x)
    np.testing.assert_array_equal(doubles[:, bag.ODOM_SPEED_COLUMN], v)


@PROFILE
@given(text=st.text(max_size=200), t_ns=st.lists(STAMPS, min_size=1, max_size=30))
def test_string_and_clock_equal_rosbags(text, t_ns):
    raw = bag.encode_string(text)
    assert raw == _rosbags(T[bag.STRING_TYPE](data=text), bag.STRING_TYPE)
    assert bag.decode_string(raw) == text
    assert bag.decode_string(bytes(TS.serialize_cdr(T[bag.STRING_TYPE](data=text),
                                                    bag.STRING_TYPE, little_endian=False))) == text
    assert bag.encode_clock(t_ns) == [
        _rosbags(T['rosgraph_msgs/msg/Clock'](clock=_time(t)), bag.CLOCK_TYPE) for t in t_ns]


def test_irregular_messages_decode_per_message_as_rosbags_does():
    """Varying frame ids and big-endian CDR take the per-message path, same values."""
    rng = np.random.default_rng(3)
    n = 60
    stamps = 10**9 + np.arange(n, dtype=np.int64) * 10**6
    acc = rng.normal(size=(n, 3))
    raw = [bytes(TS.serialize_cdr(_imu(stamps[i], acc[i], 'f' * (i % 11), 0.0), bag.IMU_TYPE,
                                  little_endian=bool(i % 3))) for i in range(n)]
    assert len({len(r) for r in raw}) > 1 and any(r[1] == 0 for r in raw)
    t_ns, doubles = bag.decode_messages(bag.IMU_TYPE, raw)
    np.testing.assert_array_equal(t_ns, stamps)
    np.testing.assert_array_equal(doubles[:, bag.IMU_ACCEL_COLUMNS], acc)


def _padding_mask(raw, msgtype):
    """Mark the CDR alignment padding bytes after the strings (content unspecified)."""
    def u32(off):
        return int.from_bytes(raw[off:off + 4], 'little')

    def align(rel, k):
        return -(-rel // k) * k

    mask = np.zeros(len(raw), bool)
    end = 12 + u32(12)                    # end of header.frame_id, relative to byte 4
    if msgtype == bag.ODOM_TYPE:
        child = align(end, 4)
        mask[4 + end:4 + child] = True
        end = child + 4 + u32(4 + child)
    mask[4 + end:4 + align(end, 8)] = True
    return mask


def _assert_same_bytes(ours, theirs, msgtype):
    assert len(ours) == len(theirs)
    a = np.frombuffer(ours, np.uint8)
    b = np.frombuffer(theirs, np.uint8)
    keep = ~_padding_mask(ours, msgtype)
    np.testing.assert_array_equal(a[keep], b[keep])
    assert not np.any(a[~keep]), 'our padding is zero'


def test_codec_equals_rclpy_serialize_message_of_ros_convert():
    """Same bytes as the nodes publish (rclpy of ``driveby_ros.convert``), and read back."""
    serialization = pytest.importorskip('rclpy.serialization')
    from driveby_ros import convert as ros_convert
    from std_msgs.msg import String
    rng = np.random.default_rng(11)
    n = 50
    t_ns = np.sort(rng.integers(-10**12, 10**18, n))
    f_z = 9.81 + rng.normal(0, 0.5, n)
    x = rng.uniform(-10, 40, n)
    v = rng.uniform(0.5, 30, n)
    ours = bag.encode_imu(t_ns, f_z, template=bag.imu_template(noise_var=2.5e-7))
    theirs = [serialization.serialize_message(m)
              for m in ros_convert.imu_msgs(t_ns, f_z, noise_var=2.5e-7)]
    for a, b in zip(ours, theirs):
        _assert_same_bytes(a, b, bag.IMU_TYPE)
    got_t, doubles = bag.decode_messages(bag.IMU_TYPE, theirs)
    np.testing.assert_array_equal(got_t, t_ns)
    np.testing.assert_array_equal(doubles[:, bag.IMU_ACCEL_Z_COLUMN], f_z)
    ours = bag.encode_odometry(t_ns, x, v, template=bag.odometry_template(
        position_var=1e-4, speed_var=4e-4))
    theirs = [serialization.serialize_message(m) for m in ros_convert.odom_msgs(
        t_ns, x, v, position_var=1e-4, speed_var=4e-4)]
    for a, b in zip(ours, theirs):
        _assert_same_bytes(a, b, bag.ODOM_TYPE)
    got_t, doubles = bag.decode_messages(bag.ODOM_TYPE, theirs)
    np.testing.assert_array_equal(got_t, t_ns)
    np.testing.assert_array_equal(doubles[:, bag.ODOM_CHAINAGE_COLUMN], x)
    np.testing.assert_array_equal(doubles[:, bag.ODOM_SPEED_COLUMN], v)
    clock = bag.encode_clock(t_ns)
    assert clock == [serialization.serialize_message(ros_convert.clock_msg(int(t)))
                     for t in t_ns]
    for text in ('', 'a', 'scenario: paper_2ms\n', 'h\u00e9 \u2713'):
        assert bag.encode_string(text) == serialization.serialize_message(String(data=text))
        assert bag.decode_string(serialization.serialize_message(String(data=text))) == text
