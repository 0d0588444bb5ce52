"""
Two-axle vehicle: statics, rigid-ground modes, energy, convergence, tyre dampers, sensors.

Its fast path against the dense reference is in ``test_simulation.py``.
"""
import dataclasses

import numpy as np
import pytest
import scipy.linalg

from bridge_sim.beam import BeamConfig, BeamModel
from bridge_sim.errors import SimulationError
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import (combine_vehicles, CoupledState, integrate_vehicles,
                                   simulate)
from bridge_sim.vehicles import (ground_stiffness, sprung_mass_matrices, TwoAxleVehicle,
                                 vehicle_from_dict)

L, E, I, M = 30.0, 27.5e9, 0.175, 1000.0
EI = E * I
G = 9.81


@pytest.fixture(scope='module')
def paper_model():
    return BeamModel(BeamConfig(L, E, I, M, n_elements=20))


def truck(**changes):
    """Return the heavy 12 t truck, optionally with changed axle fields."""
    veh = load_scenario('truck').vehicle
    if changes:
        axles = tuple(dataclasses.replace(a, **changes) for a in veh.axles)
        veh = dataclasses.replace(veh, axles=axles)
    return veh


def undamped(veh):
    """Return the vehicle with all suspension and tyre dampers removed."""
    return dataclasses.replace(veh, axles=tuple(dataclasses.replace(
        a, suspension_damping_n_s_m=0.0, tyre_damping_n_s_m=0.0) for a in veh.axles))


@pytest.mark.parametrize('name', ['truck', 'van'])
def test_static_axle_loads_are_the_lever_rule(name):
    """W_front = g (M_b b / (a + b) + m_front), W_rear = g (M_b a / (a + b) + m_rear)."""
    veh = load_scenario(name).vehicle
    a, b = veh.axles[0].position_m, -veh.axles[1].position_m
    mb = veh.body_mass_kg
    expect = [mb * b / (a + b) + veh.axles[0].mass_kg, mb * a / (a + b) + veh.axles[1].mass_kg]
    np.testing.assert_allclose(veh.matrices().static_load_per_g, expect, rtol=1e-12)
    assert sum(expect) == pytest.approx(veh.total_mass_kg, rel=1e-12)


def test_parked_truck_is_static_with_closed_form_deflection(paper_model):
    """Two point loads symmetric about mid-span: d = sum P x (3 L^2 - 4 x^2) / (48 EI)."""
    veh = truck()
    system = combine_vehicles([veh.matrices()])
    x = np.tile([L / 2 + 2.0, L / 2 - 2.0], (400, 1))
    res = integrate_vehicles(paper_model, system, x, dt_s=0.001, gravity_m_s2=G,
                             record_bridge=True)
    loads = G * np.array([6000.0, 6000.0])
    np.testing.assert_allclose(res.contact_force_n, np.broadcast_to(loads, (400, 2)),
                               rtol=1e-9)
    xd = L / 2 - 2.0
    delta = -2 * loads[0] * xd * (3 * L ** 2 - 4 * xd ** 2) / (48 * EI)
    mid = int(np.argmin(np.abs(paper_model.nodes_x_m - L / 2)))
    np.testing.assert_allclose(res.bridge_disp_m[:, mid], delta, rtol=1e-9)
    assert np.max(np.abs(res.qdd)) <= 1e-9
    # From equilibrium on a rigid road, the axles and the body sink with the deck.
    np.testing.assert_allclose(res.q[:, 2:], res.contact_disp_m, rtol=1e-9)
    np.testing.assert_allclose(res.q[:, 0], res.contact_disp_m.mean(axis=1), rtol=1e-9)


def _quadratic_roots(m1, m2, k11, k12, k22):
    """Closed-form w^2 of the 2-DOF problem diag(m1, m2) w^2 = [[k11, k12], [k12, k22]]."""
    p = k11 / m1 + k22 / m2
    q = (k11 * k22 - k12 ** 2) / (m1 * m2)
    d = np.sqrt(p ** 2 / 4 - q)
    return np.array([p / 2 - d, p / 2 + d])


def test_symmetric_truck_bounce_pitch_and_axle_hop_frequencies():
    """
    Rigid-ground frequencies of the symmetric truck match closed forms.

    Symmetric truck (a = b, equal axles): bounce and pitch decouple into two 2-DOF
    problems (body with both axles in phase / in antiphase), solved in closed form.
    """
    veh = truck()
    mb, ip, ax = veh.body_mass_kg, veh.pitch_inertia_kg_m2, veh.axles[0]
    a, ks, kt, m = ax.position_m, ax.suspension_stiffness_n_m, ax.tyre_stiffness_n_m, ax.mass_kg
    bounce = _quadratic_roots(mb, 2 * m, 2 * ks, -2 * ks, 2 * (ks + kt))
    pitch = _quadratic_roots(ip, 2 * m, 2 * ks * a ** 2, -2 * ks * a, 2 * (ks + kt))
    expect = np.sort(np.sqrt(np.concatenate([bounce, pitch]))) / (2 * np.pi)
    np.testing.assert_allclose(veh.frequencies_hz(), expect, rtol=1e-12)


@pytest.mark.parametrize('name', ['truck', 'van'])
def test_free_vibration_on_rigid_ground_is_each_mode_at_its_frequency(paper_model, name):
    """
    Each rigid-ground mode oscillates at its (Newmark) frequency.

    Off the bridge (rigid ground), a mode-shape initial displacement of the undamped
    vehicle oscillates as phi cos(w~ t): average acceleration is time-reversible and
    turns w into w~ = (2 / dt) atan(w dt / 2) exactly.
    """
    veh = undamped(load_scenario(name).vehicle)
    mats = veh.matrices()
    w2, phi = scipy.linalg.eigh(ground_stiffness(mats), mats.mass)
    dt, n = 0.001, 3001
    system = combine_vehicles([mats])
    x = np.full((n, 2), -50.0)
    x[:, 1] -= veh.wheelbase_m
    t = np.arange(n) * dt
    u0 = np.zeros(paper_model.n_free)
    for k in range(w2.size):
        q0 = 1e-3 * phi[:, k] / np.max(np.abs(phi[:, k]))
        state = CoupledState(u0, u0, None, q0, np.zeros_like(q0), None)
        res = integrate_vehicles(paper_model, system, x, dt_s=dt, gravity_m_s2=G,
                                 initial=state)
        wt = 2.0 / dt * np.arctan(np.sqrt(w2[k]) * dt / 2)
        expect = q0[None, :] * np.cos(wt * t)[:, None]
        np.testing.assert_allclose(res.q, expect, atol=1e-10 * 1e-3, rtol=0)


def _energy(model, mats, xs, state):
    dofs, vals = model.shape_functions(np.asarray(xs))
    nmat = np.zeros((len(xs), model.n_free))
    for j in range(len(xs)):
        for d, s in zip(model.free_index[dofs[j]], vals[j]):
            if d >= 0:
                nmat[j, d] += s
    tyre = state.q[mats.contact_dof] - nmat @ state.u
    return (0.5 * state.v @ model.mass_free @ state.v
            + 0.5 * state.u @ model.stiffness_free @ state.u
            + 0.5 * state.qd @ mats.mass @ state.qd + 0.5 * state.q @ mats.stiffness @ state.q
            + 0.5 * np.sum(mats.contact_stiffness_n_m * tyre ** 2))


def test_energy_conserved_when_undamped(paper_model):
    """Parked undamped truck + bridge in free vibration: total energy constant (1e-10)."""
    veh = undamped(truck())
    mats = veh.matrices()
    system = combine_vehicles([mats])
    xs = [17.3, 13.3]
    modes = paper_model.modes(3)
    u0 = 1e-3 * (modes.shapes[paper_model.free_dofs, 0] + modes.shapes[paper_model.free_dofs, 2])
    q0 = np.array([2e-3, 1e-3, -1e-3, 5e-4])
    state = CoupledState(u0, np.zeros_like(u0), None, q0, np.zeros(4), None)
    energies = [_energy(paper_model, mats, xs, state)]
    for _ in range(6):
        state = integrate_vehicles(paper_model, system, np.tile(xs, (401, 1)), dt_s=0.002,
                                   gravity_m_s2=0.0, initial=state).final
        energies.append(_energy(paper_model, mats, xs, state))
    np.testing.assert_allclose(energies, energies[0], rtol=1e-10)
    assert np.max(np.abs(state.q)) > 1e-4  # still vibrating


def test_time_step_convergence_is_second_order(paper_model):
    """
    Truck body heave and pitch converge as dt^2 (vs dt = 62.5 us) crossing at 8 m/s.

    Without tyre dampers: a tyre damper rolling from the flat approach onto the deck
    meets the slope kink at the support (the convective rate ``v du/dx`` jumps), a force
    step between time steps that no one-step scheme integrates better than O(dt).
    """
    veh = truck(tyre_damping_n_s_m=0.0)
    system = combine_vehicles([veh.matrices()])
    speed, t_end = 8.0, 3.6
    out = {}
    for dt in (0.004, 0.002, 0.001, 0.0005, 0.0000625):
        t = np.arange(int(round(t_end / dt)) + 1) * dt
        x = (speed * t - 1.0)[:, None] - np.array([0.0, veh.wheelbase_m])[None, :]
        res = integrate_vehicles(paper_model, system, x, dt_s=dt)
        out[dt] = res.q[::int(round(0.004 / dt)), :2]
    ref = out[0.0000625]
    steps = (0.004, 0.002, 0.001, 0.0005)
    err = np.array([np.max(np.abs(out[dt] - ref), axis=0) for dt in steps])
    orders = np.log2(err[:-1] / err[1:])
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


def _truck_crossing(model, speed, dt, **kwargs):
    veh = truck()
    mats = veh.matrices()
    t = np.arange(int(round((L + 4.0 + veh.wheelbase_m) / speed / dt)) + 1) * dt
    x = (speed * t - 2.0)[:, None] - np.array([0.0, veh.wheelbase_m])[None, :]
    return mats, x, integrate_vehicles(model, combine_vehicles([mats]), x, dt_s=dt,
                                       gravity_m_s2=G, **kwargs)


def test_tyre_damper_force_is_c_times_the_rate_of_the_contact_deflection(paper_model):
    """
    The tyre damper acts on d/dt (q_p - w(x(t), t)), convective part ``v dw/dx`` included.

    From the outputs alone: the damper force ``W - k d - F`` (``d = q_p - contact_disp``)
    averaged over each step equals ``c (d_{n+1} - d_n) / dt`` (Newmark's trapezoid,
    exact for ``q_p`` and the deck DOFs, O(dt^2) for the moving point). The scale of
    ``v dw/dx`` is ``v P L^2 / (16 EI)`` (slope at a support under the truck's weight P
    at mid-span); neglecting it would leave a residual of that order. Steps next to a
    support are left out: the road's slope kinks there, and so does the rate.
    """
    speed, dt = 20.0, 0.001
    mats, x, res = _truck_crossing(paper_model, speed, dt)
    c, k = mats.contact_damping_n_s_m, mats.contact_stiffness_n_m
    assert np.all(c > 0)
    d = res.q[:, mats.contact_dof] - res.contact_disp_m
    damper = mats.static_load_per_g * G - k * d - res.contact_force_n
    residual = 0.5 * (damper[1:] + damper[:-1]) / c - np.diff(d, axis=0) / dt
    near = np.minimum(np.abs(x), np.abs(x - L)) <= 1.5 * speed * dt
    far = ~(near[1:] | near[:-1])
    scale = speed * mats.static_load_per_g.sum() * G * L ** 2 / (16 * EI)
    assert np.max(np.abs(residual[far])) <= 1e-3 * scale
    on = (x[1:] > 0) & (x[1:] < L)
    assert np.max(np.abs(np.diff(d, axis=0)[on & far])) / dt > 0.2 * scale  # rate matters


def test_truck_fast_path_equals_dense_reference_with_the_convective_term(paper_model):
    """Damped tyres crossing: banded + non-symmetric Woodbury vs dense solve, 1e-10."""
    _, _, fast = _truck_crossing(paper_model, 20.0, 0.002, record_bridge=True)
    _, _, ref = _truck_crossing(paper_model, 20.0, 0.002, record_bridge=True,
                                reference=True)
    for key in ('q', 'qd', 'qdd', 'contact_disp_m', 'contact_force_n', 'bridge_disp_m'):
        a, b = getattr(fast, key), getattr(ref, key)
        scale = np.max(np.abs(b - np.mean(b, axis=0)))
        assert np.max(np.abs(a - b)) <= 1e-10 * scale, key


def test_undamped_contacts_do_not_depend_on_the_contact_speed(paper_model):
    """Without contact dampers the convective term is absent: results bit-identical."""
    system = combine_vehicles([sprung_mass_matrices(1000.0, 1.7e5, 0.0),
                               sprung_mass_matrices(600.0, 9e4, 0.0)])
    t = np.arange(1601) * 0.001
    x = (20.0 * t - 1.0)[:, None] - np.array([0.0, 3.0])[None, :]
    runs = [integrate_vehicles(paper_model, system, x, dt_s=0.001, contact_speed_m_s=v)
            for v in (None, 0.0, 20.0 + np.sin(t)[:, None])]
    for key in ('q', 'qdd', 'contact_force_n'):
        for other in runs[1:]:
            np.testing.assert_array_equal(getattr(runs[0], key), getattr(other, key))


def test_bad_contact_speed_shape_is_named(paper_model):
    system = combine_vehicles([sprung_mass_matrices(1000.0, 1.7e5, 1e3)])
    with pytest.raises(SimulationError, match='contact_speed_m_s'):
        integrate_vehicles(paper_model, system, np.zeros((5, 1)), dt_s=0.001,
                           contact_speed_m_s=np.zeros(3))


def test_rigid_tyres_and_uncoupled_pitch_reduce_to_two_sprung_masses():
    """
    Stiff tyres and dynamic index 1 make the truck a two-sprung-mass train.

    Dynamic index 1 (I = M_b a b) splits the body into M_b b / l over the front axle
    and M_b a / l over the rear, uncoupled; with very stiff tyres and tiny axle masses
    the truck is the train of those two sprung masses at the wheelbase.
    """
    a, b, mb, ks, cs = 1.2, 1.8, 2000.0, 1.7e5, 2e3
    axle = dict(mass_kg=0.01, suspension_stiffness_n_m=ks, suspension_damping_n_s_m=cs,
                tyre_stiffness_n_m=1e10)
    veh = TwoAxleVehicle(mb, mb * a * b, ({'position_m': a, **axle},
                                          {'position_m': -b, **axle}),
                         ({'name': 'front', 'on': 'body', 'position_m': a},
                          {'name': 'rear', 'on': 'body', 'position_m': -b}))
    train = {'axles': [{'mass_kg': mb * b / (a + b), 'stiffness_n_m': ks, 'damping_n_s_m': cs},
                       {'mass_kg': mb * a / (a + b), 'stiffness_n_m': ks, 'damping_n_s_m': cs}],
             'offsets_m': [0.0, a + b]}
    base = load_scenario('paper_2ms', speed_m_s=5.0, roughness='A', approach_m=12.0)
    two = simulate(base.with_overrides(vehicle=veh))
    ref = simulate(base.with_overrides(vehicle=train))
    for k in range(2):
        f = ref.body_acc_m_s2[:, k]
        assert np.max(np.abs(two.sensors[k].specific_force_m_s2 - G - f)) <= 2e-3 * np.ptp(f)
        np.testing.assert_allclose(two.sensors[k].chainage_m, ref.chainage_m[:, k], rtol=0,
                                   atol=1e-12)
    np.testing.assert_allclose(two.contact_force_n, ref.contact_force_n, rtol=2e-3)


def test_sensors_follow_the_geometry_and_the_body_motion():
    """
    Sensors follow the vehicle geometry and the body motion.

    Body sensors report d2/dt2 (z + x theta) + g (checked against central differences
    of the displacement history), axle sensors the axle; chainages by the geometry.
    """
    res = simulate(load_scenario('truck_rough_a', speed_m_s=8.0))
    s = {t.name: t for t in res.sensors}
    assert [t.name for t in res.sensors] == ['body_front', 'body_rear', 'axle_front',
                                             'axle_rear']
    assert [t.mount for t in res.sensors] == ['body', 'body', 'axle', 'axle']
    dt = res.time_s[1]
    for name, pos in (('body_front', 2.0), ('body_rear', -2.0)):
        z = res.body_disp_m[:, 0] + pos * res.body_disp_m[:, 1]
        fd = (z[2:] - 2 * z[1:-1] + z[:-2]) / dt ** 2
        acc = s[name].specific_force_m_s2[1:-1] - G
        assert np.max(np.abs(fd - acc)) <= 1e-3 * np.ptp(acc)
        np.testing.assert_allclose(s[name].chainage_m, res.chainage_m[:, 0] - (2.0 - pos))
    np.testing.assert_allclose(s['axle_rear'].chainage_m, res.chainage_m[:, 1])
    np.testing.assert_array_equal(res.specific_force_m_s2, s['body_front'].specific_force_m_s2)


def test_single_sensor_vehicles_keep_their_one_unnamed_trace():
    res = simulate(load_scenario('paper_2ms', approach_m=1.0, exit_m=0.0))
    assert len(res.sensors) == 1 and res.sensors[0].name == ''
    np.testing.assert_array_equal(res.sensors[0].specific_force_m_s2,
                                  res.body_acc_m_s2[:, 0] + res.gravity_m_s2)
    np.testing.assert_array_equal(res.sensors[0].chainage_m, res.chainage_m[:, 0])
    plain = load_scenario('truck').vehicle.to_dict()
    del plain['accelerometers']
    (only,) = vehicle_from_dict(plain).sensors()
    assert (only.name, only.mount, only.offset_m) == ('', 'body', 0.0)
