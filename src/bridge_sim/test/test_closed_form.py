"""Finite-element time integration against the analytical moving-load solutions."""
import numpy as np
import pytest

from bridge_sim import closed_form as cf
from bridge_sim.beam import BeamConfig, BeamModel
from bridge_sim.simulation import integrate

L, E, I, M = 30.0, 27.5e9, 0.175, 1000.0
EI = E * I


@pytest.fixture(scope='module')
def paper_model():
    return BeamModel(BeamConfig(L, E, I, M, n_elements=20))


@pytest.mark.parametrize('speed', [2.0, 15.0])
def test_moving_constant_force_midspan_history(paper_model, speed):
    """
    Mid-span deflection under a moving weight vs the Fryba series (50 modes), <= 1 % peak.

    A wheel with zero stiffness and damping loads the deck with exactly m g. Expected
    error: Newmark period error (w dt)^2 / 12 ~ 5e-5 of mode 1 and the FE/series
    truncation ~1e-4 of the peak, well below the 1 % bound; the history runs on for
    5 s of free vibration after the force leaves.
    """
    dt = 0.001
    t = np.arange(int(round((L / speed + 5.0) / dt)) + 1) * dt
    res = integrate(paper_model, [1000.0], [0.0], [0.0], (speed * t)[:, None], dt_s=dt,
                    record_bridge=True)
    mid = int(np.argmin(np.abs(paper_model.nodes_x_m - L / 2)))
    ref = cf.moving_force_deflection([L / 2], t, force_n=-1000.0 * 9.81, speed_m_s=speed,
                                     length_m=L, ei_n_m2=EI, mass_per_length_kg_m=M,
                                     n_modes=50)[:, 0]
    peak = np.max(np.abs(ref))
    assert np.max(np.abs(res.bridge_disp_m[:, mid] - ref)) <= 0.01 * peak
    # The slow case is quasi-static: its peak is the static P L^3 / (48 EI) within 2 %.
    if speed == 2.0:
        assert peak == pytest.approx(9810.0 * L ** 3 / (48 * EI), rel=0.02)
    # Exactly m g on the deck all along (no interaction for a zero-stiffness wheel).
    np.testing.assert_allclose(res.contact_force_n, 9810.0, rtol=1e-12)


def test_paper_vehicle_acceleration_small_mass(paper_model):
    """
    Vehicle acceleration (FE, m_v = 1 kg, k_v = 170 N/m) vs Eqs. 10-21, <= 1 % of peak.

    The closed form assumes the bridge carries only the weight; with m_v / (m L) = 3e-5
    the dynamic part of the contact force (m_v q'') and the frequency shift are below
    1e-5. Remaining errors: Newmark period elongation (w dt)^2 / 12 accumulated over the
    15 s crossing (dt = 0.25 ms: 3e-3 rad in mode 1, 0.07 rad in mode 2 whose term is
    ~1/30 of the peak, together ~0.3 %), and the truncation of the quasi-static
    series (20 modes; its driving terms 2 n pi v / L near omega_v keep the tail at
    ~0.3 %). Bound: 1 %. Also: the bridge-frequency terms (Eqs. 14-15) are the same
    in the literal and the corrected coefficient sets; the literal set, whose Eq. 13
    misses a factor 2, stays within 10 % of the peak at 2 m/s.
    """
    speed, dt = 2.0, 0.00025
    t = np.arange(int(round(L / speed / dt)) + 1) * dt
    res = integrate(paper_model, [1.0], [170.0], [0.0], (speed * t)[:, None], dt_s=dt)
    kw = dict(speed_m_s=speed, length_m=L, ei_n_m2=EI, mass_per_length_kg_m=M,
              vehicle_mass_kg=1.0, vehicle_stiffness_n_m=170.0, gravity_m_s2=9.81)
    ref = cf.paper_vehicle_acceleration(t, n_modes=20, **kw)
    peak = np.max(np.abs(ref))
    assert np.max(np.abs(res.qdd[:, 0] - ref)) <= 0.01 * peak
    lit = cf.paper_vehicle_acceleration(t, n_modes=20, literal=True, **kw)
    assert np.max(np.abs(lit - ref)) <= 0.10 * peak
    a = cf.paper_terms(n_modes=3, **kw)
    b = cf.paper_terms(n_modes=3, literal=True, **kw)
    np.testing.assert_allclose(a.displacement_m[:, 3:], b.displacement_m[:, 3:], rtol=1e-12)
    np.testing.assert_allclose(a.displacement_m[0, :2], b.displacement_m[0, :2], rtol=1e-12)
    # Initial conditions q(0) = 0 hold for the corrected set.
    assert abs(np.sum(a.displacement_m)) <= 1e-12 * np.max(np.abs(a.displacement_m))


def test_envelope_amplitude_matches_bridge_terms():
    """Eq. 30 A_m equals 2 sqrt(-A_l A_r) of Eqs. 23-24 within O(S_n) (here < 2 %)."""
    kw = dict(speed_m_s=2.0, length_m=L, ei_n_m2=EI, mass_per_length_kg_m=M,
              vehicle_mass_kg=1000.0, vehicle_stiffness_n_m=170e3)
    terms = cf.paper_terms(n_modes=3, **kw)
    al, ar = terms.acceleration_m_s2[:, 3], terms.acceleration_m_s2[:, 4]
    am = cf.paper_envelope_amplitude(np.arange(1, 4), **kw)
    np.testing.assert_allclose(am, 2 * np.sqrt(-al * ar), rtol=0.02)
    # Order of magnitude quoted in DESIGN.md for mode 1 at 2 m/s: ~2e-3 m/s^2.
    assert 1e-3 < am[0] < 4e-3


def test_simply_supported_reference():
    f = cf.ss_frequencies_hz(3, L, EI, M)
    np.testing.assert_allclose(f / f[0], [1, 4, 9], rtol=1e-12)
    x = np.linspace(0, L, 21)
    s = cf.ss_mode_shapes(x, 2, L, mass_normalised=True, mass_per_length_kg_m=M)
    # Mass normalisation: integral of m phi^2 over the span is 1 (trapezoid on 2001 pts).
    xf = np.linspace(0, L, 2001)
    sf = cf.ss_mode_shapes(xf, 2, L, mass_normalised=True, mass_per_length_kg_m=M)
    np.testing.assert_allclose(np.trapezoid(M * sf ** 2, xf, axis=0), 1.0, rtol=1e-6)
    assert s.shape == (21, 2)
