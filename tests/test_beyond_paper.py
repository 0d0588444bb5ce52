"""Methods beyond the seed paper on simulated drives (bridge_sim), against FE reference shapes.

Accuracy is the paper's Eq. 39 measure ``|a.b| / (|a| |b|)`` at the 21 nodes of the paper's
mesh, against the finite-element modes of the simulated bridge (an independent model of the
same beam). Each test prints the paper's method beside ours on the same drive.
"""
from bridge_sim.beam import BeamModel
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from modeshape_estimator import methods as M
import numpy as np
import pytest

POS = np.linspace(0.0, 30.0, 21)
AXLE = {'mass_kg': 1000.0, 'stiffness_n_m': 170000.0}


def reference(scenario, n_modes=3, positions=POS):
    modes = BeamModel(scenario.bridge).modes(n_modes)
    return modes.frequencies_hz, modes.shapes_at(positions).T


def macs(method, passage, scenario, n_modes=3, positions=POS, **kw):
    freqs, ref = reference(scenario, n_modes, positions)
    out = M.estimate_shapes(method, passage, scenario.vehicle.axles[0], freqs, positions, **kw)
    return np.array([M.paper_mac(out.shapes[i], ref[i]) for i in range(n_modes)])


@pytest.fixture(scope='module')
def smooth_drives():
    out = {}
    for v in (2.0, 4.0, 8.0, 16.0):
        sc = load_scenario('paper_2ms', speed_m_s=v)
        out[v] = (sc, simulate(sc))
    return out


@pytest.mark.parametrize('speed', [2.0, 4.0, 8.0])
def test_smooth_road_contact_regression_reaches_0999(smooth_drives, speed):
    sc, sim = smooth_drives[speed]
    p = M.passage_from_simulation(sim)
    ours = macs('contact_ls', p, sc)
    paper = macs('paper', p, sc)
    print(f'\n{speed:g} m/s  paper {np.round(paper, 5)}  contact_ls {np.round(ours, 5)}')
    assert np.all(ours >= 0.999)


def test_smooth_road_16_m_s(smooth_drives):
    # S_n = 0.07 for mode 1 and under two seconds on the bridge: the paper's envelope drops,
    # the in-phase regression with the shape pinned at the abutments holds
    sc, sim = smooth_drives[16.0]
    p = M.passage_from_simulation(sim)
    ours = macs('contact_ls', p, sc)
    paper = macs('paper', p, sc)
    print(f'\n16 m/s  paper {np.round(paper, 5)}  contact_ls {np.round(ours, 5)}')
    assert np.all(ours >= 0.999)
    assert np.all(ours > paper)


def test_passage_only_record_needs_no_margins(smooth_drives):
    # the regression fits the bridge part only: no filter transients at entry and exit
    sc, sim = smooth_drives[8.0]
    p = M.passage_from_simulation(sim, margin_s=0.0)
    ours = macs('contact_ls', p, sc)
    paper = macs('paper', p, sc)
    print(f'\n8 m/s, no margins: paper {np.round(paper, 4)}  contact_ls {np.round(ours, 4)}')
    assert np.all(ours >= 0.999)
    assert ours[2] > paper[2]


def test_contact_point_recovery_matches_the_simulated_contact(smooth_drives):
    sc = load_scenario('paper_rough_a')
    sim = simulate(sc)
    p = M.passage_from_simulation(sim)
    u = M.contact_acceleration(p.accel_m_s2, p.fs_hz, sc.vehicle.axles[0])
    w = sim.contact_disp_m[:, 0]
    w_dd = np.empty_like(w)
    w_dd[1:-1] = (w[2:] - 2 * w[1:-1] + w[:-2]) * p.fs_hz ** 2
    sl = slice(p.entry_index, p.exit_index)
    # central differences of the Newmark states: agreement to a fraction of a per cent
    assert np.std(u[sl] - w_dd[sl]) < 0.01 * np.std(w_dd[sl])


def test_amplification_correction_improves_the_paper_at_16_m_s(smooth_drives):
    sc, sim = smooth_drives[16.0]
    p = M.passage_from_simulation(sim)
    paper = macs('paper', p, sc)
    corr = macs('amplification', p, sc)
    print(f'\n16 m/s: paper {np.round(paper, 4)}  R_m-corrected {np.round(corr, 4)}')
    assert np.all(corr > paper)


def test_speed_varying_20_percent():
    sc = load_scenario('paper_2ms', speed_m_s=4.0, speed_variation=0.2)
    p = M.passage_from_simulation(simulate(sc))
    assert np.ptp(p.speed_m_s) > 0.39 * 4.0     # really +/- 20 %
    ours = macs('contact_ls', p, sc)
    paper = macs('paper', p, sc)
    r_a = macs('speed', p, sc)
    print(f'\n+/-20 % speed: paper {np.round(paper, 4)}  R_A {np.round(r_a, 4)}  '
          f'contact_ls {np.round(ours, 4)}')
    assert np.all(ours >= 0.999)
    # the bridge's free vibration keeps the amplitude it got at entry: rescaling the envelope
    # with the instantaneous speed (Eq. 35) distorts it
    assert np.all(r_a < paper)


def test_signed_shapes_of_a_two_span_bridge():
    sc = load_scenario('two_span')
    pos = np.linspace(0.0, 60.0, 41)
    p = M.passage_from_simulation(simulate(sc))
    ours = macs('contact_ls', p, sc, n_modes=4, positions=pos, mode_numbers=[2, 2, 4, 4])
    print(f'\ntwo-span, 4 modes: contact_ls {np.round(ours, 5)}')
    # signed (no |.|, no judgment) against the FE modes, nodes at the middle support and in
    # the spans
    assert np.all(ours >= 0.999)


@pytest.fixture(scope='module')
def rough_pair():
    spacing, _ = M.recommend_spacing(reference(load_scenario('paper_rough_a'))[0], 2.0,
                                     min_m=0.5, max_m=4.0)
    sc = load_scenario('paper_rough_a', seed=3,
                       vehicle={'axles': [AXLE, AXLE], 'offsets_m': [0.0, spacing]})
    return sc, M.passage_from_simulation(simulate(sc))


def test_rough_road_two_masses(rough_pair):
    sc, p2 = rough_pair
    p1 = p2._replace(accel_m_s2=p2.accel_m_s2[:, 0], chainage_m=p2.chainage_m[:, 0])
    paper = macs('paper', p1, sc)
    res_ls = macs('residual_ls', p2, sc)
    res_fm = macs('residual_fm', p2, sc)
    print(f'\nISO A, 2 m/s: paper {np.round(paper, 4)}  residual_ls {np.round(res_ls, 4)}  '
          f'residual_fm {np.round(res_fm, 4)}')
    assert np.all(res_fm >= np.array([0.99, 0.98, 0.95]))
    assert np.all(res_fm > paper)


def test_accuracy_table_function():
    rows = M.study_accuracy_table(speeds_m_s=(8.0,), noise_ug_rthz=(1.0, 1000.0), seeds=(0,),
                                  methods=('contact_ls',), damping_ratio=0.0)
    assert [(r['noise_ug_rthz'], r['mode']) for r in rows] == [
        (1.0, 1), (1.0, 2), (1.0, 3), (1000.0, 1), (1000.0, 2), (1000.0, 3)]
    text = M.format_table(rows)
    assert 'contact_ls' in text and len(text.splitlines()) == 7
    good = {r['mode']: r['median'] for r in rows if r['noise_ug_rthz'] == 1.0}
    bad = {r['mode']: r['median'] for r in rows if r['noise_ug_rthz'] == 1000.0}
    # a 1 micro-g/rtHz sensor resolves mode 1 at 8 m/s; 1 milli-g/rtHz buries mode 3
    # (about 3e-5 m/s^2 at this speed) in noise
    assert good[1] > 0.999
    assert bad[3] < good[3]


def test_methods_take_the_pipelines_passage(smooth_drives):
    # the estimator's own passage cutter (uniform clock, specific force with gravity, margins)
    from modeshape_estimator.passage import extract_passages
    sc, sim = smooth_drives[4.0]
    found = [p for p in extract_passages(sim.t_ns, sim.specific_force_m_s2, sim.t_ns,
                                         sim.chainage_m[:, 0], sim.speed_m_s,
                                         bridge_length_m=sc.bridge.length_m) if p.ok]
    assert len(found) == 1
    ours = macs('contact_ls', found[0], sc)
    assert np.all(ours >= 0.999)


def test_apply_method_on_the_pipelines_result(smooth_drives):
    # hook for pipeline.estimate: baseline frequencies in, the method's shapes out
    from modeshape_estimator.passage import extract_passages
    from modeshape_estimator.pipeline import estimate
    from modeshape_estimator.reference import fe_reference
    sc, sim = smooth_drives[8.0]
    p = [q for q in extract_passages(sim.t_ns, sim.specific_force_m_s2, sim.t_ns,
                                     sim.chainage_m[:, 0], sim.speed_m_s,
                                     bridge_length_m=sc.bridge.length_m) if q.ok][0]
    base = estimate(p, reference=fe_reference(sc, 3))
    out = M.apply_method(base, 'contact_ls', p, sc.vehicle.axles[0])
    assert [m.mode for m in out.modes] == [m.mode for m in base.modes]
    assert any('contact_ls' in w for w in out.warnings)
    for m, b in zip(out.modes, base.modes):
        assert m.paper_mac >= 0.999
        assert m.positions_m == b.positions_m
        assert abs(m.frequency_hz - b.frequency_hz) < 0.02 * b.frequency_hz
    assert M.apply_method(base, 'paper', p, sc.vehicle.axles[0]) is base


def test_rough_two_span_force_model_with_model_starting_shapes():
    # a bridge whose shapes are not sin(n pi x / L): the force model's fit is only as good
    # as its starting basin; FE modes as starting shapes (the fit itself is from the data)
    sc = load_scenario('two_span', seed=1, roughness='A', approach_m=20.0,
                       vehicle={'axles': [AXLE, AXLE], 'offsets_m': [0.0, 0.725]})
    pos = np.linspace(0.0, 60.0, 41)
    modes = BeamModel(sc.bridge).modes(4)
    starts = [lambda q, i=i: modes.shapes_at(np.clip(q, 0.0, 60.0))[..., i] for i in range(4)]
    p2 = M.passage_from_simulation(simulate(sc))
    kw = dict(n_modes=4, positions=pos, mode_numbers=[2, 2, 4, 4])
    res_ls = macs('residual_ls', p2, sc, **kw)
    res_fm = macs('residual_fm', p2, sc, start_shapes=starts, **kw)
    print(f'\ntwo-span ISO A: residual_ls {np.round(res_ls, 4)}  '
          f'residual_fm (FE starts) {np.round(res_fm, 4)}')
    assert np.all(res_fm >= 0.99)
    assert np.all(res_fm > res_ls)
