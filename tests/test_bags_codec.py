"""Drive bags: round trips over both storages, independent readers, typed errors.

The codec alone (encode and decode against rosbags and rclpy) is tested in
``src/driveby_common/test/test_cdr.py``.
"""
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from driveby_common import drive_bag as db
from driveby_common.bag import storage as bag_storage
from driveby_common.bag.index import NoFastPath
from driveby_common.errors import DriveBagError, DrivebyError
import yaml

TS = get_typestore(Stores.ROS2_JAZZY)
STORAGES = ('mcap', 'sqlite3')


def _drive(n=2000, seed=0, rate_hz=1000, odom_every=10):
    rng = np.random.default_rng(seed)
    t_ns = 1_700_000_000 * 10**9 + np.arange(n, dtype=np.int64) * (10**9 // rate_hz) + 123
    f = np.column_stack([rng.normal(0, 0.1, n), rng.normal(0, 0.1, n),
                         9.81 + rng.normal(0, 0.1, n)])
    to = t_ns[::odom_every]
    x = np.linspace(-3.0, 33.0, to.size) + rng.normal(0, 0.01, to.size)
    v = 2.0 + rng.normal(0, 0.01, to.size)
    return t_ns, f, to, x, v


def _write(path, storage='mcap', scenario='bridge:\n  length_m: 30.0\n'):
    t_ns, f, to, x, v = _drive()
    with db.DriveBagWriter(path, storage=storage) as bag:
        bag.write_imu(t_ns, f)
        bag.write_odometry(to, x, v)
        bag.write_clock(to)
        if scenario is not None:
            bag.write_scenario(scenario)
    return t_ns, f, to, x, v


@pytest.mark.parametrize('storage', STORAGES)
def test_round_trip_and_rosbags_deserialize_agree(tmp_path, storage):
    path = tmp_path / f'drive_{storage}'
    t_ns, f, to, x, v = _write(path, storage)
    rec = db.read_drive(path)
    assert rec.storage == storage
    np.testing.assert_array_equal(rec.imu_t_ns, t_ns)
    np.testing.assert_array_equal(rec.imu_f, f)
    np.testing.assert_array_equal(rec.imu_z, f[:, 2])
    np.testing.assert_array_equal(rec.odom_t_ns, to)
    np.testing.assert_array_equal(rec.odom_x_m, x)
    np.testing.assert_array_equal(rec.odom_v_m_s, v)
    assert yaml.safe_load(rec.scenario_yaml) == {'bridge': {'length_m': 30.0}}
    assert rec.imu_frame_id == db.IMU_FRAME_ID and rec.odom_frame_id == db.ODOM_FRAME_ID
    assert {t.name: t.message_count for t in rec.topics} == {
        '/vehicle/imu': t_ns.size, '/vehicle/odom': to.size, '/clock': to.size,
        '/bridge_sim/scenario': 1}
    assert not rec.imu_f.flags.writeable
    # every message, decoded independently by rosbags, carries the same values
    imu_t, imu, odom, clock, log = [], [], [], [], []
    with Reader(path) as reader:
        for conn, stamp, data in reader.messages():
            msg = TS.deserialize_cdr(data, conn.msgtype)
            log.append(stamp)
            if conn.topic == '/vehicle/imu':
                a = msg.linear_acceleration
                h = msg.header.stamp
                imu_t.append(h.sec * 10**9 + h.nanosec)
                imu.append((a.x, a.y, a.z))
                assert msg.orientation_covariance[0] == -1.0
                assert msg.header.frame_id == db.IMU_FRAME_ID
            elif conn.topic == '/vehicle/odom':
                h = msg.header.stamp
                assert h.sec * 10**9 + h.nanosec == to[len(odom)]
                odom.append((msg.pose.pose.position.x, msg.twist.twist.linear.x))
            elif conn.topic == '/clock':
                clock.append(msg.clock.sec * 10**9 + msg.clock.nanosec)
    assert log == sorted(log), 'messages are stored in time order'
    np.testing.assert_array_equal(imu_t, t_ns)
    np.testing.assert_array_equal(imu, f)
    odom = np.array(odom)
    np.testing.assert_array_equal(odom[:, 0], x)
    np.testing.assert_array_equal(odom[:, 1], v)
    np.testing.assert_array_equal(clock, to)


@pytest.mark.parametrize('storage', STORAGES)
def test_metadata_is_rosbag2_version_9(tmp_path, storage):
    path = tmp_path / 'drive'
    _write(path, storage)
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == storage
    files = meta['relative_file_paths']
    assert len(files) == 1 and (path / files[0]).is_file()
    assert files[0] == 'drive' + ('.mcap' if storage == 'mcap' else '.db3')
    assert meta['message_count'] == sum(t['message_count']
                                        for t in meta['topics_with_message_count'])


def test_mcap_opens_with_mcap_library_and_ros2_decoder(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = tmp_path / 'drive'
    t_ns, f, to, x, v = _write(path)
    got_t, got_f, got_x, scen = [], [], [], []
    with open(path / 'drive.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        chunks = reader.get_summary().chunk_indexes
        assert chunks and all(c.compression == 'zstd' for c in chunks)
        for schema, channel, message, ros in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            if channel.topic == '/vehicle/imu':
                got_t.append(ros.header.stamp.sec * 10**9 + ros.header.stamp.nanosec)
                a = ros.linear_acceleration
                got_f.append((a.x, a.y, a.z))
            elif channel.topic == '/vehicle/odom':
                got_x.append(ros.pose.pose.position.x)
            elif channel.topic == '/bridge_sim/scenario':
                scen.append(ros.data)
    np.testing.assert_array_equal(got_t, t_ns)
    np.testing.assert_array_equal(got_f, f)
    np.testing.assert_array_equal(got_x, x)
    assert scen == ['bridge:\n  length_m: 30.0\n']


def _imu_msg(stamp_ns, frame_id, acc):
    t = TS.types
    return t['sensor_msgs/msg/Imu'](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                   nanosec=stamp_ns % 10**9),
            frame_id=frame_id),
        orientation=t['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0),
        orientation_covariance=np.r_[-1.0, np.zeros(8)],
        angular_velocity=t['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=t['geometry_msgs/msg/Vector3'](*acc),
        linear_acceleration_covariance=np.zeros(9))


def test_irregular_messages_fall_back_to_per_message_decoding(tmp_path):
    """Varying frame ids and big-endian CDR decode the same as rosbags does."""
    rng = np.random.default_rng(3)
    n = 60
    stamps = 10**9 + np.arange(n, dtype=np.int64) * 10**6
    acc = rng.normal(size=(n, 3))
    raw = []
    for i in range(n):
        msg = _imu_msg(int(stamps[i]), 'f' * (i % 11), acc[i])
        raw.append(bytes(TS.serialize_cdr(msg, 'sensor_msgs/msg/Imu',
                                          little_endian=bool(i % 3))))
    assert len({len(r) for r in raw}) > 1 and any(r[1] == 0 for r in raw)
    t_ns, doubles = db.decode_messages(db.IMU_TYPE, raw)
    np.testing.assert_array_equal(t_ns, stamps)
    np.testing.assert_array_equal(doubles[:, 25:28], acc)
    odom_t = stamps[::5]
    odom = db.encode_odometry(odom_t, np.arange(odom_t.size, dtype=float), np.ones(odom_t.size))
    path = db.record_passage(tmp_path / 'irregular', zip(stamps.tolist(), raw),
                             zip(odom_t.tolist(), odom))
    rec = db.read_drive(path)
    np.testing.assert_array_equal(rec.imu_f, acc)
    np.testing.assert_array_equal(rec.odom_x_m, np.arange(odom_t.size))


def test_writer_is_atomic_on_error_inside_context(tmp_path):
    path = tmp_path / 'drive'
    with pytest.raises(RuntimeError):
        with db.DriveBagWriter(path) as bag:
            bag.write_imu(*_drive()[:2])
            raise RuntimeError('crash while collecting')
    assert list(tmp_path.iterdir()) == []


def test_writer_is_atomic_on_crash_while_writing(tmp_path, monkeypatch):
    path = tmp_path / 'drive'
    calls = []

    def failing_write(self, connection, timestamp, data):
        calls.append(timestamp)
        if len(calls) > 500:
            raise OSError('disk full')
        return original(self, connection, timestamp, data)

    original = Writer.write
    monkeypatch.setattr(Writer, 'write', failing_write)
    with pytest.raises(OSError):
        _write(path)
    assert len(calls) > 500
    assert not path.exists()
    assert list(tmp_path.iterdir()) == [], 'the temporary sibling is removed'


def test_writer_refuses_existing_path_unless_overwrite(tmp_path):
    path = tmp_path / 'drive'
    _write(path)
    with pytest.raises(DriveBagError, match='exists already'):
        _write(path)
    t_ns, f, to, x, v = _drive(n=100, seed=9)
    with db.DriveBagWriter(path, overwrite=True) as bag:
        bag.write_imu(t_ns, f)
        bag.write_odometry(to, x, v)
    np.testing.assert_array_equal(db.read_drive(path).imu_f, f)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['drive']


def test_writer_validates_inputs(tmp_path):
    with db.DriveBagWriter(tmp_path / 'a') as bag:
        with pytest.raises(DriveBagError, match='shape'):
            bag.write_imu(np.arange(3), np.zeros((4, 3)))
        with pytest.raises(DriveBagError, match='integer nanoseconds'):
            bag.write_imu(np.arange(3) * 0.5, np.zeros(3))
        with pytest.raises(DriveBagError, match='must lie in'):
            bag.write_imu(np.array([2**31 * 10**9]), np.zeros(1))
        bag.write_imu(np.arange(3), np.zeros(3))
    with pytest.raises(DriveBagError, match='storage'):
        db.DriveBagWriter(tmp_path / 'b', storage='rosbag1')


def _one_line(exc_info):
    text = str(exc_info.value)
    assert text and '\n' not in text
    assert isinstance(exc_info.value, DrivebyError)
    return text


def test_errors_missing_and_empty(tmp_path):
    with pytest.raises(db.BagNotFoundError) as err:
        db.read_drive(tmp_path / 'nope')
    assert 'no such bag' in _one_line(err)
    (tmp_path / 'empty_dir').mkdir()
    with pytest.raises(db.BagNotFoundError) as err:
        db.read_drive(tmp_path / 'empty_dir')
    assert 'metadata.yaml' in _one_line(err)
    empty = tmp_path / 'no_messages'
    with Writer(empty, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection('/vehicle/imu', 'sensor_msgs/msg/Imu', typestore=TS)
    with pytest.raises(db.EmptyBagError) as err:
        db.read_drive(empty)
    assert 'no messages' in _one_line(err)


@pytest.mark.parametrize('storage', STORAGES)
def test_errors_truncated_or_garbled(tmp_path, storage):
    path = tmp_path / 'drive'
    _write(path, storage)
    store = next(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
    data = store.read_bytes()
    store.write_bytes(data[:len(data) // 2])
    with pytest.raises(db.CorruptBagError) as err:
        db.read_drive(path)
    assert 'cannot read bag' in _one_line(err)
    store.write_bytes(b'\x00' * 64)
    with pytest.raises(db.CorruptBagError):
        db.read_drive(path)
    (path / 'metadata.yaml').write_text('rosbag2_bagfile_information: [\n')
    with pytest.raises(db.CorruptBagError):
        db.read_drive(path)


def test_errors_topics_and_types(tmp_path):
    t_ns, f, to, x, v = _drive(n=200)
    path = tmp_path / 'imu_only'
    with db.DriveBagWriter(path) as bag:
        bag.write_imu(t_ns, f)
    with pytest.raises(db.NoOdometryError) as err:
        db.read_drive(path)
    assert 'no odometry on /vehicle/odom' in _one_line(err)
    rec = db.read_drive(path, require_odometry=False)
    assert rec.odom_t_ns.size == 0 and rec.imu_t_ns.size == 200
    with pytest.raises(db.MissingTopicError) as err:
        db.read_drive(path, imu_topic='/imu/data')
    assert '/imu/data' in _one_line(err) and '/vehicle/imu' in str(err.value)
    swapped = tmp_path / 'swapped'
    with db.DriveBagWriter(swapped) as bag:
        bag.write_imu(t_ns, f, topic='/vehicle/odom')
        bag.write_odometry(to, x, v, topic='/vehicle/imu')
    with pytest.raises(db.MessageTypeError) as err:
        db.read_drive(swapped)
    assert 'expected sensor_msgs/msg/Imu' in _one_line(err)


def test_storage_file_can_be_read_directly(tmp_path):
    path = tmp_path / 'drive'
    t_ns, f, *_ = _write(path)
    rec = db.read_drive(path / 'drive.mcap')
    np.testing.assert_array_equal(rec.imu_f, f)
    (path / 'metadata.yaml').unlink()   # e.g. a recorder killed before it wrote metadata
    rec = db.read_drive(path)
    np.testing.assert_array_equal(rec.imu_t_ns, t_ns)


def test_record_passage_keeps_raw_bytes_and_receive_stamps(tmp_path):
    t_ns, f, to, x, v = _drive(n=300)
    imu = db.encode_imu(t_ns, f)
    odom = db.encode_odometry(to, x, v)
    recv = t_ns + 250_000   # the node received each message 0.25 ms after its stamp
    path = db.record_passage(tmp_path / 'passage', zip(recv.tolist(), imu),
                             zip((to + 1000).tolist(), odom), scenario_yaml='a: 1\n',
                             storage='sqlite3')
    assert Path(path) == tmp_path / 'passage'
    with Reader(path) as reader:
        stored = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    assert [d for topic, _, d in stored if topic == '/vehicle/imu'] == imu
    assert [d for topic, _, d in stored if topic == '/vehicle/odom'] == odom
    rec = db.read_drive(path)
    np.testing.assert_array_equal(rec.imu_t_ns, t_ns)
    np.testing.assert_array_equal(rec.imu_log_t_ns, recv)
    assert rec.scenario_yaml == 'a: 1\n'
    with pytest.raises(db.EmptyBagError):
        db.record_passage(tmp_path / 'none', [], [])
    assert not (tmp_path / 'none').exists()


@pytest.mark.parametrize('storage', STORAGES)
def test_fast_mcap_path_and_rosbags_reader_give_the_same_record(tmp_path, monkeypatch, storage):
    path = tmp_path / 'drive'
    _write(path, storage)
    used = []
    original = bag_storage._collect_mcap

    def spy(*args):
        out = original(*args)
        used.append(out.storage)
        return out

    monkeypatch.setattr(bag_storage, '_collect_mcap', spy)
    fast = db.read_drive(path)
    assert used == (['mcap'] if storage == 'mcap' else []), 'MCAP takes the fast path'

    def unavailable(*args):
        raise NoFastPath('disabled for the test')

    monkeypatch.setattr(bag_storage, '_collect_mcap', unavailable)
    slow = db.read_drive(path)
    for name in ('imu_t_ns', 'imu_f', 'odom_t_ns', 'odom_x_m', 'odom_v_m_s', 'imu_log_t_ns',
                 'odom_log_t_ns'):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    for name in ('storage', 'scenario_yaml', 'topics', 'imu_frame_id', 'odom_frame_id'):
        assert getattr(fast, name) == getattr(slow, name), name


def test_mcap_written_by_the_mcap_library_reads_the_same(tmp_path):
    """An MCAP file from another writer (mcap_ros2, its own CDR encoder, lz4 chunks)."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer as McapWriter
    rng = np.random.default_rng(8)
    n = 3000
    t_ns = 2 * 10**9 + np.arange(n, dtype=np.int64) * 2_000_000
    f_z = 9.81 + rng.normal(0, 0.05, n)
    path = tmp_path / 'other.mcap'
    with open(path, 'wb') as stream:
        writer = McapWriter(stream, chunk_size=64 * 1024, compression=CompressionType.LZ4)
        imu_schema = writer.register_msgdef('sensor_msgs/msg/Imu', TS.generate_msgdef(
            'sensor_msgs/msg/Imu', ros_version=2)[0])
        odom_schema = writer.register_msgdef('nav_msgs/msg/Odometry', TS.generate_msgdef(
            'nav_msgs/msg/Odometry', ros_version=2)[0])
        for i in range(n):
            stamp = {'sec': int(t_ns[i] // 10**9), 'nanosec': int(t_ns[i] % 10**9)}
            writer.write_message('/vehicle/imu', imu_schema, {
                'header': {'stamp': stamp, 'frame_id': 'vehicle_imu'},
                'orientation': {'w': 1.0}, 'orientation_covariance': [-1.0] + [0.0] * 8,
                'linear_acceleration': {'z': float(f_z[i])}}, log_time=int(t_ns[i]))
            if i % 20 == 0:
                writer.write_message('/vehicle/odom', odom_schema, {
                    'header': {'stamp': stamp, 'frame_id': 'bridge'},
                    'child_frame_id': 'vehicle',
                    'pose': {'pose': {'position': {'x': i * 0.01}}},
                    'twist': {'twist': {'linear': {'x': 5.0}}}}, log_time=int(t_ns[i]))
        writer.finish()
    rec = db.read_drive(path)
    np.testing.assert_array_equal(rec.imu_t_ns, t_ns)
    np.testing.assert_array_equal(rec.imu_z, f_z)
    np.testing.assert_array_equal(rec.odom_x_m, np.arange(0, n, 20) * 0.01)
    np.testing.assert_array_equal(rec.odom_v_m_s, 5.0)
    assert rec.storage == 'mcap' and rec.scenario_yaml is None
