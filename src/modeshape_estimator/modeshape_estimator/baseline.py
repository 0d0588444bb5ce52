"""
The paper's pipeline: frequencies and signed mode shapes of one passage (the baseline).

Vehicle frequency, impulsive road transients (joint bumps) and the ringing they set off cut out
of the record when a pulse stands out (:mod:`.transients`; the record is untouched otherwise),
spectrum of the bridge part and peak picking (:mod:`.identification`), then per mode the
band component (:mod:`.records`, :mod:`.envelope`), its shape in the chainage domain and
its trust figure (:mod:`.trust`), and the step fit where traffic changed the free vibration
(:mod:`.steps`). :func:`estimate_paper` is called by the front door,
:func:`modeshape_estimator.pipeline.estimate`, which documents the steps and dispatches to
the shape methods after it.
"""
import math
from typing import NamedTuple, Optional, Union

import numpy as np
from numpy.typing import ArrayLike

from . import envelope as env
from . import identification as ident
from . import transients
from .config import EstimatorConfig
from .errors import ConfigError, IdentificationError, InsufficientDataError
from .passage import Passage
from .records import _Context, _decimation, _mode_component, _Record
from .reference import mac, paper_mac, ReferenceModes
from .result import EstimationResult, ModeResult, PassageInfo
from .step_shapes import _amplitude_steps
from .trust import mode_trust

__all__ = ['estimate_paper', 'SUPPORT_LEVEL_MAX']

#: A bridge mode's component vanishes at the supports of a supported deck: before the end
#: mirror its level there is only the band-limit smear (<= ~0.16 of its maximum measured on
#: the paper's case, noise included); a line that is there all along the passage (road,
#: vehicle, or switched on at entry) shows ~0.4-0.5 (half a smoothed step), 1 if it runs on
#: off the bridge.
SUPPORT_LEVEL_MAX = 0.3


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


class _Search(NamedTuple):
    spec: object            # identification.Spectrum of the bridge part
    exclude: list           # bands kept out of the bridge peaks (vehicle)
    min_hz: float
    max_hz: float
    merge_hz: float
    vehicle: list           # [vehicle frequency] when it is known off the bridge


def estimate_paper(passage: Passage, cfg: EstimatorConfig,
                   reference: Union[ReferenceModes, ArrayLike, None] = None, *,
                   positions_m: Optional[ArrayLike] = None) -> EstimationResult:
    """
    Frequencies and shapes of one complete passage by the paper's method (no dispatch).

    Parameters and errors as :func:`modeshape_estimator.pipeline.estimate`; ``cfg`` is an
    ``EstimatorConfig`` (its ``method`` is not read here).
    """
    passage.require_complete()
    fs = float(passage.fs_hz)
    cfg.check_sample_rate(fs)
    warnings = list(passage.warnings)
    ctx, search, fv, fv_src = _prepare(passage, cfg, reference, positions_m, warnings)
    modes, notes, padded, rejected, picks = _identify(ctx, search, reference)
    for f, level in rejected:
        warnings.append(f'spectral peak at {f:.4g} Hz rejected: its component does not vanish '
                        f'at the supports (level {level:.2g} of its maximum), so it is a '
                        f'forced line (road, vehicle, ...) rather than a bridge mode')
    if cfg.amplitude_steps and modes:
        modes, notes = _with_steps(ctx, modes, notes)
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
    return EstimationResult(passage=PassageInfo.from_passage(passage),
                            vehicle_frequency_hz=fv, modes=tuple(modes),
                            warnings=tuple(warnings), vehicle_frequency_source=fv_src,
                            spectrum=search.spec)


def _prepare(passage, cfg, reference, positions_m, warnings):
    """Spectrum, vehicle frequency, search range and the per-mode context of a passage."""
    fs = float(passage.fs_hz)
    length = float(passage.bridge_length_m)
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
    max_hz = cfg.max_frequency_hz or 0.4 * fs
    fv, fv_src = ident.vehicle_frequency(
        x, fs, i0, i1, given_hz=cfg.vehicle_frequency_hz or None,
        min_hz=cfg.min_frequency_hz, max_hz=max_hz)
    if cfg.cut_transients:
        x, fv, fv_src = _without_transients(passage, x, fv, fv_src,
                                            2.0 * fs / (i1 - i0) + rate, warnings=warnings)
    spec = ident.amplitude_spectrum(x[i0:i1], fs)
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
    return ctx, _Search(spec, exclude, min_hz, max_hz, merge_hz, vehicle), fv, fv_src


def _without_transients(passage, x, fv, fv_src, exclusion_hz, *, warnings):
    """
    Record with impulsive road transients removed (:mod:`.transients`), vehicle frequency, source.

    Where pulses are cut, the vehicle model fitted to its free vibration beyond them gives
    the frequency (source ``off_bridge``). A frequency that is only the strongest peak of the
    passage (source ``passage``) serves as a first value, and nothing is cut unless that fit
    succeeds.
    """
    if fv is None:
        return x, fv, fv_src
    cleaned = transients.remove_transients(
        x, float(passage.fs_hz), passage.entry_index, passage.exit_index,
        np.asarray(passage.chainage_m, dtype=np.float64), vehicle_hz=fv,
        exclusion_half_width_hz=exclusion_hz)
    if not cleaned.transients or (fv_src == 'passage' and not cleaned.fitted):
        return x, fv, fv_src
    warnings.extend(cleaned.notes)
    return cleaned.accel_m_s2, cleaned.vehicle_hz, 'off_bridge' if cleaned.fitted else fv_src


def _identify(ctx, search, reference):
    """Pick the bridge peaks and estimate their modes; forced lines replaced (support check)."""
    cfg, spec = ctx.cfg, search.spec

    def process(picks):
        modes, notes, padded, bad = [], [], [0.0, 0.0], []
        numbers = _mode_numbers(picks.frequencies_hz, reference)
        for k, f_c, snr in zip(numbers, picks.frequencies_hz, picks.snr):
            others = [f for f in picks.frequencies_hz if f != f_c] + search.vehicle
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
            spec, cfg.modes, min_hz=search.min_hz, max_hz=search.max_hz,
            merge_hz=search.merge_hz,
            exclude=search.exclude + [(f - 2 * spec.resolution_hz, f + 2 * spec.resolution_hz)
                                      for f, _ in rejected],
            search_bands=cfg.search_bands, min_snr=cfg.min_snr,
            min_relative_amplitude=cfg.min_relative_amplitude)
        modes, notes, padded, bad = process(picks)
        if not bad or not cfg.support_check or cfg.search_bands is not None:
            break
        rejected += bad
    return modes, notes, padded, rejected, picks


def _with_steps(ctx, modes, notes):
    """Run the step fit; its own trust replaces the envelope checks' notes."""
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
    return modes, notes + step_notes
