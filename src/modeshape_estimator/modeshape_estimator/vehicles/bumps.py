"""
Road bumps (expansion joints) under the wheels of a two-axle vehicle kept out of the fit.

Why
---
A bump of height ``h`` and length ``l`` is a road input: the contact-point acceleration of
each wheel (:func:`~.contact.wheel_contact_acceleration`, the vehicle's own dynamics
removed) holds ``v^2 z''(x)`` while the wheel rides over it, a pulse ``~ h (2 pi v / l)^2
/ 2`` (10 mm x 0.3 m at 2 m/s: 8.8 m/s^2), a thousand times the bridge's part under the
wheel. The model of :mod:`.model_fit` holds the bridge only, so that pulse, spread over
every band by the band filters, dominates the fit's residual. The wheel forces through the
bump and the vehicle's ringing after it are measured (:func:`~.contact.wheel_forces_n`)
and drive the bridge model as they drove the bridge: they stay.

How
---
In each wheel's contact acceleration the pulses are found and cut as
:func:`modeshape_estimator.transients.cut_pulses` does (25 robust sigmas of the wheel's
bridge part; a road input, not one-signed, shorter than the vehicle's longest period: an
impulse to it), replaced by the straight line with the same moments of order 0 and 1. The
vehicle's longest period is that of its lowest rigid-ground mode (:func:`lowest_mode_hz`:
body heave, pitch and the two axles on their springs). The contact acceleration is
band-limited (order-8 Butterworth magnitude at ``lowpass_hz``): a bump's edges, where
``z''`` steps, ring through that low-pass, so each cut is widened by the time in which its
step response settles to ``SETTLE_LEVEL`` (:func:`settling_samples`, about ``5 /
lowpass_hz``). The bridge's part over a cut (a wheel at a support, where every mode is
zero) is lost with it. The identification then reads the cut record as well. A record
without a pulse is returned unchanged. No rclpy here.
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np
from scipy import fft, linalg

from ..transients import cut_pulses
from .contact import _lowpass_gain, rigid_ground_matrices

__all__ = ['SETTLE_LEVEL', 'WheelBumps', 'cut_wheel_bumps', 'lowest_mode_hz',
           'settling_samples', 'without_bumps']

#: Step error of the low-pass, relative to the step, at which a cut ends
SETTLE_LEVEL = 1e-4


class WheelBumps(NamedTuple):
    """What :func:`cut_wheel_bumps` returns."""

    contact_m_s2: np.ndarray    # (N, 2) the contact accelerations, the pulses cut
    transients: tuple           # per wheel, the Transient(s) cut
    notes: tuple                # one sentence when something was cut


def lowest_mode_hz(vehicle: Any) -> float:
    """
    Return the lowest natural frequency of the vehicle on a rigid road, Hz.

    Degrees of freedom body heave ``z``, pitch ``theta`` (nose up) and the axles ``y_i``;
    suspension ``k_s`` between ``z + a_i theta`` and ``y_i``, tyre ``k_t`` from ``y_i`` to
    the ground (dampers left out).
    """
    mass, _, stiff = rigid_ground_matrices(vehicle)
    w2 = linalg.eigh(stiff, mass, eigvals_only=True)
    return float(np.sqrt(max(w2[0], 0.0)) / (2.0 * np.pi))


def settling_samples(fs_hz: float, lowpass_hz: float, level: float = SETTLE_LEVEL) -> int:
    """
    Return the samples after which a step through the contact low-pass stays within ``level``.

    The low-pass of :func:`~.contact.wheel_contact_acceleration` (zero-phase, order-8
    Butterworth magnitude at ``lowpass_hz``): its step response, from the impulse response
    on 64 periods of ``lowpass_hz``.
    """
    n = fft.next_fast_len(max(64, int(64.0 * fs_hz / lowpass_hz)))
    h = fft.irfft(_lowpass_gain(fft.rfftfreq(n, 1.0 / fs_hz), lowpass_hz), n)
    step = np.cumsum(np.r_[h[n // 2:], h[:n // 2]])          # centred, the step at n // 2
    error = np.abs(step / step[-1] - (np.arange(n) >= n // 2))
    late = np.flatnonzero(error[n // 2:] > level)
    return int(late[-1]) + 1 if late.size else 1


def cut_wheel_bumps(contact_m_s2: np.ndarray, fs_hz: float, chainage_m: np.ndarray,
                    length_m: float, vehicle: Any, lowpass_hz: float) -> WheelBumps:
    """
    Cut the road pulses out of each wheel's contact acceleration (module notes).

    Parameters
    ----------
    contact_m_s2 : ndarray (N, 2)
        Contact accelerations of the front and the rear wheel, m/s^2.
    fs_hz : float
        Sample rate, Hz.
    chainage_m : ndarray (N, 2)
        Chainage of each wheel, m.
    length_m : float
        Deck length, m.
    vehicle : TwoAxleParams or anything :func:`~.contact.as_two_axle` reads
        The vehicle model.
    lowpass_hz : float
        Low-pass of the contact accelerations, Hz.

    Returns
    -------
    WheelBumps

    """
    u = np.asarray(contact_m_s2, dtype=np.float64)
    x = np.asarray(chainage_m, dtype=np.float64)
    longest = int(np.ceil(fs_hz / lowest_mode_hz(vehicle)))
    pad = settling_samples(fs_hz, lowpass_hz)
    cols, found = [], []
    for j in range(u.shape[1]):
        entry = int(np.searchsorted(x[:, j], 0.0))
        exit_ = int(np.searchsorted(x[:, j], length_m, side='right'))
        col, cut = cut_pulses(u[:, j], fs_hz, entry, exit_, x[:, j], longest=longest,
                              pad=pad)
        cols.append(col)
        found.append(cut)
    if not any(found):
        return WheelBumps(u, tuple(found), ())
    where = '; '.join(f'{("front", "rear")[j]} wheel {t.start_m:.2f} to {t.end_m:.2f} m '
                      f'(peak {t.peak_m_s2:.3g} m/s^2)' for j, f in enumerate(found) for t in f)
    note = (f'{sum(map(len, found))} road pulse(s) (expansion joints, bumps) cut out of the '
            f'wheels\' contact accelerations: {where}')
    return WheelBumps(np.stack(cols, axis=1), tuple(found), (note,))


def without_bumps(passage: Any, contact_m_s2: np.ndarray, vehicle: Any,
                  lowpass_hz: float) -> tuple:
    """
    Return ``(passage, contact accelerations, notes)`` with the wheels' bumps cut.

    :func:`cut_wheel_bumps` on a two-wheel passage (its samples the (N, 2) contact
    accelerations, its chainages the wheels'); the passage and the array given when nothing
    was cut.
    """
    cut = cut_wheel_bumps(contact_m_s2, float(passage.fs_hz), passage.chainage_m,
                          float(passage.bridge_length_m), vehicle, lowpass_hz)
    if not cut.notes:
        return passage, contact_m_s2, ()
    return (dataclasses.replace(passage, accel_m_s2=cut.contact_m_s2), cut.contact_m_s2,
            cut.notes)
