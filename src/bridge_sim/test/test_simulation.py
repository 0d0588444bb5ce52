"""Coupled Newmark integration: reference solver, statics, energy, convergence, scenarios."""
import numpy as np
import pytest

from bridge_sim import coupled
from bridge_sim import simulation as sim
from bridge_sim.beam import BeamConfig, BeamModel, RayleighDamping
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import CoupledState, integrate, simulate

L, E, I, M = 30.0, 27.5e9, 0.175, 1000.0
EI = E * I


@pytest.fixture(scope='module')
def paper_model():
    return BeamModel(BeamConfig(L, E, I, M, n_elements=20))


def busy_scenario():
    """Two spans, damped bridge, damped two-axle train, traffic and a class B road."""
    train = {'axles': [{'mass_kg': 1000.0, 'stiffness_n_m': 170e3, 'damping_n_s_m': 3e3},
                       {'mass_kg': 600.0, 'stiffness_n_m': 90e3, 'damping_n_s_m': 1e3}],
             'offsets_m': [0.0, 3.0]}
    return load_scenario('two_span', vehicle=train, traffic=True, roughness='B',
                         damping_ratio=0.02, speed_m_s=20.0, dt_s=0.002, approach_m=3.0,
                         exit_m=2.0, seed=5)


def busy_truck():
    """Damped truck on a class B road with Table-2 traffic on the paper's bridge."""
    return load_scenario('truck_rough_b', speed_m_s=20.0, dt_s=0.002, approach_m=12.0,
                         traffic=True, damping_ratio=0.02, seed=3)


@pytest.mark.parametrize('dense_inverse', [True, False])
@pytest.mark.parametrize('make', [busy_scenario, busy_truck])
def test_fast_path_equals_dense_reference(monkeypatch, dense_inverse, make):
    """Banded + Woodbury fast path vs a dense solve of the assembled system, <= 1e-9."""
    if not dense_inverse:
        monkeypatch.setattr(coupled, 'DENSE_INVERSE_MAX_DOF', 0)
    sc = make()
    fast = simulate(sc, record_bridge=True)
    ref = simulate(sc, record_bridge=True, reference=True)
    # Traffic is on the deck while the test vehicle crosses (several wheels at once), and
    # both of its axles are on the deck together.
    on = (fast.traffic_chainage_m > 0) & (fast.traffic_chainage_m < sc.bridge.length_m)
    assert np.max(on.sum(axis=1)) >= 2
    both = (fast.chainage_m > 0) & (fast.chainage_m < sc.bridge.length_m)
    assert np.any(both.all(axis=1))
    for key in ('body_disp_m', 'body_vel_m_s', 'body_acc_m_s2', 'contact_disp_m',
                'contact_force_n', 'bridge_disp_m', 'traffic_contact_force_n'):
        a, b = getattr(fast, key), getattr(ref, key)
        scale = np.max(np.abs(b - np.mean(b)))
        assert np.max(np.abs(a - b)) <= 1e-9 * scale, key


def test_parked_vehicle_is_static_with_closed_form_deflection(paper_model):
    m, k, g = 1000.0, 170e3, 9.81
    x = np.full((500, 1), L / 2)
    res = integrate(paper_model, [m], [k], [0.0], x, dt_s=0.001, gravity_m_s2=g,
                    record_bridge=True)
    mid = int(np.argmin(np.abs(paper_model.nodes_x_m - L / 2)))
    delta = -m * g * L ** 3 / (48 * EI)
    np.testing.assert_allclose(res.bridge_disp_m[:, mid], delta, rtol=1e-9)
    np.testing.assert_allclose(res.contact_force_n, m * g, rtol=1e-9)
    np.testing.assert_allclose(res.q, res.contact_disp_m, rtol=1e-9)
    assert np.max(np.abs(res.qdd)) <= 1e-9
    u = paper_model.expand(res.final.u)
    r = paper_model.reactions(u, paper_model.point_load(L / 2, -m * g))
    np.testing.assert_allclose(r, [m * g / 2, m * g / 2], rtol=1e-9)


def _energy(model, x_wheel, m, k, state):
    dofs, vals = model.shape_functions(np.array([x_wheel]))
    n = np.zeros(model.n_free)
    for d, s in zip(model.free_index[dofs[0]], vals[0]):
        if d >= 0:
            n[d] += s
    return (0.5 * state.v @ model.mass_free @ state.v + 0.5 * state.u @ model.stiffness_free
            @ state.u + 0.5 * m * state.qd[0] ** 2 + 0.5 * k * (state.q[0] - n @ state.u) ** 2)


def test_energy_conserved_in_undamped_free_vibration(paper_model):
    """Average acceleration conserves the energy of a linear undamped system exactly."""
    m, k, xw = 1000.0, 170e3, 11.3
    modes = paper_model.modes(3)
    u0 = 1e-3 * (modes.shapes[paper_model.free_dofs, 0] + modes.shapes[paper_model.free_dofs, 2])
    state = CoupledState(u0, np.zeros_like(u0), None, np.array([2e-3]), np.zeros(1), None)
    energies = [_energy(paper_model, xw, m, k, state)]
    for _ in range(8):
        res = integrate(paper_model, [m], [k], [0.0], np.full((401, 1), xw), dt_s=0.002,
                        gravity_m_s2=0.0, initial=state)
        state = res.final
        energies.append(_energy(paper_model, xw, m, k, state))
    np.testing.assert_allclose(energies, energies[0], rtol=1e-10)
    assert np.max(np.abs(state.u)) > 1e-5  # still vibrating


def test_energy_decays_with_damping():
    model = BeamModel(BeamConfig(L, E, I, M, 20, damping=RayleighDamping((0.02, 0.02))))
    m, k, c, xw = 1000.0, 170e3, 2e3, 11.3
    u0 = 1e-3 * model.modes(1).shapes[model.free_dofs, 0]
    state = CoupledState(u0, np.zeros_like(u0), None, np.zeros(1), np.zeros(1), None)
    energies = [_energy(model, xw, m, k, state)]
    for _ in range(5):
        state = integrate(model, [m], [k], [c], np.full((101, 1), xw), dt_s=0.002,
                          gravity_m_s2=0.0, initial=state).final
        energies.append(_energy(model, xw, m, k, state))
    assert np.all(np.diff(energies) < 0)
    # Mode 1 at 2 % damping loses energy as exp(-2 zeta w t) (vehicle adds a little).
    w1 = model.modes(1).omega_rad_s[0]
    expect = np.exp(-2 * 0.02 * w1 * 1.0)
    assert energies[-1] / energies[0] == pytest.approx(expect, rel=0.3)


def test_time_step_convergence_is_second_order(paper_model):
    """
    Vehicle displacement converges as dt^2 (vs dt = 62.5 us); its velocity nearly so.

    The vehicle starts 1 m before the bridge at 8 m/s. Accelerations and nodal bridge
    values converge more slowly (order ~1.5): a moving load on Hermite elements is only
    C1 in time (kinks on entry and at nodes) and excites FE modes that dt = 1-4 ms does
    not resolve; the sprung mass filters them out.
    """
    speed, t_end = 8.0, 3.6
    out = {}
    for dt in (0.004, 0.002, 0.001, 0.0005, 0.0000625):
        t = np.arange(int(round(t_end / dt)) + 1) * dt
        res = integrate(paper_model, [1000.0], [170e3], [0.0], (speed * t - 1.0)[:, None],
                        dt_s=dt)
        every = int(round(0.004 / dt))
        out[dt] = (res.q[::every, 0], res.qd[::every, 0])
    ref = out[0.0000625]
    for k, (lo, hi) in enumerate([(1.9, 2.15), (1.7, 2.3)]):
        err = np.array([np.max(np.abs(out[dt][k] - ref[k]))
                        for dt in (0.004, 0.002, 0.001, 0.0005)])
        orders = np.log2(err[:-1] / err[1:])
        assert np.all((orders > lo) & (orders < hi)), (k, orders)


def test_speed_variation_integrates_to_chainage():
    for cycles in (2.0, 1.5):
        sc = load_scenario('paper_8ms', speed_variation=0.2, speed_variation_cycles=cycles)
        kin = sim.lead_axle_motion(speed_m_s=8.0, start_m=-sc.approach_m, distance_m=40.0,
                                   dt_s=sc.dt_s, variation=0.2, cycles=cycles,
                                   bridge_length_m=L)
        x, v, t = kin.chainage_m, kin.speed_m_s, kin.time_s
        assert x[0] == -sc.approach_m
        assert x[-1] >= L + sc.exit_m > x[-2]
        assert 0.8 * 8 - 1e-9 <= v.min() and v.max() <= 1.2 * 8 + 1e-9
        assert v.max() > 1.19 * 8 and v.min() < 0.81 * 8
        # Chainage is the integral of speed (trapezoid error O(dt^2 v''), ~1e-7 m here).
        steps = np.diff(x) - 0.5 * (v[1:] + v[:-1]) * np.diff(t)
        assert np.max(np.abs(np.cumsum(steps))) < 1e-5
        assert np.interp(kin.entry_time_s, t, x) == pytest.approx(0.0, abs=1e-6)
        assert np.interp(kin.exit_time_s, t, x) == pytest.approx(L, abs=1e-6)
        res = simulate(sc)
        np.testing.assert_allclose(res.chainage_m[:, 0], x)


def test_paper_run_outputs_and_equation_of_motion():
    sc = load_scenario('paper_2ms')
    res = simulate(sc)
    n = res.time_s.size
    assert n == int(round(40.0 / 2.0 / 0.001)) + 1
    for key in ('chainage_m', 'body_disp_m', 'body_vel_m_s', 'body_acc_m_s2',
                'contact_disp_m', 'contact_force_n', 'road_m'):
        assert getattr(res, key).shape == (n, 1), key
    assert res.bridge_disp_m is None
    assert res.t_ns.dtype == np.int64 and res.t_ns[1] == 1_000_000
    before = res.chainage_m[:, 0] < 0
    assert np.all(res.body_acc_m_s2[before, 0] == 0.0)
    assert res.specific_force_m_s2[0] == 9.81
    # Vehicle equation of motion: wheel force = m (g + q'').
    m = sc.vehicle.axles[0].mass_kg
    np.testing.assert_allclose(res.contact_force_n[:, 0], m * (9.81 + res.body_acc_m_s2[:, 0]),
                               rtol=1e-9)
    assert res.entry_time_s == pytest.approx(2.5) and res.exit_time_s == pytest.approx(17.5)
    # Peak of the bridge-driven vehicle acceleration ~2e-3 m/s^2 (DESIGN.md, 2 m/s).
    assert 1e-3 < np.max(np.abs(res.body_acc_m_s2)) < 1e-2


def test_seeds_and_redraw_per_pass():
    sc = load_scenario('paper_traffic', roughness='A', exit_m=0.0, approach_m=10.0,
                       speed_m_s=8.0)
    a = simulate(sc)
    b = simulate(sc, pass_index=3)
    np.testing.assert_array_equal(a.body_acc_m_s2, b.body_acc_m_s2)
    lo, hi = sc.traffic.speed_range_m_s
    assert np.all((a.traffic_speed_m_s >= lo) & (a.traffic_speed_m_s <= hi))
    c = simulate(sc.with_overrides(seed=1))
    assert not np.allclose(c.traffic_speed_m_s, a.traffic_speed_m_s)
    assert not np.allclose(c.road_m, a.road_m)
    redraw = sc.with_overrides(redraw_per_pass=True)
    p0, p1 = simulate(redraw, pass_index=0), simulate(redraw, pass_index=1)
    assert not np.allclose(p0.traffic_speed_m_s, p1.traffic_speed_m_s)
    assert not np.allclose(p0.road_m, p1.road_m)
    np.testing.assert_array_equal(simulate(redraw, pass_index=1).body_acc_m_s2,
                                  p1.body_acc_m_s2)


def test_traffic_vehicles_enter_and_leave_independently():
    sc = load_scenario('paper_traffic')
    res = simulate(sc, record_bridge=True)
    base = simulate(sc.with_overrides(traffic=False), record_bridge=True)
    t = res.time_s
    for j, spec in enumerate(sc.traffic.vehicles):
        x = res.traffic_chainage_m[:, j]
        v = res.traffic_speed_m_s[j]
        np.testing.assert_allclose(x, spec.spacing_m + v * (t - res.entry_time_s), atol=1e-9)
        before = x < 0
        # Smooth road, at rest before entering: exactly its weight on the road.
        np.testing.assert_allclose(res.traffic_contact_force_n[before, j], 1000 * 9.81,
                                   rtol=1e-12)
        assert np.any((x > 0) & (x < L))
    # Traffic loads the bridge: more deflection than the test vehicle alone.
    assert np.min(res.bridge_disp_m) < 1.5 * np.min(base.bridge_disp_m)
    assert not np.allclose(res.body_acc_m_s2, base.body_acc_m_s2)


def test_rough_road_fades_in_and_train_axles_follow():
    train = {'axles': [{'mass_kg': 1000.0, 'stiffness_n_m': 170e3},
                       {'mass_kg': 800.0, 'stiffness_n_m': 120e3}], 'offsets_m': [0.0, 4.0]}
    sc = load_scenario('paper_rough_a', vehicle=train, speed_m_s=10.0)
    res = simulate(sc, record_bridge=True)
    x = res.chainage_m
    np.testing.assert_allclose(x[:, 1], x[:, 0] - 4.0)
    assert x[0, 0] == -sc.approach_m and x[-1, 1] >= L + sc.exit_m > x[-2, 1]
    assert res.road_m[0, 0] == 0.0 and res.body_acc_m_s2[0, 0] == 0.0
    far = x[:, 0] > -sc.approach_m + sc.roughness.ramp_m
    assert np.std(res.road_m[far, 0]) > 1e-4
    off = (x < 0) | (x > L)
    np.testing.assert_allclose(res.contact_disp_m[off], res.road_m[off], atol=1e-15)
    # Both axles see the same profile at their own chainage.
    both = x[:, 1] > -sc.approach_m + sc.roughness.ramp_m
    np.testing.assert_allclose(np.interp(x[both, 1], x[:, 0], res.road_m[:, 0]),
                               res.road_m[both, 1], atol=2e-5)
    assert np.all(res.bridge_disp_m[x[:, 0] < 0] == 0.0)


def test_bad_inputs_are_named(paper_model):
    with pytest.raises(sim.SimulationError, match='columns'):
        integrate(paper_model, [1.0, 2.0], [1.0], [0.0], np.zeros((3, 1)), dt_s=0.01)
    with pytest.raises(sim.SimulationError, match='dt_s=-1'):
        integrate(paper_model, [1.0], [1.0], [0.0], np.zeros((3, 1)), dt_s=-1)


def test_ambient_load_gives_the_theoretical_modal_variance():
    """
    Stationary mid-span variance under the random deck load vs modal theory (25 %).

    Mode 1 (mass-normalised, zeta = 2 %) driven by a flat one-sided force PSD G_1 has
    variance G_1 / (8 zeta w^3); G_1 = sum_i phi_1(x_i)^2 psd h_i. Mode 2 has a node at
    mid-span and mode 3 adds (w1 / w3)^3 ~ 1e-3. 200 s is ~100 correlation times
    1 / (zeta w), so the sample variance scatters by ~10 %; the bound is 25 %.
    """
    model = BeamModel(BeamConfig(L, E, I, M, 20, damping=RayleighDamping((0.02, 0.02))))
    dt, n, psd = 0.002, 100001, 0.1
    force = sim.ambient_forces(model, psd, (0.5, 50.0), n, dt, np.random.default_rng(2))
    res = integrate(model, [1000.0], [170e3], [0.0], np.full((n, 1), -10.0), dt_s=dt,
                    bridge_force_n=force, record_bridge=True)
    modes = model.modes(1)
    mid = int(np.argmin(np.abs(model.nodes_x_m - L / 2)))
    phi = modes.nodal_shapes[:, 0]
    trib = np.gradient(model.nodes_x_m)  # h_i inside; the end nodes are restrained
    g1 = np.sum(phi ** 2 * psd * trib)
    w1 = modes.omega_rad_s[0]
    expect = phi[mid] ** 2 * g1 / (8 * 0.02 * w1 ** 3)
    settled = res.bridge_disp_m[int(20 / dt):, mid]   # skip 20 s of build-up
    assert np.var(settled) == pytest.approx(expect, rel=0.25)
    # The nodal force PSD is psd * h_i (Parseval on one node, exact for the sum).
    assert np.var(force[:, 5]) == pytest.approx(psd * trib[5] * (50.0 - 0.5), rel=0.01)


def test_ambient_scenario_starts_stationary_and_matches_reference():
    sc = load_scenario('paper_8ms', damping_ratio=0.02, ambient={'psd_n2_per_m_hz': 0.1,
                                                                 'spinup_s': 0.4})
    fast = simulate(sc, record_bridge=True)
    ref = simulate(sc, record_bridge=True, reference=True)
    scale = np.max(np.abs(ref.bridge_disp_m))
    assert np.max(np.abs(fast.bridge_disp_m - ref.bridge_disp_m)) <= 1e-9 * scale
    # Already vibrating at t = 0 (spin-up), although the vehicle is still on the approach.
    assert np.max(np.abs(fast.bridge_disp_m[0])) > 0
    quiet = simulate(sc.with_overrides(ambient=0.0), record_bridge=True)
    assert np.all(quiet.bridge_disp_m[0] == 0.0)
