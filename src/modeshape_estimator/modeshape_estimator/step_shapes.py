"""
Step fit of the shapes: a modal amplitude that steps where other vehicles enter or leave.

When some mode's phase turns against the carrier model (traffic on the deck), the shapes
are refitted with a modal amplitude that steps at those events, found jointly over the
modes (:func:`.events.fit_steps`). Per mode: the component in a wide band
(``STEP_BAND_FACTOR`` times the shape's, at most the neighbour clip), demodulated
(``STEP_DEMOD``) and sampled at ``STEP_SAMPLES_PER_HZ`` per Hz of that band; the band's gain
and the sprung mass's transfer (when the vehicle frequency is known) form the model's
``G``.
"""
import dataclasses
import math

import numpy as np
from scipy import fft as sp_fft
from scipy import signal

from . import envelope as env
from . import events as ev
from .records import _component, _decimation
from .reference import mac, paper_mac
from .trust import MIN_SNR_DB, step_fit_trust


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

    Returns (modes, notes): the modes unchanged when no step is found or when no mode's
    phase turns (``STEP_PHASE_SPREAD_RAD``, ``STEP_NOISE_FACTOR``).
    """
    if not _phase_turned(ctx, modes):
        return modes, []
    inputs, used = [], []
    for m in modes:
        got = ctx.components.get(m.mode)
        if got is None:
            continue
        d = _step_input(ctx, got)
        if d is None:
            continue
        inputs.append(d)
        used.append((m, got[3].half_width_hz, d['half_width_hz'], got[7]))
    if not inputs:
        return modes, []
    full = ctx.views[1]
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
    out = _stepped_modes(ctx, modes, used, fits, inputs, len(steps))
    times = ', '.join(f'{t - t_in:.2f}' for t in steps)
    note = (f'the free vibration of the bridge changed during the passage (other vehicles '
            f'entering or leaving the deck) at {times} s after entry: shapes fitted with a '
            f'piecewise-constant modal amplitude')
    return out, [note]


def _phase_turned(ctx, modes):
    """Return True when some mode's phase turns against the carrier model beyond noise."""
    turned = []
    for m in modes:
        if m.mode in ctx.components:
            spread, trust = ctx.components[m.mode][5], ctx.components[m.mode][7]
            noise = 10.0 ** (-trust.snr_db / 20.0) / math.sqrt(2.0)
            turned.append(spread >= max(STEP_PHASE_SPREAD_RAD, STEP_NOISE_FACTOR * noise))
    return any(turned)


def _step_input(ctx, got):
    """Return the step fit's input of one mode (a dict for ``events.fit_steps``), or None."""
    cfg, length, speed = ctx.cfg, ctx.length, ctx.speed
    full = ctx.views[1]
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
        return None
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
    reach = int(np.ceil(cfg.settle_cycles / bw * fs_b))
    return dict(w=wb, x_m=view.chainage_m[::step][:wb.size],
                t_s=t_view[::step], i0=i0b, i1=i1b,
                gain=_step_gain(ctx, wide, view.fs, f, fs_b, wb.size + 4 * reach),
                length_m=length, knot_spacing_m=speed / band.half_width_hz,
                window=(max(0, i0b - reach), i1b + reach),
                supported_ends=cfg.end_mirror, drift_terms=STEP_DRIFT_TERMS,
                fs_b_hz=fs_b, half_width_hz=bw,
                drift_knot_s=(length / speed / STEP_DRIFT_KNOTS
                              if STEP_DEMOD == 'carrier' else 0.0),
                transients_s=(full.entry_pos / full.fs, full.exit_pos / full.fs),
                drift_start=drift0[::step][:wb.size])


def _step_gain(ctx, wide, fs_view, f, fs_b, span):
    """
    Return the model's ``G`` on the step fit's FFT grid: band gain (and vehicle transfer).

    Zero padding by twice the settling time on each side (``span`` samples): G's impulse
    response (the filter's, forward and backward) has decayed there, so the FFT does not
    wrap; a power of two, the length of the step fit's compiled radix-2 FFT.
    """
    sos = env._bandpass_sos(int(ctx.cfg.filter_order), float(wide.lo_hz), float(wide.hi_hz),
                            float(fs_view))
    nfft = 1 << int(span - 1).bit_length()
    nu = sp_fft.fftfreq(nfft, 1.0 / fs_b)
    gain = np.abs(signal.sosfreqz(sos, worN=f + nu, fs=fs_view)[1]) ** 2
    if ctx.vehicle_hz:
        # the sprung mass's transfer from the contact point to the sensor across the
        # wide band (the steps' spectrum spreads over it), relative to the carrier
        gain = gain * ev.vehicle_transfer(f + nu, ctx.vehicle_hz) / ev.vehicle_transfer(
            f, ctx.vehicle_hz)
    return gain


def _stepped_modes(ctx, modes, used, fits, inputs, n_steps):
    """Return ``modes`` with the step fit's shapes, trust and MACs."""
    out = list(modes)
    for (m, b_shape, b_wide, trust), (mm, fit), d in zip(used, fits, inputs):
        shape, _ = env.normalise_shape(mm.shape_at(fit, ctx.positions))
        lo, hi = d['window']
        energy = float(np.sum(np.abs(d['w'][lo:hi]) ** 2))
        resid = max(fit.rss, 1e-30 * energy, 1e-300)      # finite dB even for an exact fit
        fit_db = 10.0 * math.log10(max(energy - fit.rss, 1e-300) / resid)
        trust = step_fit_trust(trust, fit_db, n_steps, band_ratio=b_wide / b_shape,
                               min_snr_db=MIN_SNR_DB)
        upd = dict(shape=tuple(shape.tolist()), trusted=trust.trusted, trust=trust.to_dict())
        if ctx.ref_rows is not None and m.mode <= ctx.ref_rows.shape[0]:
            row = ctx.ref_rows[m.mode - 1]
            upd.update(mac=mac(shape, row), paper_mac=paper_mac(shape, row))
        out[modes.index(m)] = dataclasses.replace(m, **upd)
    return out
