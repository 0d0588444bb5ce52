"""``simulate``: the bag equals the offline core and the nodes' messages, byte for byte."""
import io
from pathlib import Path
import subprocess
import sys

from bridge_sim import simulate_cli
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from driveby_common import drive_bag as db
from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig
from vehicle_sensor.position import PositionConfig, PositionSensor
import yaml

ROOT = Path(__file__).resolve().parents[1]
SIMULATE = ROOT / 'ros2_ws/install/bridge_sim/lib/bridge_sim/simulate'
SHORT = {'approach_m': 1.0, 'exit_m': 1.0, 'speed_m_s': 8.0}   # 32 m at 8 m/s: 4001 steps


@pytest.fixture(scope='module')
def short_scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp('scen') / 'short.yaml'
    sc = load_scenario('paper_2ms', **SHORT, name='short')
    path.write_text(sc.to_yaml())
    return path, sc


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    code = simulate_cli.main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def _raw(path):
    msgs = {}
    with Reader(path) as reader:
        for conn, t, data in reader.messages():
            msgs.setdefault(conn.topic, []).append((t, bytes(data)))
    return msgs


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory, short_scenario):
    scen_path, _ = short_scenario
    out = tmp_path_factory.mktemp('bags') / 'short'
    code, _, err = _run(['--scenario', scen_path, '--seed', 7, '--clock', '--out', out])
    assert code == 0, err
    return out


def test_bag_equals_offline_core_and_sensor_models(short_bag, short_scenario):
    _, scenario = short_scenario
    scenario = load_scenario(scenario, seed=7)
    res = simulate(scenario)
    t_ns = 10**9 + np.round(res.time_s * 1e9).astype(np.int64)
    truth = db.read_drive(short_bag, imu_topic='/bridge_sim/imu', odom_topic='/bridge_sim/odom')
    np.testing.assert_array_equal(truth.imu_t_ns, t_ns)
    np.testing.assert_array_equal(truth.imu_z, res.body_acc_m_s2[:, 0] + res.gravity_m_s2)
    np.testing.assert_array_equal(truth.odom_t_ns, t_ns[::10])           # 100 Hz
    np.testing.assert_array_equal(truth.odom_x_m, res.chainage_m[::10, 0])
    np.testing.assert_array_equal(truth.odom_v_m_s, res.speed_m_s[::10])
    # ... and what bridge_sim_node publishes for the same result
    from bridge_sim.node import pass_stream
    stream = pass_stream(res, t0_ns=10**9, odom_rate_hz=100.0, clock_rate_hz=100.0,
                         length_m=scenario.bridge.length_m)
    np.testing.assert_array_equal(truth.imu_t_ns, stream.t_ns)
    np.testing.assert_array_equal(truth.imu_z, stream.specific_force_m_s2)
    np.testing.assert_array_equal(truth.odom_x_m, stream.chainage_m[::stream.odom_every])
    # the sensors, fed in uneven chunks as a node receives them, give the same samples
    rng = np.random.default_rng(1)
    accel = Accelerometer(AccelerometerConfig(), 1000.0, seed=7)
    cuts = np.sort(rng.choice(np.arange(1, t_ns.size), 40, replace=False))
    outs = [accel.process(t, f) for t, f in zip(np.split(t_ns, cuts),
                                                np.split(truth.imu_z, cuts))]
    rec = db.read_drive(short_bag)
    np.testing.assert_array_equal(rec.imu_t_ns, np.concatenate([o[0] for o in outs]))
    np.testing.assert_array_equal(rec.imu_z, np.concatenate([o[1] for o in outs]))
    assert np.std(rec.imu_z - truth.imu_z) > 1e-5, 'the default sensor is not ideal'
    pos = PositionSensor(PositionConfig(), seed=7)
    to, xo, vo = pos.process(truth.odom_t_ns, truth.odom_x_m, truth.odom_v_m_s)
    np.testing.assert_array_equal(rec.odom_t_ns, to)
    np.testing.assert_array_equal(rec.odom_x_m, xo)
    np.testing.assert_array_equal(rec.odom_v_m_s, vo)
    # the scenario travels with the bag and rebuilds the same run
    assert load_scenario_from_text(rec.scenario_yaml) == scenario
    meta = yaml.safe_load((short_bag / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['custom_data']['generator'].startswith(
        'simulate --scenario')


def load_scenario_from_text(text):
    from bridge_sim.scenario import Scenario
    return Scenario.from_yaml(text)


def _mask_padding(raw, msgtype):
    def u32(off):
        return int.from_bytes(raw[off:off + 4], 'little')

    keep = np.ones(len(raw), bool)
    end = 12 + u32(12)
    if msgtype == db.ODOM_TYPE:
        child = -(-end // 4) * 4
        keep[4 + end:4 + child] = False
        end = child + 4 + u32(4 + child)
    keep[4 + end:4 + -(-end // 8) * 8] = False
    return np.frombuffer(raw, np.uint8)[keep]


def test_messages_are_byte_identical_to_what_the_nodes_publish(short_bag):
    """rclpy serialize_message of the nodes' ros_convert messages (CDR padding excluded)."""
    from rclpy.serialization import serialize_message
    from driveby_ros import convert as ros_convert
    raw = _raw(short_bag)
    truth = db.read_drive(short_bag, imu_topic='/bridge_sim/imu', odom_topic='/bridge_sim/odom')
    rec = db.read_drive(short_bag)
    acc_var = AccelerometerConfig().measurement_variance_m2_s4
    pos_cfg = PositionConfig()
    checks = [
        ('/vehicle/imu', db.IMU_TYPE, lambda i: ros_convert.imu_msg(
            int(rec.imu_t_ns[i]), float(rec.imu_z[i]), 'vehicle_imu', acc_var)),
        ('/vehicle/odom', db.ODOM_TYPE, lambda i: ros_convert.odom_msg(
            int(rec.odom_t_ns[i]), float(rec.odom_x_m[i]), float(rec.odom_v_m_s[i]),
            'bridge', 'vehicle', pos_cfg.noise_m ** 2, pos_cfg.speed_noise_m_s ** 2)),
        ('/bridge_sim/imu', db.IMU_TYPE, lambda i: ros_convert.imu_msg(
            int(truth.imu_t_ns[i]), float(truth.imu_z[i]), 'vehicle_imu')),
        ('/bridge_sim/odom', db.ODOM_TYPE, lambda i: ros_convert.odom_msg(
            int(truth.odom_t_ns[i]), float(truth.odom_x_m[i]), float(truth.odom_v_m_s[i]),
            'bridge', 'vehicle')),
    ]
    for topic, msgtype, build in checks:
        stored = raw[topic]
        for i in sorted({0, 1, 2, len(stored) // 2, len(stored) - 1}):
            theirs = serialize_message(build(i))
            ours = stored[i][1]
            assert len(ours) == len(theirs), topic
            np.testing.assert_array_equal(_mask_padding(ours, msgtype),
                                          _mask_padding(theirs, msgtype), err_msg=topic)
            assert stored[i][0] == (rec.imu_t_ns if topic == '/vehicle/imu' else
                                    rec.odom_t_ns if topic == '/vehicle/odom' else
                                    truth.imu_t_ns if topic == '/bridge_sim/imu' else
                                    truth.odom_t_ns)[i], 'bag time = header stamp'
    clock = [t for t, _ in raw['/clock']]
    assert clock[0] == truth.imu_t_ns[0] and clock[-1] == truth.imu_t_ns[-1]
    assert [d for _, d in raw['/clock']] == [
        serialize_message(ros_convert.clock_msg(t)) for t in clock]


def test_passes_follow_each_other_and_sqlite3(tmp_path, short_scenario):
    scen_path, scenario = short_scenario
    out = tmp_path / 'two'
    code, _, err = _run(['--scenario', scen_path, '--passes', 2, '--sensor', 'ideal',
                         '--storage', 'sqlite3', '--no-truth', '--out', out])
    assert code == 0, err
    assert 'pass 2/2' in err
    rec = db.read_drive(out)
    assert rec.storage == 'sqlite3'
    assert set(rec.topic_names) == {'/vehicle/imu', '/vehicle/odom', '/bridge_sim/scenario'}
    n = simulate(scenario).time_s.size
    assert rec.imu_t_ns.size == 2 * n
    np.testing.assert_array_equal(np.diff(rec.imu_t_ns), 10**6)   # back to back, 1 kHz
    # ideal sensor, no redraw: the second crossing repeats the first exactly
    np.testing.assert_array_equal(rec.imu_z[:n], rec.imu_z[n:])
    assert rec.odom_x_m.min() < 0 and rec.odom_x_m.max() > 30


def test_sensor_file_in_node_parameter_format(tmp_path, short_scenario):
    scen_path, _ = short_scenario
    params = tmp_path / 'sensor.yaml'
    params.write_text(yaml.safe_dump({'/vehicle_sensor_node': {'ros__parameters': {
        'seed': 3, 'qos_depth': 10,
        'accelerometer': {'output_rate_hz': 500.0, 'noise_density_ug_rthz': 0.0,
                          'bias_ug': 0.0, 'bias_walk_ug_rts': 0.0,
                          'scale_factor_error': 0.0, 'resolution_bits': 0},
        'position': {'ideal': True, 'rate_hz': 25.0}}}}))
    out = tmp_path / 'b'
    code, _, err = _run(['--scenario', scen_path, '--sensor', params, '--out', out])
    assert code == 0, err
    rec = db.read_drive(out)
    np.testing.assert_array_equal(np.diff(rec.imu_t_ns), 2 * 10**6)     # 500 Hz
    np.testing.assert_array_equal(np.diff(rec.odom_t_ns), 4 * 10**7)    # 25 Hz
    truth = db.read_drive(out, imu_topic='/bridge_sim/imu')
    # noise-free sensor: the decimated, low-passed truth (anti-alias at 125 Hz) stays close
    np.testing.assert_allclose(rec.imu_z, truth.imu_z[::2], atol=0.05)


@pytest.mark.parametrize('argv, reason', [
    (['--scenario', 'no_such_scenario', '--out', '{tmp}/x'], 'neither a named scenario'),
    (['--scenario', 'paper_2ms'], 'give --out DIR'),
    (['--scenario', 'paper_2ms', '--passes', '0', '--out', '{tmp}/x'], '--passes=0'),
    (['--scenario', 'paper_2ms', '--sensor', '{tmp}/none.yaml', '--out', '{tmp}/x'],
     'no such file'),
    (['--scenario', 'paper_2ms', '--out', '{tmp}'], 'exists already'),
    (['--scenario', 'paper_2ms', '--speed', '-2', '--out', '{tmp}/x'], 'speed_m_s'),
])
def test_errors_are_one_line_with_nonzero_exit(tmp_path, argv, reason):
    code, out, err = _run([a.format(tmp=tmp_path) for a in argv])
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('simulate: error: ') and reason in lines[0]
    assert not (tmp_path / 'x').exists()


def test_executable_lists_scenarios_and_has_help():
    if not SIMULATE.exists():
        pytest.fail(f'{SIMULATE} is not built; run make build')
    proc = subprocess.run([sys.executable, str(SIMULATE), '--list'], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0
    names = [line.split()[0] for line in proc.stdout.splitlines()]
    assert names == sorted(load_scenario_names())
    proc = subprocess.run([sys.executable, str(SIMULATE), '--help'], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and '--roughness' in proc.stdout and '--storage' in proc.stdout


def load_scenario_names():
    from bridge_sim.scenario import list_scenarios
    return list_scenarios()


def test_redraw_per_pass_gives_new_roughness_each_crossing(tmp_path):
    scen = tmp_path / 'rough.yaml'
    scen.write_text(load_scenario('paper_rough_a', approach_m=12.0, exit_m=1.0,
                                  speed_m_s=8.0, name='rough_short').to_yaml())
    for flag, same in (([], True), (['--redraw-per-pass'], False)):
        out = tmp_path / f'bag{len(flag)}'
        code, _, err = _run(['--scenario', scen, '--passes', 2, '--sensor', 'ideal',
                             '--no-truth', '--out', out, *flag])
        assert code == 0, err
        rec = db.read_drive(out)
        half = rec.imu_z.size // 2
        assert np.array_equal(rec.imu_z[:half], rec.imu_z[half:]) == same
        second = load_scenario(scen, redraw_per_pass=not same)
        np.testing.assert_array_equal(
            rec.imu_z[half:], simulate(second, pass_index=0 if same else 1).specific_force_m_s2)


def test_every_accelerometer_stream_is_written_with_its_own_seed(tmp_path, monkeypatch):
    """A two-sensor result (the simulator's ``sensors``): one topic pair per accelerometer."""
    from types import SimpleNamespace
    import bridge_sim.simulation as simulation
    from bridge_sim.pass_stream import SensorTrace
    scenario = load_scenario('paper_2ms', **SHORT)
    n = 1200
    time_s = np.arange(n) * scenario.dt_s
    chain = np.stack((8.0 * time_s - 1.0, 8.0 * time_s - 4.0), axis=1)
    forces = (9.81 + np.sin(7.0 * time_s), 9.81 + 0.5 * np.cos(3.0 * time_s))
    res = SimpleNamespace(time_s=time_s, chainage_m=chain, speed_m_s=np.full(n, 8.0),
                          specific_force_m_s2=forces[0],
                          sensors=(SensorTrace('front', 'body', chain[:, 0], forces[0]),
                                   SensorTrace('rear', 'body', chain[:, 1], forces[1])))
    monkeypatch.setattr(simulation, 'simulate', lambda sc, pass_index=0: res)
    sensor = simulate_cli.load_sensor(None, seed=3)
    drive = simulate_cli.simulate_drive(scenario, sensor)
    out = simulate_cli.write_drive(tmp_path / 'two', drive, scenario.to_yaml(), sensor)
    t_ns = 10**9 + np.round(time_s * 1e9).astype(np.int64)
    for k, name in enumerate(('front', 'rear')):
        truth = db.read_drive(out, imu_topic=f'/bridge_sim/{name}/imu',
                              odom_topic='/bridge_sim/odom')
        np.testing.assert_array_equal(truth.imu_t_ns, t_ns)
        np.testing.assert_array_equal(truth.imu_z, forces[k])
        rec = db.read_drive(out, imu_topic=f'/vehicle/{name}/imu')
        t_exp, f_exp = Accelerometer(AccelerometerConfig(), 1000.0, seed=3 + k).process(
            t_ns, forces[k])
        np.testing.assert_array_equal(rec.imu_t_ns, t_exp)
        np.testing.assert_array_equal(rec.imu_z, f_exp)
    np.testing.assert_array_equal(truth.odom_x_m, chain[::10, 0])      # the front axle
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu
    msgs = _raw(out)
    assert '/vehicle/imu' not in msgs and '/bridge_sim/imu' not in msgs
    assert '/bridge_sim/scenario' in msgs
    for topic, frame in (('/vehicle/front/imu', 'front'), ('/bridge_sim/rear/imu', 'rear')):
        assert deserialize_message(msgs[topic][0][1], Imu).header.frame_id == frame
