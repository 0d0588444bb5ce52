"""bridge_sim_node's pacing and stream preparation (bridge_sim.pass_stream), and its DDS pace."""
from types import SimpleNamespace

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

DT_NS = 1_000_000


def _stamps(n, t0_ns=1_000_000_000):
    return t0_ns + DT_NS * np.arange(n, dtype=np.int64)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 3000), rtf=st.floats(0.05, 20.0), max_batch=st.integers(1, 500),
       ticks=st.lists(st.floats(0.0, 0.2), min_size=1, max_size=200))
def test_every_sample_released_once_in_order_within_the_batch_cap(n, rtf, max_batch, ticks):
    from bridge_sim.pass_stream import Pacer
    pacer = Pacer(_stamps(n), rtf, max_batch)
    now, released = 0.0, []
    for dt in ticks + [1e4] * (n // max_batch + 2):     # then enough time to finish
        now += dt
        batch = pacer.due(now)
        assert batch.stop - batch.start <= max_batch
        released.extend(range(batch.start, batch.stop))
    assert released == list(range(n))
    assert pacer.done


def test_sim_time_follows_the_wall_clock_times_rtf():
    from bridge_sim.pass_stream import Pacer
    t = _stamps(20001)
    pacer = Pacer(t, 4.0, max_batch=10_000)
    pacer.due(100.0)                       # anchors: sample 0 at wall 100 s
    for wall_s in (0.5, 1.0, 2.25, 3.0):
        batch = pacer.due(100.0 + wall_s)
        last_ns = t[batch.stop - 1] - t[0]
        # everything up to rtf * wall is out, nothing beyond
        assert last_ns == pytest.approx(4.0 * wall_s * 1e9, abs=DT_NS)
        assert pacer.next_index == int(np.searchsorted(t - t[0], 4.0 * wall_s * 1e9,
                                                       side='right'))


def test_a_capped_stream_slows_down_instead_of_bursting():
    from bridge_sim.pass_stream import Pacer
    t = _stamps(10_000)
    pacer = Pacer(t, 10.0, max_batch=50)
    pacer.due(0.0)
    b = pacer.due(1.0)                     # 10 s of sim time due, only 50 samples go
    assert b.stop - b.start == 50 and pacer.behind
    b = pacer.due(1.001)                   # re-anchored: no backlog burst afterwards
    assert b.stop - b.start <= 11


def test_changing_rtf_keeps_sim_time_continuous():
    from bridge_sim.pass_stream import Pacer
    t = _stamps(100_000)
    pacer = Pacer(t, 1.0, max_batch=100_000)
    pacer.due(0.0)
    pacer.due(2.0)                         # 2 s of sim time out
    at_change = pacer.next_index
    pacer.set_rtf(5.0, 2.0)
    b = pacer.due(3.0)                     # 1 s later at 5x: 5 s more
    assert b.start == at_change
    assert (t[b.stop - 1] - t[at_change - 1]) == pytest.approx(5e9, abs=2 * DT_NS)


def test_pass_stream_stamps_rates_and_message_budget():
    from bridge_sim.pass_stream import messages_per_sim_second, pass_stream, SensorTrace
    n = 5001
    time_s = np.arange(n) * 1e-3
    force = 9.81 + np.sin(time_s)
    result = SimpleNamespace(time_s=time_s, chainage_m=(2.0 * time_s - 5.0)[:, None],
                             speed_m_s=np.full(n, 2.0), specific_force_m_s2=force,
                             sensors=(SensorTrace('', 'body', 2.0 * time_s - 5.0, force),))
    s = pass_stream(result, t0_ns=3_000_000_000, odom_rate_hz=100.0, clock_rate_hz=50.0,
                    length_m=30.0)
    np.testing.assert_array_equal(s.t_ns, 3_000_000_000 + DT_NS * np.arange(n))
    np.testing.assert_array_equal(s.specific_force_m_s2, result.specific_force_m_s2)
    np.testing.assert_array_equal(s.chainage_m, result.chainage_m[:, 0])
    assert (s.odom_every, s.clock_every) == (10, 20)
    assert messages_per_sim_second(s) == pytest.approx(1000 + 100 + 50)


def test_node_parameters_map_to_scenario_overrides():
    from bridge_sim.node import BridgeSimNodeConfig, load_node_scenario, scenario_overrides
    assert scenario_overrides(BridgeSimNodeConfig()) == {}
    cfg = BridgeSimNodeConfig(speed_m_s=4.0, roughness='A', traffic='paper', seed=7,
                              redraw_per_pass=True)
    assert scenario_overrides(cfg) == {'speed_m_s': 4.0, 'roughness': 'A', 'traffic': True,
                                       'seed': 7, 'redraw_per_pass': True}
    sc = load_node_scenario(cfg)
    assert sc.speed_m_s == 4.0 and sc.seed == 7 and sc.redraw_per_pass
    assert sc.roughness.road_class == 'A' and sc.traffic.enabled
    assert load_node_scenario(BridgeSimNodeConfig(traffic='none')).traffic.enabled is False


def test_node_config_rejects_bad_values_with_their_name():
    from bridge_sim.errors import ConfigError
    from bridge_sim.node import BridgeSimNodeConfig
    with pytest.raises(ConfigError, match='real_time_factor.*0.0'):
        BridgeSimNodeConfig(real_time_factor=0.0)
    with pytest.raises(ConfigError, match='roughness'):
        BridgeSimNodeConfig(roughness='Q')


def test_node_module_still_exports_the_stream_names():
    import bridge_sim.node as node
    import bridge_sim.pass_stream as ps
    for name in ('Pacer', 'PassStream', 'pass_stream', 'messages_per_sim_second'):
        assert getattr(node, name) is getattr(ps, name)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(50, 3000),
       limits=st.lists(st.integers(0, 3000), min_size=1, max_size=50))
def test_nothing_is_released_at_or_beyond_the_limit(n, limits):
    from bridge_sim.pass_stream import Pacer
    pacer = Pacer(_stamps(n), 1000.0, max_batch=10_000)
    now, released = 0.0, []
    assert pacer.due(now, limit=0) == slice(0, 0)    # anchors the clock, releases nothing
    for limit in sorted(limits):
        now += 1.0                           # far more than everything is due by the clock
        batch = pacer.due(now, limit)
        assert batch.stop <= max(limit, batch.start)
        released.extend(range(batch.start, batch.stop))
    assert released == list(range(len(released)))
    assert len(released) == min(n, max(limits))


def test_a_held_stream_slows_down_and_reports_the_achieved_factor():
    from bridge_sim.pass_stream import Pacer
    t = _stamps(10_000)
    pacer = Pacer(t, 1.0, max_batch=10_000)
    assert pacer.due(0.0) == slice(0, 1)     # sample 0 at once
    b = pacer.due(2.0, limit=500)            # 2 s due, the subscribers allow 500 samples
    assert (b.start, b.stop) == (1, 500) and pacer.held == 1
    assert pacer.achieved_rtf(2.0) == pytest.approx(0.499 / 2.0)   # sim s per wall s
    b = pacer.due(2.1, limit=5000)           # released again: no burst of the backlog
    assert b.stop - b.start == pytest.approx(100, abs=1)
    assert pacer.next_due_s() == pytest.approx(2.1 + 0.001, abs=1e-6)
    assert pacer.achieved_rtf(2.1) == pytest.approx(0.599 / 2.1)


def _fake_result(n, names):
    from bridge_sim.pass_stream import SensorTrace
    time_s = np.arange(n) * 1e-3
    chain = np.stack((2.0 * time_s - 5.0, 2.0 * time_s - 9.0), axis=1)
    sensors = tuple(SensorTrace(name, 'body', chain[:, k % 2], 9.81 + k + np.sin(time_s))
                    for k, name in enumerate(names))
    return SimpleNamespace(time_s=time_s, chainage_m=chain, speed_m_s=np.full(n, 2.0),
                           specific_force_m_s2=sensors[0].specific_force_m_s2,
                           sensors=sensors)


def test_pass_stream_keeps_every_accelerometer_and_the_front_axle_odometry():
    from bridge_sim.pass_stream import messages_per_sim_second, pass_stream
    res = _fake_result(1001, ('front', 'rear'))
    s = pass_stream(res, t0_ns=10**9, odom_rate_hz=100.0, clock_rate_hz=100.0, length_m=30.0)
    assert s.sensor_names == ('front', 'rear')
    for trace, force in zip(res.sensors, s.forces_m_s2):
        np.testing.assert_array_equal(force, trace.specific_force_m_s2)
    np.testing.assert_array_equal(s.chainage_m, res.chainage_m[:, 0])
    assert messages_per_sim_second(s) == pytest.approx(2000 + 100 + 100)


def test_pass_stream_refuses_a_trace_of_another_length():
    from bridge_sim.errors import BridgeSimError
    from bridge_sim.pass_stream import pass_stream, SensorTrace
    res = _fake_result(100, ('front',))
    res.sensors = (SensorTrace('front', 'body', res.chainage_m[:50, 0], np.ones(50)),)
    with pytest.raises(BridgeSimError, match="sensor 'front'.*50.*100 steps"):
        pass_stream(res, t0_ns=0, odom_rate_hz=100.0, clock_rate_hz=100.0, length_m=30.0)


# --- over DDS ---------------------------------------------------------------------------

class Arrivals:
    """Wall-clock arrival times of a topic's messages (a sensor-data QoS subscriber)."""

    def __init__(self, probe, msg_type, topic):
        from rclpy.qos import qos_profile_sensor_data     # best effort, keep last 5
        import time
        self.times = []
        self.sub = probe.node.create_subscription(
            msg_type, topic, lambda _data: self.times.append(time.monotonic()),
            qos_profile_sensor_data, raw=True)

    def rate_hz(self, start_s, stop_s, slice_s):
        """
        Most common count over ``slice_s`` slices of ``[start_s, stop_s)``, per second.

        A best-effort reader of depth 5 loses what arrives while it is descheduled (on a
        busy machine, part of some slices: counts below the rate), and a publisher that was
        itself late catches up (counts above it); a slice with neither counts the stream's
        pace exactly (+/- 1 at its edges), so the most common count is the rate while most
        slices are clean. A stream in bursts (10 every 10 ms) cannot reach its rate in any
        slice: at most 5 of each burst arrive.
        """
        t = np.asarray(self.times)
        edges = np.arange(start_s, stop_s + 1e-9, slice_s)
        counts = np.histogram(t, bins=edges)[0]
        values, occurrences = np.unique(counts, return_counts=True)
        return float(values[np.argmax(occurrences)]) / slice_s


def _start_sensor(graph):
    from driveby_bringup.local_graph import config_file
    graph.start('vehicle_sensor', 'vehicle_sensor_node', name='vehicle_sensor_node',
                params_files=[config_file('driveby_bringup', 'vehicle_sensor.yaml'),
                              config_file('driveby_bringup', 'drive.yaml')])


def _start_sim(graph, **params):
    from driveby_bringup.local_graph import config_file
    graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                params_files=[config_file('driveby_bringup', 'bridge_sim.yaml'),
                              config_file('driveby_bringup', 'drive.yaml')],
                params=dict({'settle_s': 1.0, 'wait_timeout_s': 120.0}, **params))


def _start_drive(graph, **sim_params):
    _start_sensor(graph)
    _start_sim(graph, **sim_params)


@pytest.mark.dds
def test_topics_arrive_at_their_nominal_rate_for_a_best_effort_depth_5_reader(graph,
                                                                              ros_probe):
    """What ``ros2 topic hz`` measures: arrivals per second at real time (RTF 1)."""
    import time
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu
    nominal = {'/bridge_sim/imu': 1000.0, '/vehicle/imu': 1000.0,
               '/bridge_sim/odom': 100.0, '/vehicle/odom': 50.0}
    arrivals = {topic: Arrivals(ros_probe, Odometry if 'odom' in topic else Imu, topic)
                for topic in nominal}
    # waits for the sensor node and the probe on its topics (2 subscribers each)
    _start_drive(graph, real_time_factor=1.0, wait_for_subscribers=2)
    ros_probe.spin_until(lambda: all(len(a.times) > 0 for a in arrivals.values()), 120.0,
                         'the first message on every topic', graph=graph,
                         alive=['bridge_sim_node', 'vehicle_sensor_node'])
    start = time.monotonic() + 1.0
    ros_probe.spin_for(7.0)
    graph.check_alive('bridge_sim_node', 'vehicle_sensor_node')
    measured = {}
    for topic, hz in nominal.items():
        # Imu: 0.1 s slices (100 samples, +/- 1 at a boundary); odometry: the whole 5 s
        # window (250-500 samples; five deep is 50-100 ms of it, which the probe keeps up)
        slice_s = 0.1 if hz >= 500.0 else 5.0
        measured[topic] = arrivals[topic].rate_hz(start, start + 5.0, slice_s)
    print('best effort, depth 5, arrivals per second:', measured)
    for topic, hz in nominal.items():
        # Published in bursts (10 samples every 10 ms) a depth-5 reader gets at most half of
        # each burst: <= 0.5 of the rate. Sample by sample it reads the rate (within 2 % on
        # an idle machine: the line printed above); a machine busy with other work
        # delays some samples of the nodes themselves, hence the band, which still tells
        # the two ways of publishing apart whatever the machine's load.
        assert 0.9 * hz <= measured[topic] <= 1.1 * hz, (topic, measured[topic])


@pytest.mark.dds
def test_simulator_waits_for_a_stalled_subscriber_and_loses_nothing(graph, ros_probe):
    """A stopped sensor node acknowledges nothing: the simulator holds, then completes."""
    import os
    import signal
    import time
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu
    from test_graph_drive import Collector
    from driveby_ros.convert import imu_sample, odom_sample
    window = 2000
    imu = Collector(ros_probe, Imu, '/vehicle/imu', imu_sample, 30000)
    truth = Collector(ros_probe, Imu, '/bridge_sim/imu', imu_sample, 30000)
    odom = Collector(ros_probe, Odometry, '/vehicle/odom', odom_sample, 30000)
    Collector(ros_probe, Odometry, '/bridge_sim/odom', odom_sample, 30000)
    _start_sensor(graph)
    ros_probe.spin_until(lambda: imu.matched >= 1, 60.0, 'the probe to match /vehicle/imu',
                         graph=graph, alive=['vehicle_sensor_node'])
    # the simulator waits for both readers (sensor node, probe) of its topics
    _start_sim(graph, real_time_factor=2.0, wait_for_subscribers=2, max_unacked=window,
               speed_m_s=4.0)
    sensor = graph.processes['vehicle_sensor_node']
    ros_probe.spin_until(lambda: truth.count > 1000, 120.0, '1000 truth samples',
                         graph=graph, alive=['bridge_sim_node', 'vehicle_sensor_node'])
    os.kill(sensor.pid, signal.SIGSTOP)
    try:
        ros_probe.spin_for(0.5)                      # what was sent before the stop lands
        at_stop = truth.count
        ros_probe.spin_for(3.0)                      # 6000 samples due at RTF 2
        held = truth.count - at_stop
    finally:
        os.kill(sensor.pid, signal.SIGCONT)
    print(f"held while stopped: {held} samples (window {window}, 6000 due)")
    assert held <= window, held                      # never more than the window ahead
    ros_probe.spin_until(lambda: graph.processes['bridge_sim_node'].returncode is not None,
                         120.0, 'bridge_sim_node to finish', graph=graph,
                         alive=['vehicle_sensor_node'])
    assert graph.wait('bridge_sim_node', timeout_s=5.0) == 0
    n = truth.count
    ros_probe.spin_until(lambda: imu.count >= n, 30.0, f'{n} /vehicle/imu messages')
    time.sleep(0.2)
    t_truth = truth.arrays()[0]
    t_imu = imu.arrays()[0]
    # complete: every stamp of the pass, once, on both sides of the stalled reader
    np.testing.assert_array_equal(np.diff(t_truth), 1_000_000)
    np.testing.assert_array_equal(t_imu, t_truth)
    assert odom.count > 0
    out = graph.processes['bridge_sim_node'].output()
    done = [line for line in out.splitlines() if 'achieved real-time factor' in line]
    assert done, out
    achieved = float(done[-1].split('achieved real-time factor ')[1].split()[0])
    assert achieved < 2.0                            # it slowed down for the stalled reader


@pytest.mark.dds
def test_each_accelerometer_of_the_result_gets_its_topic_and_frame(
        graph, ros_probe, monkeypatch):
    """bridge_sim_node in this process, fed a two-sensor result (the simulator's type)."""
    import bridge_sim.node as node_module
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu
    from driveby_ros.convert import imu_sample
    from driveby_ros.qos import drive_qos
    from test_graph_drive import Collector
    res = _fake_result(1500, ('front', 'rear'))
    monkeypatch.setattr(node_module, 'simulate', lambda scenario, pass_index=0: res)
    topics = {'front': '/bridge_sim/front/imu', 'rear': '/bridge_sim/rear/imu'}
    got = {name: Collector(ros_probe, Imu, topic, imu_sample, 5000)
           for name, topic in topics.items()}
    frames = {name: set() for name in topics}
    for name, topic in topics.items():
        ros_probe.node.create_subscription(
            Imu, topic, lambda m, name=name: frames[name].add(m.header.frame_id),
            drive_qos(5000))
    sim = node_module.BridgeSimNode(
        context=ros_probe.context,
        parameter_overrides=[Parameter('real_time_factor', value=5.0),
                             Parameter('wait_for_subscribers', value=2),
                             Parameter('settle_s', value=0.2)])
    ros_probe.executor.add_node(sim)
    try:
        sim.start(drive_qos(10000))
        ros_probe.spin_until(lambda: sim.done, 60.0, 'the fake pass to be published')
        ros_probe.spin_until(lambda: all(c.count == 1500 for c in got.values()), 10.0,
                             '1500 samples on each accelerometer topic')
        names = dict(sim.get_topic_names_and_types())
        assert '/bridge_sim/front/imu' in names and '/bridge_sim/imu' not in names
    finally:
        ros_probe.executor.remove_node(sim)
        sim.destroy_node()
    for trace in res.sensors:
        t_ns, f = got[trace.name].arrays()
        np.testing.assert_array_equal(t_ns, 10**9 + 10**6 * np.arange(1500))
        np.testing.assert_array_equal(f, trace.specific_force_m_s2)
        assert frames[trace.name] == {trace.name}
