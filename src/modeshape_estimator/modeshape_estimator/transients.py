"""
Impulsive road transients (expansion-joint bumps) kept out of a passage record.

Why
---
A bump in the road (the step and gap of a deck joint at a support) is a short road input
at the chainage where it lies. In the sensor's acceleration it leaves (1) a broadband pulse
while the wheel rides over it and (2) the sprung mass's free vibration at its own frequency
``f_v`` afterwards (an undamped suspension rings for the rest of the drive), typically
hundreds of times the bridge's part. The bridge's free vibration that the bump sets off is
the bridge and stays. Left in, the pulse spreads over every band and the ringing's switching
on leaks into the first mode's band: the support check then rejects every bridge peak.

How
---
The sensor's mass ``m`` on its suspension ``k`` (undamped, ``k / m = (2 pi f_v)^2``, ``f_v``
identified from the off-bridge margins or given) obeys ``m a = k (u - y)``, so the
acceleration of its contact point is

    u'' = a + a'' / (2 pi f_v)^2                              (:func:`contact_acceleration`)

exactly, whatever the bridge does: the free vibration of the mass (the ringing) is annihilated,
and a bump is a pulse of compact support (``v^2 z''(x)``, as long as the bump). There, in the
contact acceleration, the pulse is cut out: replaced by the straight line with the same
moments of order 0 and 1 (:func:`_cut`; a bump starts and ends at zero height and slope, so
its own moments are zero, and the slow part of the deck's deflection under the wheel
stays; at a support that deflection is zero anyway). The record is then brought back to
the body through the sprung mass's transfer ``1 / (1 - (f / f_v)^2)``
(:func:`body_acceleration`, discrete form of the same operator, so that on a record without
pulses the round trip returns the record). The transfer is infinite at ``f_v``: a narrow band
around ``f_v`` (half the vehicle-frequency exclusion band, with a raised-cosine edge, inside
that band) is set to zero. Nothing there is ever taken as a bridge peak; it holds the
bridge's forced response to the ringing, which the drive without the bump does not have.

Detection (:func:`detect_transients`): a pulse is a sample of the record high-passed at
``HIGHPASS_FACTOR f_v`` (a zero-phase Butterworth of order 4 run both ways attenuates the
ringing by ``4^-8 ~ 1.5e-5``) that stands ``DETECT_SIGMAS`` (25) robust standard deviations
(1.4826 x median absolute deviation over the bridge part) above zero. Gaussian noise exceeds
8 of them with probability 1e-15 per sample, and a steady bridge component peaks at about
1.4-3 of its own; only an impulse reaches 25. A passage without such a sample is returned
unchanged. The extent of each pulse is read in the contact acceleration, where it is sharp:
the samples above ``max(GATE_SIGMAS (5) robust sigmas, GATE_FRACTION (1 %) of the pulse
peak)``, widened by ``GATE_PAD`` samples. A pulse must also stand ``DETECT_SIGMAS`` out of
the contact acceleration (a road input; the vehicle's own transients, such as a wheel hop
where the deck's slope changes at a support, do not) and be shorter than one period of the
vehicle (an impulse to it; the free vibration of a damped bridge fading after entry is not).

Limits: the contact operator is that of one sprung mass without suspension damping; on a
damped suspension (damping ratio ``zeta``) about ``2 zeta`` of the ringing is left, and on a
vehicle with several degrees of freedom (two axles, pitch) only the mode at ``f_v`` is
annihilated. On a noisy sensor (MEMS class) the second difference buries a joint's pulse in
the noise: it is then not confirmed and nothing is removed. What is removed is reported in
the result's warnings.
"""
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy import fft as sp_fft
from scipy import signal

from .errors import ConfigError

__all__ = ['Cleaned', 'Transient', 'body_acceleration', 'contact_acceleration',
           'detect_transients', 'remove_transients']

#: High-pass corner of the detector in units of the vehicle frequency
HIGHPASS_FACTOR = 4.0
#: Detection level in robust standard deviations of the high-passed bridge part
DETECT_SIGMAS = 25.0
#: Edge of a pulse in the contact acceleration: robust standard deviations of its bridge part
GATE_SIGMAS = 5.0
#: ... and fraction of the pulse's own peak (whichever is higher)
GATE_FRACTION = 0.01
#: Samples added on each side of a pulse's extent (the second difference's reach)
GATE_PAD = 2
#: Half-width of the band set to zero around f_v, as a fraction of the exclusion half-width
NOTCH_FRACTION = 0.5


class Transient(NamedTuple):
    """One impulsive transient cut out of a record."""

    start_index: int        # first sample cut
    end_index: int          # last sample cut
    start_m: float          # chainage of the sensor at the first sample, m
    end_m: float            # ... at the last sample, m
    peak_m_s2: float        # largest contact acceleration of the pulse, m/s^2


class Cleaned(NamedTuple):
    """A record with its transients removed (unchanged when none was found)."""

    accel_m_s2: np.ndarray
    transients: Tuple[Transient, ...]
    notes: Tuple[str, ...]


def _robust_sigma(x: np.ndarray) -> float:
    """1.4826 x median absolute deviation (the standard deviation of Gaussian noise)."""
    if x.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def detect_transients(accel_m_s2: ArrayLike, fs_hz: float, entry_index: int,
                      exit_index: int, *, vehicle_hz: float,
                      sigmas: float = DETECT_SIGMAS) -> list:
    """
    Return coarse windows ``(first, last)`` (samples) of impulsive transients in a record.

    Parameters
    ----------
    accel_m_s2 : array_like
        The passage record (margins included), m/s^2.
    fs_hz : float
        Sample rate, Hz.
    entry_index, exit_index : int
        The bridge part of the record (the robust level is taken there).
    vehicle_hz : float
        Vehicle frequency, Hz (the detector's high-pass is ``HIGHPASS_FACTOR`` times it).
    sigmas : float
        Detection level in robust standard deviations.

    Returns
    -------
    list of (int, int)
        Windows of samples above the level, those closer than a vehicle period merged;
        empty when the high-pass corner is not below Nyquist or nothing stands out.

    Raises
    ------
    ConfigError
        For a sample rate or vehicle frequency that is not positive.

    """
    if not fs_hz > 0 or not vehicle_hz > 0:
        msg = f'fs_hz={fs_hz} and vehicle_hz={vehicle_hz} must be > 0'
        raise ConfigError(msg)
    x = np.asarray(accel_m_s2, dtype=np.float64)
    corner = HIGHPASS_FACTOR * vehicle_hz
    if corner >= 0.45 * fs_hz or x.size < 32 or exit_index - entry_index < 16:
        return []
    sos = signal.butter(4, corner, btype='highpass', fs=fs_hz, output='sos')
    hp = signal.sosfiltfilt(sos, x - np.mean(x))
    level = sigmas * _robust_sigma(hp[entry_index:exit_index])
    over = np.flatnonzero(np.abs(hp) > level) if level > 0 else np.empty(0, int)
    if over.size == 0:
        return []
    split = np.flatnonzero(np.diff(over) > fs_hz / vehicle_hz) + 1
    return [(int(g[0]), int(g[-1])) for g in np.split(over, split)]


def contact_acceleration(accel_m_s2: ArrayLike, fs_hz: float, vehicle_hz: float) -> np.ndarray:
    """
    Contact-point acceleration ``a + a'' / (2 pi f_v)^2`` of an undamped sprung mass.

    The second derivative is the central second difference; the two end samples repeat
    their neighbours.

    Parameters
    ----------
    accel_m_s2 : array_like
        Body acceleration on a uniform clock, m/s^2.
    fs_hz : float
        Sample rate, Hz.
    vehicle_hz : float
        Natural frequency ``sqrt(k / m) / (2 pi)`` of the mass on its suspension, Hz.

    Returns
    -------
    ndarray
        Contact-point acceleration, m/s^2, the length of the input.

    """
    a = np.asarray(accel_m_s2, dtype=np.float64)
    u = a.copy()
    if a.size >= 3:
        gain = (fs_hz / (2.0 * np.pi * vehicle_hz)) ** 2
        u[1:-1] += gain * (a[2:] - 2.0 * a[1:-1] + a[:-2])
        u[0], u[-1] = u[1], u[-2]
    return u


def body_acceleration(contact_m_s2: ArrayLike, fs_hz: float, vehicle_hz: float, *,
                      notch_hz: float) -> np.ndarray:
    """
    Body acceleration of the sprung mass driven by a contact acceleration (inverse operator).

    In the frequency domain (zero padded to twice the length), the inverse of the discrete
    operator of :func:`contact_acceleration`, ``1 - (fs / (pi f_v))^2 sin^2(pi f / fs)``, is
    applied; within ``notch_hz`` of ``f_v`` the output is zero, with a raised-cosine edge
    over the next ``notch_hz / 2``.

    Parameters
    ----------
    contact_m_s2 : array_like
        Contact-point acceleration, m/s^2.
    fs_hz : float
        Sample rate, Hz.
    vehicle_hz : float
        Natural frequency of the sprung mass, Hz.
    notch_hz : float
        Half-width of the band around ``vehicle_hz`` set to zero, Hz (> 0).

    Returns
    -------
    ndarray
        Body acceleration, m/s^2, the length of the input.

    Raises
    ------
    ConfigError
        For a ``notch_hz`` that is not positive.

    """
    if not notch_hz > 0:
        msg = f'notch_hz={notch_hz} must be > 0'
        raise ConfigError(msg)
    u = np.asarray(contact_m_s2, dtype=np.float64)
    n = u.size
    nfft = sp_fft.next_fast_len(2 * n, real=True)
    f = np.arange(nfft // 2 + 1) * fs_hz / nfft
    op = 1.0 - (fs_hz / (np.pi * vehicle_hz)) ** 2 * np.sin(np.pi * f / fs_hz) ** 2
    edge = np.clip((np.abs(f - vehicle_hz) - notch_hz) / (0.5 * notch_hz), 0.0, 1.0)
    keep = 0.5 - 0.5 * np.cos(np.pi * edge)
    gain = np.divide(keep, op, out=np.zeros_like(op), where=keep > 0)
    return sp_fft.irfft(sp_fft.rfft(u, nfft) * gain, nfft)[:n]


def _pulse_extent(u, window, sigma_u, pad, longest):
    """
    Return the samples ``(first, last)`` of one pulse in the contact acceleration, or None.

    None when the window's peak does not stand ``DETECT_SIGMAS`` robust sigmas (``sigma_u``)
    out of the contact acceleration (a transient of the vehicle's own, not of the road: e.g.
    a wheel hop set off where the deck's slope changes at a support), or when the pulse lasts
    longer than ``longest`` samples (not an impulse to the vehicle: e.g. the free vibration
    of a damped bridge decaying after entry).
    """
    lo, hi = window
    seg = np.abs(u[lo:hi + 1])
    if seg.size == 0:
        return None
    peak = float(seg.max())
    if not peak > DETECT_SIGMAS * sigma_u:
        return None
    k = np.flatnonzero(seg > max(GATE_SIGMAS * sigma_u, GATE_FRACTION * peak))
    if k[-1] - k[0] > longest:
        return None
    return max(lo + int(k[0]) - pad, 0), min(lo + int(k[-1]) + pad, u.size - 1)


def _cut(u, a, b):
    """
    Replace ``u[a:b + 1]`` in place by the straight line with the same zeroth and first moments.

    A bump starts and ends at zero height and slope, so its contact acceleration has zero
    moments of order 0 and 1 (net changes of the contact velocity and position): the line
    takes the bump out and keeps the slow part of what else the contact point did over the
    cut (the deck's deflection under the wheel).
    """
    seg = u[a:b + 1]
    s = np.arange(seg.size) - 0.5 * (seg.size - 1)
    ss = float(np.sum(s * s))
    slope = float(np.sum(seg * s)) / ss if ss > 0 else 0.0
    u[a:b + 1] = float(np.mean(seg)) + slope * s


def remove_transients(accel_m_s2: ArrayLike, fs_hz: float, entry_index: int, exit_index: int,
                      chainage_m: ArrayLike, *, vehicle_hz: Optional[float],
                      exclusion_half_width_hz: float) -> Cleaned:
    """
    Cut impulsive transients and the ringing they set off out of a passage record.

    Parameters
    ----------
    accel_m_s2 : array_like
        The passage record (margins included), m/s^2.
    fs_hz : float
        Sample rate, Hz.
    entry_index, exit_index : int
        The bridge part of the record.
    chainage_m : array_like
        Chainage of each sample, m (for the report).
    vehicle_hz : float or None
        Vehicle frequency, Hz (given or identified off the bridge); None: transients are
        only reported.
    exclusion_half_width_hz : float
        Half-width of the band around ``vehicle_hz`` kept out of the bridge peaks, Hz;
        ``NOTCH_FRACTION`` of it is set to zero.

    Returns
    -------
    Cleaned
        The record (the input itself when no transient stands out) and what was removed.

    """
    x = np.asarray(accel_m_s2, dtype=np.float64)
    ch = np.asarray(chainage_m, dtype=np.float64)
    if vehicle_hz is None or not vehicle_hz > 0:
        return Cleaned(x, (), ())
    windows = detect_transients(x, fs_hz, entry_index, exit_index, vehicle_hz=vehicle_hz)
    if not windows:
        return Cleaned(x, (), ())
    u = contact_acceleration(x, fs_hz, vehicle_hz)
    sigma_u = _robust_sigma(u[entry_index:exit_index])
    reach = int(0.5 * fs_hz / vehicle_hz)
    found = []
    for lo, hi in windows:
        ext = _pulse_extent(u, (max(lo - reach, 0), min(hi + reach, x.size - 1)), sigma_u,
                            GATE_PAD, 2 * reach)
        if ext is not None:
            a, b = ext
            found.append(Transient(a, b, float(ch[a]), float(ch[b]),
                                   float(np.max(np.abs(u[a:b + 1])))))
    if not found:
        return Cleaned(x, (), ())
    for t in found:
        _cut(u, t.start_index, t.end_index)
    notch = NOTCH_FRACTION * exclusion_half_width_hz
    y = body_acceleration(u, fs_hz, vehicle_hz, notch_hz=notch)
    return Cleaned(y, tuple(found), (_note(found, vehicle_hz, notch, fs_hz),))


def _note(found: Sequence[Transient], vehicle_hz: float, notch_hz: float, fs_hz: float) -> str:
    """One warning sentence on what was removed."""
    where = '; '.join(
        f'{t.start_m:.3g} to {t.end_m:.3g} m ({(t.end_index - t.start_index + 1) / fs_hz:.3g} '
        f's, peak contact acceleration {t.peak_m_s2:.3g} m/s^2)' for t in found)
    return (f'{len(found)} impulsive road transient(s) (expansion joints, bumps) cut out at '
            f'{where}; the vehicle\'s own ringing at {vehicle_hz:.4g} Hz removed with the '
            f'sprung-mass model (contact acceleration a + a\'\'/(2 pi f_v)^2) and the band '
            f'+/-{notch_hz:.3g} Hz around it set to zero')
