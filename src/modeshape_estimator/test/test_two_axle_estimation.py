"""
Two-axle vehicles: contact response against the simulator's truth, road cancellation, MAC.

Truth is the simulator's ``contact_disp_m`` (road + bridge under each wheel) and the FE
modes of the bridge. The simulator's tyre damper acts on the full rate of the tyre's
deflection (convective term ``v du/dx`` included, see ``bridge_sim.coupled``), the
physical balance the reconstruction inverts, so the damped truck is reconstructed as
exactly as one without tyre dampers.
"""
import dataclasses

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_studies.drives import fe_modes
from modeshape_estimator.errors import ConfigError
from modeshape_estimator.reference import paper_mac
from modeshape_estimator.shapes.residual import residual_signal
from modeshape_estimator.vehicles import (as_two_axle, estimate_two_axle,
                                          streams_from_simulation)
from modeshape_estimator.vehicles.two_axle import contact_passage
import numpy as np
import pytest
from scipy import signal

POSITIONS = np.linspace(0.0, 30.0, 21)


def _undamped(scenario, *, suspension):
    v = scenario.vehicle
    axles = tuple(dataclasses.replace(a, tyre_damping_n_s_m=0.0,
                                      suspension_damping_n_s_m=0.0 if suspension else
                                      a.suspension_damping_n_s_m) for a in v.axles)
    return dataclasses.replace(scenario, vehicle=dataclasses.replace(v, axles=axles))


@pytest.fixture(scope='module')
def truck_undamped():
    # tyre dampers removed (the reconstruction does not lean on them)
    return simulate(_undamped(load_scenario('truck'), suspension=False))


@pytest.fixture(scope='module')
def truck():
    return simulate('truck')


def _band_error(truth, estimate, lo_hz, hi_hz, fs_hz=1000.0, keep=slice(2000, -2000)):
    sos = signal.butter(4, [lo_hz, hi_hz], btype='band', fs=fs_hz, output='sos')
    a = signal.sosfiltfilt(sos, truth, axis=0)[keep]
    b = signal.sosfiltfilt(sos, estimate, axis=0)[keep]
    return np.sqrt(np.mean((a - b) ** 2, axis=0) / np.mean(a ** 2, axis=0))


@pytest.mark.parametrize('damped', [True, False])
@pytest.mark.parametrize('axle_sensors', [True, False])
def test_contact_acceleration_matches_simulated_contact(truck, truck_undamped, axle_sensors,
                                                        damped):
    # truth: second difference of contact_disp_m; the Newmark / central-difference
    # mismatch is (w dt)^2 / 12 = 1.3e-3 at 20 Hz, bounded here by 1 %. A tyre damper
    # crossing a support meets the slope kink of the road (a force step between time
    # steps, integrated to O(dt) only): the damped truck is compared while both wheels
    # are a second (the band filters' memory) or more from the supports.
    sim = truck if damped else truck_undamped
    st = streams_from_simulation(sim, axle_sensors=axle_sensors)
    _, u = contact_passage(st, sim.scenario.vehicle, 60.0)
    w = np.asarray(sim.contact_disp_m)
    wdd = np.gradient(np.gradient(w, 1e-3, axis=0), 1e-3, axis=0)
    margin = np.asarray(sim.speed_m_s)[:, None] * 1.0
    x = np.asarray(sim.chainage_m)
    inner = np.all((x > margin) & (x < sim.scenario.bridge.length_m - margin), axis=1)
    keep = inner if damped else slice(2000, -2000)
    for lo, hi in ((0.5, 2.0), (2.0, 6.0), (6.0, 20.0)):
        assert np.all(_band_error(wdd, u, lo, hi, keep=keep) < 0.01), (lo, hi)


def test_road_cancels_on_rigid_bridge():
    # a deck 1e6 times stiffer: the contact is the road only, the same function of
    # chainage for both wheels, so the residual of front and rear wheel vanishes
    sc = load_scenario('truck_rough_a')
    stiff = dataclasses.replace(sc.bridge, youngs_modulus_pa=sc.bridge.youngs_modulus_pa * 1e6)
    sim = simulate(dataclasses.replace(sc, bridge=stiff))
    st = streams_from_simulation(sim)
    _, u = contact_passage(st, sim.scenario.vehicle, 40.0)
    r, _, ok = residual_signal(u, st.chainage_m, st.fs_hz)
    on = ok & (st.chainage_m[:, 0] > -10.0) & (st.chainage_m[:, 0] < 30.0)
    front = np.sqrt(np.mean(u[on, 0] ** 2))
    assert front > 0.01            # the road does shake the wheel
    # measured 5.5e-5 (cubic-spline read-out of the rear wheel at 1 kHz)
    assert np.sqrt(np.mean(r[on] ** 2)) < 1e-3 * front


def _macs(sim, method='contact'):
    f, ref = fe_modes(sim.scenario, 3, POSITIONS)
    est = estimate_two_axle(streams_from_simulation(sim), sim.scenario.vehicle,
                            frequencies_hz=f, method=method)
    return [paper_mac(a, b) for a, b in zip(est.shapes.shapes, ref)], est


def test_undamped_truck_reaches_the_paper_assumptions():
    # no damper in the vehicle: the deck's free vibration keeps its amplitude, the paper's
    # envelope assumption holds and the contact signal gives the FE shapes (measured
    # 1.0000 / 0.9999 / 1.0000); the 12 t truck raises mode 1 (its bounce and pitch,
    # 1.55 / 2.14 Hz, lie below it): measured +4.7 %, modes 2-3 within 0.4 %
    macs, est = _macs(simulate(_undamped(load_scenario('truck'), suspension=True)))
    assert min(macs) > 0.999
    assert 0.03 < est.frequency_shift[0] < 0.06
    assert np.all(np.abs(est.frequency_shift[1:]) < 0.01)


def test_bad_vehicle_and_frequencies(truck):
    with pytest.raises(ConfigError, match='two axles'):
        as_two_axle({'body_mass_kg': 1.0, 'pitch_inertia_kg_m2': 1.0,
                     'axles': [dict(position_m=0.0, mass_kg=1.0, suspension_stiffness_n_m=1.0,
                                    tyre_stiffness_n_m=1.0)]})
    with pytest.raises(ConfigError, match='not a two-axle'):
        as_two_axle({'mass_kg': 1.0})
    with pytest.raises(ConfigError, match='positive'):
        estimate_two_axle(streams_from_simulation(truck), truck.scenario.vehicle,
                          frequencies_hz=[-1.0])
    with pytest.raises(ConfigError, match='not one of'):
        estimate_two_axle(streams_from_simulation(truck), truck.scenario.vehicle,
                          frequencies_hz=[3.8], method='contact_fm')
