"""
The estimator: one passage in, frequencies and signed mode shapes out.

``estimate(passage, config=None, reference=None, *, positions_m=None) -> EstimationResult``

Steps (details in the modules named):

1. ``passage.require_complete()`` - partial or rejected passages raise their typed error.
2. Spectrum of the bridge part and peak picking of ``config.modes`` bridge frequencies,
   the vehicle frequency kept out (given, or identified from the off-bridge margins)
   (:mod:`.identification`).
3. Per mode (at a reduced sample rate, >= 10 samples per period of the band edge): pass
   band from the physics rule, zero-phase Butterworth band-pass of the long record
   (margins included; continued with the vehicle's response faded out where they are
   short), analytic signal, carrier fit from the squared analytic signal (removes the
   ``n v / 2L`` bias of the spectrum peak and follows the frequency drift the test vehicle
   itself causes), band-pass again around the fitted frequency, then once more with the
   odd mirror image of the component added outside the bridge (``end_mirror``: the shape
   of a supported deck passes through zero at the supports), signed component by
   demodulation with the fitted carrier phase, corrected by the measured phase of the
   component along the bridge (``track_phase``: other vehicles on the deck shift the
   frequency and the phase of the free vibration; :func:`.envelope.tracked_phase`).
   A mode's component must vanish at the supports (``support_check``): a peak whose
   component does not (level > ``SUPPORT_LEVEL_MAX`` of its maximum before the mirror) is
   a forced line (road, vehicle, an FE deck's element passing) and is replaced by the
   next peak, with a warning. A component whose two halves carry very different energy
   (``half_energy_ratio`` outside [0.5, 2]) is reported: the bridge vibration decayed
   (damping) or changed (traffic) during the passage.
4. Time to chainage with the measured (interpolated) chainage of each sample; shape and raw
   envelope sampled at ``positions_m`` (default ``config.grid_points`` nodes from 0 to L);
   shape normalised (max |value| = 1, first lobe positive).
5. MAC and the paper's Eq. 39 measure against ``reference`` (a
   :class:`~modeshape_estimator.reference.ReferenceModes` or an array of shapes at
   ``positions_m``, one row per mode), when given.
6. ``amplitude_steps`` (default): when some mode's phase turns against the carrier model
   (other vehicles left or entered the deck), the shapes are refitted with a modal
   amplitude that steps at those events, found jointly over the modes (:mod:`.events`);
   the note in the warnings gives the step times.

The crossing speed used by the rules is ``L / (exit - entry)`` from the passage's crossing
stamps (the mean speed over the bridge). ``ModeResult.frequency_hz`` is the mean frequency
during the crossing (the paper's identified frequency); ``unloaded_frequency_hz`` the fit's
extrapolation to the vehicle standing at a node (the bridge alone; less robust on short
passages); ``frequency_shift_hz`` the rise where the shape peaks.

Cost: ~35 ms of CPU for a 15,000-sample passage with 3 modes (``make bench``; the
tracked phase adds ~3 ms); 0.25-0.7 s more when the step fit runs (traffic; see
:mod:`.events`).

:class:`EstimatorConfig` fields are ROS parameters (``driveby_common.config.param``:
description and range); the passage cutter's options are nested under ``passage.``.
"""
import dataclasses
from dataclasses import dataclass
import functools
import math
from typing import NamedTuple, Optional

import numpy as np
from scipy import fft as sp_fft
from scipy import signal
from driveby_common.config import check_fields, DictConfig, nested, param

from . import envelope as env
from . import events as ev
from . import identification as ident
from .errors import ConfigError, IdentificationError, InsufficientDataError
from .passage import PassageBuffer, PassageConfig
from .reference import mac, paper_mac, ReferenceModes
from .result import EstimationResult, ModeResult, PassageInfo
from .trust import MIN_SNR_DB, mode_trust, step_fit_trust

__all__ = ['EstimatorConfig', 'estimate', 'make_passage_buffer', 'METHOD_CHOICES',
           'SUPPORT_LEVEL_MAX']

# shape methods that run on a single-sensor passage (modeshape_estimator.methods.METHODS)
METHOD_CHOICES = ('paper', 'speed', 'amplification', 'contact', 'contact_ls', 'contact_fm')

#: A bridge mode's component vanishes at the supports of a supported deck: before the end
#: mirror its level there is only the band-limit smear (<= ~0.16 of its maximum measured on
#: the paper's case, noise included); a line that is there all along the passage (road,
#: vehicle, or switched on at entry) shows ~0.4-0.5 (half a smoothed step), 1 if it runs on
#: off the bridge.
SUPPORT_LEVEL_MAX = 0.3


@dataclass(frozen=True)
class EstimatorConfig(DictConfig):
    """Configuration of the estimator (frozen, validated once; fields are ROS parameters)."""

    error_cls = ConfigError

    bridge_length_m: float = param(30.0, 'Bridge length along the chainage, m', lo=0.001,
                                   hi=100000.0)
    modes: int = param(3, 'Number of bridge modes to identify', lo=1, hi=20)
    grid_points: int = param(21, 'Chainage grid points from 0 to L for the shapes', lo=2,
                             hi=100001)
    vehicle_frequency_hz: float = param(
        0.0, 'Vehicle (suspension) frequency kept out of the bridge peaks, Hz; 0 = identify '
        'it from the off-bridge margins', lo=0.0, hi=10000.0)
    search_bands_hz: tuple[float, ...] = param(
        (0.0,), 'Optional search band per mode, flat [lo1, hi1, lo2, hi2, ...] Hz; [0.0] = '
        'automatic peak picking', lo=0.0, hi=100000.0)
    min_frequency_hz: float = param(
        0.5, 'Lowest frequency searched for vehicle and bridge peaks, Hz', lo=0.0, hi=10000.0)
    max_frequency_hz: float = param(
        0.0, 'Highest frequency searched, Hz; 0 = 0.4 x sample rate', lo=0.0, hi=100000.0)
    min_snr: float = param(
        20.0, 'Smallest local SNR of a bridge peak (peak over the median spectrum around '
        'it, its own lobe left out)', lo=1.0, hi=1e12)
    min_relative_amplitude: float = param(
        1e-4, 'Smallest bridge peak relative to the strongest one (1e-4 = 80 dB)', lo=0.0,
        hi=1.0)
    filter_order: int = param(4, 'Butterworth order of the band-pass prototype', lo=1, hi=12)
    shift_factor: float = param(
        1.0, 'c in the half-width c n v/(2L) + d v/L: reach of the shifted lines', lo=0.0,
        hi=10.0)
    envelope_factor: float = param(
        6.0, 'd in the half-width c n v/(2L) + d v/L: envelope bandwidth in units of v/L',
        lo=0.25, hi=100.0)
    neighbour_fraction: float = param(
        0.5, 'Half-width at most this fraction of the distance to the nearest other peak',
        lo=0.05, hi=0.95)
    settle_cycles: float = param(
        2.5, 'Filter settling time in units of 1/half-width (zero padding where margins are '
        'shorter)', lo=0.0, hi=100.0)
    refine_carrier: bool = param(
        True, 'Refine each frequency from the squared analytic signal of its component')
    end_mirror: bool = param(
        True, 'Second pass with the odd mirror image of the component outside the bridge '
        '(shape through zero at supported ends); false for free or elastic ends')
    max_frequency_shift: float = param(
        0.05, 'Largest frequency drift with the vehicle position searched (fraction of the '
        'frequency); 0 = constant carrier', lo=0.0, hi=0.3)
    track_phase: bool = param(
        True, 'Follow the measured phase of each component along the bridge (other traffic '
        'shifts the frequency and the phase of the free vibration); false = carrier model '
        'only')
    amplitude_steps: bool = param(
        True, 'Fit the shapes with a modal amplitude that steps where other vehicles leave '
        'or enter the deck (steps found jointly over the modes; runs only when a mode\'s '
        'phase turns against the carrier model); false = the envelope alone')
    support_check: bool = param(
        True, 'Reject spectral peaks whose component does not vanish at the supports '
        '(forced lines) and pick the next one')
    decimate: bool = param(
        True, 'Process each mode at a reduced sample rate (>= 10 samples per period of the '
        'band edge; zero-phase anti-aliasing)')
    method: str = param(
        'paper', 'Shape estimation method: paper (band-pass + Hilbert envelope, the seed '
        'paper), speed (Eq. 35 correction), amplification (Eqs. 36-38 correction), contact '
        '(contact-point response), contact_ls (contact response, chainage regression), '
        'contact_fm (contact response, modal force model); residual_* need two sprung masses '
        'and run offline only (see modeshape_estimator.methods)',
        choices=METHOD_CHOICES)
    vehicle_mass_kg: float = param(
        0.0, 'Sprung mass carrying the sensor, kg (methods other than paper; 0 = unknown)',
        lo=0.0, hi=1e7)
    vehicle_stiffness_n_m: float = param(
        0.0, 'Suspension stiffness of that mass, N/m (methods other than paper)', lo=0.0,
        hi=1e10)
    vehicle_damping_n_s_m: float = param(
        0.0, 'Suspension damping of that mass, N s/m (contact methods, damped form)', lo=0.0,
        hi=1e9)
    damping_ratio: float = param(
        0.0, 'Bridge damping ratio the trust figure assumes for the free decay over the '
        'crossing (trust.mode_trust); 0 = none assumed: only the measured decay, carrier '
        'coherence and noise floor flag a mode', lo=0.0, hi=0.5)
    passage: PassageConfig = nested(PassageConfig, 'Passage cutter options')

    def __post_init__(self):
        check_fields(self, ConfigError)
        b = self.search_bands
        if b is not None:
            if len(b) != self.modes:
                msg = (f'search_bands_hz={list(self.search_bands_hz)} gives {len(b)} band(s) '
                       f'but modes={self.modes}; give one (lo, hi) pair per mode')
                raise ConfigError(msg)
            for lo, hi in b:
                if not lo < hi:
                    msg = (f'search_bands_hz: band ({lo}, {hi}) must have lo < hi '
                           f'(values in Hz)')
                    raise ConfigError(msg)
        if self.max_frequency_hz and self.max_frequency_hz <= self.min_frequency_hz:
            msg = (f'max_frequency_hz={self.max_frequency_hz} must exceed '
                   f'min_frequency_hz={self.min_frequency_hz} (or be 0 = automatic)')
            raise ConfigError(msg)
        if self.method not in ('paper', 'speed', 'amplification') and (
                self.vehicle_mass_kg <= 0 or self.vehicle_stiffness_n_m <= 0):
            msg = (f'method={self.method!r} needs the vehicle: vehicle_mass_kg='
                   f'{self.vehicle_mass_kg} and vehicle_stiffness_n_m='
                   f'{self.vehicle_stiffness_n_m} must both be > 0')
            raise ConfigError(msg)

    @property
    def search_bands(self):
        """Search bands as ((lo, hi), ...) or None for automatic picking."""
        v = self.search_bands_hz
        if len(v) < 2 or all(x == 0 for x in v):
            return None
        if len(v) % 2:
            msg = f'search_bands_hz={list(v)} must hold (lo, hi) pairs (even length)'
            raise ConfigError(msg)
        return tuple((float(v[i]), float(v[i + 1])) for i in range(0, len(v), 2))

    def check_sample_rate(self, fs_hz):
        """Raise ConfigError if a frequency setting is not below Nyquist of ``fs_hz``."""
        nyq = 0.5 * fs_hz
        if not fs_hz > 0:
            msg = f'sample rate {fs_hz} Hz must be > 0'
            raise ConfigError(msg)
        checks = [('max_frequency_hz', self.max_frequency_hz),
                  ('vehicle_frequency_hz', self.vehicle_frequency_hz),
                  ('min_frequency_hz', self.min_frequency_hz)]
        if self.search_bands:
            checks += [('search_bands_hz', hi) for _, hi in self.search_bands]
        for name, value in checks:
            if value and value >= nyq:
                msg = (f'{name}={value} Hz is not below the Nyquist frequency {nyq:g} Hz '
                       f'(sample rate {fs_hz:g} Hz); allowed (0, {nyq:g})')
                raise ConfigError(msg)


def make_passage_buffer(config, *, source='live'):
    """Return a :class:`~modeshape_estimator.passage.PassageBuffer` for ``config``."""
    return PassageBuffer(bridge_length_m=config.bridge_length_m, config=config.passage,
                         source=source)


def _mode_numbers(freqs_hz, reference):
    """
    Mode number of each picked frequency (ascending).

    1, 2, ... in order; with a reference that has frequencies, each pick takes the number
    of the nearest reference frequency (in ratio) not yet taken by a lower pick, so a
    missed weak mode does not shift the numbering of the ones above it.
    """
    ref_f = None
    if isinstance(reference, ReferenceModes) and reference.frequencies_hz is not None:
        ref_f = np.asarray(reference.frequencies_hz, dtype=np.float64)
    if ref_f is None or ref_f.size < len(freqs_hz) or np.any(ref_f <= 0):
        return list(range(1, len(freqs_hz) + 1))
    out = []
    lowest = 0
    for i, f in enumerate(freqs_hz):
        left = len(freqs_hz) - i - 1           # keep numbers for the picks above
        cand = np.arange(lowest, ref_f.size - left)
        j = int(cand[np.argmin(np.abs(np.log(ref_f[cand] / f)))])
        out.append(j + 1)
        lowest = j + 1
    return out


def _reference_rows(reference, positions, n_modes):
    """(rows of normalised reference shapes or None, frequency function)."""
    if reference is None:
        return None, (lambda k: None)
    if isinstance(reference, ReferenceModes):
        rows = reference.shapes_at(positions)
        return rows, reference.frequency_hz
    arr = np.atleast_2d(np.asarray(reference, dtype=np.float64))
    if arr.shape[1] != positions.size:
        msg = (f'reference array has {arr.shape[1]} columns, expected one per position '
               f'({positions.size})')
        raise ConfigError(msg)
    rows = np.stack([env.normalise_shape(r)[0] for r in arr])
    return rows, (lambda k: None)


class _Record:
    """A passage record at some sample rate: samples, chainage, bridge part, crossings."""

    def __init__(self, x, chainage_m, i0, i1, entry_pos, exit_pos, fs, length_m):
        self.x = x
        self.length_m = float(length_m)
        self.chainage_m = chainage_m
        self.i0, self.i1 = int(i0), int(i1)
        self.entry_pos, self.exit_pos = float(entry_pos), float(exit_pos)
        self.fs = float(fs)

    def decimated(self, q):
        """Zero-phase anti-aliased decimation by ``q`` (stages of at most 10)."""
        y = self.x
        left = q
        while left > 1:
            r = next(d for d in range(min(left, 10), 1, -1) if left % d == 0)
            y = signal.sosfiltfilt(_decimation_sos(r), y)[::r]
            left //= r
        i0 = -(-self.i0 // q)
        i1 = -(-self.i1 // q)
        return _Record(y, self.chainage_m[::q][:y.size], i0, i1, self.entry_pos / q,
                       self.exit_pos / q, self.fs / q, self.length_m)


@functools.lru_cache(maxsize=16)
def _decimation_sos(r):
    """Anti-aliasing filter of ``scipy.signal.decimate`` (Chebyshev I, order 8, 0.8 Nyquist)."""
    return signal.cheby1(8, 0.05, 0.8 / r, output='sos')


def _decimation(fs, f_top):
    """Largest factor (products of 2..10) keeping >= 10 samples per period of ``f_top``."""
    q_max = int(fs / (10.0 * f_top))
    best = 1
    for q in range(max(q_max, 1), 0, -1):
        left = q
        for d in range(10, 1, -1):
            while left % d == 0:
                left //= d
        if left == 1:
            best = q
            break
    return best


def _mode_component(rec, band, f_c, cfg, band_at, vehicle_hz):
    """
    Band-pass, carrier fit, end mirror for one mode on record ``rec``.

    Returns (z, theta, fit, band, (pad before s, pad after s), carrier found), with ``z``
    and ``theta`` over the record's own samples.
    """
    fs, x, i0, i1 = rec.fs, rec.x, rec.i0, rec.i1
    settle = int(np.ceil(cfg.settle_cycles / band.half_width_hz * fs))
    reach = int(min(1.0 * (i1 - i0), 3.0 / band.half_width_hz * fs)) if cfg.end_mirror else 0
    pad0 = max(0, settle + reach - i0)
    pad1 = max(0, settle + reach - (x.size - i1))
    xe = env.extend_record(x, pad0, pad1, fs_hz=fs, tone_hz=vehicle_hz)
    a0, a1 = i0 + pad0, i1 + pad0
    shift = cfg.max_frequency_shift

    def fit_at(z, f, b, polish=False):
        return ident.fit_carrier(z, fs, f, b.half_width_hz, a0, a1, max_shift=shift,
                                 polish=polish)

    def track(z, fit):
        return fit.phase_track(ident.weight_integral(z, fs, a0, a1), fs, a0)

    # pass 1: band around the spectrum peak
    z = _component(xe, fs, band, cfg, a0, a1)[0]
    fit = fit_at(z, f_c, band, polish=not cfg.end_mirror) if cfg.refine_carrier else None
    found = fit is not None and fit.found
    if not found:
        fit = ident.fit_carrier(z, fs, f_c, band.half_width_hz, a0, a1, max_shift=0.0)
        fit = fit._replace(frequency_hz=float(f_c), loaded_frequency_hz=float(f_c),
                           shift_hz=0.0)
    theta = track(z, fit)
    # pass 2 (if the carrier moved by > 10 % of the half-width): band re-centred
    if found and abs(fit.loaded_frequency_hz - f_c) > 0.1 * band.half_width_hz:
        band = band_at(fit.loaded_frequency_hz)
        z = _component(xe, fs, band, cfg, a0, a1)[0]
        refit = fit_at(z, fit.loaded_frequency_hz, band, polish=not cfg.end_mirror)
        fit = refit if refit.found else fit
        theta = track(z, fit)
    if cfg.track_phase:
        theta = env.tracked_phase(z, theta, fs, band.half_width_hz, a0, a1)
    # level at the supports before the mirror (a bridge mode vanishes there)
    s1 = env.signed_component(z, theta)[pad0:pad0 + x.size]
    at, _ = env.sample_at_chainage(s1, rec.chainage_m, [0.0, rec.length_m], i0, i1)
    peak = float(np.max(np.abs(s1[i0:i1]))) if i1 > i0 else 0.0
    support = float(np.mean(np.abs(at)) / peak) if peak > 0 else 1.0
    # pass 3 (end_mirror): the odd mirror image of the component added outside the bridge
    if cfg.end_mirror:
        extra = env.mirror_extension(env.signed_component(z, theta), theta,
                                     rec.entry_pos + pad0, rec.exit_pos + pad0, reach)
        z = _component(xe + extra, fs, band, cfg, a0, a1)[0]
        if found:
            refit = fit_at(z, fit.loaded_frequency_hz, band, polish=True)
            fit = refit if refit.found else fit
        theta = track(z, fit)
        if cfg.track_phase:
            theta = env.tracked_phase(z, theta, fs, band.half_width_hz, a0, a1)
    pads = (max(0, settle - i0) / fs, max(0, settle - (x.size - i1)) / fs)
    return z[pad0:pad0 + x.size], theta[pad0:pad0 + x.size], fit, band, pads, found, support


def _component(x, fs, band, cfg, i0, i1):
    y, pad0, pad1 = env.band_component(x, fs, band, order=cfg.filter_order,
                                       settle_cycles=cfg.settle_cycles,
                                       margins=(i0, x.size - i1))
    return env.analytic_signal(y), pad0, pad1


class _Context(NamedTuple):
    cfg: 'EstimatorConfig'
    speed: float
    length: float
    fs: float
    views: dict
    vehicle_hz: Optional[float]
    positions: np.ndarray
    ref_rows: Optional[np.ndarray]
    ref_freq: object
    components: dict


def _one_mode(ctx, k, f_c, snr, others):
    """
    Estimate mode number ``k`` around the spectrum peak ``f_c``.

    Returns (ModeResult, notes for the warnings, (margin padding before, after) in s).
    """
    cfg, fs, length = ctx.cfg, ctx.fs, ctx.length

    def band_at(f, fs_view):
        return env.pass_band(f, k, ctx.speed, length, neighbours_hz=others, fs_hz=fs_view,
                             shift_factor=cfg.shift_factor,
                             envelope_factor=cfg.envelope_factor,
                             neighbour_fraction=cfg.neighbour_fraction)

    band = band_at(f_c, fs)
    q = _decimation(fs, band.hi_hz + band.half_width_hz) if cfg.decimate else 1
    if q not in ctx.views:
        ctx.views[q] = ctx.views[1].decimated(q)
    rec = ctx.views[q]
    band = band_at(f_c, rec.fs)
    z, theta, fit, band, pads, found, support = _mode_component(
        rec, band, f_c, cfg, lambda f: band_at(f, rec.fs), ctx.vehicle_hz)
    # phase spread of the free vibration against the carrier model (coherence of w^2)
    carrier = fit.phase_track(ident.weight_integral(z, rec.fs, rec.i0, rec.i1), rec.fs, rec.i0)
    w = (z * np.exp(-1j * carrier))[rec.i0:rec.i1]
    energy = float(np.sum(np.abs(w) ** 2))
    coherence = float(abs(np.sum(w ** 2)) / energy) if energy > 0 else 1.0
    spread = math.sqrt(max(0.0, 1.0 - coherence) / 2.0)
    notes = []
    if not found:
        notes.append(f'mode {k}: carrier refinement found no line within '
                     f'{band.half_width_hz:.3g} Hz of {f_c:.4g} Hz; spectrum peak kept')
    f_n = fit.loaded_frequency_hz
    if band.limited_by:
        notes.append(f'mode {k}: pass band +/-{band.half_width_hz:.3g} Hz clipped from '
                     f'+/-{band.wanted_half_width_hz:.3g} Hz by the {band.limited_by}; the '
                     f'shape near the supports is less accurate')
    i0, i1 = rec.i0, rec.i1
    signed = env.signed_component(z, theta)
    raw, _ = env.sample_at_chainage(signed, rec.chainage_m, ctx.positions, i0, i1)
    envelope, _ = env.sample_at_chainage(np.abs(z), rec.chainage_m, ctx.positions, i0, i1)
    shape, _ = env.normalise_shape(raw)
    # symmetry check: a symmetric span's |shape| has equal energy in both halves; a
    # decaying (damped) or traffic-driven bridge vibration does not
    half = rec.chainage_m[i0:i1] < 0.5 * length
    e1 = float(np.sum(signed[i0:i1][half] ** 2))
    e2 = float(np.sum(signed[i0:i1][~half] ** 2))
    ratio = e2 / e1 if e1 > 0 else float('inf')
    if not 0.5 <= ratio <= 2.0:
        notes.append(f'mode {k}: the component carries {ratio:.2g} times the energy in the '
                     f'second half of the bridge as in the first; unless the bridge is '
                     f'asymmetric, its vibration decayed (damping) or was changed by other '
                     f'traffic during the passage, and the envelope does not follow the mode '
                     f'shape')
    if snr < 2.0 * cfg.min_snr:
        notes.append(f'mode {k} at {f_n:.4g} Hz stands only {snr:.2g} times above the '
                     f'spectrum around it: too little bridge response to trust its shape')
    trust = mode_trust(rec.x, rec.fs, (band.lo_hz, band.hi_hz), frequency_hz=f_n,
                       entry_index=i0, exit_index=i1, damping_ratio=cfg.damping_ratio,
                       filter_order=cfg.filter_order, component=z)
    if not trust.trusted:
        notes.append(f'mode {k}: shape not trusted: {trust.reason}')
    ctx.components[k] = (rec, theta, fit, band, others, spread, carrier, trust)
    m = dict(mode=k, frequency_hz=float(f_n), positions_m=tuple(ctx.positions.tolist()),
             shape=tuple(shape.tolist()), envelope=tuple(envelope.tolist()),
             peak_frequency_hz=float(f_c), band_hz=(band.lo_hz, band.hi_hz),
             unloaded_frequency_hz=float(fit.frequency_hz),
             frequency_shift_hz=float(fit.shift_hz), snr=float(snr),
             amplitude_m_s2=float(np.max(np.abs(signed[i0:i1]))),
             half_energy_ratio=float(ratio), support_level=float(support),
             reference_frequency_hz=ctx.ref_freq(k), trusted=trust.trusted,
             trust=trust.to_dict())
    if ctx.ref_rows is not None and k <= ctx.ref_rows.shape[0]:
        row = ctx.ref_rows[k - 1]
        m.update(mac=mac(shape, row), paper_mac=paper_mac(shape, row),
                 reference_shape=tuple(row.tolist()))
    return ModeResult(**m), notes, pads


#: Wide band of the step fit: this many times the shape's half-width (at most the
#: neighbour clip): the steps are smeared over ~1 / B_w, the shape resolved at ~v / B.
STEP_BAND_FACTOR = 3.0
#: The step fit runs only when some mode's free vibration turns against the carrier model
#: by more than this rms phase (rad, from the coherence of ``w^2``: ``sqrt((1 - C) / 2)``):
#: a step identifies itself by the turn of the phase (its amplitude alone is
#: indistinguishable from a change of shape), and with one vehicle on the deck the
#: spread is ~0.002 rad (the carrier model's residual on the paper's cases). A shortcut:
#: whether a step is kept is decided by the information criterion.
STEP_PHASE_SPREAD_RAD = 0.01
#: ... and by more than this many times the spread that noise alone gives the component:
#: ``10^(-snr_db / 20) / sqrt(2)`` rad from the trust figure's in-band SNR. Measured
#: (spread over that): default MEMS sensor, no traffic, paper's bridge at 2-8 m/s (11
#: passages) 0.73-2.12; Table 2 traffic, ideal sensor, seeds 0-15, largest over the modes
#: 4.1-26, with the default sensor 5.9-7.6. Without it the fit ran (and found nothing) on
#: every noisy passage: +25-50 ms there.
STEP_NOISE_FACTOR = 3.0
#: Baseband rate of the step fit in units of the wide half-width
STEP_SAMPLES_PER_HZ = 10.0
#: Legendre terms of the phase drift in the step fit ('tracked' demodulation only)
STEP_DRIFT_TERMS = 3
#: Demodulation of the step fit's wide component. 'carrier' (default): a straight line
#: through the carrier model's phase over the crossing, the drift fitted as a cubic spline
#: in time with STEP_DRIFT_KNOTS knots per crossing; the steps keep their sharp phase
#: turns. 'tracked': the tracked phase, which smooths each turn over the shape's band
#: (Legendre drift of STEP_DRIFT_TERMS terms); measured on paper_traffic seeds 0-5 with
#: the same fit: median 0.9987, worst 0.991, 8 of 18 >= 0.999 (carrier: all 18).
STEP_DEMOD = 'carrier'
#: Knots of the drift spline per crossing ('carrier' demodulation)
STEP_DRIFT_KNOTS = 3


def _amplitude_steps(ctx, modes):
    """
    Refit the shapes with a modal amplitude that steps at traffic events (:mod:`.events`).

    Per mode: the component in a wide band (``STEP_BAND_FACTOR`` times the shape's, at most
    the neighbour clip), demodulated (``STEP_DEMOD``) and sampled at ``STEP_SAMPLES_PER_HZ``
    per Hz of that band; the band's gain and the sprung mass's transfer (when the vehicle
    frequency is known) form the model's ``G``. The steps are fitted jointly over the
    modes. Returns (modes, notes): the modes unchanged when no step is found or when no
    mode's phase turns (``STEP_PHASE_SPREAD_RAD``, ``STEP_NOISE_FACTOR``).
    """
    cfg, length, speed = ctx.cfg, ctx.length, ctx.speed
    full = ctx.views[1]
    turned = []
    for m in modes:
        if m.mode in ctx.components:
            spread, trust = ctx.components[m.mode][5], ctx.components[m.mode][7]
            noise = 10.0 ** (-trust.snr_db / 20.0) / math.sqrt(2.0)
            turned.append(spread >= max(STEP_PHASE_SPREAD_RAD, STEP_NOISE_FACTOR * noise))
    if not any(turned):
        return modes, []
    inputs, used = [], []
    for m in modes:
        got = ctx.components.get(m.mode)
        if got is None:
            continue
        rec, theta, fit, band, others, _, carrier, trust = got
        tracked = theta
        if STEP_DEMOD == 'carrier':
            # a straight line through the carrier's phase over the crossing: the carrier
            # model's own frequency rise follows |z|^2, which steps with the amplitude
            idx = np.arange(theta.size, dtype=np.float64)
            line = np.polyfit(idx[rec.i0:rec.i1], carrier[rec.i0:rec.i1], 1)
            theta = np.polyval(line, idx)
        f = float(fit.loaded_frequency_hz)
        dist = [abs(g - f) for g in others if g is not None and abs(g - f) > 1e-12]
        bw = STEP_BAND_FACTOR * band.half_width_hz
        if dist:
            bw = min(bw, cfg.neighbour_fraction * min(dist))
        bw = min(bw, 0.9 * f)
        q = _decimation(full.fs, f + 2.0 * bw) if cfg.decimate else 1
        if q not in ctx.views:
            ctx.views[q] = full.decimated(q)
        view = ctx.views[q]
        if f + bw >= 0.45 * view.fs or bw < band.half_width_hz:
            continue
        wide = env.PassBand(f - bw, f + bw, bw, bw, '')
        settle = int(np.ceil(cfg.settle_cycles / bw * view.fs))
        pad0 = max(0, settle - view.i0)
        pad1 = max(0, settle - (view.x.size - view.i1))
        xe = env.extend_record(view.x, pad0, pad1, fs_hz=view.fs, tone_hz=ctx.vehicle_hz)
        z = _component(xe, view.fs, wide, cfg, view.i0 + pad0, view.i1 + pad0)[0]
        z = z[pad0:pad0 + view.x.size]
        t_view = np.arange(view.x.size) / view.fs
        th = np.interp(t_view, np.arange(theta.size) / rec.fs, theta)
        # start of the drift: the measured (tracked) phase against the demodulation (the
        # drift is found by local steps: radians of it would be out of reach from zero)
        drift0 = np.interp(t_view, np.arange(theta.size) / rec.fs, tracked - theta)
        w = z * np.exp(-1j * th)
        step = max(1, int(view.fs / (STEP_SAMPLES_PER_HZ * bw)))
        fs_b = view.fs / step
        i0b, i1b = -(-view.i0 // step), -(-view.i1 // step)
        wb = w[::step]
        sos = env._bandpass_sos(int(cfg.filter_order), float(wide.lo_hz), float(wide.hi_hz),
                                float(view.fs))
        reach = int(np.ceil(cfg.settle_cycles / bw * fs_b))
        # zero padding by twice the settling time on each side: G's impulse response
        # (the filter's, forward and backward) has decayed there, so the FFT does not wrap;
        # a power of two, the length of the step fit's compiled radix-2 FFT
        nfft = 1 << int(wb.size + 4 * reach - 1).bit_length()
        nu = sp_fft.fftfreq(nfft, 1.0 / fs_b)
        gain = np.abs(signal.sosfreqz(sos, worN=f + nu, fs=view.fs)[1]) ** 2
        if ctx.vehicle_hz:
            # the sprung mass's transfer from the contact point to the sensor across the
            # wide band (the steps' spectrum spreads over it), relative to the carrier
            gain = gain * ev.vehicle_transfer(f + nu, ctx.vehicle_hz) / ev.vehicle_transfer(
                f, ctx.vehicle_hz)
        inputs.append(dict(w=wb, x_m=view.chainage_m[::step][:wb.size],
                           t_s=t_view[::step], i0=i0b, i1=i1b, gain=gain, length_m=length,
                           knot_spacing_m=speed / band.half_width_hz,
                           window=(max(0, i0b - reach), i1b + reach),
                           supported_ends=cfg.end_mirror, drift_terms=STEP_DRIFT_TERMS,
                           fs_b_hz=fs_b, half_width_hz=bw,
                           drift_knot_s=(length / speed / STEP_DRIFT_KNOTS
                                         if STEP_DEMOD == 'carrier' else 0.0),
                           transients_s=(full.entry_pos / full.fs, full.exit_pos / full.fs),
                           drift_start=drift0[::step][:wb.size]))
        used.append((m, band.half_width_hz, bw, trust))
    if not inputs:
        return modes, []
    b_min = min(u[1] for u in used)
    t_in, t_out = full.entry_pos / full.fs, full.exit_pos / full.fs
    dt = min(1.0 / d['fs_b_hz'] for d in inputs)
    cand = np.arange(t_in + 0.5 / b_min, t_out - 0.5 / b_min, dt)
    if cand.size == 0:
        return modes, []
    steps, fits = ev.fit_steps(inputs, candidates_s=cand,
                               min_separation_s=min(0.5 / u[2] for u in used))
    if not steps:
        return modes, []
    out = list(modes)
    for (m, b_shape, b_wide, trust), (mm, fit), d in zip(used, fits, inputs):
        shape, _ = env.normalise_shape(mm.shape_at(fit, ctx.positions))
        lo, hi = d['window']
        energy = float(np.sum(np.abs(d['w'][lo:hi]) ** 2))
        resid = max(fit.rss, 1e-30 * energy, 1e-300)      # finite dB even for an exact fit
        fit_db = 10.0 * math.log10(max(energy - fit.rss, 1e-300) / resid)
        trust = step_fit_trust(trust, fit_db, len(steps), band_ratio=b_wide / b_shape,
                               min_snr_db=MIN_SNR_DB)
        upd = dict(shape=tuple(shape.tolist()), trusted=trust.trusted, trust=trust.to_dict())
        if ctx.ref_rows is not None and m.mode <= ctx.ref_rows.shape[0]:
            row = ctx.ref_rows[m.mode - 1]
            upd.update(mac=mac(shape, row), paper_mac=paper_mac(shape, row))
        out[modes.index(m)] = dataclasses.replace(m, **upd)
    times = ', '.join(f'{t - t_in:.2f}' for t in steps)
    note = (f'the free vibration of the bridge changed during the passage (other vehicles '
            f'entering or leaving the deck) at {times} s after entry: shapes fitted with a '
            f'piecewise-constant modal amplitude')
    return out, [note]


def estimate(passage, config=None, reference=None, *, positions_m=None):
    """
    Estimate frequencies and mode shapes from one complete passage.

    Parameters
    ----------
    passage : Passage
        From :func:`~modeshape_estimator.passage.extract_passages` or a PassageBuffer.
    config : EstimatorConfig, optional
        Defaults if None.
    reference : ReferenceModes or array_like, optional
        Reference shapes for MAC (array: shape (n_ref_modes, len(positions_m))).
    positions_m : array_like, optional
        Chainages of the shape samples (default ``config.grid_points`` from 0 to L).

    Returns
    -------
    EstimationResult

    Raises
    ------
    PartialPassageError, VehicleMotionError, InsufficientDataError
        For a passage that is not complete.
    IdentificationError
        If no bridge frequency is found.
    ConfigError
        For settings that do not fit the passage (e.g. above Nyquist).

    """
    cfg = config if config is not None else EstimatorConfig()
    passage.require_complete()
    fs = float(passage.fs_hz)
    cfg.check_sample_rate(fs)
    length = float(passage.bridge_length_m)
    warnings = list(passage.warnings)
    if not math.isclose(length, cfg.bridge_length_m, rel_tol=1e-9):
        warnings.append(f'passage was cut with bridge_length_m={length:g} m, configuration '
                        f'says {cfg.bridge_length_m:g} m; using the passage value')
    x = np.asarray(passage.accel_m_s2, dtype=np.float64)
    i0, i1 = passage.entry_index, passage.exit_index
    crossing_s = (passage.exit_ns - passage.entry_ns) / 1e9
    speed = length / crossing_s
    rate = speed / length
    positions = (np.linspace(0.0, length, cfg.grid_points) if positions_m is None
                 else np.asarray(positions_m, dtype=np.float64))

    spec = ident.amplitude_spectrum(x[i0:i1], fs)
    max_hz = cfg.max_frequency_hz or 0.4 * fs
    fv, fv_src = ident.vehicle_frequency(
        x, fs, i0, i1, given_hz=cfg.vehicle_frequency_hz or None,
        min_hz=cfg.min_frequency_hz, max_hz=max_hz)
    exclude = []
    if fv is not None and fv_src != 'passage':
        exclude.append(ident.exclusion_band(fv, 2.0 * spec.resolution_hz + rate))
    elif fv_src == 'passage':
        warnings.append(f'vehicle frequency unknown (no vehicle_frequency_hz, no off-bridge '
                        f'margins): {fv:.4g} Hz, the strongest peak on the bridge, is only a '
                        f'guess and is not kept out of the bridge peaks')
    min_hz = max(cfg.min_frequency_hz, (cfg.modes + 2) * rate)
    if not min_hz < max_hz:
        msg = (f'passage too short for {cfg.modes} mode(s): crossing {crossing_s:.3g} s '
               f'(frequency resolution {spec.resolution_hz:.3g} Hz) leaves no band to search '
               f'(lowest resolvable {min_hz:.3g} Hz = (modes + 2) x v/L is not below '
               f'{max_hz:.3g} Hz); drive slower or across a longer record')
        raise InsufficientDataError(msg)
    merge_hz = ident.merge_distance_hz(cfg.modes, speed, length, spec.resolution_hz)
    ref_rows, ref_freq = _reference_rows(reference, positions, cfg.modes)
    for k in range(1, cfg.modes + 1):
        f_ref = ref_freq(k)
        if f_ref is not None and f_ref >= max_hz:
            warnings.append(f'mode {k} (reference {f_ref:.4g} Hz) cannot be resolved: it lies '
                            f'above the highest frequency searched, {max_hz:.4g} Hz (sample '
                            f'rate {fs:.4g} Hz); record at >= {2.5 * f_ref:.4g} Hz')
    vehicle = [fv] if fv is not None and fv_src != 'passage' else []
    full = _Record(x, np.asarray(passage.chainage_m, dtype=np.float64), i0, i1,
                   (passage.entry_ns - passage.t0_ns) / 1e9 * fs,
                   (passage.exit_ns - passage.t0_ns) / 1e9 * fs, fs, length)
    ctx = _Context(cfg, speed, length, fs, {1: full}, fv if vehicle else None, positions,
                   ref_rows, ref_freq, {})

    def process(picks):
        modes, notes, padded, bad = [], [], [0.0, 0.0], []
        numbers = _mode_numbers(picks.frequencies_hz, reference)
        for k, f_c, snr in zip(numbers, picks.frequencies_hz, picks.snr):
            others = [f for f in picks.frequencies_hz if f != f_c] + vehicle
            mode, mode_notes, pads = _one_mode(ctx, k, f_c, snr, others)
            modes.append(mode)
            notes += mode_notes
            padded = [max(padded[0], pads[0]), max(padded[1], pads[1])]
            if mode.support_level > SUPPORT_LEVEL_MAX:
                bad.append((f_c, mode.support_level))
        return modes, notes, padded, bad

    rejected = []
    for _ in range(4):
        picks = ident.pick_bridge_peaks(
            spec, cfg.modes, min_hz=min_hz, max_hz=max_hz, merge_hz=merge_hz,
            exclude=exclude + [(f - 2 * spec.resolution_hz, f + 2 * spec.resolution_hz)
                               for f, _ in rejected],
            search_bands=cfg.search_bands, min_snr=cfg.min_snr,
            min_relative_amplitude=cfg.min_relative_amplitude)
        modes, notes, padded, bad = process(picks)
        if not bad or not cfg.support_check or cfg.search_bands is not None:
            break
        rejected += bad
    for f, level in rejected:
        warnings.append(f'spectral peak at {f:.4g} Hz rejected: its component does not vanish '
                        f'at the supports (level {level:.2g} of its maximum), so it is a '
                        f'forced line (road, vehicle, ...) rather than a bridge mode')
    if cfg.amplitude_steps and modes:
        modes, step_notes = _amplitude_steps(ctx, modes)
        for m in modes:
            if m.trust.get('fit_db') is not None:       # the shape came from the step fit
                # the step fit explained what the envelope checks flagged (energy imbalance,
                # wandering carrier): its own trust replaces theirs
                stale = (f'mode {m.mode}: the component carries ', f'mode {m.mode}: shape not '
                         f'trusted: ')
                notes = [n for n in notes if not n.startswith(stale)]
                if not m.trusted:
                    notes.append(f'mode {m.mode}: shape not trusted: {m.trust["reason"]}')
        notes += step_notes
    warnings.extend(picks.warnings)
    warnings.extend(notes)
    for m in modes:
        if m.support_level > SUPPORT_LEVEL_MAX:
            warnings.append(f'mode {m.mode} at {m.frequency_hz:.4g} Hz does not vanish at the '
                            f'supports (level {m.support_level:.2g}): probably not a bridge '
                            f'mode')
    if padded[0] > 0 or padded[1] > 0:
        warnings.append(f'margins shorter than the filter settling time: record continued '
                        f'({padded[0]:.3g} s before, {padded[1]:.3g} s after) with the '
                        f'vehicle response faded out; assumes no bridge response outside it')
    if not modes:
        msg = 'no bridge mode identified'
        raise IdentificationError(msg)
    result = EstimationResult(passage=PassageInfo.from_passage(passage),
                              vehicle_frequency_hz=fv, modes=tuple(modes),
                              warnings=tuple(warnings), vehicle_frequency_source=fv_src,
                              spectrum=spec)
    if cfg.method != 'paper':
        from . import methods
        vehicle = methods.VehicleParams(cfg.vehicle_mass_kg, cfg.vehicle_stiffness_n_m,
                                        cfg.vehicle_damping_n_s_m)
        result = methods.apply_method(result, cfg.method, passage, vehicle)
    return result
