"""``replay``: recorded passages give the core's result; unusable bags fail in one line."""
import io
import json
from pathlib import Path
import subprocess
import sys

from bridge_sim import simulate_cli
from bridge_sim.scenario import load_scenario
from modeshape_estimator import replay_cli
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference, simply_supported_reference
from modeshape_estimator.result import EstimationResult
import numpy as np
import pytest
from driveby_common import drive_bag as db

ROOT = Path(__file__).resolve().parents[1]
REPLAY = ROOT / 'ros2_ws/install/modeshape_estimator/lib/modeshape_estimator/replay'


def _replay(argv):
    out, err = io.StringIO(), io.StringIO()
    code = replay_cli.main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope='module')
def drive(tmp_path_factory):
    """The paper's bridge crossed at 8 m/s by the default sensor, as arrays and as a bag."""
    tmp = tmp_path_factory.mktemp('drive')
    scenario = load_scenario('paper_8ms')
    sensor = simulate_cli.load_sensor(None)
    arrays = simulate_cli.simulate_drive(scenario, sensor)
    bag = simulate_cli.write_drive(tmp / 'sim', arrays, scenario.to_yaml(), sensor)
    return scenario, sensor, arrays, bag


def _three_axes(f_z):
    """The sensor's three axes as a bag holds them (x, y zero): replay finds vertical from g."""
    return np.column_stack([np.zeros_like(f_z), np.zeros_like(f_z), f_z])


def test_recorded_passage_replays_to_the_estimate_of_the_same_passage(drive, tmp_path):
    """Node path: messages as received (rclpy bytes) -> record_passage -> replay == estimate."""
    from rclpy.serialization import serialize_message
    from driveby_ros import convert as ros_convert
    scenario, sensor, a, _ = drive
    var = sensor.accelerometer.measurement_variance_m2_s4
    imu_raw = [(int(t) + 40_000, serialize_message(ros_convert.imu_msg(int(t), float(f),
                                                                       'vehicle_imu', var)))
               for t, f in zip(a.imu_t_ns, a.imu_f_m_s2)]
    odom_raw = [(int(t) + 40_000, serialize_message(ros_convert.odom_msg(
        int(t), float(x), float(v), 'bridge', 'vehicle', a.position_var, a.speed_var)))
        for t, x, v in zip(a.odom_t_ns, a.odom_x_m, a.odom_v_m_s)]
    bag = db.record_passage(tmp_path / 'input_bag', imu_raw, odom_raw)
    code, out, err = _replay([bag, '--bridge-length', 30, '--reference', 'simply_supported',
                              '--json', tmp_path / 'r.json'])
    assert code == 0, err
    got = EstimationResult.from_json((tmp_path / 'r.json').read_text())
    config = EstimatorConfig(bridge_length_m=30.0)
    passages = extract_passages(a.imu_t_ns, _three_axes(a.imu_f_m_s2), a.odom_t_ns, a.odom_x_m,
                                a.odom_v_m_s, bridge_length_m=30.0, config=config.passage,
                                source=str(bag))
    assert len(passages) == 1 and passages[0].ok
    want = estimate(passages[0], config, simply_supported_reference(30.0, config.modes))
    assert got.to_dict() == json.loads(want.to_json())
    # the table shows each mode's frequency and both accuracy measures
    for m in want.modes:
        assert f'{m.frequency_hz:.4f}' in out and f'{m.mac:.4f}' in out
        assert f'{m.paper_mac:.4f}' in out


def test_simulated_bag_needs_no_flags(drive, tmp_path):
    scenario, _, a, bag = drive
    code, out, err = _replay([bag, '--json', tmp_path / 'r.json'])
    assert code == 0, err
    got = EstimationResult.from_json((tmp_path / 'r.json').read_text())
    assert got.passage.bridge_length_m == scenario.bridge.length_m
    config = EstimatorConfig(bridge_length_m=scenario.bridge.length_m)
    passage = extract_passages(a.imu_t_ns, _three_axes(a.imu_f_m_s2), a.odom_t_ns, a.odom_x_m,
                               a.odom_v_m_s, bridge_length_m=30.0, source=str(bag))[0]
    want = estimate(passage, config, fe_reference(scenario, config.modes))
    assert got.to_dict() == json.loads(want.to_json())
    assert 'FE modes of scenario paper_8ms' in out
    # sqlite3 storage of the same drive gives the same result
    sql = tmp_path / 'sql'
    simulate_cli.write_drive(sql, a, scenario.to_yaml(), simulate_cli.load_sensor(None),
                             storage='sqlite3')
    code, out2, err = _replay([sql, '--json', tmp_path / 's.json'])
    assert code == 0, err
    other = json.loads((tmp_path / 's.json').read_text())
    other['passage']['source'] = str(bag)
    assert other == got.to_dict()


def test_two_bags_and_modes_flag(drive, tmp_path):
    _, _, _, bag = drive
    code, out, err = _replay([bag, bag, '--modes', 1, '--reference', 'none',
                              '--json', tmp_path / 'r.json'])
    assert code == 0, err
    docs = json.loads((tmp_path / 'r.json').read_text())
    assert isinstance(docs, list) and len(docs) == 2
    assert all(len(d['modes']) == 1 and d['modes'][0]['mac'] is None for d in docs)
    assert docs[0]['modes'] == docs[1]['modes']


def _assert_one_line_error(code, err, *fragments):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('replay: error: '), err
    for f in fragments:
        assert f in lines[0]


def test_unusable_bags_exit_nonzero_with_one_line(drive, tmp_path):
    _, _, a, bag = drive
    _assert_one_line_error(*_replay([tmp_path / 'missing'])[::2], 'no such bag')
    (tmp_path / 'empty').mkdir()
    _assert_one_line_error(*_replay([tmp_path / 'empty'])[::2], 'not a rosbag2 bag')
    truncated = tmp_path / 'truncated'
    simulate_cli.write_drive(truncated, a, 'x', simulate_cli.load_sensor(None), truth=False)
    store = truncated / 'truncated.mcap'
    store.write_bytes(store.read_bytes()[:200])         # inside the first chunk
    _assert_one_line_error(*_replay([truncated])[::2], 'cannot read bag')
    no_odom = tmp_path / 'no_odom'
    with db.DriveBagWriter(no_odom) as w:
        w.write_imu(a.imu_t_ns, a.imu_f_m_s2)
    _assert_one_line_error(*_replay([no_odom, '--bridge-length', 30])[::2],
                           'no odometry on /vehicle/odom')
    _assert_one_line_error(*_replay([bag, '--imu-topic', '/imu/data'])[::2],
                           'no topic /imu/data')
    field = tmp_path / 'field'
    with db.DriveBagWriter(field) as w:
        w.write_imu(a.imu_t_ns, a.imu_f_m_s2)
        w.write_odometry(a.odom_t_ns, a.odom_x_m, a.odom_v_m_s)
    _assert_one_line_error(*_replay([field])[::2], '--bridge-length')


def test_bag_without_a_complete_crossing_exits_one(drive, tmp_path):
    _, _, a, _ = drive
    half = a.odom_x_m < 15.0          # the record ends in the middle of the bridge
    path = tmp_path / 'half'
    with db.DriveBagWriter(path) as w:
        w.write_imu(a.imu_t_ns[a.imu_t_ns <= a.odom_t_ns[half][-1]],
                    a.imu_f_m_s2[a.imu_t_ns <= a.odom_t_ns[half][-1]])
        w.write_odometry(a.odom_t_ns[half], a.odom_x_m[half], a.odom_v_m_s[half])
    code, out, err = _replay([path, '--bridge-length', 30])
    assert code == 1
    assert 'partial' in out and err.strip().startswith('replay: error: no passage')


def test_executable_prints_no_traceback(tmp_path):
    if not REPLAY.exists():
        pytest.fail(f'{REPLAY} is not built; run make build')
    bad = tmp_path / 'bad'
    bad.mkdir()
    (bad / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    proc = subprocess.run([sys.executable, str(REPLAY), str(bad)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert proc.stderr.startswith('replay: error: ')


def test_config_file_sets_estimator_parameters(drive, tmp_path):
    _, _, _, bag = drive
    cfg = tmp_path / 'est.yaml'
    cfg.write_text('modes: 2\ngrid_points: 11\n')
    code, out, err = _replay([bag, '--config', cfg, '--json', tmp_path / 'r.json'])
    assert code == 0, err
    doc = json.loads((tmp_path / 'r.json').read_text())
    assert all(len(m['positions_m']) == 11 for m in doc['modes'])
    assert len(doc['modes']) <= 2
    cfg.write_text('modes: 2\nbogus_key: 1\n')
    _assert_one_line_error(*_replay([bag, '--config', cfg])[::2], 'bogus_key')
    _assert_one_line_error(*_replay([bag, '--config', tmp_path / 'none.yaml'])[::2],
                           'none.yaml')


def test_plots_are_written_per_passage(drive, tmp_path):
    _, _, _, bag = drive
    code, _, err = _replay([bag, '--plots', tmp_path / 'one'])
    assert code == 0, err
    for name in ('shapes.png', 'spectrum.png'):
        assert (tmp_path / 'one' / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    code, _, err = _replay([bag, bag, '--plots', tmp_path / 'two'])
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / 'two').iterdir()) == ['result_000', 'result_001']


def test_combine_equals_the_many_passage_core(tmp_path):
    """replay --combine = multipass.combine_passages on the passages of the same drive."""
    from modeshape_estimator.multipass import combine_passages, MultiPassConfig
    scenario = load_scenario('paper_damped_traffic', speed_m_s=8.0, redraw_per_pass=True)
    sensor = simulate_cli.load_sensor('ideal')
    a = simulate_cli.simulate_drive(scenario, sensor, passes=6)
    bag = simulate_cli.write_drive(tmp_path / 'six', a, scenario.to_yaml(), sensor,
                                   truth=False)
    code, out, err = _replay([bag, '--combine', '--modes', 1, '--json', tmp_path / 'c.json'])
    assert code == 0, err
    got = json.loads((tmp_path / 'c.json').read_text())
    passages = extract_passages(a.imu_t_ns, a.imu_f_m_s2, a.odom_t_ns, a.odom_x_m,
                                a.odom_v_m_s, bridge_length_m=30.0, source=str(bag))
    assert len(passages) == 6 and all(p.ok for p in passages)
    want = combine_passages(passages, MultiPassConfig(modes=1),
                            fe_reference(scenario, 1)).to_dict()
    assert got == json.loads(json.dumps(want))
    assert got['n_passages'] == 6 and 'combined 6 passage(s)' in out
