"""
``replay`` on bad recordings: one line on stderr and a non-zero exit, or a warning in JSON.

Bags are written with :class:`driveby_common.drive_bag.DriveBagWriter` from the closed-form
drive of ``robust_drive`` (whose clean bag replays to the three frequencies), then
spoiled one way each. Missing, empty and truncated MCAP bags, an IMU-only bag and a missing
topic are covered by ``test_bags_replay``; random byte flips by ``test_fuzz``.
"""
import io
import json

from modeshape_estimator import replay_cli
import numpy as np
import pytest
from driveby_common import drive_bag as db

from robust_drive import FREQS, synthetic_drive, T0_NS


def write_bag(path, t, f, ot, ox, ov, *, storage='mcap'):
    with db.DriveBagWriter(path, storage=storage) as w:
        w.write_imu(t, f)
        w.write_odometry(ot, ox, ov)
    return path


def replay(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = replay_cli.main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def one_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('replay: error: '), err
    assert 'Traceback' not in err
    return lines[0]


@pytest.fixture(scope='module')
def drive():
    return synthetic_drive()


def test_clean_bag_replays_to_the_three_frequencies(drive, tmp_path):
    bag = write_bag(tmp_path / 'clean', *drive)
    code, out, err = replay(bag, '--bridge-length', 30, '--json', tmp_path / 'r.json')
    assert code == 0 and err == ''
    doc = json.loads((tmp_path / 'r.json').read_text())
    assert np.allclose([m['frequency_hz'] for m in doc['modes']], FREQS, rtol=2e-3)


def test_nan_samples_and_g_units_are_warnings_in_the_json(drive, tmp_path):
    t, f, ot, ox, ov = drive
    f = f / 9.81
    f[8000:8002] = np.nan
    bag = write_bag(tmp_path / 'nan_g', t, f, ot, ox, ov)
    code, out, err = replay(bag, '--bridge-length', 30, '--json', tmp_path / 'r.json')
    assert code == 0, err
    warnings = json.loads((tmp_path / 'r.json').read_text())['warnings']
    assert any('2 non-finite' in w for w in warnings)
    assert any('in g, not m/s^2' in w for w in warnings)


def test_duplicated_stamps_are_dropped_with_a_warning(drive, tmp_path):
    t, f, ot, ox, ov = drive
    td, fd = np.insert(t, 9000, t[8999]), np.insert(f, 9000, 50.0)   # wrong value, same stamp
    bag = write_bag(tmp_path / 'dup', td, fd, ot, ox, ov)
    code, out, err = replay(bag, '--bridge-length', 30, '--json', tmp_path / 'r.json')
    assert code == 0, err
    doc = json.loads((tmp_path / 'r.json').read_text())
    assert any('1 IMU sample(s) with a repeated stamp dropped' in w for w in doc['warnings'])
    assert np.allclose([m['frequency_hz'] for m in doc['modes']], FREQS, rtol=2e-3)


def test_out_of_order_header_stamps_fail_in_one_line(drive, tmp_path):
    # received in order (log time) but stamped out of order (header): a broken driver clock
    t, f, ot, ox, ov = drive
    stamps = t.copy()
    stamps[7000], stamps[7001] = stamps[7001], stamps[7000]
    path = tmp_path / 'ooo'
    with db.DriveBagWriter(path) as w:
        w.write_raw(db.IMU_TOPIC, 'sensor_msgs/msg/Imu', t, db.encode_imu(stamps, f))
        w.write_odometry(ot, ox, ov)
    code, _, err = replay(path, '--bridge-length', 30)
    assert code == 2
    line = one_line(err)
    assert 'older' in line and str(int(stamps[7001])) in line


def test_imu_and_odometry_in_different_clocks(drive, tmp_path):
    # IMU stamped in wall time (2023), odometry in sim time (from 0): no overlap
    t, f, ot, ox, ov = drive
    bag = write_bag(tmp_path / 'clocks', t, f, ot - T0_NS, ox, ov)
    code, out, err = replay(bag, '--bridge-length', 30)
    assert code == 1
    one_line(err)
    assert 'different clocks' in out and 'no IMU data over the crossing' in out


@pytest.mark.parametrize('spoil, words', [
    ('saturated', ['saturated', 'range limit']),
    ('constant', ['constant']),
    ('gap', ['max_gap_s=0.5']),
    ('loss', ['max_lost_fraction=0.05']),
])
def test_unusable_samples_exit_one_with_the_reason(drive, tmp_path, spoil, words):
    t, f, ot, ox, ov = drive
    keep = np.ones(t.size, bool)
    if spoil == 'saturated':
        f = np.minimum(f, 9.81 + 2e-3)
    elif spoil == 'constant':
        f = np.full(t.size, 9.81)
    elif spoil == 'gap':
        keep[9000:10000] = False
    else:
        keep[np.arange(t.size) % 8 == 3] = False
    bag = write_bag(tmp_path / spoil, t[keep], f[keep], ot, ox, ov)
    code, out, err = replay(bag, '--bridge-length', 30, '--json', tmp_path / 'r.json')
    assert code == 1
    one_line(err)
    row = next(line for line in out.splitlines() if 'not estimated' in line)
    assert 'unusable' in row and all(w in row for w in words), row
    doc = json.loads((tmp_path / 'r.json').read_text())   # the reason is in the JSON too
    assert doc['modes'] == [] and all(w in doc['error'] for w in words), doc
    assert doc['schema'] == 'modeshape_estimator/result/v1'


def test_unusable_bag_writes_an_error_document(drive, tmp_path):
    t, f, ot, ox, ov = drive
    code, _, err = replay(tmp_path / 'missing', '--json', tmp_path / 'r.json')
    assert code == 2
    line = one_line(err)
    doc = json.loads((tmp_path / 'r.json').read_text())
    assert doc['error'] and doc['error'] in line and doc['modes'] == []


def test_wrong_message_type_on_the_topic_fails_in_one_line(drive, tmp_path):
    bag = write_bag(tmp_path / 'types', *drive)
    code, _, err = replay(bag, '--bridge-length', 30, '--imu-topic', db.ODOM_TOPIC)
    assert code == 2
    assert 'sensor_msgs/msg/Imu' in one_line(err)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_truncated_storage_recovers_or_fails_flipped_fails_in_one_line(drive, tmp_path, storage):
    t, f, ot, ox, ov = drive
    bag = write_bag(tmp_path / storage, t[:3000], f[:3000], ot[:150], ox[:150], ov[:150],
                    storage=storage)
    store = next(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))
    data = bytearray(store.read_bytes())
    store.write_bytes(bytes(data[:len(data) * 2 // 3]))
    code, _, err = replay(bag, '--bridge-length', 30)
    if storage == 'mcap':       # read up to the last intact chunk, the loss is reported
        rec = db.read_drive(bag)
        assert rec.recovered is not None and 0 < rec.imu_t_ns.size < 3000
        np.testing.assert_array_equal(rec.imu_t_ns, t[:rec.imu_t_ns.size])
        assert 'truncated' in rec.warnings[0] and 'cannot read bag' not in err
    else:
        assert code == 2 and 'cannot read bag' in one_line(err)
    rng = np.random.default_rng(3)
    data[16:] = bytes(rng.integers(0, 256, len(data) - 16, dtype=np.uint8))  # keep magic
    store.write_bytes(bytes(data))
    code, _, err = replay(bag, '--bridge-length', 30)
    assert code == 2 and 'cannot read bag' in one_line(err)


@pytest.mark.parametrize('argv, words', [
    (['--bridge-length', '0'], ['--bridge-length=0.0', '> 0']),
    (['--bridge-length', '-5'], ['--bridge-length=-5.0', '> 0']),
    (['--modes', '0'], ["'modes'", 'value 0', '[1, 20]']),
])
def test_out_of_range_options_name_the_value_and_range(drive, tmp_path, argv, words):
    bag = write_bag(tmp_path / 'opts', *drive)
    code, _, err = replay(bag, *argv)
    line = one_line(err)
    assert code == 2 and all(w in line for w in words), line


def test_pass_band_above_nyquist_in_the_config_is_reported(drive, tmp_path):
    bag = write_bag(tmp_path / 'nyq', *drive)
    cfg = tmp_path / 'cfg.yaml'
    cfg.write_text('search_bands_hz: [3.0, 5.0, 14.0, 17.0, 33.0, 600.0]\n')
    code, out, err = replay(bag, '--bridge-length', 30, '--config', cfg)
    assert code == 1
    one_line(err)
    assert 'search_bands_hz=600.0 Hz is not below the Nyquist frequency 500 Hz' in out
    assert 'allowed (0, 500)' in out
