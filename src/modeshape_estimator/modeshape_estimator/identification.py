"""
Frequencies of a passage: spectrum, vehicle frequency, bridge peaks, carrier refinement.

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
:func:`pick_bridge_peaks` keeps local maxima of the spectrum that

* are the largest value within ``+/- max(20 % of their frequency, merge_hz)`` (the lobe
  of one mode, ``merge_hz``, holds its two shifted lines ``f_n +/- n v / (2 L)``, which for
  even modes replace the centre line, and the window's main lobe; their side lobes and
  ripples are not peaks of their own);
* stand at least ``min_snr`` (20) times above their *floor*, the median of the spectrum
  within ``+/- max(20 % f, 3 merge_hz)`` with their own lobe left out (scale-free: a
  micro-g third mode in a quiet region counts as much as the first mode); when fewer than
  ``n_modes`` do, the clearest maxima above ``WEAK_SNR`` (5; noise alone exceeds it with
  probability 3e-8 per bin) fill the missing modes, with a warning;
* are at least ``min_relative_amplitude`` (1e-4, 80 dB, about the dynamic range of a good
  vibration sensor) of the strongest maximum (this drops numerical or road-periodic lines
  far below the bridge response);
* lie outside the excluded bands (the vehicle frequency) and above ``min_hz``;

and returns the first ``n_modes`` of them in ascending frequency (the *first* bridge
modes). Optional search bands instead take the strongest maximum inside each band.

Vehicle frequency
-----------------
:func:`vehicle_frequency` uses, in this order, a given value, the dominant tone of the
off-bridge margins (only the vehicle responds there: it has left the bridge or not reached
it; a least-squares sinusoid fit refines it, also on a record of one or two cycles), or,
without margins, the strongest peak of the passage (a guess, reported with a warning and
not excluded). The source is reported.

Carrier refinement
------------------
The carrier of each mode's component (frequency, its drift with the shape, phase) is fitted by
:func:`~modeshape_estimator.carrier.fit_carrier` (re-exported here).
"""
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike
from scipy import fft as sp_fft
from scipy import signal

from .carrier import CarrierFit, fit_carrier, weight_integral  # noqa: F401 - front door
from .errors import IdentificationError

#: Local SNR below which a maximum is not taken even to fill a missing mode: for noise
#: alone (Rayleigh amplitudes) P(A > 5 x median) = 2^-25 ~ 3e-8 per bin.
WEAK_SNR = 5.0

__all__ = ['CarrierFit', 'PeakPick', 'Spectrum', 'amplitude_spectrum', 'fit_carrier',
           'pick_bridge_peaks', 'refine_peak', 'vehicle_frequency', 'weight_integral']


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


def amplitude_spectrum(x: ArrayLike, fs_hz: float, *, pad_factor: int = 8) -> 'Spectrum':
    """
    Hann-windowed, zero-padded amplitude spectrum of ``x`` (see the module notes).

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


def refine_peak(freq_hz: np.ndarray, amplitude: np.ndarray, k: int) -> Tuple[float, float]:
    """
    Parabolic interpolation of ``log(amplitude)`` around bin ``k``: (frequency, amplitude).

    Parameters
    ----------
    freq_hz, amplitude : ndarray
        Spectrum bins (Hz) and amplitudes.
    k : int
        Bin of the maximum.

    Returns
    -------
    (float, float)
        Interpolated frequency (Hz) and amplitude (the bin's own at the spectrum's ends).

    """
    if k <= 0 or k >= amplitude.size - 1:
        return float(freq_hz[k]), float(amplitude[k])
    a, b, c = np.log(np.maximum(amplitude[k - 1:k + 2], 1e-300))
    den = a - 2.0 * b + c
    p = 0.0 if den >= 0 else 0.5 * (a - c) / den
    p = float(np.clip(p, -0.5, 0.5))
    df = freq_hz[1] - freq_hz[0]
    return float(freq_hz[k] + p * df), float(np.exp(b - 0.25 * (a - c) * p))


def _dominant(spec, k, merge_hz, rel=0.2):
    """Tell whether the maximum at bin ``k`` dominates ``+/- max(rel f, merge_hz)`` around it."""
    f = spec.freq_hz
    fk = f[k]
    w_dom = max(rel * fk, merge_hz)
    lo = np.searchsorted(f, fk - w_dom)
    hi = np.searchsorted(f, fk + w_dom, side='right')
    return bool(spec.amplitude[k] >= np.max(spec.amplitude[lo:hi]))


def _floor(spec, k, merge_hz, rel=0.2):
    """
    Noise floor around the maximum at bin ``k``.

    Median amplitude over ``+/- max(rel f, 3 merge_hz)`` around the peak, the peak's own
    lobe (``+/- merge_hz``) left out.
    """
    f = spec.freq_hz
    a = spec.amplitude
    fk = f[k]
    w = max(rel * fk, 3.0 * merge_hz)
    l0 = np.searchsorted(f, fk - w)
    l1 = np.searchsorted(f, fk - merge_hz)
    r0 = np.searchsorted(f, fk + merge_hz, side='right')
    r1 = np.searchsorted(f, fk + w, side='right')
    seg = np.concatenate([a[l0:l1], a[r0:r1]])
    floor = float(np.median(seg)) if seg.size else float(np.median(a))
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


def _pick_in_bands(spec, search_bands, *, exclude, merge_hz, min_snr):
    """Take the strongest maximum inside each mode's search band (whatever its SNR)."""
    warnings = []
    out = []
    for i, (lo, hi) in enumerate(search_bands):
        ks = [k for k in _maxima(spec, lo, hi) if not _excluded(spec.freq_hz[k], exclude)]
        if not ks:
            msg = f'no spectral peak inside the search band {lo:g}-{hi:g} Hz of mode {i + 1}'
            raise IdentificationError(msg)
        k = max(ks, key=lambda j: spec.amplitude[j])
        f, a = refine_peak(spec.freq_hz, spec.amplitude, k)
        snr = a / _floor(spec, k, merge_hz)
        if snr < min_snr:
            warnings.append(f'mode {i + 1}: the peak at {f:.4g} Hz stands only {snr:.2g} '
                            f'times above its surroundings (min_snr={min_snr:g})')
        out.append((f, a, snr))
    out.sort()
    return PeakPick(tuple(o[0] for o in out), tuple(o[1] for o in out),
                    tuple(o[2] for o in out), tuple(warnings))


def _candidates(spec, min_hz, max_hz, *, exclude, merge_hz, min_snr,
                min_relative_amplitude):
    """Return the (bin, SNR) of the strong and of the weak dominant maxima in range."""
    ks = _maxima(spec, min_hz, max_hz)
    keep = np.ones(ks.size, bool)
    for lo, hi in exclude:
        keep &= ~((spec.freq_hz[ks] >= lo) & (spec.freq_hz[ks] <= hi))
    ks = ks[keep]
    top = float(np.max(spec.amplitude[ks])) if ks.size else 0.0
    ks = ks[spec.amplitude[ks] >= min_relative_amplitude * top]
    strong, weak = [], []
    for k in ks.tolist():
        if not _dominant(spec, k, merge_hz):
            continue        # the floor (a median) is only needed for dominant maxima
        snr = spec.amplitude[k] / _floor(spec, k, merge_hz)
        if snr >= min_snr:
            strong.append((int(k), float(snr)))
        elif snr >= WEAK_SNR:
            weak.append((int(k), float(snr)))
    return strong, weak


def pick_bridge_peaks(spec: 'Spectrum', n_modes: int, *, min_hz: float, max_hz: float,
                      merge_hz: float, exclude: Sequence[Tuple[float, float]] = (),
                      search_bands: Optional[Sequence[Tuple[float, float]]] = None,
                      min_snr: float = 20.0,
                      min_relative_amplitude: float = 1e-4) -> 'PeakPick':
    """
    Pick the first ``n_modes`` bridge peaks in ``spec`` (see the module notes).

    Parameters
    ----------
    spec : Spectrum
        Spectrum of the bridge part.
    n_modes : int
        Number of peaks wanted.
    min_hz, max_hz : float
        Search range, Hz.
    merge_hz : float
        Width of one mode's lobe (its shifted lines and the window's main lobe), Hz.
    exclude : sequence of (lo_hz, hi_hz)
        Bands that hold no bridge peak (the vehicle frequency).
    search_bands : sequence of (lo_hz, hi_hz), optional
        One band per mode: the strongest maximum inside each band is taken, whatever its
        SNR (a warning is returned when it is below ``min_snr``).
    min_snr : float
        Smallest local SNR (peak over the floor around it) of a peak.
    min_relative_amplitude : float
        Smallest amplitude of a peak relative to the strongest one in the search range
        (1e-4 = 80 dB, about the dynamic range of a good vibration sensor).

    Returns
    -------
    PeakPick
        Coarse (interpolated) frequencies in ascending order.

    Raises
    ------
    IdentificationError
        If no peak at all is found.

    """
    if search_bands is not None:
        return _pick_in_bands(spec, search_bands, exclude=exclude, merge_hz=merge_hz,
                              min_snr=min_snr)
    warnings = []
    strong, weak = _candidates(spec, min_hz, max_hz, exclude=exclude, merge_hz=merge_hz,
                               min_snr=min_snr,
                               min_relative_amplitude=min_relative_amplitude)
    chosen = strong[:n_modes]
    if len(chosen) < n_modes and weak:
        # fill the missing modes with the clearest weak peaks (not the lowest: a weak line
        # below a strong mode is more likely a spurious one than a bridge mode)
        extra = sorted(weak, key=lambda c: -c[1])[:n_modes - len(chosen)]
        for k, snr in extra:
            warnings.append(f'weak bridge peak at {spec.freq_hz[k]:.4g} Hz (local SNR '
                            f'{snr:.2g}, below min_snr={min_snr:g}) taken as a mode')
        chosen = sorted(chosen + extra)
    if not chosen:
        msg = (f'no spectral peak with local SNR >= {WEAK_SNR:g} between {min_hz:.3g} and '
               f'{max_hz:.3g} Hz outside the excluded bands {list(exclude)}')
        raise IdentificationError(msg)
    if len(chosen) < n_modes:
        warnings.append(f'only {len(chosen)} of {n_modes} bridge peaks found (local SNR >= '
                        f'{WEAK_SNR:g}, amplitude >= {min_relative_amplitude:g} of the '
                        f'strongest)')
    out = []
    for k, snr in chosen:
        f, a = refine_peak(spec.freq_hz, spec.amplitude, k)
        out.append((f, a, snr))
    return PeakPick(tuple(o[0] for o in out), tuple(o[1] for o in out),
                    tuple(o[2] for o in out), tuple(warnings))


def _ls_power(x, fs_hz, freqs):
    """Energy of ``x`` explained by a least-squares fit of [cos, sin, 1] at each frequency."""
    n = x.size
    t = np.arange(n) / fs_hz
    xm = x - np.mean(x)
    out = np.empty(freqs.size)
    for j0 in range(0, freqs.size, 256):
        f = freqs[j0:j0 + 256]
        ph = 2.0 * np.pi * t[:, None] * f[None, :]
        c = np.cos(ph)
        s = np.sin(ph)
        c -= c.mean(axis=0)          # the constant term: project it out
        s -= s.mean(axis=0)
        cc = np.sum(c * c, axis=0)
        ss = np.sum(s * s, axis=0)
        cs = np.sum(c * s, axis=0)
        xc = xm @ c
        xs = xm @ s
        det = cc * ss - cs ** 2
        det = np.where(det > 1e-12 * np.maximum(cc * ss, 1e-300), det, np.inf)
        out[j0:j0 + 256] = (ss * xc ** 2 - 2 * cs * xc * xs + cc * xs ** 2) / det
    return out


def _tone_precision_hz(x, fs_hz, f_hz):
    """
    Return the standard deviation of the frequency of a sinusoid fitted to ``x`` (CRB).

    ``sigma_f^2 = 12 / ((2 pi)^2 rho N T^2)`` with ``rho = A^2 / (2 sigma^2)`` the
    signal-to-residual ratio of the least-squares fit of [cos, sin, 1] at ``f_hz``, ``N`` the
    samples and ``T`` the duration: how well a record this short pins the tone down.
    """
    n = x.size
    if n < 8:
        return np.inf
    explained = float(_ls_power(x, fs_hz, np.array([f_hz]))[0])
    total = float(np.sum((x - np.mean(x)) ** 2))
    resid_var = max(total - explained, 1e-300 * max(total, 1e-300)) / (n - 3)
    rho = explained / n / resid_var                # (A^2 / 2) / sigma^2
    if not np.isfinite(rho) or rho <= 0.0:
        return np.inf
    dur = n / fs_hz
    return float(np.sqrt(12.0 / ((2.0 * np.pi) ** 2 * rho * n * dur ** 2)))


def _off_bridge_tone(x, fs_hz, entry_index, exit_index, *, min_hz, max_hz, min_cycles,
                     short_cycles, short_precision):
    """Return the dominant tone of the margins (Hz), or None (see vehicle_frequency)."""
    parts = [p - np.mean(p) for p in (x[:entry_index], x[exit_index:]) if p.size >= 16]
    parts = [p for p in parts if np.any(p)]
    hi_hz = min(max_hz, 0.45 * fs_hz)
    if parts:
        nfft = sp_fft.next_fast_len(max(4 * max(p.size for p in parts), int(8 * fs_hz / max(
            min_hz, 1e-3))), real=True)
        freq = np.arange(nfft // 2 + 1) * fs_hz / nfft
        power = sum(np.abs(sp_fft.rfft(p, nfft)) ** 2 for p in parts)
        sel = np.flatnonzero((freq >= min_hz) & (freq <= hi_hz))
        # a tone must stand out of the margins' spectrum (noise alone: power max / median
        # over ~1e4 bins is ~14; 25 = (WEAK_SNR)^2)
        if sel.size and np.max(power[sel]) > WEAK_SNR ** 2 * np.median(power[sel]):
            f_c = freq[sel[int(np.argmax(power[sel]))]]
            dur = max(p.size for p in parts) / fs_hz
            grid = np.linspace(max(min_hz, f_c - 2.0 / dur), min(hi_hz, f_c + 2.0 / dur), 201)
            step = max(1, int(fs_hz / (10.0 * grid[-1])))    # block means: >= 10 per period
            ls = 0.0
            for p in parts:
                m = (min(p.size, 4096 * step) // step) * step
                ls = ls + _ls_power(p[p.size - m:].reshape(-1, step).mean(axis=1),
                                    fs_hz / step, grid)
            k = int(np.argmax(ls))
            f, _ = refine_peak(grid, np.sqrt(np.maximum(ls, 0.0)), k)
            if dur * f >= min_cycles:
                return float(f)
            longest = max(parts, key=np.size)
            m = (longest.size // step) * step
            if dur * f >= short_cycles and _tone_precision_hz(
                    longest[longest.size - m:].reshape(-1, step).mean(axis=1), fs_hz / step,
                    f) <= short_precision * f:
                return float(f)
    return None


def vehicle_frequency(accel_m_s2: ArrayLike, fs_hz: float, entry_index: int,
                      exit_index: int, *, given_hz: Optional[float] = None, min_hz: float,
                      max_hz: float, min_off_bridge_cycles: float = 1.0,
                      short_cycles: float = 0.25, short_precision: float = 0.005
                      ) -> Tuple[Optional[float], Optional[str]]:
    """
    Return (vehicle frequency in Hz or None, source) for a passage record.

    Sources, in order: 'given' (``given_hz``); 'off_bridge': the dominant tone of the
    margins before entry and after exit (only the vehicle responds there), found as the
    maximum of the summed periodograms and refined by a least-squares sinusoid fit (exact
    for a free vibration, also on records of one or two cycles); each margin must hold at
    least 16 samples and not be silent, and the longer one must hold at least
    ``min_off_bridge_cycles`` periods of the tone found, or, at high speed over a short
    run-in, at least ``short_cycles`` periods with the tone pinned down to
    ``short_precision`` of its frequency (Cramer-Rao bound of the fit,
    :func:`_tone_precision_hz`: a clean free vibration, as on a smooth road); 'passage': the
    dominant peak of the bridge part (a guess: the caller should warn); or None.

    Parameters
    ----------
    accel_m_s2 : array_like
        The passage record (margins included), m/s^2.
    fs_hz : float
        Sample rate, Hz.
    entry_index, exit_index : int
        The bridge part of the record.
    given_hz : float, optional
        A known vehicle frequency, Hz (taken as is).
    min_hz, max_hz : float
        Search range, Hz.
    min_off_bridge_cycles, short_cycles, short_precision : float
        Acceptance of the off-bridge tone (see above).

    Returns
    -------
    (float or None, str or None)
        Frequency (Hz) and its source ('given', 'off_bridge', 'passage'), or (None, None).

    """
    if given_hz is not None:
        return float(given_hz), 'given'
    x = np.asarray(accel_m_s2, dtype=np.float64)
    f = _off_bridge_tone(x, fs_hz, entry_index, exit_index, min_hz=min_hz, max_hz=max_hz,
                         min_cycles=min_off_bridge_cycles, short_cycles=short_cycles,
                         short_precision=short_precision)
    if f is not None:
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


def exclusion_band(f_hz: float, half_width_hz: float) -> Tuple[float, float]:
    """
    Return the (lo, hi) band of half-width ``half_width_hz`` around ``f_hz``.

    Parameters
    ----------
    f_hz, half_width_hz : float
        Centre and half-width, Hz.

    Returns
    -------
    (float, float)
        Band edges, Hz.

    """
    return (f_hz - half_width_hz, f_hz + half_width_hz)


def merge_distance_hz(n_modes: int, speed_m_s: float, length_m: float,
                      resolution_hz: float) -> float:
    """
    Merge distance of maxima of one mode: its shifted lines plus the Hann main lobe.

    The shifted lines of mode ``n`` sit ``n v / L`` apart; with ``n <= n_modes`` and the
    Hann lobe half-width ``2 / T`` on either side this is ``n_modes v / L + 2 / T``.

    Parameters
    ----------
    n_modes : int
        Highest mode sought.
    speed_m_s, length_m : float
        Vehicle speed (m/s) and bridge length (m).
    resolution_hz : float
        ``1 / T`` of the bridge part, Hz.

    Returns
    -------
    float
        Merge distance, Hz.

    """
    return n_modes * speed_m_s / length_m + 2.0 * resolution_hz


def optional_float(x: Optional[float]) -> Optional[float]:
    """
    Return ``float(x)``, or None for None / nan.

    Parameters
    ----------
    x : float or None
        Value.

    Returns
    -------
    float or None
        ``float(x)``, None for None or nan.

    """
    if x is None:
        return None
    x = float(x)
    return None if np.isnan(x) else x
