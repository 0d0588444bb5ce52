"""Frequencies of a passage: spectrum, vehicle frequency, bridge peaks, carrier refinement.

Spectrum
--------
:func:`amplitude_spectrum` is a Hann-windowed FFT of the bridge part of the record (entry to
exit, duration ``T = L / v``), zero-padded to at least ``pad_factor`` (8) times its length,
scaled so that a steady tone of amplitude ``A`` shows a peak of ``A``. Its *resolution*
(``Spectrum.resolution_hz``) is the Rayleigh limit ``1 / T``: two lines closer than that are
not separated, and the Hann main lobe is ``+/- 2 / T`` wide. The zero padding only samples
the same spectrum more densely (bin ``1 / (pad_factor T)``); the peak position inside a bin
comes from parabolic interpolation of the log amplitude (:func:`refine_peak`, exact for a
Gaussian lobe and within a few per cent of a bin for Hann).

Peak picking
------------
:func:`pick_bridge_peaks` takes local maxima of the spectrum whose *local SNR* (peak over
the median of the spectrum within +/- 20 % of its frequency) is at least ``min_snr``,
removes those inside excluded bands (the vehicle frequency, below ``min_hz``), merges maxima
closer than ``merge_hz`` (the two shifted lines ``f_n +/- n v / (2 L)`` of one mode, which
for even modes replace the centre line) keeping the stronger, and returns the ``n_modes``
with the largest local SNR, sorted by frequency. The local SNR is scale-free, so the tiny
third-mode peak (micro-g) counts as much as the first mode's when both stand out of their
surroundings equally. Optional search bands force one peak per band.

Vehicle frequency
-----------------
:func:`vehicle_frequency` uses, in this order, a given value, the dominant peak of the
off-bridge margins (only the vehicle responds there: it has left the bridge or not reached
it), or, without margins, the dominant peak of the passage below the bridge peaks. The
source is reported.

Carrier refinement
------------------
The spectrum peak of an even mode is one of its two shifted lines, off by ``n v / (2 L)``
(1.7 % for mode 2 at 8 m/s on a 30 m bridge). :func:`refine_carrier` removes that bias: the
band-passed component is ``s(t) cos(w t + phi)`` with a signed, slowly varying ``s`` (the
mode shape under the moving sensor), so the square of its analytic signal,
``s(t)^2 exp(2 i (w t + phi))``, has a line at exactly ``2 w`` whatever the signs of ``s``
(its weight ``mean(s^2)`` is the largest line of ``s^2``). The line is located with a
zoom FFT and parabolic interpolation; its phase gives ``phi`` (modulo pi) for sign recovery.
"""
from typing import NamedTuple, Optional

import numpy as np
from scipy import fft as sp_fft
from scipy import signal

from .errors import IdentificationError

__all__ = ['PeakPick', 'Spectrum', 'amplitude_spectrum', 'pick_bridge_peaks',
           'refine_carrier', 'refine_peak', 'vehicle_frequency']


class Spectrum(NamedTuple):
    """Single-sided amplitude spectrum of one record segment."""

    freq_hz: np.ndarray
    amplitude: np.ndarray       # m/s^2 (a tone of amplitude A shows A)
    resolution_hz: float        # Rayleigh resolution 1 / duration
    bin_hz: float               # grid spacing after zero padding
    duration_s: float


class PeakPick(NamedTuple):
    """Bridge peaks picked in a spectrum."""

    frequencies_hz: tuple
    amplitudes: tuple
    snr: tuple
    warnings: tuple


def amplitude_spectrum(x, fs_hz, *, pad_factor=8):
    """Hann-windowed, zero-padded amplitude spectrum of ``x`` (see the module notes).

    Parameters
    ----------
    x : array_like
        Samples on a uniform clock (mean removed inside).
    fs_hz : float
        Sample rate, Hz.
    pad_factor : int
        The FFT length is the next fast length >= ``pad_factor * len(x)``.

    Returns
    -------
    Spectrum

    """
    x = np.asarray(x, dtype=np.float64)
    if fs_hz <= 0 or not np.isfinite(fs_hz):
        msg = f'fs_hz={fs_hz} must be a positive finite number'
        raise IdentificationError(msg)
    n = x.size
    if n < 8:
        msg = f'{n} samples are too few for a spectrum (need >= 8)'
        raise IdentificationError(msg)
    w = signal.windows.hann(n, sym=False)
    nfft = sp_fft.next_fast_len(int(max(pad_factor, 1) * n), real=True)
    spec = sp_fft.rfft((x - np.mean(x)) * w, nfft)
    amp = 2.0 * np.abs(spec) / np.sum(w)
    freq = np.arange(amp.size) * fs_hz / nfft
    return Spectrum(freq, amp, fs_hz / n, fs_hz / nfft, n / fs_hz)


def refine_peak(freq_hz, amplitude, k):
    """Parabolic interpolation of ``log(amplitude)`` around bin ``k``: (frequency, amplitude)."""
    if k <= 0 or k >= amplitude.size - 1:
        return float(freq_hz[k]), float(amplitude[k])
    a, b, c = np.log(np.maximum(amplitude[k - 1:k + 2], 1e-300))
    den = a - 2.0 * b + c
    p = 0.0 if den >= 0 else 0.5 * (a - c) / den
    p = float(np.clip(p, -0.5, 0.5))
    df = freq_hz[1] - freq_hz[0]
    return float(freq_hz[k] + p * df), float(np.exp(b - 0.25 * (a - c) * p))


def _local_floor(spec, k, rel=0.2):
    f = spec.freq_hz[k]
    lo = np.searchsorted(spec.freq_hz, f * (1 - rel))
    hi = np.searchsorted(spec.freq_hz, f * (1 + rel))
    seg = spec.amplitude[lo:max(hi, lo + 3)]
    floor = float(np.median(seg))
    return max(floor, 1e-300)


def _maxima(spec, lo_hz, hi_hz):
    a = spec.amplitude
    k0 = max(int(np.searchsorted(spec.freq_hz, lo_hz)), 1)
    k1 = min(int(np.searchsorted(spec.freq_hz, hi_hz, side='right')), a.size - 1)
    if k1 <= k0:
        return np.empty(0, int)
    seg = a[k0 - 1:k1 + 1]
    idx, _ = signal.find_peaks(seg)
    return idx + k0 - 1


def _excluded(f, exclude):
    return any(lo <= f <= hi for lo, hi in exclude)


def pick_bridge_peaks(spec, n_modes, *, min_hz, max_hz, merge_hz, exclude=(),
                      search_bands=None, min_snr=3.0):
    """Pick ``n_modes`` bridge peaks in ``spec`` (see the module notes).

    Parameters
    ----------
    spec : Spectrum
        Spectrum of the bridge part.
    n_modes : int
        Number of peaks wanted.
    min_hz, max_hz : float
        Search range, Hz.
    merge_hz : float
        Maxima closer than this belong to one mode (the stronger is kept), Hz.
    exclude : sequence of (lo_hz, hi_hz)
        Bands that hold no bridge peak (the vehicle frequency).
    search_bands : sequence of (lo_hz, hi_hz), optional
        One band per mode: the strongest maximum inside each band is taken, whatever its
        SNR (a warning is returned when it is below ``min_snr``).
    min_snr : float
        Smallest local SNR (amplitude ratio) of a peak.

    Returns
    -------
    PeakPick
        Coarse (interpolated) frequencies in ascending order.

    Raises
    ------
    IdentificationError
        If no peak at all is found.

    """
    warnings = []
    if search_bands is not None:
        out = []
        for i, (lo, hi) in enumerate(search_bands):
            ks = [k for k in _maxima(spec, lo, hi) if not _excluded(spec.freq_hz[k], exclude)]
            if not ks:
                msg = f'no spectral peak inside the search band {lo:g}-{hi:g} Hz of mode {i + 1}'
                raise IdentificationError(msg)
            k = max(ks, key=lambda j: spec.amplitude[j])
            f, a = refine_peak(spec.freq_hz, spec.amplitude, k)
            snr = a / _local_floor(spec, k)
            if snr < min_snr:
                warnings.append(f'mode {i + 1}: the peak at {f:.4g} Hz stands only {snr:.2g} '
                                f'times above its surroundings (min_snr={min_snr:g})')
            out.append((f, a, snr))
        out.sort()
        return PeakPick(tuple(o[0] for o in out), tuple(o[1] for o in out),
                        tuple(o[2] for o in out), tuple(warnings))
    cands = []
    for k in _maxima(spec, min_hz, max_hz):
        f = spec.freq_hz[k]
        if _excluded(f, exclude):
            continue
        snr = spec.amplitude[k] / _local_floor(spec, k)
        if snr >= min_snr:
            cands.append((float(snr), int(k)))
    # merge maxima of one mode: keep the stronger (amplitude) within merge_hz
    cands.sort(key=lambda c: -spec.amplitude[c[1]])
    kept = []
    for snr, k in cands:
        f = spec.freq_hz[k]
        if all(abs(f - spec.freq_hz[j]) > merge_hz for _, j in kept):
            kept.append((snr, k))
    if not kept:
        msg = (f'no spectral peak with local SNR >= {min_snr:g} between {min_hz:.3g} and '
               f'{max_hz:.3g} Hz outside the excluded bands {list(exclude)}')
        raise IdentificationError(msg)
    kept.sort(key=lambda c: -c[0])
    chosen = kept[:n_modes]
    if len(chosen) < n_modes:
        warnings.append(f'only {len(chosen)} of {n_modes} bridge peaks found (local SNR >= '
                        f'{min_snr:g})')
    out = []
    for snr, k in chosen:
        f, a = refine_peak(spec.freq_hz, spec.amplitude, k)
        out.append((f, a, snr))
    out.sort()
    return PeakPick(tuple(o[0] for o in out), tuple(o[1] for o in out),
                    tuple(o[2] for o in out), tuple(warnings))


def vehicle_frequency(accel_m_s2, fs_hz, entry_index, exit_index, *, given_hz=None,
                      min_hz, max_hz, min_off_bridge_s=2.0):
    """Return (vehicle frequency in Hz or None, source) for a passage record.

    Sources: 'given' (``given_hz``), 'off_bridge' (dominant peak of the margins before entry
    and after exit, each at least ``min_off_bridge_s`` long and not silent), 'passage'
    (dominant peak of the bridge part; a guess, the caller should warn) or None.
    """
    if given_hz is not None:
        return float(given_hz), 'given'
    x = np.asarray(accel_m_s2, dtype=np.float64)
    n_min = int(min_off_bridge_s * fs_hz)
    parts = [p for p in (x[:entry_index], x[exit_index:]) if p.size >= max(n_min, 8)]
    power = None
    grid = None
    for p in parts:
        if not np.any(p - np.mean(p)):
            continue
        s = amplitude_spectrum(p, fs_hz)
        if grid is None:
            grid = np.arange(0.0, fs_hz / 2, min(s.bin_hz, 0.01))
            power = np.zeros(grid.size)
        power += np.interp(grid, s.freq_hz, s.amplitude ** 2)
    if power is not None:
        sel = (grid >= min_hz) & (grid <= max_hz)
        if np.any(sel) and np.max(power[sel]) > 0:
            k = np.flatnonzero(sel)[int(np.argmax(power[sel]))]
            f, _ = refine_peak(grid, np.sqrt(power), k)
            return f, 'off_bridge'
    seg = x[entry_index:exit_index]
    if seg.size >= 8:
        s = amplitude_spectrum(seg, fs_hz)
        sel = (s.freq_hz >= min_hz) & (s.freq_hz <= max_hz)
        if np.any(sel) and np.max(s.amplitude[sel]) > 0:
            k = np.flatnonzero(sel)[int(np.argmax(s.amplitude[sel]))]
            f, _ = refine_peak(s.freq_hz, s.amplitude, k)
            return f, 'passage'
    return None, None


def refine_carrier(z, fs_hz, f_hz, search_hz, *, points=400):
    """Refine the carrier of a band-passed component from its analytic signal.

    Parameters
    ----------
    z : ndarray (complex)
        Analytic signal of the component over the bridge part (sample 0 is t = 0).
    fs_hz : float
        Sample rate, Hz.
    f_hz : float
        Coarse carrier, Hz.
    search_hz : float
        Search half-width around ``f_hz``, Hz.
    points : int
        Zoom-FFT points over ``2 f_hz +/- 2 search_hz``.

    Returns
    -------
    (float, float, bool)
        Carrier frequency (Hz), phase ``phi`` (rad, modulo pi, at sample 0) so that
        ``Re(z exp(-i (2 pi f t + phi)))`` is the signed component, and whether the line was
        found inside the search range (False: coarse value returned).

    """
    y = np.asarray(z) ** 2
    f0 = 2.0 * f_hz - 2.0 * search_hz
    f1 = 2.0 * f_hz + 2.0 * search_hz
    m = int(points)
    spec = signal.zoom_fft(y, [f0, f1], m=m, fs=fs_hz, endpoint=True)
    mag = np.abs(spec)
    k = int(np.argmax(mag))
    grid = np.linspace(f0, f1, m)
    found = 0 < k < m - 1
    if not found:
        k0 = int(np.argmin(np.abs(grid - 2 * f_hz)))
        return float(f_hz), 0.5 * float(np.angle(spec[k0])), False
    f2, _ = refine_peak(grid, mag, k)
    # phase of the line at the refined frequency (direct DTFT at one frequency)
    n = np.arange(y.size)
    line = np.dot(y, np.exp(-2j * np.pi * f2 / fs_hz * n))
    return 0.5 * f2, 0.5 * float(np.angle(line)), True


def exclusion_band(f_hz, half_width_hz):
    """Return the (lo, hi) band of half-width ``half_width_hz`` around ``f_hz``."""
    return (f_hz - half_width_hz, f_hz + half_width_hz)


def merge_distance_hz(n_modes, speed_m_s, length_m, resolution_hz):
    """Merge distance of maxima of one mode: its shifted lines plus the Hann main lobe.

    The shifted lines of mode ``n`` sit ``n v / L`` apart; with ``n <= n_modes`` and the
    Hann lobe half-width ``2 / T`` on either side this is ``n_modes v / L + 2 / T``.
    """
    return n_modes * speed_m_s / length_m + 2.0 * resolution_hz


def optional_float(x) -> Optional[float]:
    """Return ``float(x)``, or None for None / nan."""
    if x is None:
        return None
    x = float(x)
    return None if np.isnan(x) else x
