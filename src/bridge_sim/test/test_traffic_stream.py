"""Poisson traffic stream: arrival statistics, kinematics, symmetry, reference solver, scenario."""
import numpy as np
import pytest
from scipy import stats

from bridge_sim.errors import ConfigError
from bridge_sim.scenario import load_scenario, Scenario
from bridge_sim.simulation import simulate
from bridge_sim.traffic import draw_stream, StreamVehicle, TrafficStreamConfig
from bridge_sim.vehicle import SprungMass

L = 30.0


def test_arrivals_are_poisson_with_drawn_properties_in_range():
    """Counts ~ Poisson(rate T) per lane, headways exponential (KS), draws in range."""
    cfg = TrafficStreamConfig(rate_per_lane_hz=0.5, spinup_s=0.0, mass_range_kg=(900, 1800),
                              frequency_range_hz=(1.6, 2.4), speed_range_m_s=(6.0, 12.0),
                              damping_ratio=0.1)
    t_end = 4000.0
    veh = draw_stream(cfg, np.random.default_rng(3), t_end_s=t_end, length_m=L)
    for lane in ('forward', 'reverse'):
        t = np.array([v.entry_time_s for v in veh if v.lane == lane])
        n_exp = 0.5 * t_end
        assert abs(t.size - n_exp) < 4 * np.sqrt(n_exp)
        head = np.diff(np.concatenate([[0.0], t]))
        assert stats.kstest(head, 'expon', args=(0, 2.0)).pvalue > 1e-3
        assert np.all((t >= 0) & (t <= t_end))
    m = np.array([v.vehicle.mass_kg for v in veh])
    f = np.array([v.vehicle.frequency_hz for v in veh])
    zeta = np.array([v.vehicle.damping_ratio for v in veh])
    sp = np.array([v.speed_m_s for v in veh])
    assert m.min() >= 900 and m.max() <= 1800 and f.min() >= 1.6 and f.max() <= 2.4
    assert sp.min() >= 6.0 and sp.max() <= 12.0
    np.testing.assert_allclose(zeta, 0.1, rtol=1e-9)
    # uniform draws: the mean sits mid-range (4 sigma of a uniform mean)
    assert abs(m.mean() - 1350) < 4 * 900 / np.sqrt(12 * m.size)
    assert draw_stream(TrafficStreamConfig(), 0, t_end_s=10.0, length_m=L) == ()


def test_stream_draws_are_seeded_and_start_before_the_run():
    cfg = TrafficStreamConfig(rate_per_lane_hz=0.2, spinup_s=30.0)
    a = draw_stream(cfg, np.random.default_rng(1), t_end_s=20.0, length_m=L)
    b = draw_stream(cfg, np.random.default_rng(1), t_end_s=20.0, length_m=L)
    c = draw_stream(cfg, np.random.default_rng(2), t_end_s=20.0, length_m=L)
    assert a == b and a != c
    t = np.array([v.entry_time_s for v in a])
    assert np.all((t >= -30.0) & (t <= 20.0)) and np.any(t < 0)


@pytest.mark.parametrize('lane', ['forward', 'reverse'])
def test_stream_vehicle_motion(lane):
    """Forward enters at 0 and leaves at L, reverse the other way; held (v = 0) outside."""
    v = StreamVehicle(SprungMass(1000.0, 1.5e5), 10.0, lane, 2.0)
    t = np.array([0.0, 1.0, 2.0, 3.5, 5.0, 10.0])
    x, sp = v.motion(t, L, 5.0)
    fwd = np.array([-5.0, -5.0, 0.0, 15.0, 30.0, 35.0])
    expect = fwd if lane == 'forward' else L - fwd
    np.testing.assert_allclose(x, expect, atol=1e-12)
    sign = 1.0 if lane == 'forward' else -1.0
    np.testing.assert_allclose(sp, [0.0, 0.0, 10 * sign, 10 * sign, 10 * sign, 0.0])


def _quiet_test_vehicle(sc, **stream):
    """Paper bridge with a negligible test vehicle (1 mg) and a stream of given options."""
    tiny = {'axles': [{'mass_kg': 1e-6, 'stiffness_n_m': 1e-3}], 'offsets_m': [0.0]}
    cfg = dict(rate_per_lane_hz=0.4, spinup_s=3.0, speed_range_m_s=[10.0, 15.0])
    cfg.update(stream)
    return load_scenario(sc, vehicle=tiny, speed_m_s=20.0, approach_m=1.0, exit_m=1.0,
                         damping_ratio=0.02, traffic_stream=cfg, seed=4)


def test_reverse_lane_is_the_mirror_image_of_the_forward_lane():
    """Same draws on the reverse lane load the deck mirrored: u_rev(x) = u_fwd(L - x)."""
    fwd = simulate(_quiet_test_vehicle('paper_2ms', lanes=['forward']), record_bridge=True)
    rev = simulate(_quiet_test_vehicle('paper_2ms', lanes=['reverse']), record_bridge=True)
    on = (fwd.traffic_chainage_m > 0) & (fwd.traffic_chainage_m < L)
    assert np.any(on)
    scale = np.max(np.abs(fwd.bridge_disp_m))
    assert scale > 1e-5          # a 1 t vehicle deflects the deck by ~1 mm at mid-span
    np.testing.assert_allclose(rev.bridge_disp_m, fwd.bridge_disp_m[:, ::-1],
                               atol=1e-6 * scale)
    np.testing.assert_allclose(rev.traffic_chainage_m, L - fwd.traffic_chainage_m,
                               atol=1e-9)
    assert np.all(rev.traffic_speed_m_s < 0) and np.all(fwd.traffic_speed_m_s > 0)


def test_stream_fast_path_equals_dense_reference_and_spins_up():
    """Both lanes, damped stream vehicles, rough road: fast path = dense solve (1e-9)."""
    sc = _quiet_test_vehicle('paper_2ms', damping_ratio=0.2).with_overrides(
        vehicle={'mass_kg': 1000.0, 'stiffness_n_m': 170e3}, roughness='B', dt_s=0.002)
    fast = simulate(sc, record_bridge=True)
    ref = simulate(sc, record_bridge=True, reference=True)
    for key in ('body_acc_m_s2', 'contact_force_n', 'bridge_disp_m',
                'traffic_contact_force_n'):
        a, b = getattr(fast, key), getattr(ref, key)
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), key
    # A stream vehicle off the deck carries its own weight only (smooth far approach);
    # the bridge is already moving at step 0 because the stream ran during spin-up.
    assert np.max(np.abs(fast.bridge_disp_m[0])) > 0
    moving = np.abs(fast.traffic_chainage_m - L / 2) < L / 2
    assert moving.sum(axis=0).max() > 0


def test_independent_streams_per_pass_index():
    sc = _quiet_test_vehicle('paper_2ms')
    redraw = sc.with_overrides(redraw_per_pass=True)
    a, b = simulate(redraw, pass_index=0), simulate(redraw, pass_index=1)
    assert a.traffic_speed_m_s.size != b.traffic_speed_m_s.size or not np.allclose(
        a.traffic_speed_m_s, b.traffic_speed_m_s)
    np.testing.assert_array_equal(simulate(redraw, pass_index=1).body_acc_m_s2,
                                  b.body_acc_m_s2)
    same = simulate(sc, pass_index=1)
    np.testing.assert_array_equal(same.traffic_speed_m_s, simulate(sc).traffic_speed_m_s)


def test_damped_traffic_scenario_and_validation():
    sc = load_scenario('paper_damped_traffic')
    assert sc.bridge.damping.ratios == (0.02, 0.02) and sc.bridge.damping.modes == (1, 2)
    assert sc.traffic_stream.enabled and set(sc.traffic_stream.lanes) == {'forward',
                                                                          'reverse'}
    assert sc.redraw_per_pass and sc.speed_m_s == 2.0 and not sc.traffic.enabled
    assert Scenario.from_yaml(sc.to_yaml()) == sc
    assert load_scenario('paper_2ms', traffic_stream=0.2).traffic_stream.rate_per_lane_hz == 0.2
    with pytest.raises(ConfigError, match=r'traffic_stream.rate_per_lane_hz=-1'):
        TrafficStreamConfig(rate_per_lane_hz=-1)
    with pytest.raises(ConfigError, match=r"traffic_stream.lanes=\['left'\]"):
        TrafficStreamConfig.from_dict({'lanes': ['left']})
    with pytest.raises(ConfigError, match=r'traffic_stream.speed_range_m_s\[1\]'):
        TrafficStreamConfig(speed_range_m_s=(10.0, 5.0))
    with pytest.raises(ConfigError, match='unknown key traffic_stream.rate'):
        TrafficStreamConfig.from_dict({'rate': 1.0})
