"""The sample drives in ``bags/``: listed, readable by independent tools, and up to date."""
from pathlib import Path
import re

from bridge_sim import simulate_cli
from bridge_sim.scenario import load_scenario, Scenario
import numpy as np
import pytest
from driveby_common import drive_bag as db
import yaml

BAGS = Path(__file__).resolve().parents[1] / 'bags'
#: bag name -> scenario it was simulated from
SAMPLES = {'paper_2ms': 'paper_2ms', 'paper_8ms': 'paper_8ms', 'paper_traffic': 'paper_traffic',
           'paper_rough_a': 'paper_rough_a', 'paper_2ms_ideal': 'paper_2ms'}


def test_readme_lists_every_sample_with_its_command():
    text = (BAGS / 'README.md').read_text()
    for name, scenario in SAMPLES.items():
        assert (BAGS / name / 'metadata.yaml').is_file(), name
        assert re.search(rf'simulate --scenario {scenario}\b.*--out bags/{name}\b', text), name
    listed = set(re.findall(r'--out bags/(\w+)', text))
    on_disk = {p.name for p in BAGS.iterdir() if (p / 'metadata.yaml').is_file()}
    assert listed == on_disk


@pytest.mark.parametrize('name', SAMPLES)
def test_sample_is_a_small_version_9_mcap_drive(name):
    path = BAGS / name
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    size_mb = sum(p.stat().st_size for p in path.iterdir()) / 1e6
    assert size_mb < 5.0
    rec = db.read_drive(path)
    assert rec.imu_t_ns.size > 1000 and rec.odom_t_ns.size > 100
    assert {'/vehicle/imu', '/vehicle/odom', '/bridge_sim/imu', '/bridge_sim/odom',
            '/bridge_sim/scenario'} <= set(rec.topic_names)
    # the vehicle crosses the whole bridge, at the scenario's speed
    scenario = Scenario.from_yaml(rec.scenario_yaml)
    assert rec.odom_x_m.min() < 0 < scenario.bridge.length_m < rec.odom_x_m.max()
    on = (rec.odom_x_m > 0) & (rec.odom_x_m < scenario.bridge.length_m)
    assert np.mean(rec.odom_v_m_s[on]) == pytest.approx(scenario.speed_m_s, rel=0.01)


@pytest.mark.parametrize('name', SAMPLES)
def test_sample_matches_todays_scenario_and_simulator(name):
    """A stale bag fails here: regenerate it with the command in bags/README.md."""
    rec = db.read_drive(BAGS / name, imu_topic='/bridge_sim/imu', odom_topic='/bridge_sim/odom')
    stored = Scenario.from_yaml(rec.scenario_yaml)
    assert stored == load_scenario(SAMPLES[name], seed=0), 'scenario definition changed'
    if name != 'paper_8ms':      # one full re-simulation is enough for the physics
        return
    sensor = simulate_cli.load_sensor(None, seed=0)
    drive = simulate_cli.simulate_drive(stored, sensor)
    np.testing.assert_array_equal(rec.imu_t_ns, drive.truth_t_ns)
    # the same physics to rounding: compiled kernels may round differently on another CPU
    # (vector width, fused multiply-add), by ~1e-12 of ~10 m/s^2
    np.testing.assert_allclose(rec.imu_z, drive.truth_f_m_s2, rtol=0.0, atol=1e-9)
    vehicle = db.read_drive(BAGS / name)
    np.testing.assert_array_equal(vehicle.imu_z, drive.imu_f_m_s2)
