"""
The cross-passage steps of the many-passage estimator as maps over passages and reductions.

:func:`.multipass.combine_passages` needs from all passages together only small partial
results, each a map over the passages followed by a reduction:

(a) a :class:`PassageSummary` per passage (usable?, bridge part, rate, length, speed);
(b) per passage the vehicle frequency from its margins and the power spectrum of its
    bridge part at the common FFT length, summed over the passages;
(c) per passage and mode the band-passed component, whose segment aligned at entry is
    summed over the passages (its mean is what every passage repeats);
(d) per passage and mode the demodulated component at the chainage bins (a row of a few
    dozen complex numbers), which the caller finishes (carrier, weights, shape).

The maps run on a backend: :class:`LocalStages` calls the functions here, on
:class:`~.passage.Passage` objects; :class:`DaskStages` submits them as Dask tasks next to
passages that stay on the workers (:class:`RemotePassage`, what ``fleet.replay_fleet``
gives on a cluster: one task per run of passages held together), so only the partials
reach the client. Both
fold every sum in passage order, starting from the first passage, so a cluster gives the
serial result bit for bit (a floating sum in another order would not).
"""
import functools
import math
from typing import Any, Callable, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from . import identification as ident
from . import multipass_components as comp
from .errors import ConfigError, IdentificationError, InsufficientDataError

__all__ = ['averaged_spectrum', 'DaskStages', 'frequencies', 'LocalStages', 'mode_rows',
           'passage_set', 'PassageSet', 'PassageSummary', 'RemotePassage', 'summarise',
           'usable']


class PassageSummary(NamedTuple):
    """
    What the combination needs to know of one passage besides its samples.

    Attributes
    ----------
    usable : bool
        Complete (entry and exit seen) and not rejected.
    reason : str
        Why it is not usable ('' when it is).
    source, index
        Where it comes from (its id is ``source#index``).
    fs_hz : float
        Sample rate, Hz.
    bridge_length_m : float
        Bridge length, m.
    size : int
        Samples of the record, margins included.
    entry_index, exit_index : int
        First sample on the bridge and first sample after it.
    bridge_samples : int
        Samples of the bridge part (0 when not usable).
    speed_m_s : float
        Mean speed over the bridge, m/s (NaN when not usable).
    kind : str
        ``'single'`` (one accelerometer stream) or ``'two_axle'`` (a
        :class:`~.vehicles.multipass.WheelPassage`: every accelerometer of a two-axle
        vehicle, combined by :func:`~.vehicles.multipass.combine_two_axle`).

    """

    usable: bool
    reason: str
    source: str
    index: Any
    fs_hz: float
    bridge_length_m: float
    size: int
    entry_index: int
    exit_index: int
    bridge_samples: int
    speed_m_s: float
    kind: str = 'single'


def summarise(p: Any) -> PassageSummary:
    """
    Return the :class:`PassageSummary` of a passage.

    Parameters
    ----------
    p : Passage
        A cut passage (complete or not).

    Returns
    -------
    PassageSummary

    """
    usable = bool(getattr(p, 'ok', True)) and p.entry_ns is not None and p.exit_ns is not None
    return PassageSummary(
        usable=usable, reason='' if usable else f'{getattr(p, "reason", "incomplete")}',
        source=f'{p.source}', index=p.index, fs_hz=float(p.fs_hz),
        bridge_length_m=float(p.bridge_length_m), size=int(np.size(p.accel_m_s2)),
        entry_index=p.entry_index, exit_index=p.exit_index,
        bridge_samples=int(comp._bridge_part(p).size) if usable else 0,
        speed_m_s=comp._speed(p) if usable else float('nan'))


class RemotePassage(NamedTuple):
    """
    A passage held by a Dask worker, in an object there that holds passages.

    Attributes
    ----------
    future : distributed.Future
        Future of the holder (a ``fleet.BagOutcome``: what reading one bag gave), on the
        worker that cut it; its ``passages`` hold this passage at ``index``.
    index : int
        Position of the passage in the holder's ``passages``.
    summary : PassageSummary
        Its summary (:func:`summarise`, computed there).

    """

    future: Any
    index: int
    summary: PassageSummary

    @property
    def bridge_length_m(self) -> float:
        """Bridge length the passage crosses, m."""
        return self.summary.bridge_length_m


#: a sum of partials folds this many Dask tasks' results in one task (a chain of them)
FOLD_BLOCK = 16


def _fold_block(fn, acc, items):
    """``acc`` folded with ``items`` in their order: ``fn(... fn(acc, items[0]) ...)``."""
    for x in items:
        acc = fn(acc, x)
    return acc


class LocalStages:
    """The stages run here, one passage after the other (handles are the passages)."""

    def map(self, fn: Callable, *items: Sequence, **constants: Any) -> list:
        """Return ``[fn(*args, **constants) for args in zip(*items)]``."""
        return [fn(*args, **constants) for args in zip(*items)]

    def fold(self, fn: Callable, items: Sequence) -> Any:
        """Return ``fn(... fn(fn(None, items[0]), items[1]) ..., items[-1])``."""
        return _fold_block(fn, None, items)

    def gather(self, values: Sequence) -> list:
        """Return the values (already computed here)."""
        return list(values)


class _Mapped(NamedTuple):
    """What a Dask map gives: one future per group of passages, a list of their results."""

    futures: list


def _run_group(fn, holder, positions, args, constants):
    """Run ``fn`` on each passage of a group (on the worker that holds them)."""
    passages = holder.passages
    return [fn(passages[j], *(a[i] for a in args), **constants)
            for i, j in enumerate(positions)]


def _fold_groups(fn, acc, groups):
    for results in groups:
        acc = _fold_block(fn, acc, results)
    return acc


class DaskStages:
    """
    The stages as Dask tasks next to the passages; results stay on the workers.

    Passages that follow each other in one holder (the passages of one bag) form a group
    and are mapped by one task on the worker that holds them; a map gives one future per
    group (:class:`_Mapped`), which the next map over the same passages, a fold or a
    gather takes as it is.

    Parameters
    ----------
    client : distributed.Client
        The client the passages' futures belong to.

    """

    def __init__(self, client: Any) -> None:
        self.client = client

    @staticmethod
    def _groups(handles):
        """Return the runs of handles in one holder: (holder future, positions, slice)."""
        groups, start = [], 0
        for i in range(1, len(handles) + 1):
            if i == len(handles) or handles[i].future.key != handles[start].future.key:
                groups.append((handles[start].future,
                               [h.index for h in handles[start:i]], slice(start, i)))
                start = i
        return groups

    def map(self, fn: Callable, handles: Sequence[RemotePassage], *items: Any,
            **constants: Any) -> _Mapped:
        """
        Submit ``fn(passage, *args, **constants)`` for each passage, a task per group.

        ``items`` are per-passage lists or earlier maps over the same handles;
        ``constants`` may hold futures (a fold's result), resolved on the worker.
        """
        futures = []
        for g, (holder, positions, sl) in enumerate(self._groups(handles)):
            args = [it.futures[g] if isinstance(it, _Mapped) else list(it[sl]) for it in items]
            futures.append(self.client.submit(_run_group, fn, holder, positions, args,
                                              constants, pure=False))
        return _Mapped(futures)

    def fold(self, fn: Callable, items: _Mapped) -> Any:
        """
        Submit the fold of :meth:`LocalStages.fold`; return the future of its result.

        A chain of tasks, each folding the results of the next ``FOLD_BLOCK`` groups
        (fetched to its worker) into the previous task's result: the passage order of the
        serial fold, so the same bits, with a bounded share of the partials on one worker.
        """
        acc, groups = None, items.futures
        for i in range(0, len(groups), FOLD_BLOCK):
            acc = self.client.submit(_fold_groups, fn, acc, groups[i:i + FOLD_BLOCK],
                                     pure=False)
        return acc

    def gather(self, values: Any) -> list:
        """Fetch the results of a map (flattened to one per passage) or of futures."""
        if isinstance(values, _Mapped):
            return [r for group in self.client.gather(values.futures) for r in group]
        return self.client.gather(list(values))


class PassageSet(NamedTuple):
    """
    Passages to combine: where their stages run, the handles mapped over, their summaries.

    Attributes
    ----------
    stages : LocalStages or DaskStages
        Where the per-passage work runs.
    handles : list
        The passages, or their :class:`RemotePassage` handles.
    summaries : list of PassageSummary
        Their summaries, in the same order.

    """

    stages: Any
    handles: list
    summaries: list

    def subset(self, indices: Sequence[int]) -> 'PassageSet':
        """Return the set of the passages at ``indices`` (in that order)."""
        return PassageSet(self.stages, [self.handles[i] for i in indices],
                          [self.summaries[i] for i in indices])


def passage_set(passages: Sequence) -> PassageSet:
    """
    Return the :class:`PassageSet` of ``passages``: here, or on the cluster that holds them.

    Parameters
    ----------
    passages : sequence of Passage, or of RemotePassage
        Passages here, or held by the workers of one Dask cluster.

    Returns
    -------
    PassageSet

    Raises
    ------
    ConfigError
        If the sequence mixes the two kinds.

    """
    remote = [isinstance(p, RemotePassage) for p in passages]
    if not any(remote):
        return PassageSet(LocalStages(), list(passages), [summarise(p) for p in passages])
    if not all(remote):
        msg = (f'passages mix {sum(remote)} RemotePassage handle(s) (on a Dask cluster) with '
               f'{len(remote) - sum(remote)} Passage object(s); give one kind')
        raise ConfigError(msg)
    return PassageSet(DaskStages(passages[0].future.client), list(passages),
                      [p.summary for p in passages])


def usable(summaries: Sequence[PassageSummary]) -> Tuple[List[int], List[str]]:
    """
    Return the indices of the usable passages (one bridge, one rate), warnings of the others.

    Parameters
    ----------
    summaries : sequence of PassageSummary
        All passages, in order.

    Returns
    -------
    (list of int, list of str)

    Raises
    ------
    InsufficientDataError
        If no passage is usable.
    ConfigError
        If the usable passages differ in bridge length or sample rate.

    """
    warnings, ok = [], []
    for i, s in enumerate(summaries):
        if s.usable:
            ok.append(i)
        else:
            warnings.append(f'passage {i} skipped: {s.reason}')
    if not ok:
        msg = 'combine_passages needs at least one complete passage'
        raise InsufficientDataError(msg)
    length, fs = summaries[ok[0]].bridge_length_m, summaries[ok[0]].fs_hz
    for i in ok:
        s = summaries[i]
        if not math.isclose(s.bridge_length_m, length, rel_tol=1e-6) or \
                not math.isclose(s.fs_hz, fs, rel_tol=1e-6):
            msg = (f'passages differ: bridge_length_m {s.bridge_length_m} vs {length}, '
                   f'fs_hz {s.fs_hz} vs {fs}; combine passages of one bridge and rate')
            raise ConfigError(msg)
    return ok, warnings


class _Spectral(NamedTuple):
    """Vehicle frequencies found in the margins (one per passage) and the summed power."""

    vehicle_hz: tuple
    power: Optional[np.ndarray]


def _spectral_part(p, *, cfg, fs_hz, max_hz, nfft):
    """Partial (b) of one passage: its vehicle frequency and (``nfft``) its power."""
    fv, src = ident.vehicle_frequency(p.accel_m_s2, fs_hz, p.entry_index, p.exit_index,
                                      given_hz=cfg.vehicle_frequency_hz or None,
                                      min_hz=cfg.min_frequency_hz, max_hz=max_hz)
    found = fv if fv is not None and src != 'passage' else None
    return _Spectral((found,), None if nfft is None else comp.passage_power(p, nfft))


def _add_spectral(acc, part):
    if acc is None:
        return part
    power = None if part.power is None else acc.power + part.power
    return _Spectral(acc.vehicle_hz + part.vehicle_hz, power)


def _add_power(acc, power):
    return power if acc is None else acc + power


def _spectrum_length(summaries):
    return comp.spectrum_length(max(s.bridge_samples for s in summaries))


def _spectrum(power, summaries, nfft):
    return comp.power_spectrum(power, len(summaries), summaries[0].fs_hz, nfft,
                               min(s.bridge_samples for s in summaries))


def averaged_spectrum(passages: Sequence) -> 'ident.Spectrum':
    """
    Return the passage-averaged amplitude spectrum of the bridge parts (a ``Spectrum``).

    Each bridge part is Hann-windowed and zero-padded to one common FFT length (8 x the
    longest, :func:`.multipass_components.spectrum_length`); the powers are summed in
    passage order and the square root of their mean taken, so a steady tone of amplitude
    A in every passage shows A (as ``identification.amplitude_spectrum``).

    Parameters
    ----------
    passages : sequence of Passage
        Complete passages of one rate.

    Returns
    -------
    Spectrum

    """
    stages = LocalStages()
    summaries = [summarise(p) for p in passages]
    nfft = _spectrum_length(summaries)
    power = stages.fold(_add_power, stages.map(comp.passage_power, passages, nfft=nfft))
    return _spectrum(power, summaries, nfft)


def _vehicle_frequency(found, cfg, warnings):
    found = [f for f in found if f is not None]
    if cfg.vehicle_frequency_hz:
        found = found[:1]                    # given: every passage gives the same
    fv = float(np.median(found)) if found else None
    if fv is None:
        warnings.append('vehicle frequency unknown (no vehicle_frequency_hz, quiet margins):'
                        ' not kept out of the bridge peaks')
    return fv


def frequencies(ps: PassageSet, cfg: Any,
                warnings: List[str]) -> Tuple[list, Optional[float], Any]:
    """
    Bridge frequencies, vehicle frequency and passage-averaged spectrum (partials (b)).

    Parameters
    ----------
    ps : PassageSet
        The usable passages.
    cfg : MultiPassConfig
        The combination's settings.
    warnings : list of str
        Appended to.

    Returns
    -------
    (list of float, float or None, Spectrum or None)
        Frequencies, Hz (given or picked), the vehicle frequency, Hz, and the spectrum
        (None when neither the picking nor the smear correction needs it).

    Raises
    ------
    IdentificationError
        If no bridge mode is found in the passage-averaged spectrum.

    """
    stages, summaries = ps.stages, ps.summaries
    s0 = summaries[0]
    max_hz = cfg.max_frequency_hz or 0.4 * s0.fs_hz
    given = cfg.given_frequencies
    nfft = _spectrum_length(summaries) if given is None or cfg.smear_correction else None
    parts = stages.map(_spectral_part, ps.handles, cfg=cfg, fs_hz=s0.fs_hz, max_hz=max_hz,
                       nfft=nfft)
    (total,) = stages.gather([stages.fold(_add_spectral, parts)])
    fv = _vehicle_frequency(total.vehicle_hz, cfg, warnings)
    spec = None if nfft is None else _spectrum(total.power, summaries, nfft)
    if given is not None:
        return list(given), fv, spec
    speed = float(np.median([s.speed_m_s for s in summaries]))
    length = s0.bridge_length_m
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
    return list(picks.frequencies_hz), fv, spec


class _Components(NamedTuple):
    """Partial (c) of one passage: its band-passed component per mode."""

    ys: tuple
    entry_index: int

    def segments(self, bounds):
        """Return the segments aligned at entry (views, not sent along with ``ys``)."""
        return tuple(comp._repeated_segment(y, self.entry_index, bounds) for y in self.ys)


def _components(p, bands, *, cfg):
    return _Components(tuple(comp._band_passed(p, band, cfg) for band in bands), p.entry_index)


def _add_segments(acc, part, *, bounds):
    if acc is None:
        return part.segments(bounds)
    return tuple(a + s for a, s in zip(acc, part.segments(bounds)))


def _rows(p, part, *, total, n_passages, freqs, bands, cfg, bins, bounds):
    """Partial (d) of one passage: per mode (row at the bins, its times from entry, s)."""
    out = []
    for k, (y, f_k, band) in enumerate(zip(part.ys, freqs, bands)):
        if total is not None:
            y = comp._without_repeated(y, p.entry_index, bounds, total[k] / n_passages)
        out.append(comp._demodulated(p, y, f_k, cfg, bins, band))
    return tuple(out)


def mode_rows(ps: PassageSet, freqs: Sequence[float], fv: Optional[float], cfg: Any,
              bins: np.ndarray) -> Tuple[tuple, list]:
    """
    Demodulated components of every mode and passage at the chainage bins (partials (c), (d)).

    Parameters
    ----------
    ps : PassageSet
        The usable passages.
    freqs : sequence of float
        Bridge frequencies, Hz, one per mode.
    fv : float or None
        Vehicle frequency, Hz (kept out of every pass band).
    cfg : MultiPassConfig
        The combination's settings.
    bins : ndarray
        Chainage bins, m.

    Returns
    -------
    (tuple of PassBand, list of (ndarray, ndarray))
        The pass band of each mode at the last passage's speed (the one the support
        transients are fitted with), and per mode the rows ``(passages, bins)``, complex,
        and their times after entry, s.

    """
    stages, handles, summaries = ps
    bands = [tuple(comp._pass_band(s, f_k, k, [f for f in freqs if f != f_k] +
                                   ([fv] if fv is not None else []), cfg)
                   for k, f_k in enumerate(freqs, start=1)) for s in summaries]
    n_p = len(summaries)
    bounds = None
    if cfg.remove_repeated and n_p >= 3:
        bounds = (min(s.entry_index for s in summaries),
                  min(s.size - s.entry_index for s in summaries))
    parts = stages.map(_components, handles, bands, cfg=cfg)
    total = None if bounds is None else stages.fold(
        functools.partial(_add_segments, bounds=bounds), parts)
    rows = stages.gather(stages.map(_rows, handles, parts, total=total, n_passages=n_p,
                                    freqs=tuple(freqs), bands=bands[-1], cfg=cfg, bins=bins,
                                    bounds=bounds))
    return bands[-1], [(np.array([r[k][0] for r in rows]), np.array([r[k][1] for r in rows]))
                       for k in range(len(freqs))]
