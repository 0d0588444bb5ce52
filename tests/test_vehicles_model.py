"""
Model-based two-axle estimate on simulated drives: Eq. 39 MAC and unloaded frequencies.

Cases of the field-grade target: the paper's bridge (30 m, FE reference at its 21 nodes),
ideal sensors, one passage on a smooth road, the 12 t truck and the 2.3 t van at 2 and
8 m/s. Targets (the issue's): MAC (the paper's Eq. 39, a.b / (|a| |b|)) >= 0.99 for modes
1-3 and the unloaded frequency within 1 % of the FE one. The truck weighs 0.8 of the deck's
modal mass (15 t), so its loaded frequency of mode 1 sits well above the FE one (its body
modes, 1.55 and 2.14 Hz, lie below it and repel it); the fit, driven by the measured wheel
forces, still returns the unloaded one. Bounds of that shift: more than 2 % (a first-order
estimate from the vehicle's apparent mass, ~1.6 t at 3.8 Hz, and the deck's modal mass
gives ~5 %) for the truck and less than the van's 2.3 t share of it for the van.

ISO class A roads (the issue's targets, over ten seeded roads, one passage each, as
``driveby_studies.vehicles_study`` runs them: loaded frequencies from the front-minus-rear
residual, the fit on the front wheel minus the rear one at the same chainage): the van at
4 m/s, worst MAC >= 0.95 / 0.9 / 0.8; the truck at 2 m/s, median >= 0.99 / 0.98 / 0.95,
worst >= 0.95 / 0.9 / 0.8 and the unloaded frequencies within 1 % on every road. On class B
roads the van at 4 m/s and the truck at 2 m/s reach the truck's class A targets. The same
targets with no frequencies given (``model_auto``: found with no search bands, the vehicle's
own modes kept out, the road's presence read from the data,
:mod:`modeshape_estimator.vehicles.identify`), on the smooth roads too; and the same from
the two axle accelerometers alone (``model_axles``: the body above each axle derived from
them through the suspensions, checked against the simulated body to 1e-3).
"""
import numpy as np
import pytest

from bridge_sim.simulation import simulate
from driveby_studies.drives import fe_modes
from modeshape_estimator.reference import paper_mac
from modeshape_estimator.vehicles import estimate_two_axle, streams_from_simulation

POSITIONS = np.linspace(0.0, 30.0, 21)


@pytest.fixture(scope='module', params=['truck', 'truck_8ms', 'van', 'van_8ms'])
def case(request):
    sim = simulate(request.param)
    freqs, ref = fe_modes(sim.scenario, 3, POSITIONS)
    est = estimate_two_axle(streams_from_simulation(sim), sim.scenario.vehicle,
                            frequencies_hz=freqs, positions_m=POSITIONS, method='model')
    return request.param, np.asarray(freqs), ref, est, sim


def test_with_no_frequencies_given_the_same_targets_are_reached(case):
    # no FE input: the frequencies found with no search bands (the vehicle's own modes
    # kept out, no road found on a smooth road), the unloaded ones within 1 % of the FE
    name, freqs, ref, _, sim = case
    auto = estimate_two_axle(streams_from_simulation(sim), sim.scenario.vehicle,
                             positions_m=POSITIONS, method='model')
    assert auto.identification.source == 'front', (name, auto.identification.road_ratio)
    macs = [paper_mac(s, r) for s, r in zip(auto.shapes.shapes, ref)]
    assert len(macs) == 3 and min(macs) >= 0.99, (name, macs)
    assert np.all(np.abs(auto.unloaded_frequencies_hz / freqs - 1.0) < 0.01), name


def test_the_axle_accelerometers_alone_reach_the_same_targets(case):
    # no body accelerometer: the body's motion from the axles through the suspensions
    name, freqs, ref, _, sim = case
    axles = estimate_two_axle(streams_from_simulation(sim, body_sensors=False),
                              sim.scenario.vehicle, positions_m=POSITIONS, method='model')
    macs = [paper_mac(s, r) for s, r in zip(axles.shapes.shapes, ref)]
    assert len(macs) == 3 and min(macs) >= 0.99, (name, macs)
    assert np.all(np.abs(axles.unloaded_frequencies_hz / freqs - 1.0) < 0.01), name


def test_shapes_and_unloaded_frequencies_reach_the_target(case):
    name, freqs, ref, est, _ = case
    macs = [paper_mac(s, r) for s, r in zip(est.shapes.shapes, ref)]
    assert min(macs) >= 0.99, (name, macs)
    assert np.all(np.abs(est.unloaded_frequencies_hz / freqs - 1.0) < 0.01), name
    assert np.array_equal(est.shapes.frequencies_hz, est.unloaded_frequencies_hz)
    assert np.allclose(np.max(np.abs(est.shapes.shapes), axis=1), 1.0)


def test_loaded_and_unloaded_frequencies_differ_as_the_vehicle_mass(case):
    name, freqs, _, est, _ = case
    shift = est.fits[0].loaded_frequency_hz / freqs[0] - 1.0
    if name.startswith('truck'):
        assert shift > 0.02
    else:
        assert abs(shift) < 0.02
    assert [f.loaded_frequency_hz for f in est.fits] == list(est.frequencies_hz)


def test_trust_per_mode(case):
    # the fit explains most of each band (residual below the signal), is well conditioned
    # and its frequency's standard error is far inside the 1 % target
    _, freqs, _, est, _ = case
    for fit, f in zip(est.fits, freqs):
        assert 0.0 < fit.residual < 1.0
        assert 1.0 <= fit.condition < 1e4
        assert 0.0 < fit.frequency_std_hz < 1e-3 * f
        assert fit.band_hz[0] < fit.loaded_frequency_hz < fit.band_hz[1]


def test_wheel_forces_match_the_simulated_contact_forces():
    # the simulator's tyre forces (static load plus spring and damper) against the forces
    # from the accelerometers and the masses alone: the same balance, to rounding
    from modeshape_estimator.vehicles import wheel_forces_n
    sim = simulate('van')
    st = streams_from_simulation(sim)
    force = wheel_forces_n(st.body_accel_m_s2, st.body_positions_m, st.fs_hz,
                           sim.scenario.vehicle, axle_accel_m_s2=st.axle_accel_m_s2,
                           gravity_m_s2=sim.gravity_m_s2)
    truth = np.asarray(sim.contact_force_n)
    dynamic = truth - truth[0]
    assert np.max(np.abs(force - truth)) < 1e-6 * np.max(np.abs(truth))
    assert np.max(np.abs(dynamic)) > 1.0          # the check sees the dynamic part


@pytest.mark.parametrize('name', ['truck', 'van', 'truck_rough_a'])
def test_the_body_from_the_axles_is_the_simulated_body(name):
    # the simulator integrates body, axles and deck together; the body above each axle
    # derived from the axle accelerometers alone must be the measured one (outside the
    # first and last tenth, where the record's mirrored ends sit)
    from modeshape_estimator.vehicles import (as_two_axle, body_from_axles,
                                              body_point_acceleration)
    sim = simulate(name)
    st = streams_from_simulation(sim)
    arms = [a.position_m for a in as_two_axle(sim.scenario.vehicle).axles]
    truth = body_point_acceleration(st.body_accel_m_s2, st.body_positions_m, arms)
    body = body_from_axles(st.axle_accel_m_s2, st.fs_hz, sim.scenario.vehicle)
    inner = slice(truth.shape[0] // 10, -truth.shape[0] // 10)
    err = np.sqrt(np.mean((body - truth)[inner] ** 2, axis=0))
    assert np.all(err < 1e-3 * np.sqrt(np.mean(truth[inner] ** 2, axis=0))), err


def test_axles_alone_need_a_damped_suspension():
    from modeshape_estimator.errors import ConfigError
    from modeshape_estimator.vehicles import as_two_axle, body_from_axles
    v = as_two_axle(simulate('van').scenario.vehicle)
    undamped = v._replace(axles=tuple(a._replace(suspension_damping_n_s_m=0.0)
                                      for a in v.axles))
    with pytest.raises(ConfigError, match='damped suspension'):
        body_from_axles(np.zeros((100, 2)), 1000.0, undamped)


#: Issue targets on ISO class A and B roads, per mode 1-3: (median, worst) MAC bounds
ROUGH_TARGETS = {'van_rough_a_4ms': (None, (0.95, 0.9, 0.8)),
                 'truck_rough_a': ((0.99, 0.98, 0.95), (0.95, 0.9, 0.8)),
                 'van_rough_b_4ms': ((0.99, 0.98, 0.95), (0.95, 0.9, 0.8)),
                 'truck_rough_b': ((0.99, 0.98, 0.95), (0.95, 0.9, 0.8))}


#: Seeded roads per rough case, one passage each (the issue's ten)
ROADS = 10


@pytest.fixture(scope='module')
def rough_rows():
    # the road cancelled between the wheels; 'model' from the FE frequencies in search
    # bands, 'model_auto' with none given (the road's presence found from the data). On
    # class B the road drives mode 2 inside mode 3's band: the modes fitted before are
    # taken from each later band (model_fit.fit_modes, subtract_fitted)
    from driveby_studies.vehicles_study import study_vehicles
    cases = [(name, name, True) for name in ROUGH_TARGETS]
    return study_vehicles(roads=ROADS, methods=('model', 'model_auto', 'model_axles'),
                          cases=cases)


@pytest.mark.parametrize('method', ['model', 'model_auto', 'model_axles'])
def test_rough_roads_reach_the_targets(rough_rows, method):
    for name, (median, worst) in ROUGH_TARGETS.items():
        rows = sorted((r for r in rough_rows if r['case'] == name and r['method'] == method),
                      key=lambda r: r['mode'])
        assert [r['mode'] for r in rows] == [1, 2, 3] and all(r['n'] == ROADS for r in rows)
        assert all(r['worst'] >= w for r, w in zip(rows, worst)), (name, rows)
        if median is not None:
            assert all(r['median'] >= m for r, m in zip(rows, median)), (name, rows)


@pytest.mark.parametrize('method', ['model', 'model_auto', 'model_axles'])
def test_rough_frequencies_within_one_percent_on_every_road(rough_rows, method):
    # the unloaded frequencies of every road against the FE ones, found automatically
    # (model_auto: no FE input) as well as from the FE bands
    for name in ROUGH_TARGETS:
        rows = [r for r in rough_rows if r['case'] == name and r['method'] == method]
        assert len(rows) == 3
        assert all(r['unloaded_worst_pct'] < 1.0 for r in rows), rows
