"""
The estimator node under faults: restarts, message loss, bad samples, full disks, bad values.

It reports each on ``/diagnostics`` (ERROR/WARN) and keeps estimating.

The node runs in-process in its own rclpy context; messages are handed to its raw
subscription callbacks as the CDR bytes DDS would deliver (``drive_bag.encode_*`` is
byte-identical to rclpy's serialisation, ``test_bags_codec``), its feed timer is called
directly and what it publishes is captured. Whole-graph runs over DDS are in
``test_graph_*`` and the soak benchmark ``tests/bench/bench_soak.py``.
"""
import errno
import json
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticStatus
from driveby_ros.qos import drive_qos
from modeshape_estimator import node as node_mod
from modeshape_estimator.errors import ConfigError
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from driveby_common import drive_bag as db

from robust_drive import FREQS, synthetic_drive


FAST = [Parameter('passage.max_margin_s', value=2.0), Parameter('idle_flush_s', value=60.0)]


class LiveNode:
    """The estimator node in its own context, publishers captured, fed by hand."""

    def __init__(self, overrides=()):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = node_mod.ModeShapeEstimatorNode(
            context=self.context, parameter_overrides=list(FAST) + list(overrides))
        self.node.start(drive_qos(100))
        self.results, self.diagnostics = [], []
        self.node._result_pub.publish = lambda m: self.results.append(json.loads(m.data))
        self.node._marker_pub.publish = lambda m: None
        self.node._diag_pub.publish = lambda m: self.diagnostics.extend(m.status)

    def send(self, t, f, ot, ox, ov):
        """Deliver a drive's messages (odometry first, as a bag replay interleaves) and feed."""
        for data in db.encode_odometry(ot, ox, ov):
            self.node._on_odom(data)
        for data in db.encode_imu(t, f):
            self.node._on_imu(data)
        self.node._feed()

    def settle(self, estimated, timeout_s=30.0):
        """Wait for the worker to finish ``estimated`` passages; return the diagnostics."""
        deadline = time.monotonic() + timeout_s
        while self.node._estimated < estimated:
            assert time.monotonic() < deadline, 'estimator worker did not finish'
            time.sleep(0.01)
        self.node._publish_diagnostics()
        return self.diagnostics[-1]

    def close(self):
        self.node.close(timeout_s=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def live(request):
    nodes = []

    def make(overrides=()):
        nodes.append(LiveNode(overrides))
        return nodes[-1]
    yield make
    for n in nodes:
        n.close()


def shifted(drive, k):
    """Return the same crossing ``k`` record lengths later (a further passage)."""
    t, f, ot, ox, ov = drive
    span = int(t[-1] - t[0]) + 1_000_000
    return t + k * span, f, ot + k * span, ox, ov


def values(status):
    return {kv.key: kv.value for kv in status.values}


def test_restart_mid_passage_is_partial_and_never_mixed(live):
    drive = synthetic_drive()
    t, f, ot, ox, ov = drive
    mid = ot[np.searchsorted(ox, 15.0)]          # the node (re)starts at mid-span
    n = live()
    n.send(t[t >= mid], f[t >= mid], ot[ot >= mid], ox[ot >= mid], ov[ot >= mid])
    status = n.settle(0)
    assert status.level == DiagnosticStatus.WARN
    assert 'partial' in status.message and 'entry not seen' in status.message
    n.send(*shifted(drive, 1))
    n.settle(1)
    assert len(n.results) == 1          # the partial passage is never estimated as whole
    p = n.results[0]['passage']
    assert p['start_stamp_ns'] > t[-1]     # only the second crossing's samples
    assert np.allclose([m['frequency_hz'] for m in n.results[0]['modes']], FREQS, rtol=2e-3)


def test_message_loss_marks_the_passage_unusable_and_the_next_one_is_estimated(live):
    drive = synthetic_drive()
    t, f, ot, ox, ov = drive
    keep = np.arange(t.size) % 10 != 4            # DDS lost every 10th IMU message
    n = live()
    n.send(t[keep], f[keep], ot, ox, ov)
    status = n.settle(1)
    assert status.level == DiagnosticStatus.ERROR
    assert 'unusable' in status.message and 'max_lost_fraction' in status.message
    assert n.results == []
    n.send(*shifted(drive, 1))
    n.settle(2)
    assert len(n.results) == 1
    assert n.results[0]['passage']['gaps'] == []


@pytest.mark.parametrize('spoil', ['saturated', 'nan'])
def test_bad_samples_live(live, spoil):
    t, f, ot, ox, ov = synthetic_drive()
    f = f.copy()
    if spoil == 'saturated':
        f = np.minimum(f, 9.81 + 2e-3)
    else:
        f[9000:9004] = np.nan
    n = live()
    n.send(t, f, ot, ox, ov)
    status = n.settle(1)
    if spoil == 'saturated':
        assert status.level == DiagnosticStatus.ERROR and 'saturated' in status.message
        assert n.results == []
    else:
        assert len(n.results) == 1
        assert any('4 non-finite' in w for w in n.results[0]['warnings'])
        assert status.level == DiagnosticStatus.WARN


def test_input_bag_is_written_before_estimation(live, tmp_path, monkeypatch):
    drive = synthetic_drive()
    seen, expected = [], []
    real_estimate = node_mod.estimate

    def checking_estimate(passage, *args, **kwargs):
        rec = db.read_drive(tmp_path / 'out' / f'passage_{passage.index:03d}' / 'input_bag')
        seen.append((rec.imu_t_ns.size, int(rec.imu_t_ns[0])))
        expected.append((passage.accel_m_s2.size, passage.t0_ns))
        return real_estimate(passage, *args, **kwargs)
    monkeypatch.setattr(node_mod, 'estimate', checking_estimate)
    n = live([Parameter('output_dir', value=str(tmp_path / 'out'))])
    n.send(*drive)
    status = n.settle(1)
    # every IMU message of the cut record is in the bag, before estimation started
    assert len(seen) == 1 and seen == expected and status.level != DiagnosticStatus.ERROR
    folder = tmp_path / 'out' / 'passage_000'
    assert json.loads((folder / 'result.json').read_text()) == n.results[0]
    assert sorted(p.name for p in folder.iterdir()) == ['input_bag', 'result.json',
                                                        'shapes.png', 'spectrum.png']


def test_further_accelerometers_are_recorded_in_the_passage_bag(live, tmp_path):
    """Every stream named in record_accelerometers lands in the input bag, same window."""
    from rclpy.parameter import Parameter as P
    t, f, ot, ox, ov = synthetic_drive()
    n = live([Parameter('output_dir', value=str(tmp_path / 'out')),
              P('record_accelerometers', value=['axle_front', 'axle_rear'])])
    on_axle = {name: n.node._recorder(n.node._raw_extra[f'/vehicle/{name}/imu'])
               for name in ('axle_front', 'axle_rear')}
    for k, (name, record) in enumerate(on_axle.items()):
        for data in db.encode_imu(t, f + k + 1.0):      # each axle's own signal
            record(data)
    n.send(t, f, ot, ox, ov)
    n.settle(1)
    bag = tmp_path / 'out' / 'passage_000' / 'input_bag'
    rec = db.read_drive(bag)
    for k, name in enumerate(on_axle):
        stream = rec.imu_streams[f'/vehicle/{name}/imu']
        # the same stamps as the estimated stream, and each axle's own values
        np.testing.assert_array_equal(stream.t_ns, rec.imu_t_ns)
        np.testing.assert_array_equal(stream.f_m_s2[:, 2], rec.imu_z + k + 1.0)


def test_bad_accelerometer_name_to_record_is_refused():
    from modeshape_estimator.errors import ConfigError
    with pytest.raises(ConfigError, match="record_accelerometers=.*'front axle'"):
        node_mod.EstimatorNodeConfig(record_accelerometers=('front axle',))


def test_crash_while_writing_leaves_no_file_under_the_final_name(live, tmp_path, monkeypatch):
    def crash(result, path):
        Path(path).write_bytes(b'\x89PNG half')
        raise OSError(errno.EIO, 'Input/output error')
    monkeypatch.setattr('modeshape_estimator.plots.plot_shapes', crash)
    n = live([Parameter('output_dir', value=str(tmp_path / 'out'))])
    n.send(*synthetic_drive())
    status = n.settle(1)
    folder = tmp_path / 'out' / 'passage_000'
    names = sorted(p.name for p in folder.iterdir())
    assert names == ['input_bag', 'result.json', 'spectrum.png']     # no half shapes.png
    assert status.level == DiagnosticStatus.ERROR and 'shapes.png not written' in \
        status.message
    assert len(n.results) == 1


def test_disk_full_is_reported_and_estimation_goes_on(live, tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, 'No space left on device')
    monkeypatch.setattr(node_mod.drive_bag, 'record_passage', full)
    out = tmp_path / 'out'
    n = live([Parameter('output_dir', value=str(out))])
    drive = synthetic_drive()
    n.send(*drive)
    status = n.settle(1)
    assert status.level == DiagnosticStatus.ERROR
    assert 'input bag not written' in status.message and 'No space left' in status.message
    assert len(n.results) == 1        # published all the same
    # the next passage's folder cannot even be made (a file blocks it): still published
    (out / 'passage_001').write_text('')
    n.send(*shifted(drive, 1))
    status = n.settle(2)
    assert len(n.results) == 2 and 'passage_001' in values(status)['output_error']


@pytest.mark.parametrize('name, value, words', [
    ('bridge_length_m', 0.0, ['bridge_length_m', '0.0', '0.001']),
    ('modes', 0, ['modes', '[1, 20]']),
    ('passage.max_gap_s', -1.0, ['passage.max_gap_s', '-1.0', '3600']),
])
def test_out_of_range_parameters_are_rejected_at_start_up_and_at_runtime(live, name, value,
                                                                         words):
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(ConfigError) as err:
            node_mod.ModeShapeEstimatorNode(context=context,
                                            parameter_overrides=[Parameter(name, value=value)])
        assert all(w in str(err.value) for w in words), str(err.value)
    finally:
        rclpy.try_shutdown(context=context)
    n = live()
    (res,) = n.node.set_parameters([Parameter(name, value=value)])
    assert not res.successful and name.split('.')[-1] in res.reason
    assert n.node.get_parameter(name).value != value


def test_pass_band_above_nyquist_set_at_runtime_is_reported_per_passage(live):
    n = live()
    (res,) = n.node.set_parameters([Parameter('max_frequency_hz', value=600.0)])
    assert res.successful           # the sample rate is only known from the data
    drive = synthetic_drive()
    n.send(*drive)
    status = n.settle(1)
    assert status.level == DiagnosticStatus.ERROR
    assert 'max_frequency_hz=600.0 Hz is not below the Nyquist frequency 500 Hz' in \
        status.message and 'allowed (0, 500)' in status.message
    (res,) = n.node.set_parameters([Parameter('max_frequency_hz', value=0.0)])
    n.send(*shifted(drive, 1))
    n.settle(2)
    assert len(n.results) == 1


def test_a_replay_mid_passage_starts_a_new_stream_with_one_warning(live):
    drive = synthetic_drive()
    t, f, ot, ox, ov = drive
    mid = ot[np.searchsorted(ox, 15.0)]          # the first play stops at mid-span
    n = live()
    n.send(t[t < mid], f[t < mid], ot[ot < mid], ox[ot < mid], ov[ot < mid])
    n.send(*drive)                               # the bag is played again from its start
    status = n.settle(1)
    d = values(status)
    assert d['stream_restarts'] == '1' and d['passages_complete'] == '1'
    assert len(n.results) == 1                   # the cut-off play is never estimated
    p = n.results[0]['passage']
    # the whole replayed crossing: L / v * fs + 1 samples, entry 2.5 s after the start
    assert p['samples'] == 15001 and p['start_stamp_ns'] == t[0] + 2_500_000_000
    assert np.allclose([m['frequency_hz'] for m in n.results[0]['modes']], FREQS, rtol=2e-3)
    # the first play's passage was closed as partial (a warning, not an error)
    assert status.level == DiagnosticStatus.WARN


def test_a_tilted_imu_live_gives_the_upright_result(live):
    drive = synthetic_drive()
    t, f, ot, ox, ov = drive
    a = np.radians(30.0)
    rolled = np.column_stack([np.zeros_like(f), -np.sin(a) * f, np.cos(a) * f])
    up, tilted = live(), live()
    up.send(*drive)
    tilted.send(t, rolled, ot, ox, ov)
    up.settle(1)
    tilted.settle(1)
    (r_up,), (r_tilt,) = up.results, tilted.results
    assert r_up['passage']['tilt_deg'] == pytest.approx(0.0, abs=1e-9)
    assert r_tilt['passage']['tilt_deg'] == pytest.approx(30.0, abs=0.1)
    for m_up, m_tilt in zip(r_up['modes'], r_tilt['modes']):
        assert m_tilt['frequency_hz'] == pytest.approx(m_up['frequency_hz'], rel=1e-9)
        np.testing.assert_allclose(m_tilt['shape'], m_up['shape'], atol=1e-9)


def test_a_slow_estimator_estimates_or_reports_every_passage(live, monkeypatch):
    import threading
    gate = threading.Event()
    real_estimate = node_mod.estimate

    def slow_estimate(*args, **kwargs):
        assert gate.wait(60.0)           # an estimate slower than the passages arrive
        return real_estimate(*args, **kwargs)
    monkeypatch.setattr(node_mod, 'estimate', slow_estimate)
    drive = synthetic_drive()
    n = live([Parameter('backpressure', value=False)])     # a source that cannot wait
    w = n.node._worker
    w._max_queued = 1                    # one passage may wait behind the running one
    for k in range(4):                   # four crossings arrive while the first is estimated
        n.send(*shifted(drive, k))
    assert w.reported == 2               # the third and fourth: reported at once
    n.node._publish_diagnostics()
    d = values(n.diagnostics[-1])
    assert n.diagnostics[-1].level == DiagnosticStatus.WARN
    assert 'passage 3: not estimated' in d['last_warning'] and 'cannot keep up' in \
        d['last_warning']
    assert d['passages_not_estimated'] == '2' and d['passages_queued'] == '1'
    gate.set()
    deadline = time.monotonic() + 60.0
    while w.processed + w.reported < 4:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    n.node._publish_diagnostics()
    status = n.diagnostics[-1]
    d = values(status)
    assert d['passages_complete'] == '4' and len(n.results) == 2
    assert d['passages_estimated'] == '2' and d['passages_not_estimated'] == '2'
    assert [r['passage']['id'] for r in n.results] == [0, 1]


def test_with_backpressure_a_full_worker_queue_makes_the_feed_wait(live, monkeypatch):
    import threading
    gate = threading.Event()
    real_estimate = node_mod.estimate

    def slow_estimate(*args, **kwargs):
        assert gate.wait(60.0)
        return real_estimate(*args, **kwargs)
    monkeypatch.setattr(node_mod, 'estimate', slow_estimate)
    drive = synthetic_drive()
    n = live()                           # backpressure: the default
    w = n.node._worker
    w._max_queued = 1
    n.send(*shifted(drive, 0))           # runs (held by the gate)
    n.send(*shifted(drive, 1))           # waits in the queue
    timer = threading.Timer(0.5, gate.set)
    timer.start()
    try:
        n.send(*shifted(drive, 2))       # the feed waits for a place instead of reporting
        n.send(*shifted(drive, 3))
    finally:
        timer.cancel()
        gate.set()
    d = values(n.settle(4, timeout_s=60.0))
    assert w.reported == 0 and d['passages_not_estimated'] == '0'
    assert [r['passage']['id'] for r in n.results] == [0, 1, 2, 3]
    # how far behind: the node's (system) clock minus the newest stamp it took
    newest_s = shifted(drive, 3)[0][-1] * 1e-9
    assert float(d['input_lag_s']) == pytest.approx(time.time() - newest_s, abs=60.0)


def test_a_one_axis_imu_without_horizontal_axes_is_estimated(live):
    t, f, ot, ox, ov = synthetic_drive()
    nan_xy = np.column_stack([np.full_like(f, np.nan), np.full_like(f, np.nan), f])
    n = live()
    n.send(t, nan_xy, ot, ox, ov)
    n.settle(1)
    assert len(n.results) == 1 and n.results[0]['passage']['tilt_deg'] == 0.0
    assert np.allclose([m['frequency_hz'] for m in n.results[0]['modes']], FREQS, rtol=2e-3)
