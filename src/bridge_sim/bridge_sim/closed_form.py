"""
Independent analytical solutions used as references (no finite elements).

- Simply supported uniform beam: ``f_n = (n pi / L)^2 sqrt(EI / m) / (2 pi)`` and
  shapes ``sin(n pi x / L)``.
- Moving constant force on a simply supported beam (modal series, Fryba 1972 / Biggs):
  undamped, beam at rest when the force enters at ``x = 0``, ``t = 0``; free vibration
  after it leaves at ``t = L / v``.
- The seed paper's Eqs. 10-21: acceleration of a sprung mass crossing a simply
  supported beam, assuming the vehicle mass is small (the bridge carries the moving
  weight ``-m_v g``; the vehicle follows the contact displacement). Two coefficient
  sets are offered. ``literal=True`` evaluates Eqs. 11-15 as printed. The default
  re-derives the same five-term solution from Eqs. 6-9: the printed driving
  frequencies ``(n -+ 1) pi v / L`` hold for ``n = 1`` only (the exact ones are 0 and
  ``2 n pi v / L``), and Eq. 13 lacks a factor 2 in its first term and ``1 - S_n^2``
  in its second; the corrected ``A_3n = -(A_1n + A_2n + A_4n + A_5n)`` enforces the
  initial conditions ``q_v(0) = 0, q_v'(0) = 0``. Bridge-frequency terms (Eqs. 14-15)
  agree.

Units: SI; displacements positive up; ``force_n`` positive up (pass ``-m g`` for a
weight); ``ei_n_m2`` is EI, ``mass_per_length_kg_m`` is m.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


def ss_omega_rad_s(n, length_m, ei_n_m2, mass_per_length_kg_m):
    """Return circular frequencies (rad/s) of modes ``n`` (int or array, 1-based)."""
    n = np.asarray(n, float)
    return (n * np.pi / length_m) ** 2 * np.sqrt(ei_n_m2 / mass_per_length_kg_m)


def ss_frequencies_hz(n_modes, length_m, ei_n_m2, mass_per_length_kg_m):
    """Return the first ``n_modes`` natural frequencies (Hz) of a simply supported beam."""
    n = np.arange(1, int(n_modes) + 1)
    return ss_omega_rad_s(n, length_m, ei_n_m2, mass_per_length_kg_m) / (2.0 * np.pi)


def ss_mode_shapes(x_m, n_modes, length_m, *, mass_normalised=False, mass_per_length_kg_m=1.0):
    """
    Return ``sin(n pi x / L)`` for n = 1..n_modes, shape x.shape + (n_modes,).

    With ``mass_normalised`` the shapes are scaled by ``sqrt(2 / (m L))``.
    """
    x = np.asarray(x_m, float)[..., None]
    n = np.arange(1, int(n_modes) + 1)
    shapes = np.sin(n * np.pi * x / length_m)
    if mass_normalised:
        shapes = shapes * np.sqrt(2.0 / (mass_per_length_kg_m * length_m))
    return shapes


def simply_supported_shapes(length_m, n_modes, x_m):
    """Return ``sin(n pi x / L)`` with shape (n_modes, len(x)) (modes along the first axis)."""
    return ss_mode_shapes(np.atleast_1d(x_m), n_modes, length_m).T


def moving_force_deflection(x_m, t_s, *, force_n, speed_m_s, length_m, ei_n_m2,
                            mass_per_length_kg_m, n_modes=50):
    """
    Deflection (m) of a simply supported beam under a constant moving force.

    The force ``force_n`` (N, positive up) enters at ``x = 0`` at ``t = 0`` and moves at
    ``speed_m_s``; the beam is undamped and at rest at ``t = 0``. For ``t > L / v`` the
    beam vibrates freely. Returns an array of shape ``(len(t), len(x))``.

    Modal equation per mode n: ``q'' + w_n^2 q = 2 F / (m L) sin(W_n t)`` with
    ``W_n = n pi v / L``, solved as ``q = d_n / (1 - S^2) (sin W t - S sin w t)``,
    ``d_n = 2 F / (m L w_n^2)``, ``S = W_n / w_n``.
    """
    t = np.atleast_1d(np.asarray(t_s, float))[:, None]
    x = np.atleast_1d(np.asarray(x_m, float))
    n = np.arange(1, int(n_modes) + 1)
    om = ss_omega_rad_s(n, length_m, ei_n_m2, mass_per_length_kg_m)
    big_om = n * np.pi * speed_m_s / length_m
    s = big_om / om
    d = 2.0 * force_n / (mass_per_length_kg_m * length_m * om ** 2)
    amp = d / (1.0 - s ** 2)
    t_exit = length_m / speed_m_s
    tc = np.minimum(t, t_exit)
    q = amp * (np.sin(big_om * tc) - s * np.sin(om * tc))
    # Free vibration after the force has left, from the state at t_exit.
    q_e = amp * (np.sin(big_om * t_exit) - s * np.sin(om * t_exit))
    qd_e = amp * big_om * (np.cos(big_om * t_exit) - np.cos(om * t_exit))
    tau = t - t_exit
    q_free = q_e * np.cos(om * tau) + qd_e / om * np.sin(om * tau)
    q = np.where(t <= t_exit, q, q_free)
    return q @ np.sin(np.outer(n, np.pi * x / length_m))


class PaperTerms(NamedTuple):
    """
    Five-term vehicle response of the paper's Eqs. 10-21 (one row per mode).

    ``frequencies_rad_s`` and ``displacement_m`` have shape (n_modes, 5), columns in the
    order of Eq. 10: left-shifted driving, right-shifted driving, vehicle, left-shifted
    bridge, right-shifted bridge. ``acceleration_m_s2`` holds Eq. 21's coefficients.
    """

    frequencies_rad_s: np.ndarray
    displacement_m: np.ndarray
    acceleration_m_s2: np.ndarray


def paper_terms(*, speed_m_s, length_m, ei_n_m2, mass_per_length_kg_m, vehicle_mass_kg,
                vehicle_stiffness_n_m, gravity_m_s2=9.81, n_modes=3, literal=False):
    """Return the coefficients of Eqs. 10-21 (see the module notes on ``literal``)."""
    n = np.arange(1, int(n_modes) + 1, dtype=float)
    v, L = speed_m_s, length_m
    wv = np.sqrt(vehicle_stiffness_n_m / vehicle_mass_kg)
    wb = ss_omega_rad_s(n, L, ei_n_m2, mass_per_length_kg_m)
    big = n * np.pi * v / L
    s = big / wb
    dst = -2.0 * vehicle_mass_kg * gravity_m_s2 * L ** 3 / (n ** 4 * np.pi ** 4 * ei_n_m2)
    one = 2.0 * (1.0 - s ** 2)
    if literal:
        f1 = (n - 1.0) * np.pi * v / L
        f2 = (n + 1.0) * np.pi * v / L
    else:
        f1 = np.zeros_like(n)
        f2 = 2.0 * big
    f4 = wb - big
    f5 = wb + big
    a1 = dst * wv ** 2 / (one * (wv + f1) * (wv - f1))
    a2 = -dst * wv ** 2 / (one * (wv + f2) * (wv - f2))
    a4 = -s * dst * wv ** 2 / (one * (wv - wb + big) * (wv + wb - big))
    a5 = s * dst * wv ** 2 / (one * (wv + wb + big) * (wv - wb - big))
    if literal:
        pv = np.pi * v / L
        a3 = (2.0 * dst * wv ** 2 * pv ** 2 * n
              / (one * (wv + f1) * (wv - f1) * (wv + f2) * (wv - f2))
              - 2.0 * dst * s * wv ** 2 * big * wb
              / ((wv - wb + big) * (wv + wb - big) * (wv + wb + big) * (wv - wb - big)))
    else:
        a3 = -(a1 + a2 + a4 + a5)
    freqs = np.stack([f1, f2, np.full_like(n, wv), f4, f5], axis=1)
    disp = np.stack([a1, a2, a3, a4, a5], axis=1)
    return PaperTerms(freqs, disp, -freqs ** 2 * disp)


def paper_vehicle_acceleration(t_s, **kwargs):
    """
    Vehicle acceleration (m/s^2) of Eq. 20 at times ``t_s`` (0 at bridge entry).

    Keyword arguments are those of :func:`paper_terms`. Valid while the vehicle is on
    the bridge, ``0 <= t <= L / v``.
    """
    terms = paper_terms(**kwargs)
    t = np.asarray(t_s, float)[..., None, None]
    return np.sum(terms.acceleration_m_s2 * np.cos(terms.frequencies_rad_s * t),
                  axis=(-2, -1))


def paper_envelope_amplitude(n, *, speed_m_s, length_m, ei_n_m2, mass_per_length_kg_m,
                             vehicle_mass_kg, vehicle_stiffness_n_m, gravity_m_s2=9.81):
    """Return ``A_m`` of Eq. 30 (m/s^2): the envelope of mode n's component is A_m |sin|."""
    n = np.asarray(n, float)
    wv2 = vehicle_stiffness_n_m / vehicle_mass_kg
    wb = ss_omega_rad_s(n, length_m, ei_n_m2, mass_per_length_kg_m)
    s = n * np.pi * speed_m_s / (length_m * wb)
    dst = (-2.0 * vehicle_mass_kg * gravity_m_s2 * length_m ** 3
           / (n ** 4 * np.pi ** 4 * ei_n_m2))
    return np.abs(wb ** 2 * s * dst * wv2 / ((1.0 - s ** 2) * np.abs(wv2 - wb ** 2)))
