"""
The estimator node with a two-axle ``vehicle``: the same estimate as ``replay``, or a fall-back.

The node runs in-process (``test_robust_node.LiveNode``: messages handed to its raw
callbacks as the CDR bytes DDS delivers). The drive is the 12 t truck at 8 m/s on the
paper's bridge (``truck_8ms``), ideal sensors, every accelerometer simulated. Truth: the
offline route of ``replay`` (``extract_passages`` on the first body accelerometer's stream
and :func:`~modeshape_estimator.vehicles.from_record.passage_estimate` on the recorded
streams) gives the same result, number for number; its shapes against the FE modes have
MAC >= 0.99 and its unloaded frequencies are within 1 % of the FE ones (the targets of
``tests/test_replay_two_axle.py``). A stream missing from the passage, or one that stops,
gives the single-sensor estimate of the passage with the warning naming it, and
``/diagnostics`` names it too. A vehicle that cannot be loaded is refused at start-up with
one line.
"""
import json
import time

from bridge_sim import simulate_cli
from bridge_sim.scenario import load_scenario
from diagnostic_msgs.msg import DiagnosticStatus
from driveby_common import drive_bag as db
from driveby_common.bag.records import ImuStream
from modeshape_estimator.errors import ConfigError
from modeshape_estimator.node_config import EstimatorNodeConfig, FIT_KEYS
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate
from modeshape_estimator.reference import fe_reference, paper_mac
from modeshape_estimator.vehicles import live as live_vehicle
from modeshape_estimator.vehicles.from_record import passage_estimate
import numpy as np
import pytest
from rclpy.parameter import Parameter
import yaml

from test_robust_node import LiveNode, values

SCENARIO = 'truck_8ms'
MAIN = '/vehicle/body_front/imu'
IDLE_S = 0.2


@pytest.fixture(scope='module')
def drive():
    """The simulated truck drive: odometry and every accelerometer's stream."""
    scenario = load_scenario(SCENARIO)
    return scenario, simulate_cli.simulate_drive(scenario, simulate_cli.load_sensor('ideal'))


@pytest.fixture
def node():
    nodes = []

    def make(**params):
        p = [Parameter('vehicle', value=f'scenario:{SCENARIO}'),
             Parameter('idle_flush_s', value=IDLE_S),
             Parameter('reference', value=f'scenario:{SCENARIO}')]
        nodes.append(LiveNode(p + [Parameter(k, value=v) for k, v in params.items()]))
        return nodes[-1]
    yield make
    for n in nodes:
        n.close()


def _feed(n, d, streams):
    """Deliver the odometry, the further streams and the main one, then feed."""
    for data in db.encode_odometry(d.odom_t_ns, d.odom_x_m, d.odom_v_m_s):
        n.node._on_odom(data)
    for s in streams:
        topic = f'/vehicle/{s.name}/imu'
        if topic != MAIN:
            on_message = n.node._recorder(n.node._raw_extra[topic])
            for data in db.encode_imu(s.imu_t_ns, s.imu_f_m_s2):
                on_message(data)
    main = next(s for s in streams if s.name == 'body_front')
    for data in db.encode_imu(main.imu_t_ns, main.imu_f_m_s2):
        n.node._on_imu(data)
    n.node._feed()
    time.sleep(1.5 * IDLE_S)        # the drive has ended: the node closes the open passage
    n.node._feed()


def _three_axes(f):
    """A one-axis (vertical) stream as a bag holds it: x = y = 0."""
    f = np.asarray(f, dtype=np.float64)
    return f if f.ndim == 2 else np.column_stack((np.zeros_like(f), np.zeros_like(f), f))


def _offline(n, scenario, d, streams):
    """Return what replay computes for the same drive (the node's estimator settings)."""
    config = n.node.estimator_config
    main = next(s for s in d.streams if s.name == 'body_front')
    (passage,) = extract_passages(main.imu_t_ns, _three_axes(main.imu_f_m_s2), d.odom_t_ns,
                                  d.odom_x_m,
                                  d.odom_v_m_s, bridge_length_m=30.0, config=config.passage,
                                  source='live')
    t0, t1 = passage.t0_ns, passage.t0_ns + int(round(
        (passage.accel_m_s2.size - 1) / passage.fs_hz * 1e9))
    record = {}
    for s in streams:        # the passage's window of each stream, as the node records it
        keep = (s.imu_t_ns >= t0) & (s.imu_t_ns <= t1)
        topic = f'/vehicle/{s.name}/imu'
        record[topic] = ImuStream(topic, s.imu_t_ns[keep], _three_axes(s.imu_f_m_s2)[keep],
                                  '', s.imu_t_ns[keep])
    reference = fe_reference(scenario, config.modes)
    return passage, passage_estimate(passage, record, n.node.vehicle, config, reference)


def test_live_two_axle_estimate_equals_replay_and_the_fe_modes(node, drive):
    scenario, d = drive
    n = node()
    assert n.node._imu_sub.topic_name == MAIN      # cut on the first body accelerometer
    _feed(n, d, d.streams)
    status = n.settle(1, timeout_s=120.0)
    (got,) = n.results
    _, want = _offline(n, scenario, d, d.streams)
    assert got == json.loads(want.to_json())
    fe = fe_reference(scenario, 3)
    assert [m['mode'] for m in got['modes']] == [1, 2, 3]
    for m in got['modes']:
        truth = fe.shapes_at(np.asarray(m['positions_m']))[m['mode'] - 1]
        assert paper_mac(np.asarray(m['shape']), truth) >= 0.99
        assert abs(m['unloaded_frequency_hz'] / fe.frequency_hz(m['mode']) - 1.0) < 0.01
    # /diagnostics: which estimate, and each mode's trust and fit figures
    v = values(status)
    assert v['two_axle_estimate'] == 'model (4 accelerometers)'
    assert v['two_axle_missing_streams'] == ''
    for m in got['modes']:
        k = m['mode']
        assert v[f'mode{k}_trusted'] == str(m['trusted'])
        assert v[f'mode{k}_trust_reason'] == m['trust']['reason']
        assert float(v[f'mode{k}_unloaded_frequency_hz']) == pytest.approx(
            m['unloaded_frequency_hz'], abs=1e-4)
        for key, name in FIT_KEYS:      # every figure of the fit's trust, as in result.json
            assert key in m['trust'], key
            want = m['trust'][key]
            got_value = v[f'mode{k}_{name}']
            if want is None:
                assert got_value == '', name
            else:
                assert float(got_value) == pytest.approx(want, rel=1e-3, abs=1e-12), name
        assert float(v[f'mode{k}_snr_db']) == pytest.approx(m['trust']['snr_db'], abs=0.051)
        assert m['trusted'] is True
    assert status.level != DiagnosticStatus.ERROR
    # memory stays bounded: off the bridge each stream keeps the longest margin plus 1 s
    keep = (n.node.estimator_config.passage.max_margin_s + 1.0) * got['passage']['sample_rate_hz']
    logs = [n.node._raw_imu, *n.node._raw_extra.values()]
    assert len(logs) == 4 and all(0 < len(log) <= keep + 1 for log in logs)


def test_missing_stream_falls_back_and_is_named(node, drive):
    scenario, d = drive
    n = node()
    kept = [s for s in d.streams if s.name != 'axle_rear']
    _feed(n, d, kept)
    status = n.settle(1, timeout_s=120.0)
    (got,) = n.results
    passage, _ = _offline(n, scenario, d, kept)
    alone = estimate(passage, n.node.estimator_config, fe_reference(scenario, 3)).to_dict()
    assert got['modes'] == json.loads(json.dumps(alone['modes']))
    assert '/vehicle/axle_rear/imu' in got['warnings'][-1]
    assert got['warnings'][-1].endswith('single-sensor estimate')
    v = values(status)
    assert v['two_axle_missing_streams'] == '/vehicle/axle_rear/imu'
    assert v['two_axle_estimate'].startswith('single-sensor: ')
    assert '/vehicle/axle_rear/imu' in v['two_axle_estimate']
    assert status.level == DiagnosticStatus.WARN and 'axle_rear' in status.message


def test_stream_that_stops_falls_back_naming_it(node, drive):
    scenario, d = drive
    n = node()
    rear = d.streams[3]
    half = rear.imu_t_ns.size // 2
    cut = rear._replace(imu_t_ns=rear.imu_t_ns[:half], imu_f_m_s2=rear.imu_f_m_s2[:half])
    _feed(n, d, d.streams[:3] + (cut,))
    status = n.settle(1, timeout_s=120.0)
    v = values(status)
    assert v['two_axle_missing_streams'] == ''
    assert v['two_axle_estimate'].startswith('single-sensor: two-axle estimate failed')
    assert '/vehicle/axle_rear/imu leaves' in v['two_axle_estimate']


def test_remapped_imu_topic_is_the_one_cut_on(drive):
    setup, _ = live_vehicle.live_vehicle(f'scenario:{SCENARIO}', error_cls=ConfigError)
    assert live_vehicle.main_topic(setup, '/vehicle/imu') == MAIN
    assert live_vehicle.main_topic(setup, '/vehicle/axle_front/imu') == \
        '/vehicle/axle_front/imu'
    only_axles = setup._replace(sensors=tuple(s for s in setup.sensors if s.mount == 'axle'))
    assert live_vehicle.main_topic(only_axles, '/vehicle/imu') == '/vehicle/axle_front/imu'


def test_raw_windows_decode_to_the_streams_sent(drive):
    _, d = drive
    s = d.streams[1]
    datas = db.encode_imu(s.imu_t_ns[:50], s.imu_f_m_s2[:50])
    got = live_vehicle.imu_streams({'/a': list(zip(range(50), datas)), '/b': []})
    assert set(got) == {'/a'}
    np.testing.assert_array_equal(got['/a'].t_ns, s.imu_t_ns[:50])
    np.testing.assert_array_equal(got['/a'].f_m_s2, _three_axes(s.imu_f_m_s2[:50]))
    np.testing.assert_array_equal(got['/a'].log_t_ns, np.arange(50))


def test_a_vehicle_that_is_not_two_axle_keeps_the_single_sensor(node):
    n = node(vehicle='scenario:paper_2ms')
    assert n.node.vehicle is None and n.node._imu_sub.topic_name == '/vehicle/imu'
    assert 'not a two-axle vehicle' in n.node._last_warning


@pytest.mark.parametrize('spec, says', [
    ('/no/such/vehicle.yaml', 'No such file'),
    ('scenario:no_such_truck', 'no_such_truck'),
    ('model: rocket', 'not a known vehicle model'),
    ('[1, 2]', 'expected a mapping')])
def test_a_bad_vehicle_is_one_line(tmp_path, spec, says):
    if not spec.startswith(('/', 'scenario:')):
        (tmp_path / 'v.yaml').write_text(spec)
        spec = str(tmp_path / 'v.yaml')
    with pytest.raises(ConfigError) as err:
        live_vehicle.live_vehicle(spec, error_cls=ConfigError)
    text = str(err.value)
    assert says in text and text.startswith(f'vehicle={spec!r}') and '\n' not in text


@pytest.mark.parametrize('spec', ['scenario:', ' truck.yaml'])
def test_a_malformed_vehicle_value_is_refused(spec):
    with pytest.raises(ConfigError, match='vehicle=.*must be empty, a YAML file or scenario'):
        EstimatorNodeConfig(vehicle=spec)


def test_a_vehicle_file_is_read_as_by_replay(tmp_path):
    truck = load_scenario(SCENARIO)
    whole, block = tmp_path / 'truck.yaml', tmp_path / 'block.yaml'
    whole.write_text(truck.to_yaml())
    block.write_text(yaml.safe_dump({'vehicle': yaml.safe_load(truck.to_yaml())['vehicle']}))
    topics = tuple(f'/vehicle/{a.name}/imu' for a in truck.vehicle.accelerometers)
    for file in (whole, block):
        setup, note = live_vehicle.live_vehicle(str(file), error_cls=ConfigError)
        assert note is None and setup.topics == topics
        assert setup.gravity_m_s2 == truck.gravity_m_s2     # 9.81 without a scenario
