"""Single nodes as processes: start-up rejection, clean Ctrl-C, diagnostics, shm clean-up."""
import os
from pathlib import Path
import signal

import pytest


def _start_sim(graph, **params):
    from driveby_bringup.local_graph import config_file
    return graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                       params_files=[config_file('driveby_bringup', 'bridge_sim.yaml')],
                       params=params)


@pytest.mark.dds
@pytest.mark.parametrize('params, words', [
    ({'real_time_factor': -1.0}, ('real_time_factor', '-1.0', '0.01', '50.0')),
    ({'real_time_factor': 2}, ('real_time_factor', 'double')),       # int for a double
    ({'roughness': 'Z'}, ('roughness', "'Z'")),
    ({'scenario': 'no_such_scenario'}, ('no_such_scenario', 'paper_2ms')),
], ids=['out_of_range', 'wrong_type', 'bad_choice', 'unknown_scenario'])
def test_bridge_sim_rejects_bad_parameters_at_start_up(graph, params, words):
    _start_sim(graph, **params)
    code = graph.wait('bridge_sim_node', timeout_s=60.0)
    out = graph.processes['bridge_sim_node'].output()
    assert code == 2, out
    fatal = [line for line in out.splitlines() if '[FATAL]' in line]
    assert fatal, out
    for word in words:
        assert word in fatal[0], fatal[0]


@pytest.mark.dds
def test_bridge_sim_stops_cleanly_on_ctrl_c(graph):
    # waits for subscribers that never come, then gets SIGINT like a Ctrl-C
    _start_sim(graph, wait_for_subscribers=3, wait_timeout_s=600.0)
    graph.wait_for_line('bridge_sim_node', 'real_time_factor', timeout_s=60.0)
    codes = graph.stop()
    assert codes['bridge_sim_node'] == 0, graph.processes['bridge_sim_node'].output()


@pytest.mark.dds
def test_estimator_reports_unwritable_output_dir_and_keeps_running(graph, ros_probe,
                                                                   tmp_path):
    from driveby_bringup.local_graph import config_file
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    blocker = tmp_path / 'not_a_folder'
    blocker.write_text('a file where the output folder should be')
    seen = []
    ros_probe.node.create_subscription(DiagnosticArray, '/diagnostics', seen.append, 10)
    graph.start('modeshape_estimator', 'modeshape_estimator_node',
                name='modeshape_estimator_node',
                params_files=[config_file('driveby_bringup', 'estimator.yaml')],
                params={'output_dir': str(blocker / 'out')})

    def errors():
        return [s for d in seen for s in d.status
                if s.name.startswith('modeshape_estimator_node')
                and s.level == DiagnosticStatus.ERROR]
    ros_probe.spin_until(errors, 60.0, 'an ERROR status on /diagnostics', graph=graph,
                         alive=['modeshape_estimator_node'])
    status = errors()[-1]
    assert 'output_dir' in status.message and str(blocker) in status.message
    ros_probe.spin_for(1.5)
    graph.check_alive('modeshape_estimator_node')          # still running
    assert graph.stop()['modeshape_estimator_node'] == 0   # and stops cleanly on SIGINT


@pytest.mark.dds
def test_graph_removes_shared_memory_of_a_killed_process(graph, ros_probe):
    from driveby_bringup.local_graph import _shm_files_of, config_file, SHM_DIR
    proc = graph.start('vehicle_sensor', 'vehicle_sensor_node', name='vehicle_sensor_node',
                       params_files=[config_file('driveby_bringup', 'vehicle_sensor.yaml')])
    node = ros_probe.node
    ros_probe.spin_until(lambda: node.count_publishers('/vehicle/imu') >= 1, 60.0,
                         'vehicle_sensor_node', graph=graph, alive=['vehicle_sensor_node'])
    graph.sample_shm()
    # its own segments: those whose lock file (_el) it holds (it also maps the probe's)
    own = {n[:-3] for n in _shm_files_of(proc.pid)[1] if n.endswith('_el') and 'port' not in n}
    assert own, 'the node holds no Fast DDS segment of its own (is SHM transport off?)'
    assert all((SHM_DIR / n).exists() for n in own)
    os.kill(proc.pid, signal.SIGKILL)
    assert graph.wait('vehicle_sensor_node', timeout_s=10.0) == -signal.SIGKILL
    assert all((SHM_DIR / n).exists() for n in own)       # a killed process leaves them
    graph.stop()
    left = [n for n in own if (SHM_DIR / n).exists() or (SHM_DIR / (n + '_el')).exists()]
    assert not left, f'left in {SHM_DIR}: {left}'
    assert set(own) <= {Path(n).name for n in graph.removed_shm}
