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
   impulse response and subtracted (``support_transients``, :mod:`.multipass_components`;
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
   Node rule (``node_depth``, :mod:`.multipass_shape`): an interior minimum of the RMS at
   most ``node_depth`` (0.35) of the lobes on both sides is a node, where the sign
   changes whatever the vote says (a real shape crosses zero at an interior zero, unless
   it is a double zero, a U-shaped minimum: a symmetric mode at a pier); each lobe between
   nodes takes one sign; not with fewer than ``node_min_passages``. That gives mode 3 its
   signs (0.978 median over the 10 seeds of ``driveby_studies.multipass_study``, 0.995
   with the support-transient fit; the coherence vote alone gives 0.33) and changes
   nothing on modes 1-2.
   Smear correction (``smear_correction``, :func:`.multipass_shape.smear_width_m`): the
   band-pass smears the moving sensor's ``phi(x(t)) q(t)`` in chainage; for a zero-phase
   filter the power is ``E|h*q|^2 (phi^2 + eps^2 phi'^2)`` with ``eps`` computed from the
   filter response and the passage-averaged spectrum, and ``eps^2 phi'^2`` (``phi'`` of
   the signed shape) is subtracted before the square root. At a node of mode 3 (``eps`` =
   0.53 m) it removes the floor of ~0.16; on modes 1-2 (narrow modal peaks, ``eps`` ~0.3
   m) it is small.
   Optionally (``track_s > 0``) each component's slow phase drift is tracked from its
   square before demodulation (no gain measured on the paper's bridge; off by default).
5. Uncertainty: ``bootstrap`` resamples of the passages (with replacement); per grid
   point the 2.5-97.5 % band and the standard deviation of the normalised shape, and the
   spread of the paper's accuracy measure (against the reference, or against the estimate
   itself when no reference is given).
6. Convergence: the same estimate from the first ``N`` passages, ``N = 1..P``, and its
   accuracy (paper Eq. 39, ``|a.b| / (|a||b|)``, and MAC) against the reference, and against
   the all-passage estimate.

Where it runs: steps 1-2 read every passage's samples but need from all passages together
only small partial results (a summary per passage, the summed power spectrum, the summed
segments aligned at entry, a row of the demodulated component per passage and mode);
:mod:`.multipass_partials` computes them as maps over the passages and reductions in
passage order, here or as Dask tasks next to passages held by the workers, with the same
bits. Steps 3-6 work on the rows only.

Assumptions: the passages cross the same bridge (in either direction: the rows are in
bridge chainage, a carrier offset is removed forward in time on each) at similar speeds,
and the excitation is stationary over the passages (traffic of the same kind). The shapes
are normalised as the single-passage estimator's (``envelope.normalise_shape``: max
|value| = 1, first lobe positive).
"""
from dataclasses import dataclass, fields
import importlib
from typing import NamedTuple, Optional

import numpy as np
from driveby_common.config import check_fields, DictConfig, param

from . import envelope as env
from . import multipass_components as comp
from . import multipass_partials as partials
from . import multipass_shape as shp
from .errors import ConfigError
from .multipass_partials import averaged_spectrum, RemotePassage
from .multipass_shape import smear_width_m
from .pipeline import EstimatorConfig
from .reference import mac, paper_mac, ReferenceModes
from .result import find_mode

__all__ = ['MultiPassConfig', 'MultiPassMode', 'MultiPassResult', 'RemotePassage',
           'averaged_spectrum', 'combine_passages', 'smear_width_m']

#: names that moved to the studies package (simulation and estimation together); still
#: reachable here, imported on first use (the library does not import the studies)
_STUDY_NAMES = ('StudyResult', 'passage_from_simulation', 'passages_from_simulations',
                'plot_convergence', 'reproduce_studies', 'study_damped_traffic',
                '_passes_to_target')


def __getattr__(name):
    """Forward the study names to :mod:`driveby_studies.multipass_study`."""
    if name in _STUDY_NAMES:
        return getattr(importlib.import_module('driveby_studies.multipass_study'), name)
    msg = f'module {__name__!r} has no attribute {name!r}'
    raise AttributeError(msg)


def _estimator_param(name):
    """Declare a field as :class:`~.pipeline.EstimatorConfig` does (default, text, range)."""
    f = {f.name: f for f in fields(EstimatorConfig)}[name]
    lo, hi = f.metadata.get('range', (None, None))
    return param(f.default, f.metadata['description'], lo=lo, hi=hi,
                 choices=f.metadata.get('choices'), read_only=f.metadata.get('read_only', False))


@dataclass(frozen=True)
class MultiPassConfig(DictConfig):
    """
    Configuration of the many-passage estimator (frozen, validated once).

    The settings it shares with the single-passage estimator (modes, grid, frequency
    search, pass-band rule, filter) are :class:`~.pipeline.EstimatorConfig`'s own fields:
    the same defaults, descriptions and ranges. ``min_snr``, ``min_relative_amplitude``
    and ``envelope_factor`` differ on purpose (their descriptions say why).
    """

    error_cls = ConfigError

    modes: int = _estimator_param('modes')
    grid_points: int = _estimator_param('grid_points')
    bin_m: float = param(0.5, 'Spacing of the chainage bins of the cross-spectral matrix, m',
                         lo=1e-3, hi=1000.0)
    frequencies_hz: tuple[float, ...] = param(
        (0.0,), 'Bridge frequencies, Hz, one per mode; [0.0] = pick them in the '
        'passage-averaged spectrum', lo=0.0, hi=100000.0)
    search_bands_hz: tuple[float, ...] = _estimator_param('search_bands_hz')
    vehicle_frequency_hz: float = _estimator_param('vehicle_frequency_hz')
    min_frequency_hz: float = _estimator_param('min_frequency_hz')
    max_frequency_hz: float = _estimator_param('max_frequency_hz')
    min_snr: float = param(
        3.0, 'Smallest local SNR of a peak in the averaged spectrum; lower than the '
        'single-passage estimator on purpose (the random response of a damped bridge makes '
        'broad, low peaks)', lo=1.0, hi=1e12)
    min_relative_amplitude: float = param(
        1e-5, 'Smallest peak relative to the strongest; lower than the single-passage '
        'estimator on purpose (higher modes are weakly excited by traffic)', lo=0.0, hi=1.0)
    filter_order: int = _estimator_param('filter_order')
    shift_factor: float = _estimator_param('shift_factor')
    envelope_factor: float = param(
        9.0, 'd of the pass-band rule (see envelope.pass_band); wider than the '
        'single-passage estimator on purpose (the random amplitude widens the component)',
        lo=0.25, hi=100.0)
    neighbour_fraction: float = _estimator_param('neighbour_fraction')
    settle_cycles: float = _estimator_param('settle_cycles')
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
        v = self.search_bands_hz
        if len(v) % 2 and any(x != 0 for x in v):
            msg = f'search_bands_hz={list(v)} must hold (lo, hi) pairs (even length)'
            raise ConfigError(msg)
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

    #: search bands as ((lo, hi), ...) or None for automatic picking (the estimator's rule)
    search_bands = EstimatorConfig.search_bands

    @property
    def given_frequencies(self) -> Optional[tuple]:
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


def _reference_rows(reference, positions):
    """Return the reference shapes at ``positions`` (a normalised row per mode) or None."""
    if reference is None:
        return None
    if isinstance(reference, ReferenceModes):
        return reference.shapes_at(positions)
    arr = np.atleast_2d(np.asarray(reference, dtype=np.float64))
    return np.stack([env.normalise_shape(r)[0] for r in arr])


class _ModeRows(NamedTuple):
    """One mode's demodulated components of all passages at the chainage bins."""

    w: np.ndarray           # (passages, bins), complex
    eps_m: float            # chainage scale of the band-pass smear, m
    cfg: MultiPassConfig
    bins: np.ndarray        # bin chainages, m

    def shape(self, sel, lag=None):
        """Signed RMS shape on the bins from the passages ``sel``; (shape, rms, lag)."""
        cfg, bins = self.cfg, self.bins
        ws = self.w[sel]
        g = ws.conj().T @ ws / max(len(ws), 1)
        lg = shp._lag_bins(g, cfg, bins[1] - bins[0]) if lag is None else lag
        raw = shp._shape_from_g(g, lg, cfg.sign_vote == 'coherence')
        rms = np.sqrt(np.maximum(np.real(np.diag(g)), 0.0))
        if len(ws) >= cfg.node_min_passages:
            raw = shp._node_signs(raw, rms, cfg.node_depth)
        raw = shp._smear_corrected(raw, bins, self.eps_m)
        return raw, rms, lg


def _finished_rows(k, rows, times, band, spec, summaries, cfg, bins, warnings):
    """Mode ``k``'s rows with the carrier corrected and weighted, and its smear width."""
    w = comp._weighted(comp._carrier_correction(rows, times), cfg.passage_weight)
    if band.limited_by:
        warnings.append(f'mode {k}: pass band clipped by the {band.limited_by}')
    eps_m = 0.0
    if cfg.smear_correction:
        fs = summaries[0].fs_hz
        sos = env._bandpass_sos(int(cfg.filter_order), float(band.lo_hz),
                                float(band.hi_hz), fs)
        eps_m = smear_width_m(sos, spec, fs, band.lo_hz, band.hi_hz,
                              float(np.median([s.speed_m_s for s in summaries])))
    return _ModeRows(w, eps_m, cfg, bins)


def _grid_shape(rows, sel, positions):
    """Normalised shape on the output grid from the passages ``sel``."""
    return env.normalise_shape(shp._to_grid(rows.bins, rows.shape(sel)[0], positions))[0]


def _convergence(rows, n_p, positions, shape, ref):
    """Accuracy of the estimate from the first N passages, N = 1..n_p."""
    conv_n, self_vs_n, ref_vs_n, ref_mac_vs_n = [], [], [], []
    for n in range(1, n_p + 1):
        s_n = _grid_shape(rows, np.arange(n), positions)
        conv_n.append(n)
        self_vs_n.append(paper_mac(s_n, shape) if np.any(s_n) else 0.0)
        if ref is not None:
            ref_vs_n.append(paper_mac(s_n, ref) if np.any(s_n) else 0.0)
            ref_mac_vs_n.append(mac(s_n, ref) if np.any(s_n) else 0.0)
    return conv_n, self_vs_n, ref_vs_n, ref_mac_vs_n


def _bootstrap(rows, boot_idx, positions, shape, ref):
    """Bootstrap band, standard deviation and paper-measure percentiles of the shape."""
    if boot_idx is None:
        return shape, shape, np.zeros_like(shape), (float('nan'),) * 3
    boots = []
    for sel in boot_idx:
        s_b = _grid_shape(rows, sel, positions)
        if np.dot(s_b, shape) < 0:
            s_b = -s_b
        boots.append(s_b)
    boots = np.array(boots)
    lo, hi = np.percentile(boots, [2.5, 97.5], axis=0)
    std = np.std(boots, axis=0)
    target = ref if ref is not None else shape
    pm = [paper_mac(b, target) if np.any(b) else 0.0 for b in boots]
    return lo, hi, std, tuple(float(v) for v in np.percentile(pm, [2.5, 50.0, 97.5]))


def _one_mode(k, f_k, rows, n_p, positions, ref, boot_idx, warnings):
    """Build the :class:`MultiPassMode` of mode ``k`` from its components."""
    raw, rms, lag = rows.shape(np.arange(n_p))
    bin_m = rows.bins[1] - rows.bins[0]
    if lag == 0:
        warnings.append(f'mode {k}: components not coherent even one bin ({bin_m:.3g} m)'
                        f' apart: signs unreliable')
    shape, _ = env.normalise_shape(shp._to_grid(rows.bins, raw, positions))
    rms_grid = shp._to_grid(rows.bins, rms, positions)
    conv_n, self_vs_n, ref_vs_n, ref_mac_vs_n = _convergence(rows, n_p, positions, shape, ref)
    lo, hi, std, boot_pm = _bootstrap(rows, boot_idx, positions, shape, ref)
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
    return MultiPassMode(**m)


def combine_passages(passages, config: Optional[MultiPassConfig] = None, reference=None, *,
                     positions_m=None) -> MultiPassResult:
    """
    Combine passages under random excitation into signed mode shapes (module notes).

    The work on each passage's samples is done by :mod:`.multipass_partials`, as maps over
    the passages and reductions of what they give; for passages held by Dask workers
    (``RemotePassage``, from ``fleet.replay_fleet`` on a cluster) those maps are tasks
    there, and only the partial results come here. The result is the same either way.

    Parameters
    ----------
    passages : sequence of Passage or of RemotePassage
        Complete passages of one bridge (``passage.extract_passages``; several drives may
        be concatenated), here or on one Dask cluster. Incomplete ones are skipped with a
        warning.
    config : MultiPassConfig, optional
        Defaults if None.
    reference : ReferenceModes or array_like, optional
        Reference shapes for the accuracy figures (array: (n_modes, len(positions_m))).
    positions_m : array_like, optional
        Chainages of the output, m (default ``config.grid_points`` from 0 to L).

    Returns
    -------
    MultiPassResult

    Raises
    ------
    InsufficientDataError
        If no passage is complete.
    ConfigError
        If the passages differ in bridge length or sample rate, or mix the two kinds.
    IdentificationError
        If no bridge mode is found in the passage-averaged spectrum.

    """
    cfg = config if config is not None else MultiPassConfig()
    ps = partials.passage_set(passages)
    ok, warnings = partials.usable(ps.summaries)
    ps = ps.subset(ok)
    summaries = ps.summaries
    length = summaries[0].bridge_length_m
    positions = (np.linspace(0.0, length, cfg.grid_points) if positions_m is None
                 else np.asarray(positions_m, dtype=np.float64))
    bins = np.linspace(0.0, length, max(3, int(round(length / cfg.bin_m)) + 1))
    freqs, fv, spec = partials.frequencies(ps, cfg, warnings)
    bands, rows = partials.mode_rows(ps, freqs, fv, cfg, bins)
    ref_rows = _reference_rows(reference, positions)
    rng = np.random.default_rng(cfg.seed)
    n_p = len(summaries)
    boot_idx = rng.integers(0, n_p, (cfg.bootstrap, n_p)) if cfg.bootstrap else None
    modes = []
    for k, f_k in enumerate(freqs, start=1):
        mode = _finished_rows(k, *rows[k - 1], bands[k - 1], spec, summaries, cfg, bins,
                              warnings)
        ref = ref_rows[k - 1] if ref_rows is not None and k <= ref_rows.shape[0] else None
        modes.append(_one_mode(k, f_k, mode, n_p, positions, ref, boot_idx, warnings))
    return MultiPassResult(n_passages=n_p, vehicle_frequency_hz=fv, modes=tuple(modes),
                           warnings=tuple(warnings),
                           passage_ids=tuple(f'{s.source}#{s.index}' for s in summaries))
