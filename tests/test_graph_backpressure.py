"""
Back-pressure along the whole drive chain over DDS: an estimator that stops taking loses nothing.

bridge_sim_node -> vehicle_sensor_node as separate processes with the drive YAML files
(``backpressure: true``), and the estimator node in this process with the QoS its
``main()`` gives it. In the middle of a 20 s passage the test stops spinning the estimator
for longer than the rest of the passage takes to publish: its DDS layer keeps receiving,
its application takes nothing (an estimator starved of CPU or of the GIL). Its KEEP_ALL
readers fill and stop acknowledging; the sensor node's input waits while its output is held;
the simulator waits for the sensor node. So, whatever the load of the machine:

- the simulator runs at most the chain's buffers ahead of what the estimator took (the sum
  of the windows and bounded histories below), less than the rest of the passage;
- every sample reaches the estimator: the passage has no gap and as many samples as a
  probe that never stalled counted between its entry and exit stamps; the probe's sensor
  stamps equal the simulator's, every 1 ms.

A KEEP_LAST estimator reader acknowledges what it queues and overwrites it when the
application lags by its depth (gaps); a sensor node that kept taking input while held would
let the simulator run on (the bound fails).
"""
import json
import threading
import time

import numpy as np
import pytest

SIM_WINDOW = 1000
"""The simulator's ``max_unacked`` in this test (its history: twice as deep)."""
SENSOR_DEPTH = 1000
"""The sensor node's publisher depth: it holds at most half unacknowledged, half queued."""
STALL_S = 12.0
"""How long the estimator takes nothing, wall s (at the asked factor 8: 96 s of samples)."""


def chain_buffers() -> int:
    """Most samples the chain can hold between the simulator and a stalled estimator."""
    from driveby_ros.qos import KEEP_ALL_LIMIT
    # simulator window + sensor input history + sensor queue and window + estimator input,
    # plus one processing period of the sensor at the factor asked (20 ms x 8 kHz)
    return SIM_WINDOW + KEEP_ALL_LIMIT + SENSOR_DEPTH + KEEP_ALL_LIMIT + 200


class InProcessEstimator:
    """The estimator node in its own context, spun by a thread that :meth:`pause` stops."""

    def __init__(self, domain_id):
        import rclpy
        from rclpy.parameter import Parameter
        from modeshape_estimator import node as node_mod
        from driveby_ros.runtime import make_executor
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        params = {'use_sim_time': True, 'bridge_length_m': 30.0, 'reference': 'none',
                  'vehicle_frequency_hz': 2.0751, 'max_passages': 1,
                  'idle_flush_s': STALL_S + 3.0}      # a stall is not the end of the drive
        self.node = node_mod.ModeShapeEstimatorNode(
            context=self.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.node.start(node_mod.subscription_qos(self.node))
        self._spinning = threading.Lock()       # held while the executor spins once
        self._resume_at = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            with self._spinning:
                paused = time.monotonic() < self._resume_at
                if not paused:
                    self.executor.spin_once(timeout_sec=0.01)
            if paused:
                time.sleep(0.01)

    def pause(self, seconds):
        """Take nothing from now on for ``seconds``; return the IMU samples taken so far."""
        with self._spinning:            # no callback runs while it is held
            self._resume_at = time.monotonic() + seconds
            return self.node._samples_in + len(self.node._imu_in)

    def close(self):
        import rclpy
        self._stop.set()
        self._thread.join(timeout=10.0)
        self.executor.remove_node(self.node)
        self.node.close()
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.dds
def test_an_estimator_that_stops_taking_holds_the_chain_back_and_loses_nothing(graph,
                                                                               ros_probe):
    from driveby_bringup.local_graph import config_file
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu
    from std_msgs.msg import String
    from test_graph_drive import Collector
    from driveby_ros.convert import imu_sample, odom_sample
    from driveby_ros.qos import latched_qos

    drive_yaml = config_file('driveby_bringup', 'drive.yaml')
    results = []
    ros_probe.node.create_subscription(String, '/modeshape_estimator_node/result',
                                       lambda m: results.append(json.loads(m.data)),
                                       latched_qos())
    truth = Collector(ros_probe, Imu, '/bridge_sim/imu', imu_sample, 30000)
    sensed = Collector(ros_probe, Imu, '/vehicle/imu', imu_sample, 30000)
    # the simulator waits for two readers (sensor node, probe) of each of its topics
    Collector(ros_probe, Odometry, '/bridge_sim/odom', odom_sample, 30000)
    estimator = InProcessEstimator(graph.domain_id)
    try:
        graph.start('vehicle_sensor', 'vehicle_sensor_node', name='vehicle_sensor_node',
                    params_files=[config_file('driveby_bringup', 'vehicle_sensor.yaml'),
                                  drive_yaml],
                    params={'accelerometer.ideal': True, 'position.ideal': True,
                            'qos_depth': SENSOR_DEPTH})
        node = ros_probe.node
        ros_probe.spin_until(
            lambda: (node.count_subscribers('/vehicle/imu') >= 2 and sensed.matched >= 1
                     and node.count_publishers('/vehicle/imu') >= 1),
            60.0, 'the sensor node, the estimator and the probe on /vehicle/imu', graph=graph,
            alive=['vehicle_sensor_node'])
        graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                    params_files=[config_file('driveby_bringup', 'bridge_sim.yaml'),
                                  drive_yaml],
                    params={'real_time_factor': 8.0, 'max_unacked': SIM_WINDOW,
                            'qos_depth': 2 * SIM_WINDOW, 'wait_for_subscribers': 2,
                            'settle_s': 1.0, 'wait_timeout_s': 120.0})
        ros_probe.spin_until(lambda: estimator.node._samples_in > 3000, 120.0,
                             '3 s of the pass taken by the estimator', graph=graph,
                             alive=['bridge_sim_node', 'vehicle_sensor_node'])
        taken = estimator.pause(STALL_S)    # its DDS layer goes on receiving
        ros_probe.spin_for(STALL_S - 1.0)
        ahead = truth.count - taken
        print(f'simulator ahead of the stalled estimator: {ahead} samples (bound '
              f'{chain_buffers()}; {truth.count} of the pass published)')
        assert ahead <= chain_buffers(), ahead
        ros_probe.spin_until(lambda: results, 180.0, 'the passage result', graph=graph,
                             alive=['vehicle_sensor_node'])
        assert graph.wait('bridge_sim_node', timeout_s=30.0) == 0
        ros_probe.spin_until(lambda: estimator.node._samples_in >= truth.count, 30.0,
                             'every sample at the estimator')
        received = estimator.node._samples_in
    finally:
        estimator.close()
    ros_probe.spin_until(lambda: sensed.count >= truth.count, 30.0, 'every sensor sample')
    t_truth, t_sensed = truth.arrays()[0], sensed.arrays()[0]
    np.testing.assert_array_equal(np.diff(t_truth), 1_000_000)
    np.testing.assert_array_equal(t_sensed, t_truth)
    assert received == t_truth.size
    p = results[0]['passage']
    assert p['gaps'] == [], p['gaps']
    assert not [w for w in results[0]['warnings'] if 'gap' in w or 'lost' in w]
    inside = np.count_nonzero((t_sensed >= p['start_stamp_ns'])
                              & (t_sensed < p['end_stamp_ns']))
    assert abs(p['samples'] - inside) <= 1, (p['samples'], inside)
    # 30 m at 2 m/s at 1 kHz: the whole crossing, not what was left of it after the stall
    assert p['samples'] == pytest.approx(15000, abs=50)
    assert 'input gap' not in graph.processes['vehicle_sensor_node'].output()
