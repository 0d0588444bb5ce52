"""
The truck drive over real DDS: simulator, sensor and estimator as separate processes.

``drive_truck.yaml`` (the launch file's parameters) with the 12 t two-axle truck at 8 m/s
on the paper's bridge (``truck_8ms``, smooth road), ideal sensors: bridge_sim_node publishes
``/bridge_sim/NAME/imu`` for each of the truck's four accelerometers, vehicle_sensor_node
turns them into ``/vehicle/NAME/imu``, and the estimator (``vehicle: scenario:truck_8ms``)
fits the bridge's modes with the truck's model. Targets (those of the offline route,
``tests/test_replay_two_axle.py``): MAC >= 0.99 per mode against the FE shapes and the
unloaded frequency within 1 % of the FE one, both computed here from ``bridge_sim``'s beam
model; ``replay`` of the passage bag the node recorded gives the same numbers (live ==
offline). A vehicle file that does not exist stops the node at start-up with exit code 2
and one line naming it.
"""
import io
import json

import numpy as np
import pytest

RTF = 0.5
"""Real-time factor: 4 accelerometers at 1 kHz and the odometry into vehicle_sensor_node,
about 4100 msg/s at RTF 1, above what it takes on an idle machine (~3000 msg/s); the chain
is lossless either way (back-pressure), this keeps the wall time of the waits predictable."""
SETTLE_S = 2.0
ESTIMATOR = 'modeshape_estimator_node'
SCENARIO = 'truck_8ms'
NAMES = ('body_front', 'body_rear', 'axle_front', 'axle_rear')
MAIN = '/vehicle/body_front/imu'


def _replay(*argv):
    from modeshape_estimator import replay_cli
    out, err = io.StringIO(), io.StringIO()
    code = replay_cli.main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.dds
def test_truck_drive_gives_the_fe_modes_live_as_offline(graph, ros_probe, tmp_path):
    from bridge_sim.beam import BeamModel
    from bridge_sim.scenario import load_scenario
    from diagnostic_msgs.msg import DiagnosticArray
    from driveby_bringup.local_graph import config_file
    from driveby_ros.qos import latched_qos
    from modeshape_estimator.reference import fe_reference, paper_mac
    from std_msgs.msg import String

    scenario = load_scenario(SCENARIO)
    assert tuple(a.name for a in scenario.vehicle.accelerometers) == NAMES
    fe_modes = BeamModel(scenario.bridge).modes(3)
    fe = fe_reference(scenario, 3)
    drive_yaml = config_file('driveby_bringup', 'drive_truck.yaml')
    out = tmp_path / 'out'
    results, diagnostics = [], []
    node = ros_probe.node
    node.create_subscription(String, f'/{ESTIMATOR}/result', lambda m: results.append(m.data),
                             latched_qos())
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)

    graph.start('modeshape_estimator', ESTIMATOR, name=ESTIMATOR,
                params_files=[config_file('driveby_bringup', 'estimator.yaml'), drive_yaml],
                params={'output_dir': str(out), 'diagnostics_period_s': 0.2,
                        'vehicle': f'scenario:{SCENARIO}',
                        'reference': f'scenario:{SCENARIO}'})
    graph.start('vehicle_sensor', 'vehicle_sensor_node', name='vehicle_sensor_node',
                params_files=[config_file('driveby_bringup', 'vehicle_sensor.yaml'),
                              drive_yaml],
                params={'accelerometer.ideal': True, 'position.ideal': True})
    ros_probe.spin_until(
        lambda: (all(node.count_subscribers(f'/vehicle/{n}/imu') >= 1
                     and node.count_publishers(f'/vehicle/{n}/imu') >= 1
                     and node.count_subscribers(f'/bridge_sim/{n}/imu') >= 1 for n in NAMES)
                 and node.count_subscribers('/vehicle/odom') >= 1),
        60.0, 'the estimator on every /vehicle/NAME/imu and the sensor on /bridge_sim/NAME/imu',
        graph=graph, alive=[ESTIMATOR, 'vehicle_sensor_node'])
    assert node.count_subscribers('/vehicle/imu') == 0     # cut on body_front, not /vehicle/imu

    graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                params_files=[config_file('driveby_bringup', 'bridge_sim.yaml'), drive_yaml],
                params={'scenario': SCENARIO, 'real_time_factor': RTF, 'settle_s': SETTLE_S})
    # the simulator publishes one truth stream per accelerometer of the two-axle scenario
    ros_probe.spin_until(
        lambda: all(node.count_publishers(f'/bridge_sim/{n}/imu') >= 1 for n in NAMES),
        30.0, 'bridge_sim_node publishing /bridge_sim/NAME/imu', graph=graph,
        alive=['bridge_sim_node'])
    assert node.count_publishers('/bridge_sim/imu') == 0
    ros_probe.spin_until(lambda: results, 120.0, 'a result on ~/result', graph=graph,
                         alive=['vehicle_sensor_node'])
    live = json.loads(results[-1])
    ours = []

    def two_axle_status():
        ours[:] = [s for d in diagnostics for s in d.status if s.name.startswith(ESTIMATOR)
                   and any(kv.key == 'two_axle_estimate' for kv in s.values)]
        return ours
    ros_probe.spin_until(two_axle_status, 10.0, 'the two-axle entries on /diagnostics',
                         graph=graph, alive=[ESTIMATOR])
    assert graph.wait('bridge_sim_node', timeout_s=60.0) == 0

    assert live['passage']['gaps'] == []
    assert any(w.startswith('two-axle model-based estimate from 4 accelerometers')
               for w in live['warnings'])
    assert [m['mode'] for m in live['modes']] == [1, 2, 3]
    for m, f_fe in zip(live['modes'], fe_modes.frequencies_hz):
        truth = fe.shapes_at(np.asarray(m['positions_m']))[m['mode'] - 1]
        assert paper_mac(np.asarray(m['shape']), truth) >= 0.99, m['mode']
        assert m['mac'] >= 0.99, m['mode']
        assert abs(m['unloaded_frequency_hz'] / f_fe - 1.0) < 0.01, m['mode']

    # /diagnostics: the estimate made, each mode's trust, fit figures, unloaded frequency
    values = {kv.key: kv.value for kv in ours[-1].values}
    assert values['two_axle_estimate'] == 'model (4 accelerometers)'
    assert values['two_axle_missing_streams'] == ''
    for m in live['modes']:
        k = m['mode']
        assert values[f'mode{k}_trusted'] == str(m['trusted'])
        assert float(values[f'mode{k}_unloaded_frequency_hz']) == pytest.approx(
            m['unloaded_frequency_hz'], abs=1e-4)
        assert float(values[f'mode{k}_fit_residual']) == pytest.approx(
            m['trust']['residual'], rel=1e-3)
        for key in ('fit_condition', 'frequency_std_hz', 'trust_reason'):
            assert values[f'mode{k}_{key}'] != '', key

    # offline: replay of the passage bag the node recorded, the same vehicle and settings
    bag = out / 'passage_000' / 'input_bag'
    vehicle = tmp_path / 'truck.yaml'
    vehicle.write_text(scenario.to_yaml())
    code, text, err = _replay(bag, '--imu-topic', MAIN, '--bridge-length', 30.0,
                              '--vehicle', vehicle, '--config', drive_yaml,
                              '--reference', 'none', '--json', tmp_path / 'r.json')
    assert code == 0, err
    offline = json.loads((tmp_path / 'r.json').read_text())
    assert offline['passage'] == dict(live['passage'], source=str(bag))
    for a, b in zip(offline['modes'], live['modes']):
        for key in ('frequency_hz', 'unloaded_frequency_hz', 'frequency_shift_hz', 'shape',
                    'envelope', 'band_hz', 'trusted', 'trust', 'positions_m'):
            assert a[key] == b[key], (a['mode'], key)


@pytest.mark.dds
def test_a_missing_vehicle_file_stops_the_node_with_one_line(graph, tmp_path):
    missing = tmp_path / 'no_such_truck.yaml'
    graph.start('modeshape_estimator', ESTIMATOR, name=ESTIMATOR,
                params={'vehicle': str(missing)})
    assert graph.wait(ESTIMATOR, timeout_s=60.0) == 2
    lines = [line for line in graph.processes[ESTIMATOR].output().splitlines()
             if 'invalid configuration' in line]
    assert len(lines) == 1, graph.processes[ESTIMATOR].output()
    assert f"vehicle='{missing}'" in lines[0] and 'No such file' in lines[0]
