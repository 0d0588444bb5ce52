"""
Beyond Table 1: the paper's bridge and vehicle at 12 and 16 m/s over the scenario's 5 m run-in.

The margins before entry and after exit last 0.31-0.42 s, less than one period of the
vehicle (2.075 Hz). The vehicle frequency must still come from them (a clean free vibration
pins it down, ``identification.vehicle_frequency``), not from the dominant peak of the
bridge part, which at these speeds is bridge mode 1; otherwise mode 1 is excluded as the
vehicle and lost (measured before: paper measure 0.95 at 12 m/s, 0.008 at 16 m/s).
"""
import numpy as np
import pytest

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference


@pytest.mark.parametrize('speed', [12.0, 16.0])
def test_high_speed_keeps_mode_1_and_the_vehicle_frequency(speed):
    sc = load_scenario('paper_2ms', speed_m_s=speed)
    sim = simulate(sc)
    t_ns = np.round(sim.time_s * 1e9).astype(np.int64)
    f = sim.body_acc_m_s2[:, 0] + sim.gravity_m_s2
    passages = extract_passages(t_ns, f, t_ns, sim.chainage_m[:, 0], sim.speed_m_s,
                                bridge_length_m=sc.bridge.length_m, source='high_speed')
    ref = fe_reference(sc, 3)
    r = estimate(passages[0], EstimatorConfig(), ref)
    fv = np.sqrt(170e3 / 1000.0) / (2 * np.pi)
    assert r.vehicle_frequency_source == 'off_bridge'
    assert r.vehicle_frequency_hz == pytest.approx(fv, rel=5e-3)
    assert [m.mode for m in r.modes] == [1, 2, 3]
    for m in r.modes:
        assert abs(m.frequency_hz / ref.frequency_hz(m.mode) - 1.0) < 0.01
        assert m.paper_mac >= 0.999
