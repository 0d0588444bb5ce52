"""Methods beyond the seed paper on simulated drives (bridge_sim), against FE reference shapes.

Accuracy is the paper's Eq. 39 measure ``|a.b| / (|a| |b|)`` at the 21 nodes of the paper's
mesh, against the finite-element modes of the simulated bridge (an independent model of the
same beam). Each test prints the paper's method beside ours on the same drive.
"""
from dataclasses import replace

from bridge_sim.beam import BeamModel
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_studies import methods_study as S
from driveby_studies.drives import simulated_passage
from driveby_studies.tables import format_table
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
    p = simulated_passage(sim)
    ours = macs('contact_ls', p, sc)
    paper = macs('paper', p, sc)
    print(f'\n{speed:g} m/s  paper {np.round(paper, 5)}  contact_ls {np.round(ours, 5)}')
    assert np.all(ours >= 0.999)


def test_smooth_road_16_m_s(smooth_drives):
    # S_n = 0.07 for mode 1 and under two seconds on the bridge. Both hold >= 0.999: the
    # pipeline's envelope (end mirror, fitted carrier, the vehicle frequency from the
    # sub-cycle run-out) and the in-phase regression with the shape pinned at the
    # abutments; the regression's edge is on the modes whose S_n shifts the components
    # most against the band (mode 2 error 1 - MAC at most half the envelope's)
    sc, sim = smooth_drives[16.0]
    p = simulated_passage(sim)
    ours = macs('contact_ls', p, sc)
    paper = macs('paper', p, sc)
    print(f'\n16 m/s  paper {np.round(paper, 5)}  contact_ls {np.round(ours, 5)}')
    assert np.all(ours >= 0.999)
    assert np.all(paper >= 0.999)
    assert 1.0 - ours[1] <= 0.5 * (1.0 - paper[1])


def test_passage_only_record_needs_no_margins(smooth_drives):
    # the regression fits the bridge part only: no filter transients at entry and exit
    sc, sim = smooth_drives[8.0]
    p = simulated_passage(sim, margin_s=0.0)
    ours = macs('contact_ls', p, sc)
    paper = macs('paper', p, sc)
    print(f'\n8 m/s, no margins: paper {np.round(paper, 4)}  contact_ls {np.round(ours, 4)}')
    assert np.all(ours >= 0.999)
    assert ours[2] > paper[2]


def test_contact_point_recovery_matches_the_simulated_contact(smooth_drives):
    sc = load_scenario('paper_rough_a')
    sim = simulate(sc)
    p = simulated_passage(sim)
    u = M.contact_acceleration(p.accel_m_s2, p.fs_hz, sc.vehicle.axles[0])
    w = sim.contact_disp_m[:, 0]
    w_dd = np.empty_like(w)
    w_dd[1:-1] = (w[2:] - 2 * w[1:-1] + w[:-2]) * p.fs_hz ** 2
    sl = slice(p.entry_index, p.exit_index)
    # central differences of the Newmark states: agreement to a fraction of a per cent
    assert np.std(u[sl] - w_dd[sl]) < 0.01 * np.std(w_dd[sl])


def signed_envelope(passage, scenario, n_modes=3, positions=POS):
    """Paper-MAC of the pipeline's envelope with the signs of its shape (Eqs. 34-38 input)."""
    freqs, ref = reference(scenario, n_modes, positions)
    res, _ = M.paper_pipeline(passage, freqs, positions)
    return np.array([M.paper_mac(np.where(np.asarray(m.shape) < 0, -1.0, 1.0)
                                 * np.asarray(m.envelope), ref[i])
                     for i, m in enumerate(res.modes)])


def test_amplification_correction_at_16_m_s():
    # R_m (Eq. 38) divides the envelope's quadrature part (2 v phi' / w) out; 16 m/s with
    # 1 s margins (0.3 s are too short for the baseline to identify the vehicle frequency)
    sc = load_scenario('paper_2ms', speed_m_s=16.0, approach_m=16.0, exit_m=16.0)
    p = simulated_passage(simulate(sc))
    env = signed_envelope(p, sc)
    corr = macs('amplification', p, sc)
    print(f'\n16 m/s: paper envelope {np.round(env, 4)}  R_m-corrected {np.round(corr, 4)}')
    # modes 2-3 gain; mode 1 is over-corrected near the supports, where the baseline's odd
    # end mirror has already taken most of the quadrature part out (measured 0.9998 ->
    # 0.9984): the in-phase regression (contact_ls) is the better cure at speed
    assert np.all(corr[1:] > env[1:])


def test_speed_varying_20_percent():
    sc = load_scenario('paper_2ms', speed_m_s=4.0, speed_variation=0.2)
    p = simulated_passage(simulate(sc))
    assert np.ptp(p.speed_m_s) > 0.39 * 4.0     # really +/- 20 %
    ours = macs('contact_ls', p, sc)
    paper = macs('paper', p, sc)
    env = signed_envelope(p, sc)
    r_a = macs('speed', p, sc)
    print(f'\n+/-20 % speed: paper {np.round(paper, 4)}  its envelope {np.round(env, 4)}  '
          f'R_A {np.round(r_a, 4)}  contact_ls {np.round(ours, 4)}')
    assert np.all(ours >= 0.999)
    # the bridge's free vibration keeps the amplitude it got at entry: rescaling the envelope
    # with the instantaneous speed (Eq. 35) distorts it
    assert np.all(r_a < env)


def test_signed_shapes_of_a_two_span_bridge():
    sc = load_scenario('two_span')
    pos = np.linspace(0.0, 60.0, 41)
    p = simulated_passage(simulate(sc))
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
    return sc, simulated_passage(simulate(sc))


def test_rough_road_two_masses(rough_pair):
    sc, p2 = rough_pair
    p1 = replace(p2, accel_m_s2=p2.accel_m_s2[:, 0], chainage_m=p2.chainage_m[:, 0])
    paper = macs('paper', p1, sc)
    res_ls = macs('residual_ls', p2, sc)
    res_fm = macs('residual_fm', p2, sc)
    print(f'\nISO A, 2 m/s: paper {np.round(paper, 4)}  residual_ls {np.round(res_ls, 4)}  '
          f'residual_fm {np.round(res_fm, 4)}')
    assert np.all(res_fm >= np.array([0.99, 0.98, 0.95]))
    assert np.all(res_fm > paper)


def test_accuracy_table_function():
    rows = S.study_accuracy_table(speeds_m_s=(8.0,), noise_ug_rthz=(1.0, 1000.0), seeds=(0,),
                                  methods=('contact_ls',), damping_ratio=0.0)
    assert [(r['noise_ug_rthz'], r['mode']) for r in rows] == [
        (1.0, 1), (1.0, 2), (1.0, 3), (1000.0, 1), (1000.0, 2), (1000.0, 3)]
    text = format_table(rows)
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
    p2 = simulated_passage(simulate(sc))
    kw = dict(n_modes=4, positions=pos, mode_numbers=[2, 2, 4, 4])
    res_ls = macs('residual_ls', p2, sc, **kw)
    res_fm = macs('residual_fm', p2, sc, start_shapes=starts, **kw)
    print(f'\ntwo-span ISO A: residual_ls {np.round(res_ls, 4)}  '
          f'residual_fm (FE starts) {np.round(res_fm, 4)}')
    assert np.all(res_fm >= 0.99)
    assert np.all(res_fm > res_ls)


def test_reproduce_studies_write_tables_and_figures(tmp_path):
    # make reproduce's studies, shrunk to one speed / one road / one noise draw
    rows = S.reproduce_studies(
        tmp_path, smooth=dict(speeds_m_s=(8.0,), speed_variations=(0.0,)),
        rough=dict(seeds=(0,)),
        accuracy=dict(speeds_m_s=(8.0,), noise_ug_rthz=(10.0,), seeds=(0,)))
    for key in ('smooth', 'rough', 'accuracy'):
        png = (tmp_path / f'methods_{key}.png').read_bytes()
        assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 10000
        text = (tmp_path / f'methods_{key}.txt').read_text()
        assert "paper's method vs ours" in text
        found = {r['method'] for r in rows[key]}
        assert 'paper' in found and set(S.OURS[key]) & found
        assert all(0.0 <= r['worst'] <= r['median'] <= 1.0 for r in rows[key])
    assert {r['mode'] for r in rows['rough']} == {1, 2, 3}


def test_studies_baseline_is_the_pipeline():
    # the studies' "paper" is what method: paper gives a user (pipeline.estimate with the
    # default EstimatorConfig), here on the estimator's own passage cutter
    from modeshape_estimator.passage import extract_passages
    from modeshape_estimator.pipeline import estimate, EstimatorConfig
    from modeshape_estimator.reference import fe_reference
    rows = S.study_smooth(speeds_m_s=(4.0,), speed_variations=(0.0,), methods=('paper',))
    sc = load_scenario('paper_2ms', speed_m_s=4.0, approach_m=5.0, exit_m=5.0)
    sim = simulate(sc)
    p = [q for q in extract_passages(sim.t_ns, sim.specific_force_m_s2, sim.t_ns,
                                     sim.chainage_m[:, 0], sim.speed_m_s,
                                     bridge_length_m=30.0) if q.ok][0]
    res = estimate(p, EstimatorConfig(), fe_reference(sc, 3))
    # same drive, record cut with other margins: the same shapes to 1e-4 (paper-MAC)
    for r, m in zip(rows, res.modes):
        assert abs(r['median'] - m.paper_mac) < 1e-4


def test_force_model_keeps_the_regression_for_a_steady_free_vibration(smooth_drives):
    # undamped bridge, smooth road: the modal amplitude the wheel forces give is steady, so
    # the force model is not fitted and the regression's shapes are returned as they are
    sc, sim = smooth_drives[8.0]
    p = simulated_passage(sim)
    freqs, _ = reference(sc)
    fm = M.estimate_shapes('contact_fm', p, sc.vehicle.axles[0], freqs, POS).shapes
    ls = M.estimate_shapes('contact_ls', p, sc.vehicle.axles[0], freqs, POS).shapes
    assert np.array_equal(fm, ls)


@pytest.mark.parametrize('speed', [4.0, 8.0])
def test_force_model_follows_the_decay_of_a_damped_bridge(speed):
    # 2 % damping: the free vibration set off at entry decays along the crossing (mode 1:
    # exp(-zeta w L / v) = 0.028 at 4 m/s), which bends the envelope of the paper and the
    # regression alike; the force model fits the decay (ideal sensor, 1 s margins)
    sc = load_scenario('paper_2ms', speed_m_s=speed, damping_ratio=0.02, approach_m=speed,
                       exit_m=speed)
    p = simulated_passage(simulate(sc))
    paper = macs('paper', p, sc)
    ls = macs('contact_ls', p, sc)
    fm = macs('contact_fm', p, sc)
    print(f'\n{speed:g} m/s, 2 % damping: paper {np.round(paper, 4)}  contact_ls '
          f'{np.round(ls, 4)}  contact_fm {np.round(fm, 4)}')
    assert paper[0] < 0.96 and ls[0] < 0.96
    assert fm[0] >= 0.999
