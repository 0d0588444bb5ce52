"""
The simulated drive over real DDS: bridge_sim_node -> vehicle_sensor_node -> this test.

Both nodes run as separate OS processes on a private ROS domain (LocalGraph), started with
the YAML files the launch file uses. One passage of the paper's case must arrive complete
(every 1 kHz stamp, no gap; chainage from before 0 to beyond L) and equal, sample for
sample, what the offline core gives for the same seeds: ``bridge_sim.simulation.simulate``
plus the vehicle_sensor models (``bridge_sim.simulate_cli.simulate_drive``). An estimator set
up to fail on the same drive must still have written the passage's raw input to a bag.
A second test publishes two passes back to back with a new road draw for each.
"""
import numpy as np
import pytest
from rclpy.event_handler import SubscriptionEventCallbacks

RTF = 1.0
"""Real-time factor of the whole-chain test: 1200 msg/s into vehicle_sensor_node, which
takes about 2.5 times that on an idle machine; the slack absorbs other load on 2 cores."""
SETTLE_S = 2.0
"""bridge_sim_node's pause between seeing its subscriber and publishing (lets every
reader in the graph match its writer)."""


class Collector:
    """Keep (stamp ns, values) of every message received on a topic."""

    def __init__(self, probe, msg_type, topic, extract, depth):
        from driveby_ros.qos import drive_qos
        self.raw = []
        self.msg_type = msg_type
        self.extract = extract
        # raw: the callback only stores bytes, so the probe keeps up on 2 busy cores
        self.matched = 0
        events = SubscriptionEventCallbacks(matched=self._on_matched)
        self.sub = probe.node.create_subscription(
            msg_type, topic, self.raw.append, drive_qos(depth), raw=True,
            event_callbacks=events)

    def _on_matched(self, info):
        self.matched = info.current_count

    @property
    def count(self):
        """Messages received so far."""
        return len(self.raw)

    def arrays(self):
        """Return one array per extracted field (stamps int64)."""
        from rclpy.serialization import deserialize_message
        if not self.raw:
            return None
        rows = [self.extract(deserialize_message(d, self.msg_type)) for d in self.raw]
        cols = list(zip(*rows))
        return [np.array(cols[0], dtype=np.int64)] + [np.array(c) for c in cols[1:]]


@pytest.mark.dds
def test_paper_passage_arrives_complete_and_matches_offline(graph, ros_probe, tmp_path):
    from driveby_bringup.local_graph import config_file
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulate_cli import load_sensor, simulate_drive
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu
    from driveby_common.drive_bag import read_drive
    from driveby_ros.convert import imu_sample, odom_sample

    sensor_yaml = config_file('driveby_bringup', 'vehicle_sensor.yaml')
    sim_yaml = config_file('driveby_bringup', 'bridge_sim.yaml')
    drive_yaml = config_file('driveby_bringup', 'drive.yaml')
    # the offline truth first (not while the graph competes for the 2 cores)
    scenario = load_scenario('paper_2ms')
    drive = simulate_drive(scenario, load_sensor(str(sensor_yaml)), passes=1)
    n_imu = drive.imu_t_ns.size
    imu = Collector(ros_probe, Imu, '/vehicle/imu', imu_sample, 20000)
    odom = Collector(ros_probe, Odometry, '/vehicle/odom', odom_sample, 20000)
    truth_odom = Collector(ros_probe, Odometry, '/bridge_sim/odom', odom_sample, 20000)
    truth_imu = Collector(ros_probe, Imu, '/bridge_sim/imu', imu_sample, 20000)

    # an estimator set up to fail (a vehicle frequency above Nyquist): it must still keep
    # the passage's raw input, written before estimating
    graph.start('modeshape_estimator', 'modeshape_estimator_node',
                name='modeshape_estimator_node',
                params_files=[config_file('driveby_bringup', 'estimator.yaml'),
                              drive_yaml],
                params={'output_dir': str(tmp_path / 'out'), 'max_passages': 1,
                        'vehicle_frequency_hz': 600.0})
    graph.start('vehicle_sensor', 'vehicle_sensor_node', name='vehicle_sensor_node',
                params_files=[sensor_yaml, drive_yaml])
    ros_probe.spin_until(lambda: imu.matched >= 1 and odom.matched >= 1, 60.0,
                         'the probe to match /vehicle/imu and /vehicle/odom', graph=graph,
                         alive=['vehicle_sensor_node'])

    # the simulator last: the probe has matched the sensor's writers, and the simulator
    # publishes nothing before its writers have matched both subscribers of each of its
    # topics (the sensor node and the probe; the probe's own match event alone left a
    # race: the first truth samples were lost twice on a loaded machine)
    graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                params_files=[sim_yaml, drive_yaml],
                params={'real_time_factor': RTF, 'settle_s': SETTLE_S,
                        'wait_for_subscribers': 2, 'wait_timeout_s': 120.0})
    ros_probe.spin_until(lambda: graph.processes['bridge_sim_node'].returncode is not None,
                         120.0, 'bridge_sim_node to publish the passage and exit',
                         graph=graph, alive=['vehicle_sensor_node'])
    assert graph.wait('bridge_sim_node', timeout_s=5.0) == 0
    ros_probe.spin_until(lambda: imu.count >= n_imu, 20.0,
                         f'{n_imu} /vehicle/imu messages (have {imu.count})')
    ros_probe.spin_for(0.3)

    t_imu, f_imu = imu.arrays()
    # complete: every sample of the 1 kHz clock, none twice, no gap
    assert t_imu.size == n_imu
    np.testing.assert_array_equal(np.diff(t_imu), 1_000_000)
    # sample for sample equal to the offline core with the same seeds
    np.testing.assert_array_equal(t_imu, drive.imu_t_ns)
    np.testing.assert_allclose(f_imu, drive.imu_f_m_s2, rtol=0.0, atol=1e-9)

    t_odom, x_odom, v_odom = odom.arrays()
    np.testing.assert_array_equal(t_odom, drive.odom_t_ns)
    np.testing.assert_allclose(x_odom, drive.odom_x_m, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(v_odom, drive.odom_v_m_s, rtol=0.0, atol=1e-12)

    # the failing estimator: error reported, no result, but the raw input is on disk
    assert graph.wait('modeshape_estimator_node', timeout_s=30.0) == 0
    log = graph.processes['modeshape_estimator_node'].output()
    assert 'estimation failed' in log and 'vehicle_frequency_hz=600' in log, log
    folder = tmp_path / 'out' / 'passage_000'
    assert not (folder / 'result.json').exists()
    record = read_drive(folder / 'input_bag')
    start = int(np.searchsorted(drive.imu_t_ns, record.imu_t_ns[0]))
    np.testing.assert_array_equal(record.imu_t_ns,
                                  drive.imu_t_ns[start:start + record.imu_t_ns.size])
    np.testing.assert_array_equal(record.imu_z,
                                  drive.imu_f_m_s2[start:start + record.imu_t_ns.size])
    entry_s = (record.odom_t_ns[np.argmax(record.odom_x_m >= 0.0)] - record.imu_t_ns[0]) / 1e9
    assert entry_s > 0.0 and record.odom_x_m[-1] > scenario.bridge.length_m

    # the truth covers the whole crossing: from the approach to beyond the exit support
    t_true, x_true, v_true = truth_odom.arrays()
    np.testing.assert_array_equal(t_true, drive.truth_odom_t_ns)
    length_m = scenario.bridge.length_m
    assert x_true[0] < 0.0 and x_true[-1] > length_m
    assert np.all(np.diff(x_true) > 0.0)
    np.testing.assert_allclose(v_true, 2.0, rtol=1e-12)
    t_ti = truth_imu.arrays()[0]
    assert t_ti[0] <= t_true[0] and t_ti[-1] >= t_true[-1]
    assert np.unique(np.diff(t_ti)).size == 1             # the simulator's clock, no gap


@pytest.mark.dds
def test_passes_follow_each_other_and_redraw_the_road_when_asked(graph, ros_probe):
    from driveby_bringup.local_graph import config_file
    from driveby_ros.qos import drive_qos
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu
    from driveby_ros.convert import imu_sample, odom_sample, stamp_to_ns

    imu = Collector(ros_probe, Imu, '/bridge_sim/imu', imu_sample, 20000)
    odom = Collector(ros_probe, Odometry, '/bridge_sim/odom', odom_sample, 20000)
    clock = []
    ros_probe.node.create_subscription(Clock, '/clock',
                                       lambda m: clock.append(stamp_to_ns(m.clock)),
                                       drive_qos(4000))
    scenario = load_scenario('paper_2ms', roughness='A', seed=3, redraw_per_pass=True)
    runs = [simulate(scenario, pass_index=k) for k in range(2)]
    n = [r.time_s.size for r in runs]
    graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                params_files=[config_file('driveby_bringup', 'bridge_sim.yaml')],
                params={'passes': 2, 'redraw_per_pass': True, 'roughness': 'A', 'seed': 3,
                        'real_time_factor': 2.5, 'wait_for_subscribers': 1,
                        'settle_s': SETTLE_S})
    ros_probe.spin_until(lambda: graph.processes['bridge_sim_node'].returncode is not None,
                         120.0, 'bridge_sim_node to publish two passes', graph=graph,
                         alive=['bridge_sim_node'])
    assert graph.wait('bridge_sim_node', timeout_s=5.0) == 0
    ros_probe.spin_until(lambda: imu.count >= sum(n), 20.0, f'{sum(n)} Imu messages')

    t, f = imu.arrays()
    assert t.size == sum(n)
    np.testing.assert_array_equal(np.diff(t), 1_000_000)   # back to back, no overlap, no gap
    first, second = f[:n[0]], f[n[0]:]
    np.testing.assert_array_equal(first, runs[0].specific_force_m_s2)
    np.testing.assert_array_equal(second, runs[1].specific_force_m_s2)
    assert np.max(np.abs(first[:n[1]] - second[:n[0]])) > 1e-3   # a new road per pass

    # each pass has its own approach and exit: chainage restarts below 0
    t_o, x_o, _ = odom.arrays()
    restart = np.flatnonzero(np.diff(x_o) < 0)
    assert restart.size == 1
    length_m = scenario.bridge.length_m
    for part in (x_o[:restart[0] + 1], x_o[restart[0] + 1:]):
        assert part[0] < 0.0 and part[-1] > length_m
    assert np.all(np.diff(clock) > 0) and clock[-1] == t[-1]
