"""
The whole graph over real DDS: simulator, sensor and estimator as separate processes.

With an ideal sensor on the paper's case (30 m, 2 m/s, smooth road) the estimator's
``~/result`` must give the FE frequencies of the bridge within 1 % and mode 1 with
MAC >= 0.99 against the FE shape; it writes the passage folder (input bag, result.json,
plots), reports on ``/diagnostics``, rejects bad parameters at run time with a reason, and
exits by itself after ``max_passages``.
"""
import json

import numpy as np
import pytest

RTF = 1.0
"""Real-time factor: the chain takes about 2.5 on an idle machine; the slack absorbs load."""
SETTLE_S = 2.0
ESTIMATOR = 'modeshape_estimator_node'


@pytest.mark.dds
def test_full_graph_identifies_paper_modes(graph, ros_probe, tmp_path):
    from bridge_sim.beam import BeamModel
    from driveby_bringup.local_graph import config_file
    from bridge_sim.scenario import load_scenario
    from diagnostic_msgs.msg import DiagnosticArray
    from driveby_ros.qos import latched_qos
    from std_msgs.msg import String
    from driveby_common.drive_bag import read_drive
    from visualization_msgs.msg import Marker, MarkerArray

    drive_yaml = config_file('driveby_bringup', 'drive.yaml')
    out = tmp_path / 'out'
    results, diagnostics, markers = [], [], []
    ros_probe.node.create_subscription(String, f'/{ESTIMATOR}/result',
                                       lambda m: results.append(m.data), latched_qos())
    ros_probe.node.create_subscription(MarkerArray, f'/{ESTIMATOR}/mode_shapes',
                                       markers.append, latched_qos())
    ros_probe.node.create_subscription(DiagnosticArray, '/diagnostics',
                                       diagnostics.append, 10)

    graph.start('modeshape_estimator', ESTIMATOR, name=ESTIMATOR,
                params_files=[config_file('driveby_bringup', 'estimator.yaml'),
                              drive_yaml],
                params={'max_passages': 1, 'output_dir': str(out)})
    graph.start('vehicle_sensor', 'vehicle_sensor_node', name='vehicle_sensor_node',
                params_files=[config_file('driveby_bringup', 'vehicle_sensor.yaml'),
                              drive_yaml],
                params={'accelerometer.ideal': True, 'position.ideal': True})
    node = ros_probe.node
    ros_probe.spin_until(
        lambda: (node.count_publishers('/vehicle/imu') >= 1
                 and node.count_subscribers('/vehicle/imu') >= 1
                 and node.count_subscribers('/vehicle/odom') >= 1),
        30.0, 'vehicle_sensor_node and the estimator on /vehicle/*', graph=graph,
        alive=[ESTIMATOR, 'vehicle_sensor_node'])

    # a bad value at run time is refused with a reason that names it; a good one is taken
    bad = ros_probe.set_parameter(ESTIMATOR, 'modes', 0)
    assert not bad.successful and 'modes' in bad.reason and '0' in bad.reason
    bad = ros_probe.set_parameter(ESTIMATOR, 'passage.min_margin_s', 100.0)
    assert not bad.successful and 'min_margin_s' in bad.reason
    bad = ros_probe.set_parameter(ESTIMATOR, 'reference', 'scenario:no_such_bridge')
    assert not bad.successful and 'no_such_bridge' in bad.reason
    good = ros_probe.set_parameter(ESTIMATOR, 'shape_scale_m', 2.0)
    assert good.successful, good.reason

    graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                params_files=[config_file('driveby_bringup', 'bridge_sim.yaml'), drive_yaml],
                params={'real_time_factor': RTF, 'settle_s': SETTLE_S})
    ros_probe.spin_until(lambda: node.count_publishers('/clock') >= 1, 30.0,
                         'bridge_sim_node', graph=graph, alive=['bridge_sim_node'])
    bad = ros_probe.set_parameter('bridge_sim_node', 'real_time_factor', 0.0)
    assert not bad.successful and 'real_time_factor' in bad.reason
    bad = ros_probe.set_parameter('bridge_sim_node', 'speed_m_s', 4.0)
    assert not bad.successful and 'read-only' in bad.reason.lower()

    ros_probe.spin_until(lambda: results, 120.0, 'a result on ~/result', graph=graph,
                         alive=['vehicle_sensor_node'])
    result = json.loads(results[-1])
    assert result['schema'] == 'modeshape_estimator/result/v1'
    assert result['passage']['gaps'] == []

    scenario = load_scenario('paper_2ms')
    fe_hz = BeamModel(scenario.bridge).modes(3).frequencies_hz
    modes = {m['mode']: m for m in result['modes']}
    assert sorted(modes) == [1, 2, 3]
    for n, f_hz in enumerate(fe_hz, start=1):
        assert modes[n]['frequency_hz'] == pytest.approx(f_hz, rel=0.01), f'mode {n}'
    assert modes[1]['mac'] >= 0.99
    assert len(modes[1]['positions_m']) == 21
    assert modes[1]['positions_m'][0] == pytest.approx(0.0)
    assert modes[1]['positions_m'][-1] == pytest.approx(30.0)

    # one line strip per mode in frame bridge: x = chainage, z = shape_scale_m (set to 2.0
    # at run time above) x shape
    ros_probe.spin_until(lambda: markers, 10.0, 'a MarkerArray on ~/mode_shapes')
    strips = [m for m in markers[-1].markers if m.type == Marker.LINE_STRIP]
    assert sorted(m.id for m in strips) == [1, 2, 3]
    for m in strips:
        assert m.header.frame_id == 'bridge'
        np.testing.assert_allclose([p.x for p in m.points], modes[m.id]['positions_m'])
        np.testing.assert_allclose([p.z for p in m.points],
                                   2.0 * np.asarray(modes[m.id]['shape']), rtol=1e-12)

    # the estimator stops by itself after max_passages=1, with exit code 0
    assert graph.wait(ESTIMATOR, timeout_s=30.0) == 0
    assert graph.wait('bridge_sim_node', timeout_s=60.0) == 0

    folder = out / 'passage_000'
    saved = json.loads((folder / 'result.json').read_text())
    assert saved['modes'][0]['frequency_hz'] == result['modes'][0]['frequency_hz']
    for name in ('shapes.png', 'spectrum.png'):
        assert (folder / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
    record = read_drive(folder / 'input_bag')
    t_s = (np.asarray(record.imu_t_ns) - record.imu_t_ns[0]) * 1e-9
    # the raw input holds the passage: it spans the crossing time (30 m at 2 m/s)
    assert t_s[-1] > 15.0
    assert np.all(np.diff(record.imu_t_ns) == 1_000_000)

    ours = [s for d in diagnostics for s in d.status if s.name.startswith(ESTIMATOR)]
    assert ours, 'no /diagnostics status from the estimator'
    keys = {kv.key for kv in ours[-1].values}
    assert {'state', 'progress_percent', 'passages_estimated'} <= keys
