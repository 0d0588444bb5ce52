"""
Many-passage mode shapes of a bridge kept vibrating by random excitation (traffic, wind).

Why several passages
--------------------
On a damped bridge in service the bridge-frequency part of the test vehicle's response is
not the free vibration of the paper (set off at entry, decayed by ``exp(-zeta w t)``), but
the bridge's stationary random vibration under traffic: mode ``n`` contributes
``phi_n(x(t)) A_n(t) exp(i w_n t)`` to the analytic signal of the band-passed response,
where ``A_n`` is a slowly varying random complex amplitude with correlation time
``1 / (zeta_n w_n)`` (2 s for mode 1 of the paper's bridge at 2 % damping, 0.5 s for
mode 2). One passage therefore gives ``|phi_n|`` times a random modulation. Over many
passages with independent traffic, ``E |A_n|^2`` is the same at every time, so the RMS
of the component across passages at a chainage follows ``|phi_n|``.

Algorithm (:func:`combine_passages`)
------------------------------------
1. Frequencies: given (``MultiPassConfig.frequencies_hz``) or picked in the passage-averaged
   power spectrum of the bridge parts (``identification.pick_bridge_peaks``), with the
   vehicle frequency (given or from the off-bridge margins,
   ``identification.vehicle_frequency``, median over passages) kept out.
2. Per passage and mode: the record, tapered to zero over the margins outside the bridge
   (half cosine; the vehicle's own bounce after exit would otherwise stop dead at the end
   of the record and ring in every band), is band-passed with the paper's pass-band rule
   (``envelope.pass_band``, ``envelope.band_component``; ``envelope_factor`` 9 instead of
   6: the random amplitude widens the component). The part every passage repeats - the
   test vehicle's own free vibration set off at entry and its transients, the same at
   every passage at one speed - is the mean over the passages aligned at entry and is
   subtracted (``remove_repeated``); the traffic-driven part has a random phase and
   averages out. Then the analytic signal (``envelope.analytic_signal``), demodulated with
   the mode's carrier, ``W_p(t) = z_p(t) exp(-i w t)``, sampled at chainage bins ``x_k``
   (``bin_m`` apart, by the measured chainage: ``envelope.sample_at_chainage``). Before
   demodulation the transient of the entry and exit support crossings (a kink of the
   wheel path of random weight under traffic) is fitted as a multiple of the band-pass
   impulse response and subtracted (``support_transients``, :func:`_support_transients`;
   it held the ends of mode 3 at 0.4 instead of 0). Each passage is then scaled by
   ``(r_p / r)^-passage_weight`` (``r_p`` its RMS over the bridge; :func:`_weighted`).
3. The chainage cross-spectral matrix ``G_kl = mean_p conj(W_pk) W_pl``; a residual
   carrier offset is removed from the phase of the lag-one terms. Then
   ``G = D R D``, ``D = diag(phi(x_k))`` and ``R`` the correlation of ``A`` between the
   times the sensor passes ``x_k`` and ``x_l``: positive at short lags, falling with the
   lag (and, band-limited, swinging negative about ``1 / (2 B)`` away).
4. Magnitude: ``|phi(x_k)| ~ sqrt(G_kk)`` (the RMS of the envelope across passages).
   Signs: the leading eigenvector of the coherence ``Re G_kl / sqrt(G_kk G_ll)`` (equal
   votes; ``sign_vote='covariance'`` weights them by amplitude) restricted to the lags
   where the components stay coherent (``|mean coherence| >= min_coherence``, contiguous
   from one bin, at most ``max_lag_m``). For ``S |D| R |D| S`` (``S`` the signs) with a
   non-negative ``R``, Perron-Frobenius makes that vector ``S`` times a positive vector:
   its signs are those of the shape. Neighbouring chainages vote through their
   co-spectrum; a node (a sign change) is bridged by the lags longer than one bin. This
   works for modes 1 and 2 of the paper's bridge under traffic; for mode 3 (modal
   correlation time ``1 / (zeta_3 w_3)`` ~ 0.12 s, i.e. 0.25 m at 2 m/s, shorter than the
   band-pass smears) the vote cannot bridge the nodes: see the node rule below.
   Node rule (``node_depth``, :func:`_node_signs`): an interior minimum of the RMS at
   most ``node_depth`` (0.35) of the lobes on both sides is a node, where the sign
   changes whatever the vote says (a real shape crosses zero at an interior zero, unless
   it is a double zero, a U-shaped minimum: a symmetric mode at a pier); each lobe between
   nodes takes one sign; not with fewer than ``node_min_passages``. That gives mode 3 its
   signs (0.33 -> 0.978 median over the 10 seeds of ``study_damped_traffic``, 0.995 with
   the support-transient fit) and changes nothing on modes 1-2.
   Smear correction (``smear_correction``, :func:`smear_width_m`): the band-pass smears
   the moving sensor's ``phi(x(t)) q(t)`` in chainage; for a zero-phase filter the power
   is ``E|h*q|^2 (phi^2 + eps^2 phi'^2)`` with ``eps`` computed from the filter response
   and the passage-averaged spectrum, and ``eps^2 phi'^2`` (``phi'`` of the signed shape)
   is subtracted before the square root. At a node of mode 3 (``eps`` = 0.53 m) it
   removes the floor of ~0.16; on modes 1-2 (narrow modal peaks, ``eps`` ~0.3 m) it is
   small.
   Optionally (``track_s > 0``) each component's slow phase drift is tracked from its
   square before demodulation (no gain measured on the paper's bridge; off by default).
5. Uncertainty: ``bootstrap`` resamples of the passages (with replacement); per grid
   point the 2.5-97.5 % band and the standard deviation of the normalised shape, and the
   spread of the paper's accuracy measure (against the reference, or against the estimate
   itself when no reference is given).
6. Convergence: the same estimate from the first ``N`` passages, ``N = 1..P``, and its
   accuracy (paper Eq. 39, ``|a.b| / (|a||b|)``, and MAC) against the reference, and against
   the all-passage estimate.

Assumptions: the passages cross the same bridge the same way (entry at chainage 0) at
similar speeds, and the excitation is stationary over the passages (traffic of the same
kind). The shapes are normalised as the single-passage estimator's
(``envelope.normalise_shape``: max |value| = 1, first lobe positive).
"""
import concurrent.futures
from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Optional

import numpy as np
from scipy import fft as sp_fft
from scipy import signal
from driveby_common.config import check_fields, DictConfig, param

from . import envelope as env
from . import identification as ident
from .errors import ConfigError, IdentificationError, InsufficientDataError
from .reference import mac, paper_mac, ReferenceModes
from .result import find_mode

__all__ = ['MultiPassConfig', 'MultiPassMode', 'MultiPassResult', 'StudyResult',
           'averaged_spectrum', 'combine_passages', 'passage_from_simulation',
           'passages_from_simulations', 'plot_convergence', 'reproduce_studies',
           'study_damped_traffic']


@dataclass(frozen=True)
class MultiPassConfig(DictConfig):
    """Configuration of the many-passage estimator (frozen, validated once)."""

    error_cls = ConfigError

    modes: int = param(3, 'Number of bridge modes', lo=1, hi=20)
    grid_points: int = param(21, 'Chainage grid points from 0 to L for the shapes', lo=2,
                             hi=100001)
    bin_m: float = param(0.5, 'Spacing of the chainage bins of the cross-spectral matrix, m',
                         lo=1e-3, hi=1000.0)
    frequencies_hz: tuple[float, ...] = param(
        (0.0,), 'Bridge frequencies, Hz, one per mode; [0.0] = pick them in the '
        'passage-averaged spectrum', lo=0.0, hi=100000.0)
    search_bands_hz: tuple[float, ...] = param(
        (0.0,), 'Optional search band per mode, flat [lo1, hi1, lo2, hi2, ...] Hz (the '
        'strongest maximum of the averaged spectrum in each); [0.0] = automatic', lo=0.0,
        hi=100000.0)
    vehicle_frequency_hz: float = param(
        0.0, 'Vehicle frequency kept out of the bridge peaks, Hz; 0 = from the off-bridge '
        'margins', lo=0.0, hi=10000.0)
    min_frequency_hz: float = param(0.5, 'Lowest frequency searched, Hz', lo=0.0, hi=10000.0)
    max_frequency_hz: float = param(0.0, 'Highest frequency searched, Hz; 0 = 0.4 x sample '
                                    'rate', lo=0.0, hi=100000.0)
    min_snr: float = param(3.0, 'Smallest local SNR of a peak in the averaged spectrum',
                           lo=1.0, hi=1e12)
    min_relative_amplitude: float = param(1e-5, 'Smallest peak relative to the strongest',
                                          lo=0.0, hi=1.0)
    filter_order: int = param(4, 'Butterworth order of the band-pass prototype', lo=1, hi=12)
    shift_factor: float = param(1.0, 'c of the pass-band rule (see envelope.pass_band)',
                                lo=0.0, hi=10.0)
    envelope_factor: float = param(9.0, 'd of the pass-band rule (see envelope.pass_band); '
                                   'wider than a single passage needs (random amplitude)',
                                   lo=0.25, hi=100.0)
    neighbour_fraction: float = param(0.5, 'Pass band at most this fraction of the distance '
                                      'to the nearest other peak', lo=0.05, hi=0.95)
    settle_cycles: float = param(2.5, 'Filter settling time in units of 1/half-width', lo=0.0,
                                 hi=100.0)
    min_coherence: float = param(0.3, 'Lags of the sign vote: coherence of the components at '
                                 'least this', lo=0.0, hi=1.0)
    max_lag_m: float = param(5.0, 'Longest chainage lag of the sign vote, m', lo=0.0,
                             hi=100000.0)
    track_s: float = param(0.0, 'Window of the slow phase track of each component, s (0 = '
                           'fixed carrier)', lo=0.0, hi=1000.0)
    passage_weight: float = param(
        0.5, 'Divide each passage by (its RMS over the bridge)^this before combining: 0 = '
        'the plain mean power (loud passages dominate), 1 = equal votes', lo=0.0, hi=1.0)
    sign_vote: str = param('coherence', 'Matrix whose leading eigenvector gives the signs: '
                           'covariance (votes weighted by amplitude) or coherence (equal)',
                           choices=('covariance', 'coherence'))
    node_depth: float = param(
        0.35, 'Node rule of the signs: an interior minimum of the RMS shape at most this '
        'fraction of the lobes on both sides is a node (sign change), whatever the '
        'coherence vote says there (not at a double zero: a U-shaped minimum); 0 = '
        'coherence vote only', lo=0.0, hi=0.95)
    node_min_passages: int = param(
        8, 'Fewest passages for the node rule: the RMS of fewer fades (Rayleigh amplitude) '
        'as deep as a node by chance', lo=1, hi=100000)
    smear_correction: bool = param(True, 'Remove the bias the band-pass smear puts on the '
                                   'RMS where the shape is small (nodes, ends)')
    support_transients: bool = param(True, 'Fit and remove the transient of the entry and '
                                     'exit support crossings from each component')
    taper_margins: bool = param(True, 'Taper the record to zero over the margins outside the '
                                'bridge before filtering (no step at the record ends)')
    remove_repeated: bool = param(True, 'Subtract the mean component over passages (aligned '
                                  'at entry): what the test vehicle itself repeats')
    bootstrap: int = param(200, 'Bootstrap resamples of the passages (0 = none)', lo=0,
                           hi=100000)
    seed: int = param(0, 'Seed of the bootstrap resampling', lo=0)

    def __post_init__(self):
        check_fields(self, ConfigError)
        f = self.given_frequencies
        if f is not None and len(f) != self.modes:
            msg = (f'frequencies_hz={list(self.frequencies_hz)} gives {len(f)} value(s) but '
                   f'modes={self.modes}; give one per mode or [0.0]')
            raise ConfigError(msg)
        b = self.search_bands
        if b is not None and (len(b) != self.modes or any(lo >= hi for lo, hi in b)):
            msg = (f'search_bands_hz={list(self.search_bands_hz)} must hold one (lo, hi) '
                   f'pair with lo < hi per mode (modes={self.modes})')
            raise ConfigError(msg)

    @property
    def search_bands(self):
        """Search bands as ((lo, hi), ...) or None for automatic picking."""
        v = self.search_bands_hz
        if all(x == 0 for x in v):
            return None
        if len(v) % 2:
            msg = f'search_bands_hz={list(v)} must hold (lo, hi) pairs (even length)'
            raise ConfigError(msg)
        return tuple((float(v[i]), float(v[i + 1])) for i in range(0, len(v), 2))

    @property
    def given_frequencies(self):
        """Given frequencies as a tuple, or None to identify them."""
        v = self.frequencies_hz
        if all(x == 0 for x in v):
            return None
        return tuple(float(x) for x in v)


@dataclass(frozen=True)
class MultiPassMode:
    """
    Many-passage estimate of one mode.

    ``shape`` signed, max |value| = 1, at ``positions_m``; ``rms_m_s2`` the RMS across passages of
    the component's envelope (instantaneous amplitude, m/s^2) there; ``band_lo`` / ``band_hi`` the
    2.5 / 97.5 % bootstrap band and ``std`` the bootstrap standard deviation of the normalised
    shape; ``convergence_n`` the numbers of passages with the accuracy of the estimate from the
    first N: ``paper_mac_vs_n`` / ``mac_vs_n`` against the reference (None without one) and
    ``self_paper_mac_vs_n`` against the all-passage estimate; ``bootstrap_paper_mac`` the (2.5, 50,
    97.5) % points of the paper measure of the bootstrap shapes (against the reference, else
    against ``shape``).
    """

    mode: int
    frequency_hz: float
    positions_m: tuple
    shape: tuple
    rms_m_s2: tuple
    band_lo: tuple
    band_hi: tuple
    std: tuple
    coherent_lag_m: float
    n_passages: int
    convergence_n: tuple
    self_paper_mac_vs_n: tuple
    bootstrap_paper_mac: tuple
    mac: Optional[float] = None
    paper_mac: Optional[float] = None
    paper_mac_vs_n: Optional[tuple] = None
    mac_vs_n: Optional[tuple] = None
    reference_shape: Optional[tuple] = None
    magnitude_paper_mac: Optional[float] = None

    def to_dict(self):
        """Return a JSON-safe mapping."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class MultiPassResult:
    """Many-passage result: one :class:`MultiPassMode` per mode, plus what was combined."""

    n_passages: int
    vehicle_frequency_hz: Optional[float]
    modes: tuple
    warnings: tuple = ()
    passage_ids: tuple = ()

    def mode(self, n):
        """Return the :class:`MultiPassMode` of mode number ``n`` (1-based)."""
        return find_mode(self.modes, n)

    def to_dict(self):
        """Return a JSON-safe mapping (schema ``modeshape_estimator/multipass/v1``)."""
        return {'schema': 'modeshape_estimator/multipass/v1', 'n_passages': self.n_passages,
                'vehicle_frequency_hz': self.vehicle_frequency_hz,
                'modes': [m.to_dict() for m in self.modes], 'warnings': list(self.warnings),
                'passage_ids': list(self.passage_ids)}


# ---------------------------------------------------------------------------------------
# identification over passages

def _bridge_part(p):
    return np.asarray(p.accel_m_s2, dtype=np.float64)[p.entry_index:p.exit_index]


def averaged_spectrum(passages):
    """
    Return the passage-averaged amplitude spectrum of the bridge parts (a ``Spectrum``).

    Each bridge part is Hann-windowed and zero-padded to one common FFT length (8 x the
    longest); the powers are averaged and the square root taken, so a steady tone of
    amplitude A in every passage shows A (as ``identification.amplitude_spectrum``).
    """
    parts = [_bridge_part(p) for p in passages]
    fs = float(passages[0].fs_hz)
    n_max = max(x.size for x in parts)
    n_min = min(x.size for x in parts)
    nfft = sp_fft.next_fast_len(8 * n_max, real=True)
    power = np.zeros(nfft // 2 + 1)
    for x in parts:
        w = signal.windows.hann(x.size, sym=False)
        power += (2.0 * np.abs(sp_fft.rfft((x - x.mean()) * w, nfft)) / np.sum(w)) ** 2
    amp = np.sqrt(power / len(parts))
    return ident.Spectrum(np.arange(amp.size) * fs / nfft, amp, fs / n_min, fs / nfft,
                          n_min / fs)


def _speed(p):
    return float(p.bridge_length_m) / ((p.exit_ns - p.entry_ns) / 1e9)


def _frequencies(passages, cfg, warnings):
    fs = float(passages[0].fs_hz)
    length = float(passages[0].bridge_length_m)
    max_hz = cfg.max_frequency_hz or 0.4 * fs
    found = []
    for p in passages:
        fv, src = ident.vehicle_frequency(p.accel_m_s2, fs, p.entry_index, p.exit_index,
                                          given_hz=cfg.vehicle_frequency_hz or None,
                                          min_hz=cfg.min_frequency_hz, max_hz=max_hz)
        if fv is not None and src != 'passage':
            found.append(fv)
        if cfg.vehicle_frequency_hz:
            break
    fv = float(np.median(found)) if found else None
    if fv is None:
        warnings.append('vehicle frequency unknown (no vehicle_frequency_hz, quiet margins):'
                        ' not kept out of the bridge peaks')
    given = cfg.given_frequencies
    if given is not None:
        return list(given), fv
    spec = averaged_spectrum(passages)
    speed = float(np.median([_speed(p) for p in passages]))
    rate = speed / length
    exclude = [] if fv is None else [ident.exclusion_band(fv, 2.0 * spec.resolution_hz + rate)]
    picks = ident.pick_bridge_peaks(
        spec, cfg.modes, min_hz=max(cfg.min_frequency_hz, (cfg.modes + 2) * rate),
        max_hz=max_hz, merge_hz=ident.merge_distance_hz(cfg.modes, speed, length,
                                                        spec.resolution_hz),
        exclude=exclude, min_snr=cfg.min_snr, search_bands=cfg.search_bands,
        min_relative_amplitude=cfg.min_relative_amplitude)
    warnings.extend(picks.warnings)
    if not picks.frequencies_hz:
        msg = 'no bridge mode found in the passage-averaged spectrum'
        raise IdentificationError(msg)
    return list(picks.frequencies_hz), fv


# ---------------------------------------------------------------------------------------
# chainage-domain components

def _margin_taper(n, i0, i1):
    """
    Window that is 1 on the bridge part and falls to 0 (half cosine) over each margin.

    The vehicle's own bounce after exit (large, out of band) would otherwise stop dead at
    the end of the record (or at the zeros the filter pads it with): that step rings in
    every pass band and lands on the ends of the shape.
    """
    w = np.ones(n)
    if i0 > 0:
        w[:i0] = 0.5 * (1.0 - np.cos(np.pi * np.arange(i0) / i0))
    m = n - i1
    if m > 0:
        w[i1:] = 0.5 * (1.0 + np.cos(np.pi * (np.arange(m) + 1) / m))
    return w


def _band_passed(p, f_hz, k, others, cfg):
    """Band-passed record of mode ``k`` around ``f_hz`` and its pass band."""
    fs = float(p.fs_hz)
    x = np.asarray(p.accel_m_s2, dtype=np.float64)
    if cfg.taper_margins:
        x = x * _margin_taper(x.size, p.entry_index, p.exit_index)
    band = env.pass_band(f_hz, k, _speed(p), float(p.bridge_length_m), neighbours_hz=others,
                         fs_hz=fs, shift_factor=cfg.shift_factor,
                         envelope_factor=cfg.envelope_factor,
                         neighbour_fraction=cfg.neighbour_fraction)
    y, _, _ = env.band_component(x, fs, band, order=cfg.filter_order,
                                 settle_cycles=cfg.settle_cycles,
                                 margins=(p.entry_index, x.size - p.exit_index))
    return y, band


def _remove_repeated(ys, passages):
    """
    Subtract the part of the components that every passage repeats (mean over passages).

    Aligned at the entry sample: the test vehicle's own response (its free vibration set off
    at entry, the transients at the supports) recurs with the same timing in passages at
    one speed, while the response to random traffic has a random phase and averages out.
    """
    before = min(p.entry_index for p in passages)
    after = min(y.size - p.entry_index for y, p in zip(ys, passages))
    seg = np.array([y[p.entry_index - before:p.entry_index + after]
                    for y, p in zip(ys, passages)])
    mean = seg.mean(axis=0)
    out = []
    for y, p in zip(ys, passages):
        y = y.copy()
        y[p.entry_index - before:p.entry_index + after] -= mean
        out.append(y)
    return out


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


def _lag_bins(g, cfg, bin_m):
    """Largest lag (bins) with coherence >= min_coherence, contiguous from lag 1."""
    d = np.sqrt(np.maximum(np.real(np.diag(g)), 0.0))
    max_lag = max(1, int(math.floor(cfg.max_lag_m / bin_m + 1e-9)))
    lag = 0
    for m in range(1, min(max_lag, g.shape[0] - 1) + 1):
        num = abs(np.sum(np.diagonal(g, m)))
        den = float(np.sum(d[:-m] * d[m:]))
        if den <= 0 or num / den < cfg.min_coherence:
            break
        lag = m
    return lag


def _shape_from_g(g, lag, normalised=True):
    """
    Signed shape on the bins from the cross-spectral matrix (RMS and Perron signs).

    ``G_kl = phi_k phi_l R_kl``, ``R`` the correlation of the random amplitude between the
    instants the sensor passes ``x_k`` and ``x_l``; the vote matrix is ``Re G`` (or the
    coherence ``Re G_kl / sqrt(G_kk G_ll)``, equal votes) kept for ``|k - l| <= lag``,
    the lags over which ``R`` stays positive (band-limited, it swings negative about
    ``1 / (2 B)`` away, B the pass band's half-width; ``_lag_bins`` stops before).
    """
    rms = np.sqrt(np.maximum(np.real(np.diag(g)), 0.0))
    h = np.real(g).copy()
    if normalised:
        d = np.where(rms > 0, rms, 1.0)
        h = h / np.outer(d, d)
    k = np.arange(h.shape[0])
    h[np.abs(k[:, None] - k[None, :]) > max(lag, 1)] = 0.0
    vals, vecs = np.linalg.eigh(h)
    v = vecs[:, -1]
    sign = np.where(v >= 0, 1.0, -1.0)
    return sign * rms


def _node_signs(signed, rms, depth):
    """
    Impose a sign change at every deep interior minimum of ``rms`` (a node).

    The coherence vote cannot bridge a node when the modal amplitude decorrelates faster
    than the sensor crosses the low-amplitude region around it (mode 3 of the damped paper
    bridge: correlation time ``1 / (zeta w)`` ~ 0.12 s, i.e. 0.25 m at 2 m/s, while the
    band-pass smear holds the RMS near its floor over about +/- 0.5 m). A real mode shape
    crosses zero at an interior node unless ``phi = phi' = 0`` there (a symmetric mode at
    a pier, recognised by its U-shaped minimum: :func:`_double_zero`), so an interior
    minimum of the RMS at most ``depth`` times the largest value on each side of it (with
    a lobe of that height between it and the previous node) is taken as a node. When
    there is one, each lobe between nodes gets one sign, alternating at the nodes, the
    first lobe that of the vote's majority there (weighted by ``rms``); with none the
    vote's signs are returned unchanged.
    """
    n = rms.size
    if depth <= 0 or n < 5:
        return signed
    peak = float(np.max(rms))
    if not peak > 0:
        return signed
    minima, _ = signal.find_peaks(-rms)
    nodes = []
    for i in minima:
        left = float(np.max(rms[:i])) if not nodes else float(np.max(rms[nodes[-1]:i + 1]))
        right = float(np.max(rms[i:]))
        if rms[i] > depth * min(left, right) or _double_zero(rms, i, min(left, right)):
            continue
        if nodes and left * depth < max(rms[i], rms[nodes[-1]]):
            # no lobe between this minimum and the previous node: keep the deeper one
            if rms[i] < rms[nodes[-1]]:
                nodes[-1] = int(i)
            continue
        nodes.append(int(i))
    if not nodes:
        return signed
    edges = [0] + [i + 1 for i in nodes] + [n]
    vote = np.sign(signed)
    first = np.sum(vote[edges[0]:edges[1]] * rms[edges[0]:edges[1]])
    sign = 1.0 if first >= 0 else -1.0
    out = np.empty(n)
    for a, b in zip(edges[:-1], edges[1:]):
        out[a:b] = sign * rms[a:b]
        sign = -sign
    return out


def _double_zero(rms, i, lobe):
    """
    Whether the minimum of ``rms`` at ``i`` is a U (double zero) rather than a V (node).

    A symmetric mode of a continuous bridge touches zero at a pier with zero slope
    (``phi = phi' = 0``) and keeps its sign. Near a simple zero ``|phi|`` grows linearly,
    near a double zero quadratically: the distances from the minimum at which ``rms``
    reaches 0.25 and 0.5 of the smaller lobe have the ratio 0.48 for a sine (0.5 for a
    V) and 0.71 for a U; above 0.6 (on both sides) it is a U.
    """
    ratios = []
    for side in (rms[i::-1], rms[i:]):
        d = []
        for level in (0.25 * lobe, 0.5 * lobe):
            above = np.flatnonzero(side >= level)
            if not above.size or above[0] == 0:
                return False
            j = int(above[0])             # first bin at or above; interpolate the crossing
            d.append(j - 1 + (level - side[j - 1]) / (side[j] - side[j - 1]))
        if d[1] < 2.0:
            return False
        ratios.append(d[0] / d[1])
    return min(ratios) > 0.6


def smear_width_m(sos, spectrum, fs_hz, lo_hz, hi_hz, speed_m_s):
    """
    Chainage scale ``eps`` of the band-pass smear of a moving sensor's component.

    The sensor reads ``phi(x(t)) q(t)``; a zero-phase filter ``h`` gives
    ``phi (h * q) - v phi' ((s h) * q) + ...`` (``x(t - s) = x(t) - v s``), and for an even
    ``h`` the two terms are uncorrelated, so the mean power is
    ``E|h*q|^2 (phi^2 + eps^2 phi'^2)`` with
    ``eps^2 = v^2 int |H'|^2 S df / (4 pi^2 int |H|^2 S df)``, ``H`` the zero-phase response
    and ``S`` the power spectrum of the record around the band (``spectrum``: the
    passage-averaged amplitude spectrum). Where the modal peak is narrow against the pass
    band (``H`` flat across it) ``eps`` is small; where the modal band is wider than the
    pass band (mode 3 of the damped paper bridge) the smear floors the RMS at nodes and
    ends at about ``eps |phi'|``.
    """
    width = hi_hz - lo_hz
    f = np.asarray(spectrum.freq_hz)
    sel = (f > lo_hz - width) & (f < hi_hz + width) & (f > 0)
    if np.count_nonzero(sel) < 8:
        return 0.0
    fs = f[sel]
    s_f = np.asarray(spectrum.amplitude)[sel] ** 2
    _, h = signal.sosfreqz(sos, worN=fs, fs=float(fs_hz))
    h2 = np.abs(h) ** 2                      # forward-backward: zero phase, |H|^2
    dh = np.gradient(h2, fs)
    num = float(np.sum(dh ** 2 * s_f))
    den = float(np.sum(h2 ** 2 * s_f))
    if not den > 0:
        return 0.0
    return float(speed_m_s * math.sqrt(num / den) / (2.0 * math.pi))


def _smear_corrected(signed, bins_m, eps_m, iterations=3):
    """Remove ``eps^2 phi'^2`` from the power of a signed RMS shape (``smear_width_m``)."""
    if not eps_m > 0:
        return signed
    power = signed ** 2
    cur = signed
    for _ in range(iterations):
        d = np.gradient(cur, bins_m)
        cur = np.sign(signed) * np.sqrt(np.maximum(power - (eps_m * d) ** 2, 0.0))
    return cur


def _carrier_correction(w, t):
    """Remove a residual carrier offset: rotate so the lag-one co-spectrum is real."""
    dt = np.diff(t, axis=1)
    for _ in range(2):
        c = np.sum(w[:, 1:] * np.conj(w[:, :-1]))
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


def _to_grid(bins_m, values, positions):
    return np.interp(positions, bins_m, values)


def combine_passages(passages, config=None, reference=None, *, positions_m=None):
    """
    Combine passages under random excitation into signed mode shapes (module notes).

    Parameters
    ----------
    passages : sequence of Passage
        Complete passages of one bridge (``passage.extract_passages``; several drives may
        be concatenated). Incomplete ones are skipped with a warning.
    config : MultiPassConfig, optional
        Defaults if None.
    reference : ReferenceModes or array_like, optional
        Reference shapes for the accuracy figures (array: (n_modes, len(positions_m))).
    positions_m : array_like, optional
        Chainages of the output (default ``config.grid_points`` from 0 to L).

    Returns
    -------
    MultiPassResult

    """
    cfg = config if config is not None else MultiPassConfig()
    warnings = []
    ok = []
    for i, p in enumerate(passages):
        if getattr(p, 'ok', True) and p.entry_ns is not None and p.exit_ns is not None:
            ok.append(p)
        else:
            warnings.append(f'passage {i} skipped: {getattr(p, "reason", "incomplete")}')
    if not ok:
        msg = 'combine_passages needs at least one complete passage'
        raise InsufficientDataError(msg)
    length = float(ok[0].bridge_length_m)
    fs = float(ok[0].fs_hz)
    for p in ok:
        if not math.isclose(float(p.bridge_length_m), length, rel_tol=1e-6) or not \
                math.isclose(float(p.fs_hz), fs, rel_tol=1e-6):
            msg = (f'passages differ: bridge_length_m {p.bridge_length_m} vs {length}, '
                   f'fs_hz {p.fs_hz} vs {fs}; combine passages of one bridge and rate')
            raise ConfigError(msg)
    positions = (np.linspace(0.0, length, cfg.grid_points) if positions_m is None
                 else np.asarray(positions_m, dtype=np.float64))
    n_bins = max(3, int(round(length / cfg.bin_m)) + 1)
    bins = np.linspace(0.0, length, n_bins)
    bin_m = bins[1] - bins[0]
    freqs, fv = _frequencies(ok, cfg, warnings)
    ref_rows = None
    if reference is not None:
        if isinstance(reference, ReferenceModes):
            ref_rows = reference.shapes_at(positions)
        else:
            arr = np.atleast_2d(np.asarray(reference, dtype=np.float64))
            ref_rows = np.stack([env.normalise_shape(r)[0] for r in arr])
    rng = np.random.default_rng(cfg.seed)
    n_p = len(ok)
    boot_idx = rng.integers(0, n_p, (cfg.bootstrap, n_p)) if cfg.bootstrap else None
    modes = []
    spec = None
    for k, f_k in enumerate(freqs, start=1):
        others = [f for f in freqs if f != f_k] + ([fv] if fv is not None else [])
        rows, times = [], []
        ys, band = [], None
        for p in ok:
            y, band = _band_passed(p, f_k, k, others, cfg)
            ys.append(y)
        if cfg.remove_repeated and n_p >= 3:
            ys = _remove_repeated(ys, ok)
        for p, y in zip(ok, ys):
            w, t = _demodulated(p, y, f_k, cfg, bins, band)
            rows.append(w)
            times.append(t)
        w = _weighted(_carrier_correction(np.array(rows), np.array(times)),
                      cfg.passage_weight)
        if band is not None and band.limited_by:
            warnings.append(f'mode {k}: pass band clipped by the {band.limited_by}')
        eps_m = 0.0
        if cfg.smear_correction and band is not None:
            if spec is None:
                spec = averaged_spectrum(ok)
            sos = env._bandpass_sos(int(cfg.filter_order), float(band.lo_hz),
                                    float(band.hi_hz), fs)
            eps_m = smear_width_m(sos, spec, fs, band.lo_hz, band.hi_hz,
                                  float(np.median([_speed(p) for p in ok])))

        def estimate(sel, lag=None):
            ws = w[sel]
            g = ws.conj().T @ ws / max(len(ws), 1)
            lg = _lag_bins(g, cfg, bin_m) if lag is None else lag
            raw = _shape_from_g(g, lg, cfg.sign_vote == 'coherence')
            rms = np.sqrt(np.maximum(np.real(np.diag(g)), 0.0))
            if len(ws) >= cfg.node_min_passages:
                raw = _node_signs(raw, rms, cfg.node_depth)
            raw = _smear_corrected(raw, bins, eps_m)
            return raw, rms, lg

        raw, rms, lag = estimate(np.arange(n_p))
        if lag == 0:
            warnings.append(f'mode {k}: components not coherent even one bin ({bin_m:.3g} m)'
                            f' apart: signs unreliable')
        shape, scale = env.normalise_shape(_to_grid(bins, raw, positions))
        rms_grid = _to_grid(bins, rms, positions)
        ref = ref_rows[k - 1] if ref_rows is not None and k <= ref_rows.shape[0] else None
        # convergence with the number of passages (the first N)
        conv_n, self_vs_n, ref_vs_n, ref_mac_vs_n = [], [], [], []
        for n in range(1, n_p + 1):
            s_n = env.normalise_shape(_to_grid(bins, estimate(np.arange(n))[0], positions))[0]
            conv_n.append(n)
            self_vs_n.append(paper_mac(s_n, shape) if np.any(s_n) else 0.0)
            if ref is not None:
                ref_vs_n.append(paper_mac(s_n, ref) if np.any(s_n) else 0.0)
                ref_mac_vs_n.append(mac(s_n, ref) if np.any(s_n) else 0.0)
        # bootstrap
        if boot_idx is not None:
            boots = []
            for sel in boot_idx:
                s_b = env.normalise_shape(_to_grid(bins, estimate(sel)[0], positions))[0]
                if np.dot(s_b, shape) < 0:
                    s_b = -s_b
                boots.append(s_b)
            boots = np.array(boots)
            lo, hi = np.percentile(boots, [2.5, 97.5], axis=0)
            std = np.std(boots, axis=0)
            target = ref if ref is not None else shape
            pm = [paper_mac(b, target) if np.any(b) else 0.0 for b in boots]
            boot_pm = tuple(float(v) for v in np.percentile(pm, [2.5, 50.0, 97.5]))
        else:
            lo = hi = shape
            std = np.zeros_like(shape)
            boot_pm = (float('nan'),) * 3
        m = dict(mode=k, frequency_hz=float(f_k), positions_m=tuple(positions.tolist()),
                 shape=tuple(shape.tolist()), rms_m_s2=tuple(rms_grid.tolist()),
                 band_lo=tuple(lo.tolist()), band_hi=tuple(hi.tolist()),
                 std=tuple(std.tolist()), coherent_lag_m=float(lag * bin_m), n_passages=n_p,
                 convergence_n=tuple(conv_n), self_paper_mac_vs_n=tuple(self_vs_n),
                 bootstrap_paper_mac=boot_pm)
        if ref is not None:
            m.update(mac=mac(shape, ref), paper_mac=paper_mac(shape, ref),
                     magnitude_paper_mac=paper_mac(np.abs(shape), np.abs(ref)),
                     paper_mac_vs_n=tuple(ref_vs_n), mac_vs_n=tuple(ref_mac_vs_n),
                     reference_shape=tuple(ref.tolist()))
        modes.append(MultiPassMode(**m))
    return MultiPassResult(n_passages=n_p, vehicle_frequency_hz=fv, modes=tuple(modes),
                           warnings=tuple(warnings),
                           passage_ids=tuple(f'{p.source}#{p.index}' for p in ok))


# ---------------------------------------------------------------------------------------
# simulated drives and the study

def passage_from_simulation(sim, *, config=None):
    """
    Cut the passage of a ``bridge_sim`` run as an ideal sensor and odometer would record it.

    The IMU is the ideal specific force of the sensor's sprung mass at the simulation
    rate; the odometry is the true chainage and speed at the same stamps. Returns the one
    complete :class:`~modeshape_estimator.passage.Passage` (``extract_passages``).
    """
    from .passage import extract_passages
    t_ns = sim.t_ns
    sc = sim.scenario
    source = f'{sc.name}:seed={sc.seed}:pass={sim.pass_index}'
    found = [p for p in extract_passages(t_ns, sim.specific_force_m_s2, t_ns,
                                         sim.chainage_m[:, 0], sim.speed_m_s,
                                         bridge_length_m=sc.bridge.length_m, config=config,
                                         source=source) if p.ok]
    if len(found) != 1:
        msg = f'simulated run {source} gives {len(found)} complete passages, expected 1'
        raise InsufficientDataError(msg)
    return found[0]


def passages_from_simulations(scenario, n_passes, *, first_pass=0, config=None):
    """Simulate passes ``first_pass ..`` of ``scenario`` (independent draws) and cut them."""
    from bridge_sim.simulation import simulate
    return [passage_from_simulation(simulate(scenario, pass_index=i), config=config)
            for i in range(first_pass, first_pass + int(n_passes))]


@dataclass(frozen=True)
class StudyResult:
    """
    Output of :func:`study_damped_traffic` (arrays over seeds, passages and modes).

    ``paper_mac_vs_n[s, m, n - 1]``: accuracy (paper Eq. 39) of the many-passage estimate
    of mode ``m + 1`` from the first ``n`` passages of seed ``seeds[s]``;
    ``single_paper_mac[s, m, p]``: the single-passage paper method (``pipeline.estimate``)
    on passage ``p`` (nan where it found no such mode); ``passes_to_target[s, m]``: the
    smallest N from which the estimate stays >= ``target`` (nan if never).
    """

    scenario: str
    seeds: tuple
    passes: int
    target: float
    paper_mac_vs_n: np.ndarray
    single_paper_mac: np.ndarray
    passes_to_target: np.ndarray
    bootstrap_paper_mac: np.ndarray
    magnitude_paper_mac: Optional[np.ndarray] = None

    def table(self):
        """Return the printed summary (median and worst over seeds) as text."""
        n_modes = self.paper_mac_vs_n.shape[1]
        lines = [f'{self.scenario}: {len(self.seeds)} seeds x {self.passes} passages; '
                 f'paper measure |a.b|/(|a||b|) against the FE modes at the 21 nodes',
                 'mode | many-passage N=%d: median  worst | N to >= %.2f: median  worst | '
                 'single passage: median  worst | |shape| only, N=%d: median' % (
                     self.passes, self.target, self.passes),
                 '       (single passage: median over seeds of the per-seed median; worst '
                 'passage of all)']
        for m in range(n_modes):
            final = self.paper_mac_vs_n[:, m, -1]
            need = self.passes_to_target[:, m]
            single = self.single_paper_mac[:, m, :]
            with np.errstate(all='ignore'):
                s_med = np.nanmedian(np.nanmedian(single, axis=1))
                s_worst = np.nanmin(single)
            need_med = np.nanmedian(need) if np.any(np.isfinite(need)) else float('nan')
            need_worst = np.max(need) if np.all(np.isfinite(need)) else float('nan')
            mag = (float(np.median(self.magnitude_paper_mac[:, m]))
                   if self.magnitude_paper_mac is not None else float('nan'))
            lines.append(f'  {m + 1}  |      {np.median(final):.4f}  {np.min(final):.4f}    |'
                         f'      {need_med:5.1f}  {need_worst:5.1f}      |'
                         f'      {s_med:.4f}  {s_worst:.4f}  |     {mag:.4f}')
        lines.append('N to target = nan: not reached within the passages (worst: some seed '
                     'did not reach it).')
        return '\n'.join(lines)

    def to_dict(self):
        """Return a JSON-safe mapping."""
        def clean(a):
            return [None if not np.isfinite(v) else float(v) for v in np.ravel(a)]
        return {'scenario': self.scenario, 'seeds': list(self.seeds), 'passes': self.passes,
                'target': self.target, 'shape_paper_mac_vs_n': list(self.paper_mac_vs_n.shape),
                'paper_mac_vs_n': clean(self.paper_mac_vs_n),
                'single_paper_mac': clean(self.single_paper_mac),
                'passes_to_target': clean(self.passes_to_target),
                'bootstrap_paper_mac': clean(self.bootstrap_paper_mac),
                'magnitude_paper_mac': (None if self.magnitude_paper_mac is None
                                        else clean(self.magnitude_paper_mac))}


def _passes_to_target(curve, target):
    above = np.asarray(curve) >= target
    if not above[-1]:
        return float('nan')
    bad = np.flatnonzero(~above)
    return float(bad[-1] + 2) if bad.size else 1.0


def plot_convergence(study, path):
    """
    Write a PNG of accuracy against the number of passages (one panel per mode).

    Median and worst over seeds of the many-passage estimate, each seed thin, and the
    single-passage paper method (median and worst passage) as horizontal lines.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    curves = study.paper_mac_vs_n
    n_modes = curves.shape[1]
    n = np.arange(1, curves.shape[2] + 1)
    fig, axes = plt.subplots(1, n_modes, figsize=(4.2 * n_modes, 3.6), squeeze=False)
    for m, ax in enumerate(axes[0]):
        for c in curves[:, m]:
            ax.plot(n, c, color='0.8', lw=0.7)
        ax.plot(n, np.median(curves[:, m], axis=0), 'C0', lw=2, label='many-passage, median')
        ax.plot(n, np.min(curves[:, m], axis=0), 'C0--', lw=1.2, label='many-passage, worst')
        single = study.single_paper_mac[:, m, :]
        if np.any(np.isfinite(single)):
            ax.axhline(np.nanmedian(single), color='C3', lw=1.5, label='single passage, median')
            ax.axhline(np.nanmin(single), color='C3', ls='--', lw=1, label='single, worst')
            ax.text(0.98, 0.04, f'single passage: median {np.nanmedian(single):.2f}, '
                    f'worst {np.nanmin(single):.2f}', transform=ax.transAxes, ha='right',
                    fontsize=7, color='C3')
        ax.axhline(study.target, color='k', ls=':', lw=1)
        ax.set_ylim(max(0.0, min(0.8, float(np.nanmin(curves[:, m, -1])) - 0.05)), 1.001)
        ax.set_xlabel('number of passages N')
        ax.set_title(f'mode {m + 1}')
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel('|a.b| / (|a||b|)  (paper Eq. 39)')
    axes[0][0].legend(fontsize=7, loc='lower right')
    fig.suptitle(f'{study.scenario}: accuracy against number of passages '
                 f'({len(study.seeds)} seeds)')
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _study_seed(args):
    """One seed of :func:`study_damped_traffic` (a process-pool task)."""
    from bridge_sim.scenario import load_scenario
    from .errors import EstimatorError
    from .pipeline import estimate, EstimatorConfig
    from .reference import fe_reference
    scenario, seed, passes, cfg, single = args
    sc = load_scenario(scenario, seed=seed)
    ref = fe_reference(sc, cfg.modes)
    ps = passages_from_simulations(sc, passes)
    res = combine_passages(ps, cfg, ref)
    curves = np.full((cfg.modes, passes), np.nan)
    singles = np.full((cfg.modes, passes), np.nan)
    boot = np.full((cfg.modes, 3), np.nan)
    mags = np.full(cfg.modes, np.nan)
    for m in res.modes:
        curves[m.mode - 1] = m.paper_mac_vs_n
        boot[m.mode - 1] = m.bootstrap_paper_mac
        mags[m.mode - 1] = m.magnitude_paper_mac
    if single:
        ecfg = EstimatorConfig(bridge_length_m=sc.bridge.length_m, modes=cfg.modes)
        for j, p in enumerate(ps):
            try:
                one = estimate(p, ecfg, ref)
            except EstimatorError:
                continue
            for m in one.modes:
                if m.paper_mac is not None and m.mode <= cfg.modes:
                    singles[m.mode - 1, j] = m.paper_mac
    summary = '  '.join(f'mode {m.mode} {m.paper_mac:.4f}' for m in res.modes)
    return curves, singles, boot, mags, summary


def _report_seeds(seeds, outs, verbose):
    rows = []
    for seed, (c, s, b, g, summary) in zip(seeds, outs):
        if verbose:
            print(f'seed {seed}: N={c.shape[1]} {summary}', flush=True)
        rows.append((c, s, b, g))
    return rows


def study_damped_traffic(*, seeds=tuple(range(10)), passes=50, scenario='paper_damped_traffic',
                         config=None, target=0.99, single=True, out_dir=None, verbose=True,
                         jobs=None):
    """
    Many passages over the damped paper bridge under traffic, against one passage.

    For each seed: ``passes`` simulated passages with independent traffic
    (``pass_index`` 0..passes-1, ideal sensor and odometer), combined with
    :func:`combine_passages` (accuracy against the FE modes at the 21 nodes as a function of
    N), and the single-passage paper method (``pipeline.estimate``) on every passage.
    Prints :meth:`StudyResult.table`; with ``out_dir`` writes ``multipass_convergence.png``
    and ``multipass_study.json`` there. Seeds run in ``jobs`` processes (default: one per
    core). Returns the :class:`StudyResult`.
    """
    import json
    from bridge_sim.scenario import load_scenario
    from .reference import fe_reference
    seeds = tuple(int(s) for s in seeds)
    if config is None:
        # frequencies searched within +/-12 % of the FE model's (model-guided picking)
        ref0 = fe_reference(load_scenario(scenario), 3)
        bands = [v for f in ref0.frequencies_hz for v in (0.88 * f, 1.12 * f)]
        config = MultiPassConfig(bootstrap=100, search_bands_hz=tuple(bands))
    cfg = config
    curves = np.full((len(seeds), cfg.modes, passes), np.nan)
    singles = np.full((len(seeds), cfg.modes, passes), np.nan)
    boot = np.full((len(seeds), cfg.modes, 3), np.nan)
    mags = np.full((len(seeds), cfg.modes), np.nan)
    workers = max(1, min(len(seeds), os.cpu_count() or 1, int(jobs or os.cpu_count() or 1)))
    args = [(scenario, seed, int(passes), cfg, bool(single)) for seed in seeds]
    if workers > 1:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
            outs = pool.map(_study_seed, args)
            rows = _report_seeds(seeds, outs, verbose)
    else:
        rows = _report_seeds(seeds, map(_study_seed, args), verbose)
    for i, (c, s, b, g) in enumerate(rows):
        curves[i], singles[i], boot[i], mags[i] = c, s, b, g
    need = np.array([[_passes_to_target(curves[i, m], target) if np.all(np.isfinite(
        curves[i, m])) else np.nan for m in range(cfg.modes)] for i in range(len(seeds))])
    study = StudyResult(scenario, seeds, int(passes), float(target), curves, singles, need,
                        boot, mags)
    if verbose:
        print(study.table(), flush=True)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        plot_convergence(study, out / 'multipass_convergence.png')
        (out / 'multipass_study.json').write_text(json.dumps(study.to_dict()))
    return study


def reproduce_studies(out):
    """
    ``make reproduce`` hook: the damped-traffic study (10 seeds x 50 passages).

    Writes ``multipass_convergence.png`` and ``multipass_study.json`` into ``out`` and
    prints the table (many passages beside the single-passage paper method).
    """
    print('\n== Damped bridge under traffic: many passages vs one (issue 9) ==', flush=True)
    return study_damped_traffic(seeds=tuple(range(10)), passes=50, out_dir=out)
