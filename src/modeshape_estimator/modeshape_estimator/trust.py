"""
How far one passage's component of a mode can be trusted as that mode's shape.

The paper's method reads the mode shape off the envelope of the band-passed component of
one passage. That holds when the component is the bridge's free vibration in that mode
and it neither fades nor wanders during the crossing. :func:`mode_trust` checks three
things on the passage itself and returns a :class:`Trust`:

1. **Energy against the noise floor next to the band** (``snr_db``). The power spectral
   density of the bridge part (Hann-windowed periodogram) is integrated over the pass band;
   the floor is the median density in two flanking bands, as wide as the pass band, a
   tenth of its width away from its edges. ``snr_db = 10 log10((P_band - N) / N)`` with
   ``N = floor x band width``. Noise of relative RMS ``r`` on the component puts an error
   of about ``r`` on the envelope; at 20 dB (``r = 0.1``) the noise alone costs about 0.005
   of the paper's measure; below ``min_snr_db`` (default 20 dB) the mode is flagged.
2. **Coherence of the carrier** (``coherence``). A free vibration has one carrier: with
   the carrier model of ``identification.fit_carrier`` (frequency plus the drift the
   test vehicle causes), the amplitude-weighted mean of ``exp(2 i (arg z - theta))``,
   ``|sum |z| exp(2 i (arg z - theta))| / sum |z|``, is close to 1 (doubling the phase
   drops the sign changes at nodes; 0.99-1.00 on the paper's cases, damped or not). A
   response sustained by random excitation (traffic, wind) has a phase that wanders within
   the modal correlation time ``1 / (zeta w)``: measured 0.66-0.73 on the paper's bridge
   at 2 % damping under traffic (``paper_damped_traffic``, 2 m/s). Then one passage's
   envelope is the shape times a random amplitude; below ``min_coherence`` (0.9) the mode
   is flagged and many passages are needed (:mod:`.multipass`).
3. **Decay against the decay expected from damping** (``decay``, ``expected_decay``). A
   free vibration set off at entry decays as ``exp(-zeta w t)``. ``decay`` is measured: the
   envelope's log-ratio between mirrored instants ``t`` and ``T - t`` of the crossing, fitted as
   ``-a (T - 2 t)`` and reported as ``exp(-a T)``; for a shape whose ``|phi|`` is symmetric about
   mid-span (a simply supported or symmetric continuous bridge) the shape cancels and this is
   ``exp(-zeta w T)`` for a free vibration. ``expected_decay = exp(-zeta w T)`` for the
   ``damping_ratio`` given. A decay to 0.6 alone costs up to 0.01 of the paper's measure on modes
   1-3 (an envelope ``|sin(n pi x / L)| 0.6^(x / L)``); below ``min_decay`` (0.6) the envelope
   follows the decay, not the shape, and the mode is flagged. When the damping given predicts a
   decay below ``min_decay`` that the passage does not show, the component is kept up by other
   excitation than the entry (traffic, wind, roughness): one passage then gives the shape times a
   random amplitude, and the mode is flagged too (give ``damping_ratio=0`` for an undamped model
   such as the paper's, whose free vibration does not decay).

``trusted`` is True only when all three pass; ``reason`` is one plain sentence.

When the estimator's step fit (:mod:`.events`) explains the component by a free vibration
that steps where other vehicles leave or enter the deck, checks 1-2 and the measured decay
test what the steps do, not the shape: :func:`step_fit_trust` then judges the mode by the
fit itself, the fitted component's energy over the fit's residual in the fit's band
(``fit_db``; noise and whatever the model does not hold are in the residual). The fit's band
is ``band_ratio`` times the shape's, and a residual spread over it puts only
``1 / band_ratio`` of its energy into the shape's band, so the threshold is
``min_snr_db - 10 log10(band_ratio)`` (15.2 dB for the estimator's factor 3). The damping
check stays: the fit holds no decay between steps, so a ``damping_ratio`` that predicts a
decay below ``min_decay`` keeps the mode flagged. Measured: 20-44 dB on the paper's Table 2
traffic (shapes >= 0.999), at most 12 dB on single passages of the damped bridge under
Poisson traffic (shapes 0.02-0.87).
"""
from dataclasses import dataclass
import math

import numpy as np
from scipy import signal

from . import envelope as env
from . import identification as ident
from .errors import ConfigError

__all__ = ['MIN_COHERENCE', 'MIN_DECAY', 'MIN_SNR_DB', 'Trust', 'mode_trust',
           'step_fit_trust']

MIN_SNR_DB = 20.0
MIN_COHERENCE = 0.9
MIN_DECAY = 0.6


@dataclass(frozen=True)
class Trust:
    """
    Trust figure of one mode in one passage (see the module notes).

    ``snr_db``: in-band energy over the noise floor next to the band, dB. ``decay``:
    measured amplitude factor over the crossing (1 = steady). ``trusted``: all checks
    passed. ``reason``: one sentence. ``coherence``: carrier coherence (0-1).
    ``expected_decay``: ``exp(-zeta w T)`` of a free vibration for the damping given.
    """

    snr_db: float
    decay: float
    trusted: bool
    reason: str
    coherence: float = float('nan')
    expected_decay: float = float('nan')
    fit_db: float = float('nan')

    def to_dict(self):
        """Return a JSON-safe mapping (non-finite numbers as None)."""
        def f(v):
            return float(v) if math.isfinite(v) else None
        return {'snr_db': f(self.snr_db), 'decay': f(self.decay), 'trusted': self.trusted,
                'reason': self.reason, 'coherence': f(self.coherence),
                'expected_decay': f(self.expected_decay), 'fit_db': f(self.fit_db)}


def _band_powers(x, fs_hz, lo_hz, hi_hz):
    """(power in band, floor PSD next to it) of ``x`` from a Hann periodogram."""
    nfft = max(x.size, int(8 * fs_hz / max(hi_hz - lo_hz, 1e-9)))
    f, pxx = signal.periodogram(x, fs=fs_hz, window='hann', nfft=nfft, detrend='constant',
                                scaling='density')
    width = hi_hz - lo_hz
    gap = 0.1 * width
    inband = (f >= lo_hz) & (f <= hi_hz)
    flank = (((f >= lo_hz - gap - width) & (f < lo_hz - gap))
             | ((f > hi_hz + gap) & (f <= hi_hz + gap + width))) & (f > 0)
    df = f[1] - f[0]
    p_band = float(np.sum(pxx[inband]) * df)
    floor = float(np.median(pxx[flank])) if np.any(flank) else 0.0
    return p_band, floor, width


def _measured_decay(amp, fs_hz, crossing_s):
    """
    Amplitude factor over the crossing from mirrored sample pairs (symmetric ``|phi|``).

    For ``|z(t)| = |phi(x(t))| exp(-a t)`` with ``|phi|`` symmetric about mid-span, the
    pair ``t``, ``T - t`` gives ``ln(|z(T - t)| / |z(t)|) = -a (T - 2 t)`` whatever the
    shape; ``a`` is the least-squares fit over the pairs of the first half, weighted by
    ``|z(t)| |z(T - t)|``. Returns ``exp(-a T)``.
    """
    n = amp.size
    half = n // 2
    first = amp[:half]
    last = amp[::-1][:half]
    lever = (n - 1 - 2 * np.arange(half)) / fs_hz          # T - 2 t, s
    w = first * last
    ok = (w > 0) & (lever > 0)
    if not np.any(ok):
        return 0.0 if np.sum(amp[half:]) < np.sum(amp[:half]) else 1.0
    r = np.log(last[ok] / first[ok])
    rate = -float(np.sum(w[ok] * r * lever[ok]) / np.sum(w[ok] * lever[ok] ** 2))
    return float(math.exp(max(min(-rate * crossing_s, 700.0), -700.0)))


def mode_trust(signal_m_s2, fs_hz, band_hz, *, frequency_hz=None, entry_index=0,
               exit_index=None, damping_ratio=0.02, min_snr_db=MIN_SNR_DB,
               min_coherence=MIN_COHERENCE, min_decay=MIN_DECAY, filter_order=4,
               component=None):
    """
    Trust figure of one mode in one passage (see the module notes).

    Parameters
    ----------
    signal_m_s2 : array_like
        The passage record (vertical acceleration, m/s^2; margins may be included).
    fs_hz : float
        Sample rate, Hz.
    band_hz : (float, float)
        Pass band of the mode, Hz (as the estimator used it).
    frequency_hz : float, optional
        Mode frequency (default: the band centre).
    entry_index, exit_index : int
        ``signal[entry_index:exit_index]`` is the bridge part (default: all of it).
    damping_ratio : float
        Damping ratio assumed for the expected free decay (0 = undamped; 0.02 is typical
        of real bridges).
    min_snr_db, min_coherence, min_decay : float
        Thresholds of the three checks.
    filter_order : int
        Butterworth order of the band-pass (as ``envelope.band_component``).
    component : array_like of complex, optional
        The mode's analytic signal over the record, if the caller has it (skips the
        filtering).

    Returns
    -------
    Trust

    """
    x = np.asarray(signal_m_s2, dtype=np.float64)
    i0 = int(entry_index)
    i1 = x.size if exit_index is None else int(exit_index)
    lo, hi = (float(band_hz[0]), float(band_hz[1]))
    _check_inputs(x, fs_hz, lo, hi, i0, i1, damping_ratio, band_hz)
    f_c = 0.5 * (lo + hi) if frequency_hz is None else float(frequency_hz)
    part = x[i0:i1] - np.mean(x[i0:i1])
    p_band, floor, width = _band_powers(part, fs_hz, lo, hi)
    noise = floor * width
    if noise > 0:
        snr_db = 10.0 * math.log10(max(p_band - noise, 1e-30 * noise) / noise)
    else:
        snr_db = math.inf if p_band > 0 else -math.inf
    if component is None:
        band = env.PassBand(lo, hi, 0.5 * (hi - lo), 0.5 * (hi - lo), '')
        y, _, _ = env.band_component(x - np.mean(x), fs_hz, band, order=filter_order,
                                     margins=(i0, x.size - i1))
        z = env.analytic_signal(y)
    else:
        z = np.asarray(component, dtype=np.complex128)
    fit = ident.fit_carrier(z, fs_hz, f_c, 0.5 * (hi - lo), i0, i1)
    theta = fit.phase_track(ident.weight_integral(z, fs_hz, i0, i1), fs_hz, i0)[i0:i1]
    zb = z[i0:i1]
    amp = np.abs(zb)
    total = float(np.sum(amp))
    unit = np.exp(2j * np.angle(zb) - 2j * theta)
    coherence = float(np.abs(np.sum(amp * unit))) / total if total > 0 else 0.0
    crossing_s = (i1 - i0) / fs_hz
    decay = _measured_decay(np.abs(zb), fs_hz, crossing_s)
    f_mode = fit.loaded_frequency_hz if fit.found else f_c
    expected = math.exp(-damping_ratio * 2.0 * math.pi * f_mode * crossing_s)
    trusted, reason = _verdict(snr_db, coherence, decay, expected, damping_ratio,
                               f_mode * crossing_s, min_snr_db, min_coherence, min_decay)
    return Trust(float(snr_db), float(decay), trusted, reason, float(coherence),
                 float(expected))


def _check_inputs(x, fs_hz, lo, hi, i0, i1, damping_ratio, band_hz):
    """Raise ConfigError for a band, bridge part or damping ratio :func:`mode_trust` rejects."""
    if not (fs_hz > 0 and 0 < lo < hi < 0.5 * fs_hz):
        msg = f'mode_trust needs 0 < band_hz={band_hz} < Nyquist ({0.5 * fs_hz:g} Hz), fs_hz > 0'
        raise ConfigError(msg)
    if not (0 <= i0 < i1 <= x.size) or i1 - i0 < 16:
        msg = (f'mode_trust needs 0 <= entry_index={i0} < exit_index={i1} <= {x.size} with '
               f'>= 16 samples between')
        raise ConfigError(msg)
    if not 0 <= damping_ratio < 1:
        msg = f'damping_ratio={damping_ratio} must be in [0, 1)'
        raise ConfigError(msg)


def _verdict(snr_db, coherence, decay, expected, damping_ratio, cycles, min_snr_db,
             min_coherence, min_decay):
    """Return (trusted, reason) from the three measures (``cycles``: f x crossing time)."""
    if not snr_db >= min_snr_db:
        reason = (f'in-band energy only {snr_db:.1f} dB above the noise floor next to the '
                  f'band (threshold {min_snr_db:g} dB): too little bridge response')
        if coherence < min_coherence:
            reason += (f', or a random response (carrier coherence {coherence:.2f}) whose '
                       f'skirts raise the floor: combine several passages')
        return False, reason
    if coherence < min_coherence:
        return False, (f'carrier coherence {coherence:.2f} < {min_coherence:g}: the response '
                       f'is sustained by random excitation (traffic, wind), so one passage '
                       f'gives the shape times a random amplitude; combine several passages')
    if decay < min_decay:
        zeta_seen = -math.log(max(decay, 1e-300)) / (2.0 * math.pi * cycles)
        return False, (f'the component decays to {decay:.2g} of its entry level over the '
                       f'crossing (free vibration with damping ~{100 * zeta_seen:.2g} %; '
                       f'{100 * damping_ratio:g} % would give {expected:.2g}): the envelope '
                       f'follows the decay, not the shape (threshold {min_decay:g})')
    if expected < min_decay:
        return False, (f'{100 * damping_ratio:g} % damping would decay a free vibration set '
                       f'off at entry to {expected:.2g} over the crossing, but this component '
                       f'keeps its level ({decay:.2f}): it is sustained by other excitation '
                       f'(traffic, wind, roughness), so one passage gives the shape times a '
                       f'random amplitude; combine several passages (or give the true '
                       f'damping ratio)')
    return True, (f'{snr_db:.0f} dB above the noise floor, coherent carrier '
                  f'({coherence:.2f}), decay {decay:.2f} over the crossing (free vibration '
                  f'with {100 * damping_ratio:g} % damping: {expected:.2f})')


def step_fit_trust(trust, fit_db, n_steps, *, band_ratio=1.0, min_snr_db=MIN_SNR_DB,
                   min_decay=MIN_DECAY):
    """
    Return the trust of a mode whose shape the step fit gave (see the module notes).

    ``trust`` is the envelope's :class:`Trust` of the same mode (its numbers are kept for
    the record), ``fit_db`` the fitted component's energy over the fit's residual, dB, and
    ``n_steps`` the number of steps found, ``band_ratio`` the fit's band over the shape's.
    """
    fit_db = float(fit_db)
    threshold = min_snr_db - 10.0 * math.log10(max(float(band_ratio), 1.0))
    steps = f'{n_steps} step{"s" if n_steps != 1 else ""}'
    if trust.expected_decay < min_decay:
        trusted = False
        reason = (f'the step fit ({steps}) holds no decay, but {trust.expected_decay:.2g} '
                  f'is expected over the crossing from the damping given: one passage '
                  f'gives the shape times a random amplitude; combine several passages')
    elif not fit_db >= threshold:
        trusted = False
        reason = (f'the step fit ({steps} where other vehicles left or entered the deck) '
                  f'leaves a residual only {fit_db:.1f} dB below the fitted component '
                  f'(threshold {threshold:.1f} dB): noise or a response the model does not '
                  f'hold')
    else:
        trusted = True
        reason = (f'step fit ({steps} where other vehicles left or entered the deck) '
                  f'explains the component to {fit_db:.0f} dB')
    return Trust(trust.snr_db, trust.decay, trusted, reason, trust.coherence,
                 trust.expected_decay, fit_db)
