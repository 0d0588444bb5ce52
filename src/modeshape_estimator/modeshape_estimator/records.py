"""
Records of a passage at reduced sample rates, and one mode's band component on them.

The paper's pipeline (:mod:`.baseline`) processes each mode at a reduced sample rate (>= 10
samples per period of the band edge, zero-phase anti-aliasing): :class:`_Record` holds a
record and its crossing positions at some rate, :func:`_mode_component` runs the band-pass,
the carrier fit and the end mirror of one mode on it. Shared by the baseline and by the
step fit (:mod:`.steps`).
"""
import functools
from typing import NamedTuple, Optional

import numpy as np
from scipy import signal

from . import envelope as env
from . import identification as ident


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
    cfg: object                # EstimatorConfig
    speed: float
    length: float
    fs: float
    views: dict
    vehicle_hz: Optional[float]
    positions: np.ndarray
    ref_rows: Optional[np.ndarray]
    ref_freq: object
    components: dict
