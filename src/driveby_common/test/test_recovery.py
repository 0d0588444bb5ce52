"""
Truncated recordings are read as far as they are intact, and say what was lost.

The sample bags are copied and their MCAP file cut at 10, 50 and 90 % of its length and at
every chunk boundary. The truth comes from the intact file, read with the ``mcap`` library
(chunk by chunk, in file order) and walked record by record here: the recovered messages
are exactly the messages of the chunks that end before the cut, and the intact byte count
is the end of the last record before the cut.
"""
import io
from pathlib import Path
import shutil
import struct

from mcap.reader import breakup_chunk
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader
import numpy as np
import pytest

from driveby_common import bag
from driveby_common.errors import CorruptBagError, DriveBagError

BAGS = Path(__file__).resolve().parents[3] / 'bags'
SAMPLES = ('paper_2ms', 'paper_8ms')


def _record_ends(buf):
    """End offsets of the top-level records of an intact MCAP file (after the magic)."""
    ends, pos = [], 8
    while pos < len(buf) - 8:
        (length,) = struct.unpack_from('<Q', buf, pos + 1)
        pos += 9 + length
        ends.append(pos)
    return ends


def _chunks(buf):
    """Per chunk of the intact file, in file order: its messages as (topic, log_t, bytes)."""
    channels, out = {}, []
    for record in StreamReader(io.BytesIO(buf), emit_chunks=True).records:
        if isinstance(record, Chunk):
            messages = []
            for inner in breakup_chunk(record):
                if isinstance(inner, Channel):
                    channels[inner.id] = inner.topic
                elif isinstance(inner, Message):
                    messages.append((channels[inner.channel_id], inner.log_time,
                                     bytes(inner.data)))
            out.append(messages)
    return out


def _chunk_spans(buf):
    """(start, end) offsets of every chunk record of an intact MCAP file."""
    spans, pos = [], 8
    while pos < len(buf) - 8:
        op, length = struct.unpack_from('<BQ', buf, pos)
        if op == 0x06:
            spans.append((pos, pos + 9 + length))
        pos += 9 + length
    return spans


@pytest.fixture(scope='module', params=SAMPLES)
def sample(request):
    path = BAGS / request.param
    store = path / f'{request.param}.mcap'
    buf = store.read_bytes()
    return path, buf, _chunks(buf), _chunk_spans(buf), _record_ends(buf)


def _cut(tmp_path, path, n_bytes, buf, *, metadata=True):
    copy = tmp_path / f'{path.name}_{n_bytes}'
    shutil.rmtree(copy, ignore_errors=True)
    copy.mkdir()
    if metadata:
        shutil.copy(path / 'metadata.yaml', copy / 'metadata.yaml')
    (copy / f'{path.name}.mcap').write_bytes(buf[:n_bytes])
    return copy


def _by_topic(messages):
    out = {}
    for topic, t, data in messages:
        out.setdefault(topic, []).append((t, data))
    return out


def _cuts(buf, chunk_ends):
    fractions = [int(len(buf) * q) for q in (0.1, 0.5, 0.9)]
    return sorted(set(fractions + chunk_ends + [e + 1 for e in chunk_ends[:-1]]))


def test_cut_bags_give_the_messages_of_the_intact_chunks(sample, tmp_path):
    path, buf, chunks, spans, record_ends = sample
    chunk_ends = [end for _, end in spans]
    intact = bag.read_drive(path)
    total = sum(len(c) for c in chunks)
    for cut in _cuts(buf, chunk_ends):
        kept = [m for c, end in zip(chunks, chunk_ends) if end <= cut for m in c]
        copy = _cut(tmp_path, path, cut, buf)
        if not kept:
            with pytest.raises(CorruptBagError, match='cannot read bag'):
                bag.read_drive(copy)
            continue
        got = [(topic, t, data) for topic, _, t, data in bag.iter_messages(copy)]
        assert _by_topic(got) == _by_topic(kept), cut
        rec = bag.read_drive(copy)
        n = rec.imu_t_ns.size
        assert n == sum(1 for m in kept if m[0] == bag.IMU_TOPIC)
        np.testing.assert_array_equal(rec.imu_t_ns, intact.imu_t_ns[:n])
        np.testing.assert_array_equal(rec.imu_f, intact.imu_f[:n])
        m = rec.odom_t_ns.size
        np.testing.assert_array_equal(rec.odom_x_m, intact.odom_x_m[:m])
        np.testing.assert_array_equal(rec.odom_log_t_ns, intact.odom_log_t_ns[:m])
        assert rec.scenario_yaml == intact.scenario_yaml
        lost = rec.recovered
        assert lost.intact_bytes == max(e for e in [8] + record_ends if e <= cut)
        assert (lost.file_bytes, lost.lost_bytes) == (cut, cut - lost.intact_bytes)
        assert (lost.messages_read, lost.messages_lost) == (len(kept), total - len(kept))
        assert f'lost the last {cut - lost.intact_bytes} of {cut} bytes' in rec.warnings[0]
        assert f'{total - len(kept)} of {total} messages' in rec.warnings[0]
        assert {t.name: t.message_count for t in rec.topics} == {
            k: len(v) for k, v in _by_topic(kept).items()}


def test_footerless_file_without_metadata_is_read_whole(sample, tmp_path):
    path, buf, chunks, spans, _ = sample
    copy = _cut(tmp_path, path, spans[-1][1], buf, metadata=False)
    rec = bag.read_drive(copy)
    assert rec.recovered.messages_expected is None and rec.recovered.messages_lost is None
    np.testing.assert_array_equal(rec.imu_f, bag.read_drive(path).imu_f)
    info = bag.bag_info(copy)
    assert info.message_count == sum(len(c) for c in chunks) == info.recovered.messages_read
    assert info.recovered.messages_lost is None and bag.bag_info(path).recovered is None
    assert info.start_ns == min(m[1] for c in chunks for m in c)


def test_intact_bag_reports_no_recovery(sample):
    rec = bag.read_drive(sample[0])
    assert rec.recovered is None and not any('truncated' in w for w in rec.warnings)


def test_damaged_chunk_stops_the_recovery_before_it(sample, tmp_path):
    path, buf, chunks, spans, _ = sample
    spoiled = bytearray(buf[:spans[2][1] + 5])
    start = spans[1][0]
    (n,) = struct.unpack_from('<I', buf, start + 9 + 28)     # compression name length
    spoiled[start + 9 + 28 + 4 + n + 8] ^= 0xFF              # first byte of the zstd frame
    copy = _cut(tmp_path, path, len(spoiled), bytes(spoiled))
    got = [(topic, t, data) for topic, _, t, data in bag.iter_messages(copy)]
    assert _by_topic(got) == _by_topic(chunks[0])
    assert 'damaged' in bag.read_drive(copy).recovered.reason


def test_sqlite3_bag_without_metadata_reads_the_same(tmp_path):
    rng = np.random.default_rng(5)
    t = 10**9 + np.arange(500, dtype=np.int64) * 5_000_000
    f = rng.normal(9.81, 0.1, (500, 3))
    path = tmp_path / 'drive'
    with bag.DriveBagWriter(path, storage='sqlite3') as w:
        w.write_imu(t, f)
        w.write_odometry(t[::10], np.linspace(0, 30, 50), np.full(50, 3.0))
        w.write_scenario('bridge: {}\n')
    with_meta = bag.read_drive(path)
    (path / 'metadata.yaml').unlink()
    without = bag.read_drive(path)
    assert without.storage == 'sqlite3' and without.recovered is None
    for name in ('imu_t_ns', 'imu_f', 'odom_t_ns', 'odom_x_m', 'odom_v_m_s', 'imu_log_t_ns'):
        np.testing.assert_array_equal(getattr(without, name), getattr(with_meta, name))
    np.testing.assert_array_equal(without.imu_f, f)
    assert without.scenario_yaml == with_meta.scenario_yaml == 'bridge: {}\n'
    assert without.topics == with_meta.topics


def test_cut_and_flipped_files_give_records_or_typed_errors(tmp_path):
    """Whatever the damage, a record of leading messages or one typed one-line error."""
    rng = np.random.default_rng(17)
    t = 10**9 + np.arange(3000, dtype=np.int64) * 1_000_000
    f = rng.normal(9.81, 0.1, (3000, 3))
    path = tmp_path / 'small'
    with bag.DriveBagWriter(path, compress=False) as w:
        w.write_imu(t, f)
        w.write_odometry(t[::10], np.linspace(0, 30, 300), np.full(300, 3.0))
    store = path / 'small.mcap'
    data = store.read_bytes()
    outcomes = set()
    for _ in range(60):
        buf = bytearray(data[:int(rng.integers(8, len(data)))])
        for _ in range(int(rng.integers(0, 3))):
            buf[int(rng.integers(0, len(buf)))] ^= 1 << int(rng.integers(0, 8))
        store.write_bytes(bytes(buf))
        try:
            rec = bag.read_drive(path)
        except DriveBagError as exc:
            assert str(exc) and '\n' not in str(exc)
            outcomes.add('error')
            continue
        outcomes.add('record')
        n = rec.imu_t_ns.size
        assert rec.recovered is not None and n <= t.size
        same = rec.imu_t_ns == t[:n]
        assert same.mean() > 0.99, 'a flipped byte spoils at most a few samples'
    assert outcomes == {'error', 'record'}
