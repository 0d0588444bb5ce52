"""
Whole-system accuracy on simulated passages of the seed paper's case (Sec. 5, Tables 1-2).

The paper's bridge and vehicle (``bridge_sim`` scenarios ``paper_2ms``, ``paper_4ms``,
``paper_8ms``, ``paper_traffic``), smooth road, ideal sensor: the specific force
``body_acc_m_s2[:, 0] + g`` and the true chainage go through the estimator's own passage
cutter and :func:`modeshape_estimator.pipeline.estimate`, unchanged. Shapes are compared at
the 21 nodes of the paper's 20-element mesh with the FE modes of the same bridge
(``bridge_sim.beam.BeamModel``) and with ``sin(n pi x / L)``, in the paper's Eq. 39 measure
``|a.b| / (|a| |b|)``.
"""
import numpy as np
import pytest

from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference, paper_mac, simply_supported

# Table 1 of the seed paper (its Eq. 39 measure), modes 1-3
TABLE_1 = {2.0: (0.9984, 0.9999, 0.9981), 4.0: (0.9998, 0.9955, 0.8858),
           8.0: (0.9997, 0.9790, 0.6824)}
GOAL = 0.999            # the goal for all nine
REACHED = 0.9999        # what this estimator reaches on every one of the nine (>= 0.99995)
SPEED_SCENARIOS = {2.0: 'paper_2ms', 4.0: 'paper_4ms', 8.0: 'paper_8ms'}


def run(name, **overrides):
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    scenario = load_scenario(name, **overrides)
    sim = simulate(scenario)
    t_ns = np.round(sim.time_s * 1e9).astype(np.int64)
    f = sim.body_acc_m_s2[:, 0] + sim.gravity_m_s2            # ideal accelerometer
    passages = extract_passages(t_ns, f, t_ns, sim.chainage_m[:, 0], sim.speed_m_s,
                                bridge_length_m=scenario.bridge.length_m, source=name)
    assert [p.status for p in passages] == ['complete']
    ref = fe_reference(scenario, 3)
    return scenario, passages[0], ref, estimate(passages[0], EstimatorConfig(), ref)


@pytest.fixture(scope='module')
def results():
    return {v: run(name) for v, name in SPEED_SCENARIOS.items()}


@pytest.mark.parametrize('speed', sorted(SPEED_SCENARIOS))
def test_shapes_beat_table_1_and_reach_the_goal(results, speed):
    scenario, passage, ref, r = results[speed]
    length = scenario.bridge.length_m
    nodes = np.linspace(0.0, length, 21)
    assert passage.samples == pytest.approx(length / speed * 1000.0, abs=2)
    assert [m.mode for m in r.modes] == [1, 2, 3]
    for m, paper in zip(r.modes, TABLE_1[speed]):
        assert np.allclose(m.positions_m, nodes)
        assert m.paper_mac >= paper
        assert m.paper_mac >= GOAL
        assert m.paper_mac >= REACHED
        assert m.mac == pytest.approx(m.paper_mac ** 2)
        # the paper's "theoretical" shapes, sin(n pi x / L)
        sine = simply_supported(length, 3, nodes)[m.mode - 1]
        assert paper_mac(m.shape, sine) >= REACHED


@pytest.mark.parametrize('speed', sorted(SPEED_SCENARIOS))
def test_frequencies_within_one_percent_of_fe(results, speed):
    _, _, ref, r = results[speed]
    for m in r.modes:
        fe = ref.frequency_hz(m.mode)
        assert m.reference_frequency_hz == fe
        assert abs(m.frequency_hz / fe - 1.0) < 0.01
        assert abs(m.unloaded_frequency_hz / fe - 1.0) < 0.015
    assert r.vehicle_frequency_source == 'off_bridge'
    fv = np.sqrt(170e3 / 1000.0) / (2 * np.pi)
    assert r.vehicle_frequency_hz == pytest.approx(fv, rel=2e-3)


@pytest.mark.parametrize('speed', sorted(SPEED_SCENARIOS))
def test_signs_right_away_from_the_nodes(results, speed):
    _, _, ref, r = results[speed]
    for m in r.modes:
        truth = np.array(m.reference_shape)
        est = np.array(m.shape)
        away = np.abs(truth) >= 0.1           # a tenth of the peak from any node
        assert np.all(np.sign(est[away]) == np.sign(truth[away]))
        assert np.max(np.abs(est - truth)) < 0.03


def test_slower_than_the_paper_1_m_s(results):
    # beyond Table 1: 30 s on the bridge; the FE deck's element-passing excitation (v / 1.5 m
    # and harmonics) puts lines below mode 1 that do not vanish at the supports
    _, _, ref, r = run('paper_2ms', speed_m_s=1.0)
    assert [m.mode for m in r.modes] == [1, 2, 3]
    for m in r.modes:
        assert m.paper_mac >= REACHED
        assert abs(m.frequency_hz / ref.frequency_hz(m.mode) - 1.0) < 0.01


@pytest.fixture(scope='module')
def traffic():
    return run('paper_traffic')


def test_traffic_frequencies_follow_the_mass_loading(traffic):
    # Three accompanying sprung masses (Table 2) on the deck raise mode 1 (vehicle
    # frequency below the bridge's): first-order bound with all four at mid-span,
    # df / f <= 4 (m_v / M_1) w_v^2 / (w_1^2 - w_v^2) / 2, M_1 = m L / 2.
    scenario, _, ref, r = traffic
    m_v, k_v = 1000.0, 170e3
    modal_mass = scenario.bridge.mass_per_length_kg_m * scenario.bridge.length_m / 2
    for m in r.modes:
        fe = ref.frequency_hz(m.mode)
        wv2, wb2 = k_v / m_v, (2 * np.pi * fe) ** 2
        bound = 4 * (m_v / modal_mass) * wv2 / (wb2 - wv2) / 2
        assert -0.005 <= m.frequency_hz / fe - 1.0 <= bound + 0.005


TRAFFIC_SEEDS = range(6)


@pytest.fixture(scope='module')
def traffic_seeds():
    """Seeds 0-5 of ``paper_traffic``: paper measure per mode (seed x mode) per setting."""
    settings = {'default': EstimatorConfig(),
                'envelope': EstimatorConfig(amplitude_steps=False),
                'carrier_only': EstimatorConfig(amplitude_steps=False, track_phase=False)}
    out = {k: [] for k in settings}
    results = {k: [] for k in settings}
    for seed in TRAFFIC_SEEDS:
        _, passage, ref, _ = run('paper_traffic', seed=seed)
        for k, cfg in settings.items():
            results[k].append(estimate(passage, cfg, ref))
            out[k].append([m.paper_mac for m in results[k][-1].modes])
    got = {k: np.array(v) for k, v in out.items()}
    got['results'] = results
    return got


def test_traffic_shapes_with_the_tracked_phase(traffic_seeds):
    """
    Table 2 traffic, seeds 0-5, the envelope alone: what tracking the phase adds.

    The other vehicles load the deck while they cross (mode 1's frequency rises by up to
    ~1.4 % per vehicle at mid-span: its phase drifts by radians against the carrier model),
    and each one leaving the deck adds free vibration of its own amplitude and phase. The
    tracked phase (``envelope.tracked_phase``) follows the drift; the amplitude steps at the
    exits remain. Measured (paper measure, 18 = 6 seeds x 3 modes): tracked phase median
    0.981, worst 0.62, 1 of 18 >= 0.999 (seed 2 mode 1: 0.819 -> 0.9994); carrier model only
    median 0.976, worst 0.61, none >= 0.999.
    """
    tracked, plain = traffic_seeds['envelope'], traffic_seeds['carrier_only']
    assert tracked.shape == (len(TRAFFIC_SEEDS), 3)
    # never worse than the carrier model alone (beyond the noise of the end values)
    assert np.all(tracked >= plain - 2e-3)
    assert np.median(tracked) >= np.median(plain) + 0.003
    assert np.median(tracked) >= 0.975
    assert np.min(tracked) >= 0.6
    # the drift-dominated case: mode 1 of seed 2 (two vehicles leave; its phase drifted by
    # ~3.5 rad in the first half) is recovered to the paper's level
    assert tracked[2, 0] >= 0.999 > plain[2, 0] + 0.1


def test_traffic_shapes_reach_the_paper(traffic_seeds):
    """
    Table 2 traffic, seeds 0-5: every mode of every seed at >= 0.999 with the step fit.

    The paper reports 0.9990 / 0.999 / 0.9994. The step fit is the default
    (``amplitude_steps``, :mod:`modeshape_estimator.events`). Each accompanying vehicle
    that leaves the deck during the passage steps the bridge's free vibration in every mode
    at once and kinks the deflection under the sensor; the fit finds the exits within
    ~0.09 s. Measured: median 0.99997, worst 0.99978 (seed 1 mode 3:
    three exits within 1.3 s, one nearly cancels mode 1's vibration; the envelope alone
    gives 0.62 for its mode 1).
    """
    steps, envelope = traffic_seeds['default'], traffic_seeds['envelope']
    assert steps.shape == (len(TRAFFIC_SEEDS), 3)
    assert np.all(steps >= 0.999)
    assert np.median(steps) >= 0.9999
    assert np.median(steps) > np.median(envelope) + 0.01


def test_traffic_trust_follows_the_step_fit(traffic_seeds):
    """
    The trust figure judges a step-fitted shape by the fit, not by the envelope's checks.

    With the envelope alone the traffic exits make the carrier wander and the energy of the
    two halves differ, and the trust figure flags shapes the step fit then gets right
    (>= 0.999 here): the flag and its warnings would be wrong. With steps found, each mode
    carries the fit's own figure (``fit_db``: fitted component over residual) and the stale
    envelope warnings are gone; the damped-traffic single passages, which the fit cannot
    explain, stay flagged (tests/test_damped_traffic.py).
    """
    flagged_before = 0
    for r_env, r in zip(traffic_seeds['results']['envelope'], traffic_seeds['results']['default']):
        flagged_before += sum(not m.trusted for m in r_env.modes)
        assert any('piecewise-constant modal amplitude' in w for w in r.warnings)
        for m in r.modes:
            assert m.trusted, m.trust['reason']
            assert not any(w.startswith(f'mode {m.mode}: the component carries') or
                           w.startswith(f'mode {m.mode}: shape not trusted') for w in r.warnings)
    assert flagged_before >= 6          # what the envelope's checks said of the same passages
