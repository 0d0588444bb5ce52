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
The sensor's mass ``m`` on its suspension (stiffness ``k``, damping ratio ``zeta``, natural
frequency ``f_v``, ``w = 2 pi f_v``) obeys ``a = 2 zeta w e' + w^2 e`` with ``e = u - y``
(contact minus body displacement), so the acceleration of its contact point is
``u'' = a + e''``; undamped,

    u'' = a + a'' / (2 pi f_v)^2                              (:func:`contact_acceleration`)

exactly, whatever the bridge does: the free vibration of the mass (the ringing) is
annihilated, and a bump is a pulse of compact support (``v^2 z''(x)``, as long as the bump).
There, in the contact acceleration, the pulse is cut out: replaced by the straight line with
the same moments of order 0 and 1 (:func:`_cut`; a bump starts and ends at zero height and
slope, so its own moments are zero, and the slow part of the deck's deflection under the
wheel stays; at a support that deflection is zero anyway). The record is then brought back
to the body through the sprung mass's transfer ``1 / (1 - (f / f_v)^2)``
(:func:`body_acceleration`, discrete form of the same operator, so that on a record without
pulses the round trip returns the record). The transfer is infinite at ``f_v``: a narrow
band around ``f_v`` (half the vehicle-frequency exclusion band, with a raised-cosine edge,
inside that band) is set to zero. Nothing there is ever taken as a bridge peak; it holds the
bridge's forced response to the ringing, which the drive without the bump does not have.
``f_v`` and ``zeta`` are fitted to the free vibration off the bridge beyond the pulses
(:func:`fit_sprung_mass`, the frequency refined by a sinusoid fit), the identified vehicle
frequency being only the first value.

Detection (:func:`detect_transients`): a pulse is a sample of the record high-passed at
``HIGHPASS_FACTOR f_v`` (a zero-phase Butterworth of order 4 run both ways attenuates the
ringing by ``4^-8 ~ 1.5e-5``) that stands ``DETECT_SIGMAS`` (25) robust standard deviations
(1.4826 x median absolute deviation over the bridge part) above zero. Gaussian noise exceeds
8 of them with probability 1e-15 per sample, and a steady bridge component peaks at about
1.4-3 of its own; only an impulse reaches 25. A passage without such a sample is returned
unchanged. The extent of each pulse is read in the contact acceleration, where it is sharp:
the run of samples around its peak above ``max(GATE_SIGMAS (5) robust sigmas, GATE_FRACTION
(1 %) of the peak)``, widened by ``GATE_PAD`` samples. A pulse must also stand
``DETECT_SIGMAS`` out of the contact acceleration (a road input; the vehicle's own
transients, such as a wheel hop where the deck's slope changes at a support, do not), be
shorter than one period of the vehicle (an impulse to it; the free vibration of a damped
bridge fading after entry is not) and sum to less than ``KINK_FRACTION`` of its absolute sum
(a bump goes up and comes back down; a kink of the road's slope, as onto a deck deflected by
traffic, is one-signed).

Limits: the contact operator is that of one sprung mass; on a vehicle with several degrees
of freedom (two axles, pitch, wheel hop) only the mode at ``f_v`` is annihilated. A bump
longer than a vehicle period is no impulse and is left alone. On a noisy sensor (MEMS class)
the second difference buries a joint's pulse in the noise: it is then not confirmed and
nothing is removed. What is removed is reported in the result's warnings.
"""
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy import fft as sp_fft
from scipy import signal

from . import identification as ident
from .errors import ConfigError

__all__ = ['Cleaned', 'Transient', 'body_acceleration', 'contact_acceleration', 'cut_pulses',
           'detect_transients', 'fit_sprung_mass', 'remove_transients']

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
#: A pulse whose sum exceeds this fraction of its absolute sum is a slope change, not a bump
KINK_FRACTION = 0.5
#: Time constants of a damped suspension's relative motion added after each pulse
TAIL_TIME_CONSTANTS = 5.0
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
    vehicle_hz: Optional[float]     # frequency of the vehicle's free vibration, Hz
    damping_ratio: float            # of the vehicle's suspension (0 when not fitted)
    fitted: bool = False            # the vehicle model was fitted to its free vibration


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


def _relative_filter(fs_hz, vehicle_hz, damping_ratio):
    """
    Discrete filter from the body acceleration ``a`` to ``e = u - y`` (contact minus body).

    ``a = 2 zeta w e' + w^2 e`` (the suspension's force over the mass), bilinear transform;
    ``(b, a)`` of ``scipy.signal.lfilter``, or None for the undamped ``e = a / w^2`` (also
    when the lag ``2 zeta / w`` is shorter than a sample, which no sampled model resolves).
    """
    w = 2.0 * np.pi * vehicle_hz
    if 2.0 * damping_ratio / w <= 1.0 / fs_hz:
        return None         # a lag shorter than a sample: taken as undamped
    return signal.bilinear([1.0], [2.0 * damping_ratio * w, w * w], fs=fs_hz)


def contact_acceleration(accel_m_s2: ArrayLike, fs_hz: float, vehicle_hz: float, *,
                         damping_ratio: float = 0.0) -> np.ndarray:
    """
    Contact-point acceleration ``u'' = a + e''`` of a sprung mass from its body acceleration.

    ``e = u - y`` solves ``2 zeta w e' + w^2 e = a`` (``w = 2 pi f_v``): ``e = a / w^2``
    without damping, so that ``u'' = a + a'' / w^2``; with damping, ``e`` is the causal
    first-order response (bilinear transform) from the steady state of the first sample. The
    second derivative is the central second difference; the two end samples repeat their
    neighbours.

    Parameters
    ----------
    accel_m_s2 : array_like
        Body acceleration on a uniform clock, m/s^2.
    fs_hz : float
        Sample rate, Hz.
    vehicle_hz : float
        Natural frequency ``sqrt(k / m) / (2 pi)`` of the mass on its suspension, Hz.
    damping_ratio : float
        Damping ratio ``c / (2 sqrt(k m))`` of the suspension.

    Returns
    -------
    ndarray
        Contact-point acceleration, m/s^2, the length of the input.

    """
    a = np.asarray(accel_m_s2, dtype=np.float64)
    filt = _relative_filter(fs_hz, vehicle_hz, damping_ratio)
    if filt is None:
        e = a / (2.0 * np.pi * vehicle_hz) ** 2
    else:       # started in the steady state of the first sample (the mass at rest there)
        e = signal.lfilter(*filt, a, zi=signal.lfilter_zi(*filt) * a[0])[0] if a.size else a
    u = a.copy()
    if a.size >= 3:
        u[1:-1] += fs_hz ** 2 * (e[2:] - 2.0 * e[1:-1] + e[:-2])
        u[0], u[-1] = u[1], u[-2]
    return u


def body_acceleration(contact_m_s2: ArrayLike, fs_hz: float, vehicle_hz: float, *,
                      notch_hz: float, damping_ratio: float = 0.0) -> np.ndarray:
    """
    Body acceleration of the sprung mass driven by a contact acceleration (inverse operator).

    In the frequency domain (zero padded to twice the length), the inverse of the discrete
    operator of :func:`contact_acceleration` (without damping ``1 - (fs / (pi f_v))^2
    sin^2(pi f / fs)``) is applied; within ``notch_hz`` of ``f_v`` the output is zero, with
    a raised-cosine edge over the next ``notch_hz / 2``.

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
    damping_ratio : float
        Damping ratio of the suspension.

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
    filt = _relative_filter(fs_hz, vehicle_hz, damping_ratio)
    rel = (np.full(f.size, (2.0 * np.pi * vehicle_hz) ** -2) if filt is None else
           signal.freqz(*filt, worN=f, fs=fs_hz)[1])
    op = 1.0 - 4.0 * fs_hz ** 2 * np.sin(np.pi * f / fs_hz) ** 2 * rel
    edge = np.clip((np.abs(f - vehicle_hz) - notch_hz) / (0.5 * notch_hz), 0.0, 1.0)
    keep = 0.5 - 0.5 * np.cos(np.pi * edge)
    gain = np.divide(keep, op, out=np.zeros_like(op), where=keep > 0)
    return sp_fft.irfft(sp_fft.rfft(u, nfft) * gain, nfft)[:n]


def fit_sprung_mass(accel_m_s2: ArrayLike, fs_hz: float, segments: Sequence[Tuple[int, int]],
                    *, vehicle_hz: float) -> Optional[Tuple[float, float]]:
    """
    Natural frequency and damping ratio of the sprung mass from its free vibration.

    Off the bridge on a smooth road the body's acceleration solves ``a'' + 2 zeta w a' +
    w^2 (a - g) = 0`` (``g``: the constant part of the specific force): a linear
    least-squares fit of ``(2 zeta w, w^2, -w^2 g)`` to the central differences of the record
    over ``segments`` (differences of the raw record: a filter's edge effects would bias a
    fit on the short margins of a fast passage).

    Parameters
    ----------
    accel_m_s2 : array_like
        The record, m/s^2.
    fs_hz : float
        Sample rate, Hz.
    segments : sequence of (int, int)
        ``[first, last)`` sample ranges holding only the vehicle's free vibration.
    vehicle_hz : float
        A first value of the vehicle frequency, Hz (a fit further than 10 % from it is
        rejected).

    Returns
    -------
    (float, float) or None
        ``(f_v`` in Hz, ``zeta)``, or None when the segments hold less than one period of
        the free vibration or the fit is not a damped oscillator near ``vehicle_hz``.

    """
    x = np.asarray(accel_m_s2, dtype=np.float64)
    if sum(b - a for a, b in segments) < fs_hz / vehicle_hz:
        return None
    rows, rhs = [], []
    for a, b in segments:
        seg = x[max(a, 1) - 1:min(b, x.size - 1) + 1]
        if seg.size < 16:
            continue
        d1 = 0.5 * fs_hz * (seg[2:] - seg[:-2])
        d2 = fs_hz ** 2 * (seg[2:] - 2.0 * seg[1:-1] + seg[:-2])
        rows.append(np.column_stack([d1, seg[1:-1], np.ones(d1.size)]))
        rhs.append(-d2)
    if not rows:
        return None
    (p, q, _), *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    if not q > 0:
        return None
    w = float(np.sqrt(q))
    zeta = max(float(p) / (2.0 * w), 0.0)
    f = w / (2.0 * np.pi)
    if zeta >= 0.5 or abs(f - vehicle_hz) > 0.1 * vehicle_hz:
        return None
    return f, zeta


def _pulse_extent(u, window, sigma_u, pad, longest):
    """
    Return the samples ``(first, last)`` of one pulse in the contact acceleration, or None.

    None when the window's peak does not stand ``DETECT_SIGMAS`` robust sigmas (``sigma_u``)
    out of the contact acceleration (a transient of the vehicle's own, not of the road: e.g.
    a wheel hop set off where the deck's slope changes at a support), or when the pulse lasts
    longer than ``longest`` samples (not an impulse to the vehicle: e.g. the free vibration
    of a damped bridge decaying after entry), or when it is mostly of one sign (a change of
    the road's slope, e.g. onto a deck deflected by other traffic, not a bump: a bump rises
    and comes back down, so its contact acceleration sums to about zero).
    """
    lo, hi = window
    seg = np.abs(u[lo:hi + 1])
    if seg.size == 0:
        return None
    peak = float(seg.max())
    if not peak > DETECT_SIGMAS * sigma_u:
        return None
    k = np.flatnonzero(seg > max(GATE_SIGMAS * sigma_u, GATE_FRACTION * peak))
    # the run around the peak; a bump's curvature crosses zero twice, below the level for
    # up to ~0.06 of the bump's duration when it peaks 25 sigmas up: gaps up to a tenth of
    # the longest pulse are bridged
    runs = np.split(k, np.flatnonzero(np.diff(k) > max(2 * pad + 1, longest // 10)) + 1)
    k = next(r for r in runs if r[0] <= int(np.argmax(seg)) <= r[-1])
    if k[-1] - k[0] > longest:
        return None
    a, b = max(lo + int(k[0]) - pad, 0), min(lo + int(k[-1]) + pad, u.size - 1)
    if abs(float(np.sum(u[a:b + 1]))) > KINK_FRACTION * float(np.sum(np.abs(u[a:b + 1]))):
        return None
    return a, b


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


def _pulses(x, u, fs_hz, bridge, ch, windows, vehicle_hz, damping_ratio=0.0):
    """
    Return the pulses of the coarse ``windows``, their extents read in the contact acceleration.

    With suspension damping the cut also takes ``TAIL_TIME_CONSTANTS`` time constants
    ``2 zeta / w`` of the first-order relative motion after each pulse (the discrete model
    of that motion is exact only to its sampling).
    """
    sigma_u = _robust_sigma(u[bridge[0]:bridge[1]])
    reach = int(0.5 * fs_hz / vehicle_hz)
    tail = int(np.ceil(TAIL_TIME_CONSTANTS * 2.0 * damping_ratio / (2.0 * np.pi * vehicle_hz)
                       * fs_hz))
    found = []
    for lo, hi in windows:
        ext = _pulse_extent(u, (max(lo - reach, 0), min(hi + reach, x.size - 1)), sigma_u,
                            GATE_PAD, 2 * reach)
        if ext is not None:
            a, b = ext[0], min(ext[1] + tail, x.size - 1)
            found.append(Transient(a, b, float(ch[a]), float(ch[b]),
                                   float(np.max(np.abs(u[a:b + 1])))))
    return found


def cut_pulses(contact_m_s2: ArrayLike, fs_hz: float, entry_index: int, exit_index: int,
               chainage_m: ArrayLike, *, longest: int, pad: int = GATE_PAD) -> tuple:
    """
    Cut road pulses (bumps) out of a contact-point acceleration whose vehicle is removed.

    A sample standing ``DETECT_SIGMAS`` robust sigmas (bridge part) out of zero opens a
    window (those closer than ``longest`` merged); each window's pulse is read and checked
    as in :func:`remove_transients` (:func:`_pulse_extent`: a road input, shorter than
    ``longest``, not one-signed), widened by ``pad`` samples and replaced by the straight
    line with its moments of order 0 and 1 (:func:`_cut`).

    Parameters
    ----------
    contact_m_s2 : array_like (N,)
        Contact-point acceleration, m/s^2 (no vehicle ringing left in it).
    fs_hz : float
        Sample rate, Hz.
    entry_index, exit_index : int
        The bridge part of the record (the robust level is taken there).
    chainage_m : array_like (N,)
        Chainage of each sample, m (for the report).
    longest : int
        Longest pulse, samples.
    pad : int
        Samples added on each side of a pulse's extent.

    Returns
    -------
    (ndarray, tuple of Transient)
        The record (the input itself when nothing was cut) and the pulses cut.

    """
    u = np.asarray(contact_m_s2, dtype=np.float64)
    ch = np.asarray(chainage_m, dtype=np.float64)
    sigma = _robust_sigma(u[entry_index:exit_index])
    over = np.flatnonzero(np.abs(u) > DETECT_SIGMAS * sigma) if sigma > 0 else []
    if len(over) == 0:
        return u, ()
    windows = [(int(g[0]), int(g[-1]))
               for g in np.split(over, np.flatnonzero(np.diff(over) > longest) + 1)]
    found = []
    for lo, hi in windows:
        ext = _pulse_extent(u, (max(lo - longest // 2, 0), min(hi + longest // 2, u.size - 1)),
                            sigma, pad, longest)
        if ext is not None:
            found.append(Transient(ext[0], ext[1], float(ch[ext[0]]), float(ch[ext[1]]),
                                   float(np.max(np.abs(u[ext[0]:ext[1] + 1])))))
    if not found:
        return u, ()
    u = u.copy()
    for t in found:
        _cut(u, t.start_index, t.end_index)
    return u, tuple(found)


def _free_tone(x, fs_hz, bridge, found, vehicle_hz):
    """
    Frequency of the vehicle's free vibration in the margins beyond the pulses, Hz, or None.

    :func:`~modeshape_estimator.identification.vehicle_frequency` (a least-squares sinusoid
    fit) on margins that start and end where the pulses at the supports do.
    """
    mid = 0.5 * (bridge[0] + bridge[1])
    e0 = min([bridge[0]] + [t.start_index for t in found if t.end_index < mid])
    e1 = max([bridge[1]] + [t.end_index + 1 for t in found if t.start_index > mid])
    f, src = ident.vehicle_frequency(x, fs_hz, e0, e1, min_hz=0.5 * vehicle_hz,
                                     max_hz=2.0 * vehicle_hz)
    return f if src == 'off_bridge' and abs(f - vehicle_hz) <= 0.1 * vehicle_hz else None


def _free_segments(n, bridge, found, pad):
    """Sample ranges ``[first, last)`` off the bridge and away from every pulse."""
    taken = np.zeros(n, bool)
    taken[bridge[0]:bridge[1]] = True
    for t in found:
        taken[max(t.start_index - pad, 0):t.end_index + pad + 1] = True
    edges = np.flatnonzero(np.diff(np.concatenate([[1], taken.astype(np.int8), [1]])))
    return [(int(a), int(b)) for a, b in zip(edges[0::2], edges[1::2])]


def remove_transients(accel_m_s2: ArrayLike, fs_hz: float, entry_index: int, exit_index: int,
                      chainage_m: ArrayLike, *, vehicle_hz: Optional[float],
                      exclusion_half_width_hz: float) -> Cleaned:
    """
    Cut impulsive transients and the ringing they set off out of a passage record.

    The sprung mass (natural frequency and damping ratio) is fitted to its free vibration
    off the bridge beyond the pulses (:func:`fit_sprung_mass`); without enough of it the
    given frequency and no damping are assumed.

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
        Vehicle frequency, Hz (given or identified off the bridge); None: nothing is done.
    exclusion_half_width_hz : float
        Half-width of the band around the vehicle frequency kept out of the bridge peaks,
        Hz; ``NOTCH_FRACTION`` of it is set to zero.

    Returns
    -------
    Cleaned
        The record (the input itself when no transient stands out), what was removed and
        the vehicle model used.

    """
    x = np.asarray(accel_m_s2, dtype=np.float64)
    ch = np.asarray(chainage_m, dtype=np.float64)
    unchanged = Cleaned(x, (), (), vehicle_hz, 0.0, False)
    if vehicle_hz is None or not vehicle_hz > 0:
        return unchanged
    windows = detect_transients(x, fs_hz, entry_index, exit_index, vehicle_hz=vehicle_hz)
    bridge = (entry_index, exit_index)
    u = contact_acceleration(x, fs_hz, vehicle_hz) if windows else None
    found = _pulses(x, u, fs_hz, bridge, ch, windows, vehicle_hz) if windows else []
    if not found:
        return unchanged
    free = _free_segments(x.size, bridge, found, int(0.5 * fs_hz / vehicle_hz))
    model = fit_sprung_mass(x, fs_hz, free, vehicle_hz=vehicle_hz)
    f_v, zeta = model if model is not None else (float(vehicle_hz), 0.0)
    if model is not None:
        tone = _free_tone(x, fs_hz, bridge, found, vehicle_hz)
        if tone is not None:
            # the sinusoid fit pins the frequency down better than differences of a noisy
            # record
            f_v = tone / float(np.sqrt(1.0 - zeta ** 2))
        u = contact_acceleration(x, fs_hz, f_v, damping_ratio=zeta)
        found = _pulses(x, u, fs_hz, bridge, ch, windows, f_v, zeta) or found
    for t in found:
        _cut(u, t.start_index, t.end_index)
    notch = NOTCH_FRACTION * exclusion_half_width_hz
    y = body_acceleration(u, fs_hz, f_v, notch_hz=notch, damping_ratio=zeta)
    f_ring = f_v * float(np.sqrt(1.0 - zeta ** 2))
    return Cleaned(y, tuple(found), (_note(found, f_ring, zeta, model is not None, notch,
                                           fs_hz),), f_ring, zeta, model is not None)


def _note(found: Sequence[Transient], vehicle_hz: float, zeta: float, fitted: bool,
          notch_hz: float, fs_hz: float) -> str:
    """One warning sentence on what was removed."""
    where = '; '.join(
        f'{t.start_m:.3g} to {t.end_m:.3g} m ({(t.end_index - t.start_index + 1) / fs_hz:.3g} '
        f's, peak contact acceleration {t.peak_m_s2:.3g} m/s^2)' for t in found)
    model = (f'fitted to its free vibration off the bridge: {vehicle_hz:.4g} Hz, damping '
             f'ratio {zeta:.2g}' if fitted else
             f'{vehicle_hz:.4g} Hz, undamped (too little free vibration off the bridge to fit)')
    return (f'{len(found)} impulsive road transient(s) (expansion joints, bumps) cut out at '
            f'{where}; the vehicle\'s own ringing removed with the sprung-mass model '
            f'({model}) and the band +/-{notch_hz:.3g} Hz around it set to zero')
