"""A drive with several accelerometers: every Imu stream is written and read back exactly."""
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from driveby_common import bag
from driveby_common.errors import DriveBagError

TS = get_typestore(Stores.ROS2_JAZZY)


def _streams(rng):
    """Four streams with their own rates, lengths, frames and values."""
    out = {}
    specs = [(bag.IMU_TOPIC, None, 1000, 3000),
             (bag.imu_stream_topic('front'), 'front', 500, 1500),
             (bag.imu_stream_topic('rear'), 'rear', 250, 700),
             (bag.imu_stream_topic('front', truth=True), 'front', 1000, 2900)]
    for topic, frame, rate_hz, n in specs:
        t = 10**9 + np.arange(n, dtype=np.int64) * (10**9 // rate_hz) + int(rng.integers(0, 999))
        out[topic] = (frame, t, rng.normal(0.0, 1.0, (n, 3)) + [0.0, 0.0, 9.81])
    return out


@pytest.mark.parametrize('storage', bag.STORAGES)
def test_four_imu_streams_round_trip(tmp_path, storage):
    streams = _streams(np.random.default_rng(7))
    path = tmp_path / 'four'
    ot = 10**9 + np.arange(300, dtype=np.int64) * 10**7
    with bag.DriveBagWriter(path, storage=storage) as w:
        for topic, (frame, t, f) in streams.items():
            w.write_imu(t, f, topic=topic, frame_id=frame)
        w.write_odometry(ot, np.linspace(-2.0, 40.0, ot.size), np.full(ot.size, 14.0))
        w.write_imu(ot, np.zeros(ot.size), topic=bag.TRUTH_IMU_TOPIC)   # not one of several
    rec = bag.read_drive(path)
    assert set(rec.imu_streams) == set(streams)
    with pytest.raises(TypeError):
        rec.imu_streams['/vehicle/x/imu'] = rec.imu_streams[bag.IMU_TOPIC]
    truth = bag.read_drive(path, imu_topic=bag.TRUTH_IMU_TOPIC)
    assert set(truth.imu_streams) == set(streams) | {bag.TRUTH_IMU_TOPIC}
    np.testing.assert_array_equal(truth.imu_t_ns, ot)
    for topic, (frame, t, f) in streams.items():
        got = rec.imu_streams[topic]
        assert got.topic == topic
        assert got.frame_id == (bag.IMU_FRAME_ID if frame is None else frame)
        np.testing.assert_array_equal(got.t_ns, t)
        np.testing.assert_array_equal(got.log_t_ns, t)
        np.testing.assert_array_equal(got.f_m_s2, f)
        assert not got.f_m_s2.flags.writeable
    frame, t, f = streams[bag.IMU_TOPIC]
    np.testing.assert_array_equal(rec.imu_t_ns, t)       # the single-stream fields
    np.testing.assert_array_equal(rec.imu_f, f)
    assert rec.imu_frame_id == bag.IMU_FRAME_ID
    front = bag.read_drive(path, imu_topic='/vehicle/front/imu')
    np.testing.assert_array_equal(front.imu_f, streams['/vehicle/front/imu'][2])
    assert front.imu_frame_id == 'front' and set(front.imu_streams) == set(streams)
    with Reader(path) as reader:                         # an independent reader agrees
        for conn, stamp, data in reader.messages():
            if conn.topic in streams:
                msg = TS.deserialize_cdr(data, conn.msgtype)
                frame = streams[conn.topic][0]
                assert msg.header.frame_id == (bag.IMU_FRAME_ID if frame is None else frame)


def test_stream_names_and_writer_options_are_checked(tmp_path):
    assert bag.is_imu_stream_topic('/vehicle/front/imu')
    assert bag.is_imu_stream_topic('/bridge_sim/front/imu')
    for other in (bag.IMU_TOPIC, bag.TRUTH_IMU_TOPIC, '/vehicle/a/b/imu', '/car/front/imu'):
        assert not bag.is_imu_stream_topic(other)
    assert bag.imu_stream_topic('left_2') == '/vehicle/left_2/imu'
    assert bag.imu_stream_topic('left_2', truth=True) == '/bridge_sim/left_2/imu'
    for bad in ('', '2front', 'a/b', 'x y'):
        with pytest.raises(DriveBagError, match='not a ROS name token'):
            bag.imu_stream_topic(bad)
    with bag.DriveBagWriter(tmp_path / 'b') as w:
        with pytest.raises(DriveBagError, match='not both'):
            w.write_imu([0], [9.81], frame_id='a', template=bag.imu_template())
        w.write_imu([0], [9.81], topic='/vehicle/a/imu', frame_id='a')
        with pytest.raises(DriveBagError, match='already holds'):
            w.write_odometry([0], [0.0], [1.0], topic='/vehicle/a/imu')
