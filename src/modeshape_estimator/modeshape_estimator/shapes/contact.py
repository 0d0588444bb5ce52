"""
The contact-point acceleration, and the ``contact`` method: the paper's envelope on it.

With the known sprung mass, ``m a + c (q' - u_c') + k (q - u_c) = 0`` gives, in the
frequency domain, ``U_c'' = A (1 - m w^2 / (k + i w c))`` (undamped:
``A (1 - (w / w_v)^2)``). :func:`contact_acceleration` applies it in the time domain,
``u_c'' = a + (m / k) L[a'']`` with ``L = 1 / (1 + (c / k) s)`` (identity when ``c = 0``),
``a''`` by central differences. The vehicle's own frequency drops out of the spectrum (it
is a zero of the transfer), the bridge lines are no longer weighted by the vehicle's
response ``w_v^2 / (w_v^2 - w^2)`` that varies across a pass band, and the pass bands need
not avoid the vehicle frequency. ``contact`` runs the paper's pipeline on that signal
around the given frequencies; ``contact_ls`` / ``contact_fm`` demodulate it otherwise
(:mod:`.regression`, :mod:`.force_model`).
"""
from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal

from ..errors import ConfigError
from ..passage import Passage
from .corrections import corrected_shapes
from .inputs import as_vehicle, VehicleParams
from .registry import register, RawShapes, ShapeRequest

__all__ = ['band_limit_hz', 'contact_acceleration', 'contact_signal', 'contact_transfer']


def contact_transfer(freq_hz: ArrayLike, vehicle: Any, *, damped: bool = True) -> np.ndarray:
    """
    Return ``U_c'' / A = 1 - m w^2 / (k + i w c)`` at ``freq_hz`` (complex array).

    Parameters
    ----------
    freq_hz : array_like
        Frequencies, Hz.
    vehicle : VehicleParams or SprungMass-like
        The sprung mass.
    damped : bool
        Use the damper (``False``: ``1 - (w / w_v)^2``).

    Returns
    -------
    ndarray
        The complex transfer from the body acceleration to the contact acceleration.

    """
    v = as_vehicle(vehicle)
    w = 2.0 * np.pi * np.asarray(freq_hz, dtype=np.float64)
    c = v.damping_n_s_m if damped else 0.0
    return 1.0 - v.mass_kg * w ** 2 / (v.stiffness_n_m + 1j * w * c)


def _second_difference(a, fs_hz):
    d2 = np.empty_like(a)
    d2[1:-1] = (a[2:] - 2.0 * a[1:-1] + a[:-2]) * fs_hz ** 2
    d2[0] = d2[1]
    d2[-1] = d2[-2]
    return d2


def contact_acceleration(accel_m_s2: ArrayLike, fs_hz: float, vehicle: Any, *,
                         damped: bool = True,
                         lowpass_hz: Optional[float] = None) -> np.ndarray:
    """
    Contact-point acceleration from the sprung mass's acceleration (module notes).

    Parameters
    ----------
    accel_m_s2 : array_like (N,) or (N, a)
        Acceleration of the sprung mass (columns: one vehicle each, all ``vehicle``).
    fs_hz : float
        Sample rate, Hz.
    vehicle : VehicleParams or SprungMass-like
        Mass, stiffness and damping of the sprung mass.
    damped : bool
        Use the damper (``False``: the undamped form ``A (1 - (w / w_v)^2)``).
    lowpass_hz : float, optional
        Zero-phase low-pass (Butterworth, order 8) of ``a`` before differentiating: the
        transfer grows as ``w^2``, so sensor noise far above the bridge modes would
        otherwise dominate the record.

    Returns
    -------
    ndarray
        ``u_c''`` on the same clock; its transfer from ``a`` is :func:`contact_transfer`
        up to the central difference (relative error ``(w / fs)^2 / 12``).

    """
    v = as_vehicle(vehicle)
    a = np.asarray(accel_m_s2, dtype=np.float64)
    if a.ndim == 2:
        return np.stack([contact_acceleration(a[:, j], fs_hz, v, damped=damped,
                                              lowpass_hz=lowpass_hz)
                         for j in range(a.shape[1])], axis=1)
    if not fs_hz > 0:
        msg = f'fs_hz={fs_hz} must be positive'
        raise ConfigError(msg)
    if lowpass_hz is not None and lowpass_hz < 0.45 * fs_hz:
        sos = signal.butter(8, lowpass_hz, fs=fs_hz, output='sos')
        a = a[0] + signal.sosfiltfilt(sos, a - a[0])
    d2 = _second_difference(a, fs_hz)
    c = v.damping_n_s_m if damped else 0.0
    if c > 0.0:
        tau = c / v.stiffness_n_m
        b, den = signal.bilinear([1.0], [tau, 1.0], fs=fs_hz)
        zi = signal.lfilter_zi(b, den) * d2[0]
        d2, _ = signal.lfilter(b, den, d2, zi=zi)
    return a + v.mass_kg / v.stiffness_n_m * d2


def band_limit_hz(fs_hz: float, frequencies_hz: Sequence[float]) -> float:
    """Low-pass of the derived signals: ``min(0.4 fs, 2.5 f_max)``, Hz."""
    return min(0.4 * float(fs_hz), 2.5 * max(frequencies_hz))


def contact_signal(passage: Passage, vehicle: VehicleParams, max_hz: float) -> np.ndarray:
    """
    Return the contact acceleration of column 0 of ``passage``, its mean removed.

    Parameters
    ----------
    passage : passage.Passage
        The passage.
    vehicle : VehicleParams
        The sensor's sprung mass.
    max_hz : float
        Low-pass of the body acceleration before differentiating, Hz.

    Returns
    -------
    ndarray (N,)
        ``u_c''`` on the passage clock, m/s^2.

    """
    acc = np.asarray(passage.accel_m_s2, dtype=np.float64)
    a0 = acc[:, 0] if acc.ndim == 2 else acc
    u = contact_acceleration(a0, passage.fs_hz, vehicle, lowpass_hz=max_hz)
    return u - np.mean(u)


@register('contact', summary='contact-point response',
          description='contact-point acceleration, band-pass + Hilbert envelope')
def contact(req: ShapeRequest) -> RawShapes:
    """Return the paper's envelope shapes of the contact acceleration (given frequencies)."""
    max_hz = band_limit_hz(req.passage.fs_hz, req.frequencies_hz)
    u = contact_signal(req.passage, req.vehicle, max_hz)
    res = req.baseline(u, max_hz=max_hz)
    return corrected_shapes(res.modes, req.positions_m, req.passage, req.numbers(), ())
