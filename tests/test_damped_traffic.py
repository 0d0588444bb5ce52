"""
Damped paper bridge under Poisson traffic: many passages against one (issue 9).

``paper_damped_traffic``: the paper's bridge with 2 % Rayleigh damping (modes 1-2), kept
vibrating by random traffic in both directions, test vehicle at 2 m/s, ideal sensor.
Accuracy is the paper's Eq. 39 measure ``|a.b| / (|a||b|)`` at the 21 nodes against the
FE modes of the simulated bridge. The full study (10 seeds x 50 passages) is
``driveby_studies.multipass_study.study_damped_traffic``; this test uses one seed and 30
passages.
"""
import dataclasses

import numpy as np
import pytest

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_studies.multipass_study import passage_from_simulation
from modeshape_estimator.multipass import combine_passages, MultiPassConfig
from modeshape_estimator.passage.record import Direction
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference, paper_mac
from modeshape_estimator.trust import mode_trust

N_PASSES = 30


@pytest.fixture(scope='module')
def drives():
    sc = load_scenario('paper_damped_traffic', seed=0)
    passages, mid = [], []
    for i in range(N_PASSES):
        sim = simulate(sc, pass_index=i, record_bridge=True)
        passages.append(passage_from_simulation(sim))
        mid.append(sim.bridge_disp_m[:, sim.nodes_x_m.size // 2])
    return sc, passages, np.array(mid)


@pytest.fixture(scope='module')
def combined(drives):
    sc, passages, _ = drives
    ref = fe_reference(sc, 3)
    bands = [v for f in ref.frequencies_hz for v in (0.88 * f, 1.12 * f)]
    cfg = MultiPassConfig(search_bands_hz=tuple(bands), bootstrap=100)
    return combine_passages(passages, cfg, ref), ref


def test_traffic_keeps_the_bridge_in_a_stationary_random_state(drives):
    """Spin-up: mid-span variance over the first and last third of the runs agree."""
    _, _, mid = drives
    dyn = mid - mid.mean()
    n = dyn.shape[1] // 3
    ratio = np.var(dyn[:, :n]) / np.var(dyn[:, -n:])
    assert 0.6 < ratio < 1.6
    # and it vibrates: rms mid-span displacement of the order of the static deflection
    # of one 1-2 t vehicle (1-2 mm), not zero
    assert 1e-4 < np.std(dyn) < 1e-2


def test_many_passages_reach_the_paper_accuracy_where_one_passage_fails(drives, combined):
    sc, passages, _ = drives
    res, ref = combined
    m1, m2, m3 = res.modes
    assert m1.paper_mac >= 0.99
    assert m2.paper_mac >= 0.98
    # mode 3: signs from the node rule, support transients removed (was 0.33, signs of
    # the middle lobe wrong)
    assert m3.paper_mac >= 0.98
    for m in (m1, m2):
        curve = np.array(m.paper_mac_vs_n)
        assert curve.size == N_PASSES
        assert np.median(curve[:3]) < curve[-1] - 0.02
        assert m.bootstrap_paper_mac[0] <= m.paper_mac <= 1.0
    np.testing.assert_allclose([m.frequency_hz for m in res.modes], ref.frequencies_hz,
                               rtol=0.03)
    # the single-passage paper method on the same data
    cfg = EstimatorConfig(bridge_length_m=sc.bridge.length_m, modes=3)
    single = []
    for p in passages[:6]:
        one = estimate(p, cfg, ref)
        found = [m for m in one.modes if m.mode == 1]
        single.append(found[0].paper_mac if found else 0.0)
        if not found:
            continue
        # and the trust figure flags it (2 % damping, sustained random response)
        mm = found[0]
        tr = mode_trust(p.accel_m_s2, p.fs_hz, mm.band_hz, frequency_hz=mm.frequency_hz,
                        entry_index=p.entry_index, exit_index=p.exit_index,
                        damping_ratio=0.02)
        assert not tr.trusted
        # the result itself (default damping_ratio 0: no decay assumed) flags every mode
        # below the paper's accuracy too, also where the step fit ran and could not
        # explain the random response (fit_db low)
        for m in one.modes:
            assert not (m.trusted and m.paper_mac < 0.99), (m.mode, m.trust['reason'])
    assert np.median(single) < m1.paper_mac - 0.05


def test_trust_passes_the_paper_case_and_flags_a_damped_quiet_bridge():
    for damping, trusted in ((0.0, True), (0.02, False)):
        sc = load_scenario('paper_2ms', damping_ratio=damping)
        p = passage_from_simulation(simulate(sc))
        one = estimate(p, EstimatorConfig(), fe_reference(sc, 3))
        for m in one.modes[:2]:
            tr = mode_trust(p.accel_m_s2, p.fs_hz, m.band_hz, frequency_hz=m.frequency_hz,
                            entry_index=p.entry_index, exit_index=p.exit_index,
                            damping_ratio=damping)
            assert tr.trusted is trusted, (damping, m.mode, tr.reason)
            assert (m.paper_mac >= 0.99) is trusted
            if not trusted:
                assert 'decays' in tr.reason


def test_passages_in_both_directions_combine_like_passages_one_way(drives, combined):
    """
    Every other passage driven the other way: the same shapes as all driven one way.

    On this symmetric span under traffic in both lanes, a recorded drive with its odometry
    read as ``L - x`` is a crossing from chainage L to 0 (the record unchanged, each bin
    passed at the mirrored time). The combination works in bridge chainage, so the mixed
    set must reach the same accuracy against the FE modes as the one-way set, and the same
    shapes: a carrier offset turns the phase forward in time whichever way the bins are
    passed (it had been averaged with the opposite sign: mode 1 at 0.55).
    """
    sc, passages, _ = drives
    res, ref = combined
    length = sc.bridge.length_m
    mixed = [dataclasses.replace(p, chainage_m=length - p.chainage_m,
                                 direction=Direction.REVERSE) if i % 2 else p
             for i, p in enumerate(passages)]
    assert [p.direction for p in mixed[:2]] == [Direction.FORWARD, Direction.REVERSE]
    bands = [v for f in ref.frequencies_hz for v in (0.88 * f, 1.12 * f)]
    out = combine_passages(mixed, MultiPassConfig(search_bands_hz=tuple(bands), bootstrap=0),
                           ref)
    assert [m.mode for m in out.modes] == [m.mode for m in res.modes] == [1, 2, 3]
    for one_way, both in zip(res.modes, out.modes):
        assert both.n_passages == N_PASSES
        assert paper_mac(np.asarray(both.shape), np.asarray(one_way.shape)) >= 0.99
        assert both.paper_mac >= (0.99 if both.mode == 1 else 0.98), both.mode
        assert both.paper_mac >= one_way.paper_mac - 0.01, (both.mode, one_way.paper_mac)
        assert both.frequency_hz == pytest.approx(one_way.frequency_hz, rel=1e-3)
