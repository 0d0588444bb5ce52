"""Per-mode trust of a result reaches the estimator node's /diagnostics key/values."""
import math

from modeshape_estimator.node import mode_trust_values
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig


def _result(name, **overrides):
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    sim = simulate(load_scenario(name, **overrides))
    p = extract_passages(sim.t_ns, sim.specific_force_m_s2, sim.t_ns, sim.chainage_m[:, 0],
                         sim.speed_m_s, bridge_length_m=30.0)[0]
    return estimate(p, EstimatorConfig(modes=1))


def test_trusted_undamped_and_flagged_damped_passage():
    quiet = mode_trust_values(_result('paper_8ms'))
    assert quiet['mode1_trusted'] == 'True'
    assert float(quiet['mode1_snr_db']) >= 20.0 and quiet['mode1_trust_reason'] != ''
    # 2 % damping: the free vibration set off at entry decays over the crossing (trust.py)
    damped = mode_trust_values(_result('paper_8ms', damping_ratio=0.02))
    assert damped['mode1_trusted'] == 'False'
    assert 'deca' in damped['mode1_trust_reason']
    assert math.isfinite(float(damped['mode1_frequency_hz']))
