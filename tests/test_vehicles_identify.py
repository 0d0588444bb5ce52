"""
Automatic bridge frequencies of a two-axle vehicle: its own modes, the road, no bands.

The vehicle's modes on rigid ground against the closed form of a symmetric vehicle: heave
and pitch separate into two quarter cars, masses ``(M, 2 m)`` and ``(J / a^2, 2 m)`` on
springs ``2 k_s`` (suspension) and ``2 k_t`` (tyres). On the truck's class A road (the
paper's bridge, 2 m/s) the residual's spectrum shows the truck's bounce (the deck forced by
its wheel forces): without the vehicle's bands it is taken as a bridge mode, with them it is
not; the road is found present there and absent on the smooth road.
"""
from dataclasses import replace

import numpy as np
import pytest

from modeshape_estimator import identification as ident
from modeshape_estimator.errors import ConfigError
from modeshape_estimator.vehicles import identify
from modeshape_estimator.vehicles.contact import AxleParams, TwoAxleParams

M, J, A, MA, KS, KT = 10000.0, 20000.0, 2.0, 1000.0, 1.0e6, 1.0e6


def quarter_car_hz(body, axle, ks, kt):
    # det([[ks, -ks], [-ks, ks + kt]] - w^2 diag(body, axle)) = 0, a quadratic in w^2
    b = -(ks / body + (ks + kt) / axle)
    c = ks * kt / (body * axle)
    w2 = np.roots([1.0, b, c])
    return sorted(np.sqrt(w2.real) / (2 * np.pi))


def test_vehicle_modes_of_a_symmetric_vehicle_are_the_two_quarter_cars():
    axle = [AxleParams(A, MA, KS, KT), AxleParams(-A, MA, KS, KT)]
    v = TwoAxleParams(M, J, tuple(axle))
    modes = identify.vehicle_modes(v)
    truth = sorted(quarter_car_hz(M, 2 * MA, 2 * KS, 2 * KT)
                   + quarter_car_hz(J / A ** 2, 2 * MA, 2 * KS, 2 * KT))
    assert np.allclose([m.frequency_hz for m in modes], truth, rtol=1e-9)
    assert all(m.damping_ratio == pytest.approx(0.0, abs=1e-9) for m in modes)


def test_dampers_give_underdamped_modes_and_lower_the_bounce():
    damped = TwoAxleParams(M, J, (AxleParams(A, MA, KS, KT, 1e4, 1e4),
                                  AxleParams(-A, MA, KS, KT, 1e4, 1e4)))
    for m in identify.vehicle_modes(damped):
        assert 0.0 < m.damping_ratio < 1.0
    undamped = [m.frequency_hz for m in identify.vehicle_modes(
        TwoAxleParams(M, J, (AxleParams(A, MA, KS, KT), AxleParams(-A, MA, KS, KT))))]
    bounce = identify.vehicle_modes(damped)[0]
    assert bounce.frequency_hz < undamped[0]


def test_residual_transfer_vanishes_at_multiples_of_speed_over_wheelbase():
    f = np.array([0.5, 1.0, 1.5, 0.25])
    h = identify.residual_transfer(f, 2.0, 4.0)
    assert np.allclose(h[:3], 0.0, atol=1e-12) and h[3] == pytest.approx(2.0)


def test_bands_hold_half_power_width_and_window_lobe():
    (lo, hi), = identify.vehicle_bands((identify.VehicleMode(2.0, 0.1),), 0.05)
    assert (lo, hi) == pytest.approx((2.0 - 0.3, 2.0 + 0.3))


@pytest.fixture(scope='module')
def truck_drives():
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    from modeshape_estimator.vehicles import streams_from_simulation
    from modeshape_estimator.vehicles.two_axle import contact_passage
    out = {}
    for name in ('truck', 'truck_rough_a'):
        scenario = load_scenario(name)
        st = streams_from_simulation(simulate(replace(scenario, seed=0)))
        p, u = contact_passage(st, scenario.vehicle, 0.4 * st.fs_hz)
        out[name] = (scenario, p, u)
    return out


def test_the_road_is_found_from_the_data(truck_drives):
    for name, road in (('truck', False), ('truck_rough_a', True)):
        scenario, p, u = truck_drives[name]
        auto = identify.auto_frequencies(u, p, scenario.vehicle, 3)
        assert (auto.source == 'residual') is road, (name, auto.road_ratio)
        assert (auto.road_ratio > identify.ROAD_RATIO) is road


def test_the_vehicle_bounce_is_kept_out(truck_drives):
    scenario, p, u = truck_drives['truck_rough_a']
    auto = identify.auto_frequencies(u, p, scenario.vehicle, 3)
    bounce = auto.excluded_hz[0]
    assert not any(lo <= f <= hi for f in auto.frequencies_hz for lo, hi in auto.excluded_hz)
    # the same pick without the vehicle's bands takes the bounce's forced response
    i0, i1 = p.entry_index, p.exit_index
    spec = ident.amplitude_spectrum(identify.road_cancelled(u, p)[i0:i1], p.fs_hz)
    merge = ident.merge_distance_hz(3, 2.0, p.bridge_length_m, spec.resolution_hz)
    bare = ident.pick_bridge_peaks(spec, 3, min_hz=merge, max_hz=0.4 * p.fs_hz,
                                   merge_hz=merge, min_snr=ident.WEAK_SNR)
    assert any(bounce[0] <= f <= bounce[1] for f in bare.frequencies_hz), bare


def test_bad_mode_count_is_one_line(truck_drives):
    scenario, p, u = truck_drives['truck']
    with pytest.raises(ConfigError, match='n_modes=0'):
        identify.auto_frequencies(u, p, scenario.vehicle, 0)
