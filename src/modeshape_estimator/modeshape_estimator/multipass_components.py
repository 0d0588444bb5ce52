"""
Per-passage components of the many-passage estimator, in the chainage domain.

Each passage's record is tapered over its margins, band-passed around a mode, freed of
what every passage repeats and of the support-crossing transients, demodulated with the
mode's carrier and sampled at chainage bins; the rows are then weighted by the passage's
level (:mod:`.multipass` describes the algorithm). Also each passage's power spectrum and
the amplitude spectrum of their sum. Every function here reads one passage (or the rows
of all passages, a few hundred numbers each): :mod:`.multipass_partials` maps them over
the passages and reduces what they return.
"""
import numpy as np
from scipy import fft as sp_fft
from scipy import signal

from . import envelope as env
from . import identification as ident
from .errors import ConfigError

__all__ = ['margin_taper', 'passage_power', 'power_spectrum', 'spectrum_length']


def _bridge_part(p):
    return np.asarray(p.accel_m_s2, dtype=np.float64)[p.entry_index:p.exit_index]


def passage_power(p, nfft: int) -> np.ndarray:
    """
    Return the one-sided power spectrum of a passage's bridge part at ``nfft`` points.

    The bridge part (``accel_m_s2[entry_index:exit_index]``, mean removed) is
    Hann-windowed and zero-padded to ``nfft``; the amplitude is scaled so that a steady
    tone of amplitude A shows A (as ``identification.amplitude_spectrum``) and squared.

    Parameters
    ----------
    p : Passage
        The passage.
    nfft : int
        FFT length, samples (at least the bridge part's length).

    Returns
    -------
    ndarray
        Power, (m/s^2)^2, shape ``(nfft // 2 + 1,)``.

    """
    x = _bridge_part(p)
    w = signal.windows.hann(x.size, sym=False)
    return (2.0 * np.abs(sp_fft.rfft((x - x.mean()) * w, nfft)) / np.sum(w)) ** 2


def spectrum_length(n_max: int) -> int:
    """
    Return the common FFT length of passages whose longest bridge part is ``n_max``.

    Parameters
    ----------
    n_max : int
        Samples of the longest bridge part.

    Returns
    -------
    int
        A fast real FFT length of at least 8 x ``n_max`` (zero padding for the peak
        interpolation).

    """
    return sp_fft.next_fast_len(8 * int(n_max), real=True)


def power_spectrum(power: np.ndarray, n_passages: int, fs_hz: float, nfft: int,
                   n_min: int) -> 'ident.Spectrum':
    """
    Return the passage-averaged amplitude spectrum from the summed powers.

    Parameters
    ----------
    power : ndarray
        Sum over the passages of :func:`passage_power`, (m/s^2)^2.
    n_passages : int
        Number of passages summed.
    fs_hz : float
        Sample rate, Hz.
    nfft : int
        FFT length of the powers, samples.
    n_min : int
        Samples of the shortest bridge part (it sets the resolution).

    Returns
    -------
    Spectrum
        Amplitude ``sqrt(power / n_passages)``, m/s^2: a steady tone of amplitude A in
        every passage shows A.

    """
    amp = np.sqrt(power / n_passages)
    return ident.Spectrum(np.arange(amp.size) * fs_hz / nfft, amp, fs_hz / n_min,
                          fs_hz / nfft, n_min / fs_hz)


def _speed(p):
    return float(p.bridge_length_m) / ((p.exit_ns - p.entry_ns) / 1e9)


def margin_taper(n: int, i0: int, i1: int, *, phase: float = 0.5) -> np.ndarray:
    """
    Window that is 1 on the bridge part ``[i0, i1)`` and falls to 0 (half cosine) over each margin.

    The vehicle's own bounce after exit (large, out of band) would otherwise stop dead at
    the end of the record (or at the zeros the filter pads it with): that step rings in
    every pass band and lands on the ends of the shape. The bridge component is zero in
    the margins, so tapering them changes nothing of it.

    Parameters
    ----------
    n : int
        Record length, samples.
    i0, i1 : int
        First sample on the bridge and first sample after it.
    phase : float
        Where the cosine is sampled, in samples from the record end: 0.5 (half-sample
        offsets, symmetric about the margin's middle; ``envelope.margin_taper``) or 0 (the
        outermost sample exactly 0, as the many-passage estimator uses), 0 to 1.

    Returns
    -------
    ndarray
        The window, shape ``(n,)``.

    Raises
    ------
    ConfigError
        If ``phase`` is outside 0 to 1.

    """
    if not 0.0 <= phase <= 1.0:
        msg = f'phase={phase} must lie in 0..1 (samples from the record end)'
        raise ConfigError(msg)
    w = np.ones(n)
    if i0 > 0:
        w[:i0] = 0.5 * (1.0 - np.cos(np.pi * (np.arange(i0) + phase) / i0))
    m = n - i1
    if m > 0:
        w[i1:] = 0.5 * (1.0 + np.cos(np.pi * (np.arange(m) + 1.0 - phase) / m))
    return w


def _pass_band(s, f_hz, k, others, cfg):
    """Pass band of mode ``k`` around ``f_hz`` for the passage of summary ``s``."""
    return env.pass_band(f_hz, k, s.speed_m_s, s.bridge_length_m, neighbours_hz=others,
                         fs_hz=s.fs_hz, shift_factor=cfg.shift_factor,
                         envelope_factor=cfg.envelope_factor,
                         neighbour_fraction=cfg.neighbour_fraction)


def _band_passed(p, band, cfg):
    """Band-passed record of passage ``p`` in the pass band ``band``."""
    fs = float(p.fs_hz)
    x = np.asarray(p.accel_m_s2, dtype=np.float64)
    if cfg.taper_margins:
        x = x * margin_taper(x.size, p.entry_index, p.exit_index, phase=0.0)
    y, _, _ = env.band_component(x, fs, band, order=cfg.filter_order,
                                 settle_cycles=cfg.settle_cycles,
                                 margins=(p.entry_index, x.size - p.exit_index))
    return y


def _repeated_segment(y, entry_index, bounds):
    """
    Return the segment of component ``y`` that the passages share when aligned at entry.

    ``bounds`` = (samples before entry, samples from entry on) common to all passages.
    The test vehicle's own response (its free vibration set off at entry, the transients
    at the supports) recurs with the same timing in passages at one speed, while the
    response to random traffic has a random phase: the mean of these segments over the
    passages is what every passage repeats (``remove_repeated``).
    """
    before, after = bounds
    return y[entry_index - before:entry_index + after]


def _without_repeated(y, entry_index, bounds, mean):
    """Return a copy of ``y`` less the passages' ``mean`` segment (aligned at entry)."""
    before, after = bounds
    y = y.copy()
    y[entry_index - before:entry_index + after] -= mean
    return y


def _support_transients(p, z, band, cfg):
    """
    Remove the transient of each support crossing from the analytic component ``z``.

    Where the wheel passes a support the deck's rotation there meets the road (or the
    next span): a kink of the wheel path, i.e. an impulse of contact acceleration whose
    weight (deck rotation x speed) is random under traffic, so ``remove_repeated`` keeps
    only its mean. In the band it is a complex multiple of the band-pass impulse
    response centred on that instant; that multiple is fitted by least squares (over
    the samples where the response exceeds 1 % of its peak) and subtracted, at entry and
    exit. The bridge's own component there (``phi(0) = phi(L) = 0`` at the end supports,
    plus its smear) is small and goes with it; where chainage 0 or L is not a support
    (a cantilever end) the shape's end value would go too: set ``support_transients``
    False.
    """
    fs = float(p.fs_hz)
    n = z.size
    out = z
    for i in (p.entry_index, p.exit_index):
        if not 0 <= i < n:
            continue
        imp = np.zeros(n)
        imp[i] = 1.0
        g_r, _, _ = env.band_component(imp, fs, band, order=cfg.filter_order,
                                       settle_cycles=cfg.settle_cycles,
                                       margins=(p.entry_index, n - p.exit_index))
        g = env.analytic_signal(g_r)
        mag = np.abs(g)
        sel = mag > 0.01 * float(mag.max())
        den = float(np.real(np.vdot(g[sel], g[sel])))
        if den > 0:
            out = out - (np.vdot(g[sel], out[sel]) / den) * g
    return out


def _demodulated(p, y, f_hz, cfg, bins_m, band=None):
    """Complex component (from band-passed ``y``) demodulated, at chainage ``bins_m``."""
    fs = float(p.fs_hz)
    z = env.analytic_signal(y)
    if cfg.support_transients and band is not None:
        z = _support_transients(p, z, band, cfg)
    t = (np.arange(y.size) - p.entry_index) / fs
    theta = 2.0 * np.pi * f_hz * t
    if cfg.track_s > 0:
        theta = theta + _phase_track(z * np.exp(-1j * theta), fs, cfg.track_s, p.entry_index,
                                     p.exit_index)
    w = z * np.exp(-1j * theta)
    re, at = env.sample_at_chainage(w.real, p.chainage_m, bins_m, p.entry_index, p.exit_index)
    im, _ = env.sample_at_chainage(w.imag, p.chainage_m, bins_m, p.entry_index, p.exit_index)
    return re + 1j * im, (at - p.entry_index) / fs


def _phase_track(w, fs_hz, track_s, i0, i1):
    """
    Slow phase (rad) of a demodulated component from its square (no sign flips).

    ``w^2`` carries twice the phase of the random modal amplitude and none of the signs of
    the shape; the phase increments of ``w^2`` between samples, averaged over ``track_s``
    (weighted by ``|w|^4``) and halved, integrate to a smooth phase track that follows the
    carrier's drift (traffic mass on the deck, the vehicle's own loading) and the slow
    wander of the random amplitude. Constant outside the bridge part.
    """
    q = w[i0:i1] ** 2
    out = np.zeros(w.size)
    if q.size < 3:
        return out
    inc = q[1:] * np.conj(q[:-1])
    n_win = max(1, int(round(track_s * fs_hz)))
    kernel = np.ones(n_win)
    sm = signal.fftconvolve(inc, kernel, mode='same')
    dphi = 0.5 * np.angle(sm)
    out[i0 + 1:i1] = np.cumsum(dphi)
    out[i1:] = out[i1 - 1]
    return out


def _carrier_correction(w, t):
    """
    Remove a residual carrier offset: rotate so the lag-one co-spectrum is real.

    The lag is taken forward in time on every row: a reverse crossing passes the bins in
    falling chainage, so its lag-one product is conjugated (a carrier offset turns the
    phase by ``dw |dt|`` from one bin to the next whichever way the vehicle drives).
    """
    dt = np.diff(t, axis=1)
    backward = (np.sum(dt, axis=1) < 0)[:, None]
    dt = np.abs(dt)
    for _ in range(2):
        lag = w[:, 1:] * np.conj(w[:, :-1])
        c = np.sum(np.where(backward, np.conj(lag), lag))
        if not np.abs(c) > 0:
            break
        mean_dt = float(np.mean(dt))
        if not mean_dt > 0:
            break
        dw = float(np.angle(c)) / mean_dt
        w = w * np.exp(-1j * dw * t)
    return w


def _weighted(w, power):
    """
    Scale each passage (row) by ``(r_p / r)^-power``: ``r_p`` its RMS over the bridge.

    ``r`` is the RMS over all passages, so units and a uniform level are unchanged. Under
    traffic the level of a passage is itself random and heavy-tailed (a few passages with
    heavy traffic carry much of the power); 0 keeps the plain mean power, 1 gives every
    passage an equal vote (but divides by a level estimated from few modal correlation
    times when the mode is slow: mode 1 of the paper bridge, 2 s). 0.5 was best for all
    three modes of ``study_damped_traffic`` (worst seed 0.9961 / 0.9910 / 0.9910 against
    0.9955 / 0.9896 / 0.9906 with 0 and 0.9947 / 0.9911 / 0.9909 with 1).
    """
    if not power > 0 or w.shape[0] < 2:
        return w
    r = np.sqrt(np.mean(np.abs(w) ** 2, axis=1))
    total = float(np.sqrt(np.mean(r ** 2)))
    if not total > 0:
        return w
    c = np.where(r > 0, (np.maximum(r, 1e-300) / total) ** -power, 0.0)
    return w * c[:, None]
