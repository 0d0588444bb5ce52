"""vehicle_sensor_node: YAML, live output equal to the offline models, rate checks, shutdown."""
import os
from pathlib import Path
import signal
import subprocess
import time

import numpy as np
import pytest
import yaml

from vehicle_sensor.accelerometer import Accelerometer
from vehicle_sensor.errors import ConfigError, RateError
from vehicle_sensor.node import VehicleSensorNodeConfig
from vehicle_sensor.position import PositionSensor
from driveby_common.config import build_config, param_specs

PKG = Path(__file__).resolve().parents[1]
YAML_PATH = PKG.parent / 'driveby_bringup' / 'config' / 'vehicle_sensor.yaml'


def flatten(tree, prefix=''):
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[prefix + key] = value
    return out


def test_yaml_declares_every_parameter_with_its_default():
    data = yaml.safe_load(YAML_PATH.read_text())
    assert list(data) == ['/vehicle_sensor_node']
    values = flatten(data['/vehicle_sensor_node']['ros__parameters'])
    specs = {s.name: s for s in param_specs(VehicleSensorNodeConfig)}
    assert set(values) == set(specs)
    for name, value in values.items():
        # ROS parameters are typed: a double written as 1000 would be rejected
        kind = specs[name].kind
        if kind.endswith('[]'):
            assert isinstance(value, list), name
            value, kind = value[0], kind[:-2]
        assert type(value) is {'float': float, 'int': int, 'bool': bool,
                               'str': str}[kind], name
    assert build_config(VehicleSensorNodeConfig, values) == VehicleSensorNodeConfig()


# --- in-process graph over DDS, in a fresh context ---

FS_IN = 2000.0
OVERRIDES = {
    'seed': 7,
    'accelerometer.dropout_probability': 0.01,
    'accelerometer.dropout_burst_samples': 3,
    'position.latency_s': 0.02,
    'position.rate_hz': 40.0,
    'use_sim_time': True,                 # stamps are the sample instants: no clock needed
}


class Graph:
    """A feeder publishing simulator topics, the node under test, and a recorder."""

    def __init__(self, ctx, overrides, tag, names=('',)):
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import Imu

        from driveby_ros.qos import drive_qos as sensor_qos
        from vehicle_sensor.node import VehicleSensorNode
        from vehicle_sensor.sensor_topics import imu_topic

        imu_in = [imu_topic('/bridge_sim', n) for n in names]
        imu_out = [imu_topic('/vehicle', n) for n in names]
        names_all = imu_in + imu_out + ['/bridge_sim/odom', '/vehicle/odom']
        topics = {t: f'/{tag}{t}' for t in names_all}
        remaps = ['--ros-args'] + sum((['-r', f'{a}:={b}'] for a, b in topics.items()), [])
        qos = sensor_qos(1000)
        self.node = VehicleSensorNode(
            context=ctx, cli_args=remaps,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.node.start(qos)
        self.aux = Node('feeder_recorder', context=ctx)
        self.imu_pubs = [self.aux.create_publisher(Imu, topics[t], qos) for t in imu_in]
        self.imu_pub = self.imu_pubs[0]
        self.odom_pub = self.aux.create_publisher(Odometry, topics['/bridge_sim/odom'], qos)
        self.imu_outs = [[] for _ in names]
        self.imu_out, self.odom_out = self.imu_outs[0], []
        for topic, out in zip(imu_out, self.imu_outs):
            self.aux.create_subscription(Imu, topics[topic], out.append, qos)
        self.aux.create_subscription(Odometry, topics['/vehicle/odom'], self.odom_out.append,
                                     qos)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.aux)
        writers = [s.out.pub for s in self.node.streams] + [self.node._odom_out.pub]
        self.spin_until(lambda: all(p.get_subscription_count() == 1
                                    for p in self.imu_pubs + [self.odom_pub] + writers))

    def spin_until(self, done, timeout_s=10.0):
        deadline = time.monotonic() + timeout_s
        while not done():
            assert time.monotonic() < deadline, 'graph did not get there in time'
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.aux.destroy_node()


def feed(graph, t_ns, f, x, v, batch=50):
    from driveby_ros.convert import imu_msg, odom_msg

    for start in range(0, t_ns.size, batch):
        stop = min(start + batch, t_ns.size)
        for i in range(start, stop):
            graph.imu_pub.publish(imu_msg(int(t_ns[i]), float(f[i]), 'sim'))
            graph.odom_pub.publish(odom_msg(int(t_ns[i]), float(x[i]), float(v[i])))
        last = int(t_ns[stop - 1])
        graph.spin_until(lambda: last_imu_ns(graph.node) == last
                         and graph.node._odom_monitor.last_ns == last)


def last_imu_ns(node):
    """Newest accepted stamp of the node's (first) Imu input stream."""
    return node.streams[0].monitor.last_ns


def drive(n, rng):
    t = 10**9 + np.round(np.arange(n) * 1e9 / FS_IN).astype(np.int64)
    f = 9.81 + 0.05 * np.sin(2 * np.pi * 3.0 * t * 1e-9) + 0.01 * rng.standard_normal(n)
    v = 2.0 + 0.01 * rng.standard_normal(n)
    x = -1.0 + np.cumsum(v) / FS_IN
    return t, f, x, v


@pytest.mark.dds
def test_node_output_equals_offline_models(ros_context):
    from driveby_ros.convert import imu_arrays, odom_arrays

    rng = np.random.default_rng(42)
    t, f, x, v = drive(3000, rng)
    graph = Graph(ros_context, OVERRIDES, f'vs{os.getpid()}a')
    try:
        cfg = graph.node.config
        acc = Accelerometer(cfg.accelerometer, FS_IN, seed=7)
        t_exp, f_exp = acc.process(t, f)
        t_pos, x_pos, v_pos = PositionSensor(cfg.position, seed=7).process(t, x, v)
        feed(graph, t, f, x, v)
        graph.spin_until(lambda: len(graph.imu_out) == t_exp.size
                         and len(graph.odom_out) == t_pos.size)
        graph.executor.spin_once(timeout_sec=0.2)            # nothing more arrives
        t_got, f_got = imu_arrays(graph.imu_out)
        assert t_exp.size < 1500                              # decimated by 2, with dropouts
        assert np.array_equal(t_got, t_exp) and np.array_equal(f_got, f_exp)
        t_o, x_o, v_o = odom_arrays(graph.odom_out)
        assert np.array_equal(t_o, t_pos) and np.array_equal(x_o, x_pos)
        assert np.array_equal(v_o, v_pos)
        first = graph.imu_out[0]
        assert first.header.frame_id == 'vehicle_imu'
        assert first.linear_acceleration_covariance[8] == pytest.approx(
            cfg.accelerometer.measurement_variance_m2_s4)
        assert first.orientation.w == 1.0 and first.orientation_covariance[0] == -1.0
        assert first.angular_velocity_covariance[0] == -1.0
        odom = graph.odom_out[0]
        assert (odom.header.frame_id, odom.child_frame_id) == ('bridge', 'vehicle')
        assert odom.pose.covariance[0] == pytest.approx(cfg.position.noise_m ** 2)
        assert odom.twist.covariance[0] == pytest.approx(cfg.position.speed_noise_m_s ** 2)
        assert graph.node.gaps == 0
    finally:
        graph.close()


@pytest.mark.dds
def test_node_warns_on_gaps_and_drops_stale_stamps(ros_context):
    from driveby_ros.convert import imu_msg

    rng = np.random.default_rng(1)
    t, f, x, v = drive(400, rng)
    keep = np.ones(t.size, bool)
    keep[200:210] = False                                     # 10 samples missing
    graph = Graph(ros_context, {}, f'vs{os.getpid()}b')
    try:
        feed(graph, t[keep], f[keep], x[keep], v[keep])
        assert graph.node.gaps == 1
        n_before = graph.node.streams[0].accel._inputs
        graph.imu_pub.publish(imu_msg(int(t[5]), 9.81))      # goes backwards: dropped
        graph.imu_pub.publish(imu_msg(int(t[-1]) + 500_000, 9.81))
        seen = {}

        def processed():
            # read under the node's processing lock: the tick thread moves the stream's
            # newest stamp before the model counts the sample
            with graph.node._lock:
                seen['inputs'] = graph.node.streams[0].accel._inputs
                return last_imu_ns(graph.node) == int(t[-1]) + 500_000

        graph.spin_until(processed)
        assert seen['inputs'] == n_before + 1
        # run-time reconfiguration is checked against the measured input rate
        from rclpy.parameter import Parameter
        bad = graph.node.set_parameters([Parameter('accelerometer.output_rate_hz',
                                                   value=1500.0)])[0]
        assert not bad.successful and '2000 Hz / output rate 1500 Hz' in bad.reason
        ok = graph.node.set_parameters([Parameter('accelerometer.output_rate_hz',
                                                  value=500.0)])[0]
        assert ok.successful and graph.node.streams[0].accel.decimation == 4
    finally:
        graph.close()


@pytest.mark.dds
@pytest.mark.parametrize('overrides, error, pattern', [
    ({'input_rate_hz': 4000.0}, RateError, r'input_rate_hz=4000 Hz.*2000 Hz'),
    ({'accelerometer.output_rate_hz': 1500.0}, ConfigError, r'2000 Hz / output rate 1500'),
])
def test_node_rejects_rate_mismatch(ros_context, overrides, error, pattern):
    rng = np.random.default_rng(2)
    t, f, x, v = drive(100, rng)
    graph = Graph(ros_context, overrides, f'vs{os.getpid()}{len(overrides)}{error.__name__}')
    try:
        with pytest.raises(error, match=pattern):
            feed(graph, t, f, x, v)
    finally:
        graph.close()


# --- the installed executable ---

def executable():
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix('vehicle_sensor')) / 'lib' / 'vehicle_sensor' / (
        'vehicle_sensor_node')


def start(args):
    return subprocess.Popen([str(executable()), '--ros-args', *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=os.environ)


def wait_for_line(proc, text, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f'{text!r} not seen in {lines}')


@pytest.mark.dds
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['sigint', 'sigterm'])
def test_executable_exits_cleanly_on_signal(sig):
    # The signal comes the moment the node is up, six times over: with rclpy's own
    # handler that was when it went wrong (measured: 10 of 20 SIGINTs aborted or left a
    # KeyboardInterrupt traceback from inside destroy_node, 4 of 12 SIGTERMs an RCLError
    # on the shut-down context; none with a 0.5 s delay), so a regression shows here on
    # all but a few percent of runs.
    for _ in range(6):
        proc = start(['--params-file', str(YAML_PATH)])
        try:
            wait_for_line(proc, 'publishing /vehicle/imu at 1000 Hz')
            proc.send_signal(sig)
            out = proc.communicate(timeout=20)[0]
            assert proc.returncode == 0, out
            assert 'Traceback' not in out, out
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def run_to_exit(args, timeout_s=30):
    """Run the executable with ``args`` until it exits; return (exit code, output)."""
    proc = start(args)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out


@pytest.mark.dds
def test_executable_rejects_bad_parameter_with_exit_code_1():
    code, out = run_to_exit(['--params-file', str(YAML_PATH), '-p',
                             'accelerometer.range_g:=-1.0'])
    assert code == 1
    assert "'accelerometer.range_g'" in out and '-1.0' in out and '[0.01, 10000.0]' in out


@pytest.mark.dds
def test_malformed_ros_arguments_give_one_line_and_exit_code_2():
    code, out = run_to_exit(['-p', "accelerometers:=[['a', 1.0]]"])  # mixed types
    assert code == 2
    assert 'vehicle_sensor_node: cannot start' in out and 'accelerometers' in out
    assert 'Traceback' not in out


@pytest.mark.dds
def test_reconfiguration_applies_to_samples_received_after_it(ros_context):
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from driveby_ros.convert import imu_arrays, imu_msg

    rng = np.random.default_rng(3)
    t, f, x, v = drive(300, rng)
    graph = Graph(ros_context, {'seed': 5, 'input_rate_hz': FS_IN}, f'vs{os.getpid()}c')
    try:
        old_cfg = graph.node.config.accelerometer
        feed(graph, t[:100], f[:100], x[:100], v[:100])
        # received but not processed yet when the parameter changes: the old model's
        for i in range(100, 200):
            graph.node.streams[0].raw.append(serialize_message(imu_msg(int(t[i]), float(f[i]))))
        result = graph.node.set_parameters([Parameter('accelerometer.bias_ug', value=-800.0)])
        assert result[0].successful
        new_cfg = graph.node.config.accelerometer
        feed(graph, t[200:], f[200:], x[200:], v[200:])
        t_old, f_old = Accelerometer(old_cfg, FS_IN, seed=5).process(t[:200], f[:200])
        t_new, f_new = Accelerometer(new_cfg, FS_IN, seed=5).process(t[200:], f[200:])
        t_exp, f_exp = np.concatenate((t_old, t_new)), np.concatenate((f_old, f_new))
        graph.spin_until(lambda: len(graph.imu_out) == t_exp.size)
        t_got, f_got = imu_arrays(graph.imu_out)
        assert np.array_equal(t_got, t_exp) and np.array_equal(f_got, f_exp)
        # against the old model carried on: the bias change of -1300 micro-g (the last 30
        # outputs, after the restarted filter's transient; noise of the mean ~1.4e-3)
        t_all, f_all = Accelerometer(old_cfg, FS_IN, seed=5).process(t, f)
        assert np.array_equal(t_all, t_got)
        step = np.mean(f_got[-30:] - f_all[-30:])
        assert step == pytest.approx(-1300e-6 * 9.80665, abs=5e-3)
    finally:
        graph.close()


@pytest.mark.dds
def test_executable_exits_with_code_1_on_rate_mismatch(ros_context):
    """The executable's executor passes the RateError of a processing callback on."""
    import rclpy
    from sensor_msgs.msg import Imu

    from driveby_ros.qos import drive_qos as sensor_qos
    from driveby_ros.convert import imu_msg

    proc = start(['--params-file', str(YAML_PATH), '-p', 'input_rate_hz:=4000.0'])
    node = rclpy.create_node('rate_feeder', context=ros_context)
    try:
        wait_for_line(proc, 'publishing /vehicle/imu')
        pub = node.create_publisher(Imu, '/bridge_sim/imu', sensor_qos(1000))
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'the node did not subscribe'
            time.sleep(0.02)
        time.sleep(0.5)                           # let the node match this writer too
        for i in range(50):
            pub.publish(imu_msg(10**9 + i * 500_000, 9.81))
        out, _ = proc.communicate(timeout=20)
    finally:
        node.destroy_node()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1
    assert 'input_rate_hz=4000 Hz but /bridge_sim/imu stamps give 2000 Hz' in out


@pytest.mark.dds
def test_a_drive_played_again_starts_a_new_stream_with_one_warning(ros_context, capfd):
    from driveby_ros.convert import imu_arrays

    rng = np.random.default_rng(4)
    t, f, x, v = drive(600, rng)                 # 0.3 s of drive
    graph = Graph(ros_context, dict(OVERRIDES, jump_back_s=0.1), f'vs{os.getpid()}j')
    try:
        n_first = Accelerometer(graph.node.config.accelerometer, FS_IN, seed=7).process(
            t, f)[0].size
        cfg = graph.node.config
        n_odom = PositionSensor(cfg.position, cfg.seed).process(t, x, v)[0].size
        feed(graph, t, f, x, v)
        graph.spin_until(lambda: (len(graph.imu_out), len(graph.odom_out)) == (n_first, n_odom))
        feed(graph, t, f, x, v)                  # the same drive again: sim time jumps back
        # both outputs leave on the node's publishing thread: wait for each of them
        graph.spin_until(lambda: (len(graph.imu_out), len(graph.odom_out))
                         == (2 * n_first, 2 * n_odom))
        graph.executor.spin_once(timeout_sec=0.2)
        t_got, f_got = imu_arrays(graph.imu_out)
        # the models restarted as for a new drive: the same output twice
        assert t_got.size == 2 * n_first
        assert np.array_equal(t_got[:n_first], t_got[n_first:])
        assert np.array_equal(f_got[:n_first], f_got[n_first:])
        t_o = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                        for m in graph.odom_out])
        half = t_o.size // 2
        assert t_o.size % 2 == 0 and np.array_equal(t_o[:half], t_o[half:])
        assert graph.node.streams[0].monitor.streams == 2 and graph.node.gaps == 0
    finally:
        graph.close()
    err = capfd.readouterr().err
    assert err.count('a new stream') == 2, err           # one line for Imu, one for odom
    assert 'sample dropped' not in err


@pytest.mark.dds
def test_each_named_accelerometer_has_its_stream_frame_and_seed(ros_context):
    from driveby_ros.convert import imu_arrays, imu_msg

    rng = np.random.default_rng(5)
    t, f, x, v = drive(800, rng)
    forces = (f, f + 0.3 * np.cos(t * 1e-9))
    names = ('front', 'rear')
    overrides = dict(OVERRIDES, accelerometers=list(names))
    graph = Graph(ros_context, overrides, f'vs{os.getpid()}m', names=names)
    try:
        cfg = graph.node.config
        expected = [Accelerometer(cfg.accelerometer, FS_IN, seed=7 + k).process(t, fk)
                    for k, fk in enumerate(forces)]
        for i in range(t.size):
            for pub, fk in zip(graph.imu_pubs, forces):
                pub.publish(imu_msg(int(t[i]), float(fk[i]), 'sim'))
            if i % 50 == 49:
                graph.spin_until(lambda: all(s.monitor.last_ns == int(t[i])
                                             for s in graph.node.streams))
        graph.spin_until(lambda: all(len(out) == e[0].size
                                     for out, e in zip(graph.imu_outs, expected)))
        for name, out, (t_exp, f_exp) in zip(names, graph.imu_outs, expected):
            t_got, f_got = imu_arrays(out)
            assert np.array_equal(t_got, t_exp) and np.array_equal(f_got, f_exp), name
            assert {m.header.frame_id for m in out} == {name}
        assert not np.array_equal(expected[0][1][:100] - forces[0][:200:2],
                                  expected[1][1][:100] - forces[1][:200:2])   # own noise
    finally:
        graph.close()


def test_accelerometer_names_are_checked():
    with pytest.raises(ConfigError, match='accelerometers'):
        VehicleSensorNodeConfig(accelerometers=('front', 'front'))
    with pytest.raises(ConfigError, match='accelerometers'):
        VehicleSensorNodeConfig(accelerometers=('', 'rear'))
    with pytest.raises(ConfigError, match='queue_s=2 needs input_rate_hz'):
        VehicleSensorNodeConfig(queue_s=2.0)
    assert VehicleSensorNodeConfig(queue_s=2.0, input_rate_hz=1000.0).depth == 2000


@pytest.mark.dds
def test_lag_behind_the_clock_is_measured_and_warned_once(ros_context, capfd):
    rng = np.random.default_rng(6)
    t, f, x, v = drive(400, rng)             # stamps near 1 s: far behind the system clock
    graph = Graph(ros_context, {'use_sim_time': False}, f'vs{os.getpid()}l')
    try:
        feed(graph, t, f, x, v)              # 8 chunks, each processed apart
        graph.node.process_pending()
        lag_s = graph.node.lag_s
        expected_s = time.time() - t[-1] * 1e-9
    finally:
        graph.close()
    assert lag_s == pytest.approx(expected_s, abs=2.0)
    err = capfd.readouterr().err
    assert err.count('behind the clock') == 1, err       # throttled: one line, not eight


class _FakeWriter:
    def __init__(self):
        self.sent, self.acked = [], False

    def publish(self, data):
        self.sent.append(data)

    def wait_for_all_acked(self, _timeout):
        return self.acked


def test_output_is_held_while_a_reader_does_not_acknowledge_and_then_drained():
    from vehicle_sensor.node import _Output
    writer = _FakeWriter()
    out = _Output(writer, depth=10)              # at most 5 unacknowledged
    out.push(list(range(8)), now=0.0)
    assert out.publish_due(1.0) == 0 and writer.sent == [0, 1, 2, 3, 4]
    assert out.publish_due(1.1) == 3 and len(writer.sent) == 5      # held, nothing dropped
    writer.acked = True
    assert out.publish_due(1.2) == 0 and writer.sent == list(range(8))
    out.push([8, 9], now=2.0)
    out.flush()
    assert writer.sent == list(range(10)) and not out.queue


@pytest.mark.dds
@pytest.mark.parametrize('overrides, history, depth, waits', [
    ({}, 'KEEP_ALL', None, True),                         # the drive graph: back-pressure
    ({'backpressure': False, 'queue_s': 2.0, 'input_rate_hz': 1000.0}, 'KEEP_LAST', 2000,
     False),                                              # a real vehicle: 2 s of input
])
def test_input_qos_follows_the_backpressure_parameter(ros_context, overrides, history, depth,
                                                      waits):
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy

    from driveby_ros.qos import drive_qos
    from vehicle_sensor.node import VehicleSensorNode
    node = VehicleSensorNode(
        context=ros_context,
        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    try:
        node.start(drive_qos(node.config.depth))
        subs = [s for s in node.subscriptions if s.topic_name.startswith('/bridge_sim/')]
        assert len(subs) == 2
        for sub in subs:
            assert sub.qos_profile.history == HistoryPolicy[history]
            if depth is not None:
                assert sub.qos_profile.depth == depth
        # with back-pressure the input callbacks consult the valve; without, they only keep
        assert (node._valve is not None) == waits
    finally:
        node.destroy_node()
